//! Benchmarks of `hgr-trainer`; ids are `target/bench/summary.json` keys (`cargo xtask
//! bench`), throughputs in elements (environment steps) per second.
use criterion::{Criterion, Throughput, criterion_group, criterion_main};
use hgr_core::maze;
use std::path::Path;
use std::sync::Arc;
use std::time::{Duration, Instant};

use hgr_core::rng::Pcg32;
use hgr_trainer::algo::flat::{FlatConfig, FlatTrainer};
use hgr_trainer::algo::hgr::ant::{AntHgrTrainer, GatherConfig};
use hgr_trainer::algo::hgr::settings::HgrSettings;
use hgr_trainer::algo::hgr::{HgrConfig, MazeHgr};
use hgr_trainer::env::ant::gather::{AntGather, OBS_GATHER};
use hgr_trainer::env::ant::{Action, AntState, BIN_TORQUES, N_BINS, load_model};
use mujoco_rs::prelude::{MjData, MjModel};

/// Flat PPO on 9×9 Task 3 with the default settings (64 environments × 64 steps per
/// iteration, 4 epochs of 4 minibatches) on two threads: one iteration = rollout + update.
fn flat_ppo(c: &mut Criterion) {
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(2)
        .build()
        .expect("thread pool");
    let cfg = FlatConfig::new(maze::Config::new(9, 9, 3).expect("valid maze"), 1);
    let mut trainer = FlatTrainer::new(cfg).expect("valid config");
    let mut group = c.benchmark_group("trainer");
    group.sample_size(10);
    group.throughput(Throughput::Elements(trainer.batch_size() as u64));
    group.bench_function("flat_ppo_sps", |b| {
        b.iter(|| pool.install(|| trainer.iterate().expect("finite training")))
    });
    group.finish();
}

/// HGR pretraining (the monitor–student game) on 9×9 Task 3 with the default settings (64
/// environments, 2 games each per iteration, PPO updates of monitor and student) on two
/// threads. An iteration's step count varies with the games, so each measured iteration's
/// time is scaled to a nominal 10,000 environment steps.
fn hgr_pretrain(c: &mut Criterion) {
    const NOMINAL: u64 = 10_000;
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(2)
        .build()
        .expect("thread pool");
    let mut cfg = HgrConfig::new(
        maze::Config::new(9, 9, 3).expect("valid maze"),
        1,
        u64::MAX / 2,
    );
    cfg.pretrain_steps = u64::MAX / 2;
    let mut trainer = MazeHgr::new(cfg).expect("valid config");
    let mut group = c.benchmark_group("trainer");
    group.sample_size(10);
    group.throughput(Throughput::Elements(NOMINAL));
    group.bench_function("hgr_pretrain_sps", |b| {
        b.iter_custom(|iters| {
            let mut total = Duration::ZERO;
            for _ in 0..iters {
                let before = trainer.global_step();
                let start = Instant::now();
                pool.install(|| trainer.iterate().expect("finite training"));
                let elapsed = start.elapsed();
                let steps = (trainer.global_step() - before).max(1);
                total += elapsed.mul_f64(NOMINAL as f64 / steps as f64);
            }
            total
        })
    });
    group.finish();
}

/// Steps per measured iteration of the AntGather pair: one episode.
const ANT_STEPS: u64 = 1000;

/// The same 1000 actions for both AntGather benchmarks.
fn ant_actions() -> Vec<Action> {
    let mut rng = Pcg32::new(3, 0);
    (0..ANT_STEPS)
        .map(|_| std::array::from_fn(|_| rng.below(N_BINS as u32) as usize))
        .collect()
}

/// AntGather against a bare `mj_step` loop on the same model with the same controls along
/// the same trajectory, in the same run: `trainer.ant_env_sps` is a step plus the 145-value
/// observation, `trainer.ant_raw_sps` only MuJoCo's step, from the same start state and
/// restarted wherever the environment resets (its deaths; the environment's step is
/// bit-identical to `mj_step`, so both loops simulate the same states). `cargo xtask
/// bench` reports their ratio as `trainer.ant_env_over_raw`.
fn ant_env(c: &mut Criterion) {
    let model = load_model().expect("the ant model loads");
    let actions = ant_actions();
    let mut group = c.benchmark_group("trainer");
    group.sample_size(10);
    group.throughput(Throughput::Elements(ANT_STEPS));

    let mut env = AntGather::new(model.clone(), 1).expect("valid model");
    let mut obs = vec![0.0f32; OBS_GATHER];
    group.bench_function("ant_env_sps", |b| {
        b.iter(|| {
            env.reset(1);
            for action in &actions {
                if env.step(action).expect("valid bins").done {
                    env.reset(1);
                }
                env.observe(&mut obs);
            }
            std::hint::black_box(&obs);
        })
    });

    let mut raw = RawLoop::of_env(model);
    group.bench_function("ant_raw_sps", |b| b.iter(|| raw.run()));
    group.finish();
}

/// The bare `mj_step` loop of `ant_raw_sps`: the benchmark's 1000 actions from the
/// environment's start state, restarted where the environment's episodes end.
struct RawLoop {
    data: MjData<Arc<MjModel>>,
    actions: Vec<Action>,
    resets: Vec<bool>,
    start: AntState,
}

impl RawLoop {
    /// The loop over `ant_actions`, restarting where a fresh environment stepped through them
    /// resets (its deaths).
    fn of_env(model: Arc<MjModel>) -> Self {
        let actions = ant_actions();
        let mut env = AntGather::new(model.clone(), 1).expect("valid model");
        let start = env.ant().state();
        let mut resets = vec![false; actions.len()];
        for (k, action) in actions.iter().enumerate() {
            if env.step(action).expect("valid bins").done {
                env.reset(1);
                resets[k] = true;
            }
        }
        RawLoop {
            data: MjData::new(model),
            actions,
            resets,
            start,
        }
    }

    fn restart(&mut self) {
        self.data.reset();
        self.data.qpos_mut().copy_from_slice(&self.start.qpos);
        self.data.qvel_mut().copy_from_slice(&self.start.qvel);
    }

    /// One pass of `ANT_STEPS` bare steps.
    fn run(&mut self) {
        self.restart();
        for k in 0..self.actions.len() {
            for (ctrl, &bin) in self.data.ctrl_mut().iter_mut().zip(&self.actions[k]) {
                *ctrl = BIN_TORQUES[bin];
            }
            self.data.step();
            if self.resets[k] {
                self.restart();
            }
        }
        std::hint::black_box(self.data.qpos());
    }
}

/// HGR training on AntGather with the paper's settings (16 environments, T_M 50, T_S 70,
/// T_Tea 50) on two threads, PPO updates included: each measured iteration is one
/// pretraining iteration (the game on the plain ant) and one fine-tuning iteration (16
/// AntGather episodes) of two trainers, its time scaled to a nominal 10,000 environment
/// steps. Evaluation (after a trainer's first iteration) happens in the warm-up. Then
/// `PAIRS` more iteration pairs, each timed between two stretches of two bare `mj_step`
/// loops at once on the same threads, give `trainer.ant_train_over_physics_paired`: the
/// median over pairs of the training rate over the two threads' bare rate around it.
fn ant_train(c: &mut Criterion) {
    const NOMINAL: u64 = 10_000;
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(2)
        .build()
        .expect("thread pool");
    let mut settings = HgrSettings {
        eval_every: u64::MAX,
        eval_episodes: 1,
        ..HgrSettings::ant()
    };
    settings.pretrain_steps = Some(u64::MAX / 2);
    let mut pretrain = AntHgrTrainer::new(settings.to_config(GatherConfig, 1, u64::MAX / 2))
        .expect("valid config");
    settings.pretrain = false;
    let mut finetune = AntHgrTrainer::new(settings.to_config(GatherConfig, 1, u64::MAX / 2))
        .expect("valid config");
    let mut group = c.benchmark_group("trainer");
    group.sample_size(10);
    group.throughput(Throughput::Elements(NOMINAL));
    // One pretraining and one fine-tuning iteration: their environment steps and time.
    let mut iteration_pair = || {
        let before = pretrain.global_step() + finetune.global_step();
        let start = Instant::now();
        pool.install(|| {
            pretrain.iterate().expect("finite training");
            finetune.iterate().expect("finite training");
        });
        let elapsed = start.elapsed();
        let steps = (pretrain.global_step() + finetune.global_step() - before).max(1);
        (steps, elapsed)
    };
    group.bench_function("ant_train_sps", |b| {
        b.iter_custom(|iters| {
            let mut total = Duration::ZERO;
            for _ in 0..iters {
                let (steps, elapsed) = iteration_pair();
                total += elapsed.mul_f64(NOMINAL as f64 / steps as f64);
            }
            total
        })
    });
    group.finish();

    // The paired ratio: each training iteration pair between two stretches of bare MuJoCo on
    // the same two threads, so that the host's speed, which can swing by half within a
    // minute, is nearly the same for both rates of a pair.
    let model = load_model().expect("the ant model loads");
    let mut loops = [RawLoop::of_env(model.clone()), RawLoop::of_env(model)];
    let mut physics = || {
        let start = Instant::now();
        let [a, b] = &mut loops;
        for _ in 0..PHYSICS_PASSES {
            pool.install(|| rayon::join(|| a.run(), || b.run()));
        }
        (2 * PHYSICS_PASSES) as f64 * ANT_STEPS as f64 / start.elapsed().as_secs_f64()
    };
    let mut ratios = Vec::with_capacity(PAIRS);
    for _ in 0..PAIRS {
        let before_rate = physics();
        let (steps, elapsed) = iteration_pair();
        let train_rate = steps as f64 / elapsed.as_secs_f64();
        let after_rate = physics();
        ratios.push(train_rate / (0.5 * (before_rate + after_rate)));
    }
    ratios.sort_by(f64::total_cmp);
    let median = ratios[PAIRS / 2];
    eprintln!("trainer/ant_train_over_physics_paired: median {median:.3} of {ratios:.3?}");
    let path = Path::new(env!("CARGO_TARGET_TMPDIR")).join(PAIRED_FILE);
    std::fs::write(&path, format!("{median}\n"))
        .unwrap_or_else(|e| panic!("could not write {}: {e}", path.display()));
}

/// Training iteration pairs of the paired ratio, each between two stretches of physics.
const PAIRS: usize = 11;
/// Passes of the bare loop on each of the two threads in one stretch of physics.
const PHYSICS_PASSES: usize = 2;
/// Where the paired ratio's median goes for `cargo xtask bench` (in `target/tmp`), which
/// reports it as `trainer.ant_train_over_physics_paired`.
const PAIRED_FILE: &str = "ant_train_over_physics_paired";

criterion_group!(benches, flat_ppo, hgr_pretrain, ant_env, ant_train);
criterion_main!(benches);
