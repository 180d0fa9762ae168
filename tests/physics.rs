//! The physics, end to end: solve and relight generated scenes and compare with ground truth
//! composed directly from each fixture's image alone (light transport is linear).

use std::ffi::OsStr;
use std::path::Path;

use symlight_core::io;
use symlight_core::scene::{compose, render, Scene, SceneSpec};
use symlight_core::Image;

use crate::util::*;

fn diffuse_scene() -> Scene {
    render(&SceneSpec::two_fixtures(160, 100, 11))
}

/// Truth β of fixture 0 where the set is lit: its share of the green channel.
fn true_beta(scene: &Scene, p: usize) -> Option<f32> {
    let (a, b) = (scene.fixtures[0].channels[1][p], scene.fixtures[1].channels[1][p]);
    (a + b > 1e-3).then(|| a / (a + b))
}

fn relight(solved: &Path, out: &Path, args: &[&str]) {
    let mut all: Vec<&OsStr> = vec!["relight".as_ref(), solved.as_os_str(), "-o".as_ref(), out.as_os_str()];
    all.extend(args.iter().map(OsStr::new));
    succeeds(&symlight(all));
}

#[test]
fn diffuse_pair_gives_exact_beta_and_reflectance() {
    let dir = temp();
    let scene = diffuse_scene();
    let solved =
        io::read_solved(&solve(&write_capture(dir.path(), &scene, &swap_pair(), &Default::default()))).unwrap();
    let (mut error, mut lit) = (0.0f64, 0usize);
    for p in 0..solved.beta.pixel_count() {
        if let Some(truth) = true_beta(&scene, p) {
            error += f64::from((solved.beta.channels[0][p] - truth).abs());
            lit += 1;
            let sum = solved.beta.channels[0][p] + solved.beta.channels[1][p];
            assert!((sum - 1.0).abs() < 1e-6, "shares sum to {sum}");
        }
        assert!(solved.beta.channels.iter().chain(&solved.reflectance.channels).all(|c| c[p].is_finite()));
    }
    assert!(lit > solved.beta.pixel_count() / 2, "the scene is mostly lit ({lit})");
    let mean = error / lit as f64;
    assert!(mean <= 1e-4, "β mean abs error {mean}");
    // S = X_key + X_fill: the reflectance under unit white from both fixtures.
    let truth = compose(&scene, &[[1.0; 3], [1.0; 3]], false, 1.0);
    for c in 0..3 {
        for p in 0..truth.pixel_count() {
            let (got, want) = (solved.reflectance.channels[c][p], truth.channels[c][p]);
            assert!((got - want).abs() <= 1e-5 * want.max(1e-2), "S[{c}][{p}] {got} vs {want}");
        }
    }
}

#[test]
fn relight_with_new_colours_and_a_removed_light_matches_truth() {
    let dir = temp();
    let scene = diffuse_scene();
    let solved = solve(&write_capture(dir.path(), &scene, &swap_pair(), &Default::default()));
    type Case<'a> = (&'a str, [[f32; 3]; 2], Vec<&'a str>);
    let cases: [Case; 3] = [
        (
            "new.exr",
            [[1.0, 0.6, 0.3], [0.2, 0.45, 1.0]],
            vec!["--light", "key=1,0.6,0.3", "--light", "fill=0.2,0.45,1"],
        ),
        ("no_fill.exr", [KEY, [0.0; 3]], vec!["--light", "fill=0,0,0"]),
        (
            "gain.exr",
            [[0.5 * 0.9, 0.5 * 0.8, 0.5 * 0.7], FILL],
            vec!["--light", "key=0.9,0.8,0.7", "--gain", "key=0.5"],
        ),
    ];
    for (name, colours, args) in cases {
        let out = dir.path().join(name);
        relight(&solved, &out, &args);
        let truth = compose(&scene, &colours, false, 1.0);
        let mean = delta_e(&out, &truth);
        assert!(mean <= 0.01, "{name}: mean ΔE00 {mean}");
        // The measure can fail: the unrelit frame is far from the new look.
        assert!(delta_e(&dir.path().join("A.exr"), &truth) > 1.0, "{name}: look too close to frame A to test");
    }
}

#[test]
fn relight_with_frame_colours_reproduces_each_frame() {
    // Three frames (a swap plus a third colour pair) also exercises K > N.
    let dir = temp();
    let scene = diffuse_scene();
    let mut frames = swap_pair();
    frames.push(FrameSpec::new("C.exr", &[[0.3, 0.6, 0.1], [0.5, 0.2, 0.6]]));
    let solved = solve(&write_capture(dir.path(), &scene, &frames, &Default::default()));
    for (k, frame) in frames.iter().enumerate() {
        let out = dir.path().join(format!("frame{k}.exr"));
        let k_arg = k.to_string();
        let args = ["--frame", k_arg.as_str()];
        relight(&solved, &out, if k == 0 { &[] } else { &args });
        let original = io::read_rgb(&dir.path().join(frame.name)).unwrap();
        let (mean, p999) = (delta_e(&out, &original), delta_e_p999(&out, &original));
        assert!(mean <= 0.01 && p999 <= 0.01, "frame {k}: mean ΔE00 {mean}, 99.9th percentile {p999}");
    }
}

#[test]
fn ambient_and_exposure_are_exact() {
    let dir = temp();
    let mut spec = SceneSpec::two_fixtures(160, 100, 5);
    spec.ambient = 0.05;
    let scene = render(&spec);
    let mut frames = swap_pair();
    frames[0].exposure = 0.5;
    frames[1].exposure = 2.0;
    let solved =
        solve(&write_capture(dir.path(), &scene, &frames, &CaptureOptions { ambient: true, ..Default::default() }));
    // Relit at frame 0's exposure, ambient added back.
    let colours = [[1.0, 0.6, 0.3], [0.2, 0.45, 1.0]];
    let out = dir.path().join("relit.exr");
    relight(&solved, &out, &["--light", "key=1,0.6,0.3", "--light", "fill=0.2,0.45,1"]);
    let mean = delta_e(&out, &compose(&scene, &colours, true, 0.5));
    assert!(mean <= 0.01, "with ambient: mean ΔE00 {mean}");
    let out = dir.path().join("no_ambient.exr");
    relight(&solved, &out, &["--light", "key=1,0.6,0.3", "--light", "fill=0.2,0.45,1", "--no-ambient"]);
    let mean = delta_e(&out, &compose(&scene, &colours, false, 0.5));
    assert!(mean <= 0.01, "without ambient: mean ΔE00 {mean}");
    let out = dir.path().join("bare.exr");
    relight(&solved, &out, &[]);
    let mean = delta_e(&out, &io::read_rgb(&dir.path().join("A.exr")).unwrap());
    assert!(mean <= 0.01, "bare relight vs frame 0: mean ΔE00 {mean}");
}

/// The paper's closed form (Lindsay & Agu 2014), written independently of the core: per pixel
/// β from `β·(I1+I2)(L2−L1) = I2·L2 − I1·L1` pooled over channels by least squares,
/// `S = (I1+I2)/(L1+L2)`, relit `S ⊙ (β·new1 + (1−β)·new2)`.
fn paper_relight(a: &Image, b: &Image, l1: [f32; 3], l2: [f32; 3], new: [[f32; 3]; 2]) -> Image {
    let mut out = Image::zeros(a.width, a.height, 3);
    for p in 0..a.pixel_count() {
        let (mut ab, mut aa) = (0.0f64, 0.0f64);
        for c in 0..3 {
            let (i1, i2) = (f64::from(a.channels[c][p]), f64::from(b.channels[c][p]));
            let (l1, l2) = (f64::from(l1[c]), f64::from(l2[c]));
            let coefficient = (i1 + i2) * (l2 - l1);
            ab += coefficient * (i2 * l2 - i1 * l1);
            aa += coefficient * coefficient;
        }
        let beta = if aa > 0.0 { ab / aa } else { 0.5 };
        for c in 0..3 {
            let s = (f64::from(a.channels[c][p]) + f64::from(b.channels[c][p])) / f64::from(l1[c] + l2[c]);
            out.channels[c][p] = (s * (beta * f64::from(new[0][c]) + (1.0 - beta) * f64::from(new[1][c]))) as f32;
        }
    }
    out
}

fn no_worse_than_the_paper(scene: &Scene, noise: f32, what: &str) {
    let dir = temp();
    let solved =
        solve(&write_capture(dir.path(), scene, &swap_pair(), &CaptureOptions { noise, ..Default::default() }));
    let looks: [[[f32; 3]; 2]; 3] = [[[1.0, 0.6, 0.3], [0.2, 0.45, 1.0]], [KEY, [0.0; 3]], [[0.0; 3], [0.9, 0.9, 0.9]]];
    let (a, b) = (io::read_rgb(&dir.path().join("A.exr")).unwrap(), io::read_rgb(&dir.path().join("B.exr")).unwrap());
    for (n, look) in looks.iter().enumerate() {
        let out = dir.path().join(format!("look{n}.exr"));
        let key = format!("key={},{},{}", look[0][0], look[0][1], look[0][2]);
        let fill = format!("fill={},{},{}", look[1][0], look[1][1], look[1][2]);
        relight(&solved, &out, &["--light", &key, "--light", &fill]);
        let truth = compose(scene, look, false, 1.0);
        let ours = delta_e(&out, &truth);
        let paper = symlight_core::eval::compare(
            &paper_relight(&a, &b, KEY, FILL, *look),
            &truth,
            &symlight_core::colour::LinearSpaces,
            "ACEScg",
            1.0,
        )
        .unwrap()
        .mean;
        assert!(paper > 0.0, "{what} look {n}: the paper's formula is exact here, the test proves nothing");
        assert!(ours <= paper * 1.0001, "{what} look {n}: ours ΔE00 {ours} vs the paper's {paper}");
        eprintln!("{what} look {n}: ours {ours:.4}, paper {paper:.4}");
    }
}

#[test]
fn specular_scene_is_no_worse_than_the_papers_closed_form() {
    let mut spec = SceneSpec::two_fixtures(160, 100, 3);
    spec.specular = 2.0;
    no_worse_than_the_paper(&render(&spec), 0.0, "specular");
}

#[test]
fn sensor_noise_is_no_worse_than_the_papers_closed_form() {
    no_worse_than_the_paper(&diffuse_scene(), 0.002, "noise");
}

#[test]
fn longer_schedules_use_every_frame() {
    // Four frames (two swaps with different colours): the general kernel, not a fused one.
    let dir = temp();
    let scene = diffuse_scene();
    let mut frames = swap_pair();
    frames.push(FrameSpec::new("C.exr", &[[0.2, 0.7, 0.3], [0.6, 0.1, 0.5]]));
    frames.push(FrameSpec::new("D.exr", &[[0.6, 0.1, 0.5], [0.2, 0.7, 0.3]]));
    let solved = io::read_solved(&solve(&write_capture(dir.path(), &scene, &frames, &Default::default()))).unwrap();
    let (mut error, mut lit) = (0.0f64, 0usize);
    for p in 0..solved.beta.pixel_count() {
        if let Some(truth) = true_beta(&scene, p) {
            error += f64::from((solved.beta.channels[0][p] - truth).abs());
            lit += 1;
        }
    }
    assert!(error / lit as f64 <= 1e-4, "β mean abs error {}", error / lit as f64);
}
