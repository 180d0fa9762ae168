//! One module per command; each parses its arguments into library calls and prints the result.

mod bench;
mod bench_ingest;

pub use bench_ingest::report_peak_rss;
pub mod calibrate;
mod demo;
mod edit;
mod eval;
mod info;
mod ingest;
mod nuke;
mod relight;
mod solve;
mod watch;

use crate::cli::Command;

pub fn run(command: Command) -> anyhow::Result<()> {
    match command {
        Command::Solve { manifest, output, lights, solve } => {
            solve::run(&manifest, &output, &solve.options(lights), &solve.file())
        }
        Command::Ingest { manifest, out, ingest } => ingest::run(&manifest, &out, &ingest.options()),
        Command::Relight(args) => relight::run(&args),
        Command::Edit { solved, ops, edits, import_beta, fixture, output } => {
            edit::run(&solved, &ops, edits.as_deref(), import_beta.as_deref(), fixture.as_deref(), &output)
        }
        Command::Watch(args) => watch::run(&args),
        Command::Status { out, json } => watch::status(&out, json),
        Command::Eval { relit, truth, json, white, colorspace, heatmap, report } => {
            eval::run(&relit, &truth, json, white, colorspace.as_deref(), heatmap.as_deref(), report.as_deref())
        }
        Command::Bench { size, runs, json, scipy, ofx, ingest, ingest_size } => {
            let extras = bench::Extras {
                scipy: scipy.as_deref(),
                ofx: ofx.as_deref(),
                ingest: ingest.then_some(ingest_size.as_str()),
            };
            bench::run(&size, runs, json, extras)
        }
        Command::Calibrate { manifest, frames, noise, dark, region, card_reflectance, output } => {
            let card = symlight_core::calibrate::Card { region, reflectance: card_reflectance };
            calibrate::run(&manifest, &frames, noise.as_ref(), dark.as_deref(), card, &output)
        }
        Command::Info { file, json } => info::run(&file, json),
        Command::Nuke { solved, output } => nuke::run(&solved, &output),
        Command::Preview { path, bind, token } => {
            symlight_preview::serve(symlight_preview::Options { path, bind, token })
        }
        Command::Demo { out } => demo::run(&out),
    }
}
