//! Per-channel separation and the noise-aware estimate of each fixture's own image.
//!
//! The β model (one `S`, shares β shared by the three channels) is exact only while each
//! fixture's light has the same spectral shape at a pixel; a white specular highlight on a
//! coloured surface, inter-reflections, or a capture solved outside the space it was lit in break
//! it. Where the schedule tells the fixtures apart in a channel ([`Schedule::separable`]), the
//! unmixed `X_i(c) = Σ_k P_c[i][k] I_k(c)` is each fixture's own light, exactly, whatever the
//! model: that is per-channel separation. But `P_c` amplifies sensor noise, by a lot when two
//! fixtures' colours are close in a channel.
//!
//! The estimate combines the two by the noise model (`var I = read² + shot·I`, from the manifest
//! or estimated from the frames): with the separated deviation from the β model
//! `d = X_sep − β·S` and its standard deviation `σ_d` (propagated through `P_c`), it keeps
//! `X = β·S + soft(d̄, 3σ_d̄) + soft(d − d̄, 3σ_d)`: the deviation only where it stands out of the
//! noise, shrunk by the threshold, in two parts: `d̄`, its mean over the window of
//! [`crate::denoise`] (a highlight spans pixels, the noise does not, so `d̄` shows what one
//! pixel's noise hides), and the rest at the pixel. Noise-free, `X` is the exact separation;
//! where noise dominates it is the β model (the paper's formula for the swap). Deviations are
//! kept summing to zero over fixtures, so `Σ_i X_i` stays `S`, and each `X_i` non-negative.
//!
//! A stage: it reads pixels through [`crate::unmix`], and takes the noise model from the
//! manifest or [`crate::noise_estimate`]. It runs strip by strip of rows, the S filter first
//! where asked, each strip reading a halo of rows around its own ([`crate::window`]), so the
//! whole estimate makes nothing the size of the image but its outputs.

use rayon::prelude::*;

use std::ops::Range;

use crate::denoise::{filter_rows, REACH};
use crate::image::{chunk_planes_mut, Image};
use crate::lanes::{group, widest};
use crate::noise::NoiseModel;
use crate::noise_estimate::measure;
use crate::recycle::Buffer;
use crate::schedule::Schedule;
use crate::unmix::{with_captured_view, ReflectanceNoise, View};
use crate::window::{around, Band, Columns, HeldSums, RowRing, Rows, StripRows, Tile, RADIUS, TILE_COLUMNS};

/// Deviations smaller than this many standard deviations are taken for noise.
const THRESHOLD: f32 = 3.0;

/// The estimate of each fixture's image.
#[derive(Debug, Clone, PartialEq)]
pub struct Separation {
    /// Per fixture `i` and channel `c`, plane `3i + c`: the fixture's light under unit white.
    pub lights: Image,
    /// Per pixel, the predicted standard deviation of β (the largest over fixtures) under the
    /// noise model; 1 where no light reaches.
    pub beta_sigma: Image,
    /// The noise model used.
    pub noise: NoiseModel,
    /// The largest kept deviation from the β model, relative to the largest `S`: 0 means the
    /// separated lights add nothing to β and `S`.
    pub deviation: f32,
    /// Pixels without a usable measurement (clipped, or no light above the noise), from
    /// [`crate::pipeline::estimate`]; empty from [`separate`].
    pub unusable: Vec<bool>,
}

/// Separate the fixtures of solved frames (`frames` in schedule order, RGB, with `beta` and
/// `reflectance` from [`crate::solve::solve`]); `noise` from the manifest, or estimated.
pub fn separate(
    schedule: &Schedule,
    frames: &[Image],
    ambient: Option<&Image>,
    beta: &Image,
    reflectance: &Image,
    noise: Option<NoiseModel>,
) -> Separation {
    with_captured_view(schedule, frames, ambient, beta, reflectance, |view| {
        let noise = noise.unwrap_or_else(|| measure(view, None));
        let mut separation = Separation::empty();
        estimate_by_strips(view, noise, None, None, &mut separation);
        separation
    })
}

impl Separation {
    /// No planes yet, for [`crate::estimate_into`] to size and fill (it sets every field).
    pub fn empty() -> Self {
        let none = || Image::zeros(0, 0, 0);
        Separation {
            lights: none(),
            beta_sigma: none(),
            noise: NoiseModel::default(),
            deviation: 0.0,
            unusable: Vec::new(),
        }
    }
}

/// `image` made `width × height` with `planes` planes, its own kept where they already are
/// (their values stale, for a caller that writes every sample).
fn fit(image: &mut Image, width: usize, height: usize, planes: usize) {
    let fits = (image.width, image.height, image.channels.len()) == (width, height, planes);
    if !fits {
        *image = Image::zeros(width, height, planes);
    }
}

/// The noise-aware estimate of `view`'s capture, strip by strip, into `out` (its lights, β's
/// deviation, the noise and the largest deviation; its planes sized here where they are not
/// already): per strip of rows, with `filtered`, the variance of `S` and `S` filtered by it
/// (`crate::denoise`) into `filtered`, then each fixture's light separated around the
/// (filtered) β model, the `unusable` pixels left out of the windows. Nothing the size of the
/// image is made but the outputs, and those only where `out` and `filtered` do not hold them
/// yet: each strip reads its rows and a halo around them.
pub(crate) fn estimate_by_strips(
    view: &View,
    noise: NoiseModel,
    filtered: Option<&mut Image>,
    unusable: Option<&[bool]>,
    out: &mut Separation,
) {
    let (width, height) = (view.reflectance.width, view.reflectance.height);
    let cut = (strip_rows(width, height, rayon::current_num_threads()), TILE_COLUMNS);
    estimate_in_strips(view, noise, filtered, unusable, cut, out)
}

/// [`estimate_by_strips`] in strips of `strip` rows, each in tiles of at most `tile` columns
/// (the same for any).
fn estimate_in_strips(
    view: &View,
    noise: NoiseModel,
    mut filtered: Option<&mut Image>,
    unusable: Option<&[bool]>,
    (strip, tile): (usize, usize),
    out: &mut Separation,
) {
    let (width, height, n) = (view.reflectance.width, view.reflectance.height, view.schedule.fixtures);
    fit(&mut out.lights, width, height, 3 * n);
    fit(&mut out.beta_sigma, width, height, 1);
    if let Some(filtered) = filtered.as_deref_mut() {
        fit(filtered, width, height, 3);
    }
    let filter = filtered.is_some();
    let outputs = out.lights.channels.iter_mut().chain(&mut out.beta_sigma.channels);
    let outputs = outputs.chain(filtered.into_iter().flat_map(|f| f.channels.iter_mut()));
    let (deviation, brightest) = chunk_planes_mut(outputs, strip * width.max(1))
        .into_par_iter()
        .enumerate()
        .map(|(k, mut out)| {
            let rows = k * strip..((k + 1) * strip).min(height);
            estimate_strip_widest(view, &noise, filter, unusable, (rows, tile), &mut out)
        })
        .reduce(|| (0.0, 0.0), |(a, b), (c, d)| (a.max(c), b.max(d)));
    out.noise = noise;
    out.deviation = if brightest > 0.0 { deviation / brightest } else { 0.0 };
    out.unusable.clear();
}

/// Pixels per work item, about: each strip reads a halo of rows around its own (the S filter's
/// window moments cover `2 · REACH` more rows than the strip, its first step `4 · RADIUS` more),
/// so short strips repeat work: a 4K frame in strips of 68 rows took 5% more instructions than
/// in strips of 273, for the same outputs. What a strip holds beyond the rings of its stages is
/// four planes of a tile's rows (the window weights and the filtered `S`): ~6 MB a thread for a
/// 4K frame's tile of 1296 columns. (The variance of `S` is made a row at a time as the filter reads it: made
/// for a whole strip ahead, it had left the core's cache when its rows were read.)
const STRIP_PIXELS: usize = 1 << 20;

/// Rows per work item for an image `width × height` on `threads` threads: [`STRIP_PIXELS`] over
/// the width, but no more than gives every thread two strips (a 1080p frame is not cut in two
/// for sixteen threads), and at least 64.
fn strip_rows(width: usize, height: usize, threads: usize) -> usize {
    let shared = height.div_ceil(2 * threads.max(1));
    (STRIP_PIXELS / width.max(1)).min(shared).max(64)
}

widest! {
    /// [`estimate_strip`], compiled for the widest vectors the CPU has: its row loops sixteen
    /// f32 to a register with AVX-512, eight with AVX2, not four. What it calls for its rows
    /// (the S filter's stages, the window sums, the unmixing spans, the separation's row steps)
    /// is `#[inline(always)]` for that: a function left a call is compiled for the baseline CPU,
    /// and so was a closure handed down (the window sums take their rows from a slot, not a
    /// closure).
    fn estimate_strip_widest, estimate_strip_avx512, estimate_strip_avx2 => estimate_strip(
        view: &View,
        noise: &NoiseModel,
        filter: bool,
        unusable: Option<&[bool]>,
        cut: (Range<usize>, usize),
        out: &mut [&mut [f32]],
    ) -> (f32, f32)
}

/// The estimate of `rows` into `out` (the lights' planes, β's deviation, then with `filter`
/// the filtered `S`'s, each cut to these rows), in tiles of at most `tile` columns ([`Tile`]);
/// returns the largest kept deviation and the largest |S| (filtered, with `filter`) over the
/// rows: the deviation is told relative to it.
#[inline(always)]
fn estimate_strip(
    view: &View,
    noise: &NoiseModel,
    filter: bool,
    unusable: Option<&[bool]>,
    (rows, tile): (Range<usize>, usize),
    out: &mut [&mut [f32]],
) -> (f32, f32) {
    let (width, height) = (view.reflectance.width, view.reflectance.height);
    let reflectance: Vec<&[f32]> = view.reflectance.channels.iter().map(Vec::as_slice).collect();
    let near = around(&rows, RADIUS, height);
    let (lights, rest) = out.split_at_mut(3 * view.schedule.fixtures);
    let (beta_sigma, filtered_out) = rest.split_first_mut().expect("β's deviation plane");
    // A tile's own columns need the separation's window around them, and with `filter` the
    // filter's reach around that.
    let halo = if filter { REACH + RADIUS } else { RADIUS };
    // The rows the windows weigh: the filter's reach, else the separation's.
    let reach = if filter { around(&near, REACH, height) } else { near.clone() };
    let (mut deviation, mut brightest) = (0.0f32, 0.0f32);
    for tile in Tile::split(width, halo, tile) {
        let columns = &tile.columns;
        let weights = Band::weights(unusable, columns, height, reach.clone());
        let kept = if filter {
            let variance = ReflectanceNoise::new(view, noise, columns);
            let mut filtered = StripRows::new(columns.width(), height, near.clone());
            let noisy = Band::of(&reflectance, columns, height, reach.clone());
            filter_rows(&noisy, &variance, &weights, &mut filtered);
            // The brightest |S| found as its rows go out (a maximum: the same in any order).
            for y in rows.clone() {
                for (c, plane) in filtered_out.iter_mut().enumerate() {
                    let line = filtered.row(c, y);
                    brightest = brightest.max(largest_magnitude(&line[tile.local()]));
                    tile.copy_out(line, &rows, y, plane);
                }
            }
            separate_rows(view, &filtered, noise, &weights, &rows, &tile, lights, beta_sigma)
        } else {
            let reflectance = Band::of(&reflectance, columns, height, near.clone());
            separate_rows(view, &reflectance, noise, &weights, &rows, &tile, lights, beta_sigma)
        };
        weights.recycle();
        deviation = deviation.max(kept);
    }
    if !filter {
        let span = rows.start * width..rows.end * width;
        brightest = reflectance.iter().map(|plane| largest_magnitude(&plane[span.clone()])).fold(0.0, f32::max);
    }
    (deviation, brightest)
}

/// The largest `|v|` of `values` (0 for none; NaNs ignored, as `f32::max` does): the largest
/// `|v − 0|`, a block at a time (`v − 0` is `v`, to the bit).
#[inline(always)]
fn largest_magnitude(values: &[f32]) -> f32 {
    const ZEROS: [f32; 256] = [0.0; 256];
    let mut largest = 0.0f32;
    for block in values.chunks(ZEROS.len()) {
        largest = largest.max(largest_difference(block, &ZEROS[..block.len()]));
    }
    largest
}

/// Separate `rows` of `tile` around the β model with `reflectance` and the window `weights`
/// (which hold [`RADIUS`] rows around them, across the tile) into the tile's own columns of
/// `lights` and `beta_sigma` (cut to these rows); returns the largest kept deviation there.
#[inline(always)]
#[allow(clippy::too_many_arguments)] // a tile of a strip: the inputs, where, and the outputs
fn separate_rows<R: Rows>(
    view: &View,
    reflectance: &R,
    noise: &NoiseModel,
    weights: &Band<Buffer>,
    rows: &Range<usize>,
    tile: &Tile,
    lights: &mut [&mut [f32]],
    beta_sigma: &mut [f32],
) -> f32 {
    let (width, noisy) = (reflectance.width(), noise.read > 0.0 || noise.shot > 0.0);
    let mut scratch = Scratch::new(view.schedule.fixtures, tile.own.len());
    let mut largest = 0.0f32;
    if !noisy {
        for y in rows.clone() {
            let deviation =
                separated_row(view, None, reflectance, noise, (rows, tile), y, &mut scratch, lights, beta_sigma);
            largest = largest.max(deviation);
        }
        return largest;
    }
    let mut coherent = Coherent::new(view, width, reflectance.height(), rows.clone());
    while coherent.needs_samples() {
        coherent.push_row(view, reflectance, noise, &tile.columns);
        while let Some(y) = coherent.ready() {
            coherent.sum_next(weights);
            let (cached, at) = (Some(&coherent), (rows, tile));
            let deviation = separated_row(view, cached, reflectance, noise, at, y, &mut scratch, lights, beta_sigma);
            largest = largest.max(deviation);
        }
    }
    largest
}

/// [`separate_line`] of row `y` (one of `rows`) of `tile`'s own columns, into their rows of
/// `lights` and `beta_sigma` (cut to `rows`) where they are; returns the largest kept deviation.
#[inline(always)]
#[allow(clippy::too_many_arguments)] // one row: the inputs, where, and the outputs
fn separated_row<R: Rows>(
    view: &View,
    coherent: Option<&Coherent>,
    reflectance: &R,
    noise: &NoiseModel,
    (rows, tile): (&Range<usize>, &Tile),
    y: usize,
    scratch: &mut Scratch,
    lights: &mut [&mut [f32]],
    beta_sigma: &mut [f32],
) -> f32 {
    let out = tile.out(rows, y);
    if let Some(coherent) = coherent.filter(|_| fused_allowed()) {
        let at = (tile, y, out.clone());
        if let Some(deviation) =
            separated_row_fused(view, coherent, reflectance, noise, at, scratch, lights, beta_sigma)
        {
            return deviation;
        }
    }
    let mut lines = std::mem::take(&mut scratch.lines);
    let mut line: Vec<&mut [f32]> = lines.iter_mut().map(|line| &mut line[..]).collect();
    let deviation = separate_line(view, coherent, reflectance, noise, (tile, y), scratch, &mut line);
    for (plane, line) in lights.iter_mut().zip(&lines) {
        plane[out.clone()].copy_from_slice(line);
    }
    scratch.lines = lines;
    scratch.beta_sigma_into(&mut beta_sigma[out]);
    deviation
}

/// One row's per-pixel working planes in [`separate_line`] (over a tile's own columns: the
/// halo's are read by the windows, not estimated), kept across the rows of a strip.
struct Scratch {
    /// Per fixture (at most 16), the deviation kept at each pixel of the row (one channel at a
    /// time), and β's variance summed over channels.
    kept: Vec<Buffer>,
    beta_variance: Vec<Buffer>,
    /// Per pixel, the kept deviations' sum over fixtures, and `Σ_c weight_c S_c²`.
    sum: Buffer,
    den: Buffer,
    /// Per pixel of the channel, `(weight_c S_c / den)²`: how a fixture's variance in the
    /// channel reaches β's (the same for every fixture). And the lights' total over fixtures.
    reach: Buffer,
    total: Buffer,
    /// Where no window statistics are kept (no noise, or a channel the schedule does not
    /// separate): one fixture's separated light and its variance over the row.
    separated: Buffer,
    variance: Buffer,
    /// Per fixture `i` and channel `c` (plane `3i + c`), the row's lights.
    lines: Vec<Buffer>,
}

impl Scratch {
    #[inline(always)]
    fn new(fixtures: usize, width: usize) -> Self {
        let planes = |count: usize| (0..count).map(|_| Buffer::zeros(width)).collect();
        let counted = fixtures.min(16);
        Scratch {
            kept: planes(counted),
            beta_variance: planes(counted),
            sum: Buffer::zeros(width),
            den: Buffer::zeros(width),
            reach: Buffer::zeros(width),
            total: Buffer::zeros(width),
            separated: Buffer::zeros(width),
            variance: Buffer::zeros(width),
            lines: planes(3 * fixtures),
        }
    }

    /// `reach` in a channel weighted `weight`, where the row's `S` is `s`.
    #[inline(always)]
    fn reach_in(&mut self, weight: f32, s: &[f32]) {
        for ((reach, den), s) in self.reach.iter_mut().zip(&self.den).zip(s) {
            let w = weight * s / den;
            *reach = w * w;
        }
    }

    /// β's predicted standard deviation at each pixel of the row (the largest over fixtures)
    /// into `out`; 1 where no light reaches.
    #[inline(always)]
    fn beta_sigma_into(&self, out: &mut [f32]) {
        // A fixture at a time, then the root where light reaches: loops that vectorise (a
        // pixel at a time over the fixtures was a scalar loop with a scalar root).
        out.fill(0.0);
        for variance in &self.beta_variance {
            out.iter_mut().zip(variance.iter()).for_each(|(largest, v)| *largest = largest.max(*v));
        }
        for (out, den) in out.iter_mut().zip(self.den.iter()) {
            let sigma = out.sqrt();
            *out = if *den > 0.0 { sigma } else { 1.0 };
        }
    }
}

/// Estimate row `y` of `tile`'s own columns (with `S` from `reflectance`, which holds the tile's
/// halo too) into `out[3i + c]` (the row's own columns), and β's variance into `scratch`;
/// returns the largest kept deviation. The halo's columns are read by the windows and not
/// estimated: they are another tile's own. Plane by plane over the row, so each step is a loop
/// the compiler vectorises; each pixel's arithmetic is in the order a pixel-at-a-time estimate
/// would do it.
#[inline(always)]
fn separate_line<R: Rows>(
    view: &View,
    coherent: Option<&Coherent>,
    reflectance: &R,
    noise: &NoiseModel,
    (tile, y): (&Tile, usize),
    scratch: &mut Scratch,
    out: &mut [&mut [f32]],
) -> f32 {
    let (n, own) = (view.schedule.fixtures, tile.local());
    let row = tile.columns.pixels(y).start;
    let pixels = row + own.start..row + own.end;
    let weight = view.schedule.weight;
    let s: [&[f32]; 3] = std::array::from_fn(|c| &reflectance.row(c, y)[own.clone()]);
    // `Σ_c weight_c S_c²` in the order an iterator's `sum()` adds it up, zipped to vectorise.
    let empty: f32 = std::iter::empty::<f32>().sum();
    for (den, ((r, g), b)) in scratch.den.iter_mut().zip(s[0].iter().zip(s[1]).zip(s[2])) {
        *den = empty + weight[0] * r * r + weight[1] * g * g + weight[2] * b * b;
    }
    scratch.beta_variance.iter_mut().for_each(|v| v.fill(0.0));
    let mut largest = 0.0f32;
    for c in 0..3 {
        let separable = view.schedule.separable[c];
        let cached = coherent.filter(|_| separable);
        scratch.sum.fill(0.0);
        scratch.reach_in(weight[c], s[c]);
        // Only the first 16 fixtures' deviations are kept (β's variance too); the rest keep
        // the β model.
        for i in 0..n {
            let (plane, beta) = (3 * i + c, &view.beta.channels[i][pixels.clone()]);
            for ((o, b), s) in out[plane].iter_mut().zip(beta).zip(s[c]) {
                *o = b * s;
            }
            if i >= 16 {
                continue;
            }
            let variance: &[f32] = match cached {
                Some(coherent) => &coherent.variance(plane, y)[own.clone()],
                None => {
                    view.variance_span(pixels.clone(), c, i, noise, &mut scratch.variance);
                    &scratch.variance
                }
            };
            add_beta_variance(&scratch.den, &scratch.reach, variance, &mut scratch.beta_variance[i]);
            if !separable {
                continue;
            }
            // The coherent part (the window mean) against its own noise, and the rest against
            // the pixel's: noise-free the two add up to `d`.
            let (kept, sum) = (&mut scratch.kept[i], &mut scratch.sum);
            match cached {
                Some(coherent) => {
                    let (d, (sums_of_d, sums_of_variance)) =
                        (coherent.deviation(plane, y), coherent.window_sums(plane));
                    let (d, inverse) = (&d[own.clone()], &coherent.inverse()[own.clone()]);
                    let (sums_of_d, sums_of_variance) = (&sums_of_d[own.clone()], &sums_of_variance[own.clone()]);
                    let sums = sum.iter_mut().zip(kept.iter_mut());
                    let windows = sums_of_d.iter().zip(sums_of_variance).zip(inverse);
                    let deviations = d.iter().zip(variance).zip(windows);
                    for ((sum, kept), ((d, variance), ((sum_of_d, sum_of_variance), inverse))) in sums.zip(deviations) {
                        // The window's mean deviation, and the mean's variance (the mean
                        // variance over the count).
                        let (mean, mean_variance) = (sum_of_d * inverse, sum_of_variance * inverse * inverse);
                        *kept =
                            soft(mean, THRESHOLD * mean_variance.sqrt()) + soft(d - mean, THRESHOLD * variance.sqrt());
                        *sum += *kept;
                    }
                }
                None => {
                    view.separated_span(pixels.clone(), c, i, &mut scratch.separated);
                    let sums = sum.iter_mut().zip(kept.iter_mut());
                    let deviations = scratch.separated.iter().zip(out[plane].iter()).zip(variance);
                    for ((sum, kept), ((separated, light), variance)) in sums.zip(deviations) {
                        *kept = soft(0.0, 0.0) + soft(separated - light, THRESHOLD * variance.sqrt());
                        *sum += *kept;
                    }
                }
            }
        }
        if separable {
            let (kept, sum, total) = (&scratch.kept, &mut scratch.sum, &mut scratch.total);
            largest = largest.max(keep_summing_to_s(kept, sum, s[c], out, (c, n), total));
        }
    }
    largest
}

/// [`separated_row`] where the windows' statistics are at hand, for the common rigs (2 to 4
/// fixtures): [`GROUP`] pixels at a time through every channel, the fixtures' values in
/// registers, written where they go. The general loops make a pass over the row for each
/// step of each fixture in each channel (β·S, β's variance, the kept deviation, the
/// deviations' mean, the non-negative lights and their sum, the rescale), then copy the row
/// out. Each pixel's arithmetic is in the order of those loops: the same bits. `None` for
/// other rigs (the general loops then run).
#[inline(always)]
#[allow(clippy::too_many_arguments)] // one row: the inputs, where, and the outputs
fn separated_row_fused<R: Rows>(
    view: &View,
    coherent: &Coherent,
    reflectance: &R,
    noise: &NoiseModel,
    at: (&Tile, usize, Range<usize>),
    scratch: &mut Scratch,
    lights: &mut [&mut [f32]],
    beta_sigma: &mut [f32],
) -> Option<f32> {
    let planes = (lights, beta_sigma);
    match view.schedule.fixtures {
        2 => Some(separated_row_of::<2, R>(view, coherent, reflectance, noise, at, scratch, planes)),
        3 => Some(separated_row_of::<3, R>(view, coherent, reflectance, noise, at, scratch, planes)),
        4 => Some(separated_row_of::<4, R>(view, coherent, reflectance, noise, at, scratch, planes)),
        _ => None,
    }
}

/// Whether [`separated_row_fused`] may run: always, but while a test holds it to the general
/// loops (which it then asks for; any other test running meanwhile gets the same bits).
#[inline(always)]
fn fused_allowed() -> bool {
    #[cfg(test)]
    return !tests::GENERAL_LOOPS.load(std::sync::atomic::Ordering::Relaxed);
    #[cfg(not(test))]
    true
}

/// Pixels [`separated_row_fused`] takes at a time: sixteen f32, an AVX-512 register (two AVX2).
const GROUP: usize = 16;

/// [`separated_row_fused`] for `N` fixtures.
#[inline(always)]
fn separated_row_of<const N: usize, R: Rows>(
    view: &View,
    coherent: &Coherent,
    reflectance: &R,
    noise: &NoiseModel,
    (tile, y, out): (&Tile, usize, Range<usize>),
    scratch: &mut Scratch,
    (lights, beta_sigma): (&mut [&mut [f32]], &mut [f32]),
) -> f32 {
    let own = tile.local();
    let len = own.len();
    let row = tile.columns.pixels(y).start;
    let pixels = row + own.start..row + own.end;
    let separable = view.schedule.separable;
    // A channel the schedule does not separate keeps the β model; its variances (β's) go
    // through the lines the general loops write the row's lights to.
    for c in (0..3).filter(|c| !separable[*c]) {
        for i in 0..N {
            view.variance_span(pixels.clone(), c, i, noise, &mut scratch.lines[3 * i + c]);
        }
    }
    let mut planes = RowPlanes::<N> {
        weight: view.schedule.weight,
        s: [&[][..]; 3],
        inverse: &coherent.inverse()[own.clone()][..len],
        beta: [&[][..]; N],
        channels: [ChannelPlanes::default(); 3],
    };
    for (c, channel) in planes.channels.iter_mut().enumerate() {
        planes.s[c] = &reflectance.row(c, y)[own.clone()][..len];
        channel.separable = separable[c];
        for i in 0..N {
            let plane = 3 * i + c;
            if channel.separable {
                let ((d, v), (sums_of_d, sums_of_variance)) = (coherent.samples(plane, y), coherent.window_sums(plane));
                (channel.deviation[i], channel.variance[i]) = (&d[own.clone()][..len], &v[own.clone()][..len]);
                channel.sums_of_d[i] = &sums_of_d[own.clone()][..len];
                channel.sums_of_variance[i] = &sums_of_variance[own.clone()][..len];
            } else {
                channel.variance[i] = &scratch.lines[plane][..len];
            }
        }
    }
    for i in 0..N {
        planes.beta[i] = &view.beta.channels[i][pixels.clone()][..len];
    }
    let mut lights = lights.iter_mut().map(|plane| &mut plane[out.clone()]);
    let mut lights: [[&mut [f32]; 3]; N] =
        std::array::from_fn(|_| std::array::from_fn(|_| lights.next().expect("a fixture's light in a channel")));
    let beta_sigma = &mut beta_sigma[out.clone()];
    let mut largest = [0.0f32; GROUP];
    let mut x = 0;
    while x + GROUP <= len {
        planes.separate_at::<GROUP>(x, &mut lights, beta_sigma, &mut largest);
        x += GROUP;
    }
    while x < len {
        planes.separate_at::<1>(x, &mut lights, beta_sigma, &mut largest);
        x += 1;
    }
    largest.into_iter().fold(0.0, f32::max)
}

/// What [`separated_row_fused`] reads of a row, each plane cut to the row's own pixels: `S`,
/// the windows' inverse counts, each fixture's β, and per channel its planes.
struct RowPlanes<'a, const N: usize> {
    weight: [f32; 3],
    s: [&'a [f32]; 3],
    inverse: &'a [f32],
    beta: [&'a [f32]; N],
    channels: [ChannelPlanes<'a, N>; 3],
}

/// Per fixture in a channel, the deviations and their variances and window sums where the
/// schedule separates the channel (else only the variances, and the β model kept).
#[derive(Clone, Copy)]
struct ChannelPlanes<'a, const N: usize> {
    separable: bool,
    deviation: [&'a [f32]; N],
    variance: [&'a [f32]; N],
    sums_of_d: [&'a [f32]; N],
    sums_of_variance: [&'a [f32]; N],
}

impl<const N: usize> Default for ChannelPlanes<'_, N> {
    fn default() -> Self {
        let none = [&[][..]; N];
        ChannelPlanes { separable: false, deviation: none, variance: none, sums_of_d: none, sums_of_variance: none }
    }
}

impl<const N: usize> RowPlanes<'_, N> {
    /// Pixels `x..x + L`: each fixture's light in each channel and β's deviation out, and the
    /// largest kept deviation into `largest` (lane by lane). Each step a loop over the lanes,
    /// one vector operation.
    #[inline(always)]
    #[allow(clippy::needless_range_loop)] // a lane or a fixture indexes several arrays at once
    fn separate_at<const L: usize>(
        &self,
        x: usize,
        lights: &mut [[&mut [f32]; 3]; N],
        beta_sigma: &mut [f32],
        largest: &mut [f32; GROUP],
    ) {
        let s = [group::<L>(self.s[0], x), group::<L>(self.s[1], x), group::<L>(self.s[2], x)];
        let inverse = group::<L>(self.inverse, x);
        // Fixture by fixture in a loop, not by `array::from_fn`, whose closure was left a call
        // (built for the baseline CPU, its sixteen lanes passed back through memory: 5% of the
        // estimate).
        let mut beta = [[0.0f32; L]; N];
        for i in 0..N {
            beta[i] = group::<L>(self.beta[i], x);
        }
        // `Σ_c weight_c S_c²` in the order an iterator's `sum()` adds it up, as the general loop.
        let (empty, weight): (f32, _) = (std::iter::empty::<f32>().sum(), self.weight);
        let mut den = [0.0f32; L];
        for l in 0..L {
            den[l] =
                empty + weight[0] * s[0][l] * s[0][l] + weight[1] * s[1][l] * s[1][l] + weight[2] * s[2][l] * s[2][l];
        }
        let (mut beta_variance, mut most) = ([[0.0f32; L]; N], [0.0f32; L]);
        for (c, channel) in self.channels.iter().enumerate() {
            let mut reach = [0.0f32; L];
            for l in 0..L {
                let w = weight[c] * s[c][l] / den[l];
                reach[l] = w * w;
            }
            let mut model = [[0.0f32; L]; N];
            for i in 0..N {
                let variance = group::<L>(channel.variance[i], x);
                for l in 0..L {
                    model[i][l] = beta[i][l] * s[c][l];
                    beta_variance[i][l] += if den[l] > 0.0 { reach[l] * variance[l] } else { 0.0 };
                }
            }
            if channel.separable {
                channel.keep_deviations(x, &s[c], &inverse, &mut model, &mut most);
            }
            for (i, light) in model.iter().enumerate() {
                lights[i][c][x..x + L].copy_from_slice(light);
            }
        }
        let mut sigma = [0.0f32; L];
        for l in 0..L {
            let variance = beta_variance.iter().fold(0.0f32, |largest, v| largest.max(v[l]));
            sigma[l] = if den[l] > 0.0 { variance.sqrt() } else { 1.0 };
        }
        beta_sigma[x..x + L].copy_from_slice(&sigma);
        for l in 0..L {
            largest[l] = if most[l] > largest[l] { most[l] } else { largest[l] };
        }
    }
}

impl<const N: usize> ChannelPlanes<'_, N> {
    /// The β model's lights `model` of pixels `x..x + L` in a separated channel (`S` there
    /// `s`, the windows' inverse counts `inverse`) moved by the deviations kept, as
    /// [`separate_line`] and [`keep_summing_to_s`] move them; the largest kept into `most`.
    #[inline(always)]
    #[allow(clippy::needless_range_loop)] // a lane or a fixture indexes several arrays at once
    fn keep_deviations<const L: usize>(
        &self,
        x: usize,
        s: &[f32; L],
        inverse: &[f32; L],
        model: &mut [[f32; L]; N],
        most: &mut [f32; L],
    ) {
        let (mut kept, mut sum) = ([[0.0f32; L]; N], [0.0f32; L]);
        for i in 0..N {
            let (d, variance) = (group::<L>(self.deviation[i], x), group::<L>(self.variance[i], x));
            let (sums_of_d, sums_of_variance) =
                (group::<L>(self.sums_of_d[i], x), group::<L>(self.sums_of_variance[i], x));
            for l in 0..L {
                let (mean, mean_variance) = (sums_of_d[l] * inverse[l], sums_of_variance[l] * inverse[l] * inverse[l]);
                kept[i][l] =
                    soft(mean, THRESHOLD * mean_variance.sqrt()) + soft(d[l] - mean, THRESHOLD * variance[l].sqrt());
                sum[l] += kept[i][l];
            }
        }
        // The kept deviations' mean over the fixtures, taken off each (so they sum to zero).
        let mut mean_kept = [0.0f32; L];
        for l in 0..L {
            mean_kept[l] = sum[l] / N as f32;
        }
        let mut total = [0.0f32; L];
        for i in 0..N {
            for l in 0..L {
                let difference = (kept[i][l] - mean_kept[l]).abs();
                most[l] = if difference > most[l] { difference } else { most[l] };
                model[i][l] = (model[i][l] + kept[i][l] - mean_kept[l]).max(0.0);
                total[l] += model[i][l];
            }
        }
        for l in 0..L {
            let (apply, rescale) = ((total[l] > 0.0) & (s[l] > 0.0), s[l] / total[l]);
            let scale = if apply { rescale } else { 1.0 };
            for light in model.iter_mut() {
                light[l] *= scale;
            }
        }
    }
}

/// A fixture's `variance` in a channel through its `reach` added to β's `accumulated` variance,
/// where light reaches (`den > 0`), and 0 added elsewhere (the same: the sums are never −0).
/// Every value stored: a select between old and new compiled to a masked store, microcoded on
/// AMD's cores and the separation's slowest instruction.
#[inline(always)]
fn add_beta_variance(den: &[f32], reach: &[f32], variance: &[f32], accumulated: &mut [f32]) {
    for (v, ((den, reach), variance)) in accumulated.iter_mut().zip(den.iter().zip(reach).zip(variance)) {
        *v += if *den > 0.0 { reach * variance } else { 0.0 };
    }
}

/// Keep `Σ_i X_i = S` in channel `c`: the kept deviations (`kept[i]`, summing to `sum`) made
/// to sum to zero over the `n` fixtures, each light kept ≥ 0 (rescaled to `S` where that moved
/// it). Returns the largest deviation kept. A fixture at a time over the row (`sum` and
/// `total` are scratch: the mean deviation, then the scale; the lights' sum), each pixel's
/// arithmetic in the order of a pixel at a time, each loop one that vectorises and stores every
/// value (a select between a stored value and a new one compiled to a masked store, microcoded
/// on AMD's cores).
#[inline(always)]
fn keep_summing_to_s(
    kept: &[Buffer],
    sum: &mut [f32],
    s: &[f32],
    out: &mut [&mut [f32]],
    (c, n): (usize, usize),
    total: &mut [f32],
) -> f32 {
    // Per pixel, the kept deviations' mean (in place of their sum).
    let mean = sum;
    mean.iter_mut().for_each(|m| *m /= n as f32);
    let mut largest = 0.0f32;
    total.fill(0.0);
    for (i, kept) in kept.iter().enumerate() {
        largest = largest.max(largest_difference(kept, mean));
        let light = out[3 * i + c].iter_mut().zip(total.iter_mut());
        for ((light, total), (kept, mean)) in light.zip(kept.iter().zip(mean.iter())) {
            let value = (*light + kept - mean).max(0.0);
            *light = value;
            *total += value;
        }
    }
    // Where the non-negative lights no longer sum to `S`, rescaled to it: the scale in place of
    // the mean, 1 where not rescaled (times 1 is the same bits).
    let scale = mean;
    for (scale, (total, s)) in scale.iter_mut().zip(total.iter().zip(s)) {
        let (apply, rescale) = ((*total > 0.0) & (*s > 0.0), s / total);
        *scale = if apply { rescale } else { 1.0 };
    }
    for i in 0..kept.len() {
        out[3 * i + c].iter_mut().zip(scale.iter()).for_each(|(light, scale)| *light *= scale);
    }
    largest
}

/// The largest `|a − b|` (0 for none; NaNs ignored, as `f32::max` does), sixteen lanes at a
/// time: a maximum is the same in any order. Each lane keeps the larger by a comparison (a NaN
/// compares false, so it is passed over): one vector maximum, where `f32::max`'s NaN rule took
/// three more instructions a vector.
#[inline(always)]
fn largest_difference(a: &[f32], b: &[f32]) -> f32 {
    let mut lanes = [0.0f32; 16];
    let (whole_a, whole_b) = (a.chunks_exact(16), b.chunks_exact(16));
    let rest = whole_a.remainder().iter().zip(whole_b.remainder());
    for (a, b) in whole_a.zip(whole_b) {
        for l in 0..16 {
            let difference = (a[l] - b[l]).abs();
            lanes[l] = if difference > lanes[l] { difference } else { lanes[l] };
        }
    }
    rest.fold(lanes.into_iter().fold(0.0, f32::max), |m, (a, b)| m.max((a - b).abs()))
}

/// Per fixture `i` and separable channel `c` (plane `3i + c`): the deviation `d` from the β
/// model and its variance under the noise model, streamed down a tile of a strip a row at a
/// time (its rows and [`RADIUS`] around them), and for each of the strip's rows their window
/// sums and the inverse of the window's count, which make the window means where they are read
/// (the mean's variance: the mean variance over the count). Only the window's rows are held: a
/// strip's worth of these planes was tens of megabytes written once and read once from memory,
/// in pages the kernel zeroed first.
struct Coherent {
    /// The planes `3i + c` of the separable channels, in the order the window holds them.
    separable: Vec<usize>,
    /// Per plane `3i + c`, where it is among `separable`.
    slot: Vec<Option<usize>>,
    /// Per sample row in the window, per separable plane its deviation and its variance.
    samples: RowRing,
    /// Their window sums, weighted by the usable pixels' weights (summed from the weights'
    /// band and `samples`, where they are: copied into a ring of their own, the weights were
    /// a plane more written a row): the counts, then per separable plane its deviation's and
    /// its variance's.
    window: HeldSums,
    /// Per pixel of the row last summed, its window count's inverse (0 for none).
    inverse: Buffer,
    width: usize,
}

/// `v` shrunk towards 0 by `tau` (soft thresholding); 0 for a NaN (no deviation kept).
#[inline(always)]
fn soft(v: f32, tau: f32) -> f32 {
    (v.abs() - tau).max(0.0).copysign(v)
}

impl Coherent {
    /// The deviations of a strip `rows` of an image `width × height`, read from its rows and
    /// [`RADIUS`] around them: what a single pixel's noise hides (in the channels the schedule
    /// separates poorly).
    #[inline(always)]
    fn new(view: &View, width: usize, height: usize, rows: Range<usize>) -> Self {
        let planes = 3 * view.schedule.fixtures;
        let separable: Vec<usize> = (0..planes).filter(|plane| view.schedule.separable[plane % 3]).collect();
        let mut slot = vec![None; planes];
        separable.iter().enumerate().for_each(|(j, &plane)| slot[plane] = Some(j));
        let window = HeldSums::new(width, height, rows, 1 + 2 * separable.len(), true);
        let samples = RowRing::new(2 * RADIUS + 1, 2 * separable.len() * width);
        let inverse = Buffer::zeros(width);
        Coherent { inverse, separable, slot, samples, window, width }
    }

    fn needs_samples(&self) -> bool {
        self.window.needs_samples()
    }

    /// The next sample row in: each separable plane's deviation from the β model (with `S`
    /// from `reflectance`) and its variance under `noise`.
    #[inline(always)]
    fn push_row<R: Rows>(&mut self, view: &View, reflectance: &R, noise: &NoiseModel, columns: &Columns) {
        let width = reflectance.width();
        let v = self.window.push();
        let pixels = columns.pixels(v);
        let planes = self.samples.row_mut(v);
        for (&plane, planes) in self.separable.iter().zip(planes.chunks_exact_mut((2 * width).max(1))) {
            let (i, c) = (plane / 3, plane % 3);
            let (deviation, variance) = planes.split_at_mut(width);
            let (s, beta) = (reflectance.row(c, v), &view.beta.channels[i][pixels.clone()]);
            view.deviation_span(pixels.clone(), (c, i), (beta, s), deviation);
            view.variance_span(pixels.clone(), c, i, noise, variance);
        }
    }

    /// The next row whose window's samples are all in.
    fn ready(&self) -> Option<usize> {
        self.window.ready()
    }

    /// The window sums of the row [`Self::ready`] names (the samples weighted by `weights`),
    /// and its counts' inverses.
    #[inline(always)]
    fn sum_next(&mut self, weights: &Band<Buffer>) {
        let (samples, width) = (&self.samples, self.width);
        self.window.sum_into(weights, |q, v| &samples.row(v)[(q - 1) * width..][..width], None);
        let count = &self.window.sums()[..self.width];
        // One division a pixel for all its planes' means (the separation's rows were bound by
        // their divisions, three for each plane).
        for (inverse, count) in self.inverse.iter_mut().zip(count) {
            *inverse = if *count > 0.0 { 1.0 / count } else { 0.0 };
        }
    }

    /// Row `y`'s samples of plane `plane`'s deviation and its variance (`y` still in the window).
    fn samples(&self, plane: usize, y: usize) -> (&[f32], &[f32]) {
        let (j, width) = (self.slot[plane].expect("a separable plane"), self.width);
        self.samples.row(y)[2 * j * width..][..2 * width].split_at(width)
    }

    fn deviation(&self, plane: usize, y: usize) -> &[f32] {
        self.samples(plane, y).0
    }

    fn variance(&self, plane: usize, y: usize) -> &[f32] {
        self.samples(plane, y).1
    }

    /// The window sums of plane `plane`'s deviation and of its variance over the row last
    /// summed: times [`Self::inverse`], their means (0 where a window counts nothing).
    fn window_sums(&self, plane: usize) -> (&[f32], &[f32]) {
        let (j, width) = (self.slot[plane].expect("a separable plane"), self.width);
        self.window.sums()[(1 + 2 * j) * width..][..2 * width].split_at(width)
    }

    /// Per pixel of the row last summed, its window count's inverse (0 for none).
    fn inverse(&self) -> &[f32] {
        &self.inverse
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::lanes::Build;
    use crate::scene::{add_sensor_noise, compose, render, SceneSpec};
    use crate::ResolvedManifest;

    /// Eight lanes at a time give the maximum a pixel at a time does, NaNs ignored, at every
    /// length around the lanes' width.
    #[test]
    fn the_largest_difference_and_magnitude_are_the_running_maximums() {
        let mut rng = crate::rng::Rng(17);
        for len in 0..40 {
            let mut a: Vec<f32> = (0..len).map(|_| rng.gaussian()).collect();
            let b: Vec<f32> = (0..len).map(|_| rng.gaussian()).collect();
            if len % 3 == 1 {
                a[len / 2] = f32::NAN;
            }
            let running = a.iter().zip(&b).fold(0.0f32, |m, (a, b)| m.max((a - b).abs()));
            assert_eq!(largest_difference(&a, &b).to_bits(), running.to_bits(), "length {len}");
            let running = a.iter().fold(0.0f32, |m, a| m.max(a.abs()));
            assert_eq!(largest_magnitude(&a).to_bits(), running.to_bits(), "length {len}");
        }
    }

    /// Soft thresholding shrinks towards 0 by `tau` and keeps the sign (a zero's too, as the
    /// product with `signum` did); a NaN deviation is none kept.
    #[test]
    fn soft_thresholding_shrinks_by_tau_keeps_the_sign_and_drops_a_nan() {
        let bits = |v: f32| v.to_bits();
        assert_eq!(bits(soft(0.75, 0.25)), bits(0.5));
        assert_eq!(bits(soft(-0.75, 0.25)), bits(-0.5));
        assert_eq!(bits(soft(0.125, 0.25)), bits(0.0));
        assert_eq!(bits(soft(-0.125, 0.25)), bits(-0.0));
        assert_eq!(bits(soft(-0.0, 0.0)), bits(-0.0));
        assert_eq!(soft(f32::NAN, 0.25), 0.0);
        assert_eq!(bits(soft(f32::INFINITY, 1e30)), bits(f32::INFINITY));
    }

    /// The AVX-512 and AVX2 builds of a strip are the portable one to the bit (CI's machines
    /// take the widest in every other test), with and without the S filter, some pixels
    /// unusable.
    #[cfg(target_arch = "x86_64")]
    #[test]
    fn the_avx512_and_avx2_strips_are_the_portable_one_to_the_bit() {
        if !std::arch::is_x86_feature_detected!("avx2") {
            return;
        }
        let (width, height) = (37, 40);
        let (schedule, frames, beta, reflectance) = noisy_swap(width, height);
        let unusable: Vec<bool> = (0..width * height).map(|p| p % 29 == 4).collect();
        let noise = NoiseModel { read: 0.004, shot: 0.002 };
        with_captured_view(&schedule, &frames, None, &beta, &reflectance, |view| {
            for filter in [true, false] {
                let strip = |build: Build| {
                    let mut planes = vec![vec![0.0f32; width * height]; 7 + if filter { 3 } else { 0 }];
                    let mut out: Vec<&mut [f32]> = planes.iter_mut().map(Vec::as_mut_slice).collect();
                    // In tiles of 16 columns: the tiles' halos and edges in each build.
                    let (rows, usable) = ((0..height, 16), Some(&unusable[..]));
                    #[allow(unsafe_code)]
                    // SAFETY: the CPU has AVX2 (tested above), and AVX-512 where it is asked for.
                    let (deviation, brightest) = match build {
                        Build::Avx512 => unsafe { estimate_strip_avx512(view, &noise, filter, usable, rows, &mut out) },
                        Build::Avx2 => unsafe { estimate_strip_avx2(view, &noise, filter, usable, rows, &mut out) },
                        Build::Portable => estimate_strip(view, &noise, filter, usable, rows, &mut out),
                    };
                    let bits: Vec<u32> = planes.iter().flatten().map(|v| v.to_bits()).collect();
                    (deviation.to_bits(), brightest.to_bits(), bits)
                };
                let portable = strip(Build::Portable);
                assert!(portable.0 != 0 && portable.1 != 0, "nothing kept, or no light");
                assert_eq!(strip(Build::Avx2), portable, "AVX2, filter: {filter}");
                if crate::lanes::has_avx512() {
                    assert_eq!(strip(Build::Avx512), portable, "AVX-512, filter: {filter}");
                }
            }
        });
    }

    /// Set while [`the_fused_row_is_the_general_loops_to_the_bit`] runs the general loops.
    pub(super) static GENERAL_LOOPS: std::sync::atomic::AtomicBool = std::sync::atomic::AtomicBool::new(false);

    /// The fused row ([`separated_row_fused`]) is the general loops' row to the bit: 2, 3 and 4
    /// fixtures (and 5, which it leaves to them), every channel separated or one kept to the β
    /// model, rows of 37 pixels (two groups and a tail), some pixels unusable and some black,
    /// the S filter on and off; and each case keeps deviations, so the fused arithmetic runs.
    #[test]
    fn the_fused_row_is_the_general_loops_to_the_bit() {
        use std::sync::atomic::Ordering::Relaxed;
        let (width, height) = (37, 24);
        let mut rng = crate::rng::Rng(23);
        for (n, blue_shared) in [(2, false), (2, true), (3, false), (3, true), (4, false), (5, false)] {
            // Frame k lights fixture i in a colour of its own; with `blue_shared`, every
            // fixture's blue the same in every frame (the channel tells none apart). Drawn until
            // the schedule separates every other channel.
            let names: Vec<String> = (0..n).map(|i| format!("f{i}")).collect();
            let (colours, schedule) = (0..100)
                .find_map(|_| {
                    // Each frame's own fixture bright, the others dim (one light at a time, nearly).
                    let mut channel =
                        |own: bool| if own { 0.6 + 0.3 * rng.uniform() } else { 0.05 + 0.1 * rng.uniform() };
                    let colours: Vec<Vec<[f32; 3]>> = (0..n)
                        .map(|k| {
                            (0..n)
                                .map(|i| {
                                    [channel(i == k), channel(i == k), if blue_shared { 0.3 } else { channel(i == k) }]
                                })
                                .collect()
                        })
                        .collect();
                    let frames: Vec<serde_json::Value> = colours
                        .iter()
                        .enumerate()
                        .map(|(k, frame)| {
                            let emit: serde_json::Map<_, _> =
                                names.iter().zip(frame).map(|(name, c)| (name.clone(), serde_json::json!(c))).collect();
                            serde_json::json!({"image": format!("{k}.exr"), "emit": emit})
                        })
                        .collect();
                    let text = serde_json::json!({"symlight": 1, "name": "t", "colorspace": "ACEScg",
                        "fixtures": names, "frames": frames});
                    let manifest = ResolvedManifest::parse(&text.to_string(), "t.json".as_ref()).unwrap();
                    let schedule = Schedule::compile(&manifest).ok()?;
                    (schedule.separable == [true, true, !blue_shared]).then_some((colours, schedule))
                })
                .expect("a schedule that separates the channels asked");
            let mut spec = SceneSpec::two_fixtures(width, height, 5);
            spec.specular = 1.0;
            spec.lights = (0..n)
                .map(|i| crate::scene::PointLight {
                    position: [0.3 + 0.25 * i as f32, 0.2 + 0.15 * i as f32, 0.5],
                    intensity: 0.3,
                })
                .collect();
            let scene = render(&spec);
            let frames: Vec<Image> = colours
                .iter()
                .enumerate()
                .map(|(k, frame)| {
                    let mut image = compose(&scene, frame, false, 1.0);
                    add_sensor_noise(&mut image, 0.001, 0.0005, 40 + k as u64);
                    // Some pixels black in every frame: no light reaches them (`S` = 0).
                    for plane in &mut image.channels {
                        plane.iter_mut().skip(3).step_by(41).for_each(|v| *v = 0.0);
                    }
                    image
                })
                .collect();
            let (mut beta, mut reflectance) = (Image::zeros(width, height, n), Image::zeros(width, height, 3));
            let planes = crate::unmix::planes(&frames);
            crate::solve::solve_planes(&schedule, &planes, None, &mut beta.channels, &mut reflectance.channels);
            let unusable: Vec<bool> = (0..width * height).map(|p| p % 31 == 7).collect();
            let noise = NoiseModel { read: 0.001, shot: 0.0005 };
            with_captured_view(&schedule, &frames, None, &beta, &reflectance, |view| {
                for filter in [true, false] {
                    let strip = |general: bool| {
                        GENERAL_LOOPS.store(general, Relaxed);
                        let mut planes = vec![vec![0.0f32; width * height]; 3 * n + 1 + if filter { 3 } else { 0 }];
                        let mut out: Vec<&mut [f32]> = planes.iter_mut().map(Vec::as_mut_slice).collect();
                        let cut = (0..height, 64);
                        let (deviation, brightest) =
                            estimate_strip_widest(view, &noise, filter, Some(&unusable), cut, &mut out);
                        GENERAL_LOOPS.store(false, Relaxed);
                        let bits: Vec<u32> = planes.iter().flatten().map(|v| v.to_bits()).collect();
                        (deviation.to_bits(), brightest.to_bits(), bits)
                    };
                    let (fused, general) = (strip(false), strip(true));
                    assert!(f32::from_bits(general.0) > 0.0, "{n} fixtures: no deviation kept");
                    assert!(fused == general, "{n} fixtures, blue shared: {blue_shared}, filter: {filter}");
                }
            });
        }
    }

    /// A noisy rendered swap, `width × height`, solved: its schedule, frames, β and `S`.
    fn noisy_swap(width: usize, height: usize) -> (Schedule, [Image; 2], Image, Image) {
        let (key, fill) = ([0.77, 0.11, 0.19], [0.07, 0.08, 0.23]);
        let text = serde_json::json!({"symlight": 1, "name": "t", "colorspace": "ACEScg", "fixtures": ["key", "fill"],
            "frames": [{"image": "A.exr", "emit": {"key": key, "fill": fill}},
                       {"image": "B.exr", "emit": {"key": fill, "fill": key}}]});
        let schedule =
            Schedule::compile(&ResolvedManifest::parse(&text.to_string(), "t.json".as_ref()).unwrap()).unwrap();
        let scene = render(&SceneSpec::two_fixtures(width, height, 3));
        let mut frames = [compose(&scene, &[key, fill], false, 1.0), compose(&scene, &[fill, key], false, 1.0)];
        frames.iter_mut().enumerate().for_each(|(k, f)| add_sensor_noise(f, 0.004, 0.002, k as u64));
        let (mut beta, mut reflectance) = (Image::zeros(width, height, 2), Image::zeros(width, height, 3));
        crate::solve::solve_planes(
            &schedule,
            &crate::unmix::planes(&frames),
            None,
            &mut beta.channels,
            &mut reflectance.channels,
        );
        (schedule, frames, beta, reflectance)
    }

    /// A wide frame's strips are about a megapixel; a frame with fewer than two such strips a
    /// thread is cut so that every thread has two, and no strip is under 64 rows.
    #[test]
    fn strips_are_a_megapixel_unless_the_threads_want_more_of_them() {
        assert_eq!(strip_rows(3840, 2160, 2), 273);
        assert_eq!(strip_rows(1920, 1080, 2), 270);
        assert_eq!(strip_rows(1920, 1080, 16), 64);
        assert_eq!(strip_rows(7680, 4320, 2), 136);
        assert_eq!(strip_rows(0, 5, 0), 64);
    }

    /// Every strip and tile reads the halo it needs: cut into strips of 64 rows or of 3 (thinner
    /// than the halo), in tiles of 16 columns or of 5 (narrower than the halo), the estimate is
    /// the whole image's in one piece, bit for bit.
    #[test]
    fn the_estimate_does_not_depend_on_how_the_image_is_cut() {
        let (width, height) = (37, 150);
        let (schedule, frames, beta, reflectance) = noisy_swap(width, height);
        let unusable: Vec<bool> = (0..width * height).map(|p| p % 29 == 4).collect();
        let noise = NoiseModel { read: 0.004, shot: 0.002 };
        with_captured_view(&schedule, &frames, None, &beta, &reflectance, |view| {
            for filter in [true, false] {
                // Into fresh planes, and again into the planes of an earlier estimate (stale
                // values that every sample must overwrite).
                let (mut reused, mut reused_filtered) = (Separation::empty(), reflectance.clone());
                let mut estimate = |cut: (usize, usize), fresh: bool| {
                    let (mut out, mut filtered) = (Separation::empty(), Image::zeros(0, 0, 0));
                    let (out, filtered) = match fresh {
                        true => (&mut out, &mut filtered),
                        false => (&mut reused, &mut reused_filtered),
                    };
                    estimate_in_strips(view, noise, filter.then_some(&mut *filtered), Some(&unusable), cut, out);
                    (out.clone(), filter.then(|| filtered.clone()))
                };
                let whole = estimate((height, width), true);
                assert!(
                    whole.0.deviation > 0.0 && whole.1.as_ref().is_none_or(|f| f != &reflectance),
                    "nothing to compare"
                );
                let cuts =
                    [((64, width), true), ((3, 16), true), ((3, 5), false), ((64, 16), false), ((height, 5), true)];
                for ((strip, tile), fresh) in cuts {
                    let cut = format!("strips of {strip} rows, tiles of {tile} columns, fresh planes: {fresh}");
                    assert_eq!(estimate((strip, tile), fresh), whole, "{cut}");
                }
            }
        });
    }
}
