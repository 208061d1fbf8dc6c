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
//! Each algorithm with settings of its own has a section ([`RunConfig::hgr`],
//! [`RunConfig::flat`]); [`RunConfig::validate`] checks both, whichever the run uses, so a
//! bad value is refused wherever it is written.
use hgr_core::maze;
use serde::{Deserialize, Serialize};

use crate::algo::flat::FlatConfig;
use crate::algo::game::GameConfig;
use crate::algo::hgr::ant::{AntHgrConfig, AntHgrSettings};
use crate::algo::hgr::{Gather, HgrConfig, Maze};
use crate::algo::variants::Variant;
use crate::engine::ppo::PpoConfig;

/// Which trainer a run uses.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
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
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum EnvName {
    /// MazeBase Key-Door (Tasks 1–3).
    Maze,
    /// AntGather on MuJoCo (HGR and its variants, HRAC, SNN4HRL; their settings are the
    /// `[ant]`, `[ant_hrac]` and `[ant_snn4hrl]` sections).
    Ant,
}

/// The environment section (`[env]`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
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
    /// HGR settings (used when `algo = "hgr"`).
    pub hgr: HgrFile,
    /// Flat PPO settings (used when `algo = "flat"`).
    pub flat: FlatFile,
    /// HRAC's region (used when `algo = "hrac"`, with `[hgr]`).
    pub hrac: crate::algo::hrac::HracSettings,
    /// SNN4HRL settings (used when `algo = "snn4hrl"`).
    pub snn4hrl: crate::algo::snn4hrl::SnnSettings,
    /// HGR on AntGather (used when `env.name = "ant"`, by HGR, its variants and HRAC).
    pub ant: AntHgrSettings,
    /// HRAC's region on AntGather (used when `algo = "hrac"` and `env.name = "ant"`, with
    /// `[ant]`; missing keys take the ant's defaults).
    #[serde(deserialize_with = "crate::algo::hrac::HracSettings::deserialize_for::<Gather, _>")]
    pub ant_hrac: crate::algo::hrac::HracSettings,
    /// SNN4HRL on AntGather (used when `algo = "snn4hrl"` and `env.name = "ant"`).
    pub ant_snn4hrl: crate::algo::snn4hrl::ant::AntSnnSettings,
    /// HGR on MazeBase: start from the student and φ of another HGR run (the run folder's
    /// `checkpoint.bin`) instead of pretraining one; `hgr.pretrain_steps` must be 0. The
    /// source's map size and encoder must match this run's; its task may differ. Read once
    /// when the run starts (a resumed run has the student in its own checkpoint).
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
            hrac: Default::default(),
            snn4hrl: Default::default(),
            ant: AntHgrSettings::default(),
            ant_hrac: crate::algo::hrac::HracSettings::ant(),
            ant_snn4hrl: Default::default(),
            student_from: None,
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

    /// Checks every value, naming the first bad one by its key. Both algorithms' sections
    /// are checked whichever the run uses, so no bad value sits unnoticed in `config.json`;
    /// the other algorithm's episode-length rules apply only to the algorithm in use.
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
        // The AntGather sections are checked whichever environment the run uses.
        AntHgrConfig::from_section(self.ant.clone(), self.seed, self.total_steps)
            .validate()
            .map_err(|e| format!("ant.{e}"))?;
        self.ant_hrac
            .validate_for::<Gather>()
            .map_err(|e| format!("ant_hrac.{e}"))?;
        self.ant_snn_config()?;
        if self.env.name == EnvName::Ant {
            match self.algo {
                Algo::Hgr => {
                    self.ant_config()?;
                }
                Algo::Hrac => {
                    self.ant_hrac_config()?;
                }
                Algo::Snn4hrl => {}
                Algo::Flat => {
                    return Err(format!(
                        "algo {}: AntGather is trained with the hierarchical algorithms \
                         (hgr and its variants, hrac, snn4hrl), not flat",
                        self.algo.name()
                    ));
                }
            }
        }
        if let Some(src) = &self.student_from {
            if self.algo != Algo::Hgr || self.env.name != EnvName::Maze {
                return Err(format!(
                    "student_from: only for HGR on MazeBase (this run is {} on {:?})",
                    self.algo.name(),
                    self.env.name
                ));
            }
            if src.is_empty() {
                return Err("student_from: empty path".into());
            }
            let pre = self.hgr_config()?.pretrain_steps;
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
        }
        match self.algo {
            Algo::Hrac => {
                self.hrac_config()?;
            }
            Algo::Snn4hrl => {
                self.snn_config()?;
            }
            Algo::Hgr => {
                self.hgr_config()?;
                self.flat_config()?;
            }
            Algo::Flat => {
                self.flat_config()?;
                // Only the section's own values: its episode length is not the flat run's.
                self.hgr
                    .to_config(self.maze()?, self.seed, self.total_steps)
                    .validate()
                    .map_err(|e| format!("hgr.{e}"))?;
            }
        }
        Ok(())
    }

    /// The AntGather HGR trainer's config, validated (messages name keys such as
    /// `ant.game.t_student`).
    pub fn ant_config(&self) -> Result<AntHgrConfig, String> {
        let cfg = AntHgrConfig::from_section(self.ant.clone(), self.seed, self.total_steps);
        cfg.validate().map_err(|e| format!("ant.{e}"))?;
        Ok(cfg)
    }

    /// The AntGather HRAC trainer's config, validated (the ant's HGR from `[ant]`, the
    /// region from `[ant_hrac]`).
    pub fn ant_hrac_config(&self) -> Result<crate::algo::hrac::ant::AntHracConfig, String> {
        let hgr = self.ant_config()?;
        self.ant_hrac
            .validate_for::<Gather>()
            .map_err(|e| format!("ant_hrac.{e}"))?;
        Ok(crate::algo::hrac::ant::AntHracConfig {
            hgr,
            hrac: self.ant_hrac.clone(),
        })
    }

    /// The AntGather SNN4HRL trainer's config, validated (keys under `ant_snn4hrl.`).
    pub fn ant_snn_config(&self) -> Result<crate::algo::snn4hrl::ant::AntSnnConfig, String> {
        let cfg = crate::algo::snn4hrl::ant::AntSnnConfig {
            seed: self.seed,
            total_steps: self.total_steps,
            snn: self.ant_snn4hrl.clone(),
        };
        cfg.validate().map_err(|e| format!("ant_snn4hrl.{e}"))?;
        Ok(cfg)
    }

    /// The run directory's default name, from the config and seed:
    /// `{algo}-maze-task{T}-{W}x{H}-seed{S}`, where an HGR run with switches off is named
    /// by its variant ([`crate::algo::variants::Variant::of`]: `hsp`, `hgr-relay-only`, ...), or
    /// `{variant}-ant-seed{S}` on AntGather (the variant of the `[ant]` section's switches).
    pub fn run_name(&self) -> String {
        if self.env.name == EnvName::Ant {
            let mut probe = self.clone();
            probe.hgr.game.relay = self.ant.game.relay;
            probe.hgr.game.auxiliary_penalty = self.ant.game.auxiliary_penalty;
            probe.hgr.pretrain = self.ant.pretrain;
            probe.hgr.finetune = self.ant.finetune;
            let name =
                crate::algo::variants::Variant::of(&probe).map_or(self.algo.name(), |v| v.name());
            return format!("{name}-ant-seed{}", self.seed);
        }
        format!(
            "{}-maze-task{}-{}x{}-seed{}",
            crate::algo::variants::Variant::of(self).map_or(self.algo.name(), |v| v.name()),
            self.env.task,
            self.env.width,
            self.env.height,
            self.seed
        )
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
