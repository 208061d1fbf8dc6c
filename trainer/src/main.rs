//! The `trainer` command line (see [`cli`]): `trainer train ...` and
//! `trainer train --resume DIR`.
mod cli;

use std::process::ExitCode;

use clap::Parser;

fn main() -> ExitCode {
    match cli::run(cli::Cli::parse()) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) if e.is::<cli::Reported>() => ExitCode::FAILURE,
        Err(e) => {
            // The whole context chain on one line (which file, then why), and no backtrace
            // even when RUST_BACKTRACE is set: these are user errors, not crashes.
            eprintln!("error: {e:#}");
            ExitCode::FAILURE
        }
    }
}
