//! The edit operations on one fixture's β, and share restoration.

use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use super::blur::gaussian_blur;
use super::poisson::{divergence, gradient, Poisson};
use crate::{Error, Image, Result, Solved};

/// What an edit does to the gradient field of β (or, for `Paint`, to β itself).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(tag = "op", rename_all = "lowercase")]
pub enum Operation {
    /// Gradient gain: `amount > 1` hardens the fall-off, `< 1` softens it.
    Scale {
        /// The gain.
        amount: f64,
    },
    /// Turn the field by `degrees` (clockwise on screen) about `(cx, cy)` (pixels; default the centre).
    Rotate {
        /// The angle.
        degrees: f64,
        /// Centre x in pixels.
        #[serde(default, skip_serializing_if = "Option::is_none")]
        cx: Option<f64>,
        /// Centre y in pixels.
        #[serde(default, skip_serializing_if = "Option::is_none")]
        cy: Option<f64>,
    },
    /// Move the light pool by `(dx, dy)` pixels.
    Translate {
        /// Shift right.
        dx: f64,
        /// Shift down.
        dy: f64,
    },
    /// Blur the gradients (Gaussian, σ = `radius` pixels): softer, wider light.
    Diffuse {
        /// σ in pixels.
        radius: f64,
    },
    /// Unsharp the gradients: `g + amount·(g − blur(g, radius))`.
    Sharpen {
        /// How much.
        amount: f64,
        /// σ of the blur in pixels.
        #[serde(default = "default_sharpen_radius")]
        radius: f64,
    },
    /// Set β to `value`, or multiply it by `multiply`, where the mask is.
    Paint {
        /// The share to set.
        #[serde(default, skip_serializing_if = "Option::is_none")]
        value: Option<f64>,
        /// The factor to multiply by.
        #[serde(default, skip_serializing_if = "Option::is_none")]
        multiply: Option<f64>,
    },
}

fn default_sharpen_radius() -> f64 {
    4.0
}

/// One edit, ready to apply: the fixture's index, its weights (strength × feathered mask, or
/// a constant when there is no mask) and the feathered mask itself.
#[derive(Debug, Clone, PartialEq)]
pub struct Edit {
    /// What to do.
    pub operation: Operation,
    /// The fixture (index into the manifest's fixtures).
    pub fixture: usize,
    /// The feathered mask in [0, 1], one value per pixel; `None` applies everywhere.
    pub mask: Option<Vec<f32>>,
    /// Scales the effect (0 = none, 1 = full).
    pub strength: f64,
}

/// Apply edits in order to a solved capture's β. The separated lights and β's uncertainty
/// describe the unedited capture, so they are dropped: the edited capture relights from its
/// edited β and `S` (see [`forget_unedited`]).
///
/// ```no_run
/// use symlight_core::{edit, io};
///
/// let mut solved = io::read_solved("shot010.solved.exr".as_ref())?;
/// let specs = [edit::parse_op("diffuse fixture=key radius=6")?];
/// let edits = edit::resolve(&specs, &solved)?;
/// edit::apply(&mut solved, &edits)?;
/// assert!(solved.lights.is_none() && solved.beta_sigma.is_none());
/// # Ok::<(), symlight_core::Error>(())
/// ```
pub fn apply(solved: &mut Solved, edits: &[Edit]) -> Result<()> {
    apply_to_beta(solved, edits)?;
    forget_unedited(solved);
    Ok(())
}

/// Drop what describes β before an edit: the separated `light.*` layers (a relight would use
/// them and ignore the edit) and `beta_sigma`.
pub fn forget_unedited(solved: &mut Solved) {
    if solved.lights.take().is_some() {
        tracing::info!("the separated lights are dropped: an edited capture relights from its edited β");
    }
    solved.beta_sigma = None;
}

fn apply_to_beta(solved: &mut Solved, edits: &[Edit]) -> Result<()> {
    let (w, h) = (solved.width(), solved.height());
    let mut solver: Option<Poisson> = None;
    for edit in edits {
        if edit.fixture >= solved.beta.channels.len() {
            return Err(Error::Invalid(format!(
                "edit of fixture {} in a capture of {}",
                edit.fixture,
                solved.beta.channels.len()
            )));
        }
        if edit.mask.as_ref().is_some_and(|m| m.len() != w * h) {
            return Err(Error::Invalid("mask size differs from the capture".into()));
        }
        let beta = &solved.beta.channels[edit.fixture];
        let weight = |p: usize| edit.strength * edit.mask.as_ref().map_or(1.0, |m| f64::from(m[p]));
        let edited: Vec<f64> = match edit.operation {
            Operation::Paint { value, multiply } => (0..w * h)
                .map(|p| {
                    let b = f64::from(beta[p]);
                    let target = match (value, multiply) {
                        (Some(v), _) => v,
                        (None, Some(m)) => b * m,
                        (None, None) => b,
                    };
                    b + weight(p) * (target - b)
                })
                .collect(),
            operation => {
                let (gx, gy) = gradient(beta, w, h);
                let (tx, ty, warped_mean) = transform(operation, beta, &gx, &gy, w, h);
                let blend = |g: &[f64], t: &[f64]| -> Vec<f64> {
                    (0..w * h).map(|p| g[p] + weight(p) * (t[p] - g[p])).collect()
                };
                let (bx, by) = (blend(&gx, &tx), blend(&gy, &ty));
                let solver = solver.get_or_insert_with(|| Poisson::new(w, h));
                let mean =
                    warped_mean.unwrap_or_else(|| beta.iter().map(|v| f64::from(*v)).sum::<f64>() / (w * h) as f64);
                let reconstructed = solver.solve(&divergence(&bx, &by, w, h), mean);
                match &edit.mask {
                    None => reconstructed,
                    Some(mask) => blend_into(beta, &reconstructed, mask),
                }
            }
        };
        for (b, e) in solved.beta.channels[edit.fixture].iter_mut().zip(&edited) {
            *b = e.clamp(0.0, 1.0) as f32;
        }
        restore_shares(&mut solved.beta, edit.fixture);
    }
    Ok(())
}

/// `β + m·(β' + c − β)`, with the offset `c` that makes `β'` meet `β` across the feather band
/// (weights `m(1 − m)`; the mask interior when there is no soft band).
fn blend_into(beta: &[f32], reconstructed: &[f64], mask: &[f32]) -> Vec<f64> {
    let band = |m: f32| f64::from(m * (1.0 - m));
    let (mut sum, mut weight) = (0.0, 0.0);
    for ((b, r), m) in beta.iter().zip(reconstructed).zip(mask) {
        let wgt = if band(*m) > 0.0 { band(*m) } else { 0.0 };
        sum += wgt * (f64::from(*b) - r);
        weight += wgt;
    }
    let offset = if weight > 0.0 { sum / weight } else { 0.0 };
    beta.iter()
        .zip(reconstructed)
        .zip(mask)
        .map(|((b, r), m)| {
            let b = f64::from(*b);
            b + f64::from(*m) * (r + offset - b)
        })
        .collect()
}

/// The edited fixture keeps its (clamped) share; the others share the rest in proportion.
pub fn restore_shares(beta: &mut Image, edited: usize) {
    let n = beta.channels.len();
    for p in 0..beta.pixel_count() {
        let own = beta.channels[edited][p].clamp(0.0, 1.0);
        beta.channels[edited][p] = own;
        let others: f32 = (0..n).filter(|&i| i != edited).map(|i| beta.channels[i][p].max(0.0)).sum();
        let rest = 1.0 - own;
        for i in (0..n).filter(|&i| i != edited) {
            let v = beta.channels[i][p].max(0.0);
            beta.channels[i][p] = if others > 0.0 { v * rest / others } else { rest / (n - 1) as f32 };
        }
    }
}

/// `T(g)` for the gradient operations, and for the warps (translate, rotate) the mean of the
/// warped map, which the reconstruction keeps instead of the original mean.
///
/// A warp's field is the gradient of the warped β, `∇(β∘φ)`, sampled bilinearly with
/// half-sample reflection at the borders (the Neumann extension): for a rigid motion that is the
/// field turned and moved with the light (`R·g(φ(p))`), and it stays exactly integrable, so
/// whole-pixel moves and full turns reconstruct exactly.
fn transform(
    operation: Operation,
    beta: &[f32],
    gx: &[f64],
    gy: &[f64],
    w: usize,
    h: usize,
) -> (Vec<f64>, Vec<f64>, Option<f64>) {
    let warp = |from: &(dyn Fn(f64, f64) -> (f64, f64) + Sync)| {
        let warped: Vec<f32> = (0..w * h)
            .into_par_iter()
            .map(|p| {
                let (sx, sy) = from((p % w) as f64, (p / w) as f64);
                bilinear_reflected(beta, w, h, sx, sy) as f32
            })
            .collect();
        let mean = warped.iter().map(|v| f64::from(*v)).sum::<f64>() / (w * h) as f64;
        let (tx, ty) = gradient(&warped, w, h);
        (tx, ty, Some(mean))
    };
    match operation {
        Operation::Scale { amount } => {
            (gx.iter().map(|g| g * amount).collect(), gy.iter().map(|g| g * amount).collect(), None)
        }
        Operation::Translate { dx, dy } => warp(&|x, y| (x - dx, y - dy)),
        Operation::Rotate { degrees, cx, cy } => {
            let (cx, cy) = (cx.unwrap_or((w as f64 - 1.0) / 2.0), cy.unwrap_or((h as f64 - 1.0) / 2.0));
            let (sin, cos) = degrees.to_radians().sin_cos();
            // Where each pixel's light came from: the inverse rotation about the centre.
            warp(&|x, y| {
                let (x, y) = (x - cx, y - cy);
                (cos * x + sin * y + cx, -sin * x + cos * y + cy)
            })
        }
        Operation::Diffuse { radius } => (gaussian_blur(gx, w, h, radius), gaussian_blur(gy, w, h, radius), None),
        Operation::Sharpen { amount, radius } => {
            let sharpen = |g: &[f64]| {
                let blurred = gaussian_blur(g, w, h, radius);
                g.iter().zip(&blurred).map(|(g, b)| g + amount * (g - b)).collect()
            };
            (sharpen(gx), sharpen(gy), None)
        }
        Operation::Paint { .. } => (gx.to_vec(), gy.to_vec(), None),
    }
}

/// Half-sample reflection of a coordinate into `[0, n − 1]` (…, 1, 0 | 0, 1, …, n−1 | n−1, …).
fn reflect(v: f64, n: usize) -> f64 {
    let period = 2.0 * n as f64;
    let m = (v + 0.5).rem_euclid(period);
    let r = if m < n as f64 { m } else { period - m };
    (r - 0.5).clamp(0.0, (n - 1) as f64)
}

/// Bilinear sample of `f` at (x, y), reflected at the borders.
fn bilinear_reflected(f: &[f32], w: usize, h: usize, x: f64, y: f64) -> f64 {
    let (x, y) = (reflect(x, w), reflect(y, h));
    let (x0, y0) = (x.floor() as usize, y.floor() as usize);
    let (x1, y1) = ((x0 + 1).min(w - 1), (y0 + 1).min(h - 1));
    let (tx, ty) = (x - x0 as f64, y - y0 as f64);
    let at = |x: usize, y: usize| f64::from(f[y * w + x]);
    let top = at(x0, y0) * (1.0 - tx) + at(x1, y0) * tx;
    let bottom = at(x0, y1) * (1.0 - tx) + at(x1, y1) * tx;
    top * (1.0 - ty) + bottom * ty
}
