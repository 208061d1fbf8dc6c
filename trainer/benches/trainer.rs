//! Benchmarks of `hgr-trainer`; ids are `target/bench/summary.json` keys (`cargo xtask
//! bench`), throughputs in elements (environment steps) per second.
use criterion::{Criterion, Throughput, criterion_group, criterion_main};
use hgr_core::maze;
use std::time::{Duration, Instant};

use hgr_core::rng::Pcg32;
use hgr_trainer::algo::flat::{FlatConfig, FlatTrainer};
use hgr_trainer::algo::hgr::ant::{AntHgrTrainer, GatherConfig};
use hgr_trainer::algo::hgr::settings::HgrSettings;
use hgr_trainer::algo::hgr::{HgrConfig, MazeHgr};
use hgr_trainer::env::ant::gather::{AntGather, OBS_GATHER};
use hgr_trainer::env::ant::{Action, BIN_TORQUES, N_BINS, load_model};
use mujoco_rs::prelude::MjData;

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
    let start = env.ant().state();
    // Where the environment's episodes end, for the bare loop to restart there too.
    let mut resets = vec![false; actions.len()];
    for (k, action) in actions.iter().enumerate() {
        if env.step(action).expect("valid bins").done {
            env.reset(1);
            resets[k] = true;
        }
    }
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

    let mut data = MjData::new(model);
    let restart = |data: &mut MjData<_>| {
        data.reset();
        data.qpos_mut().copy_from_slice(&start.qpos);
        data.qvel_mut().copy_from_slice(&start.qvel);
    };
    group.bench_function("ant_raw_sps", |b| {
        b.iter(|| {
            restart(&mut data);
            for (action, &reset) in actions.iter().zip(&resets) {
                for (ctrl, &bin) in data.ctrl_mut().iter_mut().zip(action) {
                    *ctrl = BIN_TORQUES[bin];
                }
                data.step();
                if reset {
                    restart(&mut data);
                }
            }
            std::hint::black_box(data.qpos());
        })
    });
    group.finish();
}

/// HGR training on AntGather with the paper's settings (16 environments, T_M 50, T_S 70,
/// T_Tea 50) on two threads, PPO updates included: each measured iteration is one
/// pretraining iteration (the game on the plain ant) and one fine-tuning iteration (16
/// AntGather episodes) of two trainers, its time scaled to a nominal 10,000 environment
/// steps. Evaluation (after a trainer's first iteration) happens in the warm-up.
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
    group.bench_function("ant_train_sps", |b| {
        b.iter_custom(|iters| {
            let mut total = Duration::ZERO;
            for _ in 0..iters {
                let before = pretrain.global_step() + finetune.global_step();
                let start = Instant::now();
                pool.install(|| {
                    pretrain.iterate().expect("finite training");
                    finetune.iterate().expect("finite training");
                });
                let elapsed = start.elapsed();
                let steps = (pretrain.global_step() + finetune.global_step() - before).max(1);
                total += elapsed.mul_f64(NOMINAL as f64 / steps as f64);
            }
            total
        })
    });
    group.finish();
}

criterion_group!(benches, flat_ppo, hgr_pretrain, ant_env, ant_train);
criterion_main!(benches);
