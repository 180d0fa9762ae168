//! USD light rigs from `symlight ingest`, read back and validated with Pixar's USD (PyPI
//! `usd-core` in the venv `make test` creates): every validator, with and without our schema.

use std::ffi::OsStr;
use std::fs;
use std::path::{Path, PathBuf};
use std::process::Command;

use symlight_core::scene::{render, PointLight, SceneSpec};

use crate::util::*;

fn repo() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

/// The test venv's Python (usd-core, OpenCue's client libraries): `$SYMLIGHT_PYTHON`, else `.venv`.
pub(crate) fn python() -> PathBuf {
    std::env::var_os("SYMLIGHT_PYTHON").map(PathBuf::from).unwrap_or_else(|| repo().join(".venv/bin/python"))
}

/// Run tests/usd/check_rig.py on a rig; `schema` loads schemas/usd through PXR_PLUGINPATH_NAME.
pub(crate) fn check_rig(rig: &Path, schema: bool) -> serde_json::Value {
    let python = python();
    let mut command = Command::new(&python);
    command.arg(repo().join("tests/usd/check_rig.py")).arg(rig).env_remove("PXR_PLUGINPATH_NAME");
    if schema {
        command.env("PXR_PLUGINPATH_NAME", repo().join("schemas/usd"));
    }
    let output = command
        .output()
        .unwrap_or_else(|e| panic!("{}: {e} (make test creates the venv with usd-core)", python.display()));
    assert!(output.status.success(), "check_rig.py failed:\n{}", String::from_utf8_lossy(&output.stderr));
    serde_json::from_slice(&output.stdout).unwrap()
}

fn ingest(manifest: &Path, out: &Path, looks: Option<&Path>) -> PathBuf {
    let mut args: Vec<&OsStr> = vec!["ingest".as_ref(), manifest.as_os_str(), "--out".as_ref(), out.as_os_str()];
    if let Some(looks) = looks {
        args.extend(["--looks".as_ref(), looks.as_os_str()]);
    }
    let stdout = succeeds(&symlight(args));
    PathBuf::from(stdout.trim())
}

fn close(a: &serde_json::Value, b: [f32; 3]) -> bool {
    let a: Vec<f64> = a.as_array().unwrap().iter().map(|v| v.as_f64().unwrap()).collect();
    a.iter().zip(b).all(|(x, y)| (x - f64::from(y)).abs() <= 1e-5 * f64::from(y).max(1.0))
}

#[test]
fn ingest_writes_a_rig_pixar_usd_validates_with_and_without_the_schema() {
    let dir = temp();
    let scene = render(&SceneSpec::two_fixtures(64, 40, 3));
    let manifest = write_capture(dir.path(), &scene, &swap_pair(), &Default::default());
    // Names that are not USD identifiers, a surveyed spot and an unsurveyed rect.
    let mut m: serde_json::Value = serde_json::from_str(&fs::read_to_string(&manifest).unwrap()).unwrap();
    let text = m.to_string().replace("\"key\"", "\"Key Light\"").replace("\"fill\"", "\"2nd-fill\"");
    m = serde_json::from_str(&text).unwrap();
    m["fixture_type"] = serde_json::json!({"Key Light": "spot"});
    m["survey"] = serde_json::json!({"Key Light": {"translate": [1.5, 2.0, -3.0], "rotate": [-30.0, 15.0, 0.0], "radius": 0.2, "cone_angle": 25.0}});
    fs::write(&manifest, m.to_string()).unwrap();
    let looks = dir.path().join("looks.json");
    fs::write(
        &looks,
        serde_json::json!({"symlight": 1, "looks": {
            "warm": {"Key Light": {"colour": [1.0, 0.6, 0.3], "gain": 2.0}, "2nd-fill": {"colour": [0.0, 0.0, 0.0]}},
            "dim_fill": {"2nd-fill": {"gain": 0.25}}}})
        .to_string(),
    )
    .unwrap();
    let out = dir.path().join("out");
    let folder = ingest(&manifest, &out, Some(&looks));
    assert_eq!(folder, out.join("test_shot"));
    for file in [
        "test_shot.exr",
        "test_shot.usda",
        "test_shot.capture.json",
        "test_shot.png",
        "test_shot.warm.png",
        "test_shot.beta.png",
    ] {
        assert!(folder.join(file).is_file(), "{file} missing");
    }
    // β's preview: a grey PNG of the first fixture's β, as the solved file holds it.
    let beta = &symlight_core::io::read_solved(&folder.join("test_shot.exr")).unwrap().beta.channels[0];
    let png = fs::File::open(folder.join("test_shot.beta.png")).unwrap();
    let mut reader = png::Decoder::new(std::io::BufReader::new(png)).read_info().unwrap();
    let mut grey = vec![0; reader.output_buffer_size().unwrap()];
    let info = reader.next_frame(&mut grey).unwrap();
    assert_eq!((info.color_type, info.width as usize * info.height as usize), (png::ColorType::Grayscale, beta.len()));
    let expected: Vec<u8> = beta.iter().map(|v| (v.clamp(0.0, 1.0) * 255.0 + 0.5) as u8).collect();
    assert!(grey[..info.buffer_size()] == expected[..], "the β preview is not β");
    let rig = folder.join("test_shot.usda");
    for schema in [false, true] {
        let report = check_rig(&rig, schema);
        assert_eq!(report["errors"], serde_json::json!([]), "schema {schema}: {report:#}");
        assert_eq!(report["schema_registered"], schema);
        assert_eq!(report["default_prim"], "/LightRig");
        assert_eq!((report["type"].as_str(), report["kind"].as_str()), (Some("Xform"), Some("assembly")));
        assert_eq!((report["up_axis"].as_str(), report["meters_per_unit"].as_f64()), (Some("Y"), Some(1.0)));
        let lights = report["lights"].as_object().unwrap();
        assert_eq!(lights.len(), 2, "one light per fixture: {lights:?}");
        let key = &lights["Key_Light"];
        let fill = &lights["_2nd_fill"];
        assert_eq!(key["type"], "SphereLight");
        assert!(key["api_schemas"].as_array().unwrap().contains(&"ShapingAPI".into()));
        assert_eq!(key["symlight:placement"], "surveyed");
        assert_eq!(key["xformOp:translate"], serde_json::json!([1.5, 2.0, -3.0]));
        assert!((key["inputs:shaping:cone:angle"].as_f64().unwrap() - 25.0).abs() < 1e-6);
        assert_eq!(fill["type"], "RectLight");
        assert_eq!(fill["symlight:placement"], "unknown");
        assert_eq!(key["symlight:fixtureName"], "Key Light");
        assert_eq!(fill["symlight:betaChannel"], "beta.2nd-fill");
        assert_eq!(key["symlight:colorSpace"], "ACEScg");
        let solved = &key["symlight:solved"];
        assert_eq!(solved["path"], "./test_shot.exr", "relative asset path");
        assert_eq!(
            Path::new(solved["resolved"].as_str().unwrap()),
            folder.join("test_shot.exr").canonicalize().unwrap()
        );
        if schema {
            assert!(key["api_schemas"].as_array().unwrap().contains(&"SymlightCaptureAPI".into()));
        }
        for light in [key, fill] {
            assert_eq!(light["local_colour_opinions"], serde_json::json!([]), "colour authored outside the variants");
        }
        // Each look's emitted colour (colour · intensity · 2^exposure) is the looks file's.
        let looks = &report["looks"];
        assert_eq!(report["default_look"], "captured");
        assert_eq!(looks.as_object().unwrap().len(), 3);
        assert!(close(&looks["captured"]["Key_Light"], KEY) && close(&looks["captured"]["_2nd_fill"], FILL), "{looks}");
        assert!(
            close(&looks["warm"]["Key_Light"], [2.0, 1.2, 0.6]) && close(&looks["warm"]["_2nd_fill"], [0.0; 3]),
            "{looks}"
        );
        assert!(
            close(&looks["dim_fill"]["Key_Light"], KEY)
                && close(&looks["dim_fill"]["_2nd_fill"], FILL.map(|v| v * 0.25)),
            "{looks}"
        );
    }
}

#[test]
fn the_validator_catches_a_wrong_attribute_type_with_the_schema() {
    // Proves the schema is what validation checks against: the same rig with one attribute of
    // the wrong type fails with the schema loaded.
    let dir = temp();
    let scene = render(&SceneSpec::two_fixtures(32, 20, 3));
    let folder =
        ingest(&write_capture(dir.path(), &scene, &swap_pair(), &Default::default()), &dir.path().join("out"), None);
    let rig = folder.join("test_shot.usda");
    let text = fs::read_to_string(&rig).unwrap();
    let broken = text.replacen(
        "uniform string symlight:betaChannel = \"beta.key\"",
        "uniform float symlight:betaChannel = 1.0",
        1,
    );
    assert_ne!(text, broken);
    let broken_rig = folder.join("broken.usda");
    fs::write(&broken_rig, broken).unwrap();
    assert_eq!(check_rig(&rig, true)["errors"], serde_json::json!([]));
    let errors = check_rig(&broken_rig, true)["errors"].as_array().unwrap().clone();
    assert!(!errors.is_empty() && errors.iter().any(|e| e.as_str().unwrap().contains("betaChannel")), "{errors:?}");
}

#[test]
fn a_five_fixture_rig_passes_too() {
    let dir = temp();
    let lights = (0..5)
        .map(|i| {
            let a = i as f32 * std::f32::consts::TAU / 5.0;
            PointLight { position: [0.8 + 0.5 * a.cos(), 0.5 + 0.35 * a.sin(), 0.5], intensity: 0.2 }
        })
        .collect();
    let scene = render(&SceneSpec { width: 64, height: 40, lights, specular: 0.0, ambient: 0.0, seed: 9 });
    // A cyclic schedule: frame k gives fixture i colour (i + k) mod 5.
    let palette = [[0.9, 0.2, 0.1], [0.2, 0.8, 0.2], [0.1, 0.3, 0.9], [0.7, 0.7, 0.1], [0.6, 0.1, 0.7]];
    let names = ["A.exr", "B.exr", "C.exr", "D.exr", "E.exr"];
    let frames: Vec<FrameSpec> =
        (0..5).map(|k| FrameSpec::new(names[k], &(0..5).map(|i| palette[(i + k) % 5]).collect::<Vec<_>>())).collect();
    let manifest = write_capture(dir.path(), &scene, &frames, &Default::default());
    let folder = ingest(&manifest, &dir.path().join("out"), None);
    for schema in [false, true] {
        let report = check_rig(&folder.join("test_shot.usda"), schema);
        assert_eq!(report["errors"], serde_json::json!([]), "{report:#}");
        assert_eq!(report["lights"].as_object().unwrap().len(), 5);
        let captured = &report["looks"]["captured"];
        for (i, name) in ["key", "fill", "rim", "back", "light5"].iter().enumerate().take(4) {
            assert!(close(&captured[name], palette[i]), "{name}: {captured}");
        }
    }
}

#[test]
fn relight_reads_the_same_looks_file() {
    let dir = temp();
    let scene = render(&SceneSpec::two_fixtures(32, 20, 3));
    let solved = solve(&write_capture(dir.path(), &scene, &swap_pair(), &Default::default()));
    let looks = dir.path().join("looks.json");
    fs::write(&looks, r#"{"symlight": 1, "looks": {"warm": {"key": {"colour": [1, 0.6, 0.3]}}, "cool": {"fill": {"colour": {"kelvin": 9000}}}}}"#).unwrap();
    let out = dir.path().join("shot.exr");
    let stdout = succeeds(&symlight([
        OsStr::new("relight"),
        solved.as_os_str(),
        "--looks".as_ref(),
        looks.as_os_str(),
        "-o".as_ref(),
        out.as_os_str(),
    ]));
    for look in ["warm", "cool"] {
        assert!(dir.path().join(format!("shot.{look}.exr")).is_file(), "{stdout}");
    }
    let warm = symlight_core::io::read_rgb(&dir.path().join("shot.warm.exr")).unwrap();
    let one = dir.path().join("one.exr");
    succeeds(&symlight([
        OsStr::new("relight"),
        solved.as_os_str(),
        "--looks".as_ref(),
        looks.as_os_str(),
        "--look".as_ref(),
        "warm".as_ref(),
        "-o".as_ref(),
        one.as_os_str(),
    ]));
    assert_eq!(symlight_core::io::read_rgb(&one).unwrap(), warm);
    let stderr = fails(&symlight([
        OsStr::new("relight"),
        solved.as_os_str(),
        "--looks".as_ref(),
        looks.as_os_str(),
        "--look".as_ref(),
        "noir".as_ref(),
        "-o".as_ref(),
        one.as_os_str(),
    ]));
    assert!(stderr.contains("--look noir: not in"), "{stderr}");
}
