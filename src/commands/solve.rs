//! `symlight solve MANIFEST -o SOLVED.exr`

use std::path::Path;

use symlight_core::colour::default_system;
use symlight_core::io::SolvedFile;
use symlight_core::SolveOptions;
use symlight_ingest::{solve_manifest, write_solved};

pub fn run(manifest: &Path, output: &Path, options: &SolveOptions, file: &SolvedFile) -> anyhow::Result<()> {
    let system = default_system()?;
    let solved = solve_manifest(manifest, system.as_ref(), options)?;
    write_solved(output, &solved, system.as_ref(), file)?;
    tracing::info!(output = %output.display(), "wrote solved capture");
    println!("{}", output.display());
    Ok(())
}
