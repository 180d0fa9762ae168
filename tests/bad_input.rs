//! Bad input: a named error, exit code 1, no panic, no output file, originals untouched.

use std::ffi::OsStr;
use std::fs;
use std::path::Path;

use symlight_core::io;
use symlight_core::scene::{compose, render, SceneSpec};

use crate::util::*;

/// A good capture in a fresh folder; returns (folder, manifest path).
fn good_capture() -> (tempfile::TempDir, std::path::PathBuf) {
    let dir = temp();
    let scene = render(&SceneSpec::two_fixtures(48, 32, 1));
    let manifest = write_capture(dir.path(), &scene, &swap_pair(), &Default::default());
    (dir, manifest)
}

/// The file cut to its first half (a copy interrupted, a card pulled early).
fn truncate(path: &Path) {
    let bytes = fs::read(path).unwrap();
    fs::write(path, &bytes[..bytes.len() / 2]).unwrap();
}

fn edit_manifest(manifest: &Path, edit: impl FnOnce(&mut serde_json::Value)) {
    let mut value: serde_json::Value = serde_json::from_str(&fs::read_to_string(manifest).unwrap()).unwrap();
    edit(&mut value);
    fs::write(manifest, value.to_string()).unwrap();
}

/// Snapshot of every file in the folder (name → bytes), to prove nothing was added or changed.
fn snapshot(dir: &Path) -> Vec<(String, Vec<u8>)> {
    let mut files: Vec<_> = fs::read_dir(dir)
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.is_file())
        .map(|p| (p.file_name().unwrap().to_string_lossy().into_owned(), fs::read(&p).unwrap()))
        .collect();
    files.sort();
    files
}

/// Solving must fail with a message containing every one of `expected`, writing nothing.
fn solve_fails(dir: &Path, manifest: &Path, expected: &[&str]) -> String {
    let before = snapshot(dir);
    let out = dir.join("solved.exr");
    let stderr = fails(&symlight([OsStr::new("solve"), manifest.as_os_str(), OsStr::new("-o"), out.as_os_str()]));
    for e in expected {
        assert!(stderr.contains(e), "expected {e:?} in: {stderr}");
    }
    assert_eq!(
        snapshot(dir),
        before,
        "the folder changed (an output or a temporary file was left, or an original was modified)"
    );
    stderr
}

#[test]
fn missing_frame_is_named() {
    let (dir, manifest) = good_capture();
    fs::remove_file(dir.path().join("B.exr")).unwrap();
    solve_fails(dir.path(), &manifest, &["B.exr", "file not found"]);
}

#[test]
fn truncated_frame_is_named() {
    let (dir, manifest) = good_capture();
    truncate(&dir.path().join("B.exr"));
    solve_fails(dir.path(), &manifest, &["B.exr", "not a readable"]);
}

/// A failed ingest leaves nothing behind: no set folder, no staging folder, and not the `--out`
/// folders it made to put them in (an `--out` that was there stays, as it was).
#[test]
fn a_failed_ingest_leaves_no_folder_it_made() {
    let (dir, manifest) = good_capture();
    truncate(&dir.path().join("B.exr"));
    let before = snapshot(dir.path());
    let ingest =
        |out: &Path| fails(&symlight([OsStr::new("ingest"), manifest.as_os_str(), "--out".as_ref(), out.as_os_str()]));
    let stderr = ingest(&dir.path().join("shots").join("day1"));
    assert!(stderr.contains("B.exr"), "the error names the truncated frame: {stderr}");
    assert!(!dir.path().join("shots").exists(), "the failed ingest left the folders it made for --out");
    assert_eq!(snapshot(dir.path()), before, "the failed ingest changed the capture's folder");
    let kept = dir.path().join("kept");
    fs::create_dir(&kept).unwrap();
    ingest(&kept);
    assert_eq!(fs::read_dir(&kept).unwrap().count(), 0, "the failed ingest left something in an existing --out");
}

#[test]
fn garbage_frame_is_named() {
    let (dir, manifest) = good_capture();
    fs::write(dir.path().join("A.exr"), b"this is not an image").unwrap();
    solve_fails(dir.path(), &manifest, &["A.exr", "not a readable"]);
}

#[test]
fn frames_of_different_sizes_are_refused() {
    let (dir, manifest) = good_capture();
    let other = compose(&render(&SceneSpec::two_fixtures(40, 32, 1)), &[FILL, KEY], false, 1.0);
    io::write_rgb(&dir.path().join("B.exr"), &other, &tag()).unwrap();
    solve_fails(dir.path(), &manifest, &["B.exr is 40x32 but", "A.exr is 48x32 (frames of one capture must match)"]);
}

#[test]
fn fixture_in_emit_but_not_in_fixtures_is_named() {
    let (dir, manifest) = good_capture();
    edit_manifest(&manifest, |m| m["frames"][1]["emit"]["rim"] = serde_json::json!([0.1, 0.2, 0.3]));
    solve_fails(dir.path(), &manifest, &["capture.json", "/frames/1/emit: fixture \"rim\" is not in \"fixtures\""]);
}

#[test]
fn identical_colours_leave_nothing_to_solve() {
    let (dir, manifest) = good_capture();
    edit_manifest(&manifest, |m| {
        for k in 0..2 {
            m["frames"][k]["emit"] = serde_json::json!({"key": KEY, "fill": KEY});
        }
    });
    solve_fails(dir.path(), &manifest, &["capture.json", "fixtures key and fill cannot be told apart"]);
}

#[test]
fn a_schedule_that_cannot_separate_two_of_three_fixtures_names_them() {
    let (dir, manifest) = good_capture();
    let rim = [0.2, 0.6, 0.1];
    edit_manifest(&manifest, |m| {
        m["fixtures"] = serde_json::json!(["key", "fill", "rim"]);
        // key and fill always wear the same gel; a third frame does not help them.
        m["frames"][0]["emit"] = serde_json::json!({"key": KEY, "fill": KEY, "rim": rim});
        m["frames"][1]["emit"] = serde_json::json!({"key": rim, "fill": rim, "rim": KEY});
        m["frames"]
            .as_array_mut()
            .unwrap()
            .push(serde_json::json!({"image": "A.exr", "emit": {"key": FILL, "fill": FILL, "rim": FILL}}));
    });
    let stderr = solve_fails(dir.path(), &manifest, &["capture.json", "fixtures key and fill cannot be told apart"]);
    assert!(!stderr.contains("rim cannot"), "{stderr}");
}

#[test]
fn non_finite_pixels_are_counted_and_refused_unless_allowed() {
    let (dir, manifest) = good_capture();
    let a_path = dir.path().join("A.exr");
    let mut a = io::read_rgb(&a_path).unwrap();
    a.channels[1][5 * 48 + 7] = f32::NAN;
    a.channels[0][9 * 48 + 2] = f32::INFINITY;
    write_frame_unchecked(&a_path, &a);
    solve_fails(dir.path(), &manifest, &["A.exr", "2 samples are NaN or infinite (first at pixel 7,5)"]);

    let out = dir.path().join("solved.exr");
    succeeds(&symlight([
        OsStr::new("solve"),
        manifest.as_os_str(),
        "-o".as_ref(),
        out.as_os_str(),
        "--allow-non-finite".as_ref(),
    ]));
    let solved = io::read_solved(&out).unwrap();
    for plane in solved.beta.channels.iter().chain(&solved.reflectance.channels) {
        assert!(plane.iter().all(|v| v.is_finite()), "NaN in the output");
    }
    // An invalid pixel is unlit (S = 0): flagged, and its shares filled in from its neighbours.
    let p = 5 * 48 + 7;
    assert_eq!(solved.reflectance.channels[0][p], 0.0);
    assert_eq!(solved.beta_sigma.as_ref().unwrap().channels[0][p], 1.0, "an invalid pixel is flagged");
    let neighbours = (solved.beta.channels[0][p - 1] + solved.beta.channels[0][p + 1]) / 2.0;
    assert!((solved.beta.channels[0][p] - neighbours).abs() < 0.05, "filled from its neighbours");
}

#[test]
fn schema_violation_says_where() {
    let (dir, manifest) = good_capture();
    edit_manifest(&manifest, |m| m["frames"][0]["emit"]["fill"] = serde_json::json!([0.1, 0.2]));
    solve_fails(dir.path(), &manifest, &["capture.json: schema violation at /frames/0/emit/fill"]);
    edit_manifest(&manifest, |m| m["frames"][0]["emit"]["fill"] = serde_json::json!([0.1, 0.2, 0.3]));
    edit_manifest(&manifest, |m| m["symlight"] = 2.into());
    solve_fails(dir.path(), &manifest, &["schema violation at /symlight"]);
}

#[test]
fn broken_json_is_named() {
    let (dir, manifest) = good_capture();
    fs::write(&manifest, "{ \"symlight\": 1, ").unwrap();
    solve_fails(dir.path(), &manifest, &["capture.json: not valid JSON"]);
}

#[test]
fn paths_escaping_the_folder_are_refused() {
    let (dir, manifest) = good_capture();
    let outside = temp();
    fs::copy(dir.path().join("B.exr"), outside.path().join("B.exr")).unwrap();
    let outside_b = outside.path().join("B.exr");
    for (path, why) in [("../B.exr", "leaves the manifest's folder"), (outside_b.to_str().unwrap(), "is absolute")] {
        edit_manifest(&manifest, |m| m["frames"][1]["image"] = path.into());
        solve_fails(dir.path(), &manifest, &["capture.json", "/frames/1/image", why]);
    }
    std::os::unix::fs::symlink(&outside_b, dir.path().join("link.exr")).unwrap();
    edit_manifest(&manifest, |m| m["frames"][1]["image"] = "link.exr".into());
    solve_fails(dir.path(), &manifest, &["capture.json", "/frames/1/image", "outside the manifest's folder"]);
}

#[test]
fn relight_refuses_what_it_cannot_do() {
    let (dir, manifest) = good_capture();
    let solved = solve(&manifest);
    let out = dir.path().join("out.exr");
    let run = |args: &[&str]| {
        let mut all: Vec<&OsStr> = vec!["relight".as_ref(), solved.as_os_str(), "-o".as_ref(), out.as_os_str()];
        all.extend(args.iter().map(OsStr::new));
        let stderr = fails(&symlight(all));
        assert!(!out.exists(), "an output was written");
        stderr
    };
    assert!(run(&["--light", "rim=1,1,1"]).contains("no fixture \"rim\""));
    assert!(run(&["--light", "key=1,1"]).contains("give three numbers"));
    assert!(run(&["--gain", "key=loud"]).contains("the gain is a number"));
    assert!(run(&["--frame", "5"]).contains("the capture has 2 frames"));
    // A frame is not a solved capture.
    let a = dir.path().join("A.exr");
    let stderr = fails(&symlight([OsStr::new("relight"), a.as_os_str(), "-o".as_ref(), out.as_os_str()]));
    assert!(stderr.contains("A.exr") && stderr.contains("not a solved capture"), "{stderr}");
}

#[test]
fn usage_errors_exit_2() {
    let output = symlight(["solve"]);
    assert_eq!(output.status.code(), Some(2));
}
