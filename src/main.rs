//! `symlight`: capture, relight and edit on-set lighting from symmetric-lighting photographs.
//!
//! Exit codes: 0 success, 1 failure (the error is printed), 2 usage error (from clap).

mod cli;
mod commands;

use std::process::ExitCode;

use clap::Parser;

fn main() -> ExitCode {
    let cli = cli::Cli::parse();
    cli::init_logging(&cli);
    if let Some(max) = cli.max_pixels {
        symlight_core::io::set_max_pixels(usize::try_from(max).unwrap_or(usize::MAX));
    }
    let result = commands::run(cli.command);
    commands::report_peak_rss();
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) if is_broken_pipe(&e) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {}", bounded(&format!("{e:#}")));
            ExitCode::FAILURE
        }
    }
}

/// Longest error message printed: a hostile input (a megabyte-long name) must not flood a log.
const LONGEST_ERROR: usize = 2000;

/// `message`, its middle cut out when it is longer than [`LONGEST_ERROR`] bytes.
fn bounded(message: &str) -> String {
    if message.len() <= LONGEST_ERROR {
        return message.to_string();
    }
    let cut = |at: usize, forward: bool| {
        let mut at = at;
        while !message.is_char_boundary(at) {
            at = if forward { at + 1 } else { at - 1 };
        }
        at
    };
    let (head, tail) = (cut(LONGEST_ERROR * 3 / 4, false), cut(message.len() - LONGEST_ERROR / 4, true));
    format!("{} … [{} bytes cut] … {}", &message[..head], tail - head, &message[tail..])
}

fn is_broken_pipe(e: &anyhow::Error) -> bool {
    e.chain().any(|c| c.downcast_ref::<std::io::Error>().is_some_and(|io| io.kind() == std::io::ErrorKind::BrokenPipe))
}
