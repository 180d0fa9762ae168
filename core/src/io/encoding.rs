//! How a file's samples are encoded: their type (half or float) and the EXR compression.

use exr::prelude as x;

/// The sample type of an EXR's channels.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum PixelType {
    /// 16-bit half float: what Nuke and the OpenEXR tools write by default.
    Half,
    /// 32-bit float.
    #[default]
    Float,
}

impl PixelType {
    /// The name OpenEXR tools print (`half`, `float`).
    pub fn name(self) -> &'static str {
        match self {
            PixelType::Half => "half",
            PixelType::Float => "float",
        }
    }

    /// Bytes per sample.
    pub fn bytes(self) -> usize {
        match self {
            PixelType::Half => 2,
            PixelType::Float => 4,
        }
    }
}

/// An EXR compression: the lossless ones the `exr` crate writes, by OpenEXR's names.
///
/// The default, [`Compression::Piz`], was chosen by measurement on a 1080p solved capture (docs/
/// benchmarks.md: its size and write time against the others): ZIP's deflate in the `exr` crate
/// (miniz_oxide) cost a third of a whole ingest's CPU time.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Compression {
    /// No compression.
    None,
    /// Run-length encoding.
    Rle,
    /// Deflate, one scanline per block.
    Zips,
    /// Deflate, 16 scanlines per block.
    Zip,
    /// Wavelet and Huffman, 32 scanlines per block (OpenEXR's choice for grainy images).
    #[default]
    Piz,
}

impl Compression {
    /// Every compression this crate writes.
    pub const ALL: [Compression; 5] =
        [Compression::None, Compression::Rle, Compression::Zips, Compression::Zip, Compression::Piz];

    /// OpenEXR's (and OpenImageIO's) name.
    pub fn name(self) -> &'static str {
        match self {
            Compression::None => "none",
            Compression::Rle => "rle",
            Compression::Zips => "zips",
            Compression::Zip => "zip",
            Compression::Piz => "piz",
        }
    }

    /// The compression an [`super::ExrHeader`] names (`None` for one this crate does not write,
    /// such as DWAA).
    pub fn from_header(name: &str) -> Option<Compression> {
        Compression::ALL.into_iter().find(|c| format!("{:?}", c.exr()) == name)
    }

    pub(crate) fn exr(self) -> x::Compression {
        match self {
            Compression::None => x::Compression::Uncompressed,
            Compression::Rle => x::Compression::RLE,
            Compression::Zips => x::Compression::ZIP1,
            Compression::Zip => x::Compression::ZIP16,
            Compression::Piz => x::Compression::PIZ,
        }
    }
}

/// How a solved capture is written.
///
/// Float by default: stored in half, the reflectance and the separated lights round by up to
/// 2⁻¹² of their value, which cost up to 0.014 mean ΔE00 on the path-traced corpus (frame 0
/// relit with its own colours: 0.0101 at the 99.9th percentile), beyond what the fidelity
/// criteria allow (≤ 0.01); `PixelType::Half` is the VFX norm at under 40% of the size, for
/// files that feed a comp rather than further solves (docs/benchmarks.md).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct SolvedFile {
    /// Every channel's sample type (values a half cannot hold are refused, not clipped).
    pub pixel: PixelType,
    /// The compression.
    pub compression: Compression,
}

/// The largest finite half float.
pub(crate) const HALF_MAX: f32 = 65504.0;
