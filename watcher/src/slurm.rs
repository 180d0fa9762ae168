//! The Slurm executor: each ingest is one batch job (`sbatch`).
//!
//! The job runs a small script (`OUT/.symlight/jobs/<tag>.sh`): the contract command
//! `symlight ingest MANIFEST --out STAGING`, then its exit status written atomically to
//! `<tag>.exit`. States come from that exit record first (it outlives the controller's memory of
//! the job), then from `squeue --states=all` (pending, running, or cancelled / failed / timed out
//! without an exit record). Jobs are named with the submission's tag, so after a watcher restart a
//! job submitted just before the crash is found by name (`squeue --name`), not submitted twice.
//! `OUT` (and the set storage) must be mounted at the same paths on the farm's nodes.

use std::collections::HashMap;
use std::path::PathBuf;
use std::process::Command;

use crate::executor::{Executor, ExecutorError, FarmFiles, Polled, Submission};

/// How jobs are submitted.
#[derive(Debug, Clone, Default)]
pub struct SlurmOptions {
    /// The command that ingests, before `MANIFEST --out STAGING` (e.g. `[/opt/symlight/bin/symlight, ingest]`).
    pub command: Vec<String>,
    /// `OUT/.symlight/jobs`: scripts, logs and exit records.
    pub jobs: PathBuf,
    /// `--partition`.
    pub partition: Option<String>,
    /// `--account`.
    pub account: Option<String>,
    /// `--cpus-per-task`.
    pub cpus: Option<u32>,
    /// `--mem` (Slurm syntax: `4G`, `8000M`).
    pub memory: Option<String>,
    /// Anything else for sbatch, passed as given (e.g. `--qos=high`, `--time=00:30:00`).
    pub extra: Vec<String>,
}

/// Submits ingests to Slurm.
#[derive(Debug)]
pub struct Slurm {
    options: SlurmOptions,
}

impl Slurm {
    /// A Slurm executor; checks that `sbatch` and `squeue` run (the cluster is reachable).
    pub fn new(options: SlurmOptions) -> Result<Self, ExecutorError> {
        std::fs::create_dir_all(&options.jobs).map_err(|e| ExecutorError::io(&options.jobs, e))?;
        let output = Command::new("squeue")
            .args(["-h", "-o", "%i", "--me"])
            .output()
            .map_err(|e| ExecutorError::spawn("squeue (is Slurm installed and on PATH?)", e))?;
        if !output.status.success() {
            return Err(ExecutorError::Refused(format!(
                "squeue failed (is the cluster reachable?): {}",
                String::from_utf8_lossy(&output.stderr).trim()
            )));
        }
        Ok(Slurm { options })
    }

    fn files(&self, tag: &str) -> FarmFiles {
        FarmFiles::new(&self.options.jobs, tag)
    }

    /// What the controller says of each job id: its state, or `PURGED` for an id it no longer
    /// knows; ids it could not be asked about (controller unreachable) are left out (`UNKNOWN`).
    fn queue_states(&self, ids: &[&str]) -> HashMap<String, String> {
        let mut states = HashMap::new();
        if ids.is_empty() {
            return states;
        }
        let run =
            |ids: &str| Command::new("squeue").args(["-h", "--states=all", "-o", "%i %T", "-j", ids]).output().ok();
        // A successful query that does not list an id means the controller has purged it.
        let mut record = |asked: &[&str], stdout: &[u8]| {
            states.extend(parse_queue_states(&String::from_utf8_lossy(stdout)));
            for id in asked {
                states.entry(id.to_string()).or_insert_with(|| PURGED.into());
            }
        };
        match run(&ids.join(",")) {
            Some(out) if out.status.success() => record(ids, &out.stdout),
            // An id the controller has purged makes the whole query fail: ask one by one.
            _ => {
                for id in ids {
                    match run(id) {
                        Some(out) if out.status.success() => record(&[id], &out.stdout),
                        Some(out) if String::from_utf8_lossy(&out.stderr).contains("Invalid job id") => {
                            record(&[id], b"")
                        }
                        _ => {} // controller unreachable: UNKNOWN
                    }
                }
            }
        }
        states
    }
}

/// Pseudo-states of [`Slurm::queue_states`].
const PURGED: &str = "PURGED";
const UNKNOWN: &str = "UNKNOWN";

impl Executor for Slurm {
    fn name(&self) -> &'static str {
        "slurm"
    }

    fn submit(&self, job: &Submission) -> Result<String, ExecutorError> {
        let files = self.files(&job.tag);
        files.write_script(&self.options.command, job, &[])?;
        let mut sbatch = Command::new("sbatch");
        sbatch
            .arg("--parsable")
            .arg(format!("--job-name={}", job.tag))
            .arg(format!("--output={}", files.stdout.display()))
            .arg(format!("--error={}", files.stderr.display()));
        if let Some(p) = &self.options.partition {
            sbatch.arg(format!("--partition={p}"));
        }
        if let Some(a) = &self.options.account {
            sbatch.arg(format!("--account={a}"));
        }
        if let Some(c) = self.options.cpus {
            sbatch.arg(format!("--cpus-per-task={c}"));
        }
        if let Some(m) = &self.options.memory {
            sbatch.arg(format!("--mem={m}"));
        }
        sbatch.args(&self.options.extra).arg(&files.script);
        let output = sbatch.output().map_err(|e| ExecutorError::spawn("sbatch", e))?;
        if !output.status.success() {
            let stderr = String::from_utf8_lossy(&output.stderr);
            return Err(ExecutorError::Refused(format!("sbatch refused the job: {}", stderr.trim())));
        }
        parse_submitted_id(&String::from_utf8_lossy(&output.stdout))
    }

    fn poll(&self, jobs: &[(&str, &Submission)]) -> Vec<Polled> {
        let outcomes: Vec<Option<Polled>> = jobs.iter().map(|(_, s)| self.files(&s.tag).outcome()).collect();
        let unknown: Vec<&str> =
            jobs.iter().zip(&outcomes).filter(|(_, o)| o.is_none()).map(|((id, _), _)| *id).collect();
        let states = self.queue_states(&unknown);
        jobs.iter()
            .zip(outcomes)
            .map(|((id, submission), outcome)| {
                if let Some(outcome) = outcome {
                    return outcome;
                }
                let files = self.files(&submission.tag);
                let state = states.get(*id).map(String::as_str).unwrap_or(UNKNOWN);
                match phase(state) {
                    Phase::Pending => Polled::Pending,
                    Phase::Running => Polled::Running,
                    // Finished: the exit record may have landed since we looked.
                    Phase::Ended => files.outcome().unwrap_or_else(|| {
                        let tail = files.stderr_tail();
                        if state == PURGED {
                            Polled::Failed(format!("Slurm job {id} is gone and left no exit record{tail}"))
                        } else {
                            Polled::Failed(format!("Slurm job {id} ended {state} without finishing the ingest{tail}"))
                        }
                    }),
                }
            })
            .collect()
    }

    fn find(&self, tag: &str) -> Option<String> {
        let output = Command::new("squeue").args(["-h", "--states=all", "-o", "%i", "--name", tag]).output().ok()?;
        newest_job_id(&String::from_utf8_lossy(&output.stdout))
    }

    fn jobs_survive_restarts(&self) -> bool {
        true
    }
}

/// Where a Slurm job state puts a job, for the watcher.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Phase {
    /// Waiting to run.
    Pending,
    /// Running, or not known right now (the controller unreachable: ask again next tick).
    Running,
    /// No longer running: its exit record tells how it ended.
    Ended,
}

/// The phase of a state as `squeue -o %T` prints it (or [`PURGED`], [`UNKNOWN`]).
fn phase(state: &str) -> Phase {
    match state {
        "PENDING" | "CONFIGURING" | "REQUEUED" | "RESIZING" | "SUSPENDED" => Phase::Pending,
        "RUNNING" | "COMPLETING" | "STAGE_OUT" | "SIGNALING" | UNKNOWN => Phase::Running,
        _ => Phase::Ended,
    }
}

/// `squeue -h -o "%i %T"` output → (job id, state) pairs.
fn parse_queue_states(stdout: &str) -> Vec<(String, String)> {
    stdout
        .lines()
        .filter_map(|line| line.trim().split_once(' '))
        .map(|(id, state)| (id.to_string(), state.trim().to_string()))
        .collect()
}

/// The job id `sbatch --parsable` prints: `<id>` or `<id>;<cluster>`.
fn parse_submitted_id(stdout: &str) -> Result<String, ExecutorError> {
    let id = stdout.trim().split(';').next().unwrap_or("").to_string();
    if id.is_empty() || !id.chars().all(|c| c.is_ascii_digit() || c == '_') {
        return Err(ExecutorError::Refused(format!("sbatch printed no job id: {stdout:?}")));
    }
    Ok(id)
}

/// The newest (highest) job id in `squeue -h -o %i` output, if any.
fn newest_job_id(stdout: &str) -> Option<String> {
    stdout.lines().filter_map(|l| l.trim().parse::<u64>().ok()).max().map(|id| id.to_string())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn squeue_lines_become_id_state_pairs() {
        let out = "4711 RUNNING\n  4712 PENDING \n\ngarbage\n4713 COMPLETED\n";
        let pairs = parse_queue_states(out);
        let want = [("4711", "RUNNING"), ("4712", "PENDING"), ("4713", "COMPLETED")];
        assert_eq!(pairs, want.map(|(i, s)| (i.to_string(), s.to_string())));
    }

    #[test]
    fn states_map_to_phases() {
        for (state, want) in [
            ("PENDING", Phase::Pending),
            ("REQUEUED", Phase::Pending),
            ("RUNNING", Phase::Running),
            ("COMPLETING", Phase::Running),
            (UNKNOWN, Phase::Running),
            ("COMPLETED", Phase::Ended),
            ("CANCELLED", Phase::Ended),
            ("TIMEOUT", Phase::Ended),
            (PURGED, Phase::Ended),
        ] {
            assert_eq!(phase(state), want, "{state}");
        }
    }

    #[test]
    fn sbatch_ids_are_parsed_with_or_without_a_cluster() {
        assert_eq!(parse_submitted_id("4711\n").unwrap(), "4711");
        assert_eq!(parse_submitted_id("4711;cluster\n").unwrap(), "4711");
        assert_eq!(parse_submitted_id("12_3").unwrap(), "12_3");
        for bad in ["", "\n", "Submitted batch job 4711", ";cluster"] {
            assert!(parse_submitted_id(bad).is_err(), "{bad:?} accepted");
        }
    }

    #[test]
    fn the_newest_job_of_a_name_is_the_highest_id() {
        assert_eq!(newest_job_id("17\n230\n 99 \n").as_deref(), Some("230"));
        assert_eq!(newest_job_id("").as_deref(), None);
        assert_eq!(newest_job_id("JOBID\n").as_deref(), None);
    }
}
