//! The durable journal: an append-only log of JSON lines, each fsynced before the state it
//! records is acted on. Replaying it gives, per set and content hash, the state, the attempts
//! and how many times it completed (which must be 1 per version).

use std::collections::BTreeMap;
use std::fs::{File, OpenOptions};
use std::io::{BufRead, BufReader, Write};
use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use crate::{Error, Result};

/// What happened to a set version.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum State {
    /// Ready and waiting for a worker.
    Queued,
    /// A worker is ingesting it.
    Running,
    /// Ingested; the outputs are in place.
    Done,
    /// Ingest failed; ERROR.txt says why.
    Failed,
}

/// One line of the journal.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Record {
    /// The set's name.
    pub name: String,
    /// The content hash of the version.
    pub hash: String,
    /// The new state.
    pub state: State,
    /// The failure, for `Failed`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub error: Option<String>,
}

/// A set version as the journal knows it.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Entry {
    /// The set's name.
    pub name: String,
    /// The content hash.
    pub hash: String,
    /// The latest state.
    pub state: State,
    /// How many times a worker started it.
    pub attempts: u32,
    /// How many times it completed (1 for a healthy journal).
    pub completed: u32,
    /// The latest failure.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub error: Option<String>,
}

/// The journal of one output folder.
pub struct Journal {
    path: PathBuf,
    file: File,
    entries: BTreeMap<(String, String), Entry>,
}

impl Journal {
    /// The journal's file in an output folder.
    pub fn path_in(out: &Path) -> PathBuf {
        out.join(".symlight").join("journal.jsonl")
    }

    /// Open (creating) the journal of `out` and replay it. A torn last line (a crash while
    /// appending) is ignored.
    pub fn open(out: &Path) -> Result<Journal> {
        let path = Self::path_in(out);
        let dir = path.parent().expect("journal has a folder");
        std::fs::create_dir_all(dir).map_err(|e| Error::io(dir, e))?;
        let entries = Self::replay(&path)?;
        let file = OpenOptions::new().create(true).append(true).open(&path).map_err(|e| Error::io(&path, e))?;
        Ok(Journal { path, file, entries })
    }

    /// Read a journal without opening it for writing (for `symlight status`).
    pub fn read(out: &Path) -> Result<Vec<Entry>> {
        Ok(Self::replay(&Self::path_in(out))?.into_values().collect())
    }

    fn replay(path: &Path) -> Result<BTreeMap<(String, String), Entry>> {
        let mut entries = BTreeMap::new();
        let file = match File::open(path) {
            Ok(f) => f,
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(entries),
            Err(e) => return Err(Error::io(path, e)),
        };
        for line in BufReader::new(file).lines() {
            let line = line.map_err(|e| Error::io(path, e))?;
            let Ok(record) = serde_json::from_str::<Record>(&line) else { continue };
            apply(&mut entries, &record);
        }
        Ok(entries)
    }

    /// Append a record durably (write + fsync) and apply it.
    pub fn record(&mut self, record: Record) -> Result<()> {
        let mut line = serde_json::to_string(&record).expect("records serialise");
        line.push('\n');
        self.file.write_all(line.as_bytes()).map_err(|e| Error::io(&self.path, e))?;
        self.file.sync_data().map_err(|e| Error::io(&self.path, e))?;
        apply(&mut self.entries, &record);
        Ok(())
    }

    /// The entry of a set version.
    pub fn get(&self, name: &str, hash: &str) -> Option<&Entry> {
        self.entries.get(&(name.to_string(), hash.to_string()))
    }

    /// Every entry.
    pub fn entries(&self) -> impl Iterator<Item = &Entry> {
        self.entries.values()
    }
}

fn apply(entries: &mut BTreeMap<(String, String), Entry>, record: &Record) {
    let entry = entries.entry((record.name.clone(), record.hash.clone())).or_insert_with(|| Entry {
        name: record.name.clone(),
        hash: record.hash.clone(),
        state: State::Queued,
        attempts: 0,
        completed: 0,
        error: None,
    });
    entry.state = record.state;
    match record.state {
        State::Running => entry.attempts += 1,
        State::Done => {
            entry.completed += 1;
            entry.error = None;
        }
        State::Failed => entry.error = record.error.clone(),
        State::Queued => {}
    }
}
