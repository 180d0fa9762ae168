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
//! [`estimate`] runs the whole noise-aware estimate: the noise model, then `S` filtered by it
//! ([`crate::denoise`]), then the separation around the filtered β model.
//!
//! Without a noise model in the manifest, it is estimated from the frames themselves: where
//! the β model holds (most of a set) `d` is pure noise. It is measured on `d`'s second difference
//! along a row (deviations that span pixels, like highlights, barely show there; white noise
//! does), at sampled lit, unclipped pixels of each separable channel, against the responses of
//! the same to two known noises added to the same pixels and re-solved (a read-like one of fixed
//! variance and a shot-like one of variance ∝ I): so no model of how the β fit absorbs noise is
//! needed. Over bands of brightness, `median |d|² = read² · R + shot · H` (R, H the probes'
//! responses) is fitted by least squares; where the signal-dependent part explains less than a
//! fifth of the variance the model is read noise alone, `median |d| / median |Δd_read|` over all
//! samples. The medians ignore the minority of pixels that break the model. (Where the β model
//! fails almost everywhere, the estimate is high and the estimate leans to the β model: safe,
//! not exact. A manifest `noise` gives exactness there.)

use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use crate::schedule::Schedule;
use crate::Image;

/// Pixels per work item.
const CHUNK: usize = 4096;

/// Deviations smaller than this many standard deviations are taken for noise.
const THRESHOLD: f32 = 3.0;

/// Every `SAMPLE`-th pixel feeds the noise estimate.
const SAMPLE: usize = 7;

/// A sensor noise model, in the units of the frames as stored: `var(I) = read² + shot · max(I, 0)`.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct NoiseModel {
    /// Read (signal-independent) noise standard deviation.
    pub read: f32,
    /// Shot-noise gain: variance per unit of signal.
    #[serde(default)]
    pub shot: f32,
}

/// The estimate of each fixture's image.
#[derive(Debug, Clone, PartialEq)]
pub struct Separation {
    /// Per fixture `i` and channel `c`, plane `3i + c`: the fixture's light under unit white.
    pub lights: Image,
    /// Per pixel, the predicted standard deviation of β (the largest over fixtures) under the
    /// noise model; 1 where no light reaches.
    pub confidence: Image,
    /// The noise model used.
    pub noise: NoiseModel,
    /// The largest kept deviation from the β model, relative to the largest `S`: 0 means the
    /// separated lights add nothing to β and `S`.
    pub deviation: f32,
    /// Pixels without a usable measurement (clipped, or no light above the noise), from
    /// [`estimate`]; empty from [`separate`].
    pub unusable: Vec<bool>,
}

/// How [`estimate`] works.
#[derive(Debug, Clone, Default)]
pub struct EstimateOptions {
    /// The sensor's noise (the manifest's); `None`: measured from the frames.
    pub noise: Option<NoiseModel>,
    /// Filter `S` by the noise model ([`crate::denoise`]).
    pub filter_reflectance: bool,
    /// Per frame, how its noise variance compares to the sensor's (1 as captured; less after
    /// alignment resampled it, `1/g²` after a flicker gain `g` was taken off); empty: all 1.
    pub frame_variance: Vec<f32>,
    /// Pixels clipped in some frame ([`crate::clip`]).
    pub clipped: Option<Vec<bool>>,
    /// Per frame, the variance its alignment's resampling may have added, per pixel and channel
    /// ([`crate::align::undo_with_uncertainty`]); `None` (or missing) for a frame not resampled.
    pub resampling: Vec<Option<Image>>,
}

/// The noise-aware estimate of a solved capture, in order: the noise model (given, or measured
/// from the frames on the β model's residual, before anything is filtered), then `S` filtered by
/// it in place (see [`crate::denoise`]), then each fixture's light separated around the
/// filtered β model.
pub fn estimate(
    schedule: &Schedule,
    frames: &[Image],
    ambient: Option<&Image>,
    beta: &Image,
    reflectance: &mut Image,
    options: &EstimateOptions,
) -> Separation {
    let scale = frame_variance(&options.frame_variance, frames.len());
    let resampling: Vec<Option<&Image>> =
        (0..frames.len()).map(|k| options.resampling.get(k).and_then(Option::as_ref)).collect();
    let frame_noise = FrameNoise { scale: &scale, resampling: &resampling };
    let (noise, variance) = {
        let (inputs, dark) = (planes(frames), ambient.map(|a| planes(std::slice::from_ref(a))));
        let view = View {
            schedule,
            frames: &inputs,
            dark: dark.as_deref(),
            noise: frame_noise,
            beta,
            reflectance,
            coherent: None,
        };
        let noise = options.noise.unwrap_or_else(|| view.estimate_noise(options.clipped.as_deref()));
        (noise, options.filter_reflectance.then(|| reflectance_variance(&view, &noise)))
    };
    // Pixels without a usable measurement: clipped in some frame, or no light above the noise.
    let dark = crate::clip::too_dark(reflectance, 3.0 * noise.read);
    let unusable: Vec<bool> = match &options.clipped {
        Some(clipped) => clipped.iter().zip(&dark).map(|(c, d)| *c || *d).collect(),
        None => dark,
    };
    if let Some(variance) = variance {
        crate::denoise::wiener_rgb(reflectance, &variance, Some(&unusable));
    }
    let mut separation =
        separate_scaled(schedule, frames, ambient, &frame_noise, beta, reflectance, noise, Some(&unusable));
    separation.unusable = unusable;
    separation
}

/// The frames' noise, read and shot, measured on the β model's residual (see the module docs).
pub fn estimate_noise(
    schedule: &Schedule,
    frames: &[Image],
    ambient: Option<&Image>,
    beta: &Image,
    reflectance: &Image,
) -> NoiseModel {
    let inputs = planes(frames);
    let dark = ambient.map(|a| planes(std::slice::from_ref(a)));
    let scale = vec![1.0; frames.len()];
    let resampling = vec![None; frames.len()];
    let noise = FrameNoise { scale: &scale, resampling: &resampling };
    View { schedule, frames: &inputs, dark: dark.as_deref(), noise, beta, reflectance, coherent: None }
        .estimate_noise(None)
}

/// Per pixel and channel, the variance of `S(c) = Σ_i X_sep,i(c)` under `noise` as `view` sees
/// the frames: their variances through the schedule's unmixing, summed over fixtures.
fn reflectance_variance(view: &View, noise: &NoiseModel) -> Image {
    let (schedule, width, height) = (view.schedule, view.reflectance.width, view.reflectance.height);
    let (n, k) = (schedule.fixtures, schedule.frames);
    let mut variance = Image::zeros(width, height, 3);
    for (c, plane) in variance.channels.iter_mut().enumerate() {
        let weights: Vec<f32> = (0..k).map(|f| (0..n).map(|i| schedule.unmix[c][i * k + f]).sum()).collect();
        let dark_weight: f32 = schedule.ambient[c][..n].iter().sum();
        plane.par_chunks_mut(CHUNK).enumerate().for_each(|(j, chunk)| {
            for (q, v) in chunk.iter_mut().enumerate() {
                *v = view.variance_through(j * CHUNK + q, c, &weights, dark_weight, noise);
            }
        });
    }
    variance
}

/// The per-frame variance scales, defaulted to 1.
fn frame_variance(given: &[f32], frames: usize) -> Vec<f32> {
    (0..frames).map(|k| given.get(k).copied().unwrap_or(1.0)).collect()
}

/// The planes of some RGB images, frame-major (`k * 3 + c`).
fn planes(images: &[Image]) -> Vec<&[f32]> {
    images.iter().flat_map(|f| f.channels.iter().map(Vec::as_slice)).collect()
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
        &FrameNoise { scale: &scale, resampling: &resampling },
        beta,
        reflectance,
        noise,
        None,
    )
}

/// How each frame's noise differs from the sensor's.
#[derive(Clone, Copy)]
struct FrameNoise<'a> {
    /// Per frame, its noise variance against the sensor's.
    scale: &'a [f32],
    /// Per frame, the variance its resampling added (per pixel and channel), if resampled.
    resampling: &'a [Option<&'a Image>],
}

/// [`separate`] with each frame's noise as `frame_noise` says, the `unusable` pixels left out
/// of the windows.
#[allow(clippy::too_many_arguments)]
fn separate_scaled(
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
    let dark = ambient.map(|a| planes(std::slice::from_ref(a)));
    let mut view = View {
        schedule,
        frames: &inputs,
        dark: dark.as_deref(),
        noise: *frame_noise,
        beta,
        reflectance,
        coherent: None,
    };
    let coherent = (noise.read > 0.0 || noise.shot > 0.0).then(|| view.coherent_deviations(&noise, unusable));
    view.coherent = coherent.as_ref();
    let mut lights = Image::zeros(width, height, 3 * n);
    let mut confidence = Image::zeros(width, height, 1);
    let pixels = width * height;
    let deviation = {
        let light_chunks = crate::image::chunk_planes_mut(lights.channels.iter_mut(), CHUNK);
        let confidence_chunks = confidence.channels[0].chunks_mut(CHUNK);
        light_chunks
            .into_par_iter()
            .zip(confidence_chunks.collect::<Vec<_>>())
            .enumerate()
            .map(|(j, (mut out, conf))| {
                let start = j * CHUNK;
                let mut largest = 0.0f32;
                for (q, p) in (start..(start + CHUNK).min(pixels)).enumerate() {
                    largest = largest.max(view.pixel(p, &noise, &mut out, q, &mut conf[q]));
                }
                largest
            })
            .reduce(|| 0.0, f32::max)
    };
    let brightest = reflectance.channels.iter().flatten().fold(0.0f32, |m, v| m.max(v.abs()));
    Separation {
        lights,
        confidence,
        noise,
        deviation: if brightest > 0.0 { deviation / brightest } else { 0.0 },
        unusable: Vec::new(),
    }
}

/// Relight from separated lights: `out(c) = g₀ · (Σ_i gain_i · colour_i(c) · X_i(c) + A(c))`.
pub fn relight_lights(
    lights: &Image,
    per_fixture: &[Vec<f32>; 3],
    ambient_gain: f32,
    ambient: Option<&Image>,
) -> Image {
    let (width, height) = (lights.width, lights.height);
    let mut out = Image::zeros(width, height, 3);
    for (c, plane) in out.channels.iter_mut().enumerate() {
        let k = &per_fixture[c];
        plane.par_chunks_mut(CHUNK).enumerate().for_each(|(j, chunk)| {
            let start = j * CHUNK;
            for (i, coefficient) in k.iter().enumerate() {
                let light = &lights.channels[3 * i + c][start..start + chunk.len()];
                for (o, x) in chunk.iter_mut().zip(light) {
                    *o += coefficient * x;
                }
            }
            if let Some(ambient) = ambient {
                for (o, a) in chunk.iter_mut().zip(&ambient.channels[c][start..]) {
                    *o += ambient_gain * a;
                }
            }
        });
    }
    out
}

/// Brightness bands the shot noise is measured in, and the fewest samples a band needs.
const BANDS: usize = 8;
const MIN_BAND: usize = 64;

/// `median |d|²`, `median |Δd_read|²` and `median |Δd_shot|²` of some `[level, |d|, |Δd_read|,
/// |Δd_shot|]` points (for Gaussian noise, each a fixed multiple of that variance).
fn medians(points: &[[f32; 4]]) -> Option<[f64; 3]> {
    let of = |k: usize| {
        let mut values: Vec<f32> = points.iter().map(|p| p[k]).collect();
        median(&mut values).map(|m| f64::from(m) * f64::from(m))
    };
    Some([of(1)?, of(2)?, of(3)?])
}

/// `D = read² · R + shot · H` fitted to measured bands `[D, R, H]` (the deviation's variance, and
/// the variances a unit read and a unit shot noise give it) by least squares on relative
/// errors; `None` if there are too few bands or the fit finds no significant signal-dependent
/// part (then the read noise alone, measured over all pixels, is the better estimate).
fn fit_sensor_noise(bands: &[[f64; 3]]) -> Option<NoiseModel> {
    let bands: Vec<[f64; 3]> = bands.iter().copied().filter(|b| b[0] > 0.0 && b[1] > 0.0 && b[2] > 0.0).collect();
    if bands.len() < 3 {
        return None;
    }
    // Weighted normal equations, weight 1/D².
    let (mut rr, mut rh, mut hh, mut rd, mut hd) = (0.0, 0.0, 0.0, 0.0, 0.0);
    for [d, r, h] in &bands {
        let w = 1.0 / (d * d);
        rr += w * r * r;
        rh += w * r * h;
        hh += w * h * h;
        rd += w * r * d;
        hd += w * h * d;
    }
    let det = rr * hh - rh * rh;
    let (mut read2, mut shot) =
        if det > 0.0 { ((rd * hh - hd * rh) / det, (hd * rr - rd * rh) / det) } else { (rd / rr, 0.0) };
    if read2 < 0.0 {
        (read2, shot) = (0.0, hd / hh);
    }
    if shot <= 0.0 {
        return None;
    }
    // Significant: over the bands, the shot part explains at least a fifth of the variance.
    let share: f64 = bands.iter().map(|[d, _, h]| shot * h / d).sum::<f64>() / bands.len() as f64;
    (share >= 0.2).then(|| NoiseModel { read: read2.sqrt() as f32, shot: shot as f32 })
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

/// Sampled frames with a probe noise added, and their β-model solve.
struct Perturbed {
    frames: Vec<Vec<f32>>,
    dark: Option<Vec<Vec<f32>>>,
    beta: Image,
    reflectance: Image,
}

impl Perturbed {
    /// The planes, as a [`View`] takes them.
    fn planes(&self) -> (Vec<&[f32]>, Option<Vec<&[f32]>>) {
        let frames = self.frames.iter().map(Vec::as_slice).collect();
        (frames, self.dark.as_ref().map(|d| d.iter().map(Vec::as_slice).collect()))
    }
}

/// `v` shrunk towards 0 by `tau` (soft thresholding).
fn soft(v: f32, tau: f32) -> f32 {
    v.signum() * (v.abs() - tau).max(0.0)
}

/// The median of some values (reordering them), if any.
fn median(values: &mut [f32]) -> Option<f32> {
    if values.is_empty() {
        return None;
    }
    let middle = values.len() / 2;
    let (_, m, _) = values.select_nth_unstable_by(middle, f32::total_cmp);
    Some(*m)
}

/// The frames, dark frame and β-model solution, seen one pixel at a time.
struct View<'a> {
    schedule: &'a Schedule,
    frames: &'a [&'a [f32]],
    dark: Option<&'a [&'a [f32]]>,
    /// How each frame's noise differs from the sensor's.
    noise: FrameNoise<'a>,
    beta: &'a Image,
    reflectance: &'a Image,
    /// Per fixture and channel (plane `3i + c`), the window mean of the deviation `d` and that
    /// mean's variance (see [`View::coherent_deviations`]); `None` noise-free.
    coherent: Option<&'a Coherent>,
}

impl View<'_> {
    /// `X_sep,i(c)` at pixel `p` (ambient taken off).
    fn separated(&self, p: usize, c: usize, i: usize) -> f32 {
        self.schedule.unmix_pixel(c, i, |f| self.frames[f * 3 + c][p], self.dark.map(|dark| dark[c][p]))
    }

    /// The variance of `X_sep,i(c)` at pixel `p` under `noise`.
    fn variance(&self, p: usize, c: usize, i: usize, noise: &NoiseModel) -> f32 {
        let k = self.schedule.frames;
        let unmix = &self.schedule.unmix[c][i * k..(i + 1) * k];
        self.variance_through(p, c, unmix, self.schedule.ambient[c][i], noise)
    }

    /// The variance at pixel `p` of `Σ_k weights[k] · I_k(c) − dark_weight · A(c)` under `noise`
    /// (each frame's scaled, plus what its resampling added).
    fn variance_through(&self, p: usize, c: usize, weights: &[f32], dark_weight: f32, noise: &NoiseModel) -> f32 {
        let read = noise.read * noise.read;
        let mut v: f32 = weights
            .iter()
            .enumerate()
            .map(|(f, u)| {
                let resampling = self.noise.resampling[f].map_or(0.0, |r| r.channels[c][p]);
                u * u * (self.noise.scale[f] * (read + noise.shot * self.frames[f * 3 + c][p].max(0.0)) + resampling)
            })
            .sum();
        if let Some(dark) = self.dark {
            v += dark_weight * dark_weight * (read + noise.shot * dark[c][p].max(0.0));
        }
        v
    }

    /// The read and shot noise that explain the deviations from the β model (see the module
    /// docs), the pixels in `exclude` (clipped) left out. How much of the frames' noise shows in
    /// `d` depends on the schedule, β and S (the β fit absorbs part of it), so it is calibrated
    /// on the same pixels: known noises are added to the sampled frames, the sample re-solved,
    /// and `median |d|²` is fitted by the probes' `median |Δd|²`.
    fn estimate_noise(&self, exclude: Option<&[bool]>) -> NoiseModel {
        let (schedule, pixels) = (self.schedule, self.reflectance.pixel_count());
        let lit = self.lit_floor();
        // Samples come in rows of three (p − 1, p, p + 1): the noise is measured on the deviation's
        // second difference `d(p) − (d(p − 1) + d(p + 1)) / 2`, which a highlight or any other
        // deviation that spans pixels barely shows, and white noise passes (the same for the
        // probes, so the ratios still measure the frames' noise). Clipped pixels are left out.
        let width = self.reflectance.width;
        let usable = |p: usize| exclude.is_none_or(|e| !e[p]) && (0..3).any(|c| self.reflectance.channels[c][p] > lit);
        let samples: Vec<usize> = (0..pixels)
            .step_by(SAMPLE)
            .filter(|&p| width >= 3 && (1..width - 1).contains(&(p % width)) && (p - 1..=p + 1).all(usable))
            .flat_map(|p| [p - 1, p, p + 1])
            .collect();
        if samples.is_empty() {
            return NoiseModel::default();
        }
        // Two probes of known noise, each added to the sampled frames and the samples re-solved:
        // a read-like one (standard deviation `probe`, a thousandth of the brightest S: small
        // against the light, large against rounding) and a shot-like one (variance `q · I`).
        // Each frame's probes are scaled like its noise, so the ratios measure the sensor's.
        let probe = lit.max(f32::MIN_POSITIVE);
        let mean_level = {
            let sum: f64 = samples
                .iter()
                .map(|&p| (0..self.frames.len()).map(|j| f64::from(self.frames[j][p].max(0.0))).sum::<f64>())
                .sum();
            (sum / (samples.len() * self.frames.len()) as f64).max(f64::from(f32::MIN_POSITIVE)) as f32
        };
        let q = probe * probe / mean_level;
        let read_probe = self.perturbed(&samples, 0x5eed_0001, &|_| probe * probe);
        let shot_probe = self.perturbed(&samples, 0x5eed_0002, &|value| q * value.max(0.0));
        // The probes measure the sensor's noise alone: the resampling's share is not in them.
        let no_resampling = vec![None; self.noise.scale.len()];
        let noise = FrameNoise { scale: self.noise.scale, resampling: &no_resampling };
        let ((read_frames, read_dark), (shot_frames, shot_dark)) = (read_probe.planes(), shot_probe.planes());
        let read_view = View {
            schedule,
            frames: &read_frames,
            dark: read_dark.as_deref(),
            noise,
            coherent: None,
            beta: &read_probe.beta,
            reflectance: &read_probe.reflectance,
        };
        let shot_view = View {
            frames: &shot_frames,
            dark: shot_dark.as_deref(),
            beta: &shot_probe.beta,
            reflectance: &shot_probe.reflectance,
            ..read_view
        };
        // Per separable channel and fixture, over all samples and over bands of brightness:
        // `median |d|²` against the same of each probe's response.
        let m = samples.len();
        let mut overall = Vec::new();
        let mut bands: Vec<[f64; 3]> = Vec::new();
        for c in (0..3).filter(|&c| schedule.separable[c]) {
            for i in 0..schedule.fixtures {
                let deviation = |view: &View, j: usize, p: usize| {
                    view.separated(p, c, i) - view.beta.channels[i][j] * view.reflectance.channels[c][j]
                };
                let second_difference = |f: &dyn Fn(usize) -> f32, j: usize| f(j + 1) - 0.5 * (f(j) + f(j + 2));
                let mut points: Vec<[f32; 4]> = Vec::with_capacity(m / 3);
                for j in (0..m).step_by(3) {
                    let p = samples[j + 1];
                    if self.reflectance.channels[c][p] <= lit {
                        continue;
                    }
                    let d = second_difference(&|j| deviation(self, samples[j], samples[j]), j);
                    let r = second_difference(&|j| deviation(&read_view, j, j), j);
                    let h = second_difference(&|j| deviation(&shot_view, j, j), j);
                    let level = (0..schedule.frames).map(|f| self.frames[f * 3 + c][p]).sum::<f32>();
                    points.push([level, d.abs(), (r - d).abs(), (h - d).abs()]);
                }
                if let Some([d, r, _]) = medians(&points) {
                    if r > 0.0 {
                        overall.push((d / r).sqrt() as f32 * probe);
                    }
                }
                points.sort_by(|a, b| a[0].total_cmp(&b[0]));
                if points.len() >= BANDS * MIN_BAND {
                    for band in points.chunks(points.len() / BANDS).filter(|band| band.len() >= MIN_BAND) {
                        if let Some([d, r, h]) = medians(band) {
                            bands.push([d, r / f64::from(probe * probe), h / f64::from(q)]);
                        }
                    }
                }
            }
        }
        let read = median(&mut overall).unwrap_or(0.0);
        fit_sensor_noise(&bands).unwrap_or(NoiseModel { read, shot: 0.0 })
    }

    /// The sampled frames with Gaussian noise of variance `variance(value)` added (times each
    /// frame's scale), re-solved by the β model.
    fn perturbed(&self, samples: &[usize], seed: u64, variance: &dyn Fn(f32) -> f32) -> Perturbed {
        let mut rng = crate::scene::Rng(seed);
        let mut jitter = |planes: &[&[f32]], scale: &dyn Fn(usize) -> f32| -> Vec<Vec<f32>> {
            let planes = planes.iter().enumerate();
            planes
                .map(|(j, plane)| {
                    let scale = scale(j / 3);
                    samples.iter().map(|&p| plane[p] + (scale * variance(plane[p])).sqrt() * rng.gaussian()).collect()
                })
                .collect()
        };
        let frames = jitter(self.frames, &|k| self.noise.scale[k]);
        let dark = self.dark.map(|d| jitter(d, &|_| 1.0));
        let (n, m) = (self.schedule.fixtures, samples.len());
        let (mut beta, mut reflectance) = (vec![vec![0.0f32; m]; n], vec![vec![0.0f32; m]; 3]);
        {
            let frame_refs: Vec<&[f32]> = frames.iter().map(Vec::as_slice).collect();
            let dark_refs: Option<Vec<&[f32]>> = dark.as_ref().map(|d| d.iter().map(Vec::as_slice).collect());
            let mut beta: Vec<&mut [f32]> = beta.iter_mut().map(Vec::as_mut_slice).collect();
            let mut reflectance: Vec<&mut [f32]> = reflectance.iter_mut().map(Vec::as_mut_slice).collect();
            let dark = dark_refs.as_deref();
            crate::solve::solve_span(self.schedule, &frame_refs, dark, &mut beta, &mut reflectance, &mut Vec::new());
        }
        Perturbed {
            frames,
            dark,
            beta: Image { width: m, height: 1, channels: beta },
            reflectance: Image { width: m, height: 1, channels: reflectance },
        }
    }

    /// `S` below this (a thousandth of the brightest) counts as unlit for the noise estimate.
    fn lit_floor(&self) -> f32 {
        self.reflectance.channels.iter().flatten().fold(0.0f32, |m, v| m.max(*v)) * 1e-3
    }

    /// The deviations from the β model that are coherent over a window: a highlight or an
    /// inter-reflection spans pixels, the noise does not, so over the window of
    /// [`crate::denoise`] the mean of `d` has `1/count` of its variance and shows deviations
    /// that a single pixel's noise hides (in the channels the schedule separates poorly).
    /// Returns the window means of `d` and their variances, planes `3i + c`.
    fn coherent_deviations(&self, noise: &NoiseModel, unusable: Option<&[bool]>) -> Coherent {
        let (width, height, n) = (self.reflectance.width, self.reflectance.height, self.schedule.fixtures);
        let mut deviation = Image::zeros(width, height, 3 * n);
        let mut variance = Image::zeros(width, height, 3 * n);
        for i in 0..n {
            for c in (0..3).filter(|&c| self.schedule.separable[c]) {
                let (d, v) = (&mut deviation.channels[3 * i + c], &mut variance.channels[3 * i + c]);
                d.par_iter_mut().zip(v.par_iter_mut()).enumerate().for_each(|(p, (d, v))| {
                    *d = self.separated(p, c, i) - self.beta.channels[i][p] * self.reflectance.channels[c][p];
                    *v = self.variance(p, c, i, noise);
                });
            }
        }
        let mean = crate::denoise::window_means(&deviation, unusable);
        let mut mean_variance = crate::denoise::window_means(&variance, unusable);
        let counts = crate::denoise::window_counts(width, height, unusable);
        for plane in &mut mean_variance.channels {
            plane.par_iter_mut().zip(&counts).for_each(|(v, count)| *v /= count.max(1.0));
        }
        Coherent { deviation, variance, mean, mean_variance }
    }

    /// Estimate pixel `p` into `out[3i + c][q]` and its β deviation into `confidence`; returns
    /// the largest kept deviation.
    fn pixel(&self, p: usize, noise: &NoiseModel, out: &mut [&mut [f32]], q: usize, confidence: &mut f32) -> f32 {
        let n = self.schedule.fixtures;
        let mut largest = 0.0f32;
        let mut beta_variance = [0.0f32; 16];
        let weight = self.schedule.weight;
        let s: [f32; 3] = std::array::from_fn(|c| self.reflectance.channels[c][p]);
        let den: f32 = (0..3).map(|c| weight[c] * s[c] * s[c]).sum();
        for c in 0..3 {
            let mut kept = [0.0f32; 16];
            let mut sum = 0.0f32;
            for i in 0..n {
                let model = self.beta.channels[i][p] * s[c];
                out[3 * i + c][q] = model;
                let cached = self.coherent.filter(|_| self.schedule.separable[c]);
                let variance = match cached {
                    Some(coherent) => coherent.variance.channels[3 * i + c][p],
                    None => self.variance(p, c, i, noise),
                };
                if i < 16 && den > 0.0 {
                    let w = weight[c] * s[c] / den;
                    beta_variance[i] += w * w * variance;
                }
                if !self.schedule.separable[c] || i >= 16 {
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
                    None => (self.separated(p, c, i) - model, 0.0, 0.0),
                };
                kept[i] = soft(coherent, THRESHOLD * coherent_variance.sqrt())
                    + soft(d - coherent, THRESHOLD * variance.sqrt());
                sum += kept[i];
            }
            if !self.schedule.separable[c] {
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
        *confidence =
            if den > 0.0 { beta_variance[..n.min(16)].iter().fold(0.0f32, |m, v| m.max(*v)).sqrt() } else { 1.0 };
        largest
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::manifest::Manifest;
    use crate::scene::Rng;

    fn swap() -> Schedule {
        let text = serde_json::json!({"symlight": 1, "name": "t", "colorspace": "ACEScg", "fixtures": ["key", "fill"],
            "frames": [{"image": "A.exr", "emit": {"key": [0.77, 0.11, 0.19], "fill": [0.07, 0.08, 0.23]}},
                       {"image": "B.exr", "emit": {"key": [0.07, 0.08, 0.23], "fill": [0.77, 0.11, 0.19]}}]});
        Schedule::compile(&Manifest::parse(&text.to_string(), "t.json".as_ref()).unwrap()).unwrap()
    }

    /// Tiny, black, and one-row or one-column images go through every window and sample without
    /// a panic, and give finite lights.
    #[test]
    fn degenerate_images_are_estimated_without_panicking() {
        let schedule = swap();
        let mut rng = Rng(9);
        for (width, height, level) in [(1, 1, 0.3), (2, 1, 0.3), (1, 7, 0.3), (5, 2, 0.3), (4, 4, 0.0), (40, 3, 0.2)] {
            let frame = |rng: &mut Rng| Image {
                width,
                height,
                channels: (0..3)
                    .map(|_| (0..width * height).map(|_| level * (1.0 + 0.1 * rng.gaussian())).collect())
                    .collect(),
            };
            let frames = [frame(&mut rng), frame(&mut rng)];
            let (mut beta, mut solved_reflectance) = (Image::zeros(width, height, 2), Image::zeros(width, height, 3));
            let planes = planes(&frames);
            crate::solve::solve_planes(&schedule, &planes, None, &mut beta.channels, &mut solved_reflectance.channels);
            let mut reflectance = solved_reflectance.clone();
            for noise in [None, Some(NoiseModel { read: 0.01, shot: 0.001 })] {
                let options = EstimateOptions { noise, filter_reflectance: true, ..Default::default() };
                let separation = estimate(&schedule, &frames, None, &beta, &mut reflectance, &options);
                assert!(separation.lights.channels.iter().flatten().all(|v| v.is_finite()), "{width}×{height}");
                assert!(reflectance.channels.iter().flatten().all(|v| v.is_finite()), "{width}×{height}");
            }
        }
    }
}
