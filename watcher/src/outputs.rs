//! The output folder's side of a job: its staging folder, the commit that moves its outputs
//! into place, `ERROR.txt` for a failure, and the recovery after a crash.

use std::collections::HashSet;
use std::fs;
use std::path::Path;

use crate::executor::{Executor, ExecutorError, Submission};
use crate::journal::{Journal, Record, State};
use crate::{Error, Result, HASH_FILE};

/// The job for attempt `attempt` of a set version: its tag and staging folder.
pub(crate) fn submission(
    staging_root: &Path,
    name: &str,
    hash: &str,
    manifest: &Path,
    looks: Option<&Path>,
    attempt: u32,
) -> Submission {
    let tag: String = format!("symlight-{name}-{hash}-{attempt}")
        .chars()
        .map(|c| if c.is_ascii_alphanumeric() || "._-".contains(c) { c } else { '_' })
        .collect();
    Submission {
        tag,
        name: name.to_string(),
        manifest: manifest.to_path_buf(),
        staging: staging_root.join(format!("{name}-{hash}")).join(name),
        looks: looks.map(Path::to_path_buf),
    }
}

/// An empty staging folder (its parent is the `--out` of a farm job's `symlight ingest`).
pub(crate) fn prepare_staging(staging: &Path) -> Result<(), ExecutorError> {
    let parent = staging.parent().expect("staging has a parent");
    let _ = fs::remove_dir_all(parent);
    fs::create_dir_all(staging).map_err(|e| ExecutorError::io(staging, e))
}

/// Fail a set version found at `source`: `OUT/<name>/ERROR.txt` says why, and the journal
/// records it.
pub(crate) fn fail(
    journal: &mut Journal,
    out: &Path,
    (name, hash, source): (&str, &str, &Path),
    reason: &str,
) -> Result<()> {
    tracing::warn!(target: SETS_TARGET, set = %name, source = %source.display(), reason = %reason, "set failed");
    let dir = out.join(name);
    fs::create_dir_all(&dir).map_err(|e| Error::io(&dir, e))?;
    let error_file = dir.join("ERROR.txt");
    let text = format!("{name} (version {hash}, from {}) failed:\n{reason}\n", source.display());
    symlight_core::io::write_text(&error_file, &text)
        .map_err(|e| Error::io(&error_file, std::io::Error::other(e.to_string())))?;
    journal.record(Record { error: Some(reason.into()), ..Record::new(name, hash, State::Failed).from_source(source) })
}

/// The tracing target of the one line per finished set the watcher logs by default.
pub const SETS_TARGET: &str = "symlight_watcher::sets";

/// After `source`'s version was committed as `name`: earlier failures of the same set (the
/// same source, or the same name from an unknown or the same source) no longer stand. They are
/// journaled superseded, and an `ERROR.txt` they left under another name is removed when it
/// is about `source` (a manifest that did not parse is filed under its folder's name; a refused
/// set under the name it asked for).
pub(crate) fn supersede(journal: &mut Journal, out: &Path, name: &str, source: &Path) -> Result<()> {
    let stale: Vec<(String, String)> = journal
        .entries()
        .filter(|e| e.state == State::Failed)
        .filter(|e| match &e.source {
            Some(s) => s == source,
            None => e.name == name,
        })
        .map(|e| (e.name.clone(), e.hash.clone()))
        .collect();
    let from = format!("from {})", source.display());
    for (other, hash) in stale {
        journal.record(Record::new(&other, &hash, State::Superseded).from_source(source))?;
        let dir = out.join(&other);
        let error = dir.join("ERROR.txt");
        let ours = fs::read_to_string(&error).is_ok_and(|t| t.lines().next().is_some_and(|l| l.contains(&from)));
        if other != name && ours {
            let _ = fs::remove_file(&error);
            let _ = fs::remove_dir(&dir); // only if nothing else is there
        }
    }
    Ok(())
}

/// Move a finished job's outputs (`staging`) into place as `OUT/<name>/`, keeping any previous
/// version under `OUT/.symlight/versions/<name>/<hash>/`. The hash file is written first, so a
/// crash after the rename is recognised as committed.
pub(crate) fn commit(staging: &Path, out: &Path, name: &str, hash: &str) -> Result<()> {
    if !staging.is_dir() {
        return Err(Error::NoOutputs { staging: staging.to_path_buf() });
    }
    let hash_file = staging.join(HASH_FILE);
    fs::write(&hash_file, hash).map_err(|e| Error::io(&hash_file, e))?;
    sync_dir(staging);
    let target = out.join(name);
    if only_an_error(&target) {
        // A failure's ERROR.txt and nothing else: not a version worth keeping.
        fs::remove_dir_all(&target).map_err(|e| Error::io(&target, e))?;
    }
    if target.exists() {
        let versions = out.join(".symlight").join("versions").join(name);
        fs::create_dir_all(&versions).map_err(|e| Error::io(&versions, e))?;
        let old = fs::read_to_string(target.join(HASH_FILE)).unwrap_or_else(|_| "unversioned".into());
        let kept = versions.join(old.trim());
        let _ = fs::remove_dir_all(&kept);
        fs::rename(&target, &kept).map_err(|e| Error::io(&target, e))?;
    }
    fs::rename(staging, &target).map_err(|e| Error::io(&target, e))?;
    sync_dir(out);
    if let Some(parent) = staging.parent() {
        let _ = fs::remove_dir_all(parent);
    }
    Ok(())
}

/// Whether `dir` is a folder holding only a failure's `ERROR.txt`.
fn only_an_error(dir: &Path) -> bool {
    let Ok(entries) = fs::read_dir(dir) else { return false };
    let names: Vec<_> = entries.flatten().map(|e| e.file_name()).collect();
    names.len() == 1 && names[0] == "ERROR.txt"
}

fn sync_dir(dir: &Path) {
    if let Ok(d) = fs::File::open(dir) {
        let _ = d.sync_all();
    }
}

/// After a crash: a version journaled running whose output folder carries its hash committed
/// before the crash; journal it done. Anything else runs again (or, on a farm, is followed).
pub(crate) fn recover(journal: &mut Journal, out: &Path) -> Result<()> {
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
pub(crate) fn clean_staging(journal: &Journal, staging_root: &Path, executor: &dyn Executor) -> Result<()> {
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
