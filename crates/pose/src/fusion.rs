//! Fusing many pose candidates into one pose.
//!
//! Translations are always the arithmetic mean `t̄ = (1/M) Σ t_m` of the
//! candidates used. Rotations, by [`Fusion`]:
//!
//! - `Mean`: the element-wise mean `R̄ = (1/M) Σ R_m` (BiCo-Net,
//!   paper-literal; **not** a rotation in general);
//! - `MeanSo3`: `R̄` projected onto SO(3), `U·diag(1, 1, det(U Vᵀ))·Vᵀ` from the
//!   SVD `R̄ = U Σ Vᵀ` (the chordal L2 mean);
//! - `QuaternionMarkley`: the unit eigenvector of the largest eigenvalue of
//!   `Σ q_m q_mᵀ` (4×4), sign-invariant in `q` (Markley et al. 2007);
//! - `Cluster { angle_deg }`: for symmetric objects, whose candidates spread
//!   over several equivalent modes. Each candidate's neighbours are those
//!   within `angle_deg` of it (angle of `R_a R_bᵀ`, tested on quaternions as
//!   `|q_a·q_b| ≥ cos(angle/2)`); the candidate with the most
//!   neighbours (lowest index on ties) seeds the cluster, its neighbours form
//!   it, and the cluster is fused with `MeanSo3`.
//!
//! ```
//! use bipose_geom::ModelToCamera;
//! use bipose_pose::fusion::{fuse, Fusion};
//! use nalgebra::{Rotation3, Vector3};
//! let a = ModelToCamera::new(*Rotation3::from_euler_angles(0.0, 0.0, 0.1).matrix(), Vector3::new(0.0, 0.0, 1.0));
//! let b = ModelToCamera::new(*Rotation3::from_euler_angles(0.0, 0.0, -0.1).matrix(), Vector3::new(0.0, 0.0, 1.2));
//! let f = fuse(&[a, b], &Fusion::MeanSo3).unwrap();
//! assert!((f.pose.cam_r_model - nalgebra::Matrix3::identity()).norm() < 1e-12);
//! assert!((f.pose.cam_t_model.z - 1.1).abs() < 1e-12);
//! ```

use bipose_geom::rotation::{
    matrix_from_quat, nearest_rotation, quat_from_matrix, rotation_error_deg,
};
use bipose_geom::ModelToCamera;
use nalgebra::{Matrix3, Matrix4, SymmetricEigen, Vector3, Vector4};
use rayon::prelude::*;

use crate::error::PoseError;

/// How to fuse rotation candidates.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Fusion {
    /// Element-wise mean of the matrices (paper-literal; not a rotation).
    Mean,
    /// The mean projected onto SO(3) by the SVD.
    MeanSo3,
    /// Markley's quaternion average (largest eigenvector of Σ q qᵀ).
    QuaternionMarkley,
    /// Keep the densest cluster (neighbours within `angle_deg`), then `MeanSo3`.
    Cluster {
        /// Neighbourhood angle, degrees (> 0).
        angle_deg: f64,
    },
}

/// Result of [`fuse`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FusionOutcome {
    /// The fused pose (for `Fusion::Mean` the rotation part is the raw mean matrix).
    pub pose: ModelToCamera,
    /// How many candidates entered the average (all, or the cluster size).
    pub num_used: usize,
    /// Mean angle (degrees) between the used candidates and the fused
    /// rotation (its SO(3) projection for `Mean`; NaN if that fails).
    pub spread_deg: f64,
}

fn mean_translation(c: &[&ModelToCamera]) -> Vector3<f64> {
    c.iter().map(|p| p.cam_t_model).sum::<Vector3<f64>>() / c.len() as f64
}

fn mean_rotation(c: &[&ModelToCamera]) -> Matrix3<f64> {
    c.iter().map(|p| p.cam_r_model).sum::<Matrix3<f64>>() / c.len() as f64
}

fn so3_mean(c: &[&ModelToCamera]) -> Result<Matrix3<f64>, PoseError> {
    nearest_rotation(&mean_rotation(c)).ok_or(PoseError::Degenerate {
        what: "fusion: SO(3) projection",
        detail: "SVD of the mean rotation failed".into(),
    })
}

fn markley(c: &[&ModelToCamera]) -> Result<Matrix3<f64>, PoseError> {
    let mut m = Matrix4::zeros();
    for p in c {
        let q = Vector4::from(quat_from_matrix(&p.cam_r_model));
        m += q * q.transpose();
    }
    let eig = SymmetricEigen::new(m);
    let k = eig.eigenvalues.imax();
    let v = eig.eigenvectors.column(k);
    let q = [v[0], v[1], v[2], v[3]];
    if !q.iter().all(|x| x.is_finite()) {
        return Err(PoseError::Degenerate {
            what: "fusion: Markley average",
            detail: "non-finite eigenvector".into(),
        });
    }
    Ok(matrix_from_quat(&q))
}

fn cluster_members(c: &[ModelToCamera], angle_deg: f64) -> Vec<usize> {
    // For unit quaternions the relative angle θ satisfies |q_a·q_b| = cos(θ/2),
    // so "within the threshold" is |q_a·q_b| ≥ cos(θ_max/2) (sign-invariant).
    let min_dot = (0.5 * angle_deg.to_radians()).cos();
    let qs: Vec<[f64; 4]> = c.iter().map(|p| quat_from_matrix(&p.cam_r_model)).collect();
    let near = |a: &[f64; 4], b: &[f64; 4]| {
        (a[0] * b[0] + a[1] * b[1] + a[2] * b[2] + a[3] * b[3]).abs() >= min_dot
    };
    let counts: Vec<usize> = qs
        .par_iter()
        .map(|a| qs.iter().filter(|b| near(a, b)).count())
        .collect();
    let mut seed = 0;
    for (k, &cnt) in counts.iter().enumerate() {
        if cnt > counts[seed] {
            seed = k;
        }
    }
    (0..c.len()).filter(|&k| near(&qs[seed], &qs[k])).collect()
}

/// Fuses pose candidates into one pose.
///
/// # Shapes
/// `cands`: M ≥ 1 poses; result: one pose plus diagnostics.
///
/// # Errors
/// [`PoseError::TooFew`] (empty), [`PoseError::NonFinite`],
/// [`PoseError::InvalidParam`] (cluster angle not in (0, 180]) and
/// [`PoseError::Degenerate`] when an SVD/eigen decomposition fails.
pub fn fuse(cands: &[ModelToCamera], f: &Fusion) -> Result<FusionOutcome, PoseError> {
    if cands.is_empty() {
        return Err(PoseError::TooFew {
            what: "fusion candidates",
            needed: 1,
            got: 0,
        });
    }
    if let Some(index) = cands.iter().position(|p| !p.is_finite()) {
        return Err(PoseError::NonFinite {
            what: "fusion candidate",
            index,
        });
    }
    let all: Vec<&ModelToCamera> = cands.iter().collect();
    let (used, r): (Vec<&ModelToCamera>, Matrix3<f64>) = match *f {
        Fusion::Mean => {
            let r = mean_rotation(&all);
            (all, r)
        }
        Fusion::MeanSo3 => {
            let r = so3_mean(&all)?;
            (all, r)
        }
        Fusion::QuaternionMarkley => {
            let r = markley(&all)?;
            (all, r)
        }
        Fusion::Cluster { angle_deg } => {
            if !(angle_deg > 0.0 && angle_deg <= 180.0) {
                return Err(PoseError::InvalidParam {
                    what: "fusion cluster angle_deg",
                    value: angle_deg,
                });
            }
            let members: Vec<&ModelToCamera> = cluster_members(cands, angle_deg)
                .into_iter()
                .map(|k| &cands[k])
                .collect();
            let r = so3_mean(&members)?;
            (members, r)
        }
    };
    let t = mean_translation(&used);
    let r_rot = if matches!(f, Fusion::Mean) {
        nearest_rotation(&r)
    } else {
        Some(r)
    };
    let spread_deg = match r_rot {
        Some(rr) => {
            used.iter()
                .map(|p| rotation_error_deg(&p.cam_r_model, &rr))
                .sum::<f64>()
                / used.len() as f64
        }
        None => f64::NAN,
    };
    Ok(FusionOutcome {
        pose: ModelToCamera::new(r, t),
        num_used: used.len(),
        spread_deg,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use bipose_geom::rotation::{axis_angle, random_rotation};
    use rand::{Rng, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    fn is_rotation(r: &Matrix3<f64>) -> bool {
        (r.transpose() * r - Matrix3::identity()).norm() < 1e-9
            && approx::abs_diff_eq!(r.determinant(), 1.0, epsilon = 1e-9)
    }

    fn perturb(rng: &mut ChaCha8Rng, p: &ModelToCamera, deg: f64, m: f64) -> ModelToCamera {
        let axis = bipose_testkit::random_centered(rng);
        let dr = axis_angle(&axis, (rng.random::<f64>() * deg).to_radians());
        let dt = bipose_testkit::random_centered(rng) * m;
        ModelToCamera::new(dr * p.cam_r_model, p.cam_t_model + dt)
    }

    const ALL: [Fusion; 4] = [
        Fusion::Mean,
        Fusion::MeanSo3,
        Fusion::QuaternionMarkley,
        Fusion::Cluster { angle_deg: 10.0 },
    ];

    #[test]
    fn identical_candidates_return_that_candidate() {
        let mut rng = ChaCha8Rng::seed_from_u64(6);
        for _ in 0..500 {
            let p = ModelToCamera::new(
                random_rotation(&mut rng),
                Vector3::new(rng.random(), rng.random(), 1.0),
            );
            let c = vec![p; 1 + rng.random_range(0..7)];
            for f in ALL {
                let o = fuse(&c, &f).unwrap();
                assert!((o.pose.cam_r_model - p.cam_r_model).norm() < 1e-9, "{f:?}");
                assert!((o.pose.cam_t_model - p.cam_t_model).norm() < 1e-12);
                assert_eq!(o.num_used, c.len());
                assert!(o.spread_deg < 1e-4);
            }
        }
    }

    #[test]
    fn so3_projection_is_a_rotation_and_plain_mean_is_not() {
        let mut rng = ChaCha8Rng::seed_from_u64(7);
        let mut mean_not_rotation = 0;
        for _ in 0..500 {
            let c: Vec<_> = (0..10)
                .map(|_| ModelToCamera::new(random_rotation(&mut rng), Vector3::zeros()))
                .collect();
            for f in [
                Fusion::MeanSo3,
                Fusion::QuaternionMarkley,
                Fusion::Cluster { angle_deg: 180.0 },
            ] {
                assert!(
                    is_rotation(&fuse(&c, &f).unwrap().pose.cam_r_model),
                    "{f:?}"
                );
            }
            if !is_rotation(&fuse(&c, &Fusion::Mean).unwrap().pose.cam_r_model) {
                mean_not_rotation += 1;
            }
        }
        assert_eq!(mean_not_rotation, 500);
    }

    #[test]
    fn averages_agree_for_concentrated_candidates() {
        let mut rng = ChaCha8Rng::seed_from_u64(8);
        let gt = ModelToCamera::new(random_rotation(&mut rng), Vector3::new(0.0, 0.0, 1.0));
        let c: Vec<_> = (0..400)
            .map(|_| perturb(&mut rng, &gt, 5.0, 0.01))
            .collect();
        for f in ALL {
            let o = fuse(&c, &f).unwrap();
            let rr = nearest_rotation(&o.pose.cam_r_model).unwrap();
            assert!(rotation_error_deg(&rr, &gt.cam_r_model) < 0.5, "{f:?}");
            assert!((o.pose.cam_t_model - gt.cam_t_model).norm() < 2e-3);
        }
    }

    #[test]
    fn cluster_picks_dominant_symmetric_mode() {
        let mut rng = ChaCha8Rng::seed_from_u64(9);
        let gt = ModelToCamera::new(random_rotation(&mut rng), Vector3::new(0.0, 0.0, 1.0));
        // A 4-fold symmetric object: a second mode rotated by 90° about the model z axis.
        // (A 180° mode would cancel in the projected mean: 0.6·I + 0.4·R_z(π) projects to I.)
        let flip = ModelToCamera::new(
            gt.cam_r_model * axis_angle(&Vector3::z(), std::f64::consts::FRAC_PI_2),
            gt.cam_t_model,
        );
        let mut c: Vec<_> = (0..60)
            .map(|_| perturb(&mut rng, &gt, 3.0, 0.005))
            .collect();
        c.extend((0..40).map(|_| perturb(&mut rng, &flip, 3.0, 0.005)));
        let o = fuse(&c, &Fusion::Cluster { angle_deg: 10.0 }).unwrap();
        assert_eq!(o.num_used, 60);
        assert!(rotation_error_deg(&o.pose.cam_r_model, &gt.cam_r_model) < 1.0);
        let m = fuse(&c, &Fusion::MeanSo3).unwrap();
        assert!(rotation_error_deg(&m.pose.cam_r_model, &gt.cam_r_model) > 20.0);
    }

    #[test]
    fn errors() {
        assert!(matches!(
            fuse(&[], &Fusion::Mean),
            Err(PoseError::TooFew { .. })
        ));
        let mut p = ModelToCamera::identity();
        p.cam_r_model[(1, 1)] = f64::NAN;
        assert!(matches!(
            fuse(&[ModelToCamera::identity(), p], &Fusion::MeanSo3),
            Err(PoseError::NonFinite { index: 1, .. })
        ));
        for a in [0.0, -3.0, f64::NAN, 200.0] {
            assert!(matches!(
                fuse(
                    &[ModelToCamera::identity()],
                    &Fusion::Cluster { angle_deg: a }
                ),
                Err(PoseError::InvalidParam { .. })
            ));
        }
    }
}
