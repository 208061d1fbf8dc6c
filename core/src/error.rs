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
        }
    }
}

impl core::error::Error for Error {}
