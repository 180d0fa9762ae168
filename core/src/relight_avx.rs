//! The relight's register loop, shared by the float kernel (`crate::relight`) and the half one
//! (`crate::relight_half`): for the common rigs (2–4 fixtures), eight pixels an AVX register,
//! each input loaded (and widened from half by F16C), relit with the float kernel's operations in
//! its order (so its result bit for bit), and stored (narrowed to half by F16C) straight into the
//! output, cached or streamed ([`Stores`]). The CPU is checked at run time: without AVX and F16C
//! (or for other rigs) nothing is relit here and the caller's portable loop does it all.
//!
//! It takes the look as its per-fixture multipliers, not as a `Coefficients`, so that it depends
//! on neither kernel module.

/// How the register loop writes its results.
#[derive(Clone, Copy, Debug, PartialEq)]
pub(crate) enum Stores {
    /// Through the caches, as a caller that reads them back soon wants.
    Cached,
    /// Non-temporal, around the caches. A cached store first reads the line it fills, so an
    /// output that will not stay in the caches anyway costs its bytes twice.
    Streamed,
}

impl Stores {
    /// Outputs of at least this many bytes are streamed. Measured on a 32 MiB-L3 host, two
    /// fixtures, each size timed in a loop (so its planes stay as cached as they can): with half
    /// out, streamed took 0.55–0.85 of the cached time at every size from 960×540 (3 MB out) to
    /// 4K; with float out at 960×540 (6 MB) it was no faster, and from 1280×720 (11 MB) on it
    /// was. Below 8 MiB an output fits the caches of any host that runs this, and a reader that
    /// follows soon finds it there.
    const STREAMED_BYTES: usize = 8 << 20;

    /// The stores for an output of `samples` samples of `O`.
    pub(crate) fn for_output<O>(samples: usize) -> Stores {
        if samples * std::mem::size_of::<O>() >= Self::STREAMED_BYTES {
            Stores::Streamed
        } else {
            Stores::Cached
        }
    }
}

/// Whether this CPU has AVX and F16C, what the register loop (and the half kernel's
/// conversions) are built for: a cached flag, inlined.
#[cfg(target_arch = "x86_64")]
#[inline(always)]
pub(crate) fn has_avx_f16c() -> bool {
    std::arch::is_x86_feature_detected!("avx") && std::arch::is_x86_feature_detected!("f16c")
}

/// A sample type the register loop reads and writes: f32 or half. Public in a private module, so
/// a public trait can require it (`crate::relight_half::OutputSample`) and nothing outside the
/// crate can implement it.
#[allow(unsafe_code)]
pub trait Sample: Copy {
    /// The eight samples at `src`, as floats (exactly).
    ///
    /// # Safety
    /// `src` holds eight samples, and the CPU has AVX and F16C.
    #[cfg(target_arch = "x86_64")]
    unsafe fn load(src: *const Self) -> std::arch::x86_64::__m256;

    /// `value` into the eight samples at `dst` (narrowed to the nearest, ties to even): in
    /// non-temporal stores if `STREAM`.
    ///
    /// # Safety
    /// `dst` holds eight samples, 16-byte aligned if `STREAM`, and the CPU has AVX and F16C.
    #[cfg(target_arch = "x86_64")]
    unsafe fn put<const STREAM: bool>(dst: *mut Self, value: std::arch::x86_64::__m256);
}

#[cfg(target_arch = "x86_64")]
#[allow(unsafe_code)]
impl Sample for f32 {
    #[inline(always)]
    unsafe fn load(src: *const f32) -> std::arch::x86_64::__m256 {
        // SAFETY: as the caller promises.
        unsafe { std::arch::x86_64::_mm256_loadu_ps(src) }
    }

    #[inline(always)]
    unsafe fn put<const STREAM: bool>(dst: *mut f32, value: std::arch::x86_64::__m256) {
        use std::arch::x86_64::{_mm256_castps256_ps128, _mm256_extractf128_ps, _mm256_storeu_ps, _mm_stream_ps};
        // SAFETY: as the caller promises (streamed as two aligned halves of 16 bytes: a 32-byte
        // aligned stream would ask more of the planes than their allocator gives).
        unsafe {
            if STREAM {
                _mm_stream_ps(dst, _mm256_castps256_ps128(value));
                _mm_stream_ps(dst.add(4), _mm256_extractf128_ps::<1>(value));
            } else {
                _mm256_storeu_ps(dst, value);
            }
        }
    }
}

#[cfg(target_arch = "x86_64")]
#[allow(unsafe_code)]
impl Sample for half::f16 {
    #[inline(always)]
    unsafe fn load(src: *const half::f16) -> std::arch::x86_64::__m256 {
        use std::arch::x86_64::{_mm256_cvtph_ps, _mm_loadu_si128};
        // SAFETY: as the caller promises.
        unsafe { _mm256_cvtph_ps(_mm_loadu_si128(src.cast())) }
    }

    #[inline(always)]
    unsafe fn put<const STREAM: bool>(dst: *mut half::f16, value: std::arch::x86_64::__m256) {
        use std::arch::x86_64::{__m128i, _mm256_cvtps_ph, _mm_storeu_si128, _mm_stream_si128};
        // SAFETY: as the caller promises; rounding mode 0 is round to nearest even.
        unsafe {
            let halves = _mm256_cvtps_ph::<0>(value);
            if STREAM {
                _mm_stream_si128(dst.cast::<__m128i>(), halves);
            } else {
                _mm_storeu_si128(dst.cast::<__m128i>(), halves);
            }
        }
    }
}

#[cfg(not(target_arch = "x86_64"))]
impl Sample for f32 {}
#[cfg(not(target_arch = "x86_64"))]
impl Sample for half::f16 {}

/// The most fixtures the register loop relights (its rigs are 2 to this).
const REGISTER_FIXTURES: usize = 4;

/// Relight what the register loop can of `out` (`look`: `per_fixture[c][i]` the look's
/// multipliers and `ambient_gain` the dark frame's): `out[c] = S(c) · Σ_i per_fixture[c][i] ·
/// β_i (+ gain · ambient(c))`, as `crate::relight::relight_pixel` computes it. Returns how many pixels it
/// relit from the start: a multiple of eight, or 0 where the CPU lacks AVX or F16C or the rig
/// is not 2–4 fixtures (the caller relights the rest).
pub(crate) fn relight_registers<I: Sample, O: Sample>(
    look: (&[Vec<f32>; 3], f32),
    beta: &[&[I]],
    reflectance: &[&[I]],
    ambient: Option<&[&[I]]>,
    out: &mut [&mut [O]; 3],
    stores: Stores,
) -> usize {
    #[cfg(target_arch = "x86_64")]
    if has_avx_f16c() {
        let stream = stores == Stores::Streamed;
        // SAFETY (each call): the CPU has AVX and F16C.
        #[allow(unsafe_code)]
        return unsafe {
            match beta.len() {
                2 => avx::fused::<2, I, O>(look, beta, reflectance, ambient, out, stream),
                3 => avx::fused::<3, I, O>(look, beta, reflectance, ambient, out, stream),
                REGISTER_FIXTURES => {
                    avx::fused::<REGISTER_FIXTURES, I, O>(look, beta, reflectance, ambient, out, stream)
                }
                _ => 0,
            }
        };
    }
    let _ = (look, beta, reflectance, ambient, out, stores);
    0
}

/// The planes' pixels that the register loop leaves, for a caller's own loops.
pub(crate) type Rest<'a, 'b, I, O> = (&'b [&'a [I]], &'b [&'a [I]], Option<&'b [&'a [I]]>, [&'b mut [O]; 3]);

/// [`relight_registers`], then `loops` on what it left (each plane from the first pixel it did
/// not relight; nothing is called when it relit them all). Nothing is allocated: the planes
/// are handed on as they are where it relit none, and cut on the stack where it relit some
/// (a rig of at most [`REGISTER_FIXTURES`]), so a caller's row at a time (the OpenFX plugin's)
/// costs what the loops cost.
#[allow(clippy::too_many_arguments)] // the look, the inputs, the outputs, the stores, the rest
pub(crate) fn relight_registers_then<'a, I: Sample, O: Sample>(
    look: (&[Vec<f32>; 3], f32),
    beta: &[&'a [I]],
    reflectance: &[&'a [I]],
    ambient: Option<&[&'a [I]]>,
    mut out: [&mut [O]; 3],
    stores: Stores,
    loops: impl FnOnce(Rest<'_, '_, I, O>),
) {
    let done = relight_registers(look, beta, reflectance, ambient, &mut out, stores);
    let [r, g, b] = out;
    if done == r.len() {
        return;
    }
    if done == 0 {
        return loops((beta, reflectance, ambient, [r, g, b]));
    }
    assert!(beta.len() <= REGISTER_FIXTURES, "the register loop relit a rig of {} fixtures", beta.len());
    let from = |plane: &&'a [I]| -> &'a [I] { &plane[done.min(plane.len())..] };
    let mut shares: [&[I]; REGISTER_FIXTURES] = [&[]; REGISTER_FIXTURES];
    shares.iter_mut().zip(beta).for_each(|(share, plane)| *share = from(plane));
    let reflectance: [&[I]; 3] = std::array::from_fn(|c| from(&reflectance[c]));
    let ambient: Option<[&[I]; 3]> = ambient.map(|a| std::array::from_fn(|c| from(&a[c])));
    let out = [&mut r[done..], &mut g[done..], &mut b[done..]];
    loops((&shares[..beta.len()], &reflectance, ambient.as_ref().map(|a| &a[..]), out));
}

#[cfg(target_arch = "x86_64")]
#[allow(unsafe_code)]
mod avx {
    use std::arch::x86_64::{__m256, _mm256_add_ps, _mm256_mul_ps, _mm256_set1_ps, _mm256_setzero_ps, _mm_sfence};

    use super::Sample;

    /// [`super::relight_registers`] for `N` fixtures. With `stream`, and every output plane
    /// 16-byte aligned, the results go out in non-temporal stores.
    ///
    /// # Safety
    /// The CPU has AVX and F16C.
    #[target_feature(enable = "avx,f16c")]
    pub(super) unsafe fn fused<const N: usize, I: Sample, O: Sample>(
        (per_fixture, ambient_gain): (&[Vec<f32>; 3], f32),
        beta: &[&[I]],
        reflectance: &[&[I]],
        ambient: Option<&[&[I]]>,
        out: &mut [&mut [O]; 3],
        stream: bool,
    ) -> usize {
        let len = out.iter().map(|o| o.len()).min().unwrap_or(0);
        let inputs = beta.iter().chain(reflectance).chain(ambient.into_iter().flatten());
        let len = inputs.fold(len, |len, plane| len.min(plane.len()));
        let planes = Planes {
            whole: len - len % 8,
            beta: std::array::from_fn(|i| beta[i].as_ptr()),
            reflectance: std::array::from_fn(|c| reflectance[c].as_ptr()),
            ambient: ambient.map(|a| std::array::from_fn(|c| a[c].as_ptr())),
            out: std::array::from_fn(|c| out[c].as_mut_ptr()),
        };
        let k: [[f32; N]; 3] = std::array::from_fn(|c| std::array::from_fn(|i| per_fixture[c][i]));
        let stream = stream && planes.out.iter().all(|o| o.cast::<u8>().align_offset(16) == 0);
        // SAFETY (each call): the planes hold `whole` samples each, and the CPU has AVX and F16C.
        unsafe {
            match (planes.ambient.is_some(), stream) {
                (false, false) => relight::<N, I, O, false, false>(&k, ambient_gain, &planes),
                (false, true) => relight::<N, I, O, false, true>(&k, ambient_gain, &planes),
                (true, false) => relight::<N, I, O, true, false>(&k, ambient_gain, &planes),
                (true, true) => relight::<N, I, O, true, true>(&k, ambient_gain, &planes),
            }
        }
        planes.whole
    }

    /// [`fused`]'s planes as pointers, each holding at least `whole` samples: the loop
    /// indexes them without a bounds check or a slice's length to reload.
    struct Planes<const N: usize, I, O> {
        whole: usize,
        beta: [*const I; N],
        reflectance: [*const I; 3],
        ambient: Option<[*const I; 3]>,
        out: [*mut O; 3],
    }

    /// [`fused`]'s loop, with or without the ambient term and streaming stores (constants, so
    /// neither is a branch in the loop).
    ///
    /// # Safety
    /// Every plane holds `planes.whole` samples (`ambient` is `Some` if `AMBIENT`, and the
    /// outputs are 16-byte aligned if `STREAM`), and the CPU has AVX and F16C.
    #[target_feature(enable = "avx,f16c")]
    unsafe fn relight<const N: usize, I: Sample, O: Sample, const AMBIENT: bool, const STREAM: bool>(
        k: &[[f32; N]; 3],
        ambient_gain: f32,
        planes: &Planes<N, I, O>,
    ) {
        let k: [[__m256; N]; 3] = std::array::from_fn(|c| k[c].map(|k| _mm256_set1_ps(k)));
        let gain = _mm256_set1_ps(ambient_gain);
        let ambient = planes.ambient.unwrap_or(planes.reflectance);
        // SAFETY (each load and store): eight samples at `p < whole`, inside every plane.
        let load = |plane: *const I, p: usize| unsafe { I::load(plane.add(p)) };
        for p in (0..planes.whole).step_by(8) {
            let shares: [__m256; N] = std::array::from_fn(|i| load(planes.beta[i], p));
            for c in 0..3 {
                let mut light = _mm256_setzero_ps();
                for (k, share) in k[c].iter().zip(shares) {
                    light = _mm256_add_ps(light, _mm256_mul_ps(*k, share));
                }
                let mut value = _mm256_mul_ps(light, load(planes.reflectance[c], p));
                if AMBIENT {
                    value = _mm256_add_ps(value, _mm256_mul_ps(gain, load(ambient[c], p)));
                }
                // SAFETY: as for the loads; aligned where streamed.
                unsafe { O::put::<STREAM>(planes.out[c].add(p), value) };
            }
        }
        if STREAM {
            // The streamed stores are weakly ordered: done before the caller (or the thread
            // that joins this one) reads the planes.
            _mm_sfence();
        }
    }
}

#[cfg(test)]
mod tests {
    use half::f16;

    use super::*;
    use crate::rng::Rng;

    /// The formula, one pixel at a time, in the float kernel's order: `S(c) · Σ_i k[c][i] · β_i`,
    /// then `+ gain · ambient(c)`.
    fn expected(
        k: &[Vec<f32>; 3],
        gain: f32,
        beta: &[Vec<f32>],
        s: &[Vec<f32>],
        ambient: Option<&[Vec<f32>]>,
    ) -> Vec<Vec<f32>> {
        (0..3)
            .map(|c| {
                (0..s[c].len())
                    .map(|p| {
                        let mut light = 0.0f32;
                        for (i, beta) in beta.iter().enumerate() {
                            light += k[c][i] * beta[p];
                        }
                        let value = light * s[c][p];
                        match ambient {
                            Some(ambient) => value + gain * ambient[c][p],
                            None => value,
                        }
                    })
                    .collect()
            })
            .collect()
    }

    /// What the register loop relit of `len` pixels, in planes that start on the 16-byte grid or
    /// one sample off it, the rest left at a sentinel (NaN): its pixels, and how many.
    fn relit<I: Sample, O: Sample + Default + PartialEq>(
        look: (&[Vec<f32>; 3], f32),
        beta: &[&[I]],
        s: &[&[I]],
        ambient: Option<&[&[I]]>,
        (stores, off_grid, sentinel): (Stores, bool, O),
    ) -> (Vec<Vec<O>>, usize) {
        let len = s[0].len();
        let mut planes = vec![vec![sentinel; len + 16]; 3];
        let [r, g, b] = &mut planes[..] else { unreachable!() };
        let start =
            |p: &[O]| p.as_ptr().cast::<u8>().align_offset(16) / std::mem::size_of::<O>() + usize::from(off_grid);
        let (r0, g0, b0) = (start(r), start(g), start(b));
        let mut out = [&mut r[r0..r0 + len], &mut g[g0..g0 + len], &mut b[b0..b0 + len]];
        let done = relight_registers(look, beta, s, ambient, &mut out, stores);
        (out.iter().map(|o| o.to_vec()).collect(), done)
    }

    /// For the rigs it takes (2–4 fixtures), the register loop relights every whole group of
    /// eight pixels as the formula does, bit for bit (float in and out; half in, half out as the
    /// formula's result rounded), with and without ambient, cached and streamed, on and off
    /// the 16-byte grid, and leaves the last pixels to the caller; other rigs it leaves alone.
    /// On a CPU without AVX and F16C it relights nothing.
    #[test]
    fn the_register_loop_relights_as_the_formula_does() {
        let mut rng = Rng(5);
        let len = 8 * 37 + 5;
        for n in 1..=5 {
            let plane = |rng: &mut Rng, scale: f32| -> Vec<f32> {
                (0..len).map(|_| f16::from_f32(scale * rng.uniform()).to_f32()).collect()
            };
            let beta: Vec<Vec<f32>> = (0..n).map(|_| plane(&mut rng, 1.0)).collect();
            let s: Vec<Vec<f32>> = (0..3).map(|_| plane(&mut rng, 3.0)).collect();
            let dark: Vec<Vec<f32>> = (0..3).map(|_| plane(&mut rng, 0.1)).collect();
            let k: [Vec<f32>; 3] =
                std::array::from_fn(|c| (0..n).map(|i| 0.3 + 0.2 * c as f32 - 0.05 * i as f32).collect());
            let gain = 1.25;
            let halves = |planes: &[Vec<f32>]| -> Vec<Vec<f16>> {
                planes.iter().map(|p| p.iter().map(|v| f16::from_f32(*v)).collect()).collect()
            };
            let (beta_h, s_h, dark_h) = (halves(&beta), halves(&s), halves(&dark));
            fn refs<T>(planes: &[Vec<T>]) -> Vec<&[T]> {
                planes.iter().map(Vec::as_slice).collect()
            }
            let whole =
                if (2..=4).contains(&n) && cfg!(target_arch = "x86_64") && has_avx_f16c() { len - len % 8 } else { 0 };
            for with_dark in [false, true] {
                let want = expected(&k, gain, &beta, &s, with_dark.then_some(&dark[..]));
                let (dark_refs, dark_h_refs) = (refs(&dark), refs(&dark_h));
                for stores in [Stores::Cached, Stores::Streamed] {
                    for off_grid in [false, true] {
                        let case = format!("{n} fixtures, dark {with_dark}, {stores:?}, off grid {off_grid}");
                        let ambient = with_dark.then_some(&dark_refs[..]);
                        let (got, done) =
                            relit((&k, gain), &refs(&beta), &refs(&s), ambient, (stores, off_grid, f32::NAN));
                        assert_eq!(done, whole, "{case}: pixels relit");
                        for (c, (got, want)) in got.iter().zip(&want).enumerate() {
                            let bits = |v: &[f32]| v.iter().map(|v| v.to_bits()).collect::<Vec<_>>();
                            assert_eq!(bits(&got[..done]), bits(&want[..done]), "{case}, channel {c}");
                            assert!(got[done..].iter().all(|v| v.is_nan()), "{case}: the rest is the caller's");
                        }
                        let ambient = with_dark.then_some(&dark_h_refs[..]);
                        let sentinel = f16::NAN;
                        let (got, done) =
                            relit((&k, gain), &refs(&beta_h), &refs(&s_h), ambient, (stores, off_grid, sentinel));
                        assert_eq!(done, whole, "{case}, half: pixels relit");
                        for (got, want) in got.iter().zip(&want) {
                            let want: Vec<u16> = want[..done].iter().map(|v| f16::from_f32(*v).to_bits()).collect();
                            assert_eq!(
                                got[..done].iter().map(|v| v.to_bits()).collect::<Vec<_>>(),
                                want,
                                "{case}, half"
                            );
                        }
                    }
                }
            }
        }
    }

    #[cfg(not(target_arch = "x86_64"))]
    fn has_avx_f16c() -> bool {
        false
    }
}
