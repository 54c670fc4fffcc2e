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
//!   it, and the cluster is fused with `MeanSo3`;
//! - `BestResidual { top_k, angle_deg }`: every candidate scored by one common residual
//!   ([`FitSet`], the scene's fit to the model, which depends on no prediction); the `top_k` of
//!   lowest residual (ties by index) are kept, those within `angle_deg` of the best one fused with
//!   `MeanSo3`. It needs the fit set: [`fuse_with_fit`].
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
use crate::scoring::{ranking, FitSet};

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
    /// Keep the `top_k` candidates of lowest [`FitSet::residual`], then those within `angle_deg`
    /// of the best one, then `MeanSo3` ([`fuse_with_fit`]).
    BestResidual {
        /// Candidates kept by the residual (0 counts as 1).
        top_k: usize,
        /// Angle to the best candidate, degrees.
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

/// Fuses pose candidates into one pose, with the fit set that `Fusion::BestResidual` scores
/// them by (the other rules ignore it).
///
/// # Shapes
/// `cands`: M ≥ 1 poses; result: one pose plus diagnostics.
///
/// # Errors
/// Those of [`fuse`]; [`PoseError::NoFitSet`] for `BestResidual` without `fit`.
pub fn fuse_with_fit(
    cands: &[ModelToCamera],
    f: &Fusion,
    fit: Option<&FitSet>,
) -> Result<FusionOutcome, PoseError> {
    match *f {
        Fusion::BestResidual { top_k, angle_deg } => {
            let fit = fit.ok_or(PoseError::NoFitSet {
                what: "fusion best_residual",
            })?;
            fuse_best_residual(cands, fit, top_k, angle_deg)
        }
        _ => fuse(cands, f),
    }
}

/// `Fusion::BestResidual`: the `top_k` candidates of lowest [`FitSet::residual`] (ties by index),
/// those within `angle_deg` of the best one fused with `MeanSo3`. Non-finite candidates score
/// the truncation; one that is kept fails the fusion.
///
/// # Errors
/// [`PoseError::TooFew`] (no candidates) and those of [`fuse`] on the kept ones.
pub fn fuse_best_residual(
    cands: &[ModelToCamera],
    fit: &FitSet,
    top_k: usize,
    angle_deg: f64,
) -> Result<FusionOutcome, PoseError> {
    fuse_ranked(cands, &fit.residuals(cands), top_k, angle_deg)
}

/// [`fuse_best_residual`] with the candidates' residuals already computed (`residuals[k]` of
/// `cands[k]`, e.g. a slice of one [`FitSet::residuals`] call over several candidate sets): the
/// same pose.
///
/// # Errors
/// [`PoseError::TooFew`] (no candidates), [`PoseError::LengthMismatch`] (`residuals` not one per
/// candidate) and those of [`fuse`] on the kept ones.
pub fn fuse_ranked(
    cands: &[ModelToCamera],
    residuals: &[f64],
    top_k: usize,
    angle_deg: f64,
) -> Result<FusionOutcome, PoseError> {
    if cands.is_empty() {
        return Err(PoseError::TooFew {
            what: "fusion candidates",
            needed: 1,
            got: 0,
        });
    }
    if residuals.len() != cands.len() {
        return Err(PoseError::LengthMismatch {
            what: "fusion residuals",
            expected: cands.len(),
            got: residuals.len(),
        });
    }
    let order = ranking(residuals);
    let best = cands[order[0]];
    let kept: Vec<ModelToCamera> = order
        .iter()
        .take(top_k.max(1))
        .map(|&k| cands[k])
        .filter(|p| rotation_error_deg(&p.cam_r_model, &best.cam_r_model) <= angle_deg)
        .collect();
    fuse(&kept, &Fusion::MeanSo3)
}

/// Fuses pose candidates into one pose.
///
/// # Shapes
/// `cands`: M ≥ 1 poses; result: one pose plus diagnostics.
///
/// # Errors
/// [`PoseError::TooFew`] (empty), [`PoseError::NonFinite`],
/// [`PoseError::InvalidParam`] (cluster angle not in (0, 180]),
/// [`PoseError::Degenerate`] when an SVD/eigen decomposition fails, and
/// [`PoseError::NoFitSet`] for `BestResidual` (use [`fuse_with_fit`]).
pub fn fuse(cands: &[ModelToCamera], f: &Fusion) -> Result<FusionOutcome, PoseError> {
    if matches!(f, Fusion::BestResidual { .. }) {
        return Err(PoseError::NoFitSet {
            what: "fusion best_residual",
        });
    }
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
        Fusion::BestResidual { .. } => {
            return Err(PoseError::NoFitSet {
                what: "fusion best_residual",
            })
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
    fn best_residual_keeps_the_candidates_that_fit_the_scene() {
        let model: Vec<Vector3<f64>> = (0..80)
            .map(|k| {
                let a = k as f64 * 0.37;
                Vector3::new(
                    0.05 * a.cos(),
                    0.03 * (1.3 * a).sin(),
                    0.02 * (0.7 * a).cos() + 0.001 * k as f64,
                )
            })
            .collect();
        let p = ModelToCamera::new(
            *nalgebra::Rotation3::from_euler_angles(0.3, -0.8, 1.9).matrix(),
            Vector3::new(0.01, -0.02, 0.03),
        );
        let scene: Vec<_> = model.iter().map(|m| p.apply(m)).collect();
        let fit = FitSet::new(&scene, &model, 0.01).unwrap();
        assert!(fit.residual(&p) < 1e-9);
        let far = ModelToCamera::new(
            *nalgebra::Rotation3::from_euler_angles(2.0, 0.0, 0.0).matrix(),
            p.cam_t_model,
        );
        assert!(fit.residual(&far) > 1e-3);
        // Many bad candidates, a few good: the mean would be off, best_residual is not.
        let mut c = vec![far; 30];
        let near = ModelToCamera::new(
            p.cam_r_model * nalgebra::Rotation3::from_euler_angles(0.0, 0.0, 0.01).matrix(),
            p.cam_t_model,
        );
        c.extend([p, near, p]);
        let f = Fusion::BestResidual {
            top_k: 10,
            angle_deg: 10.0,
        };
        let out = fuse_with_fit(&c, &f, Some(&fit)).unwrap();
        assert_eq!(out, fuse_best_residual(&c, &fit, 10, 10.0).unwrap());
        // With the residuals given, a slice of them for a slice of the candidates: the same.
        let res = fit.residuals(&c);
        assert_eq!(out, fuse_ranked(&c, &res, 10, 10.0).unwrap());
        assert_eq!(
            fuse_ranked(&c[20..], &res[20..], 10, 10.0).unwrap(),
            fuse_best_residual(&c[20..], &fit, 10, 10.0).unwrap()
        );
        assert!(matches!(
            fuse_ranked(&c, &res[1..], 10, 10.0),
            Err(PoseError::LengthMismatch { .. })
        ));
        assert!(matches!(
            fuse_ranked(&[], &[], 10, 10.0),
            Err(PoseError::TooFew { .. })
        ));
        assert_eq!(out.num_used, 3);
        assert!(rotation_error_deg(&out.pose.cam_r_model, &p.cam_r_model) < 0.5);
        let mean = fuse(&c, &Fusion::MeanSo3).unwrap();
        assert!(rotation_error_deg(&mean.pose.cam_r_model, &p.cam_r_model) > 30.0);
        // Without the fit set, or without candidates, it is an error.
        assert!(matches!(fuse(&c, &f), Err(PoseError::NoFitSet { .. })));
        assert!(matches!(
            fuse_with_fit(&c, &f, None),
            Err(PoseError::NoFitSet { .. })
        ));
        assert!(matches!(
            fuse_with_fit(&[], &f, Some(&fit)),
            Err(PoseError::TooFew { .. })
        ));
        // The other rules ignore the fit set.
        assert_eq!(
            fuse_with_fit(&c, &Fusion::MeanSo3, Some(&fit)).unwrap(),
            mean
        );
    }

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
