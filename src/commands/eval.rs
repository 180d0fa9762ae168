//! `symlight eval RELIT.exr TRUTH.exr [--json] [--heatmap PNG] [--report JSON]`

use std::path::Path;

use anyhow::Context;
use symlight_core::colour::default_system;
use symlight_core::eval::{compare_map, heat_map, Stats};
use symlight_core::io;

pub fn run(
    relit: &Path,
    truth: &Path,
    json: bool,
    white: f64,
    colorspace: Option<&str>,
    heatmap: Option<&Path>,
    report: Option<&Path>,
) -> anyhow::Result<()> {
    let system = default_system()?;
    let name = match colorspace {
        Some(name) => name.to_string(),
        None => match io::read_colorspace(truth)?.or(io::read_colorspace(relit)?) {
            Some(name) => name,
            None => system.default_working_space("lin_rec709")?,
        },
    };
    let (a, b) = (io::read_frame(relit, None)?.image, io::read_frame(truth, None)?.image);
    let (stats, delta) = compare_map(&a, &b, system.as_ref(), &name, white)
        .with_context(|| format!("cannot compare {} with {}", relit.display(), truth.display()))?;
    let mut outputs = io::Outputs::new();
    if let Some(png) = heatmap {
        outputs.png(png, &heat_map(&delta, a.width, a.height))?;
    }
    if let Some(file) = report {
        outputs.bytes(file, serde_json::to_string_pretty(&stats)?.as_bytes())?;
    }
    outputs.commit()?;
    if json {
        println!("{}", serde_json::to_string_pretty(&stats)?);
    } else {
        print_table(&stats);
    }
    Ok(())
}

pub fn print_table(s: &Stats) {
    println!("CIEDE2000 over {} pixels ({}, white Y = {}):", s.pixels, s.colorspace, s.white_y);
    println!("  mean {:.4}  p95 {:.4}  p99 {:.4}  max {:.4}", s.mean, s.p95, s.p99, s.max);
    println!(
        "  under 1: {:.2}%  under 2.3: {:.2}%  under 5: {:.2}%",
        100.0 * s.under_1,
        100.0 * s.under_2_3,
        100.0 * s.under_5
    );
    if s.non_finite > 0 {
        println!("  {} pixels are NaN or infinite", s.non_finite);
    }
    let bins: Vec<String> = s
        .histogram
        .iter()
        .filter(|b| b.count > 0)
        .map(|b| match b.to {
            Some(to) => format!("[{}, {}): {}", b.from, to, b.count),
            None => format!("≥ {}: {}", b.from, b.count),
        })
        .collect();
    println!("  histogram: {}", bins.join("  "));
}
