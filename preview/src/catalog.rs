//! What `symlight preview PATH` serves: one ingest folder (`OUT/<name>/`), an ingest root
//! (`OUT/`: every capture whose rig is written, new ones as the watcher commits them), or one
//! solved EXR. Each capture is read when first asked for and read again when its file changes
//! (the watcher replaces a folder by renaming, so a read sees the old file or the new one, never
//! half of one).

use std::collections::HashMap;
use std::path::{Path, PathBuf};
use std::sync::{Arc, Mutex};
use std::time::SystemTime;

use symlight_core::colour::ColourSystem;
use symlight_core::{io, working_space, Solved};

/// One capture the page can show.
#[derive(Debug, Clone, PartialEq)]
pub struct Entry {
    /// Its name (the ingest folder's, or the solved file's capture name).
    pub name: String,
    /// The solved EXR.
    pub solved: PathBuf,
    /// The USD rig that saved looks become variants of, when there is one.
    pub rig: Option<PathBuf>,
    /// The looks file saved looks go into (created on the first save).
    pub looks: PathBuf,
}

/// A capture as read, with the spaces it is shown in.
pub struct Loaded {
    /// Where it came from.
    pub entry: Entry,
    /// The solved capture.
    pub solved: Solved,
    /// The space its layers are in (the capture space).
    pub capture_space: String,
    /// The working space colours are given and relit images returned in.
    pub working_space: String,
    stamp: Stamp,
}

/// Size and modification time: a change means the watcher (or someone) rewrote the file.
type Stamp = (u64, Option<SystemTime>);

fn stamp(path: &Path) -> Option<Stamp> {
    let meta = std::fs::metadata(path).ok()?;
    Some((meta.len(), meta.modified().ok()))
}

#[derive(Debug, Clone)]
enum Source {
    Folder(PathBuf),
    Root(PathBuf),
    File(PathBuf),
}

/// The captures under PATH, and those read so far.
pub struct Catalog {
    source: Source,
    cache: Mutex<HashMap<String, Arc<Loaded>>>,
}

impl Catalog {
    /// What `path` is: a solved EXR, an ingest folder (it holds `<folder>.exr`), or a folder of
    /// ingest folders.
    pub fn open(path: &Path) -> anyhow::Result<Catalog> {
        let path = path.canonicalize().map_err(|e| anyhow::anyhow!("{}: {e}", path.display()))?;
        let source = if path.is_file() {
            anyhow::ensure!(
                path.extension().is_some_and(|e| e.eq_ignore_ascii_case("exr")),
                "{}: not a solved EXR or an ingest folder",
                path.display()
            );
            Source::File(path)
        } else if folder_entry(&path).is_some() {
            Source::Folder(path)
        } else {
            Source::Root(path)
        };
        Ok(Catalog { source, cache: Mutex::new(HashMap::new()) })
    }

    /// Every capture there now.
    pub fn entries(&self) -> Vec<Entry> {
        match &self.source {
            Source::Folder(dir) => folder_entry(dir).into_iter().collect(),
            Source::File(file) => {
                let stem = file.file_stem().map(|s| s.to_string_lossy().into_owned()).unwrap_or_default();
                let name = capture_name(file).unwrap_or_else(|| stem.clone());
                let rig = file.with_file_name(format!("{stem}.usda"));
                vec![Entry {
                    name,
                    solved: file.clone(),
                    rig: rig.is_file().then_some(rig),
                    looks: file.with_file_name(format!("{stem}.looks.json")),
                }]
            }
            Source::Root(root) => {
                let mut found: Vec<Entry> = std::fs::read_dir(root)
                    .into_iter()
                    .flatten()
                    .flatten()
                    .filter(|e| !e.file_name().to_string_lossy().starts_with('.'))
                    .filter_map(|e| folder_entry(&e.path()))
                    .filter(|e| e.rig.is_some()) // the rig is written last: the ingest is complete
                    .collect();
                found.sort_by(|a, b| a.name.cmp(&b.name));
                found
            }
        }
    }

    /// The capture called `name`, read (again, if its file changed since). `None` when there is
    /// no such capture: names are looked up, never used as paths.
    pub fn get(&self, name: &str, system: &dyn ColourSystem) -> anyhow::Result<Option<Arc<Loaded>>> {
        let Some(entry) = self.entries().into_iter().find(|e| e.name == name) else { return Ok(None) };
        let now = stamp(&entry.solved);
        let mut cache = self.cache.lock().expect("catalog cache");
        if let Some(loaded) = cache.get(name) {
            if Some(loaded.stamp) == now && loaded.entry == entry {
                return Ok(Some(loaded.clone()));
            }
        }
        let solved = match io::read_solved(&entry.solved) {
            Ok(solved) => solved,
            Err(e) => match cache.get(name) {
                // Mid-replacement: keep showing the version that was complete.
                Some(old) => {
                    tracing::warn!(capture = name, error = %e, "could not read the new version; serving the previous");
                    return Ok(Some(old.clone()));
                }
                None => return Err(e.into()),
            },
        };
        let working = working_space(&solved, system, None)?;
        let capture_space = system.canonical(&solved.manifest.colorspace)?;
        tracing::info!(capture = name, file = %entry.solved.display(), "loaded");
        let loaded =
            Arc::new(Loaded { entry, solved, capture_space, working_space: working, stamp: now.unwrap_or((0, None)) });
        cache.insert(name.to_string(), loaded.clone());
        Ok(Some(loaded))
    }
}

/// An ingest folder `dir/` holding `<dir>.exr`.
fn folder_entry(dir: &Path) -> Option<Entry> {
    let name = dir.file_name()?.to_str()?.to_string();
    let solved = dir.join(format!("{name}.exr"));
    if !solved.is_file() {
        return None;
    }
    let rig = dir.join(format!("{name}.usda"));
    Some(Entry { rig: rig.is_file().then_some(rig), looks: dir.join(format!("{name}.looks.json")), solved, name })
}

/// The capture name a solved EXR's header records (its manifest's `name`), read cheaply.
fn capture_name(file: &Path) -> Option<String> {
    let header = io::read_header(file).ok()?;
    let text = header.attribute(io::MANIFEST_ATTRIBUTE)?;
    let manifest: serde_json::Value = serde_json::from_str(text).ok()?;
    Some(manifest.get("name")?.as_str()?.to_string())
}
