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
use crate::window::{Columns, NoiseRows};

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

    /// The variance of `X_sep,i(c)` at pixel `p` under `noise`: the per-pixel form of
    /// [`View::variance_span`], what the tests hold it to.
    #[cfg(test)]
    pub(crate) fn variance(&self, p: usize, c: usize, i: usize, noise: &NoiseModel) -> f32 {
        let k = self.schedule.frames;
        let unmix = &self.schedule.unmix[c][i * k..(i + 1) * k];
        self.variance_through(p, c, unmix, self.schedule.ambient[c][i], noise)
    }

    /// The variance at pixel `p` of `Σ_k weights[k] · I_k(c) − ambient_weight · A(c)` under `noise`
    /// (each frame's scaled, plus what its resampling added): the per-pixel form of the span
    /// versions, what the tests hold them to.
    #[cfg(test)]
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

impl View<'_> {
    /// [`View::separated`] over the pixels `span`, into `out` (as long as `span`): the same
    /// arithmetic in the same order, a frame at a time, so the loops vectorise.
    #[inline(always)]
    pub(crate) fn separated_span(&self, span: Range<usize>, c: usize, i: usize, out: &mut [f32]) {
        self.unmixed_span(span, (c, i), None, out)
    }

    /// [`Self::separated_span`] less the β model's `β·S` (`beta` and `s` over the span): the
    /// deviation from it, the subtraction made in the last pass over the span (as a pass after
    /// it would, to the bit: the same operations in the same order), not in a pass of its own.
    #[inline(always)]
    pub(crate) fn deviation_span(
        &self,
        span: Range<usize>,
        (c, i): (usize, usize),
        (beta, s): (&[f32], &[f32]),
        out: &mut [f32],
    ) {
        assert_eq!((beta.len(), s.len()), (span.len(), span.len()), "the β model's span");
        self.unmixed_span(span, (c, i), Some((beta, s)), out)
    }

    /// `β·S` a pixel at a time.
    #[inline(always)]
    fn products<'a>((beta, s): (&'a [f32], &'a [f32])) -> impl Iterator<Item = f32> + 'a {
        beta.iter().zip(s).map(|(b, s)| b * s)
    }

    /// Fixture `i`'s separated light in channel `c` over `span` into `out`, less `β·S` where
    /// `model` gives them: the one loop of [`Self::separated_span`] and [`Self::deviation_span`].
    #[inline(always)]
    fn unmixed_span(
        &self,
        span: Range<usize>,
        (c, i): (usize, usize),
        model: Option<(&[f32], &[f32])>,
        out: &mut [f32],
    ) {
        let (k, frames) = (self.schedule.frames, self.frames);
        assert_eq!(out.len(), span.len(), "the separated light's span");
        if k == 2 && self.ambient.is_none() {
            // A pair (the swap): both frames in one pass, the same operations in the same order.
            let (u, n) = (&self.schedule.unmix[c][i * k..(i + 1) * k], out.len());
            let (first, second) = (&frames[c][span.clone()][..n], &frames[3 + c][span][..n]);
            match model {
                Some((beta, s)) => {
                    let (beta, s) = (&beta[..n], &s[..n]);
                    for x in 0..n {
                        out[x] = (u[0] * first[x] + u[1] * second[x]) - beta[x] * s[x];
                    }
                }
                None => (0..n).for_each(|x| out[x] = u[0] * first[x] + u[1] * second[x]),
            }
            return;
        }
        // The pass `β·S` is taken off in: the ambient's, else the last frame's.
        let last = if self.ambient.is_some() { None } else { k.checked_sub(1) };
        if k == 0 {
            out.fill(empty_sum());
        }
        for (f, u) in self.schedule.unmix[c][i * k..(i + 1) * k].iter().enumerate() {
            let pixels = out.iter_mut().zip(&frames[f * 3 + c][span.clone()]);
            // The sum's first term written, not added to the empty sum's −0: `−0 + v` is `v`
            // to the bit, and the span is not filled first.
            match (f, model.filter(|_| Some(f) == last)) {
                (0, None) => pixels.for_each(|(x, sample)| *x = u * sample),
                (0, Some(model)) => pixels.zip(Self::products(model)).for_each(|((x, sample), m)| *x = u * sample - m),
                (_, None) => pixels.for_each(|(x, sample)| *x += u * sample),
                (_, Some(model)) => {
                    pixels.zip(Self::products(model)).for_each(|((x, sample), m)| *x = (*x + u * sample) - m)
                }
            }
        }
        match (self.ambient, model) {
            (Some(ambient), None) => {
                let weight = self.schedule.ambient[c][i];
                out.iter_mut().zip(&ambient[c][span]).for_each(|(x, a)| *x -= weight * a);
            }
            (Some(ambient), Some(model)) => {
                let weight = self.schedule.ambient[c][i];
                let pixels = out.iter_mut().zip(&ambient[c][span]).zip(Self::products(model));
                pixels.for_each(|((x, a), m)| *x = (*x - weight * a) - m);
            }
            (None, Some(model)) if k == 0 => out.iter_mut().zip(Self::products(model)).for_each(|(x, m)| *x -= m),
            (None, _) => {}
        }
    }

    /// [`View::variance`] over the pixels `span`, into `out` (as long as `span`).
    #[inline(always)]
    pub(crate) fn variance_span(&self, span: Range<usize>, c: usize, i: usize, noise: &NoiseModel, out: &mut [f32]) {
        let k = self.schedule.frames;
        let unmix = &self.schedule.unmix[c][i * k..(i + 1) * k];
        self.variance_through_span(span, c, unmix, self.schedule.ambient[c][i], noise, out);
    }

    /// [`View::variance_through`] over the pixels `span`, into `out` (as long as `span`).
    #[inline(always)]
    fn variance_through_span(
        &self,
        span: Range<usize>,
        c: usize,
        weights: &[f32],
        ambient_weight: f32,
        noise: &NoiseModel,
        out: &mut [f32],
    ) {
        let read = noise.read * noise.read;
        assert_eq!(out.len(), span.len(), "the variance's span");
        if let ([u0, u1], [None, None]) = (weights, self.noise.resampling) {
            // A pair of frames not resampled (the swap): both in one pass, the same operations
            // in the same order as a frame at a time.
            let n = out.len();
            let (first, second) = (&self.frames[c][span.clone()][..n], &self.frames[3 + c][span.clone()][..n]);
            let (shot, scale) = (noise.shot, self.noise.scale);
            for x in 0..n {
                let v0 = frame_variance(*u0, scale[0], (read, shot), first[x], 0.0);
                out[x] = v0 + frame_variance(*u1, scale[1], (read, shot), second[x], 0.0);
            }
        } else {
            if weights.is_empty() {
                out.fill(empty_sum());
            }
            for (f, u) in weights.iter().enumerate() {
                let (frame, scale) = (&self.frames[f * 3 + c][span.clone()], self.noise.scale[f]);
                let (shot, frame) = (noise.shot, &frame[..out.len()]);
                // The first term written, not added to the empty sum's −0 (the same bits). Indexed
                // loops, not `for_each` over a zip: that was left a call, built for the baseline
                // CPU (four lanes, where the estimate around it has sixteen).
                match self.noise.resampling[f] {
                    Some(resampling) => {
                        let resampling = &resampling.channels[c][span.clone()][..out.len()];
                        for x in 0..out.len() {
                            let v = frame_variance(*u, scale, (read, shot), frame[x], resampling[x]);
                            out[x] = if f == 0 { v } else { out[x] + v };
                        }
                    }
                    None => {
                        for x in 0..out.len() {
                            let v = frame_variance(*u, scale, (read, shot), frame[x], 0.0);
                            out[x] = if f == 0 { v } else { out[x] + v };
                        }
                    }
                }
            }
        }
        if let Some(ambient) = self.ambient {
            let weight = ambient_weight * ambient_weight;
            out.iter_mut().zip(&ambient[c][span]).for_each(|(v, a)| *v += weight * (read + noise.shot * a.max(0.0)));
        }
    }
}

/// What an iterator's `sum()` of `f32` starts from (so the span versions add up bit for bit as
/// the per-pixel ones).
fn empty_sum() -> f32 {
    std::iter::empty::<f32>().sum()
}

/// One frame's term of an unmixed sum's variance at a pixel: the frame's `sample` weighted `u`,
/// its noise (`read` variance, `shot` per unit of signal) scaled by `scale`, plus what its
/// resampling added (0 for none: `+ 0.0` kept, so both cases round alike). The one expression
/// of the span loops, so a swap's pass and a frame at a time agree to the bit.
#[inline(always)]
fn frame_variance(u: f32, scale: f32, (read, shot): (f32, f32), sample: f32, resampled: f32) -> f32 {
    u * u * (scale * (read + shot * sample.max(0.0)) + resampled)
}

/// Per pixel of a tile `columns` and channel, the variance of `S(c) = Σ_i X_sep,i(c)` under
/// `noise` as `view` sees the frames (their variances through the schedule's unmixing, summed
/// over fixtures), made a row at a time where the S filter reads it
/// ([`NoiseRows`], for [`crate::denoise`]): a strip's band of it, made ahead, was out of the core's
/// cache by the time the filter read its rows.
pub(crate) struct ReflectanceNoise<'a> {
    view: &'a View<'a>,
    noise: &'a NoiseModel,
    columns: &'a Columns,
    /// Per channel, each frame's weight in `S`, and the dark frame's.
    weights: [Vec<f32>; 3],
    ambient: [f32; 3],
}

impl<'a> ReflectanceNoise<'a> {
    pub(crate) fn new(view: &'a View<'a>, noise: &'a NoiseModel, columns: &'a Columns) -> Self {
        let schedule = view.schedule;
        let (n, k) = (schedule.fixtures, schedule.frames);
        let weights =
            std::array::from_fn(|c| (0..k).map(|f| (0..n).map(|i| schedule.unmix[c][i * k + f]).sum()).collect());
        let ambient = std::array::from_fn(|c| schedule.ambient[c][..n].iter().sum());
        ReflectanceNoise { view, noise, columns, weights, ambient }
    }
}

impl NoiseRows for ReflectanceNoise<'_> {
    /// Every variance is 0 where the model has no noise and no frame was resampled.
    fn none(&self) -> bool {
        let (noise, resampled) = (self.noise, self.view.noise.resampling.iter().any(Option::is_some));
        noise.read == 0.0 && noise.shot == 0.0 && !resampled
    }

    #[inline(always)]
    fn row_into(&self, y: usize, out: &mut [f32]) {
        let width = self.columns.width();
        for (c, line) in out.chunks_exact_mut(width.max(1)).take(3).enumerate() {
            let (weights, ambient) = (&self.weights[c], self.ambient[c]);
            self.view.variance_through_span(self.columns.pixels(y), c, weights, ambient, self.noise, line);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::rng::Rng;
    use crate::ResolvedManifest;

    /// A swap's spans (both frames in one pass) unmix as its pixels do, bit for bit: with a
    /// dark frame and without one, frames whose noise is scaled, one resampled or none.
    #[test]
    fn a_pairs_spans_unmix_as_its_pixels_do() {
        let text = serde_json::json!({"symlight": 1, "name": "t", "colorspace": "ACEScg", "fixtures": ["key", "fill"],
            "ambient": "dark.exr",
            "frames": [{"image": "0.exr", "emit": {"key": [0.77, 0.11, 0.19], "fill": [0.07, 0.08, 0.23]}},
                       {"image": "1.exr", "emit": {"key": [0.07, 0.08, 0.23], "fill": [0.77, 0.11, 0.19]}}]});
        let schedule =
            Schedule::compile(&ResolvedManifest::parse(&text.to_string(), "t.json".as_ref()).unwrap()).unwrap();
        let (width, height) = (37, 4);
        let mut rng = Rng(43);
        let mut image = || Image {
            width,
            height,
            channels: (0..3).map(|_| (0..width * height).map(|_| rng.uniform() * 1.2 - 0.1).collect()).collect(),
        };
        let frames = [image(), image()];
        let (ambient, beta, reflectance, resampled) = (image(), image(), image(), image());
        let (inputs, ambient_planes) = (planes(&frames), planes(std::slice::from_ref(&ambient)));
        let noise = NoiseModel { read: 0.01, shot: 0.003 };
        let span = 5..width * height - 2;
        let mut out = vec![0.0; span.len()];
        for (dark, resampling) in [(true, [None, None]), (false, [None, None]), (false, [Some(&resampled), None])] {
            let view = View {
                schedule: &schedule,
                frames: &inputs,
                ambient: dark.then_some(&ambient_planes[..]),
                noise: FrameNoise { scale: &[1.0, 1.6], resampling: &resampling },
                beta: &beta,
                reflectance: &reflectance,
            };
            let case = format!("dark frame {dark}, resampled {}", resampling[0].is_some());
            for (c, i) in (0..3).flat_map(|c| (0..2).map(move |i| (c, i))) {
                let bits = |out: &[f32], want: &dyn Fn(usize) -> f32| {
                    span.clone().enumerate().all(|(q, p)| out[q].to_bits() == want(p).to_bits())
                };
                view.separated_span(span.clone(), c, i, &mut out);
                assert!(bits(&out, &|p| view.separated(p, c, i)), "X_{i}({c}), {case}");
                view.variance_span(span.clone(), c, i, &noise, &mut out);
                assert!(bits(&out, &|p| view.variance(p, c, i, &noise)), "var X_{i}({c}), {case}");
                let model = (&beta.channels[i][span.clone()], &reflectance.channels[c][span.clone()]);
                view.deviation_span(span.clone(), (c, i), model, &mut out);
                let deviation = |p: usize| view.separated(p, c, i) - beta.channels[i][p] * reflectance.channels[c][p];
                assert!(bits(&out, &deviation), "d_{i}({c}), {case}");
            }
        }
    }

    /// The span versions of the separated light and its variance are the per-pixel ones, bit
    /// for bit: three fixtures on a cyclic schedule with a dark frame, frames whose noise is
    /// scaled and one resampled, negative samples (clamped in the variance) included.
    #[test]
    fn spans_unmix_as_pixels_do() {
        let text = serde_json::json!({"symlight": 1, "name": "t", "colorspace": "ACEScg", "fixtures": ["a", "b", "c"],
            "ambient": "dark.exr",
            "frames": [{"image": "0.exr", "emit": {"a": [0.8, 0.1, 0.2], "b": [0.1, 0.7, 0.2], "c": [0.2, 0.1, 0.9]}},
                       {"image": "1.exr", "emit": {"a": [0.1, 0.7, 0.2], "b": [0.2, 0.1, 0.9], "c": [0.8, 0.1, 0.2]}},
                       {"image": "2.exr", "emit": {"a": [0.2, 0.1, 0.9], "b": [0.8, 0.1, 0.2], "c": [0.1, 0.7, 0.2]}}]});
        let schedule =
            Schedule::compile(&ResolvedManifest::parse(&text.to_string(), "t.json".as_ref()).unwrap()).unwrap();
        let (width, height) = (23, 5);
        let mut rng = Rng(41);
        let mut image = |planes: usize| Image {
            width,
            height,
            channels: (0..planes).map(|_| (0..width * height).map(|_| rng.uniform() * 1.2 - 0.1).collect()).collect(),
        };
        let frames = [image(3), image(3), image(3)];
        let (ambient, beta, reflectance, resampled) = (image(3), image(3), image(3), image(3));
        let inputs = planes(&frames);
        let ambient_planes = planes(std::slice::from_ref(&ambient));
        let (scale, resampling) = ([1.0, 1.7, 0.6], [None, Some(&resampled), None]);
        let view = View {
            schedule: &schedule,
            frames: &inputs,
            ambient: Some(&ambient_planes),
            noise: FrameNoise { scale: &scale, resampling: &resampling },
            beta: &beta,
            reflectance: &reflectance,
        };
        let noise = NoiseModel { read: 0.01, shot: 0.003 };
        let span = 7..width * height - 3;
        let (mut separated, mut variance) = (vec![0.0; span.len()], vec![0.0; span.len()]);
        let mut deviation = vec![0.0; span.len()];
        for (c, i) in (0..3).flat_map(|c| (0..3).map(move |i| (c, i))) {
            view.separated_span(span.clone(), c, i, &mut separated);
            view.variance_span(span.clone(), c, i, &noise, &mut variance);
            for (q, p) in span.clone().enumerate() {
                assert_eq!(separated[q].to_bits(), view.separated(p, c, i).to_bits(), "X_{i}({c}) at {p}");
                assert_eq!(variance[q].to_bits(), view.variance(p, c, i, &noise).to_bits(), "var X_{i}({c}) at {p}");
            }
            // The deviation from the β model, with the dark frame and without it.
            for view in [View { ..view }, View { ambient: None, ..view }] {
                let model = (&beta.channels[i][span.clone()], &reflectance.channels[c][span.clone()]);
                view.deviation_span(span.clone(), (c, i), model, &mut deviation);
                for (q, p) in span.clone().enumerate() {
                    let want = view.separated(p, c, i) - beta.channels[i][p] * reflectance.channels[c][p];
                    assert_eq!(deviation[q].to_bits(), want.to_bits(), "d_{i}({c}) at {p}");
                }
            }
        }
        let tile = Columns { stride: width, range: 4..17 };
        for columns in [Columns::whole(width), tile] {
            let rows = ReflectanceNoise::new(&view, &noise, &columns);
            let mut line = vec![0.0; 3 * columns.width()];
            for y in 1..4 {
                rows.row_into(y, &mut line);
                for (c, x) in (0..3).flat_map(|c| columns.range.clone().map(move |x| (c, x))) {
                    let weights: Vec<f32> =
                        (0..3).map(|f| (0..3).map(|i| schedule.unmix[c][i * 3 + f]).sum()).collect();
                    let ambient_weight: f32 = schedule.ambient[c][..3].iter().sum();
                    let want = view.variance_through(y * width + x, c, &weights, ambient_weight, &noise);
                    let at = line[c * columns.width() + x - columns.range.start];
                    assert_eq!(at.to_bits(), want.to_bits(), "var S({c}) at {x},{y} of {columns:?}");
                }
            }
        }
    }
}
