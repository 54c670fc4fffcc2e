//! Rotation and translation errors (bop_toolkit `pose_error.re`, `te`).
//!
//! - `re = acos(clamp((tr(R̂ Rᵀ) − 1) / 2, −1, 1))` in **degrees**;
//! - `te = ‖t̂ − t‖` in **millimetres** (bipose poses are in metres; bop_toolkit works
//!   in the files' millimetres, so the value matches it).
//!
//! ```
//! use bipose_geom::{rotation::axis_angle, ModelToCamera};
//! use bipose_metrics::{re, te};
//! use nalgebra::Vector3;
//! let gt = ModelToCamera::new(axis_angle(&Vector3::x(), 0.3), Vector3::new(0.0, 0.0, 1.0));
//! // 10° more about x and 3 mm along z.
//! let est = ModelToCamera::new(axis_angle(&Vector3::x(), 0.3 + 10f64.to_radians()), Vector3::new(0.0, 0.0, 1.003));
//! assert!((re(&est, &gt) - 10.0).abs() < 1e-9);
//! assert!((te(&est, &gt) - 3.0).abs() < 1e-9);
//! ```

use bipose_geom::ModelToCamera;

/// Rotation error in degrees, `[0, 180]` (NaN for non-finite input).
///
/// # Shapes
/// Two poses in, a scalar out.
pub fn re(est: &ModelToCamera, gt: &ModelToCamera) -> f64 {
    est.rotation_error_deg(gt)
}

/// Translation error in millimetres.
///
/// # Shapes
/// Two poses in (t in metres), a scalar out (mm).
pub fn te(est: &ModelToCamera, gt: &ModelToCamera) -> f64 {
    est.translation_error_m(gt) * 1000.0
}

#[cfg(test)]
mod tests {
    use super::*;
    use bipose_geom::rotation::random_rotation;
    use nalgebra::Vector3;
    use rand::SeedableRng;
    use rand_chacha::ChaCha8Rng;

    #[test]
    fn errors_vanish_on_equal_poses_and_are_symmetric() {
        let mut rng = ChaCha8Rng::seed_from_u64(51);
        for _ in 0..500 {
            let a = ModelToCamera::new(random_rotation(&mut rng), Vector3::new(0.1, -0.2, 0.9));
            let b = ModelToCamera::new(random_rotation(&mut rng), Vector3::new(0.1, -0.2, 0.95));
            assert!(re(&a, &a) < 1e-5 && te(&a, &a) == 0.0);
            assert!((re(&a, &b) - re(&b, &a)).abs() < 1e-9);
            assert!((0.0..=180.0).contains(&re(&a, &b)));
            assert!((te(&a, &b) - 50.0).abs() < 1e-9);
        }
    }
}
