//! The default path on data this project's generator did not make: a room path-traced by
//! Mitsuba 3 (`tests/corpus/render.py`: coloured walls whose inter-reflections change each
//! fixture's colour, glossy plastic, rough gold, fine and coarse textures, flat single-colour
//! walls, hard and soft shadows), each fixture rendered alone, frames composed by linearity in
//! the capture space. Every capture is solved and relit by the binary with **no flags**, as a
//! user runs it; looks are given in the working space (ACEScg, the built-in config's
//! scene_linear) and scored against the truth converted into it.

#![allow(clippy::needless_range_loop)] // frame × fixture × channel tables read best indexed

use std::ffi::OsStr;
use std::path::{Path, PathBuf};

use symlight_core::colour::default_system;
use symlight_core::eval::compare_map;
use symlight_core::io::{self, Tag};
use symlight_core::{relight, solve, Image, Look, ResolvedManifest, Rng, Schedule};

use crate::util::{succeeds, symlight, temp};

/// The working space looks are given in and relit files are written in by default.
const WORKING: &str = "ACEScg";

const FIXTURES: [&str; 3] = ["key", "fill", "rim"];

/// Each fixture of the room alone under white light, linear Rec.709 (Mitsuba's `scalar_rgb`).
fn fixture_images() -> Vec<Image> {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/corpus");
    FIXTURES.iter().map(|f| io::read_rgb(&dir.join(format!("room.{f}.exr"))).unwrap()).collect()
}

/// The fixtures in `space` (converted from Rec.709 as a camera's matrix would).
fn fixtures_in(space: &str) -> Vec<Image> {
    let system = default_system().unwrap();
    let mut images = fixture_images();
    for image in &mut images {
        system.convert_image(image, "lin_rec709", space).unwrap();
    }
    images
}

/// A frame: `Σ_i colours[i] ⊙ fixtures[i]`, per channel (the physics, in the capture space).
fn compose(fixtures: &[Image], colours: &[[f32; 3]]) -> Image {
    let (width, height) = (fixtures[0].width, fixtures[0].height);
    let mut frame = Image::zeros(width, height, 3);
    for (image, colour) in fixtures.iter().zip(colours) {
        for c in 0..3 {
            for (out, v) in frame.channels[c].iter_mut().zip(&image.channels[c]) {
                *out += colour[c] * v;
            }
        }
    }
    frame
}

/// A capture to write: the frames' colours (in `emit_space`), the spaces, the frames as stored.
struct Capture<'a> {
    schedule: &'a [Vec<[f32; 3]>],
    frames: Vec<Image>,
    frame_space: &'a str,
    emit_space: &'a str,
    /// The sensor's noise (read, shot) written into the manifest, if given.
    noise: Option<(f32, f32)>,
}

/// Write `capture` into `dir`; returns the manifest.
fn write(dir: &Path, capture: &Capture) -> PathBuf {
    let system = default_system().unwrap();
    let n = capture.schedule[0].len();
    let mut frames = Vec::new();
    for (k, (colours, image)) in capture.schedule.iter().zip(&capture.frames).enumerate() {
        let name = format!("frame{k}.exr");
        io::write_rgb(&dir.join(&name), image, &Tag::for_space(system.as_ref(), capture.frame_space)).unwrap();
        let emit: serde_json::Map<String, serde_json::Value> =
            (0..n).map(|i| (FIXTURES[i].to_string(), serde_json::json!(colours[i]))).collect();
        frames.push(serde_json::json!({"image": name, "emit": emit}));
    }
    let manifest = serde_json::json!({"symlight": 1, "name": "room", "colorspace": capture.frame_space,
        "emit_colorspace": capture.emit_space, "fixtures": FIXTURES[..n], "frames": frames});
    let mut manifest = manifest;
    if let Some((read, shot)) = capture.noise {
        manifest["noise"] = serde_json::json!({"read": read, "shot": shot});
    }
    let path = dir.join("capture.json");
    std::fs::write(&path, serde_json::to_string_pretty(&manifest).unwrap()).unwrap();
    path
}

/// `symlight solve capture.json -o solved.exr`, no flags.
fn solve_default(manifest: &Path) -> PathBuf {
    let out = manifest.with_file_name("solved.exr");
    succeeds(&symlight([OsStr::new("solve"), manifest.as_os_str(), OsStr::new("-o"), out.as_os_str()]));
    out
}

/// `symlight relight solved.exr --light NAME=R,G,B… -o OUT`, colours in the working space.
fn relight_default(solved: &Path, colours: &[[f32; 3]], out: &Path) -> Image {
    let mut args: Vec<String> =
        vec!["relight".into(), solved.display().to_string(), "-o".into(), out.display().to_string()];
    for (name, c) in FIXTURES.iter().zip(colours) {
        args.push("--light".into());
        args.push(format!("{name}={},{},{}", c[0], c[1], c[2]));
    }
    succeeds(&symlight(&args));
    assert_eq!(io::read_colorspace(out).unwrap().as_deref(), Some(WORKING), "relit files are in the working space");
    io::read_rgb(out).unwrap()
}

/// A look's colours, given in the working space, converted into `capture_space`.
fn in_capture(colours: &[[f32; 3]], capture_space: &str) -> Vec<[f32; 3]> {
    let system = default_system().unwrap();
    colours.iter().map(|c| system.convert_colour(*c, WORKING, capture_space).unwrap()).collect()
}

/// An image in `capture_space` converted into the working space.
fn in_working(mut image: Image, capture_space: &str) -> Image {
    default_system().unwrap().convert_image(&mut image, capture_space, WORKING).unwrap();
    image
}

/// The truth of a look given in the working space: composed in the capture space from the
/// colours converted into it, then converted into the working space.
fn truth(fixtures: &[Image], capture_space: &str, colours: &[[f32; 3]]) -> Image {
    in_working(compose(fixtures, &in_capture(colours, capture_space)), capture_space)
}

/// What the camera itself would see of a look given in the working space, noise-free: its
/// mosaic and demosaic of the truth in the capture space, converted into the working space.
fn seen_by_camera(fixtures: &[Image], capture_space: &str, colours: &[[f32; 3]]) -> Image {
    in_working(camera(&compose(fixtures, &in_capture(colours, capture_space)), None), capture_space)
}

/// Mean ΔE00 and the 99.9th percentile of `image` against `truth`, both in the working space.
fn score(image: &Image, truth: &Image) -> (f64, f64) {
    let system = default_system().unwrap();
    let (stats, map) = compare_map(image, truth, system.as_ref(), WORKING, 1.0).unwrap();
    let mut sorted = map.clone();
    sorted.sort_by(f32::total_cmp);
    (stats.mean, f64::from(sorted[(sorted.len() * 999 / 1000).min(sorted.len() - 1)]))
}

/// Three new looks per fixture count, in the working space: warm, cool, and one fixture off.
fn looks(n: usize) -> Vec<Vec<[f32; 3]>> {
    let all = [
        [[1.0, 0.62, 0.32], [0.25, 0.45, 1.0], [0.6, 0.6, 0.6]],
        [[0.35, 0.9, 0.45], [0.9, 0.3, 0.55], [0.1, 0.15, 0.8]],
        [[1.0, 1.0, 1.0], [0.0, 0.0, 0.0], [0.9, 0.45, 0.1]],
    ];
    all.iter().map(|l| l[..n].to_vec()).collect()
}

/// The paper's two colours swapped; three fixtures: a cyclic permutation.
fn schedule(n: usize) -> Vec<Vec<[f32; 3]>> {
    let colours = [[0.77, 0.11, 0.19], [0.07, 0.08, 0.23], [0.12, 0.62, 0.15]];
    (0..n).map(|k| (0..n).map(|i| colours[(i + k) % n]).collect()).collect()
}

/// [`schedule`] with frame 0 shot again at the end: the repeat is a witness of the noise.
fn schedule_with_repeat(n: usize) -> Vec<Vec<[f32; 3]>> {
    let mut schedule = schedule(n);
    schedule.push(schedule[0].clone());
    schedule
}

/// Solve and relight a noise-free capture of `n` fixtures measured in `capture_space`, frames
/// stored in `frame_space`; returns the worst look's mean ΔE00 and frame 0's 99.9th percentile.
fn noise_free(schedule: &[Vec<[f32; 3]>], capture_space: &str, frame_space: &str) -> (f64, f64) {
    let system = default_system().unwrap();
    let dir = temp();
    let fixtures = fixtures_in(capture_space);
    let n = schedule[0].len();
    let mut frames: Vec<Image> = schedule.iter().map(|colours| compose(&fixtures[..n], colours)).collect();
    for frame in &mut frames {
        system.convert_image(frame, capture_space, frame_space).unwrap();
    }
    let capture = Capture { schedule, frames, frame_space, emit_space: capture_space, noise: None };
    let solved = solve_default(&write(dir.path(), &capture));
    let used = io::read_solved(&solved).unwrap().manifest.noise;
    eprintln!("{n} fixtures, {} frames: the solve's noise model {used:?}", schedule.len());
    let mut worst = 0.0f64;
    for (j, look) in looks(n).iter().enumerate() {
        let relit = relight_default(&solved, look, &dir.path().join(format!("look{j}.exr")));
        let truth = truth(&fixtures[..n], capture_space, look);
        let (mean, _) = score(&relit, &truth);
        let in_capture: Vec<Image> = schedule.iter().map(|colours| compose(&fixtures[..n], colours)).collect();
        let paper = score(&papers_formula(schedule, &in_capture, capture_space, look), &truth).0;
        eprintln!("{n} fixtures, measured in {capture_space}, frames in {frame_space}: look {j} mean ΔE00 {mean:.5} (the paper's formula {paper:.4})");
        worst = worst.max(mean);
    }
    // Frame 0 relit with its own colours, given in the working space.
    let own: Vec<[f32; 3]> =
        schedule[0].iter().map(|c| system.convert_colour(*c, capture_space, WORKING).unwrap()).collect();
    let relit = relight_default(&solved, &own, &dir.path().join("frame0.exr"));
    let mut frame0 = compose(&fixtures[..n], &schedule[0]);
    system.convert_image(&mut frame0, capture_space, WORKING).unwrap();
    let (_, p999) = score(&relit, &frame0);
    eprintln!("  frame 0 relit with its own colours: 99.9th percentile ΔE00 {p999:.5}");
    (worst, p999)
}

#[test]
fn noise_free_captures_measured_in_rec709_relight_exactly_in_acescg_with_no_flags() {
    // Lone schedules, and the same with a repeated frame (which measures the noise: none).
    for n in [2, 3] {
        for (what, schedule) in [("lone", schedule(n)), ("repeat", schedule_with_repeat(n))] {
            let (worst, p999) = noise_free(&schedule, "lin_rec709", "lin_rec709");
            assert!(worst <= 0.01, "{n} fixtures, {what}: worst look {worst:.4} mean ΔE00");
            assert!(
                p999 <= 0.01,
                "{n} fixtures, {what}: frame 0 relit with its own colours, 99.9th percentile {p999:.4}"
            );
        }
    }
}

#[test]
fn noise_free_frames_encoded_acescct_relight_exactly() {
    let (worst, p999) = noise_free(&schedule(2), "lin_rec709", "ACEScct");
    assert!(worst <= 0.01 && p999 <= 0.01, "worst look {worst:.4}, frame 0 p99.9 {p999:.4}");
}

#[test]
fn noise_free_captures_measured_in_camera_gamuts_relight_exactly_in_acescg() {
    for (space, frames, n) in
        [("Linear ARRI Wide Gamut 4", "Linear ARRI Wide Gamut 4", 2), ("Linear S-Gamut3", "ACEScct", 3)]
    {
        let (worst, p999) = noise_free(&schedule(n), space, frames);
        assert!(
            worst <= 0.01 && p999 <= 0.01,
            "{space}, frames in {frames}: worst look {worst:.4}, frame 0 p99.9 {p999:.4}"
        );
    }
}

/// A lone pair has no witness of its noise: the renderer's per-fixture sampling noise (0.75% of
/// each fixture's image, independent between them, shared by both frames) is a deviation from
/// the β model that one pixel cannot tell from frame noise. Its pattern over the channels tells:
/// sensor noise would show in every channel as the schedule amplifies it, and in the quietest
/// one it is far below any camera's noise, so it is taken as the scene's own and the separation
/// is exact, with no flags.
#[test]
fn a_noise_free_lone_pair_relights_exactly_with_no_flags() {
    let (worst, p999) = noise_free(&schedule(2), "lin_rec709", "lin_rec709");
    assert!(worst <= 0.01 && p999 <= 0.01, "worst look {worst:.4}, frame 0 p99.9 {p999:.4}");
}

/// The sensor's degradations of one raw sample: shot and read noise, clipping at black and
/// white, 16-bit quantisation.
struct Sensor {
    read: f32,
    shot: f32,
    seed: u64,
}

/// A camera: a Bayer mosaic (RGGB), with `sensor`'s degradations of each raw sample (none: the
/// camera's exact view), then a bilinear demosaic (which correlates the noise between
/// neighbours, as every real pipeline does, and interpolates the scene between its samples).
fn camera(frame: &Image, sensor: Option<&Sensor>) -> Image {
    let (width, height) = (frame.width, frame.height);
    let mut rng = Rng(sensor.map_or(0, |s| s.seed));
    let channel_at = |x: usize, y: usize| match (x % 2, y % 2) {
        (0, 0) => 0,
        (1, 1) => 2,
        _ => 1,
    };
    let mut raw = vec![0.0f32; width * height];
    for y in 0..height {
        for x in 0..width {
            let v = frame.channels[channel_at(x, y)][y * width + x];
            raw[y * width + x] = match sensor {
                Some(Sensor { read, shot, .. }) => {
                    let noisy = v + (read * read + shot * v.max(0.0)).sqrt() * rng.gaussian();
                    (noisy.clamp(0.0, 1.0) * 65535.0).round() / 65535.0
                }
                None => v,
            };
        }
    }
    let mut out = Image::zeros(width, height, 3);
    for y in 0..height {
        for x in 0..width {
            for c in 0..3 {
                let (mut sum, mut count) = (0.0f32, 0.0f32);
                for v in y.saturating_sub(1)..(y + 2).min(height) {
                    for u in x.saturating_sub(1)..(x + 2).min(width) {
                        if channel_at(u, v) == c {
                            sum += raw[v * width + u];
                            count += 1.0;
                        }
                    }
                }
                out.channels[c][y * width + x] = if channel_at(x, y) == c { raw[y * width + x] } else { sum / count };
            }
        }
    }
    out
}

/// The paper's formula on the same frames (β and `S` per pixel, no separation or filter),
/// relit in the capture space and converted into the working space.
fn papers_formula(schedule: &[Vec<[f32; 3]>], frames: &[Image], capture_space: &str, colours: &[[f32; 3]]) -> Image {
    let n = schedule[0].len();
    let emits: Vec<serde_json::Value> = schedule
        .iter()
        .map(|colours| {
            let emit: serde_json::Map<String, serde_json::Value> =
                (0..n).map(|i| (FIXTURES[i].to_string(), serde_json::json!(colours[i]))).collect();
            serde_json::json!({"image": "f.exr", "emit": emit})
        })
        .collect();
    let text = serde_json::json!({"symlight": 1, "name": "paper", "colorspace": capture_space,
        "fixtures": FIXTURES[..n], "frames": emits});
    let manifest = ResolvedManifest::parse(&text.to_string(), "paper.json".as_ref()).unwrap();
    let solved = solve(&manifest, &Schedule::compile(&manifest).unwrap(), frames, None).unwrap();
    let mut look = Look::captured(&solved.manifest);
    look.colours = in_capture(colours, capture_space);
    in_working(relight(&solved, &look), capture_space)
}

/// Each look's error as a ratio to the paper's formula on the same frames, scored twice: against
/// the scene's truth, and against what the camera itself would see of the look noise-free (its
/// mosaic and demosaic of the truth: a relight cannot undo the demosaic's interpolation, which
/// here costs 1.4–1.9 mean ΔE00 on its own, more than the noise, and hides what the estimate does).
struct Ratios {
    scene: Vec<f64>,
    camera: Vec<f64>,
}

/// Under camera noise (estimated by the solve unless `given`, when the manifest holds the
/// sensor's read and shot noise): symlight's default path against the paper's formula on the
/// same frames, per look.
fn under_noise(schedule: &[Vec<[f32; 3]>], read: f32, shot: f32, given: bool) -> Ratios {
    let dir = temp();
    let capture_space = "lin_rec709";
    let fixtures = fixtures_in(capture_space);
    let n = schedule[0].len();
    let frames: Vec<Image> = schedule
        .iter()
        .enumerate()
        .map(|(k, colours)| {
            camera(&compose(&fixtures[..n], colours), Some(&Sensor { read, shot, seed: 40 + k as u64 }))
        })
        .collect();
    let noise = given.then_some((read, shot));
    let capture =
        Capture { schedule, frames: frames.clone(), frame_space: capture_space, emit_space: capture_space, noise };
    let solved = solve_default(&write(dir.path(), &capture));
    let used = io::read_solved(&solved).unwrap().manifest.noise;
    eprintln!("{n} fixtures, read {read}, shot {shot}: the solve's noise model {used:?}");
    let mut ratios = Ratios { scene: Vec::new(), camera: Vec::new() };
    for (j, look) in looks(n).iter().enumerate() {
        let ours = relight_default(&solved, look, &dir.path().join(format!("look{j}.exr")));
        let paper = papers_formula(schedule, &frames, capture_space, look);
        let (truth, seen) =
            (truth(&fixtures[..n], capture_space, look), seen_by_camera(&fixtures[..n], capture_space, look));
        let (ours_scene, paper_scene) = (score(&ours, &truth).0, score(&paper, &truth).0);
        let (ours_seen, paper_seen) = (score(&ours, &seen).0, score(&paper, &seen).0);
        let (scene, camera) = (ours_scene / paper_scene, ours_seen / paper_seen);
        eprintln!(
            "{n} fixtures, read {read}, shot {shot}: look {j}: symlight {ours_scene:.4}, paper {paper_scene:.4}, ratio {scene:.3}; against the camera's view {ours_seen:.4}, {paper_seen:.4}, ratio {camera:.3}"
        );
        ratios.scene.push(scene);
        ratios.camera.push(camera);
    }
    ratios
}

fn median(mut values: Vec<f64>) -> f64 {
    values.sort_by(f64::total_cmp);
    values[values.len() / 2]
}

#[test]
fn under_camera_noise_the_default_path_never_loses_to_the_papers_formula() {
    let (mut scene, mut camera) = (Vec::new(), Vec::new());
    for (read, shot) in [(0.0005, 0.0), (0.002, 2e-5), (0.005, 0.0), (0.01, 1e-4)] {
        for n in [2, 3] {
            let these = under_noise(&schedule(n), read, shot, false);
            for (what, ratios) in [("scene", &these.scene), ("camera's view", &these.camera)] {
                assert!(ratios.iter().all(|r| *r <= 1.0), "{n} fixtures, read {read}, shot {shot}, {what}: {ratios:?}");
            }
            scene.extend(these.scene);
            camera.extend(these.camera);
        }
    }
    for (what, ratios) in [("scene", scene), ("camera's view", camera)] {
        let median = median(ratios.clone());
        assert!(median <= 0.9, "{what}: median look {median:.3}× the paper's formula: {ratios:?}");
    }
}

/// Measured from a repeated frame (on the mosaic phase of the sensor's own samples: the
/// sensor's noise), every look is at most 0.85× the paper's formula against the camera's
/// noise-free view (measured 0.26–0.85×; against the scene, where the demosaic's own error, the
/// same for both, dominates at low noise, 0.69–0.93×).
#[test]
fn with_a_repeated_frame_measuring_the_noise_every_look_beats_the_papers_formula() {
    let (mut scene, mut camera) = (0.0f64, 0.0f64);
    for (read, shot) in [(0.0005, 0.0), (0.002, 2e-5), (0.01, 1e-4)] {
        for n in [2, 3] {
            let ratios = under_noise(&schedule_with_repeat(n), read, shot, false);
            scene = ratios.scene.iter().fold(scene, |m, r| m.max(*r));
            camera = ratios.camera.iter().fold(camera, |m, r| m.max(*r));
        }
    }
    assert!(scene <= 0.95, "worst look {scene:.3}× the paper's formula against the scene");
    assert!(camera <= 0.85, "worst look {camera:.3}× the paper's formula against the camera's view");
}

/// With the sensor's noise given in the manifest (its read and shot noise at the raw samples, as
/// the camera's maker or a raw-domain calibration states them), every look is at most 0.85× the
/// paper's formula against the camera's noise-free view (measured 0.27–0.84×; against the scene,
/// where the demosaic's own error dominates at low noise, 0.67–0.94×).
#[test]
fn with_the_sensors_noise_given_every_look_beats_the_papers_formula_by_fifteen_percent() {
    let mut worst = 0.0f64;
    for (read, shot) in [(0.0005, 0.0), (0.002, 2e-5), (0.01, 1e-4)] {
        for n in [2, 3] {
            let ratios = under_noise(&schedule(n), read, shot, true);
            worst = ratios.camera.iter().fold(worst, |m, r| m.max(*r));
        }
    }
    assert!(worst <= 0.85, "worst look {worst:.3}× the paper's formula against the camera's view");
}
