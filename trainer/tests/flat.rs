//! Flat PPO on MazeBase: learning, and bit-identical weights whatever the thread count.
use hgr_core::maze;
use hgr_trainer::algo::flat::{FlatConfig, FlatTrainer};
use hgr_trainer::nets::maze::same_bits;

fn pool(threads: usize) -> rayon::ThreadPool {
    rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build()
        .expect("thread pool")
}

#[test]
fn flat_ppo_learns_task1_7x7() {
    let cfg = FlatConfig::new(maze::Config::new(7, 7, 1).unwrap(), 1);
    let mut trainer = FlatTrainer::new(cfg).unwrap();
    let mut last = 0.0;
    pool(2).install(|| {
        while trainer.global_step() < 3_000_000 {
            let s = trainer.iterate().unwrap();
            last = s.episodes.success_rate();
            eprintln!(
                "step {} success {:.3} ent {:.3} kl {:.4} sps {:.0}",
                s.global_step, last, s.losses.entropy, s.losses.approx_kl, s.sps
            );
            if last >= 0.95 {
                break;
            }
        }
    });
    assert!(last >= 0.9, "success rate {last}");
}

#[test]
fn one_and_two_threads_give_identical_weights() {
    let run = |threads| {
        let mut cfg = FlatConfig::new(maze::Config::new(9, 9, 3).unwrap(), 7);
        cfg.num_envs = 24;
        cfg.n_steps = 32;
        let mut trainer = FlatTrainer::new(cfg).unwrap();
        pool(threads).install(|| {
            for _ in 0..4 {
                trainer.iterate().unwrap();
            }
        });
        trainer
    };
    let a = run(1);
    let b = run(2);
    assert!(same_bits(a.net(), b.net()));
    // And the run did change the weights.
    let fresh = FlatTrainer::new(FlatConfig::new(maze::Config::new(9, 9, 3).unwrap(), 7)).unwrap();
    assert!(!same_bits(a.net(), fresh.net()));
}

#[test]
fn vector_builds_give_the_baseline_bits() {
    // The hot loops run compiled for AVX-512 or AVX2 where the CPU has them; the baseline
    // build must give the same weights.
    let run = |pool: rayon::ThreadPool| {
        let mut cfg = FlatConfig::new(maze::Config::new(7, 7, 2).unwrap(), 11);
        cfg.num_envs = 16;
        cfg.n_steps = 32;
        let mut trainer = FlatTrainer::new(cfg).unwrap();
        pool.install(|| {
            for _ in 0..3 {
                trainer.iterate().unwrap();
            }
        });
        trainer
    };
    let widest = run(pool(2));
    let baseline = run(hgr_trainer::engine::simd::baseline_pool(2));
    assert!(same_bits(widest.net(), baseline.net()));
}

#[test]
fn the_baseline_build_is_chosen_per_pool_not_for_the_process() {
    // A test running the baseline build must leave the tests beside it alone: a
    // process-wide switch made the AntGather resume test fail whenever it overlapped one.
    let widest = hgr_trainer::engine::simd::selected();
    let inside = hgr_trainer::engine::simd::baseline_pool(2).install(|| {
        let here = hgr_trainer::engine::simd::selected();
        let (a, b) = rayon::join(
            hgr_trainer::engine::simd::selected,
            hgr_trainer::engine::simd::selected,
        );
        // Meanwhile another pool and this test's own thread keep the widest build.
        let other = pool(1).install(hgr_trainer::engine::simd::selected);
        (here, a, b, other)
    });
    assert_eq!(inside, ("baseline", "baseline", "baseline", widest));
    assert_eq!(hgr_trainer::engine::simd::selected(), widest);
}
