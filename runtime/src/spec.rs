//! What a blob's header says about its agent: environment, sizes, encoder form, T_Tea and
//! action discretization, validated.
use hgr_core::policy::EncoderForm;

use crate::Error;
use crate::format::{LAYER_COUNT, LAYERS_V1, LayerId, MAX_BIN_VALUES};

/// MazeBase feature channels per cell (`agent, block, corner, door, goal, key, picked_key`).
pub const MAZE_CHANNELS: usize = 7;
/// MazeBase actions (`up, down, left, right, pick, stop`).
pub const MAZE_ACTIONS: usize = 6;
/// Smallest and largest MazeBase grid side.
pub const MAZE_SIDES: core::ops::RangeInclusive<u8> = 5..=12;

/// The environment an agent was trained for.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Env {
    /// MazeBase Key-Door on a `width × height` grid; `task` is the task the agent was
    /// trained on, if it was trained on one (1, 2 or 3).
    MazeBase {
        /// Grid width (5 to 12).
        width: u8,
        /// Grid height (5 to 12).
        height: u8,
        /// Trained task, if any.
        task: Option<u8>,
    },
    /// AntGather (or any continuous-control host simulator with a dense observation): the
    /// student and φ see the first `student_obs` values of the teacher's `teacher_obs`.
    AntGather {
        /// Values the student and φ see (125 for AntGather).
        student_obs: u32,
        /// Values the teacher sees (145 for AntGather).
        teacher_obs: u32,
    },
}

impl Env {
    /// The environment's name as the CLI prints it.
    #[must_use]
    pub const fn name(self) -> &'static str {
        match self {
            Env::MazeBase { .. } => "MazeBase",
            Env::AntGather { .. } => "AntGather",
        }
    }
}

/// The validated description of an agent: everything the header records except the layer
/// shapes, which follow from it ([`Spec::layer_shapes`]).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Spec {
    env: Env,
    encoder: EncoderForm,
    hidden: usize,
    k: usize,
    t_teacher: u32,
    heads: usize,
    bins: usize,
    bin_values: [f32; MAX_BIN_VALUES],
    n_bin_values: usize,
    relative_codes: bool,
    xy_goals: bool,
}

impl Spec {
    /// The spec of an agent nothing has been loaded into: every size zero, so it fails
    /// [`Spec::validate`] and every rollout reports [`Error::NotLoaded`]. Each field is
    /// its type's first variant or zero, so that `Agent::ZERO` is all zero bytes and a
    /// `static` agent needs no initial image: it goes to `.bss` (zeroed memory) rather than
    /// `.data` (a 435 KiB copy in a device's flash, or in the web page's wasm file).
    pub(crate) const EMPTY: Spec = Spec {
        env: Env::MazeBase {
            width: 0,
            height: 0,
            task: None,
        },
        encoder: EncoderForm::Difference,
        hidden: 0,
        k: 0,
        t_teacher: 0,
        heads: 0,
        bins: 0,
        bin_values: [0.0; MAX_BIN_VALUES],
        n_bin_values: 0,
        relative_codes: false,
        xy_goals: false,
    };

    /// A spec from its parts, validated. `bin_values` is empty for discrete environments and
    /// has `bins` entries (the value of each bin) for continuous ones.
    #[allow(clippy::too_many_arguments)]
    pub fn new(
        env: Env,
        encoder: EncoderForm,
        hidden: usize,
        k: usize,
        t_teacher: u32,
        heads: usize,
        bins: usize,
        bin_values: &[f32],
    ) -> Result<Spec, Error> {
        if bin_values.len() > MAX_BIN_VALUES {
            return Err(Error::CapacityExceeded {
                what: "bin values",
                needed: bin_values.len(),
                capacity: MAX_BIN_VALUES,
            });
        }
        let mut values = [0.0; MAX_BIN_VALUES];
        values[..bin_values.len()].copy_from_slice(bin_values);
        let spec = Spec {
            env,
            encoder,
            hidden,
            k,
            t_teacher,
            heads,
            bins,
            bin_values: values,
            n_bin_values: bin_values.len(),
            relative_codes: false,
            xy_goals: false,
        };
        spec.validate()?;
        Ok(spec)
    }

    /// The paper's MazeBase agent: target-only encoder, hidden 64, K 8, T_Tea 5, one head
    /// of 6 actions.
    pub fn maze_base(width: u8, height: u8, task: Option<u8>) -> Result<Spec, Error> {
        Spec::new(
            Env::MazeBase {
                width,
                height,
                task,
            },
            EncoderForm::TargetOnly,
            64,
            8,
            5,
            1,
            MAZE_ACTIONS,
            &[],
        )
    }

    /// The paper's AntGather agent: difference encoder, student 125 / teacher 145 inputs,
    /// hidden 64, K 8, T_Tea 50, 8 heads of 5 torque bins `{−150, −75, 0, 75, 150}`.
    pub fn ant_gather() -> Result<Spec, Error> {
        Spec::new(
            Env::AntGather {
                student_obs: 125,
                teacher_obs: 145,
            },
            EncoderForm::Difference,
            64,
            8,
            50,
            8,
            5,
            &[-150.0, -75.0, 0.0, 75.0, 150.0],
        )
    }

    /// Checks every field: sizes positive, MazeBase sides 5 to 12 and task 1 to 3, MazeBase
    /// with one head of 6 actions and no bin values, continuous environments with one value
    /// per bin, all finite, and no size whose weight count overflows.
    pub fn validate(&self) -> Result<(), Error> {
        let bad = |what| Err(Error::InvalidHeader { what });
        match self.env {
            Env::MazeBase {
                width,
                height,
                task,
            } => {
                if !MAZE_SIDES.contains(&width) || !MAZE_SIDES.contains(&height) {
                    return bad("MazeBase sides must be 5 to 12");
                }
                if task.is_some_and(|t| !(1..=3).contains(&t)) {
                    return bad("MazeBase task must be 1, 2 or 3");
                }
                if self.heads != 1 || self.bins != MAZE_ACTIONS {
                    return bad("MazeBase agents have one head of 6 actions");
                }
                if self.n_bin_values != 0 {
                    return bad("MazeBase actions are discrete and carry no bin values");
                }
            }
            Env::AntGather {
                student_obs,
                teacher_obs,
            } => {
                if student_obs == 0 || student_obs > teacher_obs {
                    return bad("student observation must be 1 to the teacher's size");
                }
                if self.n_bin_values != self.bins {
                    return bad("a continuous environment needs one value per action bin");
                }
            }
        }
        if self.hidden == 0 || self.k == 0 {
            return bad("hidden size and K must be positive");
        }
        if self.xy_goals {
            let ant = matches!(self.env, Env::AntGather { student_obs, .. }
                if student_obs as usize == hgr_core::subgoal::ANT_OBS);
            if !ant {
                return bad("x-y subgoals need AntGather's 125-value student observation");
            }
            if self.relative_codes {
                return bad("x-y subgoals are absolute codes, not relative ones");
            }
            if self.k < 2 {
                return bad("x-y subgoals need K of at least 2");
            }
        }
        if self.t_teacher == 0 {
            return bad("T_Tea must be positive");
        }
        if self.heads == 0 || self.bins == 0 || self.bins > 256 {
            return bad("need at least one head and 1 to 256 bins per head");
        }
        for (index, v) in self.bin_values().iter().enumerate() {
            if !v.is_finite() {
                return Err(Error::NonFiniteWeight { layer: None, index });
            }
        }
        // Every layer's byte count must fit a `u32` (the wire's sizes) and a `usize`.
        for (_, rows, cols) in self.try_layer_shapes()? {
            let fits = (rows as u64)
                .checked_mul(cols as u64)
                .and_then(|n| n.checked_mul(4))
                .is_some_and(|n| n <= u64::from(u32::MAX) && usize::try_from(n).is_ok());
            if !fits {
                return bad("a layer is too large");
            }
        }
        Ok(())
    }

    /// The environment.
    #[must_use]
    pub const fn env(&self) -> Env {
        self.env
    }

    /// This spec with the teacher's codes absolute (`false`, the paper's: the student's
    /// target is the code `z` itself) or relative (`true`: the target is `φ(s) + z`, with
    /// `s` the state at the teacher's decision).
    #[must_use]
    pub const fn with_relative_codes(mut self, relative: bool) -> Spec {
        self.relative_codes = relative;
        self
    }

    /// Whether the teacher's codes are offsets from φ at its decision
    /// ([`Spec::with_relative_codes`]).
    #[must_use]
    pub const fn relative_codes(&self) -> bool {
        self.relative_codes
    }

    /// This spec with the teacher's codes read as x-y subgoals (`true`; AntGather's
    /// 125-value student observation only, absolute codes only): at each decision the
    /// target is `φ` of the observation with the torso moved by the code's first two values
    /// ([`hgr_core::subgoal::xy_subgoal`]). Validated again: an impossible pair is an error.
    pub fn with_xy_goals(mut self, xy: bool) -> Result<Spec, Error> {
        self.xy_goals = xy;
        self.validate()?;
        Ok(self)
    }

    /// Whether the teacher's codes are x-y subgoals ([`Spec::with_xy_goals`]).
    #[must_use]
    pub const fn xy_goals(&self) -> bool {
        self.xy_goals
    }

    /// The target-encoder form.
    #[must_use]
    pub const fn encoder(&self) -> EncoderForm {
        self.encoder
    }

    /// Hidden layer width (all hidden layers of φ, student and teacher).
    #[must_use]
    pub const fn hidden(&self) -> usize {
        self.hidden
    }

    /// Goal-code size K.
    #[must_use]
    pub const fn k(&self) -> usize {
        self.k
    }

    /// T_Tea: the teacher proposes a code every this many steps.
    #[must_use]
    pub const fn t_teacher(&self) -> u32 {
        self.t_teacher
    }

    /// Categorical action heads D.
    #[must_use]
    pub const fn heads(&self) -> usize {
        self.heads
    }

    /// Bins per head.
    #[must_use]
    pub const fn bins(&self) -> usize {
        self.bins
    }

    /// Total logits, `heads · bins`.
    #[must_use]
    pub const fn logits(&self) -> usize {
        self.heads.saturating_mul(self.bins)
    }

    /// The continuous value of each bin (empty for discrete environments).
    #[must_use]
    pub fn bin_values(&self) -> &[f32] {
        self.bin_values.get(..self.n_bin_values).unwrap_or(&[])
    }

    /// Observation values the student and φ see.
    #[must_use]
    pub const fn student_obs(&self) -> usize {
        match self.env {
            Env::MazeBase { width, height, .. } => width as usize * height as usize * MAZE_CHANNELS,
            Env::AntGather { student_obs, .. } => student_obs as usize,
        }
    }

    /// Observation values the teacher sees.
    #[must_use]
    pub const fn teacher_obs(&self) -> usize {
        match self.env {
            Env::MazeBase { .. } => self.student_obs(),
            Env::AntGather { teacher_obs, .. } => teacher_obs as usize,
        }
    }

    /// `(layer, rows, columns)` of every v1 layer, in wire order, or an error if a size does
    /// not fit the wire's `u32`.
    pub(crate) fn try_layer_shapes(&self) -> Result<[(LayerId, u32, u32); LAYER_COUNT], Error> {
        let size = |n: usize| {
            u32::try_from(n).map_err(|_| Error::InvalidHeader {
                what: "a size does not fit 32 bits",
            })
        };
        let (s, t, h, k, a) = (
            size(self.student_obs())?,
            size(self.teacher_obs())?,
            size(self.hidden)?,
            size(self.k)?,
            size(self.logits())?,
        );
        let shape = |id| match id {
            LayerId::PhiL1 | LayerId::StudentW1 => (h, s),
            LayerId::PhiL2 | LayerId::TeacherMean => (k, h),
            LayerId::StudentW2 | LayerId::TeacherL2 => (h, h),
            LayerId::StudentWg => (h, k),
            LayerId::StudentPi => (a, h),
            LayerId::StudentV | LayerId::TeacherV => (1, h),
            LayerId::TeacherL1 => (h, t),
            LayerId::TeacherLogStd => (k, 1),
        };
        Ok(LAYERS_V1.map(|id| {
            let (rows, cols) = shape(id);
            (id, rows, cols)
        }))
    }

    /// `(layer, rows, columns)` of every v1 layer, in wire order.
    #[must_use]
    pub fn layer_shapes(&self) -> [(LayerId, u32, u32); LAYER_COUNT] {
        // A validated spec's sizes fit (checked in `validate`); the empty spec's are zero.
        self.try_layer_shapes()
            .unwrap_or([(LayerId::PhiL1, 0, 0); LAYER_COUNT])
    }

    /// Checks the sizes against an agent type's compiled capacities.
    pub(crate) fn check_capacity(
        &self,
        student_obs: usize,
        teacher_obs: usize,
        hidden: usize,
        k: usize,
        logits: usize,
    ) -> Result<(), Error> {
        let check = |what, needed: usize, capacity: usize| {
            if needed > capacity {
                Err(Error::CapacityExceeded {
                    what,
                    needed,
                    capacity,
                })
            } else {
                Ok(())
            }
        };
        check("student observation", self.student_obs(), student_obs)?;
        check("teacher observation", self.teacher_obs(), teacher_obs)?;
        check("hidden", self.hidden, hidden)?;
        check("K", self.k, k)?;
        check("logits", self.logits(), logits)
    }
}
