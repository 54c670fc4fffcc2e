//! The pose step (architecture.md §6, BiCo-Net eval): candidates of the three branches, fused.
//!
//! - Regression: N per-point candidates `(R(q_k), p_k + o_k)`.
//! - Scene→model matching: correspondences (observed scene point and normal ↔ predicted model-frame
//!   point and normal); two FPS runs of `num_fps` points give `num_fps²` pairs, each a Drost
//!   point-pair pose, scored by the mean residual over all N correspondences; the best
//!   `keep_fraction` are kept.
//! - Model→scene matching: the same with (predicted camera-frame point and normal ↔ CAD point and
//!   normal), FPS on the CAD points.
//! - Fusion of all candidates ([`crate::config::FusionMode`]).
//!
//! Everything here is in the centred camera frame; [`crate::infer()`] adds the centroid back.

use crate::config::{FusionMode, ModelConfig};
use crate::error::{ModelError, Result};
use crate::inference::Predictions;
use bipose_data::{ObjectModel, Sample};
use bipose_geom::ModelToCamera;
use bipose_pose::{
    correspondence_candidates, fuse, regression_candidates, CandidateParams, FpsSource, Fusion,
};
use bipose_ppf::OrientedPoint;
use nalgebra::Vector3;
use ndarray::Array2;

/// Diagnostics of the pose step.
#[derive(Debug, Clone, PartialEq)]
pub struct PoseStepOutcome {
    /// The fused pose, centred camera frame.
    pub pose: ModelToCamera,
    /// Candidates per branch: (regression, scene→model, model→scene).
    pub num_candidates: [usize; 3],
    /// Candidates that entered the average.
    pub num_used: usize,
    /// Mean angle between the used candidates and the fused rotation, degrees.
    pub spread_deg: f64,
}

/// The rows of an `[n, 3]` array as f64 vectors.
pub(crate) fn vecs(a: &Array2<f32>) -> Vec<Vector3<f64>> {
    a.outer_iter()
        .map(|r| Vector3::new(r[0] as f64, r[1] as f64, r[2] as f64))
        .collect()
}

fn oriented(p: &Array2<f32>, n: &Array2<f32>) -> Vec<OrientedPoint> {
    vecs(p)
        .into_iter()
        .zip(vecs(n))
        .map(|(p, n)| OrientedPoint { p, n })
        .collect()
}

fn pose_err(e: bipose_pose::PoseError) -> ModelError {
    ModelError::Pose(e.to_string())
}

/// The pose from the network's predictions.
///
/// # Shapes
/// `pred`: N per-point predictions; `sample`: N scene points; `model`: N model points.
pub fn pose_step(
    cfg: &ModelConfig,
    pred: &Predictions,
    sample: &Sample,
    model: &ObjectModel,
) -> Result<PoseStepOutcome> {
    let pc = &cfg.pose;
    let mut all: Vec<ModelToCamera> = Vec::new();
    let mut counts = [0usize; 3];
    if pc.use_regression {
        let pts = vecs(&sample.scene_points);
        let quats: Vec<[f64; 4]> = pred
            .quat
            .outer_iter()
            .map(|q| [q[0] as f64, q[1] as f64, q[2] as f64, q[3] as f64])
            .collect();
        let off: Vec<Vector3<f64>> = vecs(&pred.trans)
            .iter()
            .zip(&pts)
            .map(|(t, p)| t - p)
            .collect();
        let c = regression_candidates(&pts, &quats, &off).map_err(pose_err)?;
        counts[0] = c.len();
        all.extend(c);
    }
    let params = |source, seed| CandidateParams {
        num_fps: pc.num_fps,
        keep_fraction: pc.keep_fraction as f64,
        seed,
        first_indices: None,
        fps_source: source,
    };
    if pc.use_s2m {
        let scene = oriented(&sample.scene_points, &sample.scene_normals);
        let canonical = oriented(&pred.s2m_xyz, &pred.s2m_nrm);
        let c = correspondence_candidates(&scene, &canonical, &params(FpsSource::Scene, pc.seed))
            .map_err(pose_err)?;
        counts[1] = c.candidates.len();
        all.extend(c.candidates.iter().map(|s| s.pose));
    }
    if pc.use_m2s {
        let scene = oriented(&pred.m2s_xyz, &pred.m2s_nrm);
        let canonical = oriented(&model.points, &model.normals);
        let c = correspondence_candidates(
            &scene,
            &canonical,
            &params(FpsSource::Canonical, pc.seed.wrapping_add(1)),
        )
        .map_err(pose_err)?;
        counts[2] = c.candidates.len();
        all.extend(c.candidates.iter().map(|s| s.pose));
    }
    let fusion = match pc.fusion {
        FusionMode::Mean => Fusion::Mean,
        FusionMode::MeanSo3 => Fusion::MeanSo3,
        FusionMode::Markley => Fusion::QuaternionMarkley,
        FusionMode::Cluster => Fusion::Cluster {
            angle_deg: pc.cluster_angle_deg as f64,
        },
    };
    let out = fuse(&all, &fusion).map_err(pose_err)?;
    Ok(PoseStepOutcome {
        pose: out.pose,
        num_candidates: counts,
        num_used: out.num_used,
        spread_deg: out.spread_deg,
    })
}
