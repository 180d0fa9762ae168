//! `symlight calibrate MANIFEST --frame K:FIXTURE=FILE... [--dark FILE] [--region X,Y,W,H]
//! [--card-reflectance R] -o OUT.json`: measure the fixtures' colours in camera space.
//!
//! Each calibration frame shows one fixture alone, in the colour it has in schedule frame `K`,
//! lighting a grey card that fills `--region` (default: the whole frame). Its colour is the mean
//! over the region, less the dark frame, divided by the card's reflectance. An OLAT set (every
//! fixture alone in every frame) calibrates every emit value; any not measured keeps the
//! manifest's (and is listed). A fixture's geometry (distance, angle to the card) scales all its
//! measured colours alike, which the solve absorbs (it is the same fixture in every frame).

use std::path::{Path, PathBuf};

use anyhow::{bail, Context};
use symlight_core::colour::default_system;
use symlight_core::manifest::{Capture, Emit};
use symlight_core::{io, Image};

/// One `--frame K:FIXTURE=FILE`.
#[derive(Debug, Clone)]
pub struct Measurement {
    frame: usize,
    fixture: String,
    file: PathBuf,
}

/// Parse `K:FIXTURE=FILE`.
pub fn parse_measurement(text: &str) -> Result<Measurement, String> {
    let (left, file) = text.split_once('=').ok_or("expected K:FIXTURE=FILE")?;
    let (frame, fixture) = left.split_once(':').ok_or("expected K:FIXTURE=FILE")?;
    let frame = frame.parse().map_err(|_| format!("{frame:?} is not a frame number"))?;
    Ok(Measurement { frame, fixture: fixture.to_string(), file: PathBuf::from(file) })
}

pub fn run(
    manifest_path: &Path,
    measurements: &[Measurement],
    dark: Option<&Path>,
    region: Option<[usize; 4]>,
    card: f32,
    out: &Path,
) -> anyhow::Result<()> {
    anyhow::ensure!(card > 0.0 && card.is_finite(), "--card-reflectance must be a positive number");
    anyhow::ensure!(!measurements.is_empty(), "give at least one --frame K:FIXTURE=FILE");
    let capture = Capture::load(manifest_path)?;
    let mut manifest = capture.manifest.clone();
    let system = default_system()?;
    let frames_space = system.canonical(&manifest.colorspace).map_err(anyhow::Error::msg)?;
    let emit_space = system
        .canonical(manifest.emit_colorspace.as_deref().unwrap_or(&manifest.colorspace))
        .map_err(anyhow::Error::msg)?;
    let dark = dark.map(|d| read_card(d, region)).transpose()?;
    for m in measurements {
        let frame = manifest.frames.get_mut(m.frame).with_context(|| {
            format!("--frame {}:{}: the schedule has {} frames", m.frame, m.fixture, capture.manifest.frames.len())
        })?;
        if !capture.manifest.fixtures.contains(&m.fixture) {
            bail!(
                "--frame {}:{}: no such fixture (fixtures: {})",
                m.frame,
                m.fixture,
                capture.manifest.fixtures.join(", ")
            );
        }
        let mut colour = read_card(&m.file, region)?;
        if let Some(dark) = dark {
            colour = [0, 1, 2].map(|c| colour[c] - dark[c]);
        }
        let mut pixel = Image { width: 1, height: 1, channels: colour.iter().map(|v| vec![v / card]).collect() };
        system
            .convert_image(&mut pixel, &frames_space, &emit_space)
            .map_err(|e| anyhow::anyhow!("{frames_space} → {emit_space}: {e}"))?;
        let rgb = [0, 1, 2].map(|c| pixel.channels[c][0]);
        tracing::info!(frame = m.frame, fixture = %m.fixture, r = rgb[0], g = rgb[1], b = rgb[2], "measured");
        frame.emit.insert(m.fixture.clone(), Emit::Rgb(rgb));
    }
    for (k, frame) in manifest.frames.iter().enumerate() {
        for fixture in frame.emit.keys() {
            if !measurements.iter().any(|m| m.frame == k && &m.fixture == fixture) {
                tracing::warn!(frame = k, fixture = %fixture, "not measured: keeps the manifest's colour");
            }
        }
    }
    let text = serde_json::to_string_pretty(&manifest)? + "\n";
    io::write_atomically(out, |f| {
        std::io::Write::write_all(f, text.as_bytes()).map_err(|e| symlight_core::Error::Invalid(e.to_string()))
    })?;
    println!("{}", out.display());
    Ok(())
}

/// The mean RGB of a calibration frame over the card's region.
fn read_card(path: &Path, region: Option<[usize; 4]>) -> anyhow::Result<[f32; 3]> {
    let image = io::read_frame(path, None)?.image;
    let [x, y, w, h] = region.unwrap_or([0, 0, image.width, image.height]);
    if w == 0 || h == 0 || x + w > image.width || y + h > image.height {
        bail!(
            "{}: the region {x},{y},{w},{h} is not inside the {}×{} frame",
            path.display(),
            image.width,
            image.height
        );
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
        bail!("{}: the card region holds NaN or infinite samples", path.display());
    }
    Ok(mean)
}
