//! `symlight relight SOLVED.exr --light NAME=R,G,B --gain NAME=G -o OUT.exr`

use std::path::PathBuf;

use anyhow::{bail, Context};
use symlight_core::colour::default_system;
use symlight_core::io::{self, Tag};
use symlight_core::relight::{relight, Look};
use symlight_core::Solved;

pub struct Args {
    pub solved: PathBuf,
    pub output: PathBuf,
    pub lights: Vec<String>,
    pub gains: Vec<String>,
    pub frame: usize,
    pub no_ambient: bool,
    pub preview: Option<PathBuf>,
    pub preview_exposure: f32,
}

pub fn run(args: &Args) -> anyhow::Result<()> {
    let solved = io::read_solved(&args.solved)?;
    let look = look_from_args(&solved, args)?;
    let image = relight(&solved, &look);
    let system = default_system()?;
    let space = &solved.manifest.colorspace;
    io::write_rgb(&args.output, &image, &Tag::for_space(system.as_ref(), space))?;
    if let Some(preview) = &args.preview {
        io::write_preview_png(preview, &image, args.preview_exposure, system.as_ref(), space)?;
    }
    println!("{}", args.output.display());
    Ok(())
}

fn look_from_args(solved: &Solved, args: &Args) -> anyhow::Result<Look> {
    let manifest = &solved.manifest;
    if args.frame >= manifest.frames.len() {
        bail!("--frame {}: the capture has {} frames", args.frame, manifest.frames.len());
    }
    let mut look = Look::frame(manifest, args.frame);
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
    Ok(look)
}

fn split_assignment<'a>(spec: &'a str, flag: &str, form: &str) -> anyhow::Result<(&'a str, &'a str)> {
    spec.rsplit_once('=').filter(|(n, _)| !n.is_empty()).with_context(|| format!("{flag} {spec}: expected {form}"))
}
