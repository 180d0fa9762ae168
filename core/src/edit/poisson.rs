//! The Poisson equation `∇²f = rhs` on the pixel grid with Neumann (reflecting) boundaries,
//! solved exactly by the discrete cosine transform.
//!
//! The 5-point Laplacian with reflecting boundaries is diagonalised by the DCT-II: its
//! eigenvalues are `(2cos(πk/W) − 2) + (2cos(πl/H) − 2)`. So `f = DCT⁻¹(DCT(rhs) / λ)`, with the
//! constant mode (λ = 0, undetermined by the equation) set to the mean the caller asks for.
//! Rows are transformed in parallel (rayon); columns by transposing in cache-sized blocks,
//! transforming rows again and transposing back. Everything is f64: the round trip of
//! `div(∇f)` returns `f` to ~1e-12.

use rayon::prelude::*;
use realfft::RealFftPlanner;

use super::dct::Dct;

/// A planned solver for one image size (plans are reused across solves).
pub struct Poisson {
    width: usize,
    height: usize,
    rows: Dct,
    columns: Dct,
    /// `1 / (λx(k) + λy(l))` in transposed layout (`[k * height + l]`), 0 for the constant mode.
    inverse_eigenvalues: Vec<f64>,
}

impl Poisson {
    /// Plan the transforms for a `width × height` grid.
    pub fn new(width: usize, height: usize) -> Self {
        let mut planner = RealFftPlanner::new();
        let rows = Dct::new(width, &mut planner);
        let columns = Dct::new(height, &mut planner);
        let lx: Vec<f64> =
            (0..width).map(|k| 2.0 * (std::f64::consts::PI * k as f64 / width as f64).cos() - 2.0).collect();
        let ly: Vec<f64> =
            (0..height).map(|l| 2.0 * (std::f64::consts::PI * l as f64 / height as f64).cos() - 2.0).collect();
        let inverse_eigenvalues = (0..width * height)
            .into_par_iter()
            .map(|i| {
                let (k, l) = (i / height, i % height);
                if k == 0 && l == 0 {
                    0.0
                } else {
                    1.0 / (lx[k] + ly[l])
                }
            })
            .collect();
        Poisson { width, height, rows, columns, inverse_eigenvalues }
    }

    /// Solve `∇²f = rhs` (row-major, `width × height`); `f` has mean `mean`.
    /// The right-hand side of a Neumann problem must sum to zero (a divergence does).
    pub fn solve(&self, rhs: &[f64], mean: f64) -> Vec<f64> {
        let mut out = Vec::new();
        self.solve_into(rhs, mean, &mut out, &mut Vec::new());
        out
    }

    /// [`Poisson::solve`] into `out`, with `work` as the column buffer: both are reused across
    /// solves (an interactive session re-solves one size many times; fresh 4K buffers cost
    /// more in page faults than the transforms).
    pub fn solve_into(&self, rhs: &[f64], mean: f64, out: &mut Vec<f64>, work: &mut Vec<f64>) {
        let (w, h) = (self.width, self.height);
        assert_eq!(rhs.len(), w * h, "right-hand side of the wrong size");
        out.resize(w * h, 0.0);
        work.resize(w * h, 0.0);
        out.par_chunks_mut(w).zip(rhs.par_chunks(w)).for_each_init(
            || self.rows.scratch(),
            |scratch, (row, source)| {
                row.copy_from_slice(source);
                self.rows.forward(row, scratch);
            },
        );
        // Columns in groups: gather a few columns into contiguous buffers, transform, divide by
        // the eigenvalues and transform back while they are in cache; then scatter by rows.
        let data: &[f64] = out;
        work.par_chunks_mut(GROUP * h).enumerate().for_each_init(
            || self.columns.scratch(),
            |scratch, (g, columns)| {
                let (c0, width) = (g * GROUP, columns.len() / h);
                for (r, row) in data.chunks_exact(w).enumerate() {
                    for (j, v) in row[c0..c0 + width].iter().enumerate() {
                        columns[j * h + r] = *v;
                    }
                }
                for (j, column) in columns.chunks_exact_mut(h).enumerate() {
                    self.columns.forward(column, scratch);
                    let inverse = &self.inverse_eigenvalues[(c0 + j) * h..(c0 + j + 1) * h];
                    for (v, inv) in column.iter_mut().zip(inverse) {
                        *v *= inv;
                    }
                    self.columns.inverse(column, scratch);
                }
            },
        );
        let groups: &[f64] = work;
        out.par_chunks_mut(w).enumerate().for_each_init(
            || self.rows.scratch(),
            |scratch, (r, row)| {
                for (g, columns) in groups.chunks(GROUP * h).enumerate() {
                    let c0 = g * GROUP;
                    for (j, v) in row[c0..c0 + columns.len() / h].iter_mut().enumerate() {
                        *v = columns[j * h + r];
                    }
                }
                self.rows.inverse(row, scratch);
                for v in row.iter_mut() {
                    *v += mean;
                }
            },
        );
    }
}

/// Columns transformed together (one cache line of f64 per row, twice).
const GROUP: usize = 16;

/// Forward differences with a zero flux at the far edges: `(∂x f, ∂y f)`.
pub fn gradient(f: &[f32], width: usize, height: usize) -> (Vec<f64>, Vec<f64>) {
    let mut gx = vec![0.0; width * height];
    let mut gy = vec![0.0; width * height];
    gx.par_chunks_mut(width).zip(gy.par_chunks_mut(width)).enumerate().for_each(|(y, (gx, gy))| {
        let row = &f[y * width..(y + 1) * width];
        for x in 0..width - 1 {
            gx[x] = f64::from(row[x + 1]) - f64::from(row[x]);
        }
        if y + 1 < height {
            let below = &f[(y + 1) * width..(y + 2) * width];
            for ((g, b), a) in gy.iter_mut().zip(below).zip(row) {
                *g = f64::from(*b) - f64::from(*a);
            }
        }
    });
    (gx, gy)
}

/// Backward-difference divergence, the adjoint of [`gradient`]: `div(gradient(f))` is the
/// Neumann 5-point Laplacian of `f`, which [`Poisson`] inverts exactly. Flux through the border
/// is dropped (Neumann), so the result sums to zero.
pub fn divergence(gx: &[f64], gy: &[f64], width: usize, height: usize) -> Vec<f64> {
    let mut div = vec![0.0; width * height];
    div.par_chunks_mut(width).enumerate().for_each(|(y, out)| {
        for (x, d) in out.iter_mut().enumerate() {
            let i = y * width + x;
            let fx = if x + 1 < width { gx[i] } else { 0.0 };
            let fy = if y + 1 < height { gy[i] } else { 0.0 };
            let bx = if x > 0 { gx[i - 1] } else { 0.0 };
            let by = if y > 0 { gy[i - width] } else { 0.0 };
            *d = fx - bx + fy - by;
        }
    });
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
}
