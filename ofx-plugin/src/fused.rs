//! The fast path: interleaved float rows straight from the host's memory to the output, four
//! pixels at a time.
//!
//! The general path ([`crate::render`]) converts rows to planar scratch and runs the core's span
//! kernels; on a 4K frame its de- and re-interleaving passes cost more than the arithmetic. Here
//! each block of four pixels is read whole, solved and relit with the core's per-pixel functions
//! ([`FixedSchedule::solve_pixel`], [`relight_pixel`], so the arithmetic is the CLI's), and
//! written whole; the compiler vectorises the block. A row takes this path when every image is
//! float, float-aligned and covers the render window (what hosts give in practice); anything else,
//! and any row holding a NaN or infinite sample (so that the general path can name it), goes the
//! general way.

use symlight_core::{relight_pixel, FixedSchedule};

use crate::pixels::all_finite;
use crate::render::Output;

/// Pixels per block.
const LANES: usize = 4;

/// The gain on the ambient (dark) frame: the exposure the plugin renders at (frame 0's, taken as 1), as
/// in `Coefficients::new(look, exposure)`.
pub const AMBIENT_GAIN: f32 = 1.0;

/// `org.symlight.RelightSolved` on one row: `source` RGBA (reflectance, β₁), `out` of `O`
/// channels (3 or 4). False if a sample is NaN or infinite.
pub fn relight_solved_row<const O: usize>(k: &[[f32; 2]; 3], source: &[f32], out: &mut [f32]) -> bool {
    by_blocks::<1, 4, O>(
        [source],
        out,
        #[inline(always)]
        |[i], o| {
            assert!(i.len() >= 4 * LANES && o.len() >= O * LANES);
            for l in 0..LANES {
                let p = &i[4 * l..4 * l + 4];
                let b1 = p[3].clamp(0.0, 1.0);
                let rgb = relight_pixel(k, &[b1, 1.0 - b1], [p[0], p[1], p[2]]);
                o[O * l..O * l + 3].copy_from_slice(&rgb);
                if O == 4 {
                    o[O * l + 3] = 1.0;
                }
            }
        },
    );
    all_finite(&source[..out.len() / O * 4])
}

/// `org.symlight.Relight` on one row: frames `a`, `b` (and the ambient frame `ambient_row` if `AMBIENT`)
/// of `C` channels (3 or 4) → `output` in `O` channels. False if a sample is NaN or infinite.
#[allow(clippy::too_many_arguments)]
pub fn relight_row<const C: usize, const O: usize, const AMBIENT: bool>(
    fixed: &FixedSchedule<2, 2>,
    k: &[[f32; 2]; 3],
    output: Output,
    a: &[f32],
    b: &[f32],
    ambient_row: &[f32],
    out: &mut [f32],
) -> bool {
    let pixels = out.len() / O;
    // Without an ambient frame, `a` stands in for it (never read) so that the blocks have one shape.
    let ambient_or_a = if AMBIENT { ambient_row } else { a };
    by_blocks::<3, C, O>(
        [a, b, ambient_or_a],
        out,
        #[inline(always)]
        |[a, b, d], o| {
            assert!(a.len() >= C * LANES && b.len() >= C * LANES && d.len() >= C * LANES && o.len() >= O * LANES);
            for l in 0..LANES {
                let at = |image: &[f32]| [image[C * l], image[C * l + 1], image[C * l + 2]];
                let ambient_row = if AMBIENT { at(d) } else { [0.0; 3] };
                let (beta, s) = fixed.solve_pixel::<AMBIENT>(&[at(a), at(b)], ambient_row);
                let (rgb, alpha) = match output {
                    Output::Relit => {
                        let mut rgb = relight_pixel(k, &beta, s);
                        if AMBIENT {
                            for c in 0..3 {
                                rgb[c] += AMBIENT_GAIN * ambient_row[c];
                            }
                        }
                        (rgb, 1.0)
                    }
                    Output::Beta => ([beta[0], beta[1], 0.0], 1.0),
                    Output::Reflectance => (s, beta[0]),
                };
                o[O * l..O * l + 3].copy_from_slice(&rgb);
                if O == 4 {
                    o[O * l + 3] = alpha;
                }
            }
        },
    );
    let n = pixels * C;
    all_finite(&a[..n]) && all_finite(&b[..n]) && (!AMBIENT || all_finite(&ambient_row[..n]))
}

/// Run `block` over the row in blocks of [`LANES`] pixels: `M` inputs of `C` samples per pixel,
/// output of `O`; the last, partial block is padded with zeros. (The callers check the inputs for
/// NaN and infinities afterwards, in a pass of their own over the row, still in cache.)
#[inline(always)]
fn by_blocks<const M: usize, const C: usize, const O: usize>(
    inputs: [&[f32]; M],
    out: &mut [f32],
    block: impl Fn([&[f32]; M], &mut [f32]),
) {
    let pixels = out.len() / O;
    let full = pixels / LANES;
    for (j, o) in out.chunks_exact_mut(O * LANES).enumerate() {
        block(inputs.map(|i| &i[j * C * LANES..(j + 1) * C * LANES]), o);
    }
    let rest = pixels - full * LANES;
    if rest > 0 {
        let start = full * C * LANES;
        let padded: [[f32; 4 * LANES]; M] = std::array::from_fn(|m| {
            let mut p = [0.0f32; 4 * LANES];
            p[..rest * C].copy_from_slice(&inputs[m][start..start + rest * C]);
            p
        });
        let mut o = [0.0f32; 4 * LANES];
        block(std::array::from_fn(|m| &padded[m][..C * LANES]), &mut o[..O * LANES]);
        out[full * O * LANES..pixels * O].copy_from_slice(&o[..rest * O]);
    }
}
