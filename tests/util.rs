//! Helpers shared by the end-to-end tests: run the binary, write captures, read results.

use std::ffi::OsStr;
use std::path::{Path, PathBuf};
use std::process::{Command, Output};

use symlight_core::colour::{LinearSpace, LinearSpaces};
use symlight_core::eval::{compare, compare_map};
use symlight_core::io::Tag;
use symlight_core::scene::{add_noise, compose, Scene};
use symlight_core::{io, Image};

pub const KEY: [f32; 3] = [0.77, 0.11, 0.19];
pub const FILL: [f32; 3] = [0.07, 0.08, 0.23];

/// Run the built binary with a clean environment (PATH only) and return what it did.
pub fn symlight<I, S>(args: I) -> Output
where
    I: IntoIterator<Item = S>,
    S: AsRef<OsStr>,
{
    symlight_with_env(args, &[])
}

/// Run the built binary with a clean environment plus `env`.
pub fn symlight_with_env<I, S>(args: I, env: &[(&str, &OsStr)]) -> Output
where
    I: IntoIterator<Item = S>,
    S: AsRef<OsStr>,
{
    Command::new(env!("CARGO_BIN_EXE_symlight"))
        .args(args)
        .env_clear()
        .env("PATH", std::env::var_os("PATH").unwrap_or_default())
        .envs(env.iter().copied())
        .output()
        .expect("the symlight binary runs")
}

/// Assert the command succeeded; returns its stdout.
pub fn succeeds(output: &Output) -> String {
    assert!(
        output.status.success(),
        "symlight failed ({}):\nstdout: {}\nstderr: {}",
        output.status,
        String::from_utf8_lossy(&output.stdout),
        String::from_utf8_lossy(&output.stderr)
    );
    String::from_utf8_lossy(&output.stdout).into_owned()
}

/// Assert the command failed with exit code 1 and a one-line `error:`; returns stderr.
pub fn fails(output: &Output) -> String {
    let stderr = String::from_utf8_lossy(&output.stderr).into_owned();
    assert_eq!(output.status.code(), Some(1), "expected failure, got {}; stderr: {stderr}", output.status);
    assert!(stderr.starts_with("error: "), "no error line: {stderr}");
    assert!(!stderr.contains("panicked"), "panic: {stderr}");
    stderr
}

/// A frame to write: colours per fixture, exposure.
pub struct FrameSpec {
    pub name: &'static str,
    pub colours: Vec<[f32; 3]>,
    pub exposure: f32,
}

impl FrameSpec {
    pub fn new(name: &'static str, colours: &[[f32; 3]]) -> Self {
        FrameSpec { name, colours: colours.to_vec(), exposure: 1.0 }
    }
}

/// The swapped pair of the example colours.
pub fn swap_pair() -> Vec<FrameSpec> {
    vec![FrameSpec::new("A.exr", &[KEY, FILL]), FrameSpec::new("B.exr", &[FILL, KEY])]
}

/// Options for writing a capture.
#[derive(Default)]
pub struct CaptureOptions {
    /// Write the scene's ambient as dark.exr and add it to every frame.
    pub ambient: bool,
    /// Gaussian noise sigma added to every frame (and the dark frame).
    pub noise: f32,
}

/// Write a capture of `scene` into `dir` (frames, optional dark frame, manifest); returns the
/// manifest path.
pub fn write_capture(dir: &Path, scene: &Scene, frames: &[FrameSpec], options: &CaptureOptions) -> PathBuf {
    let fixtures = ["key", "fill", "rim", "back", "light5", "light6"];
    let n = scene.fixtures.len();
    let mut frame_json = Vec::new();
    for (k, frame) in frames.iter().enumerate() {
        let mut image = compose(scene, &frame.colours, options.ambient, frame.exposure);
        if options.noise > 0.0 {
            add_noise(&mut image, options.noise, 100 + k as u64);
        }
        io::write_rgb(&dir.join(frame.name), &image, &tag()).unwrap();
        let emit: serde_json::Map<String, serde_json::Value> =
            (0..n).map(|i| (fixtures[i].to_string(), serde_json::json!(frame.colours[i]))).collect();
        frame_json.push(serde_json::json!({ "image": frame.name, "emit": emit, "exposure": frame.exposure }));
    }
    let mut manifest = serde_json::json!({
        "symlight": 1, "name": "test_shot", "colorspace": "ACEScg",
        "fixtures": fixtures[..n], "frames": frame_json });
    if options.ambient {
        let mut dark = scene.ambient.clone().expect("scene has ambient");
        if options.noise > 0.0 {
            add_noise(&mut dark, options.noise, 99);
        }
        io::write_rgb(&dir.join("dark.exr"), &dark, &tag()).unwrap();
        manifest["ambient"] = "dark.exr".into();
    }
    let path = dir.join("capture.json");
    std::fs::write(&path, serde_json::to_string_pretty(&manifest).unwrap()).unwrap();
    path
}

/// Solve a manifest with the binary; returns the solved EXR path.
pub fn solve(manifest: &Path) -> PathBuf {
    let out = manifest.with_file_name("solved.exr");
    succeeds(&symlight([OsStr::new("solve"), manifest.as_os_str(), OsStr::new("-o"), out.as_os_str()]));
    out
}

/// Test captures are ACEScg: the working space of the built-in OpenColorIO config, so the
/// solve runs in the space the ground truth is composed in.
pub fn tag() -> Tag {
    Tag::linear(LinearSpace::AcesCg)
}

/// Mean ΔE00 of an image file against an in-memory truth (ACEScg, white Y = 1).
pub fn delta_e(path: &Path, truth: &Image) -> f64 {
    compare(&io::read_rgb(path).unwrap(), truth, &LinearSpaces, "ACEScg", 1.0).unwrap().mean
}

/// The 99.9th percentile of ΔE00 between the RGB EXR at `path` and `truth` (ACEScg, white Y = 1).
pub fn delta_e_p999(path: &Path, truth: &Image) -> f64 {
    let (_, mut map) = compare_map(&io::read_rgb(path).unwrap(), truth, &LinearSpaces, "ACEScg", 1.0).unwrap();
    map.sort_by(f32::total_cmp);
    f64::from(map[(map.len() * 999 / 1000).min(map.len() - 1)])
}

/// A fresh temporary folder.
pub fn temp() -> tempfile::TempDir {
    tempfile::tempdir().unwrap()
}

/// Write an RGB float EXR as a camera or another tool might, NaN and infinities included (the
/// library's own writers refuse non-finite samples).
pub fn write_frame_unchecked(path: &Path, image: &Image) {
    let at = |c: usize, x: usize, y: usize| image.channels[c][y * image.width + x];
    exr::prelude::write_rgb_file(path, image.width, image.height, |x, y| (at(0, x, y), at(1, x, y), at(2, x, y)))
        .unwrap();
}
