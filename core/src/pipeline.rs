//! The solve pipeline: the one place that knows the order of the stages.
//!
//! ```text
//! read → finite check → clip masks → capture space → align → flicker → solve (kernel)
//!      → noise model → denoise S → separate → β where clipped → Solved
//! ```
//!
//! Each step is a function of a few lines over `Frames`, calling one stage module
//! (`crate::align`, `crate::clip`, `crate::noise_estimate`, `crate::denoise`,
//! [`crate::separate`]) or kernel ([`crate::solve`]); none of those knows what runs before or
//! after it. [`solve_capture`] runs the whole pipeline on a capture on disk; [`estimate`] runs
//! the noise-aware part on frames already in memory (the benchmarks and the fidelity tests).

use std::path::PathBuf;

use crate::align::{self, Shift};
use crate::clip;
use crate::colour::{ColourError, ColourSystem};
use crate::error::{Error, Result};
use crate::image::Image;
use crate::io;
use crate::manifest::{Capture, ResolvedManifest};
use crate::noise::NoiseModel;
use crate::noise_estimate;
use crate::noise_measure::{self, NoiseSource};
use crate::schedule::Schedule;
use crate::separate::{self, Separation};
use crate::solve::solve_without_ambient;
use crate::solved::Solved;
use crate::tags;
use crate::unmix::{planes, FrameNoise, View};

/// Flicker gains closer to 1 than this are left alone.
const FLICKER: f32 = 2e-3;

/// Separated lights that deviate from the β model by less than this (relative to the brightest
/// `S`) add nothing a relight could show, and are not kept.
const LIGHTS_MATTER: f32 = 1e-4;

/// How [`solve_capture`] works. The default is the full pipeline, as `symlight solve` runs it.
#[derive(Debug, Clone)]
pub struct SolveOptions {
    /// Treat NaN/infinite pixels as unlit (counted and logged) instead of refusing the frame.
    pub allow_non_finite: bool,
    /// The working space, recorded in the solved capture for what comes after it: relit files
    /// are written in it and colours given by people are in it (default: the colour system's
    /// scene_linear role). The solve itself always runs in the capture space (see
    /// [`solve_capture`]).
    pub working_space: Option<String>,
    /// Keep the separated lights even where they add nothing to β and `S`.
    pub lights: bool,
    /// Estimate and undo the frames' translation and flicker gain against frame 0.
    pub align: bool,
    /// Filter `S` by the noise model (`crate::denoise`) instead of keeping each pixel's solve.
    pub denoise: bool,
    /// Where a frame's own colour tags (EXR `symlight:colorspace`, `chromaticities`) contradict
    /// the space the manifest declares for it, warn and use the manifest's, instead of refusing.
    pub trust_manifest: bool,
}

impl Default for SolveOptions {
    fn default() -> Self {
        SolveOptions {
            allow_non_finite: false,
            working_space: None,
            lights: false,
            align: true,
            denoise: true,
            trust_manifest: false,
        }
    }
}

/// How [`estimate`] works.
#[derive(Debug, Clone, Default)]
pub struct EstimateOptions {
    /// The sensor's noise (the manifest's); `None`: measured from the frames.
    pub noise: Option<NoiseModel>,
    /// Filter `S` by the noise model (`crate::denoise`).
    pub filter_reflectance: bool,
    /// Per frame, how its noise variance compares to the sensor's (1 as captured; less after
    /// alignment resampled it, `1/g²` after a flicker gain `g` was taken off); empty: all 1.
    pub frame_variance: Vec<f32>,
    /// Pixels clipped in some frame (`crate::clip`).
    pub clipped: Option<Vec<bool>>,
    /// The read noise a dark frame measured: the estimate's read noise is at least this.
    pub dark_read_noise: Option<f32>,
    /// Per frame, the variance its alignment's resampling may have added, per pixel and channel
    /// (`crate::align::undo_with_uncertainty`); `None` (or missing) for a frame not resampled.
    pub resampling: Vec<Option<Image>>,
}

/// A capture's frames on their way through the pipeline, with what each stage learnt of them.
struct Frames {
    images: Vec<Image>,
    ambient: Option<Image>,
    /// Per frame (then the ambient frame), the file it came from.
    paths: Vec<PathBuf>,
    /// Per frame, the translation undone against frame 0.
    shifts: Vec<Shift>,
    /// Per frame, the flicker gain taken off.
    gains: Vec<f32>,
    /// Per frame, the variance resampling added (aligned frames only).
    resampling: Vec<Option<Image>>,
    /// Per frame (then the ambient frame), whether it came from an 8-bit file.
    eight_bit: Vec<bool>,
    /// Per pixel, the channels clipped in some frame (bit `c`), if the frames clip.
    clipped_channels: Option<Vec<u8>>,
    /// The noise measured from repeated frames or the dark frame, and where it came from.
    measured_noise: Option<(NoiseModel, NoiseSource)>,
}

/// Read a capture's frames from disk, convert them into the capture space and solve.
///
/// The capture space is the one the fixture colours were measured in (the manifest's
/// `emit_colorspace`, else its `colorspace`): the light a pixel receives is per sensor channel
/// `β·L1 + (1 − β)·L2` only in that space's channels, so a capture solved in any other space is
/// inexact. β, `S` and the separated lights are in it (`solved.manifest.colorspace`); the working
/// space is recorded beside them ([`Solved::working_space`]). Colours given in an encoded space
/// (a log or display encoding, which no light is measured in) solve in the working space.
///
/// ```no_run
/// use symlight_core::{colour::default_system, io, solve_capture, Capture, SolveOptions};
///
/// let capture = Capture::load("shot010/capture.json".as_ref())?;
/// let system = default_system()?;
/// let solved = solve_capture(&capture, system.as_ref(), &SolveOptions::default())?;
/// let tag = io::Tag::for_space(system.as_ref(), &solved.manifest.colorspace);
/// io::write_solved("shot010.solved.exr".as_ref(), &solved, &tag, "Raw", &io::SolvedFile::default())?;
/// # Ok::<(), symlight_core::Error>(())
/// ```
pub fn solve_capture(capture: &Capture, system: &dyn ColourSystem, options: &SolveOptions) -> Result<Solved> {
    let (working, resolved) = resolve(capture, system, options)?;
    let capture_space = resolved.colorspace.clone();
    let schedule = Schedule::compile(&resolved).map_err(|e| Error::manifest(&capture.path, e.to_string()))?;
    let mut frames = read_frames(capture, options)?;
    let frame_masks = clip_masks(capture, &frames);
    let mixes_channels = to_capture_space(capture, system, (&capture_space, options.trust_manifest), &mut frames)?;
    if capture.manifest.noise.is_none() {
        let white = frame_masks.as_ref().filter(|_| !mixes_channels).map(|(level, _)| *level);
        frames.measured_noise = measure_noise(&resolved, &frames, white);
    }
    if options.align && frames.images.len() >= 2 {
        align_frames(&schedule, &mut frames);
        undo_flicker(&schedule, &resolved, &mut frames);
    }
    if let Some((level, masks)) = frame_masks {
        let merged = merge_clip_masks(&masks, &frames, mixes_channels);
        let source = if capture.manifest.white_level.is_some() { "the manifest's" } else { "detected" };
        let clipped = merged.iter().filter(|b| **b != 0).count();
        tracing::info!(white_level = level, source, clipped, "clipped pixels are masked");
        frames.clipped_channels = Some(merged);
    }
    // The frames' own ambient frame is moved into the result at the end, not copied.
    let mut solved = solve_without_ambient(&resolved, &schedule, &frames.images, frames.ambient.as_ref())?;
    solved.working_space = Some(working);
    let separation = estimate(
        &schedule,
        &frames.images,
        frames.ambient.as_ref(),
        &solved.beta,
        &mut solved.reflectance,
        &estimate_options(capture, &frames, options),
    );
    let used = separation.deviation > LIGHTS_MATTER;
    tracing::info!(
        read_noise = separation.noise.read,
        shot_noise = separation.noise.shot,
        deviation = separation.deviation,
        lights = used || options.lights,
        "per-channel separation"
    );
    solved.manifest = solved.manifest.clone().with_noise(separation.noise);
    let Separation { mut lights, mut beta_sigma, unusable, .. } = separation;
    if unusable.iter().any(|m| *m) {
        measure_unusable(&schedule, &frames, &unusable, &mut solved);
        mark_unusable(&unusable, &solved, &mut lights, &mut beta_sigma);
    }
    solved.beta_sigma = Some(beta_sigma);
    if used || options.lights {
        solved.lights = Some(lights);
    }
    solved.ambient = frames.ambient.take();
    Ok(solved)
}

/// The working space, and the manifest with every colour in the capture space.
fn resolve(capture: &Capture, system: &dyn ColourSystem, options: &SolveOptions) -> Result<(String, ResolvedManifest)> {
    let manifest = &capture.manifest;
    let working = match &options.working_space {
        Some(name) => system.canonical(name).map_err(|e| Error::Invalid(format!("--working-space: {e}")))?,
        None => system
            .default_working_space(&manifest.colorspace)
            .map_err(|e| Error::manifest(&capture.path, format!("/colorspace: {e}")))?,
    };
    let capture_space = match manifest.capture_space(system, &capture.path)? {
        Some(space) => space,
        None => {
            tracing::warn!(working = %working,
                "the fixture colours are given in an encoded colour space; solving in the working space (give emit_colorspace, the linear space they were measured in, for an exact solve)");
            working.clone()
        }
    };
    let resolved = manifest.in_working_space(system, &capture_space, &capture.path)?;
    Ok((working, resolved))
}

/// The frames as stored, refused (or their non-finite pixels zeroed, if allowed) when a sample
/// is NaN or infinite.
fn read_frames(capture: &Capture, options: &SolveOptions) -> Result<Frames> {
    let read = io::read_capture_frames(capture)?;
    let count = read.images.len();
    let mut frames = Frames {
        images: read.images,
        ambient: read.ambient,
        paths: read.paths,
        shifts: vec![Shift::default(); count],
        gains: vec![1.0; count],
        resampling: vec![None; count],
        eight_bit: read.formats.iter().map(|f| f == "uint8").collect(),
        clipped_channels: None,
        measured_noise: None,
    };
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
        let (huge, first) = image.count_where(|v| v.is_finite() && v.abs() > MAX_SAMPLE);
        if huge > 0 && !options.allow_non_finite {
            let (x, y) = first.unwrap_or_default();
            return Err(Error::image(
                path,
                format!("{huge} samples are beyond ±{MAX_SAMPLE:e} (first at pixel {x},{y}), not a plausible scene-linear value (a corrupt frame?); fix it or pass --allow-non-finite to treat them as unlit"),
            ));
        }
        invalid += count + huge;
    }
    if invalid > 0 {
        let pixels = zero_non_finite_pixels(frames.images.iter_mut().chain(frames.ambient.as_mut()));
        tracing::warn!(pixels, "pixels with NaN, infinite or out-of-range samples are treated as unlit");
    }
    Ok(frames)
}

/// Per frame, its clipped channels, judged on the values as stored, before any colour
/// conversion (per frame, so each frame's mask can follow its alignment).
fn clip_masks(capture: &Capture, frames: &Frames) -> Option<(f32, Vec<Vec<u8>>)> {
    let stored: Vec<&Image> = frames.images.iter().collect();
    let declared = capture.manifest.white_level;
    let level = clip::white_level(&stored, declared)?;
    Some((level, stored.iter().map(|f| clip::clipped_channels(&[f], level)).collect()))
}

/// Convert every frame into the capture space; returns whether any conversion mixed channels
/// (then one clipped channel taints all).
fn to_capture_space(
    capture: &Capture,
    system: &dyn ColourSystem,
    (target, trust_manifest): (&str, bool),
    frames: &mut Frames,
) -> Result<bool> {
    let manifest = &capture.manifest;
    let at_manifest = |pointer: &str, e: ColourError| Error::manifest(&capture.path, format!("{pointer}: {e}"));
    let mut mixes_channels = false;
    let images = frames.images.iter_mut().chain(frames.ambient.as_mut());
    for (k, ((image, path), eight_bit)) in images.zip(&frames.paths).zip(&frames.eight_bit).enumerate() {
        let (pointer, name) = match manifest.frames.get(k).and_then(|f| f.colorspace.as_deref()) {
            Some(name) => (format!("/frames/{k}/colorspace"), name),
            None => ("/colorspace".to_string(), manifest.colorspace.as_str()),
        };
        let space = system.canonical(name).map_err(|e| at_manifest(&pointer, e))?;
        tags::check_frame(path, &space, (&capture.path, &pointer), system, trust_manifest)?;
        if *eight_bit && system.is_linear(&space) {
            tracing::warn!(file = %path.display(), colorspace = %space,
                "an 8-bit frame declared scene-linear ({pointer}): 8-bit files are almost always display-encoded (e.g. srgb_tx), and linear 8-bit bands in the shadows");
        }
        mixes_channels |= space != target;
        system
            .convert_image(image, &space, target)
            .map_err(|e| Error::image(path, format!("{space} → {target}: {e}")))?;
    }
    tracing::info!(capture_space = %target, colour = %system.describe(), "frames in the capture space");
    Ok(mixes_channels)
}

/// The noise, where the capture holds a witness of it: two frames under the same colours and
/// exposure, else the dark frame (see `crate::noise_measure`). On the frames in the capture
/// space, before alignment resamples them; `white` is the clip level where it still applies.
fn measure_noise(
    resolved: &ResolvedManifest,
    frames: &Frames,
    white: Option<f32>,
) -> Option<(NoiseModel, NoiseSource)> {
    let same = |j: usize, k: usize| {
        let (a, b) = (&resolved.frames[j], &resolved.frames[k]);
        a.exposure == b.exposure && (0..resolved.fixtures.len()).all(|i| resolved.emit(j, i) == resolved.emit(k, i))
    };
    let count = frames.images.len();
    let repeat = (0..count).flat_map(|j| (j + 1..count).map(move |k| (j, k))).find(|&(j, k)| same(j, k));
    if let Some((j, k)) = repeat {
        if let Some(noise) = noise_measure::from_repeat(&frames.images[j], &frames.images[k], white) {
            tracing::info!(frames = ?(j, k), "frames {j} and {k} are under the same colours: the noise is measured from their difference");
            return Some((noise, NoiseSource::RepeatedFrames));
        }
    }
    let dark = frames.ambient.as_ref()?;
    let read = noise_measure::read_noise_from_dark(dark, white)?;
    Some((NoiseModel { read, shot: 0.0 }, NoiseSource::DarkFrame))
}

/// Undo each frame's translation against frame 0, keeping what resampling added to its noise.
fn align_frames(schedule: &Schedule, frames: &mut Frames) {
    frames.shifts = align::estimate(schedule, &frames.images, frames.ambient.as_ref());
    for (k, shift) in frames.shifts.iter().enumerate().filter(|(_, s)| s.matters()) {
        tracing::warn!(frame = k, dx = shift.dx, dy = shift.dy, file = %frames.paths[k].display(),
            "the camera moved between frames: frame {k} is {:.2}, {:.2} px off frame 0; aligned (--no-align to keep it)", shift.dx, shift.dy);
        frames.resampling[k] = Some(align::undo_with_uncertainty(&mut frames.images[k], *shift));
    }
}

/// Take off each frame's flicker gain (its brightness against what the schedule says).
fn undo_flicker(schedule: &Schedule, resolved: &ResolvedManifest, frames: &mut Frames) {
    let exposure: Vec<f32> = resolved.frames.iter().map(|f| f.exposure).collect();
    let measured =
        align::flicker(schedule, |k, i| resolved.emit(k, i), &exposure, &frames.images, frames.ambient.as_ref());
    for (k, gain) in measured.iter().enumerate().filter(|(_, g)| (**g - 1.0).abs() > FLICKER) {
        tracing::warn!(frame = k, gain, file = %frames.paths[k].display(),
            "frame {k} is {gain:.4}× as bright as the schedule says (flicker or exposure drift); corrected (--no-align to keep it)");
        let image = std::mem::replace(&mut frames.images[k], Image::zeros(0, 0, 0));
        frames.images[k] = image.scaled(1.0 / gain);
        frames.resampling[k] = frames.resampling[k].take().map(|u| u.scaled(1.0 / (gain * gain)));
        frames.gains[k] = *gain;
    }
}

/// The frames' clip masks, each moved with its frame's alignment, merged per pixel.
fn merge_clip_masks(masks: &[Vec<u8>], frames: &Frames, mixes_channels: bool) -> Vec<u8> {
    let (width, height) = (frames.images[0].width, frames.images[0].height);
    let mut all = vec![0u8; width * height];
    for (mask, shift) in masks.iter().zip(&frames.shifts) {
        let mask = if shift.matters() { align::undo_mask(mask, width, height, *shift) } else { mask.clone() };
        for (a, m) in all.iter_mut().zip(mask) {
            *a |= if mixes_channels && m != 0 { 0b111 } else { m };
        }
    }
    all
}

/// What the noise-aware estimate needs to know of the frames.
fn estimate_options(capture: &Capture, frames: &Frames, options: &SolveOptions) -> EstimateOptions {
    let frame_variance =
        frames.shifts.iter().zip(&frames.gains).map(|(shift, gain)| shift.noise_variance() / (gain * gain)).collect();
    let measured = frames.measured_noise.filter(|(_, source)| *source == NoiseSource::RepeatedFrames);
    let source = match (capture.manifest.noise, &measured, &frames.measured_noise) {
        (Some(_), _, _) => NoiseSource::Manifest,
        (None, Some(_), _) => NoiseSource::RepeatedFrames,
        (None, None, Some((_, source))) => *source,
        (None, None, None) => NoiseSource::Estimated,
    };
    tracing::info!(source = source.describe(), "the noise model");
    EstimateOptions {
        noise: capture.manifest.noise.or(measured.map(|(noise, _)| noise)),
        dark_read_noise: frames
            .measured_noise
            .filter(|(_, source)| *source == NoiseSource::DarkFrame)
            .map(|(noise, _)| noise.read),
        filter_reflectance: options.denoise,
        frame_variance,
        clipped: frames.clipped_channels.as_ref().map(|bits| bits.iter().map(|b| *b != 0).collect()),
        resampling: frames.resampling.clone(),
    }
}

/// β where some frame clipped or no light reaches: measured from the surviving channels where
/// some survive; filled from the surroundings (which now include those) where none does.
fn measure_unusable(schedule: &Schedule, frames: &Frames, unusable: &[bool], solved: &mut Solved) {
    let measured = match &frames.clipped_channels {
        Some(bits) => clip::solve_surviving_channels(
            schedule,
            &frames.images,
            frames.ambient.as_ref(),
            bits,
            &solved.reflectance,
            &mut solved.beta,
        ),
        None => vec![false; unusable.len()],
    };
    let unmeasured: Vec<bool> = unusable.iter().zip(&measured).map(|(m, s)| *m && !*s).collect();
    tracing::info!(
        from_surviving_channels = measured.iter().filter(|m| **m).count(),
        filled = unmeasured.iter().filter(|m| **m).count(),
        "β where frames clipped or no light reaches"
    );
    clip::fill_beta(&mut solved.beta, &unmeasured);
}

/// At unusable pixels the lights fall back to the β model and β's uncertainty is 1.
fn mark_unusable(unusable: &[bool], solved: &Solved, lights: &mut Image, beta_sigma: &mut Image) {
    for (p, _) in unusable.iter().enumerate().filter(|(_, m)| **m) {
        beta_sigma.channels[0][p] = 1.0;
        for (i, beta) in solved.beta.channels.iter().enumerate() {
            for c in 0..3 {
                lights.channels[3 * i + c][p] = beta[p] * solved.reflectance.channels[c][p];
            }
        }
    }
}

/// Frame samples beyond this magnitude are taken for corruption, like NaN: no camera or render
/// gives them, and squared (as the noise model and the filters do) they overflow a float.
const MAX_SAMPLE: f32 = 1e9;

/// A sample no frame can hold: NaN, infinite, or beyond [`MAX_SAMPLE`].
fn implausible(v: f32) -> bool {
    !v.is_finite() || v.abs() > MAX_SAMPLE
}

/// Set every sample of a pixel to 0 in every image where any image has an implausible sample
/// there (NaN, infinite, or beyond [`MAX_SAMPLE`]); returns how many pixels that was.
fn zero_non_finite_pixels<'a>(images: impl Iterator<Item = &'a mut Image>) -> usize {
    let mut images: Vec<&mut Image> = images.collect();
    let pixels = images.first().map_or(0, |i| i.pixel_count());
    let mut bad = vec![false; pixels];
    for image in images.iter() {
        for plane in &image.channels {
            for (b, v) in bad.iter_mut().zip(plane) {
                *b |= implausible(*v);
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

/// The noise-aware estimate of a solved capture, in order: the noise model (given, or measured
/// from the frames on the β model's residual, before anything is filtered), then, strip by strip
/// of rows, `S` filtered by it (see `crate::denoise`; `reflectance` is replaced) and each
/// fixture's light separated around the filtered β model. Only the outputs are image-sized.
///
/// ```
/// use symlight_core::scene::{compose, render, SceneSpec};
/// use symlight_core::{estimate, solve, EstimateOptions, NoiseModel, ResolvedManifest, Schedule};
///
/// let (key, fill) = ([0.77, 0.11, 0.19], [0.07, 0.08, 0.23]);
/// let manifest = ResolvedManifest::parse(&serde_json::json!({
///     "symlight": 1, "name": "doc", "colorspace": "ACEScg", "fixtures": ["key", "fill"],
///     "frames": [{"image": "A.exr", "emit": {"key": key, "fill": fill}},
///                {"image": "B.exr", "emit": {"key": fill, "fill": key}}]
/// }).to_string(), "doc.json".as_ref())?;
/// let scene = render(&SceneSpec::two_fixtures(48, 32, 1));
/// let frames = [compose(&scene, &[key, fill], false, 1.0), compose(&scene, &[fill, key], false, 1.0)];
/// let schedule = Schedule::compile(&manifest)?;
/// let mut solved = solve(&manifest, &schedule, &frames, None)?;
/// let options = EstimateOptions { noise: Some(NoiseModel::default()), filter_reflectance: true, ..Default::default() };
/// let separation = estimate(&schedule, &frames, None, &solved.beta, &mut solved.reflectance, &options);
/// assert_eq!(separation.lights.channels.len(), 6); // R, G, B of each fixture's own light
/// # Ok::<(), symlight_core::Error>(())
/// ```
pub fn estimate(
    schedule: &Schedule,
    frames: &[Image],
    ambient: Option<&Image>,
    beta: &Image,
    reflectance: &mut Image,
    options: &EstimateOptions,
) -> Separation {
    let (mut separation, mut filtered) = (Separation::empty(), Image::zeros(0, 0, 0));
    estimate_into(schedule, frames, ambient, beta, reflectance, options, &mut separation, &mut filtered);
    if options.filter_reflectance {
        *reflectance = filtered;
    }
    separation
}

/// [`estimate`] into the planes of an earlier estimate (`out`'s, and with
/// `filter_reflectance` the filtered `S` into `filtered`, `reflectance` left as it is), made
/// where they are not that size yet. As the solve and the relight write into their caller's
/// planes, so that estimates one after another (the bench's, a loop over a camera's sets) do
/// not each pay for fresh pages: at 4K the outputs are 330 MB the kernel faults in and zeroes
/// on first touch, 7% of an estimate's CPU.
#[allow(clippy::too_many_arguments)] // `estimate`'s inputs, and the two outputs it returns
pub fn estimate_into(
    schedule: &Schedule,
    frames: &[Image],
    ambient: Option<&Image>,
    beta: &Image,
    reflectance: &Image,
    options: &EstimateOptions,
    out: &mut Separation,
    filtered: &mut Image,
) {
    let scale: Vec<f32> = (0..frames.len()).map(|k| options.frame_variance.get(k).copied().unwrap_or(1.0)).collect();
    let resampling: Vec<Option<&Image>> =
        (0..frames.len()).map(|k| options.resampling.get(k).and_then(Option::as_ref)).collect();
    let frame_noise = FrameNoise { scale: &scale, resampling: &resampling };
    let (inputs, ambient_planes) = (planes(frames), ambient.map(|a| planes(std::slice::from_ref(a))));
    let view =
        View { schedule, frames: &inputs, ambient: ambient_planes.as_deref(), noise: frame_noise, beta, reflectance };
    let noise = options.noise.unwrap_or_else(|| {
        let estimated = noise_estimate::measure(&view, options.clipped.as_deref());
        match options.dark_read_noise {
            Some(read) => NoiseModel { read: estimated.read.max(read), ..estimated },
            None => estimated,
        }
    });
    // Pixels without a usable measurement: clipped in some frame, or no light above the noise.
    // Into the last estimate's flags where `out` holds them (their allocation reused, as the
    // lights' planes are).
    let mut unusable = std::mem::take(&mut out.unusable);
    clip::too_dark_into(reflectance, 3.0 * noise.read, &mut unusable);
    if let Some(clipped) = &options.clipped {
        unusable.iter_mut().zip(clipped).for_each(|(u, c)| *u |= *c);
    }
    let filtered = options.filter_reflectance.then_some(filtered);
    separate::estimate_by_strips(&view, noise, filtered, Some(&unusable), out);
    out.unusable = unusable;
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::rng::Rng;
    use crate::unmix::planes;

    fn swap() -> Schedule {
        let text = serde_json::json!({"symlight": 1, "name": "t", "colorspace": "ACEScg", "fixtures": ["key", "fill"],
            "frames": [{"image": "A.exr", "emit": {"key": [0.77, 0.11, 0.19], "fill": [0.07, 0.08, 0.23]}},
                       {"image": "B.exr", "emit": {"key": [0.07, 0.08, 0.23], "fill": [0.77, 0.11, 0.19]}}]});
        Schedule::compile(&ResolvedManifest::parse(&text.to_string(), "t.json".as_ref()).unwrap()).unwrap()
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

    /// A channel the schedule does not tell the fixtures apart in (both lights' green the same)
    /// keeps the β model there, `X_i = β_i S`, bit for bit, while the channels it does separate
    /// are estimated from the windows as usual.
    #[test]
    fn a_channel_the_schedule_does_not_separate_keeps_the_beta_model() {
        let text = serde_json::json!({"symlight": 1, "name": "t", "colorspace": "ACEScg", "fixtures": ["key", "fill"],
            "frames": [{"image": "A.exr", "emit": {"key": [0.77, 0.11, 0.19], "fill": [0.07, 0.11, 0.23]}},
                       {"image": "B.exr", "emit": {"key": [0.07, 0.11, 0.23], "fill": [0.77, 0.11, 0.19]}}]});
        let schedule =
            Schedule::compile(&ResolvedManifest::parse(&text.to_string(), "t.json".as_ref()).unwrap()).unwrap();
        assert_eq!(schedule.separable, [true, false, true]);
        let (width, height, mut rng) = (23, 17, Rng(31));
        let mut frame = || Image {
            width,
            height,
            channels: (0..3)
                .map(|_| (0..width * height).map(|_| 0.3 * (1.0 + 0.2 * rng.gaussian())).collect())
                .collect(),
        };
        let frames = [frame(), frame()];
        let (mut beta, mut reflectance) = (Image::zeros(width, height, 2), Image::zeros(width, height, 3));
        crate::solve::solve_planes(&schedule, &planes(&frames), None, &mut beta.channels, &mut reflectance.channels);
        let options = EstimateOptions {
            noise: Some(NoiseModel { read: 0.01, shot: 0.001 }),
            filter_reflectance: true,
            ..Default::default()
        };
        let separation = estimate(&schedule, &frames, None, &beta, &mut reflectance, &options);
        for i in 0..2 {
            for (p, green) in separation.lights.channels[3 * i + 1].iter().enumerate() {
                let model = beta.channels[i][p] * reflectance.channels[1][p];
                assert_eq!(green.to_bits(), model.to_bits(), "fixture {i}'s green at {p}");
            }
            let red = &separation.lights.channels[3 * i];
            let moved = (0..width * height).filter(|&p| red[p] != beta.channels[i][p] * reflectance.channels[0][p]);
            assert!(moved.count() > 0, "fixture {i}'s red is the β model everywhere: nothing separated");
        }
    }
}
