//! The `trainer` command line.
use clap::Parser;

/// Train HGR agents and export their weight blobs.
#[derive(Debug, Parser)]
#[command(version, about)]
struct Cli {}

fn main() -> anyhow::Result<()> {
    let _cli = Cli::parse();
    anyhow::bail!("no training command is available yet: see the project's issues")
}
