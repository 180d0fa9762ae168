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
//! - **Failures** write `OUT/<name>/ERROR.txt` and are retried when the set changes (new hash).
//! - **Stop**: SIGINT/SIGTERM stop new work; jobs in flight finish and commit.

pub mod journal;
pub mod scan;

use std::collections::{HashSet, VecDeque};
use std::fs;
use std::io::{IsTerminal, Write};
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{mpsc, Arc};
use std::thread;
use std::time::Duration;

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

/// The work done per ready set version.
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
    /// Concurrent jobs.
    pub jobs: usize,
    /// How long a set must be unchanged before it is ready.
    pub quiet: Duration,
    /// How long an incomplete set may stay unchanged before it is failed.
    pub give_up: Duration,
}

/// The file in an output folder that names the version it holds.
pub const HASH_FILE: &str = ".symlight-hash";

struct Done {
    name: String,
    hash: String,
    error: Option<String>,
}

/// A flag that SIGINT and SIGTERM set, for [`watch`]'s `stop`.
pub fn stop_on_signals() -> Result<Arc<AtomicBool>> {
    let stop = Arc::new(AtomicBool::new(false));
    for signal in [signal_hook::consts::SIGINT, signal_hook::consts::SIGTERM] {
        signal_hook::flag::register(signal, stop.clone())
            .map_err(|e| Error::Watch { path: PathBuf::from("signals"), message: e.to_string() })?;
    }
    Ok(stop)
}

/// Watch until `stop` is set; returns when in-flight work has committed.
pub fn watch(config: &Config, job: Arc<dyn Job>, stop: Arc<AtomicBool>) -> Result<()> {
    fs::create_dir_all(&config.out).map_err(|e| Error::io(&config.out, e))?;
    let mut journal = Journal::open(&config.out)?;
    let staging_root = config.out.join(".symlight").join("staging");
    let _ = fs::remove_dir_all(&staging_root);
    fs::create_dir_all(&staging_root).map_err(|e| Error::io(&staging_root, e))?;
    recover(&mut journal, &config.out)?;

    let (events_tx, events) = mpsc::channel::<()>();
    let poll = config.poll.or_else(|| network_filesystem(&config.root).then_some(Duration::from_millis(500)));
    let _watcher = start_watching(&config.root, poll, events_tx)?;
    tracing::info!(root = %config.root.display(), out = %config.out.display(), mode = if poll.is_some() { "poll" } else { "events" }, "watching");

    let (done_tx, done_rx) = mpsc::channel::<Done>();
    let mut scanner = Scanner::default();
    let mut queue: VecDeque<(String, String, PathBuf)> = VecDeque::new();
    let mut active: HashSet<(String, String)> = HashSet::new();
    let tick = (config.quiet / 2).clamp(Duration::from_millis(20), Duration::from_millis(250));
    let interactive = std::io::stderr().is_terminal();
    loop {
        let stopping = stop.load(Ordering::SeqCst);
        if !stopping {
            for manifest in Scanner::manifests(&config.root, &config.out) {
                match scanner.check(&config.root, &manifest, config.quiet, config.give_up) {
                    Found::Waiting => {}
                    Found::Ready { name, hash, manifest } => {
                        let key = (name.clone(), hash.clone());
                        let known = journal.get(&name, &hash).map(|e| e.state);
                        if !active.contains(&key) && !matches!(known, Some(State::Done | State::Failed)) {
                            journal.record(Record {
                                name: name.clone(),
                                hash: hash.clone(),
                                state: State::Queued,
                                error: None,
                            })?;
                            active.insert(key);
                            queue.push_back((name, hash, manifest));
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
        // Dispatch within the job limit (backpressure: the rest waits in the queue).
        let running = active.len() - queue.len();
        for _ in running..config.jobs {
            if stopping {
                break;
            }
            let Some((name, hash, manifest)) = queue.pop_front() else { break };
            journal.record(Record { name: name.clone(), hash: hash.clone(), state: State::Running, error: None })?;
            let (job, done_tx, out, staging) =
                (job.clone(), done_tx.clone(), config.out.clone(), staging_root.join(format!("{name}-{hash}")));
            thread::spawn(move || {
                let error = run_and_commit(job.as_ref(), &manifest, &staging, &out, &name, &hash).err();
                let _ = done_tx.send(Done { name, hash, error });
            });
        }
        let in_flight = active.len() - queue.len();
        if stopping && in_flight == 0 {
            break;
        }
        // Wait for a result, an event or the tick.
        match done_rx.recv_timeout(tick) {
            Ok(done) => finish(&mut journal, &config.out, &mut active, done)?,
            Err(mpsc::RecvTimeoutError::Timeout) => {}
            Err(mpsc::RecvTimeoutError::Disconnected) => unreachable!("the loop holds a sender"),
        }
        while let Ok(done) = done_rx.try_recv() {
            finish(&mut journal, &config.out, &mut active, done)?;
        }
        while events.try_recv().is_ok() {}
        if interactive {
            let count = |s: State| journal.entries().filter(|e| e.state == s).count();
            eprint!(
                "\r{} done, {} running, {} queued, {} failed   ",
                count(State::Done),
                count(State::Running),
                queue.len(),
                count(State::Failed)
            );
            let _ = std::io::stderr().flush();
        }
    }
    if interactive {
        eprintln!();
    }
    tracing::info!("stopped");
    Ok(())
}

fn finish(journal: &mut Journal, out: &Path, active: &mut HashSet<(String, String)>, done: Done) -> Result<()> {
    active.remove(&(done.name.clone(), done.hash.clone()));
    match done.error {
        None => {
            tracing::info!(set = %done.name, hash = %done.hash, "ingested");
            journal.record(Record { name: done.name, hash: done.hash, state: State::Done, error: None })
        }
        Some(reason) => fail(journal, out, &done.name, &done.hash, &reason),
    }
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
    journal.record(Record { name: name.into(), hash: hash.into(), state: State::Failed, error: Some(reason.into()) })
}

/// Run a job in a clean staging folder and move its outputs into place.
fn run_and_commit(
    job: &dyn Job,
    manifest: &Path,
    staging: &Path,
    out: &Path,
    name: &str,
    hash: &str,
) -> Result<(), String> {
    let _ = fs::remove_dir_all(staging);
    fs::create_dir_all(staging).map_err(|e| format!("{}: {e}", staging.display()))?;
    job.run(manifest, staging)?;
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
    Ok(())
}

fn sync_dir(dir: &Path) {
    if let Ok(d) = fs::File::open(dir) {
        let _ = d.sync_all();
    }
}

/// After a crash: a version journaled running whose output folder carries its hash committed
/// before the crash; journal it done. Anything else runs again.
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
            journal.record(Record { name, hash, state: State::Done, error: None })?;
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
