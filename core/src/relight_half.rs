//! The relight kernel on half-float planes: β and `S` as a solved EXR and an OpenFX host hold
//! them (16 bits a sample), relit into half or float.
//!
//! Where the CPU has AVX and F16C (checked at run time), the common rigs (2–4 fixtures) are
//! relit eight pixels at a time by the register loop the float kernel shares
//! (`crate::relight_avx`): each half loaded and widened, relit with the float kernel's
//! operations in its order, and narrowed straight into the output (in non-temporal stores where
//! the output is larger than the caches hold). Other rigs, the last pixels of a span, and CPUs
//! without F16C go through small f32 buffers: widened, relit by [`relight_span`], the float
//! kernel, and narrowed (F16C, or the `half` crate's slice conversions, [`Portable`]). Every
//! path gives the float kernel's result on the widened samples, bit for bit, and what streams
//! through memory is the half planes alone (16 bytes a pixel for two fixtures, against 32 for
//! float). Measured at 4K, two fixtures, half out, on an AMD EPYC (25 December): 3.5–4.3 ms
//! fused with streamed stores (0.8–1.0× the copy floor of its bytes in the same run), 4.4–5.2
//! ms with cached ones; on an earlier host, 8.5 ms through the buffers with F16C and 14 ms
//! through the `half` crate.

use half::f16;
use half::slice::HalfFloatSliceExt;
use rayon::prelude::*;

use crate::image::window;
use crate::relight::{relight_span, Coefficients};
use crate::relight_avx::{relight_registers_then, Stores};

/// Pixels per widened span: the f32 buffers of a four-fixture span (4 β, 3 `S`, 3 ambient,
/// 3 out) take 26 KiB, inside a 32 KiB L1.
const SPAN: usize = 512;

/// Pixels per parallel task.
const CHUNK: usize = 16 * SPAN;

/// Fixtures whose span buffers are referenced from the stack (more take a small allocation per
/// span).
const STACK_FIXTURES: usize = 8;

/// A sample type the half kernel writes: half (as the file and the host hold it) or float.
/// Sealed: these two are what the register loop's stores know.
pub trait OutputSample: Copy + Default + Send + Sync + crate::relight_avx::Sample {
    /// Narrow (by `C`) or copy `src` into `dst`, of equal length.
    fn store<C: Conversions>(dst: &mut [Self], src: &[f32]);
}

impl OutputSample for f32 {
    #[inline(always)]
    fn store<C: Conversions>(dst: &mut [f32], src: &[f32]) {
        dst.copy_from_slice(src);
    }
}

impl OutputSample for f16 {
    #[inline(always)]
    fn store<C: Conversions>(dst: &mut [f16], src: &[f32]) {
        C::narrow(src, dst);
    }
}

/// How a span's samples are widened and narrowed.
pub trait Conversions {
    /// Halves to floats, exactly.
    fn widen(src: &[f16], dst: &mut [f32]);
    /// Floats to the nearest halves, ties to even.
    fn narrow(src: &[f32], dst: &mut [f16]);
}

/// The `half` crate's slice conversions, on any CPU (they pick F16C themselves where they can,
/// through a call per eight samples).
pub struct Portable;

impl Conversions for Portable {
    fn widen(src: &[f16], dst: &mut [f32]) {
        src.convert_to_f32_slice(dst);
    }

    fn narrow(src: &[f32], dst: &mut [f16]) {
        dst.convert_from_f32_slice(src);
    }
}

/// [`crate::relight::relight_planes`] on half planes (`beta[i]`, `reflectance[c]`, `ambient[c]`),
/// into `out[c]` of half or float.
pub fn relight_half_planes<O: OutputSample>(
    coefficients: &Coefficients,
    beta: &[&[f16]],
    reflectance: &[&[f16]],
    ambient: Option<&[&[f16]]>,
    out: &mut [Vec<O>],
) {
    let [r, g, b] = out else { panic!("relight writes three planes, got {}", out.len()) };
    let stores = Stores::for_output::<O>(3 * r.len());
    let spans = r.par_chunks_mut(CHUNK).zip(g.par_chunks_mut(CHUNK)).zip(b.par_chunks_mut(CHUNK));
    spans.enumerate().for_each(|(chunk, ((r, g), b))| {
        let (start, len) = (chunk * CHUNK, r.len());
        let beta = window(beta, start, len);
        let reflectance = window(reflectance, start, len);
        let ambient = ambient.map(|a| window(a, start, len));
        span_any(coefficients, &beta, &reflectance, ambient.as_deref(), [r, g, b], stores);
    });
}

/// The half kernel on one span of pixels, serially (callers parallelise over spans; the OpenFX
/// plugin calls it on the rows of a render window). F16C where the CPU has it.
pub fn relight_half_span<O: OutputSample>(
    coefficients: &Coefficients,
    beta: &[&[f16]],
    reflectance: &[&[f16]],
    ambient: Option<&[&[f16]]>,
    out: [&mut [O]; 3],
) {
    span_any(coefficients, beta, reflectance, ambient, out, Stores::Cached);
}

/// [`relight_half_span`] with the stores chosen: the register loop's pixels, then the rest
/// through the buffers.
fn span_any<O: OutputSample>(
    coefficients: &Coefficients,
    beta: &[&[f16]],
    reflectance: &[&[f16]],
    ambient: Option<&[&[f16]]>,
    out: [&mut [O]; 3],
    stores: Stores,
) {
    let look = (&coefficients.per_fixture, coefficients.ambient);
    relight_registers_then(look, beta, reflectance, ambient, out, stores, |(beta, reflectance, ambient, out)| {
        #[cfg(target_arch = "x86_64")]
        if crate::relight_avx::has_avx_f16c() {
            // SAFETY: the CPU has AVX and F16C, all that `span_f16c` asks of it beyond safe code.
            #[allow(unsafe_code)]
            unsafe {
                span_f16c(coefficients, beta, reflectance, ambient, out)
            };
            return;
        }
        span::<O, Portable>(coefficients, beta, reflectance, ambient, out);
    });
}

/// [`span`] compiled for AVX and F16C: conversions eight samples an instruction.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx,f16c")]
fn span_f16c<O: OutputSample>(
    coefficients: &Coefficients,
    beta: &[&[f16]],
    reflectance: &[&[f16]],
    ambient: Option<&[&[f16]]>,
    out: [&mut [O]; 3],
) {
    span::<O, f16c::F16c>(coefficients, beta, reflectance, ambient, out);
}

#[inline(always)]
fn span<O: OutputSample, C: Conversions>(
    coefficients: &Coefficients,
    beta: &[&[f16]],
    reflectance: &[&[f16]],
    ambient: Option<&[&[f16]]>,
    out: [&mut [O]; 3],
) {
    let n = beta.len();
    let inputs = n + 3 + if ambient.is_some() { 3 } else { 0 };
    let mut wide = vec![0.0f32; (inputs + 3) * SPAN];
    let [out_r, out_g, out_b] = out;
    let len = out_r.len();
    for start in (0..len).step_by(SPAN) {
        let end = (start + SPAN).min(len);
        let span = end - start;
        let (input, output) = wide.split_at_mut(inputs * SPAN);
        let sources = beta.iter().chain(reflectance).chain(ambient.into_iter().flatten());
        for (buffer, source) in input.chunks_exact_mut(SPAN).zip(sources) {
            C::widen(&source[start..end], &mut buffer[..span]);
        }
        let planes: Vec<&[f32]>;
        let stacked: [&[f32]; STACK_FIXTURES + 6];
        let widened: &[&[f32]] = if inputs <= STACK_FIXTURES + 6 {
            stacked = std::array::from_fn(|i| if i < inputs { &input[i * SPAN..i * SPAN + span] } else { &[] });
            &stacked[..inputs]
        } else {
            planes = input.chunks_exact(SPAN).map(|b| &b[..span]).collect();
            &planes
        };
        let (beta_wide, rest) = widened.split_at(n);
        let (reflectance_wide, ambient_wide) = rest.split_at(3);
        let ambient_wide = ambient.map(|_| ambient_wide);
        let [o_r, o_g, o_b] = {
            let mut planes = output.chunks_exact_mut(SPAN);
            let mut next = || &mut planes.next().expect("three output buffers")[..span];
            [next(), next(), next()]
        };
        relight_span(coefficients, beta_wide, reflectance_wide, ambient_wide, [&mut *o_r, &mut *o_g, &mut *o_b]);
        O::store::<C>(&mut out_r[start..end], o_r);
        O::store::<C>(&mut out_g[start..end], o_g);
        O::store::<C>(&mut out_b[start..end], o_b);
    }
}

#[cfg(target_arch = "x86_64")]
#[allow(unsafe_code)]
mod f16c {
    use std::arch::x86_64::{
        __m128i, _mm256_cvtph_ps, _mm256_cvtps_ph, _mm256_loadu_ps, _mm256_storeu_ps, _mm_loadu_si128, _mm_storeu_si128,
    };

    use half::f16;
    use half::slice::HalfFloatSliceExt;

    use crate::relight_avx::has_avx_f16c;

    /// The F16C conversions. Each call checks the CPU (a cached flag); inlined into
    /// `span_f16c`, compiled for AVX and F16C, the intrinsics inline with it.
    pub struct F16c;

    impl super::Conversions for F16c {
        #[inline(always)]
        fn widen(src: &[f16], dst: &mut [f32]) {
            assert!(has_avx_f16c(), "F16C conversions on a CPU without AVX and F16C");
            // SAFETY: the CPU has AVX and F16C (asserted above).
            unsafe { widen(src, dst) }
        }

        #[inline(always)]
        fn narrow(src: &[f32], dst: &mut [f16]) {
            assert!(has_avx_f16c(), "F16C conversions on a CPU without AVX and F16C");
            // SAFETY: as for `widen`.
            unsafe { narrow(src, dst) }
        }
    }

    /// Halves to floats, exactly.
    #[target_feature(enable = "avx,f16c")]
    unsafe fn widen(src: &[f16], dst: &mut [f32]) {
        let len = src.len().min(dst.len());
        let whole = len - len % 8;
        for i in (0..whole).step_by(8) {
            // SAFETY: `i + 8 <= len` for both slices (unaligned loads and stores are allowed).
            unsafe {
                let halves = _mm_loadu_si128(src.as_ptr().add(i).cast::<__m128i>());
                _mm256_storeu_ps(dst.as_mut_ptr().add(i), _mm256_cvtph_ps(halves));
            }
        }
        src[whole..len].convert_to_f32_slice(&mut dst[whole..len]);
    }

    /// Floats to the nearest halves, ties to even.
    #[target_feature(enable = "avx,f16c")]
    unsafe fn narrow(src: &[f32], dst: &mut [f16]) {
        let len = src.len().min(dst.len());
        let whole = len - len % 8;
        for i in (0..whole).step_by(8) {
            // SAFETY: as in `widen`; rounding mode 0 is round to nearest even.
            unsafe {
                let floats = _mm256_loadu_ps(src.as_ptr().add(i));
                _mm_storeu_si128(dst.as_mut_ptr().add(i).cast::<__m128i>(), _mm256_cvtps_ph::<0>(floats));
            }
        }
        dst[whole..len].convert_from_f32_slice(&src[whole..len]);
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::relight::relight_planes;
    use crate::rng::Rng;
    use crate::Look;

    /// Both conversions widen every half as `half::f16::to_f32` does and narrow it back to
    /// itself, and round floats between halves as `half::f16::from_f32` (ties to even,
    /// subnormals, overflow to infinity), at lengths that end mid-vector.
    fn conversions_agree_with_the_half_crate<C: Conversions>() {
        let halves: Vec<f16> = (0..=u16::MAX).map(f16::from_bits).filter(|h| !h.is_nan()).collect();
        let mut wide = vec![0.0f32; halves.len()];
        C::widen(&halves, &mut wide);
        let mut back = vec![f16::ZERO; halves.len()];
        C::narrow(&wide, &mut back);
        for ((h, w), b) in halves.iter().zip(&wide).zip(&back) {
            assert_eq!(w.to_bits(), h.to_f32().to_bits(), "widen {:#06x}", h.to_bits());
            assert_eq!(b.to_bits(), h.to_bits(), "narrow {:#06x}", h.to_bits());
        }
        let mut rng = Rng(3);
        let mut floats: Vec<f32> =
            (0..200_001).map(|_| (rng.uniform() - 0.5) * 10f32.powf(rng.uniform() * 16.0 - 10.0)).collect();
        floats.extend([
            65504.0f32,
            65519.9,
            65520.0,
            1e9,
            f32::INFINITY,
            -0.0,
            5.9604645e-8,
            2.9802322e-8,
            2.9802326e-8,
        ]);
        let mut narrowed = vec![f16::ZERO; floats.len()];
        C::narrow(&floats, &mut narrowed);
        for (f, n) in floats.iter().zip(&narrowed) {
            assert_eq!(n.to_bits(), f16::from_f32(*f).to_bits(), "narrow {f:e}");
        }
    }

    #[test]
    fn the_portable_conversions_agree_with_the_half_crate() {
        conversions_agree_with_the_half_crate::<Portable>();
    }

    #[cfg(target_arch = "x86_64")]
    #[test]
    fn the_f16c_conversions_agree_with_the_half_crate() {
        if crate::relight_avx::has_avx_f16c() {
            conversions_agree_with_the_half_crate::<f16c::F16c>();
        } else {
            eprintln!("skipped: this CPU has no F16C");
        }
    }

    /// Streamed stores write what cached ones do, half and float, with and without ambient, on
    /// output planes on the 16-byte grid (streamed) and off it (where the kernel falls back to
    /// cached stores).
    #[test]
    fn streamed_stores_write_what_cached_ones_do() {
        fn relit<O: OutputSample>(
            coefficients: &Coefficients,
            beta: &[&[f16]],
            s: &[&[f16]],
            ambient: Option<&[&[f16]]>,
            stores: Stores,
            off_grid: bool,
        ) -> Vec<Vec<O>> {
            let len = s[0].len();
            let mut planes = vec![vec![O::default(); len + 16]; 3];
            let [r, g, b] = &mut planes[..] else { unreachable!() };
            let start =
                |p: &[O]| p.as_ptr().cast::<u8>().align_offset(16) / std::mem::size_of::<O>() + usize::from(off_grid);
            let (r0, g0, b0) = (start(r), start(g), start(b));
            span_any(
                coefficients,
                beta,
                s,
                ambient,
                [&mut r[r0..r0 + len], &mut g[g0..g0 + len], &mut b[b0..b0 + len]],
                stores,
            );
            vec![r[r0..r0 + len].to_vec(), g[g0..g0 + len].to_vec(), b[b0..b0 + len].to_vec()]
        }
        /// The first sample (counted through the planes) where `a` and `b` differ.
        fn first_difference<T: PartialEq>(a: &[Vec<T>], b: &[Vec<T>]) -> Option<usize> {
            a.iter().flatten().zip(b.iter().flatten()).position(|(a, b)| a != b)
        }
        let mut rng = Rng(11);
        let len = 3 * SPAN + 13;
        for n in [2, 3, 4] {
            let beta: Vec<Vec<f16>> = (0..n).map(|_| half_plane(len, &mut rng, 1.0)).collect();
            let reflectance: Vec<Vec<f16>> = (0..3).map(|_| half_plane(len, &mut rng, 4.0)).collect();
            let ambient: Vec<Vec<f16>> = (0..3).map(|_| half_plane(len, &mut rng, 0.1)).collect();
            let look = Look {
                colours: (0..n).map(|i| [0.3, 0.1 * i as f32, 0.7]).collect(),
                gains: vec![1.2; n],
                ambient: true,
            };
            let coefficients = Coefficients::new(&look, 0.8);
            fn refs(planes: &[Vec<f16>]) -> Vec<&[f16]> {
                planes.iter().map(Vec::as_slice).collect()
            }
            let (beta, reflectance, ambient) = (refs(&beta), refs(&reflectance), refs(&ambient));
            for ambient in [None, Some(&ambient[..])] {
                for off_grid in [false, true] {
                    let cached = relit::<f16>(&coefficients, &beta, &reflectance, ambient, Stores::Cached, off_grid);
                    let streamed =
                        relit::<f16>(&coefficients, &beta, &reflectance, ambient, Stores::Streamed, off_grid);
                    assert_eq!(
                        first_difference(&streamed, &cached),
                        None,
                        "{n} fixtures, half out, off grid {off_grid}"
                    );
                    let cached = relit::<f32>(&coefficients, &beta, &reflectance, ambient, Stores::Cached, off_grid);
                    let streamed =
                        relit::<f32>(&coefficients, &beta, &reflectance, ambient, Stores::Streamed, off_grid);
                    assert_eq!(
                        first_difference(&streamed, &cached),
                        None,
                        "{n} fixtures, float out, off grid {off_grid}"
                    );
                    assert!(cached[2].iter().any(|v| *v > 0.0), "the planes were written");
                }
            }
        }
    }

    fn half_plane(len: usize, rng: &mut Rng, scale: f32) -> Vec<f16> {
        (0..len).map(|_| f16::from_f32(scale * rng.uniform())).collect()
    }

    /// The half kernel does the float kernel's arithmetic on the widened samples, for the
    /// fused rigs (2–4 fixtures) and the buffered ones, with and without ambient, at lengths that
    /// end mid-vector, mid-span and mid-chunk.
    #[test]
    fn half_planes_relight_as_the_float_kernel_on_the_same_samples() {
        let mut rng = Rng(7);
        for (n, len, with_ambient) in
            [(2, CHUNK + 3 * SPAN + 17, true), (3, 999, false), (4, 61, true), (5, 2 * SPAN + 1, true), (11, 700, true)]
        {
            let beta: Vec<Vec<f16>> = (0..n).map(|_| half_plane(len, &mut rng, 1.0)).collect();
            let reflectance: Vec<Vec<f16>> = (0..3).map(|_| half_plane(len, &mut rng, 4.0)).collect();
            let ambient: Vec<Vec<f16>> = (0..3).map(|_| half_plane(len, &mut rng, 0.1)).collect();
            let look = Look {
                colours: (0..n).map(|i| [0.2 + 0.1 * i as f32, 0.5, 0.9 - 0.05 * i as f32]).collect(),
                gains: (0..n).map(|i| 1.0 + 0.25 * i as f32).collect(),
                ambient: true,
            };
            let coefficients = Coefficients::new(&look, 1.5);
            fn refs<T>(planes: &[Vec<T>]) -> Vec<&[T]> {
                planes.iter().map(Vec::as_slice).collect()
            }
            let wide = |planes: &[Vec<f16>]| {
                planes.iter().map(|p| p.iter().map(|v| v.to_f32()).collect()).collect::<Vec<Vec<f32>>>()
            };
            let (beta_f, reflectance_f, ambient_f) = (wide(&beta), wide(&reflectance), wide(&ambient));
            let ambient_refs = refs(&ambient);
            let ambient_f_refs = refs(&ambient_f);
            let mut expected = vec![vec![0.0f32; len]; 3];
            relight_planes(
                &coefficients,
                &refs(&beta_f),
                &refs(&reflectance_f),
                with_ambient.then_some(&ambient_f_refs[..]),
                &mut expected,
            );
            let mut float_out = vec![vec![0.0f32; len]; 3];
            relight_half_planes(
                &coefficients,
                &refs(&beta),
                &refs(&reflectance),
                with_ambient.then_some(&ambient_refs[..]),
                &mut float_out,
            );
            assert_eq!(float_out, expected, "{n} fixtures, {len} pixels: float out");
            let mut half_out = vec![vec![f16::ZERO; len]; 3];
            relight_half_planes(
                &coefficients,
                &refs(&beta),
                &refs(&reflectance),
                with_ambient.then_some(&ambient_refs[..]),
                &mut half_out,
            );
            for (h, f) in half_out.iter().flatten().zip(expected.iter().flatten()) {
                assert_eq!(*h, f16::from_f32(*f), "{n} fixtures: half out is the float result rounded");
            }
        }
    }
}
