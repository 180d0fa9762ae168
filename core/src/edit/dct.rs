//! The DCT-II and its exact inverse through a real FFT of the same length (Makhoul 1980), so a
//! transform costs one half-size complex FFT: the even samples forward, the odd ones backward,
//! then a quarter-sample twiddle.

use std::sync::Arc;

use realfft::num_complex::Complex;
use realfft::{ComplexToReal, RealFftPlanner, RealToComplex};

/// A planned DCT of one length: `forward` is `X_k = Σ_n x_n cos(π(n + ½)k/N)`, `inverse` undoes it.
pub struct Dct {
    n: usize,
    forward: Arc<dyn RealToComplex<f64>>,
    inverse: Arc<dyn ComplexToReal<f64>>,
    /// `e^{−iπk/(2N)}` for k in 0..=N/2.
    twiddle: Vec<Complex<f64>>,
}

/// Working buffers of one thread for one [`Dct`].
pub struct Scratch {
    real: Vec<f64>,
    spectrum: Vec<Complex<f64>>,
    fft: Vec<Complex<f64>>,
}

impl Dct {
    /// Plan a DCT of length `n`.
    pub fn new(n: usize, planner: &mut RealFftPlanner<f64>) -> Self {
        let twiddle = (0..=n / 2)
            .map(|k| Complex::from_polar(1.0, -std::f64::consts::PI * k as f64 / (2.0 * n as f64)))
            .collect();
        Dct { n, forward: planner.plan_fft_forward(n), inverse: planner.plan_fft_inverse(n), twiddle }
    }

    /// Buffers for [`Dct::forward`] and [`Dct::inverse`].
    pub fn scratch(&self) -> Scratch {
        let fft = self.forward.get_scratch_len().max(self.inverse.get_scratch_len());
        Scratch {
            real: vec![0.0; self.n],
            spectrum: vec![Complex::default(); self.n / 2 + 1],
            fft: vec![Complex::default(); fft],
        }
    }

    /// DCT-II of `x` in place.
    pub fn forward(&self, x: &mut [f64], s: &mut Scratch) {
        let n = self.n;
        for (i, v) in x.iter().step_by(2).enumerate() {
            s.real[i] = *v;
        }
        for (i, v) in x.iter().skip(1).step_by(2).enumerate() {
            s.real[n - 1 - i] = *v;
        }
        self.forward.process_with_scratch(&mut s.real, &mut s.spectrum, &mut s.fft).expect("buffers sized by the plan");
        let (low, high) = x.split_at_mut(n / 2 + 1);
        for ((x, t), v) in low.iter_mut().zip(&self.twiddle).zip(&s.spectrum) {
            *x = (t * v).re;
        }
        // V[k] = conj(V[N − k]) for a real signal, and e^{−iπk/2N} = −i·conj(e^{−iπ(N−k)/2N}).
        for (offset, x) in high.iter_mut().enumerate() {
            let m = n - (n / 2 + 1 + offset);
            *x = (-Complex::<f64>::i() * (self.twiddle[m] * s.spectrum[m]).conj()).re;
        }
    }

    /// The inverse of [`Dct::forward`], in place.
    pub fn inverse(&self, x: &mut [f64], s: &mut Scratch) {
        let n = self.n;
        for k in 0..=n / 2 {
            let mirror = if k == 0 { 0.0 } else { x[n - k] };
            s.spectrum[k] = self.twiddle[k].conj() * Complex::new(x[k], -mirror);
        }
        // Real signals: the DC (and, for even N, the Nyquist) bins are real.
        s.spectrum[0].im = 0.0;
        if n.is_multiple_of(2) {
            s.spectrum[n / 2].im = 0.0;
        }
        self.inverse.process_with_scratch(&mut s.spectrum, &mut s.real, &mut s.fft).expect("buffers sized by the plan");
        let scale = 1.0 / n as f64;
        for (i, v) in x.iter_mut().step_by(2).enumerate() {
            *v = s.real[i] * scale;
        }
        for (i, v) in x.iter_mut().skip(1).step_by(2).enumerate() {
            *v = s.real[n - 1 - i] * scale;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn matches_the_definition_and_inverts() {
        for n in [1, 2, 5, 8, 97, 100] {
            let x: Vec<f64> = (0..n).map(|i| ((i * 7 % 11) as f64).sin() + 0.3).collect();
            let dct = Dct::new(n, &mut RealFftPlanner::new());
            let mut s = dct.scratch();
            let mut y = x.clone();
            dct.forward(&mut y, &mut s);
            for (k, got) in y.iter().enumerate() {
                let want: f64 = x
                    .iter()
                    .enumerate()
                    .map(|(i, v)| v * (std::f64::consts::PI * (i as f64 + 0.5) * k as f64 / n as f64).cos())
                    .sum();
                assert!((got - want).abs() < 1e-9 * n as f64, "n {n} k {k}: {got} vs {want}");
            }
            dct.inverse(&mut y, &mut s);
            for (a, b) in y.iter().zip(&x) {
                assert!((a - b).abs() < 1e-12, "n {n}: {a} vs {b}");
            }
        }
    }
}
