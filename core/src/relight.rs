//! β and `S` → a frame under new colours: `out(c) = g₀ · (S(c) · Σ_i β_i · gain_i · colour_i(c) + A(c))`.
//!
//! `g₀` is frame 0's exposure, so the captured look (frame 0's colours, unit gains) reproduces
//! frame 0 exactly. The kernel is one multiply-add per fixture and channel: it runs at memory
//! speed, which `symlight bench` checks against a plain copy of the same bytes.

use rayon::prelude::*;

use crate::colour::{ColourResult, ColourSystem};
use crate::image::{chunk_planes_mut, window};
use crate::manifest::{Manifest, ResolvedManifest};
use crate::relight_avx::{relight_registers_then, Stores};
use crate::{Error, Image, Result, Solved};

const CHUNK: usize = 4096;

/// New colours and gains for every fixture of a capture.
#[derive(Debug, Clone, PartialEq)]
pub struct Look {
    /// Per fixture (manifest order), its new linear RGB colour.
    pub colours: Vec<[f32; 3]>,
    /// Per fixture, an intensity gain on its colour.
    pub gains: Vec<f32>,
    /// Whether the ambient frame is added back.
    pub ambient: bool,
}

impl Look {
    /// The look the capture was shot in: frame 0's colours, unit gains, ambient on.
    pub fn captured(manifest: &ResolvedManifest) -> Look {
        Look::frame(manifest, 0)
    }

    /// The colours of frame `k` of the schedule.
    pub fn frame(manifest: &ResolvedManifest, k: usize) -> Look {
        let n = manifest.fixtures.len();
        Look { colours: (0..n).map(|i| manifest.emit(k, i)).collect(), gains: vec![1.0; n], ambient: true }
    }

    /// Set a fixture's colour by name.
    pub fn set_colour(&mut self, manifest: &Manifest, fixture: &str, colour: [f32; 3]) -> Result<()> {
        let i = fixture_index(manifest, fixture)?;
        self.colours[i] = colour;
        Ok(())
    }

    /// Set a fixture's gain by name.
    pub fn set_gain(&mut self, manifest: &Manifest, fixture: &str, gain: f32) -> Result<()> {
        let i = fixture_index(manifest, fixture)?;
        self.gains[i] = gain;
        Ok(())
    }
}

/// The index of a fixture, or an error listing the capture's fixtures.
pub fn fixture_index(manifest: &Manifest, fixture: &str) -> Result<usize> {
    manifest.fixtures.iter().position(|f| f == fixture).ok_or_else(|| {
        Error::Invalid(format!(
            "no fixture {fixture:?} in capture {:?} (fixtures: {})",
            manifest.name,
            manifest.fixtures.join(", ")
        ))
    })
}

/// Relight a solved capture: from its separated lights when it has them (the best estimate of
/// each fixture's image), else from β and `S`.
///
/// The crate's front page solves and relights a capture in memory; from a file:
///
/// ```no_run
/// use symlight_core::{io, relight, Look};
///
/// let solved = io::read_solved("shot010.solved.exr".as_ref())?;
/// let mut look = Look::captured(&solved.manifest);
/// look.set_colour(&solved.manifest, "fill", [0.2, 0.45, 1.0])?;
/// look.set_gain(&solved.manifest, "key", 0.6)?;
/// let relit = relight(&solved, &look);
/// # Ok::<(), symlight_core::Error>(())
/// ```
pub fn relight(solved: &Solved, look: &Look) -> Image {
    let mut out = Image::zeros(solved.width(), solved.height(), 3);
    let beta: Vec<&[f32]> = solved.beta.channels.iter().map(Vec::as_slice).collect();
    let reflectance: Vec<&[f32]> = solved.reflectance.channels.iter().map(Vec::as_slice).collect();
    let ambient: Option<Vec<&[f32]>> =
        solved.ambient.as_ref().filter(|_| look.ambient).map(|a| a.channels.iter().map(Vec::as_slice).collect());
    let exposure = solved.manifest.frames[0].exposure;
    let coefficients = Coefficients::new(look, exposure);
    if let Some(lights) = &solved.lights {
        let ambient = solved.ambient.as_ref().filter(|_| look.ambient);
        return relight_lights(lights, &coefficients.per_fixture, coefficients.ambient, ambient);
    }
    relight_planes(&coefficients, &beta, &reflectance, ambient.as_deref(), &mut out.channels);
    out
}

/// The working space of a solved capture: `asked` (a flag), else the one its solve recorded,
/// else the colour system's scene_linear. Relit files are written in it, and colours people
/// give (`--light`, looks files) are in it.
pub fn working_space(solved: &Solved, system: &dyn ColourSystem, asked: Option<&str>) -> ColourResult<String> {
    match asked.or(solved.working_space.as_deref()) {
        Some(name) => system.canonical(name),
        None => system.default_working_space(&solved.manifest.colorspace),
    }
}

/// [`relight`] in the capture space (where the physics is per channel), the result converted
/// into `working`. `look`'s colours are in the capture space (see [`working_space`] for
/// colours given in the working space: convert them with `system.convert_colour` first).
pub fn relight_into(solved: &Solved, look: &Look, system: &dyn ColourSystem, working: &str) -> ColourResult<Image> {
    let mut image = relight(solved, look);
    system.convert_image(&mut image, &solved.manifest.colorspace, working)?;
    Ok(image)
}

/// A look folded into per-channel multipliers, computed once per frame rendered.
#[derive(Debug, Clone, PartialEq)]
pub struct Coefficients {
    /// `per_fixture[c][i] = g₀ · gain_i · colour_i(c)`.
    pub per_fixture: [Vec<f32>; 3],
    /// `g₀`, applied to the ambient frame.
    pub ambient: f32,
}

impl Coefficients {
    /// Fold a look and frame 0's exposure.
    pub fn new(look: &Look, exposure: f32) -> Self {
        let per_fixture = [0, 1, 2]
            .map(|c| look.colours.iter().zip(&look.gains).map(|(colour, gain)| exposure * gain * colour[c]).collect());
        Coefficients { per_fixture, ambient: exposure }
    }
}

impl Coefficients {
    /// `per_fixture` as fixed-size arrays for `N` fixtures, for [`relight_pixel`].
    pub fn fixed<const N: usize>(&self) -> [[f32; N]; 3] {
        std::array::from_fn(|c| std::array::from_fn(|i| self.per_fixture[c][i]))
    }
}

/// The kernel on bare planes (`beta[i]`, `reflectance[c]`, `ambient[c]`, `out[c]`), in parallel
/// chunks; an output of 8 MiB or more (a 720p frame's) is written in non-temporal stores, around
/// the caches (`crate::relight_avx::Stores`).
pub fn relight_planes(
    coefficients: &Coefficients,
    beta: &[&[f32]],
    reflectance: &[&[f32]],
    ambient: Option<&[&[f32]]>,
    out: &mut [Vec<f32>],
) {
    let stores = Stores::for_output::<f32>(out.iter().map(Vec::len).sum());
    let outputs = chunk_planes_mut(out.iter_mut(), CHUNK);
    outputs.into_par_iter().enumerate().for_each(|(chunk, mut out)| {
        let (start, len) = (chunk * CHUNK, out[0].len());
        let beta = window(beta, start, len);
        let reflectance = window(reflectance, start, len);
        let ambient = ambient.map(|a| window(a, start, len));
        let [r, g, b] = &mut out[..] else { unreachable!("three output planes") };
        let out = [&mut **r, &mut **g, &mut **b];
        relight_span_with(coefficients, &beta, &reflectance, ambient.as_deref(), out, stores);
    });
}

/// The kernel on one span of pixels, serially (callers parallelise over spans); the OpenFX
/// plugin calls it on the rows of a render window, so it and the CLI share arithmetic.
pub fn relight_span(
    coefficients: &Coefficients,
    beta: &[&[f32]],
    reflectance: &[&[f32]],
    ambient: Option<&[&[f32]]>,
    out: [&mut [f32]; 3],
) {
    relight_span_with(coefficients, beta, reflectance, ambient, out, Stores::Cached);
}

/// [`relight_span`] with the stores chosen: the register loop's pixels (`crate::relight_avx`,
/// where the CPU has AVX), then the rest (the last few, other rigs, other CPUs) by the loops
/// below, which the compiler vectorises for the baseline CPU.
fn relight_span_with(
    coefficients: &Coefficients,
    beta: &[&[f32]],
    reflectance: &[&[f32]],
    ambient: Option<&[&[f32]]>,
    out: [&mut [f32]; 3],
    stores: Stores,
) {
    let look = (&coefficients.per_fixture, coefficients.ambient);
    relight_registers_then(look, beta, reflectance, ambient, out, stores, |(beta, reflectance, ambient, out)| {
        relight_loops(coefficients, beta, reflectance, ambient, out)
    });
}

/// The kernel's portable loops.
fn relight_loops(
    coefficients: &Coefficients,
    beta: &[&[f32]],
    reflectance: &[&[f32]],
    ambient: Option<&[&[f32]]>,
    out: [&mut [f32]; 3],
) {
    match beta.len() {
        2 => relight_fixed::<2>(coefficients, beta, reflectance, ambient, out),
        3 => relight_fixed::<3>(coefficients, beta, reflectance, ambient, out),
        4 => relight_fixed::<4>(coefficients, beta, reflectance, ambient, out),
        _ => relight_any(coefficients, beta, reflectance, ambient, out),
    }
}

/// One fused pass per pixel for a fixture count known at compile time (the common rigs).
fn relight_fixed<const N: usize>(
    coefficients: &Coefficients,
    beta: &[&[f32]],
    reflectance: &[&[f32]],
    ambient: Option<&[&[f32]]>,
    out: [&mut [f32]; 3],
) {
    let len = out[0].len();
    let beta: [&[f32]; N] = std::array::from_fn(|i| &beta[i][..len]);
    let k = coefficients.fixed::<N>();
    let [out_r, out_g, out_b] = out;
    let (s_r, s_g, s_b) = (&reflectance[0][..len], &reflectance[1][..len], &reflectance[2][..len]);
    let (out_r, out_g, out_b) = (&mut out_r[..len], &mut out_g[..len], &mut out_b[..len]);
    for p in 0..len {
        let shares: [f32; N] = std::array::from_fn(|i| beta[i][p]);
        let [r, g, b] = relight_pixel(&k, &shares, [s_r[p], s_g[p], s_b[p]]);
        out_r[p] = r;
        out_g[p] = g;
        out_b[p] = b;
    }
    if let Some(ambient) = ambient {
        add_ambient(coefficients.ambient, ambient, [out_r, out_g, out_b]);
    }
}

/// One pixel of the relight, without the ambient term: `S(c) · Σ_i k[c][i] · β_i` with `k` from
/// [`Coefficients::fixed`]. Kernels on other pixel layouts (the OpenFX plugin's interleaved
/// rows) call this so that every layout does the same arithmetic in the same order.
#[inline(always)]
pub fn relight_pixel<const N: usize>(k: &[[f32; N]; 3], beta: &[f32; N], s: [f32; 3]) -> [f32; 3] {
    let mut light = [0.0f32; 3];
    for i in 0..N {
        light[0] += k[0][i] * beta[i];
        light[1] += k[1][i] * beta[i];
        light[2] += k[2][i] * beta[i];
    }
    [light[0] * s[0], light[1] * s[1], light[2] * s[2]]
}

/// Any number of fixtures: plane-at-a-time passes.
fn relight_any(
    coefficients: &Coefficients,
    beta: &[&[f32]],
    reflectance: &[&[f32]],
    ambient: Option<&[&[f32]]>,
    mut out: [&mut [f32]; 3],
) {
    for (c, out) in out.iter_mut().enumerate() {
        out.fill(0.0);
        for (b, k) in beta.iter().zip(&coefficients.per_fixture[c]) {
            for (o, b) in out.iter_mut().zip(b.iter()) {
                *o += k * b;
            }
        }
        for (o, s) in out.iter_mut().zip(reflectance[c]) {
            *o *= s;
        }
    }
    if let Some(ambient) = ambient {
        add_ambient(coefficients.ambient, ambient, out);
    }
}

fn add_ambient(gain: f32, ambient: &[&[f32]], out: [&mut [f32]; 3]) {
    for (out, ambient) in out.into_iter().zip(ambient) {
        for (o, a) in out.iter_mut().zip(ambient.iter()) {
            *o += gain * a;
        }
    }
}

/// Relight from separated lights: `out(c) = g₀ · (Σ_i gain_i · colour_i(c) · X_i(c) + A(c))`.
fn relight_lights(lights: &Image, per_fixture: &[Vec<f32>; 3], ambient_gain: f32, ambient: Option<&Image>) -> Image {
    let (width, height) = (lights.width, lights.height);
    let mut out = Image::zeros(width, height, 3);
    for (c, plane) in out.channels.iter_mut().enumerate() {
        let k = &per_fixture[c];
        plane.par_chunks_mut(CHUNK).enumerate().for_each(|(j, chunk)| {
            let start = j * CHUNK;
            for (i, coefficient) in k.iter().enumerate() {
                let light = &lights.channels[3 * i + c][start..start + chunk.len()];
                for (o, x) in chunk.iter_mut().zip(light) {
                    *o += coefficient * x;
                }
            }
            if let Some(ambient) = ambient {
                for (o, a) in chunk.iter_mut().zip(&ambient.channels[c][start..]) {
                    *o += ambient_gain * a;
                }
            }
        });
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::rng::Rng;

    /// A span relights every pixel as [`relight_pixel`] and the ambient term do, bit for bit:
    /// the register loop's pixels, the last few it leaves (lengths that end mid-vector), and
    /// the rigs it does not take (1 and 5 fixtures), with and without a dark frame.
    #[test]
    fn a_span_relights_each_pixel_as_relight_pixel_does() {
        fn check<const N: usize>(rng: &mut Rng, len: usize, with_dark: bool) {
            let plane = |rng: &mut Rng, scale: f32| (0..len).map(|_| scale * rng.uniform()).collect::<Vec<f32>>();
            let beta: Vec<Vec<f32>> = (0..N).map(|_| plane(rng, 1.0)).collect();
            let s: Vec<Vec<f32>> = (0..3).map(|_| plane(rng, 2.0)).collect();
            let dark: Vec<Vec<f32>> = (0..3).map(|_| plane(rng, 0.1)).collect();
            let look = Look {
                colours: (0..N).map(|i| [0.2 + 0.1 * i as f32, 0.6, 0.9 - 0.1 * i as f32]).collect(),
                gains: vec![1.3; N],
                ambient: with_dark,
            };
            let coefficients = Coefficients::new(&look, 0.7);
            fn refs(planes: &[Vec<f32>]) -> Vec<&[f32]> {
                planes.iter().map(Vec::as_slice).collect()
            }
            let (beta_refs, s_refs, dark_refs) = (refs(&beta), refs(&s), refs(&dark));
            let mut out = vec![vec![f32::NAN; len]; 3];
            let [r, g, b] = &mut out[..] else { unreachable!() };
            let ambient = with_dark.then_some(&dark_refs[..]);
            relight_span(&coefficients, &beta_refs, &s_refs, ambient, [&mut r[..], &mut g[..], &mut b[..]]);
            let k = coefficients.fixed::<N>();
            for p in 0..len {
                let shares: [f32; N] = std::array::from_fn(|i| beta[i][p]);
                let mut want = relight_pixel(&k, &shares, [s[0][p], s[1][p], s[2][p]]);
                if with_dark {
                    (0..3).for_each(|c| want[c] += coefficients.ambient * dark[c][p]);
                }
                let got = [out[0][p], out[1][p], out[2][p]];
                assert_eq!(got.map(f32::to_bits), want.map(f32::to_bits), "{N} fixtures, pixel {p} of {len}");
            }
        }
        let mut rng = Rng(17);
        for (len, with_dark) in [(8 * 5 + 3, false), (8 * 5 + 3, true), (5, true), (64, false)] {
            check::<1>(&mut rng, len, with_dark);
            check::<2>(&mut rng, len, with_dark);
            check::<3>(&mut rng, len, with_dark);
            check::<4>(&mut rng, len, with_dark);
            check::<5>(&mut rng, len, with_dark);
        }
    }
}
