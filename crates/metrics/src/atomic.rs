//! Atomic file writes ([`bipose_geom::io::write_atomic`]) with the metrics crate's error.

use crate::error::{MetricsError, Result};
use std::path::Path;

/// Writes `bytes` to `path` atomically (temporary file beside it, fsync, rename). On failure the
/// temporary file is removed and `path` is untouched.
pub(crate) fn write_atomic(path: &Path, bytes: &[u8]) -> Result<()> {
    bipose_geom::io::write_atomic(path, bytes).map_err(|source| MetricsError::Io {
        path: path.to_path_buf(),
        source,
    })
}
