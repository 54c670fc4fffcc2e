//! Errors of the model crate.

use bipose_attention::AttentionError;
use bipose_nn::NnError;
use bipose_pose::PoseError;
use bipose_tensor::TensorError;
use std::path::PathBuf;

/// Everything that can go wrong in `bipose-model`; fields carry the evidence.
#[derive(Debug, thiserror::Error)]
pub enum ModelError {
    /// A tensor operation failed.
    #[error(transparent)]
    Tensor(#[from] TensorError),
    /// A layer failed.
    #[error(transparent)]
    Nn(#[from] NnError),
    /// The attention failed.
    #[error(transparent)]
    Attention(#[from] AttentionError),
    /// A configuration value is invalid.
    #[error("invalid config `{key}`: {detail}")]
    Config {
        /// The key path (e.g. `attention.temperature.tau`).
        key: String,
        /// Why it is wrong.
        detail: String,
    },
    /// A configuration file could not be parsed.
    #[error("config {path}: {detail}")]
    ConfigFile {
        /// The file.
        path: PathBuf,
        /// The parser's message (it names the offending key).
        detail: String,
    },
    /// An input sample does not fit the network.
    #[error("input `{field}`: expected {expected}, got {got}")]
    Input {
        /// The field of the sample (e.g. `scene_points`).
        field: &'static str,
        /// What was expected.
        expected: String,
        /// What arrived.
        got: String,
    },
    /// A file could not be read or written.
    #[error("{path}: {source}")]
    Io {
        /// The file.
        path: PathBuf,
        /// The I/O error.
        source: std::io::Error,
    },
    /// A numerical failure (non-finite loss, empty candidate set, ...).
    #[error("numerical failure in {what}: {detail}")]
    Numeric {
        /// Where.
        what: &'static str,
        /// What happened.
        detail: String,
    },
    /// The pose step (candidates, fusion) failed.
    #[error("pose step: {0}")]
    Pose(#[from] PoseError),
    /// The registration after the network failed.
    #[error("registration: {0}")]
    Registration(#[source] PoseError),
}

/// Result alias of this crate.
pub type Result<T> = std::result::Result<T, ModelError>;
