//! The two effects' renders: rows of a render window → the core's span kernels → output rows.
//!
//! Rows are processed in parallel with rayon (the host may call from several threads at once,
//! each on its own tile; rayon's one pool serves them all without oversubscribing the machine).
//! Each worker keeps its planar scratch rows between rows, so nothing is allocated per row.

use rayon::prelude::*;
use symlight_core::{relight_span, solve_span, Coefficients, FixedSchedule, Look, Schedule};

use crate::ffi::{Light, RelightParams, Window};
use crate::fused::{self, AMBIENT_GAIN};
use crate::pixels::{Pixels, PixelsMut, RowMut};
use crate::primaries::{self, Conversion};

/// What `org.symlight.Relight` writes (its `output` choice).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Output {
    /// The pair relit under the new colours; alpha 1.
    Relit,
    /// R = β of fixture 1, G = β of fixture 2, B = 0; alpha 1.
    Beta,
    /// RGB = the reflectance `S`, alpha = β of fixture 1: the layout `org.symlight.RelightSolved`
    /// reads, so the solve can be cached (or written out) and relit downstream.
    Reflectance,
}

impl Output {
    fn from_choice(choice: u32) -> Result<Output, String> {
        match choice {
            0 => Ok(Output::Relit),
            1 => Ok(Output::Beta),
            2 => Ok(Output::Reflectance),
            _ => Err(format!("the output parameter has no option {choice}")),
        }
    }
}

/// `org.symlight.Relight`: solve the swapped pair (minus the ambient frame, if connected) and
/// write `params.output` over `window`.
///
/// With `capturePrimaries` set to a space other than the working one, the frames are converted
/// into it, solved and relit there (the captured colours are in it; the new colours, given in
/// the working space, are converted into it), and the relit result converted back; β needs no
/// conversion, and the reflectance output stays in the capture space (as `symlight solve`
/// writes it).
pub fn relight(
    params: &RelightParams,
    window: Window,
    a: &Pixels,
    b: &Pixels,
    ambient: Option<&Pixels>,
    out: PixelsMut,
) -> Result<(), String> {
    let output = Output::from_choice(params.output)?;
    let width = checked_width(window)?;
    let conversion = Conversion::from_choices(params.working_primaries, params.capture_primaries)?;
    let schedule = pair_schedule(params.captured1, params.captured2)?;
    let mut look = Look { colours: vec![params.captured1, params.captured2], gains: vec![1.0; 2], ambient: true };
    look.ambient = ambient.is_some();
    for (i, light) in [params.light1, params.light2].iter().enumerate() {
        look.colours[i] = match &conversion {
            Some(c) => primaries::apply(&c.to_capture, light.colour),
            None => light.colour,
        };
        look.gains[i] = if light.mute { 0.0 } else { light.gain };
    }
    let coefficients = Coefficients::new(&look, AMBIENT_GAIN);
    let fixed = FixedSchedule::<2, 2>::new(&schedule);
    let k = coefficients.fixed::<2>();
    let mut rows = out.rows(window)?;
    in_bands(&mut rows, width, |s, row| {
        if conversion.is_none() && fused_relight(&fixed, &k, output, [a, b], ambient, row, &mut s.wide) {
            return Ok(());
        }
        let y = row.y;
        let [a_planes, b_planes] = &mut s.frames;
        a.read_row(y, row.x1, &mut rows_mut(a_planes), &[0.0; 3])?;
        b.read_row(y, row.x1, &mut rows_mut(b_planes), &[0.0; 3])?;
        if let Some(ambient) = ambient {
            ambient.read_row(y, row.x1, &mut rows_mut(&mut s.ambient), &[0.0; 3])?;
        }
        if let Some(c) = &conversion {
            for planes in s.frames.iter_mut().chain(ambient.map(|_| &mut s.ambient)) {
                primaries::apply_rows(&c.to_capture, planes);
            }
        }
        let frames: Vec<&[f32]> = s.frames.iter().flatten().map(Vec::as_slice).collect();
        let ambient_planes: Vec<&[f32]> = s.ambient.iter().map(Vec::as_slice).collect();
        let ambient_planes = ambient.map(|_| &ambient_planes[..]);
        solve_span(
            &schedule,
            &frames,
            ambient_planes,
            &mut rows_mut(&mut s.beta),
            &mut rows_mut(&mut s.reflectance),
            &mut s.spare,
        );
        match output {
            Output::Relit => {
                relight_into(&coefficients, &s.beta, &s.reflectance, ambient_planes, &mut s.out);
                if let Some(c) = &conversion {
                    primaries::apply_rows(&c.to_working, &mut s.out);
                }
                s.out[3].fill(1.0);
            }
            Output::Beta => {
                s.out[0].copy_from_slice(&s.beta[0]);
                s.out[1].copy_from_slice(&s.beta[1]);
                s.out[2].fill(0.0);
                s.out[3].fill(1.0);
            }
            Output::Reflectance => {
                for c in 0..3 {
                    s.out[c].copy_from_slice(&s.reflectance[c]);
                }
                s.out[3].copy_from_slice(&s.beta[0]);
            }
        }
        write(row, &s.out);
        Ok(())
    })
}

/// The most fixtures `org.symlight.RelightSolved` relights: β of four in the Betas clip's RGBA,
/// the fifth the rest.
pub const MAX_SOLVED_FIXTURES: usize = 5;

/// `org.symlight.RelightSolved`'s input images.
#[derive(Clone, Copy)]
pub struct SolvedInputs<'a> {
    /// Reflectance in RGB, β of fixture 1 in alpha (read when `betas` is absent).
    pub source: &'a Pixels<'a>,
    /// β of fixtures 1–4 in R, G, B, A.
    pub betas: Option<&'a Pixels<'a>>,
    /// The solved ambient layer, added back.
    pub ambient: Option<&'a Pixels<'a>>,
}

/// `org.symlight.RelightSolved`: the reflectance in the source's RGB relit under `lights` (2 to
/// [`MAX_SOLVED_FIXTURES`]) over `window`, with each fixture's β from the source's alpha
/// (fixture 1 of 2; fixture 2 has the rest) or from the Betas clip, plus `ambient_gain` times
/// the ambient clip: `Σ_i gain_i · colour_i ⊙ β_i · S + g_a · ambient`, as `symlight relight`.
pub fn relight_solved(
    lights: &[Light],
    ambient_gain: f32,
    window: Window,
    inputs: SolvedInputs,
    out: PixelsMut,
) -> Result<(), String> {
    let width = checked_width(window)?;
    let (n, source) = (lights.len(), inputs.source);
    if !(2..=MAX_SOLVED_FIXTURES).contains(&n) {
        return Err(format!("RelightSolved relights 2 to {MAX_SOLVED_FIXTURES} fixtures, not {n}"));
    }
    if n > 2 && inputs.betas.is_none() {
        return Err(format!(
            "{n} fixtures need the Betas clip: β of fixtures 1–4 in its RGBA (a Shuffle of the solved EXR's beta.* channels)"
        ));
    }
    if inputs.betas.is_none() && source.components() != 4 {
        return Err(
            "the Source clip must be RGBA: reflectance in RGB and fixture 1's β in alpha (or connect Betas)".into()
        );
    }
    if !ambient_gain.is_finite() || ambient_gain < 0.0 {
        return Err(format!("the ambient gain {ambient_gain} must be finite and non-negative"));
    }
    let look = Look {
        colours: lights.iter().map(|l| l.colour).collect(),
        gains: lights.iter().map(|l| if l.mute { 0.0 } else { l.gain }).collect(),
        ambient: inputs.ambient.is_some(),
    };
    let mut coefficients = Coefficients::new(&look, AMBIENT_GAIN);
    coefficients.ambient = ambient_gain;
    let two_from_alpha = n == 2 && inputs.betas.is_none() && inputs.ambient.is_none();
    let k = coefficients.fixed::<2>();
    let mut rows = out.rows(window)?;
    in_bands(&mut rows, width, |s, row| {
        if two_from_alpha && fused_relight_solved(&k, source, row, &mut s.wide) {
            return Ok(());
        }
        let [r, g, b] = &mut s.reflectance;
        let betas = &mut s.betas;
        match inputs.betas {
            None => {
                let [beta1, beta2, ..] = betas;
                source.read_row(row.y, row.x1, &mut [&mut r[..], &mut g[..], &mut b[..], &mut beta1[..]], &[0.0; 4])?;
                for (b1, b2) in beta1.iter_mut().zip(beta2.iter_mut()) {
                    *b1 = b1.clamp(0.0, 1.0);
                    *b2 = 1.0 - *b1;
                }
            }
            Some(clip) => {
                source.read_row(row.y, row.x1, &mut [&mut r[..], &mut g[..], &mut b[..]], &[0.0; 3])?;
                let [b1, b2, b3, b4, b5] = betas;
                clip.read_row(row.y, row.x1, &mut [&mut b1[..], &mut b2[..], &mut b3[..], &mut b4[..]], &[0.0; 4])?;
                if n == MAX_SOLVED_FIXTURES {
                    for (p, rest) in b5.iter_mut().enumerate() {
                        *rest = 1.0 - (b1[p] + b2[p] + b3[p] + b4[p]);
                    }
                }
            }
        }
        if let Some(ambient) = inputs.ambient {
            ambient.read_row(row.y, row.x1, &mut rows_mut(&mut s.ambient), &[0.0; 3])?;
        }
        let ambient_planes: Vec<&[f32]> = s.ambient.iter().map(Vec::as_slice).collect();
        let ambient_planes = inputs.ambient.map(|_| &ambient_planes[..]);
        relight_into(&coefficients, &s.betas[..n], &s.reflectance, ambient_planes, &mut s.out);
        s.out[3].fill(1.0);
        write(row, &s.out);
        Ok(())
    })
}

/// `org.symlight.RelightSolved` with its Light1 and Light2 clips connected: each fixture's own
/// light (RGB under unit white, the solved EXR's `light.<fixture>` layers, separated per channel
/// where the β model breaks), relit as `Σ_i gain_i · colour_i ⊙ X_i` over `window`: what
/// `symlight relight` does when the solve kept the separated lights.
pub fn relight_lights(
    lights: [Light; 2],
    window: Window,
    separated: [&Pixels; 2],
    out: PixelsMut,
) -> Result<(), String> {
    let width = checked_width(window)?;
    let look = Look {
        colours: lights.iter().map(|l| l.colour).collect(),
        gains: lights.iter().map(|l| if l.mute { 0.0 } else { l.gain }).collect(),
        ambient: false,
    };
    let k = Coefficients::new(&look, AMBIENT_GAIN).fixed::<2>();
    let mut rows = out.rows(window)?;
    in_bands(&mut rows, width, |s, row| {
        let [x1, x2] = &mut s.frames;
        separated[0].read_row(row.y, row.x1, &mut rows_mut(x1), &[0.0; 3])?;
        separated[1].read_row(row.y, row.x1, &mut rows_mut(x2), &[0.0; 3])?;
        for (c, k) in k.iter().enumerate() {
            for ((o, a), b) in s.out[c].iter_mut().zip(&x1[c]).zip(&x2[c]) {
                *o = k[0] * a + k[1] * b;
            }
        }
        s.out[3].fill(1.0);
        write(row, &s.out);
        Ok(())
    })
}

/// Channels per pixel of an output row of `pixels` pixels.
fn row_channels(out: &[f32], pixels: usize) -> usize {
    out.len() / pixels.max(1)
}

/// The fast path of `org.symlight.Relight` for one row (see [`fused`]), float or half rows
/// (half widened into `wide` and narrowed back: the same kernel); false sends the row to the
/// general path.
fn fused_relight(
    fixed: &FixedSchedule<2, 2>,
    k: &[[f32; 2]; 3],
    output: Output,
    [a, b]: [&Pixels; 2],
    ambient: Option<&Pixels>,
    row: &mut RowMut,
    wide: &mut [Vec<f32>; 4],
) -> bool {
    let (y, x1, pixels, c) = (row.y, row.x1, row.pixels(), a.components());
    if b.components() != c || ambient.is_some_and(|d| d.components() != c) {
        return false;
    }
    let [wide_a, wide_b, wide_ambient, wide_out] = wide;
    let (Some(a), Some(b)) = (a.wide_row(y, x1, pixels, wide_a), b.wide_row(y, x1, pixels, wide_b)) else {
        return false;
    };
    let ambient_planes = match ambient.map(|d| d.wide_row(y, x1, pixels, wide_ambient)) {
        Some(None) => return false,
        Some(Some(d)) => Some(d),
        None => None,
    };
    let clean = row.with_wide_samples(wide_out, |out| {
        macro_rules! go {
            ($c:literal, $o:literal) => {
                match ambient_planes {
                    Some(d) => fused::relight_row::<$c, $o, true>(fixed, k, output, a, b, d, out),
                    None => fused::relight_row::<$c, $o, false>(fixed, k, output, a, b, &[], out),
                }
            };
        }
        match (c, row_channels(out, pixels)) {
            (3, 3) => go!(3, 3),
            (3, _) => go!(3, 4),
            (_, 3) => go!(4, 3),
            _ => go!(4, 4),
        }
    });
    clean == Some(true)
}

/// The fast path of `org.symlight.RelightSolved` (two fixtures, β₁ in the source's alpha) for
/// one row, float or half; false sends the row to the general path.
fn fused_relight_solved(k: &[[f32; 2]; 3], source: &Pixels, row: &mut RowMut, wide: &mut [Vec<f32>; 4]) -> bool {
    let [source_row, _, _, out_row] = wide;
    let Some(src) = source.wide_row(row.y, row.x1, row.pixels(), source_row) else { return false };
    let pixels = src.len() / 4;
    let clean = row.with_wide_samples(out_row, |out| match row_channels(out, pixels) {
        3 => fused::relight_solved_row::<3>(k, src, out),
        _ => fused::relight_solved_row::<4>(k, src, out),
    });
    clean == Some(true)
}

/// Run `body` on every row, in parallel bands of rows that each reuse one [`Scratch`].
fn in_bands(
    rows: &mut [RowMut],
    width: usize,
    body: impl Fn(&mut Scratch, &mut RowMut) -> Result<(), String> + Sync,
) -> Result<(), String> {
    let band = rows.len().div_ceil(8 * rayon::current_num_threads()).max(1);
    rows.par_chunks_mut(band).try_for_each(|band| {
        let mut scratch = Scratch::new(width);
        band.iter_mut().try_for_each(|row| body(&mut scratch, row))
    })
}

/// The two-frame swap's schedule: frame A has the captured colours, frame B has them swapped.
fn pair_schedule(captured1: [f32; 3], captured2: [f32; 3]) -> Result<Schedule, String> {
    for (n, colour) in [(1, captured1), (2, captured2)] {
        if !colour.iter().all(|v| v.is_finite() && *v >= 0.0) {
            return Err(format!("the captured colours: capturedColour{n} {colour:?} must be finite and non-negative"));
        }
    }
    let fixtures = ["1".to_string(), "2".to_string()];
    let emit = [vec![captured1, captured2], vec![captured2, captured1]];
    Schedule::from_colours(&fixtures, &emit, &[1.0, 1.0]).map_err(|e| format!("the captured colours: {e}"))
}

fn checked_width(window: Window) -> Result<usize, String> {
    if window.x2 <= window.x1 || window.y2 <= window.y1 {
        return Err(format!(
            "the render window ({}, {})–({}, {}) is empty",
            window.x1, window.y1, window.x2, window.y2
        ));
    }
    Ok((window.x2 - window.x1) as usize)
}

/// One worker's planar rows.
struct Scratch {
    frames: [[Vec<f32>; 3]; 2],
    ambient: [Vec<f32>; 3],
    beta: [Vec<f32>; 2],
    /// RelightSolved's β of up to five fixtures.
    betas: [Vec<f32>; MAX_SOLVED_FIXTURES],
    reflectance: [Vec<f32>; 3],
    out: [Vec<f32>; 4],
    spare: Vec<f32>,
    /// The fast paths' interleaved rows widened from half: two frames (or the source), the
    /// ambient frame, the output.
    wide: [Vec<f32>; 4],
}

impl Scratch {
    fn new(width: usize) -> Self {
        let row = || vec![0.0f32; width];
        Scratch {
            frames: std::array::from_fn(|_| std::array::from_fn(|_| row())),
            ambient: std::array::from_fn(|_| row()),
            beta: std::array::from_fn(|_| row()),
            betas: std::array::from_fn(|_| row()),
            reflectance: std::array::from_fn(|_| row()),
            out: std::array::from_fn(|_| row()),
            spare: Vec::new(),
            wide: std::array::from_fn(|_| Vec::new()),
        }
    }
}

fn rows_mut(planes: &mut [Vec<f32>]) -> Vec<&mut [f32]> {
    planes.iter_mut().map(Vec::as_mut_slice).collect()
}

fn relight_into(
    coefficients: &Coefficients,
    beta: &[Vec<f32>],
    reflectance: &[Vec<f32>],
    ambient: Option<&[&[f32]]>,
    out: &mut [Vec<f32>; 4],
) {
    let beta: Vec<&[f32]> = beta.iter().map(Vec::as_slice).collect();
    let reflectance: Vec<&[f32]> = reflectance.iter().map(Vec::as_slice).collect();
    let [r, g, b, _] = out;
    relight_span(coefficients, &beta, &reflectance, ambient, [&mut r[..], &mut g[..], &mut b[..]]);
}

fn write(row: &mut RowMut, out: &[Vec<f32>; 4]) {
    let planes: Vec<&[f32]> = out.iter().map(Vec::as_slice).collect();
    row.write(&planes);
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::ffi::{Depth, ImageDesc};

    fn desc(w: usize, h: usize, x2: usize, depth: Depth) -> ImageDesc {
        let sample = if depth == Depth::Half { 2 } else { 4 };
        ImageDesc {
            present: true,
            x1: 0,
            y1: 0,
            x2: x2 as i32,
            y2: h as i32,
            origin: 0,
            row_bytes: (w * 4 * sample) as i64,
            components: 4,
            depth,
        }
    }

    /// Samples as the bytes of an image of `depth` (float or half).
    fn bytes_of(samples: &[f32], depth: Depth) -> Vec<u8> {
        match depth {
            Depth::Half => samples.iter().flat_map(|v| half::f16::from_f32(*v).to_ne_bytes()).collect(),
            _ => bytemuck::cast_slice(samples).to_vec(),
        }
    }

    fn floats(len: usize, seed: usize) -> Vec<f32> {
        (0..len).map(|i| 0.05 + ((i * 31 + seed * 17) % 97) as f32 / 90.0).collect()
    }

    /// The fused fast path and the general planar path give the same bits, float and half, in
    /// and out (half rows widen into the same kernel): an input one column narrower than the
    /// window sends every row down the general path.
    #[test]
    fn fused_and_general_paths_agree_in_float_and_half() {
        let (w, h) = (23usize, 5usize);
        let window = Window { x1: 0, y1: 0, x2: w as i32, y2: h as i32 };
        let light = |colour, gain| Light { colour, gain, mute: false };
        for (depth, out_depth) in
            [(Depth::Float, Depth::Float), (Depth::Half, Depth::Half), (Depth::Half, Depth::Float)]
        {
            let out_bytes = w * h * 4 * if out_depth == Depth::Half { 2 } else { 4 };
            let (a, b) = (bytes_of(&floats(w * h * 4, 1), depth), bytes_of(&floats(w * h * 4, 2), depth));
            for output in 0..3 {
                let params = RelightParams {
                    captured1: [0.77, 0.11, 0.19],
                    captured2: [0.07, 0.08, 0.23],
                    light1: light([1.0, 0.6, 0.3], 1.0),
                    light2: light([0.2, 0.45, 1.0], 1.5),
                    output,
                    working_primaries: 0,
                    capture_primaries: 0,
                };
                let render = |input_width: usize| {
                    let mut out = vec![0u8; out_bytes];
                    let d = desc(w, h, input_width, depth);
                    let (pa, pb) =
                        (Pixels::new("A", &d, &a).unwrap().unwrap(), Pixels::new("B", &d, &b).unwrap().unwrap());
                    let target = PixelsMut::new("Output", &desc(w, h, w, out_depth), &mut out).unwrap();
                    relight(&params, window, &pa, &pb, None, target).unwrap();
                    out
                };
                let (fused, general) = (render(w), render(w - 1));
                let pixel = out_bytes / (w * h);
                for p in (0..w * h).filter(|p| p % w < w - 1) {
                    let at = pixel * p..pixel * (p + 1);
                    assert_eq!(fused[at.clone()], general[at], "{depth:?} → {out_depth:?}, output {output}, pixel {p}");
                }
            }
            let source = bytes_of(&floats(w * h * 4, 3), depth);
            let lights = [light([1.0, 0.5, 0.2], 1.0), light([0.1, 0.5, 0.9], 2.0)];
            let render = |input_width: usize| {
                let mut out = vec![0u8; out_bytes];
                let s = Pixels::new("Source", &desc(w, h, input_width, depth), &source).unwrap().unwrap();
                let inputs = SolvedInputs { source: &s, betas: None, ambient: None };
                let target = PixelsMut::new("Output", &desc(w, h, w, out_depth), &mut out).unwrap();
                relight_solved(&lights, 1.0, window, inputs, target).unwrap();
                out
            };
            let (fused, general) = (render(w), render(w - 1));
            let pixel = out_bytes / (w * h);
            assert!(fused.iter().any(|b| *b != 0), "nothing rendered");
            for p in (0..w * h).filter(|p| p % w < w - 1) {
                let at = pixel * p..pixel * (p + 1);
                assert_eq!(fused[at.clone()], general[at], "RelightSolved {depth:?} → {out_depth:?}, pixel {p}");
            }
        }
    }
}
