//! Gradient-domain editing end to end: `symlight edit` on solved generator scenes.

use std::ffi::OsStr;
use std::path::{Path, PathBuf};

use symlight_core::io::{self, Tag};
use symlight_core::scene::{render, SceneSpec};
use symlight_core::{Image, Solved};

use crate::util::*;

fn solved_scene(dir: &Path) -> PathBuf {
    let scene = render(&SceneSpec::two_fixtures(120, 80, 17));
    solve(&write_capture(dir, &scene, &swap_pair(), &Default::default()))
}

fn edit(solved: &Path, out: &Path, ops: &[&str]) -> Solved {
    let mut args: Vec<&OsStr> = vec!["edit".as_ref(), solved.as_os_str(), "-o".as_ref(), out.as_os_str()];
    for op in ops {
        args.extend([OsStr::new("--op"), OsStr::new(op)]);
    }
    succeeds(&symlight(args));
    io::read_solved(out).unwrap()
}

fn assert_shares(solved: &Solved, what: &str) {
    for p in 0..solved.beta.pixel_count() {
        let sum: f32 = solved.beta.channels.iter().map(|c| c[p]).sum();
        assert!((sum - 1.0).abs() < 1e-5, "{what}: shares sum to {sum} at {p}");
        assert!(
            solved.beta.channels.iter().all(|c| (0.0..=1.0).contains(&c[p])),
            "{what}: share outside [0, 1] at {p}"
        );
    }
}

fn max_diff(a: &[f32], b: &[f32]) -> f32 {
    a.iter().zip(b).map(|(x, y)| (x - y).abs()).fold(0.0, f32::max)
}

fn gradient_energy(beta: &[f32], w: usize) -> f64 {
    let h = beta.len() / w;
    let mut e = 0.0;
    for y in 0..h {
        for x in 0..w {
            let i = y * w + x;
            if x + 1 < w {
                e += f64::from(beta[i + 1] - beta[i]).powi(2);
            }
            if y + 1 < h {
                e += f64::from(beta[i + w] - beta[i]).powi(2);
            }
        }
    }
    e
}

#[test]
fn identity_edits_leave_beta_unchanged() {
    let dir = temp();
    let solved = solved_scene(dir.path());
    let original = io::read_solved(&solved).unwrap();
    for op in [
        "scale fixture=key amount=1",
        "rotate fixture=key degrees=360",
        "translate fixture=fill dx=0 dy=0",
        "scale fixture=key amount=2 strength=0",
    ] {
        let edited = edit(&solved, &dir.path().join("e.exr"), &[op]);
        for (a, b) in edited.beta.channels.iter().zip(&original.beta.channels) {
            assert!(max_diff(a, b) <= 1e-6, "{op}: β changed by {}", max_diff(a, b));
        }
        assert_eq!(edited.reflectance, original.reflectance, "{op}: the layout is kept");
    }
}

#[test]
fn translate_by_whole_pixels_moves_the_light_pool() {
    let dir = temp();
    let solved = solved_scene(dir.path());
    let original = io::read_solved(&solved).unwrap();
    let (dx, dy) = (6usize, 4usize);
    let edited = edit(&solved, &dir.path().join("t.exr"), &["translate fixture=key dx=6 dy=4"]);
    let (w, h) = (original.width(), original.height());
    // β' = shifted β (the strip that enters at the edge is the reflection of the border). The
    // edited fixture is clamped to [0, 1]: compare unclamped pixels.
    let margin = 16;
    let mut diffs = Vec::new();
    for y in (dy + margin)..(h - margin) {
        for x in (dx + margin)..(w - margin) {
            let (got, want) = (edited.beta.channels[0][y * w + x], original.beta.channels[0][(y - dy) * w + (x - dx)]);
            if got > 0.0 && got < 1.0 {
                diffs.push(got - want);
            }
        }
    }
    diffs.sort_by(f32::total_cmp);
    let median = diffs[diffs.len() / 2];
    let worst = diffs.iter().map(|d| (d - median).abs()).fold(0.0, f32::max);
    assert!(
        diffs.len() > 1000 && worst <= 1e-3 && median.abs() <= 1e-3,
        "interior differs from the shifted map by {worst} (offset {median})"
    );
    assert_shares(&edited, "translate");
}

#[test]
fn diffuse_lowers_gradient_energy_monotonically() {
    let dir = temp();
    let solved = solved_scene(dir.path());
    let w = io::read_solved(&solved).unwrap().width();
    let mut energy = vec![gradient_energy(&io::read_solved(&solved).unwrap().beta.channels[0], w)];
    for radius in [1, 2, 4, 8] {
        let edited = edit(&solved, &dir.path().join("d.exr"), &[&format!("diffuse fixture=key radius={radius}")]);
        assert_shares(&edited, "diffuse");
        energy.push(gradient_energy(&edited.beta.channels[0], w));
    }
    assert!(energy.windows(2).all(|e| e[1] < e[0]), "gradient energy by radius 0, 1, 2, 4, 8: {energy:?}");
}

#[test]
fn masked_edits_stay_inside_the_mask_and_its_feather() {
    let dir = temp();
    let solved = solved_scene(dir.path());
    let original = io::read_solved(&solved).unwrap();
    let (w, h) = (original.width(), original.height());
    // A rectangle mask over the key's light pool.
    let mut mask = Image::zeros(w, h, 3);
    let inside = |x: usize, y: usize| (10..60).contains(&x) && (8..48).contains(&y);
    for p in 0..w * h {
        let v = if inside(p % w, p / w) { 1.0 } else { 0.0 };
        for c in mask.channels.iter_mut() {
            c[p] = v;
        }
    }
    let mask_path = dir.path().join("mask.exr");
    io::write_rgb(&mask_path, &mask, &tag()).unwrap();
    let feather = 6;
    for op in [
        "scale amount=1.8",
        "diffuse radius=5",
        "sharpen amount=1",
        "rotate degrees=20 cx=35 cy=28",
        "translate dx=5 dy=-3",
        "paint value=0.9",
        "paint multiply=0.5",
    ] {
        let full = format!("{} fixture=key mask={} feather={feather}", op, mask_path.display());
        let edited = edit(&solved, &dir.path().join("m.exr"), &[&full]);
        assert_shares(&edited, op);
        let mut changed_inside = 0.0f32;
        for p in 0..w * h {
            let (x, y) = (p % w, p / w);
            let near = (x.saturating_sub(feather)..=x + feather)
                .any(|xx| (y.saturating_sub(feather)..=y + feather).any(|yy| inside(xx, yy)));
            let d = (edited.beta.channels[0][p] - original.beta.channels[0][p]).abs();
            if !near {
                assert!(d <= 1e-3, "{op}: β changed by {d} at {x},{y}, beyond the feather");
            } else if inside(x, y) {
                changed_inside = changed_inside.max(d);
            }
        }
        assert!(changed_inside > 1e-2, "{op}: nothing changed inside the mask ({changed_inside})");
    }
}

/// A one-channel 8-bit PNG, as paint programs write masks, masks as the same rectangle in an
/// RGB EXR does (it was refused: "a capture frame must be colour"); a named channel an image
/// lacks is refused naming the channels it has.
#[test]
fn grey_png_masks_mask_like_colour_ones() {
    let dir = temp();
    let solved = solved_scene(dir.path());
    let original = io::read_solved(&solved).unwrap();
    let (w, h) = (original.width(), original.height());
    let inside = |p: usize| (10..60).contains(&(p % w)) && (8..48).contains(&(p / w));
    let mut rgb = Image::zeros(w, h, 3);
    for (c, plane) in rgb.channels.iter_mut().enumerate() {
        for (p, v) in plane.iter_mut().enumerate() {
            // Only green holds the rectangle: channel=G must pick it.
            *v = if c == 1 && inside(p) { 1.0 } else { 0.0 };
        }
    }
    let exr = dir.path().join("mask.exr");
    io::write_rgb(&exr, &rgb, &tag()).unwrap();
    let png = dir.path().join("mask.png");
    let grey: Vec<u8> = (0..w * h).map(|p| if inside(p) { 255 } else { 0 }).collect();
    let mut encoder = png::Encoder::new(std::fs::File::create(&png).unwrap(), w as u32, h as u32);
    encoder.set_color(png::ColorType::Grayscale);
    encoder.set_depth(png::BitDepth::Eight);
    encoder.write_header().unwrap().write_image_data(&grey).unwrap();
    let op =
        |mask: &Path, channel: &str| format!("scale fixture=key amount=1.8 mask={} channel={channel}", mask.display());
    let from_exr = edit(&solved, &dir.path().join("a.exr"), &[&op(&exr, "G")]);
    let from_png = edit(&solved, &dir.path().join("b.exr"), &[&op(&png, "R")]);
    assert_ne!(from_exr.beta, original.beta, "the mask edited nothing");
    assert_eq!(from_png.beta, from_exr.beta);
    let two = dir.path().join("two.exr");
    let channels =
        exr::prelude::SpecificChannels::build().with_channel("R").with_channel("G").with_pixel_fn(|_| (0.5f32, 0.5f32));
    exr::prelude::WritableImage::write(&exr::prelude::Image::from_channels((w, h), channels)).to_file(&two).unwrap();
    let out = symlight([
        OsStr::new("edit"),
        solved.as_os_str(),
        "--op".as_ref(),
        op(&two, "B").as_ref(),
        "-o".as_ref(),
        dir.path().join("c.exr").as_os_str(),
    ]);
    let stderr = fails(&out);
    assert!(stderr.contains("two.exr") && stderr.contains("has no channel B (it has R, G)"), "{stderr}");
}

#[test]
fn edit_lists_reproduce_op_strings_and_edited_files_relight() {
    let dir = temp();
    let solved = solved_scene(dir.path());
    let by_op =
        edit(&solved, &dir.path().join("a.exr"), &["scale fixture=key amount=1.5", "diffuse fixture=fill radius=3"]);
    let list = dir.path().join("edits.json");
    std::fs::write(&list, r#"{"symlight": 1, "edits": [{"op": "scale", "fixture": "key", "amount": 1.5}, {"op": "diffuse", "fixture": "fill", "radius": 3}]}"#).unwrap();
    let out = dir.path().join("b.exr");
    succeeds(&symlight([
        OsStr::new("edit"),
        solved.as_os_str(),
        "--edits".as_ref(),
        list.as_os_str(),
        "-o".as_ref(),
        out.as_os_str(),
    ]));
    assert_eq!(io::read_solved(&out).unwrap().beta, by_op.beta);
    let relit = dir.path().join("relit.exr");
    succeeds(&symlight([OsStr::new("relight"), out.as_os_str(), "-o".as_ref(), relit.as_os_str()]));
    // Bad edits are named.
    let stderr = fails(&symlight([
        OsStr::new("edit"),
        solved.as_os_str(),
        "--op".as_ref(),
        "scale fixture=rim amount=2".as_ref(),
        "-o".as_ref(),
        out.as_os_str(),
    ]));
    assert!(stderr.contains("no fixture \"rim\""), "{stderr}");
    let stderr = fails(&symlight([
        OsStr::new("edit"),
        solved.as_os_str(),
        "--op".as_ref(),
        "scale fixture=key".as_ref(),
        "-o".as_ref(),
        out.as_os_str(),
    ]));
    assert!(stderr.contains("schema violation"), "{stderr}");
}

#[test]
fn beta_edited_elsewhere_is_reimported_with_shares_restored() {
    let dir = temp();
    let solved = solved_scene(dir.path());
    let original = io::read_solved(&solved).unwrap();
    // Nuke-style: the beta layer written out by another tool (oiiotool here), unchanged.
    let beta = dir.path().join("beta.exr");
    let status = std::process::Command::new("oiiotool")
        .args([solved.as_os_str(), "--ch".as_ref(), "beta.key,beta.fill".as_ref(), "-o".as_ref(), beta.as_os_str()])
        .status()
        .unwrap();
    assert!(status.success());
    let out = dir.path().join("imported.exr");
    succeeds(&symlight([
        OsStr::new("edit"),
        solved.as_os_str(),
        "--import-beta".as_ref(),
        beta.as_os_str(),
        "-o".as_ref(),
        out.as_os_str(),
    ]));
    let back = io::read_solved(&out).unwrap();
    for (a, b) in back.beta.channels.iter().zip(&original.beta.channels) {
        assert!(max_diff(a, b) <= 1e-6);
    }
    // Photoshop-style: one fixture's β as a grey image, painted brighter and out of range.
    let (w, h) = (original.width(), original.height());
    let mut painted = Image::zeros(w, h, 3);
    for p in 0..w * h {
        let v = original.beta.channels[0][p] * 1.5;
        for c in painted.channels.iter_mut() {
            c[p] = v;
        }
    }
    let grey = dir.path().join("key.exr");
    io::write_rgb(&grey, &painted, &Tag { colorspace: "Raw".into(), chromaticities: None }).unwrap();
    let output = symlight([
        OsStr::new("edit"),
        solved.as_os_str(),
        "--import-beta".as_ref(),
        grey.as_os_str(),
        "--fixture".as_ref(),
        "key".as_ref(),
        "-o".as_ref(),
        out.as_os_str(),
    ]);
    succeeds(&output);
    assert!(String::from_utf8_lossy(&output.stderr).contains("imported β fixed"), "the clamp is reported");
    let back = io::read_solved(&out).unwrap();
    assert_shares(&back, "import");
    let p = (0..w * h).find(|&p| original.beta.channels[0][p] > 0.4 && original.beta.channels[0][p] < 0.6).unwrap();
    assert!((back.beta.channels[0][p] - 1.5 * original.beta.channels[0][p]).abs() < 1e-5);
}
