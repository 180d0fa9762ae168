//! Frames → β per fixture and the reflectance image `S`.
//!
//! Per channel the compiled [`Schedule`] unmixes the frames into each fixture's light,
//! `X_i(c) = Σ_k P_c[i][k] · I_k(c)` (ambient taken off), and `S(c) = Σ_i X_i(c)`. The β model
//! `X_i(c) = β_i S(c)` is then fitted across the three channels by weighted least squares:
//!
//! `β_i = Σ_c w_c S(c) X_i(c) / Σ_c w_c S(c)²`
//!
//! For the paper's two-frame swap, `S = (I1+I2)/(L1+L2)`, `w_c = (L2²−L1²)²`, and this is exactly
//! the paper's pooled solution of `β·(I1+I2)(L2−L1) = I2·L2 − I1·L1`; it extends unchanged to more
//! frames and fixtures. β is clamped to the physical range and renormalised (`Σ β_i = 1`); a pixel
//! no light reaches gets equal shares and `S = 0` from the kernel; [`solve_capture`] then fills β
//! in from the surroundings there and where a frame is clipped ([`crate::clip`]).
//!
//! The kernel runs over chunks of pixels in parallel (rayon), each chunk a handful of
//! straight-line loops over slices that the compiler vectorises; nothing is allocated per pixel
//! and nothing branches on the model.

use rayon::prelude::*;

use crate::colour::ColourSystem;
use crate::image::{chunk_planes_mut, window};
use crate::manifest::{Capture, Manifest};
use crate::schedule::Schedule;
use crate::{io, Error, Image, Result};

/// Pixels per work item: small enough that a chunk's scratch stays in L1/L2.
const CHUNK: usize = 4096;

/// Below this `Σ_c w_c S(c)²` a pixel counts as unlit.
const UNLIT: f32 = 1e-24;

/// A solved capture: everything later commands (relight, edit, export) need.
#[derive(Debug, Clone, PartialEq)]
pub struct Solved {
    /// The capture's manifest (fixtures, schedule colours, colour space).
    pub manifest: Manifest,
    /// Per fixture (manifest order), its share β of the light at each pixel.
    pub beta: Image,
    /// The reflectance-and-shading image `S` (RGB): the frames with the light colours divided out.
    pub reflectance: Image,
    /// The ambient (dark) frame, if the capture had one, at exposure 1.
    pub ambient: Option<Image>,
    /// Per fixture `i`, channel `c` (plane `3i + c`): its own light, separated per channel and
    /// blended with the β model by the noise model ([`crate::separate`]); present when it adds to
    /// β and `S` (or was asked for). Relight uses it when present.
    pub lights: Option<Image>,
    /// Per pixel, the predicted standard deviation of β under the noise model (1 where unlit).
    pub confidence: Option<Image>,
}

impl Solved {
    /// Image width in pixels.
    pub fn width(&self) -> usize {
        self.reflectance.width
    }

    /// Image height in pixels.
    pub fn height(&self) -> usize {
        self.reflectance.height
    }
}

/// How [`solve_capture`] works.
#[derive(Debug, Clone, Default)]
pub struct SolveOptions {
    /// Treat NaN/infinite pixels as unlit (counted and logged) instead of refusing the frame.
    pub allow_non_finite: bool,
    /// The space to solve in; default: the colour system's working space (scene_linear role).
    pub working_space: Option<String>,
    /// Keep the separated lights even where they add nothing to β and `S`.
    pub lights: bool,
    /// Do not estimate and undo the frames' translation and flicker gain against frame 0.
    pub no_align: bool,
    /// Keep `S` as each pixel's solve gives it, instead of filtering it by the noise model
    /// ([`crate::denoise`]).
    pub no_denoise: bool,
}

/// Read a capture's frames from disk, convert them to the working space and solve.
pub fn solve_capture(capture: &Capture, system: &dyn ColourSystem, options: &SolveOptions) -> Result<Solved> {
    let manifest = &capture.manifest;
    let at_manifest = |pointer: &str, e: String| Error::manifest(&capture.path, format!("{pointer}: {e}"));
    let working = match &options.working_space {
        Some(name) => system.canonical(name).map_err(|e| Error::Invalid(format!("--working-space: {e}")))?,
        None => system.default_working_space(&manifest.colorspace).map_err(|e| at_manifest("/colorspace", e))?,
    };
    let resolved = manifest.in_working_space(system, &working, &capture.path)?;
    let schedule = Schedule::compile(&resolved).map_err(|e| Error::manifest(&capture.path, e.to_string()))?;
    let mut frames = io::read_capture_frames(capture)?;
    let frame_spaces: Vec<(String, String)> = (0..frames.paths.len())
        .map(|k| {
            let (pointer, name) = match manifest.frames.get(k).and_then(|f| f.colorspace.as_deref()) {
                Some(name) => (format!("/frames/{k}/colorspace"), name),
                None => ("/colorspace".to_string(), manifest.colorspace.as_str()),
            };
            let canonical = system.canonical(name).map_err(|e| at_manifest(&pointer, e))?;
            Ok((pointer, canonical))
        })
        .collect::<Result<_>>()?;
    let mut invalid = 0;
    for (image, path) in frames.images.iter().chain(frames.ambient.as_ref()).zip(&frames.paths) {
        let (count, first) = image.non_finite();
        if count > 0 && !options.allow_non_finite {
            let (x, y) = first.unwrap_or_default();
            return Err(Error::image(
                path,
                format!("{count} samples are NaN or infinite (first at pixel {x},{y}); fix the frame or pass --allow-non-finite to treat them as unlit"),
            ));
        }
        invalid += count;
    }
    if invalid > 0 {
        let pixels = zero_non_finite_pixels(frames.images.iter_mut().chain(frames.ambient.as_mut()));
        tracing::warn!(pixels, "pixels with NaN or infinite samples are treated as unlit");
    }
    // Clipping is judged on the values as stored, before any colour conversion (per frame, so
    // each frame's mask can follow its alignment).
    let stored: Vec<&Image> = frames.images.iter().collect();
    let level = crate::clip::white_level(&stored, manifest.white_level);
    let frame_masks: Option<Vec<Vec<u8>>> =
        level.map(|l| stored.iter().map(|f| crate::clip::clipped_channels(&[f], l)).collect());
    // A conversion into the working space mixes the channels: one clipped channel taints all.
    let mixes_channels = frame_spaces.iter().any(|(_, space)| space != &working);
    let images = frames.images.iter_mut().chain(frames.ambient.as_mut());
    for (((image, path), format), (pointer, space)) in images.zip(&frames.paths).zip(&frames.formats).zip(&frame_spaces)
    {
        if format == "uint8" && system.is_linear(space) {
            tracing::warn!(file = %path.display(), colorspace = %space,
                "an 8-bit frame declared scene-linear ({pointer}): 8-bit files are almost always display-encoded (e.g. srgb_tx), and linear 8-bit bands in the shadows");
        }
        system
            .convert_image(image, space, &working)
            .map_err(|e| Error::image(path, format!("{space} → {working}: {e}")))?;
    }
    tracing::info!(working = %working, colour = %system.describe(), "frames in the working space");
    let shifts = if options.no_align || frames.images.len() < 2 {
        vec![crate::align::Shift::default(); frames.images.len()]
    } else {
        crate::align::estimate(&schedule, &frames.images, frames.ambient.as_ref())
    };
    let mut uncertainty: Vec<Option<Image>> = vec![None; frames.images.len()];
    for (k, shift) in shifts.iter().enumerate().filter(|(_, s)| s.matters()) {
        tracing::warn!(frame = k, dx = shift.dx, dy = shift.dy, file = %frames.paths[k].display(),
            "the camera moved between frames: frame {k} is {:.2}, {:.2} px off frame 0; aligned (--no-align to keep it)", shift.dx, shift.dy);
        uncertainty[k] = Some(crate::align::undo_with_uncertainty(&mut frames.images[k], *shift));
    }
    let mut gains = vec![1.0f32; frames.images.len()];
    if !options.no_align {
        let exposure: Vec<f32> = resolved.frames.iter().map(|f| f.exposure).collect();
        let measured = crate::align::flicker(
            &schedule,
            |k, i| resolved.emit(k, i),
            &exposure,
            &frames.images,
            frames.ambient.as_ref(),
        );
        for (k, gain) in measured.iter().enumerate().filter(|(_, g)| (**g - 1.0).abs() > FLICKER) {
            tracing::warn!(frame = k, gain, file = %frames.paths[k].display(),
                "frame {k} is {gain:.4}× as bright as the schedule says (flicker or exposure drift); corrected (--no-align to keep it)");
            let image = std::mem::replace(&mut frames.images[k], Image::zeros(0, 0, 0));
            frames.images[k] = image.scaled(1.0 / gain);
            uncertainty[k] = uncertainty[k].take().map(|u| u.scaled(1.0 / (gain * gain)));
            gains[k] = *gain;
        }
    }
    let (width, height) = (frames.images[0].width, frames.images[0].height);
    let clipped_channels: Option<Vec<u8>> = frame_masks.map(|masks| {
        let mut all = vec![0u8; width * height];
        for (mask, shift) in masks.iter().zip(&shifts) {
            let mask =
                if shift.matters() { crate::align::undo_mask(mask, width, height, *shift) } else { mask.clone() };
            for (a, m) in all.iter_mut().zip(mask) {
                *a |= if mixes_channels && m != 0 { 0b111 } else { m };
            }
        }
        all
    });
    let clipped: Option<Vec<bool>> = clipped_channels.as_ref().map(|bits| bits.iter().map(|b| *b != 0).collect());
    if let (Some(level), Some(mask)) = (level, &clipped) {
        let count = mask.iter().filter(|m| **m).count();
        let source = if manifest.white_level.is_some() { "the manifest's" } else { "detected" };
        tracing::info!(white_level = level, source, clipped = count, "clipped pixels are masked");
    }
    let mut solved = solve(&resolved, &schedule, &frames.images, frames.ambient.as_ref())?;
    let estimate = crate::separate::EstimateOptions {
        noise: manifest.noise,
        filter_reflectance: !options.no_denoise,
        frame_variance: shifts.iter().zip(&gains).map(|(shift, gain)| shift.noise_variance() / (gain * gain)).collect(),
        clipped,
        resampling: uncertainty,
    };
    let separation = crate::separate::estimate(
        &schedule,
        &frames.images,
        frames.ambient.as_ref(),
        &solved.beta,
        &mut solved.reflectance,
        &estimate,
    );
    let used = separation.deviation > LIGHTS_MATTER;
    tracing::info!(
        read_noise = separation.noise.read,
        shot_noise = separation.noise.shot,
        deviation = separation.deviation,
        lights = used || options.lights,
        "per-channel separation"
    );
    let mask = separation.unusable;
    let (mut lights, mut confidence) = (separation.lights, separation.confidence);
    if mask.iter().any(|m| *m) {
        // Measured from the surviving channels where some survive; filled from the
        // surroundings (which now include those) where none does.
        let measured = match &clipped_channels {
            Some(bits) => crate::clip::solve_surviving_channels(
                &schedule,
                &frames.images,
                frames.ambient.as_ref(),
                bits,
                &solved.reflectance,
                &mut solved.beta,
            ),
            None => vec![false; mask.len()],
        };
        let unmeasured: Vec<bool> = mask.iter().zip(&measured).map(|(m, s)| *m && !*s).collect();
        tracing::info!(
            from_surviving_channels = measured.iter().filter(|m| **m).count(),
            filled = unmeasured.iter().filter(|m| **m).count(),
            "β where frames clipped or no light reaches"
        );
        crate::clip::fill_beta(&mut solved.beta, &unmeasured);
        for (p, _) in mask.iter().enumerate().filter(|(_, m)| **m) {
            confidence.channels[0][p] = 1.0;
            for (i, beta) in solved.beta.channels.iter().enumerate() {
                for c in 0..3 {
                    lights.channels[3 * i + c][p] = beta[p] * solved.reflectance.channels[c][p];
                }
            }
        }
    }
    solved.confidence = Some(confidence);
    if used || options.lights {
        solved.lights = Some(lights);
    }
    Ok(solved)
}

/// Flicker gains closer to 1 than this are left alone.
const FLICKER: f32 = 2e-3;

/// Separated lights that deviate from the β model by less than this (relative to the brightest
/// `S`) add nothing a relight could show, and are not kept.
const LIGHTS_MATTER: f32 = 1e-4;

/// Set every sample of a pixel to 0 in every image where any image has a non-finite sample
/// there; returns how many pixels that was.
fn zero_non_finite_pixels<'a>(images: impl Iterator<Item = &'a mut Image>) -> usize {
    let mut images: Vec<&mut Image> = images.collect();
    let pixels = images.first().map_or(0, |i| i.pixel_count());
    let mut bad = vec![false; pixels];
    for image in images.iter() {
        for plane in &image.channels {
            for (b, v) in bad.iter_mut().zip(plane) {
                *b |= !v.is_finite();
            }
        }
    }
    for image in images.iter_mut() {
        for plane in &mut image.channels {
            for (v, b) in plane.iter_mut().zip(&bad) {
                if *b {
                    *v = 0.0;
                }
            }
        }
    }
    bad.iter().filter(|b| **b).count()
}

/// Solve frames (RGB, in schedule order) already in memory.
pub fn solve(manifest: &Manifest, schedule: &Schedule, frames: &[Image], ambient: Option<&Image>) -> Result<Solved> {
    let first = frames.first().ok_or_else(|| Error::Invalid("no frames to solve".into()))?;
    let (width, height) = (first.width, first.height);
    if frames.len() != schedule.frames {
        return Err(Error::Invalid(format!("{} frames given, the schedule has {}", frames.len(), schedule.frames)));
    }
    for image in frames.iter().chain(ambient) {
        if (image.width, image.height) != (width, height) || image.channels.len() != 3 {
            return Err(Error::Invalid("frames must all be RGB images of one size".into()));
        }
    }
    let mut beta = Image::zeros(width, height, schedule.fixtures);
    let mut reflectance = Image::zeros(width, height, 3);
    let inputs: Vec<&[f32]> = frames.iter().flat_map(|f| f.channels.iter().map(Vec::as_slice)).collect();
    let ambient_planes: Option<Vec<&[f32]>> = ambient.map(|a| a.channels.iter().map(Vec::as_slice).collect());
    solve_planes(schedule, &inputs, ambient_planes.as_deref(), &mut beta.channels, &mut reflectance.channels);
    Ok(Solved {
        manifest: manifest.clone(),
        beta,
        reflectance,
        ambient: ambient.cloned(),
        lights: None,
        confidence: None,
    })
}

/// The kernel on bare planes: `frames[k * 3 + c]` is channel `c` of frame `k`, `ambient[c]`
/// the dark frame; writes `beta[i]` and `reflectance[c]`. All planes have one length.
pub fn solve_planes(
    schedule: &Schedule,
    frames: &[&[f32]],
    ambient: Option<&[&[f32]]>,
    beta: &mut [Vec<f32>],
    reflectance: &mut [Vec<f32>],
) {
    let n = schedule.fixtures;
    let outputs = chunk_planes_mut(beta.iter_mut().chain(reflectance.iter_mut()), CHUNK);
    outputs.into_par_iter().enumerate().for_each_init(Vec::new, |scratch, (chunk, mut out)| {
        let (start, len) = (chunk * CHUNK, out[0].len());
        let inputs = window(frames, start, len);
        let ambient = ambient.map(|a| window(a, start, len));
        let (betas, refl) = out.split_at_mut(n);
        solve_span(schedule, &inputs, ambient.as_deref(), betas, refl, scratch);
    });
}

/// The kernel on one span of pixels, serially (callers parallelise over spans): `frames[k * 3 + c]`
/// is channel `c` of frame `k` over the span, `ambient[c]` the dark frame; writes `beta[i]` and
/// `reflectance[c]`. `scratch` is grown as needed and can be reused from span to span. The
/// OpenFX plugin calls this on the rows of a render window, so it and the CLI share arithmetic.
pub fn solve_span(
    schedule: &Schedule,
    frames: &[&[f32]],
    ambient: Option<&[&[f32]]>,
    beta: &mut [&mut [f32]],
    reflectance: &mut [&mut [f32]],
    scratch: &mut Vec<f32>,
) {
    let (n, len) = (schedule.fixtures, reflectance[0].len());
    match (n, schedule.frames, ambient.is_some()) {
        (2, 2, false) => solve_fixed::<2, 2, false>(schedule, frames, ambient, beta, reflectance),
        (2, 2, true) => solve_fixed::<2, 2, true>(schedule, frames, ambient, beta, reflectance),
        (2, 3, false) => solve_fixed::<2, 3, false>(schedule, frames, ambient, beta, reflectance),
        (2, 3, true) => solve_fixed::<2, 3, true>(schedule, frames, ambient, beta, reflectance),
        (3, 3, false) => solve_fixed::<3, 3, false>(schedule, frames, ambient, beta, reflectance),
        (3, 3, true) => solve_fixed::<3, 3, true>(schedule, frames, ambient, beta, reflectance),
        _ => {
            scratch.resize((n + 1) * len, 0.0);
            solve_chunk(schedule, frames, ambient, beta, reflectance, &mut scratch[..(n + 1) * len])
        }
    }
}

/// One fused pass per pixel for schedule shapes known at compile time (the common rigs):
/// the same arithmetic as [`solve_chunk`], with every small loop unrolled.
fn solve_fixed<const N: usize, const K: usize, const AMBIENT: bool>(
    schedule: &Schedule,
    frames: &[&[f32]],
    ambient: Option<&[&[f32]]>,
    beta: &mut [&mut [f32]],
    reflectance: &mut [&mut [f32]],
) {
    let len = reflectance[0].len();
    let frames: [[&[f32]; 3]; K] = std::array::from_fn(|k| std::array::from_fn(|c| &frames[k * 3 + c][..len]));
    let dark: [&[f32]; 3] = std::array::from_fn(|c| ambient.map_or(&[][..], |a| &a[c][..len]));
    let fixed = schedule.fixed::<N, K>();
    let [refl_r, refl_g, refl_b] = reflectance else { unreachable!("three reflectance planes") };
    let refl: [&mut [f32]; 3] = [&mut refl_r[..len], &mut refl_g[..len], &mut refl_b[..len]];
    let mut beta_slices = beta.iter_mut();
    let beta: [&mut [f32]; N] = std::array::from_fn(|_| {
        let plane = beta_slices.next().expect("one β plane per fixture");
        &mut plane[..len]
    });
    for p in 0..len {
        let pixel: [[f32; 3]; K] = std::array::from_fn(|k| std::array::from_fn(|c| frames[k][c][p]));
        let a = if AMBIENT { [dark[0][p], dark[1][p], dark[2][p]] } else { [0.0; 3] };
        let (shares, s) = fixed.solve_pixel::<AMBIENT>(&pixel, a);
        for c in 0..3 {
            refl[c][p] = s[c];
        }
        for i in 0..N {
            beta[i][p] = shares[i];
        }
    }
}

/// A [`Schedule`] of `N` fixtures and `K` frames as fixed-size arrays, for [`FixedSchedule::solve_pixel`].
#[derive(Debug, Clone, Copy)]
pub struct FixedSchedule<const N: usize, const K: usize> {
    unmix: [[[f32; K]; N]; 3],
    dark_unmix: [[f32; N]; 3],
    weight: [f32; 3],
}

impl Schedule {
    /// This schedule's matrices as fixed-size arrays; panics unless it has `N` fixtures and `K` frames.
    pub fn fixed<const N: usize, const K: usize>(&self) -> FixedSchedule<N, K> {
        assert_eq!((self.fixtures, self.frames), (N, K), "the schedule's shape");
        FixedSchedule {
            unmix: std::array::from_fn(|c| std::array::from_fn(|i| std::array::from_fn(|k| self.unmix[c][i * K + k]))),
            dark_unmix: std::array::from_fn(|c| std::array::from_fn(|i| self.ambient[c][i])),
            weight: self.weight,
        }
    }
}

impl<const N: usize, const K: usize> FixedSchedule<N, K> {
    /// One pixel of the solve: its `K` frames (RGB) and, if `AMBIENT`, the dark frame → (β per
    /// fixture, `S`). The planar kernels and the OpenFX plugin's interleaved rows both call
    /// this, so every layout does the same arithmetic in the same order.
    #[inline(always)]
    #[allow(clippy::needless_range_loop)] // index notation mirrors the formulas
    pub fn solve_pixel<const AMBIENT: bool>(&self, frames: &[[f32; 3]; K], dark: [f32; 3]) -> ([f32; N], [f32; 3]) {
        let mut num = [0.0f32; N];
        let mut den = 0.0f32;
        let mut refl = [0.0f32; 3];
        for c in 0..3 {
            let mut x = [0.0f32; N];
            let mut s = 0.0f32;
            for i in 0..N {
                let mut v = if AMBIENT { -self.dark_unmix[c][i] * dark[c] } else { 0.0 };
                for k in 0..K {
                    v += self.unmix[c][i][k] * frames[k][c];
                }
                x[i] = v;
                s += v;
            }
            refl[c] = s;
            for i in 0..N {
                num[i] += self.weight[c] * s * x[i];
            }
            den += self.weight[c] * s * s;
        }
        let inv = if den > UNLIT { 1.0 / den } else { 0.0 };
        let mut shares = [0.0f32; N];
        let mut total = 0.0f32;
        for i in 0..N {
            shares[i] = (num[i] * inv).clamp(0.0, 1.0);
            total += shares[i];
        }
        let renorm = if total > 0.0 { 1.0 / total } else { 0.0 };
        let equal = 1.0 / N as f32;
        for share in shares.iter_mut() {
            *share = if total > 0.0 { *share * renorm } else { equal };
        }
        (shares, refl)
    }
}

fn solve_chunk(
    schedule: &Schedule,
    frames: &[&[f32]],
    ambient: Option<&[&[f32]]>,
    beta: &mut [&mut [f32]],
    reflectance: &mut [&mut [f32]],
    scratch: &mut [f32],
) {
    let (n, k) = (schedule.fixtures, schedule.frames);
    let len = reflectance[0].len();
    let (light, den) = scratch.split_at_mut(n * len);
    den.fill(0.0);
    for b in beta.iter_mut() {
        b.fill(0.0);
    }
    for c in 0..3 {
        let unmix = &schedule.unmix[c];
        let s = &mut *reflectance[c];
        s.fill(0.0);
        // X_i(c) for every fixture, and S(c) = Σ_i X_i(c).
        for i in 0..n {
            let x = &mut light[i * len..(i + 1) * len];
            x.fill(0.0);
            for f in 0..k {
                let coefficient = unmix[i * k + f];
                for (x, v) in x.iter_mut().zip(frames[f * 3 + c]) {
                    *x += coefficient * v;
                }
            }
            if let Some(ambient) = ambient {
                let coefficient = schedule.ambient[c][i];
                for (x, a) in x.iter_mut().zip(ambient[c]) {
                    *x -= coefficient * a;
                }
            }
            for (s, x) in s.iter_mut().zip(x.iter()) {
                *s += x;
            }
        }
        // Accumulate the weighted normal equations of X_i(c) = β_i S(c).
        let w = schedule.weight[c];
        if w == 0.0 {
            continue;
        }
        for i in 0..n {
            let x = &light[i * len..(i + 1) * len];
            for ((b, x), s) in beta[i].iter_mut().zip(x).zip(s.iter()) {
                *b += w * s * x;
            }
        }
        for (d, s) in den.iter_mut().zip(s.iter()) {
            *d += w * s * s;
        }
    }
    // β = num / den, clamped to [0, 1] and renormalised; unlit pixels get equal shares.
    for d in den.iter_mut() {
        *d = if *d > UNLIT { 1.0 / *d } else { 0.0 };
    }
    let total = &mut light[..len];
    total.fill(0.0);
    for b in beta.iter_mut() {
        for ((b, inv), t) in b.iter_mut().zip(den.iter()).zip(total.iter_mut()) {
            let v = (*b * inv).clamp(0.0, 1.0);
            *b = v;
            *t += v;
        }
    }
    let equal = 1.0 / n as f32;
    for b in beta.iter_mut() {
        for (b, t) in b.iter_mut().zip(total.iter()) {
            *b = if *t > 0.0 { *b / t } else { equal };
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::path::Path;

    /// The fused kernels and the general one are the same arithmetic.
    #[test]
    fn fused_and_general_kernels_agree() {
        for (frames, ambient) in [(2, false), (2, true), (3, false), (3, true)] {
            let colours = [[0.77, 0.11, 0.19], [0.07, 0.08, 0.23], [0.3, 0.6, 0.1]];
            let frame_json: Vec<_> = (0..frames)
                .map(|k| serde_json::json!({"image": format!("{k}.exr"), "emit": {"key": colours[k % 3], "fill": colours[(k + 1) % 3]}, "exposure": 1.0 + k as f32}))
                .collect();
            let text = serde_json::json!({"symlight": 1, "name": "t", "colorspace": "lin_rec709", "fixtures": ["key", "fill"], "frames": frame_json});
            let manifest = Manifest::parse(&text.to_string(), Path::new("t.json")).unwrap();
            let schedule = Schedule::compile(&manifest).unwrap();
            let len = 1000;
            let planes: Vec<Vec<f32>> = (0..frames * 3 + 3)
                .map(|p| (0..len).map(|i| ((i * 31 + p * 17) % 101) as f32 / 50.0).collect())
                .collect();
            let inputs: Vec<&[f32]> = planes[..frames * 3].iter().map(Vec::as_slice).collect();
            let dark: Vec<&[f32]> = planes[frames * 3..].iter().map(|p| &p[..]).collect();
            let dark = ambient.then_some(&dark[..]);
            let (mut beta, mut refl) = (vec![vec![0.0; len]; 2], vec![vec![0.0; len]; 3]);
            solve_planes(&schedule, &inputs, dark, &mut beta, &mut refl);
            let (mut beta2, mut refl2) = (vec![vec![0.0; len]; 2], vec![vec![0.0; len]; 3]);
            let mut b: Vec<&mut [f32]> = beta2.iter_mut().map(|v| &mut v[..]).collect();
            let mut r: Vec<&mut [f32]> = refl2.iter_mut().map(|v| &mut v[..]).collect();
            solve_chunk(&schedule, &inputs, dark, &mut b, &mut r, &mut vec![0.0; 3 * len]);
            for (x, y) in beta
                .iter()
                .flatten()
                .zip(beta2.iter().flatten())
                .chain(refl.iter().flatten().zip(refl2.iter().flatten()))
            {
                assert!((x - y).abs() <= 1e-5 * x.abs().max(1.0), "{frames} frames, ambient {ambient}: {x} vs {y}");
            }
        }
    }
}
