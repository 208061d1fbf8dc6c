//! Benchmarks of `hgr-trainer`; ids are `target/bench/summary.json` keys (`cargo xtask
//! bench`), throughputs in elements (environment steps) per second.
use criterion::{Criterion, Throughput, criterion_group, criterion_main};
use hgr_core::maze;
use hgr_trainer::flat::{FlatConfig, FlatTrainer};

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

criterion_group!(benches, flat_ppo);
criterion_main!(benches);
