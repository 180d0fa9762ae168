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
//! Data flows through small modules, each with one job:
//!
//! - [`manifest`]: the capture manifest (serde types, schema check, path safety);
//! - [`schedule`]: the manifest's colour schedule compiled once into per-channel matrices;
//! - [`solve`]: frames → β per fixture and the reflectance `S` (row-parallel, branch-light);
//! - [`denoise`]: the noise-aware estimate of `S` (a local Wiener filter across channels);
//! - [`separate`]: per-channel separation of each fixture's image, blended with the β model by
//!   the sensor noise model;
//! - [`relight`]: β and `S` → a frame under any new colours and gains;
//! - [`looks`]: named looks files shared by relight and the USD rig;
//! - [`io`]: EXR in and out (the `exr` crate), PNG previews, atomic writes;
//! - [`scene`]: the generator of test scenes that returns each fixture's image alone;
//! - [`eval`]: CIEDE2000 and error statistics;
//! - [`bench`](mod@bench): kernel timings against the memory-bandwidth floor.
//!
//! Pixels live in planar [`Image`] buffers; file formats stay at the edges.
//!
//! # Example: solve a swapped pair in memory and relight it
//!
//! ```
//! use symlight_core::manifest::Manifest;
//! use symlight_core::relight::{relight, Look};
//! use symlight_core::scene::{compose, render, SceneSpec};
//! use symlight_core::schedule::Schedule;
//! use symlight_core::{eval, colour::LinearSpaces, solve::solve};
//!
//! let (key, fill) = ([0.77, 0.11, 0.19], [0.07, 0.08, 0.23]);
//! let manifest = Manifest::parse(&serde_json::json!({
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
// Unsafe code is forbidden except in the cxx bridges (`colour::ocio`, `io::oiio`), which allow it.
#![cfg_attr(not(any(feature = "ocio", feature = "oiio")), forbid(unsafe_code))]
#![cfg_attr(any(feature = "ocio", feature = "oiio"), deny(unsafe_code))]
#![warn(missing_docs)]

pub mod align;
pub mod bench;
pub mod clip;
pub mod colour;
pub mod denoise;
pub mod edit;
mod error;
pub mod eval;
mod image;
pub mod io;
pub mod looks;
pub mod manifest;
pub mod relight;
pub mod scene;
pub mod schedule;
mod schema;
pub mod separate;
pub mod solve;

pub use error::{Error, Result};
pub use image::Image;
pub use solve::Solved;
