//! `symlight ingest MANIFEST.json --out DIR [--looks LOOKS.json]`: the whole per-capture job
//! ([`symlight_ingest`] runs it).

use std::path::Path;

use symlight_ingest::IngestOptions;

pub fn run(manifest: &Path, out: &Path, options: &IngestOptions) -> anyhow::Result<()> {
    let dir = symlight_ingest::ingest(manifest, out, options)?;
    println!("{}", dir.display());
    Ok(())
}
