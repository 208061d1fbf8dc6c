//! Benchmarks of `hgr-core`. Each benchmark id is the key it gets in
//! `target/bench/summary.json` (`cargo xtask bench`): a plain id is reported as the median
//! nanoseconds per iteration, one with a throughput as the median elements per second.
use std::hint::black_box;

use criterion::{Criterion, criterion_group, criterion_main};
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

criterion_group!(benches, student_forward);
criterion_main!(benches);
