//! Errors of the geometry crate.

/// Everything that can go wrong in `bipose-geom`; fields carry the evidence.
#[derive(Debug, thiserror::Error)]
pub enum GeomError {
    /// A value that must be finite or in range was not.
    #[error("invalid {what}: {detail}")]
    Invalid {
        /// What was being checked (e.g. "rotation matrix").
        what: &'static str,
        /// What was wrong with it.
        detail: String,
    },
}
