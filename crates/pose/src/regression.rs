//! Per-point pose candidates of the regression branch (DenseFusion style).
//!
//! Point k predicts a quaternion `q_k = (w, x, y, z)` (normalised here) and a
//! translation offset `o_k`: the candidate is `R_k = R(q_k / ‖q_k‖)`,
//! `t_k = p_k + o_k`, with the standard Hamilton matrix
//! `R = I + 2w[v]ₓ + 2[v]ₓ²`.
//!
//! ```
//! use bipose_pose::regression::regression_candidates;
//! use nalgebra::Vector3;
//! let c = regression_candidates(&[Vector3::new(0.0, 0.0, 1.0)], &[[2.0, 0.0, 0.0, 0.0]], &[Vector3::new(0.0, 0.1, 0.0)]).unwrap();
//! assert!((c[0].cam_r_model - nalgebra::Matrix3::identity()).norm() < 1e-12);
//! assert!((c[0].cam_t_model - Vector3::new(0.0, 0.1, 1.0)).norm() < 1e-12);
//! ```

use bipose_geom::rotation::matrix_from_quat;
use bipose_geom::ModelToCamera;
use nalgebra::Vector3;

use crate::error::PoseError;

/// One candidate per point: `R(q_k/‖q_k‖)`, `t = p_k + o_k`.
///
/// # Shapes
/// `points`, `quats` (w, x, y, z), `offsets`: N each; result: N poses.
///
/// # Errors
/// [`PoseError::LengthMismatch`]; [`PoseError::NonFinite`] for a non-finite or
/// zero quaternion, point or offset.
pub fn regression_candidates(
    points: &[Vector3<f64>],
    quats: &[[f64; 4]],
    offsets: &[Vector3<f64>],
) -> Result<Vec<ModelToCamera>, PoseError> {
    for (what, len) in [
        ("regression: quaternions vs points", quats.len()),
        ("regression: offsets vs points", offsets.len()),
    ] {
        if len != points.len() {
            return Err(PoseError::LengthMismatch {
                what,
                expected: points.len(),
                got: len,
            });
        }
    }
    let mut out = Vec::with_capacity(points.len());
    for (k, ((p, q), o)) in points.iter().zip(quats).zip(offsets).enumerate() {
        let n2: f64 = q.iter().map(|v| v * v).sum();
        if !(n2.is_finite() && n2 > 0.0) {
            return Err(PoseError::NonFinite {
                what: "regression quaternion (zero or non-finite)",
                index: k,
            });
        }
        let t = p + o;
        if !t.iter().all(|v| v.is_finite()) {
            return Err(PoseError::NonFinite {
                what: "regression point + offset",
                index: k,
            });
        }
        out.push(ModelToCamera::new(matrix_from_quat(q), t));
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;
    use bipose_geom::rotation::{quat_from_matrix, random_rotation};
    use rand::SeedableRng;
    use rand_chacha::ChaCha8Rng;

    #[test]
    fn recovers_scaled_quaternions_and_offsets() {
        let mut rng = ChaCha8Rng::seed_from_u64(2);
        let rs: Vec<_> = (0..50).map(|_| random_rotation(&mut rng)).collect();
        let qs: Vec<[f64; 4]> = rs
            .iter()
            .enumerate()
            .map(|(k, r)| {
                let q = quat_from_matrix(r);
                let s = if k % 2 == 0 { 3.0 } else { -0.5 }; // scale and sign do not matter
                [q[0] * s, q[1] * s, q[2] * s, q[3] * s]
            })
            .collect();
        let pts: Vec<_> = (0..50)
            .map(|k| Vector3::new(k as f64 * 0.01, 0.0, 1.0))
            .collect();
        let offs: Vec<_> = (0..50)
            .map(|k| Vector3::new(0.0, -(k as f64) * 0.01, 0.0))
            .collect();
        let c = regression_candidates(&pts, &qs, &offs).unwrap();
        for k in 0..50 {
            assert!((c[k].cam_r_model - rs[k]).norm() < 1e-12);
            assert!((c[k].cam_t_model - (pts[k] + offs[k])).norm() < 1e-15);
        }
    }

    #[test]
    fn errors() {
        let p = vec![Vector3::zeros(); 2];
        assert!(matches!(
            regression_candidates(&p, &[[1.0, 0.0, 0.0, 0.0]], &p),
            Err(PoseError::LengthMismatch {
                expected: 2,
                got: 1,
                ..
            })
        ));
        assert!(matches!(
            regression_candidates(&p, &[[1.0, 0.0, 0.0, 0.0], [0.0; 4]], &p),
            Err(PoseError::NonFinite { index: 1, .. })
        ));
    }
}
