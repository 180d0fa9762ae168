//! `symlight eval RELIT.exr TRUTH.exr [--json]`

use std::path::Path;

use anyhow::Context;
use symlight_core::colour::default_system;
use symlight_core::eval::{compare, Stats};
use symlight_core::io;

pub fn run(relit: &Path, truth: &Path, json: bool, white: f64, colorspace: Option<&str>) -> anyhow::Result<()> {
    let system = default_system()?;
    let name = match colorspace {
        Some(name) => name.to_string(),
        None => match io::read_colorspace(truth)?.or(io::read_colorspace(relit)?) {
            Some(name) => name,
            None => system.default_working_space("lin_rec709").map_err(anyhow::Error::msg)?,
        },
    };
    let (a, b) = (io::read_frame(relit, None)?.image, io::read_frame(truth, None)?.image);
    let stats = compare(&a, &b, system.as_ref(), &name, white)
        .with_context(|| format!("cannot compare {} with {}", relit.display(), truth.display()))?;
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
}
