//! Tensor-free f64 geometry for bipose.
//!
//! Conventions (BOP): a pose maps model to camera, `x_cam = R·x_model + t`
//! (`cam_R_m2c`, `cam_t_m2c`). Inside bipose translations are in **metres**;
//! readers convert millimetres on the way in and writers convert back.
//! Quaternions are (w, x, y, z).
//!
//! Modules: [`pose`] (the `ModelToCamera` and `CameraToModel` types), [`camera`] (pinhole intrinsics),
//! [`rotation`] (random rotations, quaternions, angular error), [`symmetry`]
//! (BOP object symmetries), [`kdtree`] (nearest neighbours).
#![deny(missing_docs)]

pub mod camera;
pub mod error;
pub mod io;
pub mod kdtree;
pub mod pose;
pub mod rotation;
pub mod symmetry;

pub use camera::CameraIntrinsics;
pub use error::GeomError;
pub use kdtree::KdTree3;
pub use pose::{CameraToModel, ModelToCamera};
pub use symmetry::{ContinuousSymmetry, Symmetries, SymmetryTransform};
