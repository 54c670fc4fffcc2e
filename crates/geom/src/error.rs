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
    /// A point set that must not be empty was empty.
    #[error("empty point set given to {what}")]
    EmptyPointSet {
        /// The function or structure that needed points.
        what: &'static str,
    },
    /// A point with a non-finite (or `f64::MAX`-sized) coordinate.
    #[error("{what}: point {index} has a non-finite or out-of-range coordinate {point:?}")]
    BadPoint {
        /// The function or structure that was given the point.
        what: &'static str,
        /// Index of the offending point in the input slice.
        index: usize,
        /// The point's coordinates.
        point: [f64; 3],
    },
    /// A BOP symmetry entry (`models_info.json`) that is not a rigid transform / axis.
    #[error("{kind} symmetry {index}: {detail}")]
    Symmetry {
        /// `"discrete"` or `"continuous"`.
        kind: &'static str,
        /// Index of the entry in its list.
        index: usize,
        /// What was wrong with it.
        detail: String,
    },
    /// The KD-tree library refused to build the tree.
    #[error("KD-tree construction over {n_points} points failed: {detail}")]
    KdTree {
        /// Number of points given.
        n_points: usize,
        /// The library's message.
        detail: String,
    },
}
