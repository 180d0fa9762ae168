//! `symlight watch ROOT --out OUT` and `symlight status OUT [--json]`.

use std::path::Path;
use std::sync::Arc;
use std::time::Duration;

use symlight_core::solve::SolveOptions;
use symlight_watcher::journal::Journal;
use symlight_watcher::{stop_on_signals, watch, Config, Job};

/// The watcher's job: `symlight ingest` into the staging folder.
struct Ingest;

impl Job for Ingest {
    fn run(&self, manifest: &Path, staging: &Path) -> Result<(), String> {
        super::ingest::ingest_into(manifest, staging, None, &SolveOptions::default()).map_err(|e| format!("{e:#}"))
    }
}

pub fn run(root: &Path, out: &Path, poll: Option<f64>, jobs: usize, quiet: f64, give_up: f64) -> anyhow::Result<()> {
    anyhow::ensure!(root.is_dir(), "{}: not a folder", root.display());
    let seconds = |s: f64, flag: &str| {
        anyhow::ensure!(s.is_finite() && s >= 0.0, "{flag}: seconds must be a non-negative number");
        Ok(Duration::from_secs_f64(s))
    };
    let config = Config {
        root: root.to_path_buf(),
        out: out.to_path_buf(),
        poll: poll.map(|s| seconds(s, "--poll")).transpose()?,
        jobs: jobs.max(1),
        quiet: seconds(quiet, "--settle")?,
        give_up: seconds(give_up, "--give-up")?,
    };
    watch(&config, Arc::new(Ingest), stop_on_signals()?)?;
    Ok(())
}

pub fn status(out: &Path, json: bool) -> anyhow::Result<()> {
    anyhow::ensure!(Journal::path_in(out).exists(), "{}: no watcher journal here", out.display());
    let entries = Journal::read(out)?;
    if json {
        let sets: Vec<serde_json::Value> = entries
            .iter()
            .map(|e| {
                let mut v = serde_json::json!({"name": e.name, "hash": e.hash, "state": e.state, "attempts": e.attempts, "completed": e.completed});
                if let Some(error) = &e.error {
                    v["error"] = error.clone().into();
                }
                v
            })
            .collect();
        println!("{}", serde_json::to_string_pretty(&serde_json::json!({ "sets": sets }))?);
        return Ok(());
    }
    println!("{:<32} {:<16} {:<8} {:>8} {:>9}", "set", "hash", "state", "attempts", "completed");
    for e in &entries {
        let state = serde_json::to_value(e.state)?.as_str().unwrap_or("?").to_string();
        println!("{:<32} {:<16} {:<8} {:>8} {:>9}", e.name, e.hash, state, e.attempts, e.completed);
    }
    Ok(())
}
