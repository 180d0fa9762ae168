//! # symlight-watcher
//!
//! Files arriving on set storage → ready capture sets → jobs, exactly once per content, through
//! crashes. The watcher does not know what ingest does: the caller hands it a [`Job`] (the CLI's
//! solve + EXR + USD + previews), which keeps the crate graph acyclic and lets tests drive it.
//!
//! - **Discovery**: `notify` events (debounced with `notify-debouncer-full`), or `PollWatcher`
//!   where events do not arrive (NFS, SMB/CIFS, FUSE, 9p: detected from `/proc/mounts`, or
//!   forced with `--poll`), trigger a full rescan of the root; a rescan also runs at start and on
//!   every tick, so an overflowed or lost event costs at most a tick.
//! - **Readiness** ([`scan`]): the manifest parses and every frame it names exists with a size and
//!   modification time unchanged for the quiet period. The version of a set is a hash of the
//!   manifest and frame bytes.
//! - **Exactly once** ([`journal`]): an fsynced append-only journal records queued → running →
//!   done/failed per (set, hash). A job writes into a staging folder named by set and hash; the
//!   commit writes the hash into it, moves any previous version's folder to
//!   `OUT/.symlight/versions/<name>/<hash>/` (kept), renames staging to `OUT/<name>/`, and only
//!   then journals `done`. After a crash at any point, a restart finds `running` entries: one whose
//!   output folder already carries its hash is journaled done (no second run), any other is run
//!   again from a clean staging folder.
//! - **Executors** ([`executor`]): a job runs in a thread here ([`executor::Local`], the caller's
//!   [`Job`]), or as a farm job ([`slurm`], [`opencue`]) running `symlight ingest` into the same
//!   staging folder; the journal records each job's id and state, farm jobs are followed across
//!   watcher restarts (never submitted twice) and a failed or cancelled one is resubmitted with
//!   backoff up to a limit.
//! - **Failures** write `OUT/<name>/ERROR.txt` and are retried when the set changes (new hash).
//! - **Stop**: SIGINT/SIGTERM stop new work; local jobs in flight finish and commit, farm jobs keep
//!   running for the next start to follow.

pub mod executor;
pub mod journal;
pub mod opencue;
pub mod scan;
pub mod slurm;

use std::collections::{HashSet, VecDeque};
use std::fs;
use std::io::{IsTerminal, Write};
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{mpsc, Arc};
use std::thread;
use std::time::{Duration, Instant};

use executor::{Executor, JobState, Submission};

use journal::{Journal, Record, State};
use scan::{Found, Scanner};

/// What can go wrong running the watcher (a set's own failure is not an error: it is journaled).
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum Error {
    /// A file system operation on the output folder failed.
    #[error("{}: {source}", path.display())]
    Io {
        /// The file or folder.
        path: PathBuf,
        /// The operating system's error.
        source: std::io::Error,
    },
    /// Watching the root failed.
    #[error("watching {}: {message}", path.display())]
    Watch {
        /// The root.
        path: PathBuf,
        /// What notify said.
        message: String,
    },
}

impl Error {
    fn io(path: &Path, source: std::io::Error) -> Self {
        Error::Io { path: path.to_path_buf(), source }
    }
}

/// This crate's result type.
pub type Result<T, E = Error> = std::result::Result<T, E>;

/// The work done per ready set version, by the [`executor::Local`] executor.
pub trait Job: Send + Sync {
    /// Ingest `manifest`, writing every output into `staging` (an empty folder).
    fn run(&self, manifest: &Path, staging: &Path) -> Result<(), String>;
}

/// How to watch.
#[derive(Debug, Clone)]
pub struct Config {
    /// The set storage to watch.
    pub root: PathBuf,
    /// Where outputs, the journal and the status go.
    pub out: PathBuf,
    /// Poll every this often instead of using events (`None`: events, unless the filesystem is a
    /// network or FUSE one).
    pub poll: Option<Duration>,
    /// Jobs in flight at once (running locally, or submitted to the farm and not finished).
    pub jobs: usize,
    /// How long a set must be unchanged before it is ready.
    pub quiet: Duration,
    /// How long an incomplete set may stay unchanged before it is failed.
    pub give_up: Duration,
    /// Farm executors: how many times a failed or cancelled job is resubmitted before its set
    /// is failed. (A local ingest that fails is failed at once: it would fail again.)
    pub retries: u32,
    /// The wait before the first resubmission; it doubles for each further one.
    pub retry_backoff: Duration,
}

/// The file in an output folder that names the version it holds.
pub const HASH_FILE: &str = ".symlight-hash";

/// A flag that SIGINT and SIGTERM set, for [`watch`]'s `stop`.
pub fn stop_on_signals() -> Result<Arc<AtomicBool>> {
    let stop = Arc::new(AtomicBool::new(false));
    for signal in [signal_hook::consts::SIGINT, signal_hook::consts::SIGTERM] {
        signal_hook::flag::register(signal, stop.clone())
            .map_err(|e| Error::Watch { path: PathBuf::from("signals"), message: e.to_string() })?;
    }
    Ok(stop)
}

/// A set version waiting to be submitted.
struct Ready {
    name: String,
    hash: String,
    manifest: PathBuf,
    /// Not before (a retry's backoff).
    after: Option<Instant>,
}

/// A submitted job the watcher follows.
struct InFlight {
    hash: String,
    id: String,
    submission: Submission,
    /// The last state journaled.
    state: String,
}

/// Watch until `stop` is set. A local executor's jobs in flight finish and commit first; farm
/// jobs keep running and are picked up again by the next start.
pub fn watch(config: &Config, executor: Arc<dyn Executor>, stop: Arc<AtomicBool>) -> Result<()> {
    fs::create_dir_all(&config.out).map_err(|e| Error::io(&config.out, e))?;
    let mut journal = Journal::open(&config.out)?;
    let staging_root = config.out.join(".symlight").join("staging");
    recover(&mut journal, &config.out)?;
    clean_staging(&journal, &staging_root, executor.as_ref())?;

    let (events_tx, events) = mpsc::channel::<()>();
    let poll = config.poll.or_else(|| network_filesystem(&config.root).then_some(Duration::from_millis(500)));
    let _watcher = start_watching(&config.root, poll, events_tx)?;
    tracing::info!(root = %config.root.display(), out = %config.out.display(), executor = executor.name(),
        mode = if poll.is_some() { "poll" } else { "events" }, "watching");

    let mut scanner = Scanner::default();
    let mut queue: VecDeque<Ready> = VecDeque::new();
    let mut in_flight: Vec<InFlight> = Vec::new();
    // Every version queued, waiting to retry, or in flight.
    let mut active: HashSet<(String, String)> = HashSet::new();
    let tick = (config.quiet / 2).clamp(Duration::from_millis(20), Duration::from_millis(250));
    let interactive = std::io::stderr().is_terminal();
    let farm = executor.jobs_survive_restarts();
    loop {
        let stopping = stop.load(Ordering::SeqCst);
        if !stopping {
            for manifest in Scanner::manifests(&config.root, &config.out) {
                match scanner.check(&config.root, &manifest, config.quiet, config.give_up) {
                    Found::Waiting => {}
                    Found::Ready { name, hash, manifest } => {
                        let key = (name.clone(), hash.clone());
                        if active.contains(&key) {
                            continue;
                        }
                        let entry = journal.get(&name, &hash).cloned();
                        match entry.as_ref().map(|e| e.state) {
                            Some(State::Done | State::Failed) => {}
                            // Submitted to the farm by an earlier run of the watcher: follow it.
                            Some(State::Running) if farm => {
                                let entry = entry.expect("an entry");
                                let id =
                                    entry.job.as_deref().and_then(|j| j.strip_prefix(&format!("{}:", executor.name())));
                                if let Some(id) = id {
                                    tracing::info!(set = %name, job = %id, "following a job submitted before a restart");
                                    let submission = submission(&staging_root, &name, &hash, &manifest, entry.attempts);
                                    let state = entry.job_state.clone().unwrap_or_default();
                                    in_flight.push(InFlight { hash, id: id.to_string(), submission, state });
                                } else {
                                    queue.push_back(Ready { name, hash, manifest, after: None });
                                }
                                active.insert(key);
                            }
                            _ => {
                                journal.record(Record::new(&name, &hash, State::Queued))?;
                                active.insert(key);
                                queue.push_back(Ready { name, hash, manifest, after: None });
                            }
                        }
                    }
                    Found::Bad { name, hash, reason } => {
                        let known = journal.get(&name, &hash).map(|e| e.state);
                        if !matches!(known, Some(State::Failed | State::Done))
                            && !active.contains(&(name.clone(), hash.clone()))
                        {
                            fail(&mut journal, &config.out, &name, &hash, &reason)?;
                        }
                    }
                }
            }
        }
        // Submit within the job limit (backpressure: the rest waits in the queue).
        let now = Instant::now();
        while !stopping && in_flight.len() < config.jobs {
            let Some(at) = queue.iter().position(|r| r.after.is_none_or(|t| t <= now)) else { break };
            let ready = queue.remove(at).expect("a queued set");
            let attempt = journal.get(&ready.name, &ready.hash).map_or(0, |e| e.attempts) + 1;
            let job = submission(&staging_root, &ready.name, &ready.hash, &ready.manifest, attempt);
            // A job submitted under this tag just before a crash is followed, not submitted twice.
            let found = if farm { executor.find(&job.tag) } else { None };
            let submitted = match found {
                Some(id) => Ok(id),
                None => prepare_staging(&job.staging).and_then(|()| executor.submit(&job)),
            };
            match submitted {
                Ok(id) => {
                    journal.record(Record {
                        job: Some(format!("{}:{id}", executor.name())),
                        job_state: Some("submitted".into()),
                        ..Record::new(&ready.name, &ready.hash, State::Running)
                    })?;
                    tracing::info!(set = %ready.name, hash = %ready.hash, job = %id, executor = executor.name(), "submitted");
                    in_flight.push(InFlight { hash: ready.hash, id, submission: job, state: "submitted".into() });
                }
                Err(reason) => {
                    let reason = format!("could not submit the job: {reason}");
                    retry_or_fail(config, &mut journal, &mut queue, &mut active, farm, ready, attempt, reason)?;
                }
            }
        }
        // Follow the jobs in flight.
        if !in_flight.is_empty() {
            let ids: Vec<(&str, &Submission)> = in_flight.iter().map(|j| (j.id.as_str(), &j.submission)).collect();
            let states = executor.poll(&ids);
            let mut still = Vec::new();
            for (job, state) in in_flight.drain(..).zip(states) {
                let name = job.submission.name.clone();
                match state {
                    JobState::Pending | JobState::Running => {
                        let mut job = job;
                        if job.state != state.label() {
                            journal.record(Record {
                                job: Some(format!("{}:{}", executor.name(), job.id)),
                                job_state: Some(state.label().into()),
                                ..Record::new(&name, &job.hash, State::Running)
                            })?;
                            job.state = state.label().into();
                        }
                        still.push(job);
                    }
                    JobState::Succeeded => {
                        active.remove(&(name.clone(), job.hash.clone()));
                        match commit(&job.submission.staging, &config.out, &name, &job.hash) {
                            Ok(()) => {
                                tracing::info!(set = %name, hash = %job.hash, "ingested");
                                journal.record(Record {
                                    job_state: Some("succeeded".into()),
                                    ..Record::new(&name, &job.hash, State::Done)
                                })?;
                            }
                            Err(reason) => fail(&mut journal, &config.out, &name, &job.hash, &reason)?,
                        }
                    }
                    JobState::Failed(reason) => {
                        let attempt = journal.get(&name, &job.hash).map_or(1, |e| e.attempts);
                        let ready = Ready { name, hash: job.hash, manifest: job.submission.manifest, after: None };
                        retry_or_fail(config, &mut journal, &mut queue, &mut active, farm, ready, attempt, reason)?;
                    }
                }
            }
            in_flight = still;
        }
        // Farm jobs outlive the watcher: stop at once. Local ones finish and commit first.
        if stopping && (farm || in_flight.is_empty()) {
            break;
        }
        match events.recv_timeout(tick) {
            Ok(()) | Err(mpsc::RecvTimeoutError::Timeout) => {}
            Err(mpsc::RecvTimeoutError::Disconnected) => thread::sleep(tick),
        }
        while events.try_recv().is_ok() {}
        if interactive {
            let count = |s: State| journal.entries().filter(|e| e.state == s).count();
            eprint!(
                "\r{} done, {} in flight, {} queued, {} failed   ",
                count(State::Done),
                in_flight.len(),
                queue.len(),
                count(State::Failed)
            );
            let _ = std::io::stderr().flush();
        }
    }
    if interactive {
        eprintln!();
    }
    tracing::info!(in_flight = in_flight.len(), "stopped");
    Ok(())
}

/// The job for attempt `attempt` of a set version: its tag and staging folder.
fn submission(staging_root: &Path, name: &str, hash: &str, manifest: &Path, attempt: u32) -> Submission {
    let tag: String = format!("symlight-{name}-{hash}-{attempt}")
        .chars()
        .map(|c| if c.is_ascii_alphanumeric() || "._-".contains(c) { c } else { '_' })
        .collect();
    Submission {
        tag,
        name: name.to_string(),
        manifest: manifest.to_path_buf(),
        staging: staging_root.join(format!("{name}-{hash}")).join(name),
    }
}

/// An empty staging folder (its parent is the `--out` of a farm job's `symlight ingest`).
fn prepare_staging(staging: &Path) -> Result<(), String> {
    let parent = staging.parent().expect("staging has a parent");
    let _ = fs::remove_dir_all(parent);
    fs::create_dir_all(staging).map_err(|e| format!("{}: {e}", staging.display()))
}

/// After a failed job: resubmit after a backoff if the executor is a farm and attempts remain,
/// else fail the set with the job's reason.
#[allow(clippy::too_many_arguments)]
fn retry_or_fail(
    config: &Config,
    journal: &mut Journal,
    queue: &mut VecDeque<Ready>,
    active: &mut HashSet<(String, String)>,
    farm: bool,
    mut ready: Ready,
    attempt: u32,
    reason: String,
) -> Result<()> {
    if farm && attempt <= config.retries {
        let wait = config.retry_backoff * 2u32.saturating_pow(attempt.saturating_sub(1)).min(1 << 10);
        tracing::warn!(set = %ready.name, attempt, retry_in = ?wait, reason = %reason, "job failed; retrying");
        journal.record(Record {
            error: Some(reason),
            job_state: Some("retrying".into()),
            ..Record::new(&ready.name, &ready.hash, State::Queued)
        })?;
        ready.after = Some(Instant::now() + wait);
        queue.push_back(ready);
        return Ok(());
    }
    active.remove(&(ready.name.clone(), ready.hash.clone()));
    let reason = if farm { format!("{reason}\n(failed {attempt} time(s); no retries left)") } else { reason };
    fail(journal, &config.out, &ready.name, &ready.hash, &reason)
}

fn fail(journal: &mut Journal, out: &Path, name: &str, hash: &str, reason: &str) -> Result<()> {
    tracing::warn!(set = %name, reason = %reason, "set failed");
    let dir = out.join(name);
    fs::create_dir_all(&dir).map_err(|e| Error::io(&dir, e))?;
    let error_file = dir.join("ERROR.txt");
    symlight_core::io::write_atomically(&error_file, |f| {
        writeln!(f, "{name} (version {hash}) failed:\n{reason}")
            .map_err(|e| symlight_core::Error::Invalid(e.to_string()))
    })
    .map_err(|e| Error::io(&error_file, std::io::Error::other(e.to_string())))?;
    journal.record(Record { error: Some(reason.into()), ..Record::new(name, hash, State::Failed) })
}

/// Move a finished job's outputs (`staging`) into place as `OUT/<name>/`, keeping any previous
/// version under `OUT/.symlight/versions/<name>/<hash>/`. The hash file is written first, so a
/// crash after the rename is recognised as committed.
fn commit(staging: &Path, out: &Path, name: &str, hash: &str) -> Result<(), String> {
    if !staging.is_dir() {
        return Err(format!("the job reported success but left no outputs in {}", staging.display()));
    }
    let hash_file = staging.join(HASH_FILE);
    fs::write(&hash_file, hash).map_err(|e| format!("{}: {e}", hash_file.display()))?;
    sync_dir(staging);
    let target = out.join(name);
    if target.exists() {
        let versions = out.join(".symlight").join("versions").join(name);
        fs::create_dir_all(&versions).map_err(|e| format!("{}: {e}", versions.display()))?;
        let old = fs::read_to_string(target.join(HASH_FILE)).unwrap_or_else(|_| "unversioned".into());
        let kept = versions.join(old.trim());
        let _ = fs::remove_dir_all(&kept);
        fs::rename(&target, &kept).map_err(|e| format!("{}: {e}", target.display()))?;
    }
    fs::rename(staging, &target).map_err(|e| format!("{}: {e}", target.display()))?;
    sync_dir(out);
    if let Some(parent) = staging.parent() {
        let _ = fs::remove_dir_all(parent);
    }
    Ok(())
}

fn sync_dir(dir: &Path) {
    if let Ok(d) = fs::File::open(dir) {
        let _ = d.sync_all();
    }
}

/// After a crash: a version journaled running whose output folder carries its hash committed
/// before the crash; journal it done. Anything else runs again (or, on a farm, is followed).
fn recover(journal: &mut Journal, out: &Path) -> Result<()> {
    let interrupted: Vec<(String, String)> = journal
        .entries()
        .filter(|e| matches!(e.state, State::Running | State::Queued))
        .map(|e| (e.name.clone(), e.hash.clone()))
        .collect();
    for (name, hash) in interrupted {
        let committed = fs::read_to_string(out.join(&name).join(HASH_FILE)).is_ok_and(|h| h.trim() == hash);
        if committed {
            tracing::info!(set = %name, hash = %hash, "committed before a crash");
            journal.record(Record::new(&name, &hash, State::Done))?;
        }
    }
    Ok(())
}

/// Remove staging folders left by an earlier run, except those of farm jobs still to follow.
fn clean_staging(journal: &Journal, staging_root: &Path, executor: &dyn Executor) -> Result<()> {
    fs::create_dir_all(staging_root).map_err(|e| Error::io(staging_root, e))?;
    let keep: HashSet<String> = journal
        .entries()
        .filter(|e| executor.jobs_survive_restarts() && e.state == State::Running)
        .map(|e| format!("{}-{}", e.name, e.hash))
        .collect();
    for entry in fs::read_dir(staging_root).map_err(|e| Error::io(staging_root, e))?.flatten() {
        if !keep.contains(entry.file_name().to_string_lossy().as_ref()) {
            let _ = fs::remove_dir_all(entry.path());
        }
    }
    Ok(())
}

/// Network and FUSE filesystems deliver no inotify events for changes made elsewhere.
fn network_filesystem(root: &Path) -> bool {
    let Ok(root) = root.canonicalize() else { return false };
    let Ok(mounts) = fs::read_to_string("/proc/mounts") else { return false };
    let mut best: Option<(usize, String)> = None;
    for line in mounts.lines() {
        let parts: Vec<&str> = line.split_whitespace().collect();
        if parts.len() < 3 || !root.starts_with(parts[1]) {
            continue;
        }
        if best.as_ref().is_none_or(|(len, _)| parts[1].len() > *len) {
            best = Some((parts[1].len(), parts[2].to_string()));
        }
    }
    best.is_some_and(|(_, fs)| {
        matches!(fs.as_str(), "nfs" | "nfs4" | "cifs" | "smb3" | "smbfs" | "9p" | "sshfs") || fs.starts_with("fuse")
    })
}

/// Keeps the notify watcher alive.
#[allow(dead_code)]
enum Watching {
    Events(notify_debouncer_full::Debouncer<notify::RecommendedWatcher, notify_debouncer_full::RecommendedCache>),
    Poll(notify::PollWatcher),
}

fn start_watching(root: &Path, poll: Option<Duration>, tx: mpsc::Sender<()>) -> Result<Watching> {
    use notify::Watcher;
    let watch_error = |e: notify::Error| Error::Watch { path: root.to_path_buf(), message: e.to_string() };
    match poll {
        Some(interval) => {
            let config = notify::Config::default().with_poll_interval(interval);
            let mut watcher = notify::PollWatcher::new(
                move |_res| {
                    let _ = tx.send(());
                },
                config,
            )
            .map_err(watch_error)?;
            watcher.watch(root, notify::RecursiveMode::Recursive).map_err(watch_error)?;
            Ok(Watching::Poll(watcher))
        }
        None => {
            let mut debouncer = notify_debouncer_full::new_debouncer(Duration::from_millis(200), None, move |_res| {
                let _ = tx.send(());
            })
            .map_err(watch_error)?;
            debouncer.watch(root, notify::RecursiveMode::Recursive).map_err(watch_error)?;
            Ok(Watching::Events(debouncer))
        }
    }
}
