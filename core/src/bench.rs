//! Kernel timings against the memory-bandwidth floor measured in the same run.
//!
//! The solve and relight kernels are memory-bound: per pixel they do a few multiply-adds on
//! bytes that must stream from and to RAM. So their speed is reported as a ratio to a floor: a
//! parallel copy (same thread pool) moving the same number of bytes as the kernel reads plus
//! writes, i.e. `(read + write) / 2` bytes copied. A ratio of 1.0 is as fast as memory allows.
//! Each timing is the median of several runs on buffers allocated (and faulted in) beforehand.

use std::time::Instant;

use rayon::prelude::*;
use serde::Serialize;

use crate::manifest::ResolvedManifest;
use crate::relight::{relight_planes, Coefficients, Look};
use crate::relight_half::relight_half_planes;
use crate::schedule::Schedule;
use crate::separate::Separation;
use crate::solve::solve_planes;
use crate::Image;

/// One kernel's median time and its floor.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Timing {
    /// Median seconds per run of the kernel.
    pub seconds: f64,
    /// Median seconds to copy the same number of bytes.
    pub floor_seconds: f64,
    /// `seconds / floor_seconds`.
    pub ratio: f64,
    /// Bytes the kernel reads plus writes per run.
    pub bytes: usize,
}

impl Timing {
    fn new(seconds: f64, floor_seconds: f64, bytes: usize) -> Self {
        Timing { seconds, floor_seconds, ratio: seconds / floor_seconds, bytes }
    }
}

/// The whole benchmark.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Report {
    /// Image width.
    pub width: usize,
    /// Image height.
    pub height: usize,
    /// Threads in the pool that ran every kernel and floor.
    pub threads: usize,
    /// Runs per median.
    pub runs: usize,
    /// Relight of two fixtures (5 planes in, 3 out).
    pub relight: Timing,
    /// The same relight on half-float planes, half out (16 bytes a pixel against 32).
    pub relight_half: Timing,
    /// Solve of a two-frame swap (6 planes in, 5 out).
    pub solve: Timing,
    /// Solve of three fixtures under a three-frame cyclic schedule (9 planes in, 6 out).
    pub solve3: Timing,
    /// The noise-aware estimate of the swap with a given noise model: the `S` filter (two
    /// window passes) and the separation (one window pass), 11 planes in, 10 out, written into
    /// the same planes each run as the other kernels' outputs are. Compute-bound
    /// (per pixel two 3 × 3 inverses and three windows of sums), so its ratio says how far
    /// from streaming speed the windows are.
    pub estimate: Timing,
    /// Poisson reconstruction (DCT, f64) of a full-size field from its divergence.
    pub poisson: PoissonTiming,
}

/// The Poisson solver's median time and accuracy.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct PoissonTiming {
    /// Median seconds per solve (planning and buffers made once per image size, as in an editing session).
    pub seconds: f64,
    /// ‖f' − f‖ / ‖f‖ for a known smooth field f reconstructed from div(∇f).
    pub relative_error: f64,
}

/// A smooth test field for the Poisson benchmark and tests.
pub fn smooth_field(width: usize, height: usize) -> Vec<f32> {
    (0..width * height)
        .into_par_iter()
        .map(|i| {
            let (x, y) = ((i % width) as f32 / width as f32, (i / width) as f32 / height as f32);
            0.5 + 0.3 * (6.0 * x).sin() * (4.0 * y).cos() + 0.1 * x * y
        })
        .collect()
}

fn poisson(width: usize, height: usize, runs: usize) -> PoissonTiming {
    use crate::edit::poisson::{divergence, gradient, Poisson};
    let f = smooth_field(width, height);
    let mean = f.iter().map(|v| f64::from(*v)).sum::<f64>() / f.len() as f64;
    let (gx, gy) = gradient(&f, width, height);
    let rhs = divergence(&gx, &gy, width, height);
    let solver = Poisson::new(width, height);
    let (mut out, mut work) = (Vec::new(), Vec::new());
    let seconds = time(runs, || solver.solve_into(&rhs, mean, &mut out, &mut work));
    let num: f64 = out.iter().zip(&f).map(|(a, b)| (a - f64::from(*b)).powi(2)).sum();
    let den: f64 = f.iter().map(|b| f64::from(*b).powi(2)).sum();
    PoissonTiming { seconds, relative_error: (num / den).sqrt() }
}

fn median(mut samples: Vec<f64>) -> f64 {
    samples.sort_by(f64::total_cmp);
    samples[samples.len() / 2]
}

fn time(runs: usize, mut run: impl FnMut()) -> f64 {
    run();
    median(
        (0..runs)
            .map(|_| {
                let start = Instant::now();
                run();
                start.elapsed().as_secs_f64()
            })
            .collect(),
    )
}

/// Median time of a parallel copy of `bytes` bytes (f32 planes): the memory-bandwidth floor that
/// a kernel moving `2 × bytes` (read plus write) is compared with.
pub fn floor(bytes: usize, runs: usize) -> f64 {
    let len = bytes / 4;
    let source: Vec<f32> = (0..len).map(|i| i as f32).collect();
    let mut target = vec![0.0f32; len];
    time(runs, || {
        target.par_chunks_mut(1 << 16).zip(source.par_chunks(1 << 16)).for_each(|(t, s)| t.copy_from_slice(s));
    })
}

fn cyclic_manifest() -> ResolvedManifest {
    let palette = [[0.9, 0.15, 0.1], [0.15, 0.8, 0.2], [0.1, 0.2, 0.9]];
    let fixtures = ["key", "fill", "rim"];
    let frames: Vec<serde_json::Value> = (0..3)
        .map(|k| {
            let emit: serde_json::Map<String, serde_json::Value> =
                (0..3).map(|i| (fixtures[i].to_string(), serde_json::json!(palette[(i + k) % 3]))).collect();
            serde_json::json!({"image": format!("{k}.exr"), "emit": emit})
        })
        .collect();
    let text = serde_json::json!({"symlight": 1, "name": "bench3", "colorspace": "lin_rec709", "fixtures": fixtures, "frames": frames});
    ResolvedManifest::parse(&text.to_string(), std::path::Path::new("bench3")).expect("the bench manifest is valid")
}

fn swap_manifest() -> ResolvedManifest {
    let text = serde_json::json!({
        "symlight": 1, "name": "bench", "colorspace": "lin_rec709", "fixtures": ["key", "fill"],
        "frames": [ {"image": "A.exr", "emit": {"key": [0.77, 0.11, 0.19], "fill": [0.07, 0.08, 0.23]}},
                    {"image": "B.exr", "emit": {"key": [0.07, 0.08, 0.23], "fill": [0.77, 0.11, 0.19]}} ] });
    ResolvedManifest::parse(&text.to_string(), std::path::Path::new("bench")).expect("the bench manifest is valid")
}

fn plane(len: usize, f: impl Fn(usize) -> f32 + Sync + Send) -> Vec<f32> {
    (0..len).into_par_iter().map(f).collect()
}

/// Run the benchmark at `width × height`, `runs` timed runs per median; `step` is told what runs.
/// The N = 3 cyclic solve against its floor.
fn solve_three_fixtures(width: usize, height: usize, runs: usize, step: &mut impl FnMut(&str)) -> Timing {
    let len = width * height;
    step("solve, 3 fixtures");
    let cyclic = Schedule::compile(&cyclic_manifest()).expect("the cyclic schedule solves");
    let frames3: Vec<Vec<f32>> = (0..9).map(|p| plane(len, |i| 0.1 + ((i * 7 + p * 13) % 97) as f32 / 120.0)).collect();
    let frame3_refs: Vec<&[f32]> = frames3.iter().map(Vec::as_slice).collect();
    let (mut beta3, mut reflectance3) = (Image::zeros(width, height, 3), Image::zeros(width, height, 3));
    let seconds =
        time(runs, || solve_planes(&cyclic, &frame3_refs, None, &mut beta3.channels, &mut reflectance3.channels));
    let bytes = (9 + 6) * len * 4;
    step("solve, 3 fixtures, floor");
    Timing::new(seconds, floor(bytes / 2, runs), bytes)
}

/// The half-float relight (β and `S` narrowed from the float solve, half out) against its floor.
fn relight_half(
    coefficients: &Coefficients,
    beta: &Image,
    reflectance: &Image,
    runs: usize,
    step: &mut impl FnMut(&str),
) -> Timing {
    step("relight, half floats");
    let narrow = |image: &Image| -> Vec<Vec<half::f16>> {
        image.channels.iter().map(|p| p.par_iter().map(|v| half::f16::from_f32(*v)).collect()).collect()
    };
    let (beta, reflectance) = (narrow(beta), narrow(reflectance));
    let beta_refs: Vec<&[half::f16]> = beta.iter().map(Vec::as_slice).collect();
    let reflectance_refs: Vec<&[half::f16]> = reflectance.iter().map(Vec::as_slice).collect();
    let len = beta[0].len();
    let mut out = vec![vec![half::f16::ZERO; len]; 3];
    let seconds = time(runs, || relight_half_planes(coefficients, &beta_refs, &reflectance_refs, None, &mut out));
    let bytes = (5 + 3) * len * 2;
    step("relight, half floats, floor");
    Timing::new(seconds, floor(bytes / 2, runs), bytes)
}

/// Time every kernel at `width`×`height` (the median of `runs`), each against the copy floor of
/// its bytes; `step` names each stage as it starts, for a progress display.
pub fn run(width: usize, height: usize, runs: usize, mut step: impl FnMut(&str)) -> Report {
    let len = width * height;
    let manifest = swap_manifest();
    let schedule = Schedule::compile(&manifest).expect("the bench schedule solves");
    step("making data");
    let frames: Vec<Vec<f32>> = (0..6).map(|p| plane(len, |i| 0.1 + ((i * 7 + p * 13) % 97) as f32 / 120.0)).collect();
    let frame_refs: Vec<&[f32]> = frames.iter().map(Vec::as_slice).collect();
    let mut beta = Image::zeros(width, height, 2);
    let mut reflectance = Image::zeros(width, height, 3);
    let plane_bytes = len * 4;

    step("solve");
    let solve_seconds =
        time(runs, || solve_planes(&schedule, &frame_refs, None, &mut beta.channels, &mut reflectance.channels));
    let solve_bytes = (6 + 5) * plane_bytes;
    step("solve floor");
    let solve_floor = floor(solve_bytes / 2, runs);

    let solve3 = solve_three_fixtures(width, height, runs, &mut step);

    step("relight");
    let mut look = Look::captured(&manifest);
    look.colours[1] = [0.2, 0.5, 0.9];
    let coefficients = Coefficients::new(&look, 1.0);
    let beta_refs: Vec<&[f32]> = beta.channels.iter().map(Vec::as_slice).collect();
    let reflectance_refs: Vec<&[f32]> = reflectance.channels.iter().map(Vec::as_slice).collect();
    let mut out = Image::zeros(width, height, 3);
    let relight_seconds =
        time(runs, || relight_planes(&coefficients, &beta_refs, &reflectance_refs, None, &mut out.channels));
    let relight_bytes = (5 + 3) * plane_bytes;
    step("relight floor");
    let relight_floor = floor(relight_bytes / 2, runs);
    let relight_half = relight_half(&coefficients, &beta, &reflectance, runs, &mut step);

    step("noise-aware estimate");
    let images: Vec<Image> =
        frames.chunks(3).map(|planes| Image { width, height, channels: planes.to_vec() }).collect();
    let options = crate::pipeline::EstimateOptions {
        noise: Some(crate::noise::NoiseModel { read: 1e-3, shot: 0.0 }),
        filter_reflectance: true,
        ..Default::default()
    };
    // Into the same planes each run, as the solve and the relight are timed.
    let (mut separation, mut filtered) = (Separation::empty(), Image::zeros(0, 0, 0));
    let estimate_seconds = time(runs.min(5), || {
        let out = &mut separation;
        crate::pipeline::estimate_into(&schedule, &images, None, &beta, &reflectance, &options, out, &mut filtered);
    });
    drop((images, separation, filtered));
    let estimate_bytes = (11 + 10) * plane_bytes;
    step("noise-aware estimate floor");
    let estimate_floor = floor(estimate_bytes / 2, runs);

    step("poisson");
    let poisson = poisson(width, height, runs.min(7));

    let timing = Timing::new;
    Report {
        width,
        height,
        threads: rayon::current_num_threads(),
        runs,
        relight: timing(relight_seconds, relight_floor, relight_bytes),
        relight_half,
        solve: timing(solve_seconds, solve_floor, solve_bytes),
        solve3,
        estimate: timing(estimate_seconds, estimate_floor, estimate_bytes),
        poisson,
    }
}
