//! The one error type of `hgr-runtime`.
//!
//! Every way a blob can be wrong, and every way a rollout can be misused, is one variant
//! here: bad input is never a panic in the runtime.
use core::fmt;

use crate::format::LayerId;

/// Everything that can go wrong in `hgr-runtime`.
#[non_exhaustive]
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Error {
    /// The blob ended before the named part was complete.
    Truncated {
        /// The part being read (`"preamble"`, `"header"`, `"layer"`, `"checksum"`).
        what: &'static str,
    },
    /// The blob does not start with the magic bytes `HGRB`.
    BadMagic {
        /// The first four bytes found.
        found: [u8; 4],
    },
    /// The blob's format version is not one this runtime reads.
    UnsupportedVersion {
        /// The version in the blob.
        found: u32,
        /// The newest version this runtime reads.
        supported: u32,
    },
    /// A part of the blob could not be decoded (an unknown enum tag, an over-long list, a
    /// varint out of range).
    Malformed {
        /// The part being read (`"preamble"`, `"header"`, `"layer"`).
        what: &'static str,
    },
    /// A varint written in more bytes than its value needs (a final `0x00` after a
    /// continuation byte): a blob has exactly one byte form, and this is not it.
    NonCanonicalVarint {
        /// The field, as `FORMAT.md` names it (`"version"`, `"hidden"`, `"rows"`, …).
        field: &'static str,
        /// The position in the layer list, for a layer's `id`, `rows`, `cols` and
        /// `weights.len`.
        layer: Option<usize>,
    },
    /// An `Option` byte other than `0` (none) or `1` (some).
    NonCanonicalOption {
        /// The field (`"task"`).
        field: &'static str,
        /// The byte found.
        found: u8,
    },
    /// The CRC-32 stored in the blob does not match its contents.
    Checksum {
        /// The checksum stored in the blob.
        stored: u32,
        /// The checksum of the bytes read.
        computed: u32,
    },
    /// Bytes follow the checksum.
    TrailingBytes {
        /// How many.
        count: usize,
    },
    /// A header field has a value no valid agent has.
    InvalidHeader {
        /// Which field and why.
        what: &'static str,
    },
    /// A layer in the header's list has another id than format v1 has at its position.
    LayerIdMismatch {
        /// The position in the list (the layer's tag in `FORMAT.md`'s table).
        index: usize,
        /// The layer format v1 has there.
        expected: LayerId,
        /// The id listed.
        found: LayerId,
    },
    /// A layer's shape does not follow from the header's sizes.
    ShapeMismatch {
        /// The layer at that position of the v1 list.
        layer: LayerId,
        /// `(rows, columns)` the header's sizes imply.
        expected: (u32, u32),
        /// `(rows, columns)` the layer list records.
        found: (u32, u32),
    },
    /// The header lists a different number of layers than format v1 has.
    LayerCount {
        /// Layers in format v1.
        expected: usize,
        /// Layers listed.
        found: usize,
    },
    /// A layer's weight bytes are not `rows × columns × 4` long.
    LayerLength {
        /// The layer.
        layer: LayerId,
        /// Bytes its shape needs.
        expected: usize,
        /// Bytes present.
        found: usize,
    },
    /// A weight (or a bin value) is NaN or infinite.
    NonFiniteWeight {
        /// The layer (`None` for the action bin values).
        layer: Option<LayerId>,
        /// Index of the value in the layer's column-major order.
        index: usize,
    },
    /// A size in the blob exceeds what this agent type was compiled for.
    CapacityExceeded {
        /// Which size (`"observation"`, `"hidden"`, `"K"`, `"logits"`, `"bin values"`).
        what: &'static str,
        /// The size the blob needs.
        needed: usize,
        /// The compiled capacity.
        capacity: usize,
    },
    /// The output buffer of the encoder is too small.
    BufferTooSmall {
        /// Bytes the blob needs.
        needed: usize,
        /// Bytes available.
        available: usize,
    },
    /// The agent has not been loaded or initialised.
    NotLoaded,
    /// A controller's state ([`crate::control::Control`]) was lent an agent with another
    /// spec than the one it was made for: another blob was loaded since.
    AgentChanged,
    /// A MazeBase episode's map is not the size the agent was trained on.
    MazeSize {
        /// `(width, height)` of the agent's blob.
        agent: (u8, u8),
        /// `(width, height)` of the map.
        maze: (u8, u8),
    },
    /// The agent was built for a different environment than the one asked for.
    WrongEnvironment {
        /// The environment the operation needs.
        expected: &'static str,
    },
    /// An observation had the wrong number of values.
    ObservationLength {
        /// What the agent's header says.
        expected: usize,
        /// What was passed.
        found: usize,
    },
    /// A sparse observation's active indices are out of range or not strictly ascending.
    ActiveIndices {
        /// The first offending index.
        index: u16,
        /// The observation size.
        observation: usize,
    },
    /// A MazeBase rollout needs a task, and neither the blob nor the caller gave one.
    NoTask,
    /// An output slice (actions, continuous values, trace storage) is shorter than needed.
    OutputTooShort {
        /// What the output holds.
        what: &'static str,
        /// Entries needed.
        needed: usize,
        /// Entries available.
        available: usize,
    },
    /// An action mask that does not fit the agent: masks are for agents of one head, one
    /// entry per action.
    ActionMask {
        /// The agent's heads.
        heads: usize,
        /// Actions per head.
        bins: usize,
        /// Entries in the mask.
        found: usize,
    },
    /// A sparse observation for an agent whose teacher gives x-y subgoals, which move
    /// values of a dense observation.
    DenseOnly,
    /// The inference core rejected an input (for example a NaN observation).
    Core(hgr_core::Error),
    /// Writing a trace to its sink failed.
    Write,
}

impl From<hgr_core::Error> for Error {
    fn from(e: hgr_core::Error) -> Self {
        Error::Core(e)
    }
}

impl From<fmt::Error> for Error {
    fn from(_: fmt::Error) -> Self {
        Error::Write
    }
}

impl fmt::Display for Error {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match *self {
            Error::Truncated { what } => write!(f, "blob is truncated (in the {what})"),
            Error::BadMagic { found } => write!(
                f,
                "not an hgr weight blob (magic bytes {found:02x?}, expected \"HGRB\")"
            ),
            Error::UnsupportedVersion { found, supported } => write!(
                f,
                "blob format version {found} is not supported (this runtime reads up to {supported})"
            ),
            Error::Malformed { what } => write!(f, "blob {what} cannot be decoded"),
            Error::NonCanonicalVarint { field, layer } => {
                write!(f, "non-canonical varint in `{field}`")?;
                if let Some(layer) = layer {
                    write!(f, " of layer {layer}")?;
                }
                write!(f, " (a blob has exactly one byte form)")
            }
            Error::NonCanonicalOption { field, found } => write!(
                f,
                "non-canonical Option byte {found:#04x} in `{field}`: it must be 0 (none) or 1 (some)"
            ),
            Error::Checksum { stored, computed } => write!(
                f,
                "blob checksum mismatch (stored {stored:#010x}, computed {computed:#010x}): the file is corrupt"
            ),
            Error::TrailingBytes { count } => {
                write!(f, "{count} unexpected bytes after the blob's checksum")
            }
            Error::InvalidHeader { what } => write!(f, "invalid blob header: {what}"),
            Error::LayerIdMismatch {
                index,
                expected,
                found,
            } => write!(f, "layer {index} has id `{found}`, expected `{expected}`"),
            Error::ShapeMismatch {
                layer,
                expected,
                found,
            } => write!(
                f,
                "layer {layer} has shape {}x{}, the header's sizes imply {}x{}",
                found.0, found.1, expected.0, expected.1
            ),
            Error::LayerCount { expected, found } => {
                write!(f, "blob lists {found} layers, format v1 has {expected}")
            }
            Error::LayerLength {
                layer,
                expected,
                found,
            } => write!(
                f,
                "layer {layer} holds {found} weight bytes, its shape needs {expected}"
            ),
            Error::NonFiniteWeight { layer, index } => match layer {
                Some(layer) => write!(f, "weight {index} of layer {layer} is NaN or infinite"),
                None => write!(f, "action bin value {index} is NaN or infinite"),
            },
            Error::CapacityExceeded {
                what,
                needed,
                capacity,
            } => write!(
                f,
                "blob needs {what} size {needed}, this agent type holds at most {capacity}"
            ),
            Error::BufferTooSmall { needed, available } => write!(
                f,
                "output buffer of {available} bytes is too small for a {needed}-byte blob"
            ),
            Error::NotLoaded => write!(f, "agent has not been loaded"),
            Error::MazeSize { agent, maze } => write!(
                f,
                "this agent was trained on {}x{} mazes, the map is {}x{}",
                agent.0, agent.1, maze.0, maze.1
            ),
            Error::AgentChanged => write!(
                f,
                "another agent was loaded since this episode began; start a new episode"
            ),
            Error::WrongEnvironment { expected } => {
                write!(f, "agent was not built for the {expected} environment")
            }
            Error::ObservationLength { expected, found } => write!(
                f,
                "observation has {found} values, the agent expects {expected}"
            ),
            Error::ActiveIndices { index, observation } => write!(
                f,
                "active index {index} is out of range or out of order for an observation of {observation} values"
            ),
            Error::OutputTooShort {
                what,
                needed,
                available,
            } => write!(
                f,
                "{what} output holds {available} entries, {needed} are needed"
            ),
            Error::NoTask => write!(f, "the blob records no MazeBase task; name one"),
            Error::ActionMask { heads, bins, found } => write!(
                f,
                "action mask of {found} entries for an agent of {heads} head(s) of {bins} \
                 actions; a mask needs one head and one entry per action"
            ),
            Error::DenseOnly => write!(
                f,
                "this agent's teacher gives x-y subgoals, which need a dense observation"
            ),
            Error::Core(e) => write!(f, "inference failed: {e}"),
            Error::Write => write!(f, "writing the trace failed"),
        }
    }
}

/// No error has a `source()`: [`Error::Core`]'s message already includes the core's, and a
/// source as well would make chain printers (anyhow's `{:#}`) print it twice.
impl core::error::Error for Error {}
