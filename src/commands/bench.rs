//! `symlight bench [--size 3840x2160] [--json] [--scipy PYTHON]`

use std::path::Path;
use std::process::Command;

use anyhow::{bail, Context};
use indicatif::ProgressBar;
use symlight_core::bench;

/// The scipy reference of the Poisson timing (run with `--scipy PYTHON`).
const SCIPY_SCRIPT: &str = "tests/reference/poisson_scipy.py";

pub fn run(size: &str, runs: usize, json: bool, scipy: Option<&Path>) -> anyhow::Result<()> {
    let (w, h) = size
        .split_once('x')
        .and_then(|(w, h)| Some((w.parse::<usize>().ok()?, h.parse::<usize>().ok()?)))
        .filter(|(w, h)| *w > 0 && *h > 0)
        .with_context(|| format!("--size {size}: expected WIDTHxHEIGHT, e.g. 3840x2160"))?;
    let bar = ProgressBar::new_spinner();
    let report = bench::run(w, h, runs.max(1), |step| bar.set_message(step.to_string()));
    let reference = match scipy {
        Some(python) => {
            bar.set_message("scipy poisson");
            Some(scipy_poisson(python, w, h, runs.clamp(1, 7))?)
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
    if json {
        println!("{}", serde_json::to_string_pretty(&value)?);
        return Ok(());
    }
    println!("{}x{}, {} threads, median of {} runs", report.width, report.height, report.threads, report.runs);
    println!("{:<8} {:>10} {:>12} {:>8} {:>10}", "kernel", "ms", "floor ms", "ratio", "fps");
    for (name, t) in [("relight", report.relight), ("solve", report.solve)] {
        let (ms, floor_ms) = (t.seconds * 1e3, t.floor_seconds * 1e3);
        println!("{name:<8} {ms:>10.2} {floor_ms:>12.2} {:>8.2} {:>10.1}", t.ratio, 1.0 / t.seconds);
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
    Ok(())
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
