//! Pixels that carry no usable measurement: clipped (at or above the sensor's white level in
//! some frame) or too dark (no fixture's light above the noise). The solve cannot be trusted
//! there, so β is filled in from the surrounding good pixels and the pixels are flagged in
//! `confidence`; good pixels are never changed, so a clipped highlight cannot smear its colour
//! into its surroundings.

use rayon::prelude::*;

use crate::lanes::widest;
use crate::schedule::Schedule;
use crate::Image;

/// A plateau at a frame channel's maximum holding more than this share of the pixels is taken
/// for the sensor's white level.
const PLATEAU: f64 = 1e-4;

/// The white level to use: the manifest's, else a detected one (a plateau of samples at the
/// largest value of some frame channel, as clipping leaves); `None` if nothing is clipped.
pub fn white_level(frames: &[&Image], declared: Option<f32>) -> Option<f32> {
    if declared.is_some() {
        return declared;
    }
    // Every plane scanned at once (each twice: its maximum, then the samples at it).
    let planes: Vec<&Vec<f32>> = frames.iter().flat_map(|image| &image.channels).collect();
    planes.into_par_iter().filter_map(|plane| plateau(plane)).reduce_with(f32::min)
}

/// A plane's largest finite value if a plateau of its samples sits there (more than
/// [`PLATEAU`] of them, and at least two), as clipping leaves.
fn plateau(plane: &[f32]) -> Option<f32> {
    let max = plane.iter().cloned().filter(|v| v.is_finite()).fold(f32::MIN, f32::max);
    if max <= 0.0 {
        return None;
    }
    let at_max = plane.iter().filter(|&&v| v >= max * (1.0 - 1e-6)).count();
    (at_max as f64 > PLATEAU * plane.len() as f64 && at_max > 1).then_some(max)
}

/// Per pixel, bit `1 << c` set where channel `c` of any frame is at or above `level` (in the
/// frames' stored values, before any colour conversion).
pub fn clipped_channels(frames: &[&Image], level: f32) -> Vec<u8> {
    let pixels = frames.first().map_or(0, |f| f.pixel_count());
    let mut bits = vec![0u8; pixels];
    const CHUNK: usize = 1 << 16;
    bits.par_chunks_mut(CHUNK).enumerate().for_each(|(k, bits)| {
        for image in frames {
            for (c, plane) in image.channels.iter().enumerate().take(8) {
                for (b, v) in bits.iter_mut().zip(&plane[k * CHUNK..]) {
                    if *v >= level {
                        *b |= 1 << c;
                    }
                }
            }
        }
    });
    bits
}

/// β where only some channels clipped, from the channels that did not: the β model's fit
/// (`β_i = Σ_c w_c S(c) X_i(c) / Σ_c w_c S(c)²`, as the solve pools it) over the surviving
/// channels the schedule can tell the fixtures apart in. A white highlight on a coloured surface
/// clips the surface's strongest channel first, so its rim keeps a measurement; filling it from
/// the surroundings would guess what the remaining channels still say. `frames` are in the
/// working space (aligned), `reflectance` is unfiltered at these pixels. Returns which of the
/// `clipped` pixels were solved.
pub fn solve_surviving_channels(
    schedule: &Schedule,
    frames: &[Image],
    ambient: Option<&Image>,
    clipped: &[u8],
    reflectance: &Image,
    beta: &mut Image,
) -> Vec<bool> {
    let n = schedule.fixtures;
    let all = 0b111u8;
    let mut solved = vec![false; clipped.len()];
    for (p, bits) in clipped.iter().enumerate() {
        let surviving: Vec<usize> = (0..3).filter(|c| bits & (1 << c) == 0 && schedule.weight[*c] > 0.0).collect();
        if bits & all == 0 || bits & all == all || surviving.is_empty() {
            continue;
        }
        let s = |c: usize| reflectance.channels[c][p];
        let den: f32 = surviving.iter().map(|&c| schedule.weight[c] * s(c) * s(c)).sum();
        if den <= 1e-24 {
            continue;
        }
        let light = |i: usize, c: usize| {
            schedule.unmix_pixel(c, i, |f| frames[f].channels[c][p], ambient.map(|a| a.channels[c][p]))
        };
        let shares: Vec<f32> = (0..n)
            .map(|i| surviving.iter().map(|&c| schedule.weight[c] * s(c) * light(i, c)).sum::<f32>() / den)
            .map(|b| b.clamp(0.0, 1.0))
            .collect();
        let total: f32 = shares.iter().sum();
        if total <= 0.0 {
            continue;
        }
        for (plane, share) in beta.channels.iter_mut().zip(&shares) {
            plane[p] = share / total;
        }
        solved[p] = true;
    }
    solved
}

/// Pixels too dark to carry information: every channel of `S` at or below `floor`, into `dark`
/// (resized; its allocation reused where it holds the pixels). Over chunks of pixels, the three
/// planes' comparisons in one loop that vectorises (a plane at a time, each chunk's flags were
/// written three times, after a fill).
pub fn too_dark_into(reflectance: &Image, floor: f32, dark: &mut Vec<bool>) {
    const CHUNK: usize = 1 << 16;
    // Every flag is written below: the fill only sizes a larger or new vector.
    dark.resize(reflectance.pixel_count(), true);
    let planes = &reflectance.channels;
    dark.par_chunks_mut(CHUNK).enumerate().for_each(|(k, dark)| too_dark_chunk_widest(planes, k * CHUNK, floor, dark));
}

widest! {
    /// [`too_dark_chunk`], built for the widest vectors the CPU has (the baseline build
    /// compared four samples at a time and packed the flags a byte at a time).
    fn too_dark_chunk_widest, too_dark_chunk_avx512, too_dark_chunk_avx2 => too_dark_chunk(
        planes: &[Vec<f32>],
        start: usize,
        floor: f32,
        dark: &mut [bool],
    )
}

/// [`too_dark_into`] of the pixels from `start` on (as many as `dark` holds), into `dark`.
#[inline(always)]
fn too_dark_chunk(planes: &[Vec<f32>], start: usize, floor: f32, dark: &mut [bool]) {
    match planes {
        [red, green, blue] => {
            let n = dark.len();
            let (red, green, blue) = (&red[start..][..n], &green[start..][..n], &blue[start..][..n]);
            for x in 0..n {
                dark[x] = (red[x] <= floor) & (green[x] <= floor) & (blue[x] <= floor);
            }
        }
        _ => {
            dark.fill(true);
            for plane in planes {
                dark.iter_mut().zip(&plane[start..]).for_each(|(dark, v)| *dark &= *v <= floor);
            }
        }
    }
}

/// Fill β at masked pixels from the unmasked ones: the harmonic (smoothest) interpolation of
/// the surrounding shares, by Gauss–Seidel sweeps over the masked pixels only, then shares
/// renormalised. Unmasked pixels are only read. A masked region with no unmasked pixel around
/// it keeps equal shares.
pub fn fill_beta(beta: &mut Image, mask: &[bool]) {
    let (w, h, n) = (beta.width, beta.height, beta.channels.len());
    let masked: Vec<usize> = (0..w * h).filter(|&p| mask[p]).collect();
    if masked.is_empty() {
        return;
    }
    for plane in &mut beta.channels {
        for &p in &masked {
            plane[p] = 1.0 / n as f32;
        }
    }
    let neighbours = |p: usize| {
        let (x, y) = (p % w, p / w);
        [(x > 0).then(|| p - 1), (x + 1 < w).then(|| p + 1), (y > 0).then(|| p - w), (y + 1 < h).then(|| p + w)]
    };
    for _ in 0..4 * (w + h) {
        let mut change = 0.0f32;
        for plane in &mut beta.channels {
            for &p in &masked {
                let (mut sum, mut count) = (0.0f32, 0.0f32);
                for q in neighbours(p).into_iter().flatten() {
                    sum += plane[q];
                    count += 1.0;
                }
                if count > 0.0 {
                    let v = sum / count;
                    change = change.max((v - plane[p]).abs());
                    plane[p] = v;
                }
            }
        }
        if change < 1e-5 {
            break;
        }
    }
    for &p in &masked {
        let total: f32 = beta.channels.iter().map(|plane| plane[p].clamp(0.0, 1.0)).sum();
        for plane in &mut beta.channels {
            plane[p] = if total > 0.0 { plane[p].clamp(0.0, 1.0) / total } else { 1.0 / n as f32 };
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A pixel is too dark where every channel is at or below the floor (a NaN is not), across
    /// more than one of the chunks it is worked out in, and into flags of an earlier, larger
    /// image (every one of them overwritten, the rest dropped).
    #[test]
    fn too_dark_is_every_channel_at_or_below_the_floor() {
        let (width, height) = (300, 250);
        let mut rng = crate::rng::Rng(17);
        let mut image = Image::zeros(width, height, 3);
        for plane in &mut image.channels {
            plane.iter_mut().for_each(|v| *v = if rng.uniform() < 0.3 { 0.01 } else { rng.uniform() * 0.02 });
        }
        image.channels[2][7] = f32::NAN;
        let mut dark = vec![false; 2 * width * height];
        too_dark_into(&image, 0.01, &mut dark);
        assert_eq!(dark.len(), width * height);
        for (p, dark) in dark.iter().enumerate() {
            assert_eq!(*dark, image.channels.iter().all(|plane| plane[p] <= 0.01), "pixel {p}");
        }
        let count = dark.iter().filter(|d| **d).count();
        assert!(count > 1000 && count < width * height / 2, "{count} dark pixels");
    }

    #[test]
    fn a_plateau_at_the_maximum_is_the_white_level_and_a_smooth_image_has_none() {
        let mut image = Image::zeros(100, 100, 3);
        for (p, v) in image.channels[1].iter_mut().enumerate() {
            *v = (p as f32 / 10_000.0).min(0.8);
        }
        assert_eq!(white_level(&[&image], None), Some(0.8));
        let smooth = Image { width: 100, height: 100, channels: vec![(0..10_000).map(|p| p as f32).collect(); 3] };
        assert_eq!(white_level(&[&smooth], None), None);
        assert_eq!(white_level(&[&smooth], Some(2.0)), Some(2.0));
    }

    #[test]
    fn a_pixel_clipped_in_one_channel_is_measured_from_the_others() {
        let text = serde_json::json!({"symlight": 1, "name": "t", "colorspace": "ACEScg", "fixtures": ["key", "fill"],
            "frames": [{"image": "A.exr", "emit": {"key": [0.77, 0.11, 0.19], "fill": [0.07, 0.08, 0.23]}},
                       {"image": "B.exr", "emit": {"key": [0.07, 0.08, 0.23], "fill": [0.77, 0.11, 0.19]}}]});
        let manifest = crate::manifest::ResolvedManifest::parse(&text.to_string(), "t.json".as_ref()).unwrap();
        let schedule = Schedule::compile(&manifest).unwrap();
        let (beta_key, s) = (0.3f32, [0.9f32, 0.5, 0.4]);
        let frame = |key: [f32; 3], fill: [f32; 3]| Image {
            width: 1,
            height: 1,
            channels: (0..3).map(|c| vec![s[c] * (beta_key * key[c] + (1.0 - beta_key) * fill[c])]).collect(),
        };
        let (key, fill) = ([0.77, 0.11, 0.19], [0.07, 0.08, 0.23]);
        let mut frames = [frame(key, fill), frame(fill, key)];
        frames[0].channels[0][0] = 0.25; // red clipped in frame A: the value is the white level
        let frame_refs: Vec<&Image> = frames.iter().collect();
        let bits = clipped_channels(&frame_refs, 0.25);
        assert_eq!(bits, vec![0b001]);
        let reflectance = Image { width: 1, height: 1, channels: s.iter().map(|v| vec![*v]).collect() };
        let mut beta = Image { width: 1, height: 1, channels: vec![vec![0.5], vec![0.5]] };
        let solved = solve_surviving_channels(&schedule, &frames, None, &bits, &reflectance, &mut beta);
        assert_eq!(solved, vec![true]);
        assert!((beta.channels[0][0] - beta_key).abs() < 1e-4, "β from green and blue: {}", beta.channels[0][0]);
        // Every channel clipped: nothing to measure from.
        let solved = solve_surviving_channels(&schedule, &frames, None, &[0b111], &reflectance, &mut beta);
        assert_eq!(solved, vec![false]);
    }

    #[test]
    #[allow(clippy::needless_range_loop)] // pixel indices shared by the mask and the planes
    fn filling_reads_only_unmasked_pixels_and_interpolates_smoothly() {
        let (w, h) = (20, 10);
        let mut beta = Image::zeros(w, h, 2);
        for p in 0..w * h {
            let x = (p % w) as f32 / (w - 1) as f32;
            beta.channels[0][p] = x;
            beta.channels[1][p] = 1.0 - x;
        }
        let truth = beta.clone();
        let mask: Vec<bool> = (0..w * h).map(|p| (5..9).contains(&(p % w)) && (3..7).contains(&(p / w))).collect();
        for p in 0..w * h {
            if mask[p] {
                beta.channels[0][p] = 7.0; // garbage where clipped
            }
        }
        fill_beta(&mut beta, &mask);
        for p in 0..w * h {
            let error = (beta.channels[0][p] - truth.channels[0][p]).abs();
            if mask[p] {
                assert!(error < 0.02, "pixel {p}: {} vs {}", beta.channels[0][p], truth.channels[0][p]);
            } else {
                assert_eq!(error, 0.0, "an unmasked pixel changed");
            }
            assert!((beta.channels[0][p] + beta.channels[1][p] - 1.0).abs() < 1e-5);
        }
    }
}
