//! The colour schedule, compiled once per capture into per-channel matrices (the OpenColorIO
//! "processor" idea: analyse the transform once, then run plain arithmetic per pixel).
//!
//! In channel `c` the frames are `I(c) = E_c · X(c)` with `E_c[k][i]` the colour of fixture `i`
//! in frame `k` (a K×N design matrix) and `X_i(c)` the image of fixture `i` alone. The compiled
//! schedule holds, per channel, the pseudo-inverse `P_c = E_c⁺` (with each frame's exposure
//! folded in) and a weight saying how much that channel can tell the fixtures apart:
//! `w_c = det(E_cᵀ E_c)`. For the paper's two-frame swap that weight is
//! `(L2² − L1²)²`, which makes the pooled estimate in [`crate::solve`] exactly the paper's
//! least-squares formula; a channel where the colours agree gets weight 0.

use crate::manifest::ResolvedManifest;
use crate::numeric::jacobi;
use crate::{Error, Result};

/// A channel whose relative Gram determinant is below this tells the fixtures nothing.
const INDEPENDENCE_FLOOR: f64 = 1e-6;

const CHANNEL_NAMES: [&str; 3] = ["red", "green", "blue"];

/// A colour schedule ready for the per-pixel kernels.
#[derive(Debug, Clone, PartialEq)]
pub struct Schedule {
    /// Number of fixtures N.
    pub fixtures: usize,
    /// Number of frames K.
    pub frames: usize,
    /// Per channel, `P_c` with exposures folded in: `X_i(c) = Σ_k unmix[c][i*K + k] · I_k(c)`.
    pub unmix: [Vec<f32>; 3],
    /// Per channel and fixture, `Σ_k P_c[i][k]`: how much of the ambient frame to take off `X_i`.
    pub ambient: [Vec<f32>; 3],
    /// Per channel, the weight of that channel in pooling β (largest = 1).
    pub weight: [f32; 3],
    /// Per channel, whether the frames tell every fixture apart there (the design has full
    /// column rank), so that `unmix` gives each fixture's own light exactly: per-channel
    /// separation is possible in that channel.
    pub separable: [bool; 3],
}

impl Schedule {
    /// Compile a manifest's schedule; refuses one where no channel tells the fixtures apart.
    pub fn compile(manifest: &ResolvedManifest) -> Result<Schedule> {
        let (n, k) = (manifest.fixtures.len(), manifest.frames.len());
        let emit: Vec<Vec<[f32; 3]>> = (0..k).map(|f| (0..n).map(|i| manifest.emit(f, i)).collect()).collect();
        let exposure: Vec<f32> = manifest.frames.iter().map(|f| f.exposure).collect();
        Schedule::from_colours(&manifest.fixtures, &emit, &exposure)
    }

    /// Compile a schedule from its colours directly: `emit[k][i]` is fixture `i`'s RGB in frame
    /// `k`, `exposure[k]` frame `k`'s exposure, `fixtures` the names errors use. What the OpenFX
    /// plugin calls on every render, without a manifest to write and check.
    ///
    /// ```
    /// use symlight_core::Schedule;
    ///
    /// let (l1, l2) = ([0.77, 0.11, 0.19], [0.07, 0.08, 0.23]);
    /// let fixtures = ["key".to_string(), "fill".to_string()];
    /// let swap = Schedule::from_colours(&fixtures, &[vec![l1, l2], vec![l2, l1]], &[1.0, 1.0])?;
    /// assert_eq!((swap.fixtures, swap.frames), (2, 2));
    /// // The same colours in both frames tell the fixtures apart in no channel: refused.
    /// assert!(Schedule::from_colours(&fixtures, &[vec![l1, l1], vec![l1, l1]], &[1.0, 1.0]).is_err());
    /// # Ok::<(), symlight_core::Error>(())
    /// ```
    pub fn from_colours(fixtures: &[String], emit: &[Vec<[f32; 3]>], exposure: &[f32]) -> Result<Schedule> {
        let (n, k) = (fixtures.len(), emit.len());
        if exposure.len() != k || emit.iter().any(|frame| frame.len() != n) {
            return Err(Error::Invalid(format!(
                "a schedule of {k} frames needs {k} exposures and {n} colours per frame"
            )));
        }
        if k < n {
            return Err(Error::Schedule(format!(
                "{k} frames cannot separate {n} fixtures: the schedule needs at least one frame per fixture"
            )));
        }
        let mut unmix: [Vec<f32>; 3] = Default::default();
        let mut ambient: [Vec<f32>; 3] = Default::default();
        let mut weight = [0.0f64; 3];
        let mut independence = [0.0f64; 3];
        let mut confused: Vec<Vec<usize>> = Vec::new();
        for c in 0..3 {
            let design: Vec<Vec<f64>> = (0..k).map(|f| (0..n).map(|i| f64::from(emit[f][i][c])).collect()).collect();
            let compiled = compile_channel(&design)
                .map_err(|why| Error::Schedule(format!("the {} channel: {why}", CHANNEL_NAMES[c])))?;
            unmix[c] = (0..n)
                .flat_map(|i| {
                    let row = &compiled.pinv[i];
                    (0..k).map(move |f| (row[f] / f64::from(exposure[f])) as f32)
                })
                .collect();
            ambient[c] = compiled.pinv.iter().map(|row| row.iter().sum::<f64>() as f32).collect();
            weight[c] = compiled.det;
            independence[c] = compiled.independence;
            confused.push(compiled.confused);
        }
        if independence.iter().all(|&v| v < INDEPENDENCE_FLOOR) {
            // Name the fixtures no channel tells apart (in every channel's near-null space).
            let mut names: Vec<&str> = (0..n)
                .filter(|i| confused.iter().all(|c: &Vec<usize>| c.contains(i)))
                .map(|i| fixtures[i].as_str())
                .collect();
            if names.len() < 2 {
                names = fixtures.iter().map(String::as_str).collect();
            }
            return Err(Error::Schedule(format!(
                "fixtures {} cannot be told apart: in every channel their colours across the frames are \
                 proportional (the same light up to a factor), so nothing separates them; give them \
                 different colours in at least one channel, or add a frame where they differ",
                names.join(" and ")
            )));
        }
        for c in 0..3 {
            if independence[c] < INDEPENDENCE_FLOOR {
                weight[c] = 0.0;
            }
        }
        let strongest = weight.iter().cloned().fold(0.0, f64::max);
        let weight = weight.map(|w| (w / strongest) as f32);
        let separable = independence.map(|v| v >= INDEPENDENCE_FLOOR);
        Ok(Schedule { fixtures: n, frames: k, unmix, ambient, weight, separable })
    }

    /// Fixture `i`'s own light `X_i(c)` at one pixel: the frames' samples of channel `c`
    /// (`sample(k)` for frame `k`) unmixed, less the dark frame's sample `dark` (if any).
    pub fn unmix_pixel(&self, c: usize, i: usize, sample: impl Fn(usize) -> f32, ambient: Option<f32>) -> f32 {
        let k = self.frames;
        let x: f32 = self.unmix[c][i * k..(i + 1) * k].iter().enumerate().map(|(f, u)| u * sample(f)).sum();
        match ambient {
            Some(a) => x - self.ambient[c][i] * a,
            None => x,
        }
    }
}

struct CompiledChannel {
    /// N×K pseudo-inverse of the design.
    pinv: Vec<Vec<f64>>,
    /// det(EᵀE): the pooling weight (for the swap, the paper's `(L2² − L1²)²`).
    det: f64,
    /// det(EᵀE) / ‖E‖_F^(2N): scale-free measure of how independent the fixtures are here.
    independence: f64,
    /// The fixtures this channel cannot tell apart (those in the design's near-null space).
    confused: Vec<usize>,
}

fn compile_channel(design: &[Vec<f64>]) -> std::result::Result<CompiledChannel, String> {
    let (k, n) = (design.len(), design[0].len());
    let gram: Vec<Vec<f64>> =
        (0..n).map(|a| (0..n).map(|b| (0..k).map(|f| design[f][a] * design[f][b]).sum()).collect()).collect();
    let norm2: f64 = (0..n).map(|i| gram[i][i]).sum();
    if norm2 <= 0.0 {
        return Err("no frame gives any light in it, so its reflectance cannot be measured".into());
    }
    let (values, vectors) = symmetric_eigen(&gram);
    let cutoff = values.iter().cloned().fold(0.0, f64::max) * 1e-10;
    // P = V Λ⁺ Vᵀ Eᵀ
    let pinv: Vec<Vec<f64>> = (0..n)
        .map(|i| {
            (0..k)
                .map(|f| {
                    (0..n)
                        .filter(|&j| values[j] > cutoff)
                        .map(|j| {
                            let vte: f64 = (0..n).map(|m| vectors[m][j] * design[f][m]).sum();
                            vectors[i][j] * vte / values[j]
                        })
                        .sum()
                })
                .collect()
        })
        .collect();
    // The per-channel sum S = Σ_i X_i must be exact even where fixtures cannot be told apart:
    // the all-ones vector has to lie in the row space of the design.
    let sum_error: f64 = (0..n)
        .map(|i| {
            let reproduced: f64 = (0..k).map(|f| (0..n).map(|m| pinv[m][f]).sum::<f64>() * design[f][i]).sum();
            (reproduced - 1.0).abs()
        })
        .fold(0.0, f64::max);
    if sum_error > 1e-6 {
        return Err("the frames do not determine the total light (some fixture is never lit in it)".into());
    }
    let det: f64 = values.iter().product();
    let largest = values.iter().cloned().fold(0.0, f64::max);
    let mut confused: Vec<usize> =
        (0..n).filter(|&i| (0..n).any(|j| values[j] < largest * 1e-6 && vectors[i][j].abs() > 0.1)).collect();
    confused.dedup();
    Ok(CompiledChannel { pinv, det, independence: (det / norm2.powi(n as i32)).max(0.0), confused })
}

/// Eigen-decomposition of a small symmetric positive semi-definite matrix by Jacobi rotations
/// ([`crate::numeric::jacobi`]): returns (eigenvalues, at least 0, eigenvectors as columns).
pub(crate) fn symmetric_eigen(matrix: &[Vec<f64>]) -> (Vec<f64>, Vec<Vec<f64>>) {
    let n = matrix.len();
    let mut a = matrix.to_vec();
    let mut v: Vec<Vec<f64>> = (0..n).map(|i| (0..n).map(|j| f64::from(u8::from(i == j))).collect()).collect();
    jacobi(&mut a, &mut v);
    ((0..n).map(|i| a[i][i].max(0.0)).collect(), v)
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::path::Path;

    fn swap_manifest(l1: [f32; 3], l2: [f32; 3]) -> ResolvedManifest {
        let text = serde_json::json!({
            "symlight": 1, "name": "t", "colorspace": "lin_rec709", "fixtures": ["key", "fill"],
            "frames": [ {"image": "A.exr", "emit": {"key": l1, "fill": l2}},
                        {"image": "B.exr", "emit": {"key": l2, "fill": l1}} ] });
        ResolvedManifest::parse(&text.to_string(), Path::new("m.json")).unwrap()
    }

    #[test]
    fn swap_unmix_inverts_the_design() {
        let s = Schedule::compile(&swap_manifest([0.77, 0.11, 0.19], [0.07, 0.08, 0.23])).unwrap();
        let (l1, l2) = (0.77f32, 0.07f32);
        // E = [[l1, l2], [l2, l1]] so E⁻¹ = [[l1, -l2], [-l2, l1]] / (l1² - l2²).
        let det = l1 * l1 - l2 * l2;
        let want = [l1 / det, -l2 / det, -l2 / det, l1 / det];
        for (got, want) in s.unmix[0].iter().zip(want) {
            assert!((got - want).abs() < 1e-5, "{got} vs {want}");
        }
    }

    #[test]
    fn swap_weights_are_the_papers() {
        let (l1, l2) = ([0.77f64, 0.11, 0.19], [0.07f64, 0.08, 0.23]);
        let s = Schedule::compile(&swap_manifest(l1.map(|v| v as f32), l2.map(|v| v as f32))).unwrap();
        // Relative weights must be (L2² - L1²)² per channel.
        let paper: Vec<f64> = (0..3).map(|c| (l2[c] * l2[c] - l1[c] * l1[c]).powi(2)).collect();
        let top = paper.iter().cloned().fold(0.0, f64::max);
        for (c, (weight, paper)) in s.weight.iter().zip(&paper).enumerate() {
            assert!((f64::from(*weight) - paper / top).abs() < 1e-5, "channel {c}");
        }
    }

    #[test]
    fn identical_colours_are_refused_naming_the_fixtures() {
        let err = Schedule::compile(&swap_manifest([0.5, 0.2, 0.1], [0.5, 0.2, 0.1])).unwrap_err().to_string();
        assert!(err.contains("fixtures key and fill cannot be told apart"), "{err}");
    }

    #[test]
    fn a_channel_with_equal_colours_gets_no_weight() {
        let s = Schedule::compile(&swap_manifest([0.7, 0.2, 0.1], [0.1, 0.2, 0.7])).unwrap();
        assert_eq!(s.weight[1], 0.0);
        // ...but the total light in it is still exact: Σ_i P[i][k] = 1 / (l1 + l2) for each frame.
        let sum0 = s.unmix[1][0] + s.unmix[1][2];
        assert!((sum0 - 1.0 / 0.4).abs() < 1e-5, "{sum0}");
    }
}
