//! How large an image a reader accepts: checked from the file's header, before a single pixel
//! is allocated, so a forged or corrupt header (a 100000×100000 data window, 65535 channels) is
//! an error naming the file and the declared size, never an abort on a huge allocation.
//!
//! The defaults fit 8K multi-layer captures (8192×8192 pixels, the largest solved files'
//! channel counts); `symlight --max-pixels N` raises or lowers the pixel limit for a run.

use std::path::Path;
use std::sync::atomic::{AtomicUsize, Ordering};

use crate::error::{Error, Result};

/// The limits every image reader enforces.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Limits {
    /// Pixels in one image (samples per plane): width × height.
    pub max_pixels: usize,
    /// Channels in one image or part.
    pub max_channels: usize,
    /// Bytes the decoded samples may take (as 32-bit floats, every channel read).
    pub max_bytes: usize,
}

impl Limits {
    /// 8192×8192 pixels, 512 channels, 16 GiB decoded.
    pub const DEFAULT: Limits = Limits { max_pixels: 8192 * 8192, max_channels: 512, max_bytes: 16 << 30 };

    /// Refuse an image of `width`×`height` with `channels` channels (the ones that would be
    /// decoded) that exceeds these limits, naming `path` and the declared size.
    pub fn check(&self, path: &Path, width: usize, height: usize, channels: usize) -> Result<()> {
        let refuse = |what: String| Err(Error::image(path, what));
        let Some(pixels) = width.checked_mul(height) else {
            return refuse(format!("declares {width}×{height} pixels, which no machine can hold"));
        };
        if pixels > self.max_pixels {
            return refuse(format!(
                "declares {width}×{height} = {pixels} pixels, more than the limit of {} (raise it with --max-pixels)",
                self.max_pixels
            ));
        }
        if channels > self.max_channels {
            return refuse(format!("declares {channels} channels, more than the limit of {}", self.max_channels));
        }
        let bytes = pixels.saturating_mul(channels).saturating_mul(4);
        if bytes > self.max_bytes {
            return refuse(format!(
                "declares {width}×{height} × {channels} channels = {} MiB decoded, more than the limit of {} MiB",
                bytes >> 20,
                self.max_bytes >> 20
            ));
        }
        Ok(())
    }
}

impl Default for Limits {
    fn default() -> Self {
        Limits::DEFAULT
    }
}

static MAX_PIXELS: AtomicUsize = AtomicUsize::new(Limits::DEFAULT.max_pixels);

/// The limits in force in this process.
pub fn limits() -> Limits {
    Limits { max_pixels: MAX_PIXELS.load(Ordering::Relaxed), ..Limits::DEFAULT }
}

/// Set the pixel limit for every reader in this process (`--max-pixels`).
pub fn set_max_pixels(max_pixels: usize) {
    MAX_PIXELS.store(max_pixels, Ordering::Relaxed);
}

/// Check an EXR's headers against [`limits`] before its pixels are read: every part's data
/// window and channel count (`channels_read`: how many channels the caller decodes, or `None`
/// for all of them).
pub(crate) fn check_exr_header(path: &Path, channels_read: Option<usize>) -> Result<()> {
    let meta = super::guarded(path, || exr::meta::MetaData::read_from_file(path, false))?;
    let limits = limits();
    for header in meta.headers.iter() {
        let channels = header.channels.list.len();
        limits.check(path, header.layer_size.width(), header.layer_size.height(), channels_read.unwrap_or(channels))?;
        if channels > limits.max_channels {
            limits.check(path, 1, 1, channels)?;
        }
    }
    // Every chunk has an 8-byte entry in the offset tables: a file shorter than those cannot hold
    // the image it declares (a truncated or forged file), and is refused before the decoder
    // allocates for that image.
    let chunks: usize = meta.headers.iter().map(|h| h.chunk_count).sum();
    let length = std::fs::metadata(path).map_err(|e| Error::io(path, e))?.len();
    if (chunks as u64).saturating_mul(8) > length {
        return Err(Error::image(
            path,
            format!("declares {chunks} blocks of pixels but is only {length} bytes long (truncated or corrupt)"),
        ));
    }
    Ok(())
}
