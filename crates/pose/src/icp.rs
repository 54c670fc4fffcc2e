//! Point-to-plane ICP refining a model → camera pose against scene points.
//!
//! The model (points `m_j` with normals `n_j`, model frame) is fixed; the
//! scene points `x_k` are moved into the model frame by the current estimate
//! `S = T⁻¹` (camera → model), `y_k = S·x_k`. Each iteration:
//!
//! 1. nearest model point `j(k)` of every `y_k` (KD-tree over the model,
//!    built once); pairs farther than `max_correspondence_dist` are dropped;
//! 2. linearise a small motion `ΔS ≈ (I + [ω]ₓ, δ)` of the scene points and
//!    minimise `Σ_k (n_jᵀ(y_k + ω × y_k + δ − m_j))²`, i.e. the 6×6 normal
//!    equations of the rows `a_k = [y_k × n_j, n_j]`, `b_k = −n_jᵀ(y_k − m_j)`
//!    (a tiny Levenberg damping keeps planar scenes solvable);
//! 3. `S ← Rot(ω)·S + δ` with the exact rotation `Rot(ω)` (Rodrigues);
//! 4. stop when `‖ω‖ < convergence` (radians) and `‖δ‖ < convergence` (metres).
//!
//! The returned pose is `T = S⁻¹`; `rmse` is the point-to-plane RMS over the
//! inliers at that pose.
//!
//! ```
//! use bipose_geom::ModelToCamera;
//! use bipose_pose::icp::{icp_point_to_plane, IcpParams};
//! use nalgebra::Vector3;
//! // Three faces of a cube corner; the scene is the model shifted by 3 mm.
//! let mut pts = Vec::new();
//! let mut nrm = Vec::new();
//! for a in 0..10 { for b in 0..10 {
//!     let (u, v) = (a as f64 * 0.01, b as f64 * 0.01);
//!     pts.push(Vector3::new(u, v, 0.0)); nrm.push(Vector3::z());
//!     pts.push(Vector3::new(u, 0.0, v)); nrm.push(Vector3::y());
//!     pts.push(Vector3::new(0.0, u, v)); nrm.push(Vector3::x());
//! } }
//! let gt = Vector3::new(0.003, -0.002, 0.001);
//! let scene: Vec<_> = pts.iter().map(|p| p + gt).collect();
//! let out = icp_point_to_plane(&pts, &nrm, &scene, &ModelToCamera::identity(), &IcpParams::default()).unwrap();
//! assert!((out.pose.cam_t_model - gt).norm() < 1e-6);
//! ```

use bipose_geom::rotation::axis_angle;
use bipose_geom::{CameraToModel, KdTree3, ModelToCamera};
use nalgebra::{Matrix6, Vector3, Vector6};

use crate::error::PoseError;

/// Parameters of [`icp_point_to_plane`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct IcpParams {
    /// Upper bound on iterations (default 30).
    pub max_iterations: usize,
    /// Correspondences farther apart than this (metres) are ignored (default 0.02).
    pub max_correspondence_dist: f64,
    /// Stop when the update is below this, radians and metres (default 1e-7).
    pub convergence: f64,
}

impl Default for IcpParams {
    fn default() -> Self {
        Self {
            max_iterations: 30,
            max_correspondence_dist: 0.02,
            convergence: 1e-7,
        }
    }
}

/// Result of [`icp_point_to_plane`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct IcpOutcome {
    /// The refined model → camera pose.
    pub pose: ModelToCamera,
    /// Iterations run (updates applied).
    pub iterations: usize,
    /// Point-to-plane RMS residual over the inliers at `pose`, metres.
    pub rmse: f64,
    /// Fraction of scene points with a model point within `max_correspondence_dist`.
    pub inlier_fraction: f64,
}

/// Inlier statistics and the normal equations at the scene-to-model map `s`.
struct Linearisation {
    ata: Matrix6<f64>,
    atb: Vector6<f64>,
    sum_sq: f64,
    inliers: usize,
}

fn linearise(
    tree: &KdTree3,
    pts: &[Vector3<f64>],
    nrm: &[Vector3<f64>],
    scene: &[Vector3<f64>],
    s: &CameraToModel,
    max_d: f64,
) -> Linearisation {
    let mut lin = Linearisation {
        ata: Matrix6::zeros(),
        atb: Vector6::zeros(),
        sum_sq: 0.0,
        inliers: 0,
    };
    for x in scene {
        let y = s.apply(x);
        let (j, d) = tree.nearest(&y);
        if d > max_d {
            continue;
        }
        let n = nrm[j];
        let c = y.cross(&n);
        let a = Vector6::new(c.x, c.y, c.z, n.x, n.y, n.z);
        let r = n.dot(&(y - pts[j]));
        lin.ata += a * a.transpose();
        lin.atb -= a * r;
        lin.sum_sq += r * r;
        lin.inliers += 1;
    }
    lin
}

/// Point-to-plane ICP of `scene_pts` (camera frame) against the model
/// (`model_pts`, unit `model_nrm`, model frame), starting from `init`.
/// Model points whose normal is zero are ignored.
///
/// # Shapes
/// `model_pts`, `model_nrm`: M each; `scene_pts`: N; one pose in, one out.
///
/// # Errors
/// [`PoseError::LengthMismatch`], [`PoseError::TooFew`] (no model point with
/// a non-zero normal, fewer than 6 scene points, fewer than 6 inliers at an
/// iteration, or none at the final pose),
/// [`PoseError::NonFinite`], [`PoseError::InvalidParam`]
/// (`max_correspondence_dist` not > 0) and KD-tree errors.
pub fn icp_point_to_plane(
    model_pts: &[Vector3<f64>],
    model_nrm: &[Vector3<f64>],
    scene_pts: &[Vector3<f64>],
    init: &ModelToCamera,
    p: &IcpParams,
) -> Result<IcpOutcome, PoseError> {
    if model_nrm.len() != model_pts.len() {
        return Err(PoseError::LengthMismatch {
            what: "icp: model normals vs points",
            expected: model_pts.len(),
            got: model_nrm.len(),
        });
    }
    if scene_pts.len() < 6 {
        return Err(PoseError::TooFew {
            what: "icp scene points",
            needed: 6,
            got: scene_pts.len(),
        });
    }
    if p.max_correspondence_dist.is_nan() || p.max_correspondence_dist <= 0.0 {
        return Err(PoseError::InvalidParam {
            what: "icp max_correspondence_dist",
            value: p.max_correspondence_dist,
        });
    }
    if !init.is_finite() {
        return Err(PoseError::NonFinite {
            what: "icp initial pose",
            index: 0,
        });
    }
    for (what, a) in [
        ("icp model normal", model_nrm),
        ("icp scene point", scene_pts),
    ] {
        if let Some(index) = a.iter().position(|v| !v.iter().all(|c| c.is_finite())) {
            return Err(PoseError::NonFinite { what, index });
        }
    }
    // Model points without a usable normal cannot measure a point-to-plane
    // residual (it would be 0, a fake perfect fit): they are left out.
    let (pts, nrm): (Vec<Vector3<f64>>, Vec<Vector3<f64>>) = model_pts
        .iter()
        .zip(model_nrm)
        .filter_map(|(p, n)| n.try_normalize(f64::MIN_POSITIVE).map(|u| (*p, u)))
        .unzip();
    if pts.is_empty() {
        return Err(PoseError::TooFew {
            what: "icp model points with a non-zero normal",
            needed: 1,
            got: 0,
        });
    }
    let tree = KdTree3::new(&pts)?;
    let model_pts = &pts[..];
    let mut s = init.inverse();
    let mut iterations = 0;
    let mut lin = linearise(
        &tree,
        model_pts,
        &nrm,
        scene_pts,
        &s,
        p.max_correspondence_dist,
    );
    while iterations < p.max_iterations {
        if lin.inliers < 6 {
            return Err(PoseError::TooFew {
                what: "icp inlier correspondences",
                needed: 6,
                got: lin.inliers,
            });
        }
        let damping = 1e-12 * lin.ata.trace().max(f64::MIN_POSITIVE);
        let Some(chol) = (lin.ata + Matrix6::identity() * damping).cholesky() else {
            return Err(PoseError::Degenerate {
                what: "icp",
                detail: "normal equations not positive definite".into(),
            });
        };
        let x = chol.solve(&lin.atb);
        let omega = Vector3::new(x[0], x[1], x[2]);
        let delta = Vector3::new(x[3], x[4], x[5]);
        if !x.iter().all(|v| v.is_finite()) {
            return Err(PoseError::Degenerate {
                what: "icp",
                detail: "non-finite update".into(),
            });
        }
        let dr = axis_angle(&omega, omega.norm());
        s = s.then_in_model(&dr, &delta);
        iterations += 1;
        lin = linearise(
            &tree,
            model_pts,
            &nrm,
            scene_pts,
            &s,
            p.max_correspondence_dist,
        );
        if omega.norm() < p.convergence && delta.norm() < p.convergence {
            break;
        }
    }
    if lin.inliers == 0 {
        return Err(PoseError::TooFew {
            what: "icp inliers at the final pose",
            needed: 1,
            got: 0,
        });
    }
    let rmse = (lin.sum_sq / lin.inliers as f64).sqrt();
    Ok(IcpOutcome {
        pose: s.inverse(),
        iterations,
        rmse,
        inlier_fraction: lin.inliers as f64 / scene_pts.len() as f64,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use bipose_geom::rotation::{random_rotation, rotation_error_deg};
    use rand::{Rng, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    /// Points on the surface of a 8×6×4 cm box with outward normals.
    fn box_surface(rng: &mut ChaCha8Rng, n: usize) -> (Vec<Vector3<f64>>, Vec<Vector3<f64>>) {
        let h = Vector3::new(0.04, 0.03, 0.02);
        let mut pts = Vec::new();
        let mut nrm = Vec::new();
        for k in 0..n {
            let axis = k % 3;
            let sign = if (k / 3) % 2 == 0 { 1.0 } else { -1.0 };
            let mut p = Vector3::new(
                (rng.random::<f64>() * 2.0 - 1.0) * h.x,
                (rng.random::<f64>() * 2.0 - 1.0) * h.y,
                (rng.random::<f64>() * 2.0 - 1.0) * h.z,
            );
            p[axis] = sign * h[axis];
            let mut n = Vector3::zeros();
            n[axis] = sign;
            pts.push(p);
            nrm.push(n);
        }
        (pts, nrm)
    }

    #[test]
    fn refines_perturbed_poses() {
        let mut rng = ChaCha8Rng::seed_from_u64(10);
        let (mp, mn) = box_surface(&mut rng, 3000);
        let mut ok = 0;
        let cases = 40;
        for _ in 0..cases {
            let gt = ModelToCamera::new(random_rotation(&mut rng), Vector3::new(0.05, -0.02, 0.7));
            // Scene: a subset of fresh surface samples (not the model points), with 0.5 mm noise.
            let (sp, _) = box_surface(&mut rng, 500);
            let scene: Vec<_> = sp
                .iter()
                .map(|p| {
                    gt.apply(p)
                        + Vector3::new(
                            rng.random::<f64>() - 0.5,
                            rng.random::<f64>() - 0.5,
                            rng.random::<f64>() - 0.5,
                        ) * 1e-3
                })
                .collect();
            let axis = Vector3::new(
                rng.random::<f64>() - 0.5,
                rng.random::<f64>() - 0.5,
                rng.random::<f64>() - 0.5,
            );
            let init = ModelToCamera::new(
                axis_angle(&axis, 3f64.to_radians()) * gt.cam_r_model,
                gt.cam_t_model + Vector3::new(0.004, -0.003, 0.002),
            );
            let out = icp_point_to_plane(&mp, &mn, &scene, &init, &IcpParams::default()).unwrap();
            let re = rotation_error_deg(&out.pose.cam_r_model, &gt.cam_r_model);
            let te = (out.pose.cam_t_model - gt.cam_t_model).norm();
            if re < 0.3 && te < 1e-3 {
                ok += 1;
            }
            assert!(out.inlier_fraction > 0.9 && out.rmse < 1e-3 && out.iterations >= 1);
        }
        assert!(ok >= cases * 95 / 100, "{ok}/{cases} converged");
    }

    #[test]
    fn errors() {
        let p = vec![Vector3::new(0.0, 0.0, 0.0); 10];
        let id = ModelToCamera::identity();
        let d = IcpParams::default();
        assert!(matches!(
            icp_point_to_plane(&p, &p[..3], &p, &id, &d),
            Err(PoseError::LengthMismatch { .. })
        ));
        assert!(matches!(
            icp_point_to_plane(&p, &p, &p[..5], &id, &d),
            Err(PoseError::TooFew { .. })
        ));
        assert!(matches!(
            icp_point_to_plane(&p[..0], &p[..0], &p, &id, &d),
            Err(PoseError::TooFew { .. })
        ));
        let bad = IcpParams {
            max_correspondence_dist: 0.0,
            ..d
        };
        assert!(matches!(
            icp_point_to_plane(&p, &p, &p, &id, &bad),
            Err(PoseError::InvalidParam { .. })
        ));
        // Scene far away from the model: no inliers, also with zero iterations.
        let z = vec![Vector3::z(); 10];
        let far: Vec<_> = p.iter().map(|x| x + Vector3::new(5.0, 0.0, 0.0)).collect();
        for max_iterations in [0, 30] {
            let q = IcpParams {
                max_iterations,
                ..d
            };
            assert!(matches!(
                icp_point_to_plane(&p, &z, &far, &id, &q),
                Err(PoseError::TooFew { got: 0, .. })
            ));
        }
        // Only zero normals: nothing can be measured.
        assert!(matches!(
            icp_point_to_plane(&p, &p, &p, &id, &d),
            Err(PoseError::TooFew { got: 0, .. })
        ));
    }

    #[test]
    fn zero_normal_points_are_ignored() {
        // A plane z = 0 sampled twice: once with +z normals, once with zero normals.
        // The scene is 5 mm above it; zero-normal points must not hide the offset.
        let mut mp = Vec::new();
        let mut mn = Vec::new();
        for k in 0..400 {
            let p = Vector3::new((k % 20) as f64 * 0.005, (k / 20) as f64 * 0.005, 0.0);
            mp.push(p);
            mn.push(if k % 2 == 0 {
                Vector3::z()
            } else {
                Vector3::zeros()
            });
        }
        let scene: Vec<_> = mp
            .iter()
            .map(|p| p + Vector3::new(0.0, 0.0, 0.005))
            .collect();
        let p = IcpParams {
            max_iterations: 0,
            ..Default::default()
        };
        let out = icp_point_to_plane(&mp, &mn, &scene, &ModelToCamera::identity(), &p).unwrap();
        assert!((out.rmse - 0.005).abs() < 1e-9, "rmse {}", out.rmse);
        let fit = icp_point_to_plane(
            &mp,
            &mn,
            &scene,
            &ModelToCamera::identity(),
            &IcpParams::default(),
        )
        .unwrap();
        assert!((fit.pose.cam_t_model.z - 0.005).abs() < 1e-6 && fit.rmse < 1e-6);
    }
}
