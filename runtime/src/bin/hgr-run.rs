//! `hgr-run`: the runtime's command line (feature `std`).
//!
//! `hgr-run replay BLOB --seed N` loads a blob (its header says which environment and
//! sizes) and prints the rollout's golden trace, with the maze frames for MazeBase. Any
//! failure is one line on stderr and exit status 1; `hgr-run eval` is reserved for issue 6.
use std::path::PathBuf;
use std::process::ExitCode;

use anyhow::{Context, Result};
use clap::{Parser, Subcommand};
use hgr_runtime::Agent;

/// Storage for any blob this CLI replays: MazeBase up to 12×12 (1008 inputs), AntGather,
/// hidden 64, K 8, up to 64 logits. A larger blob is refused with a capacity error.
type CliAgent = Agent<1008, 64, 8, 64>;

#[derive(Debug, Parser)]
#[command(name = "hgr-run", version, about = "Replay hgr weight blobs")]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Debug, Subcommand)]
enum Command {
    /// Replay a blob for a seed and print its trace (floats as to_bits hex).
    Replay {
        /// The weight blob.
        blob: PathBuf,
        /// The episode seed.
        #[arg(long, default_value_t = 0)]
        seed: u64,
        /// Print the maze after every step (MazeBase).
        #[arg(long)]
        frames: bool,
    },
}

fn replay(path: &PathBuf, seed: u64, frames: bool) -> Result<()> {
    let blob = std::fs::read(path).with_context(|| format!("could not read {}", path.display()))?;
    let mut agent = CliAgent::boxed();
    let spec = *agent
        .load(&blob)
        .with_context(|| format!("could not load {}", path.display()))?;
    let mut out = String::new();
    hgr_runtime::rollout::replay_with(&agent, seed, frames, &mut out).with_context(|| {
        format!(
            "could not replay {} (env {})",
            path.display(),
            spec.env().name()
        )
    })?;
    print!("{out}");
    Ok(())
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    let result = match &cli.command {
        Command::Replay { blob, seed, frames } => replay(blob, *seed, *frames),
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            // `{:#}` puts the whole context chain on one line.
            eprintln!("hgr-run: {e:#}");
            ExitCode::FAILURE
        }
    }
}
