//! Error type of `bipose-tensor`.
//!
//! Every fallible operation returns [`TensorError`]; shape errors name the op and both shapes.

use std::path::PathBuf;

/// Errors produced by tensor ops, autograd, parameter I/O and optimisers.
#[derive(Debug, thiserror::Error)]
pub enum TensorError {
    /// Operand shapes are incompatible for `op`.
    #[error("{op}: incompatible shapes {lhs:?} and {rhs:?}: {detail}")]
    Shape {
        /// The op that failed (e.g. `"matmul"`).
        op: &'static str,
        /// Shape of the first operand.
        lhs: Vec<usize>,
        /// Shape of the second operand (or the requested shape / axes).
        rhs: Vec<usize>,
        /// What exactly did not fit.
        detail: String,
    },
    /// An axis argument is out of range.
    #[error("{op}: axis {axis} out of range for shape {shape:?}")]
    Axis {
        /// The op that failed.
        op: &'static str,
        /// The offending axis.
        axis: usize,
        /// Shape of the operand.
        shape: Vec<usize>,
    },
    /// An argument other than a shape is invalid (e.g. stride 0, p outside [0, 1)).
    #[error("{op}: invalid argument: {detail}")]
    Invalid {
        /// The op that failed.
        op: &'static str,
        /// What was wrong.
        detail: String,
    },
    /// `backward` / `item` was called on a tensor with more than one element.
    #[error("{op}: expected a single-element tensor, got shape {shape:?}")]
    NotScalar {
        /// The op that needed a scalar.
        op: &'static str,
        /// Shape of the tensor.
        shape: Vec<usize>,
    },
    /// `backward` was called on a graph built with [`crate::Graph::no_grad`].
    #[error("backward called on a no_grad graph")]
    NoGrad,
    /// A `Var` of another graph was passed to an op.
    #[error("{op}: variable belongs to another graph")]
    ForeignVar {
        /// The op that received it.
        op: &'static str,
    },
    /// File system error.
    #[error("I/O error on {path}: {source}")]
    Io {
        /// The file.
        path: PathBuf,
        /// The underlying error.
        #[source]
        source: std::io::Error,
    },
    /// A file has the wrong content.
    #[error("format error in {path}: {detail}")]
    Format {
        /// The file.
        path: PathBuf,
        /// What was wrong.
        detail: String,
    },
    /// A parameter name was not found (or already exists when adding).
    #[error("unknown parameter {name}")]
    UnknownParam {
        /// The parameter name.
        name: String,
    },
    /// A parameter name was added twice.
    #[error("duplicate parameter {name}")]
    DuplicateParam {
        /// The parameter name.
        name: String,
    },
}

/// Result alias of this crate.
pub type Result<T> = std::result::Result<T, TensorError>;

/// Shorthand to build a [`TensorError::Shape`].
pub(crate) fn shape_err(
    op: &'static str,
    lhs: &[usize],
    rhs: &[usize],
    detail: impl Into<String>,
) -> TensorError {
    TensorError::Shape {
        op,
        lhs: lhs.to_vec(),
        rhs: rhs.to_vec(),
        detail: detail.into(),
    }
}

/// Checks `axis < ndim`.
pub(crate) fn check_axis(op: &'static str, axis: usize, shape: &[usize]) -> Result<()> {
    if axis < shape.len() {
        Ok(())
    } else {
        Err(TensorError::Axis {
            op,
            axis,
            shape: shape.to_vec(),
        })
    }
}
