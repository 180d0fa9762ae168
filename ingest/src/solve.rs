//! Load and solve a capture; write a solved capture tagged with its colour spaces.

use std::path::Path;

use symlight_core::colour::{ColourSystem, DATA_SPACE};
use symlight_core::io::{self, SolvedFile, Tag};
use symlight_core::{solve_capture, Capture, SolveOptions, Solved};

use crate::{Error, Result};

/// Load, check and solve a capture.
pub fn solve_manifest(manifest: &Path, system: &dyn ColourSystem, options: &SolveOptions) -> Result<Solved> {
    let capture = Capture::load(manifest)?;
    let span = tracing::info_span!("solve", capture = %capture.manifest.name);
    let _enter = span.enter();
    let solved = solve_capture(&capture, system, options)
        .map_err(|source| Error::Solve { manifest: manifest.to_path_buf(), source })?;
    tracing::info!(
        width = solved.width(),
        height = solved.height(),
        fixtures = solved.manifest.fixtures.len(),
        "solved"
    );
    Ok(solved)
}

/// Write a solved capture tagged with its working space (β tagged as data), encoded as `file` says.
pub fn write_solved(output: &Path, solved: &Solved, system: &dyn ColourSystem, file: &SolvedFile) -> Result<()> {
    let mut outputs = io::Outputs::new();
    stage_solved(&mut outputs, output, solved, system, file)?;
    outputs.commit()?;
    Ok(())
}

/// [`write_solved`] into staged outputs.
pub fn stage_solved(
    outputs: &mut io::Outputs,
    output: &Path,
    solved: &Solved,
    system: &dyn ColourSystem,
    file: &SolvedFile,
) -> Result<()> {
    let beta_space = system.canonical(DATA_SPACE).unwrap_or_else(|_| DATA_SPACE.to_string());
    outputs.solved(output, solved, &Tag::for_space(system, &solved.manifest.colorspace), &beta_space, file)?;
    Ok(())
}
