//! OpenImageIO through one small cxx bridge (`cpp/oiio_bridge.{h,cc}`): read any format OIIO
//! reads (EXR layers and parts, DPX, TIFF, PNG, JPEG, camera raw where built with LibRaw) as
//! float RGB. OIIO's errors arrive as `Err`, never as an exception crossing into Rust.

use std::path::Path;

use crate::{Error, Image, Result};

#[allow(unsafe_code)]
#[cxx::bridge(namespace = "symlight")]
mod ffi {
    unsafe extern "C++" {
        include!("symlight-core/cpp/oiio_bridge.h");

        /// An opened image and the channels picked from it: its size and tags first, then its
        /// pixels decoded once and copied into planes this side allocates (one copy, where a
        /// `push_back` per sample into a cxx `Vec` and a de-interleave here were two).
        type OiioFrame;

        /// The R, G, B of `layer` (or of the unnamed layer). Refuses (before allocating) an
        /// image over `max_pixels` pixels, `max_channels` channels or `max_bytes` decoded
        /// float bytes.
        fn oiio_open_rgb(
            path: &str,
            layer: &str,
            max_pixels: usize,
            max_channels: usize,
            max_bytes: usize,
        ) -> Result<UniquePtr<OiioFrame>>;
        /// One channel (by name, or a grey image's only one), same limits.
        fn oiio_open_channel(
            path: &str,
            channel: &str,
            max_pixels: usize,
            max_channels: usize,
            max_bytes: usize,
        ) -> Result<UniquePtr<OiioFrame>>;
        fn width(self: &OiioFrame) -> usize;
        fn height(self: &OiioFrame) -> usize;
        /// The file's sample type ("uint8", "uint16", "half", "float", ...).
        fn format(self: &OiioFrame) -> String;
        /// The file's `oiio:ColorSpace` metadata, if any.
        fn colorspace(self: &OiioFrame) -> String;
        /// Decode the picked channels (kept inside, as float).
        fn decode(self: Pin<&mut OiioFrame>) -> Result<()>;
        /// Picked channel `index` of the decoded pixels into `plane` (width × height).
        fn copy_plane(self: &OiioFrame, index: usize, plane: &mut [f32]) -> Result<()>;
        fn oiio_version() -> String;
    }
}

/// What a frame file held.
#[derive(Debug, Clone)]
pub struct Decoded {
    /// The pixels as float RGB (8- and 16-bit integers scaled to [0, 1]).
    pub image: Image,
    /// The file's sample type.
    pub format: String,
    /// The file's own colour-space metadata, if any.
    pub colorspace: String,
}

/// The OpenImageIO version this build links.
pub fn version() -> String {
    ffi::oiio_version()
}

/// Read `path` (the R, G, B of `layer`, or of the unnamed layer when `layer` is empty).
pub fn read_rgb(path: &Path, layer: &str) -> Result<Decoded> {
    let text = path.to_str().ok_or_else(|| Error::image(path, "path is not UTF-8"))?;
    let limits = super::limits();
    let frame = ffi::oiio_open_rgb(text, layer, limits.max_pixels, limits.max_channels, limits.max_bytes)
        .map_err(|e| Error::image(path, format!("not a readable image: {e}")))?;
    let (format, colorspace) = (frame.format(), frame.colorspace());
    let image = decode(path, frame, 3, "not a readable image")?;
    Ok(Decoded { image, format, colorspace })
}

/// Read one channel of `path` (`channel` by name, any case, or a grey image's only channel) as
/// a one-plane image.
pub fn read_channel(path: &Path, channel: &str) -> Result<Image> {
    let text = path.to_str().ok_or_else(|| Error::image(path, "path is not UTF-8"))?;
    let limits = super::limits();
    let frame = ffi::oiio_open_channel(text, channel, limits.max_pixels, limits.max_channels, limits.max_bytes)
        .map_err(|e| Error::image(path, format!("not a readable mask: {e}")))?;
    decode(path, frame, 1, "not a readable mask")
}

/// Decode `frame`'s `planes` picked channels into an image.
fn decode(path: &Path, mut frame: cxx::UniquePtr<ffi::OiioFrame>, planes: usize, what: &str) -> Result<Image> {
    let (width, height) = (frame.width(), frame.height());
    let fail = |e: cxx::Exception| Error::image(path, format!("{what}: {e}"));
    frame.pin_mut().decode().map_err(fail)?;
    let channels = (0..planes)
        .map(|k| {
            let mut plane = vec![0.0f32; width * height];
            frame.copy_plane(k, &mut plane).map(|()| plane).map_err(fail)
        })
        .collect::<Result<_>>()?;
    Ok(Image { width, height, channels })
}
