//! `hgr-run`: the runtime's command line (feature `std`).
//!
//! - `hgr-run replay BLOB --seed N [--frames] [--decoding D]` loads a blob (its header says
//!   which environment and sizes) and prints the rollout's trace, with the maze frames for
//!   MazeBase. The default decoding, `greedy`, gives the golden traces; `effective` is the
//!   deployed agent's rule.
//! - `hgr-run eval BLOB --task T --size N --episodes E --seed-offset S [--decoding D]` runs
//!   the deployed agent on MazeBase seeds `S .. S + E` and prints the success rate and the
//!   mean reward: with the default decoding, `effective`, the figure the trainer reports as
//!   `eval/success_rate` (`hgr_runtime::maze::evaluate` behind both).
//!
//! Any failure is one line on stderr: exit status 2 for a malformed command line, 1 for
//! everything else.
use std::path::{Path, PathBuf};
use std::process::ExitCode;

use anyhow::{Context, Result, bail};
use clap::{Parser, Subcommand};
use hgr_core::maze::TRAINING_SEED_BIT;
use hgr_runtime::maze::Decoding;
use hgr_runtime::{Agent, Env, MAX_BLOB_BYTES, read_capped};

/// Storage for any blob this CLI replays: MazeBase up to 12×12 (1008 inputs), AntGather,
/// hidden 64, K 8, up to 64 logits. A larger blob is refused with a capacity error.
type CliAgent = Agent<1008, 64, 8, 64>;

// Every blob the CLI's agent type can load fits the read cap.
const _: () = assert!(CliAgent::MAX_BLOB_LEN <= MAX_BLOB_BYTES);

#[derive(Debug, Parser)]
#[command(
    name = "hgr-run",
    version,
    about = "Replay and evaluate hgr weight blobs"
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Debug, Subcommand)]
enum Command {
    /// Replay a blob for a seed: the episode step by step with its outcome in words, or with
    /// `--trace` the golden trace (floats as to_bits hex).
    Replay {
        /// The weight blob.
        blob: PathBuf,
        /// The episode seed.
        #[arg(long, default_value_t = 0)]
        seed: u64,
        /// Print the maze after every step (MazeBase).
        #[arg(long)]
        frames: bool,
        /// How a MazeBase student's action is picked: `effective`, its largest logit among
        /// the actions that can change the state (the deployed agent, as `eval` runs it), or
        /// `greedy`, its largest logit (the golden traces). [default: effective, with
        /// --trace greedy]
        #[arg(long, value_enum)]
        decoding: Option<DecodingArg>,
        /// Print the golden trace format (exact bits; what `fixtures/` holds) instead.
        #[arg(long)]
        trace: bool,
    },
    /// Run a MazeBase blob on seeds SEED_OFFSET .. SEED_OFFSET + EPISODES and print its
    /// success rate and mean reward.
    ///
    /// The student acts greedily among the actions that can change the state (the
    /// deployed agent; `--decoding greedy` for its largest logit over all actions).
    /// Training layouts come from seeds with the top bit set, so every seed below 2^63 is a
    /// layout training never saw.
    Eval {
        /// The weight blob.
        blob: PathBuf,
        /// MazeBase task 1, 2 or 3; it may differ from the task the blob was trained on.
        #[arg(long, value_parser = clap::value_parser!(u8).range(1..=3))]
        task: u8,
        /// Maze width and height; must be the blob's (its input layer is sized for it).
        #[arg(long, value_parser = clap::value_parser!(u8).range(5..=12))]
        size: u8,
        /// Episodes to run, one per seed.
        #[arg(long, default_value_t = 1000, value_parser = clap::value_parser!(u64).range(1..))]
        episodes: u64,
        /// The first seed.
        #[arg(long, default_value_t = 0)]
        seed_offset: u64,
        /// How the student's action is picked: `effective`, its largest logit among the
        /// actions that can change the state (no move into a wall or the closed door, no
        /// pick off the key: the trainer's `eval/success_rate`), or `greedy`, its largest
        /// logit over all actions.
        #[arg(long, value_enum, default_value_t = DecodingArg::Effective)]
        decoding: DecodingArg,
        /// Also list the first N seeds whose episode failed (the layouts to look at with
        /// `replay --frames`).
        #[arg(long, value_name = "N", default_value_t = 0)]
        failures: usize,
    },
}

/// [`Decoding`] on the command line.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
enum DecodingArg {
    Effective,
    Greedy,
}

impl From<DecodingArg> for Decoding {
    fn from(d: DecodingArg) -> Decoding {
        match d {
            DecodingArg::Effective => Decoding::Effective,
            DecodingArg::Greedy => Decoding::Greedy,
        }
    }
}

fn load(path: &Path) -> Result<Box<CliAgent>> {
    // A user's file: read with the cap, so a huge file or a stream fails at once.
    let blob = read_capped(path, MAX_BLOB_BYTES as u64, "an agent blob")?;
    let mut agent = CliAgent::boxed();
    agent
        .load(&blob)
        .with_context(|| format!("could not load {}", path.display()))?;
    Ok(agent)
}

fn replay(path: &Path, seed: u64, frames: bool, decoding: Decoding, trace: bool) -> Result<()> {
    let agent = load(path)?;
    let spec = *agent.spec()?;
    let mut out = String::new();
    let story = !trace && matches!(spec.env(), Env::MazeBase { .. });
    if !trace && !story {
        bail!(
            "{} is an {} agent: hgr-run replays it with --trace (synthetic observations; \
             `trainer replay --env ant` plays it in MuJoCo)",
            path.display(),
            spec.env().name()
        );
    }
    let replayed = if story {
        hgr_runtime::maze::maze_story(&agent, seed, None, decoding, frames, &mut out)
    } else {
        hgr_runtime::rollout::replay_decoded(&agent, seed, decoding, frames, &mut out)
    };
    replayed.with_context(|| {
        format!(
            "could not replay {} (env {})",
            path.display(),
            spec.env().name()
        )
    })?;
    print!("{out}");
    Ok(())
}

fn eval(
    path: &Path,
    task: u8,
    size: u8,
    episodes: u64,
    seed_offset: u64,
    decoding: Decoding,
    failures: usize,
) -> Result<()> {
    let end = seed_offset
        .checked_add(episodes)
        .filter(|&end| end <= TRAINING_SEED_BIT);
    let Some(end) = end else {
        bail!(
            "--seed-offset {seed_offset} --episodes {episodes}: the seeds must stay below 2^63 \
             (seeds with the top bit set are training layouts)"
        );
    };
    let agent = load(path)?;
    let spec = *agent.spec()?;
    let Env::MazeBase {
        width,
        height,
        task: trained,
    } = spec.env()
    else {
        bail!(
            "{} is an {} agent; eval runs MazeBase agents",
            path.display(),
            spec.env().name()
        );
    };
    if (width, height) != (size, size) {
        bail!(
            "--size {size}: {} was trained on {width}x{height} mazes, and its input layer fits \
             only that size",
            path.display()
        );
    }
    let mut failed = Vec::new();
    let result = hgr_runtime::maze::evaluate_each(
        &*agent,
        Some(task),
        decoding,
        seed_offset..end,
        &mut |seed, completed| {
            if !completed && failed.len() < failures {
                failed.push(seed);
            }
        },
    )
    .with_context(|| format!("could not evaluate {}", path.display()))?;
    let blob_task = trained;
    let trained = trained.map_or_else(|| "no task".to_owned(), |t| format!("task {t}"));
    println!(
        "{}: MazeBase {width}x{height} (trained on {trained}), task {task}, {episodes} \
         episodes ({} decoding) on seeds {seed_offset}..{end}",
        path.display(),
        decoding.name()
    );
    println!(
        "success_rate {:.4} ({} of {})",
        result.success_rate(),
        result.successes,
        result.episodes
    );
    println!("mean_reward {:.4}", result.mean_reward());
    if failures > 0 {
        let seeds: Vec<String> = failed.iter().map(u64::to_string).collect();
        println!(
            "failed seeds (first {} of {}): {}",
            failed.len(),
            result.episodes - result.successes,
            if seeds.is_empty() {
                "none".to_owned()
            } else {
                seeds.join(" ")
            }
        );
        // `replay` plays the blob's own task.
        if let (Some(&first), Some(t)) = (failed.first(), blob_task)
            && t == task
        {
            println!(
                "watch one: hgr-run replay {} --seed {first} --decoding {} --frames",
                path.display(),
                decoding.name()
            );
        }
    }
    Ok(())
}

/// A usage error as one line: clap's first paragraph (its message, and for missing
/// arguments their list), without the "For more information" and usage lines.
fn usage_error_line(e: &clap::Error) -> String {
    let text = e.render().to_string();
    let paragraph: Vec<&str> = text
        .lines()
        .map(str::trim)
        .take_while(|l| !l.is_empty())
        .collect();
    let line = paragraph.join(" ");
    line.strip_prefix("error: ").unwrap_or(&line).to_owned()
}

fn main() -> ExitCode {
    let cli = match Cli::try_parse() {
        Ok(cli) => cli,
        Err(e) if e.use_stderr() => {
            eprintln!("hgr-run: {}", usage_error_line(&e));
            return ExitCode::from(2);
        }
        // --help and --version.
        Err(e) => e.exit(),
    };
    let result = match &cli.command {
        Command::Replay {
            blob,
            seed,
            frames,
            decoding,
            trace,
        } => {
            let default = if *trace {
                DecodingArg::Greedy
            } else {
                DecodingArg::Effective
            };
            replay(
                blob,
                *seed,
                *frames,
                decoding.unwrap_or(default).into(),
                *trace,
            )
        }
        Command::Eval {
            blob,
            task,
            size,
            episodes,
            seed_offset,
            decoding,
            failures,
        } => eval(
            blob,
            *task,
            *size,
            *episodes,
            *seed_offset,
            (*decoding).into(),
            *failures,
        ),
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
