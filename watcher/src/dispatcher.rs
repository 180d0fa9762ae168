//! The dispatcher: the watcher's state machine, one explicit step at a time.
//!
//! Each tick runs [`Dispatcher::scan`] (find manifests; decide each version's readiness against
//! the journal: new → queued, a farm job from before a restart → followed, bad → failed),
//! [`Dispatcher::submit`] (queued → running, within the job limit), and [`Dispatcher::follow`]
//! (poll the executor; succeeded → committed and done, failed → retried or failed). Every
//! transition is journaled before it is acted on, so a crash between any two steps resumes.

use std::collections::{HashSet, VecDeque};
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::time::Instant;

use crate::executor::{Executor, Polled, Submission};
use crate::journal::{Entry, JobId, JobState, Journal, Record, State};
use crate::outputs::{clean_staging, commit, fail, prepare_staging, recover, submission, supersede, SETS_TARGET};
use crate::scan::{Found, Scanner};
use crate::{Config, Progress, Result};

/// A set version waiting to be submitted.
struct Ready {
    name: String,
    hash: String,
    manifest: PathBuf,
    /// The looks file it is ingested with.
    looks: Option<PathBuf>,
    /// Not before (a retry's backoff).
    after: Option<Instant>,
}

/// A submitted job the watcher follows.
struct InFlight {
    hash: String,
    id: String,
    submission: Submission,
    /// The last state journaled.
    state: Option<JobState>,
}

/// The watcher's state between ticks.
pub(crate) struct Dispatcher<'a> {
    config: &'a Config,
    executor: Arc<dyn Executor>,
    journal: Journal,
    scanner: Scanner,
    queue: VecDeque<Ready>,
    in_flight: Vec<InFlight>,
    /// Every version queued, waiting to retry, or in flight.
    active: HashSet<(String, String)>,
    staging_root: PathBuf,
    /// Whether jobs outlive the watcher (a farm executor).
    farm: bool,
}

impl<'a> Dispatcher<'a> {
    /// Open the output folder's journal, resolve what a crash left, and clean old staging.
    pub(crate) fn open(config: &'a Config, executor: Arc<dyn Executor>) -> Result<Self> {
        let mut journal = Journal::open(&config.out)?;
        let staging_root = config.out.join(".symlight").join("staging");
        recover(&mut journal, &config.out)?;
        clean_staging(&journal, &staging_root, executor.as_ref())?;
        let farm = executor.jobs_survive_restarts();
        let change_times = crate::discovery::change_times_device(&config.root);
        tracing::info!(trusted = change_times.is_some(), "files' own change times count towards --settle");
        Ok(Dispatcher {
            config,
            executor,
            journal,
            scanner: Scanner::new(change_times),
            queue: VecDeque::new(),
            in_flight: Vec::new(),
            active: HashSet::new(),
            staging_root,
            farm,
        })
    }

    /// Whether jobs still run here (a farm's jobs run elsewhere and outlive the watcher).
    pub(crate) fn has_local_work(&self) -> bool {
        !self.farm && !self.in_flight.is_empty()
    }

    /// Jobs submitted and not finished.
    pub(crate) fn in_flight(&self) -> usize {
        self.in_flight.len()
    }

    /// The counts a progress display shows.
    pub(crate) fn progress(&self) -> Progress {
        let count = |s: State| self.journal.entries().filter(|e| e.state == s).count();
        Progress {
            done: count(State::Done),
            in_flight: self.in_flight.len(),
            queued: self.queue.len(),
            failed: count(State::Failed),
        }
    }

    /// Scan the root and decide each manifest's version.
    pub(crate) fn scan(&mut self) -> Result<()> {
        let config = self.config;
        for manifest in Scanner::manifests(&config.root, &config.out) {
            let journal = &self.journal;
            let journaled = |name: &str| journal.entries().filter(|e| e.name == name).map(|e| e.hash.clone()).collect();
            let found = self.scanner.check(&config.root, &manifest, (config.quiet, config.give_up), &journaled);
            self.decide(found)?;
        }
        Ok(())
    }

    /// A scanned version: queue it if new, follow it if a farm job from before a restart runs
    /// it, fail it if it cannot be ingested.
    fn decide(&mut self, found: Found) -> Result<()> {
        match found {
            Found::Waiting => Ok(()),
            Found::Ready { name, hash, manifest, looks } => {
                let key = (name.clone(), hash.clone());
                if self.active.contains(&key) {
                    return Ok(());
                }
                let looks = looks.or_else(|| self.config.looks.clone());
                match self.journal.get(&name, &hash).cloned() {
                    Some(Entry { state: State::Done | State::Failed | State::Superseded, .. }) => {}
                    Some(entry) if entry.state == State::Running && self.farm => {
                        self.follow_earlier(Ready { name, hash, manifest, looks, after: None }, &entry);
                        self.active.insert(key);
                    }
                    _ => {
                        if let Some(owner) = self.owner_elsewhere(&name, &manifest) {
                            let reason = collision(&name, &owner, &manifest);
                            return fail(&mut self.journal, &self.config.out, (&name, &hash, &manifest), &reason);
                        }
                        self.journal.record(Record::new(&name, &hash, State::Queued).from_source(&manifest))?;
                        self.active.insert(key);
                        self.queue.push_back(Ready { name, hash, manifest, looks, after: None });
                    }
                }
                Ok(())
            }
            Found::Bad { name, hash, reason, manifest } => {
                let known = self.journal.get(&name, &hash).map(|e| e.state);
                let settled = matches!(known, Some(State::Failed | State::Done | State::Superseded));
                if settled || self.active.contains(&(name.clone(), hash.clone())) {
                    return Ok(());
                }
                fail(&mut self.journal, &self.config.out, (&name, &hash, &manifest), &reason)
            }
        }
    }

    /// The manifest of another folder that already owns `name`: a version of it is done, queued
    /// or running, and that manifest still exists (a set moved away frees its name).
    fn owner_elsewhere(&self, name: &str, manifest: &Path) -> Option<PathBuf> {
        let folder = manifest.parent();
        self.journal
            .entries()
            .filter(|e| e.name == name && matches!(e.state, State::Done | State::Queued | State::Running))
            .filter_map(|e| e.source.clone())
            .find(|source| source.parent() != folder && source.exists())
    }

    /// A version an earlier run of the watcher submitted to the farm: follow its job (or, if
    /// the journal names no job of this executor, queue it again).
    fn follow_earlier(&mut self, ready: Ready, entry: &Entry) {
        let job = entry.job.as_ref().filter(|j| j.executor == self.executor.name());
        let Some(job) = job else {
            self.queue.push_back(ready);
            return;
        };
        tracing::info!(set = %ready.name, job = %job.id, "following a job submitted before a restart");
        let submission = submission(
            &self.staging_root,
            &ready.name,
            &ready.hash,
            &ready.manifest,
            ready.looks.as_deref(),
            entry.attempts,
        );
        self.in_flight.push(InFlight { hash: ready.hash, id: job.id.clone(), submission, state: entry.job_state });
    }

    /// Submit queued versions whose backoff has passed, within the job limit (backpressure: the
    /// rest waits in the queue).
    pub(crate) fn submit(&mut self) -> Result<()> {
        let now = Instant::now();
        while self.in_flight.len() < self.config.jobs {
            let Some(at) = self.queue.iter().position(|r| r.after.is_none_or(|t| t <= now)) else { break };
            let ready = self.queue.remove(at).expect("a queued set");
            self.submit_one(ready)?;
        }
        Ok(())
    }

    fn submit_one(&mut self, ready: Ready) -> Result<()> {
        let attempt = self.journal.get(&ready.name, &ready.hash).map_or(0, |e| e.attempts) + 1;
        let job =
            submission(&self.staging_root, &ready.name, &ready.hash, &ready.manifest, ready.looks.as_deref(), attempt);
        // A job submitted under this tag just before a crash is followed, not submitted twice.
        let found = if self.farm { self.executor.find(&job.tag) } else { None };
        let submitted = match found {
            Some(id) => Ok(id),
            None => prepare_staging(&job.staging).and_then(|()| self.executor.submit(&job)),
        };
        match submitted {
            Ok(id) => {
                self.journal.record(Record {
                    job: Some(JobId::new(self.executor.name(), &id)),
                    job_state: Some(JobState::Submitted),
                    ..Record::new(&ready.name, &ready.hash, State::Running).from_source(&ready.manifest)
                })?;
                tracing::info!(set = %ready.name, hash = %ready.hash, job = %id, executor = self.executor.name(), "submitted");
                let state = Some(JobState::Submitted);
                self.in_flight.push(InFlight { hash: ready.hash, id, submission: job, state });
                Ok(())
            }
            Err(reason) => self.retry_or_fail(ready, attempt, format!("could not submit the job: {reason}")),
        }
    }

    /// Poll the jobs in flight and act on what finished.
    pub(crate) fn follow(&mut self) -> Result<()> {
        if self.in_flight.is_empty() {
            return Ok(());
        }
        let polled = {
            let ids: Vec<(&str, &Submission)> = self.in_flight.iter().map(|j| (j.id.as_str(), &j.submission)).collect();
            self.executor.poll(&ids)
        };
        let jobs = std::mem::take(&mut self.in_flight);
        for (job, state) in jobs.into_iter().zip(polled) {
            match state {
                Polled::Pending => self.still_running(job, JobState::Pending)?,
                Polled::Running => self.still_running(job, JobState::Running)?,
                Polled::Succeeded => self.commit_job(job)?,
                Polled::Failed(reason) => {
                    let name = job.submission.name;
                    let attempt = self.journal.get(&name, &job.hash).map_or(1, |e| e.attempts);
                    let (manifest, looks) = (job.submission.manifest, job.submission.looks);
                    let ready = Ready { name, hash: job.hash, manifest, looks, after: None };
                    self.retry_or_fail(ready, attempt, reason)?;
                }
            }
        }
        Ok(())
    }

    /// A job still pending or running: journal a change of state, keep following it.
    fn still_running(&mut self, mut job: InFlight, state: JobState) -> Result<()> {
        if job.state != Some(state) {
            self.journal.record(Record {
                job: Some(JobId::new(self.executor.name(), &job.id)),
                job_state: Some(state),
                ..Record::new(&job.submission.name, &job.hash, State::Running)
            })?;
            job.state = Some(state);
        }
        self.in_flight.push(job);
        Ok(())
    }

    /// A job that succeeded: move its outputs into place, then journal it done.
    fn commit_job(&mut self, job: InFlight) -> Result<()> {
        let name = job.submission.name.clone();
        self.active.remove(&(name.clone(), job.hash.clone()));
        let source = job.submission.manifest.as_path();
        match commit(&job.submission.staging, &self.config.out, &name, &job.hash) {
            Ok(()) => {
                self.journal.record(Record {
                    job_state: Some(JobState::Succeeded),
                    ..Record::new(&name, &job.hash, State::Done).from_source(source)
                })?;
                let seconds = self.journal.get(&name, &job.hash).and_then(|e| e.duration_s).unwrap_or(0.0);
                tracing::info!(target: SETS_TARGET, set = %name, hash = %job.hash, source = %source.display(),
                    seconds, "ingested");
                supersede(&mut self.journal, &self.config.out, &name, source)
            }
            Err(reason) => fail(&mut self.journal, &self.config.out, (&name, &job.hash, source), &reason.to_string()),
        }
    }

    /// After a failed job: resubmit after a backoff if the executor is a farm and attempts
    /// remain, else fail the set with the job's reason.
    fn retry_or_fail(&mut self, mut ready: Ready, attempt: u32, reason: String) -> Result<()> {
        let config = self.config;
        if self.farm && attempt <= config.retries {
            let wait = config.retry_backoff * 2u32.saturating_pow(attempt.saturating_sub(1)).min(1 << 10);
            tracing::warn!(set = %ready.name, attempt, retry_in = ?wait, reason = %reason, "job failed; retrying");
            self.journal.record(Record {
                error: Some(reason),
                job_state: Some(JobState::Retrying),
                ..Record::new(&ready.name, &ready.hash, State::Queued).from_source(&ready.manifest)
            })?;
            ready.after = Some(Instant::now() + wait);
            self.queue.push_back(ready);
            return Ok(());
        }
        self.active.remove(&(ready.name.clone(), ready.hash.clone()));
        let reason = if self.farm { format!("{reason}\n(failed {attempt} time(s); no retries left)") } else { reason };
        fail(&mut self.journal, &config.out, (&ready.name, &ready.hash, &ready.manifest), &reason)
    }
}

/// Why a set naming a capture another folder owns is refused.
fn collision(name: &str, owner: &Path, manifest: &Path) -> String {
    let folder = |m: &Path| m.parent().map_or_else(|| m.display().to_string(), |d| d.display().to_string());
    format!(
        "the name {name:?} (in {}) is already ingested from {}: a set's name belongs to one folder, \
         and a new version of it must come from there. Give this set its own \"name\", or remove \
         {} from the watched folder first.",
        manifest.display(),
        folder(owner),
        folder(owner)
    )
}
