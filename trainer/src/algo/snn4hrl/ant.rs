//! SNN4HRL on AntGather (Florensa et al., "Stochastic neural networks for hierarchical
//! reinforcement learning", whose own benchmark this is), on the ant's networks and the
//! PPO engine. The MazeBase version is [`crate::algo::snn4hrl`]; the mutual-information bonus is
//! its [`mi_bonus`].
//!
//! # What is built
//! - **Skills**: S = 6 skills share one network, the ant's student π_S(a | s, g) on the
//!   125 ant values with a fixed code per skill, `g_z = 5·e_z` (the stochastic network's
//!   categorical latent, one-hot). No φ: a skill's code does not depend on the state.
//! - **Skill pretraining**: rollouts of `skill_steps` moves on the plain ant (no objects)
//!   from fresh resets, a skill drawn uniformly per rollout. Each step earns the **proxy
//!   reward** `proxy · v`, with `v` the torso's x-y speed over the step (SNN4HRL's ant proxy
//!   is the speed of its centre of mass), plus the **mutual-information bonus**
//!   `mi_coef · ln p̂(z | c)` at the grid cell `c` the torso reached: cells are squares of
//!   `cell_size` on the x-y displacement from the rollout's start, and `p̂(z | c)` comes from
//!   the counts of every step of the iteration's batch (SNN4HRL's bonus over a mesh of the
//!   centre of mass's position), which pays a skill for going where the others do not. A
//!   rollout in which the ant dies earns −10 on that step and ends there (the survival
//!   term of SNN4HRL's ant tasks).
//! - **Manager**: after `pretrain_steps` the skills are frozen and a manager (the monitor's
//!   shape over all 145 values and the fraction of the episode used, 6 outputs) picks a
//!   skill every `t_manager` = 50 steps of a 1000-step AntGather episode (20 choices, like
//!   HGR's teacher); it learns by PPO on the summed external reward of its macro-steps
//!   (entropy β = 0.01). The skills sample their actions, as in SNN4HRL.
//! - **Evaluation** (`eval/episode_reward`): greedy manager and greedy skills on episode
//!   seeds training never uses, in the trainer; the runtime's blob has no manager, so no
//!   `agent.blob` is written.
//!
//! # Differences from the original
//! - The skill network is the ant's student MLP with a one-hot code input, not the SNN
//!   paper's bilinear integration (one of the integrations it tries).
//! - PPO instead of TRPO for skills and manager, like every algorithm here.
//! - The manager switches skills every 50 steps, HGR's teacher interval, so that the
//!   comparison is at the same time scale (SNN4HRL tunes its own switch period per task);
//!   `t_manager` sets it.
//! - Skill rollouts are short (`skill_steps` = 200) to fit the small budgets this project
//!   runs; SNN4HRL pretrains on far longer rollouts and far more samples.
//! - The grid is over the torso's displacement from the rollout's start (the ant starts at
//!   the origin up to the reset noise, so this is SNN4HRL's grid of positions), and the
//!   counts are per iteration's batch rather than over SNN4HRL's whole batch of paths.
use std::sync::Arc;
use std::time::Instant;

use hgr_core::maze::TRAINING_SEED_BIT;
use hgr_core::policy::{MonitorActs, Obs, StudentActs};
use hgr_core::rng::Pcg32;
use mujoco_rs::prelude::MjModel;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use crate::algo::hgr::ant::sample_bins;
pub use crate::algo::snn4hrl::{mi_bonus, skill_code};
use crate::engine::grad::{load_tensors, tensors_of};
use crate::engine::loss::{self, Target};
use crate::engine::optim::RmsProp;
use crate::engine::ppo::{self, PpoConfig, TrainError, UpdateStats};
use crate::env::ant::gather::{AntGather, EPISODE_STEPS, OBS_GATHER};
use crate::env::ant::{DEATH_REWARD, N_HEADS, OBS_ANT};
use crate::nets::ant::{
    self as nets, AntManager, AntManagerInput, AntObs, AntSkillInput, AntStudent, SKILLS,
};
use crate::run::metrics::Row;

/// Environments per parallel task (fixed, so sums do not depend on the thread count).
const ENV_GROUP: usize = 1;

/// SNN4HRL on the ant (`[ant_snn4hrl]` in a config file).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct AntSnnSettings {
    /// Parallel environments.
    pub num_envs: usize,
    /// Steps of skill pretraining; absent: 40% of the run's steps.
    pub pretrain_steps: Option<u64>,
    /// Moves per skill rollout in pretraining.
    pub skill_steps: usize,
    /// Coefficient of the proxy reward, the torso's x-y speed (m/s).
    pub proxy: f32,
    /// Coefficient of the mutual-information bonus `ln p̂(z | c)`.
    pub mi_coef: f32,
    /// Side of the grid's square cells on the x-y displacement.
    pub cell_size: f32,
    /// Steps between manager decisions, T (default 50, HGR's T_Tea).
    pub t_manager: usize,
    /// Manager decisions per episode (t_manager × decisions = AntGather's 1000 steps).
    pub decisions: usize,
    /// Rollouts (pretraining) or episodes (manager) per environment per iteration.
    pub episodes_per_iteration: usize,
    /// Evaluate after the first iteration, every this many and after the last.
    pub eval_every: u64,
    /// Greedy AntGather episodes per evaluation.
    pub eval_episodes: u64,
    /// First evaluation seed (below 2^63).
    pub eval_seed_offset: u64,
    /// PPO of the skills.
    pub skill_ppo: PpoConfig,
    /// PPO of the manager (entropy β = 0.01).
    pub manager_ppo: PpoConfig,
}

impl Default for AntSnnSettings {
    fn default() -> Self {
        AntSnnSettings {
            num_envs: 16,
            pretrain_steps: None,
            skill_steps: 200,
            proxy: 1.0,
            mi_coef: 0.5,
            cell_size: 1.0,
            t_manager: 50,
            decisions: 20,
            episodes_per_iteration: 1,
            eval_every: 10,
            eval_episodes: 8,
            eval_seed_offset: 0,
            skill_ppo: PpoConfig::default(),
            manager_ppo: PpoConfig {
                ent_coef: 0.01,
                ..PpoConfig::default()
            },
        }
    }
}

/// An SNN4HRL run on the ant.
#[derive(Debug, Clone, PartialEq)]
pub struct AntSnnConfig {
    /// Run seed.
    pub seed: u64,
    /// Environment steps of the whole run.
    pub total_steps: u64,
    /// The rest.
    pub snn: AntSnnSettings,
}

impl AntSnnConfig {
    /// Steps of skill pretraining.
    pub fn pretrain_steps(&self) -> u64 {
        self.snn.pretrain_steps.unwrap_or(self.total_steps / 5 * 2)
    }

    /// Checks every value, naming the first bad one by its key under `[ant_snn4hrl]`.
    pub fn validate(&self) -> Result<(), String> {
        let s = &self.snn;
        for (name, v) in [
            ("num_envs", s.num_envs as u64),
            ("skill_steps", s.skill_steps as u64),
            ("t_manager", s.t_manager as u64),
            ("decisions", s.decisions as u64),
            ("episodes_per_iteration", s.episodes_per_iteration as u64),
            ("eval_every", s.eval_every),
            ("eval_episodes", s.eval_episodes),
        ] {
            if v == 0 {
                return Err(format!("{name} must be at least 1"));
            }
        }
        if s.num_envs > 4096 {
            return Err(format!("num_envs must be at most 4096, got {}", s.num_envs));
        }
        if s.skill_steps > 100_000 {
            return Err(format!(
                "skill_steps must be at most 100000, got {}",
                s.skill_steps
            ));
        }
        if s.t_manager.checked_mul(s.decisions) != Some(EPISODE_STEPS as usize) {
            return Err(format!(
                "decisions {}: t_manager × decisions = {} × {} must be AntGather's episode \
                 of {EPISODE_STEPS} steps",
                s.decisions, s.t_manager, s.decisions
            ));
        }
        if !s.proxy.is_finite() {
            return Err(format!("proxy must be finite, got {}", s.proxy));
        }
        if !(s.mi_coef.is_finite() && s.mi_coef >= 0.0) {
            return Err(format!(
                "mi_coef must be non-negative and finite, got {}",
                s.mi_coef
            ));
        }
        if !(s.cell_size.is_finite() && s.cell_size > 0.0) {
            return Err(format!(
                "cell_size must be positive and finite, got {}",
                s.cell_size
            ));
        }
        if s.eval_seed_offset
            .checked_add(s.eval_episodes)
            .is_none_or(|e| e > TRAINING_SEED_BIT)
        {
            return Err(format!(
                "eval_seed_offset {}: evaluation seeds must stay below 2^63",
                s.eval_seed_offset
            ));
        }
        if self.pretrain_steps() > self.total_steps {
            return Err(format!(
                "pretrain_steps ({}) exceeds total_steps ({})",
                self.pretrain_steps(),
                self.total_steps
            ));
        }
        s.skill_ppo
            .validate()
            .map_err(|e| format!("skill_ppo.{e}"))?;
        s.manager_ppo
            .validate()
            .map_err(|e| format!("manager_ppo.{e}"))
    }
}

/// The grid cell of an x-y displacement `(dx, dy)` with square cells of side `size`, as one
/// key: `⌊dx/size⌋` and `⌊dy/size⌋`, each clamped to the 16-bit range (the arena is 14
/// wide, so the clamp never binds for cells of 1e-3 or more), packed high and low.
pub fn cell_of(dx: f32, dy: f32, size: f32) -> u32 {
    let index = |v: f32| {
        let i = (v / size).floor();
        let i = if i.is_nan() { 0.0 } else { i };
        (i.clamp(-32768.0, 32767.0) as i32 + 32768) as u32
    };
    (index(dx) << 16) | index(dy)
}

/// One environment slot: an AntGather (its plain ant runs the skill rollouts), the
/// policy-sampling stream and the stream of episode seeds.
#[derive(Debug)]
struct Slot {
    env: AntGather,
    rng: Pcg32,
    seeds: Pcg32,
}

impl Slot {
    /// A training seed (top bit set: evaluation never uses it).
    fn next_seed(&mut self) -> u64 {
        let hi = u64::from(self.seeds.next_u32());
        ((hi << 32) | u64::from(self.seeds.next_u32())) | TRAINING_SEED_BIT
    }
}

#[derive(Debug, Clone, Copy)]
struct SkillStep {
    input: AntSkillInput,
    logp: f32,
    value: f32,
    /// Proxy reward plus the death penalty (the bonus is added after the batch).
    reward: f32,
    cell: u32,
    done: bool,
}

#[derive(Debug, Default)]
struct SkillBatch {
    steps: Vec<SkillStep>,
    proxy: f64,
    rollouts: u64,
    deaths: u64,
}

#[derive(Debug, Clone, Copy)]
struct ManagerStep {
    input: AntManagerInput,
    logp: f32,
    value: f32,
    reward: f32,
    done: bool,
}

#[derive(Debug, Default)]
struct ManagerBatch {
    steps: Vec<ManagerStep>,
    env_steps: u64,
    episodes: u64,
    deaths: u64,
    reward: f64,
}

/// An SNN4HRL run on the ant in progress.
#[derive(Debug)]
pub struct AntSnnTrainer {
    cfg: AntSnnConfig,
    model: Arc<MjModel>,
    dt: f32,
    skills: Box<AntStudent>,
    skills_opt: RmsProp,
    manager: Box<AntManager>,
    manager_opt: RmsProp,
    slots: Vec<Slot>,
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

/// PPO targets of whole rollouts (nothing bootstrapped).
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

fn game_err(e: impl std::fmt::Display) -> TrainError {
    TrainError::Game(e.to_string())
}

/// The first 125 values of a 145-value observation.
fn ant_part(full: &[f32; OBS_GATHER]) -> AntObs {
    let mut o = [0.0; OBS_ANT];
    o.copy_from_slice(&full[..OBS_ANT]);
    o
}

/// The manager's choice over the skills: sampled (with its log-probability) or greedy.
fn choose_skill(
    manager: &AntManager,
    obs: &[f32; OBS_GATHER],
    time: f32,
    rng: Option<&mut Pcg32>,
    acts: &mut MonitorActs<{ nets::HIDDEN }, SKILLS>,
) -> Result<(u8, f32), TrainError> {
    manager.forward(Obs::Dense(obs), time, acts)?;
    let mut skill = [0u8; 1];
    match rng {
        Some(rng) => nets::skill_layout().sample(&acts.logits, rng, &mut skill)?,
        None => nets::skill_layout().greedy(&acts.logits, &mut skill)?,
    }
    let logp = loss::categorical_log_prob(&acts.logits, nets::skill_layout(), &skill);
    Ok((skill[0], logp))
}

impl AntSnnTrainer {
    /// The name in checkpoints and logs.
    pub const ALGO: &'static str = "snn4hrl-ant";

    /// A new run from `cfg.seed` (compiles the ant model once for every environment).
    pub fn new(cfg: AntSnnConfig) -> Result<Self, String> {
        cfg.validate()?;
        let model = crate::env::ant::load_model().map_err(|e| format!("{e:#}"))?;
        let dt = model.opt().timestep as f32;
        let mut init = Pcg32::for_stream(cfg.seed, 0);
        let skills = nets::new_skills(&mut init);
        let manager = nets::new_manager(&mut init);
        let slots = (0..cfg.snn.num_envs)
            .map(|i| {
                Ok(Slot {
                    env: AntGather::new(Arc::clone(&model), TRAINING_SEED_BIT)
                        .map_err(|e| format!("{e:#}"))?,
                    rng: Pcg32::for_stream(cfg.seed, 2 + i as u64),
                    seeds: Pcg32::for_stream(cfg.seed, 10_000 + i as u64),
                })
            })
            .collect::<Result<Vec<_>, String>>()?;
        Ok(AntSnnTrainer {
            skills_opt: cfg.snn.skill_ppo.optimizer(&*skills),
            manager_opt: cfg.snn.manager_ppo.optimizer(&*manager),
            model,
            dt,
            skills,
            manager,
            slots,
            rng: Pcg32::for_stream(cfg.seed, 1),
            iteration: 0,
            global_step: 0,
            last_eval: None,
            cfg,
        })
    }

    /// Environment steps so far.
    pub fn global_step(&self) -> u64 {
        self.global_step
    }

    /// Whether the next iteration pretrains skills.
    pub fn pretraining(&self) -> bool {
        self.global_step < self.cfg.pretrain_steps()
    }

    /// The skills' network.
    pub fn skills(&self) -> &AntStudent {
        &self.skills
    }

    /// The manager.
    pub fn manager(&self) -> &AntManager {
        &self.manager
    }

    /// One skill rollout from a fresh reset of the slot's plain ant (module doc).
    #[inline(always)]
    fn skill_rollout(
        skills: &AntStudent,
        len: usize,
        proxy: f32,
        cell_size: f32,
        dt: f32,
        slot: &mut Slot,
        batch: &mut SkillBatch,
    ) -> Result<(), TrainError> {
        let seed = slot.next_seed();
        let z = (slot.rng.next_u32() as usize) % SKILLS;
        let code = skill_code(z);
        let ant = slot.env.ant_mut();
        ant.reset(seed);
        let [x0, y0, _] = ant.torso_pos();
        let mut obs = [0.0f32; OBS_ANT];
        let mut acts = StudentActs::ZERO;
        batch.rollouts += 1;
        for t in 0..len {
            ant.observe(&mut obs);
            let [xa, ya, _] = ant.torso_pos();
            skills.forward(Obs::Dense(&obs), &code, &mut acts)?;
            let (bins, logp) = sample_bins(&acts.logits, &mut slot.rng)?;
            let died = ant
                .step(&crate::env::ant::action_of(&bins))
                .map_err(game_err)?
                .died;
            let [xb, yb, _] = ant.torso_pos();
            let (dx, dy) = ((xb - xa) as f32, (yb - ya) as f32);
            let speed = (dx * dx + dy * dy).sqrt() / dt;
            // A blown-up state has no meaningful speed; the death penalty says it all.
            let proxy_reward = if died || !speed.is_finite() {
                0.0
            } else {
                proxy * speed
            };
            batch.proxy += f64::from(proxy_reward);
            batch.deaths += u64::from(died);
            batch.steps.push(SkillStep {
                input: AntSkillInput {
                    obs,
                    skill: z as u8,
                    action: bins,
                },
                logp,
                value: acts.value,
                reward: proxy_reward + if died { DEATH_REWARD } else { 0.0 },
                cell: cell_of((xb - x0) as f32, (yb - y0) as f32, cell_size),
                done: died || t + 1 == len,
            });
            if died {
                break;
            }
        }
        Ok(())
    }

    fn pretrain_iteration(&mut self) -> Result<Row, TrainError> {
        let s = &self.cfg.snn;
        let (len, n, proxy, cell_size, dt) = (
            s.skill_steps,
            s.episodes_per_iteration,
            s.proxy,
            s.cell_size,
            self.dt,
        );
        let skills = &*self.skills;
        let groups: Vec<Result<SkillBatch, TrainError>> = self
            .slots
            .par_chunks_mut(ENV_GROUP)
            .flat_map_iter(|slots| {
                slots.iter_mut().map(|slot| {
                    crate::engine::simd::widest(
                        #[inline(always)]
                        || {
                            let mut batch = SkillBatch::default();
                            for _ in 0..n {
                                Self::skill_rollout(
                                    skills, len, proxy, cell_size, dt, slot, &mut batch,
                                )?;
                            }
                            Ok(batch)
                        },
                    )
                })
            })
            .collect();
        let mut all = SkillBatch::default();
        for g in groups {
            let g = g?;
            all.steps.extend(g.steps);
            all.proxy += g.proxy;
            all.rollouts += g.rollouts;
            all.deaths += g.deaths;
        }
        let steps = &all.steps;
        let pairs: Vec<(usize, u32)> = steps
            .iter()
            .map(|st| (usize::from(st.input.skill), st.cell))
            .collect();
        let bonus = mi_bonus(&pairs, s.mi_coef);
        let mut targets = Vec::with_capacity(steps.len());
        episode_targets(
            steps
                .iter()
                .zip(&bonus)
                .map(|(st, b)| (st.reward + b, st.value, st.done, st.logp)),
            &s.skill_ppo,
            &mut targets,
        );
        let inputs: Vec<AntSkillInput> = steps.iter().map(|st| st.input).collect();
        let stats = ppo::update(
            &mut *self.skills,
            &mut self.skills_opt,
            &inputs,
            &targets,
            &s.skill_ppo,
            &mut self.rng,
            self.iteration,
        )?;
        self.global_step += steps.len() as u64;
        let count = steps.len().max(1) as f64;
        let bonus_mean = bonus.iter().map(|&b| f64::from(b)).sum::<f64>() / count;
        let cells = {
            let mut c: Vec<u32> = steps.iter().map(|st| st.cell).collect();
            c.sort_unstable();
            c.dedup();
            c.len()
        };
        Ok(self.row(RowParts {
            stage: 0.0,
            skill: stats,
            manager: UpdateStats::default(),
            reward: f64::NAN,
            death_rate: all.deaths as f64 / all.rollouts.max(1) as f64,
            proxy: all.proxy / count,
            bonus: bonus_mean,
            cells: cells as f64,
            steps: steps.len() as u64,
        }))
    }

    /// One AntGather episode: the manager picks a skill every `t_manager` steps.
    #[inline(always)]
    fn manager_episode(
        skills: &AntStudent,
        manager: &AntManager,
        t_manager: usize,
        slot: &mut Slot,
        batch: &mut ManagerBatch,
    ) -> Result<(), TrainError> {
        let seed = slot.next_seed();
        slot.env.reset(seed);
        let mut full = [0.0f32; OBS_GATHER];
        let mut m_acts = MonitorActs::ZERO;
        let mut s_acts = StudentActs::ZERO;
        let (mut total, mut died, mut t) = (0.0f32, false, 0usize);
        slot.env.observe(&mut full);
        while !slot.env.done() {
            let time = t as f32 / EPISODE_STEPS as f32;
            let (z, logp) = choose_skill(manager, &full, time, Some(&mut slot.rng), &mut m_acts)?;
            let code = skill_code(usize::from(z));
            let obs_at_choice = full;
            let mut macro_reward = 0.0f32;
            for _ in 0..t_manager {
                if slot.env.done() {
                    break;
                }
                let obs = ant_part(&full);
                skills.forward(Obs::Dense(&obs), &code, &mut s_acts)?;
                let (bins, _) = sample_bins(&s_acts.logits, &mut slot.rng)?;
                let tr = slot
                    .env
                    .step(&crate::env::ant::action_of(&bins))
                    .map_err(game_err)?;
                slot.env.observe(&mut full);
                macro_reward += tr.reward;
                died |= tr.died;
                batch.env_steps += 1;
                t += 1;
            }
            total += macro_reward;
            batch.steps.push(ManagerStep {
                input: AntManagerInput {
                    obs: obs_at_choice,
                    time,
                    skill: z,
                },
                logp,
                value: m_acts.value,
                reward: macro_reward,
                done: slot.env.done(),
            });
        }
        batch.episodes += 1;
        batch.deaths += u64::from(died);
        batch.reward += f64::from(total);
        Ok(())
    }

    fn manager_iteration(&mut self) -> Result<Row, TrainError> {
        let s = &self.cfg.snn;
        let (n, t_manager) = (s.episodes_per_iteration, s.t_manager);
        let (skills, manager) = (&*self.skills, &*self.manager);
        let groups: Vec<Result<ManagerBatch, TrainError>> = self
            .slots
            .par_chunks_mut(ENV_GROUP)
            .flat_map_iter(|slots| {
                slots.iter_mut().map(|slot| {
                    crate::engine::simd::widest(
                        #[inline(always)]
                        || {
                            let mut batch = ManagerBatch::default();
                            for _ in 0..n {
                                Self::manager_episode(
                                    skills, manager, t_manager, slot, &mut batch,
                                )?;
                            }
                            Ok(batch)
                        },
                    )
                })
            })
            .collect();
        let mut targets = Vec::new();
        let mut inputs = Vec::new();
        let (mut env_steps, mut episodes, mut deaths, mut reward) = (0u64, 0u64, 0u64, 0.0f64);
        for g in groups {
            let g = g?;
            episode_targets(
                g.steps.iter().map(|m| (m.reward, m.value, m.done, m.logp)),
                &s.manager_ppo,
                &mut targets,
            );
            inputs.extend(g.steps.iter().map(|m| m.input));
            env_steps += g.env_steps;
            episodes += g.episodes;
            deaths += g.deaths;
            reward += g.reward;
        }
        let stats = ppo::update(
            &mut *self.manager,
            &mut self.manager_opt,
            &inputs,
            &targets,
            &s.manager_ppo,
            &mut self.rng,
            self.iteration,
        )?;
        self.global_step += env_steps;
        let per = |v: f64| v / episodes.max(1) as f64;
        Ok(self.row(RowParts {
            stage: 1.0,
            skill: UpdateStats::default(),
            manager: stats,
            reward: per(reward),
            death_rate: per(deaths as f64),
            proxy: 0.0,
            bonus: 0.0,
            cells: 0.0,
            steps: env_steps,
        }))
    }

    fn row(&self, p: RowParts) -> Row {
        let mut row = vec![("global_step", self.global_step as f64), ("stage", p.stage)];
        row.extend(crate::run::metrics::loss_columns(&p.skill));
        row.extend([
            ("manager/losses/policy", p.manager.policy),
            ("manager/losses/value", p.manager.value),
            ("manager/losses/entropy", p.manager.entropy),
            ("charts/SPS", p.steps as f64),
            ("charts/episode_reward", p.reward),
            ("charts/death_rate", p.death_rate),
            ("skills/proxy_reward", p.proxy),
            ("skills/mi_bonus", p.bonus),
            ("skills/cells", p.cells),
            ("eval/episode_reward", f64::NAN),
        ]);
        row
    }

    /// Greedy manager and greedy skills on `episodes` AntGather episodes with seeds
    /// `seed_offset ..` (never training's): the mean episode reward. Episodes run in
    /// parallel and are summed in seed order.
    pub fn evaluate(&self, episodes: u64, seed_offset: u64) -> Result<f64, TrainError> {
        let (skills, manager, model) = (&*self.skills, &*self.manager, &self.model);
        let t_manager = self.cfg.snn.t_manager;
        let rewards: Vec<Result<f64, TrainError>> = (0..episodes)
            .into_par_iter()
            .map(|i| {
                let seed = seed_offset.wrapping_add(i) & !TRAINING_SEED_BIT;
                let mut env = AntGather::new(Arc::clone(model), seed)
                    .map_err(|e| TrainError::Game(format!("{e:#}")))?;
                let mut full = [0.0f32; OBS_GATHER];
                let mut m_acts = MonitorActs::ZERO;
                let mut s_acts = StudentActs::ZERO;
                let (mut code, mut t, mut total) = ([0.0f32; nets::CODE], 0usize, 0.0f64);
                while !env.done() {
                    env.observe(&mut full);
                    if t.is_multiple_of(t_manager) {
                        let time = t as f32 / EPISODE_STEPS as f32;
                        let (z, _) = choose_skill(manager, &full, time, None, &mut m_acts)?;
                        code = skill_code(usize::from(z));
                    }
                    let obs = ant_part(&full);
                    skills.forward(Obs::Dense(&obs), &code, &mut s_acts)?;
                    let mut bins = [0u8; N_HEADS];
                    nets::action_layout().greedy(&s_acts.logits, &mut bins)?;
                    total += f64::from(
                        env.step(&crate::env::ant::action_of(&bins))
                            .map_err(game_err)?
                            .reward,
                    );
                    t += 1;
                }
                Ok(total)
            })
            .collect();
        let mut total = 0.0;
        for r in rewards {
            total += r?;
        }
        Ok(total / episodes.max(1) as f64)
    }

    /// One iteration of the current stage, then (after the first, every `eval_every`-th and
    /// the last) an evaluation.
    pub fn iterate(&mut self) -> Result<Row, TrainError> {
        let start = Instant::now();
        let mut row = if self.pretraining() {
            self.pretrain_iteration()?
        } else {
            self.manager_iteration()?
        };
        self.iteration += 1;
        let elapsed = start.elapsed().as_secs_f64().max(1e-9);
        let s = &self.cfg.snn;
        if self.iteration == 1
            || self.iteration.is_multiple_of(s.eval_every)
            || self.global_step >= self.cfg.total_steps
        {
            self.last_eval = Some(self.evaluate(s.eval_episodes, s.eval_seed_offset)?);
        }
        for (name, v) in &mut row {
            match *name {
                "charts/SPS" => *v /= elapsed,
                "eval/episode_reward" => *v = self.last_eval.unwrap_or(f64::NAN),
                _ => {}
            }
        }
        Ok(row)
    }
}

/// The values of one metrics row.
struct RowParts {
    stage: f64,
    skill: UpdateStats,
    manager: UpdateStats,
    reward: f64,
    death_rate: f64,
    proxy: f64,
    bonus: f64,
    cells: f64,
    steps: u64,
}

/// The checkpoint payload (everything `iterate` reads).
#[derive(Debug, Serialize, Deserialize)]
struct AntSnnCheckpoint {
    seed: u64,
    total_steps: u64,
    snn: AntSnnSettings,
    skills: Vec<Vec<f32>>,
    manager: Vec<Vec<f32>>,
    skills_opt: Vec<Vec<f32>>,
    manager_opt: Vec<Vec<f32>>,
    rng: (u64, u64),
    /// Per slot: the sampling stream and the stream of episode seeds.
    slots: Vec<((u64, u64), (u64, u64))>,
    iteration: u64,
    global_step: u64,
    last_eval: Option<f64>,
}

impl AntSnnTrainer {
    /// Everything to continue bit for bit.
    pub fn checkpoint(&self) -> anyhow::Result<Vec<u8>> {
        let ck = AntSnnCheckpoint {
            seed: self.cfg.seed,
            total_steps: self.cfg.total_steps,
            snn: self.cfg.snn.clone(),
            skills: tensors_of(&*self.skills),
            manager: tensors_of(&*self.manager),
            skills_opt: self.skills_opt.state().to_vec(),
            manager_opt: self.manager_opt.state().to_vec(),
            rng: self.rng.to_parts(),
            slots: self
                .slots
                .iter()
                .map(|s| (s.rng.to_parts(), s.seeds.to_parts()))
                .collect(),
            iteration: self.iteration,
            global_step: self.global_step,
            last_eval: self.last_eval,
        };
        crate::run::encode(Self::ALGO, &ck)
    }

    /// The run `checkpoint` saved, for `cfg`.
    pub fn restore(cfg: AntSnnConfig, bytes: &[u8]) -> Result<Self, String> {
        let ck: AntSnnCheckpoint = crate::run::decode(bytes, Self::ALGO)?;
        crate::run::check_same_run(
            &(ck.seed, ck.total_steps, &ck.snn),
            &(cfg.seed, cfg.total_steps, &cfg.snn),
        )?;
        let mut t = AntSnnTrainer::new(cfg)?;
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
        for (slot, (rng, seeds)) in t.slots.iter_mut().zip(ck.slots) {
            slot.rng = parts(rng)?;
            slot.seeds = parts(seeds)?;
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

impl crate::run::Algorithm for AntSnnTrainer {
    fn name(&self) -> &'static str {
        Self::ALGO
    }

    fn iterate(&mut self) -> Result<Row, TrainError> {
        AntSnnTrainer::iterate(self)
    }

    fn global_step(&self) -> u64 {
        self.global_step
    }

    fn checkpoint(&self) -> anyhow::Result<Vec<u8>> {
        AntSnnTrainer::checkpoint(self)
    }

    /// None: the runtime's blob has no manager over discrete skills.
    fn export_blob(&self) -> anyhow::Result<Option<Vec<u8>>> {
        Ok(None)
    }

    fn learned(&self) -> Vec<&[f32]> {
        use crate::engine::grad::Tensors;
        crate::run::learned_of(
            [self.skills.tensors(), self.manager.tensors()],
            [&self.skills_opt, &self.manager_opt],
        )
    }
}
