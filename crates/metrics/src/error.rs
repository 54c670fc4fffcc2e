//! Errors of the metrics crate.

use std::path::PathBuf;

/// Everything that can go wrong in `bipose-metrics`; fields carry the evidence.
#[derive(Debug, thiserror::Error)]
pub enum MetricsError {
    /// Reading or writing a file failed.
    #[error("{path}: {source}")]
    Io {
        /// The file.
        path: PathBuf,
        /// The underlying error.
        #[source]
        source: std::io::Error,
    },
    /// A results CSV line or row is invalid.
    #[error("{path}:{line}: field `{field}`: {detail}")]
    Csv {
        /// The file (or `<memory>` for in-memory text).
        path: PathBuf,
        /// 1-based line number (the header is line 1); for rows being written, the
        /// line they would occupy.
        line: usize,
        /// The CSV field (`scene_id`, `im_id`, `obj_id`, `score`, `R`, `t`, `time`, or
        /// `line` for the field count).
        field: &'static str,
        /// Expected versus got.
        detail: String,
    },
    /// JSON (de)serialisation of a table failed.
    #[error("{path}: JSON: {source}")]
    Json {
        /// The file (or `<memory>`).
        path: PathBuf,
        /// The underlying error.
        #[source]
        source: serde_json::Error,
    },
    /// A ground-truth instance refers to an object without a model.
    #[error("no object model for obj_id {obj_id} (GT instance {gt_index})")]
    UnknownObject {
        /// The object id.
        obj_id: u32,
        /// Index of the GT instance in the input slice.
        gt_index: usize,
    },
}

/// `Result` with [`MetricsError`].
pub type Result<T> = std::result::Result<T, MetricsError>;
