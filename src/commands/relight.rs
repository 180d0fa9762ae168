//! `symlight relight SOLVED.exr [--looks LOOKS.json [--look NAME]] [--light NAME=R,G,B] [--gain NAME=G] -o OUT.exr`

use std::path::{Path, PathBuf};

use anyhow::{bail, Context};
use symlight_core::colour::{closest, default_system, ColourSystem};
use symlight_core::io::{self, Tag};
use symlight_core::looks;
use symlight_core::manifest::Emit;
use symlight_core::{relight_into, working_space, Look, Solved};

pub use crate::cli::RelightArgs as Args;

pub fn run(args: &Args) -> anyhow::Result<()> {
    let solved = io::read_solved(&args.solved)?;
    let system = default_system()?;
    let manifest = &solved.manifest;
    let working = working_space(&solved, system.as_ref(), args.working_space.as_deref())
        .map_err(|e| anyhow::anyhow!("--working-space: {e}"))?;
    if args.frame >= manifest.frames.len() {
        bail!("--frame {}: the capture has {} frames", args.frame, manifest.frames.len());
    }
    // (output, look name, starting look): one, or one per look of the file.
    let mut jobs: Vec<(PathBuf, String, Look)> = match &args.looks {
        None => vec![(args.output.clone(), format!("frame {}", args.frame), Look::frame(manifest, args.frame))],
        Some(file) => {
            let named = looks::load(file, manifest, system.as_ref(), &working)?;
            match &args.look {
                Some(name) => {
                    let names: Vec<String> = named.iter().map(|l| l.name.clone()).collect();
                    let found = named.into_iter().find(|l| &l.name == name).with_context(|| {
                        let suggestion = closest(name, names.iter().map(String::as_str))
                            .first()
                            .map(|c| format!("; did you mean {c}?"))
                            .unwrap_or_default();
                        format!(
                            "--look {name}: not in {} (its looks: {}){suggestion}",
                            file.display(),
                            names.join(", ")
                        )
                    })?;
                    vec![(args.output.clone(), found.name, found.look)]
                }
                None => named.into_iter().map(|l| (beside(&args.output, &l.name), l.name, l.look)).collect(),
            }
        }
    };
    let spaces = Spaces { system: system.as_ref(), working: &working };
    for (_, _, look) in &mut jobs {
        apply_overrides(&solved, args, &spaces, look)?;
    }
    // All or nothing: a failed preview or look leaves every earlier output as it was.
    let mut outputs = io::Outputs::new();
    for (output, name, look) in &jobs {
        stage_relit(&mut outputs, &solved, (name, look), output, &spaces, args)?;
    }
    outputs.commit()?;
    for (output, _, _) in &jobs {
        println!("{}", output.display());
    }
    Ok(())
}

/// `dir/shot.exr` + `warm` → `dir/shot.warm.exr`.
fn beside(output: &Path, look: &str) -> PathBuf {
    let stem = output.file_stem().and_then(|s| s.to_str()).unwrap_or("relit");
    output.with_file_name(format!("{stem}.{look}.exr"))
}

/// The colour system and the working space relit files are written in.
struct Spaces<'a> {
    system: &'a dyn ColourSystem,
    working: &'a str,
}

fn stage_relit(
    outputs: &mut io::Outputs,
    solved: &Solved,
    (name, look): (&str, &Look),
    output: &Path,
    spaces: &Spaces,
    args: &Args,
) -> anyhow::Result<()> {
    let (system, space) = (spaces.system, spaces.working);
    let image = relight_into(solved, look, system, space)
        .with_context(|| format!("{}: {} → {space}", output.display(), solved.manifest.colorspace))?;
    let file = io::RelitFile {
        pixel: args.pixel_type.into(),
        compression: args.compression.into(),
        alpha: args.alpha,
        attributes: provenance(solved, (name, look), spaces, &args.solved)?,
    };
    outputs.relit(output, &image, &Tag::for_space(system, space), &file)?;
    if let Some(preview) = &args.preview {
        let preview =
            if args.looks.is_some() && args.look.is_none() { beside_png(preview, output) } else { preview.clone() };
        outputs.preview_png(&preview, image, args.preview_exposure, system, space)?;
    }
    Ok(())
}

/// What a relit file's header records of how it was made: `symlight:look` (the look's name,
/// or `frame K`), `symlight:lights` (JSON: per fixture its colour in the working space and its
/// gain, the shape `--light`/`--gain` and the looks file take), `symlight:ambient`,
/// `symlight:solved` (the solved file relit) and `symlight:workingColorspace`.
fn provenance(
    solved: &Solved,
    (name, look): (&str, &Look),
    spaces: &Spaces,
    source: &Path,
) -> anyhow::Result<Vec<(String, String)>> {
    let manifest = &solved.manifest;
    let mut lights = serde_json::Map::new();
    for ((fixture, colour), gain) in manifest.fixtures.iter().zip(&look.colours).zip(&look.gains) {
        let working = spaces
            .system
            .convert_colour(*colour, &manifest.colorspace, spaces.working)
            .with_context(|| format!("{} → {}", manifest.colorspace, spaces.working))?;
        lights.insert(
            fixture.clone(),
            serde_json::json!({ "colour": working.map(super::info::tidy), "gain": super::info::tidy(*gain) }),
        );
    }
    let source = source.file_name().map_or_else(|| source.display().to_string(), |n| n.to_string_lossy().into_owned());
    Ok(vec![
        ("symlight:look".into(), name.to_string()),
        ("symlight:lights".into(), serde_json::Value::Object(lights).to_string()),
        ("symlight:ambient".into(), look.ambient.to_string()),
        ("symlight:solved".into(), source),
        (io::WORKING_COLORSPACE_ATTRIBUTE.into(), spaces.working.to_string()),
    ])
}

fn beside_png(preview: &Path, output: &Path) -> PathBuf {
    let stem = output.file_stem().and_then(|s| s.to_str()).unwrap_or("relit");
    preview.with_file_name(format!("{stem}.png"))
}

/// The flags' colours (in the working space, converted into the capture space) and gains.
fn apply_overrides(solved: &Solved, args: &Args, spaces: &Spaces, look: &mut Look) -> anyhow::Result<()> {
    let manifest = &solved.manifest;
    look.ambient = !args.no_ambient;
    for spec in &args.lights {
        let (name, value) = split_assignment(spec, "--light", "NAME=R,G,B or NAME=KELVINK[,TINT]")?;
        let emit = parse_light(value).with_context(|| format!("--light {spec}"))?;
        let capture = &manifest.colorspace;
        let colour = emit
            .in_space(spaces.system, spaces.working, capture)
            .with_context(|| format!("--light {spec}: {} → {capture}", spaces.working))?;
        look.set_colour(manifest, name, colour).with_context(|| format!("--light {spec}"))?;
    }
    for spec in &args.gains {
        let (name, value) = split_assignment(spec, "--gain", "NAME=GAIN")?;
        let gain: f32 = value.trim().parse().with_context(|| format!("--gain {spec}: the gain is a number"))?;
        if !gain.is_finite() || gain < 0.0 {
            bail!("--gain {spec}: the gain must be finite and non-negative");
        }
        look.set_gain(manifest, name, gain).with_context(|| format!("--gain {spec}"))?;
    }
    Ok(())
}

/// `R,G,B` (linear, in the working space) or `KELVINK[,TINT]` (a black body, Δuv off the locus).
fn parse_light(value: &str) -> anyhow::Result<Emit> {
    let parts: Vec<&str> = value.split(',').map(str::trim).collect();
    if let Some(kelvin) = parts[0].strip_suffix(['K', 'k']) {
        let kelvin: f32 = kelvin.parse().with_context(|| format!("{:?} is not a temperature like 3200K", parts[0]))?;
        let tint: f32 = match parts.get(1..) {
            Some([]) | None => 0.0,
            Some([tint]) => tint.parse().with_context(|| format!("the tint {tint:?} is not a number"))?,
            Some(_) => bail!("a temperature takes at most a tint: KELVINK[,TINT]"),
        };
        if !(1667.0..=25000.0).contains(&kelvin) || !tint.is_finite() {
            bail!("the temperature must be 1667–25000 K with a finite tint");
        }
        return Ok(Emit::Temperature { kelvin, tint, intensity: 1.0 });
    }
    let numbers: Vec<f32> = parts
        .iter()
        .map(|v| v.parse::<f32>())
        .collect::<Result<_, _>>()
        .context("colours are three numbers, R,G,B, or a temperature, 3200K")?;
    let colour: [f32; 3] = numbers.try_into().map_err(|_| anyhow::anyhow!("give three numbers, R,G,B"))?;
    if colour.iter().any(|v| !v.is_finite() || *v < 0.0) {
        bail!("colours must be finite and non-negative");
    }
    if colour.iter().any(|v| *v > 2.0) && colour.iter().all(|v| v.fract() == 0.0 && *v <= 255.0) {
        tracing::warn!(?colour, "whole numbers from 3 to 255 look like 8-bit values; --light takes linear colours, about 0–1 (255,128,50 is 1,0.5,0.2 at 8 bits before linearising)");
    }
    Ok(Emit::Rgb(colour))
}

fn split_assignment<'a>(spec: &'a str, flag: &str, form: &str) -> anyhow::Result<(&'a str, &'a str)> {
    spec.rsplit_once('=').filter(|(n, _)| !n.is_empty()).with_context(|| format!("{flag} {spec}: expected {form}"))
}
