//! # symlight-preview
//!
//! The on-set preview: `symlight preview PATH` serves a page from the binary itself that relights
//! a solved capture in the browser. The page uploads β, `S`, the ambient and any separated
//! lights once as half-float textures and relights in a WebGL2 fragment shader — the arithmetic
//! of `symlight relight`, in the capture space — then goes through the config's display view,
//! baked here into a 3D LUT. Looks saved on the page go into the capture's looks file and its
//! USD rig; brush edits run the core's gradient-domain edit on the server.
//!
//! - [`catalog`]: what PATH holds (an ingest folder, an ingest root, a solved EXR), each capture
//!   reloaded when its file changes;
//! - [`layers`]: the planes, the colour matrices and presets the page needs, as one binary body;
//! - [`lut`]: the display view as a shaper + 3D LUT;
//! - [`looks_store`]: saving a look (looks file and rig, merged by name, atomically);
//! - [`server`]: the HTTP API and the page (axum), the token check and body limits.
#![forbid(unsafe_code)]
#![warn(missing_docs)]

pub mod catalog;
pub mod layers;
pub mod looks_store;
pub mod lut;
pub mod server;

pub use server::{serve, Options};
