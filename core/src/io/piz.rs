//! PIZ-compressed scan-line blocks written by us (OpenEXR's `ImfPizCompressor.cpp`, as the `exr`
//! crate ports it): each channel's 16-bit words mapped through the table of the values the block
//! uses, a 2-D Haar wavelet per channel, then [`huffman`]. The same bytes a reader of OpenEXR or
//! the `exr` crate decodes, made without the `exr` crate's coder and its thread pool: blocks are
//! compressed on the shared rayon pool, a few at a time so that memory stays bounded, and written
//! in order.

use std::io::{Seek, Write};

use exr::block::chunk::{Chunk, CompressedBlock, CompressedScanLineBlock};
use exr::block::writer::ChunksWriter;
use exr::block::BlockIndex;
use exr::meta::MetaData;
use half::slice::HalfFloatSliceExt;
use rayon::prelude::*;

use super::encoding::PixelType;
use super::huffman;

/// Blocks compressed at once per thread: enough to keep every thread busy between writes.
const BLOCKS_PER_THREAD: usize = 4;

/// Write every block of the single-part scan-line file described by `meta`, PIZ-compressed, from
/// `channels` (in the header's order) of `width` pixels a row; a block PIZ does not make smaller
/// is stored uncompressed, as OpenEXR does.
pub(super) fn write_blocks<W: Write + Seek>(
    meta: &MetaData,
    writer: &mut exr::block::writer::ChunkWriter<W>,
    channels: &[(String, &[f32], PixelType)],
    width: usize,
) -> exr::error::UnitResult {
    let header = &meta.headers[0];
    let blocks: Vec<(usize, BlockIndex)> = exr::block::enumerate_ordered_header_block_indices(&meta.headers).collect();
    for batch in blocks.chunks(BLOCKS_PER_THREAD * rayon::current_num_threads()) {
        let compressed: Vec<Vec<u8>> = batch
            .par_iter()
            .map(|(_, block)| {
                let uncompressed_size = block.pixel_size.area() * header.channels.bytes_per_pixel;
                let (top, lines) = (block.pixel_position.y(), block.pixel_size.height());
                match compress(channels, width, top, lines).filter(|c| c.len() < uncompressed_size) {
                    Some(bytes) => Ok(bytes),
                    None => {
                        let bounds =
                            exr::meta::attribute::IntegerBounds::new(block.pixel_position.to_i32(), block.pixel_size);
                        exr::compression::Compression::Uncompressed.compress_image_section_to_le(
                            header,
                            super::block_bytes(channels, width, *block),
                            bounds,
                        )
                    }
                }
            })
            .collect::<exr::error::Result<_>>()?;
        for ((index, block), bytes) in batch.iter().zip(compressed) {
            let y_coordinate = i32::try_from(block.pixel_position.y())
                .map_err(|_| exr::error::Error::Invalid("a block's row beyond i32".into()))?;
            let block = CompressedScanLineBlock { y_coordinate, compressed_pixels_le: bytes };
            writer.write_chunk(*index, Chunk { layer_index: 0, compressed_block: CompressedBlock::ScanLine(block) })?;
        }
    }
    Ok(())
}

/// Rows `top..top + lines` of `channels` PIZ-compressed (`None` if the Huffman coder cannot
/// code them; the caller stores the block uncompressed).
fn compress(channels: &[(String, &[f32], PixelType)], width: usize, top: usize, lines: usize) -> Option<Vec<u8>> {
    if width == 0 || lines == 0 {
        return None;
    }
    let (words, bitmap, first_byte, last_byte) = transformed_words(channels, width, top, lines);
    let coded = huffman::compress(&words)?;
    let mut out = Vec::with_capacity(8 + last_byte + 1 - first_byte + coded.len());
    out.extend_from_slice(&(first_byte as u16).to_le_bytes());
    out.extend_from_slice(&(last_byte as u16).to_le_bytes());
    if first_byte <= last_byte {
        out.extend_from_slice(&bitmap[first_byte..=last_byte]);
    }
    out.extend_from_slice(&i32::try_from(coded.len()).ok()?.to_le_bytes());
    out.extend_from_slice(&coded);
    Some(out)
}

/// The block's words as the Huffman coder takes them: per channel its lines' 16-bit words,
/// mapped to their ranks among the used values and wavelet-transformed; with the used values'
/// bitmap and its first and last non-zero bytes.
fn transformed_words(
    channels: &[(String, &[f32], PixelType)],
    width: usize,
    top: usize,
    lines: usize,
) -> (Vec<u16>, Vec<u8>, usize, usize) {
    // Per channel, its lines' 16-bit words in a row (a float is its low word, then its high).
    let words_per_sample = |pixel: &PixelType| pixel.bytes() / 2;
    let total: usize = channels.iter().map(|(_, _, pixel)| words_per_sample(pixel) * width * lines).sum();
    let mut words = Vec::with_capacity(total);
    let mut halves = vec![half::f16::ZERO; width];
    for (_, plane, pixel) in channels {
        for row in plane[top * width..(top + lines) * width].chunks_exact(width) {
            match pixel {
                PixelType::Float => words.extend(row.iter().flat_map(|v| {
                    let bits = v.to_bits();
                    [bits as u16, (bits >> 16) as u16]
                })),
                PixelType::Half => {
                    halves.convert_from_f32_slice(row);
                    words.extend(halves.iter().map(|h| h.to_bits()));
                }
            }
        }
    }
    let (bitmap, first_byte, last_byte) = bitmap(&words);
    let largest = map_to_used_values(&mut words, &bitmap);
    let mut start = 0;
    for (_, _, pixel) in channels {
        let size = words_per_sample(pixel);
        let end = start + size * width * lines;
        for offset in 0..size {
            wavelet_encode(&mut words[start + offset..end], width, lines, size, size * width, largest);
        }
        start = end;
    }
    (words, bitmap, first_byte, last_byte)
}

/// The set of values `words` uses, one bit each, without 0 (always taken to be used), and its
/// first and last non-zero bytes (both 0 if none).
fn bitmap(words: &[u16]) -> (Vec<u8>, usize, usize) {
    // A byte a value, then packed: a bit set in place is a read-modify-write whose load waits
    // for the last store to the same byte, which on noisy words is nearly every other word.
    let mut used = vec![0u8; 1 << 16];
    for &v in words {
        used[usize::from(v)] = 1;
    }
    let mut bitmap: Vec<u8> =
        used.chunks_exact(8).map(|bits| bits.iter().enumerate().fold(0u8, |byte, (k, b)| byte | b << k)).collect();
    bitmap[0] &= !1;
    let first = bitmap.iter().position(|b| *b != 0).unwrap_or(0);
    let last = bitmap.iter().rposition(|b| *b != 0).unwrap_or(0);
    (bitmap, first, last)
}

/// Each word replaced by its rank among the used values (0 and those in `bitmap`); returns the
/// largest rank.
fn map_to_used_values(words: &mut [u16], bitmap: &[u8]) -> u16 {
    // Every value used (noisy floats' low words): each is its own rank.
    if bitmap[0] == 0xfe && bitmap[1..].iter().all(|b| *b == 0xff) {
        return u16::MAX;
    }
    let mut rank = vec![0u16; 1 << 16];
    let mut next = 0u16;
    for (value, r) in rank.iter_mut().enumerate() {
        if value == 0 || bitmap[value >> 3] & (1 << (value & 7)) != 0 {
            *r = next;
            next = next.wrapping_add(1);
        }
    }
    for w in words.iter_mut() {
        *w = rank[usize::from(*w)];
    }
    next.wrapping_sub(1)
}

/// OpenEXR's 2-D Haar wavelet (`wav2Encode`) in place over `nx × ny` words `step` apart in a row
/// and `row` apart between rows; 14-bit arithmetic where every value is below 2¹⁴, modular
/// 16-bit otherwise.
fn wavelet_encode(buffer: &mut [u16], nx: usize, ny: usize, step: usize, row: usize, largest: u16) {
    if largest < 1 << 14 {
        wavelet_levels(buffer, nx, ny, step, row, encode_14);
    } else {
        wavelet_levels(buffer, nx, ny, step, row, encode_16);
    }
}

#[inline(always)]
fn wavelet_levels(buffer: &mut [u16], nx: usize, ny: usize, step: usize, row: usize, pair: fn(u16, u16) -> (u16, u16)) {
    let n = nx.min(ny);
    let (mut p, mut p2) = (1usize, 2usize);
    while p2 <= n {
        let (ox1, oy1, ox2, oy2) = (step * p, row * p, step * p2, row * p2);
        let mut y = 0;
        let end_y = row * (ny - p2);
        while y <= end_y {
            let mut x = y;
            let end_x = x + step * (nx - p2);
            while x <= end_x {
                let (right, top) = (x + ox1, x + oy1);
                let top_right = top + ox1;
                let (a, b) = pair(buffer[x], buffer[right]);
                let (c, d) = pair(buffer[top], buffer[top_right]);
                let (a, c) = pair(a, c);
                let (b, d) = pair(b, d);
                buffer[x] = a;
                buffer[top] = c;
                buffer[right] = b;
                buffer[top_right] = d;
                x += ox2;
            }
            if nx & p != 0 {
                let top = x + oy1;
                let (a, c) = pair(buffer[x], buffer[top]);
                buffer[x] = a;
                buffer[top] = c;
            }
            y += oy2;
        }
        if ny & p != 0 {
            let mut x = y;
            let end_x = y + step * (nx - p2);
            while x <= end_x {
                let right = x + ox1;
                let (a, b) = pair(buffer[x], buffer[right]);
                buffer[x] = a;
                buffer[right] = b;
                x += ox2;
            }
        }
        p = p2;
        p2 <<= 1;
    }
}

/// The mean and difference of two values below 2¹⁴.
#[inline(always)]
fn encode_14(a: u16, b: u16) -> (u16, u16) {
    let (a, b) = (a as i16, b as i16);
    (((a + b) >> 1) as u16, (a - b) as u16)
}

/// The mean and difference of two 16-bit values, modulo 2¹⁶.
#[inline(always)]
fn encode_16(a: u16, b: u16) -> (u16, u16) {
    const OFFSET: i32 = 1 << 15;
    const MASK: i32 = (1 << 16) - 1;
    let (a, b) = (i32::from(a), i32::from(b));
    let shifted = (a + OFFSET) & MASK;
    let mut mean = (shifted + b) >> 1;
    let difference = shifted - b;
    if difference < 0 {
        mean = (mean + OFFSET) & MASK;
    }
    (mean as u16, (difference & MASK) as u16)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::rng::Rng;
    use exr::prelude as x;

    /// The block of rows `0..lines` uncompressed, as the `exr` crate takes it.
    fn raw(channels: &[(String, &[f32], PixelType)], width: usize, lines: usize) -> Vec<u8> {
        let block = BlockIndex {
            layer: 0,
            level: exr::math::Vec2(0, 0),
            pixel_position: exr::math::Vec2(0, 0),
            pixel_size: exr::math::Vec2(width, lines),
        };
        super::super::block_bytes(channels, width, block)
    }

    /// Blocks of textures, noise, flat areas, a half channel and odd sizes, compressed by us,
    /// decompress through the `exr` crate's PIZ decoder to exactly their samples, within a few
    /// bytes of the size the `exr` crate's own coder makes.
    #[test]
    fn our_blocks_decode_by_the_exr_crate_to_their_samples() {
        let mut rng = Rng(5);
        for (width, lines) in [(1, 1), (7, 3), (61, 32), (128, 32), (33, 17)] {
            let n = width * lines;
            let noise: Vec<f32> = (0..n).map(|_| rng.gaussian()).collect();
            let texture: Vec<f32> = (0..n).map(|p| ((p % width) as f32 * 0.3).sin() * 0.5 + 0.5).collect();
            let flat = vec![0.25f32; n];
            let zeros = vec![0.0f32; n];
            let small: Vec<f32> = (0..n).map(|p| (p % 5) as f32 * 1e-3).collect();
            let channels = [
                ("a".to_string(), noise.as_slice(), PixelType::Float),
                ("b".to_string(), texture.as_slice(), PixelType::Half),
                ("c".to_string(), flat.as_slice(), PixelType::Float),
                ("d".to_string(), zeros.as_slice(), PixelType::Half),
                ("e".to_string(), small.as_slice(), PixelType::Half),
                ("f".to_string(), texture.as_slice(), PixelType::Float),
            ];
            for subset in [0..6, 2..4, 3..4, 4..5] {
                let channels = &channels[subset];
                let header = super::super::scan_line_header(channels, width, lines, super::super::Compression::Piz);
                let expected = raw(channels, width, lines);
                let ours = compress(channels, width, 0, lines).expect("coded");
                let bounds = x::IntegerBounds::new((0, 0), (width, lines));
                let theirs =
                    x::Compression::PIZ.compress_image_section_to_le(&header, expected.clone(), bounds).unwrap();
                // A block as long as its raw bytes would be read as raw (it is then stored raw).
                assert_ne!(ours.len(), expected.len());
                let decoded =
                    x::Compression::PIZ.decompress_image_section_from_le(&header, ours.clone(), bounds, true).unwrap();
                assert_eq!(decoded, expected, "{width}×{lines}");
                if theirs.len() < expected.len() {
                    assert!(
                        ours.len() <= theirs.len() + 8,
                        "{width}×{lines}: {} bytes against {}",
                        ours.len(),
                        theirs.len()
                    );
                }
            }
        }
    }

    #[test]
    fn the_14_bit_and_16_bit_wavelets_are_inverted_by_openexrs_formulas() {
        let mut rng = Rng(9);
        for _ in 0..10_000 {
            let (a, b) = (rng.below(1 << 14) as u16, rng.below(1 << 14) as u16);
            let (l, h) = encode_14(a, b);
            let (l, h) = (l as i16 as i32, h as i16 as i32);
            let a2 = l + (h & 1) + (h >> 1);
            assert_eq!((a2 as u16, (a2 - h) as u16), (a, b));
            let (a, b) = (rng.below(1 << 16) as u16, rng.below(1 << 16) as u16);
            let (m, d) = encode_16(a, b);
            let (m, d) = (i32::from(m), i32::from(d));
            let b2 = (m - (d >> 1)) & 0xffff;
            let a2 = (d + b2 - (1 << 15)) & 0xffff;
            assert_eq!((a2 as u16, b2 as u16), (a, b));
        }
    }

    /// The used values' bitmap and ranks against a set written out again: every value used
    /// (each its own rank), all but one, and a few, 0 always counted as used.
    #[test]
    fn words_map_to_their_ranks_among_the_used_values() {
        let mut rng = Rng(4);
        let every: Vec<u16> = (0..=u16::MAX).collect();
        let all_but_one: Vec<u16> = every.iter().copied().filter(|v| *v != 40_000).collect();
        let few: Vec<u16> = (0..5000).map(|_| rng.below(300) as u16 * 7 + 1).collect();
        for (name, mut words) in [("every", every), ("all but one", all_but_one), ("few", few)] {
            for i in (1..words.len()).rev() {
                words.swap(i, rng.below(i as u64 + 1) as usize);
            }
            let mut used: Vec<u16> = words.clone();
            used.push(0);
            used.sort_unstable();
            used.dedup();
            let (bits, first, last) = bitmap(&words);
            for v in 1..=u16::MAX {
                let set = bits[usize::from(v >> 3)] & (1 << (v & 7)) != 0;
                assert_eq!(set, used.binary_search(&v).is_ok(), "{name}: value {v}");
            }
            assert_eq!((bits[0] & 1, bits[first] != 0, bits[last] != 0), (0, true, true), "{name}");
            let expected: Vec<u16> = words.iter().map(|w| used.binary_search(w).unwrap() as u16).collect();
            let largest = map_to_used_values(&mut words, &bits);
            assert_eq!((words, largest), (expected, (used.len() - 1) as u16), "{name}");
        }
    }
}
