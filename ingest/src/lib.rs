//! # symlight-ingest
//!
//! The per-capture job a pipeline runs: solve a capture, write its solved EXR, previews of every
//! look and its USD light rig into one folder. `symlight ingest` runs it on one manifest; the
//! watcher runs it on every capture set that arrives ([`IngestJob`] is its [`symlight_watcher::Job`]).
//! It lives in its own crate because it needs both the core and `symlight-usd`, which know
//! nothing of each other.
//!
//! Writes `DIR/`: `<name>.exr` (solved), `<name>.capture.json` (the manifest as given),
//! `<name>.png` (the captured look), `<name>.<look>.png` per look, `<name>.beta.png`, and last
//! `<name>.usda` (the light rig), so a rig on disk means a complete ingest. [`ingest`] writes
//! the whole folder beside its place and swaps it in; the watcher stages and commits its own.
#![forbid(unsafe_code)]
#![warn(missing_docs)]

#[cfg(feature = "demo")]
pub mod demo;
mod job;
mod previews;
mod rig;
mod solve;

use std::path::{Path, PathBuf};

use symlight_core::colour::{default_system, ColourSystem};
use symlight_core::looks::{self, NamedLook};
use symlight_core::{io, Capture, Look, SolveOptions, Solved};

pub use job::IngestJob;
pub use previews::preview_exposure;
pub use rig::RENDERING_SPACE;
pub use solve::{solve_manifest, stage_solved, write_solved};

/// What can go wrong in an ingest.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum Error {
    /// Reading, solving or writing the capture failed.
    #[error(transparent)]
    Core(#[from] symlight_core::Error),
    /// The light rig could not be written.
    #[error(transparent)]
    Usd(#[from] symlight_usd::Error),
    /// A colour could not be converted into the rig's rendering space.
    #[error("colour {from} → {to}")]
    Colour {
        /// The space converted from.
        from: String,
        /// The space converted into.
        to: String,
        /// What the colour system said.
        source: symlight_core::colour::ColourError,
    },
    /// The solve failed; `source` says why.
    #[error("could not solve {}", manifest.display())]
    Solve {
        /// The capture manifest.
        manifest: PathBuf,
        /// Why.
        source: symlight_core::Error,
    },
}

/// This crate's result type.
pub type Result<T, E = Error> = std::result::Result<T, E>;

/// How to ingest.
#[derive(Debug, Clone, Default)]
pub struct IngestOptions {
    /// How to solve.
    pub solve: SolveOptions,
    /// A looks file: a preview and a rig variant per look, besides `captured`.
    pub looks: Option<PathBuf>,
    /// How the solved EXR is encoded.
    pub file: io::SolvedFile,
}

/// Ingest `manifest` into `out/<name>/`, with the default colour system; returns that folder.
///
/// The folder is replaced as a unit: the job writes into a hidden staging folder beside it,
/// which is renamed into place only when every output is written, so no file of an earlier run
/// (a look no longer in the looks file) survives beside the new rig, and a failed ingest leaves
/// the earlier one untouched, and takes away the folders of `out` it made (none is left empty).
///
/// ```no_run
/// use symlight_ingest::{ingest, IngestOptions};
///
/// let options = IngestOptions { looks: Some("shot010/looks.json".into()), ..Default::default() };
/// let folder = ingest("shot010/capture.json".as_ref(), "shots".as_ref(), &options)?;
/// assert!(folder.join("shot010_take01.usda").exists());
/// # Ok::<(), symlight_ingest::Error>(())
/// ```
pub fn ingest(manifest: &Path, out: &Path, options: &IngestOptions) -> Result<PathBuf> {
    let capture = Capture::load(manifest)?;
    let name = &capture.manifest.name;
    let dir = out.join(name);
    let io_error = |path: &Path, e| symlight_core::Error::Io { path: path.to_path_buf(), source: e };
    let made = make_dirs(out).map_err(|e| io_error(out, e))?;
    let staging = out.join(format!(".{name}.staging-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&staging);
    let done = ingest_into(manifest, &staging, options, default_system()?.as_ref())
        .and_then(|()| swap_in(&staging, &dir).map_err(|e| io_error(&dir, e).into()));
    if let Err(e) = done {
        let _ = std::fs::remove_dir_all(&staging);
        unmake_dirs(out, made.as_deref());
        return Err(e);
    }
    tracing::info!(capture = %name, folder = %dir.display(), "ingested");
    Ok(dir)
}

/// `dir` made with the folders above it that are missing; returns the outermost one made
/// (`None` where `dir` was there), so that a failed ingest takes away what it made.
fn make_dirs(dir: &Path) -> std::io::Result<Option<PathBuf>> {
    let missing = dir.ancestors().take_while(|a| !a.as_os_str().is_empty() && !a.exists()).last();
    let outermost = missing.map(Path::to_path_buf);
    std::fs::create_dir_all(dir)?;
    Ok(outermost)
}

/// The folders [`make_dirs`] made for `dir`, up to `outermost`, removed innermost first, each
/// only while it is empty (another job's output in one of them keeps it and those above).
fn unmake_dirs(dir: &Path, outermost: Option<&Path>) {
    let Some(outermost) = outermost else { return };
    for folder in dir.ancestors() {
        if std::fs::remove_dir(folder).is_err() || folder == outermost {
            return;
        }
    }
}

/// Put the folder `staging` in the place of `dir` (two renames: the old folder aside, the new
/// one in; the old one is then removed): a reader sees the old folder, for an instant none, or
/// the new one, never a mix of the two.
fn swap_in(staging: &Path, dir: &Path) -> std::io::Result<()> {
    if !dir.exists() {
        return std::fs::rename(staging, dir);
    }
    let name = dir.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default();
    let old = dir.with_file_name(format!(".{name}.old-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&old);
    std::fs::rename(dir, &old)?;
    if let Err(e) = std::fs::rename(staging, dir) {
        let _ = std::fs::rename(&old, dir);
        let _ = std::fs::remove_dir_all(staging);
        return Err(e);
    }
    std::fs::remove_dir_all(&old)
}

/// Write the light rig of `solved` to `path`: the captured look and `looks` as its variants (how
/// the on-set preview adds the looks chosen on set to an ingested rig).
pub fn write_rig(path: &Path, solved: &Solved, looks: &[NamedLook], system: &dyn ColourSystem) -> Result<()> {
    let mut all = vec![NamedLook { name: symlight_usd::CAPTURED.into(), look: Look::captured(&solved.manifest) }];
    all.extend(looks.iter().filter(|l| l.name != symlight_usd::CAPTURED).cloned());
    let rig = rig::rig(solved, &all, system)?;
    io::write_bytes(path, &symlight_usd::rig_usda(&rig)?)?;
    Ok(())
}

/// The per-capture job, writing every output into `dir` (the watcher's staging folder, or
/// `OUT/<name>/`).
pub fn ingest_into(manifest: &Path, dir: &Path, options: &IngestOptions, system: &dyn ColourSystem) -> Result<()> {
    let solved = solve_manifest(manifest, system, &options.solve)?;
    let name = solved.manifest.name.clone();
    let mut looks = vec![NamedLook { name: symlight_usd::CAPTURED.into(), look: Look::captured(&solved.manifest) }];
    if let Some(file) = &options.looks {
        let working = symlight_core::working_space(&solved, system, None)
            .map_err(|source| symlight_core::Error::Invalid(format!("the working space: {source}")))?;
        looks.extend(looks::load(file, &solved.manifest, system, &working)?);
    }
    std::fs::create_dir_all(dir).map_err(|e| symlight_core::Error::Io { path: dir.to_path_buf(), source: e })?;

    // All or nothing: every file is staged, and renamed into place (the rig last) only once
    // all of them were written.
    // The solved EXR and the previews are encoded at once (each codec is mostly serial).
    let staged = |stage: &(dyn Fn(&mut io::Outputs) -> Result<()> + Sync)| {
        let mut outputs = io::Outputs::new();
        stage(&mut outputs).map(|()| outputs)
    };
    let (exr, previews) = rayon::join(
        || staged(&|o| stage_solved(o, &dir.join(format!("{name}.exr")), &solved, system, &options.file)),
        || staged(&|o| previews::stage_previews(o, dir, &name, &solved, &looks, system)),
    );
    let mut outputs = exr?;
    let text =
        std::fs::read(manifest).map_err(|e| symlight_core::Error::Io { path: manifest.to_path_buf(), source: e })?;
    outputs.bytes(&dir.join(format!("{name}.capture.json")), &text)?;
    outputs.extend(previews?);
    let rig = rig::rig(&solved, &looks, system)?;
    outputs.bytes(&dir.join(format!("{name}.usda")), &symlight_usd::rig_usda(&rig)?)?;
    outputs.commit()?;
    // The folder named is where the outputs were written: a staging folder that `ingest` (or the
    // watcher) renames into place, so the line that names the final folder is theirs.
    tracing::debug!(capture = %name, folder = %dir.display(), looks = looks.len(), "outputs written");
    Ok(())
}
