//! The sensor noise model: what the manifest records and the noise-aware stages take.

use serde::{Deserialize, Serialize};

/// A sensor noise model, in the units of the frames as stored: `var(I) = read² + shot · max(I, 0)`.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct NoiseModel {
    /// Read (signal-independent) noise standard deviation.
    pub read: f32,
    /// Shot-noise gain: variance per unit of signal.
    #[serde(default)]
    pub shot: f32,
}
