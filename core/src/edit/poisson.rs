//! The Poisson equation `∇²f = rhs` on the pixel grid with Neumann (reflecting) boundaries,
//! solved exactly by the discrete cosine transform.
//!
//! The 5-point Laplacian with reflecting boundaries is diagonalised by the DCT-II: its
//! eigenvalues are `(2cos(πk/W) − 2) + (2cos(πl/H) − 2)`. So `f = DCT⁻¹(DCT(rhs) / λ)`, with the
//! constant mode (λ = 0, undetermined by the equation) set to the mean the caller asks for.
//! Rows are transformed in parallel (rayon); columns by transposing in cache-sized blocks,
//! transforming rows again and transposing back. Everything is f64: the round trip of
//! `div(∇f)` returns `f` to ~1e-12.

use std::sync::Arc;

use rayon::prelude::*;
use rustdct::{DctPlanner, TransformType2And3};

/// A planned solver for one image size (plans are reused across solves).
pub struct Poisson {
    width: usize,
    height: usize,
    rows: Arc<dyn TransformType2And3<f64>>,
    columns: Arc<dyn TransformType2And3<f64>>,
    /// `1 / (λx(k) + λy(l))` in transposed layout (`[k * height + l]`), 0 for the constant mode.
    inverse_eigenvalues: Vec<f64>,
}

impl Poisson {
    /// Plan the transforms for a `width × height` grid.
    pub fn new(width: usize, height: usize) -> Self {
        let mut planner = DctPlanner::new();
        let rows = planner.plan_dct2(width);
        let columns = planner.plan_dct2(height);
        let lx: Vec<f64> =
            (0..width).map(|k| 2.0 * (std::f64::consts::PI * k as f64 / width as f64).cos() - 2.0).collect();
        let ly: Vec<f64> =
            (0..height).map(|l| 2.0 * (std::f64::consts::PI * l as f64 / height as f64).cos() - 2.0).collect();
        // rustdct's DCT-III of a DCT-II multiplies by N/2 per dimension.
        let scale = 4.0 / (width as f64 * height as f64);
        let inverse_eigenvalues = (0..width * height)
            .into_par_iter()
            .map(|i| {
                let (k, l) = (i / height, i % height);
                if k == 0 && l == 0 {
                    0.0
                } else {
                    scale / (lx[k] + ly[l])
                }
            })
            .collect();
        Poisson { width, height, rows, columns, inverse_eigenvalues }
    }

    /// Solve `∇²f = rhs` (row-major, `width × height`); `f` has mean `mean`.
    /// The right-hand side of a Neumann problem must sum to zero (a divergence does).
    pub fn solve(&self, rhs: &[f64], mean: f64) -> Vec<f64> {
        let (w, h) = (self.width, self.height);
        assert_eq!(rhs.len(), w * h, "right-hand side of the wrong size");
        let mut rows = rhs.to_vec();
        transform_rows(&mut rows, w, &self.rows, Direction::Forward);
        let mut columns = transpose(&rows, w, h);
        transform_rows(&mut columns, h, &self.columns, Direction::Forward);
        columns.par_iter_mut().zip(&self.inverse_eigenvalues).for_each(|(v, inv)| *v *= inv);
        transform_rows(&mut columns, h, &self.columns, Direction::Inverse);
        let mut out = transpose(&columns, h, w);
        transform_rows(&mut out, w, &self.rows, Direction::Inverse);
        out.par_iter_mut().for_each(|v| *v += mean);
        out
    }
}

#[derive(Clone, Copy)]
enum Direction {
    Forward,
    Inverse,
}

fn transform_rows(data: &mut [f64], len: usize, plan: &Arc<dyn TransformType2And3<f64>>, direction: Direction) {
    data.par_chunks_mut(len).for_each_init(
        || vec![0.0; plan.get_scratch_len()],
        |scratch, row| match direction {
            Direction::Forward => plan.process_dct2_with_scratch(row, scratch),
            Direction::Inverse => plan.process_dct3_with_scratch(row, scratch),
        },
    );
}

/// `rows × columns` row-major → `columns × rows`, in 32×32 blocks, parallel over block rows.
fn transpose(data: &[f64], columns: usize, rows: usize) -> Vec<f64> {
    const BLOCK: usize = 32;
    let mut out = vec![0.0; data.len()];
    out.par_chunks_mut(BLOCK * rows).enumerate().for_each(|(band, chunk)| {
        let c0 = band * BLOCK;
        let c1 = (c0 + BLOCK).min(columns);
        for r0 in (0..rows).step_by(BLOCK) {
            for r in r0..(r0 + BLOCK).min(rows) {
                for c in c0..c1 {
                    chunk[(c - c0) * rows + r] = data[r * columns + c];
                }
            }
        }
    });
    out
}

/// Forward differences with a zero flux at the far edges: `(∂x f, ∂y f)`.
pub fn gradient(f: &[f32], width: usize, height: usize) -> (Vec<f64>, Vec<f64>) {
    let mut gx = vec![0.0; width * height];
    let mut gy = vec![0.0; width * height];
    for y in 0..height {
        for x in 0..width {
            let i = y * width + x;
            if x + 1 < width {
                gx[i] = f64::from(f[i + 1]) - f64::from(f[i]);
            }
            if y + 1 < height {
                gy[i] = f64::from(f[i + width]) - f64::from(f[i]);
            }
        }
    }
    (gx, gy)
}

/// Backward-difference divergence, the adjoint of [`gradient`]: `div(gradient(f))` is the
/// Neumann 5-point Laplacian of `f`, which [`Poisson`] inverts exactly. Flux through the border
/// is dropped (Neumann), so the result sums to zero.
pub fn divergence(gx: &[f64], gy: &[f64], width: usize, height: usize) -> Vec<f64> {
    let mut div = vec![0.0; width * height];
    for y in 0..height {
        for x in 0..width {
            let i = y * width + x;
            let fx = if x + 1 < width { gx[i] } else { 0.0 };
            let fy = if y + 1 < height { gy[i] } else { 0.0 };
            let bx = if x > 0 { gx[i - 1] } else { 0.0 };
            let by = if y > 0 { gy[i - width] } else { 0.0 };
            div[i] = fx - bx + fy - by;
        }
    }
    div
}

#[cfg(test)]
mod tests {
    use super::*;

    fn relative_error(a: &[f64], b: &[f32]) -> f64 {
        let num: f64 = a.iter().zip(b).map(|(x, y)| (x - f64::from(*y)).powi(2)).sum();
        let den: f64 = b.iter().map(|y| f64::from(*y).powi(2)).sum();
        (num / den).sqrt()
    }

    #[test]
    fn reconstructs_a_smooth_field_from_its_gradient() {
        let (w, h) = (97, 64);
        let f: Vec<f32> = (0..w * h)
            .map(|i| {
                let (x, y) = ((i % w) as f32 / w as f32, (i / w) as f32 / h as f32);
                0.5 + 0.3 * (6.0 * x).sin() * (4.0 * y).cos() + 0.1 * x * y
            })
            .collect();
        let mean = f.iter().map(|v| f64::from(*v)).sum::<f64>() / f.len() as f64;
        let (gx, gy) = gradient(&f, w, h);
        let back = Poisson::new(w, h).solve(&divergence(&gx, &gy, w, h), mean);
        let error = relative_error(&back, &f);
        assert!(error <= 1e-5, "relative error {error}");
    }

    #[test]
    fn reconstructs_a_generator_beta_map() {
        use crate::scene::{render, SceneSpec};
        let scene = render(&SceneSpec::two_fixtures(120, 80, 5));
        let (a, b) = (&scene.fixtures[0].channels[1], &scene.fixtures[1].channels[1]);
        let beta: Vec<f32> = a.iter().zip(b).map(|(a, b)| if a + b > 0.0 { a / (a + b) } else { 0.5 }).collect();
        let mean = beta.iter().map(|v| f64::from(*v)).sum::<f64>() / beta.len() as f64;
        let (gx, gy) = gradient(&beta, 120, 80);
        let back = Poisson::new(120, 80).solve(&divergence(&gx, &gy, 120, 80), mean);
        let error = relative_error(&back, &beta);
        assert!(error <= 1e-5, "relative error {error}");
    }

    #[test]
    fn transpose_round_trips() {
        let data: Vec<f64> = (0..70 * 45).map(|i| i as f64).collect();
        let t = transpose(&data, 70, 45);
        assert_eq!(t[3 * 45 + 2], data[2 * 70 + 3]);
        assert_eq!(transpose(&t, 45, 70), data);
    }
}
