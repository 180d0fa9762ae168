//! `symlight solve MANIFEST -o SOLVED.exr`

use std::path::Path;

use anyhow::Context;
use symlight_core::colour::{default_system, ColourSystem, DATA_SPACE};
use symlight_core::io::{self, Tag};
use symlight_core::manifest::Capture;
use symlight_core::solve::{solve_capture, SolveOptions};
use symlight_core::Solved;

pub fn run(manifest: &Path, output: &Path, options: SolveOptions) -> anyhow::Result<()> {
    let system = default_system()?;
    let solved = solve_manifest(manifest, system.as_ref(), &options)?;
    write_solved(output, &solved, system.as_ref())?;
    tracing::info!(output = %output.display(), "wrote solved capture");
    println!("{}", output.display());
    Ok(())
}

/// Load, check and solve a capture (shared with the demo).
pub fn solve_manifest(manifest: &Path, system: &dyn ColourSystem, options: &SolveOptions) -> anyhow::Result<Solved> {
    let capture = Capture::load(manifest)?;
    let span = tracing::info_span!("solve", capture = %capture.manifest.name);
    let _enter = span.enter();
    let solved =
        solve_capture(&capture, system, options).with_context(|| format!("could not solve {}", manifest.display()))?;
    tracing::info!(
        width = solved.width(),
        height = solved.height(),
        fixtures = solved.manifest.fixtures.len(),
        "solved"
    );
    Ok(solved)
}

/// Write a solved capture tagged with its working space (β tagged as data).
pub fn write_solved(output: &Path, solved: &Solved, system: &dyn ColourSystem) -> anyhow::Result<()> {
    let beta_space = system.canonical(DATA_SPACE).unwrap_or_else(|_| DATA_SPACE.to_string());
    io::write_solved(output, solved, &Tag::for_space(system, &solved.manifest.colorspace), &beta_space)?;
    Ok(())
}
