//! Errors of the point-pair-feature crate.

/// Everything that can go wrong in `bipose-ppf`; fields carry the evidence.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum PpfError {
    /// More samples were requested than there are points.
    #[error("farthest point sampling: asked for {requested} samples from {available} points")]
    TooManySamples {
        /// Number of samples requested (`k`).
        requested: usize,
        /// Number of points available.
        available: usize,
    },
    /// An index (e.g. the first FPS point) lies outside the point set.
    #[error("{what}: index {index} out of range for {len} points")]
    IndexOutOfRange {
        /// Which index was checked.
        what: &'static str,
        /// The offending index.
        index: usize,
        /// Length of the point set.
        len: usize,
    },
    /// Two arrays that must have the same length do not.
    #[error("length mismatch: {what}: expected {expected}, got {got}")]
    LengthMismatch {
        /// Which array pair was compared.
        what: &'static str,
        /// Expected length.
        expected: usize,
        /// Actual length.
        got: usize,
    },
    /// A value that must be finite was not.
    #[error("non-finite {what} at index {index}")]
    NonFinite {
        /// What was checked.
        what: &'static str,
        /// Index of the first offending element.
        index: usize,
    },
}
