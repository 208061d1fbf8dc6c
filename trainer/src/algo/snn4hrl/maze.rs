//! SNN4HRL's MazeBase hooks ([`MazeSnn`]) and settings (`[snn4hrl]`): the student and the
//! monitor-shaped manager on sparse observations, skill rollouts on fresh training layouts
//! with the new-cell proxy, task episodes of 40 steps, evaluation by success.
use hgr_core::heads;
use hgr_core::maze::{self, Action, ActiveIndices, State};
use hgr_core::policy::{MonitorActs, Obs, StudentActs};
use hgr_core::rng::Pcg32;
use serde::{Deserialize, Serialize};

use super::{Choice, Eval, Figures, SkillMove, Snn4hrl, SnnEnv, SnnParams};
use crate::engine::loss;
use crate::engine::ppo::{PpoConfig, TrainError};
use crate::nets::maze::{
    self as nets, CODE, Goal, HIDDEN, MazeMonitor, MonitorInput, SparseObs, StudentInput,
    StudentModel,
};
use crate::run::metrics::Row;

/// SNN4HRL's own settings (`[snn4hrl]` in a config file, on either environment; the
/// defaults are MazeBase's, [`SnnSettings::ant`] AntGather's).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
#[serde(default, deny_unknown_fields)]
pub struct SnnSettings {
    /// Parallel environments.
    pub num_envs: usize,
    /// Steps of skill pretraining; absent: 40% of the run's steps.
    pub pretrain_steps: Option<u64>,
    /// Moves per skill rollout in pretraining.
    pub skill_steps: usize,
    /// Coefficient of the proxy reward: on MazeBase the reward per move onto a cell the
    /// rollout had not visited, on AntGather per m/s of the torso's x-y speed.
    pub proxy: f32,
    /// Coefficient of the mutual-information bonus `ln p̂(z | c)`.
    pub mi_coef: f32,
    /// AntGather: side of the grid's square cells on the x-y displacement that the
    /// mutual-information bonus counts (default 1.0; MazeBase counts its own cells).
    pub cell_size: f32,
    /// Steps between manager decisions, T (MazeBase 5 = T_Tea, AntGather 50).
    pub t_manager: usize,
    /// Manager decisions per episode (t_manager × decisions = the episode: MazeBase 8 × 5,
    /// AntGather 20 × 50).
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
            cell_size: 1.0,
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

impl SnnSettings {
    /// AntGather's defaults: 16 environments, skill rollouts of 200 moves, the proxy on
    /// speed, cells of 1, T = 50 over 20 decisions, one rollout or episode per
    /// environment per iteration, 8 evaluation episodes.
    pub fn ant() -> Self {
        SnnSettings {
            num_envs: 16,
            skill_steps: 200,
            t_manager: 50,
            decisions: 20,
            episodes_per_iteration: 1,
            eval_episodes: 8,
            ..SnnSettings::default()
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
        MazeSnn::params(self).pretrain_steps()
    }

    /// Checks every value, naming the first bad one by its key under `[snn4hrl]`.
    pub fn validate(&self) -> Result<(), String> {
        MazeSnn::params(self).validate("MazeBase", usize::from(maze::DEFAULT_STEP_LIMIT))
    }
}

/// An SNN4HRL run on MazeBase in progress.
pub type SnnTrainer = Snn4hrl<MazeSnn>;

/// MazeBase under SNN4HRL: the maps of the skill rollouts (the run's map and task), of the
/// manager's episodes (the same with the 40-step limit) and of evaluation (the task's own
/// limit).
#[derive(Debug, Clone, Copy)]
pub struct MazeSnn {
    rollouts: maze::Config,
    episodes: maze::Config,
    eval: maze::Config,
}

/// A MazeBase skill rollout: the layout, the cells visited and where the agent started.
#[derive(Debug)]
pub struct MazeRollout {
    state: State,
    visited: Vec<bool>,
    start: (usize, usize),
    acts: StudentActs<HIDDEN, { maze::N_ACTIONS }>,
}

/// A MazeBase task episode.
#[derive(Debug)]
pub struct MazeEpisode {
    state: State,
    /// The step limit, the denominator of the manager's time fraction.
    limit: f32,
    manager: MonitorActs<HIDDEN, { maze::N_ACTIONS }>,
    skill: StudentActs<HIDDEN, { maze::N_ACTIONS }>,
}

impl MazeEpisode {
    fn new(state: State) -> Self {
        MazeEpisode {
            limit: f32::from(state.step_limit()),
            state,
            manager: MonitorActs::ZERO,
            skill: StudentActs::ZERO,
        }
    }
}

/// A sampled action (or skill) and its log-probability.
#[inline(always)]
fn sample(logits: &[f32], rng: &mut Pcg32) -> Result<(u8, f32), TrainError> {
    let a = heads::sample(logits, rng)? as u8;
    Ok((
        a,
        loss::categorical_log_prob(logits, nets::action_layout(), &[a]),
    ))
}

impl SnnEnv for MazeSnn {
    super::compiled_here!();
    type Config = SnnConfig;
    type Settings = SnnSettings;
    type Skills = StudentModel;
    type Manager = MazeMonitor;
    /// The observation buffer.
    type World = ActiveIndices;
    type Rollout = MazeRollout;
    type Episode = MazeEpisode;

    const ALGO: &'static str = "snn4hrl";
    const GROUP: usize = 4;
    const EPISODE_STREAM: u64 = 1000;
    const EPISODES_FIRST: bool = true;
    const EVAL: Eval = Eval::SuccessRate;

    fn params(cfg: &SnnConfig) -> SnnParams {
        let s = &cfg.snn;
        SnnParams {
            seed: cfg.seed,
            total_steps: cfg.total_steps,
            pretrain_steps: s.pretrain_steps,
            num_envs: s.num_envs,
            skill_steps: s.skill_steps,
            proxy: s.proxy,
            mi_coef: s.mi_coef,
            t_manager: s.t_manager,
            decisions: s.decisions,
            episodes_per_iteration: s.episodes_per_iteration,
            eval_every: s.eval_every,
            eval_episodes: s.eval_episodes,
            eval_seed_offset: s.eval_seed_offset,
            skill_ppo: s.skill_ppo.clone(),
            manager_ppo: s.manager_ppo.clone(),
        }
    }

    fn settings(cfg: &SnnConfig) -> &SnnSettings {
        &cfg.snn
    }

    fn validate(cfg: &SnnConfig) -> Result<(), String> {
        cfg.validate()
    }

    fn new(cfg: &SnnConfig) -> Result<Self, String> {
        let m = cfg.maze;
        let bad = |e: hgr_core::Error| e.to_string();
        Ok(MazeSnn {
            rollouts: m,
            episodes: m.with_step_limit(maze::DEFAULT_STEP_LIMIT).map_err(bad)?,
            eval: maze::Config::with_task(m.width(), m.height(), m.task()).map_err(bad)?,
        })
    }

    fn new_skills(rng: &mut Pcg32) -> Box<StudentModel> {
        Box::new(StudentModel::new(rng))
    }

    fn new_manager(rng: &mut Pcg32) -> Box<MazeMonitor> {
        nets::new_monitor(rng)
    }

    fn world(&self) -> Result<ActiveIndices, String> {
        Ok(ActiveIndices::new())
    }

    #[inline(always)]
    fn rollout(
        &self,
        _: &mut ActiveIndices,
        episodes: &mut Pcg32,
    ) -> Result<MazeRollout, TrainError> {
        let state = State::generate_training(self.rollouts, episodes);
        let (w, h) = (self.rollouts.width(), self.rollouts.height());
        let (x0, y0) = state.agent();
        let mut visited = vec![false; w * h];
        visited[x0 * h + y0] = true;
        Ok(MazeRollout {
            state,
            visited,
            start: (x0, y0),
            acts: StudentActs::ZERO,
        })
    }

    #[inline(always)]
    fn skill_move(
        &self,
        skills: &StudentModel,
        obs_buf: &mut ActiveIndices,
        r: &mut MazeRollout,
        _: usize,
        code: &[f32; CODE],
        proxy: f32,
        rng: &mut Pcg32,
    ) -> Result<SkillMove<StudentInput>, TrainError> {
        r.state.observe_active(obs_buf);
        let obs = SparseObs::from_buffer(obs_buf).map_err(TrainError::Game)?;
        skills
            .student
            .forward(Obs::Sparse(obs.as_slice()), code, &mut r.acts)?;
        let (a, logp) = sample(&r.acts.logits, rng)?;
        let action = Action::try_from(a)?;
        if action != Action::Stop {
            r.state.step(action)?;
            r.state.restart();
        }
        let (w, h) = (self.rollouts.width(), self.rollouts.height());
        let (x, y) = r.state.agent();
        let new_cell = !r.visited[x * h + y];
        r.visited[x * h + y] = true;
        // The displacement, offset to stay non-negative: a cell key of the (2w × 2h) grid.
        let (dx, dy) = (x + w - r.start.0, y + h - r.start.1);
        let reward = if new_cell { proxy } else { 0.0 };
        Ok(SkillMove {
            input: StudentInput {
                obs,
                goal: Goal::Code(*code),
                action: a,
            },
            logp,
            value: r.acts.value,
            proxy: reward,
            reward,
            cell: (dx * 2 * h + dy) as u32,
            died: false,
        })
    }

    #[inline(always)]
    fn episode(
        &self,
        _: &mut ActiveIndices,
        episodes: &mut Pcg32,
    ) -> Result<MazeEpisode, TrainError> {
        Ok(MazeEpisode::new(State::generate_training(
            self.episodes,
            episodes,
        )))
    }

    fn eval_episode(&self, seed: u64) -> Result<(ActiveIndices, MazeEpisode), TrainError> {
        Ok((
            ActiveIndices::new(),
            MazeEpisode::new(State::generate(self.eval, seed)),
        ))
    }

    #[inline(always)]
    fn done(_: &ActiveIndices, e: &MazeEpisode) -> bool {
        e.state.is_done()
    }

    #[inline(always)]
    fn choose(
        manager: &MazeMonitor,
        obs_buf: &mut ActiveIndices,
        e: &mut MazeEpisode,
        rng: Option<&mut Pcg32>,
    ) -> Result<Choice<MonitorInput>, TrainError> {
        e.state.observe_active(obs_buf);
        let obs = SparseObs::from_buffer(obs_buf).map_err(TrainError::Game)?;
        let time = f32::from(e.state.steps()) / e.limit;
        manager.forward(Obs::Sparse(obs.as_slice()), time, &mut e.manager)?;
        let skill = match rng {
            Some(rng) => heads::sample(&e.manager.logits, rng)?,
            None => heads::greedy(&e.manager.logits)?,
        } as u8;
        let logp = loss::categorical_log_prob(&e.manager.logits, nets::action_layout(), &[skill]);
        Ok(Choice {
            input: MonitorInput {
                obs,
                time,
                action: skill,
            },
            skill,
            logp,
            value: e.manager.value,
        })
    }

    #[inline(always)]
    fn act(
        skills: &StudentModel,
        obs_buf: &mut ActiveIndices,
        e: &mut MazeEpisode,
        code: &[f32; CODE],
        rng: Option<&mut Pcg32>,
    ) -> Result<super::Outcome, TrainError> {
        e.state.observe_active(obs_buf);
        skills
            .student
            .forward(Obs::Sparse(obs_buf.as_slice()), code, &mut e.skill)?;
        let action = match rng {
            Some(rng) => Action::try_from(sample(&e.skill.logits, rng)?.0)?,
            // The deployed student's decoding, as every greedy MazeBase evaluation.
            None => crate::algo::oracle::deployed_action(&e.skill.logits, &e.state)?,
        };
        let tr = e.state.step(action)?;
        Ok(super::Outcome {
            reward: tr.reward,
            completed: tr.completed,
            died: false,
        })
    }

    fn columns(f: &Figures) -> Row {
        vec![
            ("charts/success_rate", f.per_run(f.successes as f64)),
            ("charts/episode_reward", f.per_run(f.reward)),
            ("skills/proxy_reward", f.proxy),
            ("skills/mi_bonus", f.bonus),
        ]
    }
}
