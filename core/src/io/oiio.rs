//! OpenImageIO through one small cxx bridge (`cpp/oiio_bridge.{h,cc}`): read any format OIIO
//! reads (EXR layers and parts, DPX, TIFF, PNG, JPEG, camera raw where built with LibRaw) as
//! float RGB. OIIO's errors arrive as `Err`, never as an exception crossing into Rust.

use std::path::Path;

use crate::{Error, Image, Result};

#[allow(unsafe_code)]
#[cxx::bridge(namespace = "symlight")]
mod ffi {
    /// One image as read: interleaved float RGB plus what the file says about itself.
    struct OiioImage {
        width: usize,
        height: usize,
        rgb: Vec<f32>,
        /// The file's sample type ("uint8", "uint16", "half", "float", ...).
        format: String,
        /// The file's `oiio:ColorSpace` metadata, if any.
        colorspace: String,
    }

    unsafe extern "C++" {
        include!("symlight-core/cpp/oiio_bridge.h");

        /// Refuses (before allocating) an image over `max_pixels` pixels, `max_channels`
        /// channels or `max_bytes` decoded float bytes.
        fn oiio_read_rgb(
            path: &str,
            layer: &str,
            max_pixels: usize,
            max_channels: usize,
            max_bytes: usize,
        ) -> Result<OiioImage>;
        /// One channel (by name, or a grey image's only one) in `rgb`, same limits.
        fn oiio_read_channel(
            path: &str,
            channel: &str,
            max_pixels: usize,
            max_channels: usize,
            max_bytes: usize,
        ) -> Result<OiioImage>;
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
    let read = ffi::oiio_read_rgb(text, layer, limits.max_pixels, limits.max_channels, limits.max_bytes)
        .map_err(|e| Error::image(path, format!("not a readable image: {e}")))?;
    let pixels = read.width * read.height;
    let mut channels: Vec<Vec<f32>> = (0..3).map(|_| Vec::with_capacity(pixels)).collect();
    for rgb in read.rgb.chunks_exact(3) {
        for (plane, v) in channels.iter_mut().zip(rgb) {
            plane.push(*v);
        }
    }
    Ok(Decoded {
        image: Image { width: read.width, height: read.height, channels },
        format: read.format,
        colorspace: read.colorspace,
    })
}

/// Read one channel of `path` (`channel` by name, any case, or a grey image's only channel) as
/// a one-plane image.
pub fn read_channel(path: &Path, channel: &str) -> Result<Image> {
    let text = path.to_str().ok_or_else(|| Error::image(path, "path is not UTF-8"))?;
    let limits = super::limits();
    let read = ffi::oiio_read_channel(text, channel, limits.max_pixels, limits.max_channels, limits.max_bytes)
        .map_err(|e| Error::image(path, format!("not a readable mask: {e}")))?;
    Ok(Image { width: read.width, height: read.height, channels: vec![read.rgb] })
}
