//! The `trainer` command line: raw arguments (clap), then one validated run config.
//!
//! Layers, lowest first: the defaults of [`RunConfig`], the `--config` file, the options
//! given on the command line. Each option is checked on its own first (so a message names
//! `--size 13`, not a config key), then the merged config as a whole (naming keys such as
//! `flat.ppo.lr`). The output folder is created and proved writable before any training.
use std::path::{Path, PathBuf};

use anyhow::{Context, Result, anyhow, bail};
use clap::{Args, Parser, Subcommand};
use hgr_trainer::algo::hgr::{HgrConfig, MazeHgr};
use hgr_trainer::algo::variants::Variant;
use hgr_trainer::config::{Algo, EnvName, RunConfig};
use hgr_trainer::run::{self, Algorithm, RunDir};

/// The most worker threads a run or an experiment may start (`--threads`, `--jobs`, and
/// their product): far above any machine this trains on, far below a process limit.
const MAX_THREADS: u64 = 256;

/// `--threads N` / `--jobs N` checked: at least 1, at most [`MAX_THREADS`].
fn thread_count(flag: &str, n: u64) -> Result<usize> {
    if n == 0 {
        bail!("{flag} 0: must be at least 1");
    }
    if n > MAX_THREADS {
        bail!("{flag} {n}: at most {MAX_THREADS}");
    }
    usize::try_from(n).map_err(|_| anyhow!("{flag} {n}: too large"))
}

/// A pool of `threads` worker threads (a count [`thread_count`] checked; `None`: one per
/// core).
fn worker_pool(threads: Option<usize>) -> Result<rayon::ThreadPool> {
    let mut b = rayon::ThreadPoolBuilder::new();
    if let Some(n) = threads {
        b = b.num_threads(n);
    }
    b.build().context("could not start the worker threads")
}

/// A `--config` file's text, read with the config cap.
fn read_config_file(path: &Path) -> Result<String> {
    run::read_text_capped(path, run::MAX_CONFIG_BYTES, "a config")
        .with_context(|| format!("--config {}: could not read it", path.display()))
}

/// Train HGR agents on MazeBase and AntGather and export their weight blobs.
#[derive(Debug, Parser)]
#[command(name = "trainer", version, about)]
pub(crate) struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Debug, Subcommand)]
enum Command {
    /// Train a new run into a run folder, or continue one with --resume.
    ///
    /// The folder gets config.json (the full resolved config), metrics.csv (one row per
    /// epoch), curve.svg (success rate against environment steps), checkpoint.bin (written
    /// atomically every checkpoint_every epochs and at the end) and agent.blob (the
    /// deployed agent, for algorithms that have one; for HGR the agent of the best
    /// evaluation, hgr.deploy_best). Option values override the config file, which
    /// overrides the defaults.
    Train(TrainArgs),
    /// Run one of the paper's experiments: every row × seed as a run folder under
    /// DIR/runs/, several at once, then the tables (Markdown), curves (SVG) and per-run
    /// CSVs in DIR. Rerunning skips finished runs and resumes stopped ones.
    ///
    /// NAME: compare (Tables IV-VI, Fig. 5), ablation (Tables VII-IX, Figs. 6-7), sweep
    /// (Tables I-III, Fig. 4), each also as NAME-task1..3 or table1..table9 for one table;
    /// ant-sweep, ant-compare, ant-ablation (Tables X-XII on AntGather; Table XI compares
    /// HGR, HSP, HRAC and SNN4HRL).
    Experiment(ExperimentArgs),
    /// Where an HGR MazeBase run's agent fails: task episodes on unseen seeds with the
    /// student driven by the trained teacher (its Gaussian's mean, as deployed, and draws
    /// from it, as in training), by planner subgoals and by uniform random codes, each with
    /// the student greedy (as deployed) and sampling (as in training); a
    /// Markdown table of the share of episodes that picked the key, opened the door and
    /// completed the task, and the student's reach rate.
    Diagnose(DiagnoseArgs),
    /// Print every key of a run's config file with its default and meaning, as a commented
    /// TOML file (itself a valid config; docs/config.md holds it).
    Config(ConfigArgs),
    /// Evaluate an exported AntGather agent as it is deployed: the blob runs greedily in
    /// hgr-runtime (MuJoCo from the trainer) on unseen episode seeds, and the mean reward,
    /// apples, bombs and death rate are printed. (MazeBase blobs: `hgr-run eval`.)
    Eval(EvalArgs),
    /// Play one AntGather episode of an exported agent and draw it from above as an SVG:
    /// the torso's path, apples and bombs (caught ones crossed out), the point of each
    /// teacher segment nearest its subgoal, the walls. (MazeBase blobs: `hgr-run replay`.)
    Replay(ReplayArgs),
    /// Draw runs' learning curves as one SVG: per curve, the mean ± std over its run folders
    /// of one metrics.csv column against environment steps; with --at, also print a
    /// Markdown table of the same figures at those step counts.
    Plot(PlotArgs),
}

#[derive(Debug, Args)]
struct PlotArgs {
    /// LABEL=RUN[,RUN...]: one curve, the mean over these run folders (or metrics.csv files).
    #[arg(required = true, value_name = "LABEL=RUNS")]
    curves: Vec<String>,
    /// The metrics.csv column to draw (every row where it is a number, pretraining
    /// included).
    #[arg(long, value_name = "NAME", default_value = "eval/success_rate")]
    column: String,
    /// Where to write the SVG.
    #[arg(long, value_name = "FILE")]
    out: PathBuf,
    /// The picture's title [default: the column].
    #[arg(long)]
    title: Option<String>,
    /// Step counts for the Markdown table (comma-separated, e.g. 10000000,50000000): each
    /// cell is the mean ± std over runs of the column's last value at or before it.
    #[arg(long, value_name = "STEPS", value_delimiter = ',')]
    at: Vec<u64>,
}

#[derive(Debug, Args)]
struct EvalArgs {
    /// The weight blob (a run folder's agent.blob).
    blob: PathBuf,
    /// The environment the blob is for (only `ant`; MazeBase blobs are hgr-run's).
    #[arg(long, value_name = "ENV")]
    env: String,
    /// Episodes to play.
    #[arg(long, value_name = "N", default_value_t = 100)]
    episodes: u64,
    /// The first episode seed (training never uses seeds below 2^63, which evaluation
    /// uses).
    #[arg(long, value_name = "S", default_value_t = 1_000_000)]
    seed_offset: u64,
    /// Worker threads (the figures are the same for any count). [default: the cores]
    #[arg(long, value_name = "N")]
    threads: Option<u64>,
}

#[derive(Debug, Args)]
struct ReplayArgs {
    /// The weight blob (a run folder's agent.blob).
    blob: PathBuf,
    /// The environment the blob is for (only `ant`; MazeBase blobs are hgr-run's).
    #[arg(long, value_name = "ENV")]
    env: String,
    /// The episode seed.
    #[arg(long, value_name = "S", default_value_t = 1_000_000)]
    seed: u64,
    /// Where to write the picture (SVG).
    #[arg(long, value_name = "FILE")]
    svg: PathBuf,
}

#[derive(Debug, Args)]
struct DiagnoseArgs {
    /// The run folder (its config.json and checkpoint.bin).
    dir: PathBuf,
    /// The task to play (the student's skills may transfer). [default: the run's]
    #[arg(long, value_name = "N")]
    task: Option<u8>,
    /// Episodes per row (on AntGather also the reach targets: twice as many). [default:
    /// 1000 on MazeBase, 100 on AntGather]
    #[arg(long, value_name = "N")]
    episodes: Option<u64>,
    /// First seed (seeds stay below 2^63, which training never uses).
    #[arg(long, value_name = "S", default_value_t = 0)]
    seed_offset: u64,
    /// Worker threads (the figures are the same for any count). [default: the cores]
    #[arg(long, value_name = "N")]
    threads: Option<u64>,
}

#[derive(Debug, Args)]
struct ConfigArgs {
    /// Print the defaults (the only form today; required, so that later forms can be added).
    #[arg(long, required = true)]
    defaults: bool,
    /// The environment whose defaults to print: `maze` or `ant`.
    #[arg(long, default_value = "maze")]
    env: String,
}

#[derive(Debug, Args)]
struct ExperimentArgs {
    /// The experiment (see above).
    name: String,
    /// Seeds 1..=N per row.
    #[arg(long, value_name = "N", default_value_t = 3)]
    seeds: u64,
    /// Environment steps per run [default: each table's budget: MazeBase Task 1 10 M, Task 2
    /// 20 M, Task 3 50 M (where HGR has levelled off on 9×9); AntGather 2 M].
    #[arg(long, value_name = "N")]
    steps: Option<u64>,
    /// Map size.
    #[arg(long, value_name = "N", default_value_t = 9)]
    size: usize,
    /// Runs at once. [default: the number of cores]
    #[arg(long, value_name = "N")]
    jobs: Option<usize>,
    /// Threads per run. [default: cores / jobs, at least 1]
    #[arg(long, value_name = "N")]
    threads: Option<usize>,
    /// Config file under every run's own settings (as for `train`).
    #[arg(long, value_name = "FILE")]
    config: Option<PathBuf>,
    /// Output folder (runs in DIR/runs/; give two experiments the same DIR to share runs).
    #[arg(long, value_name = "DIR")]
    out: PathBuf,
}

#[derive(Debug, Args)]
struct TrainArgs {
    /// Environment: `maze` (MazeBase Key-Door) or `ant` (AntGather on MuJoCo, with the
    /// paper's T_M 50, T_S 70, T_Tea 50, 20 teacher actions per episode; HGR and its
    /// variants, hrac and snn4hrl, not flat; its other settings are the config file's
    /// sections with the ant's defaults). [default: maze]
    #[arg(long, value_name = "ENV")]
    env: Option<String>,
    /// MazeBase task: 1 (reach the goal), 2 (open the door), 3 (goal behind the door).
    /// Not for --env ant. [default: 3]
    #[arg(long, value_name = "N", allow_negative_numbers = true)]
    task: Option<u64>,
    /// Maze width and height, 5 to 12 (the paper uses 7 and 9). Not for --env ant.
    /// [default: 9]
    #[arg(long, value_name = "N", allow_negative_numbers = true)]
    size: Option<u64>,
    /// Run seed; every layout, weight and draw derives from it. [default: 1]
    #[arg(long, value_name = "N", allow_negative_numbers = true)]
    seed: Option<u64>,
    /// Environment steps to train for. [default: 2000000]
    #[arg(long, value_name = "N", allow_negative_numbers = true)]
    steps: Option<u64>,
    /// Worker threads (the results are the same bits for any count).
    /// [default: all cores]
    #[arg(long, value_name = "N", allow_negative_numbers = true)]
    threads: Option<u64>,
    /// Config file, TOML (or JSON if the name ends in .json), with any fields of
    /// config.json; unknown keys are errors. Options given here override it.
    #[arg(long, value_name = "FILE")]
    config: Option<PathBuf>,
    /// Algorithm: `hgr` (monitor–student pretraining, then teacher fine-tuning; writes
    /// agent.blob and evaluates it on unseen seeds as eval/success_rate); HGR's switches by
    /// name: `hsp` (relay and penalty off), `hgr-penalty-only`, `hgr-relay-only`,
    /// `hgr-no-finetune`, `hgr-no-pretrain`; the baselines `hrac` (HSP pretraining, subgoals
    /// projected onto the k-step adjacent region, [hrac] section) and `snn4hrl` (skills with
    /// a mutual-information bonus, then a manager, [snn4hrl] section); `flat` (flat PPO, the
    /// no-hierarchy reference). Only hgr variants write agent.blob. [default: hgr]
    #[arg(long, value_name = "ALGO")]
    algo: Option<String>,
    /// HGR: environment steps of pretraining (the monitor–student game) before
    /// fine-tuning; at most --steps. [default: 40% of the steps]
    #[arg(long, value_name = "N", allow_negative_numbers = true)]
    pretrain_steps: Option<u64>,
    /// HGR ablation: turn state relay off (every round starts from a fresh state). With
    /// --no-penalty too, this is HSP.
    #[arg(long)]
    no_relay: bool,
    /// HGR ablation: turn the auxiliary penalty off.
    #[arg(long)]
    no_penalty: bool,
    /// HGR ablation "without pretraining": fine-tune teacher and student from scratch.
    #[arg(long)]
    no_pretrain: bool,
    /// HGR ablation "without fine-tuning": pretrain only; the student is then driven by
    /// random codes and nothing more is trained.
    #[arg(long)]
    no_finetune: bool,
    /// HGR: fine-tune the student and φ of the run in DIR (its checkpoint.bin: the
    /// pretrained ones if DIR stopped at its pretraining, and the run says which) with a
    /// new teacher instead of pretraining one; pretraining is then 0 steps
    /// (--pretrain-steps, if given, must be 0). DIR must be an HGR run on the same
    /// environment with this run's encoder (on MazeBase its map size too; its task may
    /// differ): a student pretrained once, fine-tuned many times.
    #[arg(long, value_name = "DIR")]
    student_from: Option<PathBuf>,
    /// Run folder; it must not hold a run already.
    /// [default: runs/{algo}-maze-task{T}-{N}x{N}-seed{S}, or runs/{algo}-ant-seed{S}]
    #[arg(long, value_name = "DIR")]
    out: Option<PathBuf>,
    /// Continue the run in DIR from its last checkpoint, with its saved config (only
    /// --threads may be given with it). Rows that a killed run wrote after its checkpoint
    /// are dropped from metrics.csv.
    #[arg(
        long,
        value_name = "DIR",
        conflicts_with_all = [
            "env", "task", "size", "seed", "steps", "config", "algo", "out", "pretrain_steps",
            "no_relay", "no_penalty", "no_pretrain", "no_finetune", "student_from",
        ]
    )]
    resume: Option<PathBuf>,
}

/// Runs the parsed command line.
pub(crate) fn run(cli: Cli) -> Result<()> {
    match cli.command {
        Command::Train(args) => train(args),
        Command::Experiment(args) => experiment(args),
        Command::Diagnose(args) => diagnose(args),
        Command::Config(args) => {
            let env = match args.env.as_str() {
                "maze" => EnvName::Maze,
                "ant" => EnvName::Ant,
                other => bail!("--env {other}: the environments are `maze` and `ant`"),
            };
            let _ = args.defaults;
            print!("{}", hgr_trainer::config_doc::commented_defaults(env));
            Ok(())
        }
        Command::Eval(args) => eval_ant(args),
        Command::Replay(args) => replay_ant(args),
        Command::Plot(args) => plot(args),
    }
}

/// `trainer plot`: reads every run's metrics.csv first, so a bad folder or column is an
/// error before anything is written.
fn plot(args: PlotArgs) -> Result<()> {
    use hgr_trainer::experiment::table::{self, Row};
    let mut rows = Vec::new();
    for curve in &args.curves {
        let Some((label, runs)) = curve.split_once('=') else {
            bail!("{curve}: a curve is LABEL=RUN[,RUN...]");
        };
        if label.is_empty() || runs.is_empty() {
            bail!("{curve}: a curve is LABEL=RUN[,RUN...], with a label and at least one run");
        }
        let mut curves = Vec::new();
        for run in runs.split(',') {
            let path = Path::new(run);
            let csv = if path.is_dir() {
                path.join("metrics.csv")
            } else {
                path.to_path_buf()
            };
            let c = table::RunCurve::read_column(&csv, &args.column)?;
            if c.epochs.is_empty() {
                bail!("{}: no row has a value of {}", csv.display(), args.column);
            }
            curves.push(c);
        }
        rows.push(Row {
            label: label.to_string(),
            runs: curves,
            deployed: Vec::new(),
        });
    }
    let title = args.title.as_deref().unwrap_or(&args.column);
    let at: Vec<f64> = args.at.iter().map(|&s| s as f64).collect();
    let (svg, md) = table::column_figures(title, &args.column, &rows, &at);
    std::fs::write(&args.out, svg)
        .with_context(|| format!("could not write {}", args.out.display()))?;
    if !at.is_empty() {
        print!("{md}");
    }
    eprintln!("wrote {}", args.out.display());
    Ok(())
}

/// The AntGather agent in `blob` (`--env` must be `ant`).
#[cfg(feature = "ant")]
fn load_ant_blob(env: &str, blob: &Path) -> Result<Box<hgr_runtime::AntGatherAgent>> {
    if env != "ant" {
        bail!(
            "--env {env}: `trainer eval` and `trainer replay` play AntGather blobs (--env ant); \
             MazeBase blobs are evaluated and replayed by `hgr-run eval` and `hgr-run replay`"
        );
    }
    let bytes =
        hgr_runtime::read_capped(blob, hgr_runtime::MAX_BLOB_BYTES as u64, "a weight blob")?;
    let mut agent = hgr_runtime::AntGatherAgent::boxed();
    agent
        .load(&bytes)
        .map_err(|e| anyhow!("{}: {e}", blob.display()))?;
    Ok(agent)
}

#[cfg(feature = "ant")]
fn eval_ant(args: EvalArgs) -> Result<()> {
    use hgr_trainer::env::ant::{deploy, load_model};
    if args.episodes == 0 {
        bail!("--episodes 0: must be at least 1");
    }
    let agent = load_ant_blob(&args.env, &args.blob)?;
    let model = load_model()?;
    let pool = worker_pool(
        args.threads
            .map(|n| thread_count("--threads", n))
            .transpose()?,
    )?;
    let s = pool
        .install(|| deploy::evaluate(&agent, &model, args.episodes, args.seed_offset))
        .map_err(|e| anyhow!("{}: {e}", args.blob.display()))?;
    println!(
        "{}: {} episodes (seeds {}..): mean reward {:.3}, apples {:.3}, bombs {:.3}, deaths {:.1} %",
        args.blob.display(),
        s.episodes,
        args.seed_offset,
        s.reward,
        s.apples,
        s.bombs,
        100.0 * s.death_rate
    );
    Ok(())
}

#[cfg(feature = "ant")]
fn replay_ant(args: ReplayArgs) -> Result<()> {
    use hgr_trainer::env::ant::{deploy, load_model};
    let agent = load_ant_blob(&args.env, &args.blob)?;
    let model = load_model()?;
    let mut trace = deploy::Trace::default();
    let o = deploy::play(&agent, &model, args.seed, Some(&mut trace))
        .map_err(|e| anyhow!("{}: {e}", args.blob.display()))?;
    let title = format!(
        "{} · seed {} · reward {} · apples {} · bombs {}{}",
        args.blob.display(),
        args.seed,
        o.reward,
        o.apples,
        o.bombs,
        if o.died {
            format!(" · died at step {}", o.steps)
        } else {
            String::new()
        }
    );
    std::fs::write(&args.svg, deploy::svg(&trace, &title))
        .with_context(|| format!("could not write {}", args.svg.display()))?;
    println!(
        "seed {}: reward {}, apples {}, bombs {}, {} steps{}; {} teacher decisions; drawn in {}",
        args.seed,
        o.reward,
        o.apples,
        o.bombs,
        o.steps,
        if o.died { ", died" } else { "" },
        trace.subgoals.len(),
        args.svg.display()
    );
    Ok(())
}

#[cfg(not(feature = "ant"))]
fn eval_ant(_: EvalArgs) -> Result<()> {
    bail!("{}", hgr_trainer::config::NO_ANT)
}

#[cfg(not(feature = "ant"))]
fn replay_ant(_: ReplayArgs) -> Result<()> {
    bail!("{}", hgr_trainer::config::NO_ANT)
}

/// `trainer diagnose` on an AntGather HGR run: the deployed agent against random codes and
/// scripted subgoals, and the student's reach rate (`hgr_trainer::algo::ant_oracle`).
#[cfg(feature = "ant")]
fn diagnose_ant(args: &DiagnoseArgs, dir: &RunDir, cfg: &RunConfig) -> Result<()> {
    use hgr_trainer::algo::hgr::ant::AntHgrTrainer;
    if let Some(task) = args.task {
        bail!("--task {task}: AntGather has no tasks (the option is MazeBase's)");
    }
    let episodes = args.episodes.unwrap_or(100);
    let path = dir.path(RunDir::CONFIG);
    let hgr = cfg
        .ant_config()
        .map_err(|e| anyhow!("{}: {e}", path.display()))?;
    let bytes = dir
        .read_checkpoint()?
        .ok_or_else(|| anyhow!("{}: no checkpoint yet", args.dir.display()))?;
    let t = AntHgrTrainer::restore(hgr.clone(), &bytes)
        .map_err(|e| anyhow!("{}: {e}", dir.path(RunDir::CHECKPOINT).display()))?;
    let blob = t
        .export_blob()
        .map_err(|e| anyhow!("could not export the agent: {e}"))?;
    let deployed = t
        .evaluate_summary(&blob, episodes, args.seed_offset)
        .map_err(|e| anyhow!("{}: {e}", args.dir.display()))?;
    let d = t
        .diagnostics(2 * episodes, episodes, args.seed_offset)
        .map_err(|e| anyhow!("{}: {e}", args.dir.display()))?;
    let sensed = t
        .sensed_oracle(episodes, args.seed_offset, d.target_distance)
        .map_err(|e| anyhow!("{}: {e}", args.dir.display()))?;
    println!(
        "{}: AntGather, step {} of the run, {episodes} unseen episodes (seeds from {}), the \
         student greedy\n",
        args.dir.display(),
        Algorithm::global_step(&t),
        args.seed_offset
    );
    println!("| codes from | mean reward | apples | bombs | deaths |");
    println!("|---|---|---|---|---|");
    for (name, s) in [
        ("the trained teacher (greedy)", deployed),
        ("uniformly random codes", d.random),
        ("scripted subgoals (nearest clear apple)", d.oracle),
        ("scripted subgoals, sensed objects only", sensed),
    ] {
        println!(
            "| {name} | {:.3} | {:.3} | {:.3} | {:.1} % |",
            s.reward,
            s.apples,
            s.bombs,
            100.0 * s.death_rate
        );
    }
    println!(
        "\nreach rate (monitor targets after {} moves, mean {:.2} m away; {} student steps, \
         within {} m): {:.1} %",
        hgr.game.t_monitor,
        d.target_distance,
        hgr.game.t_student,
        hgr_trainer::env::ant::EPSILON,
        100.0 * d.reach_rate
    );
    println!(
        "of those targets, {:.1} % lie farther than {} m from their start (a student that \
         stands still reaches the rest); the student reached {:.1} % of the farther ones, \
         and its turn brought the torso {:+.3} m nearer them on average (negative: farther)",
        100.0 * d.far_share,
        hgr_trainer::env::ant::EPSILON,
        100.0 * d.far_reach_rate,
        d.far_progress
    );
    println!(
        "told another target's goal instead (the next seed's), the student reached {:.1} % of \
         the farther ones, {:+.3} m nearer on average: a student that ignores its goal scores \
         the same",
        100.0 * d.decoy_far_reach_rate,
        d.decoy_far_progress
    );
    let xy = hgr.teacher_goals == hgr_trainer::algo::hgr::TeacherGoals::Xy;
    // The teacher's noise in code units: code = clip(0.3·a, −1, 1)·5 scales a's std by 1.5
    // (before the clip); the root-mean-square norm of the noise over the K codes. An x-y
    // teacher's draws are not codes (φ encodes the subgoal they place), so its noise is
    // given in metres below instead.
    let noise = if xy {
        String::new()
    } else {
        let n = 1.5
            * t.teacher()
                .log_std
                .iter()
                .map(|&l| (2.0 * f64::from(l)).exp())
                .sum::<f64>()
                .sqrt();
        format!(
            ", the teacher's exploration noise {n:.2} (root mean square, from its log-std \
             through the code map)"
        )
    };
    println!(
        "code scale (the norm of the student's goal z − φ(s)): the monitor's targets {:.2}, the \
         scripted subgoals {:.2}{noise}",
        d.target_goal_norm, d.oracle_goal_norm
    );
    if xy {
        // Its first two codes, each /5 · XY_REACH m: the std of the x-y move on each axis.
        let metres =
            |l: f32| 1.5 * f64::from(l).exp() / 5.0 * f64::from(hgr_core::subgoal::XY_REACH);
        let log_std = t.teacher().log_std;
        println!(
            "the teacher's codes are x-y subgoals: its noise moves them by {:.2} m forward and \
             {:.2} m sideways (std before the clip at {} m); only those two of its {} codes \
             count",
            metres(log_std[0]),
            metres(log_std[1]),
            hgr_core::subgoal::XY_REACH,
            log_std.len()
        );
    }
    Ok(())
}

#[cfg(not(feature = "ant"))]
fn diagnose_ant(_: &DiagnoseArgs, _: &RunDir, _: &RunConfig) -> Result<()> {
    bail!("{}", hgr_trainer::config::NO_ANT)
}

fn diagnose(args: DiagnoseArgs) -> Result<()> {
    if args.episodes == Some(0) {
        bail!("--episodes 0: must be at least 1");
    }
    let pool = worker_pool(
        args.threads
            .map(|n| thread_count("--threads", n))
            .transpose()?,
    )?;
    pool.install(|| diagnose_in_pool(args))
}

/// [`diagnose`] on the current thread pool.
fn diagnose_in_pool(args: DiagnoseArgs) -> Result<()> {
    use hgr_trainer::algo::oracle::{self, Proposer};
    let dir = RunDir::open(&args.dir)?;
    let path = dir.path(RunDir::CONFIG);
    let cfg = RunConfig::parse(&dir.read_config()?, true)
        .map_err(|e| anyhow!("{}: {e}", path.display()))?;
    if cfg.algo != Algo::Hgr {
        bail!(
            "{}: diagnose needs an HGR run (this is {} on {:?})",
            args.dir.display(),
            cfg.algo.name(),
            cfg.env.name
        );
    }
    if cfg.env.name == EnvName::Ant {
        return diagnose_ant(&args, &dir, &cfg);
    }
    let episodes = args.episodes.unwrap_or(1000);
    let hgr = cfg
        .hgr_config()
        .map_err(|e| anyhow!("{}: {e}", path.display()))?;
    let bytes = dir
        .read_checkpoint()?
        .ok_or_else(|| anyhow!("{}: no checkpoint yet", args.dir.display()))?;
    let t = MazeHgr::restore(hgr.clone(), &bytes)
        .map_err(|e| anyhow!("{}: {e}", dir.path(RunDir::CHECKPOINT).display()))?;
    let task = args.task.unwrap_or(cfg.env.task);
    let maze = hgr_core::maze::Config::new(cfg.env.width, cfg.env.height, task)
        .map_err(|e| anyhow!("--task {task}: {e}"))?;
    let seeds = || {
        (0..episodes)
            .map(|i| args.seed_offset.wrapping_add(i) & !hgr_trainer::algo::hgr::TRAINING_SEED_BIT)
    };
    let report = oracle::diagnose(
        t.student(),
        maze,
        oracle::OracleSettings {
            form: hgr.encoder,
            horizon: hgr.game.t_monitor,
            t_student: hgr.game.t_student,
            t_teacher: hgr.t_teacher,
        },
        seeds(),
    )?;
    println!(
        "{}: task {task} {}x{}, step {} of the run, {} unseen layouts (seeds from {})\n",
        args.dir.display(),
        cfg.env.width,
        cfg.env.height,
        Algorithm::global_step(&t),
        episodes,
        args.seed_offset
    );
    println!(
        "| codes from | student | key picked | door opened | task completed | stopped | failed in a loop |"
    );
    println!("|---|---|---|---|---|---|---|");
    let pct = |v: Option<f64>| v.map_or("-".to_owned(), |v| format!("{:.1} %", 100.0 * v));
    // The student samples as it did at the end of training.
    let temperature = if hgr.finetune && hgr.finetune_student {
        hgr.student_finetune.temperature_end
    } else {
        1.0
    };
    for proposer in Proposer::ALL {
        for policy in [
            oracle::StudentPolicy::Greedy,
            oracle::StudentPolicy::Unmasked,
            oracle::StudentPolicy::Sampled { temperature },
        ] {
            let r = oracle::phases(
                t.student(),
                t.teacher(),
                hgr.encoder,
                maze,
                hgr.t_teacher,
                proposer,
                policy,
                seeds(),
                hgr.seed,
            )?;
            println!(
                "| {} | {} | {} | {} | {} | {} | {} |",
                proposer.name(),
                match policy {
                    oracle::StudentPolicy::Greedy => "greedy".to_owned(),
                    oracle::StudentPolicy::Unmasked => "greedy, unmasked".to_owned(),
                    oracle::StudentPolicy::Sampled { .. } if temperature == 1.0 => {
                        "sampling".to_owned()
                    }
                    oracle::StudentPolicy::Sampled { .. } => format!("sampling, τ {temperature}"),
                },
                pct(r.key_picked),
                pct(r.door_opened),
                pct(Some(r.success)),
                pct(Some(r.stopped)),
                pct(Some(r.looped))
            );
        }
    }
    println!(
        "\nreach rate (targets {} optimal steps ahead, {} student steps): {:.1} %",
        hgr.game.t_monitor,
        hgr.game.t_student,
        100.0 * report.reach_rate
    );
    Ok(())
}

fn experiment(args: ExperimentArgs) -> Result<()> {
    use hgr_trainer::experiment;
    // Under an MPI launcher (feature `mpi`), every rank runs this same command.
    #[cfg(feature = "mpi")]
    let cluster = hgr_trainer::cluster::Cluster::join()?.filter(|c| c.size() > 1);
    let exp = experiment::by_name(&args.name)?;
    if args.seeds == 0 || args.steps == Some(0) {
        bail!("--seeds and --steps must be at least 1");
    }
    if !(5..=12).contains(&args.size) {
        bail!("--size {}: must be in 5..=12", args.size);
    }
    #[cfg(feature = "mpi")]
    let cores = match &cluster {
        Some(c) => c.cores(),
        None => std::thread::available_parallelism().map_or(1, |n| n.get()),
    };
    #[cfg(not(feature = "mpi"))]
    let cores = std::thread::available_parallelism().map_or(1, |n| n.get());
    let jobs = match args.jobs {
        Some(n) => thread_count("--jobs", n as u64)?,
        None => cores.clamp(1, MAX_THREADS as usize),
    };
    let threads = match args.threads {
        Some(n) => thread_count("--threads", n as u64)?,
        None => (cores / jobs).max(1),
    };
    if (jobs * threads) as u64 > MAX_THREADS {
        bail!("--jobs {jobs} × --threads {threads}: at most {MAX_THREADS} threads in all");
    }
    let config = match &args.config {
        Some(path) => {
            let text = read_config_file(path)?;
            Some((path, text, path.extension().is_some_and(|e| e == "json")))
        }
        None => None,
    };
    // The MazeBase tables read the file over MazeBase's defaults, the ant's over the ant's.
    let base_for = |env: EnvName| -> Result<RunConfig> {
        match &config {
            Some((path, text, json)) => RunConfig::parse_for(text, *json, Some(env))
                .map_err(|e| anyhow!("--config {}: {e}", path.display())),
            None => Ok(RunConfig::defaults_for(env)),
        }
    };
    let (base, ant_base) = (base_for(EnvName::Maze)?, base_for(EnvName::Ant)?);
    let settings = experiment::Settings {
        seeds: args.seeds,
        steps: args.steps,
        size: args.size,
        jobs,
        threads,
        base,
        ant_base,
    };
    let runs = exp.runs(&settings)?;
    #[cfg(feature = "mpi")]
    if let Some(cluster) = &cluster {
        return experiment_on(cluster, &exp, &settings, &runs, &args.out);
    }
    std::fs::create_dir_all(args.out.join("runs"))
        .with_context(|| format!("could not create {}", args.out.display()))?;
    let mut budgets: Vec<u64> = exp.tables.iter().map(|t| settings.steps_for(t)).collect();
    budgets.dedup();
    let budgets: Vec<String> = budgets.iter().map(u64::to_string).collect();
    eprintln!(
        "experiment {}: {} runs of {} steps, {jobs} at once with {threads} threads each, in {}",
        exp.name,
        runs.len(),
        budgets.join(" / "),
        args.out.display()
    );
    let t0 = std::time::Instant::now();
    experiment::execute(&runs, &args.out.join("runs"), jobs, threads)?;
    let md = experiment::report(&exp, &settings, &args.out)?;
    println!("{md}");
    eprintln!(
        "experiment {} done in {:.0} s",
        exp.name,
        t0.elapsed().as_secs_f64()
    );
    Ok(())
}

/// `trainer experiment` on the ranks of an MPI job: the ranks agree on every run's config
/// and the output folder (a mismatch is an error on every rank), rank 0 hands the runs out
/// (`experiment::execute_on`) and writes the tables. After the agreement an error on any
/// rank ends the whole job, so no rank waits forever on another.
#[cfg(feature = "mpi")]
fn experiment_on(
    cluster: &hgr_trainer::cluster::Cluster,
    exp: &hgr_trainer::experiment::Experiment,
    settings: &hgr_trainer::experiment::Settings,
    runs: &[hgr_trainer::experiment::RunSpec],
    out: &std::path::Path,
) -> Result<()> {
    use hgr_trainer::experiment;
    let (rank, size) = (cluster.rank(), cluster.size());
    say_pid(rank, size);
    let mut what = format!("experiment {} in {}\n", exp.name, out.display());
    for r in runs {
        what.push_str(&format!("{}\n{}\n", r.folder, r.config.to_json()));
    }
    if let Err(e) = cluster.agree("experiment (its runs' configs and --out)", &what) {
        return Err(refused(cluster, anyhow!("rank {rank}: {e}")));
    }
    let go = || -> Result<Option<String>> {
        if rank == 0 {
            std::fs::create_dir_all(out.join("runs"))
                .with_context(|| format!("could not create {}", out.display()))?;
            eprintln!(
                "experiment {}: {} runs on {size} ranks, {} at once on each with {} threads \
                 each, in {}",
                exp.name,
                runs.len(),
                settings.jobs,
                settings.threads,
                out.display()
            );
        }
        // The folder exists before any rank opens a run in it.
        cluster.barrier();
        let t0 = std::time::Instant::now();
        experiment::execute_on(
            cluster,
            runs,
            &out.join("runs"),
            settings.jobs,
            settings.threads,
        )?;
        if rank != 0 {
            return Ok(None);
        }
        let md = experiment::report(exp, settings, out)?;
        eprintln!(
            "experiment {} done in {:.0} s on {size} ranks",
            exp.name,
            t0.elapsed().as_secs_f64()
        );
        Ok(Some(md))
    };
    match go() {
        Ok(Some(md)) => {
            println!("{md}");
            Ok(())
        }
        Ok(None) => Ok(()),
        Err(e) => {
            eprintln!("error (rank {rank}): {e:#}");
            cluster.abort(1);
        }
    }
}

/// An error this process has printed already (`main` prints nothing more for it).
#[derive(Debug)]
pub(crate) struct Reported;

impl std::fmt::Display for Reported {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str("reported above")
    }
}

impl std::error::Error for Reported {}

/// A refusal every rank reaches together (the ranks disagree on their settings): each
/// prints its error, in one write, and waits for the others before it ends, so the
/// launcher, which ends the job when the first rank exits, shows every rank's message.
#[cfg(feature = "mpi")]
fn refused(cluster: &hgr_trainer::cluster::Cluster, e: anyhow::Error) -> anyhow::Error {
    use std::io::Write as _;
    let _ = std::io::stderr().write_all(format!("error: {e:#}\n").as_bytes());
    cluster.barrier();
    anyhow::Error::new(Reported)
}

/// Says which process this rank is, in one write, so that the ranks' lines do not
/// interleave on the launcher's shared stderr.
#[cfg(feature = "mpi")]
fn say_pid(rank: usize, size: usize) {
    use std::io::Write as _;
    let line = format!("rank {rank} of {size}: pid {}\n", std::process::id());
    let _ = std::io::stderr().write_all(line.as_bytes());
}

/// One training run on the ranks of an MPI job (feature `mpi`), any algorithm: the ranks
/// step the run's environments, group by group as each frees up, and all hold the whole
/// batch (`algo::ranks`), so the run is the one-process run bit for bit, on any number of
/// ranks. The ranks agree on the config, the run folder and the checkpoint they resume
/// from (a mismatch is an error on every rank); only rank 0 writes the run folder, the
/// others write their copies of the run's files into a scratch folder they remove at the
/// end. After the agreement an error on any rank ends the job.
#[cfg(feature = "mpi")]
fn train_on(cluster: &hgr_trainer::cluster::Cluster, args: &TrainArgs) -> Result<()> {
    let (rank, size) = (cluster.rank(), cluster.size());
    say_pid(rank, size);
    let threads = match args.threads {
        Some(n) => thread_count("--threads", n)?,
        None => cluster.cores(),
    };
    let (cfg, root, resuming) = match &args.resume {
        Some(root) => {
            let path = root.join(RunDir::CONFIG);
            let text =
                String::from_utf8(run::read_capped(&path, run::MAX_CONFIG_BYTES, "a config")?)
                    .with_context(|| format!("{} is not UTF-8", path.display()))?;
            let cfg =
                RunConfig::parse(&text, true).map_err(|e| anyhow!("{}: {e}", path.display()))?;
            cfg.validate()
                .map_err(|e| anyhow!("{}: invalid config value: {e}", path.display()))?;
            (cfg, root.clone(), true)
        }
        None => {
            let cfg = resolve(args)?;
            let out = args
                .out
                .clone()
                .unwrap_or_else(|| Path::new("runs").join(cfg.run_name()));
            (cfg, out, false)
        }
    };
    let checkpoint = if resuming {
        let path = root.join(RunDir::CHECKPOINT);
        match path.exists() {
            true => Some(run::read_capped(
                &path,
                run::MAX_CHECKPOINT_BYTES,
                "a checkpoint",
            )?),
            false => None,
        }
    } else {
        None
    };
    let what = format!(
        "train\n{}\n{}\n{:?}\n",
        cfg.to_json(),
        root.display(),
        checkpoint.as_ref().map(|c| {
            use sha2::Digest;
            sha2::Sha256::digest(c)
        })
    );
    if let Err(e) = cluster.agree("run (its config, folder and checkpoint)", &what) {
        return Err(refused(cluster, anyhow!("rank {rank}: {e}")));
    }
    cluster.split_training();
    let go = || -> Result<()> {
        let scratch = std::env::temp_dir().join(format!("hgr-rank{rank}-{}", std::process::id()));
        let dir = if rank == 0 {
            if resuming {
                RunDir::resume(&root)?
            } else {
                let dir = RunDir::create(&root)?;
                dir.write_config(&cfg.to_json())?;
                dir
            }
        } else {
            let dir = RunDir::create(&scratch)?;
            dir.write_config(&cfg.to_json())?;
            dir
        };
        let pool = worker_pool(Some(threads))?;
        let mut opts = hgr_trainer::launch::options(&cfg, rank == 0);
        opts.quiet = rank != 0;
        pool.install(|| {
            hgr_trainer::launch::train(&cfg, &dir, checkpoint.as_deref(), &opts, |step| {
                if rank == 0 {
                    announce(&dir, &cfg, resuming, step);
                }
            })
        })?;
        if rank != 0 {
            drop(dir);
            let _ = std::fs::remove_dir_all(&scratch);
        } else {
            say_rollouts(&cfg);
        }
        Ok(())
    };
    // A panic ends the job too: unwinding would drop the `Cluster`, whose freeing of the
    // work counter waits for every rank, while the others wait in an exchange.
    match std::panic::catch_unwind(std::panic::AssertUnwindSafe(go)) {
        Ok(Ok(())) => Ok(()),
        Ok(Err(e)) => {
            eprintln!("error (rank {rank}): {e:#}");
            cluster.abort(1);
        }
        Err(_) => {
            eprintln!("error (rank {rank}): the run panicked (its message is above)");
            cluster.abort(1);
        }
    }
}

fn train(args: TrainArgs) -> Result<()> {
    #[cfg(feature = "mpi")]
    if let Some(cluster) = hgr_trainer::cluster::Cluster::join()?.filter(|c| c.size() > 1) {
        return train_on(&cluster, &args);
    }
    let threads = match args.threads {
        Some(n) => Some(thread_count("--threads", n)?),
        None => None,
    };
    let (cfg, dir, resuming) = match &args.resume {
        Some(root) => {
            let dir = RunDir::resume(root)?;
            let text = dir.read_config()?;
            let path = dir.path(RunDir::CONFIG);
            let cfg =
                RunConfig::parse(&text, true).map_err(|e| anyhow!("{}: {e}", path.display()))?;
            cfg.validate()
                .map_err(|e| anyhow!("{}: invalid config value: {e}", path.display()))?;
            (cfg, dir, true)
        }
        None => {
            let cfg = resolve(&args)?;
            let out = args
                .out
                .clone()
                .unwrap_or_else(|| Path::new("runs").join(cfg.run_name()));
            // Every check has passed; now the folder: created, locked, holding no run.
            let dir = RunDir::create(&out)?;
            dir.write_config(&cfg.to_json())?;
            (cfg, dir, false)
        }
    };
    let pool = worker_pool(threads)?;
    let opts = hgr_trainer::launch::options(&cfg, true);
    let checkpoint = if resuming {
        dir.read_checkpoint()?
    } else {
        None
    };
    pool.install(|| {
        hgr_trainer::launch::train(&cfg, &dir, checkpoint.as_deref(), &opts, |step| {
            announce(&dir, &cfg, resuming, step)
        })
    })?;
    say_rollouts(&cfg);
    Ok(())
}

/// HGR's rollout time of this process, after a run (what splits over MPI ranks).
fn say_rollouts(cfg: &RunConfig) {
    if matches!(cfg.algo, Algo::Hgr | Algo::Hrac) {
        let ns = hgr_trainer::algo::hgr::ROLLOUT_NANOS.load(std::sync::atomic::Ordering::Relaxed);
        eprintln!("rollouts: {:.3} s", ns as f64 * 1e-9);
    }
}

fn announce(dir: &RunDir, cfg: &RunConfig, resuming: bool, step: u64) {
    if resuming {
        eprintln!(
            "resuming {} at step {step} of {}",
            dir.root().display(),
            cfg.total_steps
        );
    } else {
        eprintln!(
            "training {} for {} steps into {}",
            cfg.run_name(),
            cfg.total_steps,
            dir.root().display()
        );
        if let Some(note) = cfg.student_from.as_deref().and_then(source_student) {
            eprintln!("{note}");
        }
    }
}

/// Which student `--student-from SRC` loads, from SRC's config and task epochs: the
/// checkpoint holds the latest one, which is the pretrained student only if SRC stopped at
/// its pretraining or kept its student frozen (`None` if SRC's files cannot be read).
fn source_student(src: &str) -> Option<String> {
    use hgr_trainer::experiment::table::{Measure, RunCurve};
    let dir = RunDir::open(Path::new(src)).ok()?;
    let cfg = RunConfig::parse(&dir.read_config().ok()?, true).ok()?;
    let measure = if cfg.env.name == EnvName::Ant {
        &Measure::ANT
    } else {
        &Measure::MAZE
    };
    let curve = RunCurve::read(&dir.path(RunDir::METRICS), measure).ok()?;
    let pretrain = if cfg.hgr.pretrain {
        cfg.hgr.pretrain_steps.unwrap_or_else(|| {
            HgrConfig::<hgr_core::maze::Config>::default_pretrain_steps(cfg.total_steps)
        })
    } else {
        0
    };
    let (epochs, last) = match curve.epochs.last() {
        None => {
            return Some(format!(
                "student from {src}: its pretrained student ({pretrain} steps)"
            ));
        }
        Some(&(step, _)) => (curve.epochs.len(), step),
    };
    Some(if !cfg.hgr.finetune_student {
        format!(
            "student from {src}: its student, which its fine-tuning left as it was \
             (hgr.finetune_student = false)"
        )
    } else if pretrain == 0 {
        format!(
            "student from {src}: the student of its checkpoint at step {last}, which it \
             fine-tuned for {epochs} epochs (it did not pretrain)"
        )
    } else {
        format!(
            "student from {src}: the student of its checkpoint at step {last}, which has \
             fine-tuned for {epochs} epochs after {pretrain} steps of pretraining (a run \
             that stops at its pretraining, --steps P --pretrain-steps P, keeps the \
             pretrained one)"
        )
    })
}

/// Whether the HGR checkpoint `bytes` holds a student an AntGather run with `cfg` can
/// fine-tune.
#[cfg(feature = "ant")]
fn ant_student_fits(cfg: &RunConfig, bytes: &[u8]) -> Result<(), String> {
    let hgr = cfg.ant_config()?;
    hgr_trainer::algo::hgr::AntHgrTrainer::pretrained_student(&hgr, bytes).map(|_| ())
}

/// Without the ant there is no ant run to fit (validation has refused it already).
#[cfg(not(feature = "ant"))]
fn ant_student_fits(_: &RunConfig, _: &[u8]) -> Result<(), String> {
    Err(hgr_trainer::config::NO_ANT.into())
}

/// Defaults, then the config file, then the options; each option checked by name, then the
/// whole config by key.
fn resolve(args: &TrainArgs) -> Result<RunConfig> {
    let env = match args.env.as_deref() {
        None => None,
        Some("maze") => Some(EnvName::Maze),
        Some("ant") => Some(EnvName::Ant),
        Some(env) => bail!("--env {env}: unknown environment (expected maze or ant)"),
    };
    let mut cfg = match &args.config {
        Some(path) => {
            let text = read_config_file(path)?;
            let json = path.extension().is_some_and(|e| e == "json");
            RunConfig::parse_for(&text, json, env)
                .map_err(|e| anyhow!("--config {}: {e}", path.display()))?
        }
        None => RunConfig::defaults_for(env.unwrap_or(EnvName::Maze)),
    };
    let ant = cfg.env.name == EnvName::Ant;
    if ant {
        for (flag, given) in [
            ("--task", args.task.is_some()),
            ("--size", args.size.is_some()),
        ] {
            if given {
                bail!("{flag}: a MazeBase option, but the environment is ant");
            }
        }
    }
    if let Some(algo) = &args.algo {
        let Some(v) = Variant::from_name(algo) else {
            bail!(
                "--algo {algo}: unknown algorithm (expected one of {})",
                Variant::names()
            );
        };
        v.apply(&mut cfg);
    }
    if let Some(task) = args.task {
        if !(1..=3).contains(&task) {
            bail!("--task {task}: must be 1, 2 or 3");
        }
        cfg.env.task = task as u8;
    }
    if let Some(size) = args.size {
        if !(5..=12).contains(&size) {
            bail!("--size {size}: must be in 5..=12");
        }
        cfg.env.width = size as usize;
        cfg.env.height = size as usize;
    }
    if let Some(seed) = args.seed {
        cfg.seed = seed;
    }
    if let Some(steps) = args.steps {
        if steps == 0 {
            bail!("--steps 0: must be at least 1");
        }
        cfg.total_steps = steps;
    }
    let hgr_flags = [
        ("--pretrain-steps", args.pretrain_steps.is_some()),
        ("--no-relay", args.no_relay),
        ("--no-penalty", args.no_penalty),
        ("--no-pretrain", args.no_pretrain),
        ("--no-finetune", args.no_finetune),
    ];
    // Set by the file, the pairing is the file's error (`algo flat: ...`, from validate).
    if ant && args.env.is_some() && cfg.algo == Algo::Flat {
        bail!(
            "--env ant: AntGather is trained with the hierarchical algorithms (hgr and its \
             variants, hrac, snn4hrl), but the run's algorithm is {}",
            cfg.algo.name()
        );
    }
    if !matches!(cfg.algo, Algo::Hgr | Algo::Hrac)
        && let Some((flag, _)) = hgr_flags.iter().find(|(_, given)| *given)
    {
        bail!(
            "{flag}: an HGR setting, but the run's algorithm is {}",
            cfg.algo.name()
        );
    }
    if let Some(n) = args.pretrain_steps {
        if n > cfg.total_steps {
            bail!(
                "--pretrain-steps {n}: more than the run's {} steps",
                cfg.total_steps
            );
        }
        cfg.hgr.pretrain_steps = Some(n);
    }
    cfg.hgr.game.relay &= !args.no_relay;
    cfg.hgr.game.auxiliary_penalty &= !args.no_penalty;
    cfg.hgr.pretrain &= !args.no_pretrain;
    cfg.hgr.finetune &= !args.no_finetune;
    if let Some(src) = &args.student_from {
        if cfg.algo != Algo::Hgr {
            bail!(
                "--student-from: for HGR only (this run is {})",
                cfg.algo.name()
            );
        }
        let ck = src.join(RunDir::CHECKPOINT);
        if !ck.is_file() {
            bail!(
                "--student-from {}: no run checkpoint there ({} not found)",
                src.display(),
                ck.display()
            );
        }
        let abs = src
            .canonicalize()
            .with_context(|| format!("--student-from {}", src.display()))?;
        cfg.student_from = Some(abs.to_string_lossy().into_owned());
        cfg.hgr.pretrain_steps.get_or_insert(0);
    }
    // config.json records the pretraining budget as a number, not as "40% of the steps".
    if cfg.hgr.pretrain_steps.is_none() {
        cfg.hgr.pretrain_steps = Some(HgrConfig::<hgr_core::maze::Config>::default_pretrain_steps(
            cfg.total_steps,
        ));
    }
    cfg.validate().map_err(|e| match &args.config {
        Some(p) => anyhow!("--config {}: invalid config value: {e}", p.display()),
        None => anyhow!("invalid config value: {e}"),
    })?;
    // A source that does not fit is refused before the run folder is made, whether the
    // option or the config file names it.
    if let Some(src) = &cfg.student_from {
        let key = if args.student_from.is_some() {
            "--student-from"
        } else {
            "student_from"
        };
        let ck = Path::new(src).join(RunDir::CHECKPOINT);
        if !ck.is_file() {
            bail!(
                "{key} {src}: no run checkpoint there ({} not found)",
                ck.display()
            );
        }
        let bytes = run::read_capped(&ck, run::MAX_CHECKPOINT_BYTES, "a checkpoint")
            .with_context(|| format!("{key} {src}"))?;
        let fits = if cfg.env.name == EnvName::Ant {
            ant_student_fits(&cfg, &bytes)
        } else {
            let hgr = cfg.hgr_config().map_err(|e| anyhow!(e))?;
            hgr_trainer::algo::hgr::MazeHgr::pretrained_student(&hgr, &bytes).map(|_| ())
        };
        fits.map_err(|e| anyhow!("{key} {}: {e}", ck.display()))?;
    }
    Ok(cfg)
}
