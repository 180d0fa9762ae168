//! Discovery: what tells the watcher to rescan. `notify` events (debounced), or polling where
//! events do not arrive (network and FUSE filesystems); every event just asks for a rescan.

use std::fs;
use std::path::Path;
use std::sync::mpsc;
use std::time::Duration;

use crate::{Error, Result};

/// Network and FUSE filesystems deliver no inotify events for changes made elsewhere.
pub(crate) fn network_filesystem(root: &Path) -> bool {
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
pub(crate) enum Watching {
    Events(notify_debouncer_full::Debouncer<notify::RecommendedWatcher, notify_debouncer_full::RecommendedCache>),
    Poll(notify::PollWatcher),
}

pub(crate) fn start_watching(root: &Path, poll: Option<Duration>, tx: mpsc::Sender<()>) -> Result<Watching> {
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
