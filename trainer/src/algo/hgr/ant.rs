//! HGR on AntGather (paper IV-B): the monitor–student game on the plain ant, then the
//! teacher on AntGather, with the MazeBase trainer's switches, PPO engine, run folder and
//! export.
//!
//! - **Pretraining** (Algorithm 1): every environment plays whole games of K = 4 rounds on
//!   the ant without objects. The monitor makes T_M = 50 moves from the round's start; its
//!   final torso position is the target. The state goes back to the round's start and the
//!   student has T_S = 70 steps on `g = φ(s*) − φ(s_t)` (the difference encoder, eq. 7);
//!   it succeeds when its torso is within ε = 0.25 of the target's in x-y (checked before
//!   its first step and after each). Rewards, the auxiliary penalty, the relay and the 0.7
//!   round discount are [`crate::algo::game`]'s ([`RoundBook`]); imitation (α1) trains the student
//!   on the monitor's moves toward the same target.
//! - **Fine-tuning** (Algorithm 2): whole AntGather episodes of 1000 steps; the teacher sees
//!   all 145 values and proposes a code `z` every T_Tea = 50 steps (20 per episode), the
//!   student acts on `g = z − φ(s_t)` (the runtime's deployment rule), and both learn from
//!   the external reward.
//! - **Evaluation**: the exported blob runs greedily in `hgr-runtime` (observation →
//!   action) on AntGather episodes whose seeds training never uses; the mean episode reward
//!   is `eval/episode_reward`.
//!
//! Implementation details (what the paper leaves open, as built here):
//! - The ant's monitor has no STOP: its action set is the ant's 8 × 5 bins, so every turn
//!   is T_M moves (Algorithm 1 ends the turn at STOP *or* T_M; with torques only there is
//!   no natural "stop" action, and 41-logit heads would break the uniform head layout).
//! - Death (torso z outside [0.2, 1.0]) is the one external signal the game keeps (the
//!   spec's "−10 death penalty excepted"): a monitor that kills the ant gets −10 on its last
//!   move, the round ends with no student turn, its imitation samples are dropped and the
//!   next round starts fresh; a student that dies gets −10 on that step and fails.
//! - Observations are not normalised (the blob carries no normaliser; see STYLE.md).
//! - Whole games and whole episodes per iteration: between iterations nothing is in flight,
//!   so a checkpoint is the networks, optimisers, PRNG streams and failure counts.
use std::sync::Arc;
use std::time::Instant;

use hgr_core::maze::TRAINING_SEED_BIT;
use hgr_core::policy::{EncoderForm, MonitorActs, Obs, StudentActs, TeacherActs, code_from_action};
use hgr_core::rng::Pcg32;
use mujoco_rs::prelude::MjModel;
use rayon::prelude::*;

use crate::algo::game::{Decision, GameConfig, GamePlayers, GameRecord, RoundBook, play_game};
use crate::algo::hgr::CodeMap;
use crate::engine::grad::{load_tensors, tensors_of};
use crate::engine::loss::{self, Target};
use crate::engine::optim::RmsProp;
use crate::engine::ppo::{self, PpoConfig, TrainError, UpdateStats};
use crate::env::GameEnv;
use crate::env::ant::AntGame;
use crate::env::ant::gather::{AntGather, EPISODE_STEPS, OBS_GATHER};
use crate::env::ant::{BIN_TORQUES, N_BINS, N_HEADS, OBS_ANT};
use crate::nets::ant::{
    self as nets, AntGoal, AntMonitor, AntMonitorInput, AntObs, AntStudentInput, AntStudentModel,
    AntTeacher, AntTeacherInput, Bins, CODE, GatherObs, HIDDEN, LOGITS,
};
use crate::run::metrics::Row;

/// Environments per parallel task (fixed, so sums do not depend on the thread count).
const ENV_GROUP: usize = 1;

/// The paper's AntGather game: K 4, T_M 50, T_S 70, relay and penalty on, n 4, r 2, 0.7.
pub fn ant_game() -> GameConfig {
    GameConfig {
        t_monitor: 50,
        t_student: 70,
        ..GameConfig::default()
    }
}

/// The HGR settings of an AntGather run (the `[ant]` section of a config file), with the
/// paper's values as defaults where it gives them.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct AntHgrSettings {
    /// Parallel environments.
    pub num_envs: usize,
    /// Environment steps spent pretraining; absent: 40% of the run's steps. The trainer
    /// writes the resolved number into `config.json`.
    pub pretrain_steps: Option<u64>,
    /// The monitor–student game (K, T_M = 50, T_S = 70, relay, penalty, round discount).
    pub game: GameConfig,
    /// Games per environment per pretraining iteration.
    pub games_per_iteration: usize,
    /// Imitation coefficient α1 of the student on the monitor's moves (paper: 0.03).
    pub imitation: f32,
    /// Pretraining stage on (off: the "without pretraining" ablation).
    pub pretrain: bool,
    /// Fine-tuning stage on (off: the "without fine-tuning" ablation, the pretrained
    /// student driven by random codes).
    pub finetune: bool,
    /// Steps between teacher decisions, T_Tea (paper: T_Tea = T_M = 50).
    pub t_teacher: usize,
    /// Teacher decisions per episode (paper: 20; T_Tea × this must be AntGather's 1000).
    pub teacher_decisions: usize,
    /// Episodes per environment per fine-tuning iteration.
    pub episodes_per_iteration: usize,
    /// Evaluate after the first iteration, every this many and after the last.
    pub eval_every: u64,
    /// Greedy AntGather episodes per evaluation.
    pub eval_episodes: u64,
    /// First evaluation seed (evaluation seeds stay below 2^63; training's never do).
    pub eval_seed_offset: u64,
    /// PPO of the monitor (entropy β = 0.01).
    pub monitor_ppo: PpoConfig,
    /// PPO of the student and φ.
    pub student_ppo: PpoConfig,
    /// PPO of the teacher.
    pub teacher_ppo: PpoConfig,
}

impl Default for AntHgrSettings {
    fn default() -> Self {
        AntHgrSettings {
            num_envs: 16,
            pretrain_steps: None,
            game: ant_game(),
            games_per_iteration: 1,
            imitation: 0.03,
            pretrain: true,
            finetune: true,
            t_teacher: 50,
            teacher_decisions: 20,
            episodes_per_iteration: 1,
            eval_every: 10,
            eval_episodes: 8,
            eval_seed_offset: 0,
            monitor_ppo: PpoConfig::default(),
            student_ppo: PpoConfig::default(),
            teacher_ppo: PpoConfig::default(),
        }
    }
}

/// Every setting of an HGR run on AntGather.
#[derive(Debug, Clone, PartialEq)]
pub struct AntHgrConfig {
    /// Run seed: every reset, object layout, draw and shuffle derives from it.
    pub seed: u64,
    /// Environment steps for the whole run.
    pub total_steps: u64,
    /// Of those, steps spent pretraining (ignored when `pretrain` is off).
    pub pretrain_steps: u64,
    /// The rest.
    pub settings: AntHgrSettings,
}

impl AntHgrConfig {
    /// The settings for a seed and budget; the pretraining budget defaults to 40%.
    pub fn new(settings: AntHgrSettings, seed: u64, total_steps: u64) -> Self {
        AntHgrConfig {
            seed,
            total_steps,
            pretrain_steps: settings.pretrain_steps.unwrap_or(total_steps / 5 * 2),
            settings,
        }
    }

    /// The paper's settings.
    pub fn paper(seed: u64, total_steps: u64) -> Self {
        Self::new(AntHgrSettings::default(), seed, total_steps)
    }

    /// Checks every value, naming the first bad one by its key in the `[ant]` section.
    pub fn validate(&self) -> Result<(), String> {
        let s = &self.settings;
        let at_least_one = |name: &str, v: u64| {
            if v == 0 {
                Err(format!("{name} must be at least 1"))
            } else {
                Ok(())
            }
        };
        at_least_one("num_envs", s.num_envs as u64)?;
        at_least_one("games_per_iteration", s.games_per_iteration as u64)?;
        at_least_one("episodes_per_iteration", s.episodes_per_iteration as u64)?;
        at_least_one("t_teacher", s.t_teacher as u64)?;
        at_least_one("teacher_decisions", s.teacher_decisions as u64)?;
        at_least_one("eval_every", s.eval_every)?;
        at_least_one("eval_episodes", s.eval_episodes)?;
        if s.num_envs > 4096 {
            return Err(format!("num_envs must be at most 4096, got {}", s.num_envs));
        }
        if s.eval_seed_offset
            .checked_add(s.eval_episodes)
            .is_none_or(|end| end > TRAINING_SEED_BIT)
        {
            return Err(format!(
                "eval_seed_offset {}: the evaluation seeds must stay below 2^63, where the \
                 training episodes are",
                s.eval_seed_offset
            ));
        }
        if s.t_teacher.checked_mul(s.teacher_decisions) != Some(EPISODE_STEPS as usize) {
            return Err(format!(
                "teacher_decisions {}: t_teacher × teacher_decisions = {} × {} must be \
                 AntGather's episode of {EPISODE_STEPS} steps",
                s.teacher_decisions, s.t_teacher, s.teacher_decisions
            ));
        }
        if !(s.imitation.is_finite() && s.imitation >= 0.0) {
            return Err(format!(
                "imitation must be non-negative and finite, got {}",
                s.imitation
            ));
        }
        if self.pretrain_steps > self.total_steps {
            return Err(format!(
                "pretrain_steps ({}) exceeds total_steps ({})",
                self.pretrain_steps, self.total_steps
            ));
        }
        s.game
            .validate_up_to(EPISODE_STEPS as usize)
            .map_err(|e| format!("game.{e}"))?;
        for (name, p) in [
            ("monitor_ppo", &s.monitor_ppo),
            ("student_ppo", &s.student_ppo),
            ("teacher_ppo", &s.teacher_ppo),
        ] {
            p.validate().map_err(|e| format!("{name}.{e}"))?;
        }
        Ok(())
    }

    /// The config file section with the resolved pretraining budget.
    pub fn settings_file(&self) -> AntHgrSettings {
        AntHgrSettings {
            pretrain_steps: Some(self.pretrain_steps),
            ..self.settings.clone()
        }
    }
}

/// Which stage an iteration ran.
pub use crate::algo::hgr::Stage;

/// Statistics of one iteration.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AntHgrStats {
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
    /// Pretraining: fraction of rounds the student won (NaN in fine-tuning, which has no
    /// success criterion on AntGather).
    pub success_rate: f64,
    /// Pretraining: fraction of rounds that fired the auxiliary penalty.
    pub penalty_rate: f64,
    /// Pretraining: fraction of rounds that started from a relayed state.
    pub relay_rate: f64,
    /// Pretraining: fraction of rounds in which the ant died; fine-tuning: of episodes.
    pub death_rate: f64,
    /// Fine-tuning: mean episode reward, the paper's per-epoch reward (NaN in pretraining).
    pub episode_reward: f64,
    /// Steps per second of this iteration, updates included (evaluation excluded).
    pub sps: f64,
    /// `eval/episode_reward`: the latest greedy evaluation of the deployed agent on unseen
    /// seeds, carried forward between evaluations.
    pub eval_episode_reward: f64,
}

impl AntHgrStats {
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
        let (m, t) = (&self.monitor, &self.teacher);
        row.extend([
            ("monitor/losses/policy", m.policy),
            ("monitor/losses/value", m.value),
            ("monitor/losses/entropy", m.entropy),
            ("teacher/losses/policy", t.policy),
            ("teacher/losses/value", t.value),
            ("teacher/losses/entropy", t.entropy),
            ("charts/SPS", self.sps),
            ("charts/success_rate", self.success_rate),
            ("charts/episode_reward", self.episode_reward),
            ("charts/death_rate", self.death_rate),
            ("game/penalty_rate", self.penalty_rate),
            ("game/relay_rate", self.relay_rate),
            ("eval/episode_reward", self.eval_episode_reward),
        ]);
        row
    }
}

/// One environment slot: an AntGather (its plain ant plays the game), the policy-sampling
/// stream, the stream of episode seeds and the game's failure count.
#[derive(Debug)]
struct Slot {
    env: AntGather,
    rng: Pcg32,
    seeds: Pcg32,
    book: RoundBook,
}

impl Slot {
    /// A training seed (top bit set: evaluation never uses it).
    fn next_seed(&mut self) -> u64 {
        crate::env::ant::training_seed(&mut self.seeds)
    }
}

/// An HGR run on AntGather in progress.
#[derive(Debug)]
pub struct AntHgrTrainer {
    cfg: AntHgrConfig,
    model: Arc<MjModel>,
    monitor: Box<AntMonitor>,
    monitor_opt: RmsProp,
    student: AntStudentModel,
    student_opt: RmsProp,
    teacher: Box<AntTeacher>,
    teacher_opt: RmsProp,
    slots: Vec<Slot>,
    rng: Pcg32,
    iteration: u64,
    global_step: u64,
    last_eval: Option<f64>,
    code_map: Option<CodeMap>,
}

/// One monitor decision of the game.
#[derive(Debug, Clone, Copy)]
struct MonitorStep {
    input: AntMonitorInput,
    logp: f32,
    value: f32,
    reward: f32,
    /// `None`: γ to the next decision; `Some(d)`: the round discount, 0 at a game's end.
    discount: Option<f32>,
}

/// One student decision of the game.
#[derive(Debug, Clone, Copy)]
struct StudentStep {
    input: AntStudentInput,
    logp: f32,
    value: f32,
    reward: f32,
    done: bool,
}

/// What one environment's games recorded.
#[derive(Debug, Default)]
struct GameBatch {
    monitor: Vec<MonitorStep>,
    student: Vec<StudentStep>,
    /// Imitation samples (the monitor's moves toward the round's target).
    imitation: Vec<AntStudentInput>,
    rounds: u64,
    wins: u64,
    penalties: u64,
    relays: u64,
    deaths: u64,
    steps: u64,
}

/// A recorded teacher macro-step.
#[derive(Debug, Clone, Copy)]
struct TeacherStep {
    input: AntTeacherInput,
    logp: f32,
    value: f32,
    reward: f32,
    done: bool,
}

/// One environment's fine-tuning episodes.
#[derive(Debug, Default)]
struct EpisodeBatch {
    student: Vec<StudentStep>,
    teacher: Vec<TeacherStep>,
    episodes: u64,
    deaths: u64,
    reward: f64,
}

impl GameBatch {
    /// The training samples and counts of a game record.
    fn of(rec: &GameRecord<AntObs, Bins>) -> GameBatch {
        let input = |obs: AntObs, target: AntObs, action: Bins| AntStudentInput {
            obs,
            goal: AntGoal::Target(target),
            action,
        };
        let mut batch = GameBatch {
            monitor: rec
                .monitor
                .iter()
                .map(|m| MonitorStep {
                    input: AntMonitorInput {
                        obs: m.obs,
                        time: m.time,
                        action: m.decision.action,
                    },
                    logp: m.decision.logp,
                    value: m.decision.value,
                    reward: m.reward,
                    discount: m.discount,
                })
                .collect(),
            student: rec
                .student
                .iter()
                .map(|st| StudentStep {
                    input: input(st.obs, st.target, st.decision.action),
                    logp: st.decision.logp,
                    value: st.decision.value,
                    reward: st.reward,
                    done: st.done,
                })
                .collect(),
            imitation: rec
                .imitation
                .iter()
                .map(|im| input(im.obs, im.target, im.action))
                .collect(),
            steps: rec.decisions() as u64,
            ..GameBatch::default()
        };
        for r in &rec.rounds {
            batch.rounds += 1;
            batch.wins += u64::from(r.success);
            batch.penalties += u64::from(r.penalised);
            batch.relays += u64::from(r.relayed);
            batch.deaths += u64::from(r.died);
        }
        batch
    }
}

fn game_err(e: impl std::fmt::Display) -> TrainError {
    TrainError::Game(e.to_string())
}

/// Samples the 8 heads from `logits`, one draw each, and returns the bins and log π.
#[inline(always)]
pub(crate) fn sample_bins(
    logits: &[f32; LOGITS],
    rng: &mut Pcg32,
) -> Result<(Bins, f32), TrainError> {
    let mut bins = [0u8; N_HEADS];
    nets::action_layout().sample(logits, rng, &mut bins)?;
    let logp = loss::categorical_log_prob(logits, nets::action_layout(), &bins);
    Ok((bins, logp))
}

/// The first 125 values of a 145-value observation.
fn ant_part(full: &GatherObs) -> AntObs {
    let mut o = [0.0; OBS_ANT];
    o.copy_from_slice(&full[..OBS_ANT]);
    o
}

impl AntHgrTrainer {
    /// The name of ant HGR checkpoints.
    pub const ALGO: &'static str = "hgr-ant";

    /// A new run from `cfg.seed` (compiles the ant model once for every environment).
    pub fn new(cfg: AntHgrConfig) -> Result<Self, String> {
        cfg.validate()?;
        let model = crate::env::ant::load_model().map_err(|e| format!("{e:#}"))?;
        let mut init = Pcg32::for_stream(cfg.seed, 0);
        let monitor = nets::new_monitor(&mut init);
        let student = AntStudentModel::new(&mut init);
        let teacher = nets::new_teacher(&mut init);
        let s = &cfg.settings;
        let slots = (0..s.num_envs)
            .map(|i| {
                Ok(Slot {
                    env: AntGather::new(Arc::clone(&model), TRAINING_SEED_BIT)
                        .map_err(|e| format!("{e:#}"))?,
                    rng: Pcg32::for_stream(cfg.seed, 2 + i as u64),
                    seeds: Pcg32::for_stream(cfg.seed, 10_000 + i as u64),
                    book: RoundBook::default(),
                })
            })
            .collect::<Result<Vec<_>, String>>()?;
        Ok(AntHgrTrainer {
            monitor_opt: s.monitor_ppo.optimizer(&*monitor),
            student_opt: s.student_ppo.optimizer(&student),
            teacher_opt: s.teacher_ppo.optimizer(&*teacher),
            model,
            monitor,
            student,
            teacher,
            slots,
            rng: Pcg32::for_stream(cfg.seed, 1),
            iteration: 0,
            global_step: 0,
            last_eval: None,
            code_map: None,
            cfg,
        })
    }

    /// Sets the map every teacher code goes through in fine-tuning and evaluation
    /// ([`CodeMap`]: `map(proposed, φ(s_t))`; HRAC on the ant, [`crate::algo::hrac::ant`]). It is not
    /// part of the checkpoint: the caller sets it again after a restore. With a map,
    /// evaluation runs the trainer's own greedy rule ([`AntHgrTrainer::greedy_action`]),
    /// since the runtime's agent has no map.
    pub fn set_code_map(&mut self, map: Option<CodeMap>) {
        self.code_map = map;
    }

    /// The compiled ant model every environment shares.
    pub fn model(&self) -> &Arc<MjModel> {
        &self.model
    }

    /// The run's settings.
    pub fn config(&self) -> &AntHgrConfig {
        &self.cfg
    }

    /// Environment steps so far.
    pub fn global_step(&self) -> u64 {
        self.global_step
    }

    /// Iterations so far.
    pub fn iteration(&self) -> u64 {
        self.iteration
    }

    /// Whether the step budget is spent.
    pub fn finished(&self) -> bool {
        self.global_step >= self.cfg.total_steps
    }

    /// The stage the next iteration runs.
    pub fn stage(&self) -> Stage {
        if self.cfg.settings.pretrain && self.global_step < self.cfg.pretrain_steps {
            Stage::Pretrain
        } else {
            Stage::Finetune
        }
    }

    /// The student with φ.
    pub fn student(&self) -> &AntStudentModel {
        &self.student
    }

    /// The teacher.
    pub fn teacher(&self) -> &AntTeacher {
        &self.teacher
    }

    /// The monitor.
    pub fn monitor(&self) -> &AntMonitor {
        &self.monitor
    }

    /// The AntGather spec of the deployed agent (T_Tea from the config).
    pub fn spec(&self) -> Result<hgr_runtime::Spec, hgr_runtime::Error> {
        let values: [f32; N_BINS] = core::array::from_fn(|k| BIN_TORQUES[k] as f32);
        hgr_runtime::Spec::new(
            hgr_runtime::Env::AntGather {
                student_obs: OBS_ANT as u32,
                teacher_obs: OBS_GATHER as u32,
            },
            EncoderForm::Difference,
            HIDDEN,
            CODE,
            self.cfg.settings.t_teacher as u32,
            N_HEADS,
            N_BINS,
            &values,
        )
    }

    /// The weight blob of the deployed agent (φ, student, teacher), in the runtime's format.
    pub fn export_blob(&self) -> Result<Vec<u8>, hgr_runtime::Error> {
        crate::run::export::blob(
            &self.spec()?,
            &self.student.phi,
            &self.student.student,
            &self.teacher,
        )
    }

    /// The trainer's own greedy action on the 145-value observation `obs` at episode step
    /// `step`: the teacher's mean code `z` (through HSP's mapping) every T_Tea steps, kept
    /// in `z` between them, then the student's greedy bins on `g = z − φ(s)`. This is the
    /// deployment rule the runtime implements; a test holds the two to the same actions.
    /// With a code map ([`AntHgrTrainer::set_code_map`]) `z` goes through it first.
    pub fn greedy_action(
        &self,
        obs: &GatherObs,
        step: usize,
        z: &mut [f32; CODE],
    ) -> Result<Bins, hgr_core::Error> {
        greedy_bins(&self.greedy_parts(), obs, step, z)
    }

    fn greedy_parts(&self) -> GreedyParts<'_> {
        GreedyParts {
            student: &self.student,
            teacher: &self.teacher,
            t_teacher: self.cfg.settings.t_teacher,
            code_map: self.code_map.as_ref(),
        }
    }

    /// `eval/episode_reward`: the exported agent loaded into `hgr-runtime` and run greedily
    /// for `episodes` AntGather episodes with seeds `seed_offset ..` (never training's);
    /// the mean episode reward. Episodes run in parallel and are summed in seed order.
    /// With a code map ([`AntHgrTrainer::set_code_map`]) the episodes run the trainer's
    /// [`AntHgrTrainer::greedy_action`] instead, map included.
    pub fn evaluate(&self, episodes: u64, seed_offset: u64) -> Result<f64, String> {
        if self.code_map.is_some() {
            let (parts, model) = (self.greedy_parts(), &self.model);
            let rewards: Vec<Result<f64, String>> = (0..episodes)
                .into_par_iter()
                .map(|i| {
                    let seed = seed_offset.wrapping_add(i) & !TRAINING_SEED_BIT;
                    evaluate_episode_in_trainer(&parts, model, seed)
                })
                .collect();
            let mut total = 0.0;
            for r in rewards {
                total += r?;
            }
            return Ok(total / episodes.max(1) as f64);
        }
        let blob = self.export_blob().map_err(|e| e.to_string())?;
        let mut agent = hgr_runtime::AntGatherAgent::boxed();
        agent.load(&blob).map_err(|e| e.to_string())?;
        let agent = &*agent;
        let model = &self.model;
        let rewards: Vec<Result<f64, String>> = (0..episodes)
            .into_par_iter()
            .map(|i| {
                let seed = seed_offset.wrapping_add(i) & !TRAINING_SEED_BIT;
                evaluate_episode(agent, model, seed)
            })
            .collect();
        let mut total = 0.0;
        for r in rewards {
            total += r?;
        }
        Ok(total / episodes.max(1) as f64)
    }

    /// One iteration of the current stage; after the first, every `eval_every`-th and the
    /// last, also an evaluation.
    pub fn iterate(&mut self) -> Result<AntHgrStats, TrainError> {
        let start = Instant::now();
        let mut stats = match self.stage() {
            Stage::Pretrain => self.pretrain_iteration()?,
            Stage::Finetune => self.finetune_iteration()?,
        };
        self.iteration += 1;
        stats.global_step = self.global_step;
        stats.sps /= start.elapsed().as_secs_f64().max(1e-9);
        let s = &self.cfg.settings;
        if self.iteration == 1 || self.iteration.is_multiple_of(s.eval_every) || self.finished() {
            let reward = self
                .evaluate(s.eval_episodes, s.eval_seed_offset)
                .map_err(|e| TrainError::Game(format!("evaluation failed: {e}")))?;
            self.last_eval = Some(reward);
        }
        stats.eval_episode_reward = self.last_eval.unwrap_or(f64::NAN);
        Ok(stats)
    }

    fn pretrain_iteration(&mut self) -> Result<AntHgrStats, TrainError> {
        let s = &self.cfg.settings;
        let (games, game) = (s.games_per_iteration, s.game);
        let monitor = &*self.monitor;
        let student = &self.student;
        let batches: Vec<Result<GameBatch, TrainError>> = self
            .slots
            .par_chunks_mut(ENV_GROUP)
            .flat_map_iter(|slots| {
                slots.iter_mut().map(|slot| {
                    crate::engine::simd::widest(
                        #[inline(always)]
                        || {
                            let mut record = GameRecord::default();
                            let mut players = AntPlayers {
                                monitor,
                                student,
                                rng: &mut slot.rng,
                                target_code: None,
                                m_acts: MonitorActs::ZERO,
                                s_acts: StudentActs::ZERO,
                            };
                            let mut env = AntGame {
                                ant: slot.env.ant_mut(),
                                seeds: &mut slot.seeds,
                            };
                            for _ in 0..games {
                                let start = env.fresh().map_err(TrainError::Game)?;
                                play_game(
                                    &game,
                                    &mut slot.book,
                                    &mut env,
                                    start,
                                    &mut players,
                                    &mut record,
                                )
                                .map_err(TrainError::Game)?;
                            }
                            Ok(GameBatch::of(&record))
                        },
                    )
                })
            })
            .collect();
        let gamma_m = s.monitor_ppo.gamma;
        let (mut m_inputs, mut m_targets) = (Vec::new(), Vec::new());
        let (mut s_inputs, mut s_targets) = (Vec::new(), Vec::new());
        let (mut rounds, mut wins, mut penalties, mut relays, mut deaths, mut steps) =
            (0u64, 0u64, 0u64, 0u64, 0u64, 0u64);
        for b in batches {
            let b = b?;
            rounds += b.rounds;
            wins += b.wins;
            penalties += b.penalties;
            relays += b.relays;
            deaths += b.deaths;
            steps += b.steps;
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
                s.monitor_ppo.gae_lambda,
                &mut adv,
                &mut ret,
            );
            for (k, m) in b.monitor.iter().enumerate() {
                m_inputs.push(m.input);
                m_targets.push(ppo_target(m.logp, adv[k], ret[k]));
            }
            push_episode_targets(&b.student, &s.student_ppo, &mut s_targets);
            s_inputs.extend(b.student.iter().map(|st| st.input));
            if s.imitation > 0.0 {
                for im in &b.imitation {
                    s_inputs.push(*im);
                    s_targets.push(Target {
                        w_ppo: 0.0,
                        w_bc: s.imitation,
                        ..Target::default()
                    });
                }
            }
        }
        let monitor_stats = ppo::update(
            &mut *self.monitor,
            &mut self.monitor_opt,
            &m_inputs,
            &m_targets,
            &s.monitor_ppo,
            &mut self.rng,
            self.iteration,
        )?;
        let student_stats = ppo::update(
            &mut self.student,
            &mut self.student_opt,
            &s_inputs,
            &s_targets,
            &s.student_ppo,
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
        Ok(AntHgrStats {
            global_step: self.global_step,
            stage: Stage::Pretrain,
            student: student_stats,
            monitor: monitor_stats,
            teacher: UpdateStats::default(),
            success_rate: frac(wins),
            penalty_rate: frac(penalties),
            relay_rate: frac(relays),
            death_rate: frac(deaths),
            episode_reward: f64::NAN,
            sps: steps as f64,
            eval_episode_reward: f64::NAN,
        })
    }

    fn finetune_iteration(&mut self) -> Result<AntHgrStats, TrainError> {
        let s = &self.cfg.settings;
        let (episodes, t_teacher, train) = (s.episodes_per_iteration, s.t_teacher, s.finetune);
        let student = &self.student;
        let teacher = &*self.teacher;
        let code_map = self.code_map.as_ref();
        let batches: Vec<Result<EpisodeBatch, TrainError>> = self
            .slots
            .par_chunks_mut(ENV_GROUP)
            .flat_map_iter(|slots| {
                slots.iter_mut().map(|slot| {
                    crate::engine::simd::widest(
                        #[inline(always)]
                        || {
                            let mut batch = EpisodeBatch::default();
                            for _ in 0..episodes {
                                run_episode(
                                    student, teacher, t_teacher, train, code_map, slot, &mut batch,
                                )?;
                            }
                            Ok(batch)
                        },
                    )
                })
            })
            .collect();
        let (mut s_inputs, mut s_targets) = (Vec::new(), Vec::new());
        let (mut t_inputs, mut t_targets) = (Vec::new(), Vec::new());
        let (mut n_episodes, mut deaths, mut reward, mut steps) = (0u64, 0u64, 0.0f64, 0u64);
        for b in batches {
            let b = b?;
            n_episodes += b.episodes;
            deaths += b.deaths;
            reward += b.reward;
            steps += b.student.len() as u64;
            push_episode_targets(&b.student, &s.student_ppo, &mut s_targets);
            s_inputs.extend(b.student.iter().map(|st| st.input));
            push_teacher_targets(&b.teacher, &s.teacher_ppo, &mut t_targets);
            t_inputs.extend(b.teacher.iter().map(|t| t.input));
        }
        let (mut student_stats, mut teacher_stats) =
            (UpdateStats::default(), UpdateStats::default());
        if train {
            teacher_stats = ppo::update(
                &mut *self.teacher,
                &mut self.teacher_opt,
                &t_inputs,
                &t_targets,
                &s.teacher_ppo,
                &mut self.rng,
                self.iteration,
            )?;
            student_stats = ppo::update(
                &mut self.student,
                &mut self.student_opt,
                &s_inputs,
                &s_targets,
                &s.student_ppo,
                &mut self.rng,
                self.iteration,
            )?;
        }
        self.global_step += steps;
        let per = |v: f64| {
            if n_episodes == 0 {
                0.0
            } else {
                v / n_episodes as f64
            }
        };
        Ok(AntHgrStats {
            global_step: self.global_step,
            stage: Stage::Finetune,
            student: student_stats,
            monitor: UpdateStats::default(),
            teacher: teacher_stats,
            success_rate: f64::NAN,
            penalty_rate: 0.0,
            relay_rate: 0.0,
            death_rate: per(deaths as f64),
            episode_reward: per(reward),
            sps: steps as f64,
            eval_episode_reward: f64::NAN,
        })
    }
}

/// What the trainer's greedy rule reads.
#[derive(Clone, Copy)]
struct GreedyParts<'a> {
    student: &'a AntStudentModel,
    teacher: &'a AntTeacher,
    t_teacher: usize,
    code_map: Option<&'a CodeMap>,
}

/// The trainer's greedy action ([`AntHgrTrainer::greedy_action`]).
fn greedy_bins(
    p: &GreedyParts<'_>,
    obs: &GatherObs,
    step: usize,
    z: &mut [f32; CODE],
) -> Result<Bins, hgr_core::Error> {
    let s = ant_part(obs);
    if step.is_multiple_of(p.t_teacher) {
        *z = p.teacher.greedy_code(Obs::Dense(obs))?;
        if let Some(map) = p.code_map {
            let now = p.student.phi.embed(Obs::Dense(&s))?;
            *z = (map.0)(z, &now);
        }
    }
    let g = p.student.code(&s, &AntGoal::Code(*z))?;
    let mut acts = StudentActs::ZERO;
    p.student.student.forward(Obs::Dense(&s), &g, &mut acts)?;
    let mut bins = [0u8; N_HEADS];
    nets::action_layout().greedy(&acts.logits, &mut bins)?;
    Ok(bins)
}

/// One greedy episode of the trainer's rule on seed `seed`: its reward.
fn evaluate_episode_in_trainer(
    p: &GreedyParts<'_>,
    model: &Arc<MjModel>,
    seed: u64,
) -> Result<f64, String> {
    let mut env = AntGather::new(Arc::clone(model), seed).map_err(|e| format!("{e:#}"))?;
    let mut obs = [0.0f32; OBS_GATHER];
    let mut z = [0.0f32; CODE];
    let mut total = 0.0f64;
    let mut step = 0usize;
    while !env.done() {
        env.observe(&mut obs);
        let bins = greedy_bins(p, &obs, step, &mut z).map_err(|e| e.to_string())?;
        let tr = env
            .step(&crate::env::ant::action_of(&bins))
            .map_err(|e| e.to_string())?;
        total += f64::from(tr.reward);
        step += 1;
    }
    Ok(total)
}

/// One greedy AntGather episode of a loaded agent through the runtime's controller.
fn evaluate_episode(
    agent: &hgr_runtime::AntGatherAgent,
    model: &Arc<MjModel>,
    seed: u64,
) -> Result<f64, String> {
    let mut env = AntGather::new(Arc::clone(model), seed).map_err(|e| format!("{e:#}"))?;
    let mut controller = hgr_runtime::Controller::new(agent).map_err(|e| e.to_string())?;
    let mut obs = [0.0f32; OBS_GATHER];
    let mut bins = [0u8; N_HEADS];
    let mut total = 0.0f64;
    while !env.done() {
        env.observe(&mut obs);
        controller
            .act(Obs::Dense(&obs), &mut bins)
            .map_err(|e| e.to_string())?;
        let step = env
            .step(&crate::env::ant::action_of(&bins))
            .map_err(|e| e.to_string())?;
        total += f64::from(step.reward);
    }
    Ok(total)
}

/// The networks as the game's players on the ant, sampling with one environment's stream.
struct AntPlayers<'a> {
    monitor: &'a AntMonitor,
    student: &'a AntStudentModel,
    rng: &'a mut Pcg32,
    /// The last target with its code φ(s*): a round's student steps share one target.
    target_code: Option<(AntObs, [f32; CODE])>,
    m_acts: MonitorActs<HIDDEN, LOGITS>,
    s_acts: StudentActs<HIDDEN, LOGITS>,
}

impl GamePlayers<AntGame<'_>> for AntPlayers<'_> {
    #[inline(always)]
    fn monitor(&mut self, obs: &AntObs, time: f32) -> Result<Decision<Bins>, String> {
        self.monitor
            .forward(Obs::Dense(obs), time, &mut self.m_acts)
            .map_err(|e| e.to_string())?;
        let (bins, logp) = sample_bins(&self.m_acts.logits, self.rng).map_err(|e| e.to_string())?;
        Ok(Decision {
            action: bins,
            logp,
            value: self.m_acts.value,
        })
    }

    #[inline(always)]
    fn student(&mut self, obs: &AntObs, target: &AntObs) -> Result<Decision<Bins>, String> {
        let same = |a: &AntObs| {
            a.iter()
                .zip(target)
                .all(|(x, y)| x.to_bits() == y.to_bits())
        };
        let target_code = match &self.target_code {
            Some((cached, code)) if same(cached) => *code,
            _ => {
                let code = self
                    .student
                    .phi
                    .embed(Obs::Dense(target))
                    .map_err(|e| e.to_string())?;
                self.target_code = Some((*target, code));
                code
            }
        };
        let now = self
            .student
            .phi
            .embed(Obs::Dense(obs))
            .map_err(|e| e.to_string())?;
        let g: [f32; CODE] = core::array::from_fn(|k| target_code[k] - now[k]);
        self.student
            .student
            .forward(Obs::Dense(obs), &g, &mut self.s_acts)
            .map_err(|e| e.to_string())?;
        let (bins, logp) = sample_bins(&self.s_acts.logits, self.rng).map_err(|e| e.to_string())?;
        Ok(Decision {
            action: bins,
            logp,
            value: self.s_acts.value,
        })
    }
}

/// One AntGather episode: the teacher proposes a code every `t_teacher` steps (or, when
/// nothing is trained, a uniformly random code in [−5, 5]^K), the proposal goes through
/// `code_map` if one is set, and the student samples its actions on `g = z − φ(s)`.
#[inline(always)]
fn run_episode(
    student: &AntStudentModel,
    teacher: &AntTeacher,
    t_teacher: usize,
    train: bool,
    code_map: Option<&CodeMap>,
    slot: &mut Slot,
    batch: &mut EpisodeBatch,
) -> Result<(), TrainError> {
    let seed = slot.next_seed();
    slot.env.reset(seed);
    let mut full = [0.0f32; OBS_GATHER];
    let mut t_acts = TeacherActs::ZERO;
    let mut s_acts = StudentActs::ZERO;
    let mut total = 0.0f32;
    let mut died = false;
    slot.env.observe(&mut full);
    while !slot.env.done() {
        let (raw, z) = if train {
            teacher.forward(Obs::Dense(&full), &mut t_acts)?;
            let raw = teacher.sample_action(&t_acts, &mut slot.rng);
            let mut z = code_from_action(&raw);
            if let Some(map) = code_map {
                let now = student.phi.embed(Obs::Dense(&ant_part(&full)))?;
                z = (map.0)(&z, &now);
            }
            (raw, z)
        } else {
            let z: [f32; CODE] = core::array::from_fn(|_| slot.rng.next_f32() * 10.0 - 5.0);
            (z, z)
        };
        let teacher_obs = full;
        let mut macro_reward = 0.0f32;
        for _ in 0..t_teacher {
            if slot.env.done() {
                break;
            }
            let obs = ant_part(&full);
            let now = student.phi.embed(Obs::Dense(&obs))?;
            let g: [f32; CODE] = core::array::from_fn(|k| z[k] - now[k]);
            student.student.forward(Obs::Dense(&obs), &g, &mut s_acts)?;
            let (bins, logp) = sample_bins(&s_acts.logits, &mut slot.rng)?;
            let tr = slot
                .env
                .step(&crate::env::ant::action_of(&bins))
                .map_err(game_err)?;
            slot.env.observe(&mut full);
            macro_reward += tr.reward;
            died |= tr.died;
            batch.student.push(StudentStep {
                input: AntStudentInput {
                    obs,
                    goal: AntGoal::Code(z),
                    action: bins,
                },
                logp,
                value: s_acts.value,
                reward: tr.reward,
                done: tr.done,
            });
        }
        total += macro_reward;
        if train {
            batch.teacher.push(TeacherStep {
                input: AntTeacherInput {
                    obs: teacher_obs,
                    action: raw,
                },
                logp: loss::gaussian_log_prob(&t_acts.mean, &teacher.log_std, &raw),
                value: t_acts.value,
                reward: macro_reward,
                done: slot.env.done(),
            });
        }
    }
    batch.episodes += 1;
    batch.deaths += u64::from(died);
    batch.reward += f64::from(total);
    Ok(())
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

/// GAE targets of a sequence of whole episodes (nothing bootstrapped at the end).
fn episode_targets(
    parts: impl Iterator<Item = (f32, f32, bool, f32)>,
    ppo: &PpoConfig,
    out: &mut Vec<Target>,
) {
    let parts: Vec<_> = parts.collect();
    let rewards: Vec<f32> = parts.iter().map(|p| p.0).collect();
    let values: Vec<f32> = parts.iter().map(|p| p.1).collect();
    let dones: Vec<bool> = parts.iter().map(|p| p.2).collect();
    let n = parts.len();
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
    for (k, p) in parts.iter().enumerate() {
        out.push(ppo_target(p.3, adv[k], ret[k]));
    }
}

fn push_episode_targets(steps: &[StudentStep], ppo: &PpoConfig, out: &mut Vec<Target>) {
    episode_targets(
        steps.iter().map(|s| (s.reward, s.value, s.done, s.logp)),
        ppo,
        out,
    );
}

fn push_teacher_targets(steps: &[TeacherStep], ppo: &PpoConfig, out: &mut Vec<Target>) {
    episode_targets(
        steps.iter().map(|s| (s.reward, s.value, s.done, s.logp)),
        ppo,
        out,
    );
}

/// The checkpoint payload of an ant HGR run: everything [`AntHgrTrainer::iterate`] reads.
#[derive(Debug, serde::Serialize, serde::Deserialize)]
struct AntHgrCheckpoint {
    seed: u64,
    total_steps: u64,
    settings: AntHgrSettings,
    monitor: Vec<Vec<f32>>,
    student: Vec<Vec<f32>>,
    teacher: Vec<Vec<f32>>,
    monitor_opt: Vec<Vec<f32>>,
    student_opt: Vec<Vec<f32>>,
    teacher_opt: Vec<Vec<f32>>,
    rng: (u64, u64),
    slots: Vec<SlotCheckpoint>,
    iteration: u64,
    global_step: u64,
    last_eval: Option<f64>,
}

/// One environment slot between iterations.
#[derive(Debug, serde::Serialize, serde::Deserialize)]
struct SlotCheckpoint {
    /// The policy-sampling stream.
    rng: (u64, u64),
    /// The stream of episode seeds.
    seeds: (u64, u64),
    /// The game's count of consecutive student failures.
    failures: u32,
}

impl AntHgrTrainer {
    /// Everything needed to continue bit for bit ([`crate::run`]'s envelope).
    pub fn checkpoint(&self) -> anyhow::Result<Vec<u8>> {
        let ck = AntHgrCheckpoint {
            seed: self.cfg.seed,
            total_steps: self.cfg.total_steps,
            settings: self.cfg.settings_file(),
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
                .map(|s| SlotCheckpoint {
                    rng: s.rng.to_parts(),
                    seeds: s.seeds.to_parts(),
                    failures: s.book.failures,
                })
                .collect(),
            iteration: self.iteration,
            global_step: self.global_step,
            last_eval: self.last_eval,
        };
        crate::run::encode(Self::ALGO, &ck)
    }

    /// The run `checkpoint` saved, for `cfg` (which must be the config it was saved with).
    pub fn restore(cfg: AntHgrConfig, bytes: &[u8]) -> Result<Self, String> {
        let ck: AntHgrCheckpoint = crate::run::decode(bytes, Self::ALGO)?;
        let saved = AntHgrConfig::new(ck.settings, ck.seed, ck.total_steps);
        crate::run::check_same_run(
            &saved,
            &AntHgrConfig::new(cfg.settings_file(), cfg.seed, cfg.total_steps),
        )?;
        let mut t = AntHgrTrainer::new(cfg)?;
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
        let game = t.cfg.settings.game;
        for (i, (slot, saved)) in t.slots.iter_mut().zip(ck.slots).enumerate() {
            let failures = saved.failures;
            if game.auxiliary_penalty && failures >= game.penalty_after {
                return Err(format!(
                    "checkpoint environment {i}: {failures} consecutive failures, but the \
                     penalty restarts the count at {}",
                    game.penalty_after
                ));
            }
            slot.rng = parts(saved.rng)?;
            slot.seeds = parts(saved.seeds)?;
            slot.book = RoundBook::new(failures);
        }
        if (ck.iteration == 0) != (ck.global_step == 0) {
            return Err(format!(
                "checkpoint counters disagree: {} iterations and {} steps",
                ck.iteration, ck.global_step
            ));
        }
        if ck.last_eval.is_some_and(|r| !r.is_finite()) {
            return Err("checkpoint evaluation reward is not finite".into());
        }
        if ck.last_eval.is_none() != (ck.iteration == 0) {
            return Err("checkpoint has iterations without an evaluation, or the reverse".into());
        }
        t.iteration = ck.iteration;
        t.global_step = ck.global_step;
        t.last_eval = ck.last_eval;
        Ok(t)
    }
}

impl crate::run::Algorithm for AntHgrTrainer {
    fn name(&self) -> &'static str {
        Self::ALGO
    }

    fn iterate(&mut self) -> Result<Row, TrainError> {
        AntHgrTrainer::iterate(self).map(|s| s.row())
    }

    fn global_step(&self) -> u64 {
        self.global_step
    }

    fn checkpoint(&self) -> anyhow::Result<Vec<u8>> {
        AntHgrTrainer::checkpoint(self)
    }

    /// The deployed agent: teacher + student + φ in the runtime's blob format.
    fn export_blob(&self) -> anyhow::Result<Option<Vec<u8>>> {
        use anyhow::Context;
        let blob =
            AntHgrTrainer::export_blob(self).context("could not encode the ant HGR agent")?;
        Ok(Some(blob))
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
