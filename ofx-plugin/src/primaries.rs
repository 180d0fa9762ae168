//! The `workingPrimaries` and `capturePrimaries` choices of `org.symlight.Relight`: the physics is
//! per sensor channel, so a comp in ACEScg whose capture was measured in a camera's gamut must
//! solve in that gamut. The host does colour management and this plugin links no colour library:
//! the conversions are 3 × 3 matrices from the spaces' published primaries (Bradford between
//! white points), the same construction as the CLI's built-in OpenColorIO config, so the two
//! agree to 2e-5.

use symlight_core::colour::{conversion, LinearSpace};

/// The label of the capture choice's first option: no conversion.
const SAME: &str = "same as working space";

/// The working-space options, in choice order.
pub fn working_options() -> Vec<String> {
    LinearSpace::ALL.iter().map(|s| label(*s).to_string()).collect()
}

/// The capture-space options, in choice order: "same as working space", then every space.
pub fn capture_options() -> Vec<String> {
    std::iter::once(SAME.to_string()).chain(working_options()).collect()
}

fn label(space: LinearSpace) -> &'static str {
    match space {
        LinearSpace::Rec709 => "Linear Rec.709 (sRGB)",
        other => other.name(),
    }
}

/// Working space ↔ capture space, as row-major 3 × 3 matrices.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Conversion {
    /// Working-space RGB → capture-space RGB.
    pub to_capture: [[f32; 3]; 3],
    /// Capture-space RGB → working-space RGB.
    pub to_working: [[f32; 3]; 3],
}

impl Conversion {
    /// The conversion the two choices ask for; `None` when the spaces are one.
    pub fn from_choices(working: u32, capture: u32) -> Result<Option<Conversion>, String> {
        let space = |index: u32, what: &str| {
            LinearSpace::ALL
                .get(index as usize)
                .copied()
                .ok_or_else(|| format!("the {what} parameter has no option {index}"))
        };
        let working = space(working, "workingPrimaries")?;
        let capture = match capture {
            0 => return Ok(None),
            k => space(k - 1, "capturePrimaries")?,
        };
        if capture == working {
            return Ok(None);
        }
        let single = |m: [[f64; 3]; 3]| m.map(|row| row.map(|v| v as f32));
        Ok(Some(Conversion {
            to_capture: single(conversion(working, capture)),
            to_working: single(conversion(capture, working)),
        }))
    }
}

/// `m · rgb`.
pub fn apply(m: &[[f32; 3]; 3], rgb: [f32; 3]) -> [f32; 3] {
    std::array::from_fn(|r| m[r][0] * rgb[0] + m[r][1] * rgb[1] + m[r][2] * rgb[2])
}

/// `m ·` every pixel of three planar rows, in place.
pub fn apply_rows(m: &[[f32; 3]; 3], planes: &mut [Vec<f32>]) {
    let [r, g, b, ..] = planes else { return };
    for ((r, g), b) in r.iter_mut().zip(g.iter_mut()).zip(b.iter_mut()) {
        [*r, *g, *b] = apply(m, [*r, *g, *b]);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_choices_build_inverse_matrices_and_refuse_unknown_options() {
        assert_eq!(Conversion::from_choices(1, 0), Ok(None), "same as working space");
        assert_eq!(Conversion::from_choices(1, 2), Ok(None), "ACEScg both ways");
        let c = Conversion::from_choices(1, 4).unwrap().unwrap(); // ACEScg → ARRI Wide Gamut 3
        let round = apply(&c.to_working, apply(&c.to_capture, [0.2, 0.5, 0.9]));
        assert!(round.iter().zip([0.2, 0.5, 0.9]).all(|(a, b)| (a - b).abs() < 1e-5), "{round:?}");
        assert!(Conversion::from_choices(99, 0).is_err() && Conversion::from_choices(0, 99).is_err());
        assert_eq!(capture_options().len(), working_options().len() + 1);
    }
}
