//! Fixture colours measured from grey-card frames, in the camera's space.
//!
//! Each calibration frame shows one fixture alone, in the colour it has in schedule frame `K`,
//! lighting a grey card that fills a region (default: the whole frame). Its colour is the mean
//! over the region, less the dark frame, divided by the card's reflectance. An OLAT set (every
//! fixture alone in every frame) calibrates every emit value; any not measured keeps the
//! manifest's (and is logged). A fixture's geometry (distance, angle to the card) scales all its
//! measured colours alike, which the solve absorbs (it is the same fixture in every frame).

use std::path::{Path, PathBuf};

use crate::colour::{ColourError, ColourSystem};
use crate::error::{Error, Result};
use crate::image::Image;
use crate::io;
use crate::manifest::{Capture, Emit, Manifest};
use crate::noise::NoiseModel;
use crate::noise_measure;

/// One calibration frame: fixture `fixture` alone, in its colour of schedule frame `frame`.
#[derive(Debug, Clone, PartialEq)]
pub struct Measurement {
    /// The schedule frame whose colour the fixture showed.
    pub frame: usize,
    /// The fixture, by name.
    pub fixture: String,
    /// The grey-card frame.
    pub file: PathBuf,
}

/// Where the card is and what it reflects.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Card {
    /// `x, y, width, height` of the card in the frames; `None`: the whole frame.
    pub region: Option<[usize; 4]>,
    /// The card's reflectance (0.18 for an 18% grey card).
    pub reflectance: f32,
}

/// The capture's manifest with each measured emit colour replaced by the measurement
/// (converted from the frames' space into the emit colours' space).
///
/// ```no_run
/// use symlight_core::calibrate::{calibrate, Card, Measurement};
/// use symlight_core::{colour::default_system, Capture};
///
/// let capture = Capture::load("shot010/capture.json".as_ref())?;
/// let key = Measurement { frame: 0, fixture: "key".into(), file: "cal/key.exr".into() };
/// let card = Card { region: Some([100, 80, 64, 64]), reflectance: 0.18 };
/// let calibrated = calibrate(&capture, &[key], Some("cal/dark.exr".as_ref()), card, default_system()?.as_ref())?;
/// # Ok::<(), symlight_core::Error>(())
/// ```
pub fn calibrate(
    capture: &Capture,
    measurements: &[Measurement],
    dark: Option<&Path>,
    card: Card,
    system: &dyn ColourSystem,
) -> Result<Manifest> {
    if !(card.reflectance > 0.0 && card.reflectance.is_finite()) {
        return Err(Error::Invalid("--card-reflectance must be a positive number".into()));
    }
    if measurements.is_empty() {
        return Err(Error::Invalid("give at least one --frame K:FIXTURE=FILE".into()));
    }
    let mut manifest = capture.manifest.clone();
    let at_manifest = |e: ColourError| Error::manifest(&capture.path, e.to_string());
    let frames_space = system.canonical(&manifest.colorspace).map_err(at_manifest)?;
    let emit_space =
        system.canonical(manifest.emit_colorspace.as_deref().unwrap_or(&manifest.colorspace)).map_err(at_manifest)?;
    let dark = dark.map(|d| card_mean(d, card.region)).transpose()?;
    for m in measurements {
        check_measurement(&capture.manifest, m)?;
        let mut colour = card_mean(&m.file, card.region)?;
        if let Some(dark) = dark {
            colour = [0, 1, 2].map(|c| colour[c] - dark[c]);
        }
        let mut pixel =
            Image { width: 1, height: 1, channels: colour.iter().map(|v| vec![v / card.reflectance]).collect() };
        system
            .convert_image(&mut pixel, &frames_space, &emit_space)
            .map_err(|e| Error::Invalid(format!("{frames_space} → {emit_space}: {e}")))?;
        let rgb = [0, 1, 2].map(|c| pixel.channels[c][0]);
        tracing::info!(frame = m.frame, fixture = %m.fixture, r = rgb[0], g = rgb[1], b = rgb[2], "measured");
        manifest.frames[m.frame].emit.insert(m.fixture.clone(), Emit::Rgb(rgb));
    }
    for (k, frame) in manifest.frames.iter().enumerate() {
        for fixture in frame.emit.keys() {
            if !measurements.iter().any(|m| m.frame == k && &m.fixture == fixture) {
                tracing::warn!(frame = k, fixture = %fixture, "not measured: keeps the manifest's colour");
            }
        }
    }
    Ok(manifest)
}

/// The sensor's noise, from two frames of the same light (the same shot taken twice, with
/// nothing changed: a flat patch, or the set): their difference over `region` (default: the
/// whole frame) is noise alone (see `crate::noise_measure`), measured in the capture space, as
/// the solve uses it. For the manifest's `noise`.
pub fn measure_noise(
    capture: &Capture,
    files: [&Path; 2],
    region: Option<[usize; 4]>,
    system: &dyn ColourSystem,
) -> Result<NoiseModel> {
    let manifest = &capture.manifest;
    let at_manifest = |e: ColourError| Error::manifest(&capture.path, e.to_string());
    let frames_space = system.canonical(&manifest.colorspace).map_err(at_manifest)?;
    let capture_space = manifest.capture_space(system, &capture.path)?.unwrap_or_else(|| frames_space.clone());
    let [a, b] = files.map(|file| -> Result<Image> {
        let mut image = crop(file, io::read_frame(file, None)?.image, region)?;
        system
            .convert_image(&mut image, &frames_space, &capture_space)
            .map_err(|e| Error::image(file, format!("{frames_space} → {capture_space}: {e}")))?;
        Ok(image)
    });
    let (a, b) = (a?, b?);
    if (a.width, a.height) != (b.width, b.height) {
        return Err(Error::image(
            files[1],
            format!("is {}×{}, the other noise frame {}×{}", b.width, b.height, a.width, a.height),
        ));
    }
    let white = manifest.white_level;
    let noise = noise_measure::from_repeat(&a, &b, white).ok_or_else(|| {
        Error::image(files[0], "too few samples above black and below white to measure the noise (a larger --region?)")
    })?;
    tracing::info!(read = noise.read, shot = noise.shot, "the noise, from two frames of the same light");
    Ok(noise)
}

/// The `region` of `image` (read from `path`, named in the error).
fn crop(path: &Path, image: Image, region: Option<[usize; 4]>) -> Result<Image> {
    let Some([x, y, w, h]) = region else { return Ok(image) };
    if w == 0 || h == 0 || x + w > image.width || y + h > image.height {
        return Err(Error::image(
            path,
            format!("the region {x},{y},{w},{h} is not inside the {}×{} frame", image.width, image.height),
        ));
    }
    let channels = image
        .channels
        .iter()
        .map(|plane| (y..y + h).flat_map(|row| plane[row * image.width + x..][..w].iter().copied()).collect())
        .collect();
    Ok(Image { width: w, height: h, channels })
}

/// A measurement must name a frame of the schedule and one of its fixtures.
fn check_measurement(manifest: &Manifest, m: &Measurement) -> Result<()> {
    if m.frame >= manifest.frames.len() {
        return Err(Error::Invalid(format!(
            "--frame {}:{}: the schedule has {} frames",
            m.frame,
            m.fixture,
            manifest.frames.len()
        )));
    }
    if !manifest.fixtures.contains(&m.fixture) {
        return Err(Error::Invalid(format!(
            "--frame {}:{}: no such fixture (fixtures: {})",
            m.frame,
            m.fixture,
            manifest.fixtures.join(", ")
        )));
    }
    Ok(())
}

/// The mean RGB of a calibration frame over the card's region.
pub fn card_mean(path: &Path, region: Option<[usize; 4]>) -> Result<[f32; 3]> {
    let image = io::read_frame(path, None)?.image;
    let [x, y, w, h] = region.unwrap_or([0, 0, image.width, image.height]);
    if w == 0 || h == 0 || x + w > image.width || y + h > image.height {
        return Err(Error::image(
            path,
            format!("the region {x},{y},{w},{h} is not inside the {}×{} frame", image.width, image.height),
        ));
    }
    let mut sum = [0.0f64; 3];
    for row in y..y + h {
        let span = row * image.width + x..row * image.width + x + w;
        for (total, plane) in sum.iter_mut().zip(&image.channels) {
            *total += plane[span.clone()].iter().map(|&v| f64::from(v)).sum::<f64>();
        }
    }
    let mean = sum.map(|s| (s / (w * h) as f64) as f32);
    if !mean.iter().all(|v| v.is_finite()) {
        return Err(Error::image(path, "the card region holds NaN or infinite samples"));
    }
    Ok(mean)
}
