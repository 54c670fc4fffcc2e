//! Atomic file writes ([`bipose_geom::io::write_atomic`]) with the model crate's error.

use crate::error::{ModelError, Result};
use std::path::Path;

/// Writes `bytes` to `path` atomically (temporary file beside it, fsync, rename).
pub fn write_atomic(path: &Path, bytes: &[u8]) -> Result<()> {
    bipose_geom::io::write_atomic(path, bytes).map_err(|source| ModelError::Io {
        path: path.to_path_buf(),
        source,
    })
}
