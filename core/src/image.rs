//! Planar float images: one `Vec<f32>` per channel, the layout the kernels stream through.

use rayon::prelude::*;

/// A planar image: `channels[c][y * width + x]`.
#[derive(Debug, Clone, PartialEq)]
pub struct Image {
    /// Width in pixels.
    pub width: usize,
    /// Height in pixels.
    pub height: usize,
    /// One plane per channel, each `width * height` long.
    pub channels: Vec<Vec<f32>>,
}

impl Image {
    /// An image of `channel_count` planes filled with zeros.
    pub fn zeros(width: usize, height: usize, channel_count: usize) -> Self {
        // Each plane allocated zeroed (the allocator's fresh, untouched pages), not cloned from
        // the first: `vec![plane; n]` would copy the zeros into every other plane.
        Image { width, height, channels: (0..channel_count).map(|_| vec![0.0; width * height]).collect() }
    }

    /// Number of pixels in one plane.
    pub fn pixel_count(&self) -> usize {
        self.width * self.height
    }

    /// `self += gain ⊙ other`, channel by channel (`gain` has one entry per channel).
    pub fn add_scaled(&mut self, other: &Image, gain: &[f32]) {
        assert_eq!((self.width, self.height), (other.width, other.height), "image sizes differ");
        for ((dst, src), g) in self.channels.iter_mut().zip(&other.channels).zip(gain) {
            for (d, s) in dst.iter_mut().zip(src) {
                *d += g * s;
            }
        }
    }

    /// Every channel multiplied by `gain`.
    pub fn scaled(mut self, gain: f32) -> Self {
        for plane in &mut self.channels {
            for v in plane.iter_mut() {
                *v *= gain;
            }
        }
        self
    }

    /// How many samples are NaN or infinite, and the first such pixel `(x, y)` in scanline order.
    pub fn non_finite(&self) -> (usize, Option<(usize, usize)>) {
        self.count_where(|v| !v.is_finite())
    }

    /// How many samples `matches`, and the first such pixel `(x, y)` in scanline order.
    pub fn count_where(&self, matches: impl Fn(f32) -> bool + Sync) -> (usize, Option<(usize, usize)>) {
        // Planes scanned at once: what a frame's checks cost before the solve can start.
        let per_plane: Vec<(usize, Option<usize>)> = self
            .channels
            .par_iter()
            .map(|plane| {
                let mut hits = plane.iter().enumerate().filter(|(_, v)| matches(**v)).map(|(i, _)| i);
                let first = hits.next();
                (first.map_or(0, |_| 1 + hits.count()), first)
            })
            .collect();
        let count = per_plane.iter().map(|(count, _)| count).sum::<usize>();
        let first = per_plane.iter().filter_map(|(_, first)| *first).min();
        let width = self.width.max(1);
        (count, first.map(|i| (i % width, i / width)))
    }
}

/// Cut several planes into aligned chunks of `chunk` pixels: element `j` of the result holds
/// chunk `j` of every plane, in order, ready to hand to one parallel work item.
pub(crate) fn chunk_planes_mut<'a>(
    planes: impl Iterator<Item = &'a mut Vec<f32>>,
    chunk: usize,
) -> Vec<Vec<&'a mut [f32]>> {
    let mut chunks: Vec<Vec<&mut [f32]>> = Vec::new();
    for plane in planes {
        for (j, slice) in plane.chunks_mut(chunk).enumerate() {
            if chunks.len() <= j {
                chunks.push(Vec::new());
            }
            chunks[j].push(slice);
        }
    }
    chunks
}

/// The pixels `start..start + len` of each plane.
pub(crate) fn window<'a, T>(planes: &[&'a [T]], start: usize, len: usize) -> Vec<&'a [T]> {
    planes.iter().map(|p| &p[start..start + len]).collect()
}
