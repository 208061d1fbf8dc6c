//! SNN4HRL on MazeBase (Florensa et al., "Stochastic neural networks for hierarchical
//! reinforcement learning"), kept small on the existing PPO engine and networks. SNN4HRL on
//! AntGather is [`crate::algo::snn4hrl::ant`], which shares [`mi_bonus`] and [`skill_code`].
//!
//! # What is built
//! - **Skills**: S = 6 skills share one network, the student π_S(a | s, g) conditioned on a
//!   fixed code per skill, `g_z = 5·e_z` (the latent of the stochastic network, one-hot as in
//!   SNN4HRL's categorical latent). Pretraining plays rollouts of `skill_steps` moves from
//!   fresh training layouts with a skill drawn uniformly per rollout; the task's reward, the
//!   door's meaning and the step limit are ignored (`stop` is a no-op).
//! - **Proxy reward**: `proxy` for every move onto a cell the rollout had not visited (on
//!   the ant the proxy is the speed of the centre of mass; on a grid, covering new cells is
//!   the same "move somewhere" incentive).
//! - **Mutual-information bonus**: the grid of visited cells, as displacements from the
//!   rollout's start (SNN4HRL's ant always starts at the origin; MazeBase layouts start
//!   anywhere, so the displacement is what a skill controls). After each batch, counts
//!   `n(z, c)` over every step of the batch give `p̂(z | c) = n(z, c) / Σ_z' n(z', c)`, and
//!   each step earns `mi_coef · ln p̂(z | c)` at the cell it reached: a skill is paid for
//!   going where other skills do not, which maximises a lower bound of `I(z; c)`.
//! - **Manager**: after `pretrain_steps`, the skills are frozen and a manager (the monitor-
//!   shaped network: observation + fraction of the episode used, 6 outputs = the 6 skills)
//!   picks a skill every `t_manager` steps on the task; it learns by PPO from the summed
//!   external reward of its macro-steps (entropy β = 0.01), with episodes of
//!   `t_manager × decisions` = 40 steps like HGR's.
//! - **Evaluation** (`eval/success_rate`): greedy manager and greedy skills on seeds training
//!   never uses. The runtime's blob format has no manager, so no `agent.blob` is written.
//!
//! # Differences from the original
//! - The skill network is the student MLP with a one-hot code input, not the bilinear
//!   integration layer of the SNN paper (the integration is one of several the paper tries).
//! - Skills and manager use PPO (the original uses TRPO), like every algorithm here.
//! - The manager sees the full observation, as HGR's teacher does.
pub mod ant;
use std::time::Instant;

use hgr_core::heads;
use hgr_core::maze::{self, Action, ActiveIndices, State};
use hgr_core::policy::{MonitorActs, Obs, StudentActs};
use hgr_core::rng::Pcg32;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use crate::engine::grad::{load_tensors, tensors_of};
use crate::engine::loss::{self, Target};
use crate::engine::optim::RmsProp;
use crate::engine::ppo::{self, PpoConfig, TrainError, UpdateStats};
use crate::nets::maze::{
    self as maze_nets, CODE, Goal, MazeMonitor, MonitorInput, SparseObs, StudentInput, StudentModel,
};
use crate::run::metrics::Row;

pub use hgr_core::maze::TRAINING_SEED_BIT;

/// Number of skills: the manager's network has one output per MazeBase action.
pub const SKILLS: usize = maze::N_ACTIONS;

/// Environments per parallel task (fixed, so sums do not depend on the thread count).
const ENV_GROUP: usize = 4;

/// SNN4HRL's own settings (`[snn4hrl]` in a config file).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct SnnSettings {
    /// Parallel environments.
    pub num_envs: usize,
    /// Steps of skill pretraining; absent: 40% of the run's steps.
    pub pretrain_steps: Option<u64>,
    /// Moves per skill rollout in pretraining.
    pub skill_steps: usize,
    /// Reward per move onto a cell the rollout had not visited.
    pub proxy: f32,
    /// Coefficient of the mutual-information bonus `ln p̂(z | c)`.
    pub mi_coef: f32,
    /// Steps between manager decisions, T (= T_Tea = 5).
    pub t_manager: usize,
    /// Manager decisions per episode (8: episodes of 40 steps).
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

impl Default for SnnSettings {
    fn default() -> Self {
        SnnSettings {
            num_envs: 64,
            pretrain_steps: None,
            skill_steps: 20,
            proxy: 1.0,
            mi_coef: 0.5,
            t_manager: 5,
            decisions: 8,
            episodes_per_iteration: 2,
            eval_every: 10,
            eval_episodes: 200,
            eval_seed_offset: 0,
            skill_ppo: PpoConfig::default(),
            manager_ppo: PpoConfig {
                ent_coef: 0.01,
                ..PpoConfig::default()
            },
        }
    }
}

/// An SNN4HRL run's settings.
#[derive(Debug, Clone, PartialEq)]
pub struct SnnConfig {
    /// Map and task.
    pub maze: maze::Config,
    /// Run seed.
    pub seed: u64,
    /// Environment steps of the whole run.
    pub total_steps: u64,
    /// The rest.
    pub snn: SnnSettings,
}

impl SnnConfig {
    /// Steps of skill pretraining.
    pub fn pretrain_steps(&self) -> u64 {
        self.snn.pretrain_steps.unwrap_or(self.total_steps / 5 * 2)
    }

    /// Checks every value, naming the first bad one by its key under `[snn4hrl]`.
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
        if s.t_manager * s.decisions != usize::from(maze::DEFAULT_STEP_LIMIT) {
            return Err(format!(
                "decisions {}: t_manager × decisions must be the {}-step episode",
                s.decisions,
                maze::DEFAULT_STEP_LIMIT
            ));
        }
        if !(s.proxy.is_finite() && s.mi_coef.is_finite() && s.mi_coef >= 0.0) {
            return Err("proxy and mi_coef must be finite, mi_coef non-negative".into());
        }
        if s.eval_seed_offset
            .checked_add(s.eval_episodes)
            .is_none_or(|e| e > TRAINING_SEED_BIT)
        {
            return Err("eval_seed_offset: evaluation seeds must stay below 2^63".into());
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

#[derive(Debug, Clone)]
struct Slot {
    layouts: Pcg32,
    rng: Pcg32,
    obs: ActiveIndices,
}

#[derive(Debug, Clone, Copy)]
struct SkillStep {
    input: StudentInput,
    logp: f32,
    value: f32,
    skill: usize,
    cell: u32,
    new_cell: bool,
    done: bool,
}

#[derive(Debug, Clone, Copy)]
struct ManagerStep {
    input: MonitorInput,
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
    successes: u64,
    reward: f64,
}

/// An SNN4HRL run in progress.
#[derive(Debug)]
pub struct SnnTrainer {
    cfg: SnnConfig,
    skills: StudentModel,
    skills_opt: RmsProp,
    manager: Box<MazeMonitor>,
    manager_opt: RmsProp,
    slots: Vec<Slot>,
    rng: Pcg32,
    iteration: u64,
    global_step: u64,
    last_eval: Option<f64>,
}

fn sample(logits: &[f32], rng: &mut Pcg32) -> Result<(u8, f32), TrainError> {
    let a = heads::sample(logits, rng)? as u8;
    Ok((
        a,
        loss::categorical_log_prob(logits, maze_nets::action_layout(), &[a]),
    ))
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

/// PPO targets of whole episodes (nothing bootstrapped).
fn episode_targets(
    rewards: &[f32],
    values: &[f32],
    dones: &[bool],
    logps: &[f32],
    ppo: &PpoConfig,
    out: &mut Vec<Target>,
) {
    let n = rewards.len();
    let (mut adv, mut ret) = (vec![0.0; n], vec![0.0; n]);
    ppo::gae(
        rewards,
        values,
        dones,
        0.0,
        ppo.gamma,
        ppo.gae_lambda,
        &mut adv,
        &mut ret,
    );
    for k in 0..n {
        out.push(target(logps[k], adv[k], ret[k]));
    }
}

impl SnnTrainer {
    /// The name in checkpoints and logs.
    pub const ALGO: &'static str = "snn4hrl";

    /// A new run from `cfg.seed`.
    pub fn new(cfg: SnnConfig) -> Result<Self, String> {
        cfg.validate()?;
        let mut init = Pcg32::for_stream(cfg.seed, 0);
        let skills = StudentModel::new(&mut init);
        let manager = maze_nets::new_monitor(&mut init);
        let slots = (0..cfg.snn.num_envs)
            .map(|i| Slot {
                layouts: Pcg32::for_stream(cfg.seed, 1000 + i as u64),
                rng: Pcg32::for_stream(cfg.seed, 2 + i as u64),
                obs: ActiveIndices::new(),
            })
            .collect();
        Ok(SnnTrainer {
            skills_opt: cfg.snn.skill_ppo.optimizer(&skills),
            manager_opt: cfg.snn.manager_ppo.optimizer(&*manager),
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
    pub fn skills(&self) -> &StudentModel {
        &self.skills
    }

    /// One skill rollout from a fresh layout (module doc).
    fn skill_rollout(
        skills: &StudentModel,
        maze: maze::Config,
        len: usize,
        slot: &mut Slot,
        out: &mut Vec<SkillStep>,
    ) -> Result<(), TrainError> {
        let mut state = State::generate_training(maze, &mut slot.layouts);
        let z = (slot.rng.next_u32() as usize) % SKILLS;
        let code = skill_code(z);
        let (w, h) = (maze.width(), maze.height());
        let (x0, y0) = state.agent();
        let mut visited = vec![false; w * h];
        visited[x0 * h + y0] = true;
        let mut acts = StudentActs::ZERO;
        for t in 0..len {
            state.observe_active(&mut slot.obs);
            let obs = SparseObs::from_buffer(&slot.obs).map_err(TrainError::Game)?;
            skills
                .student
                .forward(Obs::Sparse(obs.as_slice()), &code, &mut acts)?;
            let (a, logp) = sample(&acts.logits, &mut slot.rng)?;
            let action = Action::try_from(a)?;
            if action != Action::Stop {
                state.step(action)?;
                state.restart();
            }
            let (x, y) = state.agent();
            let new_cell = !visited[x * h + y];
            visited[x * h + y] = true;
            let (dx, dy) = (x + w - x0, y + h - y0);
            out.push(SkillStep {
                input: StudentInput {
                    obs,
                    goal: Goal::Code(code),
                    action: a,
                },
                logp,
                value: acts.value,
                skill: z,
                cell: (dx * 2 * h + dy) as u32,
                new_cell,
                done: t + 1 == len,
            });
        }
        Ok(())
    }

    fn pretrain_iteration(&mut self) -> Result<Row, TrainError> {
        let (maze, len, n) = (
            self.cfg.maze,
            self.cfg.snn.skill_steps,
            self.cfg.snn.episodes_per_iteration,
        );
        let skills = &self.skills;
        let groups: Vec<Result<Vec<SkillStep>, TrainError>> = self
            .slots
            .par_chunks_mut(ENV_GROUP)
            .map(|slots| {
                let mut out = Vec::new();
                for slot in slots {
                    for _ in 0..n {
                        Self::skill_rollout(skills, maze, len, slot, &mut out)?;
                    }
                }
                Ok(out)
            })
            .collect();
        let mut steps = Vec::new();
        for g in groups {
            steps.extend(g?);
        }
        let pairs: Vec<(usize, u32)> = steps.iter().map(|s| (s.skill, s.cell)).collect();
        let bonus = mi_bonus(&pairs, self.cfg.snn.mi_coef);
        let proxy = self.cfg.snn.proxy;
        let rewards: Vec<f32> = steps
            .iter()
            .zip(&bonus)
            .map(|(s, b)| if s.new_cell { proxy } else { 0.0 } + b)
            .collect();
        let values: Vec<f32> = steps.iter().map(|s| s.value).collect();
        let dones: Vec<bool> = steps.iter().map(|s| s.done).collect();
        let logps: Vec<f32> = steps.iter().map(|s| s.logp).collect();
        let mut targets = Vec::with_capacity(steps.len());
        episode_targets(
            &rewards,
            &values,
            &dones,
            &logps,
            &self.cfg.snn.skill_ppo,
            &mut targets,
        );
        let inputs: Vec<StudentInput> = steps.iter().map(|s| s.input).collect();
        let stats = ppo::update(
            &mut self.skills,
            &mut self.skills_opt,
            &inputs,
            &targets,
            &self.cfg.snn.skill_ppo,
            &mut self.rng,
            self.iteration,
        )?;
        self.global_step += steps.len() as u64;
        let count = steps.len().max(1) as f64;
        let proxy_mean =
            steps.iter().filter(|s| s.new_cell).count() as f64 * f64::from(proxy) / count;
        let bonus_mean = bonus.iter().map(|&b| f64::from(b)).sum::<f64>() / count;
        Ok(self.row(
            0.0,
            stats,
            UpdateStats::default(),
            0.0,
            0.0,
            proxy_mean,
            bonus_mean,
        ))
    }

    /// One task episode: the manager picks a skill every `t_manager` steps.
    fn manager_episode(
        skills: &StudentModel,
        manager: &MazeMonitor,
        cfg: &SnnConfig,
        slot: &mut Slot,
        batch: &mut ManagerBatch,
    ) -> Result<(), TrainError> {
        let maze = cfg.maze.with_step_limit(maze::DEFAULT_STEP_LIMIT)?;
        let mut state = State::generate_training(maze, &mut slot.layouts);
        let limit = f32::from(state.step_limit());
        let mut m_acts = MonitorActs::ZERO;
        let mut s_acts = StudentActs::ZERO;
        let (mut total, mut completed) = (0.0f32, false);
        while !state.is_done() {
            state.observe_active(&mut slot.obs);
            let obs = SparseObs::from_buffer(&slot.obs).map_err(TrainError::Game)?;
            let time = f32::from(state.steps()) / limit;
            manager.forward(Obs::Sparse(obs.as_slice()), time, &mut m_acts)?;
            let (z, logp) = sample(&m_acts.logits, &mut slot.rng)?;
            let code = skill_code(usize::from(z));
            let mut macro_reward = 0.0;
            for _ in 0..cfg.snn.t_manager {
                if state.is_done() {
                    break;
                }
                state.observe_active(&mut slot.obs);
                skills
                    .student
                    .forward(Obs::Sparse(slot.obs.as_slice()), &code, &mut s_acts)?;
                let (a, _) = sample(&s_acts.logits, &mut slot.rng)?;
                let tr = state.step(Action::try_from(a)?)?;
                macro_reward += tr.reward;
                completed |= tr.completed;
                batch.env_steps += 1;
            }
            total += macro_reward;
            batch.steps.push(ManagerStep {
                input: MonitorInput {
                    obs,
                    time,
                    action: z,
                },
                logp,
                value: m_acts.value,
                reward: macro_reward,
                done: state.is_done(),
            });
        }
        batch.episodes += 1;
        batch.successes += u64::from(completed);
        batch.reward += f64::from(total);
        Ok(())
    }

    fn manager_iteration(&mut self) -> Result<Row, TrainError> {
        let (skills, manager, cfg) = (&self.skills, &*self.manager, &self.cfg);
        let n = cfg.snn.episodes_per_iteration;
        let groups: Vec<Result<ManagerBatch, TrainError>> = self
            .slots
            .par_chunks_mut(ENV_GROUP)
            .map(|slots| {
                let mut batch = ManagerBatch::default();
                for slot in slots {
                    for _ in 0..n {
                        Self::manager_episode(skills, manager, cfg, slot, &mut batch)?;
                    }
                }
                Ok(batch)
            })
            .collect();
        let mut all = ManagerBatch::default();
        for g in groups {
            let g = g?;
            all.steps.extend(g.steps);
            all.env_steps += g.env_steps;
            all.episodes += g.episodes;
            all.successes += g.successes;
            all.reward += g.reward;
        }
        let s = &all.steps;
        let mut targets = Vec::with_capacity(s.len());
        episode_targets(
            &s.iter().map(|m| m.reward).collect::<Vec<_>>(),
            &s.iter().map(|m| m.value).collect::<Vec<_>>(),
            &s.iter().map(|m| m.done).collect::<Vec<_>>(),
            &s.iter().map(|m| m.logp).collect::<Vec<_>>(),
            &self.cfg.snn.manager_ppo,
            &mut targets,
        );
        let inputs: Vec<MonitorInput> = s.iter().map(|m| m.input).collect();
        let stats = ppo::update(
            &mut *self.manager,
            &mut self.manager_opt,
            &inputs,
            &targets,
            &self.cfg.snn.manager_ppo,
            &mut self.rng,
            self.iteration,
        )?;
        self.global_step += all.env_steps;
        let per = |v: f64| {
            if all.episodes == 0 {
                0.0
            } else {
                v / all.episodes as f64
            }
        };
        Ok(self.row(
            1.0,
            UpdateStats::default(),
            stats,
            per(all.successes as f64),
            per(all.reward),
            0.0,
            0.0,
        ))
    }

    #[allow(clippy::too_many_arguments)]
    fn row(
        &self,
        stage: f64,
        skill: UpdateStats,
        manager: UpdateStats,
        success: f64,
        reward: f64,
        proxy: f64,
        bonus: f64,
    ) -> Row {
        let mut row = vec![("global_step", self.global_step as f64), ("stage", stage)];
        row.extend(crate::run::metrics::loss_columns(&skill));
        row.extend([
            ("manager/losses/policy", manager.policy),
            ("manager/losses/value", manager.value),
            ("manager/losses/entropy", manager.entropy),
            ("charts/SPS", 0.0),
            ("charts/success_rate", success),
            ("charts/episode_reward", reward),
            ("skills/proxy_reward", proxy),
            ("skills/mi_bonus", bonus),
            ("eval/success_rate", f64::NAN),
        ]);
        row
    }

    /// Greedy manager and skills on `episodes` unseen seeds from `seed_offset`: the fraction
    /// that completed the task.
    pub fn evaluate(&self, episodes: u64, seed_offset: u64) -> Result<f64, TrainError> {
        let maze = maze::Config::with_task(
            self.cfg.maze.width(),
            self.cfg.maze.height(),
            self.cfg.maze.task(),
        )?;
        let mut obs = ActiveIndices::new();
        let mut successes = 0u64;
        for i in 0..episodes {
            let mut state = State::generate(maze, seed_offset.wrapping_add(i) & !TRAINING_SEED_BIT);
            let limit = f32::from(state.step_limit());
            let (mut code, mut t, mut done) = ([0.0; CODE], 0usize, false);
            while !state.is_done() {
                state.observe_active(&mut obs);
                let o = Obs::Sparse(obs.as_slice());
                if t.is_multiple_of(self.cfg.snn.t_manager) {
                    let mut acts = MonitorActs::ZERO;
                    self.manager
                        .forward(o, f32::from(state.steps()) / limit, &mut acts)?;
                    code = skill_code(heads::greedy(&acts.logits)?);
                }
                let mut acts = StudentActs::ZERO;
                self.skills.student.forward(o, &code, &mut acts)?;
                let a = crate::algo::oracle::deployed_action(&acts.logits, &state)?;
                done |= state.step(a)?.completed;
                t += 1;
            }
            successes += u64::from(done);
        }
        Ok(if episodes == 0 {
            0.0
        } else {
            successes as f64 / episodes as f64
        })
    }

    /// One iteration of the current stage, then (after the first, every `eval_every`-th and
    /// the last) an evaluation.
    pub fn iterate(&mut self) -> Result<Row, TrainError> {
        let start = Instant::now();
        let before = self.global_step;
        let mut row = if self.pretraining() {
            self.pretrain_iteration()?
        } else {
            self.manager_iteration()?
        };
        self.iteration += 1;
        let sps = (self.global_step - before) as f64 / start.elapsed().as_secs_f64().max(1e-9);
        let s = &self.cfg.snn;
        if self.iteration == 1
            || self.iteration.is_multiple_of(s.eval_every)
            || self.global_step >= self.cfg.total_steps
        {
            self.last_eval = Some(self.evaluate(s.eval_episodes, s.eval_seed_offset)?);
        }
        for (name, v) in &mut row {
            match *name {
                "charts/SPS" => *v = sps,
                "eval/success_rate" => *v = self.last_eval.unwrap_or(f64::NAN),
                _ => {}
            }
        }
        Ok(row)
    }
}

/// The checkpoint payload (everything `iterate` reads).
#[derive(Debug, Serialize, Deserialize)]
struct SnnCheckpoint {
    seed: u64,
    total_steps: u64,
    snn: SnnSettings,
    skills: Vec<Vec<f32>>,
    manager: Vec<Vec<f32>>,
    skills_opt: Vec<Vec<f32>>,
    manager_opt: Vec<Vec<f32>>,
    rng: (u64, u64),
    slots: Vec<((u64, u64), (u64, u64))>,
    iteration: u64,
    global_step: u64,
    last_eval: Option<f64>,
}

impl SnnTrainer {
    /// Everything to continue bit for bit.
    pub fn checkpoint(&self) -> anyhow::Result<Vec<u8>> {
        let ck = SnnCheckpoint {
            seed: self.cfg.seed,
            total_steps: self.cfg.total_steps,
            snn: self.cfg.snn.clone(),
            skills: tensors_of(&self.skills),
            manager: tensors_of(&*self.manager),
            skills_opt: self.skills_opt.state().to_vec(),
            manager_opt: self.manager_opt.state().to_vec(),
            rng: self.rng.to_parts(),
            slots: self
                .slots
                .iter()
                .map(|s| (s.layouts.to_parts(), s.rng.to_parts()))
                .collect(),
            iteration: self.iteration,
            global_step: self.global_step,
            last_eval: self.last_eval,
        };
        crate::run::encode(Self::ALGO, &ck)
    }

    /// The run `checkpoint` saved, for `cfg`.
    pub fn restore(cfg: SnnConfig, bytes: &[u8]) -> Result<Self, String> {
        let ck: SnnCheckpoint = crate::run::decode(bytes, Self::ALGO)?;
        crate::run::check_same_run(
            &(ck.seed, ck.total_steps, &ck.snn),
            &(cfg.seed, cfg.total_steps, &cfg.snn),
        )?;
        let mut t = SnnTrainer::new(cfg)?;
        load_tensors(&mut t.skills, &ck.skills, "skills")?;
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
        for (slot, (layouts, rng)) in t.slots.iter_mut().zip(ck.slots) {
            slot.layouts = parts(layouts)?;
            slot.rng = parts(rng)?;
        }
        t.iteration = ck.iteration;
        t.global_step = ck.global_step;
        t.last_eval = ck.last_eval;
        Ok(t)
    }
}

impl crate::run::Algorithm for SnnTrainer {
    fn name(&self) -> &'static str {
        Self::ALGO
    }

    fn iterate(&mut self) -> Result<Row, TrainError> {
        SnnTrainer::iterate(self)
    }

    fn global_step(&self) -> u64 {
        self.global_step
    }

    fn checkpoint(&self) -> anyhow::Result<Vec<u8>> {
        SnnTrainer::checkpoint(self)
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
