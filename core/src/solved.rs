//! A solved capture: the planes every later command (relight, edit, export) reads.

use crate::image::Image;
use crate::manifest::ResolvedManifest;

/// A solved capture: everything later commands (relight, edit, export) need.
#[derive(Debug, Clone, PartialEq)]
pub struct Solved {
    /// The capture's manifest (fixtures, schedule colours, colour space).
    pub manifest: ResolvedManifest,
    /// Per fixture (manifest order), its share β of the light at each pixel.
    pub beta: Image,
    /// The reflectance-and-shading image `S` (RGB): the frames with the light colours divided out.
    pub reflectance: Image,
    /// The ambient (dark) frame, if the capture had one, at exposure 1.
    pub ambient: Option<Image>,
    /// Per fixture `i`, channel `c` (plane `3i + c`): its own light, separated per channel and
    /// blended with the β model by the noise model (`crate::separate`); present when it adds to
    /// β and `S` (or was asked for). Relight uses it when present.
    pub lights: Option<Image>,
    /// Per pixel, the predicted standard deviation of β under the noise model (higher is less
    /// certain; 1 where unlit or unmeasured). Stored in the solved EXR's `confidence` channel
    /// ([`crate::io::BETA_SIGMA_CHANNEL`]).
    pub beta_sigma: Option<Image>,
    /// The working space relit files are written in and people's colours are given in, as the
    /// solve was asked for (`None`: whatever the reader's colour system calls scene_linear).
    /// The planes above are in the capture space, `manifest.colorspace`.
    pub working_space: Option<String>,
}

impl Solved {
    /// Image width in pixels.
    pub fn width(&self) -> usize {
        self.reflectance.width
    }

    /// Image height in pixels.
    pub fn height(&self) -> usize {
        self.reflectance.height
    }
}
