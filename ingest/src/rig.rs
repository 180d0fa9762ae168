//! A solved capture and its looks as the USD rig's description, colours in its rendering space.

use symlight_core::colour::{ColourError, ColourSystem};
use symlight_core::looks::NamedLook;
use symlight_core::Solved;
use symlight_usd::{Light, LookColours, Rig};

use crate::{Error, Result};

/// The rig's rendering space: UsdLux colours are linear, and ACES shows render in ACEScg.
pub const RENDERING_SPACE: &str = "ACEScg";

/// The rig of `solved` with a variant per look.
pub(crate) fn rig(solved: &Solved, looks: &[NamedLook], system: &dyn ColourSystem) -> Result<Rig> {
    let manifest = &solved.manifest;
    let working = &manifest.colorspace;
    let colour_error =
        |source: ColourError| Error::Colour { from: working.clone(), to: RENDERING_SPACE.into(), source };
    let rendering = system.canonical(RENDERING_SPACE).map_err(colour_error)?;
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
                .map(|(c, g)| Ok((system.convert_colour(*c, working, &rendering).map_err(colour_error)?, *g)))
                .collect::<Result<_>>()?;
            Ok(LookColours { name: l.name.clone(), lights })
        })
        .collect::<Result<_>>()?;
    Ok(Rig {
        name: manifest.name.clone(),
        lights,
        looks,
        solved: format!("./{}.exr", manifest.name),
        manifest: format!("./{}.capture.json", manifest.name),
        colour_space: rendering,
    })
}
