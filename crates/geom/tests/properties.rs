//! Property tests (proptest, 64 cases each) of the pose and rotation identities:
//! `inverse(inverse(T)) = T`, `T⁻¹ ∘ T = id`, and the quaternion ↔ matrix round trips.

use approx::assert_abs_diff_eq;
use bipose_geom::rotation::{axis_angle, matrix_from_quat, quat_from_matrix};
use bipose_geom::ModelToCamera;
use nalgebra::{Matrix3, Vector3};
use proptest::prelude::*;

fn vec3(r: f64) -> impl Strategy<Value = Vector3<f64>> {
    (-r..r, -r..r, -r..r).prop_map(|(x, y, z)| Vector3::new(x, y, z))
}

/// A rotation about an arbitrary axis by an angle in [0, π].
fn rotation() -> impl Strategy<Value = Matrix3<f64>> {
    (
        vec3(1.0).prop_filter("axis too short", |a| a.norm() > 0.1),
        0.0..=std::f64::consts::PI,
    )
        .prop_map(|(axis, angle)| axis_angle(&axis, angle))
}

fn pose() -> impl Strategy<Value = ModelToCamera> {
    (rotation(), vec3(2.0)).prop_map(|(r, t)| ModelToCamera::new(r, t))
}

/// A non-degenerate quaternion (any scale; the functions normalise).
fn quaternion() -> impl Strategy<Value = [f64; 4]> {
    (-1.0..1.0f64, -1.0..1.0f64, -1.0..1.0f64, -1.0..1.0f64)
        .prop_map(|(w, x, y, z)| [w, x, y, z])
        .prop_filter("quaternion too short", |q| {
            q.iter().map(|v| v * v).sum::<f64>() > 0.01
        })
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(64))]

    #[test]
    fn inverse_of_inverse_is_the_pose(t in pose()) {
        let ii = t.inverse().inverse();
        assert_abs_diff_eq!(ii.cam_r_model, t.cam_r_model, epsilon = 1e-12);
        assert_abs_diff_eq!(ii.cam_t_model, t.cam_t_model, epsilon = 1e-12);
        // T⁻¹ ∘ T = id: the relative transform of T to itself.
        let (r, tr) = t.relative_to(&t);
        assert_abs_diff_eq!(r, Matrix3::identity(), epsilon = 1e-12);
        assert_abs_diff_eq!(tr, Vector3::zeros(), epsilon = 1e-12);
        let x = Vector3::new(0.01, -0.02, 0.03);
        assert_abs_diff_eq!(t.inverse().apply(&t.apply(&x)), x, epsilon = 1e-12);
    }

    #[test]
    fn matrix_to_quaternion_and_back_is_the_matrix(r in rotation()) {
        let q = quat_from_matrix(&r);
        prop_assert!(q[0] >= 0.0, "w < 0: {:?}", q);
        assert_abs_diff_eq!(q.iter().map(|v| v * v).sum::<f64>(), 1.0, epsilon = 1e-12);
        assert_abs_diff_eq!(matrix_from_quat(&q), r, epsilon = 1e-12);
    }

    #[test]
    fn quaternion_to_matrix_and_back_is_the_unit_quaternion_up_to_sign(q in quaternion()) {
        let norm = q.iter().map(|v| v * v).sum::<f64>().sqrt();
        // The representative with w ≥ 0 (for w = 0 both signs are the same rotation).
        let s = if q[0] < 0.0 { -1.0 / norm } else { 1.0 / norm };
        let unit = q.map(|v| v * s);
        let back = quat_from_matrix(&matrix_from_quat(&q));
        let same = |a: &[f64; 4], b: &[f64; 4]| a.iter().zip(b).all(|(x, y)| (x - y).abs() < 1e-9);
        let neg = unit.map(|v| -v);
        prop_assert!(
            same(&back, &unit) || (unit[0].abs() < 1e-9 && same(&back, &neg)),
            "{:?} → {:?}, want {:?}", q, back, unit
        );
    }
}
