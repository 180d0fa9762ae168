//! # symlight-core
//!
//! The physics and the pixels of symmetric lighting (Lindsay & Agu, ISVC 2014).
//!
//! A locked-off camera photographs a set lit by fixtures of known colours, once per entry of a
//! colour schedule (two fixtures with their colours swapped, in the paper). Light transport is
//! linear, so frame `k` is `I_k = Σ_i emit_{k,i} ⊙ X_i (+ ambient)`, with `X_i` the image fixture
//! `i` alone gives under unit white light. The paper's model writes `X_i = S ⊙ β_i`: one
//! reflectance-and-shading image `S` and per-pixel shares `β_i ≥ 0`, `Σ β_i = 1`.
//!
//! The crate is layered; a module imports only from its own layer or below (checked by
//! `core/tests/architecture.rs`, which also prints the graph into `docs/architecture.md`):
//!
//! - **data**: [`Image`], [`manifest`] ([`Manifest`] → [`ResolvedManifest`]), [`Schedule`] (the
//!   colour schedule compiled once), [`NoiseModel`], [`Solved`], a seeded RNG;
//! - **edges**: [`colour`] (OpenColorIO or built-in matrices), [`io`] (EXR through the `exr`
//!   crate, OpenImageIO, PNG previews, atomic writes), [`eval`] (CIEDE2000);
//! - **kernels**: the per-pixel solve ([`solve`], [`solve_span`], [`FixedSchedule`]), relight
//!   ([`relight()`], [`relight_span`]) and unmixing, fused and allocation-free;
//! - **stages**: alignment, clipping, the noise estimate ([`estimate_noise`]), the S filter,
//!   separation, light editing ([`edit`]), [`looks`], grey-card [`calibrate`];
//! - **pipeline**: [`pipeline`], the one place that knows the order of the stages
//!   ([`solve_capture`]).
//!
//! The test-scene generator (`scene`, feature `scene`) and kernel benchmarks (`bench`, feature
//! `bench`) are for the tests and the CLI; a library caller such as the OpenFX plugin builds
//! without them.
//!
//! # Example: solve a swapped pair in memory and relight it
//!
//! ```
//! use symlight_core::scene::{compose, render, SceneSpec};
//! use symlight_core::{eval, colour::LinearSpaces, relight, solve, Look, ResolvedManifest, Schedule};
//!
//! let (key, fill) = ([0.77, 0.11, 0.19], [0.07, 0.08, 0.23]);
//! let manifest = ResolvedManifest::parse(&serde_json::json!({
//!     "symlight": 1, "name": "doc", "colorspace": "ACEScg", "fixtures": ["key", "fill"],
//!     "frames": [{"image": "A.exr", "emit": {"key": key, "fill": fill}},
//!                {"image": "B.exr", "emit": {"key": fill, "fill": key}}]
//! }).to_string(), "doc.json".as_ref())?;
//!
//! // Ground truth by linearity: each fixture's image alone, composed under any colours.
//! let scene = render(&SceneSpec::two_fixtures(64, 40, 1));
//! let frames = [compose(&scene, &[key, fill], false, 1.0), compose(&scene, &[fill, key], false, 1.0)];
//!
//! let solved = solve(&manifest, &Schedule::compile(&manifest)?, &frames, None)?;
//! let mut look = Look::captured(&manifest);
//! look.set_colour(&manifest, "fill", [0.2, 0.45, 1.0])?;
//! let relit = relight(&solved, &look);
//!
//! let truth = compose(&scene, &[key, [0.2, 0.45, 1.0]], false, 1.0);
//! let stats = eval::compare(&relit, &truth, &LinearSpaces, "ACEScg", 1.0).unwrap();
//! assert!(stats.mean < 0.01);
//! # Ok::<(), symlight_core::Error>(())
//! ```
// Unsafe code is denied except where a module allows it: the cxx bridges (`colour::ocio`,
// `io::oiio`), the F16C conversions of the half-float relight (`relight_half`: two
// intrinsics and the one call that checks the CPU has them), the relight's register loop
// (`relight_avx`: AVX and F16C loads and stores, cached or non-temporal, after the CPU check),
// and the run-time AVX-512 and AVX2 builds (`lanes::widest!`: the calls after the checks).
#![deny(unsafe_code)]
#![warn(missing_docs)]

// Data.
mod error;
mod image;
mod lanes;
pub mod manifest;
mod noise;
mod numeric;
mod recycle;
mod rng;
mod schedule;
mod schema;
mod shrink;
mod solved;
mod spelling;
mod window;

// Edges: colour management, files, evaluation.
pub mod colour;
pub mod eval;
pub mod io;

// Kernels.
mod relight;
mod relight_avx;
mod relight_half;
mod solve;
mod unmix;

// Stages.
mod align;
pub mod calibrate;
mod clip;
mod denoise;
pub mod edit;
pub mod looks;
mod noise_estimate;
mod noise_measure;
mod separate;
mod tags;

// The pipeline.
pub mod pipeline;

// For the tests and the CLI.
#[cfg(feature = "bench")]
pub mod bench;
#[cfg(feature = "fuzz")]
pub mod fuzz;
#[cfg(any(test, feature = "scene"))]
pub mod scene;

pub use error::{Error, Result};
/// The half-float type the half kernels take (the `half` crate's, as the `exr` crate's is).
pub use half::f16;
pub use image::Image;
pub use manifest::{Capture, Manifest, ResolvedManifest};
pub use noise::NoiseModel;
pub use noise_estimate::estimate_noise;
pub use pipeline::{estimate, estimate_into, solve_capture, EstimateOptions, SolveOptions};
pub use relight::{
    fixture_index, relight, relight_into, relight_pixel, relight_planes, relight_span, working_space, Coefficients,
    Look,
};
pub use relight_half::{relight_half_planes, relight_half_span, OutputSample};
pub use rng::Rng;
pub use schedule::Schedule;
pub use separate::{separate, Separation};
pub use solve::{solve, solve_planes, solve_span, FixedSchedule};
pub use solved::Solved;
