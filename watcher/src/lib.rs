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
//!   modification time unchanged for the quiet period (on a local filesystem, counted from the
//!   files' own change times, so a set moved in whole is ready at once). The version of a set is
//!   a hash of the manifest and frame bytes.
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
//!
//! The loop itself is [`watch`]: each tick runs the dispatcher's steps (scan and decide,
//! submit, follow and commit) and reports [`Progress`] to the caller, which renders it.

pub mod clock;
mod discovery;
mod dispatcher;
pub mod executor;
pub mod journal;
pub mod opencue;
mod outputs;
pub mod presence;
pub mod scan;
pub mod slurm;

use std::fs;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{mpsc, Arc};
use std::thread;
use std::time::Duration;

use discovery::{network_filesystem, start_watching};
use dispatcher::Dispatcher;
use executor::Executor;
pub use outputs::SETS_TARGET;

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
    /// A job reported success but left nothing in its staging folder.
    #[error("the job reported success but left no outputs in {}", staging.display())]
    NoOutputs {
        /// The staging folder.
        staging: PathBuf,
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
    pub(crate) fn io(path: &Path, source: std::io::Error) -> Self {
        Error::Io { path: path.to_path_buf(), source }
    }
}

/// This crate's result type.
pub type Result<T, E = Error> = std::result::Result<T, E>;

/// The work done per ready set version, by the [`executor::Local`] executor.
pub trait Job: Send + Sync {
    /// Ingest `job.manifest` (with `job.looks`), writing every output into `job.staging` (an
    /// empty folder). The error and its causes become the set's failure
    /// ([`executor::error_chain`]).
    fn run(&self, job: &executor::Submission) -> Result<(), Box<dyn std::error::Error + Send + Sync>>;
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
    /// The looks file for sets that hold none of their own ([`scan::LOOKS_FILE`]).
    pub looks: Option<PathBuf>,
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

/// What a progress display shows, after every tick of [`watch`].
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct Progress {
    /// Set versions ingested.
    pub done: usize,
    /// Jobs submitted and not finished.
    pub in_flight: usize,
    /// Versions waiting for a job slot (or a retry's backoff).
    pub queued: usize,
    /// Versions that failed.
    pub failed: usize,
}

/// Watch until `stop` is set, calling `progress` after every tick. A local executor's jobs in
/// flight finish and commit first; farm jobs keep running and are picked up again by the next
/// start.
pub fn watch(
    config: &Config,
    executor: Arc<dyn Executor>,
    stop: Arc<AtomicBool>,
    progress: &mut dyn FnMut(&Progress),
) -> Result<()> {
    fs::create_dir_all(&config.out).map_err(|e| Error::io(&config.out, e))?;
    let mut dispatcher = Dispatcher::open(config, executor.clone())?;
    let mut heartbeat = presence::Heartbeat::start(&config.out, &config.root);
    let (events_tx, events) = mpsc::channel::<()>();
    let poll = config.poll.or_else(|| network_filesystem(&config.root).then_some(Duration::from_millis(500)));
    let _watcher = start_watching(&config.root, poll, events_tx)?;
    tracing::info!(root = %config.root.display(), out = %config.out.display(), executor = executor.name(),
        mode = if poll.is_some() { "poll" } else { "events" }, "watching");
    let tick = (config.quiet / 2).clamp(Duration::from_millis(20), Duration::from_millis(250));
    loop {
        let stopping = stop.load(Ordering::SeqCst);
        if !stopping {
            dispatcher.scan()?;
            heartbeat.scanned();
            dispatcher.submit()?;
        }
        dispatcher.follow()?;
        // Farm jobs outlive the watcher: stop at once. Local ones finish and commit first.
        if stopping && !dispatcher.has_local_work() {
            break;
        }
        match events.recv_timeout(tick) {
            Ok(()) | Err(mpsc::RecvTimeoutError::Timeout) => {}
            Err(mpsc::RecvTimeoutError::Disconnected) => thread::sleep(tick),
        }
        while events.try_recv().is_ok() {}
        progress(&dispatcher.progress());
    }
    heartbeat.stopped();
    tracing::info!(in_flight = dispatcher.in_flight(), "stopped");
    Ok(())
}
