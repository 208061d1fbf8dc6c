//! Every backward pass against central finite differences.
//!
//! The network checks use a linear functional of the outputs, `L = Σ c·logits + c_v·value`
//! with random `c`, so `dL/doutputs = c` and every parameter's gradient is compared. The loss
//! checks compare `dL/dlogits` (and mean, log-std, value) of the PPO/imitation loss with
//! finite differences of the loss itself, with the clipped and unclipped branches active.
use hgr_core::heads::HeadLayout;
use hgr_core::policy::{
    EncoderForm, Monitor, MonitorActs, Obs, Phi, PhiActs, Student, StudentActs, Teacher,
    TeacherActs,
};
use hgr_core::rng::Pcg32;
use hgr_trainer::engine::grad::{self, Tensors};
use hgr_trainer::engine::loss::{self, LossCoefs, LossStats, Target};

use crate::util::{check_all, randomise};

fn coefs<const N: usize>(rng: &mut Pcg32) -> [f32; N] {
    core::array::from_fn(|_| rng.next_f32() * 2.0 - 1.0)
}

fn dot(a: &[f32], b: &[f32]) -> f64 {
    a.iter()
        .zip(b)
        .map(|(x, y)| f64::from(*x) * f64::from(*y))
        .sum()
}

#[test]
fn monitor_backward_matches_finite_differences() {
    let mut rng = Pcg32::new(1, 1);
    let mut net: Monitor<7, 5, 4> = Monitor::ZERO;
    randomise(&mut net, &mut rng, 0.6);
    let c: [f32; 4] = coefs(&mut rng);
    let cv = 0.7f32;
    let dense = [1.0f32, 0.0, 1.0, 0.0, 0.0, 1.0];
    let sparse = [0u16, 2, 5];
    let time = 0.4f32;
    for obs in [Obs::Dense(&dense[..]), Obs::Sparse(&sparse[..])] {
        let mut acts = MonitorActs::ZERO;
        net.forward(obs, time, &mut acts).unwrap();
        let mut g = net.clone();
        g.zero();
        grad::monitor_backward(&net, obs, time, &acts, &c, cv, &mut g);
        check_all(&net, &g, |n| {
            let mut a = MonitorActs::ZERO;
            n.forward(obs, time, &mut a).unwrap();
            dot(&a.logits, &c) + f64::from(cv) * f64::from(a.value)
        });
    }
}

#[test]
fn student_and_phi_backward_match_finite_differences() {
    // The student conditioned on g = φ(target): gradients flow into φ through g.
    #[derive(Clone)]
    struct Joint {
        phi: Phi<6, 5, 3>,
        student: Student<6, 5, 3, 4>,
    }
    impl Tensors for Joint {
        fn tensors(&self) -> Vec<&[f32]> {
            let mut v = self.phi.tensors();
            v.extend(self.student.tensors());
            v
        }
        fn tensors_mut(&mut self) -> Vec<&mut [f32]> {
            let mut v = self.phi.tensors_mut();
            v.extend(self.student.tensors_mut());
            v
        }
    }
    let mut rng = Pcg32::new(2, 2);
    let mut net = Joint {
        phi: Phi::ZERO,
        student: Student::ZERO,
    };
    randomise(&mut net, &mut rng, 0.6);
    let c: [f32; 4] = coefs(&mut rng);
    let cv = -0.4f32;
    let state = [0u16, 3];
    let target_dense = [0.0f32, 1.0, 0.0, 0.0, 1.0, 1.0];
    let eval = |n: &Joint, acts: &mut StudentActs<5, 4>, pa: &mut PhiActs<5, 3>| {
        n.phi.forward(Obs::Dense(&target_dense), pa).unwrap();
        n.student
            .forward(Obs::Sparse(&state), &pa.code, acts)
            .unwrap();
    };
    let mut acts = StudentActs::ZERO;
    let mut pa = PhiActs::ZERO;
    eval(&net, &mut acts, &mut pa);
    let mut g = net.clone();
    g.zero();
    let dg = grad::student_backward(
        &net.student,
        Obs::Sparse(&state),
        &pa.code,
        &acts,
        &c,
        cv,
        &mut g.student,
    );
    grad::phi_backward(&net.phi, Obs::Dense(&target_dense), &pa, &dg, &mut g.phi);
    check_all(&net, &g, |n| {
        let mut a = StudentActs::ZERO;
        let mut p = PhiActs::ZERO;
        eval(n, &mut a, &mut p);
        dot(&a.logits, &c) + f64::from(cv) * f64::from(a.value)
    });
}

#[test]
fn teacher_backward_matches_finite_differences() {
    let mut rng = Pcg32::new(3, 3);
    let mut net: Teacher<6, 7, 3> = Teacher::ZERO;
    randomise(&mut net, &mut rng, 0.8);
    let cm: [f32; 3] = coefs(&mut rng);
    let cls: [f32; 3] = coefs(&mut rng);
    let cv = 0.3f32;
    let obs = [0.5f32, -1.0, 0.25, 2.0, 0.0, -0.75];
    let mut acts = TeacherActs::ZERO;
    net.forward(Obs::Dense(&obs), &mut acts).unwrap();
    let mut g = net.clone();
    g.zero();
    grad::teacher_backward(&net, Obs::Dense(&obs), &acts, &cm, &cls, cv, &mut g);
    check_all(&net, &g, |n| {
        let mut a = TeacherActs::ZERO;
        n.forward(Obs::Dense(&obs), &mut a).unwrap();
        dot(&a.mean, &cm) + dot(&n.log_std, &cls) + f64::from(cv) * f64::from(a.value)
    });
}

/// The categorical loss as a function of (logits, value), for finite differences.
fn categorical_loss(
    logits: &[f32],
    layout: HeadLayout,
    actions: &[u8],
    value: f32,
    t: &Target,
    c: &LossCoefs,
) -> f64 {
    let mut d = vec![0.0; logits.len()];
    let mut stats = LossStats::default();
    loss::categorical(
        logits, layout, actions, value, t, c, 1.0, &mut d, &mut stats,
    );
    stats.policy + f64::from(c.vf) * stats.value - f64::from(c.ent) * stats.entropy
        + stats.imitation
}

#[test]
fn categorical_loss_gradient_matches_finite_differences() {
    // The plain softmax and a temperature τ = 0.4 (the policy softmax(logits / τ)).
    for inv_temp in [1.0f32, 2.5] {
        categorical_gradient_case(inv_temp);
    }
}

fn categorical_gradient_case(inv_temp: f32) {
    let layout = HeadLayout::new(2, 3).unwrap();
    let c = LossCoefs {
        clip: 0.2,
        vf: 0.5,
        ent: 0.05,
        inv_temp,
        gaussian_dims: usize::MAX,
    };
    let logits = [0.3f32, -0.7, 1.1, 0.0, 0.4, -0.2];
    let actions = [2u8, 0];
    let logp = loss::categorical_log_prob(&logits.map(|l| l * inv_temp), layout, &actions);
    let cases = [
        // Inside the clip range, positive and negative advantage.
        (logp - 0.05, 1.3, 1.0, 0.0),
        (logp + 0.05, -0.8, 1.0, 0.0),
        // Ratio far above 1 + ε with a positive advantage: clipped, no policy gradient.
        (logp - 1.0, 0.9, 1.0, 0.0),
        // Ratio far below 1 − ε with a negative advantage: clipped.
        (logp + 1.0, -0.9, 1.0, 0.0),
        // An imitation sample and a mixed one.
        (logp, 0.0, 0.0, 0.03),
        (logp - 0.1, 0.5, 1.0, 0.5),
    ];
    for (case, &(logp_old, advantage, w_ppo, w_bc)) in cases.iter().enumerate() {
        let t = Target {
            logp_old,
            advantage,
            ret: 0.25,
            w_ppo,
            w_bc,
        };
        let value = -0.6f32;
        let mut d = [0.0f32; 6];
        let mut stats = LossStats::default();
        let dv = loss::categorical(
            &logits, layout, &actions, value, &t, &c, 1.0, &mut d, &mut stats,
        );
        let eps = 1e-3f32;
        for k in 0..6 {
            let mut up = logits;
            up[k] += eps;
            let mut down = logits;
            down[k] -= eps;
            let fd = (categorical_loss(&up, layout, &actions, value, &t, &c)
                - categorical_loss(&down, layout, &actions, value, &t, &c))
                / (2.0 * f64::from(eps));
            assert!(
                (f64::from(d[k]) - fd).abs() < 2e-3,
                "τ = 1/{inv_temp}, case {case} logit {k}: {} vs {fd}",
                d[k]
            );
        }
        let fd_v = (categorical_loss(&logits, layout, &actions, value + eps, &t, &c)
            - categorical_loss(&logits, layout, &actions, value - eps, &t, &c))
            / (2.0 * f64::from(eps));
        assert!(
            (f64::from(dv) - fd_v).abs() < 2e-3,
            "τ = 1/{inv_temp}, case {case} value"
        );
        if case == 2 || case == 3 {
            assert_eq!(stats.clipfrac, 1.0, "case {case} should be clipped");
        }
        // The ratio is that of the tempered policy: its KL estimate (r − 1) − log r with
        // log r = log softmax(logits / τ)(a) − log π_old(a).
        let log_r = f64::from(logp - logp_old);
        let kl = w_ppo as f64 * (log_r.exp() - 1.0 - log_r);
        assert!(
            (stats.approx_kl - kl).abs() < 1e-5,
            "τ = 1/{inv_temp}, case {case}: KL {} vs {kl}",
            stats.approx_kl
        );
    }
}

#[test]
fn gaussian_loss_gradient_matches_finite_differences() {
    let c = LossCoefs {
        clip: 0.2,
        vf: 0.5,
        ent: 0.01,
        inv_temp: 1.0,
        gaussian_dims: usize::MAX,
    };
    let mean = [0.2f32, -0.5, 1.0];
    let log_std = [0.0f32, -0.3, 0.4];
    let action = [0.5f32, -0.2, 0.1];
    let logp = loss::gaussian_log_prob(&mean, &log_std, &action);
    let total = |m: &[f32], ls: &[f32], v: f32, t: &Target| -> f64 {
        let mut dm = [0.0; 3];
        let mut dl = [0.0; 3];
        let mut s = LossStats::default();
        loss::gaussian(m, ls, &action, v, t, &c, 1.0, &mut dm, &mut dl, &mut s);
        s.policy + f64::from(c.vf) * s.value - f64::from(c.ent) * s.entropy + s.imitation
    };
    for &(logp_old, advantage) in &[(logp - 0.05, 1.0f32), (logp + 0.1, -0.5), (logp - 2.0, 1.0)] {
        let t = Target {
            logp_old,
            advantage,
            ret: 1.0,
            w_ppo: 1.0,
            w_bc: 0.0,
        };
        let mut dm = [0.0; 3];
        let mut dl = [0.0; 3];
        let mut s = LossStats::default();
        loss::gaussian(
            &mean, &log_std, &action, 0.3, &t, &c, 1.0, &mut dm, &mut dl, &mut s,
        );
        let eps = 1e-3f32;
        for k in 0..3 {
            let (mut up, mut down) = (mean, mean);
            up[k] += eps;
            down[k] -= eps;
            let fd = (total(&up, &log_std, 0.3, &t) - total(&down, &log_std, 0.3, &t))
                / (2.0 * f64::from(eps));
            assert!(
                (f64::from(dm[k]) - fd).abs() < 2e-3,
                "mean {k}: {} vs {fd}",
                dm[k]
            );
            let (mut up, mut down) = (log_std, log_std);
            up[k] += eps;
            down[k] -= eps;
            let fd = (total(&mean, &up, 0.3, &t) - total(&mean, &down, 0.3, &t))
                / (2.0 * f64::from(eps));
            assert!(
                (f64::from(dl[k]) - fd).abs() < 2e-3,
                "log_std {k}: {} vs {fd}",
                dl[k]
            );
        }
    }
}

/// Sparse observations for a batch: a few active indices below `n_obs`, ascending.
fn sparse_batch(n: usize, n_obs: usize, rng: &mut Pcg32) -> Vec<Vec<u16>> {
    (0..n)
        .map(|_| {
            let mut v: Vec<u16> = (0..n_obs as u16).filter(|_| rng.below(4) == 0).collect();
            v.dedup();
            v
        })
        .collect()
}

/// The batched monitor pass of a chunk (register-tiled products over blocks of samples)
/// against finite differences of a batch loss `Σ_i c_i·logits_i + c_v,i·value_i`, on a net
/// whose hidden width is no multiple of any tile (remainder paths) and a batch that crosses
/// a sample block.
#[test]
fn monitor_chunk_grad_matches_finite_differences() {
    let mut rng = Pcg32::new(5, 5);
    let mut net: Monitor<9, 20, 4> = Monitor::ZERO;
    randomise(&mut net, &mut rng, 0.5);
    let n = grad::SUB_BLOCK + 7;
    let obs = sparse_batch(n, 8, &mut rng);
    let times: Vec<f32> = (0..n).map(|_| rng.next_f32()).collect();
    let cs: Vec<[f32; 4]> = (0..n).map(|_| coefs(&mut rng)).collect();
    let cvs: Vec<f32> = (0..n).map(|_| rng.next_f32() - 0.5).collect();
    let mut g = net.clone();
    g.zero();
    let mut scratch = grad::ChunkScratch::default();
    grad::monitor_chunk_grad(
        &net,
        n,
        |i| (Obs::Sparse(&obs[i]), times[i]),
        |i, _logits, _value, d| {
            *d = cs[i];
            cvs[i]
        },
        &mut g,
        &mut scratch,
    )
    .unwrap();
    check_all(&net, &g, |m| {
        let mut total = 0.0;
        for i in 0..n {
            let mut a = MonitorActs::ZERO;
            m.forward(Obs::Sparse(&obs[i]), times[i], &mut a).unwrap();
            total += dot(&a.logits, &cs[i]) + f64::from(cvs[i]) * f64::from(a.value);
        }
        total
    });
}

/// The batched pass on the maze's shapes (hidden 64: the full register tiles) against the
/// per-sample backward pass summed over the chunk, twice on one buffer (the second call
/// clears only the columns the first wrote).
#[test]
fn monitor_chunk_grad_matches_the_per_sample_sum() {
    let mut rng = Pcg32::new(6, 6);
    let mut net: Monitor<201, 64, 6> = Monitor::ZERO;
    randomise(&mut net, &mut rng, 0.2);
    let mut g = net.clone();
    g.zero();
    let mut scratch = grad::ChunkScratch::default();
    for round in 0..2 {
        let n = 150 + 31 * round;
        let obs = sparse_batch(n, 200, &mut rng);
        let times: Vec<f32> = (0..n).map(|_| rng.next_f32()).collect();
        let cs: Vec<[f32; 6]> = (0..n).map(|_| coefs(&mut rng)).collect();
        let cvs: Vec<f32> = (0..n).map(|_| rng.next_f32() - 0.5).collect();
        let mut logits_seen = Vec::new();
        grad::monitor_chunk_grad(
            &net,
            n,
            |i| (Obs::Sparse(&obs[i]), times[i]),
            |i, logits, value, d| {
                logits_seen.push((*logits, value));
                *d = cs[i];
                cvs[i]
            },
            &mut g,
            &mut scratch,
        )
        .unwrap();
        let mut want = net.clone();
        want.zero();
        for i in 0..n {
            let mut a = MonitorActs::ZERO;
            net.forward(Obs::Sparse(&obs[i]), times[i], &mut a).unwrap();
            // The batched forward pass is the core's, bit for bit.
            assert_eq!(
                logits_seen[i].0.map(f32::to_bits),
                a.logits.map(f32::to_bits)
            );
            assert_eq!(logits_seen[i].1.to_bits(), a.value.to_bits());
            grad::monitor_backward(
                &net,
                Obs::Sparse(&obs[i]),
                times[i],
                &a,
                &cs[i],
                cvs[i],
                &mut want,
            );
        }
        for (t, (x, y)) in g.tensors().iter().zip(want.tensors()).enumerate() {
            for (k, (a, b)) in x.iter().zip(y).enumerate() {
                assert!(
                    (a - b).abs() <= 1e-5 + 1e-5 * b.abs(),
                    "round {round} tensor {t} element {k}: {a} vs {b}"
                );
            }
        }
    }
}

/// φ and the student together, for the batched student pass.
#[derive(Clone)]
struct StudentPhi<const OBS: usize, const H: usize, const K: usize, const A: usize> {
    phi: Phi<OBS, H, K>,
    student: Student<OBS, H, K, A>,
}

impl<const OBS: usize, const H: usize, const K: usize, const A: usize> Tensors
    for StudentPhi<OBS, H, K, A>
{
    fn tensors(&self) -> Vec<&[f32]> {
        let mut v = self.phi.tensors();
        v.extend(self.student.tensors());
        v
    }
    fn tensors_mut(&mut self) -> Vec<&mut [f32]> {
        let mut v = self.phi.tensors_mut();
        v.extend(self.student.tensors_mut());
        v
    }
}

/// One student sample: state, and a target for φ or a given code.
type Sample<const K: usize> = (Vec<u16>, Result<Vec<u16>, [f32; K]>);

fn student_batch<const K: usize>(n: usize, n_obs: usize, rng: &mut Pcg32) -> Vec<Sample<K>> {
    let states = sparse_batch(n, n_obs, rng);
    let targets = sparse_batch(n, n_obs, rng);
    states
        .into_iter()
        .zip(targets)
        .map(|(s, t)| {
            if rng.below(3) == 0 {
                (s, Err(coefs(rng)))
            } else {
                (s, Ok(t))
            }
        })
        .collect()
}

/// The student's forward pass with its code from φ (target) or given.
fn student_forward<const OBS: usize, const H: usize, const K: usize, const A: usize>(
    m: &StudentPhi<OBS, H, K, A>,
    sample: &Sample<K>,
    pa: &mut PhiActs<H, K>,
    acts: &mut StudentActs<H, A>,
) -> [f32; K] {
    let g = match &sample.1 {
        Ok(t) => {
            m.phi.forward(Obs::Sparse(t), pa).unwrap();
            pa.code
        }
        Err(c) => *c,
    };
    m.student.forward(Obs::Sparse(&sample.0), &g, acts).unwrap();
    g
}

fn run_student_chunk<const OBS: usize, const H: usize, const K: usize, const A: usize>(
    net: &StudentPhi<OBS, H, K, A>,
    batch: &[Sample<K>],
    cs: &[[f32; A]],
    cvs: &[f32],
    g: &mut StudentPhi<OBS, H, K, A>,
    scratch: &mut grad::ChunkScratch,
    seen: &mut Vec<([f32; A], f32)>,
) {
    grad::student_chunk_grad(
        &net.student,
        &net.phi,
        EncoderForm::TargetOnly,
        batch.len(),
        |i| {
            let goal = match &batch[i].1 {
                Ok(t) => Ok(Obs::Sparse(&t[..])),
                Err(c) => Err(*c),
            };
            (Obs::Sparse(&batch[i].0), goal)
        },
        |i, logits, value, d| {
            seen.push((*logits, value));
            *d = cs[i];
            cvs[i]
        },
        &mut g.student,
        &mut g.phi,
        scratch,
    )
    .unwrap();
}

/// The batched student + φ pass against finite differences of a batch loss, with codes
/// from φ and given codes mixed, on widths that are no multiple of any tile.
#[test]
fn student_chunk_grad_matches_finite_differences() {
    let mut rng = Pcg32::new(7, 7);
    let mut net: StudentPhi<8, 12, 3, 4> = StudentPhi {
        phi: Phi::ZERO,
        student: Student::ZERO,
    };
    randomise(&mut net, &mut rng, 0.5);
    let n = grad::SUB_BLOCK + 5;
    let batch = student_batch::<3>(n, 8, &mut rng);
    let cs: Vec<[f32; 4]> = (0..n).map(|_| coefs(&mut rng)).collect();
    let cvs: Vec<f32> = (0..n).map(|_| rng.next_f32() - 0.5).collect();
    let mut g = net.clone();
    g.zero();
    let mut scratch = grad::ChunkScratch::default();
    run_student_chunk(
        &net,
        &batch,
        &cs,
        &cvs,
        &mut g,
        &mut scratch,
        &mut Vec::new(),
    );
    check_all(&net, &g, |m| {
        let mut total = 0.0;
        for i in 0..n {
            let mut pa = PhiActs::ZERO;
            let mut a = StudentActs::ZERO;
            student_forward(m, &batch[i], &mut pa, &mut a);
            total += dot(&a.logits, &cs[i]) + f64::from(cvs[i]) * f64::from(a.value);
        }
        total
    });
}

/// The batched student pass on the maze's shapes against the per-sample backward passes
/// summed, twice on one buffer; its forward activations are the core's bits.
#[test]
fn student_chunk_grad_matches_the_per_sample_sum() {
    let mut rng = Pcg32::new(8, 8);
    let mut net: StudentPhi<200, 64, 8, 6> = StudentPhi {
        phi: Phi::ZERO,
        student: Student::ZERO,
    };
    randomise(&mut net, &mut rng, 0.2);
    let mut g = net.clone();
    g.zero();
    let mut scratch = grad::ChunkScratch::default();
    for round in 0..2 {
        let n = 140 + 37 * round;
        let batch = student_batch::<8>(n, 200, &mut rng);
        let cs: Vec<[f32; 6]> = (0..n).map(|_| coefs(&mut rng)).collect();
        let cvs: Vec<f32> = (0..n).map(|_| rng.next_f32() - 0.5).collect();
        let mut seen = Vec::new();
        run_student_chunk(&net, &batch, &cs, &cvs, &mut g, &mut scratch, &mut seen);
        let mut want = net.clone();
        want.zero();
        for i in 0..n {
            let mut pa = PhiActs::ZERO;
            let mut a = StudentActs::ZERO;
            let code = student_forward(&net, &batch[i], &mut pa, &mut a);
            assert_eq!(seen[i].0.map(f32::to_bits), a.logits.map(f32::to_bits));
            assert_eq!(seen[i].1.to_bits(), a.value.to_bits());
            let dg = grad::student_backward(
                &net.student,
                Obs::Sparse(&batch[i].0),
                &code,
                &a,
                &cs[i],
                cvs[i],
                &mut want.student,
            );
            if let Ok(t) = &batch[i].1 {
                grad::phi_backward(&net.phi, Obs::Sparse(t), &pa, &dg, &mut want.phi);
            }
        }
        for (t, (x, y)) in g.tensors().iter().zip(want.tensors()).enumerate() {
            for (k, (a, b)) in x.iter().zip(y).enumerate() {
                assert!(
                    (a - b).abs() <= 1e-5 + 1e-5 * b.abs(),
                    "round {round} tensor {t} element {k}: {a} vs {b}"
                );
            }
        }
    }
}

#[test]
fn student_model_sample_grad_matches_finite_differences_for_every_goal_form() {
    use hgr_trainer::engine::ppo::PpoModel;
    use hgr_trainer::nets::maze::{Goal, SparseObs, StudentInput, StudentModel};
    let mut rng = Pcg32::new(5, 5);
    let mut model = StudentModel::new(&mut rng);
    // Larger weights than the initialisation, so every path carries gradient.
    for t in model.tensors_mut() {
        for v in t {
            *v *= 3.0;
        }
    }
    let obs = SparseObs::new(&[3, 40, 77, 150, 402]).unwrap();
    let target = SparseObs::new(&[3, 47, 77, 150, 390]).unwrap();
    let z: [f32; 8] = core::array::from_fn(|i| 0.3 * i as f32 - 1.0);
    let coefs = LossCoefs {
        clip: 0.2,
        vf: 0.0,
        ent: 0.0,
        inv_temp: 1.0,
        gaussian_dims: usize::MAX,
    };
    // Imitation only: L = −log π(a | s, g).
    let target_w = Target {
        w_ppo: 0.0,
        w_bc: 1.0,
        ..Target::default()
    };
    for goal in [
        Goal::Target(target),
        Goal::TargetDiff(target),
        Goal::Code(z),
        Goal::CodeDiff(z),
    ] {
        let input = StudentInput {
            obs,
            goal,
            action: 2,
        };
        let mut g = model.zeroed();
        let mut stats = LossStats::default();
        model
            .sample_grad(&input, &target_w, &coefs, 1.0, &mut g, &mut stats)
            .unwrap();
        let nonzero_phi = g.phi.tensors().iter().any(|t| t.iter().any(|&v| v != 0.0));
        assert_eq!(
            nonzero_phi,
            !matches!(goal, Goal::Code(_)),
            "φ gets gradient exactly when it computes g ({goal:?})"
        );
        check_all(&model, &*g, |m| {
            let code = m.code(&goal, obs.as_slice()).unwrap();
            let mut a = StudentActs::ZERO;
            m.student
                .forward(Obs::Sparse(obs.as_slice()), &code, &mut a)
                .unwrap();
            let mut lp = [0.0f32; 6];
            hgr_core::heads::log_softmax(&a.logits, &mut lp).unwrap();
            -f64::from(lp[2])
        });
    }
}

/// `MonitorBlock`'s batched forward pass (the flat rollout's) gives every sample the core's
/// logits and value bit for bit: on the maze's shapes, on a hidden width no tile divides, and
/// on a policy of more than 8 actions (the unpadded head), in the baseline build and in the
/// widest one this CPU has.
#[test]
fn monitor_block_forward_is_the_cores_forward() {
    fn case<const IN: usize, const H: usize, const A: usize>(seed: u64) {
        let mut rng = Pcg32::new(seed, 3);
        let mut net: Monitor<IN, H, A> = Monitor::ZERO;
        randomise(&mut net, &mut rng, 0.4);
        for m in [1usize, 5, 8, 13] {
            let obs = sparse_batch(m, IN - 1, &mut rng);
            let times: Vec<f32> = (0..m).map(|_| rng.next_f32()).collect();
            let run = || {
                let mut block = grad::MonitorBlock::new(&net, m);
                block
                    .forward(&net, m, |i| (Obs::Sparse(&obs[i]), times[i]))
                    .unwrap();
                (0..m)
                    .map(|i| (block.logits(i).to_vec(), block.value(i)))
                    .collect::<Vec<_>>()
            };
            let widest = hgr_trainer::engine::simd::widest(run);
            for (build, got) in [("baseline", run()), ("widest", widest)] {
                for (i, (logits, value)) in got.iter().enumerate() {
                    let mut a = MonitorActs::ZERO;
                    net.forward(Obs::Sparse(&obs[i]), times[i], &mut a).unwrap();
                    let bits = |v: &[f32]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
                    assert_eq!(bits(logits), bits(&a.logits), "{build} m {m} sample {i}");
                    assert_eq!(
                        value.to_bits(),
                        a.value.to_bits(),
                        "{build} m {m} sample {i}"
                    );
                }
            }
        }
    }
    case::<201, 64, 6>(1);
    case::<9, 20, 4>(2);
    case::<9, 20, 10>(3);
}
