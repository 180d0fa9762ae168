//! The Wiener filter's one piece of linear algebra: a whitened deviation `e` shrunk by a
//! window's signal covariance `K` clamped to positive semi-definite, `(I + K⁺)⁻¹ e`.
//!
//! Almost every window of a noisy capture has an indefinite `K` in the first step (its
//! covariance less the noise: 93% of them at 1080p), and there the eigen-decomposition is most
//! of the filter's time: a chain of dependent divisions and square roots per pixel, so
//! divisions are multiplications by a reciprocal wherever one is shared, and a row's windows
//! are decomposed four at a time (`Lanes`), each lane to the bit as alone.

use crate::lanes::{Element, Lanes, Mask};
use crate::numeric::jacobi;

/// `(I + K⁺)⁻¹ e`, `K⁺` the symmetric `k` with its negative eigenvalues set to 0: each
/// component of `e` along an eigenvector shrunk by `1 / (1 + max(λ, 0))`. Where `k` is already
/// positive semi-definite (most windows with texture; a pilot's covariance takes
/// [`shrink_covariance`]) a Cholesky solve of `I + K` (eigenvalues ≥ 1: perfectly conditioned)
/// gives the same; elsewhere the eigenvalues are clamped explicitly, on the closed-form
/// eigen-decomposition ([`eigen_closed_form`]; the Jacobi iteration, five times slower and a
/// third of a noisy capture's estimate, only where that fails).
#[inline(always)]
pub(crate) fn shrink(k: &[[f64; 3]; 3], e: [f64; 3]) -> [f64; 3] {
    if positive_semi_definite(k) {
        if let Some(x) = cholesky_solve(k, e) {
            return x;
        }
    }
    let (eigenvalues, vectors) = eigen_closed_form(k).unwrap_or_else(|| symmetric_eigen(*k));
    let lane = |m: [f64; 3]| m.map(|v| Lanes([v]));
    shrunk_by(lane(eigenvalues), vectors.map(lane), lane(e)).map(|v| v.0[0])
}

/// [`shrink`] of a `k` that is a sum of outer products (a covariance), semi-definite but for
/// rounding: by Cholesky without Sylvester's test. Its negative eigenvalues are rounding
/// (~1e-16 of its largest; a third of a pilot's windows fail the test on them, flat windows
/// whose determinant rounds below 0), so `I + K` is positive definite and its solve that of
/// `I + K⁺` to the same rounding; `k` not finite goes through [`shrink`].
#[inline(always)]
pub(crate) fn shrink_covariance(k: &[[f64; 3]; 3], e: [f64; 3]) -> [f64; 3] {
    cholesky_solve(k, e).filter(|x| x.iter().all(|v| v.is_finite())).unwrap_or_else(|| shrink(k, e))
}

/// Matrices [`shrink_indefinite`] takes at once.
const LANES: usize = 4;

/// [`shrink`] of each `k[i]` and `e[i]` into `out[i]`, the indefinite ones [`LANES`] at a time
/// (the same to the bit as one at a time).
#[inline(always)]
pub(crate) fn shrink_each(k: &[[[f64; 3]; 3]], e: &[[f64; 3]], out: &mut [[f64; 3]]) {
    let mut indefinite = Vec::with_capacity(k.len());
    for i in 0..k.len() {
        if positive_semi_definite(&k[i]) {
            out[i] = shrink(&k[i], e[i]);
        } else {
            indefinite.push(i);
        }
    }
    for chunk in indefinite.chunks(LANES) {
        // A last short chunk's spare lanes repeat its first matrix (computed, not used).
        let batch: [usize; LANES] = std::array::from_fn(|l| chunk.get(l).copied().unwrap_or(chunk[0]));
        let shrunk = shrink_indefinite(&batch.map(|i| k[i]), &batch.map(|i| e[i]));
        for (&i, shrunk) in chunk.iter().zip(shrunk) {
            out[i] = shrunk.unwrap_or_else(|| shrink(&k[i], e[i]));
        }
    }
}

/// [`shrink`] of `N` indefinite matrices (not [`positive_semi_definite`]: the caller has
/// tested them) at once, lane by lane the same to the bit where the closed form serves: `None`
/// for a lane it does not (as [`eigen_closed_form`] decides), which [`shrink`] then takes
/// alone. What the first step of the S filter does at almost every pixel (93% of a noisy 1080p
/// capture's windows are indefinite there).
#[inline(always)]
fn shrink_indefinite<const N: usize>(k: &[[[f64; 3]; 3]; N], e: &[[f64; 3]; N]) -> [Option<[f64; 3]>; N] {
    let matrix: [[Lanes<N>; 3]; 3] =
        std::array::from_fn(|i| std::array::from_fn(|j| Lanes(std::array::from_fn(|l| k[l][i][j]))));
    let closed = closed_form(&matrix);
    let e: [Lanes<N>; 3] = std::array::from_fn(|c| Lanes(std::array::from_fn(|l| e[l][c])));
    let shrunk = shrunk_by(closed.values, closed.vectors, e);
    std::array::from_fn(|l| {
        debug_assert!(!positive_semi_definite(&k[l]), "{:?} is semi-definite: Cholesky's, not this", k[l]);
        let scale = closed.scale.0[l];
        let served = scale.is_finite() && scale != 0.0 && closed.spread.0[l] != 0.0 && closed.finite.lane(l);
        served.then(|| std::array::from_fn(|c| shrunk[c].0[l]))
    })
}

/// `e` shrunk along each eigenvector (columns of `vectors`) by `1 / (1 + max(λ, 0))`.
#[inline(always)]
fn shrunk_by<const N: usize>(values: [Lanes<N>; 3], vectors: [[Lanes<N>; 3]; 3], e: [Lanes<N>; 3]) -> [Lanes<N>; 3] {
    let (zero, one) = (Lanes::splat(0.0), Lanes::splat(1.0));
    let mut shrunk = [zero; 3];
    for (j, lambda) in values.into_iter().enumerate() {
        // A sum from -0.0, as `Iterator::sum` of f64 is.
        let projected = Lanes::splat(-0.0) + vectors[0][j] * e[0] + vectors[1][j] * e[1] + vectors[2][j] * e[2];
        let along = projected / (one + lambda.max(zero));
        for (c, s) in shrunk.iter_mut().enumerate() {
            *s = *s + vectors[c][j] * along;
        }
    }
    shrunk
}

/// The eigenvalues and eigenvectors (columns) of a symmetric 3 × 3 matrix in closed form
/// ([`closed_form`]); `None` where it does not serve (a matrix of zeros or of equal
/// eigenvalues is answered here; something not finite is for Jacobi).
#[inline(always)]
fn eigen_closed_form(k: &[[f64; 3]; 3]) -> Option<([f64; 3], [[f64; 3]; 3])> {
    let closed = closed_form(&lanes_of(k));
    let scale = closed.scale.0[0];
    if !scale.is_finite() {
        return None;
    }
    let identity = [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]];
    if scale == 0.0 {
        return Some(([0.0; 3], identity));
    }
    if closed.spread.0[0] == 0.0 {
        return Some(([closed.mean.0[0] * scale; 3], identity));
    }
    let unlane = |m: [Lanes<1>; 3]| m.map(|v| v.0[0]);
    closed.finite.lane(0).then(|| (unlane(closed.values), closed.vectors.map(unlane)))
}

/// What [`closed_form`] makes of `N` matrices.
struct ClosedForm<const N: usize> {
    values: [Lanes<N>; 3],
    vectors: [[Lanes<N>; 3]; 3],
    /// The largest entry's magnitude, the eigenvalues' mean and their spread over it: where the
    /// scale is 0 or the spread is (every eigenvalue the mean), the rest is not meaningful.
    scale: Lanes<N>,
    mean: Lanes<N>,
    spread: Lanes<N>,
    /// Whether every eigenvalue and vector entry is finite.
    finite: Mask<N>,
}

/// The closed-form eigen-decomposition of `N` symmetric 3 × 3 matrices (Smith 1961, shifted
/// and scaled to `t³ − 3t − det`): of the two extreme eigenvalues, the one farther from the
/// middle (a gap of at least half the spread, so its null vector, the largest cross product of
/// two rows of `k − λI`, is well conditioned), by three Newton steps on that cubic where it is
/// steep ([`largest_root`]); then an orthonormal basis of the plane orthogonal to it, where one
/// Jacobi rotation diagonalises what is left. Each eigenvalue is the Rayleigh quotient of its
/// vector. Where the eigenvalues nearly coincide the vectors are less determined, but so is
/// nothing that depends on them: the shrink factors of close eigenvalues are close. Branch-free
/// (each lane its own [`Lanes::select`]); a vector of zero length makes the lane not finite.
#[inline(always)]
fn closed_form<const N: usize>(k: &[[Lanes<N>; 3]; 3]) -> ClosedForm<N> {
    let splat = Lanes::<N>::splat;
    let (zero, one) = (splat(0.0), splat(1.0));
    let scale = k.iter().flatten().fold(zero, |m, v| m.max(v.abs()));
    let a: [[Lanes<N>; 3]; 3] = k.map(|row| row.map(|v| v * (one / scale)));
    let q = (a[0][0] + a[1][1] + a[2][2]) / splat(3.0);
    let off = a[0][1] * a[0][1] + a[0][2] * a[0][2] + a[1][2] * a[1][2];
    let square = |v: Lanes<N>| v * v;
    let spread = square(a[0][0] - q) + square(a[1][1] - q) + square(a[2][2] - q) + splat(2.0) * off;
    let p = (spread / splat(6.0)).sqrt();
    let inverse_p = one / p;
    let b: [[Lanes<N>; 3]; 3] =
        std::array::from_fn(|i| std::array::from_fn(|j| (a[i][j] - if i == j { q } else { zero }) * inverse_p));
    let det = b[0][0] * (b[1][1] * b[2][2] - b[1][2] * b[2][1]) - b[0][1] * (b[1][0] * b[2][2] - b[1][2] * b[2][0])
        + b[0][2] * (b[1][0] * b[2][1] - b[1][1] * b[2][0]);
    // `b` has trace 0 and `tr b² = 6`, so its eigenvalues are the roots of `t³ − 3t − det b`
    // (in [−2, 2]). The extreme one farther from the middle is the largest where `det b ≥ 0`
    // and the smallest elsewhere, which is minus the largest root for `−det b`: one root of one
    // cubic is all that is needed, without the trigonometric formula's `acos` and two `cos`.
    let target = q + p * largest_root(det.abs().min(splat(2.0))).copysign(det);
    let rows: [[Lanes<N>; 3]; 3] =
        std::array::from_fn(|i| std::array::from_fn(|j| a[i][j] - if i == j { target } else { zero }));
    // The largest of the three cross products (the last of equals, as `Iterator::max_by`).
    let crosses = [cross(rows[0], rows[1]), cross(rows[0], rows[2]), cross(rows[1], rows[2])];
    let (mut largest, mut length) = (crosses[0], dot(crosses[0], crosses[0]));
    for candidate in &crosses[1..] {
        let candidate_length = dot(*candidate, *candidate);
        let take = candidate_length.ge(length);
        largest = std::array::from_fn(|i| Lanes::select(take, candidate[i], largest[i]));
        length = Lanes::select(take, candidate_length, length);
    }
    let v = normalised(largest);
    let wider = v[0].abs().gt(v[1].abs());
    let u = normalised([
        Lanes::select(wider, -v[2], zero),
        Lanes::select(wider, zero, v[2]),
        Lanes::select(wider, v[0], -v[1]),
    ]);
    let w = cross(v, u);
    let times = |x: [Lanes<N>; 3]| -> [Lanes<N>; 3] { std::array::from_fn(|i| dot(a[i], x)) };
    let (au, aw) = (times(u), times(w));
    let (uu, uw, ww) = (dot(u, au), dot(u, aw), dot(w, aw));
    // The rotation that zeroes the plane's off-diagonal (as in `numeric::jacobi`).
    let theta = (ww - uu) / (splat(2.0) * uw);
    let rotated = one.copysign(theta) / (theta.abs() + (theta * theta + one).sqrt());
    let t = Lanes::select(uw.eq(zero), zero, rotated);
    let c = one / (t * t + one).sqrt();
    let s = t * c;
    let first: [Lanes<N>; 3] = std::array::from_fn(|i| c * u[i] - s * w[i]);
    let second: [Lanes<N>; 3] = std::array::from_fn(|i| s * u[i] + c * w[i]);
    let values = [uu - t * uw, ww + t * uw, dot(v, times(v))].map(|l| l * scale);
    let vectors = std::array::from_fn(|i| [first[i], second[i], v[i]]);
    let finite = vectors.iter().fold(Mask::splat(true).and_finite(&values), |finite, row| finite.and_finite(row));
    ClosedForm { values, vectors, scale, mean: q, spread, finite }
}

/// The largest root of `t³ − 3t − a` for `a` in [0, 2] (it lies in [√3, 2]), to rounding:
/// Newton's method from the chord between its ends (at most 0.014 from the root). There the
/// cubic is convex with a slope of at least 6, so each step at least squares the error: three
/// steps reach rounding (measured: 4e-16 at worst over 200 001 values of `a`).
#[inline(always)]
fn largest_root<const N: usize>(a: Lanes<N>) -> Lanes<N> {
    const SQRT_3: f64 = 1.732_050_807_568_877_2;
    let splat = Lanes::<N>::splat;
    let mut t = splat(SQRT_3) + splat((2.0 - SQRT_3) * 0.5) * a;
    for _ in 0..3 {
        t = t - (t * t * t - splat(3.0) * t - a) / (splat(3.0) * t * t - splat(3.0));
    }
    t
}

#[inline(always)]
fn dot<const N: usize>(x: [Lanes<N>; 3], y: [Lanes<N>; 3]) -> Lanes<N> {
    x[0] * y[0] + x[1] * y[1] + x[2] * y[2]
}

#[inline(always)]
fn cross<const N: usize>(x: [Lanes<N>; 3], y: [Lanes<N>; 3]) -> [Lanes<N>; 3] {
    [x[1] * y[2] - x[2] * y[1], x[2] * y[0] - x[0] * y[2], x[0] * y[1] - x[1] * y[0]]
}

/// `x` at unit length (not finite where it has none).
#[inline(always)]
fn normalised<const N: usize>(x: [Lanes<N>; 3]) -> [Lanes<N>; 3] {
    let norm = dot(x, x).sqrt();
    x.map(|v| v * (Lanes::splat(1.0) / norm))
}

/// Whether every principal minor of the symmetric `k` is non-negative (Sylvester's criterion
/// for semi-definiteness). Rounding may call a barely indefinite matrix semi-definite; `I + K`
/// is then still positive definite and the solve the same to rounding.
#[inline(always)]
fn positive_semi_definite(k: &[[f64; 3]; 3]) -> bool {
    semi_definite(&lanes_of(k)).lane(0)
}

/// [`positive_semi_definite`] of `N` matrices at once.
#[inline(always)]
pub(crate) fn semi_definite<const N: usize, T: Element>(k: &[[Lanes<N, T>; 3]; 3]) -> Mask<N, T> {
    let minor = |a: usize, b: usize| k[a][a] * k[b][b] - k[a][b] * k[a][b];
    let det = k[0][0] * (k[1][1] * k[2][2] - k[1][2] * k[1][2]) - k[0][1] * (k[0][1] * k[2][2] - k[1][2] * k[0][2])
        + k[0][2] * (k[0][1] * k[1][2] - k[1][1] * k[0][2]);
    let zero = Lanes::splat(T::of(0.0));
    let minors = [k[0][0], k[1][1], k[2][2], minor(0, 1), minor(0, 2), minor(1, 2), det];
    let mut semi_definite = Mask::splat(true);
    for m in minors {
        semi_definite = semi_definite & m.ge(zero);
    }
    semi_definite
}

/// Solve `(I + K) x = e` by Cholesky in its root-free form, `L D Lᵀ` (`None` if a pivot is
/// not positive: `I + K` is then not positive definite).
#[inline(always)]
fn cholesky_solve(k: &[[f64; 3]; 3], e: [f64; 3]) -> Option<[f64; 3]> {
    let (x, solved) = cholesky_lanes(&lanes_of(k), e.map(|v| Lanes([v])));
    solved.lane(0).then(|| Lanes::lane(&x, 0))
}

/// [`cholesky_solve`] of `N` systems at once: each lane's `x`, and whether its pivots were
/// positive (where not, its `x` means nothing).
#[inline(always)]
pub(crate) fn cholesky_lanes<const N: usize, T: Element>(
    k: &[[Lanes<N, T>; 3]; 3],
    e: [Lanes<N, T>; 3],
) -> ([Lanes<N, T>; 3], Mask<N, T>) {
    let (zero, one) = (Lanes::splat(T::of(0.0)), Lanes::splat(T::of(1.0)));
    let a = |i: usize, j: usize| k[i][j] + if i == j { one } else { zero };
    // `I + K = L D Lᵀ`, `L` unit lower triangular, the pivots `D` positive where `L Lᵀ`'s
    // roots are real and positive: no square roots, and three reciprocals where `L Lᵀ` took
    // three roots and six divisions (the filter's per-pixel arithmetic is bound by them; the
    // 4K estimate ~3% faster in pinned pairs). Backward stable as `L Lᵀ` is, for a matrix
    // whose eigenvalues are ≥ 1 where it is solved.
    let d0 = a(0, 0);
    let r0 = one / d0;
    let (l10, l20) = (a(1, 0) * r0, a(2, 0) * r0);
    let d1 = a(1, 1) - l10 * a(1, 0);
    let r1 = one / d1;
    let t21 = a(2, 1) - l20 * a(1, 0);
    let l21 = t21 * r1;
    let d2 = a(2, 2) - l20 * a(2, 0) - l21 * t21;
    let r2 = one / d2;
    let solved = Mask::splat(true) & d0.gt(zero) & d1.gt(zero) & d2.gt(zero);
    let y0 = e[0];
    let y1 = e[1] - l10 * y0;
    let y2 = e[2] - l20 * y0 - l21 * y1;
    let x2 = y2 * r2;
    let x1 = y1 * r1 - l21 * x2;
    let x0 = y0 * r0 - l10 * x1 - l20 * x2;
    ([x0, x1, x2], solved)
}

#[inline(always)]
fn lanes_of(k: &[[f64; 3]; 3]) -> [[Lanes<1>; 3]; 3] {
    k.map(|row| row.map(|v| Lanes([v])))
}

/// The eigenvalues of a symmetric 3 × 3 matrix and its eigenvectors (the columns of the
/// second), by Jacobi rotations ([`crate::numeric::jacobi`]).
fn symmetric_eigen(mut m: [[f64; 3]; 3]) -> ([f64; 3], [[f64; 3]; 3]) {
    let mut v = [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]];
    jacobi(&mut m, &mut v);
    ([m[0][0], m[1][1], m[2][2]], v)
}

#[cfg(test)]
#[allow(clippy::needless_range_loop)] // matrix entries read best indexed
mod tests {
    use super::*;
    use crate::rng::Rng;

    fn lane(x: [f64; 3]) -> [Lanes<1>; 3] {
        x.map(|v| Lanes([v]))
    }

    fn dot(x: [f64; 3], y: [f64; 3]) -> f64 {
        super::dot(lane(x), lane(y)).0[0]
    }

    fn cross(x: [f64; 3], y: [f64; 3]) -> [f64; 3] {
        super::cross(lane(x), lane(y)).map(|v| v.0[0])
    }

    fn normalised(x: [f64; 3]) -> Option<[f64; 3]> {
        Some(super::normalised(lane(x)).map(|v| v.0[0])).filter(|x| x.iter().all(|v| v.is_finite()))
    }

    #[test]
    fn the_eigen_decomposition_rebuilds_the_matrix_with_orthonormal_vectors() {
        let mut rng = Rng(11);
        for scale in [1e-30, 1e-12, 1.0, 1e8] {
            for _ in 0..200 {
                let mut m = [[0.0f64; 3]; 3];
                for a in 0..3 {
                    for b in a..3 {
                        m[a][b] = scale * f64::from(rng.gaussian());
                        m[b][a] = m[a][b];
                    }
                }
                let (values, v) = symmetric_eigen(m);
                for a in 0..3 {
                    for b in 0..3 {
                        let rebuilt: f64 = (0..3).map(|j| v[a][j] * values[j] * v[b][j]).sum();
                        assert!((rebuilt - m[a][b]).abs() <= 1e-10 * scale, "{m:?}");
                        let dot: f64 = (0..3).map(|k| v[k][a] * v[k][b]).sum();
                        assert!((dot - if a == b { 1.0 } else { 0.0 }).abs() < 1e-12, "{m:?}");
                    }
                }
            }
        }
    }

    #[test]
    fn the_cholesky_shortcut_shrinks_as_the_eigenvalues_say() {
        let mut rng = Rng(13);
        for _ in 0..500 {
            // A random positive semi-definite matrix (rank 1 to 3), and one made indefinite.
            let rank = 1 + (rng.uniform() * 3.0) as usize;
            let vectors: Vec<[f64; 3]> =
                (0..rank).map(|_| std::array::from_fn(|_| 3.0 * f64::from(rng.gaussian()))).collect();
            let psd: [[f64; 3]; 3] =
                std::array::from_fn(|a| std::array::from_fn(|b| vectors.iter().map(|v| v[a] * v[b]).sum()));
            let e: [f64; 3] = std::array::from_fn(|_| f64::from(rng.gaussian()));
            for (k, shortcut) in [
                (psd, true),
                (std::array::from_fn(|a| std::array::from_fn(|b| psd[a][b] - if a == b { 2.0 } else { 0.0 })), false),
            ] {
                let (values, v) = symmetric_eigen(k);
                let want: [f64; 3] = std::array::from_fn(|c| {
                    (0..3)
                        .map(|j| v[c][j] * (0..3).map(|d| v[d][j] * e[d]).sum::<f64>() / (1.0 + values[j].max(0.0)))
                        .sum()
                });
                let got = shrink(&k, e);
                for c in 0..3 {
                    assert!((got[c] - want[c]).abs() < 1e-9 * (1.0 + want[c].abs()), "{k:?}: {got:?} vs {want:?}");
                }
                if shortcut {
                    assert!(values.iter().all(|l| *l > -1e-9), "{values:?}");
                }
            }
        }
    }

    /// Matrices taken four at a time shrink each as it does alone, to the bit: indefinite and
    /// definite ones interleaved, the closed form's special cases (zeros, equal eigenvalues) and
    /// matrices it leaves to Jacobi (an infinite or NaN entry), at every count (short last
    /// batches included).
    #[test]
    fn matrices_shrunk_together_shrink_as_each_does_alone() {
        let mut rng = Rng(37);
        let mut matrices = Vec::new();
        for i in 0..203 {
            let mut m = [[0.0f64; 3]; 3];
            for a in 0..3 {
                for b in a..3 {
                    m[a][b] = [1e-9, 1.0, 1e7][i % 3] * f64::from(rng.gaussian());
                    m[b][a] = m[a][b];
                }
            }
            match i % 17 {
                3 => m = [[0.0; 3]; 3],
                5 => m = [[-2.0, 0.0, 0.0], [0.0, -2.0, 0.0], [0.0, 0.0, -2.0]],
                7 => m[1][1] = f64::INFINITY,
                11 => m[0][2] = f64::NAN,
                13 => m = std::array::from_fn(|a| std::array::from_fn(|b| m[a][0] * m[b][0])),
                _ => {}
            }
            matrices.push(m);
        }
        let vectors: Vec<[f64; 3]> =
            (0..matrices.len()).map(|_| std::array::from_fn(|_| f64::from(rng.gaussian()))).collect();
        let indefinite = matrices.iter().filter(|m| !positive_semi_definite(m)).count();
        assert!(indefinite > 100 && indefinite < matrices.len(), "{indefinite} indefinite: both kinds must be there");
        for count in [0, 1, 3, 4, 5, 9, matrices.len()] {
            let mut together = vec![[0.0; 3]; count];
            shrink_each(&matrices[..count], &vectors[..count], &mut together);
            for (i, got) in together.iter().enumerate() {
                let alone = shrink(&matrices[i], vectors[i]);
                assert_eq!(got.map(f64::to_bits), alone.map(f64::to_bits), "{:?}, of {count}", matrices[i]);
            }
        }
    }

    /// Covariances of rank 1 and 2 (flat or one-coloured windows) fail Sylvester's test by
    /// rounding about as often as not; the Cholesky solve without the test agrees with the
    /// clamped eigen-decomposition (Jacobi, the reference, converged to 1e-12) on every one.
    #[test]
    fn a_covariance_failing_the_test_by_rounding_shrinks_as_clamped() {
        let mut rng = Rng(31);
        let mut failed = 0;
        for trial in 0..2000 {
            let rank = 1 + trial % 2;
            let scale = [1e-8, 1.0, 1e6][trial % 3];
            let samples: Vec<[f64; 3]> =
                (0..rank).map(|_| std::array::from_fn(|_| scale * f64::from(rng.gaussian()))).collect();
            let k: [[f64; 3]; 3] =
                std::array::from_fn(|a| std::array::from_fn(|b| samples.iter().map(|h| h[a] * h[b]).sum()));
            failed += usize::from(!positive_semi_definite(&k));
            let e: [f64; 3] = std::array::from_fn(|_| f64::from(rng.gaussian()));
            let (values, v) = symmetric_eigen(k);
            let want: [f64; 3] = std::array::from_fn(|c| {
                (0..3).map(|j| v[c][j] * (0..3).map(|d| v[d][j] * e[d]).sum::<f64>() / (1.0 + values[j].max(0.0))).sum()
            });
            let got = shrink_covariance(&k, e);
            let largest = values.iter().fold(0.0f64, |m, l| m.max(l.abs()));
            for c in 0..3 {
                let allowed = (1e-9 + 1e-15 * largest) * dot(e, e).sqrt();
                assert!((got[c] - want[c]).abs() <= allowed, "{k:?}: {got:?} vs {want:?}");
            }
        }
        assert!(failed > 200, "only {failed} of 2000 covariances failed the test: nothing was checked");
    }

    /// The cubic's largest root by Newton's method is the trigonometric formula's (an
    /// independent reference) to rounding over all of [0, 2], both ends included.
    #[test]
    fn newtons_largest_root_is_the_trigonometric_one() {
        for i in 0..=20_000 {
            let a = 2.0 * f64::from(i) / 20_000.0;
            let want = 2.0 * ((a / 2.0).acos() / 3.0).cos();
            let got = largest_root(Lanes([a])).0[0];
            assert!((got - want).abs() <= 1e-15, "{a}: {got} against {want}");
            assert!((got * got * got - 3.0 * got - a).abs() <= 1e-14, "{a}: residual");
        }
    }

    /// The closed form against Jacobi where it is hardest: eigenvalues repeated or nearly so
    /// (rank 1, isotropic, a double eigenvalue each side of 0), rotated, at scales from 1e-30
    /// to 1e8; the shrunk vector agrees to 1e-9 of its size (and the rounding of the largest
    /// eigenvalue).
    #[test]
    fn the_closed_form_shrinks_as_jacobi_does_where_eigenvalues_nearly_repeat() {
        let mut rng = Rng(29);
        let reference = |k: &[[f64; 3]; 3], e: [f64; 3]| -> [f64; 3] {
            let (values, v) = symmetric_eigen(*k);
            std::array::from_fn(|c| {
                (0..3).map(|j| v[c][j] * (0..3).map(|d| v[d][j] * e[d]).sum::<f64>() / (1.0 + values[j].max(0.0))).sum()
            })
        };
        let spectra = [
            [-1.0, -1.0, 5.0],
            [-1.0, 3.0, 3.0],
            [2.0, 2.0, 2.0],
            [-0.5, -0.5, -0.5],
            [0.0, 0.0, 7.0],
            [-2.0, 0.0, 0.0],
            [-1.0, -1.0 + 1e-9, 4.0],
            [-1.0, 1e-12, 1e-12 + 1e-15],
        ];
        for spectrum in spectra {
            for scale in [1e-30, 1e-6, 1.0, 1e8] {
                for _ in 0..50 {
                    // A random rotation (Gram–Schmidt of random vectors).
                    let g = |rng: &mut Rng| -> [f64; 3] { std::array::from_fn(|_| f64::from(rng.gaussian())) };
                    let x = normalised(g(&mut rng)).unwrap();
                    let y = g(&mut rng);
                    let y = normalised(std::array::from_fn(|i| y[i] - dot(x, y) * x[i])).unwrap();
                    let z = cross(x, y);
                    let basis = [x, y, z];
                    let wobble = 1.0 + 1e-13 * f64::from(rng.gaussian());
                    let k: [[f64; 3]; 3] = std::array::from_fn(|a| {
                        std::array::from_fn(|b| {
                            (0..3).map(|j| scale * wobble * spectrum[j] * basis[j][a] * basis[j][b]).sum()
                        })
                    });
                    let k: [[f64; 3]; 3] = std::array::from_fn(|a| std::array::from_fn(|b| 0.5 * (k[a][b] + k[b][a])));
                    let e = g(&mut rng);
                    let (got, want) = (shrink(&k, e), reference(&k, e));
                    // Either decomposition places an eigenvalue to the rounding of the largest
                    // (`ε · |k|`), which moves a shrink factor near 1 by as much.
                    let largest = scale * spectrum.iter().fold(0.0f64, |m, l| m.max(l.abs()));
                    let allowed = (1e-9 + 1e-15 * largest) * dot(e, e).sqrt();
                    for c in 0..3 {
                        assert!((got[c] - want[c]).abs() <= allowed, "{spectrum:?} × {scale}: {got:?} vs {want:?}");
                    }
                }
            }
        }
    }
}
