//! Weighted Kabsch / Umeyama rigid alignment (no scale).
//!
//! Find `(R, t)` minimising `Σ_k w_k ‖R·s_k + t − d_k‖²`. With weighted
//! centroids `s̄ = Σ w s / Σ w`, `d̄` likewise, the cross-covariance
//! `H = Σ w_k (s_k − s̄)(d_k − d̄)ᵀ = U Σ Vᵀ` gives
//! `R = V·diag(1, 1, sign det(V Uᵀ))·Uᵀ` (the determinant fix prevents a
//! reflection) and `t = d̄ − R s̄`.
//!
//! ```
//! use bipose_pose::kabsch::kabsch;
//! use nalgebra::{Rotation3, Vector3};
//! let r = *Rotation3::from_euler_angles(0.3, -0.2, 1.0).matrix();
//! let src = vec![Vector3::new(0.0, 0.0, 0.0), Vector3::new(1.0, 0.0, 0.0), Vector3::new(0.0, 1.0, 0.0), Vector3::new(0.0, 0.0, 1.0)];
//! let dst: Vec<_> = src.iter().map(|s| r * s + Vector3::new(0.1, 0.2, 0.3)).collect();
//! let t = kabsch(&src, &dst, None).unwrap();
//! assert!((t.cam_r_model - r).norm() < 1e-9);
//! ```

use bipose_geom::ModelToCamera;
use nalgebra::{Matrix3, Vector3};

use crate::error::PoseError;

/// Second / first singular value below which the points are treated as collinear.
const RANK_TOL: f64 = 1e-10;

/// The rigid transform (model = `src` → camera = `dst`) that best aligns
/// `src` onto `dst` in weighted least squares.
///
/// # Shapes
/// `src`, `dst`: N ≥ 3 points; `weights`: N non-negative values (None = all 1).
///
/// # Errors
/// [`PoseError::LengthMismatch`], [`PoseError::TooFew`] (N < 3),
/// [`PoseError::NonFinite`], [`PoseError::BadWeights`], and
/// [`PoseError::Degenerate`] when the weighted points are (nearly) collinear.
pub fn kabsch(
    src: &[Vector3<f64>],
    dst: &[Vector3<f64>],
    weights: Option<&[f64]>,
) -> Result<ModelToCamera, PoseError> {
    let n = src.len();
    if dst.len() != n {
        return Err(PoseError::LengthMismatch {
            what: "kabsch: dst vs src",
            expected: n,
            got: dst.len(),
        });
    }
    if n < 3 {
        return Err(PoseError::TooFew {
            what: "kabsch points",
            needed: 3,
            got: n,
        });
    }
    if let Some(w) = weights {
        if w.len() != n {
            return Err(PoseError::LengthMismatch {
                what: "kabsch: weights vs src",
                expected: n,
                got: w.len(),
            });
        }
        if let Some(k) = w.iter().position(|v| !v.is_finite() || *v < 0.0) {
            return Err(PoseError::BadWeights {
                detail: format!("weight {k} is {}", w[k]),
            });
        }
    }
    for (what, a) in [("kabsch src", src), ("kabsch dst", dst)] {
        if let Some(index) = a.iter().position(|p| !p.iter().all(|v| v.is_finite())) {
            return Err(PoseError::NonFinite { what, index });
        }
    }
    let w = |k: usize| weights.map_or(1.0, |w| w[k]);
    let wsum: f64 = (0..n).map(w).sum();
    if wsum.is_nan() || wsum <= 0.0 {
        return Err(PoseError::BadWeights {
            detail: format!("weights sum to {wsum}"),
        });
    }
    let cs = (0..n).map(|k| src[k] * w(k)).sum::<Vector3<f64>>() / wsum;
    let cd = (0..n).map(|k| dst[k] * w(k)).sum::<Vector3<f64>>() / wsum;
    let mut h = Matrix3::zeros();
    for k in 0..n {
        h += (src[k] - cs) * (dst[k] - cd).transpose() * w(k);
    }
    let svd = h.svd(true, true);
    let (Some(u), Some(vt)) = (svd.u, svd.v_t) else {
        return Err(PoseError::Degenerate {
            what: "kabsch",
            detail: "SVD did not converge".into(),
        });
    };
    let mut sv: Vec<f64> = svd.singular_values.iter().copied().collect();
    sv.sort_by(|a, b| b.total_cmp(a));
    if sv[1].is_nan() || sv[1] <= RANK_TOL * sv[0] {
        return Err(PoseError::Degenerate {
            what: "kabsch",
            detail: format!("points (nearly) collinear: singular values {sv:?}"),
        });
    }
    let v = vt.transpose();
    let d = (v * u.transpose()).determinant();
    let fix = Matrix3::from_diagonal(&Vector3::new(1.0, 1.0, if d < 0.0 { -1.0 } else { 1.0 }));
    let r = v * fix * u.transpose();
    Ok(ModelToCamera::new(r, cd - r * cs))
}

#[cfg(test)]
mod tests {
    use super::*;
    use approx::assert_abs_diff_eq;
    use bipose_geom::rotation::{random_rotation, rotation_error_deg};
    use rand::{Rng, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    #[test]
    fn recovers_random_poses() {
        let mut rng = ChaCha8Rng::seed_from_u64(4);
        let mut worst: f64 = 0.0;
        for case in 0..2000 {
            let gt = ModelToCamera::new(
                random_rotation(&mut rng),
                Vector3::new(rng.random(), rng.random(), 1.0),
            );
            let n = 3 + case % 20;
            let src: Vec<_> = (0..n)
                .map(|_| bipose_testkit::random_centered(&mut rng) * 0.2)
                .collect();
            let dst: Vec<_> = src.iter().map(|s| gt.apply(s)).collect();
            let est = kabsch(&src, &dst, None).unwrap();
            worst = worst
                .max((est.cam_r_model - gt.cam_r_model).norm())
                .max((est.cam_t_model - gt.cam_t_model).norm());
            assert_abs_diff_eq!(est.cam_r_model.determinant(), 1.0, epsilon = 1e-9);
        }
        assert!(worst < 1e-9, "worst {worst}");
    }

    #[test]
    fn weights_ignore_outliers_and_planar_works() {
        let mut rng = ChaCha8Rng::seed_from_u64(5);
        let gt = ModelToCamera::new(random_rotation(&mut rng), Vector3::new(0.0, 0.1, 0.9));
        // Planar source (z = 0): rank 2, still determined thanks to the determinant fix.
        let src: Vec<_> = (0..30)
            .map(|k| Vector3::new((k % 6) as f64 * 0.01, (k / 6) as f64 * 0.01, 0.0))
            .collect();
        let mut dst: Vec<_> = src.iter().map(|s| gt.apply(s)).collect();
        let mut w = vec![1.0; 30];
        for k in [3, 17, 22] {
            dst[k] += Vector3::new(0.3, -0.2, 0.5);
            w[k] = 0.0;
        }
        let est = kabsch(&src, &dst, Some(&w)).unwrap();
        assert!(rotation_error_deg(&est.cam_r_model, &gt.cam_r_model) < 1e-6);
        assert!((est.cam_t_model - gt.cam_t_model).norm() < 1e-9);
        let unweighted = kabsch(&src, &dst, None).unwrap();
        assert!((unweighted.cam_t_model - gt.cam_t_model).norm() > 1e-3);
    }

    #[test]
    fn errors() {
        let p = vec![
            Vector3::new(0.0, 0.0, 0.0),
            Vector3::new(1.0, 0.0, 0.0),
            Vector3::new(2.0, 0.0, 0.0),
        ];
        assert!(matches!(
            kabsch(&p, &p, None),
            Err(PoseError::Degenerate { .. })
        ));
        assert!(matches!(
            kabsch(&p[..2], &p[..2], None),
            Err(PoseError::TooFew { .. })
        ));
        assert!(matches!(
            kabsch(&p, &p[..2], None),
            Err(PoseError::LengthMismatch { .. })
        ));
        assert!(matches!(
            kabsch(&p, &p, Some(&[1.0, -1.0, 1.0])),
            Err(PoseError::BadWeights { .. })
        ));
        assert!(matches!(
            kabsch(&p, &p, Some(&[0.0, 0.0, 0.0])),
            Err(PoseError::BadWeights { .. })
        ));
        let mut q = p.clone();
        q[0].x = f64::NAN;
        assert!(matches!(
            kabsch(&q, &p, None),
            Err(PoseError::NonFinite { index: 0, .. })
        ));
    }
}
