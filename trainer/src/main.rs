//! The `trainer` command line (see [`cli`]): `trainer train ...` and
//! `trainer train --resume DIR`.
mod cli;

use clap::Parser;

fn main() -> anyhow::Result<()> {
    cli::run(cli::Cli::parse())
}
