//! The versioned wire types of the weight blob (format v1; `FORMAT.md` is the spec).
//!
//! These types exist only to be serialized (postcard writes them; the loader decodes them
//! by hand, canonical forms only): the core's networks never derive `Serialize`.
//! postcard is not self-describing, so the header records every size and every layer's
//! shape, and the loader checks them all before it touches the caller's storage.
use core::fmt;

use serde::{Deserialize, Serialize};

/// The four bytes every blob starts with.
pub const MAGIC: [u8; 4] = *b"HGRB";
/// The format version this runtime writes, and the newest it reads.
pub const VERSION: u32 = 1;
/// Most action bin values a blob may carry (AntGather uses 5).
pub const MAX_BIN_VALUES: usize = 32;
/// Layers in a v1 blob.
pub const LAYER_COUNT: usize = 12;
/// The largest header a v1 blob can have, preamble included: 308 bytes (magic, a 5-byte
/// version, the environment, seven 5-byte varints, 32 bin values and 12 layer shapes),
/// rounded up.
pub(crate) const MAX_HEADER: usize = 512;

/// The size cap for reading an agent blob from a file: 1 MiB.
///
/// The largest blob `hgr-run`'s agent type (`Agent<1008, 64, 8, 64>`: MazeBase up to 12×12,
/// hidden 64, K 8, 64 logits) can load is at most its [`crate::Agent::MAX_BLOB_LEN`],
/// 830 560 bytes; the paper's agents are 150 KB (AntGather) to 477 KB (9×9 MazeBase). 1 MiB
/// leaves a quarter of headroom, and a file larger than that cannot be a blob any agent of
/// these sizes loads.
pub const MAX_BLOB_BYTES: usize = 1 << 20;

/// One weight matrix of the deployed agent (φ, student, teacher; the monitor is never
/// deployed). The discriminants are the wire tags.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum LayerId {
    /// φ's first layer, `H × student_obs`.
    PhiL1,
    /// φ's second, linear layer, `K × H`.
    PhiL2,
    /// Student `W1`, `H × student_obs`.
    StudentW1,
    /// Student `W2`, `H × H`.
    StudentW2,
    /// Student `Wg` (code into the second layer), `H × K`.
    StudentWg,
    /// Student policy logits, `heads·bins × H`.
    StudentPi,
    /// Student value head, `1 × H`.
    StudentV,
    /// Teacher first layer, `H × teacher_obs`.
    TeacherL1,
    /// Teacher second layer, `H × H`.
    TeacherL2,
    /// Teacher Gaussian mean, `K × H`.
    TeacherMean,
    /// Teacher value head, `1 × H`.
    TeacherV,
    /// Teacher log standard deviation, `K × 1`.
    TeacherLogStd,
}

/// The v1 layer order: the header lists, and the payload stores, exactly these.
pub const LAYERS_V1: [LayerId; LAYER_COUNT] = [
    LayerId::PhiL1,
    LayerId::PhiL2,
    LayerId::StudentW1,
    LayerId::StudentW2,
    LayerId::StudentWg,
    LayerId::StudentPi,
    LayerId::StudentV,
    LayerId::TeacherL1,
    LayerId::TeacherL2,
    LayerId::TeacherMean,
    LayerId::TeacherV,
    LayerId::TeacherLogStd,
];

impl LayerId {
    /// The layer whose wire tag is `tag` (its position in [`LAYERS_V1`]).
    #[must_use]
    pub(crate) fn from_tag(tag: usize) -> Option<LayerId> {
        LAYERS_V1.get(tag).copied()
    }

    /// The layer's name as `FORMAT.md` writes it.
    #[must_use]
    pub const fn name(self) -> &'static str {
        match self {
            LayerId::PhiL1 => "phi.l1",
            LayerId::PhiL2 => "phi.l2",
            LayerId::StudentW1 => "student.w1",
            LayerId::StudentW2 => "student.w2",
            LayerId::StudentWg => "student.wg",
            LayerId::StudentPi => "student.pi",
            LayerId::StudentV => "student.v",
            LayerId::TeacherL1 => "teacher.l1",
            LayerId::TeacherL2 => "teacher.l2",
            LayerId::TeacherMean => "teacher.mean",
            LayerId::TeacherV => "teacher.v",
            LayerId::TeacherLogStd => "teacher.log_std",
        }
    }
}

impl fmt::Display for LayerId {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

/// The fixed start of every blob, whatever its version.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
pub(crate) struct Preamble {
    /// [`MAGIC`].
    pub(crate) magic: [u8; 4],
    /// The format version.
    pub(crate) version: u32,
}

/// The environment as v1 records it.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
pub(crate) enum EnvV1 {
    /// MazeBase Key-Door: observation `width·height·7` binary values.
    MazeBase {
        width: u8,
        height: u8,
        task: Option<u8>,
    },
    /// AntGather: the student and φ see the first `student_obs` values of the teacher's
    /// `teacher_obs`.
    AntGather { student_obs: u32, teacher_obs: u32 },
}

/// The target-encoder form as v1 records it.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
pub(crate) enum EncoderV1 {
    /// `g = z` (eq. 8).
    TargetOnly,
    /// `g_t = z − φ(s_t)` (eq. 7).
    Difference,
    /// [`EncoderV1::TargetOnly`] with relative codes: `z = φ(s_d) + code` at each decision.
    TargetOnlyRelative,
    /// [`EncoderV1::Difference`] with relative codes: `z = φ(s_d) + code` at each decision.
    DifferenceRelative,
    /// [`EncoderV1::TargetOnly`] with x-y subgoals: `z = φ(xy_subgoal(s_d, code))`.
    TargetOnlyXy,
    /// [`EncoderV1::Difference`] with x-y subgoals: `z = φ(xy_subgoal(s_d, code))`.
    DifferenceXy,
}

/// One layer's shape as the header records it.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
pub(crate) struct LayerShapeV1 {
    pub(crate) id: LayerId,
    pub(crate) rows: u32,
    pub(crate) cols: u32,
}

/// The v1 header, after the preamble.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub(crate) struct HeaderV1 {
    pub(crate) env: EnvV1,
    pub(crate) encoder: EncoderV1,
    pub(crate) hidden: u32,
    pub(crate) k: u32,
    pub(crate) t_teacher: u32,
    pub(crate) heads: u32,
    pub(crate) bins: u32,
    pub(crate) bin_values: heapless::Vec<f32, MAX_BIN_VALUES>,
    pub(crate) layers: heapless::Vec<LayerShapeV1, LAYER_COUNT>,
}
