//! Fuzz harnesses: what an untrusted input reaches, one function per kind of input, each taking
//! arbitrary bytes. A harness returns normally whatever the bytes are (an `Err` is the expected
//! answer to junk); a panic, an abort or a hang is a bug. The same functions run under AFL++
//! (`fuzz/`, `cargo afl`) and, bounded, in `cargo test` over the committed seed corpora
//! (`core/tests/fuzz_corpus.rs`). Feature `fuzz`.

use std::io::Write;
use std::path::{Path, PathBuf};

use crate::colour::LinearSpaces;
use crate::edit::{parse_edit_list, parse_op, resolve};
use crate::io;
use crate::manifest::{Manifest, ResolvedManifest};
use crate::schedule::Schedule;

/// The capture manifest parser, then resolution and the schedule compiler on what parses.
pub fn manifest(data: &[u8]) {
    let Ok(text) = std::str::from_utf8(data) else { return };
    let path = Path::new("fuzz/capture.json");
    let Ok(manifest) = Manifest::parse(text, path) else { return };
    if let Ok(resolved) = manifest.in_working_space(&LinearSpaces, "ACEScg", path) {
        let _ = Schedule::compile(&resolved);
    }
    if let Ok(resolved) = ResolvedManifest::new(manifest, path) {
        let _ = Schedule::compile(&resolved);
    }
}

/// The looks parser and the edit parsers (`--op` strings, one per line, and JSON edit lists),
/// resolved against a small solved capture.
pub fn looks_and_edits(data: &[u8]) {
    let Ok(text) = std::str::from_utf8(data) else { return };
    let solved = small_solved();
    let _ = crate::looks::parse(text, Path::new("fuzz/looks.json"), &solved.manifest, &LinearSpaces, "ACEScg");
    let mut specs: Vec<_> = text.lines().filter_map(|line| parse_op(line).ok()).collect();
    if let Ok(list) = parse_edit_list(text, Path::new("fuzz/edits.json")) {
        specs.extend(list);
    }
    // Masks would be read from disk: edits here apply everywhere.
    for spec in specs.iter_mut() {
        spec.mask = None;
    }
    if let Ok(edits) = resolve(&specs, &solved) {
        let mut edited = solved.clone();
        let _ = crate::edit::apply(&mut edited, &edits);
    }
}

/// The EXR readers (frames, any channels, solved captures) on arbitrary file contents.
pub fn exr(data: &[u8]) {
    let path = scratch_file("exr");
    let Ok(mut file) = std::fs::File::create(&path) else { return };
    if file.write_all(data).is_err() {
        return;
    }
    drop(file);
    let _ = io::read_exr_layer(&path, None);
    let _ = io::read_exr_channels(&path);
    let _ = io::read_solved(&path);
    let _ = std::fs::remove_file(&path);
}

/// A file of this process's own in the temporary folder (`$TMPDIR`; a tmpfs for speed).
fn scratch_file(kind: &str) -> PathBuf {
    std::env::temp_dir().join(format!("symlight-fuzz-{}-{kind}.bin", std::process::id()))
}

/// A 12×8 two-fixture capture, solved (what the edits and looks resolve against).
fn small_solved() -> crate::Solved {
    let manifest = ResolvedManifest::parse(
        r#"{"symlight": 1, "name": "fuzz", "colorspace": "ACEScg", "fixtures": ["key", "fill"],
            "frames": [{"image": "A.exr", "emit": {"key": [0.77, 0.11, 0.19], "fill": [0.07, 0.08, 0.23]}},
                       {"image": "B.exr", "emit": {"key": [0.07, 0.08, 0.23], "fill": [0.77, 0.11, 0.19]}}]}"#,
        Path::new("fuzz.json"),
    )
    .expect("the fuzz manifest is valid");
    let schedule = Schedule::compile(&manifest).expect("the fuzz schedule solves");
    let (w, h) = (12, 8);
    let frame = |phase: usize| crate::Image {
        width: w,
        height: h,
        channels: (0..3)
            .map(|c| (0..w * h).map(|p| 0.1 + ((p * 7 + c * 3 + phase) % 11) as f32 / 20.0).collect())
            .collect(),
    };
    crate::solve(&manifest, &schedule, &[frame(0), frame(5)], None).expect("the fuzz capture solves")
}
