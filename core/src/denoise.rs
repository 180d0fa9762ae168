//! The noise-aware estimate of `S`: a local linear minimum-mean-square-error (Wiener) filter
//! across the three channels, driven by the sensor noise model.
//!
//! Under noise most of a relight's error is not in β but in `S`: each channel of `S` is the
//! frames' sum divided by the fixtures' light in that channel, so a channel the set is lit dimly in
//! (green, for the paper's example colours, 0.11 and 0.08) carries the frames' noise amplified
//! (×7), and a relight that brightens that channel shows it. Per pixel nothing can be done (the
//! paper's `S` is the best single-pixel estimate in every channel), but neighbouring pixels share
//! their texture across channels: shading and most albedo detail are common to R, G and B, so the
//! well-lit channel tells the dimly lit one where its edges are.
//!
//! Over a small window the three channels are modelled as a mean plus a signal with covariance
//! `C_s` plus white noise with the (known, per-pixel) variances `N` that the noise model
//! propagates through the schedule. The linear estimate with the least expected error is
//! `Ŝ = μ + C_s (C_s + N)⁻¹ (S − μ)`, i.e. the correction `δ = −N (C_s + N)⁻¹ (S − μ)`. `C_s` is
//! estimated twice: a pilot from the noisy window's covariance less the noise, then from the
//! pilot itself (the two-step "empirical Wiener" of image denoising, which keeps more texture
//! than one step).
//!
//! The filter is built so that it cannot hurt, whatever the window holds:
//! - **Centred statistics.** Each window's covariance is summed from its samples less the
//!   window's own mean, never as `mean(xy) − mean(x)·mean(y)`: that difference cancels in flat
//!   or single-coloured windows, leaving rounding residue (~1e-16 of the values squared) that
//!   dwarfs a tiny noise variance and made the matrix indefinite.
//! - **Whitened, projected to positive semi-definite.** The correction is computed in units of
//!   each channel's noise, `δ = −D (I + K)⁻¹ D⁻¹ (S − μ)` with `D = N^½` and
//!   `K = D⁻¹ C_s D⁻¹`; `K`'s eigenvalues are clamped at 0, so `(I + K)⁻¹` shrinks every
//!   component of the whitened deviation by a factor in (0, 1] and never amplifies.
//! - **Bounded.** `|δ_c|` is at most [`BOUND`] standard deviations of the sample's own modelled
//!   noise, so as the noise goes to 0 the filter goes continuously to the identity (a channel
//!   with no noise is never changed), and no window, however adversarial, moves a sample
//!   further than its noise could have.
//!
//! Where the window is texture or an edge much stronger than the noise, `K` is large and `S`
//! is kept; in flat areas the window mean is taken. The filter adds no grain and takes away only
//! what the model says is noise: the grain left is the frames' own, no longer amplified unevenly
//! by the schedule's colours.

#[cfg(test)]
use std::ops::Range;

#[cfg(test)]
use rayon::prelude::*;

use crate::lanes::{three, widest, Element, Lanes, Mask};
use crate::recycle::Buffer;
#[cfg(doc)]
use crate::shrink::shrink;
use crate::shrink::{cholesky_lanes, semi_definite, shrink_covariance, shrink_each};
use crate::window::{around, Band, HeldSums, NoiseRows, RowRing, RowSums, StripRows, RADIUS};
#[cfg(test)]
use crate::window::{Columns, Rows};
#[cfg(test)]
use crate::Image;

/// The largest correction, in standard deviations of the sample's own noise: a Wiener step in
/// a flat window moves a sample by its noise (|δ| < 3σ for 99.7% of Gaussian samples), never by
/// more than its noise could explain.
pub const BOUND: f64 = 3.0;

/// How many rows around its own the filter reads to filter a row: the second step's window
/// over the pilot's, whose first step reads its own window around each sample's window mean.
pub(crate) const REACH: usize = 4 * RADIUS;

/// Rows per work item of [`wiener_rgb`].
#[cfg(test)]
const STRIP: usize = 64;

/// Filter the RGB image `image` in place, given each sample's noise variance
/// (`variance`, three planes of its size). Pixels in `unusable` (clipped, or no light) are
/// neither changed nor read, so a clipped highlight cannot leak into its neighbours. Does
/// nothing where every variance is 0; a sample whose noise is 0 is never changed. The whole
/// image at once, for the tests: the estimate filters strip by strip ([`filter_rows`]).
#[cfg(test)]
pub fn wiener_rgb(image: &mut Image, variance: &Image, unusable: Option<&[bool]>) {
    assert_eq!(image.channels.len(), 3, "wiener_rgb filters RGB images");
    assert_eq!((image.width, image.height), (variance.width, variance.height), "variance has another size");
    let (width, height) = (image.width, image.height);
    let (noisy, variance): (Vec<&[f32]>, Vec<&[f32]>) =
        (image.channels.iter().map(Vec::as_slice).collect(), variance.channels.iter().map(Vec::as_slice).collect());
    let strips: Vec<(Range<usize>, [Vec<f32>; 3])> = (0..height.div_ceil(STRIP))
        .into_par_iter()
        .map(|k| {
            let rows = k * STRIP..((k + 1) * STRIP).min(height);
            let reach = around(&rows, REACH, height);
            let columns = Columns::whole(width);
            let (noisy, variance) =
                (Band::of(&noisy, &columns, height, reach.clone()), Band::of(&variance, &columns, height, reach));
            let weights = Band::weights(unusable, &columns, height, noisy.rows.clone());
            let mut filtered = StripRows::new(width, height, rows.clone());
            filter_rows(&noisy, &variance, &weights, &mut filtered);
            let planes = std::array::from_fn(|c| rows.clone().flat_map(|y| filtered.row(c, y).to_vec()).collect());
            (rows, planes)
        })
        .collect();
    for (c, plane) in image.channels.iter_mut().enumerate() {
        for (rows, planes) in &strips {
            plane[rows.start * width..rows.end * width].copy_from_slice(&planes[c]);
        }
    }
}

/// The filtered RGB of `out`'s rows into it, from `noisy`, its `variance` (made a row at a time
/// as the filter reads it) and the pixels' window `weights` ([`Band::weights`]), which hold
/// [`REACH`] rows around them (clipped to the image). The identity where every variance is 0.
#[inline(always)]
pub(crate) fn filter_rows<V: NoiseRows>(
    noisy: &Band<&[f32]>,
    variance: &V,
    weights: &Band<Buffer>,
    out: &mut StripRows,
) {
    if variance.none() {
        for y in out.near().clone() {
            for (c, line) in out.line_mut(y).into_iter().enumerate() {
                line.copy_from_slice(noisy.line(c, y));
            }
        }
        return;
    }
    Streams::new(noisy, variance, weights, out).run()
}

/// Planes of the window moments (count, the values, the noise variances) and of the centred
/// products (xx, yy, zz, xy, xz, yz).
const MOMENTS: usize = 7;
const PRODUCTS: usize = 6;

/// The filter's two steps over one strip, a row at a time through four window sums, each stage
/// a few rows behind the one it reads: the noisy samples' window moments; their centred
/// products, which give the pilot row (first step); the pilot's window sums; and the pilot's
/// centred products, which give the filtered row (second step). The rows a later stage still
/// reads are kept in rings; nothing the size of the strip is made, and each filtered row goes
/// to the tile's rows ([`StripRows`]). The moments and the pilot's sums are summed from the
/// rows where they already are (the noisy band, the noise and pilot rings, weighted as they
/// are summed: [`HeldSums`]): copied into rings of their own first (weighted), they were
/// ten planes more written a row, and the filter 3% slower.
struct Streams<'a, V> {
    noisy: &'a Band<&'a [f32]>,
    variance: &'a V,
    /// The noise variances' rows, from the newest sample row back to the second step's
    /// (`4 · RADIUS` rows behind).
    noise: RowRing,
    weights: &'a Band<Buffer>,
    /// Over the pilot's rows and [`RADIUS`] around them (the second step's windows' moments
    /// are among the first step's): planes `[w, w·x₀..x₂, w·n₀..n₂]`, `w` the weights (1 for
    /// a usable sample, else 0), `x` the noisy samples, `n` their noise variances.
    moments: HeldSums,
    /// Moment rows from the newest back to the second step's (`3 · RADIUS` rows behind).
    kept_moments: RowRing,
    noisy_products: RowSums,
    /// Pilot rows back to the one the pilot's products read (`RADIUS` behind).
    pilot: RowRing,
    pilot_sums: HeldSums,
    pilot_products: RowSums,
    /// The rows' whitened samples, and where the filtered rows go.
    gathered: Gathered,
    filtered: &'a mut StripRows,
}

impl<'a, V: NoiseRows> Streams<'a, V> {
    #[inline(always)]
    fn new(
        noisy: &'a Band<&'a [f32]>,
        variance: &'a V,
        weights: &'a Band<Buffer>,
        filtered: &'a mut StripRows,
    ) -> Self {
        let (width, height, rows) = (noisy.width, noisy.height, filtered.near().clone());
        let pilot_rows = around(&rows, 2 * RADIUS, height);
        Streams {
            noisy,
            variance,
            noise: RowRing::new(4 * RADIUS + 1, 3 * width),
            weights,
            moments: HeldSums::new(width, height, around(&pilot_rows, RADIUS, height), MOMENTS, true),
            kept_moments: RowRing::new(4 * RADIUS + 1, MOMENTS * width),
            noisy_products: RowSums::new(width, height, pilot_rows, PRODUCTS),
            pilot: RowRing::new(2 * RADIUS + 1, 3 * width),
            pilot_sums: HeldSums::new(width, height, around(&rows, RADIUS, height), 3, false),
            pilot_products: RowSums::new(width, height, rows, PRODUCTS),
            gathered: Gathered::default(),
            filtered,
        }
    }

    #[inline(always)]
    fn run(mut self) {
        let (noisy, variance, weights) = (self.noisy, self.variance, self.weights);
        while self.moments.needs_samples() {
            let row = self.moments.push();
            variance.row_into(row, self.noise.row_mut(row));
            while let Some(row) = self.moments.ready() {
                let (noise, width) = (&self.noise, noisy.width);
                let samples = |q: usize, v: usize| match q {
                    1..=3 => noisy.line(q - 1, v),
                    _ => &noise.row(v)[(q - 4) * width..][..width],
                };
                self.moments.sum_into(weights, samples, Some(self.kept_moments.row_mut(row)));
                self.noisy_products_from(row);
            }
        }
    }

    /// Moment row `y`'s centred noisy products in, and the pilot rows they complete out.
    #[inline(always)]
    fn noisy_products_from(&mut self, y: usize) {
        let (noisy, weights, moments) = (self.noisy, self.weights, self.kept_moments.row(y));
        let count = &moments[..noisy.width];
        let sums: [&[f32]; 3] = std::array::from_fn(|c| &moments[(1 + c) * noisy.width..][..noisy.width]);
        let values: [&[f32]; 3] = std::array::from_fn(|c| noisy.line(c, y));
        let (row, products) = self.noisy_products.push();
        centred_products(values, count, sums, weights.line(0, row), products);
        while let Some(row) = self.noisy_products.ready() {
            self.noisy_products.sum_next();
            let window = (self.kept_moments.row(row), self.noisy_products.sums());
            let pilot = planes_mut(self.pilot.row_mut(row), self.noisy.width);
            let noise = self.noise.row(row);
            correct_row(self.noisy, noise, self.weights, window, true, row, &mut self.gathered, pilot);
            self.pilot_sums_from(row);
        }
    }

    /// Pilot row `y`'s samples in, and the rows of the pilot's window sums they complete out.
    #[inline(always)]
    fn pilot_sums_from(&mut self, y: usize) {
        let pushed = self.pilot_sums.push();
        debug_assert_eq!(pushed, y, "the pilot's rows in order");
        while let Some(row) = self.pilot_sums.ready() {
            // Planes `w·p₀..p₂` (`p` the pilot), summed from the pilot's rows.
            let (pilot, width) = (&self.pilot, self.noisy.width);
            self.pilot_sums.sum_into(self.weights, |q, v| &pilot.row(v)[q * width..][..width], None);
            self.pilot_products_from(row);
        }
    }

    /// Pilot row `y`'s centred products in (its window sums just made), and the filtered rows
    /// they complete out.
    #[inline(always)]
    fn pilot_products_from(&mut self, y: usize) {
        let (width, weights) = (self.noisy.width, self.weights);
        let (sums, pilot, count) = (self.pilot_sums.sums(), self.pilot.row(y), &self.kept_moments.row(y)[..width]);
        let (sums, values) = (planes(sums, width), planes(pilot, width));
        let (row, products) = self.pilot_products.push();
        centred_products(values, count, sums, weights.line(0, row), products);
        while let Some(row) = self.pilot_products.ready() {
            self.pilot_products.sum_next();
            let window = (self.kept_moments.row(row), self.pilot_products.sums());
            let line = self.filtered.line_mut(row);
            let noise = self.noise.row(row);
            correct_row(self.noisy, noise, self.weights, window, false, row, &mut self.gathered, line);
        }
    }
}

/// A row's centred products (`h hᵀ`, `h` each usable sample of the signal `values` less
/// its window's mean, the window `sums` over its usable `count`: planes xx, yy, zz, xy, xz,
/// yz; 0 for an unusable sample, one of `weights` 0, or an empty window). Both sides of the
/// choice computed and one kept, so the loop vectorises (eight f32 to a register: `h` carries
/// the rounding of the window's f32 sum, a few ulps of the mean, far below any noise the filter
/// is told of, and the products are summed in f32 anyway).
#[inline(always)]
fn centred_products(values: [&[f32]; 3], count: &[f32], sums: [&[f32]; 3], weights: &[f32], products: &mut [f32]) {
    let width = count.len();
    let (weights, values, sums) = (&weights[..width], values.map(|v| &v[..width]), sums.map(|s| &s[..width]));
    for x in 0..width {
        let kept = weights[x] != 0.0 && count[x] != 0.0;
        let inverse = 1.0 / count[x];
        let h: [f32; 3] = three(|c| {
            let h = values[c][x] - sums[c][x] * inverse;
            if kept {
                h
            } else {
                0.0
            }
        });
        let entries = [h[0] * h[0], h[1] * h[1], h[2] * h[2], h[0] * h[1], h[0] * h[2], h[1] * h[2]];
        for (k, v) in entries.into_iter().enumerate() {
            products[k * width + x] = v;
        }
    }
}

/// Pixels of a row whose windows are corrected at once in the AVX2 and portable builds, and
/// after the AVX-512 build's groups of sixteen: eight f32 lanes, one AVX2 register.
const PIXELS: usize = 8;

/// The filter's lanes: f32, as its windows' sums are (`crate::window`). Each window's
/// statistics carry those sums' rounding (a few f32 ulps of each entry), and the whitening and
/// solve in f32 add rounding of the same order, in half the instructions of f64 and with the
/// divisions and square roots eight to a register.
type Lane<const N: usize> = Lanes<N, f32>;

/// A row's windows the lanes left (the first step's indefinite ones, and any Cholesky did not
/// solve), gathered to be shrunk together: kept across rows (and steps).
#[derive(Default)]
struct Gathered {
    /// Per whitened sample: its pixel in the row and what undoes the whitening.
    samples: Vec<(usize, Unwhitening)>,
    k: Vec<[[f64; 3]; 3]>,
    e: Vec<[f64; 3]>,
    shrunk: Vec<[f64; 3]>,
}

impl Gathered {
    fn clear(&mut self) {
        self.samples.clear();
        self.k.clear();
        self.e.clear();
    }

    /// The gathered samples shrunk (the first step's [`shrink_each`] takes the indefinite
    /// windows a few at a time) and corrected into `out`'s three planes.
    fn shrink_into(&mut self, first_step: bool, out: &mut [&mut [f32]; 3]) {
        let Gathered { samples, k, e, shrunk } = self;
        shrunk.resize(k.len(), [0.0; 3]);
        shrink_gathered_widest(first_step, k, e, shrunk);
        for ((x, unwhitening), shrunk) in samples.iter().zip(shrunk.iter()) {
            for (c, v) in unwhitening.corrected(*shrunk).into_iter().enumerate() {
                out[c][*x] = v as f32;
            }
        }
    }
}

widest! {
    /// [`shrink_gathered`], compiled for the widest vectors the CPU has: the first step's
    /// indefinite windows four to an f64 register (AVX2), where the baseline build took two.
    fn shrink_gathered_widest, shrink_gathered_avx512, shrink_gathered_avx2 => shrink_gathered(
        first_step: bool,
        k: &[[[f64; 3]; 3]],
        e: &[[f64; 3]],
        shrunk: &mut [[f64; 3]],
    )
}

/// The gathered windows' `e` shrunk by their `k` into `shrunk`: the first step's with
/// [`shrink_each`] (most are indefinite), the second's (covariances) with [`shrink_covariance`].
#[inline(always)]
fn shrink_gathered(first_step: bool, k: &[[[f64; 3]; 3]], e: &[[f64; 3]], shrunk: &mut [[f64; 3]]) {
    if first_step {
        shrink_each(k, e, shrunk);
    } else {
        shrunk.iter_mut().zip(k.iter().zip(e.iter())).for_each(|(s, (k, e))| *s = shrink_covariance(k, *e));
    }
}

/// What [`correct_row`] reads of one row: the samples, their noise variances, their window
/// weights (0 for an unusable sample, never corrected), and the planes of the windows' moments
/// and the signal's centred products.
struct Row<'a> {
    values: [&'a [f32]; 3],
    noise: [&'a [f32]; 3],
    weights: &'a [f32],
    moments: [&'a [f32]; MOMENTS],
    products: [&'a [f32]; PRODUCTS],
    width: usize,
}

impl<'a> Row<'a> {
    /// The row of the moments and products held plane after plane in `moments` and `products`.
    fn of_planes(
        values: [&'a [f32]; 3],
        noise: [&'a [f32]; 3],
        weights: &'a [f32],
        (moments, products): (&'a [f32], &'a [f32]),
        width: usize,
    ) -> Self {
        let plane = |planes: &'a [f32], k: usize| &planes[k * width..][..width];
        let (moments, products) =
            (std::array::from_fn(|k| plane(moments, k)), std::array::from_fn(|k| plane(products, k)));
        Row { values, noise, weights, moments, products, width }
    }

    /// The same row with every plane cut to its width, where it is read: a lane group's loads at
    /// `x` (with `x + N` at most the width, the loop's own test) then need no bounds checks,
    /// which were a tenth of the estimate's instructions.
    #[inline(always)]
    fn cut(&self) -> Self {
        let width = self.width;
        Row {
            values: three(|c| &self.values[c][..width]),
            noise: three(|c| &self.noise[c][..width]),
            weights: &self.weights[..width],
            moments: [0, 1, 2, 3, 4, 5, 6].map(|k| &self.moments[k][..width]),
            products: [0, 1, 2, 3, 4, 5].map(|k| &self.products[k][..width]),
            width,
        }
    }
}

/// Row `y` of `noisy` corrected by its windows (`moments` and the signal's centred `products`
/// over row `y`) into `out` (the row of each plane): the first step's (the pilot) or the second's.
/// [`PIXELS`] windows at a time through the whitening and, where `K` is semi-definite (the
/// second step's everywhere; the first step's in texture), Cholesky's solve; the rest are
/// gathered and shrunk together. Each pixel to the bit as alone.
#[inline(always)]
#[allow(clippy::too_many_arguments)] // one row of one step: the inputs, where, and the scratch
fn correct_row(
    noisy: &Band<&[f32]>,
    variance: &[f32],
    weights: &Band<Buffer>,
    (moments, products): (&[f32], &[f32]),
    first_step: bool,
    y: usize,
    gathered: &mut Gathered,
    mut out: [&mut [f32]; 3],
) {
    let width = noisy.width;
    let row = Row::of_planes(
        std::array::from_fn(|c| noisy.line(c, y)),
        planes(variance, width),
        weights.line(0, y),
        (moments, products),
        width,
    );
    gathered.clear();
    correct_pixels_widest(&row, first_step, gathered, &mut out);
    gathered.shrink_into(first_step, &mut out);
}

widest! {
    /// [`correct_pixels`], compiled for the widest vectors the CPU has, a lane group one
    /// register of f32 in each build: sixteen with AVX-512 (its selects through mask
    /// registers), eight with AVX2. (Groups of eight in the AVX-512 build were packed two to a
    /// register by the compiler, through the stack, in the CLI's build of the crate and not in
    /// a benchmark harness's: sixteen were 2–12% faster there.)
    fn correct_pixels_widest, correct_pixels_avx512, correct_pixels_avx2 => correct_pixels::<16, 8>(
        row: &Row,
        first_step: bool,
        gathered: &mut Gathered,
        out: &mut [&mut [f32]; 3],
    )
}

/// Every pixel of `row` corrected into `out` or gathered, `P` at a time, then [`PIXELS`],
/// then one at a time (each pixel to the bit as alone).
#[inline(always)]
fn correct_pixels<const P: usize>(row: &Row, first_step: bool, gathered: &mut Gathered, out: &mut [&mut [f32]; 3]) {
    let (width, row) = (row.width, row.cut());
    let [red, green, blue] = out;
    let mut out = [&mut red[..width], &mut green[..width], &mut blue[..width]];
    let mut x = 0;
    while x + P <= width {
        correct_at::<P>(&row, first_step, x, gathered, &mut out);
        x += P;
    }
    while x + PIXELS <= width {
        correct_at::<PIXELS>(&row, first_step, x, gathered, &mut out);
        x += PIXELS;
    }
    while x < width {
        correct_at::<1>(&row, first_step, x, gathered, &mut out);
        x += 1;
    }
}

/// A row of three planes held plane after plane (`3 · width` values), as the three planes' rows.
fn planes(row: &[f32], width: usize) -> [&[f32]; 3] {
    std::array::from_fn(|c| &row[c * width..][..width])
}

/// [`planes`], to write.
fn planes_mut(row: &mut [f32], width: usize) -> [&mut [f32]; 3] {
    let (red, rest) = row[..3 * width].split_at_mut(width);
    let (green, blue) = rest.split_at_mut(width);
    [red, green, blue]
}

/// Pixels `x..x + N` of `row` corrected into `out` (its three planes), or gathered (their
/// samples kept in `out` until [`Gathered::shrink_into`]).
#[inline(always)]
fn correct_at<const N: usize>(
    row: &Row,
    first_step: bool,
    x: usize,
    gathered: &mut Gathered,
    out: &mut [&mut [f32]; 3],
) {
    let value = groups::<N>(&row.values, x);
    let window = Statistics::<N>::at(&row.moments, &row.products, x);
    let whitened = Whitened::of(value, groups::<N>(&row.noise, x), &window, first_step);
    let usable = Lane::<N>::group(row.weights, x).gt(Lanes::splat(0.0));
    let open = window.valid & whitened.valid & usable;
    // The first step takes Cholesky's solve where `K` passes Sylvester's test; the second
    // (a covariance: semi-definite but for rounding) where the solve is finite.
    let tried = if first_step { open & semi_definite(&whitened.k) } else { open };
    let (shrunk, solved) = if tried.any() {
        cholesky_lanes(&whitened.k, whitened.e)
    } else {
        ([Lanes::splat(0.0); 3], Mask::splat(false))
    };
    let finite = match first_step {
        true => Mask::splat(true),
        false => Mask::splat(true).and_finite(&shrunk),
    };
    let done = tried & solved & finite;
    let corrected = whitened.corrected(value, shrunk);
    for c in 0..3 {
        out[c][x..x + N].copy_from_slice(&Lanes::select(done, corrected[c], value[c]).0);
    }
    let left = open & !done;
    if left.any() {
        for l in (0..N).filter(|l| left.lane(*l)) {
            gathered.samples.push((x + l, whitened.unwhitening(value, l)));
            gathered.k.push(whitened.k.map(|row| Lanes::lane(&row, l).map(f64::from)));
            gathered.e.push(Lanes::lane(&whitened.e, l).map(f64::from));
        }
    }
}

/// [`Lanes::group`] of each of three planes.
#[inline(always)]
fn groups<const N: usize>(planes: &[&[f32]; 3], x: usize) -> [Lane<N>; 3] {
    [Lanes::group(planes[0], x), Lanes::group(planes[1], x), Lanes::group(planes[2], x)]
}

/// A sample's noise `σ` from its variance: 0 where that is not finite.
#[inline(always)]
fn noise_sigma<const N: usize>(variance: Lane<N>) -> Lane<N> {
    let zero = Lanes::splat(0.0);
    Lanes::select(variance.finite(), variance.max(zero).sqrt(), zero)
}

/// What `N` pixels' windows tell of their neighbourhoods.
struct Statistics<const N: usize> {
    /// The noisy values' mean.
    mean: [Lane<N>; 3],
    /// The noise variances' mean.
    noise: [Lane<N>; 3],
    /// The covariance of the signal (the noisy values, or the pilot), centred: the mean over
    /// the window of `h hᵀ`, `h` each sample less its own window's mean. A sum of outer
    /// products, so positive semi-definite; and no large terms cancel, so a flat window's is
    /// 0 to the rounding of its own (tiny) deviations, not of the values squared.
    covariance: [[Lane<N>; 3]; 3],
    /// Per lane, whether the window holds two usable samples or more and everything above is
    /// finite (their sum is).
    valid: Mask<N, f32>,
}

impl<const N: usize> Statistics<N> {
    /// The statistics of the windows at `x..x + N` of a row (`moments` and `products` its
    /// planes). Made as the pixels are filtered, not kept: kept for a whole strip they were the
    /// filter's largest buffer (128 bytes a pixel).
    #[inline(always)]
    fn at(moments: &[&[f32]; MOMENTS], products: &[&[f32]; PRODUCTS], x: usize) -> Self {
        // Each plane's group loaded by a function, not a closure: in the CLI's build of the
        // crate the loading closures were left calls, built for the baseline CPU.
        let count = Lane::<N>::group(moments[0], x);
        // Twelve means of one count: one division (the filter is bound by its divisions).
        let inverse = Lanes::splat(1.0) / count;
        let [xx, yy, zz, xy, xz, yz] = [
            Lane::<N>::group(products[0], x) * inverse,
            Lane::<N>::group(products[1], x) * inverse,
            Lane::<N>::group(products[2], x) * inverse,
            Lane::<N>::group(products[3], x) * inverse,
            Lane::<N>::group(products[4], x) * inverse,
            Lane::<N>::group(products[5], x) * inverse,
        ];
        let [m0, m1, m2] = groups::<N>(&[moments[1], moments[2], moments[3]], x);
        let [n0, n1, n2] = groups::<N>(&[moments[4], moments[5], moments[6]], x);
        let mean = [m0 * inverse, m1 * inverse, m2 * inverse];
        let noise = [n0 * inverse, n1 * inverse, n2 * inverse];
        let covariance = [[xx, xy, xz], [xy, yy, yz], [xz, yz, zz]];
        // The twelve finite when their sum is (a NaN or an infinity makes it neither): one test,
        // not twelve. A sum past f32's range fails it too, and that window's sample is kept as
        // it is, as a window with an infinity is.
        let sum = mean[0] + mean[1] + mean[2] + noise[0] + noise[1] + noise[2];
        let sum = sum + xx + yy + zz + xy + xz + yz;
        let valid = count.ge(Lanes::splat(2.0)) & sum.finite();
        Statistics { mean, noise, covariance, valid }
    }
}

/// `N` samples whitened (in units of their own noise): the windows' signal covariances `K` and
/// the samples' deviations from the window means `e`, and what undoes the whitening. The
/// correction `δ = −D (I + K)⁻¹ D⁻¹ (S − μ)` is `−D` times `e` shrunk by `K`.
struct Whitened<const N: usize> {
    k: [[Lane<N>; 3]; 3],
    e: [Lane<N>; 3],
    /// The samples' own noise `σ_c`, and `D`'s diagonal (`σ_c`, at least 1e-6 of the largest).
    sigma: [Lane<N>; 3],
    whitening: [Lane<N>; 3],
    /// Per lane, whether the sample is whitened: not where it is kept as it is (no noise, or
    /// not finite).
    valid: Mask<N, f32>,
}

impl<const N: usize> Whitened<N> {
    /// The samples `value` (own noise variances `own_noise`) whitened against their windows.
    /// The first step's signal covariance is the window's less its mean noise; the second
    /// step's, the pilot's.
    #[inline(always)]
    fn of(value: [Lane<N>; 3], own_noise: [Lane<N>; 3], window: &Statistics<N>, first_step: bool) -> Self {
        // Channel by channel, written out: no closures, which the CLI's build of the crate left
        // calls, built for the baseline CPU.
        let zero = Lanes::splat(0.0);
        let sigma = [noise_sigma(own_noise[0]), noise_sigma(own_noise[1]), noise_sigma(own_noise[2])];
        let largest = zero.max(sigma[0]).max(sigma[1]).max(sigma[2]);
        let valid = largest.gt(zero).and_finite(&value);
        // A channel without noise is whitened by a tiny σ (it is then known far better than
        // the others, which is what it is) and, bounded by its true σ = 0, never moves.
        let least = largest * Lanes::splat(1e-6);
        let whitening = [sigma[0].max(least), sigma[1].max(least), sigma[2].max(least)];
        // Multiplied by reciprocals: the filter's per-pixel arithmetic is bound by its divisions.
        let one = Lanes::splat(1.0);
        let inverse = [one / whitening[0], one / whitening[1], one / whitening[2]];
        // The six entries of a symmetric matrix, each made once and named: made in a loop over
        // its nine, the rows were packed two to a register and passed through memory in halves,
        // whose reads then waited for the writes (a sixth of the filter's correction).
        let (c, noise) = (&window.covariance, &window.noise);
        let (d0, d1, d2) = match first_step {
            true => (c[0][0] - noise[0], c[1][1] - noise[1], c[2][2] - noise[2]),
            false => (c[0][0], c[1][1], c[2][2]),
        };
        let (k00, k11, k22) =
            (d0 * (inverse[0] * inverse[0]), d1 * (inverse[1] * inverse[1]), d2 * (inverse[2] * inverse[2]));
        let (k01, k02, k12) = (
            c[0][1] * (inverse[0] * inverse[1]),
            c[0][2] * (inverse[0] * inverse[2]),
            c[1][2] * (inverse[1] * inverse[2]),
        );
        let k = [[k00, k01, k02], [k01, k11, k12], [k02, k12, k22]];
        let mean = &window.mean;
        let e =
            [(value[0] - mean[0]) * inverse[0], (value[1] - mean[1]) * inverse[1], (value[2] - mean[2]) * inverse[2]];
        Whitened { k, e, sigma, whitening, valid }
    }

    /// The samples moved by `−D · shrunk` ([`moved`]).
    #[inline(always)]
    fn corrected(&self, value: [Lane<N>; 3], shrunk: [Lane<N>; 3]) -> [Lane<N>; 3] {
        moved(value, self.sigma, self.whitening, shrunk)
    }

    /// Lane `l`'s [`Unwhitening`].
    fn unwhitening(&self, value: [Lane<N>; 3], l: usize) -> Unwhitening {
        Unwhitening {
            value: Lanes::lane(&value, l).map(f64::from),
            sigma: Lanes::lane(&self.sigma, l).map(f64::from),
            whitening: Lanes::lane(&self.whitening, l).map(f64::from),
        }
    }
}

/// A sample whitened (in units of its own noise): what moves it back once its deviation is
/// shrunk.
struct Unwhitening {
    value: [f64; 3],
    /// The sample's own noise `σ_c`, and `D`'s diagonal (`σ_c`, at least 1e-6 of the largest).
    sigma: [f64; 3],
    whitening: [f64; 3],
}

impl Unwhitening {
    /// The sample moved by `−D · shrunk`, each `|δ_c| ≤ BOUND·σ_c`. `shrunk` is `e` shrunk by
    /// `K` clamped to positive semi-definite: the pilot's covariance is a sum of outer products
    /// ([`shrink_covariance`]); the noisy window's less the noise is not ([`shrink`]).
    fn corrected(&self, shrunk: [f64; 3]) -> [f64; 3] {
        let lane = |v: [f64; 3]| v.map(|v| Lanes([v]));
        Lanes::lane(&moved(lane(self.value), lane(self.sigma), lane(self.whitening), lane(shrunk)), 0)
    }
}

/// The samples `value` moved by `−D · shrunk` (`D`'s diagonal `whitening`), each
/// `|δ_c| ≤ BOUND·σ_c`, and kept where `δ_c` is not finite: the one correction of the lanes
/// ([`Whitened::corrected`]) and of the gathered samples ([`Unwhitening::corrected`]).
#[inline(always)]
fn moved<const N: usize, T: Element>(
    value: [Lanes<N, T>; 3],
    sigma: [Lanes<N, T>; 3],
    whitening: [Lanes<N, T>; 3],
    shrunk: [Lanes<N, T>; 3],
) -> [Lanes<N, T>; 3] {
    // Channel by channel through a function, not a closure (not even `three`'s): a closure
    // the compiler leaves a call is built for the baseline CPU, outside the AVX2 build it is
    // called from, and `array::map`'s was left one (a sixteenth of the estimate's instructions).
    [
        moved_channel(value[0], sigma[0], whitening[0], shrunk[0]),
        moved_channel(value[1], sigma[1], whitening[1], shrunk[1]),
        moved_channel(value[2], sigma[2], whitening[2], shrunk[2]),
    ]
}

/// [`moved`] in one channel.
#[inline(always)]
fn moved_channel<const N: usize, T: Element>(
    value: Lanes<N, T>,
    sigma: Lanes<N, T>,
    whitening: Lanes<N, T>,
    shrunk: Lanes<N, T>,
) -> Lanes<N, T> {
    let delta = -whitening * shrunk;
    let bound = Lanes::splat(T::of(BOUND)) * sigma;
    Lanes::select(delta.finite(), value + delta.clamp(-bound, bound), value)
}

#[cfg(test)]
#[allow(clippy::needless_range_loop)] // channel × pixel tables read best indexed
mod tests {
    use super::*;
    use crate::lanes::Build;
    use crate::rng::Rng;

    /// A textured image (a shared shading pattern with distinct albedos per channel).
    fn texture(width: usize, height: usize) -> Image {
        let mut image = Image::zeros(width, height, 3);
        for y in 0..height {
            for x in 0..width {
                let shading = 0.5 + 0.4 * ((x as f32 * 0.7).sin() * (y as f32 * 0.3).cos());
                let edge = if x > width / 2 { 0.3 } else { 1.0 };
                for (c, albedo) in [0.8f32, 0.4, 0.2].iter().enumerate() {
                    image.channels[c][y * width + x] = shading * albedo * edge;
                }
            }
        }
        image
    }

    /// The row of a test's planes: its samples and their noise (three planes each), weights,
    /// and the windows' moments and products (plane after plane).
    fn test_row<'a>(
        values: &'a [Vec<f32>],
        noise: &'a [Vec<f32>],
        weights: &'a [f32],
        window: (&'a [f32], &'a [f32]),
    ) -> Row<'a> {
        let rows = |planes: &'a [Vec<f32>]| std::array::from_fn(|c| planes[c].as_slice());
        Row::of_planes(rows(values), rows(noise), weights, window, weights.len())
    }

    /// A window with a statistic that is not finite (a NaN, or an infinity of either sign, in
    /// any of its means, noise means or products), or whose statistics add up past f32's range,
    /// leaves its sample as it is and is not gathered; its neighbours are corrected.
    #[test]
    fn a_window_whose_statistics_are_not_finite_leaves_its_sample() {
        let (width, mut rng) = (96, Rng(31));
        let (mut moments, mut products) = (vec![0.0; MOMENTS * width], vec![0.0; PRODUCTS * width]);
        let (mut values, mut noise) = (vec![vec![0.0f32; width]; 3], vec![vec![0.0f32; width]; 3]);
        let poisons = [f32::NAN, f32::INFINITY, f32::NEG_INFINITY, 3.3e38];
        // Every other pixel poisoned: one of its 12 statistics (a plane of moments 1..7 or of
        // the products) set to one of the poisons (the huge one in three).
        let poisoned = |x: usize| (x % 2 == 1).then(|| (x / 2 % 12, poisons[x / 2 % poisons.len()]));
        for x in 0..width {
            let level = [0.4f32, 0.2, 0.1];
            let samples: Vec<[f32; 3]> =
                (0..25).map(|_| std::array::from_fn(|c| level[c] * (1.0 + 0.05 * rng.gaussian()))).collect();
            let mean: [f32; 3] = std::array::from_fn(|c| samples.iter().map(|s| s[c]).sum::<f32>() / 25.0);
            moments[x] = 25.0;
            for c in 0..3 {
                moments[(1 + c) * width + x] = mean[c] * 25.0;
                noise[c][x] = 4e-4;
                moments[(4 + c) * width + x] = 4e-4 * 25.0;
                values[c][x] = samples[0][c] + 0.03;
            }
            for (k, (a, b)) in [(0, 0), (1, 1), (2, 2), (0, 1), (0, 2), (1, 2)].into_iter().enumerate() {
                products[k * width + x] = samples.iter().map(|s| (s[a] - mean[a]) * (s[b] - mean[b])).sum();
            }
            if let Some((statistic, poison)) = poisoned(x) {
                // The huge one in three statistics of a window of two samples: each mean
                // finite (1.65e38), their sum not.
                let statistics = match poison == 3.3e38 {
                    true => (0..3).map(|k| (statistic + k) % 12).collect(),
                    false => vec![statistic],
                };
                if poison == 3.3e38 {
                    moments[x] = 2.0;
                }
                for statistic in statistics {
                    match statistic < 6 {
                        true => moments[(1 + statistic) * width + x] = poison,
                        false => products[(statistic - 6) * width + x] = poison,
                    }
                }
            }
        }
        let weights = vec![1.0f32; width];
        let row = test_row(&values, &noise, &weights, (&moments, &products));
        for first_step in [true, false] {
            let (mut gathered, mut out) = (Gathered::default(), vec![0.0f32; 3 * width]);
            let planes = &mut planes_mut(&mut out, width);
            correct_pixels_widest(&row, first_step, &mut gathered, planes);
            gathered.shrink_into(first_step, planes);
            for x in 0..width {
                let kept = (0..3).all(|c| out[c * width + x].to_bits() == values[c][x].to_bits());
                match poisoned(x) {
                    Some(poison) => assert!(kept, "first step {first_step}: pixel {x} ({poison:?}) moved"),
                    None => assert!(!kept, "first step {first_step}: pixel {x} was not corrected"),
                }
            }
            assert!(gathered.samples.iter().all(|(x, _)| poisoned(*x).is_none()), "a poisoned window was gathered");
        }
    }

    /// The AVX-512 and AVX2 builds of a row's correction are the portable one to the bit (CI's
    /// machines take the widest in every other test): a row of windows of 25 random samples
    /// each, some noise-free, flat, unusable or not finite, through both steps, and the
    /// windows the lanes leave shrunk by each build of [`shrink_gathered`].
    #[cfg(target_arch = "x86_64")]
    #[test]
    fn the_avx512_and_avx2_corrections_are_the_portable_one_to_the_bit() {
        if !std::arch::is_x86_feature_detected!("avx2") {
            return;
        }
        let (width, mut rng) = (203, Rng(23));
        let (mut moments, mut products) = (vec![0.0; MOMENTS * width], vec![0.0; PRODUCTS * width]);
        let (mut values, mut noise) = (vec![vec![0.0f32; width]; 3], vec![vec![0.0f32; width]; 3]);
        for x in 0..width {
            let spread = [0.0, 1e-3, 0.05, 1.0][x % 4];
            let level = [0.4f32, 0.2, 0.1].map(|l| l * (1.0 + rng.uniform()));
            let samples: Vec<[f64; 3]> = (0..25)
                .map(|_| std::array::from_fn(|c| f64::from(level[c] * (1.0 + spread * rng.gaussian()))))
                .collect();
            let mean: [f64; 3] = std::array::from_fn(|c| samples.iter().map(|s| s[c]).sum::<f64>() / 25.0);
            moments[x] = if x % 17 == 3 { 1.0 } else { 25.0 };
            for c in 0..3 {
                moments[(1 + c) * width + x] = (mean[c] * 25.0) as f32;
                let sigma = if x % 13 == 5 { 0.0 } else { 0.02 * (1.0 + rng.uniform()) };
                noise[c][x] = sigma * sigma;
                moments[(4 + c) * width + x] = sigma * sigma * 25.0;
                values[c][x] = if x % 19 == 7 && c == 1 { f32::NAN } else { samples[0][c] as f32 };
            }
            for (k, (a, b)) in [(0, 0), (1, 1), (2, 2), (0, 1), (0, 2), (1, 2)].into_iter().enumerate() {
                products[k * width + x] =
                    samples.iter().map(|s| (s[a] - mean[a]) * (s[b] - mean[b])).sum::<f64>() as f32;
            }
        }
        let weights: Vec<f32> = (0..width).map(|x| if x % 11 == 2 { 0.0 } else { 1.0 }).collect();
        let row = test_row(&values, &noise, &weights, (&moments, &products));
        for first_step in [true, false] {
            let correct = |build: Build| {
                let (mut gathered, mut out) = (Gathered::default(), vec![0.0f32; 3 * width]);
                let planes = &mut planes_mut(&mut out, width);
                #[allow(unsafe_code)]
                // SAFETY: the CPU has AVX2 (tested above), and AVX-512 where it is asked for.
                match build {
                    Build::Avx512 => unsafe { correct_pixels_avx512(&row, first_step, &mut gathered, planes) },
                    Build::Avx2 => unsafe { correct_pixels_avx2(&row, first_step, &mut gathered, planes) },
                    Build::Portable => correct_pixels::<PIXELS>(&row, first_step, &mut gathered, planes),
                }
                (gathered, out)
            };
            let bits = |v: &[f32]| v.iter().map(|v| v.to_bits()).collect::<Vec<_>>();
            let gathered =
                |g: &Gathered| (g.samples.iter().map(|(x, _)| *x).collect::<Vec<_>>(), g.k.clone(), g.e.clone());
            let portable = correct(Build::Portable);
            let builds = [Build::Avx2, Build::Avx512];
            for build in builds.into_iter().filter(|b| !matches!(b, Build::Avx512) || crate::lanes::has_avx512()) {
                let wide = correct(build);
                assert_eq!(bits(&portable.1), bits(&wide.1), "{build:?}, first step: {first_step}");
                assert_eq!(gathered(&portable.0), gathered(&wide.0), "{build:?}, first step: {first_step}");
                // And the windows gathered, shrunk by each build.
                let shrunk = |build: Build| {
                    let Gathered { k, e, .. } = &portable.0;
                    let mut shrunk = vec![[0.0f64; 3]; k.len()];
                    #[allow(unsafe_code)]
                    // SAFETY: the CPU has AVX2 (tested above), and AVX-512 where it is asked for.
                    match build {
                        Build::Avx512 => unsafe { shrink_gathered_avx512(first_step, k, e, &mut shrunk) },
                        Build::Avx2 => unsafe { shrink_gathered_avx2(first_step, k, e, &mut shrunk) },
                        Build::Portable => shrink_gathered(first_step, k, e, &mut shrunk),
                    }
                    shrunk.iter().flatten().map(|v| v.to_bits()).collect::<Vec<_>>()
                };
                assert_eq!(shrunk(Build::Portable), shrunk(build), "{build:?} shrinking, first step: {first_step}");
            }
            // Both ways taken: windows solved in the lanes, and (the first step's indefinite
            // ones) gathered.
            let corrected = portable.1.iter().zip(values.concat()).filter(|(a, b)| a.to_bits() != b.to_bits()).count();
            assert!(corrected > 30, "first step {first_step}: only {corrected} samples corrected in the lanes");
            assert!(!first_step || portable.0.k.len() > 30, "only {} windows gathered", portable.0.k.len());
        }
    }

    #[test]
    fn noise_free_samples_are_kept_exactly() {
        let clean = texture(40, 30);
        let mut filtered = clean.clone();
        wiener_rgb(&mut filtered, &Image::zeros(40, 30, 3), None);
        assert_eq!(filtered, clean);
    }

    #[test]
    fn the_filter_removes_most_of_the_noise_and_keeps_the_texture() {
        let (width, height) = (64, 48);
        let clean = texture(width, height);
        let sigma = [0.005f32, 0.03, 0.015];
        let mut noisy = clean.clone();
        let mut rng = Rng(3);
        for (c, plane) in noisy.channels.iter_mut().enumerate() {
            for v in plane.iter_mut() {
                *v += sigma[c] * rng.gaussian();
            }
        }
        let mut variance = Image::zeros(width, height, 3);
        for (c, plane) in variance.channels.iter_mut().enumerate() {
            plane.fill(sigma[c] * sigma[c]);
        }
        let mut filtered = noisy.clone();
        wiener_rgb(&mut filtered, &variance, None);
        let error = |image: &Image, c: usize| {
            let sum: f64 =
                image.channels[c].iter().zip(&clean.channels[c]).map(|(a, b)| ((a - b) as f64).powi(2)).sum();
            (sum / (width * height) as f64).sqrt()
        };
        let ratios: Vec<f64> = (0..3).map(|c| error(&filtered, c) / error(&noisy, c)).collect();
        // The well-lit channel's texture is far above its noise (kept, no worse); the dimly lit
        // channels follow it and lose most of their noise.
        assert!(ratios[0] <= 1.0 && ratios[1] < 0.4 && ratios[2] < 0.4, "RMS error after / before: {ratios:?}");
    }

    /// Adversarial images: flat, one colour at many brightnesses (rank 1), one bright pixel in
    /// a flat field, values near 1e-6 and near 1e4, random texture, and a checker of one colour
    /// against black; each at an offset.
    fn adversarial(width: usize, height: usize) -> Vec<(&'static str, Image)> {
        let mut rng = Rng(17);
        let field = |f: &mut dyn FnMut(usize, usize, usize) -> f32| {
            let mut image = Image::zeros(width, height, 3);
            for y in 0..height {
                for x in 0..width {
                    for c in 0..3 {
                        image.channels[c][y * width + x] = f(x, y, c);
                    }
                }
            }
            image
        };
        let colour = [0.63f32, 0.065, 0.05];
        vec![
            ("flat", field(&mut |_, _, c| colour[c])),
            ("one colour, shaded (rank 1)", field(&mut |x, y, c| colour[c] * (0.2 + 0.05 * (x + 2 * y) as f32))),
            ("one bright pixel", field(&mut |x, y, c| if (x, y) == (7, 5) { 40.0 } else { colour[c] })),
            ("near 1e-6", field(&mut |x, _, c| 1e-6 * (1.0 + colour[c] + 0.01 * x as f32))),
            ("near 1e4", field(&mut |x, _, c| 1e4 * (1.0 + colour[c] + 1e-5 * x as f32))),
            ("texture", field(&mut |_, _, _| rng.uniform())),
            ("checker of one colour", field(&mut |x, y, c| if (x + y) % 2 == 0 { colour[c] } else { 0.0 })),
        ]
    }

    #[test]
    fn no_window_moves_a_sample_further_than_its_noise_and_no_noise_moves_nothing() {
        let (width, height) = (16, 12);
        let mut rng = Rng(23);
        let masked: Vec<bool> = (0..width * height).map(|p| p % 5 == 1).collect();
        for (name, clean) in adversarial(width, height) {
            let level = clean.channels.iter().flatten().fold(0.0f32, |m, v| m.max(v.abs())).max(1e-6);
            for sigma in [0.0, 1e-9, 1e-6, 1e-4, 5e-4, 1e-3, 5e-3, 1e-2] {
                // Noise relative to the image's level, and different per channel (green 4×).
                let sigmas = [sigma * level, 4.0 * sigma * level, sigma * level * 0.5];
                let mut noisy = clean.clone();
                for (c, plane) in noisy.channels.iter_mut().enumerate() {
                    plane.iter_mut().for_each(|v| *v += sigmas[c] * rng.gaussian());
                }
                let mut variance = Image::zeros(width, height, 3);
                for (c, plane) in variance.channels.iter_mut().enumerate() {
                    plane.fill(sigmas[c] * sigmas[c]);
                }
                for unusable in [None, Some(&masked[..])] {
                    let mut filtered = noisy.clone();
                    wiener_rgb(&mut filtered, &variance, unusable);
                    for c in 0..3 {
                        for p in 0..width * height {
                            let (before, after) = (noisy.channels[c][p], filtered.channels[c][p]);
                            assert!(after.is_finite(), "{name}, σ {sigma}: not finite");
                            let allowed = BOUND as f32 * sigmas[c] * 1.0001 + before.abs() * 1e-6;
                            assert!(
                                (after - before).abs() <= allowed,
                                "{name}, σ {sigma}, channel {c}, pixel {p}: moved {} (bound {allowed})",
                                after - before
                            );
                            if unusable.is_some_and(|u| u[p]) {
                                assert_eq!(after, before, "{name}: an unusable pixel changed");
                            }
                        }
                    }
                }
            }
        }
    }

    #[test]
    fn a_single_coloured_region_under_near_zero_noise_is_left_as_it_is() {
        // The case that moved S by three orders of magnitude: a region of one colour, a read
        // noise of 2e-9 (what the estimate said of a noise-free capture).
        let (width, height) = (24, 16);
        let clean = &adversarial(width, height)[1].1;
        let mut variance = Image::zeros(width, height, 3);
        variance.channels.iter_mut().for_each(|plane| plane.fill(4e-18));
        let mut filtered = clean.clone();
        wiener_rgb(&mut filtered, &variance, None);
        let moved = filtered.channels.iter().flatten().zip(clean.channels.iter().flatten());
        let largest = moved.fold(0.0f32, |m, (a, b)| m.max((a - b).abs()));
        assert!(largest <= 1e-8, "moved by {largest}");
    }
}
