//! Sub-pixel alignment of a capture's frames: a camera that shook by a pixel between frames puts
//! the light at every edge into the wrong fixture.
//!
//! The frames are lit differently by design, and on a textured, bumpy set the shading moves with
//! the light, so image-matching methods (phase correlation of high-passed log luminance was tried:
//! it was biased by a quarter pixel, the shift of the shading between the two lights) do not
//! apply. The schedule says what must match instead: aligned frames are explained by the model,
//! misaligned ones are not. So each frame's translation against frame 0 is the one that minimises
//! the β model's residual `Σ (X_sep − β·S)²` over a central window (a pattern search: whole pixels
//! within ±`REACH`, then halving steps to an eighth of a pixel), and is undone by bicubic
//! (Catmull–Rom) resampling with clamped edges.

use rayon::prelude::*;
use serde::Serialize;

use crate::schedule::Schedule;
use crate::solve::UNLIT;
use crate::Image;

/// The largest shift searched, in pixels.
pub const REACH: i32 = 3;

/// Shifts smaller than this (pixels) are left alone: resampling would only blur.
pub const NEGLIGIBLE: f32 = 0.1;

/// A shift is taken only if it leaves less than this share of the unshifted residual.
const SIGNIFICANT: f64 = 0.8;

/// The detector's threshold (pixels): a frame whose whole-pixel residuals put their minimum
/// nearer than this to no shift is taken as not moved, and the search is skipped.
const DETECTED: f32 = 0.2;

/// The side of the central window the residual is measured on.
const WINDOW: usize = 384;

/// A frame's translation against frame 0, in pixels: the frame shows at `(x, y)` what frame 0
/// shows at `(x − dx, y − dy)`.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize)]
pub struct Shift {
    /// Right.
    pub dx: f32,
    /// Down.
    pub dy: f32,
}

impl Shift {
    /// Whether undoing it is worth a resampling.
    pub fn matters(&self) -> bool {
        self.dx.abs().max(self.dy.abs()) >= NEGLIGIBLE
    }

    /// How undoing it ([`undo`]) scales a frame's white noise variance: resampling averages
    /// neighbouring samples, by `Σ w²` of the cubic weights along each axis (0.64 at half a pixel).
    pub fn noise_variance(&self) -> f32 {
        if !self.matters() {
            return 1.0;
        }
        let axis = |d: f32| cubic_weights(d - d.floor()).iter().map(|w| w * w).sum::<f32>();
        axis(self.dx) * axis(self.dy)
    }
}

/// Estimate every frame's shift against frame 0 (`frames` in schedule order, in the working
/// space; the first entry is frame 0's, always zero).
///
/// Each frame is searched once, against the others as they stand (earlier frames already
/// aligned): the residual of the β model over a central window, computed from the unmixed
/// lights `X_i(c) = Σ_k P_c[i][k] I_k(c)`, whose sum over the other frames is kept as a running
/// total, so a candidate shift costs one resampled window whatever the number of frames. The
/// whole estimate is linear in the frame count.
pub fn estimate(schedule: &Schedule, frames: &[Image], ambient: Option<&Image>) -> Vec<Shift> {
    let (w, h) = (frames[0].width, frames[0].height);
    let margin = REACH as usize + 2;
    if w <= 2 * margin + 8 || h <= 2 * margin + 8 {
        return vec![Shift::default(); frames.len()];
    }
    let (cw, ch) = ((w - 2 * margin).min(WINDOW), (h - 2 * margin).min(WINDOW));
    let (x0, y0) = ((w - cw) / 2, (h - ch) / 2);
    let crop = |image: &Image, shift: Shift| -> Vec<Vec<f32>> {
        image.channels.iter().map(|plane| resample_window(plane, w, h, shift, x0, y0, cw, ch)).collect()
    };
    let windows: Vec<Vec<Vec<f32>>> = frames.iter().map(|f| crop(f, Shift::default())).collect();
    let ambient_window = ambient.map(|a| crop(a, Shift::default()));
    let mut lights = Lights::new(schedule, &windows, ambient_window.as_ref(), cw * ch);
    let mut shifts = vec![Shift::default(); frames.len()];
    for k in 1..frames.len() {
        lights.remove(k, &windows[k]);
        let cost = |s: Shift| lights.residual_with(k, &crop(&frames[k], s));
        if let Some(offset) = detect(&cost) {
            tracing::debug!(frame = k, dx = offset.dx, dy = offset.dy, "no camera movement (whole-pixel detector)");
            lights.add(k, &windows[k]);
            continue;
        }
        let best = search(&cost);
        // A shift must explain the frames clearly better than none: where the β model does not
        // hold everywhere (highlights), the residual's floor is not zero and flat around it.
        let unshifted = cost(Shift::default());
        let shift = if best.0 < SIGNIFICANT * unshifted { best.1 } else { Shift::default() };
        shifts[k] = shift;
        lights.add(k, &crop(&frames[k], shift));
    }
    shifts
}

/// The fast shift detector, run before the search: the residual at no shift and one whole pixel
/// either way on each axis, and the vertex of the parabola through each axis' three. Whole-pixel
/// shifts resample nothing, so the noise adds the same to all five and cannot pull the vertex;
/// a sub-pixel search can be fooled by noise (interpolation averages it away, which lowers the
/// residual at half a pixel on a locked-off camera). `Some(vertex)` when no shift is at no
/// shift's minimum and the vertex is within [`DETECTED`] of it: the camera did not move.
fn detect(cost: &(impl Fn(Shift) -> f64 + Sync)) -> Option<Shift> {
    let probes = [(0.0, 0.0), (-1.0, 0.0), (1.0, 0.0), (0.0, -1.0), (0.0, 1.0)];
    let costs: Vec<f64> = probes.par_iter().map(|&(dx, dy)| cost(Shift { dx, dy })).collect();
    let [centre, left, right, up, down] = costs[..] else { unreachable!("five probes") };
    if centre > left.min(right).min(up).min(down) {
        return None;
    }
    let vertex = |minus: f64, plus: f64| {
        let curvature = minus - 2.0 * centre + plus;
        if curvature > 0.0 {
            (0.5 * (minus - plus) / curvature) as f32
        } else {
            0.0
        }
    };
    let offset = Shift { dx: vertex(left, right), dy: vertex(up, down) };
    (offset.dx.abs().max(offset.dy.abs()) < DETECTED).then_some(offset)
}

/// The shift of least `cost`: the whole pixels within [`REACH`] (in parallel), then a pattern
/// search down to an eighth of a pixel. Returns (cost, shift).
fn search(cost: &(impl Fn(Shift) -> f64 + Sync)) -> (f64, Shift) {
    let grid: Vec<Shift> = (-REACH..=REACH)
        .flat_map(|dy| (-REACH..=REACH).map(move |dx| Shift { dx: dx as f32, dy: dy as f32 }))
        .collect();
    let costs: Vec<f64> = grid.par_iter().map(|s| cost(*s)).collect();
    // The first least cost in scan order, starting from no shift (as a serial scan finds it).
    let mut best = (cost(Shift::default()), Shift::default());
    for (c, s) in costs.into_iter().zip(grid) {
        if c < best.0 {
            best = (c, s);
        }
    }
    let mut step = 0.5f32;
    while step >= 0.125 {
        let mut improved = true;
        while improved {
            improved = false;
            let centre = best.1;
            for (ddx, ddy) in [(step, 0.0), (-step, 0.0), (0.0, step), (0.0, -step)] {
                let s = Shift { dx: centre.dx + ddx, dy: centre.dy + ddy };
                let c = cost(s);
                if c < best.0 {
                    best = (c, s);
                    improved = true;
                }
            }
        }
        step /= 2.0;
    }
    best
}

/// The unmixed lights `X_i(c)` over the window, summed over the frames currently in it.
struct Lights<'a> {
    schedule: &'a Schedule,
    /// Plane `3i + c`.
    x: Vec<Vec<f32>>,
}

impl<'a> Lights<'a> {
    /// Every frame's window unmixed, less the ambient frame's.
    fn new(schedule: &'a Schedule, windows: &[Vec<Vec<f32>>], ambient: Option<&Vec<Vec<f32>>>, len: usize) -> Self {
        let mut lights = Lights { schedule, x: vec![vec![0.0; len]; 3 * schedule.fixtures] };
        for (k, window) in windows.iter().enumerate() {
            lights.add(k, window);
        }
        if let Some(ambient) = ambient {
            for i in 0..schedule.fixtures {
                for (c, plane) in ambient.iter().enumerate().take(3) {
                    let a = schedule.ambient[c][i];
                    lights.x[3 * i + c].iter_mut().zip(plane).for_each(|(x, v)| *x -= a * v);
                }
            }
        }
        lights
    }

    /// `P_c[i][k]` of frame `k`.
    fn coefficient(&self, c: usize, i: usize, k: usize) -> f32 {
        self.schedule.unmix[c][i * self.schedule.frames + k]
    }

    /// Add frame `k`'s window (`window[c]`) to the lights.
    fn add(&mut self, k: usize, window: &[Vec<f32>]) {
        self.accumulate(k, window, 1.0);
    }

    /// Take frame `k`'s window back out of the lights.
    fn remove(&mut self, k: usize, window: &[Vec<f32>]) {
        self.accumulate(k, window, -1.0);
    }

    fn accumulate(&mut self, k: usize, window: &[Vec<f32>], sign: f32) {
        for i in 0..self.schedule.fixtures {
            for (c, plane) in window.iter().enumerate().take(3) {
                let u = sign * self.coefficient(c, i, k);
                self.x[3 * i + c].iter_mut().zip(plane).for_each(|(x, v)| *x += u * v);
            }
        }
    }

    /// The β model's residual `Σ (X_i(c) − β_i S(c))²` with frame `k`'s window (taken out
    /// before) put back as `window`: β pooled over channels by the schedule's weights, clamped
    /// to [0, 1] and renormalised, as the solve does.
    #[allow(clippy::needless_range_loop)] // pixel × fixture × channel, as the formula reads
    fn residual_with(&self, k: usize, window: &[Vec<f32>]) -> f64 {
        let n = self.schedule.fixtures;
        let weight = self.schedule.weight;
        let coefficients: Vec<[f32; 3]> = (0..n).map(|i| std::array::from_fn(|c| self.coefficient(c, i, k))).collect();
        let mut x = vec![[0.0f32; 3]; n];
        let mut shares = vec![0.0f32; n];
        let mut total = 0.0f64;
        for p in 0..window[0].len() {
            let mut s = [0.0f32; 3];
            for i in 0..n {
                for c in 0..3 {
                    x[i][c] = self.x[3 * i + c][p] + coefficients[i][c] * window[c][p];
                    s[c] += x[i][c];
                }
            }
            let den: f32 = (0..3).map(|c| weight[c] * s[c] * s[c]).sum();
            let inv = if den > UNLIT { 1.0 / den } else { 0.0 };
            let mut sum = 0.0f32;
            for i in 0..n {
                let num: f32 = (0..3).map(|c| weight[c] * s[c] * x[i][c]).sum();
                shares[i] = (num * inv).clamp(0.0, 1.0);
                sum += shares[i];
            }
            for i in 0..n {
                let beta = if sum > 0.0 { shares[i] / sum } else { 1.0 / n as f32 };
                for c in 0..3 {
                    let d = x[i][c] - beta * s[c];
                    total += f64::from(d * d);
                }
            }
        }
        total
    }
}

/// Undo `shift` in place: the image afterwards shows frame 0's geometry.
#[cfg(test)]
pub fn undo(image: &mut Image, shift: Shift) {
    let (w, h) = (image.width, image.height);
    for plane in &mut image.channels {
        *plane = resample_window(plane, w, h, shift, 0, 0, w, h);
    }
}

/// Undo `shift` in place, and return how uncertain each resampled sample is: the squared
/// difference between the bicubic and the bilinear interpolation. A fractional shift has to
/// invent the samples between the camera's, and where the texture has detail near the pixel
/// pitch no interpolator knows them; the two disagree by about as much as either errs, so the
/// separation can take this for noise instead of for light that breaks the β model.
pub fn undo_with_uncertainty(image: &mut Image, shift: Shift) -> Image {
    let (w, h) = (image.width, image.height);
    let mut uncertainty = Image::zeros(w, h, image.channels.len());
    for (plane, out) in image.channels.iter_mut().zip(&mut uncertainty.channels) {
        let linear = resample_window_with(plane, w, h, shift, (0, 0, w, h), linear_weights);
        *plane = resample_window(plane, w, h, shift, 0, 0, w, h);
        for ((u, cubic), linear) in out.iter_mut().zip(plane.iter()).zip(linear) {
            *u = (cubic - linear) * (cubic - linear);
        }
    }
    uncertainty
}

/// The window `(x0, y0, cw, ch)` of `plane` with `shift` undone (bicubic, edges clamped).
#[allow(clippy::too_many_arguments)]
fn resample_window(
    plane: &[f32],
    w: usize,
    h: usize,
    shift: Shift,
    x0: usize,
    y0: usize,
    cw: usize,
    ch: usize,
) -> Vec<f32> {
    resample_window_with(plane, w, h, shift, (x0, y0, cw, ch), cubic_weights)
}

/// [`resample_window`] with the kernel `weights` (four taps around a fraction).
fn resample_window_with(
    plane: &[f32],
    w: usize,
    h: usize,
    shift: Shift,
    (x0, y0, cw, ch): (usize, usize, usize, usize),
    weights: fn(f32) -> [f32; 4],
) -> Vec<f32> {
    let sample =
        |x: isize, y: isize| plane[(y.clamp(0, h as isize - 1) as usize) * w + x.clamp(0, w as isize - 1) as usize];
    let (fx, fy) = (shift.dx.floor(), shift.dy.floor());
    let (wx, wy) = (weights(shift.dx - fx), weights(shift.dy - fy));
    let mut out = Vec::with_capacity(cw * ch);
    if wx == [0.0, 1.0, 0.0, 0.0] && wy == wx {
        // A whole-pixel shift: the kernel is the identity, the window a (clamped) copy.
        for y in y0..y0 + ch {
            out.extend((x0..x0 + cw).map(|x| sample(x as isize + fx as isize, y as isize + fy as isize)));
        }
        return out;
    }
    for y in y0..y0 + ch {
        for x in x0..x0 + cw {
            let (bx, by) = (x as isize + fx as isize - 1, y as isize + fy as isize - 1);
            let mut v = 0.0f32;
            for (j, wyj) in wy.iter().enumerate() {
                for (i, wxi) in wx.iter().enumerate() {
                    v += wyj * wxi * sample(bx + i as isize, by + j as isize);
                }
            }
            out.push(v);
        }
    }
    out
}

/// Move a frame's mask (bits per channel, [`crate::clip::clipped_channels`]) by `shift`
/// (nearest pixel) and grow it by one pixel, into frame 0's geometry.
pub fn undo_mask(mask: &[u8], w: usize, h: usize, shift: Shift) -> Vec<u8> {
    let mut out = vec![0u8; mask.len()];
    for y in 0..h as isize {
        for x in 0..w as isize {
            let (sx, sy) = ((x as f32 + shift.dx).round() as isize, (y as f32 + shift.dy).round() as isize);
            let mut bits = 0u8;
            for (dx, dy) in (-1..=1).flat_map(|dy| (-1..=1).map(move |dx| (dx, dy))) {
                let (u, v) = (sx + dx, sy + dy);
                if u >= 0 && v >= 0 && u < w as isize && v < h as isize {
                    bits |= mask[v as usize * w + u as usize];
                }
            }
            out[y as usize * w + x as usize] = bits;
        }
    }
    out
}

/// Bilinear weights, laid out like [`cubic_weights`].
fn linear_weights(t: f32) -> [f32; 4] {
    [0.0, 1.0 - t, t, 0.0]
}

/// Catmull–Rom weights of the four samples around a fraction `t` ∈ [0, 1).
fn cubic_weights(t: f32) -> [f32; 4] {
    let (t2, t3) = (t * t, t * t * t);
    [-0.5 * t3 + t2 - 0.5 * t, 1.5 * t3 - 2.5 * t2 + 1.0, -1.5 * t3 + 2.0 * t2 + 0.5 * t, 0.5 * t3 - 0.5 * t2]
}

/// Per-frame exposure (flicker) gains against frame 0, for a schedule with more frames than
/// fixtures (K > N; with K = N any gain is absorbed into the fixtures' images and cannot be told).
/// Frames that follow the schedule lie, per channel, in the column space of its design `E_c`; so
/// with `M_c = I − E_c·P_c` (the projector onto what no fixture explains), the true gains `g`
/// satisfy `Σ_k M_c[j][k] · (I_k / g_k − e_k·A) = 0` at every pixel: linear in `1/g_k`, solved by
/// least squares over well-lit samples with `g_0 = 1`. `emit(k, i)` is fixture `i`'s colour in
/// frame `k` in the working space and `exposure[k]` the frame's exposure.
pub fn flicker(
    schedule: &Schedule,
    emit: impl Fn(usize, usize) -> [f32; 3],
    exposure: &[f32],
    frames: &[Image],
    ambient: Option<&Image>,
) -> Vec<f32> {
    let (k, n) = (schedule.frames, schedule.fixtures);
    if k <= n || frames.len() != k {
        return vec![1.0; k];
    }
    let m = k - 1; // unknowns: h_f = 1/g_f for f = 1 … K−1 (h_0 = 1)
    let (mut normal, mut rhs) = (vec![vec![0.0f64; m]; m], vec![0.0f64; m]);
    let brightest = frames.iter().flat_map(|f| f.channels.iter().flatten()).fold(0.0f32, |a, v| a.max(*v));
    for c in 0..3 {
        // M = I − E P, with E[j][i] = exposure_j · emit(j, i)[c] and P = unmix (exposure folded in):
        // consistent frames satisfy M · diag(I) · h = 0 at every pixel. Summed over pixels, the
        // normal equations need only the frames' Gram matrix and the projector's MᵀM.
        let projector: Vec<Vec<f64>> = (0..k)
            .map(|j| {
                (0..k)
                    .map(|f| {
                        let ep: f64 = (0..n)
                            .map(|i| f64::from(exposure[j] * emit(j, i)[c]) * f64::from(schedule.unmix[c][i * k + f]))
                            .sum();
                        f64::from(u8::from(j == f)) - ep
                    })
                    .collect()
            })
            .collect();
        let mtm: Vec<Vec<f64>> =
            (0..k).map(|r| (0..k).map(|q| (0..k).map(|j| projector[j][r] * projector[j][q]).sum()).collect()).collect();
        // Mᵀα, α_j = Σ_f M[j][f] exposure_f: how the ambient frame enters each equation.
        let alpha: Vec<f64> = (0..k).map(|j| (0..k).map(|f| projector[j][f] * f64::from(exposure[f])).sum()).collect();
        let mta: Vec<f64> = (0..k).map(|r| (0..k).map(|j| projector[j][r] * alpha[j]).sum()).collect();
        let (gram, with_ambient) = frame_gram(frames, ambient, c, 0.02 * brightest);
        for r in 1..k {
            rhs[r - 1] += mta[r] * with_ambient[r] - mtm[r][0] * gram[r][0];
            for q in 1..k {
                normal[r - 1][q - 1] += mtm[r][q] * gram[r][q];
            }
        }
    }
    let h = solve_around_one(&normal, &rhs);
    if h.iter().all(|v| *v > 0.0 && v.is_finite()) {
        std::iter::once(1.0).chain(h.iter().map(|v| (1.0 / v) as f32)).collect()
    } else {
        vec![1.0; k]
    }
}

/// The frames' Gram matrix `Σ_p I_f(p) I_g(p)` in channel `c`, and `Σ_p I_f(p) A(p)` with the
/// ambient frame, over sampled pixels where every frame is above `floor`. The sample is thinned
/// as the frame count grows, so the cost stays linear in it.
fn frame_gram(frames: &[Image], ambient: Option<&Image>, c: usize, floor: f32) -> (Vec<Vec<f64>>, Vec<f64>) {
    let k = frames.len();
    let pixels = frames[0].pixel_count();
    let step = (pixels * k * k).div_ceil(FLICKER_BUDGET).max(3);
    let (mut gram, mut with_ambient) = (vec![vec![0.0f64; k]; k], vec![0.0f64; k]);
    let mut sample = vec![0.0f64; k];
    for p in (0..pixels).step_by(step) {
        if (0..k).any(|f| frames[f].channels[c][p] < floor) {
            continue;
        }
        for (s, frame) in sample.iter_mut().zip(frames) {
            *s = f64::from(frame.channels[c][p]);
        }
        let a = ambient.map_or(0.0, |a| f64::from(a.channels[c][p]));
        for (f, row) in gram.iter_mut().enumerate() {
            for (g, v) in row.iter_mut().enumerate() {
                *v += sample[f] * sample[g];
            }
            with_ambient[f] += sample[f] * a;
        }
    }
    (gram, with_ambient)
}

/// Sample-times-frame² work the flicker estimate spends per channel, at most.
const FLICKER_BUDGET: usize = 64 << 20;

/// `normal · h = rhs` solved for `h` around the prior `h = 1`: along directions the frames
/// cannot tell (a repeated schedule entry is consistent at any brightness), `h` stays 1.
fn solve_around_one(normal: &[Vec<f64>], rhs: &[f64]) -> Vec<f64> {
    let m = rhs.len();
    let (values, vectors) = crate::schedule::symmetric_eigen(normal);
    let largest = values.iter().fold(0.0f64, |a, v| a.max(*v));
    // The residual of the prior, r = rhs − normal · 1, projected on each identifiable direction.
    let residual: Vec<f64> = (0..m).map(|r| rhs[r] - normal[r].iter().sum::<f64>()).collect();
    let mut h = vec![1.0; m];
    for (e, &value) in values.iter().enumerate() {
        if value <= largest * 1e-9 || value <= 0.0 {
            continue;
        }
        let along: f64 = (0..m).map(|r| vectors[r][e] * residual[r]).sum::<f64>() / value;
        for (r, x) in h.iter_mut().enumerate() {
            *x += along * vectors[r][e];
        }
    }
    h
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::manifest::ResolvedManifest;
    use crate::scene::{compose, render, SceneSpec};

    #[test]
    fn a_flickering_frame_of_a_three_frame_schedule_is_measured() {
        let scene = render(&SceneSpec::two_fixtures(96, 64, 3));
        let (key, fill, white) = ([0.77, 0.11, 0.19], [0.07, 0.08, 0.23], [0.5, 0.5, 0.5]);
        let colours = [[key, fill], [fill, key], [white, white]];
        let frames_json: Vec<serde_json::Value> = colours
            .iter()
            .enumerate()
            .map(|(k, c)| serde_json::json!({"image": format!("{k}.exr"), "emit": {"key": c[0], "fill": c[1]}}))
            .collect();
        let text = serde_json::json!({"symlight": 1, "name": "f", "colorspace": "ACEScg", "fixtures": ["key", "fill"], "frames": frames_json});
        let manifest = ResolvedManifest::parse(&text.to_string(), "f.json".as_ref()).unwrap();
        let schedule = Schedule::compile(&manifest).unwrap();
        let flickers = [1.0f32, 1.06, 0.93];
        let frames: Vec<Image> =
            colours.iter().zip(flickers).map(|(c, g)| compose(&scene, c, false, 1.0).scaled(g)).collect();
        let gains = flicker(&schedule, |k, i| manifest.emit(k, i), &[1.0; 3], &frames, None);
        for (g, truth) in gains.iter().zip(flickers) {
            assert!((g / truth - 1.0).abs() < 0.005, "gains {gains:?}, flicker {flickers:?}");
        }
    }

    #[test]
    fn a_sub_pixel_shift_between_the_swapped_frames_is_found() {
        let scene = render(&SceneSpec::two_fixtures(128, 96, 3));
        let (key, fill) = ([0.77, 0.11, 0.19], [0.07, 0.08, 0.23]);
        let text = serde_json::json!({"symlight": 1, "name": "a", "colorspace": "ACEScg", "fixtures": ["key", "fill"],
            "frames": [{"image": "A.exr", "emit": {"key": key, "fill": fill}}, {"image": "B.exr", "emit": {"key": fill, "fill": key}}]});
        let schedule =
            Schedule::compile(&ResolvedManifest::parse(&text.to_string(), "a.json".as_ref()).unwrap()).unwrap();
        let a = compose(&scene, &[key, fill], false, 1.0);
        let b0 = compose(&scene, &[fill, key], false, 1.0);
        for shift in [Shift { dx: 1.5, dy: -0.75 }, Shift { dx: -2.25, dy: 0.5 }] {
            let mut b = b0.clone();
            undo(&mut b, Shift { dx: -shift.dx, dy: -shift.dy }); // B as a camera moved by `shift` sees it
            let found = estimate(&schedule, &[a.clone(), b], None)[1];
            assert!(
                (found.dx - shift.dx).abs() <= 0.13 && (found.dy - shift.dy).abs() <= 0.13,
                "found {found:?} for {shift:?}"
            );
        }
        assert!(!estimate(&schedule, &[a, b0], None)[1].matters(), "no shift where there is none");
    }

    /// Interpolation averages noise away, so on a locked-off camera a sub-pixel shift lowers the
    /// noise part of the residual: the search alone took half a pixel on such a capture. The
    /// whole-pixel detector sees through it, and still lets real sub-pixel shifts through.
    #[test]
    fn noise_does_not_fake_a_shift_and_a_third_of_a_pixel_is_still_found() {
        let scene = render(&SceneSpec::two_fixtures(640, 400, 9));
        let (key, fill) = ([0.77, 0.11, 0.19], [0.07, 0.08, 0.23]);
        let text = serde_json::json!({"symlight": 1, "name": "a", "colorspace": "ACEScg", "fixtures": ["key", "fill"],
            "frames": [{"image": "A.exr", "emit": {"key": key, "fill": fill}}, {"image": "B.exr", "emit": {"key": fill, "fill": key}}]});
        let schedule =
            Schedule::compile(&ResolvedManifest::parse(&text.to_string(), "a.json".as_ref()).unwrap()).unwrap();
        let noisy = |mut image: Image, seed| {
            crate::scene::add_sensor_noise(&mut image, 0.002, 0.001, seed);
            image
        };
        let a = compose(&scene, &[key, fill], false, 1.0);
        let b = compose(&scene, &[fill, key], false, 1.0);
        for seed in 0..4 {
            let found = estimate(&schedule, &[noisy(a.clone(), 2 * seed), noisy(b.clone(), 2 * seed + 1)], None)[1];
            assert!(!found.matters(), "seed {seed}: a locked-off noisy pair was given a shift {found:?}");
        }
        let shift = Shift { dx: 0.375, dy: -0.25 };
        let mut moved = b.clone();
        undo(&mut moved, Shift { dx: -shift.dx, dy: -shift.dy });
        let found = estimate(&schedule, &[noisy(a, 100), noisy(moved, 101)], None)[1];
        assert!(
            (found.dx - shift.dx).abs() <= 0.13 && (found.dy - shift.dy).abs() <= 0.13,
            "found {found:?} for {shift:?}"
        );
    }
}
