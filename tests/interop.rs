//! The files we write, read by other people's tools: OpenEXR's `exrheader` and OpenImageIO's
//! `oiiotool` (installed by `make test`).

use std::process::Command;

use symlight_core::io;
use symlight_core::scene::{render, SceneSpec};

use crate::util::*;

fn tool(name: &str, args: &[&std::ffi::OsStr]) -> String {
    let output = Command::new(name)
        .args(args)
        .output()
        .unwrap_or_else(|e| panic!("{name} is needed for this test (make test installs it): {e}"));
    assert!(output.status.success(), "{name} failed: {}", String::from_utf8_lossy(&output.stderr));
    String::from_utf8_lossy(&output.stdout).into_owned()
}

#[test]
fn solved_exr_is_read_by_exrheader_and_oiiotool() {
    let dir = temp();
    let scene = render(&SceneSpec::two_fixtures(64, 40, 2));
    let solved_path = solve(&write_capture(dir.path(), &scene, &swap_pair(), &Default::default()));

    let header = tool("exrheader", &[solved_path.as_os_str()]);
    for channel in ["beta.key", "beta.fill", "reflectance.R", "reflectance.G", "reflectance.B"] {
        assert!(header.contains(&format!("{channel}, 32-bit floating-point")), "{channel} missing:\n{header}");
    }
    assert!(header.contains("compression (type compression): piz"), "{header}");
    assert!(header.contains("symlight:manifest (type string)"), "{header}");
    assert!(header.contains("symlight:colorspace (type string): \"ACEScg\""), "{header}");
    assert!(header.contains("symlight:betaColorspace (type string): \"Raw\""), "{header}");
    assert!(header.contains("red   (0.713 0.293)"), "chromaticities:\n{header}");

    // OpenImageIO's own statistics of β must agree with ours.
    let ours = io::read_solved(&solved_path).unwrap();
    let mean: f64 = ours.beta.channels[0].iter().map(|&v| f64::from(v)).sum::<f64>() / ours.beta.pixel_count() as f64;
    let stats =
        tool("oiiotool", &[solved_path.as_os_str(), "--ch".as_ref(), "beta.key".as_ref(), "--printstats".as_ref()]);
    let avg_line = stats.lines().find(|l| l.trim_start().starts_with("Stats Avg:")).expect("oiiotool printed stats");
    let theirs: f64 = avg_line.split_whitespace().nth(2).unwrap().parse().unwrap();
    assert!((theirs - mean).abs() < 1e-5, "oiiotool mean {theirs} vs ours {mean}");
}

#[test]
fn relit_exr_is_tagged_rgb() {
    let dir = temp();
    let scene = render(&SceneSpec::two_fixtures(32, 20, 2));
    let solved = solve(&write_capture(dir.path(), &scene, &swap_pair(), &Default::default()));
    let out = dir.path().join("relit.exr");
    succeeds(&symlight([std::ffi::OsStr::new("relight"), solved.as_os_str(), "-o".as_ref(), out.as_os_str()]));
    let info = tool("oiiotool", &["--info".as_ref(), "-v".as_ref(), out.as_os_str()]);
    assert!(
        info.contains("32 x   20, 3 channel, float openexr") || info.contains("32 x 20, 3 channel, float openexr"),
        "{info}"
    );
    assert!(info.contains("channel list: R, G, B"), "{info}");
}

/// `--pixel-type half --compression zip` writes what it says, and OpenImageIO reads the half β
/// back as ours to half precision.
#[test]
fn a_half_zip_solved_exr_is_read_by_exrheader_and_oiiotool() {
    let dir = temp();
    let scene = render(&SceneSpec::two_fixtures(64, 40, 2));
    let manifest = write_capture(dir.path(), &scene, &swap_pair(), &Default::default());
    let half = dir.path().join("half.exr");
    let args: [&std::ffi::OsStr; 8] = [
        "solve".as_ref(),
        manifest.as_os_str(),
        "-o".as_ref(),
        half.as_os_str(),
        "--pixel-type".as_ref(),
        "half".as_ref(),
        "--compression".as_ref(),
        "zip".as_ref(),
    ];
    succeeds(&symlight(args));
    let header = tool("exrheader", &[half.as_os_str()]);
    for channel in ["beta.key", "beta.fill", "reflectance.R", "confidence"] {
        assert!(header.contains(&format!("{channel}, 16-bit floating-point")), "{channel} not half:\n{header}");
    }
    assert!(header.contains("compression (type compression): zip"), "{header}");
    let ours = io::read_solved(&half).unwrap();
    let mean: f64 = ours.beta.channels[0].iter().map(|&v| f64::from(v)).sum::<f64>() / ours.beta.pixel_count() as f64;
    let stats = tool("oiiotool", &[half.as_os_str(), "--ch".as_ref(), "beta.key".as_ref(), "--printstats".as_ref()]);
    let avg_line = stats.lines().find(|l| l.trim_start().starts_with("Stats Avg:")).expect("oiiotool printed stats");
    let theirs: f64 = avg_line.split_whitespace().nth(2).unwrap().parse().unwrap();
    assert!((theirs - mean).abs() < 1e-5, "oiiotool mean {theirs} vs ours {mean}");
}

/// The solved EXR's PIZ blocks are made by our own coder (`core/src/io/piz.rs`): OpenEXR's
/// decoder (through `oiiotool`) reads them as exactly the samples of the same solve written
/// uncompressed, in float and in half, on a noisy capture (incompressible mantissas) whose
/// height leaves a partial last block.
#[test]
fn openexr_decodes_our_piz_blocks_to_the_uncompressed_samples() {
    let dir = temp();
    let scene = render(&SceneSpec::two_fixtures(67, 45, 4));
    let manifest = write_capture(dir.path(), &scene, &swap_pair(), &CaptureOptions { ambient: false, noise: 0.01 });
    for pixel in ["float", "half"] {
        let written = |compression: &str| {
            let out = dir.path().join(format!("{pixel}.{compression}.exr"));
            let args: [&std::ffi::OsStr; 8] = [
                "solve".as_ref(),
                manifest.as_os_str(),
                "-o".as_ref(),
                out.as_os_str(),
                "--pixel-type".as_ref(),
                pixel.as_ref(),
                "--compression".as_ref(),
                compression.as_ref(),
            ];
            succeeds(&symlight(args));
            out
        };
        let (piz, none) = (written("piz"), written("none"));
        assert!(tool("exrheader", &[piz.as_os_str()]).contains("compression (type compression): piz"));
        let diff =
            tool("oiiotool", &["--fail".as_ref(), "0".as_ref(), "--diff".as_ref(), piz.as_os_str(), none.as_os_str()]);
        assert!(diff.contains("PASS") && !diff.contains("Mean error"), "{pixel}: OpenEXR read other samples:\n{diff}");
        assert!(std::fs::metadata(&piz).unwrap().len() < std::fs::metadata(&none).unwrap().len());
    }
}
