//! The one error type of `hgr-core`.
use core::fmt;

/// Everything that can go wrong in `hgr-core`. Bad input is always one of these, never a
/// panic.
#[non_exhaustive]
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Error {
    /// A dense input (observation, code, logits) had the wrong number of values.
    InputLength {
        /// What the network was built for.
        expected: usize,
        /// What was passed.
        found: usize,
    },
    /// A sparse input named an index the layer does not have.
    ActiveIndexOutOfRange {
        /// The offending index.
        index: u16,
        /// The layer's input width.
        inputs: usize,
    },
    /// A value that must be finite was NaN or infinite.
    NonFinite {
        /// Which quantity (for example `"observation"` or `"logits"`).
        what: &'static str,
    },
    /// A head layout whose heads × bins does not match the number of logits, or is empty.
    HeadLayout {
        /// Number of categorical heads.
        heads: usize,
        /// Bins per head.
        bins: usize,
        /// Logits the network produces.
        logits: usize,
    },
    /// A maze width or height outside `5..=12`.
    MazeSize {
        /// The requested width.
        width: usize,
        /// The requested height.
        height: usize,
    },
    /// A MazeBase task number other than 1, 2 or 3.
    MazeTask {
        /// The requested task number.
        task: u8,
    },
    /// A step limit shorter than the shortest possible solution of the task.
    MazeStepLimit {
        /// The requested limit.
        limit: u16,
        /// The smallest limit the task allows.
        minimum: u16,
    },
    /// A maze action index outside `0..6`.
    MazeAction {
        /// The offending index.
        index: usize,
    },
    /// A step on a maze episode that has already ended.
    MazeEpisodeOver,
    /// A dense maze observation buffer of the wrong length.
    MazeObsLength {
        /// `width × height × 7` of the maze.
        expected: usize,
        /// The buffer's length.
        found: usize,
    },
    /// An ASCII maze map that does not parse.
    MazeParse {
        /// 1-based line of the map (0 when the problem is the whole map).
        line: usize,
        /// 1-based byte column within the line (0 when the problem is the whole map).
        column: usize,
        /// What is wrong.
        reason: &'static str,
    },
    /// A PCG32 stream increment that is even: the generator's increment is always odd.
    RngIncrement {
        /// The offending increment.
        inc: u64,
    },
    /// Serialized maze-state bytes that no generated or parsed state, nor any state stepped
    /// from one, can have.
    MazeBytes {
        /// Byte offset of the offending field (the length, for a wrong length).
        offset: usize,
        /// What is wrong.
        reason: &'static str,
    },
}

impl fmt::Display for Error {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match *self {
            Error::InputLength { expected, found } => {
                write!(
                    f,
                    "input has {found} values, the network expects {expected}"
                )
            }
            Error::ActiveIndexOutOfRange { index, inputs } => write!(
                f,
                "active input index {index} is out of range for a layer with {inputs} inputs"
            ),
            Error::NonFinite { what } => write!(f, "{what} contains a NaN or infinite value"),
            Error::HeadLayout {
                heads,
                bins,
                logits,
            } => write!(
                f,
                "head layout of {heads} heads x {bins} bins does not fit {logits} logits"
            ),
            Error::MazeSize { width, height } => write!(
                f,
                "maze size {width}x{height} is not allowed: width and height must be in 5..=12"
            ),
            Error::MazeTask { task } => {
                write!(f, "maze task {task} does not exist: tasks are 1, 2 and 3")
            }
            Error::MazeStepLimit { limit, minimum } => write!(
                f,
                "maze step limit {limit} is below {minimum}, the shortest possible solution of the task"
            ),
            Error::MazeAction { index } => write!(
                f,
                "maze action index {index} is out of range: there are 6 actions (0..6)"
            ),
            Error::MazeEpisodeOver => {
                write!(f, "the maze episode has ended; reset before stepping again")
            }
            Error::MazeObsLength { expected, found } => write!(
                f,
                "maze observation buffer has {found} values, the maze needs {expected}"
            ),
            Error::MazeParse {
                line,
                column,
                reason,
            } => write!(f, "maze map line {line}, column {column}: {reason}"),
            Error::RngIncrement { inc } => write!(
                f,
                "PCG32 increment {inc:#x} is even: a generator's increment is always odd"
            ),
            Error::MazeBytes { offset, reason } => {
                write!(f, "maze state bytes, offset {offset}: {reason}")
            }
        }
    }
}

impl core::error::Error for Error {}
