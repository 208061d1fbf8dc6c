//! Flat (non-hierarchical) PPO on MazeBase: the first user of the PPO engine and the
//! "no hierarchy" reference of the experiments.
//!
//! The agent is the monitor-shaped network ([`MazeMonitor`]): two tanh layers over the sparse
//! observation and the fraction of the episode's step limit used, six actions and a value.
//! Environments run in parallel with one PRNG stream each (layouts and action sampling), so a
//! rollout does not depend on which thread ran which environment.
use std::time::Instant;

use hgr_core::heads;
use hgr_core::maze::{self, Action, ActiveIndices, State};
use hgr_core::policy::Obs;
use hgr_core::rng::Pcg32;
use rayon::prelude::*;

use crate::engine::grad::MonitorBlock;
use crate::engine::loss::{self, Target};
use crate::engine::optim::RmsProp;
use crate::engine::ppo::{self, PpoConfig, TrainError, UpdateStats};
use crate::nets::maze::{self as maze_nets, MazeMonitor, MonitorInput, SparseObs};
use crate::run::metrics;

/// Environments stepped one after the other by one parallel task. Fixed, so the summation
/// order of the episode statistics does not depend on the thread count.
const ENV_GROUP: usize = 8;

/// Settings of a flat PPO run.
#[derive(Debug, Clone, PartialEq)]
pub struct FlatConfig {
    /// The MazeBase map and task.
    pub maze: maze::Config,
    /// Parallel environments.
    pub num_envs: usize,
    /// Steps per environment per rollout (the batch is `num_envs × n_steps`).
    pub n_steps: usize,
    /// Run seed: every layout, action draw and shuffle derives from it.
    pub seed: u64,
    /// PPO and optimiser settings.
    pub ppo: PpoConfig,
}

impl FlatConfig {
    /// Defaults for a map and task: 64 environments × 64 steps, PPO defaults.
    pub fn new(maze: maze::Config, seed: u64) -> Self {
        FlatConfig {
            maze,
            num_envs: 64,
            n_steps: 64,
            seed,
            ppo: PpoConfig::default(),
        }
    }

    /// Checks every value, naming the first bad one.
    pub fn validate(&self) -> Result<(), String> {
        if self.num_envs == 0 {
            return Err("num_envs must be at least 1".into());
        }
        if self.n_steps == 0 {
            return Err("n_steps must be at least 1".into());
        }
        self.ppo.validate()
    }
}

/// One environment with its own PRNG stream.
#[derive(Debug, Clone)]
struct Env {
    state: State,
    obs: ActiveIndices,
    rng: Pcg32,
    /// Reward collected in the current episode.
    episode_reward: f32,
}

impl Env {
    fn new(config: maze::Config, rng: Pcg32) -> Self {
        let mut env = Env {
            state: State::generate(config, 0),
            obs: ActiveIndices::new(),
            rng,
            episode_reward: 0.0,
        };
        env.reset();
        env
    }

    /// A fresh layout from this environment's stream.
    fn reset(&mut self) {
        self.state = State::generate_training(self.state.config(), &mut self.rng);
        self.episode_reward = 0.0;
    }

    fn time(&self) -> f32 {
        f32::from(self.state.steps()) / f32::from(self.state.step_limit().max(1))
    }

    /// What a checkpoint keeps of the environment, as bytes for another MPI rank.
    #[cfg_attr(not(feature = "mpi"), allow(dead_code))]
    fn to_bytes(&self) -> Vec<u8> {
        use crate::engine::wire::Wire;
        let mut out = Vec::new();
        self.state.to_bytes().to_vec().put(&mut out);
        self.rng.to_parts().0.put(&mut out);
        self.rng.to_parts().1.put(&mut out);
        self.episode_reward.put(&mut out);
        out
    }

    /// Puts [`Env::to_bytes`]'s bytes back (the same maze's environment).
    #[cfg_attr(not(feature = "mpi"), allow(dead_code))]
    fn set_bytes(&mut self, mut bytes: &[u8]) -> Result<(), String> {
        use crate::engine::wire::Wire;
        let inp = &mut bytes;
        let e = |e: crate::engine::wire::WireError| e.to_string();
        let state =
            State::from_bytes(&Vec::<u8>::take(inp).map_err(e)?).map_err(|e| e.to_string())?;
        if state.config() != self.state.config() {
            return Err("a different maze than the config's".into());
        }
        let (s, i) = (u64::take(inp).map_err(e)?, u64::take(inp).map_err(e)?);
        self.rng = Pcg32::from_parts(s, i).map_err(|e| e.to_string())?;
        self.episode_reward = f32::take(inp).map_err(e)?;
        self.state = state;
        Ok(())
    }
}

/// What one rollout step recorded.
#[derive(Debug, Clone, Copy)]
struct Step {
    input: MonitorInput,
    logp: f32,
    value: f32,
    reward: f32,
    done: bool,
}
crate::wire_struct!(Step {
    input,
    logp,
    value,
    reward,
    done
});

/// What one group of environments gave in a rollout split over MPI ranks: its episode
/// counts, its bootstrap values and its steps (environment-major).
#[cfg_attr(not(feature = "mpi"), allow(dead_code))]
struct GroupRollout {
    stats: EpisodeStats,
    bootstrap: Vec<f32>,
    steps: Vec<Step>,
}
crate::wire_struct!(GroupRollout {
    stats,
    bootstrap,
    steps
});

/// Episode counts of one rollout.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct EpisodeStats {
    /// Episodes that ended.
    pub episodes: u64,
    /// Of those, episodes that completed the task.
    pub successes: u64,
    /// Sum of their rewards.
    pub reward: f64,
    /// Sum of their lengths.
    pub length: u64,
}

crate::wire_struct!(EpisodeStats {
    episodes,
    successes,
    reward,
    length
});

impl EpisodeStats {
    fn add(&mut self, o: &EpisodeStats) {
        self.episodes += o.episodes;
        self.successes += o.successes;
        self.reward += o.reward;
        self.length += o.length;
    }

    /// `charts/success_rate`: completed / ended (0 when none ended).
    pub fn success_rate(&self) -> f64 {
        if self.episodes == 0 {
            0.0
        } else {
            self.successes as f64 / self.episodes as f64
        }
    }
}

/// Metrics of one PPO iteration (rollout + update), under the fixed names.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct IterationStats {
    /// Environment steps so far (`global_step`).
    pub global_step: u64,
    /// The update's losses.
    pub losses: UpdateStats,
    /// The rollout's episodes.
    pub episodes: EpisodeStats,
    /// `charts/SPS`: environment steps per second of this iteration, update included.
    pub sps: f64,
}

impl IterationStats {
    /// The metrics row of this iteration under the fixed names.
    pub fn row(&self) -> metrics::Row {
        let mut row = vec![("global_step", self.global_step as f64)];
        row.extend(metrics::loss_columns(&self.losses));
        row.extend([
            ("charts/SPS", self.sps),
            ("charts/success_rate", self.episodes.success_rate()),
            ("charts/episodes", self.episodes.episodes as f64),
            (
                "charts/episode_reward",
                if self.episodes.episodes == 0 {
                    0.0
                } else {
                    self.episodes.reward / self.episodes.episodes as f64
                },
            ),
        ]);
        row
    }
}

/// A flat PPO run in progress.
#[derive(Debug)]
pub struct FlatTrainer {
    cfg: FlatConfig,
    net: Box<MazeMonitor>,
    opt: RmsProp,
    /// The PPO updates' gradient buffers, kept between updates.
    buffers: ppo::UpdateBuffers<MazeMonitor>,
    envs: Vec<Env>,
    /// The update's shuffles.
    rng: Pcg32,
    steps: Vec<Step>,
    iteration: u64,
    global_step: u64,
}

impl FlatTrainer {
    /// A new run: networks initialised and environments reset from `cfg.seed`.
    pub fn new(cfg: FlatConfig) -> Result<Self, String> {
        cfg.validate()?;
        let mut init_rng = Pcg32::for_stream(cfg.seed, 0);
        let net = maze_nets::new_monitor(&mut init_rng);
        let opt = cfg.ppo.optimizer(&*net);
        let envs = (0..cfg.num_envs)
            .map(|i| Env::new(cfg.maze, Pcg32::for_stream(cfg.seed, 2 + i as u64)))
            .collect();
        Ok(FlatTrainer {
            net,
            opt,
            buffers: ppo::UpdateBuffers::default(),
            envs,
            rng: Pcg32::for_stream(cfg.seed, 1),
            steps: Vec::new(),
            iteration: 0,
            global_step: 0,
            cfg,
        })
    }

    /// The current network.
    pub fn net(&self) -> &MazeMonitor {
        &self.net
    }

    /// Environment steps taken so far.
    pub fn global_step(&self) -> u64 {
        self.global_step
    }

    /// Steps per iteration (`num_envs × n_steps`).
    pub fn batch_size(&self) -> usize {
        self.cfg.num_envs * self.cfg.n_steps
    }

    /// One iteration: a rollout in every environment, GAE, one PPO update.
    pub fn iterate(&mut self) -> Result<IterationStats, TrainError> {
        let start = Instant::now();
        let n_steps = self.cfg.n_steps;
        let placeholder = Step {
            input: MonitorInput {
                obs: SparseObs::new(&[]).unwrap_or_else(|| unreachable!()),
                time: 0.0,
                action: 0,
            },
            logp: 0.0,
            value: 0.0,
            reward: 0.0,
            done: false,
        };
        self.steps.resize(self.batch_size(), placeholder);
        let net = &*self.net;
        #[cfg(feature = "mpi")]
        let split = crate::algo::ranks::over_ranks(
            &mut self.envs,
            ENV_GROUP,
            &[],
            |envs| {
                let mut steps = vec![placeholder; envs.len() * n_steps];
                let (stats, bootstrap) = crate::engine::simd::widest(
                    #[inline(always)]
                    || rollout_group(net, envs, &mut steps, n_steps),
                )?;
                Ok(GroupRollout {
                    stats,
                    bootstrap,
                    steps,
                })
            },
            |env| Some(env.to_bytes()),
            |env, bytes, _| env.set_bytes(bytes),
        );
        #[cfg(not(feature = "mpi"))]
        let split: Option<Result<Vec<GroupRollout>, TrainError>> = None;
        let results: Vec<Result<(EpisodeStats, Vec<f32>), TrainError>> = match split {
            // Split over MPI ranks: every group's steps, in group order, into the batch.
            Some(groups) => {
                let groups = groups?;
                let mut at = 0;
                groups
                    .into_iter()
                    .map(|g| {
                        self.steps[at..at + g.steps.len()].copy_from_slice(&g.steps);
                        at += g.steps.len();
                        Ok((g.stats, g.bootstrap))
                    })
                    .collect()
            }
            None => self
                .envs
                .par_chunks_mut(ENV_GROUP)
                .zip(self.steps.par_chunks_mut(ENV_GROUP * n_steps))
                .map(|(envs, steps)| {
                    crate::engine::simd::widest(
                        #[inline(always)]
                        || rollout_group(net, envs, steps, n_steps),
                    )
                })
                .collect(),
        };
        let mut episodes = EpisodeStats::default();
        let mut bootstrap = Vec::with_capacity(self.envs.len());
        for r in results {
            let (s, b) = r?;
            episodes.add(&s);
            bootstrap.extend(b);
        }

        // GAE per environment, then the flat batch in environment-major order.
        let mut inputs = Vec::with_capacity(self.steps.len());
        let mut targets = Vec::with_capacity(self.steps.len());
        let (mut rewards, mut values, mut dones) = (vec![], vec![], vec![]);
        let mut adv = vec![0.0; n_steps];
        let mut ret = vec![0.0; n_steps];
        for (steps, &boot) in self.steps.chunks(n_steps).zip(&bootstrap) {
            rewards.clear();
            values.clear();
            dones.clear();
            rewards.extend(steps.iter().map(|s| s.reward));
            values.extend(steps.iter().map(|s| s.value));
            dones.extend(steps.iter().map(|s| s.done));
            ppo::gae(
                &rewards,
                &values,
                &dones,
                boot,
                self.cfg.ppo.gamma,
                self.cfg.ppo.gae_lambda,
                &mut adv,
                &mut ret,
            );
            for (k, s) in steps.iter().enumerate() {
                inputs.push(s.input);
                targets.push(Target {
                    logp_old: s.logp,
                    advantage: adv[k],
                    ret: ret[k],
                    w_ppo: 1.0,
                    w_bc: 0.0,
                });
            }
        }
        let losses = ppo::update_with(
            &mut self.buffers,
            &mut *self.net,
            &mut self.opt,
            &inputs,
            &targets,
            &self.cfg.ppo,
            &mut self.rng,
            self.iteration,
        )?;
        self.iteration += 1;
        self.global_step += self.steps.len() as u64;
        let secs = start.elapsed().as_secs_f64();
        Ok(IterationStats {
            global_step: self.global_step,
            losses,
            episodes,
            sps: self.steps.len() as f64 / secs.max(1e-9),
        })
    }
}

/// Runs a group of environments in lockstep for `n_steps` steps each with the current
/// policy (sampling); environment `e` writes `steps[e·n_steps..(e+1)·n_steps]`. Returns the
/// episode statistics and, per environment, the value of the state it ends in (the GAE
/// bootstrap).
///
/// Each environment sees what it would see run alone (its own PRNG stream, the same forward
/// bits: [`MonitorBlock`] is the core's forward pass per sample); one step of the whole
/// group shares one batched forward pass.
#[inline(always)]
fn rollout_group(
    net: &MazeMonitor,
    envs: &mut [Env],
    steps: &mut [Step],
    n_steps: usize,
) -> Result<(EpisodeStats, Vec<f32>), TrainError> {
    let layout = maze_nets::action_layout();
    let mut stats = EpisodeStats::default();
    let mut block = MonitorBlock::new(net, envs.len());
    for t in 0..n_steps {
        for env in envs.iter_mut() {
            env.state.observe_active(&mut env.obs);
        }
        block.forward(net, envs.len(), |e| {
            (Obs::Sparse(envs[e].obs.as_slice()), envs[e].time())
        })?;
        for (e, env) in envs.iter_mut().enumerate() {
            let logits = block.logits(e);
            let a = heads::sample(logits, &mut env.rng)?;
            let action = a as u8;
            let logp = loss::categorical_log_prob(logits, layout, &[action]);
            let obs = SparseObs::from_buffer(&env.obs).map_err(|_| {
                TrainError::Core(hgr_core::Error::InputLength {
                    expected: maze_nets::ACTIVE_CAP,
                    found: env.obs.len(),
                })
            })?;
            let time = env.time();
            let tr = env.state.step(Action::ALL[a.min(maze::N_ACTIONS - 1)])?;
            steps[e * n_steps + t] = Step {
                input: MonitorInput { obs, time, action },
                logp,
                value: block.value(e),
                reward: tr.reward,
                done: tr.done,
            };
            env.episode_reward += tr.reward;
            if tr.done {
                stats.episodes += 1;
                stats.successes += u64::from(tr.completed);
                stats.reward += f64::from(env.episode_reward);
                stats.length += u64::from(env.state.steps());
                env.reset();
            }
        }
    }
    for env in envs.iter_mut() {
        env.state.observe_active(&mut env.obs);
    }
    block.forward(net, envs.len(), |e| {
        (Obs::Sparse(envs[e].obs.as_slice()), envs[e].time())
    })?;
    Ok((stats, (0..envs.len()).map(|e| block.value(e)).collect()))
}

/// Flat PPO settings (`[flat]`): [`FlatConfig`] without the maze and the seed, which are
/// the run's.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize, schemars::JsonSchema)]
#[serde(default, deny_unknown_fields)]
pub struct FlatSettings {
    /// Parallel environments.
    pub num_envs: usize,
    /// Steps per environment per rollout.
    pub n_steps: usize,
    /// PPO and optimiser settings.
    pub ppo: PpoConfig,
}

impl Default for FlatSettings {
    fn default() -> Self {
        // The maze and seed are placeholders: only the flat fields are taken.
        FlatSettings::from(&FlatConfig::new(
            maze::Config::new(9, 9, 3).unwrap_or_else(|_| unreachable!("9x9 task 3 is valid")),
            0,
        ))
    }
}

impl From<&FlatConfig> for FlatSettings {
    fn from(c: &FlatConfig) -> Self {
        let FlatConfig {
            maze: _,
            num_envs,
            n_steps,
            seed: _,
            ref ppo,
        } = *c;
        FlatSettings {
            num_envs,
            n_steps,
            ppo: ppo.clone(),
        }
    }
}

impl FlatSettings {
    /// The typed config for a maze and seed (not yet validated).
    pub fn to_config(&self, maze: maze::Config, seed: u64) -> FlatConfig {
        FlatConfig {
            maze,
            num_envs: self.num_envs,
            n_steps: self.n_steps,
            seed,
            ppo: self.ppo.clone(),
        }
    }
}

/// The checkpoint payload of a flat PPO run: everything [`FlatTrainer::iterate`] reads.
/// The rollout buffer is not saved: every iteration overwrites it before reading it.
#[derive(Debug, serde::Serialize, serde::Deserialize)]
struct FlatCheckpoint {
    /// The run's config, to refuse a checkpoint of another run.
    seed: u64,
    env: crate::env::maze::MazeFile,
    flat: FlatSettings,
    /// The network's tensors in [`crate::engine::grad::Tensors`] order.
    net: Vec<Vec<f32>>,
    /// RMSProp's running means, in the same order.
    square_avg: Vec<Vec<f32>>,
    /// The update's shuffle stream, `(state, inc)`.
    rng: (u64, u64),
    envs: Vec<EnvCheckpoint>,
    iteration: u64,
    global_step: u64,
}

/// One environment mid-episode.
#[derive(Debug, serde::Serialize, serde::Deserialize)]
struct EnvCheckpoint {
    /// [`State::to_bytes`].
    state: Vec<u8>,
    rng: (u64, u64),
    episode_reward: f32,
}

impl FlatTrainer {
    /// The name of flat PPO checkpoints.
    pub const ALGO: &'static str = "flat";

    /// Everything needed to continue bit for bit ([`crate::run`]'s envelope around a
    /// postcard payload).
    pub fn checkpoint(&self) -> anyhow::Result<Vec<u8>> {
        use crate::engine::grad::Tensors;
        let ck = FlatCheckpoint {
            seed: self.cfg.seed,
            env: crate::env::maze::MazeFile::of(&self.cfg.maze),
            flat: FlatSettings::from(&self.cfg),
            net: self.net.tensors().iter().map(|t| t.to_vec()).collect(),
            square_avg: self.opt.state().to_vec(),
            rng: self.rng.to_parts(),
            envs: self
                .envs
                .iter()
                .map(|e| EnvCheckpoint {
                    state: e.state.to_bytes().to_vec(),
                    rng: e.rng.to_parts(),
                    episode_reward: e.episode_reward,
                })
                .collect(),
            iteration: self.iteration,
            global_step: self.global_step,
        };
        crate::run::encode(Self::ALGO, &ck)
    }

    /// The run `checkpoint` saved, for `cfg` (which must be the config it was saved with).
    /// A corrupt checkpoint, one of another algorithm or run, or one whose shapes or
    /// states are impossible, is an error saying which.
    pub fn restore(cfg: FlatConfig, bytes: &[u8]) -> Result<Self, String> {
        use crate::engine::grad::Tensors;
        let ck: FlatCheckpoint = crate::run::decode(bytes, Self::ALGO)?;
        let saved = ck.flat.to_config(
            ck.env.config().map_err(|e| format!("checkpoint: {e}"))?,
            ck.seed,
        );
        crate::run::check_same_run(&saved, &cfg)?;
        let mut t = FlatTrainer::new(cfg)?;
        {
            let mut tensors = t.net.tensors_mut();
            if tensors.len() != ck.net.len()
                || tensors.iter().zip(&ck.net).any(|(a, b)| a.len() != b.len())
            {
                return Err("checkpoint network shapes do not match the model".into());
            }
            for (dst, src) in tensors.iter_mut().zip(&ck.net) {
                dst.copy_from_slice(src);
            }
        }
        if !t.net.all_finite() {
            return Err("checkpoint network has a NaN or infinite weight".into());
        }
        t.opt
            .set_state(ck.square_avg)
            .map_err(|e| format!("checkpoint: {e}"))?;
        let parts = |(s, i): (u64, u64)| {
            Pcg32::from_parts(s, i).map_err(|e| format!("checkpoint PRNG: {e}"))
        };
        t.rng = parts(ck.rng)?;
        if ck.envs.len() != t.envs.len() {
            return Err(format!(
                "checkpoint has {} environments, the config {}",
                ck.envs.len(),
                t.envs.len()
            ));
        }
        for (i, (env, saved)) in t.envs.iter_mut().zip(ck.envs).enumerate() {
            let state = State::from_bytes(&saved.state)
                .map_err(|e| format!("checkpoint environment {i}: {e}"))?;
            if state.config() != env.state.config() {
                return Err(format!(
                    "checkpoint environment {i} is a different maze than the config's"
                ));
            }
            env.state = state;
            env.rng = parts(saved.rng)?;
            env.episode_reward = saved.episode_reward;
        }
        let batch = t.batch_size() as u64;
        if ck.global_step != ck.iteration.saturating_mul(batch) {
            return Err(format!(
                "checkpoint counters disagree: {} iterations of {batch} steps is not step {}",
                ck.iteration, ck.global_step
            ));
        }
        t.iteration = ck.iteration;
        t.global_step = ck.global_step;
        Ok(t)
    }
}

impl crate::run::Algorithm for FlatTrainer {
    fn name(&self) -> &'static str {
        Self::ALGO
    }

    fn iterate(&mut self) -> Result<metrics::Row, TrainError> {
        FlatTrainer::iterate(self).map(|s| s.row())
    }

    fn global_step(&self) -> u64 {
        self.global_step
    }

    fn checkpoint(&self) -> anyhow::Result<Vec<u8>> {
        FlatTrainer::checkpoint(self)
    }

    /// None: the flat agent is one monitor-shaped network, and the runtime's blob holds a
    /// teacher, a student and φ (`runtime/FORMAT.md`); there is no faithful mapping.
    fn export_blob(&self) -> anyhow::Result<Option<Vec<u8>>> {
        Ok(None)
    }

    fn learned(&self) -> Vec<&[f32]> {
        use crate::engine::grad::Tensors;
        crate::run::learned_of([self.net.tensors()], [&self.opt])
    }
}
