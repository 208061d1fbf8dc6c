//! SNN4HRL's AntGather hooks ([`AntSnn`]) and settings (`[snn4hrl]`): the ant's
//! student on its 125 values and a manager over all 145, skill rollouts on the plain ant with
//! the speed proxy, the x-y grid and death, 1000-step AntGather episodes scored by reward.
//! The algorithm and its differences from SNN4HRL's are [`crate::algo::snn4hrl`]'s.
use crate::algo::snn4hrl::SnnSettings;
use hgr_core::policy::{MonitorActs, Obs, StudentActs};
use hgr_core::rng::Pcg32;

use super::{Choice, Eval, Figures, Outcome, SkillMove, Snn4hrl, SnnEnv, SnnParams};
pub use super::{mi_bonus, skill_code};
use crate::algo::hgr::ant::sample_bins;
use crate::engine::loss;
use crate::engine::ppo::TrainError;
use crate::env::ant::gather::{AntGather, EPISODE_STEPS, OBS_GATHER};
use crate::env::ant::{AntModel, DEATH_REWARD, N_HEADS, OBS_ANT, action_of, training_seed};
use crate::nets::ant::{
    self as nets, AntManager, AntManagerInput, AntObs, AntSkillInput, AntStudent, CODE, HIDDEN,
    LOGITS, SKILLS,
};
use crate::run::metrics::Row;

/// An SNN4HRL run on the ant.
#[derive(Debug, Clone, PartialEq)]
pub struct AntSnnConfig {
    /// Run seed.
    pub seed: u64,
    /// Environment steps of the whole run.
    pub total_steps: u64,
    /// The rest.
    pub snn: SnnSettings,
}

impl AntSnnConfig {
    /// Steps of skill pretraining.
    pub fn pretrain_steps(&self) -> u64 {
        AntSnn::params(self).pretrain_steps()
    }

    /// Checks every value, naming the first bad one by its key under `[snn4hrl]`.
    pub fn validate(&self) -> Result<(), String> {
        AntSnn::params(self).validate("AntGather", EPISODE_STEPS as usize)?;
        let s = &self.snn;
        if s.num_envs > 4096 {
            return Err(format!("num_envs must be at most 4096, got {}", s.num_envs));
        }
        if s.skill_steps > 100_000 {
            return Err(format!(
                "skill_steps must be at most 100000, got {}",
                s.skill_steps
            ));
        }
        if !(s.cell_size.is_finite() && s.cell_size > 0.0) {
            return Err(format!(
                "cell_size must be positive and finite, got {}",
                s.cell_size
            ));
        }
        Ok(())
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

/// An SNN4HRL run on the ant in progress.
pub type AntSnnTrainer = Snn4hrl<AntSnn>;

/// AntGather under SNN4HRL: the compiled model every environment shares, its time step (the
/// proxy's speed is per second) and the grid's cell size.
#[derive(Debug)]
pub struct AntSnn {
    model: AntModel,
    dt: f32,
    cell_size: f32,
}

/// A skill rollout on the plain ant: the torso's start in x-y and the scratch.
#[derive(Debug)]
pub struct AntRollout {
    start: (f64, f64),
    obs: AntObs,
    acts: StudentActs<HIDDEN, LOGITS>,
}

/// An AntGather episode: the observation after the last step, the steps taken, the scratch.
#[derive(Debug)]
pub struct AntEpisode {
    full: [f32; OBS_GATHER],
    t: usize,
    manager: MonitorActs<HIDDEN, SKILLS>,
    skill: StudentActs<HIDDEN, LOGITS>,
}

impl AntEpisode {
    /// The episode `env` was just reset to.
    fn start(env: &AntGather) -> Self {
        let mut e = AntEpisode {
            full: [0.0; OBS_GATHER],
            t: 0,
            manager: MonitorActs::ZERO,
            skill: StudentActs::ZERO,
        };
        env.observe(&mut e.full);
        e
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

impl SnnEnv for AntSnn {
    super::compiled_here!();
    type Config = AntSnnConfig;
    type Settings = SnnSettings;
    type Skills = AntStudent;
    type Manager = AntManager;
    /// An AntGather (its plain ant runs the skill rollouts).
    type World = AntGather;
    type Rollout = AntRollout;
    type Episode = AntEpisode;

    const ALGO: &'static str = "snn4hrl-ant";
    const GROUP: usize = 1;
    const EPISODE_STREAM: u64 = 10_000;
    const EPISODES_FIRST: bool = false;
    const EVAL: Eval = Eval::EpisodeReward;

    fn params(cfg: &AntSnnConfig) -> SnnParams {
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

    fn settings(cfg: &AntSnnConfig) -> &SnnSettings {
        &cfg.snn
    }

    fn validate(cfg: &AntSnnConfig) -> Result<(), String> {
        cfg.validate()
    }

    /// Compiles the ant model once for every environment.
    fn new(cfg: &AntSnnConfig) -> Result<Self, String> {
        let model = crate::env::ant::load_model().map_err(|e| format!("{e:#}"))?;
        Ok(AntSnn {
            dt: model.opt().timestep as f32,
            model,
            cell_size: cfg.snn.cell_size,
        })
    }

    fn new_skills(rng: &mut Pcg32) -> Box<AntStudent> {
        nets::new_skills(rng)
    }

    fn new_manager(rng: &mut Pcg32) -> Box<AntManager> {
        nets::new_manager(rng)
    }

    fn world(&self) -> Result<AntGather, String> {
        AntGather::new(AntModel::clone(&self.model), super::TRAINING_SEED_BIT)
            .map_err(|e| format!("{e:#}"))
    }

    #[inline(always)]
    fn rollout(&self, env: &mut AntGather, seeds: &mut Pcg32) -> Result<AntRollout, TrainError> {
        let seed = training_seed(seeds);
        let ant = env.ant_mut();
        ant.reset(seed);
        let [x0, y0, _] = ant.torso_pos();
        Ok(AntRollout {
            start: (x0, y0),
            obs: [0.0; OBS_ANT],
            acts: StudentActs::ZERO,
        })
    }

    #[inline(always)]
    fn skill_move(
        &self,
        skills: &AntStudent,
        env: &mut AntGather,
        r: &mut AntRollout,
        z: usize,
        code: &[f32; CODE],
        proxy: f32,
        rng: &mut Pcg32,
    ) -> Result<SkillMove<AntSkillInput>, TrainError> {
        let ant = env.ant_mut();
        ant.observe(&mut r.obs);
        let [xa, ya, _] = ant.torso_pos();
        skills.forward(Obs::Dense(&r.obs), code, &mut r.acts)?;
        let (bins, logp) = sample_bins(&r.acts.logits, rng)?;
        let died = ant.step(&action_of(&bins)).map_err(game_err)?.died;
        let [xb, yb, _] = ant.torso_pos();
        let (dx, dy) = ((xb - xa) as f32, (yb - ya) as f32);
        let speed = (dx * dx + dy * dy).sqrt() / self.dt;
        // A blown-up state has no meaningful speed; the death penalty says it all.
        let proxy = if died || !speed.is_finite() {
            0.0
        } else {
            proxy * speed
        };
        Ok(SkillMove {
            input: AntSkillInput {
                obs: r.obs,
                skill: z as u8,
                action: bins,
            },
            logp,
            value: r.acts.value,
            proxy,
            reward: proxy + if died { DEATH_REWARD } else { 0.0 },
            cell: cell_of(
                (xb - r.start.0) as f32,
                (yb - r.start.1) as f32,
                self.cell_size,
            ),
            died,
        })
    }

    #[inline(always)]
    fn episode(&self, env: &mut AntGather, seeds: &mut Pcg32) -> Result<AntEpisode, TrainError> {
        env.reset(training_seed(seeds));
        Ok(AntEpisode::start(env))
    }

    fn eval_episode(&self, seed: u64) -> Result<(AntGather, AntEpisode), TrainError> {
        let env = AntGather::new(AntModel::clone(&self.model), seed)
            .map_err(|e| TrainError::Game(format!("{e:#}")))?;
        let episode = AntEpisode::start(&env);
        Ok((env, episode))
    }

    #[inline(always)]
    fn done(env: &AntGather, _: &AntEpisode) -> bool {
        env.done()
    }

    #[inline(always)]
    fn choose(
        manager: &AntManager,
        _: &mut AntGather,
        e: &mut AntEpisode,
        rng: Option<&mut Pcg32>,
    ) -> Result<Choice<AntManagerInput>, TrainError> {
        let time = e.t as f32 / EPISODE_STEPS as f32;
        manager.forward(Obs::Dense(&e.full), time, &mut e.manager)?;
        let mut skill = [0u8; 1];
        match rng {
            Some(rng) => nets::skill_layout().sample(&e.manager.logits, rng, &mut skill)?,
            None => nets::skill_layout().greedy(&e.manager.logits, &mut skill)?,
        }
        let logp = loss::categorical_log_prob(&e.manager.logits, nets::skill_layout(), &skill);
        Ok(Choice {
            input: AntManagerInput {
                obs: e.full,
                time,
                skill: skill[0],
            },
            skill: skill[0],
            logp,
            value: e.manager.value,
        })
    }

    #[inline(always)]
    fn act(
        skills: &AntStudent,
        env: &mut AntGather,
        e: &mut AntEpisode,
        code: &[f32; CODE],
        rng: Option<&mut Pcg32>,
    ) -> Result<Outcome, TrainError> {
        let obs = ant_part(&e.full);
        skills.forward(Obs::Dense(&obs), code, &mut e.skill)?;
        let bins = match rng {
            Some(rng) => sample_bins(&e.skill.logits, rng)?.0,
            None => {
                let mut bins = [0u8; N_HEADS];
                nets::action_layout().greedy(&e.skill.logits, &mut bins)?;
                bins
            }
        };
        let tr = env.step(&action_of(&bins)).map_err(game_err)?;
        env.observe(&mut e.full);
        e.t += 1;
        Ok(Outcome {
            reward: tr.reward,
            completed: false,
            died: tr.died,
        })
    }

    fn columns(f: &Figures) -> Row {
        vec![
            // Pretraining plays no AntGather episodes.
            (
                "charts/episode_reward",
                if f.stage == 0.0 {
                    f64::NAN
                } else {
                    f.per_run(f.reward)
                },
            ),
            // Of the skill rollouts in pretraining, of the episodes after.
            ("charts/death_rate", f.per_run(f.deaths as f64)),
            ("skills/proxy_reward", f.proxy),
            ("skills/mi_bonus", f.bonus),
            ("skills/cells", f.cells),
        ]
    }
}
