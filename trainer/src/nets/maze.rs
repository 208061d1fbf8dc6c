//! The networks as trained on MazeBase, and their per-sample PPO gradients.
//!
//! MazeBase observations are binary and sparse, so every first layer is fed the active
//! indices (forward and backward). The input width is the capacity of the largest map
//! (12×12×7 = 1008); a smaller map uses the first `W·H·7` columns and leaves the rest at
//! zero, so one compiled network type serves every size.
use hgr_core::heads::HeadLayout;
use hgr_core::maze;
use hgr_core::policy::{
    EncoderForm, Monitor, MonitorActs, Obs, Phi, PhiActs, Student, StudentActs, Teacher,
    TeacherActs,
};
use hgr_core::rng::Pcg32;

use crate::engine::grad::{self, Tensors};
use crate::engine::init;
use crate::engine::loss::{self, LossCoefs, LossStats, Target};
use crate::engine::ppo::PpoModel;

/// Input capacity of MazeBase networks: the largest map's observation length.
pub const OBS_CAP: usize = maze::MAX_OBS_LEN;
/// Hidden width of every network (paper: 64).
pub const HIDDEN: usize = 64;
pub use crate::env::maze::ACTIVE_CAP;
/// Expected number of active inputs, the effective fan-in of a sparse first layer.
pub const TYPICAL_ACTIVE: usize = 16;

/// The monitor (and the flat PPO agent): two tanh layers over the observation and the time
/// fraction, six actions (the environment's `stop` is the monitor's STOP) and a value.
pub type MazeMonitor = Monitor<{ OBS_CAP + 1 }, HIDDEN, { maze::N_ACTIONS }>;

/// The one-head layout of MazeBase actions.
pub fn action_layout() -> HeadLayout {
    match HeadLayout::new(1, maze::N_ACTIONS) {
        Ok(l) => l,
        Err(_) => unreachable!("1 × 6 is a valid layout"),
    }
}

pub use crate::env::maze::SparseObs;

/// One monitor/flat-agent sample: observation, time fraction, action taken.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MonitorInput {
    /// The state.
    pub obs: SparseObs,
    /// Fraction of the step budget used before acting.
    pub time: f32,
    /// Action taken.
    pub action: u8,
}

/// A freshly initialised monitor-shaped network.
pub fn new_monitor(rng: &mut Pcg32) -> Box<MazeMonitor> {
    let mut net = Box::new(MazeMonitor::ZERO);
    init::uniform(&mut net.l1, TYPICAL_ACTIVE, 1.0, rng);
    init::uniform(&mut net.l2, HIDDEN, 1.0, rng);
    init::uniform(&mut net.pi, HIDDEN, 0.01, rng);
    init::uniform(&mut net.v, HIDDEN, 1.0, rng);
    net
}

impl PpoModel for MazeMonitor {
    type Input = MonitorInput;

    fn zeroed(&self) -> Box<Self> {
        Box::new(MazeMonitor::ZERO)
    }

    #[inline(always)]
    fn sample_grad(
        &self,
        input: &MonitorInput,
        target: &Target,
        coefs: &LossCoefs,
        scale: f32,
        grad: &mut Self,
        stats: &mut LossStats,
    ) -> Result<(), hgr_core::Error> {
        let obs = Obs::Sparse(input.obs.as_slice());
        let mut acts = MonitorActs::ZERO;
        self.forward(obs, input.time, &mut acts)?;
        let mut d_logits = [0.0f32; maze::N_ACTIONS];
        let d_value = loss::categorical(
            &acts.logits,
            action_layout(),
            &[input.action],
            acts.value,
            target,
            coefs,
            scale,
            &mut d_logits,
            stats,
        );
        grad::monitor_backward(self, obs, input.time, &acts, &d_logits, d_value, grad);
        Ok(())
    }

    #[inline(always)]
    fn chunk_grad(
        &self,
        inputs: &[MonitorInput],
        idx: &[u32],
        targets: &[Target],
        coefs: &LossCoefs,
        scale: f32,
        grad: &mut Self,
        scratch: &mut grad::ChunkScratch,
        stats: &mut LossStats,
    ) -> Result<(), hgr_core::Error> {
        let input = |k: usize| &inputs[idx[k] as usize];
        // `l1` is the first of the monitor's tensors.
        scratch.track(Some((0, HIDDEN)), None);
        grad::monitor_chunk_grad(
            self,
            idx.len().min(targets.len()),
            #[inline(always)]
            |k| (Obs::Sparse(input(k).obs.as_slice()), input(k).time),
            #[inline(always)]
            |k, logits, value, d_logits| {
                loss::categorical(
                    logits,
                    action_layout(),
                    &[input(k).action],
                    value,
                    &targets[k],
                    coefs,
                    scale,
                    d_logits,
                    stats,
                )
            },
            grad,
            scratch,
        )
    }
}

/// Checks that two parameter sets are bit-identical (for determinism tests and resume).
pub fn same_bits<T: Tensors>(a: &T, b: &T) -> bool {
    a.tensors()
        .iter()
        .zip(b.tensors())
        .all(|(x, y)| x.iter().zip(y).all(|(p, q)| p.to_bits() == q.to_bits()))
}

/// Goal-code size K (paper's HSP setting: 8).
pub const CODE: usize = 8;

/// φ on MazeBase observations.
pub type MazePhi = Phi<OBS_CAP, HIDDEN, CODE>;
/// The student π_S(s | g) on MazeBase.
pub type MazeStudent = Student<OBS_CAP, HIDDEN, CODE, { maze::N_ACTIONS }>;
/// The teacher π_T on MazeBase (it sees the full observation).
pub type MazeTeacher = Teacher<OBS_CAP, HIDDEN, CODE>;

/// The student with its state embedding: in pretraining g = φ(s*) (target-only form on
/// MazeBase), so the student's loss trains φ too.
#[derive(Debug, Clone, PartialEq)]
pub struct StudentModel {
    /// φ.
    pub phi: Box<MazePhi>,
    /// π_S.
    pub student: Box<MazeStudent>,
}

impl Tensors for StudentModel {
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

impl StudentModel {
    /// A freshly initialised student and φ.
    pub fn new(rng: &mut Pcg32) -> Self {
        let mut phi = Box::new(MazePhi::ZERO);
        init::uniform(&mut phi.l1, TYPICAL_ACTIVE, 1.0, rng);
        init::uniform(&mut phi.l2, HIDDEN, 1.0, rng);
        let mut student = Box::new(MazeStudent::ZERO);
        init::uniform(&mut student.w1, TYPICAL_ACTIVE, 1.0, rng);
        init::uniform(&mut student.w2, HIDDEN, 1.0, rng);
        init::uniform(&mut student.wg, CODE, 1.0, rng);
        init::uniform(&mut student.pi, HIDDEN, 0.01, rng);
        init::uniform(&mut student.v, HIDDEN, 1.0, rng);
        StudentModel { phi, student }
    }

    /// The code `g` of a goal for the student in state `obs`.
    pub fn code(&self, goal: &Goal, obs: &[u16]) -> Result<[f32; CODE], hgr_core::Error> {
        let minus_now = |mut g: [f32; CODE]| {
            let now = self.phi.embed(Obs::Sparse(obs))?;
            for (gi, ni) in g.iter_mut().zip(now) {
                *gi -= ni;
            }
            Ok(g)
        };
        match goal {
            Goal::Target(t) => self.phi.embed(Obs::Sparse(t.as_slice())),
            Goal::Code(c) => Ok(*c),
            Goal::TargetDiff(t) => self.phi.encode(
                EncoderForm::Difference,
                Obs::Sparse(t.as_slice()),
                Obs::Sparse(obs),
            ),
            Goal::CodeDiff(z) => minus_now(*z),
        }
    }
}

/// What the student is conditioned on.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Goal {
    /// A target state, encoded by φ (pretraining; gradients reach φ).
    Target(SparseObs),
    /// A code proposed by the teacher (fine-tuning; φ is not involved).
    Code([f32; CODE]),
    /// Difference form (eq. 7): `g = φ(s*) − φ(s)`; gradients reach φ through both.
    TargetDiff(SparseObs),
    /// Difference form with a teacher's `z` in the place of φ(s*): `g = z − φ(s)`, as the
    /// runtime deploys it; gradients reach φ through φ(s).
    CodeDiff([f32; CODE]),
}

impl Goal {
    /// The goal of a target state in the given encoder form.
    pub fn target(form: EncoderForm, target: SparseObs) -> Goal {
        match form {
            EncoderForm::TargetOnly => Goal::Target(target),
            EncoderForm::Difference => Goal::TargetDiff(target),
        }
    }

    /// The goal of a teacher's code in the given encoder form.
    pub fn teacher_code(form: EncoderForm, code: [f32; CODE]) -> Goal {
        match form {
            EncoderForm::TargetOnly => Goal::Code(code),
            EncoderForm::Difference => Goal::CodeDiff(code),
        }
    }
}

impl crate::engine::wire::Wire for Goal {
    fn put(&self, out: &mut Vec<u8>) {
        match self {
            Goal::Target(o) => {
                out.push(0);
                o.put(out);
            }
            Goal::Code(z) => {
                out.push(1);
                z.put(out);
            }
            Goal::TargetDiff(o) => {
                out.push(2);
                o.put(out);
            }
            Goal::CodeDiff(z) => {
                out.push(3);
                z.put(out);
            }
        }
    }
    fn take(inp: &mut &[u8]) -> Result<Self, crate::engine::wire::WireError> {
        use crate::engine::wire::{Wire, WireError};
        Ok(match u8::take(inp)? {
            0 => Goal::Target(Wire::take(inp)?),
            1 => Goal::Code(Wire::take(inp)?),
            2 => Goal::TargetDiff(Wire::take(inp)?),
            3 => Goal::CodeDiff(Wire::take(inp)?),
            _ => return Err(WireError("a goal tag no goal has")),
        })
    }
}

crate::wire_struct!(MonitorInput { obs, time, action });
crate::wire_struct!(StudentInput { obs, goal, action });
crate::wire_struct!(TeacherInput { obs, action });

/// One student sample.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StudentInput {
    /// State.
    pub obs: SparseObs,
    /// Goal.
    pub goal: Goal,
    /// Action taken (or imitated).
    pub action: u8,
}

impl PpoModel for StudentModel {
    type Input = StudentInput;

    fn zeroed(&self) -> Box<Self> {
        Box::new(StudentModel {
            phi: Box::new(MazePhi::ZERO),
            student: Box::new(MazeStudent::ZERO),
        })
    }

    #[inline(always)]
    fn sample_grad(
        &self,
        input: &StudentInput,
        target: &Target,
        coefs: &LossCoefs,
        scale: f32,
        grad: &mut Self,
        stats: &mut LossStats,
    ) -> Result<(), hgr_core::Error> {
        // φ of the target (`phi_acts`) and, in the difference form, of the state (`now_acts`).
        let mut phi_acts = PhiActs::ZERO;
        let mut now_acts = PhiActs::ZERO;
        let obs = Obs::Sparse(input.obs.as_slice());
        let minus = |mut g: [f32; CODE], now: &[f32; CODE]| {
            for (gi, ni) in g.iter_mut().zip(now) {
                *gi -= ni;
            }
            g
        };
        let g = match &input.goal {
            Goal::Target(t) => {
                self.phi.forward(Obs::Sparse(t.as_slice()), &mut phi_acts)?;
                phi_acts.code
            }
            Goal::Code(c) => *c,
            Goal::TargetDiff(t) => {
                self.phi.forward(Obs::Sparse(t.as_slice()), &mut phi_acts)?;
                self.phi.forward(obs, &mut now_acts)?;
                minus(phi_acts.code, &now_acts.code)
            }
            Goal::CodeDiff(z) => {
                self.phi.forward(obs, &mut now_acts)?;
                minus(*z, &now_acts.code)
            }
        };
        let mut acts = StudentActs::ZERO;
        self.student.forward(obs, &g, &mut acts)?;
        let mut d_logits = [0.0f32; maze::N_ACTIONS];
        let d_value = loss::categorical(
            &acts.logits,
            action_layout(),
            &[input.action],
            acts.value,
            target,
            coefs,
            scale,
            &mut d_logits,
            stats,
        );
        let dg = grad::student_backward(
            &self.student,
            obs,
            &g,
            &acts,
            &d_logits,
            d_value,
            &mut grad.student,
        );
        if let Goal::Target(t) | Goal::TargetDiff(t) = &input.goal {
            grad::phi_backward(
                &self.phi,
                Obs::Sparse(t.as_slice()),
                &phi_acts,
                &dg,
                &mut grad.phi,
            );
        }
        if let Goal::TargetDiff(_) | Goal::CodeDiff(_) = &input.goal {
            let neg_dg = dg.map(|d| -d);
            grad::phi_backward(&self.phi, obs, &now_acts, &neg_dg, &mut grad.phi);
        }
        Ok(())
    }

    #[inline(always)]
    fn chunk_grad(
        &self,
        inputs: &[StudentInput],
        idx: &[u32],
        targets: &[Target],
        coefs: &LossCoefs,
        scale: f32,
        grad: &mut Self,
        scratch: &mut grad::ChunkScratch,
        stats: &mut LossStats,
    ) -> Result<(), hgr_core::Error> {
        let input = |k: usize| &inputs[idx[k] as usize];
        // The tensors are φ's `l1`, `l2`, then the student's `w1`, ...
        scratch.track(Some((2, HIDDEN)), Some((0, HIDDEN)));
        // The batched pass covers the target-only form (eq. 8, MazeBase's); a chunk with a
        // difference-form goal takes the per-sample passes.
        let n = idx.len().min(targets.len());
        if (0..n).any(|k| matches!(input(k).goal, Goal::TargetDiff(_) | Goal::CodeDiff(_))) {
            scratch.mark_all_written();
            grad.zero();
            for (&i, t) in idx.iter().zip(targets) {
                self.sample_grad(&inputs[i as usize], t, coefs, scale, grad, stats)?;
            }
            return Ok(());
        }
        let StudentModel { phi, student } = grad;
        grad::student_chunk_grad(
            &self.student,
            &self.phi,
            EncoderForm::TargetOnly,
            n,
            #[inline(always)]
            |k| {
                let s = input(k);
                let goal = match &s.goal {
                    Goal::Target(t) | Goal::TargetDiff(t) => Ok(Obs::Sparse(t.as_slice())),
                    Goal::Code(c) | Goal::CodeDiff(c) => Err(*c),
                };
                (Obs::Sparse(s.obs.as_slice()), goal)
            },
            #[inline(always)]
            |k, logits, value, d_logits| {
                loss::categorical(
                    logits,
                    action_layout(),
                    &[input(k).action],
                    value,
                    &targets[k],
                    coefs,
                    scale,
                    d_logits,
                    stats,
                )
            },
            student,
            phi,
            scratch,
        )
    }
}

/// A freshly initialised teacher (log-std 0).
pub fn new_teacher(rng: &mut Pcg32) -> Box<MazeTeacher> {
    let mut t = Box::new(MazeTeacher::ZERO);
    init::uniform(&mut t.l1, TYPICAL_ACTIVE, 2f32.sqrt(), rng);
    init::uniform(&mut t.l2, HIDDEN, 2f32.sqrt(), rng);
    init::uniform(&mut t.mean, HIDDEN, 0.01, rng);
    init::uniform(&mut t.v, HIDDEN, 1.0, rng);
    t
}

/// One teacher sample: state and the raw (unmapped) Gaussian action.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TeacherInput {
    /// State.
    pub obs: SparseObs,
    /// Raw action `a` (the code is `clip(0.3·a, −1, 1)·5`).
    pub action: [f32; CODE],
}

impl PpoModel for MazeTeacher {
    type Input = TeacherInput;

    fn zeroed(&self) -> Box<Self> {
        Box::new(MazeTeacher::ZERO)
    }

    #[inline(always)]
    fn sample_grad(
        &self,
        input: &TeacherInput,
        target: &Target,
        coefs: &LossCoefs,
        scale: f32,
        grad: &mut Self,
        stats: &mut LossStats,
    ) -> Result<(), hgr_core::Error> {
        let obs = Obs::Sparse(input.obs.as_slice());
        let mut acts = TeacherActs::ZERO;
        self.forward(obs, &mut acts)?;
        let mut d_mean = [0.0f32; CODE];
        let mut d_log_std = [0.0f32; CODE];
        let d_value = loss::gaussian(
            &acts.mean,
            &self.log_std,
            &input.action,
            acts.value,
            target,
            coefs,
            scale,
            &mut d_mean,
            &mut d_log_std,
            stats,
        );
        grad::teacher_backward(self, obs, &acts, &d_mean, &d_log_std, d_value, grad);
        Ok(())
    }
}
