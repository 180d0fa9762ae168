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
    /// Failed once, then a later version of the same set (same name or source folder) was
    /// ingested: the failure no longer stands.
    Superseded,
}

/// A job as the journal names it: which executor ran it, and that executor's id for it.
/// Written `<executor>:<id>` (e.g. `slurm:4711`), the form `symlight status` shows.
#[derive(Debug, Clone, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(into = "String", try_from = "String")]
pub struct JobId {
    /// The executor's name ([`crate::executor::Executor::name`]).
    pub executor: String,
    /// The executor's id of the job.
    pub id: String,
}

impl JobId {
    /// Job `id` of executor `executor`.
    pub fn new(executor: &str, id: &str) -> Self {
        JobId { executor: executor.into(), id: id.into() }
    }
}

impl std::fmt::Display for JobId {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{}:{}", self.executor, self.id)
    }
}

impl From<JobId> for String {
    fn from(job: JobId) -> String {
        job.to_string()
    }
}

impl TryFrom<String> for JobId {
    type Error = String;

    fn try_from(text: String) -> std::result::Result<JobId, String> {
        match text.split_once(':') {
            Some((executor, id)) if !executor.is_empty() && !id.is_empty() => Ok(JobId::new(executor, id)),
            _ => Err(format!("{text:?} is not <executor>:<id>")),
        }
    }
}

/// Where a set version's job is, as journaled (the executor's view, plus the watcher's own
/// `submitted` and `retrying`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum JobState {
    /// Handed to the executor.
    Submitted,
    /// Waiting for resources.
    Pending,
    /// Running.
    Running,
    /// Finished with its outputs in staging.
    Succeeded,
    /// Failed; resubmitted after a backoff.
    Retrying,
}

impl JobState {
    /// The word journaled and shown by `symlight status`.
    pub fn label(self) -> &'static str {
        match self {
            JobState::Submitted => "submitted",
            JobState::Pending => "pending",
            JobState::Running => "running",
            JobState::Succeeded => "succeeded",
            JobState::Retrying => "retrying",
        }
    }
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
    /// The executor's job, once submitted.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub job: Option<JobId>,
    /// Where that job is.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub job_state: Option<JobState>,
    /// The manifest the version was found at (journals before 0.1 do not have it).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub source: Option<PathBuf>,
    /// When it was journaled, RFC 3339 UTC ([`crate::clock`]); stamped by [`Journal::record`].
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub at: Option<String>,
}

impl Record {
    /// A record with no job details.
    pub fn new(name: &str, hash: &str, state: State) -> Self {
        Record {
            name: name.into(),
            hash: hash.into(),
            state,
            error: None,
            job: None,
            job_state: None,
            source: None,
            at: None,
        }
    }

    /// This record, naming the manifest it is about.
    pub fn from_source(self, source: &Path) -> Self {
        Record { source: Some(source.to_path_buf()), ..self }
    }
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
    /// The latest failure (of the set, or of a job attempt that will be retried).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub error: Option<String>,
    /// The executor's latest job for it.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub job: Option<JobId>,
    /// That job's latest state.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub job_state: Option<JobState>,
    /// The manifest it was found at.
    pub source: Option<PathBuf>,
    /// When it was first queued (or failed without being queued).
    pub queued_at: Option<String>,
    /// When its latest attempt started.
    pub started_at: Option<String>,
    /// When it last finished (done or failed).
    pub finished_at: Option<String>,
    /// Seconds from the latest start to that finish.
    pub duration_s: Option<f64>,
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
        let mut file = OpenOptions::new().create(true).append(true).open(&path).map_err(|e| Error::io(&path, e))?;
        // A crash mid-append leaves a torn last line: end it, or the next record would be glued
        // onto it and lost on replay.
        let torn = last_byte(&path).map_err(|e| Error::io(&path, e))?.is_some_and(|b| b != b'\n');
        if torn {
            file.write_all(b"\n").and_then(|()| file.sync_data()).map_err(|e| Error::io(&path, e))?;
        }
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

    /// Append a record durably (write + fsync) and apply it, stamped with the time.
    pub fn record(&mut self, mut record: Record) -> Result<()> {
        record.at.get_or_insert_with(crate::clock::now);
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

fn last_byte(path: &Path) -> std::io::Result<Option<u8>> {
    use std::io::{Seek, SeekFrom};
    let mut file = File::open(path)?;
    if file.metadata()?.len() == 0 {
        return Ok(None);
    }
    file.seek(SeekFrom::End(-1))?;
    let mut byte = [0u8];
    std::io::Read::read_exact(&mut file, &mut byte)?;
    Ok(Some(byte[0]))
}

fn apply(entries: &mut BTreeMap<(String, String), Entry>, record: &Record) {
    let entry = entries.entry((record.name.clone(), record.hash.clone())).or_insert_with(|| Entry {
        name: record.name.clone(),
        hash: record.hash.clone(),
        state: State::Queued,
        attempts: 0,
        completed: 0,
        error: None,
        job: None,
        job_state: None,
        source: None,
        queued_at: None,
        started_at: None,
        finished_at: None,
        duration_s: None,
    });
    entry.state = record.state;
    if record.source.is_some() {
        entry.source = record.source.clone();
    }
    if entry.queued_at.is_none() {
        entry.queued_at = record.at.clone();
    }
    // A start is a Running record for a new job (local runs before job ids: every Running).
    let new_job = record.job.is_none() || record.job != entry.job;
    if record.job.is_some() {
        entry.job = record.job.clone();
    }
    if record.job_state.is_some() {
        entry.job_state = record.job_state;
    }
    match record.state {
        State::Running if new_job => {
            entry.attempts += 1;
            entry.started_at = record.at.clone();
            entry.finished_at = None;
            entry.duration_s = None;
        }
        State::Running => {}
        State::Done | State::Failed => {
            if record.state == State::Done {
                entry.completed += 1;
                entry.error = None;
            } else {
                entry.error = record.error.clone();
            }
            entry.finished_at = record.at.clone();
            let seconds = |t: &Option<String>| t.as_deref().and_then(crate::clock::parse);
            entry.duration_s = seconds(&entry.started_at)
                .zip(seconds(&entry.finished_at))
                .map(|(start, end)| ((end - start).max(0.0) * 1000.0).round() / 1000.0);
        }
        State::Superseded => {}
        State::Queued => {
            if record.error.is_some() {
                entry.error = record.error.clone();
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn record(name: &str, hash: &str, state: State) -> Record {
        Record::new(name, hash, state)
    }

    #[test]
    fn replay_counts_attempts_and_completions_and_skips_a_torn_line() {
        let dir = std::env::temp_dir().join(format!("symlight-journal-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        {
            let mut journal = Journal::open(&dir).unwrap();
            for state in [State::Queued, State::Running, State::Running, State::Done] {
                journal.record(record("a", "1", state)).unwrap();
            }
            journal.record(Record { error: Some("bad frame".into()), ..record("b", "2", State::Failed) }).unwrap();
        }
        // A crash while appending leaves half a line.
        let path = Journal::path_in(&dir);
        let mut file = OpenOptions::new().append(true).open(&path).unwrap();
        file.write_all(br#"{"name":"a","hash":"1","sta"#).unwrap();
        drop(file);
        let entries = Journal::read(&dir).unwrap();
        assert_eq!(entries.len(), 2);
        let a = entries.iter().find(|e| e.name == "a").unwrap();
        assert_eq!((a.state, a.attempts, a.completed), (State::Done, 2, 1));
        let b = entries.iter().find(|e| e.name == "b").unwrap();
        assert_eq!((b.state, b.error.as_deref()), (State::Failed, Some("bad frame")));
        // And the journal opens again for appending after the torn line.
        let mut journal = Journal::open(&dir).unwrap();
        journal.record(record("c", "3", State::Queued)).unwrap();
        assert_eq!(Journal::read(&dir).unwrap().len(), 3);
        std::fs::remove_dir_all(&dir).unwrap();
    }

    /// The typed job id and state read and write the journal's words.
    #[test]
    fn job_ids_and_states_round_trip_through_the_journal_format() {
        let record = Record {
            job: Some(JobId::new("slurm", "4711")),
            job_state: Some(JobState::Retrying),
            ..record("a", "1", State::Queued)
        };
        let line = serde_json::to_string(&record).unwrap();
        assert!(line.contains(r#""job":"slurm:4711""#) && line.contains(r#""job_state":"retrying""#), "{line}");
        assert_eq!(serde_json::from_str::<Record>(&line).unwrap(), record);
        // An OpenCue id holds colons of its own: only the first one separates the executor.
        assert_eq!(JobId::try_from("opencue:a:b".to_string()).unwrap(), JobId::new("opencue", "a:b"));
        assert!(JobId::try_from("nocolon".to_string()).is_err());
    }
}
