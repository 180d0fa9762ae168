//! Frames → β per fixture and the reflectance image `S`.
//!
//! Per channel the compiled [`Schedule`] unmixes the frames into each fixture's light,
//! `X_i(c) = Σ_k P_c[i][k] · I_k(c)` (ambient taken off), and `S(c) = Σ_i X_i(c)`. The β model
//! `X_i(c) = β_i S(c)` is then fitted across the three channels by weighted least squares:
//!
//! `β_i = Σ_c w_c S(c) X_i(c) / Σ_c w_c S(c)²`
//!
//! For the paper's two-frame swap, `S = (I1+I2)/(L1+L2)`, `w_c = (L2²−L1²)²`, and this is exactly
//! the paper's pooled solution of `β·(I1+I2)(L2−L1) = I2·L2 − I1·L1`; it extends unchanged to more
//! frames and fixtures. β is clamped to the physical range and renormalised (`Σ β_i = 1`); a pixel
//! no light reaches gets equal shares and `S = 0` from the kernel; [`crate::pipeline`] then fills β
//! in from the surroundings there and where a frame is clipped ([`crate::clip`]).
//!
//! The kernel runs over chunks of pixels in parallel (rayon), each chunk a handful of
//! straight-line loops over slices that the compiler vectorises; nothing is allocated per pixel
//! and nothing branches on the model.

use rayon::prelude::*;

use crate::error::{Error, Result};
use crate::image::{chunk_planes_mut, window, Image};
use crate::manifest::ResolvedManifest;
use crate::schedule::Schedule;
use crate::solved::Solved;

/// Pixels per work item: small enough that a chunk's scratch stays in L1/L2.
const CHUNK: usize = 4096;

/// Below this `Σ_c w_c S(c)²` a pixel counts as unlit.
pub(crate) const UNLIT: f32 = 1e-24;

/// Solve frames (RGB, in schedule order) already in memory.
pub fn solve(
    manifest: &ResolvedManifest,
    schedule: &Schedule,
    frames: &[Image],
    ambient: Option<&Image>,
) -> Result<Solved> {
    let mut solved = solve_without_ambient(manifest, schedule, frames, ambient)?;
    solved.ambient = ambient.cloned();
    Ok(solved)
}

/// [`solve`] leaving the result's ambient layer `None`, for a caller that moves its own frame in
/// later instead of holding a copy beside it (3 planes: 0.4 GB at 8K).
pub(crate) fn solve_without_ambient(
    manifest: &ResolvedManifest,
    schedule: &Schedule,
    frames: &[Image],
    ambient: Option<&Image>,
) -> Result<Solved> {
    let first = frames.first().ok_or_else(|| Error::Invalid("no frames to solve".into()))?;
    let (width, height) = (first.width, first.height);
    if frames.len() != schedule.frames {
        return Err(Error::Invalid(format!("{} frames given, the schedule has {}", frames.len(), schedule.frames)));
    }
    for image in frames.iter().chain(ambient) {
        if (image.width, image.height) != (width, height) || image.channels.len() != 3 {
            return Err(Error::Invalid("frames must all be RGB images of one size".into()));
        }
    }
    let mut beta = Image::zeros(width, height, schedule.fixtures);
    let mut reflectance = Image::zeros(width, height, 3);
    let inputs: Vec<&[f32]> = frames.iter().flat_map(|f| f.channels.iter().map(Vec::as_slice)).collect();
    let ambient_planes: Option<Vec<&[f32]>> = ambient.map(|a| a.channels.iter().map(Vec::as_slice).collect());
    solve_planes(schedule, &inputs, ambient_planes.as_deref(), &mut beta.channels, &mut reflectance.channels);
    Ok(Solved {
        working_space: None,
        manifest: manifest.clone(),
        beta,
        reflectance,
        ambient: None,
        lights: None,
        beta_sigma: None,
    })
}

/// The kernel on bare planes: `frames[k * 3 + c]` is channel `c` of frame `k`, `ambient[c]`
/// the dark frame; writes `beta[i]` and `reflectance[c]`. All planes have one length.
pub fn solve_planes(
    schedule: &Schedule,
    frames: &[&[f32]],
    ambient: Option<&[&[f32]]>,
    beta: &mut [Vec<f32>],
    reflectance: &mut [Vec<f32>],
) {
    let n = schedule.fixtures;
    let outputs = chunk_planes_mut(beta.iter_mut().chain(reflectance.iter_mut()), CHUNK);
    outputs.into_par_iter().enumerate().for_each_init(Vec::new, |scratch, (chunk, mut out)| {
        let (start, len) = (chunk * CHUNK, out[0].len());
        let inputs = window(frames, start, len);
        let ambient = ambient.map(|a| window(a, start, len));
        let (betas, refl) = out.split_at_mut(n);
        solve_span(schedule, &inputs, ambient.as_deref(), betas, refl, scratch);
    });
}

/// The kernel on one span of pixels, serially (callers parallelise over spans): `frames[k * 3 + c]`
/// is channel `c` of frame `k` over the span, `ambient[c]` the dark frame; writes `beta[i]` and
/// `reflectance[c]`. `scratch` is grown as needed and can be reused from span to span. The
/// OpenFX plugin calls this on the rows of a render window, so it and the CLI share arithmetic.
pub fn solve_span(
    schedule: &Schedule,
    frames: &[&[f32]],
    ambient: Option<&[&[f32]]>,
    beta: &mut [&mut [f32]],
    reflectance: &mut [&mut [f32]],
    scratch: &mut Vec<f32>,
) {
    let (n, len) = (schedule.fixtures, reflectance[0].len());
    match (n, schedule.frames, ambient.is_some()) {
        (2, 2, false) => solve_fixed::<2, 2, false>(schedule, frames, ambient, beta, reflectance),
        (2, 2, true) => solve_fixed::<2, 2, true>(schedule, frames, ambient, beta, reflectance),
        (2, 3, false) => solve_fixed::<2, 3, false>(schedule, frames, ambient, beta, reflectance),
        (2, 3, true) => solve_fixed::<2, 3, true>(schedule, frames, ambient, beta, reflectance),
        (3, 3, false) => solve_fixed::<3, 3, false>(schedule, frames, ambient, beta, reflectance),
        (3, 3, true) => solve_fixed::<3, 3, true>(schedule, frames, ambient, beta, reflectance),
        _ => {
            scratch.resize((n + 1) * len, 0.0);
            solve_chunk(schedule, frames, ambient, beta, reflectance, &mut scratch[..(n + 1) * len])
        }
    }
}

/// One fused pass per pixel for schedule shapes known at compile time (the common rigs):
/// the same arithmetic as [`solve_chunk`], with every small loop unrolled.
fn solve_fixed<const N: usize, const K: usize, const AMBIENT: bool>(
    schedule: &Schedule,
    frames: &[&[f32]],
    ambient: Option<&[&[f32]]>,
    beta: &mut [&mut [f32]],
    reflectance: &mut [&mut [f32]],
) {
    let len = reflectance[0].len();
    let frames: [[&[f32]; 3]; K] = std::array::from_fn(|k| std::array::from_fn(|c| &frames[k * 3 + c][..len]));
    let ambient_planes: [&[f32]; 3] = std::array::from_fn(|c| ambient.map_or(&[][..], |a| &a[c][..len]));
    let fixed = FixedSchedule::<N, K>::new(schedule);
    let [refl_r, refl_g, refl_b] = reflectance else { unreachable!("three reflectance planes") };
    let refl: [&mut [f32]; 3] = [&mut refl_r[..len], &mut refl_g[..len], &mut refl_b[..len]];
    let mut beta_slices = beta.iter_mut();
    let beta: [&mut [f32]; N] = std::array::from_fn(|_| {
        let plane = beta_slices.next().expect("one β plane per fixture");
        &mut plane[..len]
    });
    for p in 0..len {
        let pixel: [[f32; 3]; K] = std::array::from_fn(|k| std::array::from_fn(|c| frames[k][c][p]));
        let a = if AMBIENT { [ambient_planes[0][p], ambient_planes[1][p], ambient_planes[2][p]] } else { [0.0; 3] };
        let (shares, s) = fixed.solve_pixel::<AMBIENT>(&pixel, a);
        for c in 0..3 {
            refl[c][p] = s[c];
        }
        for i in 0..N {
            beta[i][p] = shares[i];
        }
    }
}

/// A [`Schedule`] of `N` fixtures and `K` frames as fixed-size arrays, for [`FixedSchedule::solve_pixel`].
#[derive(Debug, Clone, Copy)]
pub struct FixedSchedule<const N: usize, const K: usize> {
    unmix: [[[f32; K]; N]; 3],
    ambient_unmix: [[f32; N]; 3],
    weight: [f32; 3],
}

impl<const N: usize, const K: usize> FixedSchedule<N, K> {
    /// A schedule's matrices as fixed-size arrays; panics unless it has `N` fixtures and `K` frames.
    pub fn new(schedule: &Schedule) -> Self {
        assert_eq!((schedule.fixtures, schedule.frames), (N, K), "the schedule's shape");
        FixedSchedule {
            unmix: std::array::from_fn(|c| {
                std::array::from_fn(|i| std::array::from_fn(|k| schedule.unmix[c][i * K + k]))
            }),
            ambient_unmix: std::array::from_fn(|c| std::array::from_fn(|i| schedule.ambient[c][i])),
            weight: schedule.weight,
        }
    }

    /// One pixel of the solve: its `K` frames (RGB) and, if `AMBIENT`, the dark frame → (β per
    /// fixture, `S`). The planar kernels and the OpenFX plugin's interleaved rows both call
    /// this, so every layout does the same arithmetic in the same order.
    #[inline(always)]
    #[allow(clippy::needless_range_loop)] // index notation mirrors the formulas
    pub fn solve_pixel<const AMBIENT: bool>(&self, frames: &[[f32; 3]; K], ambient: [f32; 3]) -> ([f32; N], [f32; 3]) {
        let mut num = [0.0f32; N];
        let mut den = 0.0f32;
        let mut refl = [0.0f32; 3];
        for c in 0..3 {
            let mut x = [0.0f32; N];
            let mut s = 0.0f32;
            for i in 0..N {
                let mut v = if AMBIENT { -self.ambient_unmix[c][i] * ambient[c] } else { 0.0 };
                for k in 0..K {
                    v += self.unmix[c][i][k] * frames[k][c];
                }
                x[i] = v;
                s += v;
            }
            refl[c] = s;
            for i in 0..N {
                num[i] += self.weight[c] * s * x[i];
            }
            den += self.weight[c] * s * s;
        }
        let inv = if den > UNLIT { 1.0 / den } else { 0.0 };
        let mut shares = [0.0f32; N];
        let mut total = 0.0f32;
        for i in 0..N {
            shares[i] = (num[i] * inv).clamp(0.0, 1.0);
            total += shares[i];
        }
        let renorm = if total > 0.0 { 1.0 / total } else { 0.0 };
        let equal = 1.0 / N as f32;
        for share in shares.iter_mut() {
            *share = if total > 0.0 { *share * renorm } else { equal };
        }
        (shares, refl)
    }
}

fn solve_chunk(
    schedule: &Schedule,
    frames: &[&[f32]],
    ambient: Option<&[&[f32]]>,
    beta: &mut [&mut [f32]],
    reflectance: &mut [&mut [f32]],
    scratch: &mut [f32],
) {
    let (n, k) = (schedule.fixtures, schedule.frames);
    let len = reflectance[0].len();
    let (light, den) = scratch.split_at_mut(n * len);
    den.fill(0.0);
    for b in beta.iter_mut() {
        b.fill(0.0);
    }
    for c in 0..3 {
        let unmix = &schedule.unmix[c];
        let s = &mut *reflectance[c];
        s.fill(0.0);
        // X_i(c) for every fixture, and S(c) = Σ_i X_i(c).
        for i in 0..n {
            let x = &mut light[i * len..(i + 1) * len];
            x.fill(0.0);
            for f in 0..k {
                let coefficient = unmix[i * k + f];
                for (x, v) in x.iter_mut().zip(frames[f * 3 + c]) {
                    *x += coefficient * v;
                }
            }
            if let Some(ambient) = ambient {
                let coefficient = schedule.ambient[c][i];
                for (x, a) in x.iter_mut().zip(ambient[c]) {
                    *x -= coefficient * a;
                }
            }
            for (s, x) in s.iter_mut().zip(x.iter()) {
                *s += x;
            }
        }
        // Accumulate the weighted normal equations of X_i(c) = β_i S(c).
        let w = schedule.weight[c];
        if w == 0.0 {
            continue;
        }
        for i in 0..n {
            let x = &light[i * len..(i + 1) * len];
            for ((b, x), s) in beta[i].iter_mut().zip(x).zip(s.iter()) {
                *b += w * s * x;
            }
        }
        for (d, s) in den.iter_mut().zip(s.iter()) {
            *d += w * s * s;
        }
    }
    // β = num / den, clamped to [0, 1] and renormalised; unlit pixels get equal shares.
    for d in den.iter_mut() {
        *d = if *d > UNLIT { 1.0 / *d } else { 0.0 };
    }
    let total = &mut light[..len];
    total.fill(0.0);
    for b in beta.iter_mut() {
        for ((b, inv), t) in b.iter_mut().zip(den.iter()).zip(total.iter_mut()) {
            let v = (*b * inv).clamp(0.0, 1.0);
            *b = v;
            *t += v;
        }
    }
    let equal = 1.0 / n as f32;
    for b in beta.iter_mut() {
        for (b, t) in b.iter_mut().zip(total.iter()) {
            *b = if *t > 0.0 { *b / t } else { equal };
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::path::Path;

    /// The fused kernels and the general one are the same arithmetic.
    #[test]
    fn fused_and_general_kernels_agree() {
        for (frames, ambient) in [(2, false), (2, true), (3, false), (3, true)] {
            let colours = [[0.77, 0.11, 0.19], [0.07, 0.08, 0.23], [0.3, 0.6, 0.1]];
            let frame_json: Vec<_> = (0..frames)
                .map(|k| serde_json::json!({"image": format!("{k}.exr"), "emit": {"key": colours[k % 3], "fill": colours[(k + 1) % 3]}, "exposure": 1.0 + k as f32}))
                .collect();
            let text = serde_json::json!({"symlight": 1, "name": "t", "colorspace": "lin_rec709", "fixtures": ["key", "fill"], "frames": frame_json});
            let manifest = ResolvedManifest::parse(&text.to_string(), Path::new("t.json")).unwrap();
            let schedule = Schedule::compile(&manifest).unwrap();
            let len = 1000;
            let planes: Vec<Vec<f32>> = (0..frames * 3 + 3)
                .map(|p| (0..len).map(|i| ((i * 31 + p * 17) % 101) as f32 / 50.0).collect())
                .collect();
            let inputs: Vec<&[f32]> = planes[..frames * 3].iter().map(Vec::as_slice).collect();
            let dark: Vec<&[f32]> = planes[frames * 3..].iter().map(|p| &p[..]).collect();
            let dark = ambient.then_some(&dark[..]);
            let (mut beta, mut refl) = (vec![vec![0.0; len]; 2], vec![vec![0.0; len]; 3]);
            solve_planes(&schedule, &inputs, dark, &mut beta, &mut refl);
            let (mut beta2, mut refl2) = (vec![vec![0.0; len]; 2], vec![vec![0.0; len]; 3]);
            let mut b: Vec<&mut [f32]> = beta2.iter_mut().map(|v| &mut v[..]).collect();
            let mut r: Vec<&mut [f32]> = refl2.iter_mut().map(|v| &mut v[..]).collect();
            solve_chunk(&schedule, &inputs, dark, &mut b, &mut r, &mut vec![0.0; 3 * len]);
            for (x, y) in beta
                .iter()
                .flatten()
                .zip(beta2.iter().flatten())
                .chain(refl.iter().flatten().zip(refl2.iter().flatten()))
            {
                assert!((x - y).abs() <= 1e-5 * x.abs().max(1.0), "{frames} frames, ambient {ambient}: {x} vs {y}");
            }
        }
    }
}
