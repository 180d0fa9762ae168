//! Preview PNGs of every look, at one exposure so looks compare, and of β.

use std::path::Path;

use symlight_core::colour::ColourSystem;
use symlight_core::looks::NamedLook;
use symlight_core::{io, relight, Image, Solved};
use symlight_usd::CAPTURED;

use crate::Result;

/// `<name>.png` (the captured look), `<name>.<look>.png` per other look, `<name>.beta.png`.
pub(crate) fn stage_previews(
    outputs: &mut io::Outputs,
    dir: &Path,
    name: &str,
    solved: &Solved,
    looks: &[NamedLook],
    system: &dyn ColourSystem,
) -> Result<()> {
    let space = &solved.manifest.colorspace;
    let mut exposure = None;
    for look in looks {
        let image = relight(solved, &look.look);
        let e = *exposure.get_or_insert_with(|| preview_exposure(&image));
        let file = if look.name == CAPTURED { format!("{name}.png") } else { format!("{name}.{}.png", look.name) };
        outputs.preview_png(&dir.join(file), image, e, system, space)?;
    }
    let beta =
        Image { width: solved.width(), height: solved.height(), channels: vec![solved.beta.channels[0].clone()] };
    outputs.png(&dir.join(format!("{name}.beta.png")), &beta)?;
    Ok(())
}

/// An exposure putting the 99th-percentile luminance at 0.9 (one for every preview of a capture,
/// so looks compare).
pub fn preview_exposure(image: &Image) -> f32 {
    let mut y: Vec<f32> = (0..image.pixel_count())
        .map(|p| 0.2126 * image.channels[0][p] + 0.7152 * image.channels[1][p] + 0.0722 * image.channels[2][p])
        .collect();
    if y.is_empty() {
        return 1.0;
    }
    let rank = (y.len() * 99 / 100).min(y.len() - 1);
    let p99 = *y.select_nth_unstable_by(rank, f32::total_cmp).1;
    if p99 > 0.0 {
        0.9 / p99
    } else {
        1.0
    }
}
