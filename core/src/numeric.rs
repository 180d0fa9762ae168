//! Small numeric helpers that stages knowing nothing of each other share.

/// Cyclic Jacobi rotations, in place: the symmetric matrix `a` (its rows) becomes diagonal, its
/// eigenvalues on the diagonal, and `v` (the identity on entry) collects the eigenvectors as
/// columns. Unconditionally stable and accurate to rounding whatever the conditioning; converged
/// when what is off the diagonal is under 1e-12 of the largest entry (quadratic convergence: 3
/// to 6 sweeps).
#[allow(clippy::needless_range_loop)] // index notation mirrors the rotation formulas
pub(crate) fn jacobi<R: AsRef<[f64]> + AsMut<[f64]>>(a: &mut [R], v: &mut [R]) {
    let n = a.len();
    let scale = a.iter().flat_map(|row| row.as_ref().iter()).fold(0.0f64, |s, x| s.max(x.abs()));
    let negligible = 1e-12 * scale;
    for _sweep in 0..64 {
        let off: f64 = (0..n).flat_map(|p| (p + 1..n).map(move |q| (p, q))).map(|(p, q)| a[p].as_ref()[q].abs()).sum();
        if off <= negligible || !off.is_finite() {
            break;
        }
        for p in 0..n {
            for q in p + 1..n {
                let apq = a[p].as_ref()[q];
                if apq.abs() <= negligible {
                    continue;
                }
                // The rotation that zeroes a[p][q] (Golub & Van Loan, Algorithm 8.4.1).
                let (app, aqq) = (a[p].as_ref()[p], a[q].as_ref()[q]);
                let theta = (aqq - app) / (2.0 * apq);
                let t = theta.signum() / (theta.abs() + (theta * theta + 1.0).sqrt());
                let c = 1.0 / (t * t + 1.0).sqrt();
                let s = t * c;
                let rotate = |x: f64, y: f64| (c * x - s * y, s * x + c * y);
                for row in a.iter_mut().chain(v.iter_mut()) {
                    let row = row.as_mut();
                    (row[p], row[q]) = rotate(row[p], row[q]);
                }
                for m in 0..n {
                    (a[p].as_mut()[m], a[q].as_mut()[m]) = rotate(a[p].as_ref()[m], a[q].as_ref()[m]);
                }
            }
        }
    }
}

/// The median of some values (reordering them), if any.
pub(crate) fn median(values: &mut [f32]) -> Option<f32> {
    if values.is_empty() {
        return None;
    }
    let middle = values.len() / 2;
    let (_, m, _) = values.select_nth_unstable_by(middle, f32::total_cmp);
    Some(*m)
}
