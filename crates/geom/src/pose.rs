//! Rigid poses with their frames in the type.
//!
//! [`ModelToCamera`] maps model coordinates into the camera frame:
//! `x_cam = cam_r_model · x_model + cam_t_model` (BOP `cam_R_m2c`, `cam_t_m2c`). Its inverse is a
//! [`CameraToModel`], `x_model = model_r_cam · x_cam + model_t_cam`, a different type, so a
//! camera → model transform is never passed where a model → camera one is meant. Composition
//! follows the matrix order `(a ∘ b)(x) = a(b(x))`; [`ModelToCamera::compose`] composes a pose
//! with a motion of the model frame (`T ∘ M`, both model → camera after the motion).
//!
//! ```
//! use bipose_geom::ModelToCamera;
//! use nalgebra::{Rotation3, Vector3};
//! let r = *Rotation3::from_euler_angles(0.1, 0.2, 0.3).matrix();
//! let pose = ModelToCamera::new(r, Vector3::new(0.0, 0.0, 1.0));
//! let x = Vector3::new(0.01, 0.02, 0.03);
//! let back = pose.inverse().apply(&pose.apply(&x));
//! assert!((back - x).norm() < 1e-12);
//! ```

use nalgebra::{Matrix3, Matrix4, Vector3};
use serde::{Deserialize, Serialize};

/// A rigid transform from the model frame to the camera frame (BOP `cam_R_m2c`, `cam_t_m2c`).
/// Translation in metres.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct ModelToCamera {
    /// Rotation, model → camera.
    pub cam_r_model: Matrix3<f64>,
    /// Translation of the model origin in the camera frame, metres.
    pub cam_t_model: Vector3<f64>,
}

impl Default for ModelToCamera {
    fn default() -> Self {
        Self::identity()
    }
}

impl ModelToCamera {
    /// A pose from a rotation and a translation (metres).
    pub fn new(cam_r_model: Matrix3<f64>, cam_t_model: Vector3<f64>) -> Self {
        Self {
            cam_r_model,
            cam_t_model,
        }
    }

    /// The identity pose.
    pub fn identity() -> Self {
        Self::new(Matrix3::identity(), Vector3::zeros())
    }

    /// From a row-major 3×3 rotation and a translation in millimetres (BOP files).
    pub fn from_bop_mm(r_row_major: &[f64; 9], t_mm: &[f64; 3]) -> Self {
        Self::new(
            Matrix3::from_row_slice(r_row_major),
            Vector3::new(t_mm[0], t_mm[1], t_mm[2]) / 1000.0,
        )
    }

    /// Row-major rotation and translation in millimetres (BOP files).
    pub fn to_bop_mm(&self) -> ([f64; 9], [f64; 3]) {
        let r = &self.cam_r_model;
        let mut out = [0.0; 9];
        for i in 0..3 {
            for j in 0..3 {
                out[3 * i + j] = r[(i, j)];
            }
        }
        let t = self.cam_t_model * 1000.0;
        (out, [t.x, t.y, t.z])
    }

    /// Maps a model-frame point into the camera frame.
    pub fn apply(&self, x_model: &Vector3<f64>) -> Vector3<f64> {
        self.cam_r_model * x_model + self.cam_t_model
    }

    /// Rotates a model-frame direction (normal) into the camera frame.
    pub fn rotate(&self, n_model: &Vector3<f64>) -> Vector3<f64> {
        self.cam_r_model * n_model
    }

    /// The inverse transform (camera → model). `p.inverse().apply(&p.apply(&x)) == x`.
    pub fn inverse(&self) -> CameraToModel {
        let rt = self.cam_r_model.transpose();
        CameraToModel::new(rt, -(rt * self.cam_t_model))
    }

    /// The relative transform `self⁻¹ ∘ other` as a rotation and translation of the model frame:
    /// a point `x` of `other`'s model frame lands at `R·x + t` in `self`'s model frame (the
    /// estimate-frame coordinates of GT-posed points in ADD-S).
    pub fn relative_to(&self, other: &ModelToCamera) -> (Matrix3<f64>, Vector3<f64>) {
        let rt = self.cam_r_model.transpose();
        // Same operation order as inverting then composing (bit-identical to it).
        (
            rt * other.cam_r_model,
            rt * other.cam_t_model + (-(rt * self.cam_t_model)),
        )
    }

    /// Maps a camera-frame point into the model frame: `Rᵀ(x − t)`.
    pub fn camera_to_model(&self, x_cam: &Vector3<f64>) -> Vector3<f64> {
        self.cam_r_model.transpose() * (x_cam - self.cam_t_model)
    }

    /// Composition `self ∘ other`: first `other` (a motion of the model frame, given as a
    /// rotation and translation in a `ModelToCamera`), then `self`.
    pub fn compose(&self, other: &ModelToCamera) -> ModelToCamera {
        ModelToCamera::new(
            self.cam_r_model * other.cam_r_model,
            self.cam_r_model * other.cam_t_model + self.cam_t_model,
        )
    }

    /// The 4×4 homogeneous matrix.
    pub fn to_homogeneous(&self) -> Matrix4<f64> {
        let mut m = Matrix4::identity();
        m.fixed_view_mut::<3, 3>(0, 0).copy_from(&self.cam_r_model);
        m.fixed_view_mut::<3, 1>(0, 3).copy_from(&self.cam_t_model);
        m
    }

    /// From a 4×4 homogeneous matrix (the last row is ignored).
    pub fn from_homogeneous(m: &Matrix4<f64>) -> Self {
        Self::new(
            m.fixed_view::<3, 3>(0, 0).into_owned(),
            m.fixed_view::<3, 1>(0, 3).into_owned(),
        )
    }

    /// Rotation angle between the two poses' rotations, degrees (bop_toolkit `re`):
    /// `acos((tr(R_self·R_otherᵀ) − 1) / 2)`.
    pub fn rotation_error_deg(&self, other: &ModelToCamera) -> f64 {
        crate::rotation::rotation_error_deg(&self.cam_r_model, &other.cam_r_model)
    }

    /// Euclidean distance between the two translations, metres (bop_toolkit `te`,
    /// which works in the files' millimetres).
    pub fn translation_error_m(&self, other: &ModelToCamera) -> f64 {
        (self.cam_t_model - other.cam_t_model).norm()
    }

    /// True when every entry is finite.
    pub fn is_finite(&self) -> bool {
        self.cam_r_model.iter().all(|v| v.is_finite())
            && self.cam_t_model.iter().all(|v| v.is_finite())
    }
}

/// A rigid transform from the camera frame to the model frame:
/// `x_model = model_r_cam · x_cam + model_t_cam`, metres. The inverse of a [`ModelToCamera`].
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct CameraToModel {
    /// Rotation, camera → model.
    pub model_r_cam: Matrix3<f64>,
    /// Translation of the camera origin in the model frame, metres.
    pub model_t_cam: Vector3<f64>,
}

impl CameraToModel {
    /// A transform from a rotation and a translation (metres).
    pub fn new(model_r_cam: Matrix3<f64>, model_t_cam: Vector3<f64>) -> Self {
        Self {
            model_r_cam,
            model_t_cam,
        }
    }

    /// Maps a camera-frame point into the model frame.
    pub fn apply(&self, x_cam: &Vector3<f64>) -> Vector3<f64> {
        self.model_r_cam * x_cam + self.model_t_cam
    }

    /// The inverse transform (model → camera).
    pub fn inverse(&self) -> ModelToCamera {
        let rt = self.model_r_cam.transpose();
        ModelToCamera::new(rt, -(rt * self.model_t_cam))
    }

    /// A motion `x ↦ R·x + t` of the model frame applied after this transform:
    /// `x_model' = R·(model_r_cam·x_cam + model_t_cam) + t`.
    pub fn then_in_model(&self, r: &Matrix3<f64>, t: &Vector3<f64>) -> CameraToModel {
        CameraToModel::new(r * self.model_r_cam, r * self.model_t_cam + t)
    }

    /// True when every entry is finite.
    pub fn is_finite(&self) -> bool {
        self.model_r_cam.iter().all(|v| v.is_finite())
            && self.model_t_cam.iter().all(|v| v.is_finite())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::Rotation3;

    fn pose(a: f64) -> ModelToCamera {
        ModelToCamera::new(
            *Rotation3::from_euler_angles(a, 2.0 * a, -a).matrix(),
            Vector3::new(a, -0.5 * a, 1.0),
        )
    }

    #[test]
    fn inverse_of_inverse_is_identity_map() {
        let p = pose(0.7);
        let q = p.inverse().inverse();
        assert!((p.cam_r_model - q.cam_r_model).norm() < 1e-12);
        assert!((p.cam_t_model - q.cam_t_model).norm() < 1e-12);
        let (r, t) = p.relative_to(&p);
        assert!((r - Matrix3::identity()).norm() < 1e-12);
        assert!(t.norm() < 1e-12);
    }

    #[test]
    fn compose_applies_right_first() {
        let (a, b) = (pose(0.3), pose(-1.1));
        let x = Vector3::new(0.1, 0.2, 0.3);
        let lhs = a.compose(&b).apply(&x);
        let rhs = a.apply(&b.apply(&x));
        assert!((lhs - rhs).norm() < 1e-12);
    }

    #[test]
    fn identities_hold_for_random_poses() {
        use rand::{Rng, SeedableRng};
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(31);
        let random_pose = |rng: &mut rand_chacha::ChaCha8Rng| {
            let t = Vector3::new(
                rng.random_range(-1.0..1.0),
                rng.random_range(-1.0..1.0),
                rng.random_range(0.3..2.0),
            );
            ModelToCamera::new(crate::rotation::random_rotation(rng), t)
        };
        for _ in 0..2000 {
            let (a, b, c) = (
                random_pose(&mut rng),
                random_pose(&mut rng),
                random_pose(&mut rng),
            );
            let x = Vector3::new(
                rng.random_range(-0.1..0.1),
                rng.random_range(-0.1..0.1),
                rng.random_range(-0.1..0.1),
            );
            // inverse(inverse(T)) = T
            let ii = a.inverse().inverse();
            assert!((ii.cam_r_model - a.cam_r_model).abs().max() < 1e-12);
            assert!((ii.cam_t_model - a.cam_t_model).norm() < 1e-12);
            // T⁻¹(T(x)) = x, and camera_to_model agrees with the inverse
            assert!((a.inverse().apply(&a.apply(&x)) - x).norm() < 1e-12);
            assert!(
                (a.camera_to_model(&a.apply(&x)) - a.inverse().apply(&a.apply(&x))).norm() < 1e-12
            );
            // relative_to: a⁻¹ ∘ b maps b's model frame into a's
            let (rr, rt) = a.relative_to(&b);
            assert!((rr * x + rt - a.inverse().apply(&b.apply(&x))).norm() < 1e-12);
            // then_in_model: a motion M of the model frame after the inverse
            let m = random_pose(&mut rng);
            let s = a.inverse().then_in_model(&m.cam_r_model, &m.cam_t_model);
            assert!((s.apply(&x) - m.apply(&a.inverse().apply(&x))).norm() < 1e-12);
            // (a ∘ b) ∘ c = a ∘ (b ∘ c) and (a ∘ b)⁻¹ = b⁻¹ ∘ a⁻¹
            let l = a.compose(&b).compose(&c);
            let r = a.compose(&b.compose(&c));
            assert!(
                (l.cam_r_model - r.cam_r_model).abs().max() < 1e-12
                    && (l.cam_t_model - r.cam_t_model).norm() < 1e-12
            );
            let inv = a.compose(&b).inverse();
            let y = inv.apply(&x);
            let y2 = b.inverse().apply(&a.inverse().apply(&x));
            assert!((y - y2).norm() < 1e-12);
            // errors are zero on themselves and symmetric
            assert!(a.rotation_error_deg(&a) < 1e-5 && a.translation_error_m(&a) == 0.0);
            assert!((a.rotation_error_deg(&b) - b.rotation_error_deg(&a)).abs() < 1e-9);
        }
    }

    #[test]
    fn bop_mm_round_trip() {
        let p = pose(0.4);
        let (r, t) = p.to_bop_mm();
        let q = ModelToCamera::from_bop_mm(&r, &t);
        assert!((p.cam_r_model - q.cam_r_model).norm() < 1e-12);
        assert!((p.cam_t_model - q.cam_t_model).norm() < 1e-12);
        let h = ModelToCamera::from_homogeneous(&p.to_homogeneous());
        assert!((h.cam_t_model - p.cam_t_model).norm() < 1e-12);
    }
}
