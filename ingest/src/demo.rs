//! The demo: the whole job on a built-in sample, checked against ground truth (feature `demo`).
//!
//! Renders a two-fixture set with the core's scene generator, writes the swapped capture pair
//! and a dark frame with a manifest, solves it through the same path as `symlight solve`, relights
//! four looks, and compares each with the look composed directly from the per-fixture images.

use std::path::{Path, PathBuf};

use symlight_core::colour::{default_system, ColourSystem};
use symlight_core::eval::compare;
use symlight_core::io::{self, Tag};
use symlight_core::scene::{add_sensor_noise, compose, render, Scene, SceneSpec};
use symlight_core::{relight, Image, Look, SolveOptions, Solved};

use crate::{preview_exposure, solve_manifest, write_solved, Result};

const KEY: [f32; 3] = [0.77, 0.11, 0.19];
const FILL: [f32; 3] = [0.07, 0.08, 0.23];
/// The sample's size.
pub const WIDTH: usize = 480;
/// The sample's size.
pub const HEIGHT: usize = 300;
/// The generator's numbers are declared ACEScg, the working space of the built-in config, so
/// the solve runs in the space the ground truth was composed in.
const SPACE: &str = "ACEScg";

struct DemoLook {
    name: &'static str,
    colours: [[f32; 3]; 2],
    gains: [f32; 2],
}

const LOOKS: [DemoLook; 4] = [
    DemoLook { name: "tungsten_and_sky", colours: [[1.0, 0.62, 0.32], [0.3, 0.5, 1.0]], gains: [1.0, 1.0] },
    DemoLook { name: "key_only", colours: [KEY, [0.0; 3]], gains: [1.0, 1.0] },
    DemoLook { name: "moonlight_fill", colours: [[0.9, 0.85, 0.8], [0.35, 0.55, 1.0]], gains: [0.3, 2.5] },
    DemoLook { name: "warm_fill_only", colours: [[0.0; 3], [1.0, 0.7, 0.4]], gains: [1.0, 1.5] },
];

/// How many times [`run`] calls its `step` callback.
pub const STEPS: usize = 4 + LOOKS.len();

/// One relit look against its ground truth.
#[derive(Debug, Clone)]
pub struct LookResult {
    /// The look's name.
    pub name: &'static str,
    /// Mean CIEDE2000 against the truth composed from each fixture alone.
    pub mean: f64,
    /// Largest CIEDE2000.
    pub max: f64,
    /// The relit EXR.
    pub exr: PathBuf,
}

/// What the demo wrote.
#[derive(Debug, Clone)]
pub struct Demo {
    /// The capture manifest.
    pub manifest: PathBuf,
    /// The solved EXR.
    pub solved: PathBuf,
    /// The folder of previews.
    pub previews: PathBuf,
    /// The contact sheet (A, B, β, reflectance / the relit looks).
    pub contact: PathBuf,
    /// Each look against its ground truth.
    pub looks: Vec<LookResult>,
}

/// The folders of a demo run.
struct Folders {
    capture: PathBuf,
    looks: PathBuf,
    truth: PathBuf,
    previews: PathBuf,
}

/// Run the demo into `out`, calling `step` with what it does next.
pub fn run(out: &Path, mut step: impl FnMut(&str)) -> Result<Demo> {
    let folders = Folders {
        capture: out.join("capture"),
        looks: out.join("looks"),
        truth: out.join("truth"),
        previews: out.join("previews"),
    };
    for dir in [&folders.capture, &folders.looks, &folders.truth, &folders.previews] {
        std::fs::create_dir_all(dir).map_err(|e| symlight_core::Error::Io { path: dir.clone(), source: e })?;
    }
    step("rendering the sample set");
    let mut spec = SceneSpec::two_fixtures(WIDTH, HEIGHT, 2014);
    spec.ambient = 0.04;
    let scene = render(&spec);
    let system = default_system()?;
    let system = system.as_ref();
    step("writing the capture");
    let (frames, manifest) = write_capture(&scene, &folders.capture, system)?;
    step("solving");
    let options = SolveOptions { working_space: Some(SPACE.into()), ..Default::default() };
    let solved = solve_manifest(&manifest, system, &options)?;
    let solved_path = out.join("solved.exr");
    write_solved(&solved_path, &solved, system, &Default::default())?;
    let mut sheet = vec![frames[0].clone(), frames[1].clone(), solved.beta.clone(), solved.reflectance.clone()];
    let mut looks = Vec::new();
    for look in &LOOKS {
        step(&format!("relighting {}", look.name));
        let (result, relit) = relight_look(&scene, &solved, look, &folders, system)?;
        looks.push(result);
        sheet.push(relit);
    }
    step("previews");
    let contact = out.join("contact.png");
    write_previews(&frames, &solved, &sheet, &folders.previews, &contact, system)?;
    Ok(Demo { manifest, solved: solved_path, previews: folders.previews, contact, looks })
}

/// A sample capture set of any size for benchmarks: the demo's scene at `width × height`, with a
/// camera's noise (read 0.002, shot 0.001) so the noise-aware estimate runs as on a photograph;
/// returns the manifest's path.
pub fn write_sample_capture(dir: &Path, width: usize, height: usize, system: &dyn ColourSystem) -> Result<PathBuf> {
    std::fs::create_dir_all(dir).map_err(|e| symlight_core::Error::Io { path: dir.to_path_buf(), source: e })?;
    let mut spec = SceneSpec::two_fixtures(width, height, 2014);
    spec.ambient = 0.04;
    let scene = render(&spec);
    let noisy = |mut image: Image, seed| {
        add_sensor_noise(&mut image, 0.002, 0.001, seed);
        image
    };
    let frames = [
        noisy(compose(&scene, &[KEY, FILL], true, 1.0), 1),
        noisy(compose(&scene, &[FILL, KEY], true, 1.0), 2),
        noisy(scene.ambient.clone().expect("the demo scene has ambient"), 3),
    ];
    write_frames(&frames, dir, system)
}

/// The swapped pair and the dark frame, and their manifest; returns frames A and B.
fn write_capture(scene: &Scene, dir: &Path, system: &dyn ColourSystem) -> Result<([Image; 2], PathBuf)> {
    let frame_a = compose(scene, &[KEY, FILL], true, 1.0);
    let frame_b = compose(scene, &[FILL, KEY], true, 1.0);
    let dark = scene.ambient.clone().expect("the demo scene has ambient");
    let frames = [frame_a, frame_b, dark];
    let manifest_path = write_frames(&frames, dir, system)?;
    let [frame_a, frame_b, _] = frames;
    Ok(([frame_a, frame_b], manifest_path))
}

/// Frames A, B and the dark frame as float EXRs, and the demo's manifest; returns its path.
fn write_frames(frames: &[Image; 3], dir: &Path, system: &dyn ColourSystem) -> Result<PathBuf> {
    let tag = Tag::for_space(system, SPACE);
    for (name, image) in ["A.exr", "B.exr", "dark.exr"].into_iter().zip(frames) {
        io::write_rgb(&dir.join(name), image, &tag)?;
    }
    let manifest_path = dir.join("capture.json");
    let manifest = serde_json::json!({
        "symlight": 1, "name": "demo_shot010_take01", "colorspace": SPACE,
        "fixtures": ["key", "fill"],
        "frames": [ {"image": "A.exr", "emit": {"key": KEY, "fill": FILL}},
                    {"image": "B.exr", "emit": {"key": FILL, "fill": KEY}} ],
        "ambient": "dark.exr" });
    let text = serde_json::to_string_pretty(&manifest).expect("a JSON value serialises") + "\n";
    io::write_text(&manifest_path, &text)?;
    Ok(manifest_path)
}

/// Relight one look, write it, its truth and its preview; returns its score and the relit
/// image at preview exposure (for the contact sheet).
fn relight_look(
    scene: &Scene,
    solved: &Solved,
    look: &DemoLook,
    folders: &Folders,
    system: &dyn ColourSystem,
) -> Result<(LookResult, Image)> {
    let mut chosen = Look::captured(&solved.manifest);
    chosen.colours = look.colours.to_vec();
    chosen.gains = look.gains.to_vec();
    let relit = relight(solved, &chosen);
    let colours: Vec<[f32; 3]> = look.colours.iter().zip(look.gains).map(|(c, g)| c.map(|v| v * g)).collect();
    let truth = compose(scene, &colours, true, 1.0);
    let stats = compare(&relit, &truth, system, SPACE, 1.0)?;
    let tag = Tag::for_space(system, SPACE);
    let exr = folders.looks.join(format!("{}.exr", look.name));
    io::write_rgb(&exr, &relit, &tag)?;
    io::write_rgb(&folders.truth.join(format!("{}.exr", look.name)), &truth, &tag)?;
    let exposure = preview_exposure(&relit);
    io::write_preview_png(&folders.looks.join(format!("{}.png", look.name)), &relit, exposure, system, SPACE)?;
    let result = LookResult { name: look.name, mean: stats.mean, max: stats.max, exr };
    Ok((result, relit.scaled(exposure)))
}

/// Previews of the capture, β and the reflectance, and the contact sheet.
fn write_previews(
    frames: &[Image; 2],
    solved: &Solved,
    sheet: &[Image],
    dir: &Path,
    contact: &Path,
    system: &dyn ColourSystem,
) -> Result<()> {
    let exposure = preview_exposure(&frames[0]);
    let reflectance_exposure = preview_exposure(&solved.reflectance);
    io::write_preview_png(&dir.join("A.png"), &frames[0], exposure, system, SPACE)?;
    io::write_preview_png(&dir.join("B.png"), &frames[1], exposure, system, SPACE)?;
    // β is data: shown as is, not through the display transform.
    io::write_png(&dir.join("beta_key.png"), &first_channel(&solved.beta))?;
    io::write_preview_png(&dir.join("reflectance.png"), &solved.reflectance, reflectance_exposure, system, SPACE)?;
    let exposures = [exposure, exposure, 1.0, reflectance_exposure, 1.0, 1.0, 1.0, 1.0];
    let mut panels = Vec::new();
    for (n, (image, e)) in sheet.iter().zip(exposures).enumerate() {
        let half = half_size(&first_three(image)).scaled(e);
        let is_beta = n == 2;
        panels.push(if is_beta { half } else { system.display(&half, SPACE).map_err(symlight_core::Error::from)? });
    }
    io::write_png(contact, &tile(&panels, 4))?;
    Ok(())
}
fn first_channel(image: &Image) -> Image {
    Image { width: image.width, height: image.height, channels: vec![image.channels[0].clone()] }
}

/// RGB of an image (a one-channel image becomes grey).
fn first_three(image: &Image) -> Image {
    let channels = image.channels.iter().cycle().take(3).cloned().collect();
    Image { width: image.width, height: image.height, channels }
}

/// Box-filter to half size (for the contact sheet).
fn half_size(image: &Image) -> Image {
    let (w, h) = (image.width / 2, image.height / 2);
    let channels = image
        .channels
        .iter()
        .map(|plane| {
            let at = |x: usize, y: usize| plane[y * image.width + x];
            (0..w * h)
                .map(|p| {
                    let (x, y) = (2 * (p % w), 2 * (p / w));
                    0.25 * (at(x, y) + at(x + 1, y) + at(x, y + 1) + at(x + 1, y + 1))
                })
                .collect()
        })
        .collect();
    Image { width: w, height: h, channels }
}

/// Lay equal-size RGB panels out in rows of `columns`.
fn tile(panels: &[Image], columns: usize) -> Image {
    let (pw, ph) = (panels[0].width, panels[0].height);
    let rows = panels.len().div_ceil(columns);
    let mut sheet = Image::zeros(pw * columns, ph * rows, 3);
    for (n, panel) in panels.iter().enumerate() {
        let (ox, oy) = ((n % columns) * pw, (n / columns) * ph);
        for c in 0..3 {
            for y in 0..ph {
                let row = &panel.channels[c][y * pw..(y + 1) * pw];
                let start = (oy + y) * sheet.width + ox;
                sheet.channels[c][start..start + pw].copy_from_slice(row);
            }
        }
    }
    sheet
}
