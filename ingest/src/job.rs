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
    fn run(&self, manifest: &Path, staging: &Path) -> Result<(), Box<dyn std::error::Error + Send + Sync>> {
        let system = default_system()?;
        ingest_into(manifest, staging, &self.options, system.as_ref())?;
        Ok(())
    }
}
