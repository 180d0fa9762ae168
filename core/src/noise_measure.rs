//! The sensor's noise measured where the capture allows it, without a model of the scene.
//!
//! Estimating noise from a lone pair cannot tell frame noise from pixel-scale texture in one
//! fixture's light (both are deviations from the β model of the same size), so two frames
//! under the same colours, or a dark frame, are better witnesses:
//! - **A repeated schedule entry.** Two frames with the same colours and exposure hold the same
//!   light; their difference is noise alone, whatever the scene (`var(I_j − I_k) = 2σ²(I)`),
//!   spatially correlated (demosaiced) or not. Fitted over bands of brightness as
//!   `σ² = read² + shot · I`.
//! - **A black dark frame.** Every fixture off and no ambient light: what is left is the read
//!   noise, clipped at the black level, so about half the samples are 0 (censored) and σ comes
//!   from the positive half alone (the median of a half-normal is 0.6745 σ). A dark frame that
//!   holds ambient light also holds the set's texture under it, which no statistic of one frame
//!   tells from noise: it is not used.
//!
//! Both leave out clipped samples (at or above the white level) and samples at 0 (censored).

use crate::image::Image;
use crate::noise::NoiseModel;
use crate::numeric::median;

/// Bands of brightness the shot noise is fitted over, and the fewest samples a band needs.
const BANDS: usize = 8;
const MIN_BAND: usize = 64;

/// The median of `|x|` divided by this is σ for Gaussian `x`.
const MAD: f64 = 0.674_489_75;

/// Where the noise model came from, for the log and the solved file.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum NoiseSource {
    /// The manifest's `noise`.
    Manifest,
    /// Two frames of the schedule under the same colours.
    RepeatedFrames,
    /// The dark frame (read noise), with the shot noise estimated from the frames.
    DarkFrame,
    /// Estimated from the frames alone (`crate::noise_estimate`).
    Estimated,
}

impl NoiseSource {
    /// The words the log uses.
    pub fn describe(self) -> &'static str {
        match self {
            NoiseSource::Manifest => "the manifest",
            NoiseSource::RepeatedFrames => "two frames under the same colours",
            NoiseSource::DarkFrame => "the dark frame (read) and the frames (shot)",
            NoiseSource::Estimated => "estimated from the frames",
        }
    }
}

/// The noise of two frames under the same light (`white`: the clip level, if known), or `None`
/// if too few samples are usable.
pub fn from_repeat(a: &Image, b: &Image, white: Option<f32>) -> Option<NoiseModel> {
    let usable = |v: f32| v > 0.0 && white.is_none_or(|w| v < w);
    // (level, |difference| / √2): the difference's σ is √2 × each frame's.
    let mut points: Vec<(f32, f32)> = Vec::new();
    for (pa, pb) in a.channels.iter().zip(&b.channels) {
        for (&x, &y) in pa.iter().zip(pb) {
            if usable(x) && usable(y) {
                points.push((0.5 * (x + y), (x - y).abs() / std::f32::consts::SQRT_2));
            }
        }
    }
    fit_bands(points)
}

/// The read noise of a black dark frame (`white`: the clip level, if known): `None` unless
/// at least a third of its samples are at 0 (the black level clipped the noise; more light
/// than noise, and the frame's texture would pass for noise) and enough are above it.
pub fn read_noise_from_dark(dark: &Image, white: Option<f32>) -> Option<f32> {
    let unclipped = |v: f32| white.is_none_or(|w| v < w);
    let samples = dark.channels.iter().flatten().copied().filter(|v| unclipped(*v));
    let (zeros, mut positives): (Vec<f32>, Vec<f32>) = samples.partition(|v| *v <= 0.0);
    if zeros.len() * 2 < positives.len() || positives.len() < MIN_BAND {
        return None;
    }
    median(&mut positives).map(|m| (f64::from(m) / MAD) as f32)
}

/// `σ² = read² + shot · I` fitted to `(level, |x|)` points of zero-mean noise of σ(level), over
/// bands of brightness (median-based, so a minority of outliers does not move it).
fn fit_bands(mut points: Vec<(f32, f32)>) -> Option<NoiseModel> {
    if points.len() < MIN_BAND {
        return None;
    }
    let sigma = |band: &[(f32, f32)]| {
        let mut values: Vec<f32> = band.iter().map(|p| p.1).collect();
        median(&mut values).map(|m| f64::from(m) / MAD)
    };
    let overall = sigma(&points)?;
    points.sort_by(|a, b| a.0.total_cmp(&b.0));
    let bands: Vec<(f64, f64)> = points
        .chunks(points.len().div_ceil(BANDS))
        .filter(|band| band.len() >= MIN_BAND)
        .filter_map(|band| {
            let mut levels: Vec<f32> = band.iter().map(|p| p.0).collect();
            Some((f64::from(median(&mut levels)?), sigma(band)?.powi(2)))
        })
        .collect();
    // Weighted least squares on relative errors: weight 1/var².
    let (mut s1, mut sl, mut sll, mut sv, mut slv) = (0.0, 0.0, 0.0, 0.0, 0.0);
    for &(level, variance) in &bands {
        let w = 1.0 / (variance * variance).max(f64::MIN_POSITIVE);
        (s1, sl, sll, sv, slv) =
            (s1 + w, sl + w * level, sll + w * level * level, sv + w * variance, slv + w * level * variance);
    }
    let det = s1 * sll - sl * sl;
    if bands.len() >= 3 && det > 0.0 {
        let (read2, shot) = ((sv * sll - slv * sl) / det, (slv * s1 - sv * sl) / det);
        // The shot part matters if it explains a fifth of the variance, on average over bands.
        let share = bands.iter().map(|&(l, v)| shot * l / v).sum::<f64>() / bands.len() as f64;
        if shot > 0.0 && share >= 0.2 {
            let read2 = if read2 > 0.0 { read2 } else { 0.0 };
            return Some(NoiseModel { read: read2.sqrt() as f32, shot: shot as f32 });
        }
    }
    Some(NoiseModel { read: overall as f32, shot: 0.0 })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::rng::Rng;

    /// A textured scene (pixel-scale texture: what defeats an estimate from one pair) and two
    /// frames of it under the same light with noise `σ² = read² + shot · I`, clipped at 0 and 1.
    fn pair(read: f32, shot: f32) -> (Image, Image) {
        let (width, height) = (96, 64);
        let mut rng = Rng(31);
        let scene: Vec<f32> = (0..width * height).map(|_| 0.02 + 0.9 * rng.uniform()).collect();
        let frame = |rng: &mut Rng| Image {
            width,
            height,
            channels: (0..3)
                .map(|c| {
                    scene
                        .iter()
                        .map(|v| {
                            let v = v * [1.0, 0.7, 0.4][c];
                            (v + (read * read + shot * v).sqrt() * rng.gaussian()).clamp(0.0, 1.0)
                        })
                        .collect()
                })
                .collect(),
        };
        (frame(&mut rng), frame(&mut rng))
    }

    #[test]
    fn a_repeated_frame_measures_read_and_shot_noise_through_texture_and_clipping() {
        for (read, shot) in [(0.002f32, 0.0f32), (0.01, 0.0), (0.001, 4e-5), (0.0005, 1e-4)] {
            let (a, b) = pair(read, shot);
            let got = from_repeat(&a, &b, Some(1.0)).unwrap();
            // The variance at I = 0.3, within 15%.
            let (want, measured) = (read * read + shot * 0.3, got.read * got.read + got.shot * 0.3);
            assert!((measured / want - 1.0).abs() < 0.15, "read {read}, shot {shot}: measured {got:?}");
        }
        let (a, _) = pair(0.0, 0.0);
        assert_eq!(from_repeat(&a, &a, Some(1.0)).unwrap().read, 0.0, "identical frames have no noise");
    }

    #[test]
    fn a_black_dark_frame_measures_the_read_noise_and_a_lit_one_says_nothing() {
        let (width, height) = (64, 48);
        let mut rng = Rng(5);
        for (level, sigma) in [(0.0f32, 0.002f32), (0.0, 0.01), (0.0, 0.0005)] {
            let dark = Image {
                width,
                height,
                channels: (0..3)
                    .map(|_| (0..width * height).map(|_| (level + sigma * rng.gaussian()).max(0.0)).collect())
                    .collect(),
            };
            let got = read_noise_from_dark(&dark, None).unwrap();
            assert!((got / sigma - 1.0).abs() < 0.1, "dark level {level}, σ {sigma}: measured {got}");
        }
        // Ambient light: the frame's texture would pass for noise, so it says nothing.
        let lit = Image {
            width,
            height,
            channels: vec![(0..width * height).map(|p| 0.05 + 0.01 * (p % 7) as f32).collect()],
        };
        assert_eq!(read_noise_from_dark(&lit, None), None);
    }
}
