//! Whether a watcher is running on an output folder: `OUT/.symlight/watcher.json`, written when
//! it starts, after its scans (at most once a second) and when it stops, so `symlight status`
//! can tell a live watcher from a table left behind by one that stopped or was killed.

use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

use serde::{Deserialize, Serialize};

use crate::clock;

/// What `watcher.json` holds.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Presence {
    /// The watcher's process id.
    pub pid: u32,
    /// The symlight version it runs.
    pub version: String,
    /// The folder it watches.
    pub root: PathBuf,
    /// When it started.
    pub started_at: String,
    /// When it last scanned the root.
    pub last_scan_at: String,
    /// When it stopped (absent while it runs, and after a kill).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub stopped_at: Option<String>,
}

impl Presence {
    /// The file in an output folder.
    pub fn path_in(out: &Path) -> PathBuf {
        out.join(".symlight").join("watcher.json")
    }

    /// The last presence written in `out`, if any.
    pub fn read(out: &Path) -> Option<Presence> {
        serde_json::from_slice(&std::fs::read(Self::path_in(out)).ok()?).ok()
    }

    /// Whether the watcher that wrote this still runs: it has not said it stopped, and its
    /// process exists and is a symlight watcher (a pid reused by another program is not).
    pub fn alive(&self) -> bool {
        if self.stopped_at.is_some() {
            return false;
        }
        let cmdline = std::fs::read(format!("/proc/{}/cmdline", self.pid)).unwrap_or_default();
        let words: Vec<&[u8]> = cmdline.split(|b| *b == 0).collect();
        words.first().is_some_and(|exe| exe.ends_with(b"symlight")) && words.iter().any(|w| *w == b"watch")
    }
}

/// Writes this process's presence.
pub(crate) struct Heartbeat {
    path: PathBuf,
    presence: Presence,
    written: Option<Instant>,
}

impl Heartbeat {
    /// How often a scan is recorded.
    const EVERY: Duration = Duration::from_secs(1);

    pub(crate) fn start(out: &Path, root: &Path) -> Heartbeat {
        let now = clock::now();
        let presence = Presence {
            pid: std::process::id(),
            version: env!("CARGO_PKG_VERSION").to_string(),
            root: root.to_path_buf(),
            started_at: now.clone(),
            last_scan_at: now,
            stopped_at: None,
        };
        let mut beat = Heartbeat { path: Presence::path_in(out), presence, written: None };
        beat.write();
        beat
    }

    /// A scan finished.
    pub(crate) fn scanned(&mut self) {
        self.presence.last_scan_at = clock::now();
        if self.written.is_none_or(|t| t.elapsed() >= Self::EVERY) {
            self.write();
        }
    }

    /// The watcher stops.
    pub(crate) fn stopped(mut self) {
        self.presence.stopped_at = Some(clock::now());
        self.write();
    }

    /// Best effort: a full disk must not stop the watcher, only blur `status`.
    fn write(&mut self) {
        let text = serde_json::to_string_pretty(&self.presence).expect("presence serialises");
        if let Err(e) = symlight_core::io::write_text(&self.path, &text) {
            tracing::debug!(file = %self.path.display(), error = %e, "could not record the watcher's presence");
        }
        self.written = Some(Instant::now());
    }
}
