//! Property tests (proptest, 64 cases each): the point pair feature of two oriented
//! points is invariant under a rigid motion applied to both points.

#![allow(clippy::unwrap_used)]

use bipose_geom::rotation::axis_angle;
use bipose_ppf::target::pair_feature;
use nalgebra::Vector3;
use proptest::prelude::*;

fn vec3(r: f64) -> impl Strategy<Value = Vector3<f64>> {
    (-r..r, -r..r, -r..r).prop_map(|(x, y, z)| Vector3::new(x, y, z))
}

/// A normal that is not close to zero (the feature treats a zero normal specially).
fn normal() -> impl Strategy<Value = Vector3<f64>> {
    vec3(1.0).prop_filter("normal too short", |n| n.norm() > 0.1)
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(64))]

    #[test]
    fn pair_feature_is_invariant_under_a_rigid_motion(
        x_i in vec3(0.1),
        offset in vec3(0.1).prop_filter("coincident pair", |o| o.norm() > 1e-3),
        n_i in normal(),
        n_j in normal(),
        axis in normal(),
        angle in 0.0..std::f64::consts::PI,
        t in vec3(1.0),
        unoriented in any::<bool>(),
    ) {
        let x_j = x_i + offset;
        let r = axis_angle(&axis, angle);
        let a = pair_feature(&x_i, &n_i, &x_j, &n_j, unoriented);
        let b = pair_feature(&(r * x_i + t), &(r * n_i), &(r * x_j + t), &(r * n_j), unoriented);
        // Distances are exact to rounding; the angles go through acos, whose slope is
        // unbounded at ±1, hence the looser angle tolerance.
        prop_assert!((a.d - b.d).abs() < 1e-12, "d {} vs {}", a.d, b.d);
        prop_assert!((a.theta_d - b.theta_d).abs() < 1e-6, "θd {} vs {}", a.theta_d, b.theta_d);
        prop_assert!((a.theta - b.theta).abs() < 1e-6, "θ {} vs {}", a.theta, b.theta);
    }
}
