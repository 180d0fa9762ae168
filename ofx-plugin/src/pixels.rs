//! The host's image memory as checked, typed rows.
//!
//! OFX images are interleaved (RGB or RGBA), of any of four channel depths, with a row stride that
//! can be negative, and bounds that need not cover the render window (pixels outside an input's
//! bounds are black, as in every OFX host). Reading converts to planar `f32` rows, the layout the
//! core's kernels run on; writing converts back.

use half::slice::{HalfBitsSliceExt, HalfFloatSliceExt};

use crate::ffi::{Depth, ImageDesc, Window};

/// One input image: its description, checked against the bytes it came with.
#[derive(Debug)]
pub struct Pixels<'a> {
    clip: &'static str,
    desc: ImageDesc,
    bytes: &'a [u8],
    pixel_bytes: usize,
}

impl<'a> Pixels<'a> {
    /// Check a description against its bytes; `Ok(None)` when the clip gave no image.
    pub fn new(clip: &'static str, desc: &ImageDesc, bytes: &'a [u8]) -> Result<Option<Self>, String> {
        if !desc.present {
            return Ok(None);
        }
        let pixel_bytes = check(clip, desc, bytes.len())?;
        Ok(Some(Pixels { clip, desc: *desc, bytes, pixel_bytes }))
    }

    /// Channels per pixel (3 or 4).
    pub fn components(&self) -> usize {
        self.desc.components as usize
    }

    /// Read row `y`, pixels `x1..x1 + len`, into planar rows (`planes[c][x]`), converting to
    /// `f32`; channels the image lacks are set to `missing[c]` and pixels outside its bounds to
    /// 0. Fails on the first NaN or infinite sample, naming the clip and the pixel.
    pub fn read_row(&self, y: i32, x1: i32, planes: &mut [&mut [f32]], missing: &[f32]) -> Result<(), String> {
        let len = planes[0].len();
        let d = &self.desc;
        let inside_y = y >= d.y1 && y < d.y2;
        let end = i32::try_from(i64::from(x1) + len as i64).unwrap_or(i32::MAX);
        let (from, to) = (x1.max(d.x1), end.min(d.x2));
        for (c, plane) in planes.iter_mut().enumerate() {
            let fill = if c < self.components() { 0.0 } else { missing[c] };
            if !inside_y || from >= to || c >= self.components() {
                plane.fill(fill);
                continue;
            }
            plane[..(from - x1) as usize].fill(0.0);
            plane[(to - x1) as usize..].fill(0.0);
        }
        if !inside_y || from >= to {
            return Ok(());
        }
        let start = row_start(d, y) + (from - d.x1) as usize * self.pixel_bytes;
        let span = &self.bytes[start..start + (to - from) as usize * self.pixel_bytes];
        let offset = (from - x1) as usize;
        let channels = self.components().min(planes.len());
        decode(d.depth, span, self.components(), channels, planes, offset);
        for (c, plane) in planes.iter().enumerate().take(channels) {
            let samples = &plane[offset..offset + (to - from) as usize];
            // A branch-free scan first; the position only when something is bad.
            if all_finite(samples) {
                continue;
            }
            if let Some(x) = samples.iter().position(|&v| non_finite(v)) {
                return Err(format!(
                    "the {} clip has a NaN or infinite sample in channel {c} at pixel ({}, {y}); \
                     fix the frame upstream (e.g. a Clamp or Expression node)",
                    self.clip,
                    from + x as i32
                ));
            }
        }
        Ok(())
    }
}

impl<'a> Pixels<'a> {
    /// Row `y`'s interleaved float samples over pixels `x1..x1 + len`, when the image is float,
    /// float-aligned and covers them all (the fast path); `None` otherwise.
    pub fn float_row(&self, y: i32, x1: i32, len: usize) -> Option<&'a [f32]> {
        bytemuck::try_cast_slice(self.row_bytes(Depth::Float, y, x1, len)?).ok()
    }

    /// The bytes of row `y` over pixels `x1..x1 + len`, when the image is of `depth` and covers
    /// them all.
    fn row_bytes(&self, depth: Depth, y: i32, x1: i32, len: usize) -> Option<&'a [u8]> {
        let d = &self.desc;
        if d.depth != depth || y < d.y1 || y >= d.y2 || x1 < d.x1 || i64::from(x1) + len as i64 > i64::from(d.x2) {
            return None;
        }
        let start = row_start(d, y) + (x1 - d.x1) as usize * self.pixel_bytes;
        Some(&self.bytes[start..start + len * self.pixel_bytes])
    }

    /// Row `y`, pixels `x1..x1 + len`, interleaved as `f32` for the fast paths: borrowed where
    /// the image is float ([`Pixels::float_row`]), widened into `scratch` where it is half (the
    /// `half` crate's slice conversion: F16C where the CPU has it; exact); `None` for other
    /// depths or a row not wholly inside the image.
    pub fn wide_row<'s>(&'s self, y: i32, x1: i32, len: usize, scratch: &'s mut Vec<f32>) -> Option<&'s [f32]> {
        if let Some(row) = self.float_row(y, x1, len) {
            return Some(row);
        }
        let bits: &[u16] = bytemuck::try_cast_slice(self.row_bytes(Depth::Half, y, x1, len)?).ok()?;
        scratch.resize(bits.len(), 0.0);
        bits.reinterpret_cast::<half::f16>().convert_to_f32_slice(scratch);
        Some(scratch)
    }
}

/// Whether a float sample is NaN or infinite (all exponent bits set), as a branch-free test.
pub fn non_finite(v: f32) -> bool {
    v.to_bits() & 0x7f80_0000 == 0x7f80_0000
}

/// Whether every sample is finite, in one branch-free pass: an exponent plus one exponent step
/// carries into the sign bit only when its bits are all ones (NaN, ±∞). Integer and/add/or, so
/// it vectorises and costs little beside the arithmetic (a test per sample inside the fast path's
/// blocks cost a fifth of the render).
pub fn all_finite(samples: &[f32]) -> bool {
    let carries = samples.iter().fold(0u32, |acc, v| acc | (v.to_bits() & 0x7f80_0000).wrapping_add(0x0080_0000));
    carries & 0x8000_0000 == 0
}

/// The output image, cut into the rows of a render window for parallel writing.
#[derive(Debug)]
pub struct PixelsMut<'a> {
    desc: ImageDesc,
    bytes: &'a mut [u8],
    pixel_bytes: usize,
}

/// One row of the render window in the output: where it is and its bytes (window pixels only).
#[derive(Debug)]
pub struct RowMut<'a> {
    /// The row's y.
    pub y: i32,
    /// The row's first x (the window's).
    pub x1: i32,
    /// The window's pixels of that row, interleaved, in the output's depth.
    pub bytes: &'a mut [u8],
    /// Channels per pixel.
    pub components: usize,
    /// How channels are stored.
    pub depth: Depth,
}

impl<'a> PixelsMut<'a> {
    /// Check the output's description against its bytes.
    pub fn new(clip: &'static str, desc: &ImageDesc, bytes: &'a mut [u8]) -> Result<Self, String> {
        if !desc.present {
            return Err(format!("the {clip} clip gave no image to render into"));
        }
        let pixel_bytes = check(clip, desc, bytes.len())?;
        Ok(PixelsMut { desc: *desc, bytes, pixel_bytes })
    }

    /// The rows of `window`, each cut to the window's columns; the window must lie inside the
    /// output's bounds.
    pub fn rows(self, window: Window) -> Result<Vec<RowMut<'a>>, String> {
        let d = self.desc;
        if window.x2 < window.x1 || window.y2 < window.y1 {
            return Err(format!(
                "the render window ({}, {})–({}, {}) is inverted",
                window.x1, window.y1, window.x2, window.y2
            ));
        }
        if window.x1 < d.x1 || window.y1 < d.y1 || window.x2 > d.x2 || window.y2 > d.y2 {
            return Err(format!(
                "the render window ({}, {})–({}, {}) is not inside the output image's bounds ({}, {})–({}, {})",
                window.x1, window.y1, window.x2, window.y2, d.x1, d.y1, d.x2, d.y2
            ));
        }
        let stride = d.row_bytes.unsigned_abs() as usize;
        let height = (d.y2 - d.y1) as usize;
        let width_bytes = (d.x2 - d.x1) as usize * self.pixel_bytes;
        let stride = if height == 1 { stride.max(width_bytes) } else { stride };
        let (from, to) =
            ((window.x1 - d.x1) as usize * self.pixel_bytes, (window.x2 - d.x1) as usize * self.pixel_bytes);
        let (components, depth, descending) = (d.components as usize, d.depth, d.row_bytes < 0);
        Ok(self
            .bytes
            .chunks_mut(stride)
            .take(height)
            .enumerate()
            .filter_map(|(m, row)| {
                let y = if descending { d.y2 - 1 - m as i32 } else { d.y1 + m as i32 };
                (y >= window.y1 && y < window.y2).then(|| RowMut {
                    y,
                    x1: window.x1,
                    bytes: &mut row[from..to],
                    components,
                    depth,
                })
            })
            .collect())
    }
}

impl RowMut<'_> {
    /// Pixels in this row.
    pub fn pixels(&self) -> usize {
        self.bytes.len() / (self.components * channel_bytes(self.depth))
    }

    /// This row's interleaved float samples, when the output is float and float-aligned.
    pub fn float_samples(&mut self) -> Option<&mut [f32]> {
        if self.depth != Depth::Float {
            return None;
        }
        bytemuck::try_cast_slice_mut(self.bytes).ok()
    }

    /// Run `fill` on this row's samples as interleaved `f32`: in place where the output is float,
    /// in `scratch` narrowed afterwards (round to nearest, as the general path) where it is
    /// half. Returns `fill`'s answer, or `None` (nothing run) for other depths or alignments.
    pub fn with_wide_samples(&mut self, scratch: &mut Vec<f32>, fill: impl FnOnce(&mut [f32]) -> bool) -> Option<bool> {
        if let Some(samples) = self.float_samples() {
            return Some(fill(samples));
        }
        if self.depth != Depth::Half {
            return None;
        }
        let bits: &mut [u16] = bytemuck::try_cast_slice_mut(self.bytes).ok()?;
        scratch.resize(bits.len(), 0.0);
        let answer = fill(scratch);
        bits.reinterpret_cast_mut::<half::f16>().convert_from_f32_slice(scratch);
        Some(answer)
    }

    /// Write planar rows (`planes[c][x]`, as many as the output has channels) into this row.
    pub fn write(&mut self, planes: &[&[f32]]) {
        encode(self.depth, planes, self.components, self.bytes);
    }
}

/// Bytes per channel of a depth.
fn channel_bytes(depth: Depth) -> usize {
    match depth {
        Depth::Byte => 1,
        Depth::Short | Depth::Half => 2,
        _ => 4,
    }
}

/// Validate a description against the length of its bytes; returns the bytes per pixel.
fn check(clip: &str, d: &ImageDesc, len: usize) -> Result<usize, String> {
    if !matches!(d.depth, Depth::Byte | Depth::Short | Depth::Half | Depth::Float) {
        return Err(format!("the {clip} clip has a pixel depth symlight does not know"));
    }
    if !matches!(d.components, 3 | 4) {
        return Err(format!("the {clip} clip has {} channel(s) per pixel; connect an RGB or RGBA image", d.components));
    }
    if d.x2 <= d.x1 || d.y2 <= d.y1 {
        return Err(format!("the {clip} clip's image is empty (bounds ({}, {})–({}, {}))", d.x1, d.y1, d.x2, d.y2));
    }
    let pixel_bytes = d.components as usize * channel_bytes(d.depth);
    let mismatch = || {
        format!(
            "the {clip} clip's image memory does not match its bounds (row bytes {}, {} bytes for {}×{} pixels)",
            d.row_bytes,
            len,
            i64::from(d.x2) - i64::from(d.x1),
            i64::from(d.y2) - i64::from(d.y1)
        )
    };
    // Every size in checked arithmetic: a host's (or a fuzzer's) bounds may be anything.
    let width = usize::try_from(i64::from(d.x2) - i64::from(d.x1)).map_err(|_| mismatch())?;
    let height = usize::try_from(i64::from(d.y2) - i64::from(d.y1)).map_err(|_| mismatch())?;
    let width_bytes = width.checked_mul(pixel_bytes).ok_or_else(mismatch)?;
    let stride = usize::try_from(d.row_bytes.unsigned_abs()).map_err(|_| mismatch())?;
    let rows_before_last = stride.checked_mul(height - 1).ok_or_else(mismatch)?;
    let needed = rows_before_last.checked_add(width_bytes).ok_or_else(mismatch)?;
    let first_row = if d.row_bytes < 0 { rows_before_last } else { 0 };
    // Offsets are computed in i64 (see `row_start`): the image must fit in one.
    let fits = i64::try_from(needed).is_ok() && i32::try_from(width).is_ok();
    if !fits || (height > 1 && stride < width_bytes) || needed > len || d.origin != first_row {
        return Err(mismatch());
    }
    Ok(pixel_bytes)
}

/// Byte offset of the start (x1) of row `y`.
fn row_start(d: &ImageDesc, y: i32) -> usize {
    (d.origin as i64 + i64::from(y - d.y1) * d.row_bytes) as usize
}

/// Interleaved `span` (whole pixels of `components` channels) → the first `channels` planes,
/// from `offset` on.
fn decode(depth: Depth, span: &[u8], components: usize, channels: usize, planes: &mut [&mut [f32]], offset: usize) {
    let pixels = span.len() / (components * channel_bytes(depth));
    let mut planes: Vec<&mut [f32]> =
        planes.iter_mut().take(channels).map(|p| &mut p[offset..offset + pixels]).collect();
    match (components, channels) {
        (3, 3) => decode_fixed::<3, 3>(depth, span, &mut planes),
        (4, 3) => decode_fixed::<4, 3>(depth, span, &mut planes),
        (4, 4) => decode_fixed::<4, 4>(depth, span, &mut planes),
        (3, _) => decode_fixed::<3, 0>(depth, span, &mut planes),
        _ => decode_fixed::<4, 0>(depth, span, &mut planes),
    }
}

/// `C` channels per pixel, the first `N` kept: sizes known at compile time, so the per-pixel
/// loop is straight-line code.
fn decode_fixed<const C: usize, const N: usize>(depth: Depth, span: &[u8], planes: &mut [&mut [f32]]) {
    fn each<const B: usize, const C: usize, const N: usize>(
        span: &[u8],
        planes: &mut [&mut [f32]],
        value: impl Fn([u8; B]) -> f32,
    ) {
        // One pass per channel: zipped iterators, no bounds checks, the row stays in cache.
        for (c, plane) in planes.iter_mut().enumerate().take(N) {
            for (v, pixel) in plane.iter_mut().zip(span.chunks_exact(C * B)) {
                *v = value(pixel[c * B..(c + 1) * B].try_into().expect("B bytes"));
            }
        }
    }
    // The common case, float pixels at float alignment (every host allocates them so): one pass.
    if let (Depth::Float, Ok(samples)) = (depth, bytemuck::try_cast_slice::<u8, f32>(span)) {
        return deinterleave::<C, N>(samples, planes);
    }
    match depth {
        Depth::Float => each::<4, C, N>(span, planes, f32::from_ne_bytes),
        Depth::Half => each::<2, C, N>(span, planes, |b| half::f16::from_ne_bytes(b).to_f32()),
        Depth::Short => each::<2, C, N>(span, planes, |b| f32::from(u16::from_ne_bytes(b)) / 65535.0),
        _ => each::<1, C, N>(span, planes, |b| f32::from(b[0]) / 255.0),
    }
}

/// Interleaved float samples (`C` per pixel) → the first `N` planes, in one pass.
fn deinterleave<const C: usize, const N: usize>(samples: &[f32], planes: &mut [&mut [f32]]) {
    let Ok(planes) = <&mut [&mut [f32]; N]>::try_from(planes) else { return };
    let pixels = samples.len() / C;
    let samples = &samples[..pixels * C];
    let mut planes: [&mut [f32]; N] = planes.each_mut().map(|p| &mut p[..pixels]);
    let blocks = pixels / 4;
    // Four pixels at a time through fixed-size arrays: the compiler turns each block into
    // whole-vector loads and shuffles (sample-by-sample code was bound by scalar loads).
    for (j, block) in samples.chunks_exact(4 * C).enumerate() {
        let quads = transpose_in::<C, N>(block);
        for (plane, quad) in planes.iter_mut().zip(&quads) {
            plane[4 * j..4 * j + 4].copy_from_slice(quad);
        }
    }
    for x in 4 * blocks..pixels {
        for (c, plane) in planes.iter_mut().enumerate() {
            plane[x] = samples[x * C + c];
        }
    }
}

/// Four interleaved pixels of `C` channels → the first `N` channels as four-pixel quads.
#[inline(always)]
fn transpose_in<const C: usize, const N: usize>(block: &[f32]) -> [[f32; 4]; N] {
    std::array::from_fn(|c| [block[c], block[C + c], block[2 * C + c], block[3 * C + c]])
}

/// Planar rows → interleaved float samples (`C` per pixel, 3 or 4), in one pass.
fn interleave<const C: usize>(planes: &[&[f32]], samples: &mut [f32]) {
    let pixels = samples.len() / C;
    let samples = &mut samples[..pixels * C];
    let planes: [&[f32]; C] = std::array::from_fn(|c| &planes[c][..pixels]);
    let blocks = pixels / 4;
    for (j, block) in samples.chunks_exact_mut(4 * C).enumerate() {
        let quads: [[f32; 4]; C] =
            std::array::from_fn(|c| planes[c][4 * j..4 * j + 4].try_into().expect("four pixels"));
        if C == 4 {
            let [r, g, b, a] = [quads[0], quads[1], quads[2], quads[3 % C]];
            block.copy_from_slice(&[
                r[0], g[0], b[0], a[0], r[1], g[1], b[1], a[1], r[2], g[2], b[2], a[2], r[3], g[3], b[3], a[3],
            ]);
        } else {
            let [r, g, b] = [quads[0], quads[1], quads[2]];
            block.copy_from_slice(&[r[0], g[0], b[0], r[1], g[1], b[1], r[2], g[2], b[2], r[3], g[3], b[3]]);
        }
    }
    for x in 4 * blocks..pixels {
        for (c, plane) in planes.iter().enumerate() {
            samples[x * C + c] = plane[x];
        }
    }
}

/// Planar rows → interleaved bytes of `components` channels (3 or 4).
fn encode(depth: Depth, planes: &[&[f32]], components: usize, bytes: &mut [u8]) {
    fn each<const B: usize, const C: usize>(planes: &[&[f32]], bytes: &mut [u8], value: impl Fn(f32) -> [u8; B]) {
        for (c, plane) in planes.iter().enumerate().take(C) {
            for (pixel, &v) in bytes.chunks_exact_mut(C * B).zip(plane.iter()) {
                pixel[c * B..(c + 1) * B].copy_from_slice(&value(v));
            }
        }
    }
    fn with<const C: usize>(depth: Depth, planes: &[&[f32]], bytes: &mut [u8]) {
        if depth == Depth::Float {
            if let Ok(samples) = bytemuck::try_cast_slice_mut::<u8, f32>(bytes) {
                return interleave::<C>(planes, samples);
            }
        }
        let quantise = |v: f32, max: f32| (v.clamp(0.0, 1.0) * max).round();
        match depth {
            Depth::Float => each::<4, C>(planes, bytes, f32::to_ne_bytes),
            Depth::Half => each::<2, C>(planes, bytes, |v| half::f16::from_f32(v).to_ne_bytes()),
            Depth::Short => each::<2, C>(planes, bytes, |v| (quantise(v, 65535.0) as u16).to_ne_bytes()),
            _ => each::<1, C>(planes, bytes, |v| [quantise(v, 255.0) as u8]),
        }
    }
    if components == 3 {
        with::<3>(depth, planes, bytes)
    } else {
        with::<4>(depth, planes, bytes)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// SplitMix64, for the descriptor fuzz below.
    fn next(state: &mut u64) -> u64 {
        *state = state.wrapping_add(0x9e37_79b9_7f4a_7c15);
        let mut z = *state;
        z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
        z ^ (z >> 31)
    }

    /// Arbitrary bounds, origins, row bytes, depths and channel counts against buffers of
    /// arbitrary length, read and written over arbitrary rows and windows: an error or a
    /// result, never a panic (a panic would be caught before the host, but fail the render
    /// with no reason a compositor can act on).
    #[test]
    fn arbitrary_descriptors_never_panic() {
        let extremes = [i32::MIN, i32::MIN + 1, -1, 0, 1, 2, 7, i32::MAX - 1, i32::MAX];
        let mut state = 0x0f_c0de;
        let pick = |state: &mut u64, small: i32| -> i32 {
            let r = next(state);
            if r.is_multiple_of(8) {
                extremes[(r >> 8) as usize % extremes.len()]
            } else {
                (r >> 16) as i32 % small
            }
        };
        // Headers of the fuzz harness's layout (`crate::fuzz`) with values near the extremes,
        // which random bytes would rarely hit, over pixel memory of random length.
        for case in 0..20_000 {
            let mut data = vec![next(&mut state) as u8, next(&mut state) as u8];
            for _ in 0..4 {
                data.extend(pick(&mut state, 9).to_le_bytes());
            }
            let row_bytes = match next(&mut state) % 6 {
                0 => i64::MIN,
                1 => i64::MAX,
                _ => i64::from(pick(&mut state, 200)),
            };
            data.extend(row_bytes.to_le_bytes());
            let origin = (next(&mut state) % 512) as u32 * u32::from(!next(&mut state).is_multiple_of(3));
            data.extend(origin.to_le_bytes());
            for small in [8, 8, 12, 12] {
                data.extend(pick(&mut state, small).to_le_bytes());
            }
            data.extend((pick(&mut state, 10) as i16).to_le_bytes());
            data.extend((pick(&mut state, 10) as i16).to_le_bytes());
            data.resize(data.len() + (next(&mut state) % 1024) as usize, 0x3f);
            let caught = std::panic::catch_unwind(|| crate::fuzz::pixels(&data));
            assert!(caught.is_ok(), "case {case}: {:?} panicked", &data[..50]);
        }
    }

    fn desc(depth: Depth, components: u32, row_bytes: i64, height: i32) -> ImageDesc {
        let origin = if row_bytes < 0 { (-row_bytes * i64::from(height - 1)) as usize } else { 0 };
        ImageDesc { present: true, x1: 10, y1: 20, x2: 13, y2: 20 + height, origin, row_bytes, components, depth }
    }

    /// The fast paths' rows: half rows widen exactly and narrow as `f16::from_f32` rounds;
    /// float rows are borrowed and written in place; other depths take the general path.
    #[test]
    fn half_rows_widen_and_narrow_for_the_fast_paths() {
        let values = [0.1f32, 0.25, 0.7, 1.0, 3.5, -0.2];
        let halves: Vec<u8> = values.iter().flat_map(|v| half::f16::from_f32(*v).to_ne_bytes()).collect();
        let d = ImageDesc { x2: 12, ..desc(Depth::Half, 3, 12, 1) };
        let pixels = Pixels::new("Source", &d, &halves).unwrap().unwrap();
        let mut scratch = Vec::new();
        let row = pixels.wide_row(20, 10, 2, &mut scratch).expect("a half row widens");
        let want: Vec<f32> = values.iter().map(|v| half::f16::from_f32(*v).to_f32()).collect();
        assert_eq!(row, &want[..]);
        assert!(pixels.wide_row(20, 11, 2, &mut scratch).is_none(), "a row past the bounds");
        let mut out = vec![0u8; 12];
        let window = Window { x1: 10, y1: 20, x2: 12, y2: 21 };
        let mut rows = PixelsMut::new("Output", &d, &mut out).unwrap().rows(window).unwrap();
        let answer = rows[0].with_wide_samples(&mut scratch, |samples| {
            samples.copy_from_slice(&[0.1, 0.2, 0.3, 0.4, 0.5, 0.6]);
            true
        });
        assert_eq!(answer, Some(true));
        let narrowed: Vec<u8> =
            [0.1f32, 0.2, 0.3, 0.4, 0.5, 0.6].iter().flat_map(|v| half::f16::from_f32(*v).to_ne_bytes()).collect();
        assert_eq!(out, narrowed);
        let bytes = vec![0u8; 6];
        let d = ImageDesc { x2: 12, ..desc(Depth::Byte, 3, 6, 1) };
        assert!(Pixels::new("Source", &d, &bytes).unwrap().unwrap().wide_row(20, 10, 2, &mut scratch).is_none());
    }

    #[test]
    fn rows_read_back_what_was_written_in_every_depth_and_stride() {
        let values = [0.0f32, 0.25, 0.5, 1.0];
        for depth in [Depth::Byte, Depth::Short, Depth::Half, Depth::Float] {
            for sign in [1i64, -1] {
                let pixel = 4 * channel_bytes(depth);
                let stride = (3 * pixel + 8) as i64 * sign;
                let d = desc(depth, 4, stride, 2);
                let mut bytes = vec![0u8; (3 * pixel + 8) + 3 * pixel];
                let window = Window { x1: 11, y1: 21, x2: 13, y2: 22 };
                let mut rows = PixelsMut::new("Output", &d, &mut bytes).unwrap().rows(window).unwrap();
                assert_eq!(rows.len(), 1);
                let planes: Vec<Vec<f32>> = values.iter().map(|&v| vec![v; 2]).collect();
                let planes: Vec<&[f32]> = planes.iter().map(Vec::as_slice).collect();
                rows[0].write(&planes);
                let input = Pixels::new("Source", &d, &bytes).unwrap().unwrap();
                let mut back = vec![vec![9.0f32; 4]; 4];
                let mut planes: Vec<&mut [f32]> = back.iter_mut().map(Vec::as_mut_slice).collect();
                input.read_row(21, 10, &mut planes, &[0.0; 4]).unwrap();
                let tolerance = match depth {
                    Depth::Byte => 0.51 / 255.0,
                    Depth::Short => 0.51 / 65535.0,
                    _ => 0.0,
                };
                for (c, plane) in back.iter().enumerate() {
                    // x = 10 is inside the image but was not written; x = 13 is outside it.
                    let expected = [0.0, values[c], values[c], 0.0];
                    let error = plane.iter().zip(expected).map(|(a, b)| (a - b).abs()).fold(0.0, f32::max);
                    assert!(error <= tolerance, "{depth:?}, stride {stride}, channel {c}: {plane:?}");
                }
            }
        }
    }

    #[test]
    fn memory_too_small_for_the_bounds_is_refused() {
        let d = desc(Depth::Float, 4, 48, 2);
        let error = Pixels::new("CaptureA", &d, &[0u8; 50]).unwrap_err();
        assert!(error.contains("CaptureA") && error.contains("does not match"), "{error}");
    }

    #[test]
    fn a_nan_names_the_clip_and_pixel() {
        let d = desc(Depth::Float, 3, 36, 1);
        let mut bytes = vec![0u8; 36];
        bytes[12..16].copy_from_slice(&f32::NAN.to_ne_bytes());
        let input = Pixels::new("CaptureB", &d, &bytes).unwrap().unwrap();
        let mut planes = vec![vec![0.0f32; 3]; 3];
        let mut planes: Vec<&mut [f32]> = planes.iter_mut().map(Vec::as_mut_slice).collect();
        let error = input.read_row(20, 10, &mut planes, &[0.0; 3]).unwrap_err();
        assert!(error.contains("CaptureB") && error.contains("(11, 20)"), "{error}");
    }
}
