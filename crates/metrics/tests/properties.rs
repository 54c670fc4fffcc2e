//! Property tests (proptest, 64 cases each) of the pose distances:
//! `add(T, T) = adi(T, T) = 0`, and ADD-S never exceeds ADD (the nearest model point is at
//! most as far as the corresponding one).

use bipose_geom::rotation::axis_angle;
use bipose_geom::ModelToCamera;
use bipose_metrics::{add, adi, adi_brute_force};
use nalgebra::Vector3;
use proptest::prelude::*;

fn vec3(r: f64) -> impl Strategy<Value = Vector3<f64>> {
    (-r..r, -r..r, -r..r).prop_map(|(x, y, z)| Vector3::new(x, y, z))
}

/// A pose with an arbitrary rotation (axis, angle) and a translation in front of the camera.
fn pose() -> impl Strategy<Value = ModelToCamera> {
    (
        vec3(1.0).prop_filter("axis too short", |a| a.norm() > 0.1),
        0.0..std::f64::consts::PI,
        vec3(0.3),
        0.3..2.0f64,
    )
        .prop_map(|(axis, angle, t, z)| {
            ModelToCamera::new(axis_angle(&axis, angle), t + Vector3::new(0.0, 0.0, z))
        })
}

/// A model point set of object size (within 10 cm of the origin).
fn points() -> impl Strategy<Value = Vec<Vector3<f64>>> {
    prop::collection::vec(vec3(0.1), 1..200)
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(64))]

    #[test]
    fn distances_of_a_pose_to_itself_are_zero(t in pose(), pts in points()) {
        prop_assert_eq!(add(&t, &t, &pts), 0.0);
        prop_assert_eq!(adi(&t, &t, &pts), 0.0);
    }

    #[test]
    fn add_s_is_at_most_add(est in pose(), gt in pose(), pts in points()) {
        let (a, s) = (add(&est, &gt, &pts), adi(&est, &gt, &pts));
        prop_assert!(s <= a + 1e-12, "ADD-S {} > ADD {}", s, a);
        // The KD-tree search is exact: same value as brute force.
        let b = adi_brute_force(&est, &gt, &pts);
        approx::assert_abs_diff_eq!(s, b, epsilon = 1e-12);
    }
}
