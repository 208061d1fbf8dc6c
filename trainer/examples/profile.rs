//! A fixed workload for instruction-count profiling (`valgrind --tool=callgrind
//! --collect-atstart=no --toggle-collect='*iterate*'`): flat PPO or HGR pretraining on 9×9
//! Task 3 with the default settings, two threads, a few iterations after one warm-up.
//!
//! `cargo run --release -p hgr-trainer --example profile -- flat|hgr [iterations] [threads]`
//! (threads: 2 by default; one thread gives counts free of the pool's idle spinning, and the
//! same weights)
use hgr_core::maze;
use hgr_trainer::algo::flat::{FlatConfig, FlatTrainer};
use hgr_trainer::algo::hgr::{HgrConfig, MazeHgr};

fn main() {
    let mut args = std::env::args().skip(1);
    let which = args.next().unwrap_or_else(|| "flat".into());
    let iterations: usize = args.next().map_or(2, |s| s.parse().expect("a count"));
    let threads: usize = args
        .next()
        .map_or(2, |s| s.parse().expect("a thread count"));
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build()
        .expect("thread pool");
    let maze = maze::Config::new(9, 9, 3).expect("valid maze");
    pool.install(|| match which.as_str() {
        "flat" => {
            let mut t = FlatTrainer::new(FlatConfig::new(maze, 1)).expect("valid config");
            t.iterate().expect("finite training");
            let before = t.global_step();
            let start = std::time::Instant::now();
            for _ in 0..iterations {
                t.iterate().expect("finite training");
            }
            let steps = t.global_step() - before;
            let secs = start.elapsed().as_secs_f64();
            eprintln!(
                "flat: {steps} steps in {secs:.3} s, {:.0} steps/s",
                steps as f64 / secs
            );
            // A digest of the weights' bits, to compare the results of two builds.
            let mut digest = 0xcbf2_9ce4_8422_2325u64;
            for tensor in hgr_trainer::engine::grad::Tensors::tensors(t.net()) {
                for v in tensor {
                    digest = (digest ^ u64::from(v.to_bits())).wrapping_mul(0x100_0000_01b3);
                }
            }
            eprintln!("flat: weights digest {digest:016x}");
        }
        "hgr" => {
            let mut cfg = HgrConfig::new(maze, 1, u64::MAX / 2);
            cfg.pretrain_steps = u64::MAX / 2;
            let mut t = MazeHgr::new(cfg).expect("valid config");
            t.iterate().expect("finite training");
            let before = t.global_step();
            let start = std::time::Instant::now();
            for _ in 0..iterations {
                t.iterate().expect("finite training");
            }
            let steps = t.global_step() - before;
            let secs = start.elapsed().as_secs_f64();
            eprintln!(
                "hgr: {steps} steps in {secs:.3} s, {:.0} steps/s",
                steps as f64 / secs
            );
        }
        other => panic!("unknown workload {other}: flat or hgr"),
    });
}
