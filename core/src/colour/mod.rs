//! Colour: the spaces pixels and light colours are in, and how to move between them.
//!
//! A [`ColourSystem`] answers every colour question the pipeline asks: which space a name means,
//! how to convert frames and fixture colours into the working space, how scene-linear RGB maps to
//! CIE XYZ (for CIEDE2000 and file tags), and how to show an image on a display. Two systems
//! implement it:
//!
//! - [`LinearSpaces`]: always available; knows the linear Rec.709 and ACEScg spaces by their
//!   chromaticities (what the OpenFX plugin uses: the host does colour management);
//! - `ocio::Config` (cargo feature `ocio`): an OpenColorIO config, `$OCIO` or the built-in one.

mod kelvin;
mod linear;
#[cfg(feature = "ocio")]
pub mod ocio;

pub use kelvin::kelvin_to_xyz;
pub use linear::{conversion, invert3, mul_vec, rgb_to_xyz, srgb_encode, Chromaticities, LinearSpace};

use crate::Image;

pub use crate::error::ColourError;

/// The result of a colour question.
pub type ColourResult<T> = std::result::Result<T, ColourError>;

/// The answers the pipeline needs about colour. Callers add the file to errors.
pub trait ColourSystem: Sync {
    /// What this is, for logs and headers ("OpenColorIO config /path", "built-in linear spaces").
    fn describe(&self) -> String;

    /// The canonical name of a colour space, alias or role; the error names the closest spaces.
    fn canonical(&self, name: &str) -> ColourResult<String>;

    /// The working space when none is asked for: the scene_linear role, or (without a config)
    /// the capture's own linear space.
    fn default_working_space(&self, capture_space: &str) -> ColourResult<String>;

    /// Whether a space stores scene-linear values (an 8-bit file in one is suspicious).
    fn is_linear(&self, space: &str) -> bool;

    /// Convert RGB planes in place from one space to another.
    fn convert_image(&self, image: &mut Image, from: &str, to: &str) -> ColourResult<()>;

    /// Convert one colour.
    fn convert_colour(&self, rgb: [f32; 3], from: &str, to: &str) -> ColourResult<[f32; 3]> {
        let mut image = Image { width: 1, height: 1, channels: rgb.iter().map(|v| vec![*v]).collect() };
        self.convert_image(&mut image, from, to)?;
        Ok([image.channels[0][0], image.channels[1][0], image.channels[2][0]])
    }

    /// D65-adapted CIE XYZ → RGB in `to` (for colours given as a temperature).
    fn xyz_to(&self, xyz: [f64; 3], to: &str) -> ColourResult<[f32; 3]>;

    /// The 3×3 matrix taking linear RGB in `space` to D65-adapted CIE XYZ.
    fn rgb_to_xyz(&self, space: &str) -> ColourResult<[[f64; 3]; 3]>;

    /// Display-encoded RGB in [0, 1] of a linear image, for previews.
    fn display(&self, image: &Image, from: &str) -> ColourResult<Image>;
}

/// The colour system of this build: an OpenColorIO config (`$OCIO`, else the built-in one)
/// with the `ocio` feature, else [`LinearSpaces`].
pub fn default_system() -> crate::Result<Box<dyn ColourSystem>> {
    #[cfg(feature = "ocio")]
    return Ok(Box::new(ocio::Config::from_env()?));
    #[cfg(not(feature = "ocio"))]
    Ok(Box::new(LinearSpaces))
}

/// The name of the data (non-colour) space β is tagged with.
pub const DATA_SPACE: &str = "Raw";

pub use crate::spelling::closest;

/// Names people write for a colour space that no config spells that way (normalised: lower
/// case, letters and digits only), and the names of what they usually mean, likeliest first.
const INFORMAL: &[(&[&str], &[&str])] = &[
    (&["linear", "lin", "linearsrgb", "linear709", "linearrec709", "scenelinear709"], &["lin_rec709", "ACEScg"]),
    (&["rec709", "bt709", "709", "itu709", "video"], &["lin_rec709", "srgb_tx"]),
    (&["srgb", "srgbencoded", "srgbgamma"], &["srgb_tx", "lin_rec709"]),
    (&["aces", "ap0", "linearap0"], &["ACES2065-1", "ACEScg"]),
    (&["ap1", "linearap1"], &["ACEScg"]),
    (&["awg", "awg3", "alexawidegamut", "arriwidegamut", "arri"], &["lin_awg3", "lin_awg4"]),
    (&["awg4", "arriwidegamut4"], &["lin_awg4"]),
    (&["sgamut3", "sgamut", "sony"], &["lin_sgamut3", "lin_sgamut3cine"]),
    (&["rwg", "redwidegamut", "red"], &["lin_rwg"]),
    (&["log", "acescc", "aceslog"], &["ACEScct"]),
];

/// The spaces an informal name (`linear`, `rec709`, `srgb`, ...) usually means, as names to
/// look up; empty for any other name.
pub fn informal_meanings(name: &str) -> &'static [&'static str] {
    let key: String = name.chars().filter(char::is_ascii_alphanumeric).map(|c| c.to_ascii_lowercase()).collect();
    INFORMAL.iter().find(|(keys, _)| keys.contains(&key.as_str())).map_or(&[], |(_, meant)| meant)
}

/// The error for a name no space, alias or role has: `meant` (what an informal name means,
/// resolved to this system's names) first as "did you mean", then the closest by spelling
/// among `known`; `source` says where it was looked up.
pub(crate) fn unknown_space<'a>(
    name: &str,
    source: &str,
    meant: Vec<String>,
    known: impl IntoIterator<Item = &'a str>,
) -> ColourError {
    let near: Vec<String> = closest(name, known).into_iter().map(String::from).collect();
    let hint = match meant.as_slice() {
        [] => String::new(),
        [one] => format!("; did you mean {one}?"),
        [first @ .., last] => format!("; did you mean {} or {last}?", first.join(", ")),
    };
    let mut all = meant;
    all.extend(near.iter().filter(|n| !all.contains(n)).cloned().collect::<Vec<_>>());
    ColourError::UnknownSpace {
        name: name.into(),
        context: format!("{hint} {source}; closest by spelling: {}", near.join(", ")),
        closest: all,
    }
}

/// The colour spaces known without OpenColorIO: linear Rec.709 and ACEScg, converted by
/// matrices derived from their chromaticities with Bradford adaptation between white points
/// (the same construction as OpenColorIO's `_BFD` built-in transforms).
#[derive(Debug, Clone, Copy, Default)]
pub struct LinearSpaces;

impl LinearSpaces {
    fn space(&self, name: &str) -> ColourResult<LinearSpace> {
        LinearSpace::from_name(name).ok_or_else(|| {
            let names: Vec<&str> = LinearSpace::NAMES.iter().map(|(n, _)| *n).collect();
            let meant = informal_meanings(name)
                .iter()
                .filter_map(|m| LinearSpace::from_name(m).map(|s| s.name().to_string()))
                .collect();
            let source = format!("(without OpenColorIO the known linear spaces are {})", names.join(", "));
            unknown_space(name, &source, meant, names.iter().copied())
        })
    }
}

impl ColourSystem for LinearSpaces {
    fn describe(&self) -> String {
        "built-in linear spaces (no OpenColorIO)".into()
    }

    fn canonical(&self, name: &str) -> ColourResult<String> {
        Ok(self.space(name)?.name().to_string())
    }

    fn default_working_space(&self, capture_space: &str) -> ColourResult<String> {
        self.canonical(capture_space)
    }

    fn is_linear(&self, _space: &str) -> bool {
        true
    }

    fn convert_image(&self, image: &mut Image, from: &str, to: &str) -> ColourResult<()> {
        let (from, to) = (self.space(from)?, self.space(to)?);
        if from == to {
            return Ok(());
        }
        let m = linear::conversion(from, to);
        let [r, g, b] = &mut image.channels[..] else { return Err(ColourError::NotRgb) };
        for ((r, g), b) in r.iter_mut().zip(g.iter_mut()).zip(b.iter_mut()) {
            let v = mul_vec(&m, [f64::from(*r), f64::from(*g), f64::from(*b)]);
            (*r, *g, *b) = (v[0] as f32, v[1] as f32, v[2] as f32);
        }
        Ok(())
    }

    fn xyz_to(&self, xyz: [f64; 3], to: &str) -> ColourResult<[f32; 3]> {
        Ok(mul_vec(&invert3(&self.rgb_to_xyz(to)?), xyz).map(|v| v as f32))
    }

    fn rgb_to_xyz(&self, space: &str) -> ColourResult<[[f64; 3]; 3]> {
        Ok(linear::rgb_to_xyz_d65(self.space(space)?))
    }

    fn display(&self, image: &Image, _from: &str) -> ColourResult<Image> {
        let channels = image.channels.iter().map(|p| p.iter().map(|v| srgb_encode(*v)).collect()).collect();
        Ok(Image { width: image.width, height: image.height, channels })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn closest_names_rank_by_edit_distance() {
        assert_eq!(closest("acescgg", ["ACEScct", "ACEScg", "Raw"])[0], "ACEScg");
    }

    #[test]
    fn linear_spaces_convert_rec709_red_to_acescg() {
        // The published value OpenColorIO's built-in config gives (see DEPENDENCIES.md).
        let red = LinearSpaces.convert_colour([1.0, 0.0, 0.0], "lin_rec709", "ACEScg").unwrap();
        for (got, want) in red.iter().zip([0.613097, 0.070194, 0.020616]) {
            assert!((got - want).abs() < 2e-4, "{red:?}");
        }
    }
}
