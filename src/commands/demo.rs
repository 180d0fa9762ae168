//! `symlight demo [--out DIR]`: the whole job on a built-in sample, checked against ground truth.
//!
//! Renders a two-fixture set with the project's scene generator, writes the swapped capture pair
//! and a dark frame with a manifest, solves it through the same path as `symlight solve`, relights
//! four looks, and compares each with the look composed directly from the per-fixture images.

use std::fs;
use std::path::Path;

use anyhow::{ensure, Context};
use indicatif::{ProgressBar, ProgressStyle};
use symlight_core::colour::default_system;
use symlight_core::eval::compare;
use symlight_core::io::Tag;
use symlight_core::scene::{compose, render, SceneSpec};
use symlight_core::{io, relight, Image, Look, SolveOptions};
use symlight_ingest::{preview_exposure, solve_manifest, write_solved};

const KEY: [f32; 3] = [0.77, 0.11, 0.19];
const FILL: [f32; 3] = [0.07, 0.08, 0.23];
const WIDTH: usize = 480;
const HEIGHT: usize = 300;
/// A demo look must match its ground truth at least this well (mean ΔE00).
const LOOK_TOLERANCE: f64 = 0.01;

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

pub fn run(out: &Path) -> anyhow::Result<()> {
    let steps = 5 + LOOKS.len() as u64;
    let bar = ProgressBar::new(steps).with_style(ProgressStyle::with_template("{bar:30} {pos}/{len} {msg}")?);
    let dirs = ["capture", "looks", "truth", "previews"].map(|d| out.join(d));
    for dir in &dirs {
        fs::create_dir_all(dir).with_context(|| format!("cannot create {}", dir.display()))?;
    }
    let [capture_dir, looks_dir, truth_dir, previews_dir] = &dirs;

    bar.set_message("rendering the sample set");
    let mut spec = SceneSpec::two_fixtures(WIDTH, HEIGHT, 2014);
    spec.ambient = 0.04;
    let scene = render(&spec);
    bar.inc(1);

    bar.set_message("writing the capture");
    let frame_a = compose(&scene, &[KEY, FILL], true, 1.0);
    let frame_b = compose(&scene, &[FILL, KEY], true, 1.0);
    let dark = scene.ambient.clone().context("the demo scene has ambient")?;
    // The generator's numbers are declared ACEScg, the working space of the built-in config, so
    // the solve runs in the space the ground truth was composed in.
    let system = default_system()?;
    let system = system.as_ref();
    let space = "ACEScg";
    let tag = Tag::for_space(system, space);
    for (name, image) in [("A.exr", &frame_a), ("B.exr", &frame_b), ("dark.exr", &dark)] {
        io::write_rgb(&capture_dir.join(name), image, &tag)?;
    }
    let manifest_path = capture_dir.join("capture.json");
    let manifest = serde_json::json!({
        "symlight": 1, "name": "demo_shot010_take01", "colorspace": space,
        "fixtures": ["key", "fill"],
        "frames": [ {"image": "A.exr", "emit": {"key": KEY, "fill": FILL}},
                    {"image": "B.exr", "emit": {"key": FILL, "fill": KEY}} ],
        "ambient": "dark.exr" });
    fs::write(&manifest_path, serde_json::to_string_pretty(&manifest)? + "\n")
        .with_context(|| format!("cannot write {}", manifest_path.display()))?;
    bar.inc(1);

    bar.set_message("solving");
    let options = SolveOptions { working_space: Some(space.into()), ..Default::default() };
    let solved = solve_manifest(&manifest_path, system, &options)?;
    let solved_path = out.join("solved.exr");
    write_solved(&solved_path, &solved, system)?;
    bar.inc(1);

    let exposure = preview_exposure(&frame_a);
    let mut sheet = vec![frame_a.clone(), frame_b.clone(), solved.beta.clone(), solved.reflectance.clone()];
    let mut report = Vec::new();
    for look in &LOOKS {
        bar.set_message(format!("relighting {}", look.name));
        let mut chosen = Look::captured(&solved.manifest);
        chosen.colours = look.colours.to_vec();
        chosen.gains = look.gains.to_vec();
        let relit = relight(&solved, &chosen);
        let colours: Vec<[f32; 3]> = look.colours.iter().zip(look.gains).map(|(c, g)| c.map(|v| v * g)).collect();
        let truth = compose(&scene, &colours, true, 1.0);
        let stats = compare(&relit, &truth, system, space, 1.0)?;
        let exr = looks_dir.join(format!("{}.exr", look.name));
        io::write_rgb(&exr, &relit, &tag)?;
        io::write_rgb(&truth_dir.join(format!("{}.exr", look.name)), &truth, &tag)?;
        let look_exposure = preview_exposure(&relit);
        io::write_preview_png(&looks_dir.join(format!("{}.png", look.name)), &relit, look_exposure, system, space)?;
        report.push((look.name, stats.mean, stats.max, exr));
        sheet.push(relit.scaled(look_exposure));
        bar.inc(1);
    }

    bar.set_message("previews");
    let reflectance_exposure = preview_exposure(&solved.reflectance);
    io::write_preview_png(&previews_dir.join("A.png"), &frame_a, exposure, system, space)?;
    io::write_preview_png(&previews_dir.join("B.png"), &frame_b, exposure, system, space)?;
    // β is data: shown as is, not through the display transform.
    io::write_png(&previews_dir.join("beta_key.png"), &first_channel(&solved.beta))?;
    io::write_preview_png(
        &previews_dir.join("reflectance.png"),
        &solved.reflectance,
        reflectance_exposure,
        system,
        space,
    )?;
    let exposures = [exposure, exposure, 1.0, reflectance_exposure, 1.0, 1.0, 1.0, 1.0];
    let mut panels = Vec::new();
    for (n, (image, e)) in sheet.iter().zip(exposures).enumerate() {
        let half = half_size(&first_three(image)).scaled(e);
        let is_beta = n == 2;
        panels.push(if is_beta { half } else { system.display(&half, space).map_err(anyhow::Error::msg)? });
    }
    let contact = out.join("contact.png");
    io::write_png(&contact, &tile(&panels, 4))?;
    bar.inc(1);
    bar.finish_and_clear();

    println!("symlight demo: a {WIDTH}x{HEIGHT} two-fixture set, captured as a swapped pair plus a dark frame");
    println!("  capture   {}", manifest_path.display());
    println!("  solved    {}  (beta.key, beta.fill, reflectance.RGB, ambient.RGB)", solved_path.display());
    println!("  previews  {}", previews_dir.display());
    println!(
        "  contact   {}  (A, B, beta (magenta key, green fill), reflectance / four relit looks)",
        contact.display()
    );
    println!("  looks, against ground truth composed from each fixture alone (CIEDE2000):");
    for (name, mean, max, path) in &report {
        println!("    {name:<18} mean {mean:.5}  max {max:.4}  {}", path.display());
    }
    for (name, mean, _, _) in &report {
        ensure!(*mean <= LOOK_TOLERANCE, "look {name}: mean ΔE00 {mean:.4} exceeds {LOOK_TOLERANCE}");
    }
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
