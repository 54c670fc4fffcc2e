//! Errors of the synthetic generator and the mask tool. Every variant carries
//! the evidence: the file, the field, what was expected and what was found.
//!
//! ```
//! use bipose_synth::config::SynthConfig;
//! let bad = SynthConfig { visib_range: Some((0.9, 0.3)), ..SynthConfig::default() };
//! let msg = bad.validate().unwrap_err().to_string();
//! assert!(msg.contains("visib_range") && msg.contains("(0.9, 0.3)"), "{msg}");
//! ```

use std::path::PathBuf;

use bipose_data::error::DataError;

/// Everything that can go wrong while generating a synthetic dataset or
/// computing masks for an existing one.
#[derive(Debug, thiserror::Error)]
pub enum SynthError {
    /// A reader or writer of the data crate failed (mesh, JSON, atomic write).
    #[error(transparent)]
    Data(#[from] DataError),
    /// A configuration field with an unusable value.
    #[error("synth config field `{field}`: expected {expected}, got {got}")]
    Config {
        /// The field name (e.g. `distance_range`).
        field: &'static str,
        /// What would be valid.
        expected: String,
        /// What was given.
        got: String,
    },
    /// A folder that cannot be created or listed.
    #[error("{path}: {op}: {source}")]
    Io {
        /// The folder or file.
        path: PathBuf,
        /// What was attempted.
        op: &'static str,
        /// The underlying error.
        #[source]
        source: std::io::Error,
    },
    /// A PNG that cannot be encoded or decoded.
    #[error("{path}: image: {detail}")]
    Image {
        /// The image file.
        path: PathBuf,
        /// The codec's message.
        detail: String,
    },
    /// An image of the wrong kind (bit depth, size).
    #[error("{path}: expected {expected}, got {got}")]
    ImageFormat {
        /// The image file.
        path: PathBuf,
        /// What was required.
        expected: String,
        /// What the file holds.
        got: String,
    },
    /// A model that cannot be used (no faces, unknown id, bad file name).
    #[error("model {what}: {detail}")]
    Model {
        /// The model (object id or path).
        what: String,
        /// What was wrong.
        detail: String,
    },
    /// A scene file whose content does not fit the rest of the dataset.
    #[error("{path}: field `{field}`: expected {expected}, got {got}")]
    Field {
        /// The file.
        path: PathBuf,
        /// The field with its key path.
        field: String,
        /// What was expected.
        expected: String,
        /// What was found.
        got: String,
    },
    /// No placement reached the requested visible fraction of the target.
    #[error(
        "object {obj_id}: no placement with visib_fract in [{lo}, {hi}] after {attempts} attempts (last {last:.3})"
    )]
    VisibilityNotReached {
        /// The target object.
        obj_id: u32,
        /// Requested lower bound.
        lo: f64,
        /// Requested upper bound.
        hi: f64,
        /// Viewpoints tried.
        attempts: usize,
        /// The visible fraction of the last attempt.
        last: f64,
    },
}

impl SynthError {
    /// A `Config` error.
    pub(crate) fn config(
        field: &'static str,
        expected: impl Into<String>,
        got: impl Into<String>,
    ) -> Self {
        Self::Config {
            field,
            expected: expected.into(),
            got: got.into(),
        }
    }

    /// An `Io` error.
    pub(crate) fn io(path: impl Into<PathBuf>, op: &'static str, source: std::io::Error) -> Self {
        Self::Io {
            path: path.into(),
            op,
            source,
        }
    }
}
