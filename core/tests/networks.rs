//! Every network on a tiny hand-set model, against its formulas (the paper's eq. 13 student,
//! φ, the monitor with its time input, the teacher; `core/src/policy.rs` writes them out)
//! evaluated in f64 with `std`'s `tanh`. These check the wiring (which matrix multiplies what, where the
//! code and the time fraction enter, which activation is used); the tolerance covers f32
//! rounding and the tanh approximation.
use hgr_core::Error;
use hgr_core::nn::{Linear, tanh};
use hgr_core::policy::{
    EncoderForm, Monitor, MonitorActs, Obs, Phi, Student, StudentActs, Teacher, TeacherActs,
    code_from_action,
};
use hgr_core::rng::Pcg32;
use nalgebra::SMatrix;

fn lin<const IN: usize, const OUT: usize>(rows: &[f32]) -> Linear<IN, OUT> {
    Linear::from_matrix(SMatrix::<f32, OUT, IN>::from_row_slice(rows))
}

fn close(a: f32, b: f64) {
    assert!((f64::from(a) - b).abs() < 2e-6, "{a} vs {b}");
}

#[test]
fn phi_is_tanh_then_linear() {
    let phi: Phi<3, 2, 2> = Phi {
        l1: lin(&[0.5, -1.0, 0.25, 2.0, 0.0, -0.5]),
        l2: lin(&[1.0, 2.0, -3.0, 0.5]),
    };
    let s = [1.0f32, 0.0, 1.0];
    let h = [(0.5f64 + 0.25).tanh(), (2.0f64 - 0.5).tanh()];
    let want = [h[0] + 2.0 * h[1], -3.0 * h[0] + 0.5 * h[1]];
    let got = phi.embed(Obs::Dense(&s)).unwrap();
    close(got[0], want[0]);
    close(got[1], want[1]);
    // The second layer is linear: the code can leave [-1, 1].
    assert!(got[0] > 1.0);
    assert_eq!(phi.embed(Obs::Sparse(&[0, 2])).unwrap(), got);
}

#[test]
fn target_encoder_forms() {
    let phi: Phi<2, 2, 1> = Phi {
        l1: lin(&[1.0, 0.0, 0.0, 1.0]),
        l2: lin(&[1.0, -1.0]),
    };
    let target = [1.0f32, 0.0];
    let current = [0.0f32, 1.0];
    let e = |x: [f64; 2]| x[0].tanh() - x[1].tanh();
    let only = phi
        .encode(
            EncoderForm::TargetOnly,
            Obs::Dense(&target),
            Obs::Dense(&current),
        )
        .unwrap();
    close(only[0], e([1.0, 0.0]));
    let diff = phi
        .encode(
            EncoderForm::Difference,
            Obs::Dense(&target),
            Obs::Dense(&current),
        )
        .unwrap();
    close(diff[0], e([1.0, 0.0]) - e([0.0, 1.0]));
}

#[test]
fn student_follows_equation_13() {
    let student: Student<2, 2, 1, 3> = Student {
        w1: lin(&[0.5, 0.1, -0.3, 0.2]),
        w2: lin(&[1.0, 0.5, -0.5, 1.0]),
        wg: lin(&[0.1, -0.2]),
        pi: lin(&[1.0, 0.0, 0.0, 1.0, 1.0, 1.0]),
        v: lin(&[0.5, -2.0]),
    };
    let s = [1.0f32, 0.0];
    let g = [2.0f32];
    let h1 = [0.5f64.tanh(), (-0.3f64).tanh()];
    let h2 = [
        (h1[0] + 0.5 * h1[1] + 0.2).tanh(),
        (-0.5 * h1[0] + h1[1] - 0.4).tanh(),
    ];
    let mut acts = StudentActs::ZERO;
    student.forward(Obs::Dense(&s), &g, &mut acts).unwrap();
    close(acts.h1[0], h1[0]);
    close(acts.h1[1], h1[1]);
    close(acts.h2[0], h2[0]);
    close(acts.h2[1], h2[1]);
    close(acts.logits[0], h2[0]);
    close(acts.logits[1], h2[1]);
    close(acts.logits[2], h2[0] + h2[1]);
    close(acts.value, 0.5 * h2[0] - 2.0 * h2[1]);
    let mut sparse = StudentActs::ZERO;
    student.forward(Obs::Sparse(&[0]), &g, &mut sparse).unwrap();
    assert_eq!(sparse, acts);
}

#[test]
fn monitor_sees_the_time_fraction_in_its_last_column() {
    let monitor: Monitor<3, 2, 2> = Monitor {
        // Columns: obs 0, obs 1, time.
        l1: lin(&[1.0, 0.0, 2.0, 0.0, 1.0, -1.0]),
        l2: lin(&[1.0, 0.0, 0.0, 1.0]),
        pi: lin(&[1.0, -1.0, 0.5, 0.5]),
        v: lin(&[1.0, 1.0]),
    };
    let time = 0.25f32;
    let h1 = [(0.0f64 + 2.0 * 0.25).tanh(), (1.0f64 - 0.25).tanh()];
    let h2 = [h1[0].tanh(), h1[1].tanh()];
    let mut acts = MonitorActs::ZERO;
    monitor
        .forward(Obs::Dense(&[0.0, 1.0]), time, &mut acts)
        .unwrap();
    close(acts.h1[0], h1[0]);
    close(acts.h1[1], h1[1]);
    close(acts.logits[0], h2[0] - h2[1]);
    close(acts.logits[1], 0.5 * (h2[0] + h2[1]));
    close(acts.value, h2[0] + h2[1]);
    let mut sparse = MonitorActs::ZERO;
    monitor
        .forward(Obs::Sparse(&[1]), time, &mut sparse)
        .unwrap();
    assert_eq!(sparse, acts);
    // The time column is not an observation index.
    assert!(matches!(
        monitor.forward(Obs::Sparse(&[2]), time, &mut sparse),
        Err(Error::ActiveIndexOutOfRange { index: 2, .. })
    ));
    assert!(
        monitor
            .forward(Obs::Dense(&[0.0, 1.0, 0.0]), time, &mut sparse)
            .is_err()
    );
    assert!(
        monitor
            .forward(Obs::Dense(&[0.0, 1.0]), f32::NAN, &mut sparse)
            .is_err()
    );
}

#[test]
fn teacher_is_relu_gaussian_with_hsp_code_range() {
    let teacher: Teacher<2, 2, 2> = Teacher {
        l1: lin(&[1.0, -1.0, -1.0, 1.0]),
        l2: lin(&[2.0, 1.0, -1.0, 3.0]),
        mean: lin(&[1.0, 0.0, 0.0, -1.0]),
        v: lin(&[1.0, 2.0]),
        log_std: [0.0, -1.0],
    };
    let s = [3.0f32, 1.0];
    // relu([2, -2]) = [2, 0]; relu([4, -2]) = [4, 0].
    let mut acts = TeacherActs::ZERO;
    teacher.forward(Obs::Dense(&s), &mut acts).unwrap();
    assert_eq!(acts.h1, [2.0, 0.0]);
    assert_eq!(acts.h2, [4.0, 0.0]);
    assert_eq!(acts.mean, [4.0, 0.0]);
    assert_eq!(acts.value, 4.0);
    // clip(0.3 * 4, -1, 1) * 5 = 5; clip(0, ..) * 5 = 0.
    assert_eq!(teacher.greedy_code(Obs::Dense(&s)).unwrap(), [5.0, 0.0]);
    assert_eq!(code_from_action(&[1.0, -10.0]), [1.5, -5.0]);

    // Sampling: mean + exp(log_std) * z, with the PRNG's normals in order.
    let mut rng = Pcg32::new(9, 9);
    let mut check = rng;
    let a = teacher.sample_action(&acts, &mut rng);
    let z0 = check.normal();
    let z1 = check.normal();
    assert_eq!(a[0], 4.0 + z0);
    assert_eq!(a[1], 0.0 + libm::expf(-1.0) * z1);
}

#[test]
fn bad_inputs_are_errors() {
    let student: Student<2, 2, 1, 3> = Student::ZERO;
    let mut acts = StudentActs::ZERO;
    assert_eq!(
        student.forward(Obs::Dense(&[1.0]), &[0.0], &mut acts),
        Err(Error::InputLength {
            expected: 2,
            found: 1
        })
    );
    assert_eq!(
        student.forward(Obs::Dense(&[1.0, f32::NAN]), &[0.0], &mut acts),
        Err(Error::NonFinite {
            what: "observation"
        })
    );
    assert_eq!(
        student.forward(Obs::Dense(&[1.0, 0.0]), &[f32::INFINITY], &mut acts),
        Err(Error::NonFinite { what: "code" })
    );
    assert_eq!(
        student.forward(Obs::Sparse(&[0, 2]), &[0.0], &mut acts),
        Err(Error::ActiveIndexOutOfRange {
            index: 2,
            inputs: 2
        })
    );
}

#[test]
fn tanh_is_close_to_libm_and_bounded() {
    // Every 97th f32 in [-10, 10], both signs.
    let mut worst_abs = 0.0f32;
    let mut bits = 0u32;
    while f32::from_bits(bits) <= 10.0 {
        for x in [f32::from_bits(bits), -f32::from_bits(bits)] {
            let y = tanh(x);
            assert!(y.abs() <= 1.0, "tanh({x}) = {y}");
            assert_eq!(y.is_sign_negative(), x.is_sign_negative(), "sign at {x}");
            worst_abs = worst_abs.max((y - libm::tanhf(x)).abs());
        }
        bits += 97;
    }
    assert!(worst_abs < 5e-7, "max abs error {worst_abs}");
    assert!(tanh(f32::NAN).is_nan());
    assert_eq!(tanh(f32::INFINITY), 1.0);
    assert_eq!(tanh(f32::NEG_INFINITY), -1.0);
    assert_eq!(tanh(1e-6), 1e-6);
}
