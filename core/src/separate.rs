//! Per-channel separation and the noise-aware estimate of each fixture's own image.
//!
//! The β model (one `S`, shares β shared by the three channels) is exact only while each
//! fixture's light has the same spectral shape at a pixel; a white specular highlight on a
//! coloured surface, inter-reflections, or a capture solved outside the space it was lit in break
//! it. Where the schedule tells the fixtures apart in a channel ([`Schedule::separable`]), the
//! unmixed `X_i(c) = Σ_k P_c[i][k] I_k(c)` is each fixture's own light, exactly, whatever the
//! model: that is per-channel separation. But `P_c` amplifies sensor noise, by a lot when two
//! fixtures' colours are close in a channel.
//!
//! The estimate combines the two by the noise model (`var I = read² + shot·I`, from the manifest
//! or estimated from the frames): with the separated deviation from the β model
//! `d = X_sep − β·S` and its standard deviation `σ_d` (propagated through `P_c`), it keeps
//! `X = β·S + soft(d̄, 3σ_d̄) + soft(d − d̄, 3σ_d)`: the deviation only where it stands out of the
//! noise, shrunk by the threshold, in two parts: `d̄`, its mean over the window of
//! [`crate::denoise`] (a highlight spans pixels, the noise does not, so `d̄` shows what one
//! pixel's noise hides), and the rest at the pixel. Noise-free, `X` is the exact separation;
//! where noise dominates it is the β model (the paper's formula for the swap). Deviations are
//! kept summing to zero over fixtures, so `Σ_i X_i` stays `S`, and each `X_i` non-negative.
//!
//! A stage: it reads pixels through [`crate::unmix`], and takes the noise model from the
//! manifest or [`crate::noise_estimate`].

use rayon::prelude::*;

use crate::denoise::{window_counts, window_means};
use crate::image::{chunk_planes_mut, Image};
use crate::noise::NoiseModel;
use crate::noise_estimate::estimate_noise;
use crate::schedule::Schedule;
use crate::unmix::{planes, FrameNoise, View};

/// Pixels per work item.
const CHUNK: usize = 4096;

/// Deviations smaller than this many standard deviations are taken for noise.
const THRESHOLD: f32 = 3.0;

/// The estimate of each fixture's image.
#[derive(Debug, Clone, PartialEq)]
pub struct Separation {
    /// Per fixture `i` and channel `c`, plane `3i + c`: the fixture's light under unit white.
    pub lights: Image,
    /// Per pixel, the predicted standard deviation of β (the largest over fixtures) under the
    /// noise model; 1 where no light reaches.
    pub beta_sigma: Image,
    /// The noise model used.
    pub noise: NoiseModel,
    /// The largest kept deviation from the β model, relative to the largest `S`: 0 means the
    /// separated lights add nothing to β and `S`.
    pub deviation: f32,
    /// Pixels without a usable measurement (clipped, or no light above the noise), from
    /// [`crate::pipeline::estimate`]; empty from [`separate`].
    pub unusable: Vec<bool>,
}

/// Separate the fixtures of solved frames (`frames` in schedule order, RGB, with `beta` and
/// `reflectance` from [`crate::solve::solve`]); `noise` from the manifest, or estimated.
pub fn separate(
    schedule: &Schedule,
    frames: &[Image],
    ambient: Option<&Image>,
    beta: &Image,
    reflectance: &Image,
    noise: Option<NoiseModel>,
) -> Separation {
    let noise = noise.unwrap_or_else(|| estimate_noise(schedule, frames, ambient, beta, reflectance));
    let (scale, resampling) = (vec![1.0; frames.len()], vec![None; frames.len()]);
    separate_scaled(
        schedule,
        frames,
        ambient,
        &FrameNoise::as_captured(&scale, &resampling),
        beta,
        reflectance,
        noise,
        None,
    )
}

/// [`separate`] with each frame's noise as `frame_noise` says, the `unusable` pixels left out
/// of the windows.
#[allow(clippy::too_many_arguments)]
pub(crate) fn separate_scaled(
    schedule: &Schedule,
    frames: &[Image],
    ambient: Option<&Image>,
    frame_noise: &FrameNoise,
    beta: &Image,
    reflectance: &Image,
    noise: NoiseModel,
    unusable: Option<&[bool]>,
) -> Separation {
    let (width, height) = (reflectance.width, reflectance.height);
    let n = schedule.fixtures;
    let inputs = planes(frames);
    let ambient_planes = ambient.map(|a| planes(std::slice::from_ref(a)));
    let view =
        View { schedule, frames: &inputs, ambient: ambient_planes.as_deref(), noise: *frame_noise, beta, reflectance };
    let coherent = (noise.read > 0.0 || noise.shot > 0.0).then(|| coherent_deviations(&view, &noise, unusable));
    let mut lights = Image::zeros(width, height, 3 * n);
    let mut beta_sigma = Image::zeros(width, height, 1);
    let pixels = width * height;
    let deviation = {
        let light_chunks = chunk_planes_mut(lights.channels.iter_mut(), CHUNK);
        let beta_sigma_chunks = beta_sigma.channels[0].chunks_mut(CHUNK);
        light_chunks
            .into_par_iter()
            .zip(beta_sigma_chunks.collect::<Vec<_>>())
            .enumerate()
            .map(|(j, (mut out, conf))| {
                let start = j * CHUNK;
                let mut largest = 0.0f32;
                for (q, p) in (start..(start + CHUNK).min(pixels)).enumerate() {
                    largest =
                        largest.max(estimate_pixel(&view, coherent.as_ref(), p, &noise, &mut out, q, &mut conf[q]));
                }
                largest
            })
            .reduce(|| 0.0, f32::max)
    };
    let brightest = reflectance.channels.iter().flatten().fold(0.0f32, |m, v| m.max(v.abs()));
    Separation {
        lights,
        beta_sigma,
        noise,
        deviation: if brightest > 0.0 { deviation / brightest } else { 0.0 },
        unusable: Vec::new(),
    }
}

/// Per fixture `i` and separable channel `c` (plane `3i + c`): the deviation `d` from the β
/// model, its variance under the noise model, and the window means of both (the mean's
/// variance: the mean variance over the window's count).
struct Coherent {
    deviation: Image,
    variance: Image,
    mean: Image,
    mean_variance: Image,
}

/// `v` shrunk towards 0 by `tau` (soft thresholding).
fn soft(v: f32, tau: f32) -> f32 {
    v.signum() * (v.abs() - tau).max(0.0)
}

/// that a single pixel's noise hides (in the channels the schedule separates poorly).
/// Returns the window means of `d` and their variances, planes `3i + c`.
fn coherent_deviations(view: &View, noise: &NoiseModel, unusable: Option<&[bool]>) -> Coherent {
    let (width, height, n) = (view.reflectance.width, view.reflectance.height, view.schedule.fixtures);
    let mut deviation = Image::zeros(width, height, 3 * n);
    let mut variance = Image::zeros(width, height, 3 * n);
    for i in 0..n {
        for c in (0..3).filter(|&c| view.schedule.separable[c]) {
            let (d, v) = (&mut deviation.channels[3 * i + c], &mut variance.channels[3 * i + c]);
            d.par_iter_mut().zip(v.par_iter_mut()).enumerate().for_each(|(p, (d, v))| {
                *d = view.separated(p, c, i) - view.beta.channels[i][p] * view.reflectance.channels[c][p];
                *v = view.variance(p, c, i, noise);
            });
        }
    }
    let mean = window_means(&deviation, unusable);
    let mut mean_variance = window_means(&variance, unusable);
    let counts = window_counts(width, height, unusable);
    for plane in &mut mean_variance.channels {
        plane.par_iter_mut().zip(&counts).for_each(|(v, count)| *v /= count.max(1.0));
    }
    Coherent { deviation, variance, mean, mean_variance }
}

/// Estimate pixel `p` into `out[3i + c][q]` and its β deviation into `beta_sigma`; returns
/// the largest kept deviation.
#[allow(clippy::too_many_arguments)]
fn estimate_pixel(
    view: &View,
    coherent: Option<&Coherent>,
    p: usize,
    noise: &NoiseModel,
    out: &mut [&mut [f32]],
    q: usize,
    beta_sigma: &mut f32,
) -> f32 {
    let n = view.schedule.fixtures;
    let mut largest = 0.0f32;
    let mut beta_variance = [0.0f32; 16];
    let weight = view.schedule.weight;
    let s: [f32; 3] = std::array::from_fn(|c| view.reflectance.channels[c][p]);
    let den: f32 = (0..3).map(|c| weight[c] * s[c] * s[c]).sum();
    for c in 0..3 {
        let mut kept = [0.0f32; 16];
        let mut sum = 0.0f32;
        for i in 0..n {
            let model = view.beta.channels[i][p] * s[c];
            out[3 * i + c][q] = model;
            let cached = coherent.filter(|_| view.schedule.separable[c]);
            let variance = match cached {
                Some(coherent) => coherent.variance.channels[3 * i + c][p],
                None => view.variance(p, c, i, noise),
            };
            if i < 16 && den > 0.0 {
                let w = weight[c] * s[c] / den;
                beta_variance[i] += w * w * variance;
            }
            if !view.schedule.separable[c] || i >= 16 {
                continue;
            }
            // The coherent part (the window mean) against its own noise, and the rest
            // against the pixel's: noise-free the two add up to `d`.
            let (d, coherent, coherent_variance) = match cached {
                Some(coherent) => {
                    let plane = 3 * i + c;
                    (
                        coherent.deviation.channels[plane][p],
                        coherent.mean.channels[plane][p],
                        coherent.mean_variance.channels[plane][p],
                    )
                }
                None => (view.separated(p, c, i) - model, 0.0, 0.0),
            };
            kept[i] =
                soft(coherent, THRESHOLD * coherent_variance.sqrt()) + soft(d - coherent, THRESHOLD * variance.sqrt());
            sum += kept[i];
        }
        if !view.schedule.separable[c] {
            continue;
        }
        // Keep Σ_i X_i = S: the kept deviations sum to zero over fixtures; each light stays ≥ 0
        // (rescaled to S where that moved it).
        let mean = sum / n as f32;
        let mut total = 0.0f32;
        for i in 0..n.min(16) {
            let x = (out[3 * i + c][q] + kept[i] - mean).max(0.0);
            largest = largest.max((kept[i] - mean).abs());
            out[3 * i + c][q] = x;
            total += x;
        }
        if total > 0.0 && s[c] > 0.0 {
            let scale = s[c] / total;
            for i in 0..n.min(16) {
                out[3 * i + c][q] *= scale;
            }
        }
    }
    *beta_sigma = if den > 0.0 { beta_variance[..n.min(16)].iter().fold(0.0f32, |m, v| m.max(*v)).sqrt() } else { 1.0 };
    largest
}
