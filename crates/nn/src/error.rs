//! Errors of the layer crate.

use bipose_tensor::TensorError;

/// Everything that can go wrong in `bipose-nn`; fields carry the evidence.
#[derive(Debug, thiserror::Error)]
pub enum NnError {
    /// A tensor operation failed (shape mismatch, bad axis, ...).
    #[error(transparent)]
    Tensor(#[from] TensorError),
    /// A layer configuration is invalid.
    #[error("invalid layer config `{key}`: {detail}")]
    Config {
        /// The field that is wrong (e.g. `colour_cnn.crop_size`).
        key: String,
        /// Why it is wrong.
        detail: String,
    },
    /// An input does not have the shape a layer expects.
    #[error("{layer}: expected input shape {expected}, got {got:?}")]
    Shape {
        /// The layer (its parameter prefix or type).
        layer: String,
        /// The expected shape, in words (e.g. `[N, 6]`).
        expected: String,
        /// The shape that arrived.
        got: Vec<usize>,
    },
    /// A gather index is outside the source.
    #[error("gather: index {index} out of range for {len} rows")]
    Index {
        /// The offending index.
        index: usize,
        /// The number of rows of the source.
        len: usize,
    },
}

/// Result alias of this crate.
pub type Result<T> = std::result::Result<T, NnError>;
