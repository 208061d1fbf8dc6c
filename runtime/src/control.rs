//! Observation → action: the hierarchical agent as a host simulator drives it.
//!
//! Deployment semantics of the target encoder (FORMAT.md, "Deployment"): the teacher
//! proposes a code `z` (its Gaussian mean through HSP's mapping) on the first step and
//! every T_Tea steps after; the student acts greedily on `g`, where `g = z` for
//! [`EncoderForm::TargetOnly`] and `g_t = z − φ(s_t)`, recomputed every step, for
//! [`EncoderForm::Difference`] (`z` plays the role of `φ(s*)`). With relative codes
//! ([`crate::Spec::relative_codes`]) the teacher's code is an offset: `z = φ(s_d) + code`
//! at each decision step `d`. With x-y subgoals ([`crate::Spec::xy_goals`], AntGather) the
//! code moves the torso instead: `z = φ(xy_subgoal(s_d, code))`
//! ([`hgr_core::subgoal::xy_subgoal`]).
use hgr_core::heads::HeadLayout;
use hgr_core::policy::{EncoderForm, Obs, StudentActs};

use crate::Error;
use crate::agent::Agent;
use crate::spec::Spec;

/// What one [`Controller::act`] call did.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Decision {
    /// The step this decision was for (0 for the first after a reset).
    pub step: u32,
    /// Whether the teacher proposed a new code on this step.
    pub teacher_acted: bool,
}

/// Runs a loaded agent one observation at a time.
#[derive(Debug, Clone)]
pub struct Controller<'a, const OBS: usize, const H: usize, const K: usize, const A: usize> {
    agent: &'a Agent<OBS, H, K, A>,
    control: Control<K, A>,
}

/// A controller's state without its agent: the step, the teacher's code, the student's
/// goal and last logits. A caller that owns the agent mutably (the web page, which loads
/// another blob into the same storage) keeps this and lends the agent to each step;
/// [`Controller`] is this plus the borrow.
#[derive(Debug, Clone)]
pub struct Control<const K: usize, const A: usize> {
    spec: Spec,
    step: u32,
    z: [f32; K],
    g: [f32; K],
    logits: [f32; A],
}

impl<'a, const OBS: usize, const H: usize, const K: usize, const A: usize>
    Controller<'a, OBS, H, K, A>
{
    /// A controller at step 0, or [`Error::NotLoaded`].
    pub fn new(agent: &'a Agent<OBS, H, K, A>) -> Result<Self, Error> {
        Ok(Controller {
            control: Control::new(agent.spec()?),
            agent,
        })
    }

    /// Back to step 0: the next [`Controller::act`] asks the teacher for a code.
    pub fn reset(&mut self) {
        self.control.reset();
    }

    /// The agent's spec.
    #[must_use]
    pub const fn spec(&self) -> &Spec {
        &self.control.spec
    }

    /// The teacher's current code `z` (K values).
    #[must_use]
    pub fn code(&self) -> &[f32] {
        self.control.code()
    }

    /// The code `g` the student acted on last (K values).
    #[must_use]
    pub fn goal(&self) -> &[f32] {
        self.control.goal()
    }

    /// The student's logits of the last step (`heads · bins` values).
    #[must_use]
    pub fn logits(&self) -> &[f32] {
        self.control.logits()
    }

    /// One step: the teacher's observation (`teacher_obs` values dense, or the ascending
    /// active indices of a binary one) in, one greedy action per head into `actions[..heads]`.
    ///
    /// The student and φ see the first `student_obs` values of the observation.
    #[cfg_attr(feature = "std", inline(always))]
    pub fn act(&mut self, obs: Obs<'_>, actions: &mut [u8]) -> Result<Decision, Error> {
        self.control.act_unchecked(self.agent, obs, None, actions)
    }

    /// [`Controller::act`] with an action mask from the environment: the student's action
    /// is its largest logit among the actions `allowed` marks (`hgr_core::heads::greedy_among`;
    /// with none marked, the largest of all). For an agent of one head; `allowed` has one
    /// entry per action.
    #[cfg_attr(feature = "std", inline(always))]
    pub fn act_masked(
        &mut self,
        obs: Obs<'_>,
        allowed: &[bool],
        actions: &mut [u8],
    ) -> Result<Decision, Error> {
        self.control
            .act_masked_unchecked(self.agent, obs, allowed, actions)
    }

    /// [`Controller::act`] for a continuous environment: also writes each head's bin value
    /// (AntGather: the motor torque in `{−150, −75, 0, 75, 150}`) into `values[..heads]`.
    pub fn act_continuous(
        &mut self,
        obs: &[f32],
        actions: &mut [u8],
        values: &mut [f32],
    ) -> Result<Decision, Error> {
        let heads = self.spec().heads();
        if self.spec().bin_values().is_empty() {
            return Err(Error::WrongEnvironment {
                expected: "continuous-action",
            });
        }
        if values.len() < heads {
            return Err(Error::OutputTooShort {
                what: "continuous values",
                needed: heads,
                available: values.len(),
            });
        }
        let decision = self.act(Obs::Dense(obs), actions)?;
        let bin_values = self.spec().bin_values();
        for (v, &a) in values.iter_mut().zip(actions.iter().take(heads)) {
            // Greedy choice is below `bins`, which `validate` made equal to the values.
            *v = bin_values.get(usize::from(a)).copied().unwrap_or(0.0);
        }
        Ok(decision)
    }
}

impl<const K: usize, const A: usize> Control<K, A> {
    /// The state of a controller of an agent with `spec`, at step 0.
    #[must_use]
    pub const fn new(spec: &Spec) -> Self {
        Control {
            spec: *spec,
            step: 0,
            z: [0.0; K],
            g: [0.0; K],
            logits: [0.0; A],
        }
    }

    /// Back to step 0: the next step asks the teacher for a code.
    pub fn reset(&mut self) {
        self.step = 0;
        self.z = [0.0; K];
        self.g = [0.0; K];
        self.logits = [0.0; A];
    }

    /// The spec of the agent this state is for.
    #[must_use]
    pub const fn spec(&self) -> &Spec {
        &self.spec
    }

    /// The teacher's current code `z` (K values).
    #[must_use]
    pub fn code(&self) -> &[f32] {
        self.z.get(..self.spec.k()).unwrap_or(&[])
    }

    /// The code `g` the student acted on last (K values).
    #[must_use]
    pub fn goal(&self) -> &[f32] {
        self.g.get(..self.spec.k()).unwrap_or(&[])
    }

    /// The student's logits of the last step (`heads · bins` values; zeros before the
    /// first).
    #[must_use]
    pub fn logits(&self) -> &[f32] {
        self.logits.get(..self.spec.logits()).unwrap_or(&[])
    }

    /// [`Controller::act`] with `agent` lent for the step. An agent whose spec is not the
    /// one this state was made for (another blob was loaded since) is
    /// [`Error::AgentChanged`].
    pub fn act<const OBS: usize, const H: usize>(
        &mut self,
        agent: &Agent<OBS, H, K, A>,
        obs: Obs<'_>,
        actions: &mut [u8],
    ) -> Result<Decision, Error> {
        self.check(agent)?;
        self.act_unchecked(agent, obs, None, actions)
    }

    /// [`Controller::act_masked`] with `agent` lent for the step (see [`Control::act`]).
    pub fn act_masked<const OBS: usize, const H: usize>(
        &mut self,
        agent: &Agent<OBS, H, K, A>,
        obs: Obs<'_>,
        allowed: &[bool],
        actions: &mut [u8],
    ) -> Result<Decision, Error> {
        self.check(agent)?;
        self.act_masked_unchecked(agent, obs, allowed, actions)
    }

    fn check<const OBS: usize, const H: usize>(
        &self,
        agent: &Agent<OBS, H, K, A>,
    ) -> Result<(), Error> {
        if agent.spec()? == &self.spec {
            Ok(())
        } else {
            Err(Error::AgentChanged)
        }
    }

    #[cfg_attr(feature = "std", inline(always))]
    fn act_masked_unchecked<const OBS: usize, const H: usize>(
        &mut self,
        agent: &Agent<OBS, H, K, A>,
        obs: Obs<'_>,
        allowed: &[bool],
        actions: &mut [u8],
    ) -> Result<Decision, Error> {
        if self.spec.heads() != 1 || allowed.len() != self.spec.bins() {
            return Err(Error::ActionMask {
                heads: self.spec.heads(),
                bins: self.spec.bins(),
                found: allowed.len(),
            });
        }
        self.act_unchecked(agent, obs, Some(allowed), actions)
    }

    /// One step of `agent`, whose spec is this state's (the caller checked it, or holds
    /// the borrow the state was made from).
    #[cfg_attr(feature = "std", inline(always))]
    fn act_unchecked<const OBS: usize, const H: usize>(
        &mut self,
        agent: &Agent<OBS, H, K, A>,
        obs: Obs<'_>,
        allowed: Option<&[bool]>,
        actions: &mut [u8],
    ) -> Result<Decision, Error> {
        let heads = self.spec.heads();
        let Some(actions) = actions.get_mut(..heads) else {
            return Err(Error::OutputTooShort {
                what: "actions",
                needed: heads,
                available: actions.len(),
            });
        };
        let (n_teacher, n_student) = (self.spec.teacher_obs(), self.spec.student_obs());
        // Dense observations are padded with +0.0 to the capacity, which leaves every
        // product unchanged (see `agent`'s module docs).
        let mut padded = [0.0f32; OBS];
        let input = match obs {
            Obs::Dense(x) => {
                if x.len() != n_teacher {
                    return Err(Error::ObservationLength {
                        expected: n_teacher,
                        found: x.len(),
                    });
                }
                Input::Dense(x)
            }
            Obs::Sparse(active) => {
                let mut previous: Option<u16> = None;
                for &index in active {
                    if usize::from(index) >= n_teacher || previous.is_some_and(|p| p >= index) {
                        return Err(Error::ActiveIndices {
                            index,
                            observation: n_teacher,
                        });
                    }
                    previous = Some(index);
                }
                // Ascending, so the student's indices are a prefix.
                let split = active.partition_point(|&i| usize::from(i) < n_student);
                Input::Sparse {
                    all: active,
                    student: &active[..split],
                }
            }
        };

        let teacher_acted = self.step.is_multiple_of(self.spec.t_teacher());
        if teacher_acted {
            self.z = match input {
                Input::Dense(x) => {
                    copy_padded(&mut padded, x);
                    agent.teacher.greedy_code(Obs::Dense(&padded))?
                }
                Input::Sparse { all, .. } => agent.teacher.greedy_code(Obs::Sparse(all))?,
            };
        }
        let student = match input {
            Input::Dense(x) => {
                copy_padded(&mut padded, x.get(..n_student).unwrap_or(x));
                Obs::Dense(&padded)
            }
            Input::Sparse { student, .. } => Obs::Sparse(student),
        };
        if teacher_acted && self.spec.xy_goals() {
            // The code's first two values move the torso; φ encodes the moved observation
            // (`Spec::validate` holds the student's observation at the ant's 125 values).
            let Input::Dense(x) = input else {
                return Err(Error::DenseOnly);
            };
            let mut target = [0.0f32; hgr_core::subgoal::ANT_OBS];
            hgr_core::subgoal::xy_subgoal(x.get(..n_student).unwrap_or(x), &self.z, &mut target)?;
            let mut moved = [0.0f32; OBS];
            copy_padded(&mut moved, &target);
            self.z = agent.phi.embed(Obs::Dense(&moved))?;
        }
        let relative = teacher_acted && self.spec.relative_codes();
        let difference = self.spec.encoder() == EncoderForm::Difference;
        let now = if relative || difference {
            Some(agent.phi.embed(student)?)
        } else {
            None
        };
        if let (true, Some(now)) = (relative, &now) {
            for (z, n) in self.z.iter_mut().zip(now) {
                *z += n;
            }
        }
        self.g = self.z;
        if let (true, Some(now)) = (difference, &now) {
            for (g, n) in self.g.iter_mut().zip(now) {
                *g -= n;
            }
        }
        let mut acts = StudentActs::<H, A>::ZERO;
        agent.student.forward(student, &self.g, &mut acts)?;
        self.logits = acts.logits;
        let logits = self.logits.get(..self.spec.logits()).unwrap_or(&[]);
        match allowed {
            None => HeadLayout::new(heads, self.spec.bins())?.greedy(logits, actions)?,
            // One head (`act_masked` checked it), so `actions` holds one entry.
            Some(allowed) => {
                let best = hgr_core::heads::greedy_among(logits, allowed)?;
                for a in actions.iter_mut() {
                    *a = best as u8;
                }
            }
        }
        let decision = Decision {
            step: self.step,
            teacher_acted,
        };
        self.step = self.step.wrapping_add(1);
        Ok(decision)
    }
}

/// Copies `x` into the front of `buf` and zeroes the rest.
fn copy_padded(buf: &mut [f32], x: &[f32]) {
    let n = x.len().min(buf.len());
    buf[..n].copy_from_slice(&x[..n]);
    buf[n..].fill(0.0);
}

/// A checked observation: the teacher's view and how the student's is cut from it.
#[derive(Clone, Copy)]
enum Input<'o> {
    /// `teacher_obs` values; the student takes the first `student_obs`.
    Dense(&'o [f32]),
    /// Active indices below `teacher_obs`, ascending; the student's are a prefix.
    Sparse { all: &'o [u16], student: &'o [u16] },
}
