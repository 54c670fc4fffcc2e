//! Training targets in the centred camera frame (architecture.md §4–§5).
//!
//! With the target pose `(R, t)` (model → centred camera, `t = t_cam − centroid`):
//! - scene→model: `x̂_i = Rᵀ(x_i − t)`, `n̂_i = Rᵀ n_i` (BiCo-Net `aux1`, `aux2`);
//! - model→scene: `ŷ_j = R·y_j + t`, `m̂_j = R·m_j` (`aux3`, `aux4`);
//! - the PPF attention target `W(i, j)` from the scene points mapped into the model frame
//!   (crate `bipose-ppf`).
//!
//! Symmetric objects, from `loss.symmetric_from_epoch` on, take the target pose from the
//! network's own detached regression (BiCo-Net: the plain mean of the per-point rotation matrices
//! and translations, not orthonormalised) or **\[choice\]** the symmetry-equivalent GT pose
//! `(R·S, t)` whose rotation is nearest (Frobenius) to that mean.

use crate::config::{ModelConfig, PpfConfig};
use crate::error::{ModelError, Result};
use crate::quat::quat_to_matrix;
use bipose_geom::symmetry::SymmetryTransform;
use bipose_geom::ModelToCamera;
use bipose_ppf::{ppf_target, PpfTargetParams};
use bipose_tensor::Array;
use nalgebra::{Matrix3, Vector3};
use ndarray::{Array2, ArrayView2};

/// Correspondence and attention targets of one sample.
#[derive(Debug, Clone)]
pub struct CorrespondenceTargets {
    /// `Rᵀ(x − t)`: `[N, 3]`.
    pub s2m_xyz: Array,
    /// `Rᵀ n`: `[N, 3]`.
    pub s2m_nrm: Array,
    /// `R·y + t`: `[N, 3]`.
    pub m2s_xyz: Array,
    /// `R·m`: `[N, 3]`.
    pub m2s_nrm: Array,
    /// The PPF target `W`: `[N, N]`, when requested.
    pub attention: Option<Array>,
}

fn rows(a: ArrayView2<f32>) -> Vec<Vector3<f64>> {
    a.outer_iter()
        .map(|r| Vector3::new(r[0] as f64, r[1] as f64, r[2] as f64))
        .collect()
}

fn to_array(v: &[Vector3<f64>]) -> Array {
    let mut a = Array2::<f32>::zeros((v.len(), 3));
    for (i, p) in v.iter().enumerate() {
        for c in 0..3 {
            a[[i, c]] = p[c] as f32;
        }
    }
    a.into_dyn()
}

/// The ppf crate's parameters from the config.
pub fn ppf_params(p: &PpfConfig) -> PpfTargetParams {
    PpfTargetParams {
        gamma: [p.gamma[0] as f64, p.gamma[1] as f64, p.gamma[2] as f64],
        use_d: p.use_d,
        use_theta_d: p.use_theta_d,
        use_theta: p.use_theta,
        unoriented_normals: p.unoriented_normals,
    }
}

/// The targets for a pose (model → centred camera).
///
/// # Shapes
/// - `scene_pts`, `scene_nrm`: `[N, 3]`; `model_pts`, `model_nrm`: `[M, 3]` → see [`CorrespondenceTargets`]
pub fn correspondence_targets(
    cfg: &ModelConfig,
    scene_pts: ArrayView2<f32>,
    scene_nrm: ArrayView2<f32>,
    model_pts: ArrayView2<f32>,
    model_nrm: ArrayView2<f32>,
    pose: &ModelToCamera,
    with_attention: bool,
) -> CorrespondenceTargets {
    let r = pose.cam_r_model;
    let rt = r.transpose();
    let t = pose.cam_t_model;
    let sp: Vec<_> = rows(scene_pts).iter().map(|x| rt * (x - t)).collect();
    let sn: Vec<_> = rows(scene_nrm).iter().map(|n| rt * n).collect();
    let mp = rows(model_pts);
    let mn = rows(model_nrm);
    let yp: Vec<_> = mp.iter().map(|y| r * y + t).collect();
    let yn: Vec<_> = mn.iter().map(|m| r * m).collect();
    let attention = if with_attention {
        let w = ppf_target(&sp, &sn, &mp, &mn, &ppf_params(&cfg.ppf));
        Array::from_shape_vec(vec![sp.len(), mp.len()], w).ok()
    } else {
        None
    };
    CorrespondenceTargets {
        s2m_xyz: to_array(&sp),
        s2m_nrm: to_array(&sn),
        m2s_xyz: to_array(&yp),
        m2s_nrm: to_array(&yn),
        attention,
    }
}

/// The GT pose in the centred camera frame: `(R, t_cam − centroid)`.
pub fn centred_gt(sample: &bipose_data::Sample) -> Result<ModelToCamera> {
    let gt = sample.gt.ok_or(ModelError::Input {
        field: "gt",
        expected: "a ground-truth pose for training".into(),
        got: "None".into(),
    })?;
    Ok(ModelToCamera::new(
        gt.cam_r_model,
        gt.cam_t_model - sample.centroid,
    ))
}

/// BiCo-Net's pseudo-GT: the plain mean of the per-point rotation matrices and translations.
///
/// # Shapes
/// - `quat`: `[N, 4]`, `trans`: `[N, 3]`
pub fn mean_regression_pose(quat: &Array, trans: &Array) -> Result<ModelToCamera> {
    let n = quat.shape()[0];
    if n == 0 || quat.shape() != [n, 4] || trans.shape() != [n, 3] {
        return Err(ModelError::Input {
            field: "regression output",
            expected: "quat [N, 4], trans [N, 3], N > 0".into(),
            got: format!("{:?} {:?}", quat.shape(), trans.shape()),
        });
    }
    let mut r = Matrix3::zeros();
    let mut t = Vector3::zeros();
    for k in 0..n {
        r += quat_to_matrix([
            quat[[k, 0]] as f64,
            quat[[k, 1]] as f64,
            quat[[k, 2]] as f64,
            quat[[k, 3]] as f64,
        ]);
        t += Vector3::new(
            trans[[k, 0]] as f64,
            trans[[k, 1]] as f64,
            trans[[k, 2]] as f64,
        );
    }
    Ok(ModelToCamera::new(r / n as f64, t / n as f64))
}

/// The symmetry-equivalent GT pose `(R·S_r, R·S_t + t)` whose rotation is nearest (Frobenius
/// norm of the difference) to `estimate`'s; `symmetries` are the object's model-frame
/// symmetries `x ↦ S_r·x + S_t` (metres; the identity is always a candidate). The translation
/// part matters: an axis of symmetry that misses the model origin by a few millimetres moves
/// the equivalent pose's translation by as much.
pub fn nearest_symmetric_pose(
    gt: &ModelToCamera,
    symmetries: &[SymmetryTransform],
    estimate: &ModelToCamera,
) -> ModelToCamera {
    let mut best = (f64::INFINITY, *gt);
    for s in std::iter::once(SymmetryTransform::identity()).chain(symmetries.iter().copied()) {
        let pose = s.apply_to_pose(gt);
        let d = (pose.cam_r_model - estimate.cam_r_model).norm();
        if d < best.0 {
            best = (d, pose);
        }
    }
    best.1
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;
    use nalgebra::Rotation3;

    #[test]
    fn nearest_symmetric_pose_keeps_the_model_points_where_they_were() {
        // A half-turn about a model axis parallel to z through (0.01, 0, 0): x ↦ S_r·x + S_t.
        let s_r = *Rotation3::from_axis_angle(&Vector3::z_axis(), std::f64::consts::PI).matrix();
        let o = Vector3::new(0.01, 0.0, 0.0);
        let sym = SymmetryTransform {
            r: s_r,
            t: o - s_r * o,
        };
        let gt = ModelToCamera::new(
            *Rotation3::from_euler_angles(0.3, -0.2, 0.5).matrix(),
            Vector3::new(0.02, -0.01, 0.7),
        );
        // An estimate near the flipped pose picks the symmetric one ...
        let near_flip = ModelToCamera::new(gt.cam_r_model * s_r, gt.cam_t_model);
        let p = nearest_symmetric_pose(&gt, &[sym], &near_flip);
        assert!((p.cam_r_model - gt.cam_r_model * s_r).norm() < 1e-12);
        // ... which maps every point of the symmetric object where the GT pose maps it.
        for x in [Vector3::new(0.03, 0.0, 0.0), Vector3::new(0.0, 0.02, 0.05)] {
            let mirrored = s_r * x + sym.t;
            assert!((p.apply(&mirrored) - gt.apply(&x)).norm() < 1e-12);
        }
        assert!(
            (p.cam_t_model - gt.cam_t_model).norm() > 0.01,
            "the offset moved t"
        );
        // An estimate near the GT pose keeps it.
        assert_eq!(nearest_symmetric_pose(&gt, &[sym], &gt), gt);
    }
}
