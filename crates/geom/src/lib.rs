//! Tensor-free f64 geometry for bipose.
//!
//! Conventions (BOP): a pose maps model to camera, `x_cam = R·x_model + t`
//! (`cam_R_m2c`, `cam_t_m2c`). Inside bipose translations are in **metres**;
//! readers convert millimetres on the way in and writers convert back.
//! Quaternions are (w, x, y, z).

pub mod camera;
pub mod error;
pub mod pose;

pub use camera::CameraIntrinsics;
pub use error::GeomError;
pub use pose::ModelToCamera;
