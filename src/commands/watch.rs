//! `symlight watch ROOT --out OUT` and `symlight status OUT [--json]`.

use std::io::{IsTerminal, Write};
use std::path::Path;
use std::sync::Arc;
use std::time::Duration;

use anyhow::Context;
use symlight_ingest::IngestJob;
use symlight_watcher::executor::{Executor, Local};
use symlight_watcher::journal::Journal;
use symlight_watcher::opencue::{OpenCue, OpenCueOptions};
use symlight_watcher::presence::Presence;
use symlight_watcher::slurm::{Slurm, SlurmOptions};
use symlight_watcher::{stop_on_signals, watch, Config, Progress};

use crate::cli::{ExecutorKind, WatchArgs};

pub fn run(args: &WatchArgs) -> anyhow::Result<()> {
    anyhow::ensure!(args.root.is_dir(), "{}: not a folder", args.root.display());
    let seconds = |s: f64, flag: &str| {
        anyhow::ensure!(s.is_finite() && s >= 0.0, "{flag}: seconds must be a non-negative number");
        Ok(Duration::from_secs_f64(s))
    };
    let config = Config {
        root: args.root.clone(),
        out: args.out.clone(),
        poll: args.poll.map(|s| seconds(s, "--poll")).transpose()?,
        jobs: args.jobs.max(1),
        quiet: seconds(args.settle, "--settle")?,
        give_up: seconds(args.give_up, "--give-up")?,
        retries: args.retries,
        retry_backoff: seconds(args.retry_backoff, "--retry-backoff")?,
        looks: args.ingest.looks.as_ref().map(|l| absolute(l, "--looks")).transpose()?,
    };
    std::fs::create_dir_all(&args.out).with_context(|| format!("cannot create {}", args.out.display()))?;
    let out = args.out.canonicalize().with_context(|| format!("{}", args.out.display()))?;
    let jobs = out.join(".symlight").join("jobs");
    let command = match &args.farm_command {
        Some(command) => command.clone(),
        None => {
            let exe = std::env::current_exe().context("cannot find this binary's path for the farm command")?;
            vec![exe.to_string_lossy().into_owned(), "ingest".into()]
        }
    };
    // A farm job ingests as this watcher would: the same solve flags (the looks file comes with
    // each job).
    let command = [command, args.ingest.solve.to_args()].concat();
    let executor: Arc<dyn Executor> = match args.executor {
        ExecutorKind::Local => Arc::new(Local::new(Arc::new(IngestJob { options: args.ingest.options() }))),
        ExecutorKind::Slurm => Arc::new(
            Slurm::new(SlurmOptions {
                command,
                jobs,
                partition: args.partition.clone(),
                account: args.account.clone(),
                cpus: args.cpus_per_job,
                memory: args.mem_per_job.clone(),
                extra: args.sbatch_args.clone(),
            })
            .map_err(|e| anyhow::anyhow!("--executor slurm: {e}"))?,
        ),
        ExecutorKind::Opencue => Arc::new(
            OpenCue::new(OpenCueOptions {
                command,
                jobs,
                python: args.opencue_python.clone(),
                show: args.opencue_show.clone(),
                cores: args.cpus_per_job.unwrap_or(2) as f32,
                memory: args.mem_per_job.as_ref().map(|m| m.to_lowercase()),
                service: args.opencue_service.clone(),
                dry_run: args.opencue_dry_run,
            })
            .map_err(|e| anyhow::anyhow!("--executor opencue: {e}"))?,
        ),
    };
    // Farm jobs read the manifests by path: give them absolute ones.
    let config =
        Config { root: args.root.canonicalize().with_context(|| format!("{}", args.root.display()))?, out, ..config };
    let interactive = std::io::stderr().is_terminal();
    let mut show = |p: &Progress| {
        if interactive {
            eprint!("\r{} done, {} in flight, {} queued, {} failed   ", p.done, p.in_flight, p.queued, p.failed);
            let _ = std::io::stderr().flush();
        }
    };
    watch(&config, executor, stop_on_signals()?, &mut show)?;
    if interactive {
        eprintln!();
    }
    Ok(())
}

/// A file given on the command line, absolute (farm jobs run elsewhere), checked to exist.
fn absolute(path: &Path, flag: &str) -> anyhow::Result<std::path::PathBuf> {
    path.canonicalize().with_context(|| format!("{flag} {}", path.display()))
}

pub fn status(out: &Path, json: bool) -> anyhow::Result<()> {
    anyhow::ensure!(Journal::path_in(out).exists(), "{}: no watcher journal here", out.display());
    let entries = Journal::read(out)?;
    let presence = Presence::read(out);
    let alive = presence.as_ref().is_some_and(Presence::alive);
    if json {
        let mut watcher = serde_json::to_value(&presence)?;
        if let Some(object) = watcher.as_object_mut() {
            object.insert("alive".into(), alive.into());
        }
        println!("{}", serde_json::to_string_pretty(&serde_json::json!({ "watcher": watcher, "sets": entries }))?);
        return Ok(());
    }
    match &presence {
        Some(p) if alive => {
            println!("watcher: running (pid {}, version {}), last scan {}", p.pid, p.version, p.last_scan_at)
        }
        Some(p) => println!(
            "watcher: NOT RUNNING (pid {} {}; last scan {})",
            p.pid,
            p.stopped_at.as_ref().map_or_else(|| "is gone".to_string(), |t| format!("stopped at {t}")),
            p.last_scan_at
        ),
        None => println!("watcher: NOT RUNNING (no watcher has recorded itself here)"),
    }
    println!(
        "{:<32} {:<16} {:<10} {:>8} {:>9}  {:<18} {:<10} {:<24} {:>9}  source",
        "set", "hash", "state", "attempts", "completed", "job", "job state", "finished", "seconds"
    );
    for e in &entries {
        let state = serde_json::to_value(e.state)?.as_str().unwrap_or("?").to_string();
        let job = e.job.as_ref().map_or("-".to_string(), ToString::to_string);
        let job_state = e.job_state.map_or("-", |s| s.label());
        let finished = e.finished_at.as_deref().unwrap_or("-");
        let seconds = e.duration_s.map_or("-".to_string(), |s| format!("{s:.1}"));
        let source = e.source.as_ref().map_or("-".to_string(), |s| s.display().to_string());
        println!(
            "{:<32} {:<16} {state:<10} {:>8} {:>9}  {job:<18} {job_state:<10} {finished:<24} {seconds:>9}  {source}",
            e.name, e.hash, e.attempts, e.completed
        );
    }
    Ok(())
}
