//! Sums over each pixel's window, a band of rows at a time: what the S filter
//! ([`crate::denoise`]) and the separation ([`crate::separate`]) take of a pixel's
//! neighbourhood.
//!
//! The noise-aware estimate is streamed: each strip of output rows reads its rows of the inputs
//! and a halo around them, and makes nothing the size of the image that is not an output. A
//! [`Band`] is such rows of some planes; [`box_sums`] reads a band and gives rows inside it.
//!
//! Sums are direct (columns, then rows), never running: a running sum keeps the rounding
//! residue of every large value it has seen, and next to a bright edge that residue can
//! outweigh a flat region's whole window. Planes are summed one at a time over contiguous rows,
//! so the compiler vectorises both directions.

use std::ops::Range;

/// The window is `2 · RADIUS + 1` pixels square (5 × 5: measured best of 3, 5 and 7 on the
/// generated sets at every noise level from 0.0005 to 0.01).
pub const RADIUS: usize = 2;

/// Rows `rows` of some planes of an image `width × height`: each plane holds just those rows.
pub(crate) struct Band<P> {
    pub(crate) width: usize,
    pub(crate) height: usize,
    pub(crate) rows: Range<usize>,
    pub(crate) planes: Vec<P>,
}

impl<P> Band<P> {
    /// Where the image's pixel `p` (one of `rows`) is in each plane.
    pub(crate) fn index(&self, p: usize) -> usize {
        p - self.rows.start * self.width
    }

    /// The image's pixel indices this band holds.
    pub(crate) fn pixels(&self) -> Range<usize> {
        self.rows.start * self.width..self.rows.end * self.width
    }
}

/// A plane's values, owned or borrowed.
pub(crate) trait Plane {
    type Value: Copy;
    fn values(&self) -> &[Self::Value];
}

impl<T: Copy> Plane for Vec<T> {
    type Value = T;
    fn values(&self) -> &[T] {
        self
    }
}

impl<T: Copy> Plane for &[T] {
    type Value = T;
    fn values(&self) -> &[T] {
        self
    }
}

impl<P: Plane> Band<P> {
    /// Plane `plane` at the image's pixel `p`.
    pub(crate) fn at(&self, plane: usize, p: usize) -> P::Value {
        self.planes[plane].values()[self.index(p)]
    }

    /// Plane `plane` over `rows` (some of the band's).
    pub(crate) fn rows_of(&self, plane: usize, rows: &Range<usize>) -> &[P::Value] {
        &self.planes[plane].values()[self.index(rows.start * self.width)..][..rows.len() * self.width]
    }
}

impl<'a> Band<&'a [f32]> {
    /// Rows `rows` of full-size planes, borrowed.
    pub(crate) fn of(planes: &[&'a [f32]], width: usize, height: usize, rows: Range<usize>) -> Self {
        let span = rows.start * width..rows.end * width;
        Band { width, height, planes: planes.iter().map(|p| &p[span.clone()]).collect(), rows }
    }
}

impl Band<Vec<f32>> {
    /// The same band, borrowed.
    pub(crate) fn borrowed(&self) -> Band<&[f32]> {
        let planes = self.planes.iter().map(Vec::as_slice).collect();
        Band { width: self.width, height: self.height, rows: self.rows.clone(), planes }
    }
}

/// `rows` widened by `by` rows each side, within an image `height` rows high.
pub(crate) fn around(rows: &Range<usize>, by: usize, height: usize) -> Range<usize> {
    rows.start.saturating_sub(by)..(rows.end + by).min(height)
}

/// A band of `planes` planes over `rows`, each pixel's values from `sample(p)` (the image's
/// pixel index).
pub(crate) fn sampled<const Q: usize>(
    width: usize,
    height: usize,
    rows: Range<usize>,
    mut sample: impl FnMut(usize) -> [f64; Q],
) -> Band<Vec<f64>> {
    let span = rows.start * width..rows.end * width;
    let mut planes: Vec<Vec<f64>> = (0..Q).map(|_| Vec::with_capacity(span.len())).collect();
    for p in span {
        for (plane, v) in planes.iter_mut().zip(sample(p)) {
            plane.push(v);
        }
    }
    Band { width, height, rows, planes }
}

/// For each pixel of `rows`, each plane of `samples` summed over the pixel's window (clipped to
/// the image). `samples` must hold `rows` and [`RADIUS`] rows around them (clipped).
pub(crate) fn box_sums(samples: &Band<Vec<f64>>, rows: Range<usize>) -> Band<Vec<f64>> {
    let (width, height) = (samples.width, samples.height);
    assert!(
        samples.rows.start <= rows.start.saturating_sub(RADIUS) && samples.rows.end >= (rows.end + RADIUS).min(height),
        "box sums of rows {rows:?} need samples around them, not {:?}",
        samples.rows
    );
    let mut columns = vec![0.0f64; width];
    let planes = samples
        .planes
        .iter()
        .map(|plane| {
            let mut out = vec![0.0f64; rows.len() * width];
            for (y, line) in rows.clone().zip(out.chunks_exact_mut(width.max(1))) {
                columns.fill(0.0);
                for v in around(&(y..y + 1), RADIUS, height) {
                    let source = &plane[(v - samples.rows.start) * width..][..width];
                    columns.iter_mut().zip(source).for_each(|(c, s)| *c += s);
                }
                row_sums(&columns, line);
            }
            out
        })
        .collect();
    Band { width, height, rows, planes }
}

/// `out[x]`: the sum of `columns` over `x`'s window, left to right from 0 (as every window is
/// summed, so interior and edge pixels round alike).
fn row_sums(columns: &[f64], out: &mut [f64]) {
    let width = columns.len();
    let edge = |x: usize| columns[x.saturating_sub(RADIUS)..(x + RADIUS + 1).min(width)].iter().fold(0.0, |s, v| s + v);
    if width <= 2 * RADIUS {
        out.iter_mut().enumerate().for_each(|(x, o)| *o = edge(x));
        return;
    }
    let interior = width - 2 * RADIUS;
    let (a, b, c, d, e) = (
        &columns[..interior],
        &columns[1..][..interior],
        &columns[2..][..interior],
        &columns[3..][..interior],
        &columns[4..][..interior],
    );
    for (x, o) in out[RADIUS..][..interior].iter_mut().enumerate() {
        *o = 0.0 + a[x] + b[x] + c[x] + d[x] + e[x];
    }
    for x in (0..RADIUS).chain(width - RADIUS..width) {
        out[x] = edge(x);
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::rng::Rng;

    #[test]
    fn box_sums_match_a_direct_sum_at_every_edge_and_band() {
        let mut rng = Rng(5);
        for (width, height) in [(1usize, 1usize), (3, 2), (5, 9), (13, 40)] {
            let values: Vec<f64> = (0..width * height).map(|_| f64::from(rng.uniform())).collect();
            for rows in [0..height, height / 2..height, 0..height.div_ceil(3)] {
                let samples = sampled(width, height, around(&rows, RADIUS, height), |p| [values[p], -values[p]]);
                let sums = box_sums(&samples, rows.clone());
                for y in rows.clone() {
                    for x in 0..width {
                        let mut want = 0.0f64;
                        for v in around(&(y..y + 1), RADIUS, height) {
                            for u in x.saturating_sub(RADIUS)..(x + RADIUS + 1).min(width) {
                                want += values[v * width + u];
                            }
                        }
                        let p = y * width + x;
                        assert!((sums.at(0, p) - want).abs() < 1e-12, "{width}×{height} at {x},{y}");
                        assert_eq!(sums.at(1, p), -sums.at(0, p));
                    }
                }
            }
        }
    }
}
