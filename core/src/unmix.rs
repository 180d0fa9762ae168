//! Unmixing, seen one pixel at a time: the frames, the ambient frame and the β-model solution
//! of a capture, with each fixture's separated light `X_sep,i(c) = Σ_k P_c[i][k] I_k(c)` and its
//! variance under a noise model, propagated through the schedule's unmixing.
//!
//! A kernel: the noise estimate ([`crate::noise_estimate`]), the separation
//! ([`crate::separate`]) and the variance the S filter needs ([`crate::denoise`]) all read
//! pixels through this one view, so they agree on the arithmetic.

use std::ops::Range;

use crate::image::Image;
use crate::noise::NoiseModel;
use crate::schedule::Schedule;
use crate::window::Band;

/// The planes of some RGB images, frame-major (`k * 3 + c`).
pub(crate) fn planes(images: &[Image]) -> Vec<&[f32]> {
    images.iter().flat_map(|f| f.channels.iter().map(Vec::as_slice)).collect()
}

/// Run `f` on the view of frames as captured (no frame's noise scaled or resampled).
pub(crate) fn with_captured_view<R>(
    schedule: &Schedule,
    frames: &[Image],
    ambient: Option<&Image>,
    beta: &Image,
    reflectance: &Image,
    f: impl FnOnce(&View) -> R,
) -> R {
    let (inputs, ambient_planes) = (planes(frames), ambient.map(|a| planes(std::slice::from_ref(a))));
    let (scale, resampling) = (vec![1.0; frames.len()], vec![None; frames.len()]);
    let noise = FrameNoise::as_captured(&scale, &resampling);
    f(&View { schedule, frames: &inputs, ambient: ambient_planes.as_deref(), noise, beta, reflectance })
}

/// How each frame's noise differs from the sensor's.
#[derive(Clone, Copy)]
pub(crate) struct FrameNoise<'a> {
    /// Per frame, its noise variance against the sensor's.
    pub(crate) scale: &'a [f32],
    /// Per frame, the variance its resampling added (per pixel and channel), if resampled.
    pub(crate) resampling: &'a [Option<&'a Image>],
}

impl<'a> FrameNoise<'a> {
    /// Every frame as the sensor gave it (`scale` all 1, nothing resampled).
    pub(crate) fn as_captured(scale: &'a [f32], resampling: &'a [Option<&'a Image>]) -> Self {
        FrameNoise { scale, resampling }
    }
}

/// The frames, ambient frame and β-model solution, seen one pixel at a time.
pub(crate) struct View<'a> {
    pub(crate) schedule: &'a Schedule,
    pub(crate) frames: &'a [&'a [f32]],
    pub(crate) ambient: Option<&'a [&'a [f32]]>,
    /// How each frame's noise differs from the sensor's.
    pub(crate) noise: FrameNoise<'a>,
    pub(crate) beta: &'a Image,
    pub(crate) reflectance: &'a Image,
}

impl View<'_> {
    /// `X_sep,i(c)` at pixel `p` (ambient taken off).
    pub(crate) fn separated(&self, p: usize, c: usize, i: usize) -> f32 {
        self.schedule.unmix_pixel(c, i, |f| self.frames[f * 3 + c][p], self.ambient.map(|a| a[c][p]))
    }

    /// The variance of `X_sep,i(c)` at pixel `p` under `noise`.
    pub(crate) fn variance(&self, p: usize, c: usize, i: usize, noise: &NoiseModel) -> f32 {
        let k = self.schedule.frames;
        let unmix = &self.schedule.unmix[c][i * k..(i + 1) * k];
        self.variance_through(p, c, unmix, self.schedule.ambient[c][i], noise)
    }

    /// The variance at pixel `p` of `Σ_k weights[k] · I_k(c) − ambient_weight · A(c)` under `noise`
    /// (each frame's scaled, plus what its resampling added).
    pub(crate) fn variance_through(
        &self,
        p: usize,
        c: usize,
        weights: &[f32],
        ambient_weight: f32,
        noise: &NoiseModel,
    ) -> f32 {
        let read = noise.read * noise.read;
        let mut v: f32 = weights
            .iter()
            .enumerate()
            .map(|(f, u)| {
                let resampling = self.noise.resampling[f].map_or(0.0, |r| r.channels[c][p]);
                u * u * (self.noise.scale[f] * (read + noise.shot * self.frames[f * 3 + c][p].max(0.0)) + resampling)
            })
            .sum();
        if let Some(ambient) = self.ambient {
            v += ambient_weight * ambient_weight * (read + noise.shot * ambient[c][p].max(0.0));
        }
        v
    }
}

/// Per pixel of `rows` and channel, the variance of `S(c) = Σ_i X_sep,i(c)` under `noise` as
/// `view` sees the frames: their variances through the schedule's unmixing, summed over
/// fixtures.
pub(crate) fn reflectance_variance(view: &View, noise: &NoiseModel, rows: Range<usize>) -> Band<Vec<f32>> {
    let (schedule, width, height) = (view.schedule, view.reflectance.width, view.reflectance.height);
    let (n, k) = (schedule.fixtures, schedule.frames);
    let span = rows.start * width..rows.end * width;
    let planes = (0..3)
        .map(|c| {
            let weights: Vec<f32> = (0..k).map(|f| (0..n).map(|i| schedule.unmix[c][i * k + f]).sum()).collect();
            let ambient_weight: f32 = schedule.ambient[c][..n].iter().sum();
            span.clone().map(|p| view.variance_through(p, c, &weights, ambient_weight, noise)).collect()
        })
        .collect();
    Band { width, height, rows, planes }
}
