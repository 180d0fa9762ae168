//! The config's default display view as a texture the page samples: a log2 shaper, then a
//! `SIZE³` RGB lattice of what [`ColourSystem::display`] gives (the transform `relight
//! --preview` applies), trilinearly interpolated by the GPU.

use serde_json::json;
use symlight_core::colour::ColourSystem;
use symlight_core::Image;

/// Lattice points per axis.
pub const SIZE: usize = 129;
/// The shaper's range in stops: `s = (log2(x + 2^LO) − LO) / (HI − LO)`, so 0 maps to 0 and
/// 2^HI − 2^LO (16× diffuse white) to 1; brighter clips.
pub const LO: f64 = -12.0;
/// See [`LO`].
pub const HI: f64 = 4.0;

/// The linear value at shaper coordinate `s`.
pub fn unshape(s: f64) -> f64 {
    (LO + s * (HI - LO)).exp2() - LO.exp2()
}

/// The LUT body: a JSON header (`size`, `lo`, `hi`) then `SIZE³` RGB half floats, red fastest,
/// in the layers body's layout.
pub fn bake(system: &dyn ColourSystem, working: &str) -> anyhow::Result<Vec<u8>> {
    let n = SIZE;
    let mut lattice = Image::zeros(n * n, n, 3);
    for b in 0..n {
        for g in 0..n {
            for r in 0..n {
                let p = (b * n + g) * n + r;
                for (c, i) in [r, g, b].into_iter().enumerate() {
                    lattice.channels[c][p] = unshape(i as f64 / (n - 1) as f64) as f32;
                }
            }
        }
    }
    let display = system.display(&lattice, working)?;
    let mut interleaved = Vec::with_capacity(n * n * n * 3);
    for p in 0..n * n * n {
        for c in 0..3 {
            interleaved.push(display.channels[c.min(display.channels.len() - 1)][p].clamp(0.0, 1.0));
        }
    }
    let header = json!({ "size": n, "lo": LO, "hi": HI, "working": working, "view": system.describe() });
    Ok(crate::layers::encode(&header, &[&interleaved]))
}
