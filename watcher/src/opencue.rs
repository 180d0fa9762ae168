//! The OpenCue executor: each ingest is one OpenCue job (one layer, one frame), built by
//! OpenCue's own client libraries (`opencue-pyoutline`, `opencue-pycue` 1.37) through the small
//! helper `opencue/symlight_opencue.py`, which this crate embeds and writes beside the journal.
//!
//! The job runs the same batch script as a Slurm job (the contract `symlight ingest` command,
//! then its exit record), so outcomes are read from the exit record; Cuebot is asked
//! (`findJob`) only whether a job without one is still active. Where Cuebot is comes from the
//! helper's environment, as for any pycue tool: `OPENCUE_HOSTS=cuebot.studio:8443` or
//! `opencue.yaml`. With `dry_run`, specs are written and not launched (for checking a farm
//! set-up; such jobs stay pending).

use std::collections::HashMap;
use std::path::PathBuf;
use std::process::Command;
use std::sync::Mutex;
use std::time::{Duration, Instant};

use crate::executor::{Executor, ExecutorError, FarmFiles, Polled, Submission};

/// The helper, embedded.
const HELPER: &str = include_str!("../opencue/symlight_opencue.py");

/// How jobs are built and launched.
#[derive(Debug, Clone, Default)]
pub struct OpenCueOptions {
    /// The command that ingests, before `MANIFEST --out STAGING`.
    pub command: Vec<String>,
    /// `OUT/.symlight/jobs`: scripts, specs, logs and exit records.
    pub jobs: PathBuf,
    /// A Python with opencue-pyoutline and opencue-pycue installed.
    pub python: PathBuf,
    /// The OpenCue show (must exist on the Cuebot).
    pub show: String,
    /// Cores per job.
    pub cores: f32,
    /// Memory per job, OpenCue syntax (`4g`).
    pub memory: Option<String>,
    /// The OpenCue service (default: pyoutline's `shell`).
    pub service: Option<String>,
    /// Write specs only; launch nothing.
    pub dry_run: bool,
}

/// How often Cuebot is asked about one job that has not written its exit record (each ask is a
/// Python process and a gRPC call; the exit record is checked every tick regardless).
const CUEBOT_INTERVAL: Duration = Duration::from_secs(15);

/// Submits ingests to OpenCue.
#[derive(Debug)]
pub struct OpenCue {
    options: OpenCueOptions,
    helper: PathBuf,
    asked: Mutex<HashMap<String, Instant>>,
}

impl OpenCue {
    /// An OpenCue executor; writes the helper and checks that the Python imports pyoutline.
    pub fn new(options: OpenCueOptions) -> Result<Self, ExecutorError> {
        std::fs::create_dir_all(&options.jobs).map_err(|e| ExecutorError::io(&options.jobs, e))?;
        if options.jobs.to_string_lossy().contains(char::is_whitespace) {
            // pyoutline joins a layer's command with spaces, unquoted.
            return Err(ExecutorError::Unusable(format!(
                "{}: OpenCue job commands cannot hold paths with spaces",
                options.jobs.display()
            )));
        }
        let helper = options.jobs.join("symlight_opencue.py");
        std::fs::write(&helper, HELPER).map_err(|e| ExecutorError::io(&helper, e))?;
        let check = Command::new(&options.python)
            .args(["-c", "import outline, opencue"])
            .output()
            .map_err(|e| ExecutorError::spawn(options.python.display().to_string(), e))?;
        if !check.status.success() {
            return Err(ExecutorError::Unusable(format!(
                "{} cannot import OpenCue's client libraries (pip install opencue-pyoutline==1.37 opencue-pycue==1.37): {}",
                options.python.display(),
                String::from_utf8_lossy(&check.stderr).trim()
            )));
        }
        Ok(OpenCue { options, helper, asked: Mutex::default() })
    }

    fn files(&self, tag: &str) -> FarmFiles {
        FarmFiles::new(&self.options.jobs, tag)
    }

    /// The spec written for a job.
    pub fn spec_path(&self, tag: &str) -> PathBuf {
        self.options.jobs.join(format!("{tag}.xml"))
    }
}

impl Executor for OpenCue {
    fn name(&self) -> &'static str {
        "opencue"
    }

    fn submit(&self, job: &Submission) -> Result<String, ExecutorError> {
        let files = self.files(&job.tag);
        // OpenCue keeps a frame's log itself; the script also keeps stdout/stderr beside the exit record.
        let redirect = vec![format!(
            "exec >{} 2>{}",
            crate::executor::shell_quote(&files.stdout.to_string_lossy()),
            crate::executor::shell_quote(&files.stderr.to_string_lossy())
        )];
        files.write_script(&self.options.command, job, &redirect)?;
        let mut helper = Command::new(&self.options.python);
        helper.arg(&self.helper).arg("submit").arg("--tag").arg(&job.tag).arg("--script").arg(&files.script);
        helper.arg("--spec").arg(self.spec_path(&job.tag)).arg("--show").arg(&self.options.show);
        helper.arg("--shot").arg(&job.name).arg("--cores").arg(self.options.cores.to_string());
        if let Some(m) = &self.options.memory {
            helper.arg("--memory").arg(m);
        }
        if let Some(s) = &self.options.service {
            helper.arg("--service").arg(s);
        }
        if self.options.dry_run {
            helper.arg("--dry-run");
        }
        let output = helper.output().map_err(|e| ExecutorError::spawn(self.options.python.display().to_string(), e))?;
        if !output.status.success() {
            let stderr = String::from_utf8_lossy(&output.stderr);
            return Err(ExecutorError::Refused(format!("OpenCue refused the job: {}", stderr.trim())));
        }
        Ok(job.tag.clone())
    }

    fn poll(&self, jobs: &[(&str, &Submission)]) -> Vec<Polled> {
        jobs.iter()
            .map(|(id, submission)| {
                let files = self.files(&submission.tag);
                if let Some(outcome) = files.outcome() {
                    return outcome;
                }
                if self.options.dry_run {
                    return Polled::Pending;
                }
                let now = Instant::now();
                {
                    let mut asked = self.asked.lock().expect("cuebot queries");
                    if asked.get(*id).is_some_and(|t| now.duration_since(*t) < CUEBOT_INTERVAL) {
                        return Polled::Running;
                    }
                    asked.insert(id.to_string(), now);
                }
                let state = Command::new(&self.options.python)
                    .arg(&self.helper)
                    .args(["state", "--tag", id])
                    .output()
                    .ok()
                    .filter(|o| o.status.success())
                    .map(|o| String::from_utf8_lossy(&o.stdout).trim().to_string());
                match state.as_deref() {
                    Some("PENDING") => Polled::Running,
                    // Finished, killed, or not found: without an exit record the ingest did not finish.
                    Some("GONE" | "FINISHED") => files.outcome().unwrap_or_else(|| {
                        let tail = files.stderr_tail();
                        Polled::Failed(format!("OpenCue job {id} ended without finishing the ingest{tail}"))
                    }),
                    _ => Polled::Running, // Cuebot unreachable: ask again
                }
            })
            .collect()
    }

    fn find(&self, tag: &str) -> Option<String> {
        // Our job ids are the tags; a spec on disk means the helper ran (launch may not have).
        self.spec_path(tag).exists().then(|| tag.to_string())
    }

    fn jobs_survive_restarts(&self) -> bool {
        true
    }
}
