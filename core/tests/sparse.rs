//! The sparse first layer gives exactly the dense result (bit for bit) for binary inputs.
use hgr_core::nn::{Linear, kernels};
use hgr_core::policy::{Obs, Student, StudentActs};
use hgr_core::rng::Pcg32;
use proptest::prelude::*;
use proptest::test_runner::{Config, RngAlgorithm, TestRng, TestRunner};

/// A proptest runner with a fixed seed, so a failure always reproduces.
fn runner(cases: u32) -> TestRunner {
    TestRunner::new_with_rng(
        Config {
            cases,
            ..Config::default()
        },
        TestRng::from_seed(RngAlgorithm::ChaCha, &[7; 32]),
    )
}

fn fill(w: &mut [f32], rng: &mut Pcg32) {
    for v in w {
        *v = (rng.next_f32() - 0.5) * 4.0;
    }
}

#[test]
fn sparse_kernel_equals_dense_kernel() {
    // Any row count (blocks of 16, 4 and single rows) and any set of active inputs.
    let strategy = (1usize..70, 1usize..600, any::<u64>()).prop_flat_map(|(rows, cols, seed)| {
        (
            Just(rows),
            Just(cols),
            Just(seed),
            proptest::collection::btree_set(0..cols as u16, 0..cols.min(64)),
        )
    });
    runner(300)
        .run(&strategy, |(rows, cols, seed, active)| {
            let mut rng = Pcg32::new(seed, 1);
            let mut w = vec![0.0f32; rows * cols];
            fill(&mut w, &mut rng);
            let active: Vec<u16> = active.into_iter().collect();
            let mut x = vec![0.0f32; cols];
            for &j in &active {
                x[usize::from(j)] = 1.0;
            }
            let mut dense = vec![0.0f32; rows];
            let mut sparse = vec![0.0f32; rows];
            kernels::dense(&w, &x, &mut dense);
            kernels::sparse(&w, &active, &mut sparse).unwrap();
            let bits = |v: &[f32]| v.iter().map(|f| f.to_bits()).collect::<Vec<_>>();
            prop_assert_eq!(bits(&dense), bits(&sparse));
            Ok(())
        })
        .unwrap();
}

#[test]
fn sparse_student_equals_dense_student_on_maze_sized_inputs() {
    const OBS: usize = 9 * 9 * 7;
    let mut rng = Pcg32::new(2024, 0);
    let mut student: Box<Student<OBS, 64, 8, 6>> = Box::new(Student::ZERO);
    fill(student.w1.as_mut_slice(), &mut rng);
    fill(student.w2.as_mut_slice(), &mut rng);
    fill(student.wg.as_mut_slice(), &mut rng);
    fill(student.pi.as_mut_slice(), &mut rng);
    fill(student.v.as_mut_slice(), &mut rng);
    let strategy = (
        proptest::collection::btree_set(0..OBS as u16, 0..60),
        proptest::array::uniform8(-5.0f32..5.0),
    );
    runner(200)
        .run(&strategy, |(active, g)| {
            let active: Vec<u16> = active.into_iter().collect();
            let mut x = vec![0.0f32; OBS];
            for &j in &active {
                x[usize::from(j)] = 1.0;
            }
            let mut a = StudentActs::ZERO;
            let mut b = StudentActs::ZERO;
            student.forward(Obs::Dense(&x), &g, &mut a).unwrap();
            student.forward(Obs::Sparse(&active), &g, &mut b).unwrap();
            prop_assert_eq!(a.logits.map(f32::to_bits), b.logits.map(f32::to_bits));
            prop_assert_eq!(a.value.to_bits(), b.value.to_bits());
            Ok(())
        })
        .unwrap();
}

#[test]
fn linear_wrappers_check_sizes() {
    let layer: Linear<3, 2> = Linear::ZERO;
    let mut out = [0.0f32; 2];
    assert!(layer.forward(&[1.0, 2.0], &mut out).is_err());
    assert!(layer.forward_sparse(&[3], &mut out).is_err());
    assert!(layer.forward_sparse(&[0, 2], &mut out).is_ok());
}
