//! HGR on MazeBase: pretraining by the monitor–student game (Algorithm 1, [`crate::algo::game`])
//! and fine-tuning with the teacher (Algorithm 2), with the paper's switches.
//!
//! - **Pretraining**: every environment plays whole games each iteration; the monitor is
//!   trained with PPO on its decisions (entropy β = 0.01, its return crossing rounds with the
//!   round discount), the student and φ jointly on the student's decisions plus the
//!   imitation samples (α1 = 0.03) of the monitor's moves toward the same target.
//! - **Fine-tuning**: every environment plays whole task episodes; the teacher proposes a
//!   code every T_Tea steps (a Gaussian sample mapped by `clip(0.3·a, −1, 1)·5`), the student
//!   acts on it; the teacher learns from the summed external reward of its macro-steps and
//!   the student from the external reward of its steps.
//! - **Switches**: relay and penalty (in [`GameConfig`]; both off is HSP), `pretrain = false`
//!   (teacher and student from scratch), `finetune = false` (the pretrained student driven by
//!   random codes: nothing is trained after pretraining).
//! - **Evaluation** ([`HgrTrainer::evaluate`]): the deployed agent (teacher + student + φ)
//!   is exported as a weight blob, loaded into `hgr-runtime` and run as deployed (the
//!   teacher's mean, the student's most likely action among those that can change the
//!   state: `hgr_runtime::maze::Decoding::Effective`) on seeds never used in training; that
//!   success rate is `eval/success_rate`, and with the plain argmax
//!   `eval/greedy_success_rate`.
//!
//! Whole games and whole episodes per iteration mean that between iterations no episode is
//! in flight: the run's state is the networks, optimisers, PRNG streams and counters.
pub mod ant;
use std::time::Instant;

use hgr_core::heads;
use hgr_core::maze::{self, Action, ActiveIndices, State};
use hgr_core::nn::Linear;
use hgr_core::policy::{EncoderForm, MonitorActs, Obs, StudentActs, TeacherActs, code_from_action};
use hgr_core::rng::Pcg32;
use rayon::prelude::*;

use crate::algo::game::{Decision, GameConfig, GameRecord, GameRunner, Players};
use crate::engine::grad::{load_tensors, tensors_of};
use crate::engine::loss::{self, Target};
use crate::engine::optim::RmsProp;
use crate::engine::ppo::{self, PpoConfig, TrainError, UpdateStats};
use crate::nets::maze::{
    self as maze_nets, CODE, Goal, MazeMonitor, MazeTeacher, MonitorInput, SparseObs, StudentInput,
    StudentModel, TeacherInput,
};
use crate::run::metrics::Row;

pub use hgr_core::maze::TRAINING_SEED_BIT;

/// Environments per parallel task (fixed, so sums do not depend on the thread count).
const ENV_GROUP: usize = 4;

/// The function inside a [`CodeMap`].
pub type CodeFn = dyn Fn(&[f32; CODE], &[f32; CODE]) -> [f32; CODE] + Send + Sync;

/// A map applied to every code the teacher proposes in fine-tuning, before the student acts
/// on it: `map(proposed, φ(s_t))`. HRAC ([`crate::algo::hrac`]) projects the proposal onto the
/// k-step adjacent region of the current state with it. The teacher still learns from its
/// raw action: the map is part of its environment.
#[derive(Clone)]
pub struct CodeMap(pub std::sync::Arc<CodeFn>);

impl std::fmt::Debug for CodeMap {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str("CodeMap(..)")
    }
}

/// How fine-tuning trains the student on the task's reward (its other PPO and RMSProp
/// settings are `student_ppo`'s). The paper says only that "an external reward is used to
/// fine-tune teacher's policy and train student"; the entropy bonus and the advantage
/// normalisation decide whether that sharpens the pretrained student or unlearns it,
/// because the task reward is rare (1–2% of Task 3 9×9 episodes when fine-tuning
/// begins). With the pretraining's settings (entropy 0.01, normalised advantages, and the
/// teacher's entropy bonus) the student unlearns its pretraining and Task 3 9×9 ends at
/// 9% ± 1% eval at 50 M steps; with no entropy bonus and raw advantages (and none for the
/// teacher) at 49% ± 25% with 2 episodes per update, 84% ± 2% with 4 (3 seeds); with
/// today's defaults (a bonus of 0.001, the teacher at log-std −3) 0.929 ± 0.084 (9 seeds;
/// the README's learning curves).
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct StudentFinetune {
    /// Entropy bonus of the student's fine-tuning updates (0.001, a tenth of pretraining's;
    /// the paper gives one only to the monitor, β). With no task reward in a batch the bonus
    /// is the only signal left: at 0.01 (with normalised advantages) it flattens the
    /// pretrained policy, and at 0.003 fine-tuning is slow (Task 3 9×9, seeds 1–6, eval
    /// 0.02–0.60 at 31 M steps). At 0 the student's entropy can collapse while the task
    /// reward is still rare: with the quiet teacher (`HgrConfig::teacher_log_std` −3) seed
    /// 2's fell from 0.8 to 0.1 in the first 2 M steps of fine-tuning, and its deployed
    /// agent ended at 0.385. 0.001 keeps it from that and learns the task fastest.
    pub ent_coef: f32,
    /// Normalise the student's advantages per minibatch (off). In a batch without a
    /// success the advantages are only the value head's errors; normalised to unit size,
    /// that noise becomes full-size policy updates.
    pub norm_adv: bool,
    /// Discount of the student's task return in fine-tuning (0.99, as in pretraining). The
    /// deployed student acts greedily, and a greedy memoryless policy whose best action in
    /// some state changes nothing (a move into a wall, `pick` off the key) stays there for
    /// the rest of the episode; most failed Task 3 9×9 evaluation episodes end that way, and
    /// a shorter horizon makes a wasted step cost more. It did not pay on the whole: 3 seeds
    /// × 50 M steps, greedy success on 1000 unseen layouts 0.777 ± 0.027 with 0.95 against
    /// 0.845 ± 0.022 with 0.99 (fine-tuning one pretrained student with 0.95 had looked
    /// better, 0.924 and 0.861 against 0.828, on two seeds).
    pub gamma: f32,
    /// Softmax temperature τ of the student at the start of fine-tuning (1): in fine-tuning
    /// it samples from, and PPO trains, `softmax(logits / τ)`; pretraining keeps τ = 1.
    /// The deployed student is greedy, which no τ changes — but the greedy agent is what
    /// counts, and it trails the sampling one (a greedy memoryless policy whose best action
    /// somewhere changes nothing repeats it to the end of the episode, while sampling walks
    /// out, so training hardly sees those states). A colder τ late in fine-tuning makes the
    /// policy that PPO trains act, and get stuck, more like the greedy one.
    pub temperature: f32,
    /// τ at the end of fine-tuning (1), linear in the fine-tuning steps from
    /// `temperature`. Fine-tuning one 20 M-step pretrained student for 30 M steps, greedy
    /// success on 1000 unseen Task 3 9×9 layouts over fine-tuning seeds 12 / 11 / 13: τ 1
    /// throughout 0.828 / 0.777 / 0.773, 1 → 0.3 0.883 / 0.844 / 0.829, 0.7 throughout
    /// 0.912 / 0.843 / 0.811 (0.5 throughout: 0.837 on seed 12). But over 3 whole 50 M-step
    /// runs (seeds 1–3) 1 → 0.3 gave 0.801 / 0.765 / 0.821 against 0.832 / 0.826 / 0.876
    /// with τ 1, so the default stays 1.
    pub temperature_end: f32,
    /// Start fine-tuning with the student's value head at zero (off). Pretraining trained
    /// it to predict the game's return (reaching the monitor's target), which the task's
    /// return is not: at the switch the head predicts about 0.3 where the task pays 0, so
    /// every step of the first updates has an advantage near −0.3 (policy loss 0.32, KL
    /// 0.035 in the first update). Zeroing the head removes that, but the first update still
    /// moves the policy (KL 0.09) through the restarted optimiser (below), and over 3 seeds
    /// × 50 M steps it did not pay: greedy success on 1000 unseen Task 3 9×9 layouts
    /// 0.746 / 0.725 / 0.961 against 0.803 / 0.803 / 0.810 (seeds 2, 5, 6).
    pub fresh_value: bool,
    /// Restart the student's RMSProp when fine-tuning begins (on; see
    /// [`HgrTrainer::load_student`]). A fresh running mean makes the first steps about
    /// lr/√(1 − α) ≈ 7·lr in every weight with any gradient at all, so the first update
    /// moves the pretrained policy a long way on the rare task reward's noise; keeping
    /// the game's running mean makes that update tiny (KL 0.0002 instead of 0.09, with
    /// `fresh_value`). It did not pay either: with `fresh_value`, 0.768 / 0.650 / 0.902
    /// over the same seeds. Off only works on a run's own pretraining: `--student-from`
    /// takes weights, not the optimiser.
    pub restart_optimizer: bool,
    /// GAE λ of the student's advantages in fine-tuning (0.95, as in pretraining). On
    /// Task 3 9×9 (50 M steps, seeds 1–3, pretraining shared bit for bit with the default
    /// runs) 0.99 and 1.0 learn far more slowly (eval 0.08–0.17 at 34 M against 0.25–0.46),
    /// 0.9 splits the seeds (deployed 0.32–0.96 over six), 0.8 unlearns the student.
    pub gae_lambda: f32,
    /// The student's learning rate in fine-tuning, as a multiple of `student_ppo.lr` (1).
    /// At 2 the first fine-tuning updates unlearn the pretrained student (reach 0.61 →
    /// 0.08 within 2 M steps, no success after); at 0.5 the task is learned more slowly
    /// (eval 0.25–0.48 at 42 M against 0.60–0.82), and the reach falls as fast.
    pub lr_scale: f32,
    /// PPO passes over each fine-tuning batch of the student (0: `student_ppo.epochs`).
    /// 8 deployed 0.389 / 0.748 / 0.920 against 0.903 / 0.803 / 0.941 with 4.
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

/// Every setting of an HGR run on MazeBase. Defaults are the paper's where it gives them.
#[derive(Debug, Clone, PartialEq)]
pub struct HgrConfig {
    /// Map and task (the task is only used by fine-tuning and evaluation).
    pub maze: maze::Config,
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
    /// Steps between teacher decisions, T_Tea (paper: T_Tea = T_M = 5).
    pub t_teacher: usize,
    /// Teacher decisions per episode (8; the episode's step limit is T_Tea × this).
    pub teacher_decisions: usize,
    /// Initial log-std of the teacher's Gaussian over raw actions, every component (−3).
    /// A raw action a becomes the code clip(0.3·a, −1, 1)·5, so at 0 a fresh teacher's
    /// codes are noise of std 1.5 in every component around a mean near 0, and at −3 of
    /// std 0.075. On Task 3 9×9 the teacher does not learn useful subgoals (README, "Why
    /// fine-tuning is slow"): the student learns the task alone, and the teacher's noise
    /// is noise in the student's input. A quiet teacher lets it learn faster (seeds 1–6,
    /// eval at 35 M steps 0.41 at 0, 0.67 at −1), but with no entropy bonus for the student
    /// one seed in six then stalls (seed 2 deployed 0.803 at 0, 0.691 at −1, 0.421 at −2,
    /// 0.385 at −3); with `student_finetune.ent_coef` 0.001 none of the six does (deployed
    /// 0.967–0.982; seeds 7–9, run after the choice, 0.813 / 0.965 / 0.830; README,
    /// "Learning curves on Task 3 9×9").
    pub teacher_log_std: f32,
    /// Episodes per environment per fine-tuning iteration (4: with 64 environments, 256
    /// episodes, 10,240 student steps and 2,048 teacher decisions per update). The task
    /// reward is rare when fine-tuning begins (1–2% of Task 3 9×9 episodes), and a
    /// smaller batch holds too few successes for its updates to be more than noise: from
    /// one 20 M-step pretrained student, 10 M fine-tuning steps gave eval 0.145 / 0.080 (two
    /// seeds) with 2, 0.340 with 4, 0.300 / 0.210 with 8 and 0.085 with 16.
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
}

impl HgrConfig {
    /// The pretraining budget when none is given: 40% of `total_steps`.
    pub fn default_pretrain_steps(total_steps: u64) -> u64 {
        total_steps / 5 * 2
    }

    /// The paper's settings for a map and task, with `total_steps` of which 40% pretrain.
    pub fn new(maze: maze::Config, seed: u64, total_steps: u64) -> Self {
        HgrConfig {
            maze,
            seed,
            num_envs: 64,
            total_steps,
            pretrain_steps: Self::default_pretrain_steps(total_steps),
            game: GameConfig::default(),
            games_per_iteration: 2,
            imitation: 0.03,
            pretrain: true,
            finetune: true,
            finetune_student: true,
            student_finetune: StudentFinetune::default(),
            t_teacher: 5,
            teacher_decisions: 8,
            teacher_log_std: -3.0,
            episodes_per_iteration: 4,
            monitor_ppo: PpoConfig {
                ent_coef: 0.01,
                ..PpoConfig::default()
            },
            student_ppo: PpoConfig::default(),
            // No entropy bonus (the paper gives one only to the monitor): the teacher's is
            // a Gaussian's, unbounded, and its codes are clipped to [−5, 5], so a bonus
            // widens the Gaussian without limit (11 → 37 nats in 10 M steps of Task 3 9×9)
            // and the codes become random corners of the box.
            teacher_ppo: PpoConfig {
                ent_coef: 0.0,
                ..PpoConfig::default()
            },
            eval_every: 10,
            eval_episodes: 200,
            eval_seed_offset: 0,
            deploy_best: true,
            encoder: EncoderForm::TargetOnly,
        }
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

    /// Checks every value, naming the first bad one by its field path (`num_envs`,
    /// `game.penalty`, `student_ppo.lr`), so a config file can prefix its section.
    pub fn validate(&self) -> Result<(), String> {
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
                 where the training layouts are",
                self.eval_seed_offset,
                self.eval_seed_offset,
                self.eval_seed_offset,
                self.eval_episodes
            ));
        }
        if self.episode_steps() > usize::from(u16::MAX) {
            return Err(format!(
                "teacher_decisions {}: t_teacher × teacher_decisions = {} steps is too long an \
                 episode (at most {})",
                self.teacher_decisions,
                self.episode_steps(),
                u16::MAX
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
        self.game.validate().map_err(|e| format!("game.{e}"))?;
        maze::Config::with_task(self.maze.width(), self.maze.height(), self.maze.task())
            .and_then(|c| c.with_step_limit(self.episode_steps() as u16))
            .map_err(|e| {
                format!(
                    "teacher_decisions {}: an episode of t_teacher × teacher_decisions = {} \
                     steps is not a valid step limit: {e}",
                    self.teacher_decisions,
                    self.episode_steps()
                )
            })?;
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
        Ok(())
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

/// Statistics of one iteration.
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
    /// that completed the task.
    pub success_rate: f64,
    /// Pretraining: fraction of rounds that fired the auxiliary penalty.
    pub penalty_rate: f64,
    /// Pretraining: fraction of rounds that started from a relayed state.
    pub relay_rate: f64,
    /// Mean episode reward (fine-tuning).
    pub episode_reward: f64,
    /// Steps per second of this iteration, updates included (evaluation excluded).
    pub sps: f64,
    /// `eval/success_rate`: the latest evaluation of the deployed agent on unseen seeds
    /// ([`HgrTrainer::evaluate`]), carried forward between evaluations.
    pub eval_success_rate: f64,
    /// `eval/greedy_success_rate`: the same evaluation with the student's plain argmax over
    /// all actions (`hgr-run eval --decoding greedy`), which can repeat a move that changes
    /// nothing; the paper's greedy agent, for comparison.
    pub eval_greedy_success_rate: f64,
    /// `eval/reach_rate` and `eval/oracle_success_rate`: the student measured with a
    /// planner in the teacher's place ([`crate::algo::oracle`]), on the same seeds and at the same
    /// times as `eval/success_rate`.
    pub oracle: crate::algo::oracle::OracleReport,
}

impl HgrStats {
    /// The metrics row (same columns in both stages).
    pub fn row(&self) -> Row {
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
        let m = &self.monitor;
        row.extend([
            ("monitor/losses/policy", m.policy),
            ("monitor/losses/value", m.value),
            ("monitor/losses/entropy", m.entropy),
        ]);
        let t = &self.teacher;
        row.extend([
            ("teacher/losses/policy", t.policy),
            ("teacher/losses/value", t.value),
            ("teacher/losses/entropy", t.entropy),
            ("charts/SPS", self.sps),
            ("charts/success_rate", self.success_rate),
            ("charts/episode_reward", self.episode_reward),
            ("game/penalty_rate", self.penalty_rate),
            ("game/relay_rate", self.relay_rate),
            ("eval/success_rate", self.eval_success_rate),
            ("eval/reach_rate", self.oracle.reach_rate),
            ("eval/oracle_success_rate", self.oracle.oracle_success_rate),
            ("eval/greedy_success_rate", self.eval_greedy_success_rate),
        ]);
        row
    }
}

/// One environment slot: the game runner (pretraining), the task state (fine-tuning) and
/// the policy-sampling stream.
#[derive(Debug, Clone)]
struct Slot {
    runner: GameRunner,
    rng: Pcg32,
    obs: ActiveIndices,
}

/// An HGR run in progress.
#[derive(Debug)]
pub struct HgrTrainer {
    cfg: HgrConfig,
    monitor: Box<MazeMonitor>,
    monitor_opt: RmsProp,
    student: StudentModel,
    student_opt: RmsProp,
    teacher: Box<MazeTeacher>,
    teacher_opt: RmsProp,
    /// The PPO updates' gradient buffers, kept between updates.
    monitor_buffers: ppo::UpdateBuffers<MazeMonitor>,
    student_buffers: ppo::UpdateBuffers<StudentModel>,
    teacher_buffers: ppo::UpdateBuffers<MazeTeacher>,
    slots: Vec<Slot>,
    rng: Pcg32,
    iteration: u64,
    global_step: u64,
    /// The latest evaluation (none before the first iteration).
    last_eval: Option<EvalFigures>,
    /// The agent of the best evaluation so far (`deploy_best`).
    best: Option<BestAgent>,
    /// The teacher's code map in fine-tuning (none: the code is used as proposed).
    code_map: Option<CodeMap>,
}

/// The figures of one evaluation, reported again until the next.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
struct EvalFigures {
    success_rate: f64,
    reach_rate: f64,
    oracle_success_rate: f64,
    greedy_success_rate: f64,
}

/// [`HgrTrainer::evaluate`] of an exported agent's `blob`.
fn evaluate_blob(
    blob: &[u8],
    episodes: u64,
    seed_offset: u64,
    decoding: hgr_runtime::maze::Decoding,
) -> Result<f64, hgr_runtime::Error> {
    let mut agent = RuntimeAgent::boxed();
    agent.load(blob)?;
    // The same function `hgr-run eval` calls, so the two figures are one figure.
    let seeds: Vec<u64> = (0..episodes)
        .map(|i| seed_offset.wrapping_add(i) & !TRAINING_SEED_BIT)
        .collect();
    // Blocks of seeds in parallel, their episode and success counts added (integers: the
    // same figure as one call over every seed).
    let agent = &*agent;
    let parts: Vec<Result<hgr_runtime::maze::MazeEval, hgr_runtime::Error>> = seeds
        .par_chunks(crate::algo::oracle::EVAL_BLOCK)
        .map(|block| {
            crate::engine::simd::widest(
                #[inline(always)]
                || hgr_runtime::maze::evaluate(agent, None, decoding, block.iter().copied()),
            )
        })
        .collect();
    let mut eval = hgr_runtime::maze::MazeEval::default();
    for part in parts {
        let part = part?;
        eval.episodes += part.episodes;
        eval.successes += part.successes;
        eval.total_reward += part.total_reward;
    }
    Ok(eval.success_rate())
}

/// The runtime's agent for the trainer's MazeBase networks.
type RuntimeAgent =
    hgr_runtime::Agent<{ maze_nets::OBS_CAP }, { maze_nets::HIDDEN }, CODE, { maze::N_ACTIONS }>;

/// The deployed agent of `deploy_best`: the blob of the best evaluation so far.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
struct BestAgent {
    /// Its `eval/success_rate`.
    success_rate: f64,
    /// The step it was evaluated at.
    global_step: u64,
    /// Its weight blob.
    blob: Vec<u8>,
}

/// Zeroes the input columns a map of `obs_len` values never uses, so the capacity-sized
/// first layers hold exactly the exported weights.
fn clear_unused_columns<const IN: usize, const OUT: usize>(
    layer: &mut Linear<IN, OUT>,
    used: usize,
) {
    let start = used.min(IN) * OUT;
    layer.as_mut_slice()[start..].fill(0.0);
}

impl HgrTrainer {
    /// A new run from `cfg.seed`.
    pub fn new(cfg: HgrConfig) -> Result<Self, String> {
        cfg.validate()?;
        let obs_len = cfg.maze.obs_len();
        let mut init = Pcg32::for_stream(cfg.seed, 0);
        let mut monitor = maze_nets::new_monitor(&mut init);
        // The monitor's time input is the capacity's last column: keep it, clear the rest.
        let time_column = monitor.l1.as_slice()[maze_nets::OBS_CAP * maze_nets::HIDDEN..].to_vec();
        clear_unused_columns(&mut monitor.l1, obs_len);
        monitor.l1.as_mut_slice()[maze_nets::OBS_CAP * maze_nets::HIDDEN..]
            .copy_from_slice(&time_column);
        let mut student = StudentModel::new(&mut init);
        clear_unused_columns(&mut student.phi.l1, obs_len);
        clear_unused_columns(&mut student.student.w1, obs_len);
        let mut teacher = maze_nets::new_teacher(&mut init);
        teacher.log_std = [cfg.teacher_log_std; maze_nets::CODE];
        clear_unused_columns(&mut teacher.l1, obs_len);
        let maze = cfg
            .maze
            .with_step_limit(cfg.episode_steps() as u16)
            .map_err(|e| e.to_string())?;
        let slots = (0..cfg.num_envs)
            .map(|i| Slot {
                runner: GameRunner::new(
                    cfg.game,
                    maze,
                    Pcg32::for_stream(cfg.seed, 1000 + i as u64),
                ),
                rng: Pcg32::for_stream(cfg.seed, 2 + i as u64),
                obs: ActiveIndices::new(),
            })
            .collect();
        Ok(HgrTrainer {
            monitor_opt: cfg.monitor_ppo.optimizer(&*monitor),
            student_opt: cfg.student_ppo.optimizer(&student),
            teacher_opt: cfg.teacher_ppo.optimizer(&*teacher),
            monitor_buffers: ppo::UpdateBuffers::default(),
            student_buffers: ppo::UpdateBuffers::default(),
            teacher_buffers: ppo::UpdateBuffers::default(),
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

    /// The student and φ of another HGR run's checkpoint (`bytes`), for a run with `cfg`
    /// that fine-tunes a pretrained student (`student_from` in the run config). The source
    /// must be on a map of the same size (the observation layout) with the same target
    /// encoder; its task may differ. Errors name the mismatch.
    pub fn pretrained_student(cfg: &HgrConfig, bytes: &[u8]) -> Result<StudentModel, String> {
        let ck: HgrCheckpoint = crate::run::decode(bytes, Self::ALGO)?;
        let (w, h) = (cfg.maze.width(), cfg.maze.height());
        if (ck.env.width, ck.env.height) != (w, h) {
            return Err(format!(
                "its map is {}x{}, this run's is {w}x{h} (the observation layouts differ)",
                ck.env.width, ck.env.height
            ));
        }
        let form = EncoderForm::from(ck.hgr.encoder);
        if form != cfg.encoder {
            return Err(format!(
                "its student uses the {form:?} encoder, this run's hgr.encoder is {:?}",
                cfg.encoder
            ));
        }
        let mut student = StudentModel::new(&mut Pcg32::new(0, 0));
        load_tensors(&mut student, &ck.student, "student")?;
        Ok(student)
    }

    /// Replaces the student and φ with [`HgrTrainer::pretrained_student`]'s and restarts
    /// their optimiser.
    pub fn load_student(&mut self, bytes: &[u8]) -> Result<(), String> {
        self.student = Self::pretrained_student(&self.cfg, bytes)?;
        self.begin_finetuning();
        Ok(())
    }

    /// The student's optimiser restarts between the stages, after this run's own
    /// pretraining as after [`HgrTrainer::load_student`] (RMSProp's running means belong
    /// to the game's gradients), so both ways of fine-tuning a pretrained student are one;
    /// `student_finetune.restart_optimizer` and `fresh_value` can change that.
    fn begin_finetuning(&mut self) {
        if self.cfg.finetune_student && self.cfg.student_finetune.fresh_value {
            self.student.student.v = Linear::ZERO;
        }
        if self.cfg.student_finetune.restart_optimizer {
            self.student_opt = self.cfg.student_ppo.optimizer(&self.student);
        }
    }

    /// The run's settings.
    pub fn config(&self) -> &HgrConfig {
        &self.cfg
    }

    /// Environment steps so far.
    pub fn global_step(&self) -> u64 {
        self.global_step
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

    /// Sets the map every teacher code goes through in fine-tuning ([`CodeMap`]). It is
    /// not part of the checkpoint: whoever sets it sets it again after a restore.
    pub fn set_code_map(&mut self, map: Option<CodeMap>) {
        self.code_map = map;
    }

    /// The student with φ.
    pub fn student(&self) -> &StudentModel {
        &self.student
    }

    /// The teacher.
    pub fn teacher(&self) -> &MazeTeacher {
        &self.teacher
    }

    /// The monitor.
    pub fn monitor(&self) -> &MazeMonitor {
        &self.monitor
    }

    /// The MazeBase spec of the deployed agent.
    pub fn spec(&self) -> Result<hgr_runtime::Spec, hgr_runtime::Error> {
        let m = &self.cfg.maze;
        hgr_runtime::Spec::new(
            hgr_runtime::Env::MazeBase {
                width: m.width() as u8,
                height: m.height() as u8,
                task: Some(m.task().number()),
            },
            self.cfg.encoder,
            maze_nets::HIDDEN,
            CODE,
            self.cfg.t_teacher as u32,
            1,
            maze::N_ACTIONS,
            &[],
        )
    }

    /// The agent `agent.blob` deploys: with `deploy_best`, the blob of the best evaluation
    /// so far with its `eval/success_rate` and step (none before the first evaluation);
    /// without, none (the last iteration's agent, [`HgrTrainer::export_blob`]).
    pub fn best_agent(&self) -> Option<(f64, u64, &[u8])> {
        self.best
            .as_ref()
            .map(|b| (b.success_rate, b.global_step, b.blob.as_slice()))
    }

    /// The weight blob of the current agent (φ, student, teacher), in the runtime's format.
    pub fn export_blob(&self) -> Result<Vec<u8>, hgr_runtime::Error> {
        crate::run::export::blob(
            &self.spec()?,
            &self.student.phi,
            &self.student.student,
            &self.teacher,
        )
    }

    /// `eval/success_rate`: the exported agent loaded into `hgr-runtime` and run as deployed
    /// (`Decoding::Effective`) for `episodes` layouts with seeds `seed_offset ..`, which training never uses (its
    /// layout seeds all have the top bit set).
    pub fn evaluate(&self, episodes: u64, seed_offset: u64) -> Result<f64, hgr_runtime::Error> {
        self.evaluate_with(
            episodes,
            seed_offset,
            hgr_runtime::maze::Decoding::Effective,
        )
    }

    /// [`HgrTrainer::evaluate`] with the student's actions picked by `decoding`
    /// (`Greedy`: `eval/greedy_success_rate`).
    pub fn evaluate_with(
        &self,
        episodes: u64,
        seed_offset: u64,
        decoding: hgr_runtime::maze::Decoding,
    ) -> Result<f64, hgr_runtime::Error> {
        evaluate_blob(&self.export_blob()?, episodes, seed_offset, decoding)
    }

    /// The student measured with a planner in the teacher's place ([`crate::algo::oracle`]): reach
    /// targets T_M optimal steps ahead within T_S steps, and task episodes with the
    /// planner's codes every T_Tea steps, on the layouts of seeds `seed_offset ..` (like
    /// [`HgrTrainer::evaluate`]).
    pub fn diagnose(
        &self,
        episodes: u64,
        seed_offset: u64,
    ) -> Result<crate::algo::oracle::OracleReport, hgr_core::Error> {
        let maze = self
            .cfg
            .maze
            .with_step_limit(self.cfg.episode_steps() as u16)?;
        let settings = crate::algo::oracle::OracleSettings {
            form: self.cfg.encoder,
            horizon: self.cfg.game.t_monitor,
            t_student: self.cfg.game.t_student,
            t_teacher: self.cfg.t_teacher,
        };
        let start = seed_offset & !TRAINING_SEED_BIT;
        let end = start.saturating_add(episodes).min(TRAINING_SEED_BIT);
        crate::algo::oracle::diagnose(&self.student, maze, settings, start..end)
    }

    /// Iterations run so far.
    pub fn iteration(&self) -> u64 {
        self.iteration
    }

    /// One iteration of the current stage; after the first, every `eval_every`-th and the
    /// last, also an evaluation ([`HgrStats::eval_success_rate`]).
    pub fn iterate(&mut self) -> Result<HgrStats, TrainError> {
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
        if self.iteration == 1
            || self.iteration.is_multiple_of(self.cfg.eval_every)
            || self.finished()
        {
            let blob = self
                .export_blob()
                .map_err(|e| TrainError::Game(format!("could not export the agent: {e}")))?;
            let (episodes, offset) = (self.cfg.eval_episodes, self.cfg.eval_seed_offset);
            let eval = |decoding| {
                evaluate_blob(&blob, episodes, offset, decoding)
                    .map_err(|e| TrainError::Game(format!("evaluation failed: {e}")))
            };
            let rate = eval(hgr_runtime::maze::Decoding::Effective)?;
            let greedy_rate = eval(hgr_runtime::maze::Decoding::Greedy)?;
            let oracle = self
                .diagnose(self.cfg.eval_episodes, self.cfg.eval_seed_offset)
                .map_err(|e| TrainError::Game(format!("oracle diagnostics failed: {e}")))?;
            self.last_eval = Some(EvalFigures {
                success_rate: rate,
                greedy_success_rate: greedy_rate,
                reach_rate: oracle.reach_rate,
                oracle_success_rate: oracle.oracle_success_rate,
            });
            if self.cfg.deploy_best && self.best.as_ref().is_none_or(|b| rate >= b.success_rate) {
                self.best = Some(BestAgent {
                    success_rate: rate,
                    global_step: self.global_step,
                    blob,
                });
            }
        }
        let last = self.last_eval;
        stats.eval_success_rate = last.map_or(f64::NAN, |e| e.success_rate);
        stats.eval_greedy_success_rate = last.map_or(f64::NAN, |e| e.greedy_success_rate);
        stats.oracle = crate::algo::oracle::OracleReport {
            reach_rate: last.map_or(f64::NAN, |e| e.reach_rate),
            oracle_success_rate: last.map_or(f64::NAN, |e| e.oracle_success_rate),
        };
        Ok(stats)
    }

    fn pretrain_iteration(&mut self) -> Result<HgrStats, TrainError> {
        let games = self.cfg.games_per_iteration;
        let form = self.cfg.encoder;
        let monitor = &*self.monitor;
        let student = &self.student;
        let records: Vec<Result<Vec<GameRecord>, TrainError>> = self
            .slots
            .par_chunks_mut(ENV_GROUP)
            .map(|slots| {
                slots
                    .iter_mut()
                    .map(|slot| {
                        let mut record = GameRecord::default();
                        let mut players = NetPlayers {
                            monitor,
                            student,
                            form,
                            rng: &mut slot.rng,
                            target_code: None,
                        };
                        crate::engine::simd::widest(
                            #[inline(always)]
                            || {
                                for _ in 0..games {
                                    slot.runner
                                        .play(&mut players, &mut record)
                                        .map_err(TrainError::Game)?;
                                }
                                Ok(record)
                            },
                        )
                    })
                    .collect()
            })
            .collect();

        let gamma_m = self.cfg.monitor_ppo.gamma;
        let (mut m_inputs, mut m_targets) = (Vec::new(), Vec::new());
        let (mut s_inputs, mut s_targets) = (Vec::new(), Vec::new());
        let (mut rounds, mut wins, mut penalties, mut relays, mut steps) =
            (0u64, 0u64, 0u64, 0u64, 0u64);
        for group in records {
            for rec in group? {
                steps += rec.decisions() as u64;
                for r in &rec.rounds {
                    rounds += 1;
                    wins += u64::from(r.success);
                    penalties += u64::from(r.penalised);
                    relays += u64::from(r.relayed);
                }
                // Monitor: one sequence per environment, games end their episodes.
                let rewards: Vec<f32> = rec.monitor.iter().map(|m| m.reward).collect();
                let values: Vec<f32> = rec.monitor.iter().map(|m| m.decision.value).collect();
                let discounts: Vec<f32> = rec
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
                    self.cfg.monitor_ppo.gae_lambda,
                    &mut adv,
                    &mut ret,
                );
                for (k, m) in rec.monitor.iter().enumerate() {
                    m_inputs.push(MonitorInput {
                        obs: m.obs,
                        time: m.time,
                        action: m.decision.action,
                    });
                    m_targets.push(ppo_target(m.decision.logp, adv[k], ret[k]));
                }
                // Student: each turn an episode.
                push_episode_targets(
                    &rec.student,
                    |s| (s.reward, s.decision.value, s.done, s.decision.logp),
                    &self.cfg.student_ppo,
                    &mut s_targets,
                );
                s_inputs.extend(rec.student.iter().map(|s| StudentInput {
                    obs: s.obs,
                    goal: Goal::target(form, s.target),
                    action: s.decision.action,
                }));
                if self.cfg.imitation > 0.0 {
                    for im in &rec.imitation {
                        s_inputs.push(StudentInput {
                            obs: im.obs,
                            goal: Goal::target(form, im.target),
                            action: im.action,
                        });
                        s_targets.push(Target {
                            w_ppo: 0.0,
                            w_bc: self.cfg.imitation,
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
            global_step: self.global_step,
            stage: Stage::Pretrain,
            student: student_stats,
            monitor: monitor_stats,
            teacher: UpdateStats::default(),
            success_rate: frac(wins),
            penalty_rate: frac(penalties),
            relay_rate: frac(relays),
            episode_reward: 0.0,
            sps: steps as f64,
            eval_success_rate: f64::NAN,
            eval_greedy_success_rate: f64::NAN,
            oracle: crate::algo::oracle::OracleReport::NONE,
        })
    }

    fn finetune_iteration(&mut self) -> Result<HgrStats, TrainError> {
        let cfg = &self.cfg;
        let episodes = cfg.episodes_per_iteration;
        let (t_teacher, train, form) = (cfg.t_teacher, cfg.finetune, cfg.encoder);
        let student = &self.student;
        let teacher = &*self.teacher;
        let code_map = self.code_map.as_ref();
        let mut student_ppo = cfg.student_finetune.ppo(&cfg.student_ppo);
        let pre = if cfg.pretrain { cfg.pretrain_steps } else { 0 };
        let budget = cfg.total_steps.saturating_sub(pre);
        let done = self.global_step.saturating_sub(pre);
        student_ppo.temperature = cfg
            .student_finetune
            .temperature_at(done as f64 / budget.max(1) as f64);
        let inv_temp = 1.0 / student_ppo.temperature;
        let results: Vec<Result<Vec<EpisodeBatch>, TrainError>> = self
            .slots
            .par_chunks_mut(ENV_GROUP)
            .map(|slots| {
                slots
                    .iter_mut()
                    .map(|slot| {
                        let mut batch = EpisodeBatch::default();
                        crate::engine::simd::widest(
                            #[inline(always)]
                            || {
                                for _ in 0..episodes {
                                    let state = slot.runner.fresh_state();
                                    run_episode(
                                        student, teacher, form, state, t_teacher, train, code_map,
                                        inv_temp, slot, &mut batch,
                                    )?;
                                }
                                Ok(batch)
                            },
                        )
                    })
                    .collect()
            })
            .collect();
        let (mut s_inputs, mut s_targets) = (Vec::new(), Vec::new());
        let (mut t_inputs, mut t_targets) = (Vec::new(), Vec::new());
        let (mut n_episodes, mut successes, mut reward, mut steps) = (0u64, 0u64, 0.0f64, 0u64);
        for group in results {
            for b in group? {
                n_episodes += b.episodes;
                successes += b.successes;
                reward += b.reward;
                steps += b.student.len() as u64;
                push_episode_targets(
                    &b.student,
                    |s| (s.reward, s.value, s.done, s.logp),
                    &student_ppo,
                    &mut s_targets,
                );
                s_inputs.extend(b.student.iter().map(|s| s.input));
                push_episode_targets(
                    &b.teacher,
                    |s| (s.reward, s.value, s.done, s.logp),
                    &cfg.teacher_ppo,
                    &mut t_targets,
                );
                t_inputs.extend(b.teacher.iter().map(|s| s.input));
            }
        }
        let (mut student_stats, mut teacher_stats) =
            (UpdateStats::default(), UpdateStats::default());
        if train {
            teacher_stats = ppo::update_with(
                &mut self.teacher_buffers,
                &mut *self.teacher,
                &mut self.teacher_opt,
                &t_inputs,
                &t_targets,
                &self.cfg.teacher_ppo,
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
            global_step: self.global_step,
            stage: Stage::Finetune,
            student: student_stats,
            monitor: UpdateStats::default(),
            teacher: teacher_stats,
            success_rate: per(successes as f64),
            penalty_rate: 0.0,
            relay_rate: 0.0,
            episode_reward: per(reward),
            sps: steps as f64,
            eval_success_rate: f64::NAN,
            eval_greedy_success_rate: f64::NAN,
            oracle: crate::algo::oracle::OracleReport::NONE,
        })
    }
}

/// Appends the PPO targets of a sequence of whole episodes (GAE with `ppo`'s γ and λ; the
/// sequence ends an episode, so nothing is bootstrapped). `parts` gives a step's reward,
/// value, end-of-episode flag and behaviour log-probability.
fn push_episode_targets<T>(
    steps: &[T],
    parts: impl Fn(&T) -> (f32, f32, bool, f32),
    ppo: &PpoConfig,
    out: &mut Vec<Target>,
) {
    let n = steps.len();
    let (mut rewards, mut values, mut dones) = (
        Vec::with_capacity(n),
        Vec::with_capacity(n),
        Vec::with_capacity(n),
    );
    for s in steps {
        let (r, v, d, _) = parts(s);
        rewards.push(r);
        values.push(v);
        dones.push(d);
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
        out.push(ppo_target(parts(s).3, adv[k], ret[k]));
    }
}

fn ppo_target(logp_old: f32, advantage: f32, ret: f32) -> Target {
    Target {
        logp_old,
        advantage,
        ret,
        w_ppo: 1.0,
        w_bc: 0.0,
    }
}

/// The networks as the game's players, sampling with one environment's stream.
struct NetPlayers<'a> {
    monitor: &'a MazeMonitor,
    student: &'a StudentModel,
    form: EncoderForm,
    rng: &'a mut Pcg32,
    /// The last target with its code φ(s*) (target-only form): a round's student steps
    /// share one target.
    target_code: Option<(SparseObs, [f32; CODE])>,
}

impl Players for NetPlayers<'_> {
    #[inline(always)]
    fn monitor(&mut self, obs: &[u16], time: f32) -> Result<Decision, String> {
        let mut acts = MonitorActs::ZERO;
        self.monitor
            .forward(Obs::Sparse(obs), time, &mut acts)
            .map_err(|e| e.to_string())?;
        decide(&acts.logits, acts.value, self.rng)
    }

    #[inline(always)]
    fn student(&mut self, obs: &[u16], target: &[u16]) -> Result<Decision, String> {
        let g = match &self.target_code {
            Some((cached, code))
                if self.form == EncoderForm::TargetOnly && cached.as_slice() == target =>
            {
                *code
            }
            _ => {
                let g = self
                    .student
                    .phi
                    .encode(self.form, Obs::Sparse(target), Obs::Sparse(obs))
                    .map_err(|e| e.to_string())?;
                if self.form == EncoderForm::TargetOnly {
                    self.target_code = SparseObs::new(target).map(|t| (t, g));
                }
                g
            }
        };
        let mut acts = StudentActs::ZERO;
        self.student
            .student
            .forward(Obs::Sparse(obs), &g, &mut acts)
            .map_err(|e| e.to_string())?;
        decide(&acts.logits, acts.value, self.rng)
    }
}

fn decide(logits: &[f32], value: f32, rng: &mut Pcg32) -> Result<Decision, String> {
    let a = heads::sample(logits, rng).map_err(|e| e.to_string())?;
    let action = a as u8;
    Ok(Decision {
        action,
        logp: loss::categorical_log_prob(logits, maze_nets::action_layout(), &[action]),
        value,
    })
}

/// A recorded step of the student in fine-tuning.
#[derive(Debug, Clone, Copy)]
struct FtStudentStep {
    input: StudentInput,
    logp: f32,
    value: f32,
    reward: f32,
    done: bool,
}

/// A recorded teacher macro-step.
#[derive(Debug, Clone, Copy)]
struct FtTeacherStep {
    input: TeacherInput,
    logp: f32,
    value: f32,
    reward: f32,
    done: bool,
}

/// One environment's fine-tuning episodes.
#[derive(Debug, Clone, Default)]
struct EpisodeBatch {
    student: Vec<FtStudentStep>,
    teacher: Vec<FtTeacherStep>,
    episodes: u64,
    successes: u64,
    reward: f64,
}

/// One task episode: the teacher proposes a code every `t_teacher` steps (or, when the
/// teacher is not trained, a uniformly random code), the student samples its actions on it.
#[allow(clippy::too_many_arguments)]
#[inline(always)]
fn run_episode(
    student: &StudentModel,
    teacher: &MazeTeacher,
    form: EncoderForm,
    mut state: State,
    t_teacher: usize,
    train_teacher: bool,
    code_map: Option<&CodeMap>,
    inv_temp: f32,
    slot: &mut Slot,
    batch: &mut EpisodeBatch,
) -> Result<(), TrainError> {
    let mut t_acts = TeacherActs::ZERO;
    let mut s_acts = StudentActs::ZERO;
    let mut total = 0.0f32;
    let mut completed = false;
    while !state.is_done() {
        state.observe_active(&mut slot.obs);
        let obs = SparseObs::from_buffer(&slot.obs).map_err(TrainError::Game)?;
        let (raw, code) = if train_teacher {
            teacher.forward(Obs::Sparse(obs.as_slice()), &mut t_acts)?;
            let raw = teacher.sample_action(&t_acts, &mut slot.rng);
            let mut code = code_from_action(&raw);
            if let Some(map) = code_map {
                let current = student.phi.embed(Obs::Sparse(obs.as_slice()))?;
                code = (map.0)(&code, &current);
            }
            (raw, code)
        } else {
            let code: [f32; CODE] = core::array::from_fn(|_| slot.rng.next_f32() * 10.0 - 5.0);
            (code, code)
        };
        let mut macro_reward = 0.0f32;
        for _ in 0..t_teacher {
            if state.is_done() {
                break;
            }
            state.observe_active(&mut slot.obs);
            let s_obs = SparseObs::from_buffer(&slot.obs).map_err(TrainError::Game)?;
            let goal = Goal::teacher_code(form, code);
            let g = student.code(&goal, s_obs.as_slice())?;
            student
                .student
                .forward(Obs::Sparse(s_obs.as_slice()), &g, &mut s_acts)?;
            let logits = s_acts.logits.map(|l| l * inv_temp);
            let a = heads::sample(&logits, &mut slot.rng)?;
            let action = a as u8;
            let logp = loss::categorical_log_prob(&logits, maze_nets::action_layout(), &[action]);
            let tr = state.step(Action::ALL[a.min(maze::N_ACTIONS - 1)])?;
            macro_reward += tr.reward;
            completed |= tr.completed;
            batch.student.push(FtStudentStep {
                input: StudentInput {
                    obs: s_obs,
                    goal,
                    action,
                },
                logp,
                value: s_acts.value,
                reward: tr.reward,
                done: tr.done,
            });
        }
        total += macro_reward;
        if train_teacher {
            batch.teacher.push(FtTeacherStep {
                input: TeacherInput { obs, action: raw },
                logp: loss::gaussian_log_prob(&t_acts.mean, &teacher.log_std, &raw),
                value: t_acts.value,
                reward: macro_reward,
                done: state.is_done(),
            });
        }
    }
    batch.episodes += 1;
    batch.successes += u64::from(completed);
    batch.reward += f64::from(total);
    Ok(())
}

/// The checkpoint payload of an HGR run: everything [`HgrTrainer::iterate`] reads. Whole
/// games and whole episodes per iteration leave no maze state in flight between
/// iterations, and the observation buffers are scratch, so neither is saved.
#[derive(Debug, serde::Serialize, serde::Deserialize)]
struct HgrCheckpoint {
    /// The run's config, to refuse a checkpoint of another run.
    seed: u64,
    total_steps: u64,
    env: crate::config::EnvFile,
    hgr: crate::config::HgrFile,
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
    slots: Vec<SlotCheckpoint>,
    iteration: u64,
    global_step: u64,
    /// The latest evaluation, reported again until the next.
    last_eval: Option<EvalFigures>,
    /// The agent of the best evaluation (`deploy_best`).
    best: Option<BestAgent>,
}

/// One environment slot between iterations.
#[derive(Debug, serde::Serialize, serde::Deserialize)]
struct SlotCheckpoint {
    /// The game runner's layout stream.
    runner_rng: (u64, u64),
    /// The game runner's count of consecutive student failures.
    failures: u32,
    /// The slot's policy-sampling stream.
    rng: (u64, u64),
}

impl HgrTrainer {
    /// The name of HGR checkpoints.
    pub const ALGO: &'static str = "hgr";

    /// Everything needed to continue bit for bit ([`crate::run`]'s envelope around a
    /// postcard payload).
    pub fn checkpoint(&self) -> anyhow::Result<Vec<u8>> {
        let ck = HgrCheckpoint {
            seed: self.cfg.seed,
            total_steps: self.cfg.total_steps,
            env: crate::config::EnvFile::from_maze(self.cfg.maze),
            hgr: crate::config::HgrFile::from(&self.cfg),
            monitor: tensors_of(&*self.monitor),
            student: tensors_of(&self.student),
            teacher: tensors_of(&*self.teacher),
            monitor_opt: self.monitor_opt.state().to_vec(),
            student_opt: self.student_opt.state().to_vec(),
            teacher_opt: self.teacher_opt.state().to_vec(),
            rng: self.rng.to_parts(),
            slots: self
                .slots
                .iter()
                .map(|s| {
                    let (runner_rng, failures) = s.runner.state();
                    SlotCheckpoint {
                        runner_rng: runner_rng.to_parts(),
                        failures,
                        rng: s.rng.to_parts(),
                    }
                })
                .collect(),
            iteration: self.iteration,
            global_step: self.global_step,
            last_eval: self.last_eval,
            best: self.best.clone(),
        };
        crate::run::encode(Self::ALGO, &ck)
    }

    /// The run `checkpoint` saved, for `cfg` (which must be the config it was saved with).
    /// A corrupt checkpoint, one of another algorithm or run, or one whose shapes, streams
    /// or counters are impossible, is an error saying which.
    pub fn restore(cfg: HgrConfig, bytes: &[u8]) -> Result<Self, String> {
        let ck: HgrCheckpoint = crate::run::decode(bytes, Self::ALGO)?;
        let saved = ck.hgr.to_config(
            ck.env.maze().map_err(|e| format!("checkpoint: {e}"))?,
            ck.seed,
            ck.total_steps,
        );
        crate::run::check_same_run(&saved, &cfg)?;
        let mut t = HgrTrainer::new(cfg)?;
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
        let parts = |(s, i): (u64, u64)| {
            Pcg32::from_parts(s, i).map_err(|e| format!("checkpoint PRNG: {e}"))
        };
        t.rng = parts(ck.rng)?;
        if ck.slots.len() != t.slots.len() {
            return Err(format!(
                "checkpoint has {} environments, the config {}",
                ck.slots.len(),
                t.slots.len()
            ));
        }
        let game = t.cfg.game;
        for (i, (slot, saved)) in t.slots.iter_mut().zip(ck.slots).enumerate() {
            // The penalty restarts the count when it reaches n, so a higher count is no
            // state a run can be in.
            if game.auxiliary_penalty && saved.failures >= game.penalty_after {
                return Err(format!(
                    "checkpoint environment {i}: {} consecutive failures, but the penalty \
                     restarts the count at {}",
                    saved.failures, game.penalty_after
                ));
            }
            slot.runner
                .set_state(parts(saved.runner_rng)?, saved.failures);
            slot.rng = parts(saved.rng)?;
        }
        if (ck.iteration == 0) != (ck.global_step == 0) {
            return Err(format!(
                "checkpoint counters disagree: {} iterations and {} steps",
                ck.iteration, ck.global_step
            ));
        }
        if let Some(e) = ck.last_eval {
            for (name, rate) in [
                ("success rate", e.success_rate),
                ("reach rate", e.reach_rate),
                ("oracle success rate", e.oracle_success_rate),
            ] {
                if !(0.0..=1.0).contains(&rate) {
                    return Err(format!(
                        "checkpoint evaluation {name} {rate} is not in [0, 1]"
                    ));
                }
            }
        }
        if ck.last_eval.is_none() != (ck.iteration == 0) {
            return Err("checkpoint has iterations without an evaluation, or the reverse".into());
        }
        if let Some(b) = &ck.best {
            if !t.cfg.deploy_best {
                return Err("checkpoint keeps a best agent, but deploy_best is off".into());
            }
            if !(0.0..=1.0).contains(&b.success_rate) || b.global_step > ck.global_step {
                return Err(format!(
                    "checkpoint's best agent (success rate {} at step {}) is impossible at step {}",
                    b.success_rate, b.global_step, ck.global_step
                ));
            }
            RuntimeAgent::boxed()
                .load(&b.blob)
                .map_err(|e| format!("checkpoint's best agent blob: {e}"))?;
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

impl crate::run::Algorithm for HgrTrainer {
    fn name(&self) -> &'static str {
        Self::ALGO
    }

    /// The iteration's row, `eval/success_rate` included (an evaluation runs after the
    /// first iteration, so the column has a value in every row).
    fn iterate(&mut self) -> Result<Row, TrainError> {
        HgrTrainer::iterate(self).map(|s| s.row())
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
        self.best_agent().map(|(rate, step, _)| {
            format!(
                "agent.blob is the agent of the best evaluation: eval/success_rate {rate:.3} at step {step} (hgr.deploy_best)"
            )
        })
    }

    fn learned(&self) -> Vec<&[f32]> {
        use crate::grad::Tensors;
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
