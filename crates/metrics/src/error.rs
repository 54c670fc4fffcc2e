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
    /// Reading a BOP dataset file failed (`bipose-data`'s reader; the error names the file
    /// and the field).
    #[error(transparent)]
    Data(#[from] bipose_data::DataError),
    /// The BOP dataset files disagree with each other for the BOP19 evaluation: a target
    /// whose image or object the GT files lack, a duplicate target, bad evaluation vertices.
    #[error("{path}: field `{field}`: {detail}")]
    Dataset {
        /// The file.
        path: PathBuf,
        /// The JSON field, e.g. `[3].obj_id` or `"7"`.
        field: String,
        /// Expected versus got.
        detail: String,
    },
    /// An estimate names an object that the dataset does not have.
    #[error(
        "estimate {estimate_index} (CSV line {} when read by read_bop_csv): obj_id {obj_id} is \
         not an object of the dataset (objects: {known:?})",
        estimate_index + 2
    )]
    UnknownResultObject {
        /// The object id of the estimate.
        obj_id: u32,
        /// Index of the estimate in the input slice.
        estimate_index: usize,
        /// The dataset's object ids.
        known: Vec<u32>,
    },
    /// An input to a BOP19 error function is inconsistent (sizes, regions, values).
    #[error("{what}: {detail}")]
    Input {
        /// What was checked, e.g. `VSD test depth of scene 2 image 3`.
        what: String,
        /// Expected versus got.
        detail: String,
    },
    /// The [`crate::bop19::DepthRenderer`] or [`crate::bop19::TestDepth`] failed.
    #[error("rendering for VSD: scene {scene_id} image {im_id} obj_id {obj_id}: {detail}")]
    Render {
        /// BOP scene id.
        scene_id: u32,
        /// BOP image id.
        im_id: u32,
        /// BOP object id (0 for the test depth image).
        obj_id: u32,
        /// The renderer's message.
        detail: String,
    },
}

/// `Result` with [`MetricsError`].
pub type Result<T> = std::result::Result<T, MetricsError>;
