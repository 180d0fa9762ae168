//! `symlight demo [--out DIR]`: the whole job on a built-in sample, checked against ground truth
//! ([`symlight_ingest::demo`] runs it).

use std::path::Path;

use anyhow::ensure;
use indicatif::{ProgressBar, ProgressStyle};
use symlight_ingest::demo::{self, HEIGHT, STEPS, WIDTH};

/// A demo look must match its ground truth at least this well (mean ΔE00).
const LOOK_TOLERANCE: f64 = 0.01;

pub fn run(out: &Path) -> anyhow::Result<()> {
    let bar = ProgressBar::new(STEPS as u64).with_style(ProgressStyle::with_template("{bar:30} {pos}/{len} {msg}")?);
    let demo = demo::run(out, |step| {
        bar.set_message(step.to_string());
        bar.inc(1);
    })?;
    bar.finish_and_clear();
    println!("symlight demo: a {WIDTH}x{HEIGHT} two-fixture set, captured as a swapped pair plus a dark frame");
    println!("  capture   {}", demo.manifest.display());
    println!("  solved    {}  (beta.key, beta.fill, reflectance.RGB, ambient.RGB)", demo.solved.display());
    println!("  previews  {}", demo.previews.display());
    println!(
        "  contact   {}  (A, B, beta (magenta key, green fill), reflectance / four relit looks)",
        demo.contact.display()
    );
    println!("  looks, against ground truth composed from each fixture alone (CIEDE2000):");
    for look in &demo.looks {
        println!("    {:<18} mean {:.5}  max {:.4}  {}", look.name, look.mean, look.max, look.exr.display());
    }
    for look in &demo.looks {
        ensure!(look.mean <= LOOK_TOLERANCE, "look {}: mean ΔE00 {:.4} exceeds {LOOK_TOLERANCE}", look.name, look.mean);
    }
    let exe = std::env::current_exe().map_or_else(|_| "symlight".into(), |p| p.display().to_string());
    println!("  relight it in a browser (on-set preview, http://127.0.0.1:8750/):");
    println!("    {exe} preview {}", demo.solved.display());
    Ok(())
}
