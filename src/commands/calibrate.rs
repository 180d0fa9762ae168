//! `symlight calibrate MANIFEST [--frame K:FIXTURE=FILE...] [--noise A,B] [--dark FILE]
//! [--region X,Y,W,H] [--card-reflectance R] -o OUT.json`: measure the fixtures' colours in
//! camera space, and the sensor's noise ([`symlight_core::calibrate`] does the measuring).

use std::path::{Path, PathBuf};

use symlight_core::calibrate::{calibrate, measure_noise, Card, Measurement};
use symlight_core::colour::default_system;
use symlight_core::{io, Capture};

/// Parse `K:FIXTURE=FILE`.
pub fn parse_measurement(text: &str) -> Result<Measurement, String> {
    let (left, file) = text.split_once('=').ok_or("expected K:FIXTURE=FILE")?;
    let (frame, fixture) = left.split_once(':').ok_or("expected K:FIXTURE=FILE")?;
    let frame = frame.parse().map_err(|_| format!("{frame:?} is not a frame number"))?;
    Ok(Measurement { frame, fixture: fixture.to_string(), file: PathBuf::from(file) })
}

/// Parse `A,B` (two files).
pub fn parse_pair(text: &str) -> Result<[PathBuf; 2], String> {
    let (a, b) =
        text.split_once(',').filter(|(a, b)| !a.is_empty() && !b.is_empty()).ok_or("expected A,B: two files")?;
    Ok([PathBuf::from(a), PathBuf::from(b)])
}

pub fn run(
    manifest: &Path,
    measurements: &[Measurement],
    noise: Option<&[PathBuf; 2]>,
    dark: Option<&Path>,
    card: Card,
    out: &Path,
) -> anyhow::Result<()> {
    let capture = Capture::load(manifest)?;
    let system = default_system()?;
    let mut calibrated = match measurements {
        [] => capture.manifest.clone(),
        _ => calibrate(&capture, measurements, dark, card, system.as_ref())?,
    };
    if let Some([a, b]) = noise {
        calibrated.noise = Some(measure_noise(&capture, [a, b], card.region, system.as_ref())?);
    }
    io::write_text(out, &(serde_json::to_string_pretty(&calibrated)? + "\n"))?;
    println!("{}", out.display());
    Ok(())
}
