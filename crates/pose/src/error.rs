//! Errors of the pose crate.

use bipose_geom::GeomError;
use bipose_ppf::PpfError;

/// Everything that can go wrong in `bipose-pose`; fields carry the evidence.
#[derive(Debug, thiserror::Error)]
pub enum PoseError {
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
    /// Too few inputs for the operation.
    #[error("{what}: need at least {needed}, got {got}")]
    TooFew {
        /// The operation.
        what: &'static str,
        /// Minimum count.
        needed: usize,
        /// Count given.
        got: usize,
    },
    /// A value that must be finite was not.
    #[error("{what}: non-finite value at index {index}")]
    NonFinite {
        /// What was checked.
        what: &'static str,
        /// Index of the first offending element.
        index: usize,
    },
    /// Weights must be non-negative with a positive sum.
    #[error("invalid weights: {detail}")]
    BadWeights {
        /// What was wrong.
        detail: String,
    },
    /// The geometry does not determine the answer (e.g. collinear points).
    #[error("degenerate input to {what}: {detail}")]
    Degenerate {
        /// The operation.
        what: &'static str,
        /// Why it is degenerate.
        detail: String,
    },
    /// A parameter outside its valid range.
    #[error("invalid parameter {what} = {value}")]
    InvalidParam {
        /// The parameter.
        what: &'static str,
        /// Its value.
        value: f64,
    },
    /// A fusion rule that scores candidates by their fit to the scene was given no fit set.
    #[error("{what}: needs the scene/model fit set")]
    NoFitSet {
        /// The operation.
        what: &'static str,
    },
    /// An error from `bipose-ppf` (FPS).
    #[error(transparent)]
    Ppf(#[from] PpfError),
    /// An error from `bipose-geom` (KD-tree).
    #[error(transparent)]
    Geom(#[from] GeomError),
}
