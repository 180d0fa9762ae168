//! `symlight calibrate MANIFEST --frame K:FIXTURE=FILE... [--dark FILE] [--region X,Y,W,H]
//! [--card-reflectance R] -o OUT.json`: measure the fixtures' colours in camera space
//! ([`symlight_core::calibrate`] does the measuring).

use std::path::{Path, PathBuf};

use symlight_core::calibrate::{calibrate, Card, Measurement};
use symlight_core::colour::default_system;
use symlight_core::{io, Capture};

/// Parse `K:FIXTURE=FILE`.
pub fn parse_measurement(text: &str) -> Result<Measurement, String> {
    let (left, file) = text.split_once('=').ok_or("expected K:FIXTURE=FILE")?;
    let (frame, fixture) = left.split_once(':').ok_or("expected K:FIXTURE=FILE")?;
    let frame = frame.parse().map_err(|_| format!("{frame:?} is not a frame number"))?;
    Ok(Measurement { frame, fixture: fixture.to_string(), file: PathBuf::from(file) })
}

pub fn run(
    manifest: &Path,
    measurements: &[Measurement],
    dark: Option<&Path>,
    region: Option<[usize; 4]>,
    card_reflectance: f32,
    out: &Path,
) -> anyhow::Result<()> {
    let capture = Capture::load(manifest)?;
    let card = Card { region, reflectance: card_reflectance };
    let calibrated = calibrate(&capture, measurements, dark, card, default_system()?.as_ref())?;
    io::write_text(out, &(serde_json::to_string_pretty(&calibrated)? + "\n"))?;
    println!("{}", out.display());
    Ok(())
}
