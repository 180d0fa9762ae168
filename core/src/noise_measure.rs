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
/// if too few samples are usable. Per channel, measured on the phase of a 2 × 2 mosaic whose
/// differences are largest ([`loudest_phase`]): the noise of the sensor's own samples, which a
/// demosaic averages down at the samples it interpolates.
pub fn from_repeat(a: &Image, b: &Image, white: Option<f32>) -> Option<NoiseModel> {
    let usable = |v: f32| v > 0.0 && white.is_none_or(|w| v < w);
    let width = a.width.max(1);
    // (level, |difference| / √2): the difference's σ is √2 × each frame's.
    let mut points: Vec<(f32, f32)> = Vec::new();
    for (pa, pb) in a.channels.iter().zip(&b.channels) {
        let mut phases: [Vec<(f32, f32)>; 4] = Default::default();
        for (p, (&x, &y)) in pa.iter().zip(pb).enumerate() {
            if usable(x) && usable(y) {
                phases[(p % width) % 2 + 2 * ((p / width) % 2)]
                    .push((0.5 * (x + y), (x - y).abs() / std::f32::consts::SQRT_2));
            }
        }
        points.extend(loudest_phase(phases));
    }
    fit_bands(points)
}

/// Of a channel's points in the four phases of a 2 × 2 mosaic (even and odd columns and rows),
/// those of the phase with the largest median difference (of the phases with enough points;
/// all of them if none has). A Bayer demosaic measures each channel at one phase in four (green
/// two) and interpolates the rest, averaging two or four samples' noise: a bilinear one leaves
/// 0.56–0.63 of the sensor's variance over all pixels, and the noise-aware estimate, which
/// takes the noise of neighbours for independent, needs the sensor's. Without a mosaic the
/// phases agree (the largest of four medians of a few thousand samples reads a few percent high).
fn loudest_phase(phases: [Vec<(f32, f32)>; 4]) -> Vec<(f32, f32)> {
    let loudness = |points: &[(f32, f32)]| {
        let mut values: Vec<f32> = points.iter().map(|p| p.1).collect();
        median(&mut values).unwrap_or(0.0)
    };
    let enough = |points: &Vec<(f32, f32)>| points.len() >= MIN_BAND * BANDS;
    if !phases.iter().any(enough) {
        return phases.into_iter().flatten().collect();
    }
    phases.into_iter().filter(enough).max_by(|x, y| loudness(x).total_cmp(&loudness(y))).unwrap_or_default()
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

    /// Two shots through a Bayer mosaic (RGGB) and a bilinear demosaic, which averages the noise of
    /// the samples it interpolates: measured on the phase of the sensor's own samples, the
    /// noise is the sensor's (over all pixels it would read about 0.75 of its σ).
    #[test]
    fn a_repeated_frame_through_a_demosaic_measures_the_sensors_noise() {
        let (width, height) = (96, 64);
        let mut rng = Rng(41);
        let scene: Vec<f32> = (0..width * height).map(|_| 0.1 + 0.6 * rng.uniform()).collect();
        let phase = |x: usize, y: usize| match (x % 2, y % 2) {
            (0, 0) => 0,
            (1, 1) => 2,
            _ => 1,
        };
        let read = 0.004f32;
        let shot = |rng: &mut Rng| -> Image {
            let raw: Vec<f32> = (0..width * height).map(|p| scene[p] + read * rng.gaussian()).collect();
            let channel = |c: usize| -> Vec<f32> {
                (0..width * height)
                    .map(|p| {
                        let (x, y) = (p % width, p / width);
                        let (mut sum, mut count) = (0.0, 0.0);
                        for v in y.saturating_sub(1)..(y + 2).min(height) {
                            for u in x.saturating_sub(1)..(x + 2).min(width) {
                                if phase(u, v) == c && (phase(x, y) != c || (u, v) == (x, y)) {
                                    sum += raw[v * width + u];
                                    count += 1.0;
                                }
                            }
                        }
                        sum / count
                    })
                    .collect()
            };
            Image { width, height, channels: (0..3).map(channel).collect() }
        };
        let (a, b) = (shot(&mut rng), shot(&mut rng));
        let got = from_repeat(&a, &b, Some(1.0)).unwrap();
        assert!((got.read / read - 1.0).abs() < 0.1 && got.shot == 0.0, "measured {got:?} for the sensor's {read}");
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
