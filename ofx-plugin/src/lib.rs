//! # symlight-ofx
//!
//! The Rust half of the OpenFX plugin. The C++ shim (`cpp/plugin.cc`, on the official OFX C++
//! Support library) owns everything OFX: describing the effects, fetching clips, images and
//! parameters, reporting errors through the host's message suite. For each render it hands this
//! crate the render window and the host's pixel memory as byte slices plus a description
//! ([`ffi::ImageDesc`]); [`render`] solves and relights those rows with the core's kernels, so the
//! plugin and `symlight relight` share every line of arithmetic.
//!
//! Nothing here but the cxx-generated bridge is `unsafe`: the shim turns the host's pointers into slices once, and every index
//! into them is bounds-checked. No panic can reach the host: each entry point runs under
//! [`std::panic::catch_unwind`] and a panic becomes an error the shim reports as
//! `kOfxStatFailed` with a message.
#![deny(unsafe_code)]
#![warn(missing_docs)]

pub mod fused;
#[cfg(any(test, feature = "fuzz"))]
pub mod fuzz;
pub mod pixels;
pub mod primaries;
pub mod render;

use std::panic::{catch_unwind, AssertUnwindSafe};

/// The types and functions shared with the C++ shim.
#[cxx::bridge(namespace = "symlight::ofx")]
#[allow(missing_docs, unsafe_code)] // the only unsafe code: what cxx generates for the bridge
pub mod ffi {
    /// How the host stores one channel of a pixel.
    #[derive(Debug, Clone, Copy, PartialEq, Eq)]
    #[repr(u32)]
    enum Depth {
        Byte,
        Short,
        Half,
        Float,
    }

    /// One image of the host's, as the shim found it: its pixels are a byte slice passed beside
    /// this description, starting at the lowest address of the image's memory.
    #[derive(Debug, Clone, Copy)]
    struct ImageDesc {
        /// False when the clip is not connected or gave no image.
        present: bool,
        /// Pixel bounds: x1 ≤ x < x2, y1 ≤ y < y2.
        x1: i32,
        y1: i32,
        x2: i32,
        y2: i32,
        /// Byte offset of pixel (x1, y1) in the slice.
        origin: usize,
        /// Bytes from one row to the next (negative for images stored top-down).
        row_bytes: i64,
        /// Channels per pixel: 3 (RGB) or 4 (RGBA); 1 (alpha) is refused.
        components: u32,
        depth: Depth,
    }

    /// The render window in pixel coordinates (x1 ≤ x < x2, y1 ≤ y < y2).
    #[derive(Debug, Clone, Copy)]
    struct Window {
        x1: i32,
        y1: i32,
        x2: i32,
        y2: i32,
    }

    /// One fixture's new light: colour (RGB in the host's working space), gain and mute.
    #[derive(Debug, Clone, Copy)]
    struct Light {
        colour: [f32; 3],
        gain: f32,
        mute: bool,
    }

    /// The parameters of `org.symlight.Relight`.
    #[derive(Debug, Clone, Copy)]
    struct RelightParams {
        /// The colours fixtures 1 and 2 had in CaptureA (CaptureB has them swapped).
        captured1: [f32; 3],
        captured2: [f32; 3],
        light1: Light,
        light2: Light,
        /// 0 relit, 1 beta, 2 reflectance (see [`crate::render::Output`]).
        output: u32,
        /// The host's working space: an index into [`crate::primaries::working_options`].
        working_primaries: u32,
        /// The space the captured colours were measured in: 0 the working space, else an
        /// index into [`crate::primaries::capture_options`].
        capture_primaries: u32,
    }

    extern "Rust" {
        /// The option labels of the `workingPrimaries` choice.
        fn working_primaries_options() -> Vec<String>;

        /// The option labels of the `capturePrimaries` choice.
        fn capture_primaries_options() -> Vec<String>;

        /// Solve the pair and relight the render window of `out` (errors: clip named, then why).
        #[allow(clippy::too_many_arguments)]
        fn render_relight(
            params: &RelightParams,
            window: &Window,
            capture_a: &ImageDesc,
            capture_a_pixels: &[u8],
            capture_b: &ImageDesc,
            capture_b_pixels: &[u8],
            ambient: &ImageDesc,
            ambient_pixels: &[u8],
            out: &ImageDesc,
            out_pixels: &mut [u8],
        ) -> Result<()>;

        /// Relight from each fixture's separated light (RGB under unit white: the solved EXR's
        /// `light.<fixture>` layers).
        #[allow(clippy::too_many_arguments)]
        fn render_relight_lights(
            light1: &Light,
            light2: &Light,
            window: &Window,
            separated1: &ImageDesc,
            separated1_pixels: &[u8],
            separated2: &ImageDesc,
            separated2_pixels: &[u8],
            out: &ImageDesc,
            out_pixels: &mut [u8],
        ) -> Result<()>;

        /// Relight a solved source: reflectance in RGB with β of fixture 1 in alpha, or with
        /// betas connected, β of fixtures 1 to 4 in its RGBA (the last of 5 takes the rest);
        /// the ambient layer added back times the ambient gain.
        #[allow(clippy::too_many_arguments)]
        fn render_relight_solved(
            lights: &[Light],
            ambient_gain: f32,
            window: &Window,
            source: &ImageDesc,
            source_pixels: &[u8],
            betas: &ImageDesc,
            betas_pixels: &[u8],
            ambient: &ImageDesc,
            ambient_pixels: &[u8],
            out: &ImageDesc,
            out_pixels: &mut [u8],
        ) -> Result<()>;
    }
}

use ffi::{ImageDesc, Light, RelightParams, Window};
use pixels::{Pixels, PixelsMut};

fn working_primaries_options() -> Vec<String> {
    primaries::working_options()
}

fn capture_primaries_options() -> Vec<String> {
    primaries::capture_options()
}

#[allow(clippy::too_many_arguments)]
fn render_relight(
    params: &RelightParams,
    window: &Window,
    capture_a: &ImageDesc,
    capture_a_pixels: &[u8],
    capture_b: &ImageDesc,
    capture_b_pixels: &[u8],
    ambient: &ImageDesc,
    ambient_pixels: &[u8],
    out: &ImageDesc,
    out_pixels: &mut [u8],
) -> Result<(), String> {
    guarded(|| {
        let a = required("CaptureA", capture_a, capture_a_pixels)?;
        let b = required("CaptureB", capture_b, capture_b_pixels)?;
        let ambient = Pixels::new("Ambient", ambient, ambient_pixels)?;
        let out = PixelsMut::new("Output", out, out_pixels)?;
        render::relight(params, *window, &a, &b, ambient.as_ref(), out)
    })
}

#[allow(clippy::too_many_arguments)]
fn render_relight_solved(
    lights: &[Light],
    ambient_gain: f32,
    window: &Window,
    source: &ImageDesc,
    source_pixels: &[u8],
    betas: &ImageDesc,
    betas_pixels: &[u8],
    ambient: &ImageDesc,
    ambient_pixels: &[u8],
    out: &ImageDesc,
    out_pixels: &mut [u8],
) -> Result<(), String> {
    guarded(|| {
        let source = required("Source", source, source_pixels)?;
        let betas = Pixels::new("Betas", betas, betas_pixels)?;
        let ambient = Pixels::new("Ambient", ambient, ambient_pixels)?;
        let out = PixelsMut::new("Output", out, out_pixels)?;
        let inputs = render::SolvedInputs { source: &source, betas: betas.as_ref(), ambient: ambient.as_ref() };
        render::relight_solved(lights, ambient_gain, *window, inputs, out)
    })
}

#[allow(clippy::too_many_arguments)]
fn render_relight_lights(
    light1: &Light,
    light2: &Light,
    window: &Window,
    separated1: &ImageDesc,
    separated1_pixels: &[u8],
    separated2: &ImageDesc,
    separated2_pixels: &[u8],
    out: &ImageDesc,
    out_pixels: &mut [u8],
) -> Result<(), String> {
    guarded(|| {
        let x1 = required("Light1", separated1, separated1_pixels)?;
        let x2 = required("Light2", separated2, separated2_pixels)?;
        let out = PixelsMut::new("Output", out, out_pixels)?;
        render::relight_lights([*light1, *light2], *window, [&x1, &x2], out)
    })
}

/// A clip's image that must be there.
fn required<'a>(clip: &'static str, desc: &ImageDesc, bytes: &'a [u8]) -> Result<Pixels<'a>, String> {
    Pixels::new(clip, desc, bytes)?.ok_or_else(|| format!("the {clip} clip has no image"))
}

/// Run an entry point so that neither a panic nor an error escapes as anything but a message.
fn guarded(body: impl FnOnce() -> Result<(), String>) -> Result<(), String> {
    match catch_unwind(AssertUnwindSafe(body)) {
        Ok(result) => result,
        Err(panic) => {
            let why = panic
                .downcast_ref::<&str>()
                .map(|s| s.to_string())
                .or_else(|| panic.downcast_ref::<String>().cloned())
                .unwrap_or_else(|| "unknown cause".into());
            Err(format!("internal error (a bug in symlight, please report it): {why}"))
        }
    }
}

#[cfg(test)]
mod tests {
    /// The fuzz harness over the committed seed corpus (`fuzz/corpus/ofx_pixels`) and, from
    /// each seed, deterministic mutations (byte flips, truncations, overwritten fields): what
    /// AFL++ runs for longer, bounded here.
    #[test]
    fn the_pixel_fuzz_harness_survives_its_corpus_and_mutations() {
        let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../fuzz/corpus/ofx_pixels");
        let seeds: Vec<Vec<u8>> =
            std::fs::read_dir(&dir).unwrap().map(|e| std::fs::read(e.unwrap().path()).unwrap()).collect();
        assert!(seeds.len() >= 8, "{} seeds in {}", seeds.len(), dir.display());
        let mut state = 0x5eed_u64;
        let mut next = || {
            state = state.wrapping_add(0x9e37_79b9_7f4a_7c15);
            let mut z = state;
            z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
            z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
            z ^ (z >> 31)
        };
        for seed in &seeds {
            crate::fuzz::pixels(seed);
            for _ in 0..500 {
                let mut case = seed.clone();
                for _ in 0..1 + next() % 4 {
                    let at = next() as usize % case.len().max(1);
                    match next() % 3 {
                        0 => case[at] ^= 1 << (next() % 8),
                        1 => case[at] = [0x00, 0x7f, 0x80, 0xff][next() as usize % 4],
                        _ => case.truncate(at),
                    }
                    if case.is_empty() {
                        break;
                    }
                }
                crate::fuzz::pixels(&case);
            }
        }
    }

    use super::*;

    #[test]
    fn a_panic_becomes_an_error() {
        let result = guarded(|| panic!("boom"));
        assert_eq!(result.unwrap_err(), "internal error (a bug in symlight, please report it): boom");
    }
}
