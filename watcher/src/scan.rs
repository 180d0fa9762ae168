//! Finding capture sets under the watched root and deciding when each is ready: its manifest and
//! every frame it names exist and have kept their size and modification time for a quiet period.
//! (A debounced "created" event arrives while a large file is still being written, so events only
//! say when to look again; stability says when to act.) On a local filesystem the files' own
//! change times count towards that period: a set written elsewhere and moved in whole (the usual
//! way to drop one) is ready at first sight, not a quiet period later.

use std::collections::HashMap;
use std::fs;
use std::io::Read;
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant, SystemTime};

use symlight_core::manifest::Capture;

/// What a scan found about one manifest.
#[derive(Debug, Clone, PartialEq)]
pub enum Found {
    /// Stable and complete: ingest this version (with the set's own looks file, if it has one).
    Ready { name: String, hash: String, manifest: PathBuf, looks: Option<PathBuf> },
    /// Stable but unusable: fail it with this reason (retried when it changes).
    Bad { name: String, hash: String, reason: String, manifest: PathBuf },
    /// Still arriving.
    Waiting,
}

/// Size and modification time of every file of a set: unchanged means nothing is being written.
type Signature = Vec<(PathBuf, u64, Option<SystemTime>)>;

/// What the scanner remembers of a manifest: its last signature, since when it has been
/// unchanged, and the content hash of that signature once computed.
struct Seen {
    signature: Signature,
    since: Instant,
    hash: Option<String>,
}

/// Remembers each manifest's last signature and since when it has been unchanged, so each
/// version's bytes are hashed once, not on every scan.
#[derive(Default)]
pub struct Scanner {
    seen: HashMap<PathBuf, Seen>,
    /// The device whose files' change times are trusted ([`Scanner::new`]).
    change_times: Option<u64>,
}

impl Scanner {
    /// A scanner that takes a file's change time (the later of its modification and status
    /// change times) as when it was last changed, for files on `change_times_device` (a local
    /// filesystem's, where the times come from this machine's clock in nanoseconds): a set
    /// whose files all changed a quiet period ago is ready when first seen. Elsewhere (`None`,
    /// or another device) only the scanner's own watching counts. A rename changes a file's
    /// status time, and so does `cp -p` or `rsync` when it sets the old modification time; moving
    /// a set's folder does not change its files'.
    pub fn new(change_times_device: Option<u64>) -> Self {
        Scanner { seen: HashMap::new(), change_times: change_times_device }
    }

    /// Every manifest under `root` (files `*.json` whose object has `"frames"`, or that do not
    /// parse yet), skipping hidden folders and `exclude` (the output folder).
    pub fn manifests(root: &Path, exclude: &Path) -> Vec<PathBuf> {
        let mut found = Vec::new();
        let mut stack = vec![root.to_path_buf()];
        let exclude = exclude.canonicalize().ok();
        while let Some(dir) = stack.pop() {
            let Ok(read) = fs::read_dir(&dir) else { continue };
            for entry in read.flatten() {
                let path = entry.path();
                let hidden = path.file_name().and_then(|n| n.to_str()).is_some_and(|n| n.starts_with('.'));
                let Ok(kind) = entry.file_type() else { continue };
                if hidden {
                    continue;
                }
                if kind.is_dir() {
                    if exclude.as_ref().is_none_or(|x| path.canonicalize().ok().as_ref() != Some(x)) {
                        stack.push(path);
                    }
                } else if path.extension().is_some_and(|e| e == "json")
                    && path.file_name().is_some_and(|n| n != LOOKS_FILE)
                    && looks_like_manifest(&path)
                {
                    found.push(path);
                }
            }
        }
        found.sort();
        found
    }

    /// Look at one manifest; `quiet` is how long it and its frames must be unchanged, `give_up`
    /// how long an incomplete set may stay unchanged before it is failed; `journaled` gives the
    /// hashes of a set name's versions the journal holds (so that a version hashed the legacy
    /// way keeps its hash).
    pub fn check(
        &mut self,
        root: &Path,
        manifest: &Path,
        (quiet, give_up): (Duration, Duration),
        journaled: &dyn Fn(&str) -> Vec<String>,
    ) -> Found {
        let loaded = Capture::load(manifest);
        // The set's looks file is part of the set: a change to it is a new version.
        let looks = manifest.with_file_name(LOOKS_FILE);
        let looks = looks.is_file().then_some(looks);
        let mut files = vec![manifest.to_path_buf()];
        files.extend(looks.clone());
        let mut missing = Vec::new();
        if let Ok(capture) = &loaded {
            for k in 0..capture.manifest.frames.len() {
                files.extend(capture.frame_path(k).ok());
            }
            files.extend(capture.ambient_path().ok().flatten());
            missing = files.iter().filter(|f| !f.exists()).cloned().collect();
        }
        let signature: Signature = files
            .iter()
            .map(|f| {
                let meta = fs::metadata(f).ok();
                (f.clone(), meta.as_ref().map_or(u64::MAX, |m| m.len()), meta.and_then(|m| m.modified().ok()))
            })
            .collect();
        let now = Instant::now();
        let seen = self.seen.entry(manifest.to_path_buf()).or_insert_with(|| Seen {
            signature: Vec::new(),
            since: now,
            hash: None,
        });
        if seen.signature != signature {
            let unchanged = self.change_times.map_or(Duration::ZERO, |device| unchanged_for(&files, device));
            *seen = Seen { signature, since: now.checked_sub(unchanged.min(quiet)).unwrap_or(now), hash: None };
        }
        let stable_for = now.duration_since(seen.since);
        if stable_for < quiet {
            return Found::Waiting;
        }
        let name = loaded.as_ref().map_or_else(|_| fallback_name(manifest), |c| c.manifest.name.clone());
        let hash = seen.hash.get_or_insert_with(|| version_hash(&files, &journaled(&name))).clone();
        if let Err(e) = escapes(root, manifest) {
            return Found::Bad { name, hash, reason: e, manifest: manifest.to_path_buf() };
        }
        match loaded {
            Err(e) => Found::Bad { name, hash, reason: e.to_string(), manifest: manifest.to_path_buf() },
            Ok(_) if !missing.is_empty() => {
                if stable_for < give_up {
                    return Found::Waiting;
                }
                let list: Vec<String> = missing.iter().map(|m| m.display().to_string()).collect();
                Found::Bad {
                    name,
                    hash,
                    reason: format!("frames still missing after {give_up:?}: {}", list.join(", ")),
                    manifest: manifest.to_path_buf(),
                }
            }
            Ok(_) => Found::Ready { name, hash, manifest: manifest.to_path_buf(), looks },
        }
    }
}

/// How long every one of `files` has been unchanged by its own times: zero if one is missing,
/// on another device than `device`, or changed in the future. A time with no fraction of a
/// second may have been cut to whole seconds (ext4's small inodes): it counts a second later.
fn unchanged_for(files: &[PathBuf], device: u64) -> Duration {
    use std::os::unix::fs::MetadataExt;
    let now = SystemTime::now();
    let changed_ago = |file: &PathBuf| -> Option<Duration> {
        let meta = fs::metadata(file).ok().filter(|m| m.dev() == device)?;
        let (seconds, nanos) = (meta.mtime(), meta.mtime_nsec()).max((meta.ctime(), meta.ctime_nsec()));
        let whole = u64::from(nanos == 0);
        let changed = SystemTime::UNIX_EPOCH
            .checked_add(Duration::new(u64::try_from(seconds).ok()?.checked_add(whole)?, u32::try_from(nanos).ok()?))?;
        now.duration_since(changed).ok()
    };
    files.iter().map(|f| changed_ago(f).unwrap_or(Duration::ZERO)).min().unwrap_or(Duration::ZERO)
}

/// The looks file a capture set may hold beside its manifest: its looks become the rig's
/// variants and previews (instead of the watcher's `--looks`).
pub const LOOKS_FILE: &str = "looks.json";

/// The name a manifest that does not load is filed under: its `"name"` when the JSON parses
/// and the name is one an output folder may have, else its folder's name.
fn fallback_name(manifest: &Path) -> String {
    let declared = fs::read(manifest)
        .ok()
        .and_then(|b| serde_json::from_slice::<serde_json::Value>(&b).ok())
        .and_then(|v| v.get("name")?.as_str().map(str::to_string))
        .filter(|n| usable_name(n));
    declared.unwrap_or_else(|| {
        manifest
            .parent()
            .and_then(|d| d.file_name())
            .or_else(|| manifest.file_stem())
            .and_then(|s| s.to_str())
            .unwrap_or("capture")
            .to_string()
    })
}

/// The capture schema's rule for names (`^[A-Za-z0-9_][A-Za-z0-9_.-]{0,127}$`).
fn usable_name(name: &str) -> bool {
    let mut chars = name.chars();
    let first = chars.next().is_some_and(|c| c.is_ascii_alphanumeric() || c == '_');
    first && name.len() <= 128 && chars.all(|c| c.is_ascii_alphanumeric() || "_.-".contains(c))
}

fn looks_like_manifest(path: &Path) -> bool {
    match fs::read(path).ok().and_then(|b| serde_json::from_slice::<serde_json::Value>(&b).ok()) {
        Some(value) => value.get("frames").is_some(),
        None => true, // still being written, or broken: the scan decides once it is stable
    }
}

/// A manifest reached through a symlink that leaves the root is refused.
fn escapes(root: &Path, manifest: &Path) -> Result<(), String> {
    let (Ok(root), Ok(real)) = (root.canonicalize(), manifest.canonicalize()) else { return Ok(()) };
    if real.starts_with(&root) {
        Ok(())
    } else {
        Err(format!("{} resolves to {}, outside the watched folder", manifest.display(), real.display()))
    }
}

/// The version of a set: XXH3-128 over every file's name and bytes, in order (32 hex digits).
/// The watcher used FNV-1a (64-bit, [`legacy_content_hash`]) until 17 December 2026; XXH3 reads
/// a 1080p set in a tenth of the time (0.11 s of one core a set, a second before the first of a
/// dozen sets dropped at once could start).
fn content_hash(files: &[PathBuf]) -> String {
    let mut hasher = xxhash_rust::xxh3::Xxh3::new();
    each_byte_run(files, |bytes| hasher.update(bytes));
    format!("{:032x}", hasher.digest128())
}

/// The version as the watcher hashed it before [`content_hash`] (16 hex digits): what its
/// journal holds for sets ingested then, so that an upgraded watcher does not ingest them again.
pub(crate) fn legacy_content_hash(files: &[PathBuf]) -> String {
    let mut hash: u64 = 0xcbf2_9ce4_8422_2325;
    each_byte_run(files, |bytes| {
        for b in bytes {
            hash = (hash ^ u64::from(*b)).wrapping_mul(0x100_0000_01b3);
        }
    });
    format!("{hash:016x}")
}

/// The hash of the version in `files`: [`content_hash`], unless the journal holds legacy hashes
/// of the set (`journaled`) and one of them is this content's (then that one: the version is
/// the one the journal knows, done or failed, not a new one).
fn version_hash(files: &[PathBuf], journaled: &[String]) -> String {
    let hash = content_hash(files);
    if journaled.contains(&hash) || !journaled.iter().any(|h| is_legacy_hash(h)) {
        return hash;
    }
    let legacy = legacy_content_hash(files);
    if journaled.contains(&legacy) {
        legacy
    } else {
        hash
    }
}

/// Whether `hash` is one [`legacy_content_hash`] made.
pub(crate) fn is_legacy_hash(hash: &str) -> bool {
    hash.len() == 16
}

/// Every file's name and a 0 byte, then its bytes, in runs (a file that cannot be opened adds
/// its name only).
fn each_byte_run(files: &[PathBuf], mut take: impl FnMut(&[u8])) {
    let mut buffer = vec![0u8; 1 << 16];
    for file in files {
        let name = file.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default();
        take(name.as_bytes());
        take(&[0]);
        let Ok(mut f) = fs::File::open(file) else { continue };
        while let Ok(n) = f.read(&mut buffer) {
            if n == 0 {
                break;
            }
            take(&buffer[..n]);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// FNV-1a (64-bit) as the watcher computed versions before XXH3, written out again here.
    fn fnv1a(bytes: &[u8]) -> u64 {
        bytes.iter().fold(0xcbf2_9ce4_8422_2325, |h, b| (h ^ u64::from(*b)).wrapping_mul(0x100_0000_01b3))
    }

    fn set() -> (tempfile::TempDir, Vec<PathBuf>) {
        let dir = tempfile::tempdir().unwrap();
        let files: Vec<PathBuf> = [("capture.json", &b"{\"frames\": []}"[..]), ("A.exr", &[7u8; 70_000][..])]
            .iter()
            .map(|(name, bytes)| {
                let path = dir.path().join(name);
                fs::write(&path, bytes).unwrap();
                path
            })
            .collect();
        (dir, files)
    }

    #[test]
    fn the_legacy_hash_is_fnv1a_of_names_and_bytes() {
        let (_dir, files) = set();
        let mut stream = b"capture.json\0{\"frames\": []}A.exr\0".to_vec();
        stream.extend([7u8; 70_000]);
        assert_eq!(legacy_content_hash(&files), format!("{:016x}", fnv1a(&stream)));
        assert!(is_legacy_hash(&legacy_content_hash(&files)) && !is_legacy_hash(&content_hash(&files)));
    }

    /// A set the journal knows by its legacy hash keeps it (an upgraded watcher finds it done,
    /// not new); any other set gets the XXH3 hash, and a changed set a new version.
    #[test]
    fn a_version_journaled_by_its_legacy_hash_keeps_it() {
        let (_dir, files) = set();
        let (legacy, hash) = (legacy_content_hash(&files), content_hash(&files));
        assert_ne!(legacy, hash);
        assert_eq!(version_hash(&files, &[]), hash);
        assert_eq!(version_hash(&files, std::slice::from_ref(&legacy)), legacy);
        assert_eq!(version_hash(&files, &["0123456789abcdef".into(), hash.clone()]), hash);
        assert_eq!(version_hash(&files, &["0123456789abcdef".into()]), hash);
        fs::write(&files[1], [8u8; 70_000]).unwrap();
        assert_eq!(version_hash(&files, &[legacy]), content_hash(&files));
    }

    /// Where the files' times are trusted, a set that has been unchanged for the quiet period
    /// is ready when first seen; a set just written, a changed frame, untrusted times or
    /// another device's files wait for the scanner's own watching.
    #[test]
    fn a_set_unchanged_by_its_files_own_times_is_ready_at_first_sight() {
        use std::os::unix::fs::MetadataExt;
        let dir = tempfile::tempdir().unwrap();
        let manifest = serde_json::json!({"symlight": 1, "name": "t", "colorspace": "ACEScg", "fixtures": ["key", "fill"],
            "frames": [{"image": "A.exr", "emit": {"key": [0.8, 0.1, 0.2], "fill": [0.1, 0.1, 0.2]}},
                       {"image": "B.exr", "emit": {"key": [0.1, 0.1, 0.2], "fill": [0.8, 0.1, 0.2]}}]});
        let path = dir.path().join("capture.json");
        fs::write(&path, manifest.to_string()).unwrap();
        fs::write(dir.path().join("A.exr"), [1u8; 100]).unwrap();
        fs::write(dir.path().join("B.exr"), [2u8; 100]).unwrap();
        let device = fs::metadata(dir.path()).unwrap().dev();
        let periods = (Duration::from_millis(300), Duration::from_secs(60));
        let check = |scanner: &mut Scanner| scanner.check(dir.path(), &path, periods, &|_| Vec::new());
        let ready = |found: Found| matches!(found, Found::Ready { .. });
        assert_eq!(check(&mut Scanner::new(Some(device))), Found::Waiting, "just written");
        std::thread::sleep(Duration::from_millis(400));
        let mut trusting = Scanner::new(Some(device));
        assert!(ready(check(&mut trusting)), "unchanged for 400 ms by its files' times");
        assert_eq!(check(&mut Scanner::new(None)), Found::Waiting, "times not trusted");
        assert_eq!(check(&mut Scanner::new(Some(device ^ 1))), Found::Waiting, "another device's times");
        fs::write(dir.path().join("B.exr"), [3u8; 100]).unwrap();
        assert_eq!(check(&mut trusting), Found::Waiting, "a frame changed");
        // As `cp -p` leaves a copy: old modification times set just now. Setting them changes
        // the status time, which counts.
        std::thread::sleep(Duration::from_millis(400));
        let an_hour_ago = SystemTime::now() - Duration::from_secs(3600);
        for name in ["capture.json", "A.exr", "B.exr"] {
            fs::File::options().write(true).open(dir.path().join(name)).unwrap().set_modified(an_hour_ago).unwrap();
        }
        assert_eq!(check(&mut Scanner::new(Some(device))), Found::Waiting, "old times set just now");
    }
}
