//! Discovery: what tells the watcher to rescan. `notify` events (debounced), or polling where
//! events do not arrive (network and FUSE filesystems); every event just asks for a rescan.

use std::fs;
use std::path::Path;
use std::sync::mpsc;
use std::time::Duration;

use crate::{Error, Result};

/// The type of the filesystem `path` is on (`/proc/mounts`' entry with the longest mount point
/// above it), if it can be told.
fn filesystem_type(path: &Path) -> Option<String> {
    let path = path.canonicalize().ok()?;
    let mounts = fs::read_to_string("/proc/mounts").ok()?;
    let mut best: Option<(usize, String)> = None;
    for line in mounts.lines() {
        let parts: Vec<&str> = line.split_whitespace().collect();
        if parts.len() < 3 || !path.starts_with(parts[1]) {
            continue;
        }
        if best.as_ref().is_none_or(|(len, _)| parts[1].len() > *len) {
            best = Some((parts[1].len(), parts[2].to_string()));
        }
    }
    best.map(|(_, fs)| fs)
}

/// Network and FUSE filesystems deliver no inotify events for changes made elsewhere.
pub(crate) fn network_filesystem(root: &Path) -> bool {
    filesystem_type(root).is_some_and(|fs| {
        matches!(fs.as_str(), "nfs" | "nfs4" | "cifs" | "smb3" | "smbfs" | "9p" | "sshfs") || fs.starts_with("fuse")
    })
}

/// The device of `root` when its filesystem is a local one that keeps nanosecond change times
/// from this machine's clock, so a file's own times say how long it has been unchanged
/// ([`crate::scan::Scanner::new`]). Not a network filesystem (another machine's clock), nor FAT
/// or exFAT (times in 2-second steps, a camera card's).
pub(crate) fn change_times_device(root: &Path) -> Option<u64> {
    use std::os::unix::fs::MetadataExt;
    let fs = filesystem_type(root)?;
    let local = matches!(fs.as_str(), "ext4" | "xfs" | "btrfs" | "zfs" | "f2fs" | "tmpfs" | "overlay");
    local.then(|| fs::metadata(root).ok().map(|m| m.dev())).flatten()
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
