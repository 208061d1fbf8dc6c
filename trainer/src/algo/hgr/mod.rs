//! HGR: pretraining by the monitor–student game (Algorithm 1, [`crate::algo::game`]) and
//! fine-tuning with the teacher (Algorithm 2), with the paper's switches — one
//! implementation, [`HgrTrainer<E>`], generic over the environment ([`HgrEnv`]:
//! [`maze::Maze`] for MazeBase, [`ant::Gather`] for AntGather).
//!
//! - **Pretraining**: every environment plays whole games each iteration; the monitor is
//!   trained with PPO on its decisions (entropy β = 0.01, its return crossing rounds with the
//!   round discount), the student and φ jointly on the student's decisions plus the
//!   imitation samples (α1 = 0.03) of the monitor's moves toward the same target.
//! - **Fine-tuning**: every environment plays whole task episodes; the teacher proposes a
//!   code every T_Tea steps (a Gaussian sample mapped by `clip(0.3·a, −1, 1)·5`), the student
//!   acts on it; the teacher learns from the summed external reward of its macro-steps and
//!   the student from the external reward of its steps ([`StudentFinetune`] says how).
//! - **Switches**: relay and penalty (in [`GameConfig`]; both off is HSP), `pretrain = false`
//!   (teacher and student from scratch), `finetune = false` (the pretrained student driven by
//!   random codes: nothing is trained after pretraining).
//! - **Evaluation** ([`HgrEnv::evaluate`]): the deployed agent (teacher + student + φ) is
//!   exported as a weight blob, loaded into `hgr-runtime` and run as deployed on seeds
//!   never used in training (MazeBase: `eval/success_rate`, with the plain argmax
//!   `eval/greedy_success_rate`, and the oracle's figures; AntGather:
//!   `eval/episode_reward`). With `deploy_best`, `agent.blob` is the best evaluation's.
//!
//! What an environment supplies ([`HgrEnv`]): its networks and their initialisation, its
//! slots (one environment each, with its streams), one iteration's games (through the one
//! game loop, [`crate::algo::game::play_game`]) and task episodes as training samples, its
//! evaluation, and its defaults. Everything else — GAE, the PPO updates, the stage switch,
//! the best agent, checkpoints — is here, once.
//!
//! Whole games and whole episodes per iteration mean that between iterations no episode is
//! in flight: the run's state is the networks, optimisers, PRNG streams and counters.
#[cfg(feature = "ant")]
pub mod ant;
pub mod maze;
pub mod settings;

use crate::engine::wire::Wire;
use std::time::Instant;

use hgr_core::maze as core_maze;
use hgr_core::nn::Linear;
use hgr_core::policy::EncoderForm;
use hgr_core::rng::Pcg32;
use rayon::prelude::*;
use serde::Serialize;
use serde::de::DeserializeOwned;

use crate::algo::game::GameConfig;
use crate::engine::grad::{Tensors, load_tensors, tensors_of};
use crate::engine::loss::{LossCoefs, Target};
use crate::engine::optim::RmsProp;
use crate::engine::ppo::{self, PpoConfig, PpoModel, TrainError, UpdateStats};
use crate::run::metrics::Row;

#[cfg(feature = "ant")]
pub use self::ant::{AntHgrConfig, AntHgrTrainer, Gather, GatherConfig};
pub use self::maze::Maze;

/// An HGR run on MazeBase (the name to call constructors through: `MazeHgr::new(cfg)`).
pub type MazeHgr = HgrTrainer<Maze>;
pub use hgr_core::maze::TRAINING_SEED_BIT;

/// Width of the codes (the paper's K = 8) on every environment.
pub const CODE: usize = 8;

/// The function inside a [`CodeMap`].
pub type CodeFn = dyn Fn(&[f32; CODE], &[f32; CODE]) -> [f32; CODE] + Send + Sync;

/// A map applied to every code the teacher proposes in fine-tuning, before the student acts
/// on it: `map(proposed, φ(s_t))`. HRAC ([`crate::algo::hrac`]) projects the proposal onto the
/// k-step adjacent region of the current state with it. The teacher still learns from its
/// raw action: the map is part of its environment. The second field lists the tallies the
/// map adds to (HRAC's projection counts): a run split over MPI ranks sums each rollout's
/// additions over the ranks, so they count what one process's would.
#[derive(Clone)]
pub struct CodeMap(
    pub std::sync::Arc<CodeFn>,
    pub Vec<std::sync::Arc<std::sync::atomic::AtomicU64>>,
);

impl std::fmt::Debug for CodeMap {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str("CodeMap(..)")
    }
}

/// The code `z` the student acts on after a decision that proposed `code`: with `relative`
/// it is `φ(s_d) + code` (`hgr.relative_codes`, as the runtime deploys it), then it goes
/// through `map` if one is given. `phi` computes φ of the decision's state, and runs only
/// when one of the two needs it.
#[inline(always)]
pub(crate) fn place_code<E>(
    code: [f32; CODE],
    relative: bool,
    map: Option<&CodeMap>,
    phi: impl FnOnce() -> Result<[f32; CODE], E>,
) -> Result<[f32; CODE], E> {
    if !relative && map.is_none() {
        return Ok(code);
    }
    let now = phi()?;
    let z = if relative {
        core::array::from_fn(|k| code[k] + now[k])
    } else {
        code
    };
    Ok(map.map_or(z, |m| (m.0)(&z, &now)))
}

/// How fine-tuning trains the student on the task's reward, `[hgr.student_finetune]`; its
/// other PPO and RMSProp settings are `student_ppo`'s. The paper leaves these open ("an
/// external reward is used to fine-tune teacher's policy and train student"); what each
/// value did on Task 3 9×9 is in docs/experiments.md, "Fine-tuning settings".
#[derive(
    Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize, schemars::JsonSchema,
)]
#[serde(default, deny_unknown_fields)]
pub struct StudentFinetune {
    /// Entropy bonus of the student's fine-tuning updates (MazeBase 0.001, a tenth of
    /// pretraining's; AntGather 0.01, as in pretraining; the paper gives one only to the
    /// monitor, β).
    pub ent_coef: f32,
    /// Normalise the student's advantages per minibatch (MazeBase off, AntGather on).
    pub norm_adv: bool,
    /// Discount γ of the student's task return in fine-tuning (default 0.99, as in
    /// pretraining).
    pub gamma: f32,
    /// Softmax temperature τ of the student at the start of fine-tuning (default 1): the
    /// student samples from, and PPO trains, `softmax(logits / τ)`; pretraining and the
    /// greedy deployed student are unaffected.
    pub temperature: f32,
    /// τ at the end of fine-tuning (default 1), linear in the fine-tuning steps from
    /// `temperature`.
    pub temperature_end: f32,
    /// Start fine-tuning with the student's value head at zero (default off; pretraining
    /// trained it on the game's return, not the task's).
    pub fresh_value: bool,
    /// Restart the student's RMSProp when fine-tuning begins (MazeBase on, AntGather off; see
    /// [`HgrTrainer::load_student`]). Off only works on a run's own pretraining:
    /// `--student-from` takes weights, not the optimiser.
    pub restart_optimizer: bool,
    /// GAE λ of the student's advantages in fine-tuning (default 0.95, as in pretraining).
    pub gae_lambda: f32,
    /// The student's learning rate in fine-tuning, as a multiple of `student_ppo.lr`
    /// (default 1).
    pub lr_scale: f32,
    /// PPO passes over each fine-tuning batch of the student (default 0:
    /// `student_ppo.epochs`).
    pub epochs: usize,
}

impl Default for StudentFinetune {
    fn default() -> Self {
        StudentFinetune {
            ent_coef: 0.001,
            norm_adv: false,
            gamma: 0.99,
            temperature: 1.0,
            temperature_end: 1.0,
            fresh_value: false,
            restart_optimizer: true,
            gae_lambda: 0.95,
            lr_scale: 1.0,
            epochs: 0,
        }
    }
}

impl StudentFinetune {
    /// The student's PPO settings in fine-tuning: `base` with these overrides.
    pub fn ppo(&self, base: &PpoConfig) -> PpoConfig {
        PpoConfig {
            ent_coef: self.ent_coef,
            norm_adv: self.norm_adv,
            gamma: self.gamma,
            gae_lambda: self.gae_lambda,
            temperature: self.temperature,
            lr: base.lr * self.lr_scale,
            epochs: if self.epochs == 0 {
                base.epochs
            } else {
                self.epochs
            },
            ..base.clone()
        }
    }

    /// The temperature after `progress` (0 to 1) of fine-tuning.
    pub fn temperature_at(&self, progress: f64) -> f32 {
        let p = progress.clamp(0.0, 1.0) as f32;
        self.temperature + (self.temperature_end - self.temperature) * p
    }
}

/// What the teacher's code means, `hgr.teacher_goals`.
#[derive(
    Debug,
    Clone,
    Copy,
    Default,
    PartialEq,
    Eq,
    serde::Serialize,
    serde::Deserialize,
    schemars::JsonSchema,
)]
#[serde(rename_all = "snake_case")]
pub enum TeacherGoals {
    /// The code is the target's code itself, `g_t = π_T(s_t)` (eq. 11).
    #[default]
    Codes,
    /// The code's first two values are an x-y subgoal in the torso's frame, at most 0.5 m
    /// forward or back and left or right; φ encodes the observation with the torso moved
    /// there (`hgr_core::subgoal::xy_subgoal`; AntGather only, not the paper's). The
    /// teacher's PPO counts only those two values (log-probability, entropy, gradients).
    Xy,
}

/// What the teacher sees, `hgr.teacher_inputs`.
#[derive(
    Debug,
    Clone,
    Copy,
    Default,
    PartialEq,
    Eq,
    serde::Serialize,
    serde::Deserialize,
    schemars::JsonSchema,
)]
#[serde(rename_all = "snake_case")]
pub enum TeacherInputs {
    /// The whole task observation (the paper's).
    #[default]
    All,
    /// AntGather only, not the paper's: the observation without the ant's joint velocities
    /// and contact forces (zeroed, and their first-layer weights held at 0, so that the
    /// deployed teacher on the whole observation computes the same bits).
    PoseAndSensors,
}

/// The teacher's imitation of scripted subgoals in fine-tuning, `[hgr.teacher_imitation]`
/// (AntGather only; not in the paper, off by default). At each teacher decision the
/// scripted subgoal of `trainer diagnose` (toward the nearest apple clear of bombs, at most
/// `reach` away) gives a code, and the teacher's update adds `coef · (−log π_T(a*))` for
/// the raw action `a*` of that code, beside its PPO terms, as the student's α1 imitates the
/// monitor. The subgoal sees the objects' true positions; the teacher sees its sensors.
#[derive(
    Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize, schemars::JsonSchema,
)]
#[serde(default, deny_unknown_fields)]
pub struct TeacherImitation {
    /// Weight of the imitation term (default 0: off, the paper's teacher).
    pub coef: f32,
    /// Most distance of a scripted subgoal from the torso (m, default 0.5: about the
    /// monitor's reach after T_M moves).
    pub reach: f32,
    /// Fine-tuning steps over which the term applies, from the start of fine-tuning
    /// (absent: all of it); after them the teacher trains on PPO alone.
    pub steps: Option<u64>,
}

impl Default for TeacherImitation {
    fn default() -> Self {
        TeacherImitation {
            coef: 0.0,
            reach: 0.5,
            steps: None,
        }
    }
}

impl TeacherImitation {
    /// Whether the term applies after `done` steps of fine-tuning.
    pub fn applies_at(&self, done: u64) -> bool {
        self.coef > 0.0 && self.steps.is_none_or(|n| done < n)
    }

    /// Checks the values, naming the first bad one (without the section's prefix).
    pub fn validate(&self) -> Result<(), String> {
        if !(self.coef >= 0.0 && self.coef.is_finite()) {
            return Err(format!(
                "coef must be finite and at least 0, got {}",
                self.coef
            ));
        }
        if !(self.reach > 0.0 && self.reach.is_finite()) {
            return Err(format!(
                "reach must be positive and finite (m), got {}",
                self.reach
            ));
        }
        Ok(())
    }
}

/// Every setting of an HGR run, on the environment `C` describes (MazeBase: the map and
/// task, [`maze::Config`]; AntGather: [`GatherConfig`]). Defaults are the paper's where it
/// gives them, per environment ([`HgrConfig::new`]; [`ant`] for AntGather's).
#[derive(Debug, Clone, PartialEq)]
pub struct HgrConfig<C = core_maze::Config> {
    /// The environment (MazeBase: map and task; the task is only used by fine-tuning and
    /// evaluation).
    pub env: C,
    /// Run seed: every layout, draw and shuffle derives from it.
    pub seed: u64,
    /// Parallel environments.
    pub num_envs: usize,
    /// Environment steps (monitor and student decisions in pretraining, agent steps in
    /// fine-tuning) for the whole run.
    pub total_steps: u64,
    /// Of those, steps spent pretraining (ignored when `pretrain` is off).
    pub pretrain_steps: u64,
    /// The game (K, T_M, T_S, relay, penalty, round discount).
    pub game: GameConfig,
    /// Games per environment per pretraining iteration.
    pub games_per_iteration: usize,
    /// Imitation coefficient α1 of the student on the monitor's moves (paper: 0.03).
    pub imitation: f32,
    /// Pretraining stage on (off: the "without pretraining" ablation).
    pub pretrain: bool,
    /// Fine-tuning stage on (off: the "without fine-tuning" ablation, the pretrained student
    /// driven by random codes).
    pub finetune: bool,
    /// Whether fine-tuning also trains the student (and φ) on the external reward, as the
    /// paper does (on). Off: only the teacher learns and the pretrained student is kept as
    /// it is; with a rare task reward, the student's fine-tuning updates mostly unlearn its
    /// pretrained skill (`eval/reach_rate` falls within the first million steps).
    pub finetune_student: bool,
    /// How fine-tuning trains the student (when `finetune_student` is on).
    pub student_finetune: StudentFinetune,
    /// Steps between teacher decisions, T_Tea (paper: T_Tea = T_M; MazeBase 5, AntGather 50).
    pub t_teacher: usize,
    /// Teacher decisions per episode (MazeBase 8, AntGather 20; the episode's step limit is
    /// T_Tea × this).
    pub teacher_decisions: usize,
    /// Initial log-std of the teacher's Gaussian over raw actions, every component (default
    /// −3 on MazeBase, 0 on AntGather). A raw action a becomes the code clip(0.3·a, −1, 1)·5,
    /// so at 0 a fresh teacher's codes have std 1.5 around their mean, at −3 std 0.075.
    pub teacher_log_std: f32,
    /// Episodes per environment per fine-tuning iteration (default 4 on MazeBase: with 64
    /// environments, 256 episodes, 10,240 student steps and 2,048 teacher decisions per
    /// update; 1 on AntGather).
    pub episodes_per_iteration: usize,
    /// PPO of the monitor (entropy β = 0.01).
    pub monitor_ppo: PpoConfig,
    /// PPO of the student and φ.
    pub student_ppo: PpoConfig,
    /// PPO of the teacher.
    pub teacher_ppo: PpoConfig,
    /// Evaluate the deployed agent after the first iteration, every this many iterations
    /// and after the last (`eval/success_rate`).
    pub eval_every: u64,
    /// Greedy episodes per evaluation.
    pub eval_episodes: u64,
    /// First evaluation seed; evaluation runs on seeds `eval_seed_offset ..
    /// eval_seed_offset + eval_episodes`, all below [`TRAINING_SEED_BIT`].
    pub eval_seed_offset: u64,
    /// Deploy the agent of the best evaluation (on): `agent.blob` is the agent as it was
    /// at the evaluation with the highest `eval/success_rate` (the latest of equals), not at
    /// the last iteration. The evaluation seeds (`eval_seed_offset ..`, 200 layouts by
    /// default) are the selection's validation set: measure the chosen agent on other
    /// unseen seeds (`hgr-run eval --seed-offset 1000000`). Greedy success on Task 3 9×9
    /// swings between evaluations late in a run (0.80–0.92 on 200 layouts over the last
    /// 10 M steps of a 50 M-step run) as greedy choices flip in a few states, so the last
    /// iteration's agent is a draw from that range. Off: the last iteration's agent.
    pub deploy_best: bool,
    /// The student's target encoder (paper, MazeBase: target-only, g = φ(s*)). With
    /// [`EncoderForm::Difference`] the student gets g = φ(s*) − φ(s) in pretraining and
    /// g = z − φ(s) from the teacher's z, recomputed every step, as the runtime deploys it.
    pub encoder: EncoderForm,
    /// The teacher's codes are offsets from φ at its decision, z = φ(s_d) + code (default
    /// off, the paper's absolute codes); random codes in the no-fine-tuning ablation too.
    /// The blob records it and the runtime deploys it.
    pub relative_codes: bool,
    /// The teacher's imitation of scripted subgoals in fine-tuning (AntGather only; off by
    /// default).
    pub teacher_imitation: TeacherImitation,
    /// Weight c of the teacher's reward shaping from its own sensors in fine-tuning
    /// (AntGather only; default 0: off, the paper's teacher): each decision's reward gains
    /// c·(γ_T·Φ(s') − Φ(s)), Φ the apple sensor bins' sum minus the bomb bins' (Φ = 0 once
    /// the episode is over). The reported rewards stay the task's.
    pub teacher_shaping: f32,
    /// What the teacher's code means (default [`TeacherGoals::Codes`], the paper's); with
    /// [`TeacherGoals::Xy`] (AntGather only) an x-y subgoal that φ encodes. The blob
    /// records it and the runtime deploys it.
    pub teacher_goals: TeacherGoals,
    /// What the teacher sees (default [`TeacherInputs::All`], the paper's).
    pub teacher_inputs: TeacherInputs,
}

impl<C> HgrConfig<C> {
    /// The pretraining budget when none is given: 40% of `total_steps`.
    pub fn default_pretrain_steps(total_steps: u64) -> u64 {
        total_steps / 5 * 2
    }

    /// HSP: the same code with relay and penalty off.
    pub fn hsp(mut self) -> Self {
        self.game.relay = false;
        self.game.auxiliary_penalty = false;
        self
    }

    /// The episode step limit of fine-tuning and evaluation.
    pub fn episode_steps(&self) -> usize {
        self.t_teacher * self.teacher_decisions
    }

    /// The checks every environment shares, naming the first bad value by its field path
    /// (`num_envs`, `game.penalty`, `student_ppo.lr`), so a config file can prefix its
    /// section. [`HgrEnv::validate`] adds the environment's own.
    fn validate_common(&self) -> Result<(), String> {
        let at_least_one = |name: &str, v: u64| {
            if v == 0 {
                Err(format!("{name} must be at least 1"))
            } else {
                Ok(())
            }
        };
        at_least_one("num_envs", self.num_envs as u64)?;
        at_least_one("games_per_iteration", self.games_per_iteration as u64)?;
        at_least_one("episodes_per_iteration", self.episodes_per_iteration as u64)?;
        at_least_one("t_teacher", self.t_teacher as u64)?;
        at_least_one("teacher_decisions", self.teacher_decisions as u64)?;
        at_least_one("eval_every", self.eval_every)?;
        at_least_one("eval_episodes", self.eval_episodes)?;
        if self
            .eval_seed_offset
            .checked_add(self.eval_episodes)
            .is_none_or(|end| end > TRAINING_SEED_BIT)
        {
            return Err(format!(
                "eval_seed_offset {}: the evaluation seeds {} .. {} + {} must stay below 2^63, \
                 where the training episodes are",
                self.eval_seed_offset,
                self.eval_seed_offset,
                self.eval_seed_offset,
                self.eval_episodes
            ));
        }
        if !(self.imitation.is_finite() && self.imitation >= 0.0) {
            return Err(format!(
                "imitation must be non-negative and finite, got {}",
                self.imitation
            ));
        }
        if self.pretrain_steps > self.total_steps {
            return Err(format!(
                "pretrain_steps ({}) exceeds total_steps ({})",
                self.pretrain_steps, self.total_steps
            ));
        }
        for (name, p) in [
            ("monitor_ppo", &self.monitor_ppo),
            ("student_ppo", &self.student_ppo),
            ("teacher_ppo", &self.teacher_ppo),
        ] {
            p.validate().map_err(|e| format!("{name}.{e}"))?;
        }
        let ls = self.teacher_log_std;
        if !(-5.0..=2.0).contains(&ls) {
            return Err(format!("teacher_log_std must be in [-5, 2], got {ls}"));
        }
        let scale = self.student_finetune.lr_scale;
        if !(scale > 0.0 && scale.is_finite()) {
            return Err(format!(
                "student_finetune.lr_scale must be positive and finite, got {scale}"
            ));
        }
        self.student_finetune
            .ppo(&self.student_ppo)
            .validate()
            .map_err(|e| format!("student_finetune.{e}"))?;
        let end = self.student_finetune.temperature_end;
        if !(end > 0.0 && end.is_finite()) {
            return Err(format!(
                "student_finetune.temperature_end must be positive and finite, got {end}"
            ));
        }
        self.teacher_imitation
            .validate()
            .map_err(|e| format!("teacher_imitation.{e}"))?;
        if !(self.teacher_shaping >= 0.0 && self.teacher_shaping.is_finite()) {
            return Err(format!(
                "teacher_shaping must be finite and at least 0, got {}",
                self.teacher_shaping
            ));
        }
        Ok(())
    }
}

impl<C: Copy> HgrConfig<C> {
    /// Checks every value ([`HgrEnv::validate`] of the environment `E` this config is for).
    pub fn validate_for<E: HgrEnv<Config = C>>(&self) -> Result<(), String> {
        self.validate_common()?;
        E::validate(self)
    }
}

/// Which stage an iteration ran.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Stage {
    /// The monitor–student game.
    Pretrain,
    /// Teacher and student on the task.
    Finetune,
}

/// Statistics of one iteration (each environment's row shows the fields it has,
/// [`HgrEnv::row`]).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct HgrStats {
    /// Environment steps so far.
    pub global_step: u64,
    /// The stage.
    pub stage: Stage,
    /// Student (and φ) losses.
    pub student: UpdateStats,
    /// Monitor losses (pretraining).
    pub monitor: UpdateStats,
    /// Teacher losses (fine-tuning).
    pub teacher: UpdateStats,
    /// Pretraining: fraction of rounds the student won. Fine-tuning: fraction of episodes
    /// that completed the task (NaN on AntGather, which has no success criterion).
    pub success_rate: f64,
    /// Pretraining: fraction of rounds that fired the auxiliary penalty.
    pub penalty_rate: f64,
    /// Pretraining: fraction of rounds that started from a relayed state.
    pub relay_rate: f64,
    /// Pretraining: fraction of rounds in which the agent died; fine-tuning: of episodes
    /// (0 on MazeBase, where nothing dies).
    pub death_rate: f64,
    /// Mean episode reward (fine-tuning; in pretraining 0 on MazeBase and NaN on AntGather).
    pub episode_reward: f64,
    /// Steps per second of this iteration, updates included (evaluation excluded).
    pub sps: f64,
    /// `eval/success_rate` (MazeBase): the latest evaluation of the deployed agent on
    /// unseen seeds, carried forward between evaluations.
    pub eval_success_rate: f64,
    /// `eval/greedy_success_rate` (MazeBase): the same evaluation with the student's plain
    /// argmax over all actions (`hgr-run eval --decoding greedy`).
    pub eval_greedy_success_rate: f64,
    /// `eval/reach_rate` and `eval/oracle_success_rate` (MazeBase): the student measured
    /// with a planner in the teacher's place ([`crate::algo::oracle`]).
    pub oracle: crate::algo::oracle::OracleReport,
    /// `eval/episode_reward` (AntGather): the latest greedy evaluation's mean episode
    /// reward on unseen seeds, carried forward between evaluations (0 on MazeBase, which
    /// evaluates success rates instead).
    pub eval_episode_reward: f64,
    /// AntGather's diagnostics of an evaluation made in this iteration (NaN on other rows):
    /// the deployed agent's deaths, apples and bombs, and [`TaskDiagnostics`]' figures.
    pub diag: TaskDiagnostics,
}

/// What an AntGather evaluation measures besides its reward, on the evaluation's own row
/// (`crate::algo::ant_oracle` says how each is measured). NaN: not measured.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TaskDiagnostics {
    /// `eval/death_rate`: share of the evaluation's episodes in which the deployed ant died.
    pub death_rate: f64,
    /// `eval/apples`: apples the deployed agent caught, mean per episode.
    pub apples: f64,
    /// `eval/bombs`: bombs the deployed agent caught, mean per episode.
    pub bombs: f64,
    /// `diag/reach_rate`: share of the monitor's targets the greedy student reached.
    pub reach_rate: f64,
    /// `diag/target_distance`: the monitor targets' mean x-y distance from their start (m).
    pub target_distance: f64,
    /// `diag/random_code_reward`: mean episode reward of the student on random codes.
    pub random_code_reward: f64,
    /// `diag/oracle_reward`: mean episode reward of the student on scripted subgoals.
    pub oracle_reward: f64,
}

impl TaskDiagnostics {
    /// Nothing measured.
    pub const NONE: TaskDiagnostics = TaskDiagnostics {
        death_rate: f64::NAN,
        apples: f64::NAN,
        bombs: f64::NAN,
        reach_rate: f64::NAN,
        target_distance: f64::NAN,
        random_code_reward: f64::NAN,
        oracle_reward: f64::NAN,
    };
}

impl HgrStats {
    /// Stats with every figure unset (NaN) and no update.
    fn new(global_step: u64, stage: Stage) -> Self {
        HgrStats {
            global_step,
            stage,
            student: UpdateStats::default(),
            monitor: UpdateStats::default(),
            teacher: UpdateStats::default(),
            success_rate: f64::NAN,
            penalty_rate: f64::NAN,
            relay_rate: f64::NAN,
            death_rate: f64::NAN,
            episode_reward: f64::NAN,
            sps: 0.0,
            eval_success_rate: f64::NAN,
            eval_greedy_success_rate: f64::NAN,
            oracle: crate::algo::oracle::OracleReport::NONE,
            eval_episode_reward: f64::NAN,
            diag: TaskDiagnostics::NONE,
        }
    }

    /// The columns every environment's row starts with: step, stage and the three
    /// networks' losses.
    pub fn common_columns(&self) -> Row {
        let mut row = vec![
            ("global_step", self.global_step as f64),
            (
                "stage",
                match self.stage {
                    Stage::Pretrain => 0.0,
                    Stage::Finetune => 1.0,
                },
            ),
        ];
        row.extend(crate::run::metrics::loss_columns(&self.student));
        let (m, t) = (&self.monitor, &self.teacher);
        row.extend([
            ("monitor/losses/policy", m.policy),
            ("monitor/losses/value", m.value),
            ("monitor/losses/entropy", m.entropy),
            ("teacher/losses/policy", t.policy),
            ("teacher/losses/value", t.value),
            ("teacher/losses/entropy", t.entropy),
        ]);
        row
    }
}

/// One recorded decision of a player in a sequence of episodes: the network's input, the
/// behaviour log-probability, the value estimate, the reward and whether the episode ended.
#[derive(Debug, Clone, Copy)]
pub struct Sample<I> {
    /// The network's input (observation, goal or time, action).
    pub input: I,
    /// `log π(action)` under the behaviour policy.
    pub logp: f32,
    /// The value estimate.
    pub value: f32,
    /// The reward after the decision.
    pub reward: f32,
    /// The episode ended with this decision.
    pub done: bool,
}

/// One monitor decision of the game with its discount to the next ([`crate::algo::game`]).
#[derive(Debug, Clone, Copy)]
pub struct MonitorSample<I> {
    /// The monitor's input.
    pub input: I,
    /// `log π(action)`.
    pub logp: f32,
    /// The value estimate.
    pub value: f32,
    /// The reward after the decision.
    pub reward: f32,
    /// `None`: γ to the next decision; `Some(d)`: the round discount, 0 at a game's end.
    pub discount: Option<f32>,
}

crate::wire_struct!(Sample<I> { input, logp, value, reward, done });

crate::wire_struct!(MonitorSample<I> { input, logp, value, reward, discount });

crate::wire_struct!(GameSamples<M, S> {
    monitor, student, imitation, rounds, wins, penalties, relays, deaths, steps
});

crate::wire_struct!(EpisodeSamples<S, T> {
    student, teacher, teacher_imitation, episodes, successes, deaths, reward
});

/// What one environment's games of one pretraining iteration gave.
#[derive(Debug)]
pub struct GameSamples<M, S> {
    /// Monitor decisions, in order (one sequence: games end their episodes).
    pub monitor: Vec<MonitorSample<M>>,
    /// Student decisions, in order (each turn an episode).
    pub student: Vec<Sample<S>>,
    /// Imitation samples: the monitor's moves toward the round's target.
    pub imitation: Vec<S>,
    /// Rounds played.
    pub rounds: u64,
    /// Rounds the student won.
    pub wins: u64,
    /// Rounds that fired the auxiliary penalty.
    pub penalties: u64,
    /// Rounds that started from a relayed state.
    pub relays: u64,
    /// Rounds in which the agent died.
    pub deaths: u64,
    /// Environment steps (monitor and student decisions).
    pub steps: u64,
}

impl<M, S> Default for GameSamples<M, S> {
    fn default() -> Self {
        GameSamples {
            monitor: Vec::new(),
            student: Vec::new(),
            imitation: Vec::new(),
            rounds: 0,
            wins: 0,
            penalties: 0,
            relays: 0,
            deaths: 0,
            steps: 0,
        }
    }
}

/// What one environment's task episodes of one fine-tuning iteration gave.
#[derive(Debug)]
pub struct EpisodeSamples<S, T> {
    /// Student steps, in order.
    pub student: Vec<Sample<S>>,
    /// Teacher macro-steps, in order (none when the teacher is not trained).
    pub teacher: Vec<Sample<T>>,
    /// The scripted subgoals' teacher inputs, one per decision of `teacher`, when
    /// `[hgr.teacher_imitation]` is on (imitation samples, outside the PPO sequence).
    pub teacher_imitation: Vec<T>,
    /// Episodes played.
    pub episodes: u64,
    /// Episodes that completed the task.
    pub successes: u64,
    /// Episodes in which the agent died.
    pub deaths: u64,
    /// Their summed external reward.
    pub reward: f64,
}

impl<S, T> Default for EpisodeSamples<S, T> {
    fn default() -> Self {
        EpisodeSamples {
            student: Vec::new(),
            teacher: Vec::new(),
            teacher_imitation: Vec::new(),
            episodes: 0,
            successes: 0,
            deaths: 0,
            reward: 0.0,
        }
    }
}

/// The networks of a run, as an environment's hooks see them.
#[derive(Debug)]
pub struct Nets<'a, E: HgrEnv> {
    /// The monitor.
    pub monitor: &'a E::Monitor,
    /// The student with φ.
    pub student: &'a E::Student,
    /// The teacher.
    pub teacher: &'a E::Teacher,
}

impl<E: HgrEnv> Clone for Nets<'_, E> {
    fn clone(&self) -> Self {
        *self
    }
}

impl<E: HgrEnv> Copy for Nets<'_, E> {}

/// The inputs of an environment's networks.
pub type MonitorInputOf<E> = <<E as HgrEnv>::Monitor as PpoModel>::Input;
/// The student's input.
pub type StudentInputOf<E> = <<E as HgrEnv>::Student as PpoModel>::Input;
/// The teacher's input.
pub type TeacherInputOf<E> = <<E as HgrEnv>::Teacher as PpoModel>::Input;

/// An environment HGR trains on: what is not the algorithm. Implemented by
/// [`maze::Maze`] and [`ant::Gather`].
pub trait HgrEnv: Sized + 'static {
    /// The algorithm name in checkpoints and logs (`hgr`, `hgr-ant`).
    const ALGO: &'static str;
    /// Environments per parallel task (fixed; sums are in slot order whatever it is).
    const ENV_GROUP: usize;
    /// What a run's environment is.
    type Config: Copy + PartialEq + std::fmt::Debug + Send + Sync;
    /// The checkpoint's record of [`HgrEnv::Config`] (to refuse another run's checkpoint).
    type ConfigFile: Serialize + DeserializeOwned + std::fmt::Debug;
    /// The monitor network.
    type Monitor: PpoModel<Input: Copy + Send + Wire> + std::fmt::Debug + Send + Sync;
    /// The student with φ.
    type Student: PpoModel<Input: Copy + Send + Wire> + Clone + std::fmt::Debug + Send + Sync;
    /// The teacher.
    type Teacher: PpoModel<Input: Copy + Send + Wire> + std::fmt::Debug + Send + Sync;
    /// One environment with its streams (game and task state, sampling, seeds).
    type Slot: Send + std::fmt::Debug;
    /// What a checkpoint keeps of a slot between iterations.
    type SlotFile: Serialize + DeserializeOwned + std::fmt::Debug;
    /// What every slot shares (the ant's compiled model).
    type Shared: Send + Sync + std::fmt::Debug;
    /// The figures of one evaluation (kept in the checkpoint and reported until the next).
    type Eval: Copy + PartialEq + std::fmt::Debug + Serialize + DeserializeOwned + Send + Sync;
    /// Diagnostics measured with an evaluation, reported on that evaluation's row only (not
    /// checkpointed, so a resumed run's rows are the uninterrupted run's).
    type Diag: Copy + std::fmt::Debug;

    /// The environment's own checks of a config (field paths as in
    /// [`HgrConfig::validate_for`]).
    fn validate(cfg: &HgrConfig<Self::Config>) -> Result<(), String>;
    /// The shared state of a run.
    fn shared(cfg: &HgrConfig<Self::Config>) -> Result<Self::Shared, String>;
    /// Fresh networks from the run's initialisation stream (stream 0).
    fn init(
        cfg: &HgrConfig<Self::Config>,
        rng: &mut Pcg32,
    ) -> (Box<Self::Monitor>, Self::Student, Box<Self::Teacher>);
    /// Slot `i` of a new run.
    fn slot(
        cfg: &HgrConfig<Self::Config>,
        shared: &Self::Shared,
        i: usize,
    ) -> Result<Self::Slot, String>;
    /// The next piece of one pretraining iteration's games in one slot, and the games'
    /// samples after the last piece (`None` before it). An environment that does not cut
    /// its iteration ([`HgrEnv::PIECES`] off) gives the whole at once.
    #[allow(clippy::type_complexity)]
    fn play_games(
        cfg: &HgrConfig<Self::Config>,
        nets: Nets<'_, Self>,
        slot: &mut Self::Slot,
    ) -> Result<Option<GameSamples<MonitorInputOf<Self>, StudentInputOf<Self>>>, TrainError>;
    /// The next piece of one fine-tuning iteration's task episodes in one slot, and their
    /// samples after the last piece, as [`HgrEnv::play_games`]: the teacher's codes
    /// (through `code_map`), or uniformly random codes in [−5, 5]^K when `train` is off;
    /// the student samples from `softmax(logits · inv_temp)`.
    #[allow(clippy::type_complexity)]
    fn run_episodes(
        cfg: &HgrConfig<Self::Config>,
        nets: Nets<'_, Self>,
        code_map: Option<&CodeMap>,
        train: bool,
        inv_temp: f32,
        slot: &mut Self::Slot,
    ) -> Result<Option<EpisodeSamples<StudentInputOf<Self>, TeacherInputOf<Self>>>, TrainError>;
    /// Whether [`HgrEnv::play_games`] and [`HgrEnv::run_episodes`] cut a slot's iteration
    /// into pieces, which the rollouts deal to the threads as they free up: for an
    /// environment whose slot's iteration is one long episode (the ant), so no thread waits
    /// on another's last episode.
    const PIECES: bool = false;
    /// The deployed agent's spec for the runtime.
    fn spec(cfg: &HgrConfig<Self::Config>) -> Result<hgr_runtime::Spec, hgr_runtime::Error>;
    /// The deployed agent's weight blob.
    fn export_blob(t: &HgrTrainer<Self>) -> Result<Vec<u8>, hgr_runtime::Error>;
    /// [`HgrTrainer::new`] on this environment ([`compiled_here`] writes it).
    fn trainer_new(cfg: HgrConfig<Self::Config>) -> Result<HgrTrainer<Self>, String>;
    /// [`HgrTrainer::iterate`] on this environment ([`compiled_here`] writes it).
    fn trainer_iterate(t: &mut HgrTrainer<Self>) -> Result<HgrStats, TrainError>;
    /// [`HgrTrainer::checkpoint`] on this environment ([`compiled_here`] writes it).
    fn trainer_checkpoint(t: &HgrTrainer<Self>) -> anyhow::Result<Vec<u8>>;
    /// [`HgrTrainer::restore`] on this environment ([`compiled_here`] writes it).
    fn trainer_restore(
        cfg: HgrConfig<Self::Config>,
        bytes: &[u8],
    ) -> Result<HgrTrainer<Self>, String>;
    /// One evaluation of the current agent (`blob` is its export), with its diagnostics.
    fn evaluate(t: &HgrTrainer<Self>, blob: &[u8]) -> Result<(Self::Eval, Self::Diag), TrainError>;
    /// The figure `deploy_best` ranks evaluations by (higher is better).
    fn score(eval: &Self::Eval) -> f64;
    /// The metric name of [`HgrEnv::score`].
    const SCORE: &'static str;
    /// Whether a student pretrained with `saved` can be fine-tuned in a run with `cfg`
    /// (`student_from`), beyond the shared encoder check; the error names the mismatch.
    fn student_fits(
        saved: &HgrConfig<Self::Config>,
        cfg: &HgrConfig<Self::Config>,
    ) -> Result<(), String>;
    /// A checkpoint's best-agent blob loads into the runtime's agent of this environment.
    fn check_blob(blob: &[u8]) -> Result<(), String>;
    /// A checkpoint's evaluation is one a run can have produced.
    fn check_eval(eval: &Self::Eval) -> Result<(), String>;
    /// The latest evaluation's figures into the iteration's stats, and the diagnostics of
    /// an evaluation made in this iteration (`None` on other iterations).
    fn report(eval: Option<&Self::Eval>, fresh: Option<&Self::Diag>, stats: &mut HgrStats);
    /// The metrics row of an iteration.
    fn row(stats: &HgrStats) -> Row;
    /// The checkpoint's record of the environment.
    fn config_file(c: &Self::Config) -> Self::ConfigFile;
    /// The environment a checkpoint's record describes.
    fn config_of(f: &Self::ConfigFile) -> Result<Self::Config, String>;
    /// What a checkpoint keeps of `slot`.
    fn slot_file(slot: &Self::Slot) -> Self::SlotFile;
    /// Puts a checkpoint's record back into a new run's `slot` (`i` for messages).
    fn set_slot(
        cfg: &HgrConfig<Self::Config>,
        slot: &mut Self::Slot,
        saved: Self::SlotFile,
        i: usize,
    ) -> Result<(), String>;
    /// The student's value head (zeroed by `student_finetune.fresh_value`).
    fn value_head(student: &mut Self::Student) -> &mut [f32];
    /// The teacher's log-std (set from `teacher_log_std`).
    fn teacher_log_std(teacher: &mut Self::Teacher) -> &mut [f32];
    /// The loss coefficients of the teacher's PPO: `teacher_ppo`'s, unless the
    /// environment's teacher counts fewer code values than it draws.
    fn teacher_coefs(cfg: &HgrConfig<Self::Config>) -> LossCoefs {
        cfg.teacher_ppo.coefs()
    }
}

/// Writes [`HgrEnv`]'s `trainer_*` items inside an `impl HgrEnv for …` block: plain
/// functions that call [`HgrTrainer`]'s generic bodies for this one environment.
///
/// Why: rustc compiles a generic function again in every crate that uses it (optimised
/// builds share no instantiations), so a test, example or benchmark that trained through
/// `HgrTrainer<Maze>` would compile the whole trainer a second time. Through these the
/// trainer's code is compiled once, here, and other crates link to it. `#[inline(never)]`
/// keeps the bodies out of other crates.
macro_rules! compiled_here {
    () => {
        #[inline(never)]
        fn trainer_new(
            cfg: $crate::algo::hgr::HgrConfig<Self::Config>,
        ) -> Result<$crate::algo::hgr::HgrTrainer<Self>, String> {
            $crate::algo::hgr::HgrTrainer::new_generic(cfg)
        }
        #[inline(never)]
        fn trainer_iterate(
            t: &mut $crate::algo::hgr::HgrTrainer<Self>,
        ) -> Result<$crate::algo::hgr::HgrStats, $crate::engine::ppo::TrainError> {
            t.iterate_generic()
        }
        #[inline(never)]
        fn trainer_checkpoint(t: &$crate::algo::hgr::HgrTrainer<Self>) -> anyhow::Result<Vec<u8>> {
            t.checkpoint_generic()
        }
        #[inline(never)]
        fn trainer_restore(
            cfg: $crate::algo::hgr::HgrConfig<Self::Config>,
            bytes: &[u8],
        ) -> Result<$crate::algo::hgr::HgrTrainer<Self>, String> {
            $crate::algo::hgr::HgrTrainer::restore_generic(cfg, bytes)
        }
    };
}
pub(crate) use compiled_here;

/// An HGR run in progress on environment `E`.
#[derive(Debug)]
pub struct HgrTrainer<E: HgrEnv = Maze> {
    cfg: HgrConfig<E::Config>,
    shared: E::Shared,
    monitor: Box<E::Monitor>,
    monitor_opt: RmsProp,
    student: E::Student,
    student_opt: RmsProp,
    teacher: Box<E::Teacher>,
    teacher_opt: RmsProp,
    /// The PPO updates' gradient buffers, kept between updates.
    monitor_buffers: ppo::UpdateBuffers<E::Monitor>,
    student_buffers: ppo::UpdateBuffers<E::Student>,
    teacher_buffers: ppo::UpdateBuffers<E::Teacher>,
    slots: Vec<E::Slot>,
    rng: Pcg32,
    iteration: u64,
    global_step: u64,
    /// The latest evaluation (none before the first iteration).
    last_eval: Option<E::Eval>,
    /// The agent of the best evaluation so far (`deploy_best`).
    best: Option<BestAgent>,
    /// The teacher's code map in fine-tuning (none: the code is used as proposed).
    code_map: Option<CodeMap>,
}

/// The deployed agent of `deploy_best`: the blob of the best evaluation so far.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
struct BestAgent {
    /// Its score ([`HgrEnv::score`]: MazeBase's `eval/success_rate`, AntGather's
    /// `eval/episode_reward`).
    score: f64,
    /// The step it was evaluated at.
    global_step: u64,
    /// Its weight blob.
    blob: Vec<u8>,
}

impl<E: HgrEnv> HgrTrainer<E> {
    /// A new run from `cfg.seed`.
    pub fn new(cfg: HgrConfig<E::Config>) -> Result<Self, String> {
        E::trainer_new(cfg)
    }

    /// [`HgrTrainer::new`]'s body, compiled through [`compiled_here`].
    pub(crate) fn new_generic(cfg: HgrConfig<E::Config>) -> Result<Self, String> {
        cfg.validate_for::<E>()?;
        let shared = E::shared(&cfg)?;
        let mut init = Pcg32::for_stream(cfg.seed, 0);
        let (monitor, student, mut teacher) = E::init(&cfg, &mut init);
        E::teacher_log_std(&mut teacher).fill(cfg.teacher_log_std);
        let slots = (0..cfg.num_envs)
            .map(|i| E::slot(&cfg, &shared, i))
            .collect::<Result<Vec<_>, String>>()?;
        Ok(HgrTrainer {
            monitor_opt: cfg.monitor_ppo.optimizer(&*monitor),
            student_opt: cfg.student_ppo.optimizer(&student),
            teacher_opt: cfg.teacher_ppo.optimizer(&*teacher),
            monitor_buffers: ppo::UpdateBuffers::default(),
            student_buffers: ppo::UpdateBuffers::default(),
            teacher_buffers: ppo::UpdateBuffers::default(),
            shared,
            monitor,
            student,
            teacher,
            slots,
            rng: Pcg32::for_stream(cfg.seed, 1),
            iteration: 0,
            global_step: 0,
            last_eval: None,
            best: None,
            code_map: None,
            cfg,
        })
    }

    /// The student's optimiser restarts between the stages, after this run's own
    /// pretraining as after `load_student` (RMSProp's running means belong to the game's
    /// gradients), so both ways of fine-tuning a pretrained student are one;
    /// `student_finetune.restart_optimizer` and `fresh_value` can change that.
    fn begin_finetuning(&mut self) {
        if self.cfg.finetune_student && self.cfg.student_finetune.fresh_value {
            E::value_head(&mut self.student).fill(0.0);
        }
        if self.cfg.student_finetune.restart_optimizer {
            self.student_opt = self.cfg.student_ppo.optimizer(&self.student);
        }
    }

    /// The run's settings.
    pub fn config(&self) -> &HgrConfig<E::Config> {
        &self.cfg
    }

    /// What every slot shares.
    pub fn shared(&self) -> &E::Shared {
        &self.shared
    }

    /// Environment steps so far.
    pub fn global_step(&self) -> u64 {
        self.global_step
    }

    /// Iterations run so far.
    pub fn iteration(&self) -> u64 {
        self.iteration
    }

    /// Whether the step budget is spent.
    pub fn finished(&self) -> bool {
        self.global_step >= self.cfg.total_steps
    }

    /// The stage the next iteration runs.
    pub fn stage(&self) -> Stage {
        if self.cfg.pretrain && self.global_step < self.cfg.pretrain_steps {
            Stage::Pretrain
        } else {
            Stage::Finetune
        }
    }

    /// Sets the map every teacher code goes through in fine-tuning and evaluation
    /// ([`CodeMap`]). It is not part of the checkpoint: whoever sets it sets it again after
    /// a restore.
    pub fn set_code_map(&mut self, map: Option<CodeMap>) {
        self.code_map = map;
    }

    /// The code map, if one is set.
    pub fn code_map(&self) -> Option<&CodeMap> {
        self.code_map.as_ref()
    }

    /// The student with φ.
    pub fn student(&self) -> &E::Student {
        &self.student
    }

    /// The teacher.
    pub fn teacher(&self) -> &E::Teacher {
        &self.teacher
    }

    /// The monitor.
    pub fn monitor(&self) -> &E::Monitor {
        &self.monitor
    }

    /// The networks, as the environment's hooks see them.
    pub fn nets(&self) -> Nets<'_, E> {
        Nets {
            monitor: &self.monitor,
            student: &self.student,
            teacher: &self.teacher,
        }
    }

    /// The spec of the deployed agent.
    pub fn spec(&self) -> Result<hgr_runtime::Spec, hgr_runtime::Error> {
        E::spec(&self.cfg)
    }

    /// The weight blob of the current agent (φ, student, teacher), in the runtime's format.
    pub fn export_blob(&self) -> Result<Vec<u8>, hgr_runtime::Error> {
        E::export_blob(self)
    }

    /// The agent `agent.blob` deploys: with `deploy_best`, the blob of the best evaluation
    /// so far with its score and step (none before the first evaluation); without, none
    /// (the last iteration's agent, [`HgrTrainer::export_blob`]).
    pub fn best_agent(&self) -> Option<(f64, u64, &[u8])> {
        self.best
            .as_ref()
            .map(|b| (b.score, b.global_step, b.blob.as_slice()))
    }

    /// The latest evaluation.
    pub fn last_eval(&self) -> Option<&E::Eval> {
        self.last_eval.as_ref()
    }

    /// One iteration of the current stage; after the first, every `eval_every`-th and the
    /// last, also an evaluation.
    pub fn iterate(&mut self) -> Result<HgrStats, TrainError> {
        E::trainer_iterate(self)
    }

    /// [`HgrTrainer::iterate`]'s body, compiled through [`compiled_here`].
    pub(crate) fn iterate_generic(&mut self) -> Result<HgrStats, TrainError> {
        let start = Instant::now();
        let stage = self.stage();
        let mut stats = match stage {
            Stage::Pretrain => self.pretrain_iteration()?,
            Stage::Finetune => self.finetune_iteration()?,
        };
        self.iteration += 1;
        if stage == Stage::Pretrain && self.stage() == Stage::Finetune {
            // Before the checkpoint of this iteration, so a resumed run has it too.
            self.begin_finetuning();
        }
        stats.global_step = self.global_step;
        stats.sps /= start.elapsed().as_secs_f64().max(1e-9);
        // Evaluating after the first iteration means every row has a real value (no NaN
        // in the CSV or the plot); the last iteration's is the run's final figure.
        let mut fresh = None;
        if self.iteration == 1
            || self.iteration.is_multiple_of(self.cfg.eval_every)
            || self.finished()
        {
            let blob = self
                .export_blob()
                .map_err(|e| TrainError::Game(format!("could not export the agent: {e}")))?;
            let (eval, diag) = E::evaluate(self, &blob)?;
            fresh = Some(diag);
            let score = E::score(&eval);
            self.last_eval = Some(eval);
            if self.cfg.deploy_best && self.best.as_ref().is_none_or(|b| score >= b.score) {
                self.best = Some(BestAgent {
                    score,
                    global_step: self.global_step,
                    blob,
                });
            }
        }
        E::report(self.last_eval.as_ref(), fresh.as_ref(), &mut stats);
        Ok(stats)
    }

    fn pretrain_iteration(&mut self) -> Result<HgrStats, TrainError> {
        let cfg = &self.cfg;
        let nets = Nets {
            monitor: &*self.monitor,
            student: &self.student,
            teacher: &*self.teacher,
        };
        let rollout = std::time::Instant::now();
        let batches: Vec<Result<Vec<GameSamples<_, _>>, TrainError>> =
            step_slots::<E, _>(cfg, &mut self.slots, &[], |slot| {
                E::play_games(cfg, nets, slot)
            });
        ROLLOUT_NANOS.fetch_add(
            rollout.elapsed().as_nanos() as u64,
            std::sync::atomic::Ordering::Relaxed,
        );

        let gamma_m = cfg.monitor_ppo.gamma;
        let (mut m_inputs, mut m_targets) = (Vec::new(), Vec::new());
        let (mut s_inputs, mut s_targets) = (Vec::new(), Vec::new());
        let (mut rounds, mut wins, mut penalties, mut relays, mut deaths, mut steps) =
            (0u64, 0u64, 0u64, 0u64, 0u64, 0u64);
        for group in batches {
            for b in group? {
                rounds += b.rounds;
                wins += b.wins;
                penalties += b.penalties;
                relays += b.relays;
                deaths += b.deaths;
                steps += b.steps;
                // Monitor: one sequence per environment, games end their episodes.
                let rewards: Vec<f32> = b.monitor.iter().map(|m| m.reward).collect();
                let values: Vec<f32> = b.monitor.iter().map(|m| m.value).collect();
                let discounts: Vec<f32> = b
                    .monitor
                    .iter()
                    .map(|m| m.discount.unwrap_or(gamma_m))
                    .collect();
                let n = rewards.len();
                let (mut adv, mut ret) = (vec![0.0; n], vec![0.0; n]);
                ppo::gae_discounted(
                    &rewards,
                    &values,
                    &discounts,
                    0.0,
                    cfg.monitor_ppo.gae_lambda,
                    &mut adv,
                    &mut ret,
                );
                for (k, m) in b.monitor.iter().enumerate() {
                    m_inputs.push(m.input);
                    m_targets.push(ppo_target(m.logp, adv[k], ret[k]));
                }
                // Student: each turn an episode.
                push_episode_targets(&b.student, &cfg.student_ppo, &mut s_targets);
                s_inputs.extend(b.student.iter().map(|s| s.input));
                if cfg.imitation > 0.0 {
                    for im in &b.imitation {
                        s_inputs.push(*im);
                        s_targets.push(Target {
                            w_ppo: 0.0,
                            w_bc: cfg.imitation,
                            ..Target::default()
                        });
                    }
                }
            }
        }
        let monitor_stats = ppo::update_with(
            &mut self.monitor_buffers,
            &mut *self.monitor,
            &mut self.monitor_opt,
            &m_inputs,
            &m_targets,
            &self.cfg.monitor_ppo,
            &mut self.rng,
            self.iteration,
        )?;
        let student_stats = ppo::update_with(
            &mut self.student_buffers,
            &mut self.student,
            &mut self.student_opt,
            &s_inputs,
            &s_targets,
            &self.cfg.student_ppo,
            &mut self.rng,
            self.iteration,
        )?;
        self.global_step += steps;
        let frac = |k: u64| {
            if rounds == 0 {
                0.0
            } else {
                k as f64 / rounds as f64
            }
        };
        Ok(HgrStats {
            student: student_stats,
            monitor: monitor_stats,
            success_rate: frac(wins),
            penalty_rate: frac(penalties),
            relay_rate: frac(relays),
            death_rate: frac(deaths),
            sps: steps as f64,
            ..HgrStats::new(self.global_step, Stage::Pretrain)
        })
    }

    fn finetune_iteration(&mut self) -> Result<HgrStats, TrainError> {
        let cfg = &self.cfg;
        let train = cfg.finetune;
        let nets = Nets {
            monitor: &*self.monitor,
            student: &self.student,
            teacher: &*self.teacher,
        };
        let code_map = self.code_map.as_ref();
        let mut student_ppo = cfg.student_finetune.ppo(&cfg.student_ppo);
        let pre = if cfg.pretrain { cfg.pretrain_steps } else { 0 };
        let budget = cfg.total_steps.saturating_sub(pre);
        let done = self.global_step.saturating_sub(pre);
        student_ppo.temperature = cfg
            .student_finetune
            .temperature_at(done as f64 / budget.max(1) as f64);
        let inv_temp = 1.0 / student_ppo.temperature;
        let imitate = train && cfg.teacher_imitation.applies_at(done);
        let rollout = std::time::Instant::now();
        let results: Vec<Result<Vec<EpisodeSamples<_, _>>, TrainError>> = step_slots::<E, _>(
            cfg,
            &mut self.slots,
            code_map.map_or(&[], |m| &m.1),
            |slot| E::run_episodes(cfg, nets, code_map, train, inv_temp, slot),
        );
        ROLLOUT_NANOS.fetch_add(
            rollout.elapsed().as_nanos() as u64,
            std::sync::atomic::Ordering::Relaxed,
        );
        let (mut s_inputs, mut s_targets) = (Vec::new(), Vec::new());
        let (mut t_inputs, mut t_targets) = (Vec::new(), Vec::new());
        let (mut n_episodes, mut successes, mut deaths, mut reward, mut steps) =
            (0u64, 0u64, 0u64, 0.0f64, 0u64);
        for group in results {
            for b in group? {
                n_episodes += b.episodes;
                successes += b.successes;
                deaths += b.deaths;
                reward += b.reward;
                steps += b.student.len() as u64;
                push_episode_targets(&b.student, &student_ppo, &mut s_targets);
                s_inputs.extend(b.student.iter().map(|s| s.input));
                push_episode_targets(&b.teacher, &cfg.teacher_ppo, &mut t_targets);
                t_inputs.extend(b.teacher.iter().map(|s| s.input));
                if imitate {
                    for im in &b.teacher_imitation {
                        t_inputs.push(*im);
                        t_targets.push(Target {
                            w_ppo: 0.0,
                            w_bc: cfg.teacher_imitation.coef,
                            ..Target::default()
                        });
                    }
                }
            }
        }
        let (mut student_stats, mut teacher_stats) =
            (UpdateStats::default(), UpdateStats::default());
        if train {
            teacher_stats = ppo::update_with_coefs(
                &mut self.teacher_buffers,
                &mut *self.teacher,
                &mut self.teacher_opt,
                &t_inputs,
                &t_targets,
                &self.cfg.teacher_ppo,
                &E::teacher_coefs(&self.cfg),
                &mut self.rng,
                self.iteration,
            )?;
            if self.cfg.finetune_student {
                // Fine-tuning's rate, whichever way the optimiser reached this stage
                // (restarted, kept from the game, or new in a run without pretraining).
                self.student_opt.lr = student_ppo.lr;
                student_stats = ppo::update_with(
                    &mut self.student_buffers,
                    &mut self.student,
                    &mut self.student_opt,
                    &s_inputs,
                    &s_targets,
                    &student_ppo,
                    &mut self.rng,
                    self.iteration,
                )?;
            }
        }
        self.global_step += steps;
        let per = |v: f64| {
            if n_episodes == 0 {
                0.0
            } else {
                v / n_episodes as f64
            }
        };
        Ok(HgrStats {
            student: student_stats,
            teacher: teacher_stats,
            success_rate: per(successes as f64),
            penalty_rate: 0.0,
            relay_rate: 0.0,
            death_rate: per(deaths as f64),
            episode_reward: per(reward),
            sps: steps as f64,
            ..HgrStats::new(self.global_step, Stage::Finetune)
        })
    }
}

/// `part` on every slot until it gives the slot's result, in parallel groups of
/// `E::ENV_GROUP` compiled for the widest vectors this CPU has; each group's results in
/// slot order (a group stops at its first error). With [`HgrEnv::PIECES`] the slots' pieces
/// are interleaved instead ([`interleave_slots`]), with the same results. In a training run
/// split over MPI ranks (feature `mpi`), the slots are dealt out over the ranks one by one
/// and every rank gets every slot's results and state afterwards (`algo::ranks`): the same
/// results, in slot order.
fn step_slots<E: HgrEnv, R: Wire + Send>(
    cfg: &HgrConfig<E::Config>,
    slots: &mut [E::Slot],
    tallies: &[std::sync::Arc<std::sync::atomic::AtomicU64>],
    part: impl Fn(&mut E::Slot) -> Result<Option<R>, TrainError> + Sync,
) -> Vec<Result<Vec<R>, TrainError>> {
    // A slot's pieces in turn, to its result.
    let whole = |slot: &mut E::Slot| -> Result<R, TrainError> {
        crate::engine::simd::widest(
            #[inline(always)]
            || loop {
                if let Some(r) = part(slot)? {
                    return Ok(r);
                }
            },
        )
    };
    let group = |slots: &mut [E::Slot]| -> Result<Vec<R>, TrainError> {
        slots.iter_mut().map(whole).collect()
    };
    // On MPI ranks each slot is dealt out on its own: the results are joined in slot order
    // either way, and single slots balance the ranks best.
    #[cfg(feature = "mpi")]
    if let Some(split) = crate::algo::ranks::over_ranks(
        slots,
        1,
        tallies,
        |one| whole(&mut one[0]),
        |slot| postcard::to_stdvec(&E::slot_file(slot)).ok(),
        |slot, bytes, i| {
            let saved: E::SlotFile = postcard::from_bytes(bytes).map_err(|e| e.to_string())?;
            E::set_slot(cfg, slot, saved, i)
        },
    ) {
        return vec![split];
    }
    #[cfg(not(feature = "mpi"))]
    let _ = (cfg, tallies);
    if E::PIECES {
        return interleave_slots(slots, part);
    }
    slots.par_chunks_mut(E::ENV_GROUP).map(group).collect()
}

/// `part` on every slot until each has given its result, compiled for the widest vectors
/// this CPU has: the pool's threads take the next waiting slot from a queue, run one piece
/// and put the slot back at the queue's end, so the threads stay busy until the last
/// pieces, not the last whole slots. A slot's pieces run in their order, one at a time, so
/// its result is the same whatever the thread count; the results come in slot order, one
/// group a slot (a slot stops at its first error).
fn interleave_slots<S: Send, R: Send>(
    slots: &mut [S],
    part: impl Fn(&mut S) -> Result<Option<R>, TrainError> + Sync,
) -> Vec<Result<Vec<R>, TrainError>> {
    use std::collections::VecDeque;
    use std::sync::atomic::{AtomicUsize, Ordering};
    use std::sync::{Mutex, PoisonError};
    let n = slots.len();
    let queue: Mutex<VecDeque<(usize, &mut S)>> =
        Mutex::new(slots.iter_mut().enumerate().collect());
    let results: Mutex<Vec<Option<Result<R, TrainError>>>> =
        Mutex::new((0..n).map(|_| None).collect());
    let open = AtomicUsize::new(n);
    let work = || {
        loop {
            let next = queue
                .lock()
                .unwrap_or_else(PoisonError::into_inner)
                .pop_front();
            let Some((i, slot)) = next else {
                // Every waiting slot is being run by another thread: its piece may bring
                // it back.
                if open.load(Ordering::Acquire) == 0 {
                    return;
                }
                std::thread::yield_now();
                continue;
            };
            let result = crate::engine::simd::widest(
                #[inline(always)]
                || part(slot),
            );
            let done = match result {
                Ok(None) => {
                    queue
                        .lock()
                        .unwrap_or_else(PoisonError::into_inner)
                        .push_back((i, slot));
                    continue;
                }
                Ok(Some(r)) => Ok(r),
                Err(e) => Err(e),
            };
            results.lock().unwrap_or_else(PoisonError::into_inner)[i] = Some(done);
            open.fetch_sub(1, Ordering::Release);
        }
    };
    rayon::scope(|s| {
        for _ in 1..rayon::current_num_threads() {
            s.spawn(|_| work());
        }
        work();
    });
    results
        .into_inner()
        .unwrap_or_else(PoisonError::into_inner)
        .into_iter()
        .map(|r| match r {
            Some(r) => r.map(|r| vec![r]),
            // The threads stop only once every slot has its result.
            None => Err(TrainError::Game("a slot's rollout did not finish".into())),
        })
        .collect()
}

/// Wall-clock nanoseconds this process has spent in HGR's rollouts (the slots' games and
/// episodes, and on MPI their exchange), for `trainer train`'s closing line: the part of a
/// run that splits over MPI ranks (docs/cluster.md).
pub static ROLLOUT_NANOS: std::sync::atomic::AtomicU64 = std::sync::atomic::AtomicU64::new(0);

/// Appends the PPO targets of a sequence of whole episodes (GAE with `ppo`'s γ and λ; the
/// sequence ends an episode, so nothing is bootstrapped).
fn push_episode_targets<I>(steps: &[Sample<I>], ppo: &PpoConfig, out: &mut Vec<Target>) {
    let n = steps.len();
    let (mut rewards, mut values, mut dones) = (
        Vec::with_capacity(n),
        Vec::with_capacity(n),
        Vec::with_capacity(n),
    );
    for s in steps {
        rewards.push(s.reward);
        values.push(s.value);
        dones.push(s.done);
    }
    let (mut adv, mut ret) = (vec![0.0; n], vec![0.0; n]);
    ppo::gae(
        &rewards,
        &values,
        &dones,
        0.0,
        ppo.gamma,
        ppo.gae_lambda,
        &mut adv,
        &mut ret,
    );
    for (k, s) in steps.iter().enumerate() {
        out.push(ppo_target(s.logp, adv[k], ret[k]));
    }
}

/// A PPO sample's target.
pub(crate) fn ppo_target(logp_old: f32, advantage: f32, ret: f32) -> Target {
    Target {
        logp_old,
        advantage,
        ret,
        w_ppo: 1.0,
        w_bc: 0.0,
    }
}

/// Zeroes the input columns a map of `used` values never uses, so the capacity-sized
/// first layers hold exactly the exported weights.
pub(crate) fn clear_unused_columns<const IN: usize, const OUT: usize>(
    layer: &mut Linear<IN, OUT>,
    used: usize,
) {
    let start = used.min(IN) * OUT;
    layer.as_mut_slice()[start..].fill(0.0);
}

/// The checkpoint payload of an HGR run: everything [`HgrTrainer::iterate`] reads. Whole
/// games and whole episodes per iteration leave no environment state in flight between
/// iterations, and observation buffers are scratch, so neither is saved.
#[derive(Debug, serde::Serialize, serde::Deserialize)]
#[serde(bound = "")]
struct HgrCheckpoint<E: HgrEnv> {
    /// The run's config, to refuse a checkpoint of another run.
    seed: u64,
    total_steps: u64,
    env: E::ConfigFile,
    hgr: settings::HgrSettings,
    /// The networks' tensors in [`crate::engine::grad::Tensors`] order.
    monitor: Vec<Vec<f32>>,
    student: Vec<Vec<f32>>,
    teacher: Vec<Vec<f32>>,
    /// RMSProp's running means, in the same orders.
    monitor_opt: Vec<Vec<f32>>,
    student_opt: Vec<Vec<f32>>,
    teacher_opt: Vec<Vec<f32>>,
    /// The updates' shuffle stream, `(state, inc)`.
    rng: (u64, u64),
    slots: Vec<E::SlotFile>,
    iteration: u64,
    global_step: u64,
    /// The latest evaluation, reported again until the next.
    last_eval: Option<E::Eval>,
    /// The agent of the best evaluation (`deploy_best`).
    best: Option<BestAgent>,
}

impl<E: HgrEnv> HgrTrainer<E> {
    /// The name of this environment's HGR checkpoints.
    pub const ALGO: &'static str = E::ALGO;

    /// Everything needed to continue bit for bit ([`crate::run`]'s envelope around a
    /// postcard payload).
    pub fn checkpoint(&self) -> anyhow::Result<Vec<u8>> {
        E::trainer_checkpoint(self)
    }

    /// [`HgrTrainer::checkpoint`]'s body, compiled through [`compiled_here`].
    pub(crate) fn checkpoint_generic(&self) -> anyhow::Result<Vec<u8>> {
        let ck = HgrCheckpoint::<E> {
            seed: self.cfg.seed,
            total_steps: self.cfg.total_steps,
            env: E::config_file(&self.cfg.env),
            hgr: settings::HgrSettings::from(&self.cfg),
            monitor: tensors_of(&*self.monitor),
            student: tensors_of(&self.student),
            teacher: tensors_of(&*self.teacher),
            monitor_opt: self.monitor_opt.state().to_vec(),
            student_opt: self.student_opt.state().to_vec(),
            teacher_opt: self.teacher_opt.state().to_vec(),
            rng: self.rng.to_parts(),
            slots: self.slots.iter().map(E::slot_file).collect(),
            iteration: self.iteration,
            global_step: self.global_step,
            last_eval: self.last_eval,
            best: self.best.clone(),
        };
        crate::run::encode(E::ALGO, &ck)
    }

    /// The student and φ of another HGR run's checkpoint (`bytes`) on this environment, for a
    /// run with `cfg` that fine-tunes a pretrained student (`student_from` in the run
    /// config). The source must have the same target encoder and fit
    /// ([`HgrEnv::student_fits`]: on MazeBase a map of the same size; its task may differ).
    /// Errors name the mismatch.
    pub fn pretrained_student(
        cfg: &HgrConfig<E::Config>,
        bytes: &[u8],
    ) -> Result<E::Student, String> {
        let (saved, student) = Self::checkpoint_student(bytes)?;
        E::student_fits(&saved, cfg)?;
        if saved.encoder != cfg.encoder {
            return Err(format!(
                "its student uses the {:?} encoder, this run's hgr.encoder is {:?}",
                saved.encoder, cfg.encoder
            ));
        }
        Ok(student)
    }

    /// Replaces the student and φ with [`HgrTrainer::pretrained_student`]'s and restarts
    /// their optimiser.
    pub fn load_student(&mut self, bytes: &[u8]) -> Result<(), String> {
        self.student = Self::pretrained_student(&self.cfg, bytes)?;
        self.begin_finetuning();
        Ok(())
    }

    /// The student of a checkpoint and the config it was saved with (for `student_from`).
    fn checkpoint_student(bytes: &[u8]) -> Result<(HgrConfig<E::Config>, E::Student), String> {
        let ck: HgrCheckpoint<E> = crate::run::decode(bytes, E::ALGO)?;
        let env = E::config_of(&ck.env).map_err(|e| format!("checkpoint: {e}"))?;
        let saved = ck.hgr.to_config(env, ck.seed, ck.total_steps);
        let mut student = E::init(&saved, &mut Pcg32::new(0, 0)).1;
        load_tensors(&mut student, &ck.student, "student")?;
        Ok((saved, student))
    }

    /// The run `checkpoint` saved, for `cfg` (which must be the config it was saved with).
    /// A corrupt checkpoint, one of another algorithm or run, or one whose shapes, streams
    /// or counters are impossible, is an error saying which.
    pub fn restore(cfg: HgrConfig<E::Config>, bytes: &[u8]) -> Result<Self, String> {
        E::trainer_restore(cfg, bytes)
    }

    /// [`HgrTrainer::restore`]'s body, compiled through [`compiled_here`].
    pub(crate) fn restore_generic(cfg: HgrConfig<E::Config>, bytes: &[u8]) -> Result<Self, String> {
        let ck: HgrCheckpoint<E> = crate::run::decode(bytes, E::ALGO)?;
        let env = E::config_of(&ck.env).map_err(|e| format!("checkpoint: {e}"))?;
        let saved = ck.hgr.to_config(env, ck.seed, ck.total_steps);
        crate::run::check_same_run(&saved, &cfg)?;
        let mut t = HgrTrainer::<E>::new(cfg)?;
        load_tensors(&mut *t.monitor, &ck.monitor, "monitor")?;
        load_tensors(&mut t.student, &ck.student, "student")?;
        load_tensors(&mut *t.teacher, &ck.teacher, "teacher")?;
        for (opt, state, what) in [
            (&mut t.monitor_opt, ck.monitor_opt, "monitor"),
            (&mut t.student_opt, ck.student_opt, "student"),
            (&mut t.teacher_opt, ck.teacher_opt, "teacher"),
        ] {
            opt.set_state(state)
                .map_err(|e| format!("checkpoint {what} optimiser: {e}"))?;
        }
        t.rng =
            Pcg32::from_parts(ck.rng.0, ck.rng.1).map_err(|e| format!("checkpoint PRNG: {e}"))?;
        if ck.slots.len() != t.slots.len() {
            return Err(format!(
                "checkpoint has {} environments, the config {}",
                ck.slots.len(),
                t.slots.len()
            ));
        }
        for (i, (slot, saved)) in t.slots.iter_mut().zip(ck.slots).enumerate() {
            E::set_slot(&t.cfg, slot, saved, i)?;
        }
        if (ck.iteration == 0) != (ck.global_step == 0) {
            return Err(format!(
                "checkpoint counters disagree: {} iterations and {} steps",
                ck.iteration, ck.global_step
            ));
        }
        if let Some(e) = &ck.last_eval {
            E::check_eval(e)?;
        }
        if ck.last_eval.is_none() != (ck.iteration == 0) {
            return Err("checkpoint has iterations without an evaluation, or the reverse".into());
        }
        if let Some(b) = &ck.best {
            if !t.cfg.deploy_best {
                return Err("checkpoint keeps a best agent, but deploy_best is off".into());
            }
            if !b.score.is_finite() || b.global_step > ck.global_step {
                return Err(format!(
                    "checkpoint's best agent (score {} at step {}) is impossible at step {}",
                    b.score, b.global_step, ck.global_step
                ));
            }
            E::check_blob(&b.blob).map_err(|e| format!("checkpoint's best agent blob: {e}"))?;
        } else if t.cfg.deploy_best && ck.last_eval.is_some() {
            return Err("checkpoint has evaluations but no best agent".into());
        }
        t.iteration = ck.iteration;
        t.global_step = ck.global_step;
        t.last_eval = ck.last_eval;
        t.best = ck.best;
        Ok(t)
    }
}

impl<E: HgrEnv> crate::run::Algorithm for HgrTrainer<E> {
    fn name(&self) -> &'static str {
        E::ALGO
    }

    /// The iteration's row (an evaluation runs after the first iteration, so the
    /// evaluation columns have a value in every row).
    fn iterate(&mut self) -> Result<Row, TrainError> {
        HgrTrainer::iterate(self).map(|s| E::row(&s))
    }

    fn global_step(&self) -> u64 {
        self.global_step
    }

    fn checkpoint(&self) -> anyhow::Result<Vec<u8>> {
        HgrTrainer::checkpoint(self)
    }

    /// The deployed agent: teacher + student + φ in the runtime's blob format; with
    /// `deploy_best`, the best evaluation's.
    fn export_blob(&self) -> anyhow::Result<Option<Vec<u8>>> {
        use anyhow::Context;
        if let Some((_, _, blob)) = self.best_agent() {
            return Ok(Some(blob.to_vec()));
        }
        let blob = HgrTrainer::export_blob(self).context("could not encode the HGR agent")?;
        Ok(Some(blob))
    }

    fn blob_note(&self) -> Option<String> {
        self.best_agent().map(|(score, step, _)| {
            format!(
                "agent.blob is the agent of the best evaluation: {} {score:.3} at step {step} (hgr.deploy_best)",
                E::SCORE
            )
        })
    }

    fn learned(&self) -> Vec<&[f32]> {
        crate::run::learned_of(
            [
                self.monitor.tensors(),
                self.student.tensors(),
                self.teacher.tensors(),
            ],
            [&self.monitor_opt, &self.student_opt, &self.teacher_opt],
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A slot of `pieces` pieces that records which of them ran, in what order.
    #[derive(Debug)]
    struct Counter {
        pieces: usize,
        ran: Vec<usize>,
        fail_at: Option<usize>,
    }

    fn part(c: &mut Counter) -> Result<Option<Vec<usize>>, TrainError> {
        let k = c.ran.len();
        if c.fail_at == Some(k) {
            return Err(TrainError::Game(format!("piece {k} failed")));
        }
        c.ran.push(k);
        Ok((c.ran.len() == c.pieces).then(|| c.ran.clone()))
    }

    fn counters() -> Vec<Counter> {
        [1usize, 7, 3, 20, 2, 5, 1, 9]
            .iter()
            .map(|&pieces| Counter {
                pieces,
                ran: Vec::new(),
                fail_at: None,
            })
            .collect()
    }

    fn on(threads: usize, slots: &mut [Counter]) -> Vec<Result<Vec<Vec<usize>>, TrainError>> {
        rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .unwrap()
            .install(|| interleave_slots(slots, part))
    }

    #[test]
    fn interleaved_slots_run_every_piece_in_order_and_answer_in_slot_order() {
        for threads in [1, 2, 3, 8] {
            let mut slots = counters();
            let results = on(threads, &mut slots);
            assert_eq!(results.len(), slots.len());
            for (slot, result) in slots.iter().zip(results) {
                let want: Vec<usize> = (0..slot.pieces).collect();
                assert_eq!(result.unwrap(), vec![want.clone()], "{threads} threads");
                assert_eq!(slot.ran, want);
            }
        }
    }

    #[test]
    fn an_interleaved_slots_error_stops_that_slot_only() {
        let mut slots = counters();
        slots[3].fail_at = Some(4);
        let results = on(2, &mut slots);
        for (i, (slot, result)) in slots.iter().zip(results).enumerate() {
            if i == 3 {
                let err = result.unwrap_err().to_string();
                assert!(err.contains("piece 4 failed"), "{err}");
                assert_eq!(slot.ran, vec![0, 1, 2, 3]);
            } else {
                assert_eq!(result.unwrap().len(), 1);
                assert_eq!(slot.ran.len(), slot.pieces);
            }
        }
    }
}
