//! The watcher end to end: sets written slowly in random order, the watcher SIGKILLed at random
//! moments and restarted, and still every valid set ingested exactly once; bad sets failed with
//! their reasons; the same in poll mode.

use std::ffi::OsStr;
use std::fs;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::thread;
use std::time::{Duration, Instant};

use symlight_core::scene::{render, Rng, SceneSpec};

use crate::util::*;

/// One capture set's files (name → bytes), with the manifest renamed to `name`.
pub(crate) fn set_files(template: &Path, name: &str) -> Vec<(String, Vec<u8>)> {
    let mut files = Vec::new();
    for entry in fs::read_dir(template).unwrap() {
        let path = entry.unwrap().path();
        let file = path.file_name().unwrap().to_string_lossy().into_owned();
        let mut bytes = fs::read(&path).unwrap();
        if file == "capture.json" {
            bytes = String::from_utf8(bytes).unwrap().replace("\"test_shot\"", &format!("\"{name}\"")).into_bytes();
        }
        files.push((file, bytes));
    }
    files
}

/// Write sets into `root` slowly: each file in three pieces with pauses, files in random order,
/// the manifest first for even sets and last for odd ones.
fn write_slowly(root: PathBuf, template: PathBuf, count: usize, seed: u64) -> thread::JoinHandle<()> {
    thread::spawn(move || {
        let mut rng = Rng(seed);
        for n in 0..count {
            let name = format!("set{n:03}");
            let dir = root.join(&name);
            fs::create_dir_all(&dir).unwrap();
            let mut files = set_files(&template, &name);
            for i in (1..files.len()).rev() {
                files.swap(i, rng.below(i as u64 + 1) as usize);
            }
            let manifest = files.iter().position(|(f, _)| f == "capture.json").unwrap();
            let m = files.remove(manifest);
            if n % 2 == 0 {
                files.insert(0, m);
            } else {
                files.push(m);
            }
            for (file, bytes) in files {
                let path = dir.join(file);
                let third = bytes.len() / 3;
                let mut out = fs::File::create(&path).unwrap();
                for piece in [&bytes[..third], &bytes[third..2 * third], &bytes[2 * third..]] {
                    std::io::Write::write_all(&mut out, piece).unwrap();
                    out.sync_data().unwrap();
                    thread::sleep(Duration::from_millis(rng.below(4)));
                }
            }
        }
    })
}

fn start(root: &Path, out: &Path, poll: bool) -> Child {
    start_settling(root, out, poll, "0.3")
}

fn start_settling(root: &Path, out: &Path, poll: bool, settle: &str) -> Child {
    let mut args: Vec<&OsStr> = vec![
        "watch".as_ref(),
        root.as_os_str(),
        "--out".as_ref(),
        out.as_os_str(),
        "--settle".as_ref(),
        settle.as_ref(),
        "--give-up".as_ref(),
        "2".as_ref(),
    ];
    if poll {
        args.push("--poll=0.1".as_ref());
    }
    Command::new(env!("CARGO_BIN_EXE_symlight"))
        .args(args)
        .env_clear()
        .env("PATH", std::env::var_os("PATH").unwrap_or_default())
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .unwrap()
}

pub(crate) fn status(out: &Path) -> Vec<serde_json::Value> {
    let output = symlight([OsStr::new("status"), out.as_os_str(), "--json".as_ref()]);
    if !output.status.success() {
        return Vec::new();
    }
    let value: serde_json::Value = serde_json::from_slice(&output.stdout).unwrap();
    value["sets"].as_array().unwrap().clone()
}

pub(crate) fn terminate(mut child: Child) {
    let _ = Command::new("kill").args(["-TERM", &child.id().to_string()]).status();
    let deadline = Instant::now() + Duration::from_secs(30);
    while Instant::now() < deadline {
        if child.try_wait().unwrap().is_some() {
            return;
        }
        thread::sleep(Duration::from_millis(50));
    }
    let _ = child.kill();
    panic!("the watcher did not stop on SIGTERM");
}

pub(crate) fn template() -> tempfile::TempDir {
    let dir = temp();
    let scene = render(&SceneSpec::two_fixtures(40, 24, 5));
    write_capture(dir.path(), &scene, &swap_pair(), &Default::default());
    dir
}

/// Run the burst with `kills` SIGKILLs at random moments, then let the watcher finish.
fn burst(count: usize, kills: usize, poll: bool, seed: u64) {
    let template = template();
    let root = temp();
    let out = temp();
    let writer = write_slowly(root.path().to_path_buf(), template.path().to_path_buf(), count, seed);
    let mut rng = Rng(seed ^ 0xdead);
    for _ in 0..kills {
        let mut child = start(root.path(), out.path(), poll);
        thread::sleep(Duration::from_millis(150 + rng.below(500)));
        child.kill().unwrap(); // SIGKILL
        child.wait().unwrap();
    }
    writer.join().unwrap();
    let child = start(root.path(), out.path(), poll);
    let deadline = Instant::now() + Duration::from_secs(240);
    loop {
        let sets = status(out.path());
        let done = sets.iter().filter(|s| s["state"] == "done").count();
        if done >= count {
            break;
        }
        assert!(Instant::now() < deadline, "only {done} of {count} sets done: {sets:?}");
        thread::sleep(Duration::from_millis(200));
    }
    terminate(child);
    let sets = status(out.path());
    assert_eq!(sets.len(), count, "one version per set: {sets:?}");
    for set in &sets {
        assert_eq!((set["state"].as_str(), set["completed"].as_u64()), (Some("done"), Some(1)), "{set}");
    }
    for n in 0..count {
        let name = format!("set{n:03}");
        let dir = out.path().join(&name);
        let solved = symlight_core::io::read_solved(&dir.join(format!("{name}.exr"))).unwrap();
        assert_eq!(solved.manifest.name, name);
        assert!(dir.join(format!("{name}.usda")).is_file());
        assert!(!dir.join("ERROR.txt").exists());
    }
    assert!(!out.path().join(".symlight/versions").exists(), "a set was ingested twice");
    for n in [0, count / 2, count - 1] {
        let rig = out.path().join(format!("set{n:03}/set{n:03}.usda"));
        assert_eq!(crate::usd::check_rig(&rig, true)["errors"], serde_json::json!([]), "{}", rig.display());
    }
}

#[test]
fn a_burst_of_200_slow_sets_survives_20_kills_exactly_once() {
    burst(200, 20, false, 1);
}

#[test]
fn poll_mode_passes_the_same_test() {
    burst(60, 5, true, 2);
}

/// A set written elsewhere and moved in whole starts at once (its files' own times show them
/// unchanged for longer than `--settle`); one written in place still waits the settle out.
#[test]
fn a_set_moved_in_whole_is_ready_at_first_sight() {
    let template = template();
    let (staging, root, out) = (temp(), temp(), temp());
    let write = |dir: &Path, name: &str| {
        fs::create_dir_all(dir).unwrap();
        for (file, bytes) in set_files(template.path(), name) {
            fs::write(dir.join(file), bytes).unwrap();
        }
    };
    let settle = Duration::from_secs(3);
    write(&staging.path().join("moved"), "moved");
    thread::sleep(settle + Duration::from_millis(200));
    let child = start_settling(root.path(), out.path(), false, "3");
    write(&root.path().join("in_place"), "in_place");
    fs::rename(staging.path().join("moved"), root.path().join("moved")).unwrap();
    let moved_at = Instant::now();
    let state = |name: &str| {
        let sets = status(out.path());
        sets.iter().find(|s| s["name"] == name).map(|s| s["state"].as_str().unwrap_or_default().to_string())
    };
    while state("moved").as_deref() != Some("done") {
        assert!(moved_at.elapsed() < Duration::from_secs(60), "{:?}", status(out.path()));
        thread::sleep(Duration::from_millis(50));
    }
    let took = moved_at.elapsed();
    assert!(took < settle, "the moved set took {took:?}, no sooner than the settle of {settle:?}");
    assert_eq!(state("in_place"), None, "the set written in place started before its settle ({took:?})");
    while state("in_place").as_deref() != Some("done") {
        assert!(moved_at.elapsed() < Duration::from_secs(60), "{:?}", status(out.path()));
        thread::sleep(Duration::from_millis(50));
    }
    assert!(moved_at.elapsed() >= settle, "the set written in place was ingested before its settle");
    terminate(child);
}

#[test]
fn bad_sets_fail_with_their_reasons_and_are_retried_when_fixed() {
    let template = template();
    let root = temp();
    let out = temp();
    let put = |name: &str, edit: &dyn Fn(&Path)| {
        let dir = root.path().join(name);
        fs::create_dir_all(&dir).unwrap();
        for (file, bytes) in set_files(template.path(), name) {
            fs::write(dir.join(file), bytes).unwrap();
        }
        edit(&dir);
    };
    put("broken_json", &|d| fs::write(d.join("capture.json"), "{ \"symlight\": 1, \"frames\": [").unwrap());
    put("missing_frame", &|d| fs::remove_file(d.join("B.exr")).unwrap());
    put("corrupt_frame", &|d| {
        let bytes = fs::read(d.join("B.exr")).unwrap();
        fs::write(d.join("B.exr"), &bytes[..bytes.len() / 2]).unwrap();
    });
    put("size_mismatch", &|d| {
        let other = render(&SceneSpec::two_fixtures(20, 24, 5));
        symlight_core::io::write_rgb(&d.join("B.exr"), &other.fixtures[0], &tag()).unwrap();
    });
    put("escaping", &|d| {
        let text = fs::read_to_string(d.join("capture.json")).unwrap().replace("\"B.exr\"", "\"../B.exr\"");
        fs::write(d.join("capture.json"), text).unwrap();
    });
    put("good", &|_| {});
    let child = start(root.path(), out.path(), false);
    let deadline = Instant::now() + Duration::from_secs(60);
    while status(out.path()).iter().filter(|s| s["state"] == "done" || s["state"] == "failed").count() < 6 {
        assert!(Instant::now() < deadline, "{:?}", status(out.path()));
        thread::sleep(Duration::from_millis(100));
    }
    let error = |name: &str| fs::read_to_string(out.path().join(name).join("ERROR.txt")).unwrap_or_default();
    assert!(error("broken_json").contains("not valid JSON"), "{}", error("broken_json"));
    assert!(error("missing_frame").contains("frames still missing") && error("missing_frame").contains("B.exr"));
    assert!(
        error("corrupt_frame").contains("B.exr") && error("corrupt_frame").contains("not a readable"),
        "{}",
        error("corrupt_frame")
    );
    assert!(error("size_mismatch").contains("frames of one capture must match"), "{}", error("size_mismatch"));
    assert!(error("escaping").contains("leaves the manifest's folder"), "{}", error("escaping"));
    assert!(error("good").is_empty() && out.path().join("good/good.usda").is_file());
    // The watcher keeps going: fixing a set makes a new version, which is ingested.
    fs::write(root.path().join("missing_frame/B.exr"), fs::read(template.path().join("B.exr")).unwrap()).unwrap();
    while !out.path().join("missing_frame/missing_frame.usda").is_file() {
        assert!(Instant::now() < deadline, "the fixed set was not retried: {:?}", status(out.path()));
        thread::sleep(Duration::from_millis(100));
    }
    terminate(child);
    let sets = status(out.path());
    let versions: Vec<_> = sets.iter().filter(|s| s["name"] == "missing_frame").collect();
    assert_eq!(versions.len(), 2, "the failed and the fixed version: {versions:?}");
    assert!(!out.path().join("missing_frame/ERROR.txt").exists());
}
