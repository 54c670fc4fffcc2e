//! The pose step (architecture.md §6, BiCo-Net eval): candidates of the three branches, fused.
//!
//! - Regression: N per-point candidates `(R(q_k), p_k + o_k)`.
//! - Scene→model matching: correspondences (observed scene point and normal ↔ predicted model-frame
//!   point and normal); two FPS runs of `num_fps` points give `num_fps²` pairs, each a Drost
//!   point-pair pose, scored by the mean residual over all N correspondences; the best
//!   `keep_fraction` are kept.
//! - Model→scene matching: the same with (predicted camera-frame point and normal ↔ CAD point and
//!   normal), FPS on the CAD points.
//! - **\[choice\]** Normal-free candidates of both matching branches beside the Drost pairs
//!   (`pose.kabsch_all`, `pose.ransac_triplets`): the Kabsch/Umeyama pose over all N predicted
//!   correspondences, and Kabsch poses of seeded random triplets scored by the branch's residual
//!   (the best `keep_fraction`, plus a refit on the inliers of the best one). The predicted normals
//!   are the least accurate output early in training (47–71° off), and the Drost pose depends
//!   on them; Kabsch needs only the points ([`bipose_pose::ransac`]).
//! - Fusion of all candidates (`pose.fusion`, a [`bipose_pose::Fusion`]); `best_residual` scores
//!   every candidate of every branch by one common residual ([`bipose_pose::FitSet`]) and averages
//!   the best.
//!
//! Beside the fused pose, each branch's candidates are fused alone with the same rule
//! ([`PoseStepOutcome::branch_poses`]), and the candidates themselves are returned, for the
//! per-branch diagnostics of training (`bipose_app::diagnostics`).
//!
//! Everything here is in the centred camera frame; [`crate::estimate::infer()`] adds the centroid
//! back. The solver pieces are in `bipose_pose`; this module maps the config and the predictions
//! onto them.

use crate::config::{ModelConfig, PoseConfig};
use crate::error::Result;
use crate::predictions::Predictions;
use bipose_data::{ObjectModel, Sample};
use bipose_geom::ModelToCamera;
use bipose_pose::{
    correspondence_candidates, fuse_ranked, fuse_with_fit, kabsch_candidates,
    regression_candidates, CandidateParams, FitSet, FpsSource, Fusion, FusionOutcome,
    TripletParams,
};
use bipose_ppf::OrientedPoint;
use nalgebra::Vector3;
use ndarray::Array2;

/// Branch index of the regression candidates in the per-branch arrays.
pub const REG: usize = 0;
/// Branch index of the scene→model candidates.
pub const S2M: usize = 1;
/// Branch index of the model→scene candidates.
pub const M2S: usize = 2;
/// Branch names, in branch-index order.
pub const BRANCH_NAMES: [&str; 3] = ["reg", "s2m", "m2s"];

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
    /// Each branch's candidates fused alone with the same rule (centred frame); `None` for a branch
    /// that is off or whose fusion failed.
    pub branch_poses: [Option<ModelToCamera>; 3],
    /// The candidates of each branch (centred frame), in branch-index order.
    pub candidates: [Vec<ModelToCamera>; 3],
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

/// The triplet RANSAC parameters of one matching branch.
fn triplet_params(pc: &PoseConfig, inlier: f64, seed: u64) -> TripletParams {
    TripletParams {
        kabsch_all: pc.kabsch_all,
        triplets: pc.ransac_triplets,
        keep_fraction: pc.keep_fraction as f64,
        inlier,
        seed,
    }
}

/// The fusion of `cands` by `pc.fusion`; `best_residual` ranks them by `residuals` (one per
/// candidate) when given.
fn fuse_with(
    pc: &PoseConfig,
    cands: &[ModelToCamera],
    fit: Option<&FitSet>,
    residuals: Option<&[f64]>,
) -> Result<FusionOutcome> {
    Ok(match (residuals, pc.fusion) {
        (Some(r), Fusion::BestResidual { top_k, angle_deg }) => {
            fuse_ranked(cands, r, top_k, angle_deg)?
        }
        _ => fuse_with_fit(cands, &pc.fusion, fit)?,
    })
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
    let mut branches: [Vec<ModelToCamera>; 3] = [Vec::new(), Vec::new(), Vec::new()];
    let inlier = pc.ransac_inlier_frac as f64 * model.diameter.max(1e-6);
    let scene_pts = vecs(&sample.scene_points);
    if pc.use_regression {
        let quats: Vec<[f64; 4]> = pred
            .quat
            .outer_iter()
            .map(|q| [q[0] as f64, q[1] as f64, q[2] as f64, q[3] as f64])
            .collect();
        let off: Vec<Vector3<f64>> = vecs(&pred.trans)
            .iter()
            .zip(&scene_pts)
            .map(|(t, p)| t - p)
            .collect();
        branches[REG] = regression_candidates(&scene_pts, &quats, &off)?;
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
        let c = correspondence_candidates(&scene, &canonical, &params(FpsSource::Scene, pc.seed))?;
        branches[S2M].extend(c.candidates.iter().map(|s| s.pose));
        let src = vecs(&pred.s2m_xyz);
        branches[S2M].extend(kabsch_candidates(
            &src,
            &scene_pts,
            &triplet_params(pc, inlier, pc.seed.wrapping_add(2)),
        )?);
    }
    if pc.use_m2s {
        let scene = oriented(&pred.m2s_xyz, &pred.m2s_nrm);
        let canonical = oriented(&model.points, &model.normals);
        let c = correspondence_candidates(
            &scene,
            &canonical,
            &params(FpsSource::Canonical, pc.seed.wrapping_add(1)),
        )?;
        branches[M2S].extend(c.candidates.iter().map(|s| s.pose));
        let dst = vecs(&pred.m2s_xyz);
        branches[M2S].extend(kabsch_candidates(
            &vecs(&model.points),
            &dst,
            &triplet_params(pc, inlier, pc.seed.wrapping_add(3)),
        )?);
    }
    let fit = if matches!(pc.fusion, Fusion::BestResidual { .. }) {
        Some(FitSet::new(
            &scene_pts,
            &vecs(&model.points),
            0.1 * model.diameter.max(1e-6),
        )?)
    } else {
        None
    };
    let all: Vec<ModelToCamera> = branches.iter().flatten().copied().collect();
    // One residual per candidate (the fit set exists for best_residual only), shared by the
    // fusion of all of them and of each branch: `all` is the branches one after another.
    let res = fit.as_ref().map(|f| f.residuals(&all));
    let out = fuse_with(pc, &all, fit.as_ref(), res.as_deref())?;
    let mut branch_poses = [None, None, None];
    let mut at = 0;
    for (b, c) in branches.iter().enumerate() {
        let r = res.as_ref().map(|r| &r[at..at + c.len()]);
        at += c.len();
        if !c.is_empty() {
            branch_poses[b] = fuse_with(pc, c, fit.as_ref(), r).ok().map(|o| o.pose);
        }
    }
    Ok(PoseStepOutcome {
        pose: out.pose,
        num_candidates: [branches[0].len(), branches[1].len(), branches[2].len()],
        num_used: out.num_used,
        spread_deg: out.spread_deg,
        branch_poses,
        candidates: branches,
    })
}
