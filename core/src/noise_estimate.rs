//! The sensor's noise, measured from the frames when the manifest does not give it.
//!
//! Without a noise model in the manifest, it is estimated from the frames themselves: where
//! the β model holds (most of a set) the separated deviation `d = X_sep − β·S` is pure noise.
//! It is measured on `d`'s second difference along a row (deviations that span pixels, like
//! highlights, barely show there; white noise does), at sampled lit, unclipped pixels of each separable channel, against the responses of
//! the same to two known noises added to the same pixels and re-solved (a read-like one of fixed
//! variance and a shot-like one of variance ∝ I): so no model of how the β fit absorbs noise is
//! needed. Over bands of brightness, `median |d|² = read² · R + shot · H` (R, H the probes'
//! responses) is fitted by least squares; where the signal-dependent part explains less than a
//! fifth of the variance the model is read noise alone, `median |d| / median |Δd_read|` over all
//! samples. The medians ignore the minority of pixels that break the model. (Where the β model
//! fails almost everywhere, the estimate is high and the estimate leans to the β model: safe,
//! not exact. A manifest `noise` gives exactness there.) Where even the quietest channel's
//! deviations are far below any camera's noise, they are the scene's own detail, not noise: the
//! model is then none, and the separation exact.

use crate::image::Image;
use crate::noise::NoiseModel;
use crate::numeric::median;
use crate::rng::Rng;
use crate::schedule::Schedule;
use crate::solve::solve_span;
use crate::unmix::{with_captured_view, FrameNoise, View};

/// Every `SAMPLE`-th pixel feeds the noise estimate, or fewer on large images: at most about
/// [`MOST_SAMPLED`] pixels. Two numbers are fitted to medians; sixty thousand triples pin each
/// median to under a percent, and more only cost time (the probes are the noise estimate's
/// whole cost: 0.9 s of a 1080p ingest at every 7th pixel). Halved from 2¹⁷ on 18 December: on
/// five 1080p–1440p captures of known noise (read 0.002, shot 0.001) the estimates moved less
/// than they differ from capture to capture (read 0.00217–0.00260 before, 0.00228–0.00247
/// after; shot 0.00093–0.00096 both), for 4% of an ingest's CPU.
const SAMPLE: usize = 7;
const MOST_SAMPLED: usize = 1 << 16;

/// The stride between sampled pixels of an image of `pixels`: odd, so the samples alternate
/// between even and odd columns and rows (a demosaic's colour phases) whatever the width.
fn stride(pixels: usize) -> usize {
    SAMPLE.max(pixels / MOST_SAMPLED) | 1
}

/// Brightness bands the shot noise is measured in, and the fewest samples a band needs.
const BANDS: usize = 8;
const MIN_BAND: usize = 64;

/// The frames' noise, read and shot, measured on the β model's residual (see the module docs).
pub fn estimate_noise(
    schedule: &Schedule,
    frames: &[Image],
    ambient: Option<&Image>,
    beta: &Image,
    reflectance: &Image,
) -> NoiseModel {
    with_captured_view(schedule, frames, ambient, beta, reflectance, |view| measure(view, None))
}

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

/// Sampled frames with a probe noise added, and their β-model solve.
struct Perturbed {
    frames: Vec<Vec<f32>>,
    ambient: Option<Vec<Vec<f32>>>,
    beta: Image,
    reflectance: Image,
}

impl Perturbed {
    /// The planes, as a [`View`] takes them.
    fn planes(&self) -> (Vec<&[f32]>, Option<Vec<&[f32]>>) {
        let frames = self.frames.iter().map(Vec::as_slice).collect();
        (frames, self.ambient.as_ref().map(|d| d.iter().map(Vec::as_slice).collect()))
    }
}

/// The read and shot noise that explain the deviations from the β model (see the module
/// docs), the pixels in `exclude` (clipped) left out. How much of the frames' noise shows in
/// `d` depends on the schedule, β and S (the β fit absorbs part of it), so it is calibrated
/// on the same pixels: known noises are added to the sampled frames, the sample re-solved,
/// and `median |d|²` is fitted by the probes' `median |Δd|²`.
///
/// Measured twice, on neighbours one and three pixels apart: a demosaic or a resampling
/// correlates the noise of adjacent pixels, which a one-pixel difference then cancels (a
/// bilinear demosaic hid 90% of the variance), while three pixels apart the samples no longer
/// share a source. The larger of the two is taken: an underestimate lets amplified noise
/// through; an overestimate costs only the separation of deviations near the noise.
pub(crate) fn measure(view: &View, exclude: Option<&[bool]>) -> NoiseModel {
    let lit = lit_floor(view);
    let mean = |samples: &[usize]| if samples.is_empty() { 0.0 } else { mean_level(view, samples) };
    let at = |lag: usize| {
        let samples = sample_triples(view, exclude, lit, lag);
        let measured = measure_at(view, &samples, lit);
        let (model, level) = (measured.model, mean(&samples));
        (model.read * model.read + model.shot * level, level, model, measured.bound / level)
    };
    let (near, far) = rayon::join(|| at(1), || at(3));
    // The frames' noise is at most what the quietest channel shows, at either distance (the
    // near one hides correlated noise, so the larger of the two bounds).
    let bound = near.3.max(far.3);
    if bound < QUIETEST_CAMERA {
        tracing::info!(
            relative = bound,
            "the frames' deviations from the β model are below any camera's noise: no noise"
        );
        return NoiseModel::default();
    }
    // Correlated noise hides most of itself from the near difference (the demosaic: 3× in σ),
    // not all of it; a smooth deviation (a highlight) leaks more into the far one. Far only
    // where it is clearly more and the near one already sees noise.
    let noisy = near.0 > (NEGLIGIBLE * near.1).powi(2);
    if noisy && far.0 > CORRELATED * near.0 {
        far.2
    } else {
        near.2
    }
}

/// A noise under this share of the frames' mean level is below any photograph's: shot noise
/// alone is `1/√electrons` of the signal, so it would take a million electrons at the mean
/// level, where a camera exposed for its highlights holds a few thousand (mid-grey several
/// stops under a 100k-electron clip: 1–3% noise), and even an average of 16 such frames 0.25%.
/// What the β model's residual shows there is the scene's own detail that no single-pixel
/// statistic tells from noise (a renderer's sampling noise, independent in each fixture's
/// image and shared by every frame; half-float rounding): taken as no noise, so the
/// separation is exact. It is compared with the quietest channel's bound on the noise
/// ([`Measured::bound`]): sensor noise shows in every channel as the schedule amplifies it,
/// a render's noise does not, so the bound is far below the estimate on a render and close
/// to it on a photograph. Measured: the path-traced corpus at 4096 samples a pixel, 4.0e-4
/// (the swap) and 4.6e-4 (the 3-fixture cycle, whose estimate is 3.2e-3); the quietest camera
/// noise in the tests (σ = 0.0005 at a level of 0.09, demosaiced) 1.9e-3. A capture averaged
/// from many frames or denoised before it is solved can fall below this: its manifest's
/// `noise` says so.
const QUIETEST_CAMERA: f32 = 1e-3;

/// How much more variance the far difference must see to take the noise for correlated (1.5×
/// in σ).
const CORRELATED: f32 = 2.25;

/// A noise under this share of the mean level is none a camera has (16-bit quantisation alone
/// is 1.5e-5 of white): what the near difference sees there is the scene, not noise.
const NEGLIGIBLE: f32 = 1e-4;

/// What [`measure_at`] finds.
struct Measured {
    /// The noise model fitted over every separable channel and fixture.
    model: NoiseModel,
    /// The smallest read noise any one channel and fixture's deviations alone would give (of
    /// those with at least [`MIN_BAND`] samples): a bound on the frames' noise (sensor noise
    /// shows in each, amplified as the schedule amplifies it; the scene's own deviations only
    /// add), infinite without such samples.
    bound: f32,
}

/// [`measure`] on the triples `samples`.
fn measure_at(view: &View, samples: &[usize], lit: f32) -> Measured {
    let schedule = view.schedule;
    let samples = samples.to_vec();
    if samples.is_empty() {
        return Measured { model: NoiseModel::default(), bound: f32::INFINITY };
    }
    // Two probes of known noise, each added to the sampled frames and the samples re-solved:
    // a read-like one (standard deviation `probe`, a thousandth of the brightest S: small
    // against the light, large against rounding) and a shot-like one (variance `q · I`).
    // Each frame's probes are scaled like its noise, so the ratios measure the sensor's.
    let probe = lit.max(f32::MIN_POSITIVE);
    let mean_level = mean_level(view, &samples);
    let q = probe * probe / mean_level;
    let read_probe = perturbed(view, &samples, 0x5eed_0001, &|_| probe * probe);
    let shot_probe = perturbed(view, &samples, 0x5eed_0002, &|value| q * value.max(0.0));
    // The probes measure the sensor's noise alone: the resampling's share is not in them.
    let no_resampling = vec![None; view.noise.scale.len()];
    let noise = FrameNoise { scale: view.noise.scale, resampling: &no_resampling };
    let ((read_frames, read_ambient), (shot_frames, shot_ambient)) = (read_probe.planes(), shot_probe.planes());
    let read_view = View {
        schedule,
        frames: &read_frames,
        ambient: read_ambient.as_deref(),
        noise,
        beta: &read_probe.beta,
        reflectance: &read_probe.reflectance,
    };
    let shot_view = View {
        frames: &shot_frames,
        ambient: shot_ambient.as_deref(),
        beta: &shot_probe.beta,
        reflectance: &shot_probe.reflectance,
        ..read_view
    };
    // Per separable channel and fixture, over all samples and over bands of brightness:
    // `median |d|²` against the same of each probe's response. The triples measured, and
    // their order by brightness, depend on the channel alone: found once for its fixtures.
    let (mut overall, mut bands, mut bound) = (Vec::new(), Vec::new(), f32::INFINITY);
    let (mut d, mut r, mut h) = (Vec::new(), Vec::new(), Vec::new());
    for c in (0..3).filter(|&c| schedule.separable[c]) {
        let (triples, levels) = lit_triples(view, &samples, c, lit);
        let by_level = order_by_level(&levels);
        for i in 0..schedule.fixtures {
            deviations_at(view, c, i, &samples, &mut d);
            deviations(&read_view, c, i, &mut r);
            deviations(&shot_view, c, i, &mut h);
            let second_difference = |f: &[f32], j: usize| f[j + 1] - 0.5 * (f[j] + f[j + 2]);
            let point = |t: usize| {
                let j = triples[t];
                let d = second_difference(&d, j);
                let (r, h) = (second_difference(&r, j), second_difference(&h, j));
                [levels[t], d.abs(), (r - d).abs(), (h - d).abs()]
            };
            let mut points: Vec<[f32; 4]> = (0..triples.len()).map(point).collect();
            if let Some([d, r, _]) = medians(&points) {
                if r > 0.0 {
                    let read = (d / r).sqrt() as f32 * probe;
                    overall.push(read);
                    // A median of a few samples (a channel barely lit) bounds nothing.
                    if points.len() >= MIN_BAND {
                        bound = bound.min(read);
                    }
                }
            }
            points = by_level.iter().map(|&t| points[t]).collect();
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
    Measured { model: fit_sensor_noise(&bands).unwrap_or(NoiseModel { read, shot: 0.0 }), bound }
}

/// The triples of `samples` (by the index of their first sample) whose middle pixel is lit in
/// channel `c`, and each one's level there (the frames' samples summed).
fn lit_triples(view: &View, samples: &[usize], c: usize, lit: f32) -> (Vec<usize>, Vec<f32>) {
    let frames = view.schedule.frames;
    (0..samples.len())
        .step_by(3)
        .filter(|&j| view.reflectance.channels[c][samples[j + 1]] > lit)
        .map(|j| (j, (0..frames).map(|f| view.frames[f * 3 + c][samples[j + 1]]).sum::<f32>()))
        .unzip()
}

/// The order of `levels` from least, ties by index (a stable sort, so the order is the same
/// whatever the sort's algorithm).
fn order_by_level(levels: &[f32]) -> Vec<usize> {
    let mut order: Vec<usize> = (0..levels.len()).collect();
    order.sort_by(|&a, &b| levels[a].total_cmp(&levels[b]));
    order
}

/// `d = X_sep,i(c) − β_i · S(c)` of `view` at the pixels `at`, into `out` (replaced).
fn deviations_at(view: &View, c: usize, i: usize, at: &[usize], out: &mut Vec<f32>) {
    let (beta, reflectance) = (&view.beta.channels[i], &view.reflectance.channels[c]);
    out.clear();
    out.extend(at.iter().map(|&p| view.separated(p, c, i) - beta[p] * reflectance[p]));
}

/// `d` of `view` at all its pixels (a probe's: the samples, one after another), into `out`.
fn deviations(view: &View, c: usize, i: usize, out: &mut Vec<f32>) {
    let (beta, reflectance) = (&view.beta.channels[i], &view.reflectance.channels[c]);
    out.resize(beta.len(), 0.0);
    view.separated_span(0..beta.len(), c, i, out);
    out.iter_mut().zip(beta.iter().zip(reflectance)).for_each(|(x, (b, s))| *x -= b * s);
}

/// The pixels the noise is measured at, in rows of three (p − lag, p, p + lag): the noise is
/// measured on the deviation's second difference `d(p) − (d(p − lag) + d(p + lag)) / 2`, which a
/// highlight or any other deviation that spans pixels barely shows, and white noise passes (the
/// same for the probes, so the ratios still measure the frames' noise). Clipped (`exclude`) and
/// unlit pixels are left out.
fn sample_triples(view: &View, exclude: Option<&[bool]>, lit: f32, lag: usize) -> Vec<usize> {
    let width = view.reflectance.width;
    let usable = |p: usize| exclude.is_none_or(|e| !e[p]) && (0..3).any(|c| view.reflectance.channels[c][p] > lit);
    (0..view.reflectance.pixel_count())
        .step_by(stride(view.reflectance.pixel_count()))
        .filter(|&p| width > 2 * lag && (lag..width - lag).contains(&(p % width)))
        .filter(|&p| [p - lag, p, p + lag].into_iter().all(usable))
        .flat_map(|p| [p - lag, p, p + lag])
        .collect()
}

/// The mean of the frames' samples at `samples` (at least the smallest positive f32).
fn mean_level(view: &View, samples: &[usize]) -> f32 {
    let sum: f64 = samples
        .iter()
        .map(|&p| (0..view.frames.len()).map(|j| f64::from(view.frames[j][p].max(0.0))).sum::<f64>())
        .sum();
    (sum / (samples.len() * view.frames.len()) as f64).max(f64::from(f32::MIN_POSITIVE)) as f32
}

/// The sampled frames with Gaussian noise of variance `variance(value)` added (times each
/// frame's scale), re-solved by the β model.
fn perturbed(view: &View, samples: &[usize], seed: u64, variance: &dyn Fn(f32) -> f32) -> Perturbed {
    let mut rng = Rng(seed);
    let mut normal = vec![0.0f32; samples.len()];
    let mut jitter = |planes: &[&[f32]], scale: &dyn Fn(usize) -> f32| -> Vec<Vec<f32>> {
        let planes = planes.iter().enumerate();
        planes
            .map(|(j, plane)| {
                let scale = scale(j / 3);
                rng.fill_gaussian(&mut normal);
                let noisy = samples.iter().zip(&normal);
                noisy.map(|(&p, &z)| plane[p] + (scale * variance(plane[p])).sqrt() * z).collect()
            })
            .collect()
    };
    let frames = jitter(view.frames, &|k| view.noise.scale[k]);
    let ambient = view.ambient.map(|d| jitter(d, &|_| 1.0));
    let (n, m) = (view.schedule.fixtures, samples.len());
    let (mut beta, mut reflectance) = (vec![vec![0.0f32; m]; n], vec![vec![0.0f32; m]; 3]);
    {
        let frame_refs: Vec<&[f32]> = frames.iter().map(Vec::as_slice).collect();
        let ambient_refs: Option<Vec<&[f32]>> = ambient.as_ref().map(|d| d.iter().map(Vec::as_slice).collect());
        let mut beta: Vec<&mut [f32]> = beta.iter_mut().map(Vec::as_mut_slice).collect();
        let mut reflectance: Vec<&mut [f32]> = reflectance.iter_mut().map(Vec::as_mut_slice).collect();
        solve_span(view.schedule, &frame_refs, ambient_refs.as_deref(), &mut beta, &mut reflectance, &mut Vec::new());
    }
    Perturbed {
        frames,
        ambient,
        beta: Image { width: m, height: 1, channels: beta },
        reflectance: Image { width: m, height: 1, channels: reflectance },
    }
}

/// `S` below this (a thousandth of the brightest) counts as unlit for the noise estimate.
fn lit_floor(view: &View) -> f32 {
    view.reflectance.channels.iter().flatten().fold(0.0f32, |m, v| m.max(*v)) * 1e-3
}
