//! Benchmarks of `hgr-core`. Each benchmark id is the key it gets in
//! `target/bench/summary.json` (`cargo xtask bench`): a plain id is reported as the median
//! nanoseconds per iteration, one with a throughput as the median elements per second.
use std::hint::black_box;

use criterion::{Criterion, Throughput, criterion_group, criterion_main};
use hgr_core::maze::{Action, ActiveIndices, Config, State};
use hgr_core::policy::{Obs, Student, StudentActs};
use hgr_core::rng::Pcg32;

/// The workload: a 9×9 MazeBase observation (567 binary inputs), hidden 64, K = 8,
/// six actions plus the value head.
const OBS: usize = 9 * 9 * 7;
const ACTIVE: usize = 40;

fn random_student(rng: &mut Pcg32) -> Box<Student<OBS, 64, 8, 6>> {
    let mut s = Box::new(Student::ZERO);
    for w in [
        s.w1.as_mut_slice(),
        s.w2.as_mut_slice(),
        s.wg.as_mut_slice(),
        s.pi.as_mut_slice(),
        s.v.as_mut_slice(),
    ] {
        for v in w {
            *v = rng.next_f32() - 0.5;
        }
    }
    s
}

fn student_forward(c: &mut Criterion) {
    let mut rng = Pcg32::new(1, 2);
    let student = random_student(&mut rng);
    // 40 distinct active indices, ascending.
    let mut dense = [0.0f32; OBS];
    let mut n = 0;
    while n < ACTIVE {
        let i = rng.below(OBS as u32) as usize;
        if dense[i] == 0.0 {
            dense[i] = 1.0;
            n += 1;
        }
    }
    let active: Vec<u16> = (0..OBS as u16)
        .filter(|&i| dense[usize::from(i)] == 1.0)
        .collect();
    let g = [0.25f32, -0.5, 1.0, 0.0, 0.75, -1.25, 0.5, 2.0];
    let mut acts = StudentActs::ZERO;

    let mut group = c.benchmark_group("core");
    group.bench_function("student_forward_ns_sparse", |b| {
        b.iter(|| {
            student
                .forward(Obs::Sparse(black_box(&active)), black_box(&g), &mut acts)
                .unwrap();
            black_box(acts.logits[0])
        })
    });
    group.bench_function("student_forward_ns_dense", |b| {
        b.iter(|| {
            student
                .forward(Obs::Dense(black_box(&dense)), black_box(&g), &mut acts)
                .unwrap();
            black_box(acts.logits[0])
        })
    });
    group.finish();
}

/// Steps per iteration of the maze benchmark: enough for many episodes (≤ 40 steps each), so
/// resets are measured at their real rate.
const MAZE_STEPS: u64 = 10_000;

/// The workload: random actions on 9×9 Task 3, each step followed by the
/// active-index observation, a new seed's layout whenever an episode ends; one core.
fn maze_steps(c: &mut Criterion) {
    let config = Config::new(9, 9, 3).unwrap();
    let mut rng = Pcg32::new(3, 5);
    let mut seed = 0u64;
    let mut state = State::generate(config, seed);
    let mut obs = ActiveIndices::new();

    let mut group = c.benchmark_group("core");
    group.throughput(Throughput::Elements(MAZE_STEPS));
    group.bench_function("maze_steps_per_sec", |b| {
        b.iter(|| {
            let mut active = 0usize;
            for _ in 0..MAZE_STEPS {
                // Multiply-shift instead of `below(6)`: the benchmark measures the maze, not
                // the division of unbiased bounded sampling; the bias (< 2^-29) is irrelevant.
                let a = ((u64::from(rng.next_u32()) * 6) >> 32) as u8;
                let t = state.step(Action::try_from(a).unwrap()).unwrap();
                state.observe_active(&mut obs);
                active += obs.len();
                if t.done {
                    seed += 1;
                    state = State::generate(config, seed);
                }
            }
            black_box(active)
        })
    });
    group.finish();
}

criterion_group!(benches, student_forward, maze_steps);
criterion_main!(benches);
