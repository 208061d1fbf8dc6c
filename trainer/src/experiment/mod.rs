//! `trainer experiment NAME`: the paper's tables, one command each.
//!
//! An experiment is a list of tables; a table is a MazeBase task and a list of rows (an
//! algorithm or setting, [`crate::algo::variants`]); every row runs once per seed. Runs live in
//! `DIR/runs/{row}-task{T}-{N}x{N}-seed{S}/` (ordinary run folders, see [`crate::run`]),
//! so two experiments given the same `DIR` share the runs they have in common (HGR and HSP
//! appear in both the comparison and the ablation).
//!
//! - **Parallel**: `jobs` runs at once, each on its own rayon pool of `threads` threads
//!   (the weights do not depend on the thread count, so the split changes nothing but time).
//! - **Resumable**: a run folder with a `done` marker is skipped; one with a config (a run
//!   that was stopped) continues from its checkpoint; anything else starts. A folder whose
//!   config is not the run's is an error, never overwritten.
//! - **Deployed figure**: a finished run's agent on unseen seeds ([`deployed`]), written to
//!   `deployed.json` in its folder (once; a skipped run gets it if it lacks it) and shown in
//!   the tables next to the paper's columns.
//! - **Outputs**, per table: `{table}.md` (the paper's columns, [`crate::experiment::table`]),
//!   `{table}.svg` (mean ± std curves), and `{table}.csv` (every run's task epochs); the
//!   tables together in `DIR/{experiment}.md`.
//!
//! The AntGather tables (X–XII: `ant-sweep`, `ant-compare`, `ant-ablation`) run on the ant
//! (the base config's sections read with the ant's defaults, as `--env ant` reads them)
//! and read the epoch's episode reward instead of a success rate; Table XI
//! compares HGR, HSP, HRAC and SNN4HRL.
pub mod table;
use std::collections::VecDeque;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};
use std::sync::Mutex;
use std::time::Instant;

use anyhow::{Context, Result, anyhow, bail};

use crate::algo::variants::Variant;
use crate::config::{EnvName, RunConfig};
use crate::run::{self, RunDir};
use table::RunCurve;

/// The file that marks a finished run.
pub const DONE: &str = "done";

/// A finished run's deployed figure ([`Deployed`], JSON).
pub const DEPLOYED: &str = "deployed.json";

/// First seed of the deployed figure's episodes: far above every evaluation seed training
/// uses (`eval_seed_offset` counts up from 0), and below 2^63 (training's layouts).
pub const DEPLOYED_SEED_OFFSET: u64 = 1_000_000;

/// Episodes of the deployed figure: 1000 unseen layouts on MazeBase (a success rate to
/// ±1.6 % at one std); 100 AntGather episodes (each 1000 MuJoCo steps).
pub fn deployed_episodes(env: EnvName) -> u64 {
    match env {
        EnvName::Ant => 100,
        _ => 1000,
    }
}

/// A run's deployed agent on unseen seeds: MazeBase's success rate, AntGather's mean episode
/// reward, and how it was evaluated.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Deployed {
    /// Episodes, one per seed.
    pub episodes: u64,
    /// The first seed.
    pub seed_offset: u64,
    /// Success rate (MazeBase) or mean episode reward (AntGather).
    pub score: f64,
    /// `"agent.blob in hgr-runtime"` or `"trainer, from the checkpoint"`.
    pub how: String,
}

/// The deployed figure of the finished run `cfg` in `dir`: its `agent.blob` through the
/// runtime with the deployed decoding when it has one (HGR and its variants), otherwise the
/// algorithm restored from its checkpoint and evaluated in the trainer with the same
/// decoding and seeds (HRAC, SNN4HRL).
pub fn deployed(cfg: &RunConfig, dir: &RunDir) -> Result<Deployed> {
    let episodes = deployed_episodes(cfg.env.name);
    let seed_offset = DEPLOYED_SEED_OFFSET;
    let blob_path = dir.path(RunDir::BLOB);
    let (score, how) = if blob_path.is_file() {
        let blob = hgr_runtime::read_capped(
            &blob_path,
            hgr_runtime::MAX_BLOB_BYTES as u64,
            "a weight blob",
        )?;
        let score = deployed_blob(cfg, &blob, episodes, seed_offset)
            .map_err(|e| anyhow!("{}: {e}", blob_path.display()))?;
        (score, "agent.blob in hgr-runtime")
    } else {
        let ck = dir.read_checkpoint()?.ok_or_else(|| {
            anyhow!(
                "{}: neither agent.blob nor a checkpoint to evaluate",
                dir.root().display()
            )
        })?;
        let alg = crate::launch::build(cfg, Some(&ck))
            .map_err(|e| anyhow!("{}: {e}", dir.root().display()))?;
        let Some(score) = alg.evaluate_unseen(episodes, seed_offset) else {
            bail!(
                "{}: {} exports no agent.blob and has no evaluation in the trainer",
                dir.root().display(),
                alg.name()
            );
        };
        (score?, "trainer, from the checkpoint")
    };
    if !score.is_finite() {
        bail!("{}: the deployed figure is {score}", dir.root().display());
    }
    Ok(Deployed {
        episodes,
        seed_offset,
        score,
        how: how.into(),
    })
}

fn deployed_blob(cfg: &RunConfig, blob: &[u8], episodes: u64, seed_offset: u64) -> Result<f64> {
    match cfg.env.name {
        #[cfg(feature = "ant")]
        EnvName::Ant => {
            let mut agent = hgr_runtime::AntGatherAgent::boxed();
            agent.load(blob)?;
            let model = crate::env::ant::load_model()?;
            let s = crate::env::ant::deploy::evaluate(&agent, &model, episodes, seed_offset)
                .map_err(|e| anyhow!(e))?;
            Ok(s.reward)
        }
        #[cfg(not(feature = "ant"))]
        EnvName::Ant => bail!("{}", crate::config::NO_ANT),
        _ => Ok(crate::algo::hgr::maze::evaluate_deployed_blob(
            blob,
            episodes,
            seed_offset,
        )?),
    }
}

/// The run's `deployed.json`, computed and written first when it is missing (or unreadable,
/// or for other episodes or seeds).
pub fn ensure_deployed(cfg: &RunConfig, dir: &RunDir) -> Result<Deployed> {
    let path = dir.path(DEPLOYED);
    if let Ok(text) = std::fs::read_to_string(&path)
        && let Ok(d) = serde_json::from_str::<Deployed>(&text)
        && d.episodes == deployed_episodes(cfg.env.name)
        && d.seed_offset == DEPLOYED_SEED_OFFSET
    {
        return Ok(d);
    }
    let d = deployed(cfg, dir)?;
    run::write_atomic(
        &path,
        format!("{}\n", serde_json::to_string_pretty(&d)?).as_bytes(),
    )?;
    Ok(d)
}

/// One row of a table: its label and how to make its config from the base.
#[derive(Debug, Clone)]
pub struct RowSpec {
    /// The label in the table (the paper's).
    pub label: String,
    /// The run-folder prefix.
    pub key: String,
    /// The algorithm.
    pub variant: Variant,
    /// T_M and T_S, if this row sets them (the sweep).
    pub t_monitor_student: Option<(usize, usize)>,
}

impl RowSpec {
    fn of(v: Variant) -> RowSpec {
        RowSpec {
            label: v.label().into(),
            key: v.name().into(),
            variant: v,
            t_monitor_student: None,
        }
    }

    fn sweep(tm: usize, ts: usize) -> RowSpec {
        RowSpec {
            label: format!("HGR(T_M = {tm}, T_S = {ts})"),
            key: format!("hgr-tm{tm}-ts{ts}"),
            variant: Variant::Hgr,
            t_monitor_student: Some((tm, ts)),
        }
    }
}

/// One table: a task and its rows.
#[derive(Debug, Clone)]
pub struct TableSpec {
    /// File stem (`table4`).
    pub id: String,
    /// Title (the paper's caption).
    pub title: String,
    /// MazeBase task (unused for AntGather).
    pub task: u8,
    /// An AntGather table (HGR on the ant; rewards, not success rates).
    pub ant: bool,
    /// Environment steps per run unless `--steps` says otherwise ([`maze_budget`]; 2 M on
    /// AntGather).
    pub steps: u64,
    /// Rows.
    pub rows: Vec<RowSpec>,
}

/// The MazeBase tables' budget per run on `task`: where HGR's deployed success on 9×9 has
/// levelled off (docs/results/mazebase-tables.md): Task 1 at 10 M steps, Task 2 at 20 M,
/// Task 3 at 50 M.
pub const fn maze_budget(task: u8) -> u64 {
    match task {
        1 => 10_000_000,
        2 => 20_000_000,
        _ => 50_000_000,
    }
}

/// The AntGather tables' budget per run unless `--steps` says otherwise (a pipeline budget:
/// docs/results/antgather.md has what larger ones reach).
pub const ANT_BUDGET: u64 = 2_000_000;

/// An experiment: its tables.
#[derive(Debug, Clone)]
pub struct Experiment {
    /// Its name.
    pub name: String,
    /// Its tables.
    pub tables: Vec<TableSpec>,
}

/// The experiments by name, with the paper's tables and figures they regenerate.
pub const EXPERIMENTS: [(&str, &str); 6] = [
    (
        "compare",
        "Tables IV–VI, Fig. 5: HGR, HRAC, HSP, SNN4HRL on MazeBase Tasks 1–3",
    ),
    (
        "ablation",
        "Tables VII–IX, Figs. 6–7: mechanisms and stages on MazeBase Tasks 1–3",
    ),
    (
        "sweep",
        "Tables I–III, Fig. 4: T_M/T_S on MazeBase Tasks 1–3",
    ),
    ("ant-sweep", "Table X, Fig. 9: T_M/T_S on AntGather"),
    (
        "ant-compare",
        "Table XI, Fig. 10: HGR, HRAC, HSP, SNN4HRL on AntGather",
    ),
    (
        "ant-ablation",
        "Table XII, Figs. 11–12: mechanisms and stages on AntGather",
    ),
];

const ROMAN: [&str; 13] = [
    "", "I", "II", "III", "IV", "V", "VI", "VII", "VIII", "IX", "X", "XI", "XII",
];

fn maze_tables(kind: &str, tasks: &[u8]) -> Vec<TableSpec> {
    tasks
        .iter()
        .map(|&task| {
            let (first, caption, rows) = match kind {
                "compare" => (
                    4,
                    "Reward comparison",
                    [Variant::Snn4hrl, Variant::Hsp, Variant::Hrac, Variant::Hgr]
                        .map(RowSpec::of)
                        .to_vec(),
                ),
                "ablation" => (
                    7,
                    "Reward comparison of ablation experiment",
                    [
                        Variant::Hsp,
                        Variant::PenaltyOnly,
                        Variant::RelayOnly,
                        Variant::NoFinetune,
                        Variant::NoPretrain,
                        Variant::Hgr,
                    ]
                    .map(RowSpec::of)
                    .to_vec(),
                ),
                _ => (
                    1,
                    "Reward comparison with different T_M and T_S",
                    vec![
                        RowSpec::sweep(3, 5),
                        RowSpec::sweep(5, 7),
                        RowSpec::sweep(7, 9),
                        RowSpec::sweep(9, 11),
                    ],
                ),
            };
            let n = first + usize::from(task) - 1;
            TableSpec {
                id: format!("table{n}"),
                title: format!("Table {}: {caption} in Task {task} of MazeBase", ROMAN[n]),
                task,
                ant: false,
                steps: maze_budget(task),
                rows,
            }
        })
        .collect()
}

/// The AntGather table of `kind` (X sweep, XI compare, XII ablation). HSP and the ablations
/// are HGR's switches on the ant; HRAC and SNN4HRL are their ant trainers
/// ([`crate::algo::hrac::ant`], [`crate::algo::snn4hrl::ant`]).
fn ant_table(kind: &str) -> TableSpec {
    let (n, caption, rows) = match kind {
        "compare" => (
            11,
            "Reward comparison in AntGather",
            [Variant::Snn4hrl, Variant::Hsp, Variant::Hrac, Variant::Hgr]
                .map(RowSpec::of)
                .to_vec(),
        ),
        "ablation" => (
            12,
            "Reward comparison of ablation experiment in AntGather",
            [
                Variant::Hsp,
                Variant::PenaltyOnly,
                Variant::RelayOnly,
                Variant::NoFinetune,
                Variant::NoPretrain,
                Variant::Hgr,
            ]
            .map(RowSpec::of)
            .to_vec(),
        ),
        _ => (
            10,
            "Reward comparison with different T_M and T_S in AntGather",
            vec![
                RowSpec::sweep(30, 50),
                RowSpec::sweep(50, 70),
                RowSpec::sweep(70, 90),
                RowSpec::sweep(90, 110),
            ],
        ),
    };
    TableSpec {
        id: format!("table{n}"),
        title: format!("Table {}: {caption}", ROMAN[n]),
        task: 0,
        ant: true,
        steps: ANT_BUDGET,
        rows,
    }
}

/// The experiment called `name`: `compare`, `ablation`, `sweep` (all three tasks), the same
/// with `-task1` .. `-task3` (one table), or `table1` .. `table12`.
pub fn by_name(name: &str) -> Result<Experiment> {
    let ant = |kind: &str| {
        Ok(Experiment {
            name: name.into(),
            tables: vec![ant_table(kind)],
        })
    };
    let (kind, tasks): (&str, Vec<u8>) = match name {
        "compare" | "ablation" | "sweep" => (name, vec![1, 2, 3]),
        "ant-sweep" | "table10" => return ant("sweep"),
        "ant-compare" | "table11" => return ant("compare"),
        "ant-ablation" | "table12" => return ant("ablation"),
        _ => {
            if let Some(n) = name
                .strip_prefix("table")
                .and_then(|n| n.parse::<u8>().ok())
                && (1..=9).contains(&n)
            {
                let kind = ["sweep", "compare", "ablation"][usize::from((n - 1) / 3)];
                (kind, vec![(n - 1) % 3 + 1])
            } else if let Some((kind, t)) = name.rsplit_once("-task")
                && matches!(kind, "compare" | "ablation" | "sweep")
                && let Ok(t @ 1..=3) = t.parse::<u8>()
            {
                (kind, vec![t])
            } else {
                let list: Vec<String> = EXPERIMENTS
                    .iter()
                    .map(|(n, what)| format!("  {n}: {what}"))
                    .collect();
                bail!(
                    "unknown experiment {name}; the experiments are:\n{}\n(and compare-task1, \
                     table4, ... for one table)",
                    list.join("\n")
                );
            }
        }
    };
    Ok(Experiment {
        name: name.into(),
        tables: maze_tables(kind, &tasks),
    })
}

/// One run of an experiment.
#[derive(Debug, Clone)]
pub struct RunSpec {
    /// The folder under `DIR/runs/`.
    pub folder: String,
    /// Its config.
    pub config: RunConfig,
}

/// What [`execute`] did with a run.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Status {
    /// It was finished already.
    Skipped,
    /// It continued from a stopped run's folder.
    Resumed,
    /// It started anew.
    Started,
}

/// How the runs of an experiment are made and executed.
#[derive(Debug, Clone)]
pub struct Settings {
    /// Seeds `1..=seeds`.
    pub seeds: u64,
    /// Environment steps per run (`None`: each table's own budget, [`TableSpec::steps`]).
    pub steps: Option<u64>,
    /// Map size.
    pub size: usize,
    /// Runs at once.
    pub jobs: usize,
    /// Threads per run.
    pub threads: usize,
    /// Base config of the MazeBase tables (a `--config` file over MazeBase's defaults),
    /// under every run's own settings.
    pub base: RunConfig,
    /// Base config of the AntGather tables (the same file over the ant's defaults).
    pub ant_base: RunConfig,
}

impl Settings {
    /// The steps per run of table `t`.
    pub fn steps_for(&self, t: &TableSpec) -> u64 {
        self.steps.unwrap_or(t.steps)
    }
}

impl Experiment {
    /// Every run of every table, once (tables share runs with the same folder).
    pub fn runs(&self, s: &Settings) -> Result<Vec<RunSpec>> {
        let mut out: Vec<RunSpec> = Vec::new();
        for t in &self.tables {
            for row in &t.rows {
                for seed in 1..=s.seeds {
                    let spec = run_spec(t, row, seed, s)?;
                    if !out.iter().any(|r| r.folder == spec.folder) {
                        out.push(spec);
                    }
                }
            }
        }
        Ok(out)
    }
}

fn folder(t: &TableSpec, row: &RowSpec, seed: u64, size: usize) -> String {
    if t.ant {
        format!("{}-ant-seed{seed}", row.key)
    } else {
        format!("{}-task{}-{size}x{size}-seed{seed}", row.key, t.task)
    }
}

fn run_spec(t: &TableSpec, row: &RowSpec, seed: u64, s: &Settings) -> Result<RunSpec> {
    let mut cfg = if t.ant {
        s.ant_base.clone()
    } else {
        s.base.clone()
    };
    row.variant.apply(&mut cfg);
    cfg.seed = seed;
    let steps = s.steps_for(t);
    cfg.total_steps = steps;
    cfg.hgr.pretrain_steps =
        Some(crate::algo::hgr::HgrConfig::<hgr_core::maze::Config>::default_pretrain_steps(steps));
    if let Some((tm, ts)) = row.t_monitor_student {
        cfg.hgr.game.t_monitor = tm;
        cfg.hgr.game.t_student = ts;
    }
    if t.ant {
        cfg.env.name = EnvName::Ant;
        cfg.validate()
            .map_err(|e| anyhow!("{} on AntGather: invalid config: {e}", row.label))?;
        return Ok(RunSpec {
            folder: folder(t, row, seed, s.size),
            config: cfg,
        });
    }
    cfg.env.task = t.task;
    cfg.env.width = s.size;
    cfg.env.height = s.size;
    cfg.validate()
        .map_err(|e| anyhow!("{} task {}: invalid config: {e}", row.label, t.task))?;
    Ok(RunSpec {
        folder: folder(t, row, seed, s.size),
        config: cfg,
    })
}

/// Runs one run in `root` (skip, resume or start; module doc).
pub fn execute_one(spec: &RunSpec, root: &Path, threads: usize) -> Result<Status> {
    let path = root.join(&spec.folder);
    let done = path.join(DONE);
    let status;
    let (dir, checkpoint) = if path.join(RunDir::CONFIG).is_file() {
        let dir = RunDir::resume(&path)?;
        let saved = RunConfig::parse(&dir.read_config()?, true)
            .map_err(|e| anyhow!("{}: {e}", dir.path(RunDir::CONFIG).display()))?;
        if saved != spec.config {
            bail!(
                "{} holds a run with another config (other --steps, --size or --config?); \
                 choose another --out or remove it",
                path.display()
            );
        }
        if done.is_file() {
            ensure_deployed(&spec.config, &dir)?;
            return Ok(Status::Skipped);
        }
        status = Status::Resumed;
        let ck = dir.read_checkpoint()?;
        (dir, ck)
    } else {
        let dir = RunDir::create(&path)?;
        dir.write_config(&spec.config.to_json())?;
        status = Status::Started;
        (dir, None)
    };
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build()
        .context("could not start the worker threads")?;
    let opts = crate::launch::options(&spec.config, false);
    pool.install(|| crate::launch::train(&spec.config, &dir, checkpoint.as_deref(), &opts, |_| {}))
        .with_context(|| format!("run {}", spec.folder))?;
    run::write_atomic(&done, b"finished\n")?;
    ensure_deployed(&spec.config, &dir)
        .with_context(|| format!("run {}: the deployed figure", spec.folder))?;
    Ok(status)
}

/// Runs every run not finished yet, `jobs` at a time; the statuses in `runs`' order. The
/// first failure stops new runs from starting and is returned once the running ones end.
pub fn execute(runs: &[RunSpec], root: &Path, jobs: usize, threads: usize) -> Result<Vec<Status>> {
    let queue: Mutex<VecDeque<usize>> = Mutex::new((0..runs.len()).collect());
    let results: Mutex<Vec<Option<Result<Status>>>> =
        Mutex::new((0..runs.len()).map(|_| None).collect());
    let failed = std::sync::atomic::AtomicBool::new(false);
    std::thread::scope(|scope| {
        for _ in 0..jobs.max(1) {
            scope.spawn(|| {
                loop {
                    if failed.load(std::sync::atomic::Ordering::Relaxed) {
                        break;
                    }
                    let Some(i) = queue.lock().map(|mut q| q.pop_front()).unwrap_or(None) else {
                        break;
                    };
                    let t0 = Instant::now();
                    let r = execute_one(&runs[i], root, threads);
                    log_outcome(&runs[i], &r, t0.elapsed().as_secs_f64(), None);
                    if r.is_err() {
                        failed.store(true, std::sync::atomic::Ordering::Relaxed);
                    }
                    if let Ok(mut res) = results.lock() {
                        res[i] = Some(r);
                    }
                }
            });
        }
    });
    statuses(runs, results)
}

/// The runs' statuses in order from the workers' results: a run no worker reached is an
/// error (an earlier run failed).
fn statuses(runs: &[RunSpec], results: Mutex<Vec<Option<Result<Status>>>>) -> Result<Vec<Status>> {
    let results = results
        .into_inner()
        .map_err(|_| anyhow!("a run thread panicked"))?;
    results
        .into_iter()
        .enumerate()
        .map(|(i, r)| {
            r.unwrap_or_else(|| {
                Err(anyhow!(
                    "{}: not run (an earlier run failed)",
                    runs[i].folder
                ))
            })
        })
        .collect()
}

/// Tag of a worker's request to rank 0 (with the outcome of its last run if it had one).
#[cfg(feature = "mpi")]
const REQUEST: i32 = 1;
/// Tag of rank 0's answer: the run's index, or −1 for none left. A rank's requests are
/// sent and answered one at a time by its main thread, so answers need no worker number.
#[cfg(feature = "mpi")]
const ANSWER: i32 = 1000;

/// A worker's request: its last run's index and outcome (kind 0: none yet; 1 skipped,
/// 2 resumed, 3 started, 4 failed, with the error's text).
#[cfg(feature = "mpi")]
fn request(last: Option<(usize, &Result<Status>)>) -> Vec<u8> {
    let mut b = Vec::new();
    match last {
        None => b.push(0),
        Some((i, r)) => {
            b.push(match r {
                Ok(Status::Skipped) => 1,
                Ok(Status::Resumed) => 2,
                Ok(Status::Started) => 3,
                Err(_) => 4,
            });
            b.extend_from_slice(&(i as u64).to_le_bytes());
            if let Err(e) = r {
                b.extend_from_slice(format!("{e:#}").as_bytes());
            }
        }
    }
    b
}

/// A run's index and how it ended.
#[cfg(feature = "mpi")]
type Outcome = (usize, Result<Status>);

/// The reported outcome of a [`request`].
#[cfg(feature = "mpi")]
fn parse_request(b: &[u8], rank: usize) -> Result<Option<Outcome>> {
    let bad = || anyhow!("a malformed request from rank {rank}");
    let kind = *b.first().ok_or_else(bad)?;
    if kind == 0 {
        return Ok(None);
    }
    let index = u64::from_le_bytes(b.get(1..9).ok_or_else(bad)?.try_into()?) as usize;
    let outcome = match kind {
        1 => Ok(Status::Skipped),
        2 => Ok(Status::Resumed),
        3 => Ok(Status::Started),
        4 => Err(anyhow!(
            "on rank {rank}: {}",
            String::from_utf8_lossy(b.get(9..).unwrap_or(&[]))
        )),
        _ => return Err(bad()),
    };
    Ok(Some((index, outcome)))
}

/// Prints a finished run's line, as [`execute`] does, with the rank that ran it.
fn log_outcome(run: &RunSpec, r: &Result<Status>, secs: f64, rank: Option<usize>) {
    let on = rank.map(|k| format!(" (rank {k})")).unwrap_or_default();
    match r {
        Ok(Status::Skipped) => eprintln!("{}: finished already, skipped{on}", run.folder),
        Ok(s) => eprintln!(
            "{}: {} and finished in {secs:.0} s{on}",
            run.folder,
            if *s == Status::Resumed {
                "resumed"
            } else {
                "started"
            }
        ),
        Err(e) => eprintln!("{}: failed{on}: {e:#}", run.folder),
    }
}

/// [`execute`] over the ranks of an MPI job: rank 0 keeps the queue and hands each run to
/// the next worker that asks, whichever rank it is on (so runs of unequal length keep every
/// rank busy); every rank runs `jobs` workers of `threads` threads (its own `--jobs`), rank
/// 0's among them. Skip and resume are [`execute_one`]'s, on the shared run folder. Rank 0
/// returns the statuses in `runs`' order (the first failure, on any rank, stops new runs
/// and is returned once the running ones end); the other ranks return none.
///
/// Only each process's main thread talks MPI (the workers hand their outcomes to it over
/// a channel), so the experiment queue itself needs no more than `MPI_THREAD_FUNNELED` (the job asks
/// for SERIALIZED, which training needs).
#[cfg(feature = "mpi")]
pub fn execute_on(
    cluster: &crate::cluster::Cluster,
    runs: &[RunSpec],
    root: &Path,
    jobs: usize,
    threads: usize,
) -> Result<Vec<Status>> {
    use std::sync::mpsc;
    let jobs = jobs.max(1);
    let rank = cluster.rank();
    // How many workers each rank runs (its own --jobs, which may follow its cores).
    let mut all_jobs = vec![0u64; cluster.size()];
    cluster.all_gather(jobs as u64, &mut all_jobs);
    if rank != 0 {
        let (done_tx, done_rx) = mpsc::channel::<(usize, usize, Result<Status>)>();
        let mut give: Vec<mpsc::Sender<usize>> = Vec::new();
        std::thread::scope(|scope| {
            for w in 0..jobs {
                let (tx, rx) = mpsc::channel::<usize>();
                give.push(tx);
                let done_tx = done_tx.clone();
                scope.spawn(move || {
                    // A closed channel (the sender dropped) means nothing is left.
                    while let Ok(i) = rx.recv() {
                        let t0 = Instant::now();
                        let r = execute_one(&runs[i], root, threads);
                        log_outcome(&runs[i], &r, t0.elapsed().as_secs_f64(), Some(rank));
                        if done_tx.send((w, i, r)).is_err() {
                            break;
                        }
                    }
                });
            }
            drop(done_tx);
            // Asks rank 0 for worker `w`'s next run, reporting its last; hands it over.
            let ask = |w: usize, last: Option<(usize, &Result<Status>)>| -> bool {
                cluster.send(0, REQUEST, &request(last));
                let (_, answer) = cluster.receive(Some(0), ANSWER);
                let next = answer
                    .get(..8)
                    .and_then(|b| b.try_into().ok())
                    .map_or(-1, i64::from_le_bytes);
                match usize::try_from(next).ok().filter(|&i| i < runs.len()) {
                    Some(i) => give[w].send(i).is_ok(),
                    None => false,
                }
            };
            let mut busy = 0;
            for w in 0..jobs {
                busy += usize::from(ask(w, None));
            }
            while busy > 0 {
                let Ok((w, i, r)) = done_rx.recv() else { break };
                if !ask(w, Some((i, &r))) {
                    busy -= 1;
                }
            }
            // Dropping the senders ends the workers.
            give.clear();
        });
        return Ok(Vec::new());
    }
    let remote: usize = all_jobs[1..].iter().map(|&j| j as usize).sum();
    let queue: Mutex<VecDeque<usize>> = Mutex::new((0..runs.len()).collect());
    let results: Mutex<Vec<Option<Result<Status>>>> =
        Mutex::new((0..runs.len()).map(|_| None).collect());
    let failed = std::sync::atomic::AtomicBool::new(false);
    let next = || -> Option<usize> {
        if failed.load(std::sync::atomic::Ordering::Relaxed) {
            return None;
        }
        queue.lock().map(|mut q| q.pop_front()).unwrap_or(None)
    };
    let record = |i: usize, r: Result<Status>| {
        if r.is_err() {
            failed.store(true, std::sync::atomic::Ordering::Relaxed);
        }
        if let Ok(mut res) = results.lock()
            && let Some(slot) = res.get_mut(i)
        {
            *slot = Some(r);
        }
    };
    std::thread::scope(|scope| {
        for _ in 0..jobs {
            scope.spawn(|| {
                while let Some(i) = next() {
                    let t0 = Instant::now();
                    let r = execute_one(&runs[i], root, threads);
                    log_outcome(&runs[i], &r, t0.elapsed().as_secs_f64(), Some(0));
                    record(i, r);
                }
            });
        }
        // The dispatcher, on this (the main) thread: answers the other ranks' workers
        // until each has been told that nothing is left.
        let mut left = remote;
        while left > 0 {
            let (from, msg) = cluster.receive(None, REQUEST);
            let outcome = match parse_request(&msg, from) {
                Ok(p) => p,
                Err(e) => {
                    eprintln!("error: {e:#}");
                    cluster.abort(1);
                }
            };
            if let Some((i, r)) = outcome {
                if let (Some(run), Err(_)) = (runs.get(i), &r) {
                    log_outcome(run, &r, 0.0, Some(from));
                }
                record(i, r);
            }
            let answer = next().map_or(-1i64, |i| i as i64);
            if answer < 0 {
                left -= 1;
            }
            cluster.send(from, ANSWER, &answer.to_le_bytes());
        }
    });
    statuses(runs, results)
}

/// Writes every table's Markdown, CSV and plot from the finished runs, and the experiment's
/// Markdown; returns that Markdown.
pub fn report(exp: &Experiment, s: &Settings, out: &Path) -> Result<String> {
    let runs_root = out.join("runs");
    let maps = if exp.tables.iter().all(|t| t.ant) {
        String::from("AntGather")
    } else {
        format!("{}x{} maps", s.size, s.size)
    };
    let mut all = format!("## Experiment {}: {} seeds, {maps}\n\n", exp.name, s.seeds);
    for t in &exp.tables {
        let measure = if t.ant {
            &table::Measure::ANT
        } else {
            &table::Measure::MAZE
        };
        let mut rows = Vec::new();
        let mut csv = String::from("algorithm,seed,global_step,reward\n");
        for row in &t.rows {
            let mut curves = Vec::new();
            let mut deployed = Vec::new();
            for seed in 1..=s.seeds {
                let dir = runs_root.join(folder(t, row, seed, s.size));
                let c = RunCurve::read(&dir.join(RunDir::METRICS), measure)?;
                let run_dir = RunDir::open(&dir)?;
                let cfg = RunConfig::parse(&run_dir.read_config()?, true)
                    .map_err(|e| anyhow!("{}: {e}", run_dir.path(RunDir::CONFIG).display()))?;
                deployed.push(ensure_deployed(&cfg, &run_dir)?.score);
                for (step, r) in &c.epochs {
                    let _ = writeln!(csv, "{},{seed},{step},{r}", row.key);
                }
                curves.push(c);
            }
            rows.push(table::Row {
                label: row.label.clone(),
                runs: curves,
                deployed,
            });
        }
        let md = table::markdown(&t.title, &rows, measure);
        let write = |ext: &str, text: &str| -> Result<PathBuf> {
            let p = out.join(format!("{}.{ext}", t.id));
            run::write_atomic(&p, text.as_bytes())?;
            Ok(p)
        };
        write("md", &md)?;
        write("csv", &csv)?;
        let svg = write(
            "svg",
            &table::plot(&t.title, &rows, s.steps_for(t) as f64, measure),
        )?;
        let _ = writeln!(
            all,
            "{md}\n{} environment steps per run. Curves: `{}`.\n",
            s.steps_for(t),
            svg.file_name()
                .map(|n| n.to_string_lossy())
                .unwrap_or_default()
        );
    }
    run::write_atomic(&out.join(format!("{}.md", exp.name)), all.as_bytes())?;
    Ok(all)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_map_to_the_papers_tables() {
        let c = by_name("compare").unwrap();
        assert_eq!(
            c.tables.iter().map(|t| t.id.as_str()).collect::<Vec<_>>(),
            ["table4", "table5", "table6"]
        );
        assert_eq!(by_name("table8").unwrap().tables[0].task, 2);
        assert_eq!(by_name("table8").unwrap().tables[0].rows.len(), 6);
        assert_eq!(by_name("sweep-task3").unwrap().tables[0].id, "table3");
        let e = by_name("ant-compare").unwrap();
        assert_eq!(e.tables.len(), 1);
        assert!(e.tables[0].ant && e.tables[0].id == "table11");
        assert!(
            by_name("nonsense")
                .unwrap_err()
                .to_string()
                .contains("compare")
        );
    }

    #[test]
    fn each_table_runs_at_its_own_budget_unless_steps_is_given() {
        let mut s = Settings {
            seeds: 1,
            steps: None,
            size: 9,
            jobs: 1,
            threads: 1,
            base: RunConfig::default(),
            ant_base: RunConfig::defaults_for(EnvName::Ant),
        };
        let budget = |name: &str, s: &Settings| -> Vec<(u64, u64)> {
            let e = by_name(name).unwrap();
            e.runs(s)
                .unwrap()
                .iter()
                .map(|r| (r.config.total_steps, r.config.hgr.pretrain_steps.unwrap()))
                .collect()
        };
        // HGR's 40 % of pretraining goes with the budget.
        assert_eq!(budget("compare-task1", &s)[0], (10_000_000, 4_000_000));
        assert_eq!(budget("compare-task2", &s)[0], (20_000_000, 8_000_000));
        assert_eq!(budget("ablation-task3", &s)[0], (50_000_000, 20_000_000));
        // The AntGather tables' configs validate only in a build with the ant.
        #[cfg(feature = "ant")]
        assert_eq!(budget("ant-compare", &s)[0].0, ANT_BUDGET);
        assert_eq!(by_name("ant-compare").unwrap().tables[0].steps, ANT_BUDGET);
        s.steps = Some(1_000_000);
        assert!(budget("compare", &s).iter().all(|&(t, _)| t == 1_000_000));
        #[cfg(feature = "ant")]
        assert!(
            budget("ant-compare", &s)
                .iter()
                .all(|&(t, _)| t == 1_000_000)
        );
    }
}
