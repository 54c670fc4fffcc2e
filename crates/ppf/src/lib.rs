//! Point pair features for bipose: farthest point sampling, PCA normals, the
//! PPF attention target W(i, j) and the Drost point-pair pose.
//!
//! All geometry is f64 on nalgebra, tensor-free, parallel with rayon.
//! Units are metres and radians.
//!
//! Modules: [`fps`] (farthest point sampling), [`grid`] (uniform-grid radius
//! search), [`normals`] (PCA normals of clouds and depth maps), [`target`]
//! (the point pair feature and the attention target W), [`mod@pair_pose`] (the
//! Drost point-pair pose), [`error`].
#![deny(missing_docs)]
#![cfg_attr(test, allow(clippy::unwrap_used))]

pub mod error;
pub mod fps;
pub mod grid;
pub mod normals;
pub mod pair_pose;
pub mod target;

pub use error::PpfError;
pub use fps::farthest_point_sampling;
pub use normals::{estimate_normals, normals_at_pixels, normals_from_depth, NormalParams};
pub use pair_pose::{pair_pose, OrientedPoint};
pub use target::{ppf_target, ppf_target_f32, try_ppf_target, PpfTargetParams};
