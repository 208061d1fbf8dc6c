//! The run configuration as files hold it: what `trainer train --config FILE` reads, what a
//! run directory's `config.json` records, and what checkpoints carry to check that they
//! belong to the run that loads them.
//!
//! These are serde forms of the typed configs ([`FlatConfig`], [`PpoConfig`],
//! [`maze::Config`]), kept apart from them so the algorithms' structs stay plain (the
//! house rule: serialization lives on dedicated types). Every struct takes
//! `#[serde(default)]`, so a file sets only what it changes, and
//! `#[serde(deny_unknown_fields)]`, so a misspelt key is an error rather than a silent
//! default. Conversions destructure exhaustively: a field added to a typed config fails to
//! compile here until its file form is added too.
//!
//! Extension point: an algorithm with settings of its own gets a section of its own next
//! to [`RunConfig::flat`] (e.g. `hgr: HgrFile`) and an arm in [`RunConfig::validate`].
use hgr_core::maze;
use serde::{Deserialize, Serialize};

use crate::flat::FlatConfig;
use crate::ppo::PpoConfig;

/// Which trainer a run uses.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Algo {
    /// HGR: monitor–student pretraining, then teacher fine-tuning.
    Hgr,
    /// Flat PPO on the task (the no-hierarchy reference).
    Flat,
}

impl Algo {
    /// The name used in files, checkpoints and run-directory names.
    pub fn name(self) -> &'static str {
        match self {
            Algo::Hgr => "hgr",
            Algo::Flat => "flat",
        }
    }
}

/// The environment kind.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum EnvName {
    /// MazeBase Key-Door (Tasks 1–3).
    Maze,
}

/// The environment section (`[env]`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct EnvFile {
    /// Environment kind (only `maze`).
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

/// PPO and RMSProp settings (`[flat.ppo]`), field for field [`PpoConfig`].
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
#[allow(missing_docs)]
pub struct PpoFile {
    pub gamma: f32,
    pub gae_lambda: f32,
    pub clip: f32,
    pub vf_coef: f32,
    pub ent_coef: f32,
    pub max_grad_norm: f32,
    pub epochs: usize,
    pub minibatches: usize,
    pub norm_adv: bool,
    pub lr: f32,
    pub rms_alpha: f32,
    pub rms_eps: f32,
}

impl Default for PpoFile {
    fn default() -> Self {
        PpoFile::from(&PpoConfig::default())
    }
}

impl From<&PpoConfig> for PpoFile {
    fn from(c: &PpoConfig) -> Self {
        let PpoConfig {
            gamma,
            gae_lambda,
            clip,
            vf_coef,
            ent_coef,
            max_grad_norm,
            epochs,
            minibatches,
            norm_adv,
            lr,
            rms_alpha,
            rms_eps,
        } = *c;
        PpoFile {
            gamma,
            gae_lambda,
            clip,
            vf_coef,
            ent_coef,
            max_grad_norm,
            epochs,
            minibatches,
            norm_adv,
            lr,
            rms_alpha,
            rms_eps,
        }
    }
}

impl From<&PpoFile> for PpoConfig {
    fn from(c: &PpoFile) -> Self {
        let PpoFile {
            gamma,
            gae_lambda,
            clip,
            vf_coef,
            ent_coef,
            max_grad_norm,
            epochs,
            minibatches,
            norm_adv,
            lr,
            rms_alpha,
            rms_eps,
        } = *c;
        PpoConfig {
            gamma,
            gae_lambda,
            clip,
            vf_coef,
            ent_coef,
            max_grad_norm,
            epochs,
            minibatches,
            norm_adv,
            lr,
            rms_alpha,
            rms_eps,
        }
    }
}

/// Flat PPO settings (`[flat]`): [`FlatConfig`] without the maze and the seed, which are
/// the run's ([`RunConfig::env`], [`RunConfig::seed`]).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct FlatFile {
    /// Parallel environments.
    pub num_envs: usize,
    /// Steps per environment per rollout.
    pub n_steps: usize,
    /// PPO and optimiser settings.
    pub ppo: PpoFile,
}

impl Default for FlatFile {
    fn default() -> Self {
        // The maze and seed are placeholders: only the flat fields are taken.
        let defaults = FlatConfig::new(
            maze::Config::new(9, 9, 3).unwrap_or_else(|_| unreachable!("9x9 task 3 is valid")),
            0,
        );
        FlatFile::from(&defaults)
    }
}

impl From<&FlatConfig> for FlatFile {
    fn from(c: &FlatConfig) -> Self {
        let FlatConfig {
            maze: _,
            num_envs,
            n_steps,
            seed: _,
            ref ppo,
        } = *c;
        FlatFile {
            num_envs,
            n_steps,
            ppo: PpoFile::from(ppo),
        }
    }
}

impl FlatFile {
    /// The typed config for a maze and seed (not yet validated).
    pub fn to_config(&self, maze: maze::Config, seed: u64) -> FlatConfig {
        FlatConfig {
            maze,
            num_envs: self.num_envs,
            n_steps: self.n_steps,
            seed,
            ppo: PpoConfig::from(&self.ppo),
        }
    }
}

/// Everything a run is made of: the file a run directory keeps as `config.json`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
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
    /// Flat PPO settings (used when `algo = "flat"`).
    pub flat: FlatFile,
}

impl Default for RunConfig {
    fn default() -> Self {
        RunConfig {
            algo: Algo::Flat,
            seed: 1,
            total_steps: 2_000_000,
            checkpoint_every: 10,
            plot_every: 10,
            env: EnvFile::default(),
            flat: FlatFile::default(),
        }
    }
}

impl RunConfig {
    /// Reads a config file: JSON if its name ends in `.json`, else TOML. Unknown keys and
    /// values of the wrong type are errors naming them; values are checked by
    /// [`RunConfig::validate`], not here.
    pub fn parse(text: &str, json: bool) -> Result<RunConfig, String> {
        if json {
            serde_json::from_str(text).map_err(|e| e.to_string())
        } else {
            toml::from_str(text).map_err(|e| e.to_string())
        }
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

    /// Checks every value, naming the first bad one by its key.
    pub fn validate(&self) -> Result<(), String> {
        let at_least_one = |key: &str, v: u64| {
            if v == 0 {
                Err(format!("{key} must be at least 1"))
            } else {
                Ok(())
            }
        };
        at_least_one("total_steps", self.total_steps)?;
        at_least_one("checkpoint_every", self.checkpoint_every)?;
        at_least_one("plot_every", self.plot_every)?;
        self.maze()?;
        match self.algo {
            Algo::Flat => self.flat_config().map(|_| ()),
            Algo::Hgr => Err("algo hgr is not wired into the trainer CLI yet; use flat".into()),
        }
    }

    /// The run directory's default name, from the config and seed:
    /// `{algo}-maze-task{T}-{W}x{H}-seed{S}`.
    pub fn run_name(&self) -> String {
        format!(
            "{}-maze-task{}-{}x{}-seed{}",
            self.algo.name(),
            self.env.task,
            self.env.width,
            self.env.height,
            self.seed
        )
    }
}
