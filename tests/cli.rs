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
    let json = succeeds(&symlight([
        "bench",
        "--size",
        "256x128",
        "--runs",
        "3",
        "--json",
        "--ingest",
        "--ingest-size",
        "160x96",
    ]));
    let report: serde_json::Value = serde_json::from_str(&json).unwrap();
    let ingest = &report["ingest"];
    for key in ["seconds", "codec_seconds", "ratio", "peak_rss_bytes"] {
        let v = ingest[key].as_f64().unwrap_or_else(|| panic!("ingest.{key} missing: {json}"));
        assert!(v > 0.0 && v.is_finite(), "ingest.{key} = {v}");
    }
    // The reference wrote as much compressed data as the ingest did (constant channels, which
    // `--ch name=3` makes, compress to nothing).
    let (codec, solved) = (ingest["codec_bytes"].as_f64().unwrap(), ingest["solved_bytes"].as_f64().unwrap());
    assert!(codec > 0.5 * solved && codec < 2.0 * solved, "oiiotool wrote {codec} bytes, the ingest {solved}");
    // A real process's peak: more than its frames, far less than the benchmark's buffers.
    let rss = ingest["peak_rss_bytes"].as_f64().unwrap();
    assert!(rss > ingest["decoded_frames_bytes"].as_f64().unwrap() && rss < 2e9, "peak RSS {rss}");
    for kernel in ["relight", "relight_half", "solve", "solve3", "estimate"] {
        for key in ["seconds", "floor_seconds", "ratio"] {
            let v = report[kernel][key].as_f64().unwrap_or_else(|| panic!("{kernel}.{key} missing: {json}"));
            assert!(v > 0.0 && v.is_finite(), "{kernel}.{key} = {v}");
        }
    }
    let stderr = fails(&symlight(["bench", "--size", "4k"]));
    assert!(stderr.contains("expected WIDTHxHEIGHT"), "{stderr}");
    // A size the readers would refuse is refused before anything is allocated.
    let stderr = fails(&symlight(["bench", "--size", "64x64", "--ingest", "--ingest-size", "100000x100000"]));
    assert!(stderr.contains("--ingest-size 100000x100000: more than the limit"), "{stderr}");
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

/// `--light NAME=3200K[,TINT]` is the black body the manifest's `{"kelvin": …}` is (computed
/// here through the config's XYZ); whole numbers from 3 to 255 are warned about as 8-bit values; an
/// unknown `--look` lists the file's looks and the closest.
#[test]
fn relight_takes_temperatures_warns_of_8_bit_colours_and_lists_the_looks() {
    use symlight_core::colour::{default_system, kelvin_to_xyz};
    let dir = temp();
    let scene = symlight_core::scene::render(&symlight_core::scene::SceneSpec::two_fixtures(32, 24, 3));
    let solved = solve(&write_capture(dir.path(), &scene, &swap_pair(), &Default::default()));
    let relight = |light: &str, out: &str| {
        let out = dir.path().join(out);
        let args = [
            OsStr::new("relight"),
            solved.as_os_str(),
            "-o".as_ref(),
            out.as_os_str(),
            "--light".as_ref(),
            light.as_ref(),
        ];
        (symlight(args), out)
    };
    let xyz = kelvin_to_xyz(3200.0, 0.003).unwrap();
    let rgb = default_system().unwrap().xyz_to(xyz, "ACEScg").unwrap();
    let (by_temperature, a) = relight("key=3200K,0.003", "a.exr");
    succeeds(&by_temperature);
    let (by_rgb, b) = relight(&format!("key={:.9},{:.9},{:.9}", rgb[0], rgb[1], rgb[2]), "b.exr");
    succeeds(&by_rgb);
    let (a, b) = (io::read_rgb(&a).unwrap(), io::read_rgb(&b).unwrap());
    let largest =
        a.channels.iter().flatten().zip(b.channels.iter().flatten()).fold(0.0f32, |m, (x, y)| m.max((x - y).abs()));
    assert!(largest <= 1e-6, "3200K differs from its RGB by {largest}");
    let (eight_bit, _) = relight("key=255,128,50", "c.exr");
    succeeds(&eight_bit);
    assert!(String::from_utf8_lossy(&eight_bit.stderr).contains("look like 8-bit values"), "no warning");
    let (hot, _) = relight("key=40000K", "d.exr");
    assert!(fails(&hot).contains("--light key=40000K: the temperature must be 1667–25000 K"));
    let looks = dir.path().join("looks.json");
    std::fs::write(
        &looks,
        r#"{"symlight": 1, "looks": {"warm": {"key": {"gain": 2}}, "night": {"fill": {"gain": 0.2}}}}"#,
    )
    .unwrap();
    let out = dir.path().join("e.exr");
    let args = [
        OsStr::new("relight"),
        solved.as_os_str(),
        "--looks".as_ref(),
        looks.as_os_str(),
        "--look".as_ref(),
        "Warm".as_ref(),
        "-o".as_ref(),
        out.as_os_str(),
    ];
    let err = fails(&symlight(args));
    assert!(
        err.contains("--look Warm: not in") && err.contains("(its looks: night, warm); did you mean warm?"),
        "{err}"
    );
}

/// #18 item 8: each mistake is answered with the name that was meant.
#[test]
fn errors_suggest_the_name_that_was_meant() {
    let dir = temp();
    let scene = symlight_core::scene::render(&symlight_core::scene::SceneSpec::two_fixtures(24, 16, 3));
    let manifest = write_capture(dir.path(), &scene, &swap_pair(), &Default::default());
    let solved = solve(&manifest);
    let relight_with = |looks_text: &str| {
        let looks = dir.path().join("looks.json");
        std::fs::write(&looks, looks_text).unwrap();
        let out = dir.path().join("out.exr");
        fails(&symlight([
            OsStr::new("relight"),
            solved.as_os_str(),
            "--looks".as_ref(),
            looks.as_os_str(),
            "-o".as_ref(),
            out.as_os_str(),
        ]))
    };
    let err = relight_with(r#"{"symlight": 1, "looks": {"warm": {"key": {"color": [1, 0.5, 0.2]}}}}"#);
    assert!(err.contains(r#"did you mean "colour" for "color"?"#), "{err}");
    let err = relight_with(r#"{"symlight": 1, "looks": {"warm": {"key": {"colour": "1,0.5,0.2"}}}}"#);
    assert!(
        err.contains("is a string, expected an array of 3 numbers or {\"kelvin\": …}") && err.contains("new colour"),
        "{err}"
    );
    let text = std::fs::read_to_string(&manifest).unwrap().replacen("\"colorspace\"", "\"colourspace\"", 1);
    std::fs::write(&manifest, text).unwrap();
    let err = fails(&symlight([OsStr::new("solve"), manifest.as_os_str(), "-o".as_ref(), "x.exr".as_ref()]));
    assert!(err.contains(r#"did you mean "colorspace" for "colourspace"?"#), "{err}");
    for (alias, meant) in [("linear", "Linear Rec.709 (sRGB) or ACEScg"), ("srgb", "sRGB - Texture")] {
        let out = dir.path().join("relit.exr");
        let args = [
            "relight".as_ref(),
            solved.as_os_str(),
            "--working-space".as_ref(),
            alias.as_ref(),
            "-o".as_ref(),
            out.as_os_str(),
        ];
        let err = fails(&symlight(args));
        assert!(err.contains(&format!("did you mean {meant}")), "{alias}: {err}");
    }
}

/// #18 item 9: a relit EXR records its look, colours and gains; `--alpha` and `--pixel-type
/// half` write what a comp's Read expects; `symlight info` lists what each file holds.
#[test]
fn relit_files_record_how_they_were_made_and_info_reads_every_kind_of_file() {
    let dir = temp();
    let scene = symlight_core::scene::render(&symlight_core::scene::SceneSpec::two_fixtures(32, 24, 3));
    let manifest = write_capture(dir.path(), &scene, &swap_pair(), &Default::default());
    let solved = solve(&manifest);
    let relight = |out: &str, extra: &[&str]| {
        let out = dir.path().join(out);
        let mut args = vec![OsStr::new("relight"), solved.as_os_str(), "-o".as_ref(), out.as_os_str()];
        args.extend(["--light", "key=1,0.5,0.25", "--gain", "fill=0.5"].map(OsStr::new));
        args.extend(extra.iter().map(OsStr::new));
        succeeds(&symlight(args));
        out
    };
    let (float, half) = (relight("float.exr", &[]), relight("half.exr", &["--alpha", "--pixel-type", "half"]));
    let header = io::read_header(&half).unwrap();
    let channels: Vec<(&str, &str)> = header.channels.iter().map(|(n, t)| (n.as_str(), t.as_str())).collect();
    assert_eq!(channels, [("A", "half"), ("B", "half"), ("G", "half"), ("R", "half")]);
    let attribute = |name: &str| header.attribute(name).map(str::to_string);
    assert_eq!(attribute("symlight:look").as_deref(), Some("frame 0"));
    let lights: serde_json::Value = serde_json::from_str(&attribute("symlight:lights").unwrap()).unwrap();
    assert_eq!(lights["key"], serde_json::json!({"colour": [1.0, 0.5, 0.25], "gain": 1.0}), "{lights}");
    assert_eq!(lights["fill"]["gain"], 0.5);
    assert_eq!(lights["fill"]["colour"], serde_json::json!(FILL.map(|v| format!("{v}").parse::<f64>().unwrap())));
    let exact = io::read_exr_channels(&half).unwrap();
    assert!(exact.channel("A").unwrap().iter().all(|a| *a == 1.0));
    let (f, h) = (io::read_rgb(&float).unwrap(), io::read_rgb(&half).unwrap());
    for (a, b) in f.channels.iter().flatten().zip(h.channels.iter().flatten()) {
        assert!((a - b).abs() <= a.abs() / 1024.0 + 1e-7, "half {b} is not float {a} rounded");
    }

    let info = |file: &std::path::Path| -> serde_json::Value {
        serde_json::from_str(&succeeds(&symlight([OsStr::new("info"), file.as_os_str(), "--json".as_ref()]))).unwrap()
    };
    let of_solved = info(&solved);
    assert_eq!(of_solved["kind"], "solved");
    assert_eq!(of_solved["fixtures"], serde_json::json!(["key", "fill"]));
    assert_eq!(
        of_solved["captured"][0]["emit"]["key"],
        serde_json::json!(KEY.map(|v| format!("{v}").parse::<f64>().unwrap()))
    );
    assert_eq!(
        (of_solved["capture_colorspace"].as_str(), of_solved["working_colorspace"].as_str()),
        (Some("ACEScg"), Some("ACEScg"))
    );
    let layers: Vec<&str> =
        of_solved["layers"].as_array().unwrap().iter().filter_map(|l| l["layer"].as_str()).collect();
    assert!(layers.contains(&"beta") && layers.contains(&"reflectance"), "{layers:?}");
    let of_relit = info(&half);
    assert_eq!((of_relit["kind"].as_str(), of_relit["look"].as_str()), (Some("relit"), Some("frame 0")));
    assert_eq!(of_relit["lights"], lights);
    let of_manifest = info(&manifest);
    assert_eq!((of_manifest["kind"].as_str(), of_manifest["name"].as_str()), (Some("manifest"), Some("test_shot")));
    let looks = dir.path().join("looks.json");
    std::fs::write(&looks, r#"{"symlight": 1, "looks": {"warm": {"key": {"gain": 2}}}}"#).unwrap();
    let out = dir.path().join("ingested");
    succeeds(&symlight([
        OsStr::new("ingest"),
        manifest.as_os_str(),
        "--out".as_ref(),
        out.as_os_str(),
        "--looks".as_ref(),
        looks.as_os_str(),
    ]));
    let of_rig = info(&out.join("test_shot/test_shot.usda"));
    assert_eq!(of_rig["kind"], "rig");
    assert_eq!(of_rig["fixtures"], serde_json::json!(["key", "fill"]));
    let variants: Vec<&String> = of_rig["looks"].as_object().unwrap().keys().collect();
    assert_eq!(variants, ["captured", "warm"]);
    assert_eq!(info(&looks)["kind"], "looks");
    let table = succeeds(&symlight([OsStr::new("info"), solved.as_os_str()]));
    assert!(table.contains("kind: solved") && table.contains("fixtures: key, fill"), "{table}");
    assert!(fails(&symlight([OsStr::new("info"), "nothing.exr".as_ref()])).contains("nothing.exr"));
}
