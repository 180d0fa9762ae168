//! `symlight edit SOLVED.exr [--import-beta FILE [--fixture NAME]] [--edits EDITS.json] [--op EDIT]… -o EDITED.exr`

use std::path::Path;

use anyhow::Context;
use symlight_core::colour::default_system;
use symlight_core::edit::{self, EditSpec};
use symlight_core::io;

pub fn run(
    solved_path: &Path,
    ops: &[String],
    edits: Option<&Path>,
    import: Option<&Path>,
    fixture: Option<&str>,
    output: &Path,
) -> anyhow::Result<()> {
    let mut solved = io::read_solved(solved_path)?;
    if let Some(file) = import {
        let report = edit::import_beta(&mut solved, file, fixture)?;
        if report.clamped > 0 || report.renormalised > 0 {
            tracing::warn!(file = %file.display(), clamped = report.clamped, renormalised = report.renormalised,
                "imported β fixed: samples clamped to [0, 1], pixels whose shares did not sum to 1 renormalised");
        }
        tracing::info!(channels = report.channels, "imported β");
    }
    let mut specs: Vec<EditSpec> = match edits {
        Some(file) => edit::load_edit_list(file)?,
        None => Vec::new(),
    };
    for op in ops {
        specs.push(edit::parse_op(op)?);
    }
    let resolved = edit::resolve(&specs, &solved)?;
    // Drops the separated lights and β's uncertainty too: they describe the unedited capture.
    edit::apply(&mut solved, &resolved).with_context(|| format!("could not edit {}", solved_path.display()))?;
    symlight_ingest::write_solved(output, &solved, default_system()?.as_ref(), &Default::default())?;
    println!("{}", output.display());
    Ok(())
}
