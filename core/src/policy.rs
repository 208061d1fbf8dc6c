//! The networks of the paper (Section III-D), all bias-free MLPs over [`Linear`] layers.
//!
//! - [`Phi`]: the state embedding φ, `Linear(obs, H) – tanh – Linear(H, K)`.
//! - [`EncoderForm`]: the target encoder E in its two forms (eq. 7 and eq. 8).
//! - [`Student`]: `h1 = tanh(W1 s)`, `h2 = tanh(W2 h1 + Wg g)` (eq. 13), then the heads.
//! - [`Monitor`]: two tanh layers over the state and the fraction of its T_M steps used.
//! - [`Teacher`]: a ReLU MLP giving the mean of a Gaussian over the code, with a learned
//!   state-independent log-std, mapped to the code range by [`code_from_action`].
//!
//! Every forward pass writes its intermediate activations into a caller-owned `*Acts`
//! value: inference reads the outputs, the trainer's backward pass reads the rest, so the
//! trained network and the deployed one are the same code.
use crate::Error;
use crate::nn::{Linear, check_dense, kernels};
use crate::rng::Pcg32;

/// An observation as the first layer of a network takes it.
#[derive(Debug, Clone, Copy)]
pub enum Obs<'a> {
    /// All input values.
    Dense(&'a [f32]),
    /// A binary input given by its active indices, ascending (MazeBase).
    Sparse(&'a [u16]),
}

/// First layer `out = W1 x` for either observation form.
#[cfg_attr(feature = "std", inline(always))]
fn first_layer<const IN: usize, const OUT: usize>(
    layer: &Linear<IN, OUT>,
    obs: Obs<'_>,
    out: &mut [f32; OUT],
) -> Result<(), Error> {
    match obs {
        Obs::Dense(x) => {
            check_dense(x, IN, "observation")?;
            kernels::dense(layer.as_slice(), x, out);
            Ok(())
        }
        Obs::Sparse(active) => kernels::sparse(layer.as_slice(), active, out),
    }
}

/// Which form of the target encoder E a model uses; recorded in every weight blob.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum EncoderForm {
    /// `E(s*, s) = φ(s*) − φ(s)` (eq. 7; AntGather).
    Difference,
    /// `E(s*, s) = φ(s*)` (eq. 8; MazeBase).
    TargetOnly,
}

/// Activations of one φ pass.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PhiActs<const H: usize, const K: usize> {
    /// `tanh(W1 s)`.
    pub hidden: [f32; H],
    /// `W2 hidden` (linear, so the code is not bounded).
    pub code: [f32; K],
}

impl<const H: usize, const K: usize> PhiActs<H, K> {
    /// All zeros.
    pub const ZERO: Self = PhiActs {
        hidden: [0.0; H],
        code: [0.0; K],
    };
}

/// The state embedding φ: `Linear(OBS, H) – tanh – Linear(H, K)`.
#[derive(Debug, Clone, PartialEq)]
pub struct Phi<const OBS: usize, const H: usize, const K: usize> {
    /// First layer.
    pub l1: Linear<OBS, H>,
    /// Second, linear layer.
    pub l2: Linear<H, K>,
}

impl<const OBS: usize, const H: usize, const K: usize> Phi<OBS, H, K> {
    /// All weights zero.
    pub const ZERO: Self = Phi {
        l1: Linear::ZERO,
        l2: Linear::ZERO,
    };

    /// φ(s) with its activations.
    #[cfg_attr(feature = "std", inline(always))]
    pub fn forward(&self, obs: Obs<'_>, acts: &mut PhiActs<H, K>) -> Result<(), Error> {
        first_layer(&self.l1, obs, &mut acts.hidden)?;
        kernels::tanh_in_place(&mut acts.hidden);
        kernels::dense(self.l2.as_slice(), &acts.hidden, &mut acts.code);
        Ok(())
    }

    /// φ(s).
    #[cfg_attr(feature = "std", inline(always))]
    pub fn embed(&self, obs: Obs<'_>) -> Result<[f32; K], Error> {
        let mut acts = PhiActs::ZERO;
        self.forward(obs, &mut acts)?;
        Ok(acts.code)
    }

    /// The target code `g = E(s*, s)` in the given form (`current` is unused for
    /// [`EncoderForm::TargetOnly`]).
    #[cfg_attr(feature = "std", inline(always))]
    pub fn encode(
        &self,
        form: EncoderForm,
        target: Obs<'_>,
        current: Obs<'_>,
    ) -> Result<[f32; K], Error> {
        let mut g = self.embed(target)?;
        if form == EncoderForm::Difference {
            let now = self.embed(current)?;
            for (gi, ni) in g.iter_mut().zip(now) {
                *gi -= ni;
            }
        }
        Ok(g)
    }
}

/// Activations of one student pass.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StudentActs<const H: usize, const A: usize> {
    /// `h1 = tanh(W1 s)`.
    pub h1: [f32; H],
    /// `h2 = tanh(W2 h1 + Wg g)`.
    pub h2: [f32; H],
    /// Action logits, head-major.
    pub logits: [f32; A],
    /// State value.
    pub value: f32,
}

impl<const H: usize, const A: usize> StudentActs<H, A> {
    /// All zeros.
    pub const ZERO: Self = StudentActs {
        h1: [0.0; H],
        h2: [0.0; H],
        logits: [0.0; A],
        value: 0.0,
    };
}

/// The student π_S(s | g) of eq. 13, with `A` logits and a value head.
#[derive(Debug, Clone, PartialEq)]
pub struct Student<const OBS: usize, const H: usize, const K: usize, const A: usize> {
    /// `W1`: observation to first hidden layer.
    pub w1: Linear<OBS, H>,
    /// `W2`: first to second hidden layer.
    pub w2: Linear<H, H>,
    /// `Wg`: code into the second hidden layer.
    pub wg: Linear<K, H>,
    /// Policy logits.
    pub pi: Linear<H, A>,
    /// Value head.
    pub v: Linear<H, 1>,
}

impl<const OBS: usize, const H: usize, const K: usize, const A: usize> Student<OBS, H, K, A> {
    /// All weights zero.
    pub const ZERO: Self = Student {
        w1: Linear::ZERO,
        w2: Linear::ZERO,
        wg: Linear::ZERO,
        pi: Linear::ZERO,
        v: Linear::ZERO,
    };

    /// One forward pass for state `obs` and code `g`.
    #[cfg_attr(feature = "std", inline(always))]
    pub fn forward(
        &self,
        obs: Obs<'_>,
        g: &[f32; K],
        acts: &mut StudentActs<H, A>,
    ) -> Result<(), Error> {
        check_dense(g, K, "code")?;
        first_layer(&self.w1, obs, &mut acts.h1)?;
        kernels::tanh_in_place(&mut acts.h1);
        kernels::dense(self.w2.as_slice(), &acts.h1, &mut acts.h2);
        kernels::dense_add(self.wg.as_slice(), g, &mut acts.h2);
        kernels::tanh_in_place(&mut acts.h2);
        kernels::dense(self.pi.as_slice(), &acts.h2, &mut acts.logits);
        let mut value = [0.0];
        kernels::dense(self.v.as_slice(), &acts.h2, &mut value);
        acts.value = value[0];
        Ok(())
    }
}

/// Activations of one monitor pass.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MonitorActs<const H: usize, const A: usize> {
    /// `tanh(W1 [s, τ])`, τ the fraction of T_M used.
    pub h1: [f32; H],
    /// `tanh(W2 h1)`.
    pub h2: [f32; H],
    /// Action logits (the environment's actions plus STOP).
    pub logits: [f32; A],
    /// State value.
    pub value: f32,
}

impl<const H: usize, const A: usize> MonitorActs<H, A> {
    /// All zeros.
    pub const ZERO: Self = MonitorActs {
        h1: [0.0; H],
        h2: [0.0; H],
        logits: [0.0; A],
        value: 0.0,
    };
}

/// The monitor π_M: two tanh layers over the state and the fraction of its T_M steps used.
///
/// `IN` is the observation size plus one: the last column of `l1` weighs the time fraction.
#[derive(Debug, Clone, PartialEq)]
pub struct Monitor<const IN: usize, const H: usize, const A: usize> {
    /// First layer over `[observation, time fraction]`.
    pub l1: Linear<IN, H>,
    /// Second hidden layer.
    pub l2: Linear<H, H>,
    /// Policy logits.
    pub pi: Linear<H, A>,
    /// Value head.
    pub v: Linear<H, 1>,
}

impl<const IN: usize, const H: usize, const A: usize> Monitor<IN, H, A> {
    /// All weights zero.
    pub const ZERO: Self = Monitor {
        l1: Linear::ZERO,
        l2: Linear::ZERO,
        pi: Linear::ZERO,
        v: Linear::ZERO,
    };

    /// One forward pass for state `obs` after using the fraction `time` of its steps.
    #[cfg_attr(feature = "std", inline(always))]
    pub fn forward(
        &self,
        obs: Obs<'_>,
        time: f32,
        acts: &mut MonitorActs<H, A>,
    ) -> Result<(), Error> {
        let n_obs = IN.saturating_sub(1);
        if !time.is_finite() {
            return Err(Error::NonFinite {
                what: "time fraction",
            });
        }
        let w = self.l1.as_slice();
        // The observation columns come first, the time column last: the same order as a
        // dense product over `[s, τ]`.
        let (obs_columns, time_column) = w.split_at(n_obs * H);
        match obs {
            Obs::Dense(x) => {
                check_dense(x, n_obs, "observation")?;
                kernels::dense(obs_columns, x, &mut acts.h1);
            }
            Obs::Sparse(active) => kernels::sparse(obs_columns, active, &mut acts.h1)?,
        }
        kernels::dense_add(time_column, &[time], &mut acts.h1);
        kernels::tanh_in_place(&mut acts.h1);
        kernels::dense(self.l2.as_slice(), &acts.h1, &mut acts.h2);
        kernels::tanh_in_place(&mut acts.h2);
        kernels::dense(self.pi.as_slice(), &acts.h2, &mut acts.logits);
        let mut value = [0.0];
        kernels::dense(self.v.as_slice(), &acts.h2, &mut value);
        acts.value = value[0];
        Ok(())
    }
}

/// Activations of one teacher pass.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TeacherActs<const H: usize, const K: usize> {
    /// `relu(W1 s)`.
    pub h1: [f32; H],
    /// `relu(W2 h1)`.
    pub h2: [f32; H],
    /// Mean of the Gaussian over the raw action.
    pub mean: [f32; K],
    /// State value.
    pub value: f32,
}

impl<const H: usize, const K: usize> TeacherActs<H, K> {
    /// All zeros.
    pub const ZERO: Self = TeacherActs {
        h1: [0.0; H],
        h2: [0.0; H],
        mean: [0.0; K],
        value: 0.0,
    };
}

/// HSP's mapping of a raw teacher action to the code range: `clip(0.3·a, −1, 1)·5`.
#[must_use]
pub fn code_from_action<const K: usize>(action: &[f32; K]) -> [f32; K] {
    let mut code = [0.0; K];
    for (c, &a) in code.iter_mut().zip(action) {
        *c = (0.3 * a).clamp(-1.0, 1.0) * 5.0;
    }
    code
}

/// The teacher π_T: a ReLU MLP (two hidden layers) giving a Gaussian over the code.
#[derive(Debug, Clone, PartialEq)]
pub struct Teacher<const OBS: usize, const H: usize, const K: usize> {
    /// First hidden layer.
    pub l1: Linear<OBS, H>,
    /// Second hidden layer.
    pub l2: Linear<H, H>,
    /// Gaussian mean.
    pub mean: Linear<H, K>,
    /// Value head.
    pub v: Linear<H, 1>,
    /// Learned, state-independent log standard deviation (initialised to 0).
    pub log_std: [f32; K],
}

impl<const OBS: usize, const H: usize, const K: usize> Teacher<OBS, H, K> {
    /// All weights zero.
    pub const ZERO: Self = Teacher {
        l1: Linear::ZERO,
        l2: Linear::ZERO,
        mean: Linear::ZERO,
        v: Linear::ZERO,
        log_std: [0.0; K],
    };

    /// One forward pass.
    #[cfg_attr(feature = "std", inline(always))]
    pub fn forward(&self, obs: Obs<'_>, acts: &mut TeacherActs<H, K>) -> Result<(), Error> {
        first_layer(&self.l1, obs, &mut acts.h1)?;
        kernels::relu_in_place(&mut acts.h1);
        kernels::dense(self.l2.as_slice(), &acts.h1, &mut acts.h2);
        kernels::relu_in_place(&mut acts.h2);
        kernels::dense(self.mean.as_slice(), &acts.h2, &mut acts.mean);
        let mut value = [0.0];
        kernels::dense(self.v.as_slice(), &acts.h2, &mut value);
        acts.value = value[0];
        Ok(())
    }

    /// The deployed code: the Gaussian's mean mapped to the code range.
    pub fn greedy_code(&self, obs: Obs<'_>) -> Result<[f32; K], Error> {
        let mut acts = TeacherActs::ZERO;
        self.forward(obs, &mut acts)?;
        check_dense(&acts.mean, K, "teacher mean")?;
        Ok(code_from_action(&acts.mean))
    }

    /// A sampled raw action `mean + exp(log_std)·N(0, 1)` (one normal draw per component,
    /// in order) from the activations of a forward pass.
    pub fn sample_action(&self, acts: &TeacherActs<H, K>, rng: &mut Pcg32) -> [f32; K] {
        let mut a = [0.0; K];
        for ((ai, &m), &ls) in a.iter_mut().zip(&acts.mean).zip(&self.log_std) {
            *ai = m + libm::expf(ls) * rng.normal();
        }
        a
    }
}
