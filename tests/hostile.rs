//! Hostile input (issue #16): forged headers, absurd parameters, outputs that must not appear or
//! change, and non-finite results. Each is one `error:` line naming the file or the argument,
//! exit 1 (or 2 for a usage error), no panic, no abort, and every earlier output untouched.

use std::fs;
use std::path::Path;

use exr::prelude as x;
use symlight_core::io;
use symlight_core::scene::{render, SceneSpec};

use crate::util::*;

/// A good capture and its solved file in a fresh folder: (folder, manifest, solved).
fn solved_capture() -> (tempfile::TempDir, std::path::PathBuf, std::path::PathBuf) {
    let dir = temp();
    let scene = render(&SceneSpec::two_fixtures(48, 32, 1));
    let manifest = write_capture(dir.path(), &scene, &swap_pair(), &Default::default());
    let solved = solve(&manifest);
    (dir, manifest, solved)
}

/// Overwrite an EXR's `dataWindow` (xMin, yMin, xMax, yMax) in place.
fn forge_data_window(path: &Path, window: [i32; 4]) {
    let mut bytes = fs::read(path).unwrap();
    let key = b"dataWindow\0box2i\0";
    let at = bytes.windows(key.len()).position(|w| w == key).expect("a dataWindow attribute") + key.len() + 4;
    for (i, v) in window.iter().enumerate() {
        bytes[at + 4 * i..at + 4 * i + 4].copy_from_slice(&v.to_le_bytes());
    }
    fs::write(path, bytes).unwrap();
}

/// A 2×2 EXR with the named float channels, each 0.5.
fn write_channels(path: &Path, names: &[String]) {
    let channels: Vec<x::AnyChannel<x::FlatSamples>> = names
        .iter()
        .map(|n| x::AnyChannel::new(x::Text::from(n.as_str()), x::FlatSamples::F32(vec![0.5; 4])))
        .collect();
    let layer = x::Layer::new(
        (2, 2),
        x::LayerAttributes::default(),
        x::Encoding::UNCOMPRESSED,
        x::AnyChannels::sort(channels.into()),
    );
    x::WritableImage::write(&x::Image::from_layer(layer)).to_file(path).unwrap();
}

fn run(args: &[&dyn AsRef<std::ffi::OsStr>]) -> std::process::Output {
    symlight(args.iter().map(|a| a.as_ref()))
}

/// A frame whose header declares 100000×100000 pixels is refused from the header, naming the
/// file and the size (it used to abort on a 40 GB allocation).
#[test]
fn a_forged_data_window_is_refused_before_allocation() {
    let (dir, manifest, solved) = solved_capture();
    forge_data_window(&dir.path().join("B.exr"), [0, 0, 99_999, 99_999]);
    let out = dir.path().join("again.exr");
    let err = fails(&run(&[&"solve", &manifest, &"-o", &out]));
    assert!(err.contains("B.exr") && err.contains("100000×100000"), "{err}");
    assert!(!out.exists());
    // The same forgery in a solved file, read by relight.
    forge_data_window(&solved, [0, 0, 99_999, 99_999]);
    let err = fails(&run(&[&"relight", &solved, &"-o", &dir.path().join("r.exr")]));
    assert!(err.contains("solved.exr") && err.contains("more than the limit"), "{err}");
}

/// A small file declaring a large image within the limits (4000×4000) cannot hold its blocks:
/// refused from the header, before the decoder allocates the declared image (AFL found such
/// 1 kB files taking seconds each).
#[test]
fn a_tiny_file_declaring_a_large_image_is_refused_from_its_offset_tables() {
    let (dir, manifest, _) = solved_capture();
    let b = dir.path().join("B.exr");
    write_channels(&b, &["B".to_string(), "G".to_string(), "R".to_string()]);
    forge_data_window(&b, [0, 0, 3_999, 3_999]);
    let err = fails(&run(&[&"solve", &manifest, &"-o", &dir.path().join("x.exr")]));
    assert!(err.contains("B.exr") && err.contains("blocks of pixels but is only"), "{err}");
}

/// 600 declared channels, and a frame larger than `--max-pixels`, are refused by name.
#[test]
fn channel_and_pixel_limits_name_the_file() {
    let (dir, manifest, _) = solved_capture();
    let b = dir.path().join("B.exr");
    let names: Vec<String> = (0..600).map(|i| format!("c{i:03}")).collect();
    write_channels(&b, &names);
    let err = fails(&run(&[&"solve", &manifest, &"-o", &dir.path().join("x.exr")]));
    assert!(err.contains("B.exr") && err.contains("600 channels"), "{err}");
    let (dir, manifest, _) = solved_capture();
    let err = fails(&run(&[&"--max-pixels", &"1000", &"solve", &manifest, &"-o", &dir.path().join("x.exr")]));
    assert!(err.contains("A.exr") && err.contains("48×32") && err.contains("--max-pixels"), "{err}");
}

/// A frame without all of R, G and B is refused: a capture frame is colour, and a grey or
/// two-channel file would solve to nonsense.
#[test]
fn frames_lacking_a_colour_channel_are_refused() {
    for channels in [vec!["Y"], vec!["R", "G"]] {
        let (dir, manifest, _) = solved_capture();
        let names: Vec<String> = channels.iter().map(|c| c.to_string()).collect();
        write_channels(&dir.path().join("B.exr"), &names);
        let err = fails(&run(&[&"solve", &manifest, &"-o", &dir.path().join("x.exr")]));
        assert!(err.contains("B.exr") && err.contains("R, G and B"), "{channels:?}: {err}");
    }
}

/// Edit parameters beyond the schema's bounds are refused naming the op; the largest allowed
/// ones finish (their cost is capped by the image, not by the radius).
#[test]
fn absurd_edit_parameters_are_refused_and_large_ones_finish() {
    let (dir, _, solved) = solved_capture();
    let out = dir.path().join("e.exr");
    for op in [
        "diffuse fixture=key radius=1e300",
        "diffuse fixture=key radius=1e9",
        "sharpen fixture=key amount=2 radius=1e9",
        "scale fixture=key amount=1e308",
        "rotate fixture=key degrees=1e30",
        "translate fixture=key dx=1e12 dy=0",
    ] {
        let err = fails(&run(&[&"edit", &solved, &"--op", &op, &"-o", &out]));
        assert!(err.contains("--op") && err.contains("schema"), "{op}: {err}");
        assert!(!out.exists(), "{op} wrote a file");
    }
    let mask = dir.path().join("m.png");
    let half = symlight_core::Image {
        width: 48,
        height: 32,
        channels: vec![(0..48 * 32).map(|p| if p % 48 < 24 { 1.0 } else { 0.0 }).collect(); 3],
    };
    io::write_png(&mask, &half).unwrap();
    for op in [
        "diffuse fixture=key radius=4096".to_string(),
        format!("scale fixture=key amount=1.5 mask={} feather=4096", mask.display()),
    ] {
        succeeds(&run(&[&"edit", &solved, &"--op", &op, &"-o", &out]));
    }
}

/// A command that writes several files writes all or none: a preview that cannot be written
/// leaves no relit EXR, and an existing one byte-identical.
#[test]
fn a_failed_preview_leaves_the_previous_outputs_untouched() {
    let (dir, _, solved) = solved_capture();
    let out = dir.path().join("r.exr");
    let missing = dir.path().join("missing").join("p.png");
    fails(&run(&[&"relight", &solved, &"--preview", &missing, &"-o", &out]));
    assert!(!out.exists(), "a failed command wrote its EXR");
    succeeds(&run(&[&"relight", &solved, &"-o", &out]));
    let before = fs::read(&out).unwrap();
    fails(&run(&[&"relight", &solved, &"--light", &"fill=1,0,0", &"--preview", &missing, &"-o", &out]));
    assert_eq!(fs::read(&out).unwrap(), before, "a failed command changed the previous output");
    let leftovers: Vec<_> = fs::read_dir(dir.path())
        .unwrap()
        .filter_map(|e| e.ok())
        .filter(|e| e.file_name().to_string_lossy().ends_with(".tmp"))
        .collect();
    assert!(leftovers.is_empty(), "temporary files left: {leftovers:?}");
}

/// No command exits 0 having written a NaN or infinity: colours near the float maximum, and a
/// solved file whose reflectance is NaN, are refused with the reason.
#[test]
fn non_finite_results_are_refused_not_written() {
    let (dir, _, solved) = solved_capture();
    let out = dir.path().join("r.exr");
    let err =
        fails(&run(&[&"relight", &solved, &"--light", &"key=3e38,3e38,3e38", &"--gain", &"key=1e30", &"-o", &out]));
    assert!(err.contains("r.exr") && err.contains("NaN or infinite"), "{err}");
    assert!(!out.exists());
    let mut broken = io::read_solved(&solved).unwrap();
    broken.reflectance.channels[1][7] = f32::NAN;
    let bad = dir.path().join("bad.exr");
    let err = io::write_solved(
        &bad,
        &broken,
        &io::Tag::linear(symlight_core::colour::LinearSpace::AcesCg),
        "Raw",
        &Default::default(),
    )
    .unwrap_err()
    .to_string();
    assert!(err.contains("reflectance.G") && err.contains("pixel 7,0"), "{err}");
    assert!(!bad.exists());
}

/// Out-of-range numbers on the command line are usage errors (exit 2) naming the flag.
#[test]
fn nonsense_numbers_are_usage_errors() {
    let (dir, _, solved) = solved_capture();
    for white in ["0", "nan", "1e999", "-1"] {
        let output = run(&[&"eval", &solved, &solved, &format!("--white={white}")]);
        let stderr = String::from_utf8_lossy(&output.stderr);
        assert_eq!(output.status.code(), Some(2), "--white {white}: {stderr}");
        assert!(stderr.contains("--white"), "{stderr}");
    }
    let output = run(&[
        &"relight",
        &solved,
        &"--preview",
        &dir.path().join("p.png"),
        &"--preview-exposure",
        &"inf",
        &"-o",
        &dir.path().join("r.exr"),
    ]);
    assert_eq!(output.status.code(), Some(2));
}

/// A subnormal exposure would turn into infinite unmixing coefficients: the schema refuses it.
#[test]
fn a_vanishing_exposure_is_refused_by_the_schema() {
    let dir = temp();
    let scene = render(&SceneSpec::two_fixtures(48, 32, 1));
    let manifest = write_capture(dir.path(), &scene, &swap_pair(), &Default::default());
    let mut value: serde_json::Value = serde_json::from_str(&fs::read_to_string(&manifest).unwrap()).unwrap();
    value["frames"][1]["exposure"] = serde_json::json!(1e-320);
    fs::write(&manifest, value.to_string()).unwrap();
    let err = fails(&run(&[&"solve", &manifest, &"-o", &dir.path().join("x.exr")]));
    assert!(err.contains("/frames/1/exposure"), "{err}");
}

/// An error line stays readable whatever the input: a 100 kB fixture name is cut.
#[test]
fn error_lines_are_bounded() {
    let (dir, _, solved) = solved_capture();
    let name = "k".repeat(100_000); // near the kernel's limit for one argument (128 KiB)
    let light = format!("{name}=1,1,1");
    let err = fails(&run(&[&"relight", &solved, &"--light", &light, &"-o", &dir.path().join("r.exr")]));
    assert!(err.len() < 4096, "a {} byte error line", err.len());
    assert!(err.contains("--light") && err.contains("…"), "{}", &err[..err.len().min(300)]);
}
