//! A small deterministic random generator: the noise estimate's probes need reproducible
//! noise, and so do the test scenes; both draw from this one.

/// SplitMix64: a small, well-mixed deterministic generator (public so tests that need
/// reproducible randomness use the same one as the noise estimate's probes).
#[derive(Debug, Clone)]
pub struct Rng(pub u64);

impl Rng {
    /// Uniform in `0..n`.
    pub fn below(&mut self, n: u64) -> u64 {
        self.next_u64() % n
    }

    /// The next 64 random bits.
    pub fn next_u64(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9e37_79b9_7f4a_7c15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
        z ^ (z >> 31)
    }

    /// Uniform in [0, 1).
    pub fn uniform(&mut self) -> f32 {
        (self.next_u64() >> 40) as f32 / (1u64 << 24) as f32
    }

    /// Standard normal (Box–Muller).
    pub fn gaussian(&mut self) -> f32 {
        let u1 = (self.uniform() + 1.0 / (1u64 << 25) as f32).min(1.0);
        let u2 = self.uniform();
        (-2.0 * u1.ln()).sqrt() * (std::f32::consts::TAU * u2).cos()
    }

    /// Fill `out` with standard normal samples: Box–Muller's both outputs from each pair of
    /// uniforms (two 24-bit uniforms from each 64 random bits), through polynomial `ln`, `sin`
    /// and `cos` that vectorise. The noise estimate's probes draw millions of these per
    /// capture; one at a time through libm they were ~6% of an ingest's CPU time. A different
    /// sequence from [`Rng::gaussian`]'s (which the test scenes keep).
    pub fn fill_gaussian(&mut self, out: &mut [f32]) {
        const BATCH: usize = 256;
        let (mut radius, mut turn) = ([0.0f32; BATCH], [0.0f32; BATCH]);
        for chunk in out.chunks_mut(2 * BATCH) {
            let pairs = chunk.len().div_ceil(2);
            for (r, t) in radius.iter_mut().zip(&mut turn).take(pairs) {
                let bits = self.next_u64();
                // (0, 1], so the logarithm is finite; [0, 1) for the angle.
                *r = ((bits >> 40) as i32 + 1) as f32 * UNIT;
                *t = ((bits >> 16) as i32 & 0xff_ffff) as f32 * UNIT;
            }
            for (r, t) in radius.iter_mut().zip(&mut turn).take(pairs) {
                let (s, c) = sin_cos_turns(*t);
                let length = (-2.0 * ln_unit(*r)).sqrt();
                (*r, *t) = (length * c, length * s);
            }
            for (pair, (r, t)) in chunk.chunks_mut(2).zip(radius.iter().zip(&turn)) {
                pair[0] = *r;
                if let Some(second) = pair.get_mut(1) {
                    *second = *t;
                }
            }
        }
    }
}

/// 2⁻²⁴: a 24-bit integer times this is a uniform in [0, 1].
const UNIT: f32 = 1.0 / (1u64 << 24) as f32;

/// `ln x` for a positive, finite, normal `x` (relative error ~1e-7): the exponent, and the
/// mantissa folded into [√½, √2) whose logarithm is `2·atanh(s)`, `s = (m−1)/(m+1)`, `|s| ≤
/// 0.172`, by its series to `s⁹` (the next term is 2·10⁻⁹ of the value). Branch-free, so a
/// loop of it vectorises.
#[inline]
fn ln_unit(x: f32) -> f32 {
    let bits = x.to_bits();
    let mut exponent = ((bits >> 23) & 0xff) as i32 - 127;
    let mut m = f32::from_bits((bits & 0x007f_ffff) | 0x3f80_0000);
    let fold = m > std::f32::consts::SQRT_2;
    m = if fold { 0.5 * m } else { m };
    exponent += i32::from(fold);
    let s = (m - 1.0) / (m + 1.0);
    let s2 = s * s;
    let series = 1.0 + s2 * (1.0 / 3.0 + s2 * (1.0 / 5.0 + s2 * (1.0 / 7.0 + s2 * (1.0 / 9.0))));
    exponent as f32 * std::f32::consts::LN_2 + 2.0 * s * series
}

/// `(sin 2πt, cos 2πt)` for `t` in [0, 1] (absolute error ~1e-7): `t` is reduced to the
/// nearest quarter turn `q/4` and a remainder of at most an eighth of a turn, whose sine and
/// cosine are their Taylor series to `x⁹` and `x⁸` (next terms below 3·10⁻⁸ at π/4); the
/// quarter turns then swap and negate them. Branch-free, so a loop of it vectorises.
#[inline]
fn sin_cos_turns(t: f32) -> (f32, f32) {
    let quarters = (4.0 * t).round();
    let x = std::f32::consts::TAU * (t - 0.25 * quarters);
    let x2 = x * x;
    // 1/k! as constants (divisions by them would not be folded into multiplications).
    let sin = x * (1.0 + x2 * (-1.0 / 6.0 + x2 * (1.0 / 120.0 + x2 * (-1.0 / 5040.0 + x2 * (1.0 / 362_880.0)))));
    let cos = 1.0 + x2 * (-0.5 + x2 * (1.0 / 24.0 + x2 * (-1.0 / 720.0 + x2 * (1.0 / 40_320.0))));
    let q = quarters as i32 & 3;
    let (s, c) = if q & 1 == 1 { (cos, -sin) } else { (sin, cos) };
    if q & 2 == 2 {
        (-s, -c)
    } else {
        (s, c)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn polynomial_logarithm_matches_f64_across_the_unit_interval() {
        let mut worst = 0.0f64;
        for k in 1..=(1u32 << 24) {
            let x = k as f32 * UNIT;
            let exact = f64::from(x).ln();
            let error = (f64::from(ln_unit(x)) - exact).abs() / exact.abs().max(1e-30);
            if exact != 0.0 {
                worst = worst.max(error);
            }
        }
        assert_eq!(ln_unit(1.0), 0.0);
        assert!(worst < 4e-7, "worst relative error {worst:e}");
    }

    #[test]
    fn polynomial_sine_and_cosine_match_f64_over_a_whole_turn() {
        let mut worst = 0.0f64;
        for k in 0..=(1u32 << 24) {
            let t = k as f32 * UNIT;
            let (s, c) = sin_cos_turns(t);
            let angle = std::f64::consts::TAU * f64::from(t);
            worst = worst.max((f64::from(s) - angle.sin()).abs()).max((f64::from(c) - angle.cos()).abs());
        }
        assert!(worst < 4e-7, "worst absolute error {worst:e}");
    }

    #[test]
    fn batched_gaussians_have_the_normal_distributions_moments_and_quantiles() {
        // Odd length: the last pair's second sample is dropped.
        let mut samples = vec![0.0f32; 2_000_001];
        Rng(7).fill_gaussian(&mut samples);
        let n = samples.len() as f64;
        let moment = |k: i32| samples.iter().map(|&v| f64::from(v).powi(k)).sum::<f64>() / n;
        let (mean, variance, kurtosis) = (moment(1), moment(2), moment(4));
        // Standard errors at 2M samples: mean 7e-4, variance 1e-3, fourth moment 1.7e-2.
        assert!(mean.abs() < 4e-3, "mean {mean}");
        assert!((variance - 1.0).abs() < 5e-3, "variance {variance}");
        assert!((kurtosis - 3.0).abs() < 0.07, "fourth moment {kurtosis}");
        // The normal CDF at 1σ, 2σ and 3σ (both tails), and a fair sign.
        for (sigma, inside) in [(1.0, 0.682_689), (2.0, 0.954_500), (3.0, 0.997_300)] {
            let share = samples.iter().filter(|v| v.abs() < sigma).count() as f64 / n;
            assert!((share - inside).abs() < 1.5e-3, "{share} within {sigma}σ, not {inside}");
        }
        let positive = samples.iter().filter(|&&v| v > 0.0).count() as f64 / n;
        assert!((positive - 0.5).abs() < 1.5e-3, "{positive} positive");
        // Neighbours (the two outputs of one pair, and successive pairs) uncorrelated.
        let lag = |l: usize| samples.windows(l + 1).map(|w| f64::from(w[0] * w[l])).sum::<f64>() / n;
        assert!(lag(1).abs() < 4e-3 && lag(2).abs() < 4e-3, "correlations {} {}", lag(1), lag(2));
    }
}
