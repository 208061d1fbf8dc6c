//! The run configuration as files hold it: what `trainer train --config FILE` reads, what a
//! run directory's `config.json` records, and what checkpoints carry to check that they
//! belong to the run that loads them.
//!
//! These are serde forms of the typed configs ([`HgrConfig`], [`GameConfig`],
//! [`FlatConfig`], [`PpoConfig`], [`maze::Config`]), kept apart from them so the algorithms' structs stay plain (the
//! house rule: serialization lives on dedicated types). Every struct takes
//! `#[serde(default)]`, so a file sets only what it changes, and
//! `#[serde(deny_unknown_fields)]`, so a misspelt key is an error rather than a silent
//! default. Conversions destructure exhaustively: a field added to a typed config fails to
//! compile here until its file form is added too.
//!
//! One shape for both environments: `[env]` names the environment (`name = "maze"` with
//! its task and size, or `name = "ant"`), and each algorithm has one section (`[hgr]`,
//! `[flat]`, `[hrac]`, `[snn4hrl]`) whose defaults are the environment's
//! ([`RunConfig::defaults_for`]): a file's keys are laid over the defaults of the
//! environment it runs on ([`RunConfig::parse_for`]). The sections of an older shape
//! (`[ant]`, `[ant_hrac]`, `[ant_snn4hrl]`) are refused with the key that replaced them.
//! [`RunConfig::validate`] checks every section for the run's environment, whichever
//! algorithm the run uses, so a bad value is refused wherever it is written.
use hgr_core::maze;
use serde::{Deserialize, Serialize};

use crate::algo::flat::FlatConfig;
use crate::algo::game::GameConfig;
use crate::algo::hgr::{HgrConfig, Maze};
use crate::algo::hrac::HracSettings;
use crate::algo::snn4hrl::SnnSettings;
use crate::algo::variants::Variant;
use crate::engine::ppo::PpoConfig;

/// Which trainer a run uses.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, schemars::JsonSchema)]
#[serde(rename_all = "lowercase")]
pub enum Algo {
    /// HGR: monitor–student pretraining, then teacher fine-tuning.
    Hgr,
    /// Flat PPO on the task (the no-hierarchy reference).
    Flat,
    /// HRAC: HGR's machinery with the teacher's codes projected onto the k-step adjacent
    /// region ([`crate::algo::hrac`]; settings in `[hgr]` and `[hrac]`).
    Hrac,
    /// SNN4HRL: skills with a mutual-information bonus, then a manager
    /// ([`crate::algo::snn4hrl`]; settings in `[snn4hrl]`).
    Snn4hrl,
}

impl Algo {
    /// The name used in files, checkpoints and run-directory names.
    pub fn name(self) -> &'static str {
        match self {
            Algo::Hgr => "hgr",
            Algo::Flat => "flat",
            Algo::Hrac => "hrac",
            Algo::Snn4hrl => "snn4hrl",
        }
    }
}

/// The environment kind.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, schemars::JsonSchema)]
#[serde(rename_all = "lowercase")]
pub enum EnvName {
    /// MazeBase Key-Door (Tasks 1–3).
    Maze,
    /// AntGather on MuJoCo (HGR and its variants, HRAC, SNN4HRL; their sections are the
    /// same as on MazeBase, with the ant's defaults). Needs the trainer's `ant` feature.
    Ant,
}

impl EnvName {
    /// The name used in files and on the command line.
    pub fn name(self) -> &'static str {
        match self {
            EnvName::Maze => "maze",
            EnvName::Ant => "ant",
        }
    }
}

/// The environment section (`[env]`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
#[serde(default, deny_unknown_fields)]
pub struct EnvFile {
    /// Environment kind: `maze` or `ant`. The other keys are MazeBase's (an AntGather run
    /// keeps their defaults).
    pub name: EnvName,
    /// MazeBase task: 1, 2 or 3.
    pub task: u8,
    /// Grid width, 5..=12 (paper: 7 and 9).
    pub width: usize,
    /// Grid height, 5..=12.
    pub height: usize,
    /// Episode step limit (default 40 = 8 teacher decisions × T_Tea 5).
    pub step_limit: u16,
}

impl Default for EnvFile {
    fn default() -> Self {
        EnvFile {
            name: EnvName::Maze,
            task: 3,
            width: 9,
            height: 9,
            step_limit: maze::DEFAULT_STEP_LIMIT,
        }
    }
}

impl EnvFile {
    /// The typed maze config, or a message naming the bad key.
    pub fn maze(&self) -> Result<maze::Config, String> {
        let size = |key: &str, n: usize| {
            if (maze::MIN_SIZE..=maze::MAX_SIZE).contains(&n) {
                Ok(())
            } else {
                Err(format!("env.{key} {n}: must be in 5..=12"))
            }
        };
        size("width", self.width)?;
        size("height", self.height)?;
        let config = maze::Config::new(self.width, self.height, self.task)
            .map_err(|e| format!("env.task {}: {e}", self.task))?;
        config
            .with_step_limit(self.step_limit)
            .map_err(|e| format!("env.step_limit {}: {e}", self.step_limit))
    }

    /// The file form of a typed maze config.
    pub fn from_maze(config: maze::Config) -> Self {
        EnvFile {
            name: EnvName::Maze,
            task: config.task().number(),
            width: config.width(),
            height: config.height(),
            step_limit: config.step_limit(),
        }
    }
}

/// PPO and RMSProp settings (`[flat.ppo]`, `[hgr.*_ppo]`): [`PpoConfig`] itself, whose
/// serde form is every field with its default (`#[serde(default, deny_unknown_fields)]`).
pub type PpoFile = PpoConfig;

pub use crate::algo::flat::FlatSettings as FlatFile;

/// The pretraining game (`[hgr.game]`): [`GameConfig`] itself (serde form with defaults,
/// unknown keys refused).
pub type GameFile = GameConfig;

pub use crate::algo::hgr::settings::{EncoderFile, HgrSettings as HgrFile};

/// Everything a run is made of: the file a run directory keeps as `config.json`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
#[serde(default, deny_unknown_fields)]
pub struct RunConfig {
    /// The trainer.
    pub algo: Algo,
    /// Run seed: every layout, initial weight, action draw and shuffle derives from it.
    pub seed: u64,
    /// Environment steps to train for.
    pub total_steps: u64,
    /// Write a checkpoint every this many epochs (and at the end).
    pub checkpoint_every: u64,
    /// Redraw the learning-curve plot every this many epochs (and at the end).
    pub plot_every: u64,
    /// The environment.
    pub env: EnvFile,
    /// HGR settings (used when `algo = "hgr"` and by HRAC), the environment's defaults
    /// under the keys a file leaves out.
    pub hgr: HgrFile,
    /// Flat PPO settings (used when `algo = "flat"`; MazeBase only).
    pub flat: FlatFile,
    /// HRAC's region (used when `algo = "hrac"`, with `[hgr]`).
    pub hrac: HracSettings,
    /// SNN4HRL settings (used when `algo = "snn4hrl"`).
    pub snn4hrl: SnnSettings,
    /// HGR: start from the student and φ of another HGR run on the same environment (the
    /// run folder's `checkpoint.bin`) instead of pretraining one; `hgr.pretrain_steps` must
    /// be 0. The source's encoder (and on MazeBase its map size) must match this run's; its
    /// task may differ. Read once when the run starts (a resumed run has the student in its
    /// own checkpoint).
    pub student_from: Option<String>,
}

impl Default for RunConfig {
    fn default() -> Self {
        RunConfig {
            algo: Algo::Hgr,
            seed: 1,
            total_steps: 2_000_000,
            checkpoint_every: 10,
            plot_every: 10,
            env: EnvFile::default(),
            hgr: HgrFile::default(),
            flat: FlatFile::default(),
            hrac: HracSettings::default(),
            snn4hrl: SnnSettings::default(),
            student_from: None,
        }
    }
}

impl RunConfig {
    /// The default config of a run on `env`: [`RunConfig::default`] on MazeBase; on
    /// AntGather the ant's sections ([`HgrFile::ant`], [`HracSettings::ant`],
    /// [`SnnSettings::ant`]).
    pub fn defaults_for(env: EnvName) -> RunConfig {
        let mut cfg = RunConfig::default();
        cfg.env.name = env;
        if env == EnvName::Ant {
            cfg.hgr = HgrFile::ant();
            cfg.hrac = HracSettings::ant();
            cfg.snn4hrl = SnnSettings::ant();
        }
        cfg
    }

    /// Reads a config file (JSON if `json`, else TOML) for the environment its `[env]`
    /// names ([`RunConfig::parse_for`] with no override).
    pub fn parse(text: &str, json: bool) -> Result<RunConfig, String> {
        Self::parse_for(text, json, None)
    }

    /// Reads a config file for environment `env`, or, if `None`, the one its `[env] name`
    /// gives (MazeBase if none): the file's keys over [`RunConfig::defaults_for`] that
    /// environment. Syntax errors, unknown keys, values of the wrong type, values that are
    /// not numbers (`nan`, `inf`) and the retired sections (`[ant]`, `[ant_hrac]`,
    /// `[ant_snn4hrl]`) are errors naming them; the values are checked by
    /// [`RunConfig::validate`], not here.
    pub fn parse_for(text: &str, json: bool, env: Option<EnvName>) -> Result<RunConfig, String> {
        let given: serde_json::Value = if json {
            serde_json::from_str(text).map_err(|e| e.to_string())?
        } else {
            let table: toml::Table = toml::from_str(text).map_err(|e| e.to_string())?;
            non_finite("", &toml::Value::Table(table.clone()))?;
            serde_json::to_value(table).map_err(|e| e.to_string())?
        };
        let serde_json::Value::Object(top) = &given else {
            return Err("a config file is a table of sections and keys".into());
        };
        for (old, new) in RETIRED_SECTIONS {
            if top.contains_key(*old) {
                return Err(format!(
                    "[{old}]: this section is retired; with [env] name = \"ant\" the \
                     settings are {new}, as on MazeBase (keys the file leaves out take the \
                     ant's defaults)"
                ));
            }
        }
        // The file on its own first: unknown keys and wrong types are named with their
        // place in the file.
        let own: RunConfig = if json {
            serde_json::from_str(text).map_err(|e| e.to_string())?
        } else {
            toml::from_str(text).map_err(|e| e.to_string())?
        };
        let env = env.unwrap_or(own.env.name);
        let mut merged = serde_json::to_value(RunConfig::defaults_for(env))
            .unwrap_or_else(|e| unreachable!("plain data: {e}"));
        merge(&mut merged, given);
        if let Some(e) = merged.get_mut("env").and_then(|e| e.as_object_mut()) {
            e.insert("name".into(), serde_json::Value::from(env.name()));
        }
        serde_json::from_value(merged).map_err(|e| e.to_string())
    }

    /// The config as pretty JSON (what `config.json` holds; [`RunConfig::parse`] reads it
    /// back to an equal value).
    pub fn to_json(&self) -> String {
        // Plain data with string keys: serialising cannot fail.
        serde_json::to_string_pretty(self).unwrap_or_else(|e| unreachable!("{e}"))
    }

    /// The maze of the run.
    pub fn maze(&self) -> Result<maze::Config, String> {
        self.env.maze()
    }

    /// The flat trainer's config, validated.
    pub fn flat_config(&self) -> Result<FlatConfig, String> {
        let cfg = self.flat.to_config(self.maze()?, self.seed);
        cfg.validate().map_err(|e| {
            if e.starts_with("num_envs") || e.starts_with("n_steps") {
                format!("flat.{e}")
            } else {
                format!("flat.ppo.{e}")
            }
        })?;
        Ok(cfg)
    }

    /// The HGR trainer's config, validated (messages name keys such as `hgr.game.penalty`).
    /// The episode length is HGR's own (T_Tea × teacher decisions) and must be
    /// `env.step_limit`, and the runtime's: `hgr-run` and `eval/success_rate` play episodes
    /// of the default step limit, and a run trained on other lengths would be judged on
    /// episodes it never saw.
    pub fn hgr_config(&self) -> Result<HgrConfig, String> {
        let maze = self.maze()?;
        let cfg = self.hgr.to_config(maze, self.seed, self.total_steps);
        cfg.validate().map_err(|e| format!("hgr.{e}"))?;
        let steps = cfg.episode_steps();
        if steps != usize::from(maze::DEFAULT_STEP_LIMIT) {
            return Err(format!(
                "hgr.teacher_decisions {}: HGR episodes of hgr.t_teacher × \
                 hgr.teacher_decisions = {steps} steps, but the runtime deploys and evaluates \
                 episodes of {} steps",
                cfg.teacher_decisions,
                maze::DEFAULT_STEP_LIMIT
            ));
        }
        if usize::from(self.env.step_limit) != steps {
            return Err(format!(
                "env.step_limit {}: HGR episodes last hgr.t_teacher × hgr.teacher_decisions = \
                 {steps} steps",
                self.env.step_limit
            ));
        }
        Ok(cfg)
    }

    /// The HRAC trainer's config, validated (HGR's from `[hgr]`, the region from `[hrac]`).
    pub fn hrac_config(&self) -> Result<crate::algo::hrac::HracConfig, String> {
        let hgr = self.hgr_config()?;
        self.hrac
            .validate_for::<Maze>()
            .map_err(|e| format!("hrac.{e}"))?;
        Ok(crate::algo::hrac::HracConfig {
            hgr,
            hrac: self.hrac.clone(),
        })
    }

    /// The SNN4HRL trainer's config, validated (keys under `snn4hrl.`).
    pub fn snn_config(&self) -> Result<crate::algo::snn4hrl::SnnConfig, String> {
        let cfg = crate::algo::snn4hrl::SnnConfig {
            maze: self.maze()?,
            seed: self.seed,
            total_steps: self.total_steps,
            snn: self.snn4hrl.clone(),
        };
        cfg.validate().map_err(|e| format!("snn4hrl.{e}"))?;
        Ok(cfg)
    }

    /// Checks every value, naming the first bad one by its key. Every section the run's
    /// environment reads is checked whichever algorithm the run uses, so no bad value sits
    /// unnoticed in `config.json` (and a resume never meets one); another algorithm's
    /// episode-length rules apply only to the algorithm in use.
    pub fn validate(&self) -> Result<(), String> {
        let at_least_one = |key: &str, v: u64| {
            if v == 0 {
                Err(format!("{key} must be at least 1"))
            } else {
                Ok(())
            }
        };
        // Counts first: a huge one must not reach an allocation in the checks below.
        let tree = serde_json::to_value(self).unwrap_or_else(|e| unreachable!("plain data: {e}"));
        check_counts("", &tree)?;
        if self.flat.num_envs.saturating_mul(self.flat.n_steps) > MAX_BATCH {
            return Err(format!(
                "flat.num_envs {} × flat.n_steps {}: at most {MAX_BATCH} samples an update",
                self.flat.num_envs, self.flat.n_steps
            ));
        }
        at_least_one("total_steps", self.total_steps)?;
        at_least_one("checkpoint_every", self.checkpoint_every)?;
        at_least_one("plot_every", self.plot_every)?;
        self.maze()?;
        if self.env.name == EnvName::Ant {
            return self.validate_ant();
        }
        self.validate_student_from()?;
        // Every section, whichever algorithm runs; HGR's episode-length rules only where
        // HGR's episodes are the run's.
        self.flat_config()?;
        self.snn_config()?;
        self.hrac
            .validate_for::<Maze>()
            .map_err(|e| format!("hrac.{e}"))?;
        match self.algo {
            Algo::Hgr | Algo::Hrac => {
                self.hgr_config()?;
            }
            Algo::Flat | Algo::Snn4hrl => {
                self.hgr
                    .to_config(self.maze()?, self.seed, self.total_steps)
                    .validate()
                    .map_err(|e| format!("hgr.{e}"))?;
            }
        }
        Ok(())
    }

    /// `student_from`'s rules on either environment: HGR only (its variants pretrain their
    /// own student), no pretraining budget, and fine-tuning on.
    fn validate_student_from(&self) -> Result<(), String> {
        let Some(src) = &self.student_from else {
            return Ok(());
        };
        if self.algo != Algo::Hgr {
            return Err(format!(
                "student_from: only for HGR (this run is {} on {})",
                self.algo.name(),
                self.env.name.name()
            ));
        }
        if src.is_empty() {
            return Err("student_from: empty path".into());
        }
        let pre = self
            .hgr
            .pretrain_steps
            .unwrap_or_else(|| HgrConfig::<maze::Config>::default_pretrain_steps(self.total_steps));
        if pre != 0 {
            return Err(format!(
                "hgr.pretrain_steps {pre}: must be 0 with student_from (the student is \
                 already pretrained)"
            ));
        }
        if !self.hgr.finetune {
            return Err("hgr.finetune false: with student_from there is nothing to \
                        train"
                .into());
        }
        Ok(())
    }

    /// Checks an AntGather run: every section the ant reads, for the ant; flat is refused.
    #[cfg(feature = "ant")]
    fn validate_ant(&self) -> Result<(), String> {
        if self.algo == Algo::Flat {
            return Err(format!(
                "algo {}: AntGather is trained with the hierarchical algorithms (hgr and its \
                 variants, hrac, snn4hrl), not flat",
                self.algo.name()
            ));
        }
        self.validate_student_from()?;
        self.ant_config()?;
        self.ant_hrac_config()?;
        self.ant_snn_config()?;
        Ok(())
    }

    /// An AntGather run in a build without the ant: refused, naming the feature.
    #[cfg(not(feature = "ant"))]
    fn validate_ant(&self) -> Result<(), String> {
        Err(NO_ANT.into())
    }

    /// The AntGather HGR trainer's config, validated (messages name keys such as
    /// `hgr.game.t_student`).
    #[cfg(feature = "ant")]
    pub fn ant_config(&self) -> Result<crate::algo::hgr::AntHgrConfig, String> {
        let cfg = self
            .hgr
            .to_config(crate::algo::hgr::GatherConfig, self.seed, self.total_steps);
        cfg.validate().map_err(|e| format!("hgr.{e}"))?;
        Ok(cfg)
    }

    /// The AntGather HRAC trainer's config, validated (the ant's HGR from `[hgr]`, the
    /// region from `[hrac]`).
    #[cfg(feature = "ant")]
    pub fn ant_hrac_config(&self) -> Result<crate::algo::hrac::ant::AntHracConfig, String> {
        let hgr = self.ant_config()?;
        self.hrac
            .validate_for::<crate::algo::hgr::Gather>()
            .map_err(|e| format!("hrac.{e}"))?;
        Ok(crate::algo::hrac::ant::AntHracConfig {
            hgr,
            hrac: self.hrac.clone(),
        })
    }

    /// The AntGather SNN4HRL trainer's config, validated (keys under `snn4hrl.`).
    #[cfg(feature = "ant")]
    pub fn ant_snn_config(&self) -> Result<crate::algo::snn4hrl::ant::AntSnnConfig, String> {
        let cfg = crate::algo::snn4hrl::ant::AntSnnConfig {
            seed: self.seed,
            total_steps: self.total_steps,
            snn: self.snn4hrl.clone(),
        };
        cfg.validate().map_err(|e| format!("snn4hrl.{e}"))?;
        Ok(cfg)
    }

    /// The run directory's default name, from the config and seed:
    /// `{algo}-maze-task{T}-{W}x{H}-seed{S}`, where an HGR run with switches off is named
    /// by its variant ([`crate::algo::variants::Variant::of`]: `hsp`, `hgr-relay-only`, ...), or
    /// `{variant}-ant-seed{S}` on AntGather.
    pub fn run_name(&self) -> String {
        let variant =
            crate::algo::variants::Variant::of(self).map_or(self.algo.name(), |v| v.name());
        if self.env.name == EnvName::Ant {
            return format!("{variant}-ant-seed{}", self.seed);
        }
        format!(
            "{variant}-maze-task{}-{}x{}-seed{}",
            self.env.task, self.env.width, self.env.height, self.seed
        )
    }
}

/// The largest value of each count a config holds, by key name (the last part of its
/// path: `num_envs` bounds `hgr.num_envs`, `flat.num_envs` and `snn4hrl.num_envs`). Far above
/// anything that trains on one machine, and low enough that a typo cannot make a run ask
/// for terabytes or hang in a loop before it fails. A test checks that every integer key of
/// both environments' defaults is here or in [`UNBOUNDED`].
pub const COUNT_BOUNDS: &[(&str, u64)] = &[
    ("total_steps", 1_000_000_000_000),
    ("pretrain_steps", 1_000_000_000_000),
    ("checkpoint_every", 1_000_000),
    ("plot_every", 1_000_000),
    ("eval_every", 1_000_000),
    ("eval_episodes", 1_000_000),
    ("num_envs", 4096),
    ("n_steps", 65_536),
    ("games_per_iteration", 65_536),
    ("episodes_per_iteration", 65_536),
    ("epochs", 1000),
    ("minibatches", 256),
    ("t_teacher", 10_000),
    ("teacher_decisions", 10_000),
    ("rounds", 10_000),
    ("t_monitor", 10_000),
    ("t_student", 10_000),
    ("penalty_after", 1_000_000),
    ("skill_steps", 10_000),
    ("t_manager", 10_000),
    ("decisions", 10_000),
    ("samples", 1_000_000),
    ("k", 1_000_000),
    ("task", 255),
    ("width", 255),
    ("height", 255),
    ("step_limit", 65_535),
];

/// Integer keys any value of which is meaningful: seeds and seed offsets.
pub const UNBOUNDED: &[&str] = &["seed", "eval_seed_offset"];

/// The most samples one flat PPO update may hold (`flat.num_envs × flat.n_steps`).
pub const MAX_BATCH: usize = 1 << 22;

/// Refuses a count above its [`COUNT_BOUNDS`] entry, naming the key and the bound.
fn check_counts(key: &str, v: &serde_json::Value) -> Result<(), String> {
    match v {
        // A section's own values before its subsections: `total_steps` is named before the
        // `hgr.pretrain_steps` derived from it.
        serde_json::Value::Object(m) => {
            let (values, sections): (Vec<_>, Vec<_>) = m.iter().partition(|(_, v)| !v.is_object());
            values.into_iter().chain(sections).try_for_each(|(k, v)| {
                let path = if key.is_empty() {
                    k.clone()
                } else {
                    format!("{key}.{k}")
                };
                check_counts(&path, v)
            })
        }
        serde_json::Value::Number(n) if !n.is_f64() => {
            let name = key.rsplit('.').next().unwrap_or(key);
            let bound = COUNT_BOUNDS.iter().find(|(k, _)| *k == name);
            match (bound, n.as_u64()) {
                (Some(&(_, max)), Some(v)) if v > max => Err(format!("{key} {v}: at most {max}")),
                _ => Ok(()),
            }
        }
        _ => Ok(()),
    }
}

/// The sections of the old config shape and the keys that replaced them.
pub const RETIRED_SECTIONS: &[(&str, &str)] = &[
    ("ant", "[hgr]"),
    ("ant_hrac", "[hrac]"),
    ("ant_snn4hrl", "[snn4hrl]"),
];

/// What an AntGather run says in a build without the `ant` feature.
#[cfg(not(feature = "ant"))]
pub const NO_ANT: &str = "env ant: this trainer was built without the `ant` cargo feature \
    (MuJoCo); rebuild with the default features (after `cargo xtask setup`) to train on \
    AntGather";

/// Lays `given` over `base`: tables merge key by key, anything else replaces.
fn merge(base: &mut serde_json::Value, given: serde_json::Value) {
    match (base, given) {
        (serde_json::Value::Object(b), serde_json::Value::Object(g)) => {
            for (k, v) in g {
                match b.get_mut(&k) {
                    Some(slot) => merge(slot, v),
                    None => {
                        b.insert(k, v);
                    }
                }
            }
        }
        (slot, v) => *slot = v,
    }
}

/// Refuses a float that is not a number (`nan`, `inf`), naming its key: no setting takes
/// one, and JSON (`config.json`) could not record it.
fn non_finite(key: &str, v: &toml::Value) -> Result<(), String> {
    match v {
        toml::Value::Float(f) if !f.is_finite() => {
            Err(format!("{key}: {f} is not a value any setting takes"))
        }
        toml::Value::Table(t) => t.iter().try_for_each(|(k, v)| {
            let path = if key.is_empty() {
                k.clone()
            } else {
                format!("{key}.{k}")
            };
            non_finite(&path, v)
        }),
        toml::Value::Array(a) => a.iter().try_for_each(|v| non_finite(key, v)),
        _ => Ok(()),
    }
}

impl Variant {
    /// Sets the run's algorithm and the switches this variant names; every other value of
    /// `cfg` is left as it is.
    pub fn apply(self, cfg: &mut RunConfig) {
        let (algo, relay, penalty, pretrain, finetune) = match self {
            Variant::Hgr => (Algo::Hgr, true, true, true, true),
            Variant::Hsp => (Algo::Hgr, false, false, true, true),
            Variant::PenaltyOnly => (Algo::Hgr, false, true, true, true),
            Variant::RelayOnly => (Algo::Hgr, true, false, true, true),
            Variant::NoFinetune => (Algo::Hgr, true, true, true, false),
            Variant::NoPretrain => (Algo::Hgr, true, true, false, true),
            Variant::Hrac => (Algo::Hrac, false, false, true, true),
            Variant::Snn4hrl => {
                cfg.algo = Algo::Snn4hrl;
                return;
            }
            Variant::Flat => {
                cfg.algo = Algo::Flat;
                return;
            }
        };
        cfg.algo = algo;
        cfg.hgr.game.relay = relay;
        cfg.hgr.game.auxiliary_penalty = penalty;
        cfg.hgr.pretrain = pretrain;
        cfg.hgr.finetune = finetune;
    }

    /// The variant a config is, if it has a name: the algorithm, and for HGR the one
    /// combination of switches [`Variant::apply`] sets.
    pub fn of(cfg: &RunConfig) -> Option<Variant> {
        match cfg.algo {
            Algo::Flat => Some(Variant::Flat),
            Algo::Snn4hrl => Some(Variant::Snn4hrl),
            Algo::Hrac => Some(Variant::Hrac),
            Algo::Hgr => {
                let (g, h) = (&cfg.hgr.game, &cfg.hgr);
                Variant::ALL.into_iter().find(|v| {
                    let mut probe = cfg.clone();
                    v.apply(&mut probe);
                    probe.algo == Algo::Hgr
                        && probe.hgr.game.relay == g.relay
                        && probe.hgr.game.auxiliary_penalty == g.auxiliary_penalty
                        && probe.hgr.pretrain == h.pretrain
                        && probe.hgr.finetune == h.finetune
                })
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn partial_hgr_ppo_sections_fill_in_the_networks_own_defaults() {
        // A one-key section keeps the network's own other defaults, which differ (the
        // teacher has no entropy bonus), in TOML and in JSON.
        let d = HgrFile::default();
        assert_eq!(d.monitor_ppo.ent_coef, 0.01);
        assert_eq!(d.student_ppo.ent_coef, 0.01);
        assert_eq!(d.teacher_ppo.ent_coef, 0.0);
        for (name, own) in [
            ("monitor_ppo", &d.monitor_ppo),
            ("student_ppo", &d.student_ppo),
            ("teacher_ppo", &d.teacher_ppo),
        ] {
            for json in [false, true] {
                let text = if json {
                    format!(r#"{{"hgr": {{"{name}": {{"lr": 0.002}}}}}}"#)
                } else {
                    format!("[hgr.{name}]\nlr = 0.002\n")
                };
                let c = RunConfig::parse(&text, json).unwrap();
                let got = match name {
                    "monitor_ppo" => &c.hgr.monitor_ppo,
                    "student_ppo" => &c.hgr.student_ppo,
                    _ => &c.hgr.teacher_ppo,
                };
                let want = PpoFile {
                    lr: 0.002,
                    ..own.clone()
                };
                assert_eq!(*got, want, "{name}, json {json}");
            }
        }
        let c = RunConfig::parse("[hgr.teacher_ppo]\nent_coef = 0.02\n", false).unwrap();
        assert_eq!(c.hgr.teacher_ppo.ent_coef, 0.02);
        // The temperature is not a key of a PPO section (the student's fine-tuning sets
        // it); a section read from a file keeps the plain softmax.
        assert_eq!(c.hgr.teacher_ppo.temperature, 1.0);
        assert_eq!(c.hgr.monitor_ppo.temperature, 1.0);
        let e = RunConfig::parse("[hgr.student_ppo]\ntemperature = 0.5\n", false).unwrap_err();
        assert!(e.contains("temperature"), "{e}");
        let e = RunConfig::parse("[hgr.teacher_ppo]\nlearning_rate = 1\n", false).unwrap_err();
        assert!(e.contains("learning_rate"), "{e}");
        let e = RunConfig::parse("[hgr.teacher_ppo]\nlr = \"fast\"\n", false).unwrap_err();
        assert!(e.contains("fast") || e.contains("f32"), "{e}");
        assert_eq!(d.game, GameFile::default());
    }

    #[test]
    fn default_config_round_trips_through_json_and_validates() {
        let cfg = RunConfig::default();
        assert_eq!(cfg.algo, Algo::Hgr);
        cfg.validate().unwrap();
        assert_eq!(RunConfig::parse(&cfg.to_json(), true).unwrap(), cfg);
        let hgr = cfg.hgr_config().unwrap();
        assert_eq!(hgr.total_steps, cfg.total_steps);
        assert_eq!(hgr.pretrain_steps, cfg.total_steps / 5 * 2);
        assert_eq!(
            HgrFile::from(&hgr).to_config(hgr.env, hgr.seed, hgr.total_steps),
            hgr
        );
    }
}

#[cfg(test)]
mod shape_tests {
    use super::*;

    #[test]
    fn a_file_is_read_over_its_environments_defaults() {
        let ant = RunConfig::defaults_for(EnvName::Ant);
        assert_eq!(ant.hgr, HgrFile::ant());
        assert_eq!((ant.hgr.t_teacher, ant.hgr.teacher_decisions), (50, 20));
        assert_eq!((ant.hrac.k, ant.snn4hrl.t_manager), (50, 50));
        assert_eq!(RunConfig::defaults_for(EnvName::Maze), RunConfig::default());
        // One key set, in the file's own environment or in the one given.
        let text = "[env]\nname = \"ant\"\n[hgr]\nnum_envs = 2\n[hgr.teacher_ppo]\nlr = 0.5\n";
        for (cfg, env) in [
            (RunConfig::parse(text, false).unwrap(), EnvName::Ant),
            (
                RunConfig::parse_for(text, false, Some(EnvName::Maze)).unwrap(),
                EnvName::Maze,
            ),
        ] {
            let mut want = RunConfig::defaults_for(env);
            want.hgr.num_envs = 2;
            want.hgr.teacher_ppo.lr = 0.5;
            assert_eq!(cfg, want, "{env:?}");
        }
        // What config.json records reads back to the same config, on either environment.
        for env in [EnvName::Maze, EnvName::Ant] {
            let mut c = RunConfig::defaults_for(env);
            c.hgr.pretrain_steps = Some(7);
            c.seed = 9;
            assert_eq!(RunConfig::parse(&c.to_json(), true).unwrap(), c);
        }
    }

    #[test]
    fn the_old_sections_and_non_numbers_are_refused_by_name() {
        for (old, new) in RETIRED_SECTIONS {
            for json in [false, true] {
                let text = if json {
                    format!("{{\"{old}\": {{}}}}")
                } else {
                    format!("[{old}]\n")
                };
                let e = RunConfig::parse(&text, json).unwrap_err();
                assert!(e.contains(&format!("[{old}]")) && e.contains(new), "{e}");
            }
        }
        let e = RunConfig::parse("[hgr.game]\npenalty = -inf\n", false).unwrap_err();
        assert!(e.contains("hgr.game.penalty") && e.contains("-inf"), "{e}");
        let e = RunConfig::parse("[hrac]\nradius = nan\n", false).unwrap_err();
        assert!(e.contains("hrac.radius") && e.contains("NaN"), "{e}");
        // Unknown keys are still named with their place in the file.
        let e = RunConfig::parse("[hgr]\n\nnum_env = 3\n", false).unwrap_err();
        assert!(e.contains("num_env") && e.contains("line 3"), "{e}");
    }

    /// Every integer key of both environments' defaults, with its path.
    fn integer_keys(key: &str, v: &serde_json::Value, out: &mut Vec<String>) {
        match v {
            serde_json::Value::Object(m) => {
                for (k, v) in m {
                    let path = if key.is_empty() {
                        k.clone()
                    } else {
                        format!("{key}.{k}")
                    };
                    integer_keys(&path, v, out);
                }
            }
            serde_json::Value::Number(n) if !n.is_f64() => out.push(key.to_string()),
            _ => {}
        }
    }

    #[test]
    fn every_count_has_a_bound_and_a_count_above_it_is_refused_by_key() {
        for env in [EnvName::Maze, EnvName::Ant] {
            let mut cfg = RunConfig::defaults_for(env);
            cfg.hgr.pretrain_steps = Some(1);
            let mut keys = Vec::new();
            integer_keys("", &serde_json::to_value(&cfg).unwrap(), &mut keys);
            assert!(keys.len() > 20, "{keys:?}");
            for key in keys {
                let name = key.rsplit('.').next().unwrap();
                if UNBOUNDED.contains(&name) {
                    continue;
                }
                let &(_, max) = COUNT_BOUNDS
                    .iter()
                    .find(|(k, _)| *k == name)
                    .unwrap_or_else(|| panic!("{key}: an integer key without a bound"));
                // One above the bound, set through the file form, is refused by its key.
                let mut tree = serde_json::to_value(&cfg).unwrap();
                let mut slot = &mut tree;
                for part in key.split('.') {
                    slot = slot.get_mut(part).unwrap();
                }
                *slot = serde_json::Value::from(max.saturating_add(1));
                // A key whose type cannot hold max + 1 (task: u8) is refused by its type.
                let Ok(over) = serde_json::from_value::<RunConfig>(tree) else {
                    continue;
                };
                let e = over.validate().unwrap_err();
                assert!(
                    e.starts_with(&format!("{key} {}: at most {max}", max + 1)),
                    "{key}: {e}"
                );
            }
        }
    }

    #[test]
    fn the_probes_huge_counts_are_refused_naming_key_and_bound() {
        for (text, want) in [
            (
                "[hgr]\nnum_envs = 100000000\n",
                "hgr.num_envs 100000000: at most 4096",
            ),
            (
                "[flat]\nnum_envs = 100000000\n",
                "flat.num_envs 100000000: at most 4096",
            ),
            (
                "[hgr.student_ppo]\nminibatches = 5000\n",
                "hgr.student_ppo.minibatches 5000: at most 256",
            ),
            (
                "[flat]\nnum_envs = 4096\nn_steps = 4096\n",
                "flat.num_envs 4096 × flat.n_steps 4096: at most 4194304",
            ),
        ] {
            let e = RunConfig::parse(text, false)
                .unwrap()
                .validate()
                .unwrap_err();
            assert!(e.contains(want), "{text}: {e}");
        }
        let e = RunConfig::parse(r#"{"hgr": {"num_envs": 18446744073709551615}}"#, true)
            .unwrap()
            .validate()
            .unwrap_err();
        assert!(
            e.contains("hgr.num_envs 18446744073709551615: at most 4096"),
            "{e}"
        );
    }

    #[test]
    fn every_sections_non_numbers_are_refused_by_key_whatever_the_algorithm() {
        for (text, key) in [
            ("[hrac]\nquantile = nan\n", "hrac.quantile"),
            ("[snn4hrl]\nproxy = nan\n", "snn4hrl.proxy"),
            ("[hrac]\nradius = nan\n", "hrac.radius"),
            ("[hgr.student_ppo]\nlr = nan\n", "hgr.student_ppo.lr"),
            (
                "algo = \"flat\"\n[hgr.game]\npenalty = inf\n",
                "hgr.game.penalty",
            ),
            ("[flat.ppo]\nclip = -inf\n", "flat.ppo.clip"),
        ] {
            let e = RunConfig::parse(text, false).unwrap_err();
            assert!(e.starts_with(&format!("{key}: ")), "{text}: {e}");
        }
    }

    #[test]
    fn the_example_in_docs_config_md_reads_and_validates() {
        let doc = include_str!("../../docs/config.md");
        let start = doc
            .find("```toml\n")
            .expect("docs/config.md has a TOML example")
            + 8;
        let text = &doc[start..start + doc[start..].find("```").expect("closed")];
        let cfg = RunConfig::parse(text, false).unwrap();
        cfg.validate().unwrap();
        let mut want = RunConfig::default();
        want.hgr.num_envs = 256;
        want.hgr.game.t_student = 10;
        want.hgr.student_finetune.ent_coef = 0.001;
        assert_eq!(cfg, want);
    }
}

#[cfg(test)]
mod variant_tests {
    use super::*;

    /// The switches of a config: (relay, penalty, pretrain, finetune).
    fn switches(c: &RunConfig) -> (bool, bool, bool, bool) {
        (
            c.hgr.game.relay,
            c.hgr.game.auxiliary_penalty,
            c.hgr.pretrain,
            c.hgr.finetune,
        )
    }

    #[test]
    fn each_variant_changes_exactly_the_switches_it_names() {
        let base = RunConfig::default();
        let hgr = switches(&base);
        assert_eq!(hgr, (true, true, true, true));
        let expect = [
            (Variant::Hgr, (true, true, true, true)),
            (Variant::Hsp, (false, false, true, true)),
            (Variant::PenaltyOnly, (false, true, true, true)),
            (Variant::RelayOnly, (true, false, true, true)),
            (Variant::NoFinetune, (true, true, true, false)),
            (Variant::NoPretrain, (true, true, false, true)),
        ];
        for (v, want) in expect {
            let mut c = base.clone();
            v.apply(&mut c);
            assert_eq!(switches(&c), want, "{}", v.name());
            // Nothing else moved: putting the switches back gives the default config.
            let mut back = c.clone();
            Variant::Hgr.apply(&mut back);
            assert_eq!(back, base, "{}", v.name());
            assert_eq!(Variant::of(&c), Some(v));
            assert_eq!(Variant::from_name(v.name()), Some(v));
            c.validate().unwrap();
        }
    }

    #[test]
    fn run_names_follow_the_variant() {
        let mut c = RunConfig::default();
        Variant::Hsp.apply(&mut c);
        assert_eq!(c.run_name(), "hsp-maze-task3-9x9-seed1");
        Variant::Hrac.apply(&mut c);
        assert_eq!(c.run_name(), "hrac-maze-task3-9x9-seed1");
        // A combination without a name keeps the algorithm's.
        let mut odd = RunConfig::default();
        odd.hgr.game.relay = false;
        odd.hgr.finetune = false;
        assert_eq!(Variant::of(&odd), None);
        assert_eq!(odd.run_name(), "hgr-maze-task3-9x9-seed1");
    }
}
