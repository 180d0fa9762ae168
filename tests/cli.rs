//! The other commands: eval against the published CIEDE2000 table, bench's JSON contract, the demo.

use std::ffi::OsStr;

use symlight_core::colour::{invert3, mul_vec, LinearSpace};
use symlight_core::io::Tag;
use symlight_core::{io, Image};

use crate::util::*;

/// Linear Rec.709 RGB of a CIELAB colour (white Y = 1, D65): Lab → XYZ → RGB, written here
/// independently of the core's forward conversion.
fn lab_to_rgb([l, a, b]: [f64; 3]) -> [f32; 3] {
    let fy = (l + 16.0) / 116.0;
    let (fx, fz) = (fy + a / 500.0, fy - b / 200.0);
    let finv = |f: f64| {
        if f.powi(3) > 216.0 / 24389.0 {
            f.powi(3)
        } else {
            (116.0 * f - 16.0) * 27.0 / 24389.0
        }
    };
    let white = [0.3127 / 0.3290, 1.0, (1.0 - 0.3127 - 0.3290) / 0.3290];
    let xyz = [finv(fx) * white[0], finv(fy), finv(fz) * white[2]];
    mul_vec(&invert3(&LinearSpace::Rec709.rgb_to_xyz()), xyz).map(|v| v as f32)
}

fn flat(rgb: [f32; 3]) -> Image {
    let mut image = Image::zeros(8, 4, 3);
    for (c, plane) in image.channels.iter_mut().enumerate() {
        plane.fill(rgb[c]);
    }
    image
}

#[test]
fn eval_reproduces_a_sharma_pair_end_to_end() {
    // Pair 17 of Sharma et al. (2005): (50, 2.5, 0) vs (73, 25, -18), ΔE00 = 27.1492; both in gamut.
    let dir = temp();
    let (a, b) = (dir.path().join("a.exr"), dir.path().join("b.exr"));
    io::write_rgb(&a, &flat(lab_to_rgb([50.0, 2.5, 0.0])), &Tag::linear(LinearSpace::Rec709)).unwrap();
    io::write_rgb(&b, &flat(lab_to_rgb([73.0, 25.0, -18.0])), &Tag::linear(LinearSpace::Rec709)).unwrap();
    let json = succeeds(&symlight([OsStr::new("eval"), a.as_os_str(), b.as_os_str(), "--json".as_ref()]));
    let stats: serde_json::Value = serde_json::from_str(&json).unwrap();
    let mean = stats["mean"].as_f64().unwrap();
    assert!((mean - 27.1492).abs() < 2e-3, "mean {mean}");
    assert_eq!(stats["pixels"], 32);
    assert_eq!(stats["under_5"], 0.0);
    // The file's tag, resolved in the active config (OpenColorIO's canonical name for lin_rec709).
    assert_eq!(stats["colorspace"], "Linear Rec.709 (sRGB)");
    for key in ["p95", "p99", "max", "under_1", "under_2_3", "white_y"] {
        assert!(stats[key].is_number(), "{key} missing: {json}");
    }
    // An image against itself is 0, and the table form prints.
    let table = succeeds(&symlight([OsStr::new("eval"), a.as_os_str(), a.as_os_str()]));
    assert!(table.contains("mean 0.0000"), "{table}");
}

#[test]
fn bench_prints_its_json_contract() {
    let json = succeeds(&symlight(["bench", "--size", "256x128", "--runs", "3", "--json"]));
    let report: serde_json::Value = serde_json::from_str(&json).unwrap();
    for kernel in ["relight", "solve", "solve3", "estimate"] {
        for key in ["seconds", "floor_seconds", "ratio"] {
            let v = report[kernel][key].as_f64().unwrap_or_else(|| panic!("{kernel}.{key} missing: {json}"));
            assert!(v > 0.0 && v.is_finite(), "{kernel}.{key} = {v}");
        }
    }
    let stderr = fails(&symlight(["bench", "--size", "4k"]));
    assert!(stderr.contains("expected WIDTHxHEIGHT"), "{stderr}");
}

#[test]
fn demo_writes_the_whole_job() {
    let dir = temp();
    let out = dir.path().join("demo");
    let stdout = succeeds(&symlight([OsStr::new("demo"), "--out".as_ref(), out.as_os_str()]));
    for file in
        ["capture/capture.json", "capture/A.exr", "capture/B.exr", "capture/dark.exr", "solved.exr", "contact.png"]
    {
        assert!(out.join(file).is_file(), "{file} missing");
    }
    for look in ["tungsten_and_sky", "key_only", "moonlight_fill"] {
        assert!(out.join(format!("looks/{look}.exr")).is_file() && out.join(format!("looks/{look}.png")).is_file());
        assert!(stdout.contains(look), "{stdout}");
    }
    // The demo's capture is a valid input to the CLI.
    let solved = out.join("again.exr");
    succeeds(&symlight([
        OsStr::new("solve"),
        out.join("capture/capture.json").as_os_str(),
        "-o".as_ref(),
        solved.as_os_str(),
    ]));
}
