//! The networks as trained on AntGather, and their per-sample PPO gradients.
//!
//! Observations are dense: the student, φ and the monitor see the ant's 125 values, the
//! teacher all 145 (the ant's plus the 10 + 10 sensor bins). Actions are 8 heads × 5 torque
//! bins. The target encoder is the difference form (eq. 7): `g = φ(s*) − φ(s)` toward a
//! target state in pretraining, and `g = z − φ(s)` on a teacher code `z` in fine-tuning
//! (the runtime's deployment semantics, `runtime/src/control.rs`), so the student's loss
//! reaches φ through both terms.
use hgr_core::heads::HeadLayout;
use hgr_core::policy::{
    EncoderForm, Monitor, MonitorActs, Obs, Phi, PhiActs, Student, StudentActs, Teacher,
    TeacherActs,
};
use hgr_core::rng::Pcg32;

use crate::engine::grad::{self, Tensors};
use crate::engine::init;
use crate::engine::loss::{self, LossCoefs, LossStats, Target};
use crate::engine::ppo::PpoModel;
use crate::env::ant::gather::OBS_GATHER;
use crate::env::ant::{N_BINS, N_HEADS, OBS_ANT};

/// Hidden width of every network (paper: 64).
pub const HIDDEN: usize = 64;
/// Goal-code size K (HSP's 8).
pub const CODE: usize = 8;
/// Logits of the 8 × 5 action heads.
pub const LOGITS: usize = N_HEADS * N_BINS;

/// The ant's 125-value observation (the student's, φ's and the monitor's input).
pub type AntObs = [f32; OBS_ANT];
/// The 145-value AntGather observation (the teacher's input).
pub type GatherObs = [f32; OBS_GATHER];
/// One action as the heads give it: a bin per motor.
pub type Bins = [u8; N_HEADS];

/// The monitor: two tanh layers over the ant's observation and the time fraction, the
/// 8 × 5 heads (no STOP on the ant: the monitor always makes its T_M moves).
pub type AntMonitor = Monitor<{ OBS_ANT + 1 }, HIDDEN, LOGITS>;
/// φ on the ant's observation.
pub type AntPhi = Phi<OBS_ANT, HIDDEN, CODE>;
/// The student π_S(s | g).
pub type AntStudent = Student<OBS_ANT, HIDDEN, CODE, LOGITS>;
/// The teacher π_T over the full observation.
pub type AntTeacher = Teacher<OBS_GATHER, HIDDEN, CODE>;

/// The 8 × 5 head layout.
pub fn action_layout() -> HeadLayout {
    match HeadLayout::new(N_HEADS, N_BINS) {
        Ok(l) => l,
        Err(_) => unreachable!("8 × 5 is a valid layout"),
    }
}

/// One monitor sample.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AntMonitorInput {
    /// The state.
    pub obs: AntObs,
    /// Fraction of T_M used before acting.
    pub time: f32,
    /// The bins chosen.
    pub action: Bins,
}

/// A freshly initialised monitor.
pub fn new_monitor(rng: &mut Pcg32) -> Box<AntMonitor> {
    let mut net = Box::new(AntMonitor::ZERO);
    init::uniform(&mut net.l1, OBS_ANT + 1, 1.0, rng);
    init::uniform(&mut net.l2, HIDDEN, 1.0, rng);
    init::uniform(&mut net.pi, HIDDEN, 0.01, rng);
    init::uniform(&mut net.v, HIDDEN, 1.0, rng);
    net
}

impl PpoModel for AntMonitor {
    type Input = AntMonitorInput;

    fn zeroed(&self) -> Box<Self> {
        Box::new(AntMonitor::ZERO)
    }

    #[inline(always)]
    fn sample_grad(
        &self,
        input: &AntMonitorInput,
        target: &Target,
        coefs: &LossCoefs,
        scale: f32,
        grad: &mut Self,
        stats: &mut LossStats,
    ) -> Result<(), hgr_core::Error> {
        let obs = Obs::Dense(&input.obs);
        let mut acts = MonitorActs::ZERO;
        self.forward(obs, input.time, &mut acts)?;
        let mut d_logits = [0.0f32; LOGITS];
        let d_value = loss::categorical(
            &acts.logits,
            action_layout(),
            &input.action,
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

    /// The batched pass ([`grad::monitor_chunk_grad`]), the first layer a product over
    /// each block's observations.
    #[inline(always)]
    fn chunk_grad(
        &self,
        inputs: &[AntMonitorInput],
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
            |k| (Obs::Dense(&input(k).obs), input(k).time),
            #[inline(always)]
            |k, logits, value, d_logits| {
                loss::categorical(
                    logits,
                    action_layout(),
                    &input(k).action,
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

/// The student with φ (trained together: the difference code runs through φ).
#[derive(Debug, Clone, PartialEq)]
pub struct AntStudentModel {
    /// φ.
    pub phi: Box<AntPhi>,
    /// π_S.
    pub student: Box<AntStudent>,
}

impl Tensors for AntStudentModel {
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

/// What the student is conditioned on, besides φ(s) of its own state.
///
/// Samples hold their target inline (no allocation per sample); a code-goal sample carries
/// the unused room, which costs less than a box per target.
#[allow(clippy::large_enum_variant)]
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum AntGoal {
    /// A target state: `g = φ(s*) − φ(s)` (pretraining).
    Target(AntObs),
    /// A teacher code `z` in φ's space: `g = z − φ(s)` (fine-tuning, deployment).
    Code([f32; CODE]),
}

impl crate::engine::wire::Wire for AntGoal {
    fn put(&self, out: &mut Vec<u8>) {
        match self {
            AntGoal::Target(o) => {
                out.push(0);
                o.put(out);
            }
            AntGoal::Code(z) => {
                out.push(1);
                z.put(out);
            }
        }
    }
    fn take(inp: &mut &[u8]) -> Result<Self, crate::engine::wire::WireError> {
        use crate::engine::wire::{Wire, WireError};
        Ok(match u8::take(inp)? {
            0 => AntGoal::Target(Wire::take(inp)?),
            1 => AntGoal::Code(Wire::take(inp)?),
            _ => return Err(WireError("a goal tag no goal has")),
        })
    }
}

crate::wire_struct!(AntMonitorInput { obs, time, action });
crate::wire_struct!(AntStudentInput { obs, goal, action });
crate::wire_struct!(AntTeacherInput { obs, action });
crate::wire_struct!(AntManagerInput { obs, time, skill });
crate::wire_struct!(AntSkillInput { obs, skill, action });

/// One student sample.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AntStudentInput {
    /// State.
    pub obs: AntObs,
    /// Goal.
    pub goal: AntGoal,
    /// Bins taken (or imitated).
    pub action: Bins,
}

impl AntStudentModel {
    /// A freshly initialised student and φ.
    pub fn new(rng: &mut Pcg32) -> Self {
        let mut phi = Box::new(AntPhi::ZERO);
        init::uniform(&mut phi.l1, OBS_ANT, 1.0, rng);
        init::uniform(&mut phi.l2, HIDDEN, 1.0, rng);
        let mut student = Box::new(AntStudent::ZERO);
        init::uniform(&mut student.w1, OBS_ANT, 1.0, rng);
        init::uniform(&mut student.w2, HIDDEN, 1.0, rng);
        init::uniform(&mut student.wg, CODE, 1.0, rng);
        init::uniform(&mut student.pi, HIDDEN, 0.01, rng);
        init::uniform(&mut student.v, HIDDEN, 1.0, rng);
        AntStudentModel { phi, student }
    }

    /// The student's deployed action on `obs` toward `goal`: each head's most likely bin
    /// (the runtime's rule), with `acts` as scratch.
    pub fn greedy_bins(
        &self,
        obs: &AntObs,
        goal: &AntGoal,
        acts: &mut StudentActs<HIDDEN, LOGITS>,
    ) -> Result<Bins, hgr_core::Error> {
        let g = self.code(obs, goal)?;
        self.student.forward(Obs::Dense(obs), &g, acts)?;
        let mut bins = [0u8; N_HEADS];
        action_layout().greedy(&acts.logits, &mut bins)?;
        Ok(bins)
    }

    /// The code `g` for state `obs` and `goal` (difference form).
    pub fn code(&self, obs: &AntObs, goal: &AntGoal) -> Result<[f32; CODE], hgr_core::Error> {
        let mut g = match goal {
            AntGoal::Target(t) => self.phi.embed(Obs::Dense(t))?,
            AntGoal::Code(z) => *z,
        };
        let now = self.phi.embed(Obs::Dense(obs))?;
        for (gi, ni) in g.iter_mut().zip(now) {
            *gi -= ni;
        }
        Ok(g)
    }
}

impl PpoModel for AntStudentModel {
    type Input = AntStudentInput;

    fn zeroed(&self) -> Box<Self> {
        Box::new(AntStudentModel {
            phi: Box::new(AntPhi::ZERO),
            student: Box::new(AntStudent::ZERO),
        })
    }

    #[inline(always)]
    fn sample_grad(
        &self,
        input: &AntStudentInput,
        target: &Target,
        coefs: &LossCoefs,
        scale: f32,
        grad: &mut Self,
        stats: &mut LossStats,
    ) -> Result<(), hgr_core::Error> {
        let obs = Obs::Dense(&input.obs);
        let mut now_acts = PhiActs::ZERO;
        self.phi.forward(obs, &mut now_acts)?;
        let mut target_acts = PhiActs::ZERO;
        let mut g = match &input.goal {
            AntGoal::Target(t) => {
                self.phi.forward(Obs::Dense(t), &mut target_acts)?;
                target_acts.code
            }
            AntGoal::Code(z) => *z,
        };
        for (gi, ni) in g.iter_mut().zip(now_acts.code) {
            *gi -= ni;
        }
        let mut acts = StudentActs::ZERO;
        self.student.forward(obs, &g, &mut acts)?;
        let mut d_logits = [0.0f32; LOGITS];
        let d_value = loss::categorical(
            &acts.logits,
            action_layout(),
            &input.action,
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
        if let AntGoal::Target(t) = &input.goal {
            grad::phi_backward(&self.phi, Obs::Dense(t), &target_acts, &dg, &mut grad.phi);
        }
        let neg: [f32; CODE] = core::array::from_fn(|k| -dg[k]);
        grad::phi_backward(&self.phi, obs, &now_acts, &neg, &mut grad.phi);
        Ok(())
    }

    /// The batched pass ([`grad::student_chunk_grad`] in the difference form): every
    /// layer, the first ones included, a product over each block of samples.
    #[inline(always)]
    fn chunk_grad(
        &self,
        inputs: &[AntStudentInput],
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
        let AntStudentModel { phi, student } = grad;
        grad::student_chunk_grad(
            &self.student,
            &self.phi,
            EncoderForm::Difference,
            idx.len().min(targets.len()),
            #[inline(always)]
            |k| {
                let s = input(k);
                let goal = match &s.goal {
                    AntGoal::Target(t) => Ok(Obs::Dense(t)),
                    AntGoal::Code(z) => Err(*z),
                };
                (Obs::Dense(&s.obs), goal)
            },
            #[inline(always)]
            |k, logits, value, d_logits| {
                loss::categorical(
                    logits,
                    action_layout(),
                    &input(k).action,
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
pub fn new_teacher(rng: &mut Pcg32) -> Box<AntTeacher> {
    let mut t = Box::new(AntTeacher::ZERO);
    init::uniform(&mut t.l1, OBS_GATHER, 2f32.sqrt(), rng);
    init::uniform(&mut t.l2, HIDDEN, 2f32.sqrt(), rng);
    init::uniform(&mut t.mean, HIDDEN, 0.01, rng);
    init::uniform(&mut t.v, HIDDEN, 1.0, rng);
    t
}

/// One teacher sample: the full observation and the raw (unmapped) Gaussian action.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AntTeacherInput {
    /// State.
    pub obs: GatherObs,
    /// Raw action `a` (the code is `clip(0.3·a, −1, 1)·5`).
    pub action: [f32; CODE],
}

impl PpoModel for AntTeacher {
    type Input = AntTeacherInput;

    fn zeroed(&self) -> Box<Self> {
        Box::new(AntTeacher::ZERO)
    }

    #[inline(always)]
    fn sample_grad(
        &self,
        input: &AntTeacherInput,
        target: &Target,
        coefs: &LossCoefs,
        scale: f32,
        grad: &mut Self,
        stats: &mut LossStats,
    ) -> Result<(), hgr_core::Error> {
        let obs = Obs::Dense(&input.obs);
        let mut acts = TeacherActs::ZERO;
        self.forward(obs, &mut acts)?;
        let mut d_mean = [0.0f32; CODE];
        let mut d_log_std = [0.0f32; CODE];
        // The values past `gaussian_dims` are not the policy's: no log-probability, no
        // gradient (an x-y teacher counts two: `HgrEnv::teacher_coefs`).
        let k = coefs.gaussian_dims.clamp(1, CODE);
        let d_value = loss::gaussian(
            &acts.mean[..k],
            &self.log_std[..k],
            &input.action[..k],
            acts.value,
            target,
            coefs,
            scale,
            &mut d_mean[..k],
            &mut d_log_std[..k],
            stats,
        );
        grad::teacher_backward(self, obs, &acts, &d_mean, &d_log_std, d_value, grad);
        Ok(())
    }
}

/// Skills of SNN4HRL on the ant (SNN4HRL's 6, as on MazeBase).
pub const SKILLS: usize = crate::algo::snn4hrl::SKILLS;

/// SNN4HRL's manager on the ant: the monitor's shape (two tanh layers) over all 145 values
/// and the fraction of the episode used, one logit per skill.
pub type AntManager = Monitor<{ OBS_GATHER + 1 }, HIDDEN, SKILLS>;

/// The manager's single head over the skills.
pub fn skill_layout() -> HeadLayout {
    match HeadLayout::new(1, SKILLS) {
        Ok(l) => l,
        Err(_) => unreachable!("one head of 6 skills is a valid layout"),
    }
}

/// A freshly initialised manager.
pub fn new_manager(rng: &mut Pcg32) -> Box<AntManager> {
    let mut net = Box::new(AntManager::ZERO);
    init::uniform(&mut net.l1, OBS_GATHER + 1, 1.0, rng);
    init::uniform(&mut net.l2, HIDDEN, 1.0, rng);
    init::uniform(&mut net.pi, HIDDEN, 0.01, rng);
    init::uniform(&mut net.v, HIDDEN, 1.0, rng);
    net
}

/// One manager sample.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AntManagerInput {
    /// The full observation.
    pub obs: GatherObs,
    /// Fraction of the episode used before choosing.
    pub time: f32,
    /// The skill chosen.
    pub skill: u8,
}

impl PpoModel for AntManager {
    type Input = AntManagerInput;

    fn zeroed(&self) -> Box<Self> {
        Box::new(AntManager::ZERO)
    }

    #[inline(always)]
    fn sample_grad(
        &self,
        input: &AntManagerInput,
        target: &Target,
        coefs: &LossCoefs,
        scale: f32,
        grad: &mut Self,
        stats: &mut LossStats,
    ) -> Result<(), hgr_core::Error> {
        let obs = Obs::Dense(&input.obs);
        let mut acts = MonitorActs::ZERO;
        self.forward(obs, input.time, &mut acts)?;
        let mut d_logits = [0.0f32; SKILLS];
        let d_value = loss::categorical(
            &acts.logits,
            skill_layout(),
            &[input.skill],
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
}

/// A freshly initialised skill network: the student alone (no φ: a skill's code is fixed).
pub fn new_skills(rng: &mut Pcg32) -> Box<AntStudent> {
    let mut student = Box::new(AntStudent::ZERO);
    init::uniform(&mut student.w1, OBS_ANT, 1.0, rng);
    init::uniform(&mut student.w2, HIDDEN, 1.0, rng);
    init::uniform(&mut student.wg, CODE, 1.0, rng);
    init::uniform(&mut student.pi, HIDDEN, 0.01, rng);
    init::uniform(&mut student.v, HIDDEN, 1.0, rng);
    student
}

/// One skill sample: the student on the skill's one-hot code.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AntSkillInput {
    /// State (the ant's 125 values).
    pub obs: AntObs,
    /// The skill (its code is [`crate::algo::snn4hrl::skill_code`]).
    pub skill: u8,
    /// Bins taken.
    pub action: Bins,
}

impl PpoModel for AntStudent {
    type Input = AntSkillInput;

    fn zeroed(&self) -> Box<Self> {
        Box::new(AntStudent::ZERO)
    }

    #[inline(always)]
    fn sample_grad(
        &self,
        input: &AntSkillInput,
        target: &Target,
        coefs: &LossCoefs,
        scale: f32,
        grad: &mut Self,
        stats: &mut LossStats,
    ) -> Result<(), hgr_core::Error> {
        let obs = Obs::Dense(&input.obs);
        let code = crate::algo::snn4hrl::skill_code(usize::from(input.skill));
        let mut acts = StudentActs::ZERO;
        self.forward(obs, &code, &mut acts)?;
        let mut d_logits = [0.0f32; LOGITS];
        let d_value = loss::categorical(
            &acts.logits,
            action_layout(),
            &input.action,
            acts.value,
            target,
            coefs,
            scale,
            &mut d_logits,
            stats,
        );
        // The code is a constant: its gradient is dropped.
        let _ = grad::student_backward(self, obs, &code, &acts, &d_logits, d_value, grad);
        Ok(())
    }
}
