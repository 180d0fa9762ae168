//! `symlight ingest MANIFEST.json --out DIR [--looks LOOKS.json]`: the whole per-capture job.
//!
//! Writes `DIR/<name>/`: `<name>.exr` (solved), `<name>.capture.json` (the manifest as given),
//! `<name>.png` (the captured look), `<name>.<look>.png` per look, `<name>.beta.png`, and last
//! `<name>.usda` (the light rig), so a rig on disk means a complete ingest. Every file is written
//! to a temporary name and renamed into place.

use std::fs;
use std::path::Path;

use anyhow::Context;
use symlight_core::colour::{default_system, ColourSystem};
use symlight_core::io;
use symlight_core::looks::{self, NamedLook};
use symlight_core::relight::{relight, Look};
use symlight_core::solve::SolveOptions;
use symlight_core::{Image, Solved};
use symlight_usd::{write_rig, Light, LookColours, Rig, CAPTURED};

/// The rig's rendering space: UsdLux colours are linear, and ACES shows render in ACEScg.
const RENDERING_SPACE: &str = "ACEScg";

pub fn run(manifest: &Path, out: &Path, looks_file: Option<&Path>, options: SolveOptions) -> anyhow::Result<()> {
    let capture = symlight_core::manifest::Capture::load(manifest)?;
    let dir = out.join(&capture.manifest.name);
    ingest_into(manifest, &dir, looks_file, &options)?;
    println!("{}", dir.display());
    Ok(())
}

/// The per-capture job, writing every output into `dir` (the watcher's staging folder, or
/// `OUT/<name>/`).
pub fn ingest_into(
    manifest: &Path,
    dir: &Path,
    looks_file: Option<&Path>,
    options: &SolveOptions,
) -> anyhow::Result<()> {
    let system = default_system()?;
    let system = system.as_ref();
    let solved = super::solve::solve_manifest(manifest, system, options)?;
    let name = solved.manifest.name.clone();
    let mut looks = vec![NamedLook { name: CAPTURED.into(), look: Look::captured(&solved.manifest) }];
    if let Some(file) = looks_file {
        looks.extend(looks::load(file, &solved.manifest, system)?);
    }
    fs::create_dir_all(dir).with_context(|| format!("cannot create {}", dir.display()))?;

    super::solve::write_solved(&dir.join(format!("{name}.exr")), &solved, system)?;
    let manifest_copy = dir.join(format!("{name}.capture.json"));
    let text = fs::read(manifest).with_context(|| format!("cannot read {}", manifest.display()))?;
    io::write_atomically(&manifest_copy, |f| {
        std::io::Write::write_all(f, &text).map_err(|e| symlight_core::Error::Invalid(e.to_string()))
    })?;
    write_previews(dir, &name, &solved, &looks, system)?;
    let rig = rig(&solved, &looks, system)?;
    let usda = dir.join(format!("{name}.usda"));
    write_rig(&usda, &rig)?;
    tracing::info!(capture = %name, folder = %dir.display(), looks = looks.len(), "ingested");
    Ok(())
}

fn write_previews(
    dir: &Path,
    name: &str,
    solved: &Solved,
    looks: &[NamedLook],
    system: &dyn ColourSystem,
) -> anyhow::Result<()> {
    let space = &solved.manifest.colorspace;
    let mut exposure = None;
    for look in looks {
        let image = relight(solved, &look.look);
        let e = *exposure.get_or_insert_with(|| preview_exposure(&image));
        let file = if look.name == CAPTURED { format!("{name}.png") } else { format!("{name}.{}.png", look.name) };
        io::write_preview_png(&dir.join(file), &image, e, system, space)?;
    }
    let beta =
        Image { width: solved.width(), height: solved.height(), channels: vec![solved.beta.channels[0].clone()] };
    io::write_png(&dir.join(format!("{name}.beta.png")), &beta)?;
    Ok(())
}

/// An exposure putting the 99th-percentile luminance at 0.9 (one for every preview of a capture,
/// so looks compare).
pub fn preview_exposure(image: &Image) -> f32 {
    let mut y: Vec<f32> = (0..image.pixel_count())
        .map(|p| 0.2126 * image.channels[0][p] + 0.7152 * image.channels[1][p] + 0.0722 * image.channels[2][p])
        .collect();
    y.sort_by(f32::total_cmp);
    let p99 = y[(y.len() * 99 / 100).min(y.len() - 1)];
    if p99 > 0.0 {
        0.9 / p99
    } else {
        1.0
    }
}

fn rig(solved: &Solved, looks: &[NamedLook], system: &dyn ColourSystem) -> anyhow::Result<Rig> {
    let manifest = &solved.manifest;
    let working = &manifest.colorspace;
    let rendering = system.canonical(RENDERING_SPACE).map_err(anyhow::Error::msg)?;
    let lights = manifest
        .fixtures
        .iter()
        .map(|f| Light {
            fixture: f.clone(),
            kind: manifest.fixture_type.get(f).copied().unwrap_or_default(),
            survey: manifest.survey.get(f).copied(),
        })
        .collect();
    let looks = looks
        .iter()
        .map(|l| {
            let lights = l
                .look
                .colours
                .iter()
                .zip(&l.look.gains)
                .map(|(c, g)| Ok((system.convert_colour(*c, working, &rendering).map_err(anyhow::Error::msg)?, *g)))
                .collect::<anyhow::Result<_>>()?;
            Ok(LookColours { name: l.name.clone(), lights })
        })
        .collect::<anyhow::Result<_>>()?;
    Ok(Rig {
        name: manifest.name.clone(),
        lights,
        looks,
        solved: format!("./{}.exr", manifest.name),
        manifest: format!("./{}.capture.json", manifest.name),
        colour_space: rendering,
    })
}
