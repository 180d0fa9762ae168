//! Linear colour spaces known without OpenColorIO (Rec.709, the ACES spaces, and the camera
//! gamuts of ARRI, Sony and RED), and the sRGB encoding used for previews.
//!
//! The solve is colour-space agnostic (it works in the frames' own linear space); colour matters
//! where we measure (CIEDE2000 needs XYZ) and where we tag files (EXR `chromaticities`). Each
//! space is defined once, by its chromaticities; its RGB→XYZ matrix is derived from them.

/// CIE xy chromaticities of a space's primaries and white point.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Chromaticities {
    /// Red primary (x, y).
    pub red: [f64; 2],
    /// Green primary (x, y).
    pub green: [f64; 2],
    /// Blue primary (x, y).
    pub blue: [f64; 2],
    /// White point (x, y).
    pub white: [f64; 2],
}

impl Chromaticities {
    /// Whether every primary and the white are within `tolerance` of `other`'s in x and y.
    pub fn close_to(&self, other: &Chromaticities, tolerance: f64) -> bool {
        [(self.red, other.red), (self.green, other.green), (self.blue, other.blue), (self.white, other.white)]
            .iter()
            .all(|(p, q)| (p[0] - q[0]).abs() < tolerance && (p[1] - q[1]).abs() < tolerance)
    }
}

/// A scene-linear RGB space the core understands without OpenColorIO.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum LinearSpace {
    /// Linear Rec.709 / sRGB primaries, D65 white (`lin_rec709`).
    Rec709,
    /// ACES AP1 primaries, ACES white (`ACEScg`).
    AcesCg,
    /// ACES AP0 primaries, ACES white (`ACES2065-1`).
    Aces2065,
    /// ARRI Wide Gamut 3 (ALEXA, LogC3 cameras), linear, D65.
    ArriWideGamut3,
    /// ARRI Wide Gamut 4 (ALEXA 35, LogC4), linear, D65.
    ArriWideGamut4,
    /// Sony S-Gamut3, linear, D65.
    SGamut3,
    /// Sony S-Gamut3.Cine, linear, D65.
    SGamut3Cine,
    /// RED Wide Gamut RGB, linear, D65.
    RedWideGamut,
}

impl LinearSpace {
    /// The names the manifest may use, with the space each means.
    pub const NAMES: &'static [(&'static str, LinearSpace)] = &[
        ("lin_rec709", LinearSpace::Rec709),
        ("Linear Rec.709", LinearSpace::Rec709),
        ("Linear Rec.709 (sRGB)", LinearSpace::Rec709),
        ("ACEScg", LinearSpace::AcesCg),
        ("acescg", LinearSpace::AcesCg),
        ("ACES2065-1", LinearSpace::Aces2065),
        ("aces2065_1", LinearSpace::Aces2065),
        ("Linear ARRI Wide Gamut 3", LinearSpace::ArriWideGamut3),
        ("lin_arri_wide_gamut_3", LinearSpace::ArriWideGamut3),
        ("lin_awg3", LinearSpace::ArriWideGamut3),
        ("Linear ARRI Wide Gamut 4", LinearSpace::ArriWideGamut4),
        ("lin_arri_wide_gamut_4", LinearSpace::ArriWideGamut4),
        ("lin_awg4", LinearSpace::ArriWideGamut4),
        ("Linear S-Gamut3", LinearSpace::SGamut3),
        ("lin_sgamut3", LinearSpace::SGamut3),
        ("Linear S-Gamut3.Cine", LinearSpace::SGamut3Cine),
        ("lin_sgamut3cine", LinearSpace::SGamut3Cine),
        ("Linear REDWideGamutRGB", LinearSpace::RedWideGamut),
        ("lin_rwg", LinearSpace::RedWideGamut),
        ("lin_redwidegamutrgb", LinearSpace::RedWideGamut),
    ];

    /// Every space, in the order the OpenFX plugin's primaries choices list them.
    pub const ALL: [LinearSpace; 8] = [
        LinearSpace::Rec709,
        LinearSpace::AcesCg,
        LinearSpace::Aces2065,
        LinearSpace::ArriWideGamut3,
        LinearSpace::ArriWideGamut4,
        LinearSpace::SGamut3,
        LinearSpace::SGamut3Cine,
        LinearSpace::RedWideGamut,
    ];

    /// Look a space up by a name or alias from [`Self::NAMES`].
    pub fn from_name(name: &str) -> Option<Self> {
        Self::NAMES.iter().find(|(n, _)| *n == name).map(|(_, s)| *s)
    }

    /// The space whose primaries and white are `c` (within 2e-3 in CIE xy: EXR stores them as
    /// 32-bit floats, and writers round published values differently).
    pub fn from_chromaticities(c: &Chromaticities) -> Option<Self> {
        Self::ALL.into_iter().find(|s| s.chromaticities().close_to(c, 2e-3))
    }

    /// The canonical name written into output files.
    pub fn name(self) -> &'static str {
        match self {
            LinearSpace::Rec709 => "lin_rec709",
            LinearSpace::AcesCg => "ACEScg",
            LinearSpace::Aces2065 => "ACES2065-1",
            LinearSpace::ArriWideGamut3 => "Linear ARRI Wide Gamut 3",
            LinearSpace::ArriWideGamut4 => "Linear ARRI Wide Gamut 4",
            LinearSpace::SGamut3 => "Linear S-Gamut3",
            LinearSpace::SGamut3Cine => "Linear S-Gamut3.Cine",
            LinearSpace::RedWideGamut => "Linear REDWideGamutRGB",
        }
    }

    /// The space's primaries and white.
    pub fn chromaticities(self) -> Chromaticities {
        match self {
            LinearSpace::Rec709 => {
                Chromaticities { red: [0.64, 0.33], green: [0.30, 0.60], blue: [0.15, 0.06], white: [0.3127, 0.3290] }
            }
            LinearSpace::AcesCg => Chromaticities {
                red: [0.713, 0.293],
                green: [0.165, 0.830],
                blue: [0.128, 0.044],
                white: [0.32168, 0.33767],
            },
            LinearSpace::Aces2065 => Chromaticities {
                red: [0.7347, 0.2653],
                green: [0.0, 1.0],
                blue: [0.0001, -0.077],
                white: [0.32168, 0.33767],
            },
            // The vendors' published primaries (ARRI, Sony, RED white papers), all D65.
            LinearSpace::ArriWideGamut3 => d65([0.6840, 0.3130], [0.2210, 0.8480], [0.0861, -0.1020]),
            LinearSpace::ArriWideGamut4 => d65([0.7347, 0.2653], [0.1424, 0.8576], [0.0991, -0.0308]),
            LinearSpace::SGamut3 => d65([0.730, 0.280], [0.140, 0.855], [0.100, -0.050]),
            LinearSpace::SGamut3Cine => d65([0.766, 0.275], [0.225, 0.800], [0.089, -0.087]),
            LinearSpace::RedWideGamut => d65([0.780308, 0.304253], [0.121595, 1.493994], [0.095612, -0.084589]),
        }
    }

    /// The matrix taking linear RGB to CIE XYZ (Y of RGB white = 1), derived from the
    /// chromaticities the standard way (SMPTE RP 177).
    pub fn rgb_to_xyz(self) -> [[f64; 3]; 3] {
        rgb_to_xyz(&self.chromaticities())
    }
}

/// Chromaticities with a D65 white.
const fn d65(red: [f64; 2], green: [f64; 2], blue: [f64; 2]) -> Chromaticities {
    Chromaticities { red, green, blue, white: [0.3127, 0.3290] }
}

fn xy_to_xyz([x, y]: [f64; 2]) -> [f64; 3] {
    [x / y, 1.0, (1.0 - x - y) / y]
}

/// RGB→XYZ for any chromaticities: columns are the primaries' XYZ, scaled so RGB (1,1,1) maps to
/// the white point with Y = 1.
pub fn rgb_to_xyz(c: &Chromaticities) -> [[f64; 3]; 3] {
    let p = [xy_to_xyz(c.red), xy_to_xyz(c.green), xy_to_xyz(c.blue)];
    let primaries = [[p[0][0], p[1][0], p[2][0]], [p[0][1], p[1][1], p[2][1]], [p[0][2], p[1][2], p[2][2]]];
    let scale = mul_vec(&invert3(&primaries), xy_to_xyz(c.white));
    let mut m = primaries;
    for row in &mut m {
        for (v, s) in row.iter_mut().zip(scale) {
            *v *= s;
        }
    }
    m
}

/// Bradford chromatic adaptation from one white (XYZ) to another.
pub fn bradford(from: [f64; 3], to: [f64; 3]) -> [[f64; 3]; 3] {
    const B: [[f64; 3]; 3] = [[0.8951, 0.2664, -0.1614], [-0.7502, 1.7135, 0.0367], [0.0389, -0.0685, 1.0296]];
    let (s, d) = (mul_vec(&B, from), mul_vec(&B, to));
    let scale = [[d[0] / s[0], 0.0, 0.0], [0.0, d[1] / s[1], 0.0], [0.0, 0.0, d[2] / s[2]]];
    mul(&invert3(&B), &mul(&scale, &B))
}

/// The XYZ of the D65 white (Y = 1).
pub const D65: [f64; 3] = [0.3127 / 0.3290, 1.0, (1.0 - 0.3127 - 0.3290) / 0.3290];

/// RGB in `space` → CIE XYZ adapted to D65 (Bradford), as OpenColorIO's built-ins do.
pub fn rgb_to_xyz_d65(space: LinearSpace) -> [[f64; 3]; 3] {
    let m = space.rgb_to_xyz();
    let white = mul_vec(&m, [1.0; 3]);
    mul(&bradford(white, D65), &m)
}

/// The matrix converting linear RGB in `from` to linear RGB in `to`.
pub fn conversion(from: LinearSpace, to: LinearSpace) -> [[f64; 3]; 3] {
    mul(&invert3(&rgb_to_xyz_d65(to)), &rgb_to_xyz_d65(from))
}

/// `a · b` for 3×3 matrices.
pub fn mul(a: &[[f64; 3]; 3], b: &[[f64; 3]; 3]) -> [[f64; 3]; 3] {
    [0, 1, 2].map(|r| [0, 1, 2].map(|c| (0..3).map(|k| a[r][k] * b[k][c]).sum()))
}

/// `m · v` for a 3×3 matrix.
pub fn mul_vec(m: &[[f64; 3]; 3], v: [f64; 3]) -> [f64; 3] {
    [0, 1, 2].map(|r| m[r][0] * v[0] + m[r][1] * v[1] + m[r][2] * v[2])
}

/// The inverse of a 3×3 matrix (the callers' matrices are well conditioned by construction).
pub fn invert3(m: &[[f64; 3]; 3]) -> [[f64; 3]; 3] {
    let cof = |r0: usize, r1: usize, c0: usize, c1: usize| m[r0][c0] * m[r1][c1] - m[r0][c1] * m[r1][c0];
    let det = m[0][0] * cof(1, 2, 1, 2) - m[0][1] * cof(1, 2, 0, 2) + m[0][2] * cof(1, 2, 0, 1);
    let adj = [
        [cof(1, 2, 1, 2), -cof(0, 2, 1, 2), cof(0, 1, 1, 2)],
        [-cof(1, 2, 0, 2), cof(0, 2, 0, 2), -cof(0, 1, 0, 2)],
        [cof(1, 2, 0, 1), -cof(0, 2, 0, 1), cof(0, 1, 0, 1)],
    ];
    adj.map(|row| row.map(|v| v / det))
}

/// The sRGB transfer function (IEC 61966-2-1) for display previews; clamps to [0, 1].
pub fn srgb_encode(linear: f32) -> f32 {
    let v = if linear.is_finite() { linear.clamp(0.0, 1.0) } else { 0.0 };
    if v <= 0.003_130_8 {
        12.92 * v
    } else {
        1.055 * v.powf(1.0 / 2.4) - 0.055
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rec709_luminance_row_matches_bt709() {
        let m = LinearSpace::Rec709.rgb_to_xyz();
        for (got, want) in m[1].iter().zip([0.2126, 0.7152, 0.0722]) {
            assert!((got - want).abs() < 1e-4, "{got} vs {want}");
        }
    }

    #[test]
    fn acescg_matrix_matches_aces_tb_2014_004() {
        // Published AP1→XYZ matrix (ACES TB-2014-004).
        let want = [
            [0.6624541811, 0.1340042065, 0.1561876870],
            [0.2722287168, 0.6740817658, 0.0536895174],
            [-0.0055746495, 0.0040607335, 1.0103391003],
        ];
        let m = LinearSpace::AcesCg.rgb_to_xyz();
        for r in 0..3 {
            for c in 0..3 {
                assert!((m[r][c] - want[r][c]).abs() < 1e-6, "[{r}][{c}] {} vs {}", m[r][c], want[r][c]);
            }
        }
    }

    #[test]
    fn camera_gamuts_match_the_vendors_published_matrices() {
        // RGB → XYZ as ARRI (ALEXA LogC white paper, AWG3) and Sony (S-Gamut3 / S-Log3 technical
        // summary) publish them.
        let published = [
            (
                LinearSpace::ArriWideGamut3,
                [[0.638008, 0.214704, 0.097744], [0.291954, 0.823841, -0.115795], [0.002798, -0.067034, 1.153294]],
            ),
            (
                LinearSpace::SGamut3,
                [
                    [0.7064827132, 0.1288010498, 0.1151721641],
                    [0.2709796708, 0.7866064112, -0.0575860820],
                    [-0.0096778454, 0.0046000375, 1.0941355587],
                ],
            ),
        ];
        for (space, want) in published {
            let m = space.rgb_to_xyz();
            for r in 0..3 {
                for c in 0..3 {
                    assert!((m[r][c] - want[r][c]).abs() < 2e-6, "{space:?} [{r}][{c}] {} vs {}", m[r][c], want[r][c]);
                }
            }
        }
        for space in LinearSpace::ALL {
            assert_eq!(LinearSpace::from_name(space.name()), Some(space), "{space:?} is found by its name");
        }
    }

    #[test]
    fn srgb_encodes_mid_grey() {
        assert!((srgb_encode(0.18) - 0.461_356).abs() < 1e-5);
        assert_eq!(srgb_encode(f32::NAN), 0.0);
    }
}
