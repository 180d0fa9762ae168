//! `symlight relight SOLVED.exr [--looks LOOKS.json [--look NAME]] [--light NAME=R,G,B] [--gain NAME=G] -o OUT.exr`

use std::path::{Path, PathBuf};

use anyhow::{bail, Context};
use symlight_core::colour::{default_system, ColourSystem};
use symlight_core::io::{self, Tag};
use symlight_core::looks;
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
    // (output, starting look) pairs: one, or one per look of the file.
    let mut jobs: Vec<(PathBuf, Look)> = match &args.looks {
        None => vec![(args.output.clone(), Look::frame(manifest, args.frame))],
        Some(file) => {
            let named = looks::load(file, manifest, system.as_ref(), &working)?;
            match &args.look {
                Some(name) => {
                    let found = named
                        .into_iter()
                        .find(|l| &l.name == name)
                        .with_context(|| format!("--look {name}: not in {}", file.display()))?;
                    vec![(args.output.clone(), found.look)]
                }
                None => named.into_iter().map(|l| (beside(&args.output, &l.name), l.look)).collect(),
            }
        }
    };
    let spaces = Spaces { system: system.as_ref(), working: &working };
    for (_, look) in &mut jobs {
        apply_overrides(&solved, args, &spaces, look)?;
    }
    // All or nothing: a failed preview or look leaves every earlier output as it was.
    let mut outputs = io::Outputs::new();
    for (output, look) in &jobs {
        stage_relit(&mut outputs, &solved, look, output, &spaces, args)?;
    }
    outputs.commit()?;
    for (output, _) in &jobs {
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
    look: &Look,
    output: &Path,
    spaces: &Spaces,
    args: &Args,
) -> anyhow::Result<()> {
    let (system, space) = (spaces.system, spaces.working);
    let image = relight_into(solved, look, system, space)
        .with_context(|| format!("{}: {} → {space}", output.display(), solved.manifest.colorspace))?;
    outputs.rgb(output, &image, &Tag::for_space(system, space))?;
    if let Some(preview) = &args.preview {
        let preview =
            if args.looks.is_some() && args.look.is_none() { beside_png(preview, output) } else { preview.clone() };
        outputs.preview_png(&preview, &image, args.preview_exposure, system, space)?;
    }
    Ok(())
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
        let (name, value) = split_assignment(spec, "--light", "NAME=R,G,B")?;
        let parts: Vec<f32> = value
            .split(',')
            .map(|v| v.trim().parse::<f32>())
            .collect::<Result<_, _>>()
            .with_context(|| format!("--light {spec}: colours are three numbers, NAME=R,G,B"))?;
        let colour: [f32; 3] =
            parts.try_into().map_err(|_| anyhow::anyhow!("--light {spec}: give three numbers, NAME=R,G,B"))?;
        if colour.iter().any(|v| !v.is_finite() || *v < 0.0) {
            bail!("--light {spec}: colours must be finite and non-negative");
        }
        let capture = &manifest.colorspace;
        let colour = spaces
            .system
            .convert_colour(colour, spaces.working, capture)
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

fn split_assignment<'a>(spec: &'a str, flag: &str, form: &str) -> anyhow::Result<(&'a str, &'a str)> {
    spec.rsplit_once('=').filter(|(n, _)| !n.is_empty()).with_context(|| format!("{flag} {spec}: expected {form}"))
}
