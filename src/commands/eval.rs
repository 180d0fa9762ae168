//! `symlight eval RELIT.exr TRUTH.exr [--json] [--heatmap PNG] [--report JSON]`

use std::path::Path;

use anyhow::Context;
use symlight_core::colour::{default_system, ColourSystem, LinearSpace};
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
    let (mut a, b) = (io::read_frame(relit, None)?.image, io::read_frame(truth, None)?.image);
    let name = match colorspace {
        Some(name) => system.canonical(name).with_context(|| format!("--colorspace {name}"))?,
        None => {
            let (relit_space, truth_space) =
                (tagged_space(relit, system.as_ref())?, tagged_space(truth, system.as_ref())?);
            let name = match truth_space.clone().or(relit_space.clone()) {
                Some(name) => name,
                None => system.default_working_space("lin_rec709")?,
            };
            // Two files in different spaces are compared in the reference's.
            if let (Some(from), Some(to)) = (relit_space, truth_space) {
                if from != to {
                    system.convert_image(&mut a, &from, &to).with_context(|| {
                        format!(
                            "{} is tagged {from} and {} {to}, and the one cannot be converted into the other; pass --colorspace to compare the numbers as they are",
                            relit.display(),
                            truth.display()
                        )
                    })?;
                    tracing::warn!(relit = %relit.display(), from = %from, to = %to, "the files are in different colour spaces: converted the first into the reference's to compare");
                }
            }
            name
        }
    };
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

/// The colour space a file's tags name (canonical): its `symlight:colorspace`, else the linear
/// space its `chromaticities` are; `None` when untagged.
fn tagged_space(path: &Path, system: &dyn ColourSystem) -> anyhow::Result<Option<String>> {
    let tags = io::read_colour_tags(path)?;
    if let Some(name) = tags.colorspace {
        return Ok(Some(system.canonical(&name).unwrap_or(name)));
    }
    let known = tags.chromaticities.and_then(|c| LinearSpace::from_chromaticities(&c));
    Ok(known.and_then(|space| system.canonical(space.name()).ok()))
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
