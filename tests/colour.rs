//! Colour management end to end: captures in other encodings and colour spaces solve to the
//! same result as the linear original; `$OCIO` and `--working-space` choose the working space.

use std::ffi::OsStr;
use std::fs;
use std::path::Path;
use std::process::Command;

use symlight_core::colour::ocio::{Config, BUILTIN_CONFIG};
use symlight_core::colour::{ColourSystem, LinearSpace, LinearSpaces};
use symlight_core::io::{self, Tag};
use symlight_core::scene::{render, SceneSpec};
use symlight_core::Image;

use crate::util::*;

const LOOK: [&str; 4] = ["--light", "key=1,0.6,0.3", "--light", "fill=0.2,0.45,1"];

fn relight_look(solved: &Path, out: &Path) {
    let mut args: Vec<&OsStr> = vec!["relight".as_ref(), solved.as_os_str(), "-o".as_ref(), out.as_os_str()];
    args.extend(LOOK.iter().map(OsStr::new));
    succeeds(&symlight(args));
}

/// Write a 16-bit RGB PNG of display-encoded values (quantised, clamped to [0, 1]).
fn write_png16(path: &Path, image: &Image) {
    let mut bytes = Vec::with_capacity(image.pixel_count() * 6);
    for p in 0..image.pixel_count() {
        for plane in &image.channels {
            let v = (plane[p].clamp(0.0, 1.0) * 65535.0 + 0.5) as u16;
            bytes.extend_from_slice(&v.to_be_bytes());
        }
    }
    let file = fs::File::create(path).unwrap();
    let mut encoder = png::Encoder::new(file, image.width as u32, image.height as u32);
    encoder.set_color(png::ColorType::Rgb);
    encoder.set_depth(png::BitDepth::Sixteen);
    encoder.write_header().unwrap().write_image_data(&bytes).unwrap();
}

fn manifest_with(original: &Path, dir: &Path, image_ext: &str, colorspace: &str) -> std::path::PathBuf {
    let mut m: serde_json::Value = serde_json::from_str(&fs::read_to_string(original).unwrap()).unwrap();
    m["colorspace"] = colorspace.into();
    // The light colours stay as measured, in the working space.
    m["emit_colorspace"] = "ACEScg".into();
    for frame in m["frames"].as_array_mut().unwrap() {
        let name = frame["image"].as_str().unwrap().replace(".exr", image_ext);
        frame["image"] = name.into();
    }
    let path = dir.join(format!("capture_{}.json", image_ext.trim_start_matches('.').replace('.', "_")));
    fs::write(&path, m.to_string()).unwrap();
    path
}

#[test]
fn other_encodings_and_spaces_solve_like_the_linear_original() {
    // Fixtures of moderate saturation and a set below 1.0: every frame fits in the Rec.709 gamut
    // and in [0, 1], so an sRGB-encoded file loses nothing but quantisation.
    let dir = temp();
    let mut spec = SceneSpec::two_fixtures(96, 64, 21);
    for light in &mut spec.lights {
        light.intensity *= 0.6;
    }
    let mut scene = render(&spec);
    for image in &mut scene.fixtures {
        // Cut the albedo's saturation (a linear map of each fixture's image, so truth stays exact).
        for p in 0..image.pixel_count() {
            let mean = (image.channels[0][p] + image.channels[1][p] + image.channels[2][p]) / 3.0;
            for plane in &mut image.channels {
                plane[p] = 0.4 * plane[p] + 0.6 * mean;
            }
        }
    }
    let (key, fill) = ([0.75, 0.5, 0.38], [0.35, 0.45, 0.62]);
    let frames = vec![FrameSpec::new("A.exr", &[key, fill]), FrameSpec::new("B.exr", &[fill, key])];
    let original = write_capture(dir.path(), &scene, &frames, &Default::default());
    let reference = dir.path().join("reference.exr");
    relight_look(&solve(&original), &reference);
    let reference_image = io::read_rgb(&reference).unwrap();

    let config = Config::builtin().unwrap();
    for name in ["A", "B"] {
        let linear = io::read_rgb(&dir.path().join(format!("{name}.exr"))).unwrap();
        let convert = |to: &str| {
            let mut image = linear.clone();
            config.convert_image(&mut image, "ACEScg", to).unwrap();
            image
        };
        let tx = convert("srgb_tx");
        let rec = convert("lin_rec709");
        let outside = tx
            .channels
            .iter()
            .flatten()
            .chain(rec.channels.iter().flatten())
            .filter(|v| !(-1e-6..=1.0).contains(*v))
            .count();
        assert_eq!(outside, 0, "{name}: the test frame must fit the Rec.709 gamut and [0, 1]");
        write_png16(&dir.path().join(format!("{name}.png")), &tx);
        let tif = dir.path().join(format!("{name}.tif"));
        let status = Command::new("oiiotool")
            .args([
                dir.path().join(format!("{name}.png")).as_os_str(),
                "-d".as_ref(),
                "uint16".as_ref(),
                "-o".as_ref(),
                tif.as_os_str(),
            ])
            .status()
            .expect("oiiotool (make test installs it)");
        assert!(status.success());
        io::write_rgb(
            &dir.path().join(format!("{name}.cct.exr")),
            &convert("ACEScct"),
            &Tag { colorspace: "ACEScct".into(), chromaticities: None },
        )
        .unwrap();
        io::write_rgb(
            &dir.path().join(format!("{name}.709.exr")),
            &convert("lin_rec709"),
            &Tag::linear(LinearSpace::Rec709),
        )
        .unwrap();
    }
    for (ext, space, limit) in [
        (".png", "srgb_tx", 0.05),
        (".tif", "srgb_tx", 0.05),
        (".cct.exr", "ACEScct", 0.01),
        (".709.exr", "lin_rec709", 0.01),
    ] {
        let manifest = manifest_with(&original, dir.path(), ext, space);
        let solved = dir.path().join(format!("solved{ext}.exr"));
        succeeds(&symlight([OsStr::new("solve"), manifest.as_os_str(), "-o".as_ref(), solved.as_os_str()]));
        let header = io::read_solved(&solved).unwrap();
        assert_eq!(header.manifest.colorspace, "ACEScg", "{ext}: solved in the scene_linear role");
        let out = dir.path().join(format!("relit{ext}.exr"));
        relight_look(&solved, &out);
        let mean = delta_e(&out, &reference_image);
        assert!(mean <= limit, "{ext} in {space}: mean ΔE00 {mean} against the linear original");
        eprintln!("{ext} in {space}: mean ΔE00 {mean:.5}");
    }
}

#[test]
fn ocio_env_chooses_the_working_space_and_the_solve_stays_in_the_capture_space() {
    let dir = temp();
    let scene = render(&SceneSpec::two_fixtures(48, 32, 4));
    let manifest = write_capture(dir.path(), &scene, &swap_pair(), &Default::default());
    let config = dir.path().join("studio.ocio");
    fs::write(&config, BUILTIN_CONFIG.replace("scene_linear: ACEScg", "scene_linear: Linear Rec.709 (sRGB)")).unwrap();
    let out = dir.path().join("solved.exr");
    // --no-denoise: S exactly as each pixel's solve gives it, to compare with the formula below.
    let args = [OsStr::new("solve"), manifest.as_os_str(), "-o".as_ref(), out.as_os_str(), "--no-denoise".as_ref()];
    succeeds(&symlight_with_env(args, &[("OCIO", config.as_os_str())]));
    let solved = io::read_solved(&out).unwrap();
    // The colours were measured in ACEScg: the capture is solved there, whatever the working
    // space; the working space is recorded for what comes after.
    assert_eq!(solved.manifest.colorspace, "ACEScg");
    assert_eq!(solved.working_space.as_deref(), Some("Linear Rec.709 (sRGB)"));
    let header = io::read_exr_channels(&out).unwrap();
    assert_eq!(header.attribute(io::CAPTURE_COLORSPACE_ATTRIBUTE), Some("ACEScg"));
    // S = (I1 + I2) / (L1 + L2) per channel, in the frames' own space, computed here.
    let (a, b) = (io::read_rgb(&dir.path().join("A.exr")).unwrap(), io::read_rgb(&dir.path().join("B.exr")).unwrap());
    for c in 0..3 {
        for p in (0..a.pixel_count()).step_by(37) {
            let want = (a.channels[c][p] + b.channels[c][p]) / (KEY[c] + FILL[c]);
            let got = solved.reflectance.channels[c][p];
            assert!((got - want).abs() <= 1e-4 * want.abs().max(0.1), "S[{c}][{p}]: {got} vs {want}");
        }
    }
    // Relit with no flags: in the recorded working space, frame 0 converted into it.
    let relit = dir.path().join("bare.exr");
    succeeds(&symlight_with_env(
        [OsStr::new("relight"), out.as_os_str(), "-o".as_ref(), relit.as_os_str()],
        &[("OCIO", config.as_os_str())],
    ));
    assert_eq!(io::read_colorspace(&relit).unwrap().as_deref(), Some("Linear Rec.709 (sRGB)"));
    let mut frame0 = a.clone();
    LinearSpaces.convert_image(&mut frame0, "ACEScg", "lin_rec709").unwrap();
    let got = io::read_rgb(&relit).unwrap();
    for c in 0..3 {
        for p in (0..a.pixel_count()).step_by(37) {
            let (got, want) = (got.channels[c][p], frame0.channels[c][p]);
            assert!((got - want).abs() <= 1e-4 * want.abs().max(0.1), "relit[{c}][{p}]: {got} vs {want}");
        }
    }
    // --working-space overrides the role; the capture space does not move.
    let args = [
        OsStr::new("solve"),
        manifest.as_os_str(),
        "-o".as_ref(),
        out.as_os_str(),
        "--working-space".as_ref(),
        "ACES2065-1".as_ref(),
    ];
    succeeds(&symlight_with_env(args, &[("OCIO", config.as_os_str())]));
    let solved = io::read_solved(&out).unwrap();
    assert_eq!((solved.manifest.colorspace.as_str(), solved.working_space.as_deref()), ("ACEScg", Some("ACES2065-1")));
    succeeds(&symlight([OsStr::new("relight"), out.as_os_str(), "-o".as_ref(), relit.as_os_str()]));
    assert_eq!(io::read_colorspace(&relit).unwrap().as_deref(), Some("ACES2065-1"));
}

#[test]
fn colour_errors_say_what_and_where() {
    let dir = temp();
    let scene = render(&SceneSpec::two_fixtures(48, 32, 4));
    let manifest = write_capture(dir.path(), &scene, &swap_pair(), &Default::default());
    let out = dir.path().join("solved.exr");
    let solve_args = [OsStr::new("solve"), manifest.as_os_str(), "-o".as_ref(), out.as_os_str()];

    let broken = dir.path().join("broken.ocio");
    fs::write(&broken, "ocio_profile_version: 2.1\nroles: [this is not a map\n").unwrap();
    let stderr = fails(&symlight_with_env(solve_args, &[("OCIO", broken.as_os_str())]));
    assert!(
        stderr.contains("$OCIO=")
            && stderr.contains("broken.ocio")
            && stderr.contains("not a usable OpenColorIO config"),
        "{stderr}"
    );

    let text = fs::read_to_string(&manifest).unwrap().replace("\"ACEScg\"", "\"ACEScgg\"");
    fs::write(&manifest, text).unwrap();
    let stderr = fails(&symlight(solve_args));
    assert!(stderr.contains("capture.json: /colorspace: unknown colour space \"ACEScgg\""), "{stderr}");
    assert!(stderr.contains("closest by spelling: ACEScg"), "{stderr}");
    assert!(!out.exists());
}

#[test]
fn an_8_bit_frame_declared_linear_is_warned_about() {
    let dir = temp();
    let scene = render(&SceneSpec::two_fixtures(48, 32, 4));
    let original = write_capture(dir.path(), &scene, &swap_pair(), &Default::default());
    for name in ["A", "B"] {
        let exr = dir.path().join(format!("{name}.exr"));
        let png = dir.path().join(format!("{name}.png"));
        let status = Command::new("oiiotool")
            .args([exr.as_os_str(), "-d".as_ref(), "uint8".as_ref(), "-o".as_ref(), png.as_os_str()])
            .status()
            .unwrap();
        assert!(status.success());
    }
    let manifest = manifest_with(&original, dir.path(), ".png", "ACEScg");
    let out = dir.path().join("solved.exr");
    let output = symlight([OsStr::new("solve"), manifest.as_os_str(), "-o".as_ref(), out.as_os_str()]);
    succeeds(&output);
    let stderr = String::from_utf8_lossy(&output.stderr);
    assert!(stderr.contains("an 8-bit frame declared scene-linear") && stderr.contains("A.png"), "{stderr}");
}

#[test]
fn temperatures_and_layers_are_understood() {
    let dir = temp();
    let scene = render(&SceneSpec::two_fixtures(64, 40, 8));
    let config = Config::builtin().unwrap();
    let tungsten = config.xyz_to(symlight_core::colour::kelvin_to_xyz(3200.0, 0.0).unwrap(), "ACEScg").unwrap();
    let daylight = config.xyz_to(symlight_core::colour::kelvin_to_xyz(5600.0, 0.0).unwrap(), "ACEScg").unwrap();
    assert!(tungsten[0] > tungsten[1] && tungsten[1] > tungsten[2], "3200 K is warm: {tungsten:?}");
    let frames = vec![FrameSpec::new("A.exr", &[tungsten, daylight]), FrameSpec::new("B.exr", &[daylight, tungsten])];
    let manifest = write_capture(dir.path(), &scene, &frames, &Default::default());
    // Frame A moves into a layer of another file; the manifest names the layer.
    let layered = dir.path().join("layers.exr");
    let status = Command::new("oiiotool")
        .args([
            dir.path().join("A.exr").as_os_str(),
            "--chnames".as_ref(),
            "capture.R,capture.G,capture.B".as_ref(),
            "-o".as_ref(),
            layered.as_os_str(),
        ])
        .status()
        .unwrap();
    assert!(status.success());
    let mut m: serde_json::Value = serde_json::from_str(&fs::read_to_string(&manifest).unwrap()).unwrap();
    m["frames"][0] = serde_json::json!({"image": "layers.exr", "layer": "capture", "emit": {"key": {"kelvin": 3200}, "fill": {"kelvin": 5600}}});
    m["frames"][1]["emit"] = serde_json::json!({"key": {"kelvin": 5600}, "fill": {"kelvin": 3200}});
    fs::write(&manifest, m.to_string()).unwrap();
    let solved = io::read_solved(&solve(&manifest)).unwrap();
    let (a, b) = (scene.fixtures[0].channels[1].clone(), scene.fixtures[1].channels[1].clone());
    let (mut error, mut lit) = (0.0f64, 0);
    for p in 0..a.len() {
        if a[p] + b[p] > 1e-3 {
            error += f64::from((solved.beta.channels[0][p] - a[p] / (a[p] + b[p])).abs());
            lit += 1;
        }
    }
    assert!(error / f64::from(lit) < 1e-3, "β error {}", error / f64::from(lit));
}

#[test]
fn builtin_config_passes_ociocheck() {
    let dir = temp();
    let path = dir.path().join("builtin.ocio");
    fs::write(&path, BUILTIN_CONFIG).unwrap();
    let output = Command::new("ociocheck")
        .args(["--iconfig".as_ref(), path.as_os_str()])
        .output()
        .expect("ociocheck (opencolorio-tools; make test installs it)");
    let stdout = String::from_utf8_lossy(&output.stdout);
    assert!(output.status.success(), "{stdout}{}", String::from_utf8_lossy(&output.stderr));
    assert!(stdout.contains("** Validation **\npassed"), "{stdout}");
    assert!(!stdout.contains("ERROR") && !stdout.contains("WARNING"), "{stdout}");
}

/// #18 item 1: frames tagged ACEScg under a manifest saying lin_rec709 are refused naming both
/// (a warning with --trust-manifest), and `eval` compares files tagged in different spaces in
/// the reference's space instead of comparing raw numbers.
#[test]
fn a_frame_tagged_against_its_manifest_is_refused_and_eval_converts_between_tagged_spaces() {
    let dir = temp();
    let scene = render(&SceneSpec::two_fixtures(32, 24, 9));
    let manifest = write_capture(dir.path(), &scene, &swap_pair(), &Default::default());
    let text = std::fs::read_to_string(&manifest).unwrap().replace("\"ACEScg\"", "\"lin_rec709\"");
    std::fs::write(&manifest, text).unwrap();
    let out = dir.path().join("solved.exr");
    let solve = |extra: &[&str]| {
        let mut args = vec!["solve".as_ref(), manifest.as_os_str(), "-o".as_ref(), out.as_os_str()];
        args.extend(extra.iter().map(|a| std::ffi::OsStr::new(*a)));
        symlight(args)
    };
    let error = fails(&solve(&[]));
    assert!(error.contains("A.exr") && error.contains("ACEScg") && error.contains("Linear Rec.709"), "{error}");
    assert!(error.contains("--trust-manifest") && error.contains("/colorspace"), "{error}");
    assert!(!out.exists(), "no output after a refusal");
    let trusted = solve(&["--trust-manifest"]);
    succeeds(&trusted);
    let stderr = String::from_utf8_lossy(&trusted.stderr);
    assert!(stderr.contains("WARN") && stderr.contains("ACEScg"), "{stderr}");

    // The same picture in two tagged spaces: converted, they agree; as raw numbers they do not.
    let mut rec709 = scene.fixtures[0].clone();
    LinearSpaces.convert_image(&mut rec709, "ACEScg", "lin_rec709").unwrap();
    let (a, b) = (dir.path().join("acescg.exr"), dir.path().join("rec709.exr"));
    io::write_rgb(&a, &scene.fixtures[0], &tag()).unwrap();
    io::write_rgb(&b, &rec709, &Tag::linear(LinearSpace::Rec709)).unwrap();
    let mean = |extra: &[&str]| {
        let mut args = vec!["eval".as_ref(), a.as_os_str(), b.as_os_str(), "--json".as_ref()];
        args.extend(extra.iter().map(|a| std::ffi::OsStr::new(*a)));
        let stats: serde_json::Value = serde_json::from_str(&succeeds(&symlight(args))).unwrap();
        stats["mean"].as_f64().unwrap()
    };
    assert!(mean(&[]) < 1e-3, "converted: {}", mean(&[]));
    assert!(mean(&["--colorspace", "lin_rec709"]) > 1.0, "raw numbers: {}", mean(&["--colorspace", "lin_rec709"]));
}
