//! Files in and out: EXR frames and solved captures through the `exr` crate, PNG previews.
//!
//! Every write goes to a temporary file in the destination folder, is synced, and is renamed
//! into place only when complete: a failed or interrupted command leaves no partial output.
//!
//! PIZ blocks are compressed by our own coder (`io::piz`: the `exr` crate's was the largest single
//! cost of an ingest); the file around them, and every other compression, is the `exr` crate's.
//!
//! The solved EXR (one scanline part, PIZ unless asked otherwise) holds `beta.<fixture>` per
//! fixture, `reflectance.R/G/B`, `ambient.R/G/B` when the capture had a dark frame, float unless
//! asked for half ([`SolvedFile`]), and header
//! attributes `symlight:manifest` (the capture manifest as JSON), `symlight:colorspace` and
//! `symlight:version`, plus standard `chromaticities`.

use std::fs::File;
use std::io::{BufWriter, Write};
use std::panic::{catch_unwind, AssertUnwindSafe};
use std::path::{Path, PathBuf};

use exr::block::writer::ChunksWriter;
use exr::prelude::{self as x, ReadChannels, ReadLayers, ReadSpecificChannel};
use half::slice::HalfFloatSliceExt;
use rayon::prelude::*;

mod encoding;
mod huffman;
mod limits;
#[cfg(feature = "oiio")]
pub mod oiio;
mod piz;

pub use encoding::{Compression, PixelType, SolvedFile};
pub use limits::{limits, set_max_pixels, Limits};

use crate::colour::{Chromaticities, ColourSystem, LinearSpace};
use crate::error::{Error, Result};
use crate::image::Image;
use crate::manifest::{Capture, ResolvedManifest};
use crate::solved::Solved;

/// The solved file's channel holding β's standard deviation under the noise model (higher is
/// less certain; 1 where nothing was measured). Named `confidence` in files since the first
/// release; [`Solved::beta_sigma`] in code says what it holds.
pub const BETA_SIGMA_CHANNEL: &str = "confidence";

/// Header attribute holding the capture manifest (JSON) in a solved EXR.
pub const MANIFEST_ATTRIBUTE: &str = "symlight:manifest";
/// Header attribute naming the colour space of the pixels.
pub const COLORSPACE_ATTRIBUTE: &str = "symlight:colorspace";
/// Header attribute with the solved-file layout version.
pub const VERSION_ATTRIBUTE: &str = "symlight:version";
/// Header attribute naming the (data) colour space of the β channels.
pub const BETA_COLORSPACE_ATTRIBUTE: &str = "symlight:betaColorspace";
/// The space `reflectance`, `ambient` and `light.*` are in: the one the fixture colours were
/// measured in, where the physics is per channel (also `symlight:colorspace`, for older readers).
pub const CAPTURE_COLORSPACE_ATTRIBUTE: &str = "symlight:captureColorspace";
/// The working space the solve was asked for: what `relight` writes in and reads colours in
/// unless told otherwise.
pub const WORKING_COLORSPACE_ATTRIBUTE: &str = "symlight:workingColorspace";
/// Layout version of the solved EXR this build writes.
pub const SOLVED_VERSION: &str = "1";

const RGB: [&str; 3] = ["R", "G", "B"];

/// The β channel of a fixture in a solved EXR.
pub fn beta_channel(fixture: &str) -> String {
    format!("beta.{fixture}")
}

/// Run an EXR decode, turning a panic inside the decoder into an error about `path`.
fn guarded<T>(path: &Path, decode: impl FnOnce() -> std::result::Result<T, x::Error>) -> Result<T> {
    match catch_unwind(AssertUnwindSafe(decode)) {
        Ok(Ok(value)) => Ok(value),
        Ok(Err(x::Error::Io(e))) if e.kind() == std::io::ErrorKind::NotFound => {
            Err(Error::image(path, "file not found"))
        }
        Ok(Err(e)) => Err(Error::image(path, format!("not a readable EXR: {e}"))),
        Err(_) => Err(Error::image(path, "not a readable EXR: the decoder failed on this file")),
    }
}

/// Read the R, G and B channels of an EXR (half, float or uint; alpha and other channels ignored).
pub fn read_rgb(path: &Path) -> Result<Image> {
    read_exr_layer(path, None)
}

/// Read `layer.R/G/B` of an EXR (the unnamed layer's `R/G/B` when `layer` is `None`).
pub fn read_exr_layer(path: &Path, layer: Option<&str>) -> Result<Image> {
    if !path.exists() {
        return Err(Error::image(path, "file not found"));
    }
    limits::check_exr_header(path, Some(3))?;
    let name = |c: &str| layer.map_or_else(|| c.to_string(), |l| format!("{l}.{c}"));
    let (r, g, b) = (name("R"), name("G"), name("B"));
    let image = guarded(path, || {
        x::read()
            .no_deep_data()
            .largest_resolution_level()
            .specific_channels()
            .required(r.as_str())
            .required(g.as_str())
            .required(b.as_str())
            .collect_pixels(
                |size: x::Vec2<usize>, _| Image::zeros(size.width(), size.height(), 3),
                |image: &mut Image, at: x::Vec2<usize>, (r, g, b): (f32, f32, f32)| {
                    let i = at.y() * image.width + at.x();
                    image.channels[0][i] = r;
                    image.channels[1][i] = g;
                    image.channels[2][i] = b;
                },
            )
            .first_valid_layer()
            .all_attributes()
            .from_file(path)
    })?;
    Ok(image.layer_data.channel_data.pixels)
}

/// A frame as read: float RGB and the file's sample type.
#[derive(Debug, Clone)]
pub struct Frame {
    /// The pixels (integer formats scaled to [0, 1]).
    pub image: Image,
    /// The file's sample type ("uint8", "uint16", "half", "float").
    pub format: String,
}

/// Read one frame: through OpenImageIO when built with `oiio` (any format it reads), else EXR
/// through the `exr` crate.
pub fn read_frame(path: &Path, layer: Option<&str>) -> Result<Frame> {
    if !path.exists() {
        return Err(Error::image(path, "file not found"));
    }
    #[cfg(feature = "oiio")]
    {
        // OpenImageIO allocates for every declared channel as it opens a file: check an EXR's
        // header first.
        if is_exr(path) {
            limits::check_exr_header(path, Some(3))?;
        }
        let decoded = oiio::read_rgb(path, layer.unwrap_or(""))?;
        Ok(Frame { image: decoded.image, format: decoded.format })
    }
    #[cfg(not(feature = "oiio"))]
    {
        if !is_exr(path) {
            return Err(Error::image(
                path,
                "only EXR frames can be read in a build without OpenImageIO (feature oiio)",
            ));
        }
        Ok(Frame { image: read_exr_layer(path, layer)?, format: "float".into() })
    }
}

/// One channel of an image, as a one-plane image: a mask. `channel` (R, G or B) by name, or a
/// grey image's only channel (a one-channel PNG or EXR, as paint programs and Nuke write masks).
pub fn read_mask(path: &Path, channel: &str) -> Result<Image> {
    if !path.exists() {
        return Err(Error::image(path, "file not found"));
    }
    #[cfg(feature = "oiio")]
    {
        if is_exr(path) {
            limits::check_exr_header(path, None)?;
        }
        oiio::read_channel(path, channel)
    }
    #[cfg(not(feature = "oiio"))]
    {
        let mut rgb = read_frame(path, None)?.image;
        let c = ["R", "G", "B"].iter().position(|n| n.eq_ignore_ascii_case(channel)).unwrap_or(0);
        Ok(Image { width: rgb.width, height: rgb.height, channels: vec![rgb.channels.swap_remove(c)] })
    }
}

/// Whether a file is named as an EXR.
fn is_exr(path: &Path) -> bool {
    path.extension().and_then(|e| e.to_str()).is_some_and(|e| e.eq_ignore_ascii_case("exr"))
}

/// A capture's frames read from disk, with the files they came from.
#[derive(Debug)]
pub struct CaptureFrames {
    /// The frames in schedule order.
    pub images: Vec<Image>,
    /// The ambient frame, if any.
    pub ambient: Option<Image>,
    /// The file of each image: frames first, then the ambient frame.
    pub paths: Vec<PathBuf>,
    /// The sample type of each file, in the order of `paths`.
    pub formats: Vec<String>,
}

/// Read every frame of a capture and check they all have frame 0's size.
pub fn read_capture_frames(capture: &Capture) -> Result<CaptureFrames> {
    let mut paths: Vec<PathBuf> =
        (0..capture.manifest.frames.len()).map(|k| capture.frame_path(k)).collect::<Result<_>>()?;
    let ambient_path = capture.ambient_path()?;
    paths.extend(ambient_path.clone());
    // Read concurrently (each decoder also parallelises its blocks); errors as the first
    // failing file in schedule order.
    let frames: Vec<Result<Frame>> = paths
        .par_iter()
        .enumerate()
        .map(|(k, path)| read_frame(path, capture.manifest.frames.get(k).and_then(|f| f.layer.as_deref())))
        .collect();
    let mut images: Vec<Image> = Vec::with_capacity(paths.len());
    let mut formats = Vec::with_capacity(paths.len());
    for (path, frame) in paths.iter().zip(frames) {
        let Frame { image, format } = frame?;
        formats.push(format);
        if let Some(first) = images.first() {
            if (image.width, image.height) != (first.width, first.height) {
                return Err(Error::Invalid(format!(
                    "{} is {}x{} but {} is {}x{} (frames of one capture must match)",
                    path.display(),
                    image.width,
                    image.height,
                    paths[0].display(),
                    first.width,
                    first.height
                )));
            }
        }
        images.push(image);
    }
    let ambient = if ambient_path.is_some() { images.pop() } else { None };
    Ok(CaptureFrames { images, ambient, paths, formats })
}

/// Write `path` atomically: `write` fills a temporary file beside it, which is synced and
/// renamed over `path` only if `write` succeeds.
pub fn write_atomically(path: &Path, write: impl FnOnce(&mut BufWriter<File>) -> Result<()>) -> Result<()> {
    let temp = write_temp(path, write)?;
    temp.persist(path).map_err(|e| Error::io(path, e.error))?;
    Ok(())
}

/// `write` into a synced temporary file beside `path` (removed again if dropped).
fn write_temp(path: &Path, write: impl FnOnce(&mut BufWriter<File>) -> Result<()>) -> Result<tempfile::TempPath> {
    let dir = match path.parent() {
        Some(p) if !p.as_os_str().is_empty() => p,
        _ => Path::new("."),
    };
    let mut builder = tempfile::Builder::new();
    // Outputs get the usual permissions (0666 less the umask), not a private temp file's 0600.
    #[cfg(unix)]
    builder.permissions(std::os::unix::fs::PermissionsExt::from_mode(0o666));
    let temp = builder
        .prefix(&format!(".{}.", path.file_name().and_then(|n| n.to_str()).unwrap_or("out")))
        .suffix(".tmp")
        .tempfile_in(dir)
        .map_err(|e| Error::io(dir, e))?;
    let (file, temp_path) = temp.into_parts();
    let mut writer = BufWriter::new(file);
    write(&mut writer)?;
    let file = writer.into_inner().map_err(|e| Error::io(path, e.into_error()))?;
    file.sync_all().map_err(|e| Error::io(path, e))?;
    Ok(temp_path)
}

/// Where a writer puts a finished file: at once ([`write_atomically`]), or staged with others in
/// [`Outputs`].
trait Sink {
    fn put(&mut self, path: &Path, write: &mut dyn FnMut(&mut BufWriter<File>) -> Result<()>) -> Result<()>;
}

/// Each file renamed into place as soon as it is written.
struct Immediate;

impl Sink for Immediate {
    fn put(&mut self, path: &Path, write: &mut dyn FnMut(&mut BufWriter<File>) -> Result<()>) -> Result<()> {
        write_atomically(path, write)
    }
}

/// Several output files, all or nothing: each is written to a temporary file beside its
/// destination, and [`Outputs::commit`] renames them into place only once every one has been
/// written. Dropped uncommitted (a later output failed), it removes them: the previous outputs
/// stay byte-identical, and no new one appears.
#[derive(Default)]
pub struct Outputs {
    staged: Vec<(tempfile::TempPath, PathBuf)>,
}

impl Sink for Outputs {
    fn put(&mut self, path: &Path, write: &mut dyn FnMut(&mut BufWriter<File>) -> Result<()>) -> Result<()> {
        let temp = write_temp(path, write)?;
        self.staged.push((temp, path.to_path_buf()));
        Ok(())
    }
}

impl Outputs {
    /// No outputs yet.
    pub fn new() -> Self {
        Outputs::default()
    }

    /// Stage an RGB EXR (see [`write_rgb`]).
    pub fn rgb(&mut self, path: &Path, image: &Image, tag: &Tag) -> Result<()> {
        rgb_into(self, path, image, tag)
    }

    /// Stage a relit EXR: RGB (and an opaque alpha) in `file.pixel`, tagged, with `file`'s
    /// attributes.
    pub fn relit(&mut self, path: &Path, image: &Image, tag: &Tag, file: &RelitFile) -> Result<()> {
        relit_into(self, path, image, tag, file)
    }

    /// Stage a solved EXR (see [`write_solved`]).
    pub fn solved(
        &mut self,
        path: &Path,
        solved: &Solved,
        tag: &Tag,
        beta_space: &str,
        file: &SolvedFile,
    ) -> Result<()> {
        solved_into(self, path, solved, tag, beta_space, file)
    }

    /// Stage a preview PNG (see [`write_preview_png`]), exposing `image` in place (no copy: at
    /// 8K a relit image is 0.4 GB).
    pub fn preview_png(
        &mut self,
        path: &Path,
        image: Image,
        exposure: f32,
        system: &dyn ColourSystem,
        space: &str,
    ) -> Result<()> {
        preview_png_into(self, path, image, exposure, system, space)
    }

    /// Stage a PNG of display values (see [`write_png`]).
    pub fn png(&mut self, path: &Path, display: &Image) -> Result<()> {
        png_into(self, path, display)
    }

    /// Stage a file of `bytes`.
    pub fn bytes(&mut self, path: &Path, bytes: &[u8]) -> Result<()> {
        self.put(path, &mut |f| f.write_all(bytes).map_err(|e| Error::io(path, e)))
    }

    /// Stage `other`'s files after these (outputs staged in parallel, committed together).
    pub fn extend(&mut self, other: Outputs) {
        self.staged.extend(other.staged);
    }

    /// Rename every staged file into place, in the order they were staged.
    pub fn commit(self) -> Result<()> {
        for (temp, path) in self.staged {
            temp.persist(&path).map_err(|e| Error::io(&path, e.error))?;
        }
        Ok(())
    }
}

/// Write `bytes` to `path` atomically (see [`write_atomically`]).
pub fn write_bytes(path: &Path, bytes: &[u8]) -> Result<()> {
    write_atomically(path, |f| f.write_all(bytes).map_err(|e| Error::io(path, e)))
}

/// Write `text` to `path` atomically (see [`write_atomically`]).
pub fn write_text(path: &Path, text: &str) -> Result<()> {
    write_bytes(path, text.as_bytes())
}

fn text(s: &str) -> x::Text {
    // EXR text is 8-bit; JSON escapes keep any UTF-8 input representable.
    let ascii: String = s
        .chars()
        .flat_map(|c| {
            if c.is_ascii() {
                vec![c.to_string()]
            } else {
                let mut units = [0u16; 2];
                c.encode_utf16(&mut units).iter().map(|u| format!("\\u{u:04x}")).collect()
            }
        })
        .collect();
    x::Text::from(ascii.as_str())
}

/// How an output file is tagged: its colour space name and, where known, its chromaticities.
#[derive(Debug, Clone, PartialEq)]
pub struct Tag {
    /// The colour space (canonical name in the active colour system).
    pub colorspace: String,
    /// Primaries and white, for the standard EXR `chromaticities` attribute.
    pub chromaticities: Option<Chromaticities>,
}

impl Tag {
    /// The tag of `space`: exact chromaticities for the spaces the core knows, else derived from
    /// the colour system's RGB→XYZ matrix (D65-adapted), else none.
    pub fn for_space(system: &dyn ColourSystem, space: &str) -> Tag {
        let chromaticities = LinearSpace::from_name(space).map(LinearSpace::chromaticities).or_else(|| {
            let m = system.rgb_to_xyz(space).ok()?;
            let xy = |v: [f64; 3]| {
                let sum = v[0] + v[1] + v[2];
                [v[0] / sum, v[1] / sum]
            };
            let column = |c: usize| [m[0][c], m[1][c], m[2][c]];
            let white = [0, 1, 2].map(|r| m[r][0] + m[r][1] + m[r][2]);
            Some(Chromaticities { red: xy(column(0)), green: xy(column(1)), blue: xy(column(2)), white: xy(white) })
        });
        Tag { colorspace: space.to_string(), chromaticities }
    }

    /// A tag for one of the core's linear spaces.
    pub fn linear(space: LinearSpace) -> Tag {
        Tag { colorspace: space.name().to_string(), chromaticities: Some(space.chromaticities()) }
    }
}

fn exr_chromaticities(c: &Chromaticities) -> x::attribute::Chromaticities {
    let v = |p: [f64; 2]| x::Vec2(p[0] as f32, p[1] as f32);
    x::attribute::Chromaticities { red: v(c.red), green: v(c.green), blue: v(c.blue), white: v(c.white) }
}

/// Image planes to write: each channel's name, samples and sample type in the file, and the
/// file's compression.
struct Planes<'a> {
    width: usize,
    height: usize,
    channels: Vec<(String, &'a [f32], PixelType)>,
    compression: Compression,
}

impl<'a> Planes<'a> {
    /// Every channel of one sample type.
    fn uniform(image: &Image, channels: Vec<(String, &'a [f32])>, pixel: PixelType, compression: Compression) -> Self {
        let channels = channels.into_iter().map(|(name, plane)| (name, plane, pixel)).collect();
        Planes { width: image.width, height: image.height, channels, compression }
    }
}

fn write_channels(
    sink: &mut dyn Sink,
    path: &Path,
    planes: Planes,
    tag: &Tag,
    attributes: &[(&str, String)],
) -> Result<()> {
    let Planes { width, height, channels, compression } = planes;
    refuse_non_finite(path, width, &channels)?;
    refuse_beyond_half(path, &channels)?;
    // EXR lists channels by name; each block is cut from the planes as it is compressed, so
    // no image-sized copy of them is made (at 8K that copy was 2 GB).
    let mut channels = channels;
    channels.sort_by(|a, b| a.0.cmp(&b.0));
    let mut layer_attributes = x::LayerAttributes::default();
    for (name, value) in attributes {
        layer_attributes.other.insert(text(name), x::AttributeValue::Text(text(value)));
    }
    let mut image_attributes = x::ImageAttributes::with_size((width, height));
    image_attributes.chromaticities = tag.chromaticities.as_ref().map(exr_chromaticities);
    let header = scan_line_header(&channels, width, height, compression)
        .with_attributes(layer_attributes)
        .with_shared_attributes(image_attributes);
    sink.put(path, &mut |out| {
        let headers: exr::meta::Headers = x::SmallVec::from_elem(header.clone(), 1);
        exr::block::write(&mut *out, headers, true, |meta, writer| {
            if compression == Compression::Piz {
                return piz::write_blocks(&meta, writer, &channels, width);
            }
            let blocks = meta.collect_ordered_block_data(|block| block_bytes(&channels, width, block));
            writer.on_progress(|_| ()).compress_all_blocks_parallel(&meta, blocks)
        })
        .map_err(|e| Error::image(path, format!("could not write EXR: {e}")))?;
        out.flush().map_err(|e| Error::io(path, e))
    })
}

/// The header of a one-part scan-line file of `channels` (sorted by name), without attributes.
fn scan_line_header(
    channels: &[(String, &[f32], PixelType)],
    width: usize,
    height: usize,
    compression: Compression,
) -> exr::meta::header::Header {
    let descriptions = channels.iter().map(|(name, _, pixel)| {
        let name = text(name);
        let sample = match pixel {
            PixelType::Float => x::SampleType::F32,
            PixelType::Half => x::SampleType::F16,
        };
        let linear = x::ChannelDescription::guess_quantization_linearity(&name);
        x::ChannelDescription::new(name, sample, linear)
    });
    exr::meta::header::Header::new(x::Text::default(), (width, height), descriptions.collect()).with_encoding(
        compression.exr(),
        exr::meta::BlockDescription::ScanLines,
        x::LineOrder::Increasing,
    )
}

/// The uncompressed bytes of a block of scan lines: per line, each channel's samples of it
/// (in the header's order), native-endian, converted to half where the channel is half.
fn block_bytes(channels: &[(String, &[f32], PixelType)], width: usize, block: exr::block::BlockIndex) -> Vec<u8> {
    let (top, lines) = (block.pixel_position.y(), block.pixel_size.height());
    let bytes_per_pixel: usize = channels.iter().map(|(_, _, pixel)| pixel.bytes()).sum();
    let mut bytes = Vec::with_capacity(lines * width * bytes_per_pixel);
    let mut halves = vec![half::f16::ZERO; width];
    for y in top..top + lines {
        for (_, plane, pixel) in channels {
            let row = &plane[y * width..][..width];
            match pixel {
                PixelType::Float => bytes.extend(row.iter().flat_map(|v| v.to_ne_bytes())),
                PixelType::Half => {
                    halves.convert_from_f32_slice(row);
                    bytes.extend(halves.iter().flat_map(|v| v.to_ne_bytes()));
                }
            }
        }
    }
    bytes
}

/// No file is written with a NaN or infinite sample: its inputs were out of range (colours near
/// the float maximum, a gain of 1e308), and a compositor would find the hole much later.
fn refuse_non_finite(path: &Path, width: usize, channels: &[(String, &[f32], PixelType)]) -> Result<()> {
    for (name, plane, _) in channels {
        if let Some(p) = plane.iter().position(|v| !v.is_finite()) {
            let count = plane.iter().filter(|v| !v.is_finite()).count();
            return Err(Error::image(
                path,
                format!(
                    "not written: channel {name} would hold {count} NaN or infinite samples (first at pixel {},{}); the inputs are out of range",
                    p % width.max(1),
                    p / width.max(1)
                ),
            ));
        }
    }
    Ok(())
}

/// A half-float channel cannot hold what float computed: refused rather than written as infinity.
fn refuse_beyond_half(path: &Path, channels: &[(String, &[f32], PixelType)]) -> Result<()> {
    for (name, plane, _) in channels.iter().filter(|(_, _, pixel)| *pixel == PixelType::Half) {
        if let Some(v) = plane.iter().find(|v| v.abs() > encoding::HALF_MAX) {
            return Err(Error::image(
                path,
                format!(
                    "not written: channel {name} holds {v:e}, beyond the half-float range (±{}); write it as float",
                    encoding::HALF_MAX
                ),
            ));
        }
    }
    Ok(())
}

/// Write an RGB float EXR tagged with its colour space.
pub fn write_rgb(path: &Path, image: &Image, tag: &Tag) -> Result<()> {
    rgb_into(&mut Immediate, path, image, tag)
}

fn rgb_into(sink: &mut dyn Sink, path: &Path, image: &Image, tag: &Tag) -> Result<()> {
    let channels = RGB.iter().zip(&image.channels).map(|(n, p)| (n.to_string(), p.as_slice())).collect();
    let attributes = [(COLORSPACE_ATTRIBUTE, tag.colorspace.clone())];
    let planes = Planes::uniform(image, channels, PixelType::Float, Compression::default());
    write_channels(sink, path, planes, tag, &attributes)
}

/// How a relit image is written: its sample type, an opaque alpha or not, and the header
/// attributes recording how it was made (look, colours, gains).
#[derive(Debug, Clone, Default)]
pub struct RelitFile {
    /// The sample type of every channel.
    pub pixel: PixelType,
    /// Add an `A` channel of 1 (the relit image covers the frame).
    pub alpha: bool,
    /// Extra `symlight:*` string attributes, name and value.
    pub attributes: Vec<(String, String)>,
    /// The compression.
    pub compression: Compression,
}

fn relit_into(sink: &mut dyn Sink, path: &Path, image: &Image, tag: &Tag, file: &RelitFile) -> Result<()> {
    let opaque = if file.alpha { vec![1.0f32; image.pixel_count()] } else { Vec::new() };
    let mut channels: Vec<(String, &[f32])> =
        RGB.iter().zip(&image.channels).map(|(n, p)| (n.to_string(), p.as_slice())).collect();
    if file.alpha {
        channels.push(("A".into(), &opaque));
    }
    let mut attributes = vec![(COLORSPACE_ATTRIBUTE, tag.colorspace.clone())];
    attributes.extend(file.attributes.iter().map(|(k, v)| (k.as_str(), v.clone())));
    let planes = Planes::uniform(image, channels, file.pixel, file.compression);
    write_channels(sink, path, planes, tag, &attributes)
}

/// Write a solved capture (layout in the module docs); `tag` is the working space
/// (`solved.manifest.colorspace`), `beta_space` the data space β is tagged with.
pub fn write_solved(path: &Path, solved: &Solved, tag: &Tag, beta_space: &str, file: &SolvedFile) -> Result<()> {
    solved_into(&mut Immediate, path, solved, tag, beta_space, file)
}

fn solved_into(
    sink: &mut dyn Sink,
    path: &Path,
    solved: &Solved,
    tag: &Tag,
    beta_space: &str,
    file: &SolvedFile,
) -> Result<()> {
    let pixel = file.pixel;
    let mut channels: Vec<(String, &[f32], PixelType)> = Vec::new();
    for (fixture, plane) in solved.manifest.fixtures.iter().zip(&solved.beta.channels) {
        channels.push((beta_channel(fixture), plane, pixel));
    }
    fn named<'a>(prefix: &str, planes: &'a [Vec<f32>], pixel: PixelType) -> Vec<(String, &'a [f32], PixelType)> {
        RGB.iter().zip(planes).map(|(n, plane)| (format!("{prefix}.{n}"), plane.as_slice(), pixel)).collect()
    }
    channels.extend(named("reflectance", &solved.reflectance.channels, pixel));
    if let Some(ambient) = &solved.ambient {
        channels.extend(named("ambient", &ambient.channels, pixel));
    }
    if let Some(lights) = &solved.lights {
        for (fixture, planes) in solved.manifest.fixtures.iter().zip(lights.channels.chunks(3)) {
            channels.extend(named(&format!("light.{fixture}"), planes, pixel));
        }
    }
    if let Some(beta_sigma) = &solved.beta_sigma {
        channels.push((BETA_SIGMA_CHANNEL.into(), &beta_sigma.channels[0], pixel));
    }
    let manifest = serde_json::to_string(&solved.manifest).map_err(|e| Error::Invalid(e.to_string()))?;
    let attributes = [
        (MANIFEST_ATTRIBUTE, manifest),
        (COLORSPACE_ATTRIBUTE, tag.colorspace.clone()),
        (BETA_COLORSPACE_ATTRIBUTE, beta_space.to_string()),
        (VERSION_ATTRIBUTE, SOLVED_VERSION.to_string()),
        (CAPTURE_COLORSPACE_ATTRIBUTE, solved.manifest.colorspace.clone()),
    ];
    let working = solved.working_space.iter().map(|w| (WORKING_COLORSPACE_ATTRIBUTE, w.clone()));
    let attributes: Vec<(&str, String)> = attributes.into_iter().chain(working).collect();
    let planes = Planes { width: solved.width(), height: solved.height(), channels, compression: file.compression };
    write_channels(sink, path, planes, tag, &attributes)
}

/// Every channel of an EXR's first layer as float planes, with its text attributes.
pub struct ExrChannels {
    /// Width in pixels.
    pub width: usize,
    /// Height in pixels.
    pub height: usize,
    /// `(name, samples)` in the file's (sorted) order.
    pub channels: Vec<(String, Vec<f32>)>,
    /// Text attributes of the layer header.
    pub text_attributes: Vec<(String, String)>,
}

impl ExrChannels {
    /// The channel called `name`.
    pub fn channel(&self, name: &str) -> Option<&[f32]> {
        self.channels.iter().find(|(n, _)| n == name).map(|(_, v)| v.as_slice())
    }

    /// The text attribute called `name`.
    pub fn attribute(&self, name: &str) -> Option<&str> {
        text_attribute(&self.text_attributes, name)
    }
}

/// Read every channel of an EXR (any sample type, as f32).
pub fn read_exr_channels(path: &Path) -> Result<ExrChannels> {
    if !path.exists() {
        return Err(Error::image(path, "file not found"));
    }
    // Read natively, then copied to f32: twice the channels' worth at the peak.
    limits::check_exr_header(path, None)?;
    let image = guarded(path, || {
        x::read()
            .no_deep_data()
            .largest_resolution_level()
            .all_channels()
            .first_valid_layer()
            .all_attributes()
            .from_file(path)
    })?;
    let layer = image.layer_data;
    let text_attributes = text_attributes(&layer.attributes);
    let channels =
        layer.channel_data.list.iter().map(|c| (c.name.to_string(), c.sample_data.values_as_f32().collect())).collect();
    Ok(ExrChannels { width: layer.size.width(), height: layer.size.height(), channels, text_attributes })
}

/// Read a solved capture written by [`write_solved`].
///
/// ```no_run
/// let solved = symlight_core::io::read_solved("shot010.solved.exr".as_ref())?;
/// println!("{} fixtures: {}", solved.manifest.fixtures.len(), solved.manifest.fixtures.join(", "));
/// # Ok::<(), symlight_core::Error>(())
/// ```
pub fn read_solved(path: &Path) -> Result<Solved> {
    let exr = read_exr_channels(path)?;
    let manifest_json = exr.attribute(MANIFEST_ATTRIBUTE).ok_or_else(|| {
        Error::image(path, format!("has no {MANIFEST_ATTRIBUTE} attribute: not a solved capture from `symlight solve`"))
    })?;
    let manifest = ResolvedManifest::parse(manifest_json, path)?;
    let (width, height) = (exr.width, exr.height);
    let require = |name: String| {
        exr.channel(&name).map(<[f32]>::to_vec).ok_or_else(|| Error::image(path, format!("has no channel {name}")))
    };
    let planes = |names: Vec<String>| -> Result<Image> {
        Ok(Image { width, height, channels: names.into_iter().map(&require).collect::<Result<_>>()? })
    };
    let beta = planes(manifest.fixtures.iter().map(|f| beta_channel(f)).collect())?;
    let reflectance = planes(RGB.iter().map(|c| format!("reflectance.{c}")).collect())?;
    let ambient = match exr.channel("ambient.R") {
        Some(_) => Some(planes(RGB.iter().map(|c| format!("ambient.{c}")).collect())?),
        None => None,
    };
    let light_names: Vec<String> =
        manifest.fixtures.iter().flat_map(|f| RGB.iter().map(move |c| format!("light.{f}.{c}"))).collect();
    let lights = match exr.channel(&light_names[0]) {
        Some(_) => Some(planes(light_names)?),
        None => None,
    };
    let beta_sigma = match exr.channel(BETA_SIGMA_CHANNEL) {
        Some(_) => Some(planes(vec![BETA_SIGMA_CHANNEL.into()])?),
        None => None,
    };
    let working_space = exr.attribute(WORKING_COLORSPACE_ATTRIBUTE).map(str::to_string);
    Ok(Solved { manifest, beta, reflectance, ambient, lights, beta_sigma, working_space })
}

/// Write a preview PNG of a linear image in `space`: scaled by `exposure`, then through the
/// colour system's display transform (the config's default display and view).
pub fn write_preview_png(
    path: &Path,
    image: &Image,
    exposure: f32,
    system: &dyn ColourSystem,
    space: &str,
) -> Result<()> {
    preview_png_into(&mut Immediate, path, image.clone(), exposure, system, space)
}

fn preview_png_into(
    sink: &mut dyn Sink,
    path: &Path,
    image: Image,
    exposure: f32,
    system: &dyn ColourSystem,
    space: &str,
) -> Result<()> {
    let exposed = image.scaled(exposure);
    let display = system.display(&exposed, space).map_err(|e| Error::image(path, format!("preview: {e}")))?;
    png_into(sink, path, &display)
}

/// Write an 8-bit PNG of display-encoded values in [0, 1] (a one-channel image is grey).
pub fn write_png(path: &Path, display: &Image) -> Result<()> {
    png_into(&mut Immediate, path, display)
}

fn png_into(sink: &mut dyn Sink, path: &Path, display: &Image) -> Result<()> {
    let image = display;
    let pixels = image.pixel_count();
    // A one-channel image is written as a grey PNG (a third of the bytes to deflate).
    let (planes, colour) =
        if image.channels.len() == 1 { (1, png::ColorType::Grayscale) } else { (3, png::ColorType::Rgb) };
    let mut bytes = Vec::with_capacity(pixels * planes);
    for p in 0..pixels {
        for plane in image.channels.iter().cycle().take(planes) {
            let v = plane[p];
            let v = if v.is_finite() { v.clamp(0.0, 1.0) } else { 0.0 };
            bytes.push((v * 255.0 + 0.5) as u8);
        }
    }
    sink.put(path, &mut |out| {
        let fail = |e: png::EncodingError| Error::image(path, format!("could not write PNG: {e}"));
        let mut encoder = png::Encoder::new(out, image.width as u32, image.height as u32);
        encoder.set_color(colour);
        encoder.set_depth(png::BitDepth::Eight);
        encoder.set_source_srgb(png::SrgbRenderingIntent::Perceptual);
        // fdeflate's fast mode: a 1080p preview 3.5% larger (β's grey one 12%) than the default
        // deflate, and 3% less of an ingest's CPU time.
        encoder.set_compression(png::Compression::Fast);
        let mut writer = encoder.write_header().map_err(fail)?;
        writer.write_image_data(&bytes).map_err(fail)?;
        writer.finish().map_err(fail)
    })
}

/// What an EXR's header says of its colour: `symlight:colorspace` and the standard
/// `chromaticities`, each only when present.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct ColourTags {
    /// The `symlight:colorspace` attribute.
    pub colorspace: Option<String>,
    /// The `chromaticities` attribute.
    pub chromaticities: Option<Chromaticities>,
}

/// The colour tags of an EXR, reading the header only (none for other formats).
pub fn read_colour_tags(path: &Path) -> Result<ColourTags> {
    if !path.exists() {
        return Err(Error::image(path, "file not found"));
    }
    if !is_exr(path) {
        return Ok(ColourTags::default());
    }
    let meta = guarded(path, || exr::meta::MetaData::read_from_file(path, false))?;
    let Some(header) = meta.headers.first() else { return Ok(ColourTags::default()) };
    let colorspace = match header.own_attributes.other.get(&x::Text::from(COLORSPACE_ATTRIBUTE)) {
        Some(x::AttributeValue::Text(t)) => Some(t.to_string()),
        _ => None,
    };
    let xy = |v: x::Vec2<f32>| [f64::from(v.0), f64::from(v.1)];
    let chromaticities = header.shared_attributes.chromaticities.map(|c| Chromaticities {
        red: xy(c.red),
        green: xy(c.green),
        blue: xy(c.blue),
        white: xy(c.white),
    });
    Ok(ColourTags { colorspace, chromaticities })
}

/// The value of text attribute `name` in a list read by [`text_attributes`].
fn text_attribute<'a>(list: &'a [(String, String)], name: &str) -> Option<&'a str> {
    list.iter().find(|(n, _)| n == name).map(|(_, v)| v.as_str())
}

/// A layer header's text attributes, name and value.
fn text_attributes(attributes: &x::LayerAttributes) -> Vec<(String, String)> {
    let text = |(k, v): (&x::Text, &x::AttributeValue)| match v {
        x::AttributeValue::Text(t) => Some((k.to_string(), t.to_string())),
        _ => None,
    };
    attributes.other.iter().filter_map(text).collect()
}

/// An EXR's first header: what `symlight info` shows without decoding a pixel.
#[derive(Debug, Clone, PartialEq)]
pub struct ExrHeader {
    /// Width in pixels.
    pub width: usize,
    /// Height in pixels.
    pub height: usize,
    /// Every channel's name and sample type (`half`, `float`, `uint`), in the file's order.
    pub channels: Vec<(String, String)>,
    /// The compression.
    pub compression: String,
    /// The text attributes (`symlight:*` among them), sorted by name.
    pub text_attributes: Vec<(String, String)>,
    /// The colour tags.
    pub tags: ColourTags,
}

impl ExrHeader {
    /// The text attribute called `name`.
    pub fn attribute(&self, name: &str) -> Option<&str> {
        text_attribute(&self.text_attributes, name)
    }
}

/// Read an EXR's header only.
pub fn read_header(path: &Path) -> Result<ExrHeader> {
    if !path.exists() {
        return Err(Error::image(path, "file not found"));
    }
    let meta = guarded(path, || exr::meta::MetaData::read_from_file(path, false))?;
    let header = meta.headers.first().ok_or_else(|| Error::image(path, "an EXR without a header"))?;
    let channels = header
        .channels
        .list
        .iter()
        .map(|c| {
            let kind = match c.sample_type {
                x::SampleType::F16 => "half",
                x::SampleType::F32 => "float",
                x::SampleType::U32 => "uint",
            };
            (c.name.to_string(), kind.to_string())
        })
        .collect();
    let mut text_attributes = text_attributes(&header.own_attributes);
    text_attributes.sort();
    Ok(ExrHeader {
        width: header.layer_size.width(),
        height: header.layer_size.height(),
        channels,
        compression: format!("{:?}", header.compression),
        text_attributes,
        tags: read_colour_tags(path)?,
    })
}

/// The `symlight:colorspace` attribute of an EXR, reading the header only.
pub fn read_colorspace(path: &Path) -> Result<Option<String>> {
    Ok(read_colour_tags(path)?.colorspace)
}
