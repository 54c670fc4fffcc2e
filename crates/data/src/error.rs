//! Errors of the data crate. Every variant names the file it concerns and
//! what was wrong with it (field, element, line; expected vs got), so a bad
//! dataset can be fixed from the message alone.
//!
//! [`RleError`], why a COCO run-length mask is rejected, is defined here too (the RLE reader,
//! `crate::predicted::rle`, re-exports it), so this module imports nothing of the crate.

use std::path::PathBuf;

/// Everything that can go wrong while reading, writing or preprocessing data.
#[derive(Debug, thiserror::Error)]
pub enum DataError {
    /// The operating system refused to read or write a file.
    #[error("{path}: {op}: {source}")]
    Io {
        /// The file or folder.
        path: PathBuf,
        /// What was attempted ("read", "write", "rename", "list").
        op: &'static str,
        /// The underlying error.
        #[source]
        source: std::io::Error,
    },
    /// A file or folder that the layout requires is not there.
    #[error("{path}: missing {what}")]
    Missing {
        /// The path that was looked for.
        path: PathBuf,
        /// What it should have been (e.g. "rgb image of im_id 3").
        what: String,
    },
    /// A PLY file that does not parse. `line` is the 1-based text line for
    /// the header and ASCII bodies, or the 0-based record index for binary bodies.
    #[error("{path}: PLY {element} {location} {line}: {detail}")]
    Ply {
        /// The PLY file.
        path: PathBuf,
        /// The header or element being read ("header", "vertex", "face", ...).
        element: String,
        /// "line" (text) or "record" (binary).
        location: &'static str,
        /// The line number or record index.
        line: usize,
        /// What was wrong.
        detail: String,
    },
    /// A text file (OBJ, xyz, list file) that does not parse.
    #[error("{path}: line {line}: {detail}")]
    Text {
        /// The file.
        path: PathBuf,
        /// 1-based line number (0 when the whole file is concerned).
        line: usize,
        /// What was wrong.
        detail: String,
    },
    /// Malformed JSON, or JSON whose shape does not match the format.
    #[error("{path}: JSON: {source}")]
    Json {
        /// The JSON file.
        path: PathBuf,
        /// The parser's message (it carries line and column).
        #[source]
        source: serde_json::Error,
    },
    /// Malformed YAML, or YAML whose shape does not match the format.
    #[error("{path}: YAML: {detail}")]
    Yaml {
        /// The YAML file.
        path: PathBuf,
        /// The parser's message.
        detail: String,
    },
    /// An image that cannot be decoded.
    #[error("{path}: image: {detail}")]
    Image {
        /// The image file.
        path: PathBuf,
        /// The decoder's message.
        detail: String,
    },
    /// An image of the wrong kind (bit depth, channels, size).
    #[error("{path}: expected {expected}, got {got}")]
    ImageFormat {
        /// The image file.
        path: PathBuf,
        /// What the format requires (e.g. "16-bit grey depth PNG").
        expected: String,
        /// What the file holds.
        got: String,
    },
    /// A field with a wrong value, shape or type in a structured file
    /// (JSON, YAML, `.mat`).
    #[error("{path}: field `{field}`: expected {expected}, got {got}")]
    Field {
        /// The file.
        path: PathBuf,
        /// The field (with its key path, e.g. `"3"[1].cam_R_m2c`).
        field: String,
        /// What was expected.
        expected: String,
        /// What was found.
        got: String,
    },
    /// A MATLAB `.mat` file that the reader rejects.
    #[error("{path}: MAT: {detail}")]
    Mat {
        /// The `.mat` file.
        path: PathBuf,
        /// What was wrong.
        detail: String,
    },
    /// A COCO run-length encoded mask (the `segmentation` of a detections file) that does
    /// not decode.
    #[error("{path}: entry {entry}: `{field}`: {source}")]
    Rle {
        /// The detections file.
        path: PathBuf,
        /// 0-based index of the entry in the file's list.
        entry: usize,
        /// `segmentation.size` or `segmentation.counts`.
        field: &'static str,
        /// What was wrong.
        #[source]
        source: RleError,
    },
    /// A mask with no usable pixel (none set, or none with valid depth).
    #[error("{what}: empty mask: {detail}")]
    EmptyMask {
        /// Which instance (file or scene/image/instance ids).
        what: String,
        /// Details (pixel counts).
        detail: String,
    },
    /// An argument or in-memory value that cannot be used.
    #[error("invalid {what}: {detail}")]
    Invalid {
        /// What was checked.
        what: String,
        /// What was wrong.
        detail: String,
    },
}

/// Why an RLE is rejected. The caller adds the file and entry.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum RleError {
    /// A character outside `'0'..='o'` (48..=111) in a compressed string.
    #[error("byte {pos} of the counts string: {byte:#04x} is not an RLE character (48..=111)")]
    BadChar {
        /// Byte offset in the string.
        pos: usize,
        /// The byte.
        byte: u8,
    },
    /// A number whose continuation bits run past 64 bits, or the string ends inside
    /// a number (its last character still has the continuation bit 0x20).
    #[error("count {index} of the counts string: {detail}")]
    BadNumber {
        /// 0-based index of the count.
        index: usize,
        /// What was wrong.
        detail: &'static str,
    },
    /// A count (after undoing the delta) that is negative or above `u32::MAX`.
    #[error("count {index} is {value}, outside 0..=4294967295")]
    CountOutOfRange {
        /// 0-based index of the count.
        index: usize,
        /// The decoded value.
        value: i64,
    },
    /// More runs than `h·w + 1`, the most a mask without empty runs (except a leading
    /// empty background run) can have.
    #[error("{runs} runs for {height}×{width} pixels (at most h·w + 1)")]
    TooManyRuns {
        /// Runs found (or, for a string, at least this many).
        runs: usize,
        /// Mask height.
        height: u32,
        /// Mask width.
        width: u32,
    },
    /// The runs do not add up to `h·w`.
    #[error("runs add up to {got} pixels, expected h·w = {height}·{width} = {expected}")]
    RunSum {
        /// `h·w`.
        expected: u64,
        /// The sum of the counts.
        got: u64,
        /// Mask height.
        height: u32,
        /// Mask width.
        width: u32,
    },
    /// A side of zero or above [`crate::limits::MAX_IMAGE_SIDE`].
    #[error("size [h, w] = [{height}, {width}]: each side must be in 1..={max}")]
    BadSize {
        /// Height.
        height: u64,
        /// Width.
        width: u64,
        /// The limit.
        max: u32,
    },
}

impl DataError {
    /// An `Io` error for `path`.
    pub fn io(path: impl Into<PathBuf>, op: &'static str, source: std::io::Error) -> Self {
        Self::Io {
            path: path.into(),
            op,
            source,
        }
    }

    /// An `Invalid` error.
    pub fn invalid(what: impl Into<String>, detail: impl Into<String>) -> Self {
        Self::Invalid {
            what: what.into(),
            detail: detail.into(),
        }
    }
}

/// Reads a whole file, mapping the error to [`DataError::Io`] (or
/// [`DataError::Missing`] when it does not exist).
pub fn read_bytes(path: &std::path::Path, what: &str) -> Result<Vec<u8>, DataError> {
    std::fs::read(path).map_err(|e| {
        if e.kind() == std::io::ErrorKind::NotFound {
            DataError::Missing {
                path: path.to_path_buf(),
                what: what.to_string(),
            }
        } else {
            DataError::io(path, "read", e)
        }
    })
}

/// Reads a whole UTF-8 text file (see [`read_bytes`]).
pub fn read_text(path: &std::path::Path, what: &str) -> Result<String, DataError> {
    let bytes = read_bytes(path, what)?;
    String::from_utf8(bytes).map_err(|e| DataError::Text {
        path: path.to_path_buf(),
        line: 0,
        detail: format!("not UTF-8 ({e})"),
    })
}

/// Writes `bytes` to `path` atomically: a temporary file in the same folder,
/// then a rename over the target.
pub fn write_atomic(path: &std::path::Path, bytes: &[u8]) -> Result<(), DataError> {
    bipose_geom::io::write_atomic(path, bytes).map_err(|e| DataError::io(path, "write", e))
}
