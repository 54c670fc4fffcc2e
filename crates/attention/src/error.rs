//! Errors of the attention crate.

use bipose_nn::NnError;
use bipose_tensor::TensorError;

/// Everything that can go wrong in `bipose-attention`; fields carry the evidence.
#[derive(Debug, thiserror::Error)]
pub enum AttentionError {
    /// A tensor operation failed.
    #[error(transparent)]
    Tensor(#[from] TensorError),
    /// A layer failed.
    #[error(transparent)]
    Nn(#[from] NnError),
    /// A configuration value is invalid.
    #[error("invalid attention config `{key}`: {detail}")]
    Config {
        /// The field (e.g. `temperature.tau`).
        key: String,
        /// Why it is wrong.
        detail: String,
    },
    /// Two inputs do not have matching shapes.
    #[error("{what}: expected shape {expected:?}, got {got:?}")]
    Shape {
        /// What was compared.
        what: &'static str,
        /// The expected shape.
        expected: Vec<usize>,
        /// The shape that arrived.
        got: Vec<usize>,
    },
}

/// Result alias of this crate.
pub type Result<T> = std::result::Result<T, AttentionError>;
