//! The watcher's job: an ingest into its staging folder.

use symlight_core::colour::default_system;
use symlight_watcher::executor::Submission;

use crate::{ingest_into, IngestOptions};

/// [`crate::ingest_into`] as the watcher runs it on each ready capture set.
#[derive(Debug, Clone, Default)]
pub struct IngestJob {
    /// How every set is ingested (its looks file is the submission's: the set's own, else the
    /// watcher's default).
    pub options: IngestOptions,
}

impl symlight_watcher::Job for IngestJob {
    fn run(&self, job: &Submission) -> Result<(), Box<dyn std::error::Error + Send + Sync>> {
        let system = default_system()?;
        let options = IngestOptions { looks: job.looks.clone(), ..self.options.clone() };
        ingest_into(&job.manifest, &job.staging, &options, system.as_ref())?;
        Ok(())
    }
}
