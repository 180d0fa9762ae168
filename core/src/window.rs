//! Sums over each pixel's window: what the S filter ([`crate::denoise`]) and the separation
//! ([`crate::separate`]) take of a pixel's neighbourhood.
//!
//! The noise-aware estimate is streamed: each strip of output rows reads its rows of the inputs
//! and a halo around them, and makes nothing the size of the image that is not an output. A
//! strip is worked a [`Tile`] of columns at a time (with a halo of columns), and a [`Band`] is
//! such rows of some planes across a tile. Within a tile, [`RowSums`] sums a row at a time as
//! a stage pushes its samples in, [`HeldSums`] the rows that are already somewhere, where they
//! are (weighted, where some pixels are left out), and [`RowRing`] keeps the few rows a later
//! stage still reads, so a chain of windowed stages (the S filter's two steps, then
//! the separation's deviations) runs in a few rows of cache: a tile's, not the image's.
//!
//! Sums are direct (columns, then rows), never running: a running sum keeps the rounding
//! residue of every large value it has seen, and next to a bright edge that residue can
//! outweigh a flat region's whole window. Planes are summed one at a time over contiguous rows,
//! so the compiler vectorises both directions.
//!
//! Sums are f32: each is of 25 terms (counts, exact; values and variances; the S filter's
//! products of deviations from the window's own mean, all of one sign, so nothing cancels), and
//! f32's 1e-7 of them is far below any noise the estimate is told of, at half the bytes and twice
//! the lanes of f64. What is made of them stays of their precision: the S filter's window
//! statistics, whitening and solves are f32 lanes too (`crate::denoise`), only the windows it
//! gathers for the eigen-decomposition go on in f64.

use std::ops::Range;

use crate::recycle::{keep, stale, Buffer};

/// The window is `2 · RADIUS + 1` pixels square (5 × 5: measured best of 3, 5 and 7 on the
/// generated sets at every noise level from 0.0005 to 0.01).
pub const RADIUS: usize = 2;

/// The columns of an image that a tile of a strip covers: the estimate works a tile at a time
/// (each tile's rows are a few kilobytes, so the rows a chain of windowed stages keeps stay in
/// the core's own cache), reading row `y` of an image `stride` pixels wide at
/// [`Self::pixels`].
#[derive(Clone, Debug, PartialEq, Eq)]
pub(crate) struct Columns {
    pub(crate) stride: usize,
    pub(crate) range: Range<usize>,
}

impl Columns {
    /// Every column of an image `width` wide.
    #[cfg(test)]
    pub(crate) fn whole(width: usize) -> Self {
        Columns { stride: width, range: 0..width }
    }

    /// The tile's width.
    pub(crate) fn width(&self) -> usize {
        self.range.len()
    }

    /// Row `y`'s pixels of the tile, as the image's planes index them.
    pub(crate) fn pixels(&self, y: usize) -> Range<usize> {
        y * self.stride + self.range.start..y * self.stride + self.range.end
    }
}

/// Rows `rows` of some planes of a tile `width` wide of an image `height` rows high: each plane
/// holds just those rows, a row every `stride` values from `offset` (the image's rows, borrowed,
/// or the tile's own, made for it).
pub(crate) struct Band<P> {
    pub(crate) width: usize,
    pub(crate) height: usize,
    pub(crate) rows: Range<usize>,
    pub(crate) planes: Vec<P>,
    stride: usize,
    offset: usize,
}

/// A plane's values, owned or borrowed.
pub(crate) trait Plane {
    type Value: Copy;
    fn values(&self) -> &[Self::Value];
}

impl Plane for Buffer {
    type Value = f32;
    fn values(&self) -> &[f32] {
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
    /// Plane `plane`'s row `y` (one of `rows`) across the tile.
    #[inline(always)]
    pub(crate) fn line(&self, plane: usize, y: usize) -> &[P::Value] {
        &self.planes[plane].values()[(y - self.rows.start) * self.stride + self.offset..][..self.width]
    }
}

impl<'a> Band<&'a [f32]> {
    /// Rows `rows` of full-size planes of an image `height` rows high, borrowed, over the tile
    /// `columns`.
    pub(crate) fn of(planes: &[&'a [f32]], columns: &Columns, height: usize, rows: Range<usize>) -> Self {
        let span = rows.start * columns.stride..rows.end * columns.stride;
        Band {
            width: columns.width(),
            height,
            planes: planes.iter().map(|p| &p[span.clone()]).collect(),
            rows,
            stride: columns.stride,
            offset: columns.range.start,
        }
    }
}

impl Band<Buffer> {
    /// Planes made for rows `rows` of the tile `columns` (a row every tile width).
    pub(crate) fn made(planes: Vec<Buffer>, columns: &Columns, height: usize, rows: Range<usize>) -> Self {
        let width = columns.width();
        debug_assert!(planes.iter().all(|plane| plane.len() == rows.len() * width), "the planes are not the rows");
        Band { width, height, rows, planes, stride: width, offset: 0 }
    }

    /// Per pixel of `rows` of the tile `columns` of an image `height` rows high, its weight in
    /// the windows (one plane): 1 for a pixel they count, 0 for one in `unusable` (clipped, or
    /// no light), which they leave out. As numbers, not flags, so the loops that weight samples
    /// by them vectorise.
    #[inline(always)]
    pub(crate) fn weights(unusable: Option<&[bool]>, columns: &Columns, height: usize, rows: Range<usize>) -> Self {
        let width = columns.width();
        let mut plane = stale(rows.len() * width);
        match unusable {
            Some(unusable) => {
                for (line, y) in plane.chunks_exact_mut(width.max(1)).zip(rows.clone()) {
                    let flags = &unusable[columns.pixels(y)];
                    line.iter_mut().zip(flags).for_each(|(w, u)| *w = if *u { 0.0 } else { 1.0 });
                }
            }
            None => plane.fill(1.0),
        }
        Band::made(vec![plane], columns, height, rows)
    }

    /// The band's planes kept for a later strip ([`crate::recycle`]).
    pub(crate) fn recycle(self) {
        self.planes.into_iter().for_each(keep);
    }
}

/// Rows of three planes of an image, a row of one plane at a time: what the separation reads
/// `S` from (a [`Band`] of the reflectance, or the S filter's output, [`StripRows`]).
pub(crate) trait Rows {
    fn width(&self) -> usize;
    fn height(&self) -> usize;
    /// Plane `plane`'s row `y` (one the rows hold).
    fn row(&self, plane: usize, y: usize) -> &[f32];
}

impl<P: Plane<Value = f32>> Rows for Band<P> {
    fn width(&self) -> usize {
        self.width
    }

    fn height(&self) -> usize {
        self.height
    }

    fn row(&self, plane: usize, y: usize) -> &[f32] {
        self.line(plane, y)
    }
}

/// Where the S filter takes each row's noise variances from, a row at a time: three planes of a
/// tile's width (plane `c` at `c · width` of a row).
pub(crate) trait NoiseRows {
    /// Whether every variance is 0, so the filter is the identity (false where that cannot be
    /// told without making them: the filter then finds it out pixel by pixel).
    fn none(&self) -> bool;
    /// Row `y`'s variances into `out` (three planes of the tile's width).
    fn row_into(&self, y: usize, out: &mut [f32]);
}

impl NoiseRows for Band<&[f32]> {
    fn none(&self) -> bool {
        !self.planes.iter().any(|plane| plane.iter().any(|v| *v > 0.0))
    }

    fn row_into(&self, y: usize, out: &mut [f32]) {
        for (c, line) in out.chunks_exact_mut(self.width.max(1)).take(3).enumerate() {
            line.copy_from_slice(self.line(c, y));
        }
    }
}

/// A tile's rows of three planes over `near` (a strip's rows and the halo around them): the S
/// filter's output, written a row at a time and read a row at a time by the separation, in
/// planes of the tile's width (its own columns then go to the estimate's output,
/// [`Tile::copy_out`]).
pub(crate) struct StripRows {
    width: usize,
    height: usize,
    near: Range<usize>,
    planes: [Buffer; 3],
}

impl StripRows {
    /// Rows `near` of a tile `width` wide of an image `height` rows high (stale until written).
    pub(crate) fn new(width: usize, height: usize, near: Range<usize>) -> Self {
        let planes = std::array::from_fn(|_| stale(near.len() * width));
        StripRows { width, height, near, planes }
    }

    /// The rows held.
    pub(crate) fn near(&self) -> &Range<usize> {
        &self.near
    }

    /// Where row `y` starts in the planes.
    fn start(&self, y: usize) -> usize {
        assert!(self.near.contains(&y), "row {y} is not among {:?}", self.near);
        (y - self.near.start) * self.width
    }

    /// Row `y` of each plane, to write.
    pub(crate) fn line_mut(&mut self, y: usize) -> [&mut [f32]; 3] {
        let (start, width) = (self.start(y), self.width);
        let [red, green, blue] = self.planes.each_mut().map(|plane| &mut plane[start..]);
        [&mut red[..width], &mut green[..width], &mut blue[..width]]
    }
}

impl Drop for StripRows {
    fn drop(&mut self) {
        self.planes.iter_mut().for_each(|buffer| keep(std::mem::take(buffer)));
    }
}

impl Rows for StripRows {
    fn width(&self) -> usize {
        self.width
    }

    fn height(&self) -> usize {
        self.height
    }

    fn row(&self, plane: usize, y: usize) -> &[f32] {
        &self.planes[plane][self.start(y)..][..self.width]
    }
}

/// Columns per tile, at most: the rows that the estimate's chain of windowed stages keeps (253
/// rows of planes: five of each stage's window, nine of the moments) are then ~1.3 MB for a
/// thread, about its core's own cache, where a 4K frame's were ~4 MB, read back from the shared
/// cache (simulated with a 1.25 MB cache, a 3840-wide band's misses fell by 63%, for 1% more
/// instructions). Each tile reads a halo of columns each side of its own, so narrower tiles
/// repeat more work: tiles of 1280 and 960 were the fastest on a Xeon, 640 slower again; a 4K
/// frame is three tiles.
pub(crate) const TILE_COLUMNS: usize = 1280;

/// One tile of a strip: its own columns, which it writes, and those it reads (`columns`: its
/// own and a halo each side, within the image).
#[derive(Clone, Debug, PartialEq, Eq)]
pub(crate) struct Tile {
    pub(crate) own: Range<usize>,
    pub(crate) columns: Columns,
}

impl Tile {
    /// The tiles of an image `width` wide, in order, each reading at least `halo` columns each
    /// side of its own: `width` in tiles of at most `columns` (see [`TILE_COLUMNS`]) own
    /// columns, of equal widths (give or take one).
    pub(crate) fn split(width: usize, halo: usize, columns: usize) -> Vec<Tile> {
        let count = width.div_ceil(columns.max(1)).max(1);
        (0..count)
            .map(|k| {
                let own = k * width / count..(k + 1) * width / count;
                let mut range = around(&own, halo, width);
                // Starting on a whole vector, and widened to whole vectors where the image has
                // the columns: a row's loops then end with no pixels left over, a pixel at a
                // time, and an image's rows (a multiple of the lanes wide, on a cache line)
                // are read a cache line at a time.
                range.start -= range.start % LANES;
                let whole = range.len().next_multiple_of(LANES).min(width);
                range.end = (range.start + whole).min(width);
                range.start = range.end - whole;
                Tile { own, columns: Columns { stride: width, range } }
            })
            .collect()
    }

    /// The own columns among the tile's (tile-local).
    pub(crate) fn local(&self) -> Range<usize> {
        self.own.start - self.columns.range.start..self.own.end - self.columns.range.start
    }

    /// The own columns of `line` (the tile's row `y` of a strip `rows`) into `out`, the strip's
    /// rows of an image's plane.
    #[inline(always)]
    pub(crate) fn copy_out(&self, line: &[f32], rows: &Range<usize>, y: usize, out: &mut [f32]) {
        out[self.out(rows, y)].copy_from_slice(&line[self.local()]);
    }

    /// Where the own columns of row `y` of a strip `rows` are in the strip's rows of an image's
    /// plane.
    pub(crate) fn out(&self, rows: &Range<usize>, y: usize) -> Range<usize> {
        let start = (y - rows.start) * self.columns.stride + self.own.start;
        start..start + self.own.len()
    }
}

/// The widest vectors' f32 lanes (AVX-512's sixteen).
const LANES: usize = 16;

/// `rows` widened by `by` rows each side, within an image `height` rows high.
pub(crate) fn around(rows: &Range<usize>, by: usize, height: usize) -> Range<usize> {
    rows.start.saturating_sub(by)..(rows.end + by).min(height)
}

/// Both rows cut to `width` (so the compiler knows every index below it is in).
#[inline(always)]
fn cut<'a>((w, v): (&'a [f32], &'a [f32]), width: usize) -> (&'a [f32], &'a [f32]) {
    (&w[..width], &v[..width])
}

/// Where a window-summing stage is as its sample rows go in top to bottom: rows go in over
/// `around(wanted, RADIUS)`, and a wanted row's sums are due as soon as the last row its window
/// reaches is in.
struct Progress {
    height: usize,
    /// The rows whose sums are wanted, and the next of them to come out.
    wanted: Range<usize>,
    next: usize,
    /// Sample rows from `around(wanted, RADIUS)`'s start up to (not including) `pushed` are in.
    pushed: usize,
}

impl Progress {
    fn new(height: usize, wanted: Range<usize>) -> Self {
        let pushed = around(&wanted, RADIUS, height).start;
        Progress { height, next: wanted.start, wanted, pushed }
    }

    fn needs_samples(&self) -> bool {
        self.pushed < around(&self.wanted, RADIUS, self.height).end
    }

    /// The next sample row, now in.
    fn push(&mut self) -> usize {
        debug_assert!(self.needs_samples(), "sample row {} is past the window", self.pushed);
        self.pushed += 1;
        self.pushed - 1
    }

    fn ready(&self) -> Option<usize> {
        let due = self.next < self.wanted.end;
        (due && self.pushed >= (self.next + RADIUS + 1).min(self.height)).then_some(self.next)
    }

    /// The sample rows of the window of the row [`Self::ready`] names, whose sums the caller
    /// makes now: the row after it is the next due. Its rows are the last `SLOTS` in at most
    /// (a ring of them has not overwritten one).
    fn sum_next(&mut self) -> Range<usize> {
        debug_assert!(self.ready().is_some(), "row {} is not in", self.next);
        let window = around(&(self.next..self.next + 1), RADIUS, self.height);
        debug_assert!(window.start + SLOTS >= self.pushed, "row {} is overwritten", window.start);
        self.next += 1;
        window
    }
}

/// Window sums streamed down an image, of sample rows a stage makes and pushes into the sums'
/// own ring: a row's sums come out as soon as the last row its window reaches is in. Only the
/// window's `2 · RADIUS + 1` sample rows are kept, so a filter made of such stages
/// ([`crate::denoise`]) works in a few rows of cache: summed a band at a time, a 64-row strip's
/// samples and sums were tens of megabytes, each written once and read once from memory, in
/// buffers the kernel zeroed first. (Rows that are already somewhere are summed where they
/// are: [`HeldSums`].)
///
/// A row holds `planes` planes of `width` values, plane `q` at `q · width`.
pub(crate) struct RowSums {
    width: usize,
    planes: usize,
    progress: Progress,
    /// Sample row `v` at slot `v % (2 · RADIUS + 1)`.
    ring: Buffer,
    columns: Buffer,
    /// The last row summed.
    sums: Buffer,
}

/// The window's sample rows a [`RowSums`] keeps.
const SLOTS: usize = 2 * RADIUS + 1;

impl RowSums {
    /// Sums of `planes` planes over the rows `wanted` of an image `width × height`, of sample
    /// rows pushed into a ring ([`Self::push`]) over `around(wanted, RADIUS, height)`.
    pub(crate) fn new(width: usize, height: usize, wanted: Range<usize>, planes: usize) -> Self {
        // Stale: each sample row is filled before it is summed, each sum row written whole.
        let (ring, sums, columns) = (stale(SLOTS * planes * width), stale(planes * width), stale(width));
        RowSums { width, planes, progress: Progress::new(height, wanted), ring, columns, sums }
    }

    /// The next sample row and its planes (zeroed or stale), for the caller to fill before it
    /// asks for sums: a slot, not a closure, so the filling inlines where it is called.
    #[inline(always)]
    pub(crate) fn push(&mut self) -> (usize, &mut [f32]) {
        let row = self.progress.push();
        let size = self.planes * self.width;
        (row, &mut self.ring[row % SLOTS * size..][..size])
    }

    /// The next row whose sums are due and whose window's samples are all in.
    pub(crate) fn ready(&self) -> Option<usize> {
        self.progress.ready()
    }

    /// Sum the row [`Self::ready`] names (then read by [`Self::sums`]; [`window_sum`]).
    #[inline(always)]
    pub(crate) fn sum_next(&mut self) {
        let mut sums = std::mem::take(&mut self.sums);
        self.sum_next_into(&mut sums);
        self.sums = sums;
    }

    /// Sum the row [`Self::ready`] names into `sums` (its planes, as [`Self::sums`] holds
    /// them), from the ring: for a stage that keeps the rows, with no copy.
    #[inline(always)]
    pub(crate) fn sum_next_into(&mut self, sums: &mut [f32]) {
        let (width, size) = (self.width, self.planes * self.width);
        let window = self.progress.sum_next();
        // The ring as a slice once, not through its `Deref` for each row of each plane.
        let (ring, columns): (&[f32], &mut [f32]) = (&self.ring, &mut self.columns);
        for q in 0..self.planes {
            let rows = window.clone().map(|v| &ring[v % SLOTS * size + q * width..][..width]);
            window_sum(rows, columns, &mut sums[q * width..][..width]);
        }
    }

    /// The planes of the row last summed.
    pub(crate) fn sums(&self) -> &[f32] {
        &self.sums
    }
}

impl Drop for RowSums {
    fn drop(&mut self) {
        [&mut self.ring, &mut self.sums, &mut self.columns].into_iter().for_each(|buffer| keep(std::mem::take(buffer)));
    }
}

/// [`RowSums`] of sample rows held elsewhere (an image's band, another stage's ring), read
/// where they are and weighted as they are summed by a band of per-pixel weights (1 for a pixel
/// a window counts, 0 for one it leaves out), whose own sums can be plane 0: the windows'
/// counts. Nothing is copied into a ring: copied first, the filter's moments and the
/// separation's window were eleven planes more written a row.
pub(crate) struct HeldSums {
    width: usize,
    planes: usize,
    progress: Progress,
    /// Whether plane 0's sums are the weights' (the counts).
    counted: bool,
    /// Per slot, the row whose weights were last looked at there, and whether every one was 1
    /// (the usual row: its sums need no weighting).
    every: [Option<(usize, bool)>; SLOTS],
    columns: Buffer,
    /// The last row summed.
    sums: Buffer,
}

impl HeldSums {
    /// Sums of `planes` planes over the rows `wanted` of an image `width × height`, of sample
    /// rows held elsewhere over `around(wanted, RADIUS, height)` ([`Self::sum_into`]). With
    /// `counted`, plane 0's sums are the weights' (the windows' counts).
    pub(crate) fn new(width: usize, height: usize, wanted: Range<usize>, planes: usize, counted: bool) -> Self {
        let (sums, columns) = (stale(planes * width), stale(width));
        HeldSums {
            width,
            planes,
            progress: Progress::new(height, wanted),
            counted,
            every: [None; SLOTS],
            columns,
            sums,
        }
    }

    /// Whether sample rows are still to come (they go in over `around(wanted, RADIUS)`).
    pub(crate) fn needs_samples(&self) -> bool {
        self.progress.needs_samples()
    }

    /// The next sample row is in, held by the caller; returns it.
    pub(crate) fn push(&mut self) -> usize {
        self.progress.push()
    }

    /// The next row whose sums are due and whose window's samples are all in.
    pub(crate) fn ready(&self) -> Option<usize> {
        self.progress.ready()
    }

    /// Sum the row [`Self::ready`] names into `sums` (or, with `None`, into [`Self::sums`]):
    /// plane `q`'s sample row `v` is `row(q, v)` (but a counted plane 0's), weighted by
    /// `weights`' row `v`. The sums of the same products pushed into a [`RowSums`], to the
    /// bit: each product made as a pushed sample would be, and none where every weight of the
    /// window is 1 (`1 · v` is `v`).
    #[inline(always)]
    pub(crate) fn sum_into<'a>(
        &mut self,
        weights: &Band<Buffer>,
        row: impl Fn(usize, usize) -> &'a [f32],
        sums: Option<&mut [f32]>,
    ) {
        let width = self.width;
        let window = self.progress.sum_next();
        // A loop, not `Iterator::all`: its `try_fold` was left a call (built for the baseline
        // CPU, the weights' test inside it).
        let mut every = true;
        for v in window.clone() {
            every &= self.every_weight_one(weights, v);
        }
        let mut own = std::mem::take(&mut self.sums);
        let sums = sums.unwrap_or(&mut own);
        let columns: &mut [f32] = &mut self.columns;
        for q in 0..self.planes {
            let out = &mut sums[q * width..][..width];
            if q == 0 && self.counted {
                window_sum(window.clone().map(|v| weights.line(0, v)), columns, out);
            } else if every {
                window_sum(window.clone().map(|v| row(q, v)), columns, out);
            } else {
                let rows = window.clone().map(|v| (weights.line(0, v), row(q, v)));
                weighted_window_sum(rows, columns, out);
            }
        }
        self.sums = own;
    }

    /// Whether every weight of `weights`' row `v` is 1, looked at once per row (inlined: left
    /// a call, its loop was built for the baseline CPU, 1.3% of the estimate).
    #[inline(always)]
    fn every_weight_one(&mut self, weights: &Band<Buffer>, v: usize) -> bool {
        let slot = v % SLOTS;
        match self.every[slot] {
            Some((row, every)) if row == v => every,
            _ => {
                // Every weight looked at, no early exit: a loop that vectorises.
                let every = weights.line(0, v).iter().fold(true, |every, w| every & (*w == 1.0));
                self.every[slot] = Some((v, every));
                every
            }
        }
    }

    /// The planes of the row last summed.
    pub(crate) fn sums(&self) -> &[f32] {
        &self.sums
    }
}

impl Drop for HeldSums {
    fn drop(&mut self) {
        [&mut self.sums, &mut self.columns].into_iter().for_each(|buffer| keep(std::mem::take(buffer)));
    }
}

/// The last rows of some stage of a streamed filter, kept for the stages that read them a few
/// rows later: row `y` at slot `y % slots`, tagged so that reading a row overwritten or never
/// written fails instead of reading another row's values.
pub(crate) struct RowRing {
    size: usize,
    rows: Vec<Option<usize>>,
    values: Buffer,
}

impl RowRing {
    /// `slots` rows of `size` values.
    pub(crate) fn new(slots: usize, size: usize) -> Self {
        RowRing { size, rows: vec![None; slots], values: stale(slots * size) }
    }

    /// Row `y`'s values to write (stale until written).
    pub(crate) fn row_mut(&mut self, y: usize) -> &mut [f32] {
        let slot = y % self.rows.len();
        self.rows[slot] = Some(y);
        &mut self.values[slot * self.size..][..self.size]
    }

    /// Row `y`'s values.
    pub(crate) fn row(&self, y: usize) -> &[f32] {
        let slot = y % self.rows.len();
        assert_eq!(self.rows[slot], Some(y), "row {y} is no longer (or not yet) kept");
        &self.values[slot * self.size..][..self.size]
    }
}

impl Drop for RowRing {
    fn drop(&mut self) {
        keep(std::mem::take(&mut self.values));
    }
}

/// One row of one plane's window sums, from the window's `rows` of samples (top to bottom):
/// columns summed from 0 down the rows, then across ([`row_sums`]): the order every window is
/// summed in, so interior and edge pixels, and either way of summing, round alike.
#[inline(always)]
fn window_sum<'a>(mut rows: impl Iterator<Item = &'a [f32]>, columns: &mut [f32], out: &mut [f32]) {
    // The window's rows taken one by one, not by `array::from_fn`, whose closure was left a
    // call (built for the baseline CPU, once per plane and row).
    let full: [Option<&[f32]>; 2 * RADIUS + 1] = [rows.next(), rows.next(), rows.next(), rows.next(), rows.next()];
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

/// [`window_sum`] of `weight · value`, from the window's rows of weights and values (top to
/// bottom), in the same order.
#[inline(always)]
fn weighted_window_sum<'a>(
    mut rows: impl Iterator<Item = (&'a [f32], &'a [f32])>,
    columns: &mut [f32],
    out: &mut [f32],
) {
    let width = columns.len();
    let whole = ([rows.next(), rows.next(), rows.next(), rows.next(), rows.next()], rows.next());
    if let ([Some(a), Some(b), Some(c), Some(d), Some(e)], None) = whole {
        let (a, b, c, d, e) = (cut(a, width), cut(b, width), cut(c, width), cut(d, width), cut(e, width));
        let weighted = |(w, v): (&[f32], &[f32]), x: usize| w[x] * v[x];
        for (x, column) in columns.iter_mut().enumerate() {
            *column = 0.0 + weighted(a, x) + weighted(b, x) + weighted(c, x) + weighted(d, x) + weighted(e, x);
        }
    } else {
        columns.fill(0.0);
        for (w, v) in whole.0.into_iter().flatten().chain(whole.1).chain(rows) {
            columns.iter_mut().zip(w.iter().zip(v)).for_each(|(c, (w, v))| *c += w * v);
        }
    }
    row_sums(columns, out);
}

/// `out[x]`: the sum of `columns` over `x`'s window, left to right from 0 (as every window is
/// summed, so interior and edge pixels round alike).
#[inline(always)]
fn row_sums(columns: &[f32], out: &mut [f32]) {
    let width = columns.len();
    let edge =
        |x: usize| columns[x.saturating_sub(RADIUS)..(x + RADIUS + 1).min(width)].iter().fold(0.0, |s, v| s + *v);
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

    /// Tiles cover every column once, in order; each reads at least the halo asked for each side
    /// of its own (within the image), in whole vectors where the image has the columns; and a
    /// tile's row goes to its own columns of the strip's rows, nowhere else.
    #[test]
    fn tiles_cover_each_column_once_and_read_their_halo() {
        for (width, halo, columns) in
            [(1, 10, 768), (37, 10, 5), (37, 2, 16), (100, 0, 7), (1920, 10, 768), (3840, 10, 768)]
        {
            let mut next = 0;
            for tile in Tile::split(width, halo, columns) {
                let (own, range) = (&tile.own, &tile.columns.range);
                assert!(own.start == next && !own.is_empty() && own.len() <= columns, "{width}: {tile:?}");
                next = own.end;
                assert!(range.start <= own.start.saturating_sub(halo) && range.end >= (own.end + halo).min(width));
                assert!(range.end <= width && (range.len() % LANES == 0 || range.len() == width), "{width}: {tile:?}");
                assert!(range.start % LANES == 0 || range.end == width, "{width}: {tile:?} starts within a vector");
                assert_eq!(tile.columns.stride, width);
            }
            assert_eq!(next, width, "every column of {width}");
        }
        let tile = Tile::split(40, 3, 20).remove(1);
        assert_eq!(tile.own, 20..40);
        let line: Vec<f32> = tile.columns.range.clone().map(|x| x as f32).collect();
        let mut out = vec![-1.0; 2 * 40];
        tile.copy_out(&line, &(5..7), 6, &mut out);
        let want: Vec<f32> = (0..80).map(|p| if p >= 60 { (p - 40) as f32 } else { -1.0 }).collect();
        assert_eq!(out, want);
    }

    /// A band of weights for a test: `weights`, a tile the image's width.
    fn weight_band(weights: &[f32], width: usize, height: usize) -> Band<Buffer> {
        let mut plane = Buffer::zeros(width * height);
        plane.copy_from_slice(weights);
        Band::made(vec![plane], &Columns::whole(width), height, 0..height)
    }

    /// Weighted window sums of held rows are the direct sums of `weight · value` over each
    /// pixel's window (clipped to the image), at every edge, in a band of the image or the
    /// whole of it, where every weight is 1 (the image's top half) and where some are 0; the
    /// counts are the weights' sums.
    #[test]
    fn weighted_window_sums_match_a_direct_sum_at_every_edge_and_band() {
        let mut rng = Rng(5);
        for (width, height) in [(1usize, 1usize), (3, 2), (5, 9), (13, 40)] {
            let values: Vec<f32> = (0..width * height).map(|_| rng.uniform() - 0.3).collect();
            let left_out = |p: usize| p % 7 == 3 && p / width >= height / 2;
            let weights: Vec<f32> = (0..width * height).map(|p| if left_out(p) { 0.0 } else { 1.0 }).collect();
            let band = weight_band(&weights, width, height);
            for rows in [0..height, height / 2..height, 0..height.div_ceil(3)] {
                let mut window = HeldSums::new(width, height, rows.clone(), 2, true);
                let mut summed = rows.clone();
                while window.needs_samples() {
                    window.push();
                    while let Some(y) = window.ready() {
                        assert_eq!(Some(y), summed.next());
                        window.sum_into(&band, |_, v| &values[v * width..][..width], None);
                        let (count, sums) = window.sums().split_at(width);
                        for x in 0..width {
                            let (mut want, mut magnitude, mut want_count) = (0.0f64, 0.0f64, 0.0);
                            for v in around(&(y..y + 1), RADIUS, height) {
                                for u in x.saturating_sub(RADIUS)..(x + RADIUS + 1).min(width) {
                                    let term = f64::from(weights[v * width + u] * values[v * width + u]);
                                    (want, magnitude) = (want + term, magnitude + term.abs());
                                    want_count += f64::from(weights[v * width + u]);
                                }
                            }
                            // At most 25 f32 roundings of partial sums no larger than the magnitudes'.
                            let error = (f64::from(sums[x]) - want).abs();
                            assert!(error <= 25.0 * f64::from(f32::EPSILON) * magnitude, "{width}×{height} at {x},{y}");
                            assert_eq!(f64::from(count[x]), want_count, "{width}×{height} at {x},{y}");
                        }
                    }
                }
                assert_eq!(summed.next(), None, "every row of {rows:?} summed");
            }
        }
    }

    /// Sums of held rows, weighted as they are summed, are the sums of the same products
    /// pushed into a ring, to the bit (as the S filter summed its moments before it read them
    /// where they are), counted or not, in bands of the image and the whole of it, where every
    /// weight is 1 (the top half) and where some are 0.
    #[test]
    fn held_rows_sum_as_their_products_pushed_into_a_ring_do_to_the_bit() {
        let mut rng = Rng(9);
        for (width, height) in [(1usize, 1usize), (4, 3), (13, 40), (37, 21)] {
            let planes: Vec<Vec<f32>> =
                (0..2).map(|_| (0..width * height).map(|_| rng.uniform() - 0.3).collect()).collect();
            let left_out = |p: usize| p % 5 == 1 && p / width >= height / 2;
            let weights: Vec<f32> = (0..width * height).map(|p| if left_out(p) { 0.0 } else { 1.0 }).collect();
            let band = weight_band(&weights, width, height);
            let held = |q: usize, v: usize| &planes[q][v * width..][..width];
            for rows in [0..height, height / 2..height, 0..height.div_ceil(3)] {
                let mut ring = RowSums::new(width, height, rows.clone(), 3);
                let (mut counted, mut uncounted) = (
                    HeldSums::new(width, height, rows.clone(), 3, true),
                    HeldSums::new(width, height, rows.clone(), 2, false),
                );
                while counted.needs_samples() {
                    let (v, samples) = ring.push();
                    let w = &weights[v * width..][..width];
                    samples[..width].copy_from_slice(w);
                    for q in 0..2 {
                        let products = samples[(1 + q) * width..][..width].iter_mut().zip(held(q, v).iter().zip(w));
                        products.for_each(|(sample, (value, weight))| *sample = weight * value);
                    }
                    assert_eq!((counted.push(), uncounted.push()), (v, v));
                    while let Some(y) = ring.ready() {
                        assert_eq!((counted.ready(), uncounted.ready()), (Some(y), Some(y)));
                        ring.sum_next();
                        let mut sums = vec![f32::NAN; 3 * width];
                        counted.sum_into(&band, |q, v| held(q - 1, v), Some(&mut sums));
                        uncounted.sum_into(&band, held, None);
                        let bits = |v: &[f32]| v.iter().map(|v| v.to_bits()).collect::<Vec<_>>();
                        assert_eq!(bits(&sums), bits(ring.sums()), "{width}×{height}, row {y} of {rows:?}");
                        assert_eq!(bits(uncounted.sums()), bits(&ring.sums()[width..]), "{width}×{height}, row {y}");
                    }
                }
                assert_eq!((counted.ready(), uncounted.ready(), counted.needs_samples()), (None, None, false));
            }
        }
    }
}
