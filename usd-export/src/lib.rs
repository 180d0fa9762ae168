//! # symlight-usd
//!
//! A solved capture and its looks as a UsdLux light rig that a lighting department imports
//! (Houdini Solaris, Maya, Katana, Omniverse). It knows nothing of pixels: it is handed the
//! fixtures, their survey data and their colours per look, already in the rig's rendering space.
//!
//! The layer (usda, written with the pure-Rust `openusd` crate through its `sdf::Data` model,
//! not string templates):
//!
//! - default prim `/LightRig`: an Xform of `kind = "assembly"`; layer `upAxis = "Y"`,
//!   `metersPerUnit = 1`;
//! - one UsdLux light per fixture (RectLight, DiskLight, SphereLight, SphereLight + ShapingAPI
//!   for a spot, DistantLight), its transform and size from survey data, else at the origin with
//!   `symlight:placement = "unknown"`;
//! - every light applies `SymlightCaptureAPI` (the codeless schema in `schemas/usd/`): the solved
//!   EXR as a relative asset, the fixture's β channel, the reflectance layer, the colour space and
//!   the manifest;
//! - a `look` variant set on `/LightRig`: `captured` and one variant per look; colour
//!   (`inputs:color`, normalised so its largest component is 1), `inputs:intensity` and
//!   `inputs:exposure` are authored **only** inside the variants, since a local opinion on a
//!   light would override every variant (LIVRPS).
#![forbid(unsafe_code)]
#![warn(missing_docs)]

mod names;
mod rig;

pub use names::{sanitise, sanitise_all};
pub use rig::{rig_usda, write_rig, Light, LookColours, Rig, CAPTURED};

/// What can go wrong writing a rig.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum Error {
    /// The rig description is inconsistent.
    #[error("USD rig: {0}")]
    Invalid(String),
    /// The USD library refused something.
    #[error("USD rig: {0}")]
    Usd(String),
    /// Writing the file failed.
    #[error(transparent)]
    Write(#[from] symlight_core::Error),
}

/// This crate's result type.
pub type Result<T, E = Error> = std::result::Result<T, E>;
