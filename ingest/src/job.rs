//! The watcher's job: an ingest into its staging folder.

use std::path::Path;

use symlight_core::colour::default_system;

use crate::{ingest_into, IngestOptions};

/// [`crate::ingest_into`] as the watcher runs it on each ready capture set.
#[derive(Debug, Clone, Default)]
pub struct IngestJob {
    /// How every set is ingested.
    pub options: IngestOptions,
}

impl symlight_watcher::Job for IngestJob {
    fn run(&self, manifest: &Path, staging: &Path) -> Result<(), String> {
        let system = default_system().map_err(|e| e.to_string())?;
        ingest_into(manifest, staging, &self.options, system.as_ref()).map_err(|e| with_causes(&e))
    }
}

/// An error and its causes on one line, `outer: inner: …` (as the CLI prints them).
fn with_causes(error: &dyn std::error::Error) -> String {
    let mut text = error.to_string();
    let mut cause = error.source();
    while let Some(e) = cause {
        text = format!("{text}: {e}");
        cause = e.source();
    }
    text
}
