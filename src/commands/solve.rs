//! `symlight solve MANIFEST -o SOLVED.exr`

use std::path::Path;

use anyhow::Context;
use symlight_core::manifest::Capture;
use symlight_core::solve::{solve_capture, SolveOptions};
use symlight_core::{io, Solved};

pub fn run(manifest: &Path, output: &Path, allow_non_finite: bool) -> anyhow::Result<()> {
    let solved = solve_manifest(manifest, allow_non_finite)?;
    io::write_solved(output, &solved)?;
    tracing::info!(output = %output.display(), "wrote solved capture");
    println!("{}", output.display());
    Ok(())
}

/// Load, check and solve a capture (shared with the demo).
pub fn solve_manifest(manifest: &Path, allow_non_finite: bool) -> anyhow::Result<Solved> {
    let capture = Capture::load(manifest)?;
    let span = tracing::info_span!("solve", capture = %capture.manifest.name);
    let _enter = span.enter();
    let solved = solve_capture(&capture, SolveOptions { allow_non_finite })
        .with_context(|| format!("could not solve {}", manifest.display()))?;
    tracing::info!(
        width = solved.width(),
        height = solved.height(),
        fixtures = solved.manifest.fixtures.len(),
        "solved"
    );
    Ok(solved)
}
