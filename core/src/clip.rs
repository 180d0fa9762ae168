//! Pixels that carry no usable measurement: clipped (at or above the sensor's white level in
//! some frame) or too dark (no fixture's light above the noise). The solve cannot be trusted
//! there, so β is filled in from the surrounding good pixels and the pixels are flagged in
//! `confidence`; good pixels are never changed, so a clipped highlight cannot smear its colour
//! into its surroundings.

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
    let mut level: Option<f32> = None;
    for image in frames {
        for plane in &image.channels {
            let max = plane.iter().cloned().filter(|v| v.is_finite()).fold(f32::MIN, f32::max);
            if max <= 0.0 {
                continue;
            }
            let at_max = plane.iter().filter(|&&v| v >= max * (1.0 - 1e-6)).count();
            if at_max as f64 > PLATEAU * plane.len() as f64 && at_max > 1 {
                level = Some(level.map_or(max, |l| l.min(max)));
            }
        }
    }
    level
}

/// Pixels where any channel of any frame is at or above `level` (in the frames' stored values,
/// before any colour conversion).
pub fn clipped(frames: &[&Image], level: f32) -> Vec<bool> {
    let pixels = frames.first().map_or(0, |f| f.pixel_count());
    let mut mask = vec![false; pixels];
    for image in frames {
        for plane in &image.channels {
            for (m, v) in mask.iter_mut().zip(plane) {
                *m |= *v >= level;
            }
        }
    }
    mask
}

/// Pixels too dark to carry information: every channel of `S` at or below `floor`.
pub fn too_dark(reflectance: &Image, floor: f32) -> Vec<bool> {
    (0..reflectance.pixel_count()).map(|p| reflectance.channels.iter().all(|plane| plane[p] <= floor)).collect()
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
