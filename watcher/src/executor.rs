//! Where an ingest runs: in this process ([`Local`]) or on a render farm ([`crate::slurm`],
//! [`crate::opencue`]).
//!
//! The watcher stays the single source of truth: it decides what runs, journals each job's id
//! and state, and commits outputs itself. An executor only starts jobs and reports their state.
//! Every job writes its outputs into `staging/<name>/` (for a farm job, that is the contract
//! command `symlight ingest MANIFEST --out staging`); the watcher then renames them into place.

use std::collections::HashMap;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{Arc, Mutex};

use crate::Job;

/// Why an executor could not be set up or could not start a job.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum ExecutorError {
    /// A file of the job (its script, staging folder, helper) could not be written.
    #[error("{}: {source}", path.display())]
    Io {
        /// The file or folder.
        path: PathBuf,
        /// The operating system's error.
        source: std::io::Error,
    },
    /// The farm's client program could not be run.
    #[error("cannot run {program}: {source}")]
    Spawn {
        /// The program (and a hint at what it needs).
        program: String,
        /// Why it did not start.
        source: std::io::Error,
    },
    /// The farm refused the job, or its client failed.
    #[error("{0}")]
    Refused(String),
    /// The executor cannot work as configured.
    #[error("{0}")]
    Unusable(String),
}

impl ExecutorError {
    pub(crate) fn io(path: &Path, source: std::io::Error) -> Self {
        ExecutorError::Io { path: path.to_path_buf(), source }
    }

    pub(crate) fn spawn(program: impl Into<String>, source: std::io::Error) -> Self {
        ExecutorError::Spawn { program: program.into(), source }
    }
}

/// An error and its causes on one line, `outer: inner: …` (how a failure is journaled and
/// written to `ERROR.txt`).
pub fn error_chain(error: &dyn std::error::Error) -> String {
    let mut text = error.to_string();
    let mut cause = error.source();
    while let Some(e) = cause {
        text = format!("{text}: {e}");
        cause = e.source();
    }
    text
}

/// What an executor's poll says of one job.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Polled {
    /// Submitted, waiting for resources.
    Pending,
    /// Running.
    Running,
    /// Finished and its outputs are in the staging folder.
    Succeeded,
    /// Finished without outputs (failed, cancelled, timed out): why, with the job's stderr.
    Failed(String),
}

/// One job the watcher asks for.
#[derive(Debug, Clone)]
pub struct Submission {
    /// Unique per set, version and attempt, and the same after a restart: farm executors name
    /// the job with it, so a job submitted just before a crash is found again, not resubmitted.
    pub tag: String,
    /// The set's name (outputs go to `staging/<name>/`).
    pub name: String,
    /// The capture manifest.
    pub manifest: PathBuf,
    /// An empty folder for the outputs (`staging/<name>/`), on storage the executor's hosts see.
    pub staging: PathBuf,
    /// The looks file to ingest with: the set's own `looks.json`, else the watcher's default.
    pub looks: Option<PathBuf>,
}

/// Starts ingests and reports their states.
pub trait Executor: Send + Sync {
    /// The executor's name, the prefix of its job ids in the journal (`local`, `slurm`, `opencue`).
    fn name(&self) -> &'static str;
    /// Start a job; returns its id.
    fn submit(&self, job: &Submission) -> Result<String, ExecutorError>;
    /// The states of jobs by id (same order), each with its submission.
    fn poll(&self, jobs: &[(&str, &Submission)]) -> Vec<Polled>;
    /// The id of a job submitted under `tag` that this executor still knows (after a restart).
    fn find(&self, tag: &str) -> Option<String>;
    /// Whether jobs outlive the watcher (farm jobs do; local jobs die with it).
    fn jobs_survive_restarts(&self) -> bool;
}

/// Runs the [`Job`] in threads of this process.
pub struct Local {
    job: Arc<dyn Job>,
    states: Arc<Mutex<HashMap<String, Polled>>>,
    next: AtomicU64,
}

impl Local {
    /// An executor running `job` locally.
    pub fn new(job: Arc<dyn Job>) -> Self {
        Local { job, states: Arc::default(), next: AtomicU64::new(1) }
    }
}

impl Executor for Local {
    fn name(&self) -> &'static str {
        "local"
    }

    fn submit(&self, job: &Submission) -> Result<String, ExecutorError> {
        let id = format!("{}-{}", std::process::id(), self.next.fetch_add(1, Ordering::Relaxed));
        self.states.lock().expect("job states").insert(id.clone(), Polled::Running);
        let (runner, states, submission, key) = (self.job.clone(), self.states.clone(), job.clone(), id.clone());
        std::thread::spawn(move || {
            let state = match runner.run(&submission) {
                Ok(()) => Polled::Succeeded,
                Err(e) => Polled::Failed(error_chain(e.as_ref())),
            };
            states.lock().expect("job states").insert(key, state);
        });
        Ok(id)
    }

    fn poll(&self, jobs: &[(&str, &Submission)]) -> Vec<Polled> {
        let mut states = self.states.lock().expect("job states");
        jobs.iter()
            .map(|(id, _)| {
                let state = states
                    .get(*id)
                    .cloned()
                    .unwrap_or_else(|| Polled::Failed("the job ran in a watcher process that has stopped".into()));
                if matches!(state, Polled::Succeeded | Polled::Failed(_)) {
                    states.remove(*id);
                }
                state
            })
            .collect()
    }

    fn find(&self, _tag: &str) -> Option<String> {
        None
    }

    fn jobs_survive_restarts(&self) -> bool {
        false
    }
}

/// The files a farm job leaves beside the journal, under `OUT/.symlight/jobs/`: its batch
/// script, stdout, stderr, and the exit record the script writes last (atomically), which tells
/// the watcher the outcome even after the workload manager has forgotten the job.
#[derive(Debug, Clone)]
pub struct FarmFiles {
    /// The batch script.
    pub script: PathBuf,
    /// The job's standard output.
    pub stdout: PathBuf,
    /// The job's standard error.
    pub stderr: PathBuf,
    /// The exit status, written when the ingest finished.
    pub exit: PathBuf,
}

impl FarmFiles {
    /// The files of the job tagged `tag` under `jobs`.
    pub fn new(jobs: &Path, tag: &str) -> Self {
        FarmFiles {
            script: jobs.join(format!("{tag}.sh")),
            stdout: jobs.join(format!("{tag}.out")),
            stderr: jobs.join(format!("{tag}.err")),
            exit: jobs.join(format!("{tag}.exit")),
        }
    }

    /// Write the batch script for `job` (removing any exit record and logs of an earlier run of
    /// the tag): `header` lines, then `command MANIFEST --out STAGING-PARENT` (the contract
    /// `symlight ingest`, which writes `STAGING-PARENT/<name>/`), then its exit status to the
    /// exit record.
    pub fn write_script(&self, command: &[String], job: &Submission, header: &[String]) -> Result<(), ExecutorError> {
        for stale in [&self.exit, &self.stdout, &self.stderr] {
            let _ = std::fs::remove_file(stale);
        }
        let staging_parent =
            job.staging.parent().ok_or_else(|| ExecutorError::Unusable("the staging folder has no parent".into()))?;
        let mut command = command.to_vec();
        command.extend([
            job.manifest.to_string_lossy().into_owned(),
            "--out".into(),
            staging_parent.to_string_lossy().into_owned(),
        ]);
        if let Some(looks) = &job.looks {
            command.extend(["--looks".into(), looks.to_string_lossy().into_owned()]);
        }
        let mut text = String::from("#!/bin/sh\n");
        for line in header {
            text.push_str(line);
            text.push('\n');
        }
        text.push_str("# symlight: one capture set's ingest; the watcher reads the exit record.\n");
        let quoted: Vec<String> = command.iter().map(|a| shell_quote(a)).collect();
        text.push_str(&quoted.join(" "));
        text.push('\n');
        let (exit, partial) =
            (shell_quote(&self.exit.to_string_lossy()), shell_quote(&format!("{}.partial", self.exit.display())));
        text.push_str(&format!("code=$?\necho $code > {partial} && mv {partial} {exit}\nexit $code\n"));
        std::fs::write(&self.script, text).map_err(|e| ExecutorError::io(&self.script, e))
    }

    /// The outcome from the exit record, if the job wrote it.
    pub fn outcome(&self) -> Option<Polled> {
        let code = std::fs::read_to_string(&self.exit).ok()?;
        Some(match code.trim() {
            "0" => Polled::Succeeded,
            code => Polled::Failed(format!("the ingest exited with status {code}{}", self.stderr_tail())),
        })
    }

    /// The last lines of the job's stderr, for `ERROR.txt`.
    pub fn stderr_tail(&self) -> String {
        let text = std::fs::read_to_string(&self.stderr).unwrap_or_default();
        let lines: Vec<&str> = text.lines().filter(|l| !l.trim().is_empty()).collect();
        let tail = &lines[lines.len().saturating_sub(20)..];
        if tail.is_empty() {
            String::new()
        } else {
            format!("; its stderr ({}):\n{}", self.stderr.display(), tail.join("\n"))
        }
    }
}

/// Quote for a POSIX shell.
pub fn shell_quote(s: &str) -> String {
    if !s.is_empty() && s.chars().all(|c| c.is_ascii_alphanumeric() || "/._-=:,+@".contains(c)) {
        s.to_string()
    } else {
        format!("'{}'", s.replace('\'', r"'\''"))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// What `sh -c 'printf %s <quoted>'` prints back.
    fn through_a_shell(s: &str) -> String {
        let out = std::process::Command::new("sh").arg("-c").arg(format!("printf %s {}", shell_quote(s))).output();
        String::from_utf8(out.unwrap().stdout).unwrap()
    }

    #[test]
    fn shell_quoting_survives_a_real_shell() {
        for s in ["plain", "/set/shot 010/capture.json", "it's", "$HOME `id` \"q\"", "a;b|c&d", "", "--x=1,2"] {
            assert_eq!(through_a_shell(s), s, "{s:?} as {}", shell_quote(s));
        }
        assert_eq!(shell_quote("/set/a.json"), "/set/a.json", "safe text is left bare");
    }
}
