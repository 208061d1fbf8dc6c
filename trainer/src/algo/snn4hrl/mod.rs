//! SNN4HRL (Florensa et al., "Stochastic neural networks for hierarchical reinforcement
//! learning") on MazeBase and on AntGather, SNN4HRL's own benchmark: one algorithm,
//! [`Snn4hrl`], over an environment's hooks, [`SnnEnv`] ([`maze`]: [`SnnTrainer`]; [`ant`]:
//! [`ant::AntSnnTrainer`]), kept small on the PPO engine and the networks of [`crate::nets`].
//!
//! # What is built
//! - **Skills**: S = 6 skills share one network, the student π_S(a | s, g) conditioned on a
//!   fixed code per skill, `g_z = 5·e_z` (the latent of the stochastic network, one-hot as
//!   in SNN4HRL's categorical latent). No φ: a skill's code does not depend on the state (the
//!   MazeBase student model carries a φ that nothing reads).
//! - **Skill pretraining**: rollouts of `skill_steps` moves from fresh starts, a skill drawn
//!   uniformly per rollout; the task's reward is ignored. Each move earns the **proxy
//!   reward** plus the **mutual-information bonus** `mi_coef · ln p̂(z | c)` at the grid cell
//!   `c` it reached, cells being a grid over the displacement from the rollout's start. After
//!   each batch, counts `n(z, c)` over every step of the batch give
//!   `p̂(z | c) = n(z, c) / Σ_z' n(z', c)` ([`mi_bonus`]): a skill is paid for going where
//!   other skills do not, which maximises a lower bound of `I(z; c)`.
//!   - MazeBase: fresh training layouts; the door's meaning and the step limit are ignored
//!     (`stop` is a no-op). The proxy is `proxy` for every move onto a cell the rollout had
//!     not visited (on the ant the proxy is the speed of the centre of mass; on a grid,
//!     covering new cells is the same "move somewhere" incentive); cells are the map's.
//!   - AntGather: resets of the plain ant (no objects). The proxy is `proxy · v`, `v` the
//!     torso's x-y speed over the step (SNN4HRL's ant proxy); cells are squares of
//!     `cell_size` (SNN4HRL's mesh of the centre of mass's position). A rollout in which the
//!     ant dies earns −10 on that step and ends there (the survival term of SNN4HRL's ant
//!     tasks).
//! - **Manager**: after `pretrain_steps` the skills are frozen and a manager (the monitor's
//!   shape over the full observation and the fraction of the episode used, 6 outputs = the 6
//!   skills) picks a skill every `t_manager` steps of a task episode of
//!   `t_manager × decisions` steps (MazeBase: 5 × 8 = 40 like HGR's; AntGather: 50 × 20 =
//!   1000, like HGR's teacher); it learns by PPO from the summed external reward of its
//!   macro-steps (entropy β = 0.01). The skills sample their actions, as in SNN4HRL.
//! - **Evaluation**: greedy manager and greedy skills on seeds training never uses:
//!   `eval/success_rate` on MazeBase (the deployed student's decoding), `eval/episode_reward`
//!   on AntGather. The runtime's blob format has no manager over discrete skills, so no
//!   `agent.blob` is written.
//!
//! # Implementation details: differences from the original
//! - The skill network is the student MLP with a one-hot code input, not the bilinear
//!   integration layer of the SNN paper (the integration is one of several the paper tries).
//! - Skills and manager use PPO (the original uses TRPO), like every algorithm here.
//! - The manager sees the full observation, as HGR's teacher does.
//! - The grid is over the displacement from the rollout's start: SNN4HRL's ant always starts
//!   at the origin (here up to the reset noise, so on the ant this is SNN4HRL's grid of
//!   positions); MazeBase layouts start anywhere, so the displacement is what a skill
//!   controls. The counts are per iteration's batch rather than over SNN4HRL's whole batch
//!   of paths.
//! - On AntGather the manager switches skills every 50 steps, HGR's teacher interval, so
//!   that the comparison is at the same time scale (SNN4HRL tunes its own switch period per
//!   task); `t_manager` sets it.
//! - AntGather's skill rollouts are short (`skill_steps` = 200) to fit the small budgets
//!   this project runs; SNN4HRL pretrains on far longer rollouts and far more samples.
//!
//! # Determinism
//! The same seed gives the same weights on any thread count: environments are played in
//! groups of a fixed size ([`SnnEnv::GROUP`]) whose results are joined in slot order. The
//! random streams, `Pcg32::for_stream(seed, id)`: 0 initialises the skills, then the
//! manager; 1 shuffles PPO's minibatches; `2 + i` samples slot `i`'s skills, actions and
//! manager choices; `EPISODE_STREAM + i` ([`SnnEnv::EPISODE_STREAM`]) draws slot `i`'s
//! layouts (MazeBase) or episode seeds (AntGather).
#[cfg(feature = "ant")]
pub mod ant;
pub mod maze;
use std::fmt::Debug;
use std::time::Instant;

use hgr_core::rng::Pcg32;
use rayon::prelude::*;
use serde::de::DeserializeOwned;
use serde::{Deserialize, Serialize};

use crate::engine::grad::{Tensors, load_tensors, tensors_of};
use crate::engine::loss::Target;
use crate::engine::optim::RmsProp;
use crate::engine::ppo::{self, PpoConfig, PpoModel, TrainError, UpdateStats};
use crate::engine::wire::Wire;
use crate::nets::maze::CODE;
use crate::run::metrics::Row;

pub use hgr_core::maze::TRAINING_SEED_BIT;
pub use maze::{MazeSnn, SnnConfig, SnnSettings, SnnTrainer};

/// Number of skills: the manager's network has one output per MazeBase action.
pub const SKILLS: usize = hgr_core::maze::N_ACTIONS;

/// The code of skill `z`: `5·e_z`.
pub fn skill_code(z: usize) -> [f32; CODE] {
    core::array::from_fn(|i| if i == z { 5.0 } else { 0.0 })
}

/// The mutual-information bonus of every step: `coef · ln(n(z, c) / Σ_z' n(z', c))` over the
/// counts of the steps themselves (`steps` are `(skill, cell)` pairs).
pub fn mi_bonus(steps: &[(usize, u32)], coef: f32) -> Vec<f32> {
    use std::collections::HashMap;
    let mut counts: HashMap<u32, [u32; SKILLS]> = HashMap::new();
    for &(z, c) in steps {
        counts.entry(c).or_insert([0; SKILLS])[z] += 1;
    }
    steps
        .iter()
        .map(|&(z, c)| {
            let n = counts[&c];
            let total: u32 = n.iter().sum();
            coef * (n[z] as f32 / total as f32).ln()
        })
        .collect()
}

/// What SNN4HRL needs of an environment: its config, its two networks, and how a skill
/// rollout and a task episode are played. [`Snn4hrl`] holds one value of it (what a run
/// shares: the maps, or the compiled ant model) and calls these hooks from its loops, which
/// are monomorphised per environment and run inside [`crate::engine::simd::widest`] (so the
/// hooks are `#[inline(always)]`).
pub trait SnnEnv: Sized + Sync + Debug {
    /// The run's config.
    type Config: Clone + Debug + PartialEq;
    /// The config's own section, saved in checkpoints to refuse another run's.
    type Settings: Clone + Debug + PartialEq + Serialize + DeserializeOwned;
    /// The skills' network: the student on a skill's code.
    type Skills: PpoModel<Input: Copy + Send + Wire> + Debug;
    /// The manager: monitor-shaped, one logit per skill.
    type Manager: PpoModel<Input: Copy + Send + Wire> + Debug;
    /// One environment slot's world (the slot's random streams are [`Snn4hrl`]'s).
    type World: Send + Debug;
    /// A skill rollout in progress: its start and scratch.
    type Rollout;
    /// A task episode in progress: its state and scratch.
    type Episode;

    /// The algorithm's name in checkpoints and logs.
    const ALGO: &'static str;
    /// Environments per parallel task (fixed, so sums do not depend on the thread count).
    const GROUP: usize;
    /// The stream of slot 0's layouts or episode seeds; slot `i` draws from this plus `i`.
    const EPISODE_STREAM: u64;
    /// Whether a checkpoint lists a slot's episode stream before its sampling stream
    /// (MazeBase's order; the ant's checkpoints have them the other way round).
    const EPISODES_FIRST: bool;
    /// What evaluation measures.
    const EVAL: Eval;

    /// The values of `cfg` the algorithm reads.
    fn params(cfg: &Self::Config) -> SnnParams;
    /// `cfg`'s own section.
    fn settings(cfg: &Self::Config) -> &Self::Settings;
    /// Checks every value of `cfg`, naming the first bad one by its key.
    fn validate(cfg: &Self::Config) -> Result<(), String>;
    /// What a run of `cfg` shares.
    fn new(cfg: &Self::Config) -> Result<Self, String>;
    /// Freshly initialised skills (drawn from the run's stream 0 before the manager).
    fn new_skills(rng: &mut Pcg32) -> Box<Self::Skills>;
    /// A freshly initialised manager.
    fn new_manager(rng: &mut Pcg32) -> Box<Self::Manager>;
    /// A slot's world.
    fn world(&self) -> Result<Self::World, String>;

    /// A skill rollout's fresh start on `world`, drawn from the slot's episode stream.
    fn rollout(
        &self,
        world: &mut Self::World,
        episodes: &mut Pcg32,
    ) -> Result<Self::Rollout, TrainError>;
    /// One move of skill `z` (code `code`) sampled from `rng`, with its proxy reward.
    #[allow(clippy::too_many_arguments)]
    fn skill_move(
        &self,
        skills: &Self::Skills,
        world: &mut Self::World,
        rollout: &mut Self::Rollout,
        z: usize,
        code: &[f32; CODE],
        proxy: f32,
        rng: &mut Pcg32,
    ) -> Result<SkillMove<<Self::Skills as PpoModel>::Input>, TrainError>;

    /// A training episode of the task on `world`, drawn from the slot's episode stream.
    fn episode(
        &self,
        world: &mut Self::World,
        episodes: &mut Pcg32,
    ) -> Result<Self::Episode, TrainError>;
    /// Evaluation episode `seed`, on a world of its own.
    fn eval_episode(&self, seed: u64) -> Result<(Self::World, Self::Episode), TrainError>;
    /// Whether the episode is over.
    fn done(world: &Self::World, episode: &Self::Episode) -> bool;
    /// The manager's choice of a skill in the episode's current state: sampled from `rng`,
    /// or greedy without one.
    fn choose(
        manager: &Self::Manager,
        world: &mut Self::World,
        episode: &mut Self::Episode,
        rng: Option<&mut Pcg32>,
    ) -> Result<Choice<<Self::Manager as PpoModel>::Input>, TrainError>;
    /// One step of the skill with `code`: its action sampled from `rng`, or the deployed
    /// greedy action without one.
    fn act(
        skills: &Self::Skills,
        world: &mut Self::World,
        episode: &mut Self::Episode,
        code: &[f32; CODE],
        rng: Option<&mut Pcg32>,
    ) -> Result<Outcome, TrainError>;

    /// The environment's columns of a metrics row, between `charts/SPS` and the evaluation's
    /// (a run folder's header fixes them).
    fn columns(f: &Figures) -> Row;
    /// [`Snn4hrl::new`] on this environment ([`compiled_here`] writes it).
    fn trainer_new(cfg: Self::Config) -> Result<Snn4hrl<Self>, String>;
    /// [`Snn4hrl::evaluate`] on this environment ([`compiled_here`] writes it).
    fn trainer_evaluate(
        t: &Snn4hrl<Self>,
        episodes: u64,
        seed_offset: u64,
    ) -> Result<f64, TrainError>;
    /// [`Snn4hrl::iterate`] on this environment ([`compiled_here`] writes it).
    fn trainer_iterate(t: &mut Snn4hrl<Self>) -> Result<Row, TrainError>;
    /// [`Snn4hrl::checkpoint`] on this environment ([`compiled_here`] writes it).
    fn trainer_checkpoint(t: &Snn4hrl<Self>) -> anyhow::Result<Vec<u8>>;
    /// [`Snn4hrl::restore`] on this environment ([`compiled_here`] writes it).
    fn trainer_restore(cfg: Self::Config, bytes: &[u8]) -> Result<Snn4hrl<Self>, String>;
}

/// Writes [`SnnEnv`]'s `trainer_*` items inside an `impl SnnEnv for …` block, so that the
/// trainer is compiled once, in this crate, for each environment (as HGR's
/// `compiled_here`, which says why).
macro_rules! compiled_here {
    () => {
        #[inline(never)]
        fn trainer_new(cfg: Self::Config) -> Result<$crate::algo::snn4hrl::Snn4hrl<Self>, String> {
            $crate::algo::snn4hrl::Snn4hrl::new_generic(cfg)
        }
        #[inline(never)]
        fn trainer_evaluate(
            t: &$crate::algo::snn4hrl::Snn4hrl<Self>,
            episodes: u64,
            seed_offset: u64,
        ) -> Result<f64, $crate::engine::ppo::TrainError> {
            t.evaluate_generic(episodes, seed_offset)
        }
        #[inline(never)]
        fn trainer_iterate(
            t: &mut $crate::algo::snn4hrl::Snn4hrl<Self>,
        ) -> Result<$crate::run::metrics::Row, $crate::engine::ppo::TrainError> {
            t.iterate_generic()
        }
        #[inline(never)]
        fn trainer_checkpoint(t: &$crate::algo::snn4hrl::Snn4hrl<Self>) -> anyhow::Result<Vec<u8>> {
            t.checkpoint_generic()
        }
        #[inline(never)]
        fn trainer_restore(
            cfg: Self::Config,
            bytes: &[u8],
        ) -> Result<$crate::algo::snn4hrl::Snn4hrl<Self>, String> {
            $crate::algo::snn4hrl::Snn4hrl::restore_generic(cfg, bytes)
        }
    };
}
pub(crate) use compiled_here;

/// What evaluation measures, and its column.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Eval {
    /// The fraction of episodes that completed the task (`eval/success_rate`).
    SuccessRate,
    /// The mean episode reward (`eval/episode_reward`).
    EpisodeReward,
}

impl Eval {
    /// The metrics column.
    pub fn column(self) -> &'static str {
        match self {
            Eval::SuccessRate => "eval/success_rate",
            Eval::EpisodeReward => "eval/episode_reward",
        }
    }
}

/// The values of a run's config that the algorithm reads: the run's seed and budget and the
/// keys of `[snn4hrl]` (their docs are the section's).
#[derive(Debug, Clone, PartialEq)]
pub struct SnnParams {
    /// Run seed.
    pub seed: u64,
    /// Environment steps of the whole run.
    pub total_steps: u64,
    /// Steps of skill pretraining; absent: 40% of the run's steps.
    pub pretrain_steps: Option<u64>,
    /// Parallel environments.
    pub num_envs: usize,
    /// Moves per skill rollout in pretraining.
    pub skill_steps: usize,
    /// Coefficient of the proxy reward.
    pub proxy: f32,
    /// Coefficient of the mutual-information bonus `ln p̂(z | c)`.
    pub mi_coef: f32,
    /// Steps between manager decisions.
    pub t_manager: usize,
    /// Manager decisions per episode.
    pub decisions: usize,
    /// Rollouts (pretraining) or episodes (manager) per environment per iteration.
    pub episodes_per_iteration: usize,
    /// Evaluate after the first iteration, every this many and after the last.
    pub eval_every: u64,
    /// Greedy episodes per evaluation.
    pub eval_episodes: u64,
    /// First evaluation seed (below 2^63).
    pub eval_seed_offset: u64,
    /// PPO of the skills.
    pub skill_ppo: PpoConfig,
    /// PPO of the manager.
    pub manager_ppo: PpoConfig,
}

impl SnnParams {
    /// Steps of skill pretraining.
    pub fn pretrain_steps(&self) -> u64 {
        self.pretrain_steps.unwrap_or(self.total_steps / 5 * 2)
    }

    /// Checks every shared value, naming the first bad one by its key; `env`'s episodes are
    /// `episode_steps` long.
    pub fn validate(&self, env: &str, episode_steps: usize) -> Result<(), String> {
        for (name, v) in [
            ("num_envs", self.num_envs as u64),
            ("skill_steps", self.skill_steps as u64),
            ("t_manager", self.t_manager as u64),
            ("decisions", self.decisions as u64),
            ("episodes_per_iteration", self.episodes_per_iteration as u64),
            ("eval_every", self.eval_every),
            ("eval_episodes", self.eval_episodes),
        ] {
            if v == 0 {
                return Err(format!("{name} must be at least 1"));
            }
        }
        if self.t_manager.checked_mul(self.decisions) != Some(episode_steps) {
            return Err(format!(
                "decisions {}: t_manager × decisions = {} × {} must be {env}'s episode of \
                 {episode_steps} steps",
                self.decisions, self.t_manager, self.decisions
            ));
        }
        if !self.proxy.is_finite() {
            return Err(format!("proxy must be finite, got {}", self.proxy));
        }
        if !(self.mi_coef.is_finite() && self.mi_coef >= 0.0) {
            return Err(format!(
                "mi_coef must be non-negative and finite, got {}",
                self.mi_coef
            ));
        }
        if self
            .eval_seed_offset
            .checked_add(self.eval_episodes)
            .is_none_or(|e| e > TRAINING_SEED_BIT)
        {
            return Err(format!(
                "eval_seed_offset {}: evaluation seeds must stay below 2^63",
                self.eval_seed_offset
            ));
        }
        if self.pretrain_steps() > self.total_steps {
            return Err(format!(
                "pretrain_steps ({}) exceeds total_steps ({})",
                self.pretrain_steps(),
                self.total_steps
            ));
        }
        self.skill_ppo
            .validate()
            .map_err(|e| format!("skill_ppo.{e}"))?;
        self.manager_ppo
            .validate()
            .map_err(|e| format!("manager_ppo.{e}"))
    }
}

/// One move of a skill rollout, as the environment played it.
#[derive(Debug, Clone, Copy)]
pub struct SkillMove<I> {
    /// The skills' sample.
    pub input: I,
    /// Log-probability of the action taken.
    pub logp: f32,
    /// The skills' value estimate.
    pub value: f32,
    /// The proxy reward (what `skills/proxy_reward` averages).
    pub proxy: f32,
    /// The move's reward before the bonus: the proxy, and on the ant the death penalty.
    pub reward: f32,
    /// The grid cell reached (a key of [`mi_bonus`]).
    pub cell: u32,
    /// The agent died: the rollout ends here.
    pub died: bool,
}

/// A manager's choice of a skill.
#[derive(Debug, Clone, Copy)]
pub struct Choice<I> {
    /// The manager's sample (observation, time fraction, skill).
    pub input: I,
    /// The skill.
    pub skill: u8,
    /// Its log-probability.
    pub logp: f32,
    /// The manager's value estimate.
    pub value: f32,
}

/// One environment step of a task episode.
#[derive(Debug, Clone, Copy)]
pub struct Outcome {
    /// The task's reward.
    pub reward: f32,
    /// The step completed the task (MazeBase).
    pub completed: bool,
    /// The agent died (AntGather).
    pub died: bool,
}

/// One iteration's figures: what its metrics row reports.
#[derive(Debug, Clone, Default)]
pub struct Figures {
    /// 0 in skill pretraining, 1 in the manager's stage.
    pub stage: f64,
    /// The skills' update (zero in the manager's stage).
    pub skill: UpdateStats,
    /// The manager's update (zero in pretraining).
    pub manager: UpdateStats,
    /// Skill rollouts (pretraining) or task episodes (manager) played.
    pub runs: u64,
    /// Of them, those that completed the task.
    pub successes: u64,
    /// Of them, those in which the agent died.
    pub deaths: u64,
    /// Summed reward of the task episodes (0 in pretraining).
    pub reward: f64,
    /// Mean proxy reward per pretraining step (0 in the manager's stage).
    pub proxy: f64,
    /// Mean mutual-information bonus per pretraining step (0 in the manager's stage).
    pub bonus: f64,
    /// Distinct grid cells of the pretraining batch (0 in the manager's stage).
    pub cells: f64,
}

impl Figures {
    /// `v` per run (0 without runs).
    pub fn per_run(&self, v: f64) -> f64 {
        v / self.runs.max(1) as f64
    }
}

/// One environment slot: its world, the policy-sampling stream and the stream of layouts
/// or episode seeds.
#[derive(Debug)]
struct Slot<W> {
    world: W,
    rng: Pcg32,
    episodes: Pcg32,
}

/// One pretraining step as the skills' PPO update reads it.
#[derive(Debug, Clone, Copy)]
struct SkillStep<I> {
    input: I,
    logp: f32,
    value: f32,
    /// The move's reward before the bonus (which is added after the batch).
    reward: f32,
    skill: usize,
    cell: u32,
    done: bool,
}

crate::wire_struct!(SkillStep<I> { input, logp, value, reward, skill, cell, done });

/// One manager choice (a macro-step) as the manager's PPO update reads it.
#[derive(Debug, Clone, Copy)]
struct ManagerStep<I> {
    input: I,
    logp: f32,
    value: f32,
    reward: f32,
    done: bool,
}

crate::wire_struct!(ManagerStep<I> { input, logp, value, reward, done });

/// What a group of slots played: its steps, and counts summed over groups in slot order.
#[derive(Debug)]
struct Batch<S> {
    steps: Vec<S>,
    /// Skill rollouts (pretraining) or task episodes (manager).
    runs: u64,
    env_steps: u64,
    successes: u64,
    deaths: u64,
    /// Summed task reward of the episodes.
    reward: f64,
    /// Summed proxy reward of the rollouts' steps.
    proxy: f64,
}

crate::wire_struct!(Batch<S> {
    steps, runs, env_steps, successes, deaths, reward, proxy
});

impl<S> Default for Batch<S> {
    fn default() -> Self {
        Batch {
            steps: Vec::new(),
            runs: 0,
            env_steps: 0,
            successes: 0,
            deaths: 0,
            reward: 0.0,
            proxy: 0.0,
        }
    }
}

impl<S> Batch<S> {
    /// Appends a later group's batch.
    fn extend(&mut self, g: Batch<S>) {
        self.steps.extend(g.steps);
        self.runs += g.runs;
        self.env_steps += g.env_steps;
        self.successes += g.successes;
        self.deaths += g.deaths;
        self.reward += g.reward;
        self.proxy += g.proxy;
    }
}

/// What one task episode did.
#[derive(Debug, Clone, Copy, Default)]
struct Played {
    /// The task's reward summed per macro-step in f32 (the manager's returns).
    reward: f32,
    /// The same summed per step in f64 (evaluation's score on the ant).
    reward_f64: f64,
    completed: bool,
    died: bool,
    steps: u64,
}

/// An SNN4HRL run in progress on environment `E`.
#[derive(Debug)]
pub struct Snn4hrl<E: SnnEnv> {
    cfg: E::Config,
    p: SnnParams,
    env: E,
    skills: Box<E::Skills>,
    skills_opt: RmsProp,
    manager: Box<E::Manager>,
    manager_opt: RmsProp,
    slots: Vec<Slot<E::World>>,
    rng: Pcg32,
    iteration: u64,
    global_step: u64,
    last_eval: Option<f64>,
}

fn target(logp_old: f32, advantage: f32, ret: f32) -> Target {
    Target {
        logp_old,
        advantage,
        ret,
        w_ppo: 1.0,
        w_bc: 0.0,
    }
}

/// PPO targets of whole rollouts or episodes (nothing bootstrapped) from
/// `(reward, value, done, logp)` per step.
fn episode_targets(
    parts: impl Iterator<Item = (f32, f32, bool, f32)>,
    ppo: &PpoConfig,
    out: &mut Vec<Target>,
) {
    let parts: Vec<_> = parts.collect();
    let n = parts.len();
    let rewards: Vec<f32> = parts.iter().map(|p| p.0).collect();
    let values: Vec<f32> = parts.iter().map(|p| p.1).collect();
    let dones: Vec<bool> = parts.iter().map(|p| p.2).collect();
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
        out.push(target(p.3, adv[k], ret[k]));
    }
}

/// One skill rollout of `len` moves from a fresh start (module doc), cut short where the
/// agent dies.
#[inline(always)]
fn skill_rollout<E: SnnEnv>(
    env: &E,
    skills: &E::Skills,
    (len, proxy): (usize, f32),
    slot: &mut Slot<E::World>,
    batch: &mut Batch<SkillStep<<E::Skills as PpoModel>::Input>>,
) -> Result<(), TrainError> {
    let mut rollout = env.rollout(&mut slot.world, &mut slot.episodes)?;
    let z = (slot.rng.next_u32() as usize) % SKILLS;
    let code = skill_code(z);
    batch.runs += 1;
    for t in 0..len {
        let m = env.skill_move(
            skills,
            &mut slot.world,
            &mut rollout,
            z,
            &code,
            proxy,
            &mut slot.rng,
        )?;
        batch.env_steps += 1;
        batch.proxy += f64::from(m.proxy);
        batch.deaths += u64::from(m.died);
        batch.steps.push(SkillStep {
            input: m.input,
            logp: m.logp,
            value: m.value,
            reward: m.reward,
            skill: z,
            cell: m.cell,
            done: m.died || t + 1 == len,
        });
        if m.died {
            break;
        }
    }
    Ok(())
}

/// Runs `run` `n` times on every slot, in parallel groups of `group` slots compiled for the
/// widest vectors this CPU has; the groups' batches joined in slot order. In a training run
/// split over MPI ranks (feature `mpi`) the groups are dealt out over the ranks, and every
/// rank gets every group's batch and every slot's streams afterwards (`algo::ranks`).
#[inline(always)]
fn on_slots<W: Send, S: Send + Wire>(
    slots: &mut [Slot<W>],
    group: usize,
    n: usize,
    run: impl Fn(&mut Slot<W>, &mut Batch<S>) -> Result<(), TrainError> + Sync,
) -> Result<Batch<S>, TrainError> {
    let one_group = |slots: &mut [Slot<W>]| {
        crate::engine::simd::widest(
            #[inline(always)]
            || {
                let mut batch = Batch::default();
                for slot in slots {
                    for _ in 0..n {
                        run(slot, &mut batch)?;
                    }
                }
                Ok(batch)
            },
        )
    };
    #[cfg(feature = "mpi")]
    let split = crate::algo::ranks::over_ranks(
        slots,
        group,
        &[],
        one_group,
        |slot| {
            let mut out = Vec::new();
            for (a, b) in [slot.rng.to_parts(), slot.episodes.to_parts()] {
                a.put(&mut out);
                b.put(&mut out);
            }
            Some(out)
        },
        |slot, mut bytes, _| {
            let inp = &mut bytes;
            let mut stream = || -> Result<Pcg32, String> {
                let e = |e: crate::engine::wire::WireError| e.to_string();
                let (a, b) = (u64::take(inp).map_err(e)?, u64::take(inp).map_err(e)?);
                Pcg32::from_parts(a, b).map_err(|e| e.to_string())
            };
            slot.rng = stream()?;
            slot.episodes = stream()?;
            Ok(())
        },
    );
    #[cfg(not(feature = "mpi"))]
    let split: Option<Result<Vec<Batch<S>>, TrainError>> = None;
    let groups: Vec<Result<Batch<S>, TrainError>> = match split {
        Some(Ok(groups)) => groups.into_iter().map(Ok).collect(),
        Some(Err(e)) => vec![Err(e)],
        None => slots.par_chunks_mut(group).map(one_group).collect(),
    };
    let mut all = Batch::default();
    for g in groups {
        all.extend(g?);
    }
    Ok(all)
}

/// Plays `episode` to its end, the manager choosing a skill every `t_manager` steps: the
/// manager and the skills sample from `rng`, or are greedy without one. Each choice is
/// pushed to `record` with the reward of its macro-step.
#[inline(always)]
fn play<E: SnnEnv>(
    skills: &E::Skills,
    manager: &E::Manager,
    t_manager: usize,
    world: &mut E::World,
    episode: &mut E::Episode,
    mut rng: Option<&mut Pcg32>,
    mut record: Option<&mut Vec<ManagerStep<<E::Manager as PpoModel>::Input>>>,
) -> Result<Played, TrainError> {
    let mut played = Played::default();
    while !E::done(world, episode) {
        let choice = E::choose(manager, world, episode, rng.as_deref_mut())?;
        let code = skill_code(usize::from(choice.skill));
        let mut macro_reward = 0.0f32;
        for _ in 0..t_manager {
            if E::done(world, episode) {
                break;
            }
            let o = E::act(skills, world, episode, &code, rng.as_deref_mut())?;
            macro_reward += o.reward;
            played.reward_f64 += f64::from(o.reward);
            played.completed |= o.completed;
            played.died |= o.died;
            played.steps += 1;
        }
        played.reward += macro_reward;
        if let Some(steps) = record.as_deref_mut() {
            steps.push(ManagerStep {
                input: choice.input,
                logp: choice.logp,
                value: choice.value,
                reward: macro_reward,
                done: E::done(world, episode),
            });
        }
    }
    Ok(played)
}

impl<E: SnnEnv> Snn4hrl<E> {
    /// The name in checkpoints and logs.
    pub const ALGO: &'static str = E::ALGO;

    /// A new run from the config's seed.
    pub fn new(cfg: E::Config) -> Result<Self, String> {
        E::trainer_new(cfg)
    }

    /// [`Snn4hrl::new`]'s body, compiled through [`compiled_here`].
    pub(crate) fn new_generic(cfg: E::Config) -> Result<Self, String> {
        E::validate(&cfg)?;
        let env = E::new(&cfg)?;
        let p = E::params(&cfg);
        let mut init = Pcg32::for_stream(p.seed, 0);
        let skills = E::new_skills(&mut init);
        let manager = E::new_manager(&mut init);
        let slots = (0..p.num_envs)
            .map(|i| {
                Ok(Slot {
                    world: env.world()?,
                    rng: Pcg32::for_stream(p.seed, 2 + i as u64),
                    episodes: Pcg32::for_stream(p.seed, E::EPISODE_STREAM + i as u64),
                })
            })
            .collect::<Result<Vec<_>, String>>()?;
        Ok(Snn4hrl {
            skills_opt: p.skill_ppo.optimizer(&*skills),
            manager_opt: p.manager_ppo.optimizer(&*manager),
            skills,
            manager,
            slots,
            rng: Pcg32::for_stream(p.seed, 1),
            iteration: 0,
            global_step: 0,
            last_eval: None,
            env,
            p,
            cfg,
        })
    }

    /// Environment steps so far.
    pub fn global_step(&self) -> u64 {
        self.global_step
    }

    /// Whether the next iteration pretrains skills.
    pub fn pretraining(&self) -> bool {
        self.global_step < self.p.pretrain_steps()
    }

    /// The skills' network.
    pub fn skills(&self) -> &E::Skills {
        &self.skills
    }

    /// The manager.
    pub fn manager(&self) -> &E::Manager {
        &self.manager
    }

    fn pretrain_iteration(&mut self) -> Result<Figures, TrainError> {
        let p = &self.p;
        let (env, skills) = (&self.env, &*self.skills);
        let all = on_slots(
            &mut self.slots,
            E::GROUP,
            p.episodes_per_iteration,
            #[inline(always)]
            |slot, batch| skill_rollout(env, skills, (p.skill_steps, p.proxy), slot, batch),
        )?;
        let steps = &all.steps;
        let pairs: Vec<(usize, u32)> = steps.iter().map(|s| (s.skill, s.cell)).collect();
        let bonus = mi_bonus(&pairs, p.mi_coef);
        let mut targets = Vec::with_capacity(steps.len());
        episode_targets(
            steps
                .iter()
                .zip(&bonus)
                .map(|(s, b)| (s.reward + b, s.value, s.done, s.logp)),
            &p.skill_ppo,
            &mut targets,
        );
        let inputs: Vec<_> = steps.iter().map(|s| s.input).collect();
        let stats = ppo::update(
            &mut *self.skills,
            &mut self.skills_opt,
            &inputs,
            &targets,
            &p.skill_ppo,
            &mut self.rng,
            self.iteration,
        )?;
        self.global_step += steps.len() as u64;
        let count = steps.len().max(1) as f64;
        let cells = {
            let mut c: Vec<u32> = pairs.iter().map(|&(_, c)| c).collect();
            c.sort_unstable();
            c.dedup();
            c.len()
        };
        Ok(Figures {
            stage: 0.0,
            skill: stats,
            runs: all.runs,
            deaths: all.deaths,
            proxy: all.proxy / count,
            bonus: bonus.iter().map(|&b| f64::from(b)).sum::<f64>() / count,
            cells: cells as f64,
            ..Figures::default()
        })
    }

    /// One training episode of the task on `slot`, recorded into `batch`.
    #[inline(always)]
    fn manager_episode(
        env: &E,
        (skills, manager): (&E::Skills, &E::Manager),
        t_manager: usize,
        slot: &mut Slot<E::World>,
        batch: &mut Batch<ManagerStep<<E::Manager as PpoModel>::Input>>,
    ) -> Result<(), TrainError> {
        let mut episode = env.episode(&mut slot.world, &mut slot.episodes)?;
        let played = play::<E>(
            skills,
            manager,
            t_manager,
            &mut slot.world,
            &mut episode,
            Some(&mut slot.rng),
            Some(&mut batch.steps),
        )?;
        batch.env_steps += played.steps;
        batch.runs += 1;
        batch.successes += u64::from(played.completed);
        batch.deaths += u64::from(played.died);
        batch.reward += f64::from(played.reward);
        Ok(())
    }

    fn manager_iteration(&mut self) -> Result<Figures, TrainError> {
        let p = &self.p;
        let (env, nets) = (&self.env, (&*self.skills, &*self.manager));
        let all = on_slots(
            &mut self.slots,
            E::GROUP,
            p.episodes_per_iteration,
            #[inline(always)]
            |slot, batch| Self::manager_episode(env, nets, p.t_manager, slot, batch),
        )?;
        // Every episode ends with a done step, so the targets of the whole batch are those
        // of each episode on its own.
        let mut targets = Vec::with_capacity(all.steps.len());
        episode_targets(
            all.steps
                .iter()
                .map(|m| (m.reward, m.value, m.done, m.logp)),
            &p.manager_ppo,
            &mut targets,
        );
        let inputs: Vec<_> = all.steps.iter().map(|m| m.input).collect();
        let stats = ppo::update(
            &mut *self.manager,
            &mut self.manager_opt,
            &inputs,
            &targets,
            &p.manager_ppo,
            &mut self.rng,
            self.iteration,
        )?;
        self.global_step += all.env_steps;
        Ok(Figures {
            stage: 1.0,
            manager: stats,
            runs: all.runs,
            successes: all.successes,
            deaths: all.deaths,
            reward: all.reward,
            ..Figures::default()
        })
    }

    /// A metrics row of `f`, `charts/SPS` and the evaluation still to fill in.
    fn row(&self, f: &Figures) -> Row {
        let mut row = vec![("global_step", self.global_step as f64), ("stage", f.stage)];
        row.extend(crate::run::metrics::loss_columns(&f.skill));
        row.extend([
            ("manager/losses/policy", f.manager.policy),
            ("manager/losses/value", f.manager.value),
            ("manager/losses/entropy", f.manager.entropy),
            ("charts/SPS", 0.0),
        ]);
        row.extend(E::columns(f));
        row.push((E::EVAL.column(), f64::NAN));
        row
    }

    /// Greedy manager and greedy skills on `episodes` episodes with seeds `seed_offset ..`
    /// (never training's): the success rate on MazeBase, the mean episode reward on the ant
    /// ([`SnnEnv::EVAL`]). Episodes run in parallel and are summed in seed order.
    pub fn evaluate(&self, episodes: u64, seed_offset: u64) -> Result<f64, TrainError> {
        E::trainer_evaluate(self, episodes, seed_offset)
    }

    /// [`Snn4hrl::evaluate`]'s body, compiled through [`compiled_here`].
    pub(crate) fn evaluate_generic(
        &self,
        episodes: u64,
        seed_offset: u64,
    ) -> Result<f64, TrainError> {
        let (env, skills, manager) = (&self.env, &*self.skills, &*self.manager);
        let t_manager = self.p.t_manager;
        let scores: Vec<Result<f64, TrainError>> = (0..episodes)
            .into_par_iter()
            .map(|i| {
                let seed = seed_offset.wrapping_add(i) & !TRAINING_SEED_BIT;
                let (mut world, mut episode) = env.eval_episode(seed)?;
                let played = play::<E>(
                    skills,
                    manager,
                    t_manager,
                    &mut world,
                    &mut episode,
                    None,
                    None,
                )?;
                Ok(match E::EVAL {
                    Eval::SuccessRate => f64::from(u8::from(played.completed)),
                    Eval::EpisodeReward => played.reward_f64,
                })
            })
            .collect();
        let mut total = 0.0;
        for s in scores {
            total += s?;
        }
        Ok(total / episodes.max(1) as f64)
    }

    /// One iteration of the current stage, then (after the first, every `eval_every`-th and
    /// the last) an evaluation.
    pub fn iterate(&mut self) -> Result<Row, TrainError> {
        E::trainer_iterate(self)
    }

    /// [`Snn4hrl::iterate`]'s body, compiled through [`compiled_here`].
    pub(crate) fn iterate_generic(&mut self) -> Result<Row, TrainError> {
        let start = Instant::now();
        let before = self.global_step;
        let figures = if self.pretraining() {
            self.pretrain_iteration()?
        } else {
            self.manager_iteration()?
        };
        let mut row = self.row(&figures);
        self.iteration += 1;
        let sps = (self.global_step - before) as f64 / start.elapsed().as_secs_f64().max(1e-9);
        let p = &self.p;
        if self.iteration == 1
            || self.iteration.is_multiple_of(p.eval_every)
            || self.global_step >= p.total_steps
        {
            self.last_eval = Some(self.evaluate(p.eval_episodes, p.eval_seed_offset)?);
        }
        for (name, v) in &mut row {
            if *name == "charts/SPS" {
                *v = sps;
            } else if *name == E::EVAL.column() {
                *v = self.last_eval.unwrap_or(f64::NAN);
            }
        }
        Ok(row)
    }
}

/// The checkpoint payload (everything `iterate` reads).
#[derive(Debug, Serialize, Deserialize)]
struct SnnCheckpoint<S> {
    seed: u64,
    total_steps: u64,
    snn: S,
    skills: Vec<Vec<f32>>,
    manager: Vec<Vec<f32>>,
    skills_opt: Vec<Vec<f32>>,
    manager_opt: Vec<Vec<f32>>,
    rng: (u64, u64),
    /// Per slot: its two streams, in [`SnnEnv::EPISODES_FIRST`]'s order.
    slots: Vec<((u64, u64), (u64, u64))>,
    iteration: u64,
    global_step: u64,
    last_eval: Option<f64>,
}

impl<E: SnnEnv> Snn4hrl<E> {
    /// Everything to continue bit for bit.
    pub fn checkpoint(&self) -> anyhow::Result<Vec<u8>> {
        E::trainer_checkpoint(self)
    }

    /// [`Snn4hrl::checkpoint`]'s body, compiled through [`compiled_here`].
    pub(crate) fn checkpoint_generic(&self) -> anyhow::Result<Vec<u8>> {
        let ck = SnnCheckpoint {
            seed: self.p.seed,
            total_steps: self.p.total_steps,
            snn: E::settings(&self.cfg).clone(),
            skills: tensors_of(&*self.skills),
            manager: tensors_of(&*self.manager),
            skills_opt: self.skills_opt.state().to_vec(),
            manager_opt: self.manager_opt.state().to_vec(),
            rng: self.rng.to_parts(),
            slots: self
                .slots
                .iter()
                .map(|s| {
                    let (episodes, rng) = (s.episodes.to_parts(), s.rng.to_parts());
                    if E::EPISODES_FIRST {
                        (episodes, rng)
                    } else {
                        (rng, episodes)
                    }
                })
                .collect(),
            iteration: self.iteration,
            global_step: self.global_step,
            last_eval: self.last_eval,
        };
        crate::run::encode(E::ALGO, &ck)
    }

    /// The run `checkpoint` saved, for `cfg`.
    pub fn restore(cfg: E::Config, bytes: &[u8]) -> Result<Self, String> {
        E::trainer_restore(cfg, bytes)
    }

    /// [`Snn4hrl::restore`]'s body, compiled through [`compiled_here`].
    pub(crate) fn restore_generic(cfg: E::Config, bytes: &[u8]) -> Result<Self, String> {
        let ck: SnnCheckpoint<E::Settings> = crate::run::decode(bytes, E::ALGO)?;
        let p = E::params(&cfg);
        crate::run::check_same_run(
            &(ck.seed, ck.total_steps, &ck.snn),
            &(p.seed, p.total_steps, E::settings(&cfg)),
        )?;
        let mut t = Self::new(cfg)?;
        load_tensors(&mut *t.skills, &ck.skills, "skills")?;
        load_tensors(&mut *t.manager, &ck.manager, "manager")?;
        t.skills_opt
            .set_state(ck.skills_opt)
            .map_err(|e| format!("checkpoint skills optimiser: {e}"))?;
        t.manager_opt
            .set_state(ck.manager_opt)
            .map_err(|e| format!("checkpoint manager optimiser: {e}"))?;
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
        for (slot, (first, second)) in t.slots.iter_mut().zip(ck.slots) {
            let (episodes, rng) = if E::EPISODES_FIRST {
                (first, second)
            } else {
                (second, first)
            };
            slot.episodes = parts(episodes)?;
            slot.rng = parts(rng)?;
        }
        if ck.last_eval.is_some_and(|r| !r.is_finite()) {
            return Err("checkpoint evaluation is not finite".into());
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

impl<E: SnnEnv> crate::run::Algorithm for Snn4hrl<E> {
    fn name(&self) -> &'static str {
        E::ALGO
    }

    fn iterate(&mut self) -> Result<Row, TrainError> {
        Snn4hrl::iterate(self)
    }

    fn global_step(&self) -> u64 {
        self.global_step
    }

    fn checkpoint(&self) -> anyhow::Result<Vec<u8>> {
        Snn4hrl::checkpoint(self)
    }

    /// None: the runtime's blob has no manager over discrete skills.
    fn export_blob(&self) -> anyhow::Result<Option<Vec<u8>>> {
        Ok(None)
    }

    /// [`Snn4hrl::evaluate`]: greedy manager, greedy skills (the deployed decoding).
    fn evaluate_unseen(&self, episodes: u64, seed_offset: u64) -> Option<Result<f64, TrainError>> {
        Some(self.evaluate(episodes, seed_offset))
    }

    fn learned(&self) -> Vec<&[f32]> {
        crate::run::learned_of(
            [self.skills.tensors(), self.manager.tensors()],
            [&self.skills_opt, &self.manager_opt],
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn mi_bonus_is_zero_for_a_cell_one_skill_owns_and_ln_half_for_a_shared_one() {
        let steps = [(0, 7), (0, 7), (1, 9), (2, 9)];
        let b = mi_bonus(&steps, 1.0);
        assert_eq!(b[0], 0.0);
        assert_eq!(b[1], 0.0);
        assert!((b[2] - 0.5f32.ln()).abs() < 1e-6);
        assert!((b[3] - 0.5f32.ln()).abs() < 1e-6);
    }

    #[test]
    fn skill_codes_are_distinct_one_hot() {
        for z in 0..SKILLS {
            let c = skill_code(z);
            assert_eq!(c.iter().filter(|&&v| v != 0.0).count(), 1);
            assert_eq!(c[z], 5.0);
        }
    }
}
