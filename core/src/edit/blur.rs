//! The blurs the edits use, at a cost that does not grow with their radius: a Gaussian (exact
//! taps for small radii, three running-sum box passes beyond) and the mask's feathering box.
//!
//! A radius is at most what the edit schema allows (4096 px); beyond the image's own size a
//! blur changes nothing more, so it is also capped there.

use rayon::prelude::*;

/// Radii (σ) up to this use the exact Gaussian taps; larger ones three box passes, whose sum
/// differs from the Gaussian by well under a percent of the signal.
const EXACT_SIGMA: f64 = 16.0;

/// What a box pass reads beyond the image's edge.
#[derive(Clone, Copy)]
enum Edge {
    /// The edge sample repeated (the Gaussian of a gradient field).
    Clamp,
    /// Zero (a mask fades out at the border).
    Zero,
}

/// A Gaussian blur of standard deviation `sigma` pixels, clamped at the edges.
pub fn gaussian_blur(g: &[f64], w: usize, h: usize, sigma: f64) -> Vec<f64> {
    if sigma <= 0.0 || w == 0 || h == 0 {
        return g.to_vec();
    }
    let sigma = sigma.min(w.max(h) as f64);
    if sigma > EXACT_SIGMA {
        let mut out = g.to_vec();
        for radius in box_radii(sigma) {
            out = box_pass(&box_pass(&out, w, h, radius, true, Edge::Clamp), w, h, radius, false, Edge::Clamp);
        }
        return out;
    }
    let reach = (3.0 * sigma).ceil() as isize;
    let kernel: Vec<f64> = (-reach..=reach).map(|i| (-(i * i) as f64 / (2.0 * sigma * sigma)).exp()).collect();
    let total: f64 = kernel.iter().sum();
    let kernel: Vec<f64> = kernel.iter().map(|k| k / total).collect();
    let pass = |src: &[f64], horizontal: bool| -> Vec<f64> {
        let mut out = vec![0.0; w * h];
        out.par_chunks_mut(w).enumerate().for_each(|(y, row)| {
            for (x, o) in row.iter_mut().enumerate() {
                let mut acc = 0.0;
                for (j, k) in kernel.iter().enumerate() {
                    let d = j as isize - reach;
                    let (sx, sy) = if horizontal {
                        ((x as isize + d).clamp(0, w as isize - 1) as usize, y)
                    } else {
                        (x, (y as isize + d).clamp(0, h as isize - 1) as usize)
                    };
                    acc += k * src[sy * w + sx];
                }
                *o = acc;
            }
        });
        out
    };
    pass(&pass(g, true), false)
}

/// The radii of three box blurs whose succession has the variance of a Gaussian of `sigma`
/// (Wells 1986; a box of radius r has variance r(r + 1)/3).
fn box_radii(sigma: f64) -> [usize; 3] {
    let r = ((sigma * sigma + 1.0).sqrt() - 1.0).max(0.0);
    let base = r.floor() as usize;
    // Split the three passes between `base` and `base + 1` to match the variance.
    let variance = |k: usize| (k * (k + 1)) as f64 / 3.0;
    let target = sigma * sigma;
    let mut radii = [base; 3];
    for radius in radii.iter_mut() {
        let now: f64 = [base; 3].iter().map(|&k| variance(k)).sum();
        if now < target {
            *radius = base + 1;
        }
    }
    radii
}

/// A mask feathered by `feather` pixels: a box blur of radius `feather / 2` applied twice, so its
/// edge ramps smoothly to 0 over about `feather` pixels; zero beyond the image.
pub fn feather_mask(mask: &[f32], w: usize, h: usize, feather: f64) -> Vec<f32> {
    let radius = (feather / 2.0).ceil().min(w.max(h) as f64) as usize;
    if radius == 0 || w == 0 || h == 0 {
        return mask.to_vec();
    }
    let wide: Vec<f64> = mask.iter().map(|&v| f64::from(v)).collect();
    let mut out = wide;
    for _ in 0..2 {
        out = box_pass(&box_pass(&out, w, h, radius, true, Edge::Zero), w, h, radius, false, Edge::Zero);
    }
    out.into_iter().map(|v| v as f32).collect()
}

/// One box pass of radius `radius` along rows (`horizontal`) or columns, by running sums: the
/// mean of the `2r + 1` samples around each, whatever `r`.
fn box_pass(src: &[f64], w: usize, h: usize, radius: usize, horizontal: bool, edge: Edge) -> Vec<f64> {
    let n = (2 * radius + 1) as f64;
    let mut out = vec![0.0; w * h];
    if horizontal {
        out.par_chunks_mut(w).zip(src.par_chunks(w)).for_each(|(row, line)| window_means(line, row, radius, n, edge));
    } else {
        // Columns in parallel strips: gather each column, then scatter its means back.
        let columns: Vec<Vec<f64>> = (0..w)
            .into_par_iter()
            .map(|x| {
                let column: Vec<f64> = (0..h).map(|y| src[y * w + x]).collect();
                let mut means = vec![0.0; h];
                window_means(&column, &mut means, radius, n, edge);
                means
            })
            .collect();
        out.par_chunks_mut(w).enumerate().for_each(|(y, row)| {
            for (x, o) in row.iter_mut().enumerate() {
                *o = columns[x][y];
            }
        });
    }
    out
}

/// `out[i]` = the sum of `line[i - r ..= i + r]` (edge samples as `edge` says) divided by `n`.
fn window_means(line: &[f64], out: &mut [f64], radius: usize, n: f64, edge: Edge) {
    let len = line.len() as isize;
    let sample = |i: isize| -> f64 {
        if (0..len).contains(&i) {
            line[i as usize]
        } else {
            match edge {
                Edge::Clamp => line[i.clamp(0, len - 1) as usize],
                Edge::Zero => 0.0,
            }
        }
    };
    let r = radius as isize;
    let mut acc: f64 = (-r..=r).map(sample).sum();
    for (i, o) in out.iter_mut().enumerate() {
        *o = acc / n;
        let i = i as isize;
        acc += sample(i + r + 1) - sample(i - r);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The running sums give what adding up every window does, at any radius and either edge.
    #[test]
    fn running_box_means_equal_direct_sums() {
        let line: Vec<f64> = (0..23).map(|i| ((i * 37) % 11) as f64 - 3.0).collect();
        for radius in [0usize, 1, 2, 5, 22, 40] {
            for edge in [Edge::Clamp, Edge::Zero] {
                let n = (2 * radius + 1) as f64;
                let mut fast = vec![0.0; line.len()];
                window_means(&line, &mut fast, radius, n, edge);
                for (i, got) in fast.iter().enumerate() {
                    let want: f64 = (-(radius as isize)..=radius as isize)
                        .map(|d| {
                            let j = i as isize + d;
                            match edge {
                                Edge::Clamp => line[j.clamp(0, line.len() as isize - 1) as usize],
                                Edge::Zero if (0..line.len() as isize).contains(&j) => line[j as usize],
                                Edge::Zero => 0.0,
                            }
                        })
                        .sum::<f64>()
                        / n;
                    assert!((got - want).abs() < 1e-9, "r {radius}, i {i}: {got} vs {want}");
                }
            }
        }
    }

    /// Three box passes have the Gaussian's variance: a unit impulse spreads by σ².
    #[test]
    fn large_radii_keep_the_gaussians_spread() {
        let (w, h) = (400, 1);
        for sigma in [17.0, 30.0, 60.0] {
            let mut impulse = vec![0.0; w];
            impulse[w / 2] = 1.0;
            let blurred = gaussian_blur(&impulse, w, h, sigma);
            let mean: f64 = blurred.iter().enumerate().map(|(x, v)| x as f64 * v).sum();
            let variance: f64 = blurred.iter().enumerate().map(|(x, v)| (x as f64 - mean).powi(2) * v).sum();
            assert!((variance.sqrt() / sigma - 1.0).abs() < 0.05, "σ {sigma}: spread {}", variance.sqrt());
            assert!((blurred.iter().sum::<f64>() - 1.0).abs() < 1e-9, "σ {sigma}: the blur keeps the mass");
        }
    }

    /// A radius of 1e9 costs what the image's own size does, and changes nothing more.
    #[test]
    fn absurd_radii_are_capped_by_the_image() {
        let g: Vec<f64> = (0..64 * 48).map(|i| (i % 7) as f64).collect();
        assert_eq!(gaussian_blur(&g, 64, 48, 1e9), gaussian_blur(&g, 64, 48, 64.0));
        let mask: Vec<f32> = (0..64 * 48).map(|i| (i % 2) as f32).collect();
        assert_eq!(feather_mask(&mask, 64, 48, 1e9), feather_mask(&mask, 64, 48, 128.0));
    }
}
