//! The watcher as a TD runs it unattended: it takes `ingest`'s options and a set's own
//! looks.json, refuses a second folder claiming a live name, clears a failure once the set is
//! fixed, says in `status` where each set came from, when, and whether the watcher still runs,
//! and logs one plain line per finished set into a redirected log.

use std::fs;
use std::path::Path;
use std::process::{Child, Command, Stdio};
use std::thread;
use std::time::{Duration, Instant};

use crate::util::*;
use crate::watch::{set_files, template, terminate};

/// Start `symlight watch ROOT --out OUT` with `extra` flags, stderr into `log`.
fn start(root: &Path, out: &Path, log: &Path, extra: &[&str]) -> Child {
    Command::new(env!("CARGO_BIN_EXE_symlight"))
        .args(["watch".as_ref(), root.as_os_str(), "--out".as_ref(), out.as_os_str()])
        .args(["--settle", "0.3", "--give-up", "2"])
        .args(extra)
        .env_clear()
        .env("PATH", std::env::var_os("PATH").unwrap_or_default())
        .stdout(Stdio::null())
        .stderr(fs::File::create(log).unwrap())
        .spawn()
        .unwrap()
}

fn status(out: &Path) -> serde_json::Value {
    serde_json::from_str(&succeeds(&symlight(["status".as_ref(), out.as_os_str(), "--json".as_ref()]))).unwrap()
}

/// Wait until `ready` holds of the status, or fail after a minute showing it.
fn wait_for(out: &Path, what: &str, ready: impl Fn(&serde_json::Value) -> bool) -> serde_json::Value {
    let deadline = Instant::now() + Duration::from_secs(60);
    loop {
        if out.join(".symlight/journal.jsonl").exists() {
            let status = status(out);
            if ready(&status) {
                return status;
            }
            assert!(Instant::now() < deadline, "{what}: {status:#}");
        }
        thread::sleep(Duration::from_millis(100));
    }
}

fn sets<'a>(status: &'a serde_json::Value, name: &str) -> Vec<&'a serde_json::Value> {
    status["sets"].as_array().unwrap().iter().filter(|s| s["name"] == name).collect()
}

/// Copy the template set into `root/folder`, its manifest naming `name`.
fn put(template: &Path, root: &Path, folder: &str, name: &str) -> std::path::PathBuf {
    let dir = root.join(folder);
    fs::create_dir_all(&dir).unwrap();
    for (file, bytes) in set_files(template, name) {
        fs::write(dir.join(file), bytes).unwrap();
    }
    dir
}

#[test]
fn the_watcher_applies_looks_refuses_collisions_clears_fixed_failures_and_reports_itself() {
    let template = template();
    let (root, out, logs) = (temp(), temp(), temp());
    let default_looks = logs.path().join("default-looks.json");
    fs::write(&default_looks, r#"{"symlight": 1, "looks": {"dusk": {"key": {"gain": 0.5}}}}"#).unwrap();
    // A set with its own looks, one taking the watcher's default, one whose manifest is
    // schema-invalid (filed under its declared name), and the owner of a name.
    let own = put(template.path(), root.path(), "own_looks", "shot010_take01");
    fs::write(own.join("looks.json"), r#"{"symlight": 1, "looks": {"warm": {"key": {"gain": 2}}}}"#).unwrap();
    put(template.path(), root.path(), "shot030", "shot030_take01");
    let broken = put(template.path(), root.path(), "folder_of_broken", "shot040_take01");
    let manifest = broken.join("capture.json");
    let good_text = fs::read_to_string(&manifest).unwrap();
    fs::write(&manifest, good_text.replacen("\"frames\"", "\"colour_typo\": 1, \"frames\"", 1)).unwrap();

    let log = logs.path().join("watch.log");
    let child = start(root.path(), out.path(), &log, &["--looks", default_looks.to_str().unwrap(), "--no-align"]);
    let status = wait_for(out.path(), "three sets settled", |s| {
        ["shot010_take01", "shot030_take01", "shot040_take01"]
            .iter()
            .all(|n| sets(s, n).iter().any(|e| e["state"] == "done" || e["state"] == "failed"))
    });

    // Looks: the set's own file wins; the default applies to the others.
    let rig = |name: &str| fs::read_to_string(out.path().join(name).join(format!("{name}.usda"))).unwrap();
    assert!(rig("shot010_take01").contains("\"warm\"") && !rig("shot010_take01").contains("\"dusk\""));
    assert!(out.path().join("shot010_take01/shot010_take01.warm.png").is_file());
    assert!(rig("shot030_take01").contains("\"dusk\""), "{}", rig("shot030_take01"));

    // Status: the source, the times and the duration of each set, a live watcher.
    let done = sets(&status, "shot030_take01")[0];
    assert_eq!(done["state"], "done");
    assert!(done["source"].as_str().unwrap().ends_with("shot030/capture.json"), "{done}");
    for time in ["queued_at", "started_at", "finished_at"] {
        let text = done[time].as_str().unwrap_or_default();
        assert!(text.len() == 24 && text.starts_with("20") && text.ends_with('Z'), "{time}: {done}");
    }
    let seconds = done["duration_s"].as_f64().unwrap();
    assert!(seconds > 0.0 && seconds < 60.0, "{done}");
    assert_eq!(status["watcher"]["alive"], true, "{status:#}");
    assert!(status["watcher"]["pid"].as_u64().unwrap() > 0 && status["watcher"]["version"].is_string());

    // A failure that parses as JSON is filed under the manifest's name, not its folder's.
    let failed = sets(&status, "shot040_take01");
    assert_eq!(failed.len(), 1, "{status:#}");
    assert_eq!(failed[0]["state"], "failed");
    assert!(fs::read_to_string(out.path().join("shot040_take01/ERROR.txt")).unwrap().contains("colour_typo"));
    assert!(!out.path().join("folder_of_broken").exists());

    // A second folder naming a live capture is refused, naming both folders; the live outputs stay.
    let live = fs::read(out.path().join("shot030_take01/shot030_take01.exr")).unwrap();
    let reshoot = put(template.path(), root.path(), "reshoot", "shot030_take01");
    fs::write(reshoot.join("looks.json"), r#"{"symlight": 1, "looks": {"other": {"key": {"gain": 3}}}}"#).unwrap();
    let status = wait_for(out.path(), "the reshoot refused", |s| sets(s, "shot030_take01").len() == 2);
    let refused = sets(&status, "shot030_take01").into_iter().find(|e| e["state"] == "failed").cloned();
    let refused = refused.unwrap_or_else(|| panic!("{status:#}"));
    assert!(refused["source"].as_str().unwrap().ends_with("reshoot/capture.json"));
    let error = fs::read_to_string(out.path().join("shot030_take01/ERROR.txt")).unwrap();
    let (owner, intruder) = (root.path().join("shot030"), reshoot.clone());
    assert!(error.contains(owner.to_str().unwrap()) && error.contains(intruder.to_str().unwrap()), "{error}");
    assert_eq!(fs::read(out.path().join("shot030_take01/shot030_take01.exr")).unwrap(), live);
    assert!(!rig("shot030_take01").contains("\"other\""));

    // Fixing the broken set: ingested, its failure superseded, its ERROR.txt gone.
    fs::write(&manifest, &good_text).unwrap();
    let status =
        wait_for(out.path(), "the fixed set", |s| sets(s, "shot040_take01").iter().any(|e| e["state"] == "done"));
    let states: Vec<_> = sets(&status, "shot040_take01").iter().map(|e| e["state"].clone()).collect();
    assert!(states.contains(&"superseded".into()) && !states.contains(&"failed".into()), "{states:?}");
    assert!(!out.path().join("shot040_take01/ERROR.txt").exists());
    // Renaming the reshoot takes it in under its own name and clears its refusal.
    let text = fs::read_to_string(reshoot.join("capture.json")).unwrap().replace("shot030_take01", "shot030_take02");
    fs::write(reshoot.join("capture.json"), text).unwrap();
    wait_for(out.path(), "the renamed reshoot", |s| sets(s, "shot030_take02").iter().any(|e| e["state"] == "done"));
    assert!(!out.path().join("shot030_take01/ERROR.txt").exists());

    terminate(child);
    let stopped = self::status(out.path());
    assert_eq!(stopped["watcher"]["alive"], false, "{stopped:#}");
    assert!(stopped["watcher"]["stopped_at"].is_string());
    let table = succeeds(&symlight(["status".as_ref(), out.path().as_os_str()]));
    assert!(table.lines().next().unwrap().contains("NOT RUNNING"), "{table}");

    // The log without -v: one plain line per finished set, no escape codes.
    let log = fs::read_to_string(&log).unwrap();
    assert!(!log.contains('\x1b'), "ANSI codes in a redirected log:\n{log}");
    let ingested = log.lines().filter(|l| l.contains(" INFO ingested set=")).count();
    assert_eq!(ingested, 4, "{log}");
    assert!(log.lines().any(|l| l.contains("set failed") && l.contains("shot030_take01")), "{log}");
}

/// A watcher killed with SIGKILL cannot say it stopped: status still shows it as not alive.
#[test]
fn a_killed_watcher_is_reported_not_alive() {
    let (root, out, logs) = (temp(), temp(), temp());
    let mut child = start(root.path(), out.path(), &logs.path().join("log"), &[]);
    let presence = out.path().join(".symlight/watcher.json");
    let deadline = Instant::now() + Duration::from_secs(30);
    while !presence.exists() {
        assert!(Instant::now() < deadline);
        thread::sleep(Duration::from_millis(50));
    }
    assert_eq!(status(out.path())["watcher"]["alive"], true);
    child.kill().unwrap();
    child.wait().unwrap();
    let after = status(out.path());
    assert_eq!(after["watcher"]["alive"], false, "{after:#}");
    assert!(after["watcher"]["stopped_at"].is_null());
}

/// `ingest` twice into the same place, the second without looks: only the second run's files.
#[test]
fn re_ingest_replaces_the_folder_as_a_unit() {
    let template = template();
    let (out, looks) = (temp(), temp());
    let manifest = template.path().join("capture.json");
    let looks = looks.path().join("looks.json");
    fs::write(&looks, r#"{"symlight": 1, "looks": {"warm": {"key": {"gain": 2}}}}"#).unwrap();
    let run = |extra: &[&std::ffi::OsStr]| {
        let mut args = vec!["ingest".as_ref(), manifest.as_os_str(), "--out".as_ref(), out.path().as_os_str()];
        args.extend_from_slice(extra);
        succeeds(&symlight(args));
    };
    run(&["--looks".as_ref(), looks.as_os_str()]);
    let dir = out.path().join("test_shot");
    assert!(dir.join("test_shot.warm.png").is_file());
    fs::write(dir.join("notes-from-an-earlier-run.txt"), "stale").unwrap();
    run(&[]);
    let mut files: Vec<String> =
        fs::read_dir(&dir).unwrap().map(|e| e.unwrap().file_name().to_string_lossy().into_owned()).collect();
    files.sort();
    assert_eq!(
        files,
        ["test_shot.beta.png", "test_shot.capture.json", "test_shot.exr", "test_shot.png", "test_shot.usda"],
        "only the second run's outputs"
    );
    let hidden: Vec<_> = fs::read_dir(out.path()).unwrap().map(|e| e.unwrap().file_name()).collect();
    assert_eq!(hidden.len(), 1, "no staging folder left: {hidden:?}");
    // A failed re-ingest leaves the earlier one as it was.
    let before = fs::read(dir.join("test_shot.exr")).unwrap();
    let bad_looks = template.path().join("bad-looks.json");
    fs::write(&bad_looks, r#"{"symlight": 1, "looks": {"warm": {"nobody": {"gain": 2}}}}"#).unwrap();
    fails(&symlight([
        "ingest".as_ref(),
        manifest.as_os_str(),
        "--out".as_ref(),
        out.path().as_os_str(),
        "--looks".as_ref(),
        bad_looks.as_os_str(),
    ]));
    assert_eq!(fs::read(dir.join("test_shot.exr")).unwrap(), before);
    assert_eq!(fs::read_dir(out.path()).unwrap().count(), 1);
}
