//! Sums over each pixel's window: what the S filter ([`crate::denoise`]) and the separation
//! ([`crate::separate`]) take of a pixel's neighbourhood.
//!
//! The noise-aware estimate is streamed: each strip of output rows reads its rows of the inputs
//! and a halo around them, and makes nothing the size of the image that is not an output. A
//! [`Band`] is such rows of some planes; [`box_sums`] reads a band and gives rows inside it.
//! Within a strip, [`RowSums`] sums a row at a time as its samples come in, and [`RowRing`]
//! keeps the few rows a later stage still reads, so a chain of windowed stages (the S filter's
//! two steps) runs in cache.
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
    /// Plane `plane` at the image's pixel `p` (the tests' reference reads).
    #[cfg(test)]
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
                let row = |v: usize| &plane[(v - samples.rows.start) * width..][..width];
                window_sum(around(&(y..y + 1), RADIUS, height).map(row), &mut columns, line);
            }
            out
        })
        .collect();
    Band { width, height, rows, planes }
}

/// Window sums streamed down an image: sample rows go in top to bottom, and a row's sums come
/// out as soon as the last row its window reaches is in. Only the window's `2 · RADIUS + 1`
/// sample rows are kept, so a filter made of such stages ([`crate::denoise`]) works in a few
/// rows of cache: summed a band at a time, a 64-row strip's samples and sums were tens of
/// megabytes, each written once and read once from memory, in buffers the kernel zeroed first.
///
/// A row holds `planes` planes of `width` values, plane `q` at `q · width`.
pub(crate) struct RowSums {
    width: usize,
    height: usize,
    planes: usize,
    /// The rows whose sums are wanted, and the next of them to come out.
    wanted: Range<usize>,
    next: usize,
    /// Sample rows from `around(wanted, RADIUS)`'s start up to (not including) `pushed` are in;
    /// row `v` is kept at slot `v % (2 · RADIUS + 1)`.
    pushed: usize,
    ring: Vec<f64>,
    columns: Vec<f64>,
    /// The last row summed.
    sums: Vec<f64>,
}

impl RowSums {
    const SLOTS: usize = 2 * RADIUS + 1;

    /// Sums of `planes` planes over the rows `wanted` of an image `width × height`; the
    /// samples go in over `around(wanted, RADIUS, height)`.
    pub(crate) fn new(width: usize, height: usize, wanted: Range<usize>, planes: usize) -> Self {
        let pushed = around(&wanted, RADIUS, height).start;
        let (ring, sums) = (vec![0.0; Self::SLOTS * planes * width], vec![0.0; planes * width]);
        RowSums { width, height, planes, next: wanted.start, wanted, pushed, ring, columns: vec![0.0; width], sums }
    }

    /// Whether sample rows are still to come (they go in over `around(wanted, RADIUS)`).
    pub(crate) fn needs_samples(&self) -> bool {
        self.pushed < around(&self.wanted, RADIUS, self.height).end
    }

    /// The next sample row, filled by `fill(row, samples)` (its planes, zeroed or stale).
    pub(crate) fn push_with(&mut self, fill: impl FnOnce(usize, &mut [f64])) {
        let row = self.pushed;
        debug_assert!(self.needs_samples(), "sample row {row} is past the window");
        let size = self.planes * self.width;
        fill(row, &mut self.ring[row % Self::SLOTS * size..][..size]);
        self.pushed += 1;
    }

    /// The next row whose sums are due and whose window's samples are all in.
    pub(crate) fn ready(&self) -> Option<usize> {
        let due = self.next < self.wanted.end;
        (due && self.pushed >= (self.next + RADIUS + 1).min(self.height)).then_some(self.next)
    }

    /// Sum the row [`Self::ready`] names (then read by [`Self::sums`]; [`window_sum`]).
    pub(crate) fn sum_next(&mut self) {
        let (width, size) = (self.width, self.planes * self.width);
        let window = around(&(self.next..self.next + 1), RADIUS, self.height);
        debug_assert!(
            self.ready().is_some() && window.start + Self::SLOTS >= self.pushed,
            "row {} is not in",
            self.next
        );
        for q in 0..self.planes {
            let rows = window.clone().map(|v| &self.ring[v % Self::SLOTS * size + q * width..][..width]);
            window_sum(rows, &mut self.columns, &mut self.sums[q * width..][..width]);
        }
        self.next += 1;
    }

    /// The planes of the row last summed.
    pub(crate) fn sums(&self) -> &[f64] {
        &self.sums
    }
}

/// The last rows of some stage of a streamed filter, kept for the stages that read them a few
/// rows later: row `y` at slot `y % slots`, tagged so that reading a row overwritten or never
/// written fails instead of reading another row's values.
pub(crate) struct RowRing<T> {
    size: usize,
    rows: Vec<Option<usize>>,
    values: Vec<T>,
}

impl<T: Copy + Default> RowRing<T> {
    /// `slots` rows of `size` values.
    pub(crate) fn new(slots: usize, size: usize) -> Self {
        RowRing { size, rows: vec![None; slots], values: vec![T::default(); slots * size] }
    }

    /// Row `y`'s values to write (stale until written).
    pub(crate) fn row_mut(&mut self, y: usize) -> &mut [T] {
        let slot = y % self.rows.len();
        self.rows[slot] = Some(y);
        &mut self.values[slot * self.size..][..self.size]
    }

    /// Row `y`'s values.
    pub(crate) fn row(&self, y: usize) -> &[T] {
        let slot = y % self.rows.len();
        assert_eq!(self.rows[slot], Some(y), "row {y} is no longer (or not yet) kept");
        &self.values[slot * self.size..][..self.size]
    }
}

/// One row of one plane's window sums, from the window's `rows` of samples (top to bottom):
/// columns summed from 0 down the rows, then across ([`row_sums`]): the order every window is
/// summed in, so interior and edge pixels, and either way of summing, round alike.
fn window_sum<'a>(mut rows: impl Iterator<Item = &'a [f64]>, columns: &mut [f64], out: &mut [f64]) {
    let full: [Option<&[f64]>; 2 * RADIUS + 1] = std::array::from_fn(|_| rows.next());
    match (full, rows.next()) {
        // A whole window's rows (all but the image's edge rows): summed in one pass, each
        // column from 0 down the rows as below.
        ([Some(a), Some(b), Some(c), Some(d), Some(e)], None) => {
            let width = columns.len();
            let (a, b, c, d, e) = (&a[..width], &b[..width], &c[..width], &d[..width], &e[..width]);
            for (x, column) in columns.iter_mut().enumerate() {
                *column = 0.0 + a[x] + b[x] + c[x] + d[x] + e[x];
            }
        }
        (full, rest) => {
            columns.fill(0.0);
            for source in full.into_iter().flatten().chain(rest).chain(rows) {
                columns.iter_mut().zip(source).for_each(|(c, s)| *c += s);
            }
        }
    }
    row_sums(columns, out);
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
                let near = around(&rows, RADIUS, height);
                let span = &values[near.start * width..near.end * width];
                let planes = vec![span.to_vec(), span.iter().map(|v| -v).collect()];
                let samples = Band { width, height, rows: near, planes };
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
