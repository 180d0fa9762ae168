//! `symlight bench --ingest`: a whole ingest of a sample capture set, against OpenImageIO doing
//! the same reads and writes in the same run.
//!
//! The ingest runs as a child process (`symlight ingest`, as a pipeline runs it), so its wall
//! time includes start-up, and it reports its own peak RSS (`VmHWM`, which starts afresh at
//! `exec`; `wait4`'s `ru_maxrss` does not: it carried over the benchmark's 2 GB). The reference is
//! `oiiotool` reading the same frames and writing one EXR with the channel names, sample types
//! and compression of the solved EXR the ingest wrote (read back from its header), so the ratio
//! says how far the product is from what its I/O costs.

use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::Instant;

use anyhow::{bail, Context};
use serde::Serialize;
use symlight_core::colour::default_system;
use symlight_core::io;

/// The ingest's timing, its reference and its memory.
#[derive(Debug, Clone, Serialize)]
pub struct IngestTiming {
    /// Image width.
    pub width: usize,
    /// Image height.
    pub height: usize,
    /// Median wall seconds of `symlight ingest` of the sample set.
    pub seconds: f64,
    /// Median wall seconds of `oiiotool` reading the frames and writing the same channels,
    /// types and compression; `None` without `oiiotool` on PATH.
    pub codec_seconds: Option<f64>,
    /// `seconds / codec_seconds`.
    pub ratio: Option<f64>,
    /// The largest peak resident set of the ingest runs, in bytes.
    pub peak_rss_bytes: u64,
    /// The decoded size of the capture's frames (float RGB), the unit of the memory bound.
    pub decoded_frames_bytes: u64,
    /// `peak_rss_bytes / decoded_frames_bytes`.
    pub rss_ratio: f64,
    /// The solved EXR's size on disk.
    pub solved_bytes: u64,
    /// The size of the EXR `oiiotool` wrote (about the solved EXR's: the same amount of
    /// compressed data went through the codec), `None` without `oiiotool`.
    pub codec_bytes: Option<u64>,
}

/// Write a sample capture of `width × height` and time `runs` ingests of it and `runs`
/// OpenImageIO passes over the same I/O, alternating.
pub fn run(width: usize, height: usize, runs: usize, step: &mut dyn FnMut(&str)) -> anyhow::Result<IngestTiming> {
    let scratch = tempfile::tempdir().context("cannot make a temporary folder")?;
    step("ingest: writing the sample capture");
    let system = default_system()?;
    let manifest =
        symlight_ingest::demo::write_sample_capture(&scratch.path().join("capture"), width, height, system.as_ref())?;
    let frames: Vec<PathBuf> =
        ["A.exr", "B.exr", "dark.exr"].iter().map(|f| scratch.path().join("capture").join(f)).collect();
    let exe = std::env::current_exe().context("cannot find the symlight binary")?;
    let out = scratch.path().join("out");
    let name = symlight_core::Capture::load(&manifest)?.manifest.name;
    let solved = out.join(&name).join(format!("{name}.exr"));
    let target = scratch.path().join("oiio.exr");
    // The two alternate, an ingest then OpenImageIO, so that the machine's drifting speed (a
    // shared host's) weighs on both alike: timed in two blocks, one ran up to 40% slower.
    let (mut times, mut codec, mut peak) = (Vec::new(), Vec::new(), 0u64);
    let mut reference: Option<Vec<String>> = None;
    for run in 0..runs {
        step(&format!("ingest {}/{runs}", run + 1));
        let mut command = Command::new(&exe);
        command.arg("ingest").arg(&manifest).arg("--out").arg(&out).arg("--quiet");
        let (seconds, rss) = timed_child(&mut command)?;
        times.push(seconds);
        peak = peak.max(rss);
        if run == 0 && on_path("oiiotool") {
            reference = Some(oiiotool_command(&frames, &io::read_header(&solved)?, &target)?);
        }
        if let Some(reference) = &reference {
            step(&format!("oiiotool {}/{runs}", run + 1));
            codec.push(timed_child(&mut command_from(reference))?.0);
        }
    }
    let solved_bytes = std::fs::metadata(&solved).with_context(|| format!("{}", solved.display()))?.len();
    let codec_seconds = reference.map(|_| median(codec));
    let seconds = median(times);
    let decoded_frames_bytes = (frames.len() * 3 * width * height * 4) as u64;
    Ok(IngestTiming {
        width,
        height,
        seconds,
        codec_seconds,
        ratio: codec_seconds.map(|c| seconds / c),
        peak_rss_bytes: peak,
        decoded_frames_bytes,
        rss_ratio: peak as f64 / decoded_frames_bytes as f64,
        solved_bytes,
        codec_bytes: std::fs::metadata(&target).ok().map(|m| m.len()),
    })
}

/// The `oiiotool` command line that reads `frames` and writes `target` with the channels of
/// `header` (each channel a copy of one input channel, cycling through them), their sample
/// types and the same compression.
///
/// Each frame's channels (the sample's frames are RGB) are renamed `f<k>.R` … first and the
/// copies made by name: `--ch` reads `name=3` as "fill with the constant 3", not "channel 3",
/// and a reference writing constant channels compresses them to almost nothing (a 1080p
/// reference file of 0.5 MB against the solved file's 100 MB: how this benchmark measured until
/// 17 December 2026).
fn oiiotool_command(frames: &[PathBuf], header: &io::ExrHeader, target: &Path) -> anyhow::Result<Vec<String>> {
    let mut args = Vec::new();
    let mut inputs = Vec::new();
    for (k, frame) in frames.iter().enumerate() {
        let names: Vec<String> = ["R", "G", "B"].iter().map(|c| format!("f{k}.{c}")).collect();
        args.extend([frame.display().to_string(), "--chnames".into(), names.join(",")]);
        if k > 0 {
            args.push("--chappend".into());
        }
        inputs.extend(names);
    }
    let mapping: Vec<String> = header
        .channels
        .iter()
        .enumerate()
        .map(|(i, (name, _))| format!("{name}={}", inputs[i % inputs.len()]))
        .collect();
    args.extend(["--ch".to_string(), mapping.join(",")]);
    for (name, kind) in &header.channels {
        args.extend(["-d".to_string(), format!("{name}={kind}")]);
    }
    let compression = io::Compression::from_header(&header.compression)
        .with_context(|| format!("the solved EXR's compression {} has no --compression name", header.compression))?;
    // OpenEXR's names, which OpenImageIO takes.
    args.extend(["--compression".to_string(), compression.name().to_string()]);
    args.extend(["-o".to_string(), target.display().to_string()]);
    Ok(args)
}

fn command_from(args: &[String]) -> Command {
    let mut command = Command::new("oiiotool");
    command.args(args);
    command
}

fn on_path(program: &str) -> bool {
    std::env::var_os("PATH").is_some_and(|paths| std::env::split_paths(&paths).any(|dir| dir.join(program).is_file()))
}

fn median(mut samples: Vec<f64>) -> f64 {
    samples.sort_by(f64::total_cmp);
    samples[samples.len() / 2]
}

/// The environment variable naming the file a `symlight` process writes its peak RSS into as it
/// exits ([`report_peak_rss`]).
const PEAK_RSS_FILE: &str = "SYMLIGHT_PEAK_RSS_FILE";

/// If [`PEAK_RSS_FILE`] is set, write this process's peak resident set (bytes, from
/// `/proc/self/status`) there: how `bench --ingest` measures its child ingests.
pub fn report_peak_rss() {
    let Some(file) = std::env::var_os(PEAK_RSS_FILE) else { return };
    let status = std::fs::read_to_string("/proc/self/status").unwrap_or_default();
    let kib: Option<u64> = status
        .lines()
        .find_map(|l| l.strip_prefix("VmHWM:"))
        .and_then(|v| v.trim().trim_end_matches("kB").trim().parse().ok());
    if let Some(kib) = kib {
        let _ = std::fs::write(file, (kib * 1024).to_string());
    }
}

/// Run `command` to its end; its wall seconds and, for a `symlight` child, its peak resident set
/// in bytes (0 for other programs).
fn timed_child(command: &mut Command) -> anyhow::Result<(f64, u64)> {
    let report = tempfile::NamedTempFile::new().context("cannot make a temporary file")?;
    command.env(PEAK_RSS_FILE, report.path());
    let start = Instant::now();
    let output = command.output().with_context(|| format!("cannot run {command:?}"))?;
    let seconds = start.elapsed().as_secs_f64();
    if !output.status.success() {
        bail!("{command:?} failed: {}", String::from_utf8_lossy(&output.stderr).trim());
    }
    let rss = std::fs::read_to_string(report.path()).ok().and_then(|t| t.trim().parse().ok()).unwrap_or(0);
    Ok((seconds, rss))
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The reference must do the I/O it stands for: every channel it writes holds the samples of
    /// the input channel it copies (a constant channel would compress to nothing).
    #[test]
    fn the_reference_writes_copies_of_the_frames_channels() {
        if !on_path("oiiotool") {
            eprintln!("skipped: no oiiotool on PATH");
            return;
        }
        let dir = tempfile::tempdir().unwrap();
        let system = default_system().unwrap();
        symlight_ingest::demo::write_sample_capture(&dir.path().join("capture"), 40, 24, system.as_ref()).unwrap();
        let frames: Vec<PathBuf> =
            ["A.exr", "B.exr", "dark.exr"].iter().map(|f| dir.path().join("capture").join(f)).collect();
        let names = ["ambient.B", "ambient.G", "ambient.R", "beta.key", "light.key.R", "reflectance.B", "zz.extra"];
        let header = io::ExrHeader {
            width: 40,
            height: 24,
            channels: names.iter().map(|n| (n.to_string(), "float".to_string())).collect(),
            compression: "PIZ".into(),
            text_attributes: Vec::new(),
            tags: Default::default(),
        };
        let target = dir.path().join("reference.exr");
        let output = command_from(&oiiotool_command(&frames, &header, &target).unwrap()).output().unwrap();
        assert!(output.status.success(), "{}", String::from_utf8_lossy(&output.stderr));
        let written = io::read_exr_channels(&target).unwrap();
        let inputs: Vec<symlight_core::Image> = frames.iter().map(|f| io::read_rgb(f).unwrap()).collect();
        for (k, name) in names.iter().enumerate() {
            let source = &inputs[(k % 9) / 3].channels[k % 3];
            let copy = written.channel(name).unwrap_or_else(|| panic!("{name} not written"));
            assert_eq!(copy, source.as_slice(), "{name} is not input channel {}", k % 9);
            assert!(source.iter().any(|v| *v != source[0]), "input channel {} is constant", k % 9);
        }
        assert_eq!(io::read_header(&target).unwrap().compression, "PIZ");
    }
}
