//! `symlight bench [--size 3840x2160] [--json]`

use anyhow::Context;
use indicatif::ProgressBar;
use symlight_core::bench;

pub fn run(size: &str, runs: usize, json: bool) -> anyhow::Result<()> {
    let (w, h) = size
        .split_once('x')
        .and_then(|(w, h)| Some((w.parse::<usize>().ok()?, h.parse::<usize>().ok()?)))
        .filter(|(w, h)| *w > 0 && *h > 0)
        .with_context(|| format!("--size {size}: expected WIDTHxHEIGHT, e.g. 3840x2160"))?;
    let bar = ProgressBar::new_spinner();
    let report = bench::run(w, h, runs.max(1), |step| bar.set_message(step.to_string()));
    bar.finish_and_clear();
    if json {
        println!("{}", serde_json::to_string_pretty(&report)?);
        return Ok(());
    }
    println!("{}x{}, {} threads, median of {} runs", report.width, report.height, report.threads, report.runs);
    println!("{:<8} {:>10} {:>12} {:>8} {:>10}", "kernel", "ms", "floor ms", "ratio", "fps");
    for (name, t) in [("relight", report.relight), ("solve", report.solve)] {
        println!(
            "{:<8} {:>10.2} {:>12.2} {:>8.2} {:>10.1}",
            name,
            t.seconds * 1e3,
            t.floor_seconds * 1e3,
            t.ratio,
            1.0 / t.seconds
        );
    }
    Ok(())
}
