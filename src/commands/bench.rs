//! `symlight bench [--size 3840x2160] [--json] [--scipy PYTHON] [--ofx DIR] [--ingest [--ingest-size 1920x1080]]`

use std::path::Path;
use std::process::Command;

use anyhow::{bail, Context};
use indicatif::ProgressBar;
use symlight_core::bench;

use super::bench_ingest;

/// The scipy reference of the Poisson timing (run with `--scipy PYTHON`).
const SCIPY_SCRIPT: &str = "tests/reference/poisson_scipy.py";

/// What `bench` times besides the core kernels.
pub struct Extras<'a> {
    /// scipy's Poisson solve, with this Python.
    pub scipy: Option<&'a Path>,
    /// The OpenFX effects, with the folder `make ofx` builds.
    pub ofx: Option<&'a Path>,
    /// A whole ingest of a sample set of this size (`WIDTHxHEIGHT`).
    pub ingest: Option<&'a str>,
}

/// `WIDTHxHEIGHT`, no larger than the readers' pixel limit (`--max-pixels`): the benchmark
/// allocates a dozen planes of it, and the ingest's own reader would refuse the frames.
fn parse_size(flag: &str, size: &str) -> anyhow::Result<(usize, usize)> {
    let (w, h) = size
        .split_once('x')
        .and_then(|(w, h)| Some((w.parse::<usize>().ok()?, h.parse::<usize>().ok()?)))
        .filter(|(w, h)| *w > 0 && *h > 0)
        .with_context(|| format!("{flag} {size}: expected WIDTHxHEIGHT, e.g. 3840x2160"))?;
    let limit = symlight_core::io::limits().max_pixels;
    if w.checked_mul(h).is_none_or(|pixels| pixels > limit) {
        bail!("{flag} {size}: more than the limit of {limit} pixels (raise it with --max-pixels)");
    }
    Ok((w, h))
}

pub fn run(size: &str, runs: usize, json: bool, extras: Extras) -> anyhow::Result<()> {
    let Extras { scipy, ofx, ingest } = extras;
    let (w, h) = parse_size("--size", size)?;
    let ingest_size = ingest.map(|size| parse_size("--ingest-size", size)).transpose()?;
    let bar = ProgressBar::new_spinner();
    let report = bench::run(w, h, runs.max(1), |step| bar.set_message(step.to_string()));
    let ingest = match ingest_size {
        Some((iw, ih)) => {
            Some(bench_ingest::run(iw, ih, runs.clamp(1, 5), &mut |step| bar.set_message(step.to_string()))?)
        }
        None => None,
    };
    let reference = match scipy {
        Some(python) => {
            bar.set_message("scipy poisson");
            Some(scipy_poisson(python, w, h, runs.clamp(1, 7))?)
        }
        None => None,
    };
    let plugin = match ofx {
        Some(dir) => {
            bar.set_message("OpenFX effects in the test host");
            Some(ofx_renders(dir, w, h, runs.clamp(1, 11), &report)?)
        }
        None => None,
    };
    bar.finish_and_clear();
    let mut value = serde_json::to_value(&report)?;
    if let Some(scipy) = &reference {
        value["poisson"]["scipy_seconds"] = scipy["seconds"].clone();
        value["poisson"]["scipy_relative_error"] = scipy["relative_error"].clone();
        let ratio = report.poisson.seconds / scipy["seconds"].as_f64().context("scipy printed no seconds")?;
        value["poisson"]["ratio_to_scipy"] = ratio.into();
    }
    if let Some(plugin) = &plugin {
        value["ofx"] = serde_json::to_value(plugin)?;
    }
    if let Some(ingest) = &ingest {
        value["ingest"] = serde_json::to_value(ingest)?;
    }
    if json {
        println!("{}", serde_json::to_string_pretty(&value)?);
        return Ok(());
    }
    println!("{}x{}, {} threads, median of {} runs", report.width, report.height, report.threads, report.runs);
    println!("{:<10} {:>8} {:>12} {:>8} {:>10}", "kernel", "ms", "floor ms", "ratio", "fps");
    for (name, t) in [
        ("relight", report.relight),
        ("relight16", report.relight_half),
        ("solve", report.solve),
        ("solve N=3", report.solve3),
        ("estimate", report.estimate),
    ] {
        let (ms, floor_ms) = (t.seconds * 1e3, t.floor_seconds * 1e3);
        println!("{name:<10} {ms:>8.2} {floor_ms:>12.2} {:>8.2} {:>10.1}", t.ratio, 1.0 / t.seconds);
    }
    let p = report.poisson;
    print!("poisson  {:>10.2} ms  (f64 DCT, relative error {:.1e})", p.seconds * 1e3, p.relative_error);
    match value["poisson"]["ratio_to_scipy"].as_f64() {
        Some(ratio) => println!(
            "; scipy {:.2} ms, ratio {ratio:.2}",
            value["poisson"]["scipy_seconds"].as_f64().unwrap_or(0.0) * 1e3
        ),
        None => println!(),
    }
    if let Some(i) = &ingest {
        print_ingest(i);
    }
    if let Some(p) = plugin {
        println!("OpenFX, one {w}x{h} render in the test host (rows in parallel inside the plugin):");
        println!(
            "  RelightSolved {:>8.2} ms  floor {:.2} ms, ratio {:.2}; {:.2}× the core relight kernel",
            p.relight_solved.seconds * 1e3,
            p.relight_solved.floor_seconds * 1e3,
            p.relight_solved.ratio_to_floor,
            p.relight_solved.ratio_to_core
        );
        println!(
            "  Relight       {:>8.2} ms  floor {:.2} ms, ratio {:.2}; {:.2}× the core solve + relight kernels",
            p.relight.seconds * 1e3,
            p.relight.floor_seconds * 1e3,
            p.relight.ratio_to_floor,
            p.relight.ratio_to_core
        );
    }
    Ok(())
}

fn print_ingest(i: &bench_ingest::IngestTiming) {
    let mib = |bytes: u64| bytes as f64 / (1 << 20) as f64;
    print!("ingest {}x{} {:>8.2} s", i.width, i.height, i.seconds);
    match (i.codec_seconds, i.ratio) {
        (Some(codec), Some(ratio)) => println!("  oiiotool, same I/O: {codec:.2} s, ratio {ratio:.2}"),
        _ => println!("  (no oiiotool on PATH: no codec reference)"),
    }
    println!(
        "  peak RSS {:.0} MiB = {:.2}× the decoded frames ({:.0} MiB); solved EXR {:.1} MiB",
        mib(i.peak_rss_bytes),
        i.rss_ratio,
        mib(i.decoded_frames_bytes),
        mib(i.solved_bytes)
    );
    if let Some(bytes) = i.codec_bytes {
        println!("  oiiotool's EXR {:.1} MiB", mib(bytes));
    }
}

/// One OpenFX effect's render time in the test host, against the floor and the core kernels.
#[derive(Debug, serde::Serialize)]
pub struct EffectTiming {
    /// Median seconds of one full-frame render action (the host's own timing).
    pub seconds: f64,
    /// Median seconds of a copy of half the bytes the render reads plus writes.
    pub floor_seconds: f64,
    /// `seconds / floor_seconds`.
    pub ratio_to_floor: f64,
    /// `seconds` over the core kernels doing the same job on planar buffers in this process.
    pub ratio_to_core: f64,
}

/// Both effects' timings.
#[derive(Debug, serde::Serialize)]
pub struct OfxTimings {
    /// Reflectance + β₁ (RGBA in) → relit (RGBA out): the core relight kernel's job.
    pub relight_solved: EffectTiming,
    /// The pair (2 × RGBA in) → relit (RGBA out): the core solve and relight kernels' job.
    pub relight: EffectTiming,
}

/// Time both effects in the test host on generated frames (RGBA float), compared with the core
/// kernels timed earlier in this run (`core`) and with the copy floor.
fn ofx_renders(dir: &Path, w: usize, h: usize, runs: usize, core: &bench::Report) -> anyhow::Result<OfxTimings> {
    let host = dir.join("symlight-ofx-host");
    if !host.is_file() || !dir.join("symlight.ofx.bundle").is_dir() {
        bail!(
            "--ofx {}: no symlight-ofx-host and symlight.ofx.bundle there (build them with `make ofx`)",
            dir.display()
        );
    }
    let scratch = tempfile::tempdir().context("cannot make a temporary folder")?;
    let len = w * h;
    let pattern = |p: usize| move |i: usize| 0.1 + ((i * 7 + p * 13) % 97) as f32 / 120.0;
    let write = |name: &str, planes: [&dyn Fn(usize) -> f32; 4]| -> anyhow::Result<std::path::PathBuf> {
        let path = scratch.path().join(name);
        let mut bytes = Vec::with_capacity(len * 16);
        for i in 0..len {
            for plane in &planes {
                bytes.extend_from_slice(&plane(i).to_le_bytes());
            }
        }
        std::fs::write(&path, bytes).with_context(|| format!("cannot write {}", path.display()))?;
        Ok(path)
    };
    let one = |_: usize| 1.0f32;
    let (a0, a1, a2, b0, b1, b2) = (pattern(0), pattern(1), pattern(2), pattern(3), pattern(4), pattern(5));
    let share = |i: usize| ((i * 11) % 101) as f32 / 100.0;
    let a = write("A.raw", [&a0, &a1, &a2, &one])?;
    let b = write("B.raw", [&b0, &b1, &b2, &one])?;
    let source = write("solved.raw", [&a0, &a1, &a2, &share])?;
    let size = [w.to_string(), h.to_string()];
    let render = |args: &[String]| -> anyhow::Result<f64> {
        let output = Command::new(&host)
            .arg("--plugin-path")
            .arg(dir)
            .arg("--size")
            .args(&size)
            .args(["--repeat", &runs.to_string()])
            .args(args)
            .output()
            .with_context(|| format!("cannot run {}", host.display()))?;
        let stdout = String::from_utf8_lossy(&output.stdout);
        if !output.status.success() {
            bail!("the test host failed: {}{}", stdout, String::from_utf8_lossy(&output.stderr));
        }
        let ms: f64 = stdout
            .lines()
            .find(|l| l.starts_with("rendered"))
            .and_then(|l| l.split("median ").nth(1))
            .and_then(|rest| rest.split_whitespace().next())
            .and_then(|v| v.parse().ok())
            .with_context(|| format!("the test host printed no median: {stdout}"))?;
        Ok(ms / 1e3)
    };
    let input = |clip: &str, path: &Path| ["--input".to_string(), format!("{clip}={}", path.display())];
    let mut solved_args =
        vec!["--effect".to_string(), "org.symlight.RelightSolved".into(), "--context".into(), "filter".into()];
    solved_args.extend(input("Source", &source));
    let solved_seconds = render(&solved_args)?;
    let mut relight_args = vec!["--effect".to_string(), "org.symlight.Relight".into()];
    relight_args.extend(input("CaptureA", &a));
    relight_args.extend(input("CaptureB", &b));
    let relight_seconds = render(&relight_args)?;
    let plane_bytes = len * 4;
    let effect = |seconds: f64, planes: usize, core_seconds: f64| {
        let floor_seconds = bench::floor(planes * plane_bytes / 2, runs);
        EffectTiming {
            seconds,
            floor_seconds,
            ratio_to_floor: seconds / floor_seconds,
            ratio_to_core: seconds / core_seconds,
        }
    };
    Ok(OfxTimings {
        relight_solved: effect(solved_seconds, 4 + 4, core.relight.seconds),
        relight: effect(relight_seconds, 8 + 4, core.solve.seconds + core.relight.seconds),
    })
}

fn scipy_poisson(python: &Path, w: usize, h: usize, runs: usize) -> anyhow::Result<serde_json::Value> {
    let script = Path::new(env!("CARGO_MANIFEST_DIR")).join(SCIPY_SCRIPT);
    let output = Command::new(python)
        .arg(&script)
        .args([w.to_string(), h.to_string(), runs.to_string()])
        .output()
        .with_context(|| format!("cannot run {}", python.display()))?;
    if !output.status.success() {
        bail!("{} {}: {}", python.display(), script.display(), String::from_utf8_lossy(&output.stderr).trim());
    }
    serde_json::from_slice(&output.stdout).context("the scipy reference printed no JSON")
}
