//! The watcher as a farm dispatcher: a real single-node Slurm on loopback (`tests/farm/slurm-cluster`:
//! munge, slurmctld, slurmd, started and stopped by each test), and OpenCue job specs built by
//! OpenCue's own client libraries in the test venv.

use std::collections::HashMap;
use std::ffi::OsStr;
use std::fs;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Output, Stdio};
use std::thread;
use std::time::{Duration, Instant};

use crate::util::temp;
use crate::watch::{set_files, status, template, terminate};

fn repo() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

/// A Slurm cluster for one test; stopped when dropped.
struct Cluster {
    dir: tempfile::TempDir,
}

impl Cluster {
    fn start() -> Cluster {
        // A short path: munge's socket path must fit in sockaddr_un.
        let dir = tempfile::Builder::new().prefix("slurm").tempdir_in("/tmp").unwrap();
        let output =
            Command::new(repo().join("tests/farm/slurm-cluster")).arg("start").arg(dir.path()).output().unwrap();
        assert!(
            output.status.success(),
            "the test Slurm cluster did not start (make setup installs slurm-wlm and munge):\n{}",
            String::from_utf8_lossy(&output.stderr)
        );
        Cluster { dir }
    }

    fn conf(&self) -> PathBuf {
        self.dir.path().join("slurm.conf")
    }

    /// Run a Slurm client command against this cluster.
    fn run(&self, program: &str, args: &[&str]) -> Output {
        Command::new(program).args(args).env("SLURM_CONF", self.conf()).output().unwrap()
    }
}

impl Drop for Cluster {
    fn drop(&mut self) {
        let _ = Command::new(repo().join("tests/farm/slurm-cluster")).arg("stop").arg(self.dir.path()).status();
    }
}

/// Write `count` complete sets (named `prefix000`, ...) into `root` at once.
fn write_sets(root: &Path, template: &Path, prefix: &str, count: usize) {
    for n in 0..count {
        let name = format!("{prefix}{n:03}");
        let dir = root.join(&name);
        fs::create_dir_all(&dir).unwrap();
        for (file, bytes) in set_files(template, &name) {
            fs::write(dir.join(file), bytes).unwrap();
        }
    }
}

/// Start the watcher with a farm executor.
fn start_watcher(root: &Path, out: &Path, extra: &[&str], env: &[(&str, &OsStr)]) -> Child {
    let mut args: Vec<&OsStr> = vec!["watch".as_ref(), root.as_os_str(), "--out".as_ref(), out.as_os_str()];
    args.extend(["--settle", "0.3", "--give-up", "5"].map(OsStr::new));
    args.extend(extra.iter().map(OsStr::new));
    Command::new(env!("CARGO_BIN_EXE_symlight"))
        .args(args)
        .env_clear()
        .env("PATH", std::env::var_os("PATH").unwrap_or_default())
        .envs(env.iter().copied())
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .unwrap()
}

fn by_state(sets: &[serde_json::Value]) -> HashMap<String, usize> {
    let mut counts = HashMap::new();
    for set in sets {
        *counts.entry(set["state"].as_str().unwrap_or("?").to_string()).or_default() += 1;
    }
    counts
}

/// Wait until `done` says yes, polling the watcher's status.
fn wait_for(out: &Path, what: &str, timeout: Duration, done: impl Fn(&[serde_json::Value]) -> bool) {
    let deadline = Instant::now() + timeout;
    loop {
        let sets = status(out);
        if done(&sets) {
            return;
        }
        assert!(Instant::now() < deadline, "timed out waiting for {what}: {:?}", by_state(&sets));
        thread::sleep(Duration::from_millis(100));
    }
}

#[test]
fn thirty_sets_through_slurm_exactly_once_through_two_kills_and_a_cancelled_job() {
    let cluster = Cluster::start();
    let (template, root, out) = (template(), temp(), temp());
    let count = 30;
    write_sets(root.path(), template.path(), "shot", count);
    let env = [("SLURM_CONF", cluster.conf().into_os_string())];
    let env: Vec<(&str, &OsStr)> = env.iter().map(|(k, v)| (*k, v.as_os_str())).collect();
    let flags = ["--executor", "slurm", "--jobs", "12", "--retry-backoff", "0.5"];
    let done = |n: usize| move |sets: &[serde_json::Value]| sets.iter().filter(|s| s["state"] == "done").count() >= n;

    // Kill the watcher twice while jobs are queued and running on the farm.
    for kill_after in [4, 12] {
        let mut watcher = start_watcher(root.path(), out.path(), &flags, &env);
        wait_for(out.path(), &format!("{kill_after} sets done"), Duration::from_secs(120), done(kill_after));
        watcher.kill().unwrap(); // SIGKILL
        watcher.wait().unwrap();
    }
    // Restart, and cancel one job that is still waiting on the farm.
    let watcher = start_watcher(root.path(), out.path(), &flags, &env);
    let deadline = Instant::now() + Duration::from_secs(60);
    let cancelled = loop {
        let queue = cluster.run("squeue", &["-h", "--states=PENDING", "-o", "%i %j"]);
        let text = String::from_utf8_lossy(&queue.stdout).into_owned();
        if let Some((id, name)) = text.lines().next().and_then(|l| l.split_once(' ')) {
            let scancel = cluster.run("scancel", &[id]);
            assert!(scancel.status.success(), "scancel {id}: {}", String::from_utf8_lossy(&scancel.stderr));
            break name.to_string();
        }
        assert!(Instant::now() < deadline, "no pending job to cancel");
        thread::sleep(Duration::from_millis(20));
    };
    wait_for(out.path(), "every set done", Duration::from_secs(240), done(count));
    terminate(watcher);

    let sets = status(out.path());
    assert_eq!(sets.len(), count, "one version per set: {:?}", by_state(&sets));
    // symlight-<name>-<hash>-<attempt>: the cancelled job's set ran twice, every other once.
    let cancelled_set = cancelled.strip_prefix("symlight-").and_then(|t| t.split('-').next()).unwrap().to_string();
    for set in &sets {
        let name = set["name"].as_str().unwrap();
        let attempts = if name == cancelled_set { 2 } else { 1 };
        assert_eq!(set["state"], "done", "{set}");
        assert_eq!(set["completed"], 1, "{set}");
        assert_eq!(set["attempts"], attempts, "{set}");
        assert!(set["job"].as_str().is_some_and(|j| j.starts_with("slurm:")), "{set}");
    }
    // Exactly one batch job per attempt, never a second submission of the same attempt.
    let scripts = fs::read_dir(out.path().join(".symlight/jobs")).unwrap().flatten();
    let scripts = scripts.filter(|e| e.path().extension() == Some(OsStr::new("sh"))).count();
    assert_eq!(scripts, count + 1, "batch scripts");
    let names = cluster.run("squeue", &["-h", "--states=all", "-o", "%j"]);
    let mut names: Vec<String> = String::from_utf8_lossy(&names.stdout).lines().map(String::from).collect();
    let total = names.len();
    names.sort();
    names.dedup();
    assert_eq!((total, names.len()), (count + 1, count + 1), "jobs the controller saw, and distinct names");
    for n in 0..count {
        let name = format!("shot{n:03}");
        let dir = out.path().join(&name);
        let solved = symlight_core::io::read_solved(&dir.join(format!("{name}.exr"))).unwrap();
        assert_eq!(solved.manifest.name, name);
        assert!(dir.join(format!("{name}.usda")).is_file() && !dir.join("ERROR.txt").exists(), "{name}");
    }
    assert!(!out.path().join(".symlight/versions").exists(), "a set was committed twice");
    for n in [0, count - 1] {
        let rig = out.path().join(format!("shot{n:03}/shot{n:03}.usda"));
        assert_eq!(crate::usd::check_rig(&rig, true)["errors"], serde_json::json!([]), "{}", rig.display());
    }
}

#[test]
fn a_set_whose_ingest_fails_on_the_farm_ends_failed_with_the_jobs_error() {
    let cluster = Cluster::start();
    let (template, root, out) = (template(), temp(), temp());
    write_sets(root.path(), template.path(), "good", 1);
    write_sets(root.path(), template.path(), "bad", 1);
    // Present and stable, so the watcher submits it; but not an EXR, so the ingest fails.
    fs::write(root.path().join("bad000/B.exr"), b"this is not an OpenEXR file").unwrap();
    let conf = cluster.conf().into_os_string();
    let env = [("SLURM_CONF", conf.as_os_str())];
    let flags = ["--executor", "slurm", "--retries", "1", "--retry-backoff", "0.2"];
    let watcher = start_watcher(root.path(), out.path(), &flags, &env);
    wait_for(out.path(), "both sets settled", Duration::from_secs(120), |sets| {
        sets.len() == 2 && sets.iter().all(|s| s["state"] == "done" || s["state"] == "failed")
    });
    terminate(watcher);
    let sets = status(out.path());
    let bad = sets.iter().find(|s| s["name"] == "bad000").unwrap();
    let good = sets.iter().find(|s| s["name"] == "good000").unwrap();
    assert_eq!((good["state"].as_str(), good["attempts"].as_u64()), (Some("done"), Some(1)), "{good}");
    assert_eq!((bad["state"].as_str(), bad["attempts"].as_u64()), (Some("failed"), Some(2)), "{bad}");
    let error = fs::read_to_string(out.path().join("bad000/ERROR.txt")).unwrap();
    assert!(error.contains("the ingest exited with status 1"), "{error}");
    assert!(error.contains("B.exr"), "the job's stderr, naming the file: {error}");
    assert!(error.contains("no retries left"), "{error}");
}

#[test]
fn opencue_job_specs_hold_the_ingest_command_one_frame_and_the_resources() {
    let python = crate::usd::python();
    let (template, root, out) = (template(), temp(), temp());
    write_sets(root.path(), template.path(), "cue", 2);
    // One set with its own looks: its job ingests with them; both get the watcher's solve flags.
    fs::write(root.path().join("cue000/looks.json"), r#"{"symlight": 1, "looks": {"warm": {"key": {"gain": 2}}}}"#)
        .unwrap();
    let flags = [
        "--working-space",
        "ACEScg",
        "--no-align",
        "--executor",
        "opencue",
        "--opencue-python",
        python.to_str().unwrap(),
        "--opencue-dry-run",
        "--opencue-show",
        "testshow",
        "--cpus-per-job",
        "3",
        "--mem-per-job",
        "6G",
    ];
    let watcher = start_watcher(root.path(), out.path(), &flags, &[]);
    wait_for(out.path(), "two jobs submitted", Duration::from_secs(60), |sets| {
        sets.len() == 2 && sets.iter().all(|s| s["state"] == "running")
    });
    terminate(watcher);
    let jobs = out.path().canonicalize().unwrap().join(".symlight/jobs");
    for set in status(out.path()) {
        let (name, hash) = (set["name"].as_str().unwrap(), set["hash"].as_str().unwrap());
        let tag = format!("symlight-{name}-{hash}-1");
        assert_eq!(set["job"], format!("opencue:{tag}"), "{set}");
        // Parsed by OpenCue's own client library, as Cuebot would receive it.
        let spec = jobs.join(format!("{tag}.xml"));
        let parsed =
            Command::new(&python).arg(repo().join("tests/farm/read_opencue_spec.py")).arg(&spec).output().unwrap();
        assert!(parsed.status.success(), "{}", String::from_utf8_lossy(&parsed.stderr));
        let spec: serde_json::Value = serde_json::from_slice(&parsed.stdout).unwrap();
        assert_eq!(spec["show"], "testshow");
        assert_eq!(spec["shot"], name);
        assert_eq!(spec["job"], tag);
        let layers = spec["layers"].as_array().unwrap();
        assert_eq!(layers.len(), 1, "one layer per set: {spec}");
        let layer = &layers[0];
        let script = jobs.join(format!("{tag}.sh"));
        assert_eq!(layer["cmd"], format!("/bin/sh {}", script.display()));
        assert_eq!((layer["range"].as_str(), layer["chunk"].as_str()), (Some("1"), Some("1")), "one frame: {layer}");
        assert_eq!((layer["cores"].as_str(), layer["memory"].as_str()), (Some("3.0"), Some("6g")), "{layer}");
        // The frame runs the contract command on this set's manifest, into its staging folder.
        let text = fs::read_to_string(&script).unwrap();
        let manifest = root.path().canonicalize().unwrap().join(name).join("capture.json");
        let staging = out.path().canonicalize().unwrap().join(".symlight/staging").join(format!("{name}-{hash}"));
        let mut command = format!(
            "{} ingest --working-space ACEScg --no-align {} --out {}",
            env!("CARGO_BIN_EXE_symlight"),
            manifest.display(),
            staging.display()
        );
        if name == "cue000" {
            command += &format!(" --looks {}", manifest.with_file_name("looks.json").display());
        }
        assert!(text.contains(&format!("{command}\n")), "{text}\nshould run: {command}");
    }
}
