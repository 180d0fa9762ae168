//! The noise-aware estimate of `S`: a local linear minimum-mean-square-error (Wiener) filter
//! across the three channels, driven by the sensor noise model.
//!
//! Under noise most of a relight's error is not in β but in `S`: each channel of `S` is the
//! frames' sum divided by the fixtures' light in that channel, so a channel the set is lit dimly in
//! (green, for the paper's example colours, 0.11 and 0.08) carries the frames' noise amplified
//! (×7), and a relight that brightens that channel shows it. Per pixel nothing can be done (the
//! paper's `S` is the best single-pixel estimate in every channel), but neighbouring pixels share
//! their texture across channels: shading and most albedo detail are common to R, G and B, so the
//! well-lit channel tells the dimly lit one where its edges are.
//!
//! Over a small window the three channels are modelled as a mean plus a signal with covariance
//! `C_s` plus white noise with the (known, per-pixel) variances `Σ_n` that the noise model
//! propagates through the schedule. The linear estimate with the least expected error is
//! `Ŝ = μ + C_s (C_s + Σ_n)⁻¹ (S − μ)`. `C_s` is estimated twice: a pilot from the noisy
//! window's covariance less the noise, then from the pilot itself (the two-step "empirical
//! Wiener" of image denoising, which keeps more texture than one step). Where the noise is
//! zero the estimate is `S` exactly, so a noise-free solve stays exact; where the window is
//! texture or an edge much stronger than the noise, `C_s` dominates and `S` is kept; in flat
//! areas the window mean is taken. The filter adds no grain and takes away only what the
//! model says is noise: the grain left is the frames' own, no longer amplified unevenly by the
//! schedule's colours.

use rayon::prelude::*;

use crate::Image;

/// The window is `2 · RADIUS + 1` pixels square (5 × 5: measured best of 3, 5 and 7 on the
/// generated sets at every noise level from 0.0005 to 0.01).
pub const RADIUS: usize = 2;

/// Filter the RGB image `image` in place, given each sample's noise variance
/// (`variance`, three planes of its size). Pixels in `unusable` (clipped, or no light) are
/// neither changed nor read, so a clipped highlight cannot leak into its neighbours. Does
/// nothing where every variance is 0.
pub fn wiener_rgb(image: &mut Image, variance: &Image, unusable: Option<&[bool]>) {
    assert_eq!(image.channels.len(), 3, "wiener_rgb filters RGB images");
    assert_eq!((image.width, image.height), (variance.width, variance.height), "variance has another size");
    if variance.channels.iter().flatten().all(|v| *v <= 0.0) {
        return;
    }
    let pilot = pass(image, variance, unusable, None);
    let estimate = pass(image, variance, unusable, Some(&pilot));
    *image = estimate;
}

/// One pass: the signal covariance from `pilot`'s window (second step), or from `noisy`'s less
/// the noise (first step, `pilot` = `None`).
fn pass(noisy: &Image, variance: &Image, unusable: Option<&[bool]>, pilot: Option<&Image>) -> Image {
    let (width, height) = (noisy.width, noisy.height);
    let usable = |p: usize| unusable.is_none_or(|u| !u[p]);
    let mut estimates = vec![[0.0f32; 3]; width * height];
    let sample = |p: usize| moments(noisy, variance, pilot, p, usable(p));
    windowed_rows(width, height, sample, &mut estimates, |y, sums, row| {
        for (x, (window, out)) in sums.iter().zip(row).enumerate() {
            let p = y * width + x;
            let value: [f64; 3] = std::array::from_fn(|c| noisy.channels[c][p] as f64);
            let estimate = if usable(p) { estimate(value, window, pilot.is_some()) } else { value };
            *out = estimate.map(|v| v as f32);
        }
    });
    let mut out = Image::zeros(width, height, 3);
    for (c, plane) in out.channels.iter_mut().enumerate() {
        plane.par_iter_mut().zip(&estimates).for_each(|(v, e)| *v = e[c]);
    }
    out
}

/// The quantities summed over a window, at pixel `p`: its weight (1, or 0 if unusable), the
/// noisy values (3), the noise variances (3), and the products of the values the signal
/// covariance comes from (6: the noisy values', or the pilot's), with the pilot's values (3).
const MOMENTS: usize = 16;

fn moments(noisy: &Image, variance: &Image, pilot: Option<&Image>, p: usize, usable: bool) -> [f64; MOMENTS] {
    if !usable {
        return [0.0; MOMENTS];
    }
    let x: [f64; 3] = std::array::from_fn(|c| noisy.channels[c][p] as f64);
    let n: [f64; 3] = std::array::from_fn(|c| variance.channels[c][p] as f64);
    let s: [f64; 3] = match pilot {
        Some(pilot) => std::array::from_fn(|c| pilot.channels[c][p] as f64),
        None => x,
    };
    let products = [s[0] * s[0], s[1] * s[1], s[2] * s[2], s[0] * s[1], s[0] * s[2], s[1] * s[2]];
    [
        1.0,
        x[0],
        x[1],
        x[2],
        n[0],
        n[1],
        n[2],
        products[0],
        products[1],
        products[2],
        products[3],
        products[4],
        products[5],
        s[0],
        s[1],
        s[2],
    ]
}

/// The estimate at one pixel from its window's sums (`count` pixels).
fn estimate(value: [f64; 3], window: &[f64; MOMENTS], second_step: bool) -> [f64; 3] {
    let count = window[0];
    let mean = |k: usize| window[k] / count;
    let noise = [mean(4), mean(5), mean(6)];
    if count < 2.0 || noise.iter().all(|n| *n <= 0.0) {
        return value;
    }
    let mu = [mean(1), mean(2), mean(3)];
    let s_mean = [mean(13), mean(14), mean(15)];
    let product = |k: usize, a: usize, b: usize| mean(k) - s_mean[a] * s_mean[b];
    let mut covariance = [
        [product(7, 0, 0), product(10, 0, 1), product(11, 0, 2)],
        [product(10, 0, 1), product(8, 1, 1), product(12, 1, 2)],
        [product(11, 0, 2), product(12, 1, 2), product(9, 2, 2)],
    ];
    let deviation = [value[0] - mu[0], value[1] - mu[1], value[2] - mu[2]];
    if second_step {
        // Ŝ = μ + C_s (C_s + Σ_n)⁻¹ (S − μ), C_s the pilot's covariance.
        let mut observed = covariance;
        let scale = (0..3).map(|c| covariance[c][c] + noise[c]).sum::<f64>();
        for c in 0..3 {
            observed[c][c] += noise[c] + 1e-9 * scale + 1e-30;
        }
        let Some(inverse) = invert(observed) else { return value };
        let gain = multiply(&covariance, &inverse);
        std::array::from_fn(|a| mu[a] + (0..3).map(|b| gain[a][b] * deviation[b]).sum::<f64>())
    } else {
        // Ŝ = S − Σ_n C⁻¹ (S − μ), C the noisy window's covariance (at least the noise on its diagonal).
        for c in 0..3 {
            covariance[c][c] = covariance[c][c].max(noise[c]) + 1e-30;
        }
        let Some(inverse) = invert(covariance) else { return value };
        std::array::from_fn(|a| value[a] - noise[a] * (0..3).map(|b| inverse[a][b] * deviation[b]).sum::<f64>())
    }
}

/// Rows per work item of [`windowed_rows`]: each strip slides its column sums down its rows, so
/// a sample is computed once and summed in twice (in and out) rather than once per row of the
/// window.
const STRIP: usize = 32;

/// Rows a strip keeps the samples of: the window's, and the one leaving it.
const RING: usize = 2 * RADIUS + 2;

/// For every row `y` (in parallel strips): `write(y, sums, row)` with, for each pixel of the row,
/// the sums of `sample` over its window (clipped to the image), and that row of `out`.
fn windowed_rows<const Q: usize, T: Send>(
    width: usize,
    height: usize,
    sample: impl Fn(usize) -> [f64; Q] + Sync,
    out: &mut [T],
    write: impl Fn(usize, &[[f64; Q]], &mut [T]) + Sync,
) {
    out.par_chunks_mut(width * STRIP).enumerate().for_each(|(strip, rows)| {
        let first = strip * STRIP;
        let mut columns = vec![[0.0f64; Q]; width];
        let mut sums = vec![[0.0f64; Q]; width];
        // The samples of the rows in the window, by row index modulo RING.
        let mut ring = vec![[0.0f64; Q]; RING * width];
        let enter = |columns: &mut [[f64; Q]], ring: &mut [[f64; Q]], row: usize| {
            let slot = &mut ring[(row % RING) * width..][..width];
            for (x, (column, kept)) in columns.iter_mut().zip(slot).enumerate() {
                *kept = sample(row * width + x);
                for (c, v) in column.iter_mut().zip(kept.iter()) {
                    *c += v;
                }
            }
        };
        let leave = |columns: &mut [[f64; Q]], ring: &[[f64; Q]], row: usize| {
            let slot = &ring[(row % RING) * width..][..width];
            for (column, kept) in columns.iter_mut().zip(slot) {
                for (c, v) in column.iter_mut().zip(kept) {
                    *c -= v;
                }
            }
        };
        for row in first.saturating_sub(RADIUS)..(first + RADIUS + 1).min(height) {
            enter(&mut columns, &mut ring, row);
        }
        for (dy, row_out) in rows.chunks_mut(width).enumerate() {
            let y = first + dy;
            if dy > 0 {
                if y + RADIUS < height {
                    enter(&mut columns, &mut ring, y + RADIUS);
                }
                if y > RADIUS {
                    leave(&mut columns, &ring, y - RADIUS - 1);
                }
            }
            slide(&columns, &mut sums);
            write(y, &sums, row_out);
        }
    });
}

/// `sums[x]`: the sum of `columns` over `x ± RADIUS` (clipped to the row).
fn slide<const Q: usize>(columns: &[[f64; Q]], sums: &mut [[f64; Q]]) {
    let width = columns.len();
    let mut running = [0.0f64; Q];
    let add = |running: &mut [f64; Q], column: &[f64; Q], sign: f64| {
        for (r, c) in running.iter_mut().zip(column) {
            *r += sign * c;
        }
    };
    for column in columns.iter().take(RADIUS.min(width)) {
        add(&mut running, column, 1.0);
    }
    for (x, sum) in sums.iter_mut().enumerate() {
        if x + RADIUS < width {
            add(&mut running, &columns[x + RADIUS], 1.0);
        }
        if x > RADIUS {
            add(&mut running, &columns[x - RADIUS - 1], -1.0);
        }
        *sum = running;
    }
}

/// How many pixels each pixel's window holds, as [`wiener_rgb`] sees it (the pixels in
/// `unusable` left out).
pub fn window_counts(width: usize, height: usize, unusable: Option<&[bool]>) -> Vec<f32> {
    let usable = |p: usize| if unusable.is_none_or(|u| !u[p]) { 1.0 } else { 0.0 };
    let mut counts = vec![0.0f32; width * height];
    windowed_rows(
        width,
        height,
        |p| [usable(p)],
        &mut counts,
        |_, sums, row| {
            for (v, [count]) in row.iter_mut().zip(sums) {
                *v = *count as f32;
            }
        },
    );
    counts
}

/// Every plane's mean over each pixel's window, as [`wiener_rgb`] sees it (the pixels in
/// `unusable` left out; 0 where a window holds none).
pub fn window_means(image: &Image, unusable: Option<&[bool]>) -> Image {
    let (width, height) = (image.width, image.height);
    let usable = |p: usize| if unusable.is_none_or(|u| !u[p]) { 1.0 } else { 0.0 };
    let mut out = Image::zeros(width, height, image.channels.len());
    for (plane, source) in out.channels.iter_mut().zip(&image.channels) {
        windowed_rows(
            width,
            height,
            |p| [usable(p), usable(p) * source[p] as f64],
            plane,
            |_, sums, row| {
                for (v, [count, sum]) in row.iter_mut().zip(sums) {
                    *v = if *count > 0.0 { (sum / count) as f32 } else { 0.0 };
                }
            },
        );
    }
    out
}

fn multiply(a: &[[f64; 3]; 3], b: &[[f64; 3]; 3]) -> [[f64; 3]; 3] {
    std::array::from_fn(|i| std::array::from_fn(|j| (0..3).map(|k| a[i][k] * b[k][j]).sum()))
}

/// The inverse of a 3 × 3 matrix (by cofactors), if it is not singular.
fn invert(m: [[f64; 3]; 3]) -> Option<[[f64; 3]; 3]> {
    let cofactor = |i: usize, j: usize| {
        let (r0, r1) = ((i + 1) % 3, (i + 2) % 3);
        let (c0, c1) = ((j + 1) % 3, (j + 2) % 3);
        m[r0][c0] * m[r1][c1] - m[r0][c1] * m[r1][c0]
    };
    let det = m[0][0] * cofactor(0, 0) + m[0][1] * cofactor(0, 1) + m[0][2] * cofactor(0, 2);
    if !det.is_normal() {
        return None;
    }
    // inverse[i][j] = cofactor(j, i) / det
    Some(std::array::from_fn(|i| std::array::from_fn(|j| cofactor(j, i) / det)))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::scene::Rng;

    #[test]
    fn the_inverse_of_a_matrix_times_it_is_the_identity() {
        let m = [[4.0, 1.0, 0.5], [1.0, 3.0, 0.2], [0.5, 0.2, 2.0]];
        let product = multiply(&m, &invert(m).unwrap());
        for (i, row) in product.iter().enumerate() {
            for (j, v) in row.iter().enumerate() {
                assert!((v - if i == j { 1.0 } else { 0.0 }).abs() < 1e-12, "{product:?}");
            }
        }
        assert!(invert([[1.0, 2.0, 3.0], [2.0, 4.0, 6.0], [0.0, 0.0, 1.0]]).is_none());
    }

    #[test]
    fn window_means_match_a_direct_sum_across_strips_edges_and_unusable_pixels() {
        let (width, height) = (13, 2 * STRIP + 7);
        let mut rng = Rng(5);
        let image = Image { width, height, channels: vec![(0..width * height).map(|_| rng.uniform()).collect()] };
        let unusable: Vec<bool> = (0..width * height).map(|p| p % 11 == 3).collect();
        let (means, counts) = (window_means(&image, Some(&unusable)), window_counts(width, height, Some(&unusable)));
        for y in 0..height {
            for x in 0..width {
                let (mut sum, mut count) = (0.0f64, 0.0f64);
                for v in y.saturating_sub(RADIUS)..(y + RADIUS + 1).min(height) {
                    for u in x.saturating_sub(RADIUS)..(x + RADIUS + 1).min(width) {
                        if !unusable[v * width + u] {
                            sum += f64::from(image.channels[0][v * width + u]);
                            count += 1.0;
                        }
                    }
                }
                let p = y * width + x;
                assert_eq!(counts[p], count as f32, "count at {x},{y}");
                assert!((f64::from(means.channels[0][p]) - sum / count).abs() < 1e-6, "mean at {x},{y}");
            }
        }
    }

    /// A textured image (a shared shading pattern with distinct albedos per channel).
    fn texture(width: usize, height: usize) -> Image {
        let mut image = Image::zeros(width, height, 3);
        for y in 0..height {
            for x in 0..width {
                let shading = 0.5 + 0.4 * ((x as f32 * 0.7).sin() * (y as f32 * 0.3).cos());
                let edge = if x > width / 2 { 0.3 } else { 1.0 };
                for (c, albedo) in [0.8f32, 0.4, 0.2].iter().enumerate() {
                    image.channels[c][y * width + x] = shading * albedo * edge;
                }
            }
        }
        image
    }

    #[test]
    fn noise_free_samples_are_kept_exactly() {
        let clean = texture(40, 30);
        let mut filtered = clean.clone();
        wiener_rgb(&mut filtered, &Image::zeros(40, 30, 3), None);
        assert_eq!(filtered, clean);
    }

    #[test]
    fn the_filter_removes_most_of_the_noise_and_keeps_the_texture() {
        let (width, height) = (64, 48);
        let clean = texture(width, height);
        let sigma = [0.005f32, 0.03, 0.015];
        let mut noisy = clean.clone();
        let mut rng = Rng(3);
        for (c, plane) in noisy.channels.iter_mut().enumerate() {
            for v in plane.iter_mut() {
                *v += sigma[c] * rng.gaussian();
            }
        }
        let mut variance = Image::zeros(width, height, 3);
        for (c, plane) in variance.channels.iter_mut().enumerate() {
            plane.fill(sigma[c] * sigma[c]);
        }
        let mut filtered = noisy.clone();
        wiener_rgb(&mut filtered, &variance, None);
        let error = |image: &Image, c: usize| {
            let sum: f64 =
                image.channels[c].iter().zip(&clean.channels[c]).map(|(a, b)| ((a - b) as f64).powi(2)).sum();
            (sum / (width * height) as f64).sqrt()
        };
        let ratios: Vec<f64> = (0..3).map(|c| error(&filtered, c) / error(&noisy, c)).collect();
        // The well-lit channel's texture is far above its noise (kept, no worse); the dimly lit
        // channels follow it and lose most of their noise.
        assert!(ratios[0] <= 1.0 && ratios[1] < 0.4 && ratios[2] < 0.4, "RMS error after / before: {ratios:?}");
    }
}
