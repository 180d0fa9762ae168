//! How far a relit image is from the truth, the way a colourist would judge it: CIEDE2000.
//!
//! Stated method: linear RGB (in the image's colour space) → CIE XYZ by the space's own matrix →
//! CIELAB relative to the space's white point scaled to luminance `white_y` (default 1.0: a
//! scene-linear value of 1.0 is diffuse white) → ΔE00 with kL = kC = kH = 1, in f64.

use rayon::prelude::*;
use serde::Serialize;

use crate::colour::{mul_vec, ColourSystem};
use crate::{Error, Image, Result};

/// CIEDE2000 colour difference of two CIELAB colours (Sharma, Wu & Dalal 2005).
pub fn ciede2000(lab1: [f64; 3], lab2: [f64; 3]) -> f64 {
    let [l1, a1, b1] = lab1;
    let [l2, a2, b2] = lab2;
    let c_mean = ((a1.hypot(b1)) + (a2.hypot(b2))) / 2.0;
    let c7 = c_mean.powi(7);
    let g = 0.5 * (1.0 - (c7 / (c7 + 25f64.powi(7))).sqrt());
    let (a1p, a2p) = ((1.0 + g) * a1, (1.0 + g) * a2);
    let (c1p, c2p) = (a1p.hypot(b1), a2p.hypot(b2));
    let hue = |b: f64, a: f64| {
        if b == 0.0 && a == 0.0 {
            0.0
        } else {
            b.atan2(a).to_degrees().rem_euclid(360.0)
        }
    };
    let (h1p, h2p) = (hue(b1, a1p), hue(b2, a2p));
    let dl = l2 - l1;
    let dc = c2p - c1p;
    let dh_angle = if c1p * c2p == 0.0 {
        0.0
    } else if (h2p - h1p).abs() <= 180.0 {
        h2p - h1p
    } else if h2p - h1p > 180.0 {
        h2p - h1p - 360.0
    } else {
        h2p - h1p + 360.0
    };
    let dh = 2.0 * (c1p * c2p).sqrt() * (dh_angle.to_radians() / 2.0).sin();
    let l_mean = (l1 + l2) / 2.0;
    let cp_mean = (c1p + c2p) / 2.0;
    let hp_mean = if c1p * c2p == 0.0 {
        h1p + h2p
    } else if (h1p - h2p).abs() <= 180.0 {
        (h1p + h2p) / 2.0
    } else if h1p + h2p < 360.0 {
        (h1p + h2p + 360.0) / 2.0
    } else {
        (h1p + h2p - 360.0) / 2.0
    };
    let t = 1.0 - 0.17 * (hp_mean - 30.0).to_radians().cos()
        + 0.24 * (2.0 * hp_mean).to_radians().cos()
        + 0.32 * (3.0 * hp_mean + 6.0).to_radians().cos()
        - 0.20 * (4.0 * hp_mean - 63.0).to_radians().cos();
    let d_theta = 30.0 * (-((hp_mean - 275.0) / 25.0).powi(2)).exp();
    let cp7 = cp_mean.powi(7);
    let rc = 2.0 * (cp7 / (cp7 + 25f64.powi(7))).sqrt();
    let sl = 1.0 + 0.015 * (l_mean - 50.0).powi(2) / (20.0 + (l_mean - 50.0).powi(2)).sqrt();
    let sc = 1.0 + 0.045 * cp_mean;
    let sh = 1.0 + 0.015 * cp_mean * t;
    let rt = -(2.0 * d_theta).to_radians().sin() * rc;
    ((dl / sl).powi(2) + (dc / sc).powi(2) + (dh / sh).powi(2) + rt * (dc / sc) * (dh / sh)).sqrt()
}

/// CIE XYZ → CIELAB relative to `white` (XYZ of the reference white).
pub fn xyz_to_lab(xyz: [f64; 3], white: [f64; 3]) -> [f64; 3] {
    const EPSILON: f64 = 216.0 / 24389.0;
    const KAPPA: f64 = 24389.0 / 27.0;
    let f = |t: f64| {
        if t > EPSILON {
            t.cbrt()
        } else {
            (KAPPA * t + 16.0) / 116.0
        }
    };
    let [fx, fy, fz] = [0, 1, 2].map(|i| f(xyz[i] / white[i]));
    [116.0 * fy - 16.0, 500.0 * (fx - fy), 200.0 * (fy - fz)]
}

/// Linear RGB → CIELAB for one colour space and white luminance.
#[derive(Debug, Clone, Copy)]
pub struct LabConverter {
    matrix: [[f64; 3]; 3],
    white: [f64; 3],
}

impl LabConverter {
    /// The converter for RGB with this RGB→XYZ matrix and diffuse white at luminance
    /// `white_y`: the white point is the XYZ of RGB (1, 1, 1) scaled to that luminance.
    pub fn new(matrix: [[f64; 3]; 3], white_y: f64) -> Self {
        let white = mul_vec(&matrix, [1.0; 3]);
        let white = white.map(|v| v * white_y / white[1]);
        LabConverter { matrix, white }
    }

    /// CIELAB of a linear RGB colour.
    pub fn lab(&self, rgb: [f64; 3]) -> [f64; 3] {
        xyz_to_lab(mul_vec(&self.matrix, rgb), self.white)
    }
}

/// ΔE00 statistics over the pixels of an image pair.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Stats {
    /// Pixels compared.
    pub pixels: usize,
    /// Mean ΔE00.
    pub mean: f64,
    /// 95th percentile (nearest rank).
    pub p95: f64,
    /// 99th percentile (nearest rank).
    pub p99: f64,
    /// Largest ΔE00.
    pub max: f64,
    /// Share of pixels with ΔE00 < 1 (not perceptible).
    pub under_1: f64,
    /// Share with ΔE00 < 2.3 (one just-noticeable difference).
    pub under_2_3: f64,
    /// Share with ΔE00 < 5.
    pub under_5: f64,
    /// Pixels where either image has a NaN or infinite sample (counted as ΔE = ∞).
    pub non_finite: usize,
    /// The colour space the RGB was read in.
    pub colorspace: String,
    /// Luminance taken as diffuse white.
    pub white_y: f64,
    /// How many pixels fall in each ΔE00 bin ([`HISTOGRAM_EDGES`]; the last bin is open-ended and
    /// holds the non-finite pixels too).
    pub histogram: Vec<Bin>,
}

/// One histogram bin: pixels with `from ≤ ΔE00 < to`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Bin {
    /// Lower edge.
    pub from: f64,
    /// Upper edge (∞ for the last bin, serialised as null).
    pub to: Option<f64>,
    /// Pixels in the bin.
    pub count: usize,
}

/// The histogram's bin edges: fine below the just-noticeable difference (2.3), coarse above.
pub const HISTOGRAM_EDGES: [f64; 11] = [0.0, 0.1, 0.25, 0.5, 1.0, 1.5, 2.3, 3.5, 5.0, 10.0, 20.0];

/// Compare two images like [`compare`], also returning the per-pixel ΔE00 (for a heat map).
pub fn compare_map(
    a: &Image,
    b: &Image,
    system: &dyn ColourSystem,
    space: &str,
    white_y: f64,
) -> Result<(Stats, Vec<f32>)> {
    let space = system.canonical(space)?;
    let matrix = system.rgb_to_xyz(&space)?;
    let delta = delta_e_image(a, b, &LabConverter::new(matrix, white_y))?;
    let stats = summarise(&mut delta.clone(), &space, white_y);
    Ok((stats, delta))
}

/// A ΔE00 map as a display image: black at 0, blue at 0.5, green at 1, yellow at 2.3 (one
/// just-noticeable difference), red at 5 and above; magenta where not finite.
pub fn heat_map(delta: &[f32], width: usize, height: usize) -> Image {
    const STOPS: [(f32, [f32; 3]); 5] = [
        (0.0, [0.0, 0.0, 0.0]),
        (0.5, [0.0, 0.2, 1.0]),
        (1.0, [0.0, 0.8, 0.2]),
        (2.3, [1.0, 0.9, 0.0]),
        (5.0, [1.0, 0.0, 0.0]),
    ];
    let mut out = Image::zeros(width, height, 3);
    for (p, &d) in delta.iter().enumerate() {
        let colour = if !d.is_finite() {
            [1.0, 0.0, 1.0]
        } else if d >= STOPS[4].0 {
            STOPS[4].1
        } else {
            let j = STOPS.iter().rposition(|(at, _)| d >= *at).unwrap_or(0);
            let ((a, ca), (b, cb)) = (STOPS[j], STOPS[j + 1]);
            let t = (d - a) / (b - a);
            std::array::from_fn(|c| ca[c] + t * (cb[c] - ca[c]))
        };
        for (plane, v) in out.channels.iter_mut().zip(colour) {
            plane[p] = v;
        }
    }
    out
}

/// Per-pixel ΔE00 between two RGB images of one size (∞ where a sample is not finite).
pub fn delta_e_image(a: &Image, b: &Image, converter: &LabConverter) -> Result<Vec<f32>> {
    if (a.width, a.height) != (b.width, b.height) {
        return Err(Error::Invalid(format!("images are {}x{} and {}x{}", a.width, a.height, b.width, b.height)));
    }
    if a.channels.len() < 3 || b.channels.len() < 3 {
        return Err(Error::Invalid("both images need R, G and B".into()));
    }
    let rgb = |image: &Image, p: usize| [0, 1, 2].map(|c| f64::from(image.channels[c][p]));
    Ok((0..a.pixel_count())
        .into_par_iter()
        .map(|p| {
            let (x, y) = (rgb(a, p), rgb(b, p));
            if x.iter().chain(&y).all(|v| v.is_finite()) {
                ciede2000(converter.lab(x), converter.lab(y)) as f32
            } else {
                f32::INFINITY
            }
        })
        .collect())
}

/// Compare two images in colour space `space` of `system`, diffuse white at `white_y`.
pub fn compare(a: &Image, b: &Image, system: &dyn ColourSystem, space: &str, white_y: f64) -> Result<Stats> {
    let space = system.canonical(space)?;
    let matrix = system.rgb_to_xyz(&space)?;
    let mut delta = delta_e_image(a, b, &LabConverter::new(matrix, white_y))?;
    Ok(summarise(&mut delta, &space, white_y))
}

fn summarise(delta: &mut [f32], space: &str, white_y: f64) -> Stats {
    let pixels = delta.len();
    let non_finite = delta.iter().filter(|d| !d.is_finite()).count();
    let finite = pixels - non_finite;
    let share = |limit: f32| delta.iter().filter(|&&d| d < limit).count() as f64 / pixels.max(1) as f64;
    let (under_1, under_2_3, under_5) = (share(1.0), share(2.3), share(5.0));
    let mean = if non_finite > 0 {
        f64::INFINITY
    } else {
        delta.iter().map(|&d| f64::from(d)).sum::<f64>() / finite.max(1) as f64
    };
    let mut histogram: Vec<Bin> = HISTOGRAM_EDGES
        .iter()
        .enumerate()
        .map(|(j, &from)| Bin { from, to: HISTOGRAM_EDGES.get(j + 1).copied(), count: 0 })
        .collect();
    for &d in delta.iter() {
        let d = f64::from(d);
        let j = if d.is_finite() {
            HISTOGRAM_EDGES.iter().rposition(|&e| d >= e).unwrap_or(0)
        } else {
            histogram.len() - 1
        };
        histogram[j].count += 1;
    }
    delta.sort_unstable_by(f32::total_cmp);
    let rank = |q: f64| -> f64 {
        if pixels == 0 {
            return 0.0;
        }
        let r = ((q * pixels as f64).ceil() as usize).clamp(1, pixels);
        f64::from(delta[r - 1])
    };
    Stats {
        pixels,
        mean,
        p95: rank(0.95),
        p99: rank(0.99),
        max: rank(1.0),
        under_1,
        under_2_3,
        under_5,
        non_finite,
        colorspace: space.to_string(),
        white_y,
        histogram,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The published CIEDE2000 test pairs (Sharma, Wu & Dalal 2005, Table 1), carried in the
    /// repository so a fresh clone tests against them.
    const SHARMA_TABLE: &str = include_str!("../tests/data/ciede2000_sharma2005.csv");

    #[test]
    fn ciede2000_matches_all_34_sharma_pairs() {
        let text = SHARMA_TABLE;
        let mut checked = 0;
        for line in text.lines().filter(|l| !l.starts_with('#') && !l.starts_with("pair")) {
            let v: Vec<f64> = line.split(',').map(|f| f.trim().parse().unwrap()).collect();
            let got = ciede2000([v[1], v[2], v[3]], [v[4], v[5], v[6]]);
            assert!((got - v[7]).abs() < 1e-4, "pair {}: {got} vs {}", v[0], v[7]);
            // The formula is symmetric.
            assert!((ciede2000([v[4], v[5], v[6]], [v[1], v[2], v[3]]) - got).abs() < 1e-9);
            checked += 1;
        }
        assert_eq!(checked, 34, "the Sharma table has 34 pairs");
    }

    #[test]
    fn white_maps_to_l_100() {
        use crate::colour::LinearSpace;
        let lab = LabConverter::new(LinearSpace::Rec709.rgb_to_xyz(), 1.0).lab([1.0; 3]);
        assert!((lab[0] - 100.0).abs() < 1e-9 && lab[1].abs() < 1e-9 && lab[2].abs() < 1e-9, "{lab:?}");
        let lab = LabConverter::new(LinearSpace::AcesCg.rgb_to_xyz(), 1.0).lab([0.18; 3]);
        assert!((lab[0] - 49.496).abs() < 1e-2 && lab[1].abs() < 1e-9, "{lab:?}");
    }

    #[test]
    fn stats_count_shares_and_ranks() {
        let mut d = vec![0.5f32, 1.5, 3.0, 10.0];
        let s = summarise(&mut d, "lin_rec709", 1.0);
        assert_eq!((s.mean, s.max, s.under_1, s.under_2_3, s.under_5), (3.75, 10.0, 0.25, 0.5, 0.75));
        assert_eq!(s.p95, 10.0);
    }
}
