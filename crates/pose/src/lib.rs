//! Pose estimation back end for bipose: candidates from oriented
//! correspondences (Drost pairs over two FPS runs), scoring and filtering by
//! mean residual, per-point regression candidates, fusion (mean, SO(3)
//! projection, Markley quaternion average, rotation clustering, best residual), normal-free
//! Kabsch candidates from random triplets ([`ransac`]), Kabsch and point-to-plane ICP, and the
//! multi-start registration after the network ([`refine`]).
//!
//! Poses are [`bipose_geom::ModelToCamera`] (`x_cam = R·x_model + t`), metres.
//!
//! Modules: [`candidates`] (pairs → Drost poses → best 10 %), [`scoring`]
//! (mean residual `(1/N) Σ ‖Rᵀ(x − t) − c‖`, and the truncated scene-to-model fit of the
//! best-residual fusion), [`regression`] (per-point quaternion + offset poses), [`ransac`]
//! (triplet Kabsch candidates), [`fusion`], [`mod@kabsch`], [`icp`], [`refine`], [`error`].
#![deny(missing_docs)]
#![cfg_attr(test, allow(clippy::unwrap_used))]

pub mod candidates;
pub mod error;
pub mod fusion;
pub mod icp;
pub mod kabsch;
pub mod ransac;
pub mod refine;
pub mod regression;
pub mod scoring;
pub mod seeded;

pub use bipose_ppf::OrientedPoint;
pub use candidates::{
    candidates_from_indices, correspondence_candidates, CandidateOutcome, CandidateParams,
    FpsSource, ScoredPose,
};
pub use error::PoseError;
pub use fusion::{fuse, fuse_best_residual, fuse_ranked, fuse_with_fit, Fusion, FusionOutcome};
pub use icp::{icp_point_to_plane, icp_with_model, IcpModel, IcpOutcome, IcpParams};
pub use kabsch::kabsch;
pub use ransac::{kabsch_candidates, TripletParams};
pub use refine::{refine_multi_start, RefineOutcome, RefineParams, RegistrationSet};
pub use regression::regression_candidates;
pub use scoring::{ranking, FitSet, Scorer, ScoringSet};
pub use seeded::{refine_seeded, Seed, SeedKind, SeededOutcome, SeededParams, Winner};
