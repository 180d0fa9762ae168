//! Fidelity: any schedule (cyclic, one-light-at-a-time, Hadamard), per-channel separation where
//! the β model breaks (specular highlights), and the noise-aware estimate against the paper's
//! formula over a noise sweep. Ground truth by linearity from the generator's per-fixture images.

#![allow(clippy::needless_range_loop)] // frame × fixture × channel tables read best indexed

use std::ffi::OsStr;

use symlight_core::colour::LinearSpaces;
use symlight_core::eval::compare;
use symlight_core::scene::{add_noise, add_sensor_noise, compose, render, PointLight, Scene, SceneSpec};
use symlight_core::{
    estimate, estimate_noise, io, relight, solve, EstimateOptions, Image, Look, NoiseModel, ResolvedManifest, Schedule,
    Solved,
};

use crate::util::{solve as cli_solve, succeeds, symlight, temp, write_capture, CaptureOptions, FrameSpec};

const NAMES: [&str; 4] = ["key", "fill", "rim", "back"];

/// A set lit by `n` fixtures, with a white highlight of strength `specular` (0: the β model is exact).
fn scene(n: usize, specular: f32) -> Scene {
    let mut spec = SceneSpec::two_fixtures(96, 64, 11);
    let aspect = 96.0 / 64.0;
    spec.lights =
        [([0.22, 0.25, 0.55], 0.45), ([0.8, 0.72, 0.42], 0.3), ([0.5, 0.1, 0.6], 0.35), ([0.1, 0.9, 0.5], 0.25)][..n]
            .iter()
            .map(|&([x, y, z], intensity)| PointLight { position: [x * aspect, y, z], intensity })
            .collect();
    spec.specular = specular;
    render(&spec)
}

fn manifest(schedule: &[Vec<[f32; 3]>]) -> ResolvedManifest {
    let n = schedule[0].len();
    let frames: Vec<serde_json::Value> = schedule
        .iter()
        .enumerate()
        .map(|(k, colours)| {
            let emit: serde_json::Map<String, serde_json::Value> =
                (0..n).map(|i| (NAMES[i].to_string(), serde_json::json!(colours[i]))).collect();
            serde_json::json!({"image": format!("{k}.exr"), "emit": emit})
        })
        .collect();
    let text = serde_json::json!({"symlight": 1, "name": "fidelity", "colorspace": "ACEScg",
        "fixtures": NAMES[..n], "frames": frames});
    ResolvedManifest::parse(&text.to_string(), "fidelity.json".as_ref()).unwrap()
}

/// Solve `scene` captured under `schedule` with noise `sigma`; returns the solved capture with
/// the separated lights, and the same without them (the β model: the paper's formula for a swap).
fn solve_both(scene: &Scene, schedule: &[Vec<[f32; 3]>], sigma: f32, noise: Option<NoiseModel>) -> (Solved, Solved) {
    let manifest = manifest(schedule);
    let frames = frames(scene, schedule, sigma);
    let compiled = Schedule::compile(&manifest).unwrap();
    let beta_model = solve(&manifest, &compiled, &frames, None).unwrap();
    let mut ours = beta_model.clone();
    let options = EstimateOptions { noise, filter_reflectance: true, ..Default::default() };
    let separation = estimate(&compiled, &frames, None, &ours.beta, &mut ours.reflectance, &options);
    ours.lights = Some(separation.lights);
    (ours, beta_model)
}

/// The frames of a schedule, with Gaussian noise `sigma` (0: none).
/// The paper's swap (its colours), its manifest and compiled schedule.
fn papers_swap() -> (Vec<Vec<[f32; 3]>>, ResolvedManifest, Schedule) {
    let (key, fill) = ([0.77, 0.11, 0.19], [0.07, 0.08, 0.23]);
    let swap = vec![vec![key, fill], vec![fill, key]];
    let manifest = manifest(&swap);
    let compiled = Schedule::compile(&manifest).unwrap();
    (swap, manifest, compiled)
}

fn frames(scene: &Scene, schedule: &[Vec<[f32; 3]>], sigma: f32) -> Vec<Image> {
    schedule
        .iter()
        .enumerate()
        .map(|(k, colours)| {
            let mut frame = compose(scene, colours, false, 1.0);
            if sigma > 0.0 {
                add_noise(&mut frame, sigma, 7 + k as u64);
            }
            frame
        })
        .collect()
}

/// Mean ΔE00 of a relit look against the truth composed from the fixtures alone.
fn error(solved: &Solved, scene: &Scene, colours: &[[f32; 3]]) -> f64 {
    let mut look = Look::captured(&solved.manifest);
    look.colours = colours.to_vec();
    let truth = compose(scene, colours, false, 1.0);
    compare(&relight(solved, &look), &truth, &LinearSpaces, "ACEScg", 1.0).unwrap().mean
}

const RED: [f32; 3] = [0.9, 0.15, 0.1];
const GREEN: [f32; 3] = [0.15, 0.8, 0.2];
const BLUE: [f32; 3] = [0.1, 0.2, 0.9];
const WHITE: [f32; 3] = [1.0, 1.0, 1.0];
const OFF: [f32; 3] = [0.0, 0.0, 0.0];

/// New looks for three fixtures: warm / cool / one removed.
fn looks3() -> [[[f32; 3]; 3]; 3] {
    [
        [[1.0, 0.6, 0.3], [0.2, 0.45, 1.0], [0.5, 0.5, 0.5]],
        [[0.3, 0.9, 0.4], [0.9, 0.3, 0.6], [0.1, 0.1, 0.8]],
        [[1.0, 1.0, 1.0], OFF, [0.8, 0.4, 0.1]],
    ]
}

/// Three fixtures under a cyclic permutation of red, green and blue, one light at a time, and
/// the Hadamard S-matrix of order 3 (each frame lights two of the three fixtures, white).
fn three_fixture_schedules() -> [(&'static str, Vec<Vec<[f32; 3]>>); 3] {
    let palette = [RED, GREEN, BLUE];
    let cyclic = (0..3).map(|k| (0..3).map(|i| palette[(i + k) % 3]).collect()).collect();
    let olat = (0..3).map(|k| (0..3).map(|i| if i == k { WHITE } else { OFF }).collect()).collect();
    let s3 = [[1, 0, 1], [0, 1, 1], [1, 1, 0]];
    let hadamard = s3.iter().map(|row| row.iter().map(|&on| if on == 1 { WHITE } else { OFF }).collect()).collect();
    [("cyclic", cyclic), ("OLAT", olat), ("Hadamard S3", hadamard)]
}

#[test]
fn three_fixture_cyclic_olat_and_hadamard_schedules_relight_exactly_noise_free() {
    let scene = scene(3, 0.35);
    for (name, schedule) in three_fixture_schedules() {
        let (estimate, beta_model) = solve_both(&scene, &schedule, 0.0, Some(NoiseModel::default()));
        for colours in looks3() {
            let (ours, paper) = (error(&estimate, &scene, &colours), error(&beta_model, &scene, &colours));
            assert!(ours <= 0.01, "{name}, look {colours:?}: mean ΔE00 {ours} (β model {paper})");
            assert!(ours <= paper, "{name}: separation {ours} is worse than the β model {paper}");
        }
    }
}

#[test]
fn olat_with_strong_specular_needs_separation() {
    let scene = scene(3, 0.8);
    let [_, (_, olat), _] = three_fixture_schedules();
    let (estimate, beta_model) = solve_both(&scene, &olat, 0.0, Some(NoiseModel::default()));
    let colours = [RED, GREEN, BLUE];
    let (ours, paper) = (error(&estimate, &scene, &colours), error(&beta_model, &scene, &colours));
    assert!(ours <= 0.01, "separation: mean ΔE00 {ours}");
    assert!(paper > 10.0 * ours.max(0.001), "the highlight should break the β model: {paper} vs {ours}");
}

#[test]
fn the_noise_aware_estimate_is_never_worse_than_the_papers_formula_over_a_noise_sweep() {
    // The paper's two-fixture swap, on a set whose highlights break its model.
    let scene = scene(2, 0.35);
    let (key, fill) = ([0.77, 0.11, 0.19], [0.07, 0.08, 0.23]);
    let swap = vec![vec![key, fill], vec![fill, key]];
    let looks = [[[1.0, 0.6, 0.3], [0.2, 0.45, 1.0]], [[0.5, 0.9, 0.2], [0.9, 0.2, 0.5]], [[1.0, 1.0, 1.0], OFF]];
    let mut table = String::from(
        "| σ | paper's formula | symlight, noise given | ratio | symlight, noise estimated (σ̂) | ratio |\n|---|---|---|---|---|---|\n",
    );
    let mut worst = 0.0f64;
    for sigma in [0.0f32, 0.0005, 0.001, 0.002, 0.005, 0.01] {
        let given = Some(NoiseModel { read: sigma, shot: 0.0 });
        let (with_given, beta_model) = solve_both(&scene, &swap, sigma, given);
        let (with_estimate, _) = solve_both(&scene, &swap, sigma, None);
        let (mut paper, mut ours, mut estimated) = (0.0, 0.0, 0.0);
        for colours in looks {
            let p = error(&beta_model, &scene, &colours);
            let (g, e) = (error(&with_given, &scene, &colours), error(&with_estimate, &scene, &colours));
            // Under noise, at most 0.95× the paper's formula in every look (see the README).
            for (what, o) in [("given", g), ("estimated", e)] {
                let bound = if sigma > 0.0 { 0.95 * p } else { p };
                assert!(o <= bound, "σ = {sigma}, noise {what}, look {colours:?}: {o} against the paper's {p}");
                if sigma > 0.0 {
                    worst = worst.max(o / p);
                }
            }
            paper += p / looks.len() as f64;
            ours += g / looks.len() as f64;
            estimated += e / looks.len() as f64;
        }
        if sigma == 0.0 {
            assert!(ours <= 0.01 && estimated <= 0.01, "noise-free: {ours} (given), {estimated} (estimated)");
        }
        let read = {
            let compiled = Schedule::compile(&manifest(&swap)).unwrap();
            let frames = frames(&scene, &swap, sigma);
            estimate_noise(&compiled, &frames, None, &beta_model.beta, &beta_model.reflectance).read
        };
        let ratio = |x: f64| x / paper.max(1e-9);
        table.push_str(&format!(
            "| {sigma} | {paper:.3} | {ours:.3} | {:.2} | {estimated:.3} ({read:.5}) | {:.2} |\n",
            ratio(ours),
            ratio(estimated)
        ));
    }
    eprintln!("{table}\nworst look under noise: {worst:.3}× the paper's formula");
}

#[test]
fn shot_noise_given_or_estimated_keeps_the_estimate_below_the_papers_formula() {
    let scene = scene(2, 0.35);
    let (swap, manifest, compiled) = papers_swap();
    let (read, shot) = (0.0005f32, 4e-5f32);
    let frames: Vec<Image> = swap
        .iter()
        .enumerate()
        .map(|(k, colours)| {
            let mut frame = compose(&scene, colours, false, 1.0);
            symlight_core::scene::add_sensor_noise(&mut frame, read, shot, 70 + k as u64);
            frame
        })
        .collect();
    let paper = solve(&manifest, &compiled, &frames, None).unwrap();
    let ours = |noise: Option<NoiseModel>| {
        let mut solved = paper.clone();
        let options = EstimateOptions { noise, filter_reflectance: true, ..Default::default() };
        let separation = estimate(&compiled, &frames, None, &solved.beta, &mut solved.reflectance, &options);
        solved.lights = Some(separation.lights);
        (solved, separation.noise)
    };
    let (given, _) = ours(Some(NoiseModel { read, shot }));
    let (estimated, model) = ours(None);
    eprintln!("sensor noise σ² = {read}² + {shot}·I: estimated {}² + {}·I", model.read, model.shot);
    // The signal-dependent part is found, and the variance at a typical level (I = 0.1) to 35%.
    let variance = |read: f32, shot: f32| read * read + shot * 0.1;
    let ratio = variance(model.read, model.shot) / variance(read, shot);
    assert!(model.shot > 0.0 && (ratio - 1.0).abs() < 0.35, "estimated {model:?}: variance at 0.1 off by {ratio}");
    for colours in [[[1.0, 0.6, 0.3], [0.2, 0.45, 1.0]], [[1.0, 1.0, 1.0], OFF]] {
        let p = error(&paper, &scene, &colours);
        let (g, e) = (error(&given, &scene, &colours), error(&estimated, &scene, &colours));
        eprintln!(
            "look {colours:?}: paper {p:.3}, noise given {g:.3} ({:.2}×), estimated {e:.3} ({:.2}×)",
            g / p,
            e / p
        );
        assert!(g <= 0.95 * p && e <= 0.95 * p, "look {colours:?}: given {g}, estimated {e}, the paper's {p}");
    }
}

#[test]
fn under_noise_three_fixture_schedules_relight_better_than_the_beta_model() {
    let scene = scene(3, 0.35);
    for (name, schedule) in three_fixture_schedules() {
        for sigma in [0.001f32, 0.005] {
            let (estimate, beta_model) = solve_both(&scene, &schedule, sigma, None);
            for colours in looks3() {
                let (ours, paper) = (error(&estimate, &scene, &colours), error(&beta_model, &scene, &colours));
                eprintln!("{name}, σ = {sigma}: {ours:.3} against the β model's {paper:.3} ({:.2}×)", ours / paper);
                assert!(ours <= 0.95 * paper, "{name}, σ = {sigma}, look {colours:?}: {ours} against {paper}");
            }
        }
    }
}

#[test]
fn the_read_noise_is_estimated_from_the_frames() {
    let scene = scene(2, 0.0);
    let (swap, manifest, compiled) = papers_swap();
    for sigma in [0.001f32, 0.004] {
        let frames = frames(&scene, &swap, sigma);
        let solved = solve(&manifest, &compiled, &frames, None).unwrap();
        let model = estimate_noise(&compiled, &frames, None, &solved.beta, &solved.reflectance);
        assert!((model.read / sigma - 1.0).abs() < 0.35, "σ = {sigma}: estimated {model:?}");
        assert_eq!(model.shot, 0.0, "σ = {sigma}: no shot noise in these frames, estimated {model:?}");
    }
}

/// A residual far below any camera's noise (here a noise of 1e-5, a few ten-thousandths of the
/// frames' level) is not taken for noise: the model is none and the separation exact, while a
/// camera's quietest noise is still measured (the sweep above: σ = 0.0005 estimated 0.00050).
#[test]
fn a_noise_below_any_cameras_is_taken_as_none() {
    let scene = scene(2, 0.0);
    let (swap, manifest, compiled) = papers_swap();
    let frames = frames(&scene, &swap, 1e-5);
    let solved = solve(&manifest, &compiled, &frames, None).unwrap();
    let model = estimate_noise(&compiled, &frames, None, &solved.beta, &solved.reflectance);
    assert_eq!(model, NoiseModel::default(), "estimated {model:?}");
}

/// Texture in each fixture's own image (1% per pixel and channel, as a renderer's sampling
/// noise leaves; every frame shares it) is a deviation from the β model that one pixel cannot
/// tell from sensor noise, and the estimate proper takes it for a camera's. But sensor noise
/// would show in the channel the schedule amplifies most (blue here: 0.19, 0.23, 0.15), and
/// there the deviations stay far below any camera's: no noise. The same frames with a camera's
/// quietest noise added are measured (the texture adds to the estimate: a lone schedule's limit).
#[test]
fn texture_in_each_fixtures_image_is_not_taken_for_noise() {
    let mut scene = scene(3, 0.0);
    let mut rng = symlight_core::Rng(77);
    for image in &mut scene.fixtures {
        image.channels.iter_mut().flatten().for_each(|v| *v *= 1.0 + 0.01 * rng.gaussian());
    }
    let colours = [[0.77, 0.11, 0.19], [0.07, 0.08, 0.23], [0.12, 0.62, 0.15]];
    let cycle: Vec<Vec<[f32; 3]>> = (0..3).map(|k| (0..3).map(|i| colours[(i + k) % 3]).collect()).collect();
    let manifest = manifest(&cycle);
    let compiled = Schedule::compile(&manifest).unwrap();
    for sigma in [0.0f32, 0.0005] {
        let frames = frames(&scene, &cycle, sigma);
        let solved = solve(&manifest, &compiled, &frames, None).unwrap();
        let model = estimate_noise(&compiled, &frames, None, &solved.beta, &solved.reflectance);
        if sigma == 0.0 {
            assert_eq!(model, NoiseModel::default(), "noise-free frames: estimated {model:?}");
        } else {
            // Measured, the texture adding to it (0.00085).
            assert!(model.read >= 0.8 * sigma, "σ = {sigma}: estimated {model:?}");
        }
    }
}

#[test]
fn solve_writes_the_separated_lights_and_relight_uses_them() {
    let dir = temp();
    let scene = scene(2, 0.5);
    let (key, fill) = ([0.77, 0.11, 0.19], [0.07, 0.08, 0.23]);
    let frames = vec![FrameSpec::new("A.exr", &[key, fill]), FrameSpec::new("B.exr", &[fill, key])];
    let solved = cli_solve(&write_capture(dir.path(), &scene, &frames, &CaptureOptions::default()));
    let exr = io::read_exr_channels(&solved).unwrap();
    for channel in ["light.key.R", "light.key.G", "light.key.B", "light.fill.R", "light.fill.B", "confidence"] {
        assert!(exr.channel(channel).is_some(), "no {channel} in the solved EXR");
    }
    let out = dir.path().join("relit.exr");
    let new = [[1.0, 0.6, 0.3], [0.2, 0.45, 1.0]];
    succeeds(&symlight([
        OsStr::new("relight"),
        solved.as_os_str(),
        OsStr::new("-o"),
        out.as_os_str(),
        OsStr::new("--light"),
        OsStr::new("key=1,0.6,0.3"),
        OsStr::new("--light"),
        OsStr::new("fill=0.2,0.45,1"),
    ]));
    let truth = compose(&scene, &new, false, 1.0);
    let mean = compare(&io::read_rgb(&out).unwrap(), &truth, &LinearSpaces, "ACEScg", 1.0).unwrap().mean;
    // The noise estimated from noise-free frames is not quite 0 (the highlights leak into it).
    assert!(mean <= 0.05, "relit from the separated lights: mean ΔE00 {mean}");
    // And an edit drops them: the edited β is what relights.
    let edited = dir.path().join("edited.exr");
    succeeds(&symlight([
        OsStr::new("edit"),
        solved.as_os_str(),
        OsStr::new("-o"),
        edited.as_os_str(),
        OsStr::new("--op"),
        OsStr::new("scale fixture=key amount=1.2"),
    ]));
    assert!(io::read_solved(&edited).unwrap().lights.is_none());
}

#[test]
fn eval_writes_a_heat_map_and_a_json_report_with_a_histogram() {
    let dir = temp();
    let scene = scene(2, 0.0);
    let truth = compose(&scene, &[[1.0, 0.6, 0.3], [0.2, 0.45, 1.0]], false, 1.0);
    let mut relit = truth.clone();
    // A red patch, far off: the top-left 10×10 pixels.
    for y in 0..10 {
        for x in 0..10 {
            relit.channels[0][y * relit.width + x] += 0.5;
        }
    }
    let (a, b) = (dir.path().join("relit.exr"), dir.path().join("truth.exr"));
    io::write_rgb(&a, &relit, &crate::util::tag()).unwrap();
    io::write_rgb(&b, &truth, &crate::util::tag()).unwrap();
    let (png, report) = (dir.path().join("heat.png"), dir.path().join("report.json"));
    let table = succeeds(&symlight([
        OsStr::new("eval"),
        a.as_os_str(),
        b.as_os_str(),
        OsStr::new("--heatmap"),
        png.as_os_str(),
        OsStr::new("--report"),
        report.as_os_str(),
    ]));
    assert!(table.contains("histogram: [0, 0.1): 6044"), "{table}");
    let report: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(&report).unwrap()).unwrap();
    let bins = report["histogram"].as_array().unwrap();
    let total: u64 = bins.iter().map(|b| b["count"].as_u64().unwrap()).sum();
    assert_eq!(total, (96 * 64) as u64);
    let far: u64 =
        bins.iter().filter(|b| b["from"].as_f64().unwrap() >= 5.0).map(|b| b["count"].as_u64().unwrap()).sum();
    assert_eq!(far, 100, "the patch is ≥ 5 ΔE00 off: {report}");
    let decoder = png::Decoder::new(std::io::BufReader::new(std::fs::File::open(&png).unwrap()));
    let mut reader = decoder.read_info().unwrap();
    let mut pixels = vec![0; reader.output_buffer_size().unwrap()];
    let info = reader.next_frame(&mut pixels).unwrap();
    assert_eq!((info.width, info.height), (96, 64));
    let rgb = |x: usize, y: usize| &pixels[(y * 96 + x) * 3..(y * 96 + x) * 3 + 3];
    assert_eq!(rgb(5, 5), [255, 0, 0], "far off is red");
    assert_eq!(rgb(50, 40), [0, 0, 0], "identical is black");
}

/// `calibrate --noise A,B`: the same shot twice (the set, textured, under the capture's light)
/// measures read and shot noise into the manifest, which the solve then uses.
#[test]
fn calibrate_measures_the_noise_from_the_same_shot_taken_twice() {
    let dir = temp();
    let scene = scene(2, 0.0);
    let (key, fill) = ([0.77, 0.11, 0.19], [0.07, 0.08, 0.23]);
    let manifest = dir.path().join("capture.json");
    let frames = serde_json::json!([{"image": "A.exr", "emit": {"key": key, "fill": fill}},
                                    {"image": "B.exr", "emit": {"key": fill, "fill": key}}]);
    let text = serde_json::json!({"symlight": 1, "name": "noise", "colorspace": "ACEScg", "fixtures": ["key", "fill"], "frames": frames});
    std::fs::write(&manifest, text.to_string()).unwrap();
    let (read, shot) = (0.002f32, 4e-5f32);
    let mut files = Vec::new();
    for seed in [1, 2] {
        let mut image = compose(&scene, &[[1.0; 3], [1.0; 3]], false, 1.0);
        add_sensor_noise(&mut image, read, shot, seed);
        let file = dir.path().join(format!("same{seed}.exr"));
        io::write_rgb(&file, &image, &crate::util::tag()).unwrap();
        files.push(file.display().to_string());
    }
    let out = dir.path().join("calibrated.json");
    let args = [
        "calibrate".to_string(),
        manifest.display().to_string(),
        "--noise".into(),
        files.join(","),
        "-o".into(),
        out.display().to_string(),
    ];
    succeeds(&symlight(&args));
    let calibrated: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(&out).unwrap()).unwrap();
    let noise: NoiseModel = serde_json::from_value(calibrated["noise"].clone()).unwrap();
    let (want, got) = (read * read + shot * 0.3, noise.read * noise.read + noise.shot * 0.3);
    assert!((got / want - 1.0).abs() < 0.15, "measured {noise:?}: variance at 0.3 {got} vs {want}");
    assert_eq!(calibrated["frames"], text["frames"], "the colours are left as they were");
}

#[test]
fn calibrate_recovers_the_fixture_colours_from_grey_card_frames_to_one_percent() {
    let dir = temp();
    let (w, h) = (64usize, 48usize);
    let truth = [[[0.77f32, 0.11, 0.19], [0.07, 0.08, 0.23]], [[0.07, 0.08, 0.23], [0.77, 0.11, 0.19]]];
    // The manifest's colours are the gels' catalogue values, 10-25% off the real ones.
    let nominal = [[[0.7f32, 0.13, 0.2], [0.08, 0.07, 0.25]], [[0.08, 0.07, 0.25], [0.7, 0.13, 0.2]]];
    let frames: Vec<serde_json::Value> = (0..2)
        .map(
            |k| serde_json::json!({"image": format!("{k}.exr"), "emit": {"key": nominal[k][0], "fill": nominal[k][1]}}),
        )
        .collect();
    let manifest = dir.path().join("capture.json");
    let text = serde_json::json!({"symlight": 1, "name": "cal", "colorspace": "ACEScg", "fixtures": ["key", "fill"], "frames": frames});
    std::fs::write(&manifest, text.to_string()).unwrap();
    // Each fixture alone on an 18% card, with its own distance falloff, sensor noise and a dark level.
    let geometry = [0.8f32, 1.3];
    let dark_level = [0.01f32, 0.012, 0.015];
    let card = |colour: [f32; 3], g: f32, seed: u64| {
        let mut image = Image::zeros(w, h, 3);
        for y in 0..h {
            for x in 0..w {
                let (u, v) = (x as f32 / w as f32 - 0.5, y as f32 / h as f32 - 0.5);
                let falloff = 1.0 - 0.4 * (u * u + v * v);
                for c in 0..3 {
                    image.channels[c][y * w + x] = 0.18 * g * falloff * colour[c] + dark_level[c];
                }
            }
        }
        add_noise(&mut image, 0.002, seed);
        image
    };
    let mut args: Vec<std::ffi::OsString> = vec!["calibrate".into(), manifest.clone().into()];
    for k in 0..2 {
        for (i, name) in ["key", "fill"].iter().enumerate() {
            let file = dir.path().join(format!("cal_{k}_{name}.exr"));
            io::write_rgb(&file, &card(truth[k][i], geometry[i], (10 * k + i) as u64), &crate::util::tag()).unwrap();
            args.extend(["--frame".into(), format!("{k}:{name}={}", file.display()).into()]);
        }
    }
    let mut dark = Image::zeros(w, h, 3);
    for c in 0..3 {
        dark.channels[c].fill(dark_level[c]);
    }
    add_noise(&mut dark, 0.002, 99);
    let dark_file = dir.path().join("dark.exr");
    io::write_rgb(&dark_file, &dark, &crate::util::tag()).unwrap();
    let out = dir.path().join("calibrated.json");
    args.extend([
        "--dark".into(),
        dark_file.into(),
        "--region".into(),
        "8,6,48,36".into(),
        "-o".into(),
        out.clone().into(),
    ]);
    succeeds(&symlight(&args));
    let calibrated = ResolvedManifest::parse(&std::fs::read_to_string(&out).unwrap(), &out).unwrap();
    // Up to one scale per fixture (its distance to the card, which the solve absorbs), every
    // measured colour matches the real one to 1% in every channel, in both frames.
    for (i, name) in ["key", "fill"].iter().enumerate() {
        let scale = calibrated.emit(0, i)[0] / truth[0][i][0];
        for k in 0..2 {
            let measured = calibrated.emit(k, i);
            for c in 0..3 {
                let error = (measured[c] / scale / truth[k][i][c] - 1.0).abs();
                assert!(
                    error < 0.01,
                    "{name}, frame {k}, channel {c}: {measured:?} against {:?} (scale {scale})",
                    truth[k][i]
                );
            }
        }
    }
}

#[test]
fn clipped_highlights_are_masked_filled_and_flagged_without_smearing() {
    let dir = temp();
    let scene = scene(2, 0.6);
    let (key, fill) = ([0.77, 0.11, 0.19], [0.07, 0.08, 0.23]);
    let frames = [[key, fill], [fill, key]];
    let composed: Vec<Image> = frames.iter().map(|c| compose(&scene, c, false, 1.0)).collect();
    // A white level that clips the brightest ~3% of the pixels of frame A.
    let mut peaks: Vec<f32> = (0..composed[0].pixel_count())
        .map(|p| (0..3).map(|c| composed[0].channels[c][p]).fold(0.0, f32::max))
        .collect();
    peaks.sort_by(f32::total_cmp);
    let level = peaks[peaks.len() * 97 / 100];
    let write = |dir: &std::path::Path, clip: bool| {
        for (k, image) in composed.iter().enumerate() {
            let mut image = image.clone();
            if clip {
                for v in image.channels.iter_mut().flatten() {
                    *v = v.min(level);
                }
            }
            io::write_rgb(&dir.join(format!("{k}.exr")), &image, &crate::util::tag()).unwrap();
        }
        let frames_json: Vec<serde_json::Value> = (0..2)
            .map(|k| serde_json::json!({"image": format!("{k}.exr"), "emit": {"key": frames[k][0], "fill": frames[k][1]}}))
            .collect();
        let mut manifest = serde_json::json!({"symlight": 1, "name": "clip", "colorspace": "ACEScg",
            "fixtures": ["key", "fill"], "frames": frames_json});
        if clip {
            manifest["white_level"] = level.into();
        }
        let path = dir.join("capture.json");
        std::fs::write(&path, manifest.to_string()).unwrap();
        cli_solve(&path)
    };
    let (clean_dir, clipped_dir) = (temp(), dir);
    let (clean, clipped) = (
        io::read_solved(&write(clean_dir.path(), false)).unwrap(),
        io::read_solved(&write(clipped_dir.path(), true)).unwrap(),
    );
    let mask: Vec<bool> = (0..composed[0].pixel_count())
        .map(|p| composed.iter().any(|f| (0..3).any(|c| f.channels[c][p] >= level)))
        .collect();
    let masked = mask.iter().filter(|m| **m).count();
    assert!(masked > 50, "the white level should clip some pixels ({masked})");
    // Flagged; shares valid; filled, not garbage.
    let confidence = &clipped.beta_sigma.as_ref().unwrap().channels[0];
    for p in (0..mask.len()).filter(|&p| mask[p]) {
        assert_eq!(confidence[p], 1.0, "pixel {p} is clipped but not flagged");
        let (b0, b1) = (clipped.beta.channels[0][p], clipped.beta.channels[1][p]);
        assert!((0.0..=1.0).contains(&b0) && (b0 + b1 - 1.0).abs() < 1e-5);
    }
    // Where only some channels clipped, β is measured from the rest: as the unclipped solve has it.
    let bits =
        |p: usize| (0..3).filter(|&c| composed.iter().any(|f| f.channels[c][p] >= level)).fold(0u8, |b, c| b | 1 << c);
    let (partial, full): (Vec<usize>, Vec<usize>) =
        (0..mask.len()).filter(|&p| mask[p]).partition(|&p| bits(p) != 0b111);
    let beta_error = |pixels: &[usize]| {
        let sum: f64 =
            pixels.iter().map(|&p| f64::from((clipped.beta.channels[0][p] - clean.beta.channels[0][p]).abs())).sum();
        sum / pixels.len().max(1) as f64
    };
    let (partial_error, full_error) = (beta_error(&partial), beta_error(&full));
    eprintln!(
        "clipped: {} pixels with a channel left, mean |Δβ| {partial_error:.4}; {} with none, filled, {full_error:.4}",
        partial.len(),
        full.len()
    );
    // Measured: 0.0063 (the β model itself is broken in these highlights); the harmonic fill
    // from the surroundings gave 0.0095.
    assert!(!partial.is_empty() && partial_error <= 0.008, "β from the surviving channels: mean |Δβ| {partial_error}");
    // The unclipped pixels, and those right next to the highlights, relight as well as without clipping.
    let near = |p: usize| {
        let (w, x, y) = (composed[0].width as i64, (p % composed[0].width) as i64, (p / composed[0].width) as i64);
        !mask[p]
            && (-2..=2).any(|dy| {
                (-2..=2).any(|dx| {
                    let (u, v) = (x + dx, y + dy);
                    u >= 0 && v >= 0 && u < w && v < composed[0].height as i64 && mask[(v * w + u) as usize]
                })
            })
    };
    let colours = [[1.0, 0.6, 0.3], [0.2, 0.45, 1.0]];
    let truth = compose(&scene, &colours, false, 1.0);
    let score = |solved: &Solved, keep: &dyn Fn(usize) -> bool| {
        let mut look = Look::captured(&solved.manifest);
        look.colours = colours.to_vec();
        let relit = relight(solved, &look);
        let matrix = symlight_core::colour::ColourSystem::rgb_to_xyz(&LinearSpaces, "ACEScg").unwrap();
        let converter = symlight_core::eval::LabConverter::new(matrix, 1.0);
        let delta = symlight_core::eval::delta_e_image(&relit, &truth, &converter).unwrap();
        let kept: Vec<f32> = (0..delta.len()).filter(|&p| keep(p)).map(|p| delta[p]).collect();
        kept.iter().map(|&d| f64::from(d)).sum::<f64>() / kept.len() as f64
    };
    for (what, keep) in
        [("unclipped", &(|p: usize| !mask[p]) as &dyn Fn(usize) -> bool), ("next to the highlights", &near)]
    {
        let (with, without) = (score(&clipped, keep), score(&clean, keep));
        assert!(with <= without * 1.1 + 0.005, "{what} pixels: {with} with clipping, {without} without");
    }
}

/// Write `frames` (each with the key's and the fill's colour) as a capture, solve it with the
/// binary (`--no-align` unless `align`), and read the solved capture back.
fn solve_with_cli(frames: &[(Image, [[f32; 3]; 2])], align: bool) -> Solved {
    let dir = temp();
    let mut specs = Vec::new();
    for (k, (image, colours)) in frames.iter().enumerate() {
        io::write_rgb(&dir.path().join(format!("{k}.exr")), image, &crate::util::tag()).unwrap();
        specs.push(serde_json::json!({"image": format!("{k}.exr"), "emit": {"key": colours[0], "fill": colours[1]}}));
    }
    let manifest = dir.path().join("capture.json");
    let text = serde_json::json!({"symlight": 1, "name": "capture", "colorspace": "ACEScg",
        "fixtures": ["key", "fill"], "frames": specs});
    std::fs::write(&manifest, text.to_string()).unwrap();
    let solved = dir.path().join("solved.exr");
    let mut args = vec![OsStr::new("solve"), manifest.as_os_str(), OsStr::new("-o"), solved.as_os_str()];
    if !align {
        args.push(OsStr::new("--no-align"));
    }
    succeeds(&symlight(args));
    io::read_solved(&solved).unwrap()
}

/// Box-downsample a 2× render by 2, starting at hi-res pixel `(ox, oy)`, to `w × h`.
fn downsample(hi: &Image, ox: usize, oy: usize, w: usize, h: usize) -> Image {
    let mut out = Image::zeros(w, h, 3);
    for c in 0..3 {
        for y in 0..h {
            for x in 0..w {
                let at = |dx: usize, dy: usize| hi.channels[c][(oy + 2 * y + dy) * hi.width + ox + 2 * x + dx];
                out.channels[c][y * w + x] = 0.25 * (at(0, 0) + at(1, 0) + at(0, 1) + at(1, 1));
            }
        }
    }
    out
}

#[test]
fn a_pair_shifted_by_one_and_a_half_pixels_is_aligned_and_scores_within_twenty_percent() {
    let (w, h) = (96usize, 64usize);
    // The camera moved by 1.5 px between the frames: rendered at twice the size and sampled 3
    // hi-res pixels apart, so the shift owes nothing to our resampling.
    let hi = render(&SceneSpec::two_fixtures(2 * w + 8, 2 * h + 8, 5));
    let (key, fill) = ([0.77, 0.11, 0.19], [0.07, 0.08, 0.23]);
    let new = [[1.0, 0.6, 0.3], [0.2, 0.45, 1.0]];
    let truth = downsample(&compose(&hi, &new, false, 1.0), 4, 4, w, h);
    let score = |b_offset: usize, align: bool| {
        let frames: Vec<(Image, [[f32; 3]; 2])> = [([key, fill], 4), ([fill, key], b_offset)]
            .iter()
            .enumerate()
            .map(|(k, (colours, ox))| {
                let mut frame = downsample(&compose(&hi, colours, false, 1.0), *ox, 4, w, h);
                add_noise(&mut frame, 0.002, 40 + k as u64);
                (frame, *colours)
            })
            .collect();
        let solved = solve_with_cli(&frames, align);
        let mut look = Look::captured(&solved.manifest);
        look.colours = new.to_vec();
        let relit = relight(&solved, &look);
        let matrix = symlight_core::colour::ColourSystem::rgb_to_xyz(&LinearSpaces, "ACEScg").unwrap();
        let delta =
            symlight_core::eval::delta_e_image(&relit, &truth, &symlight_core::eval::LabConverter::new(matrix, 1.0))
                .unwrap();
        let interior: Vec<f64> = (0..w * h)
            .filter(|p| (4..w - 4).contains(&(p % w)) && (4..h - 4).contains(&(p / w)))
            .map(|p| f64::from(delta[p]))
            .collect();
        interior.iter().sum::<f64>() / interior.len() as f64
    };
    let (unshifted, shifted, unaligned) = (score(4, true), score(7, true), score(7, false));
    // What the half-pixel resampling costs (it blurs frame B): 1.16× with the unshifted pair's
    // noise estimated at 0.00205 against its true σ 0.002 (the aligned pair's lower, 0.00182:
    // resampling smooths frame B's noise). It was 1.09× when the noise probes' draws put the
    // unshifted estimate 22% low, which made that baseline worse, not the aligned one better.
    assert!(shifted <= 1.2 * unshifted, "aligned: {shifted} against {unshifted} unshifted");
    assert!(unaligned > 1.5 * unshifted, "without alignment the shift should cost: {unaligned} against {unshifted}");
    eprintln!("1.5 px shift: unshifted {unshifted:.4}, aligned {shifted:.4}, not aligned {unaligned:.4}");
}

#[test]
fn a_flickering_frame_is_measured_and_corrected() {
    let scene = scene(2, 0.0);
    let (key, fill, white) = ([0.77, 0.11, 0.19], [0.07, 0.08, 0.23], [0.5, 0.5, 0.5]);
    let colours = [[key, fill], [fill, key], [white, white]];
    let new = [[1.0, 0.6, 0.3], [0.2, 0.45, 1.0]];
    let score = |flicker: f32, align: bool| {
        let frames: Vec<(Image, [[f32; 3]; 2])> = colours
            .iter()
            .enumerate()
            .map(|(k, c)| (compose(&scene, c, false, 1.0).scaled(if k == 1 { flicker } else { 1.0 }), *c))
            .collect();
        error(&solve_with_cli(&frames, align), &scene, &new)
    };
    let (steady, corrected, uncorrected) = (score(1.0, true), score(1.06, true), score(1.06, false));
    assert!(corrected <= steady + 0.01, "a 6% flicker, corrected: {corrected} against {steady}");
    assert!(uncorrected > corrected + 0.05, "uncorrected the flicker should cost: {uncorrected}");
    eprintln!("6% flicker: steady {steady:.4}, corrected {corrected:.4}, uncorrected {uncorrected:.4}");
}
