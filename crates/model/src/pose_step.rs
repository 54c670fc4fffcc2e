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
//!   are the least accurate output early in training (W9: 47–71° off), and the Drost pose depends
//!   on them; Kabsch needs only the points.
//! - Fusion of all candidates ([`crate::config::FusionMode`]); `best_residual` scores every
//!   candidate of every branch by one common residual ([`FitSet::residual`]) and averages the best.
//!
//! Beside the fused pose, each branch's candidates are fused alone with the same rule
//! ([`PoseStepOutcome::branch_poses`]), and the candidates themselves are returned, for the
//! per-branch diagnostics of training (`bipose_app::diagnostics`).
//!
//! Everything here is in the centred camera frame; [`crate::infer()`] adds the centroid back.

use crate::config::{FusionMode, ModelConfig, PoseConfig};
use crate::error::{ModelError, Result};
use crate::inference::Predictions;
use bipose_data::{ObjectModel, Sample};
use bipose_geom::kdtree::KdTree3;
use bipose_geom::rotation::rotation_error_deg;
use bipose_geom::ModelToCamera;
use bipose_pose::{
    correspondence_candidates, fuse, kabsch, regression_candidates, CandidateParams, FpsSource,
    Fusion, FusionOutcome, ScoringSet,
};
use bipose_ppf::OrientedPoint;
use nalgebra::Vector3;
use ndarray::Array2;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rayon::prelude::*;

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

fn pose_err(e: bipose_pose::PoseError) -> ModelError {
    ModelError::Pose(e.to_string())
}

/// The common residual of `fusion = best_residual`: the scene points mapped into the model frame
/// by a candidate, `Rᵀ(x − t)`, and their mean distance to the nearest model point, each distance
/// truncated at `trunc` (so occluders and outliers count at most `trunc`). It depends on no
/// prediction, so candidates of every branch are comparable.
#[derive(Debug)]
pub struct FitSet {
    scene: Vec<Vector3<f64>>,
    tree: KdTree3,
    trunc: f64,
}

impl FitSet {
    /// Scene points (centred camera frame), model points (model frame), truncation (metres).
    pub fn new(scene: &[Vector3<f64>], model: &[Vector3<f64>], trunc: f64) -> Result<Self> {
        let tree = KdTree3::new(model).map_err(|e| ModelError::Pose(e.to_string()))?;
        Ok(Self {
            scene: scene.to_vec(),
            tree,
            trunc,
        })
    }

    /// The mean truncated distance for one candidate (`trunc` for a non-finite pose).
    pub fn residual(&self, pose: &ModelToCamera) -> f64 {
        if !pose.is_finite() || self.scene.is_empty() {
            return self.trunc;
        }
        let rt = pose.cam_r_model.transpose();
        let t = pose.cam_t_model;
        let sum: f64 = self
            .scene
            .iter()
            .map(|x| self.tree.nearest(&(rt * (x - t))).1.min(self.trunc))
            .sum();
        sum / self.scene.len() as f64
    }

    /// [`FitSet::residual`] of many candidates, in parallel.
    pub fn residuals(&self, poses: &[ModelToCamera]) -> Vec<f64> {
        poses.par_iter().map(|p| self.residual(p)).collect()
    }
}

/// Normal-free candidates of one matching branch: `src` (model frame) → `dst` (camera frame)
/// correspondences. The all-points Kabsch pose (`kabsch_all`), then (with `ransac_triplets = T`)
/// the best `max(1, ⌊keep_fraction·T⌋)` of T seeded random-triplet Kabsch poses by the mean
/// residual `(1/N) Σ ‖Rᵀ(dst_k − t) − src_k‖`, and the Kabsch refit on the inliers of the best
/// triplet pose (residual < `inlier`, at least 3). Degenerate triplets are skipped.
pub fn kabsch_candidates(
    src: &[Vector3<f64>],
    dst: &[Vector3<f64>],
    pc: &PoseConfig,
    inlier: f64,
    seed: u64,
) -> Result<Vec<ModelToCamera>> {
    let n = src.len();
    let mut out = Vec::new();
    if n < 3 || dst.len() != n {
        return Ok(out);
    }
    if pc.kabsch_all {
        if let Ok(p) = kabsch(src, dst, None) {
            out.push(p);
        }
    }
    let t = pc.ransac_triplets;
    if t == 0 {
        return Ok(out);
    }
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let triplets: Vec<[usize; 3]> = (0..t)
        .map(|_| {
            let a = rng.random_range(0..n);
            let b = (a + rng.random_range(1..n)) % n;
            let mut c = rng.random_range(0..n);
            while c == a || c == b {
                c = (c + 1) % n;
            }
            [a, b, c]
        })
        .collect();
    let poses: Vec<ModelToCamera> = triplets
        .par_iter()
        .filter_map(|tr| {
            let s: Vec<_> = tr.iter().map(|&i| src[i]).collect();
            let d: Vec<_> = tr.iter().map(|&i| dst[i]).collect();
            kabsch(&s, &d, None).ok().filter(|p| p.is_finite())
        })
        .collect();
    if poses.is_empty() {
        return Ok(out);
    }
    let set = ScoringSet::new(dst, src).map_err(pose_err)?;
    let res = set.residuals(&poses);
    let mut order: Vec<usize> = (0..poses.len()).collect();
    order.sort_by(|&a, &b| res[a].total_cmp(&res[b]).then(a.cmp(&b)));
    let keep = ((pc.keep_fraction as f64 * poses.len() as f64).floor() as usize).max(1);
    out.extend(order.iter().take(keep).map(|&k| poses[k]));
    let best = poses[order[0]];
    let rt = best.cam_r_model.transpose();
    let idx: Vec<usize> = (0..n)
        .filter(|&k| (rt * (dst[k] - best.cam_t_model) - src[k]).norm() < inlier)
        .collect();
    if idx.len() >= 3 {
        let s: Vec<_> = idx.iter().map(|&i| src[i]).collect();
        let d: Vec<_> = idx.iter().map(|&i| dst[i]).collect();
        if let Ok(p) = kabsch(&s, &d, None) {
            out.push(p);
        }
    }
    Ok(out)
}

/// `fusion = best_residual`: the `top_k` candidates of lowest [`FitSet::residual`], those within
/// `angle_deg` of the best one averaged (translation mean, SO(3)-projected rotation mean).
pub fn fuse_best_residual(
    cands: &[ModelToCamera],
    fit: &FitSet,
    top_k: usize,
    angle_deg: f64,
) -> Result<FusionOutcome> {
    if cands.is_empty() {
        return Err(ModelError::Pose("fusion: no candidates".into()));
    }
    let res = fit.residuals(cands);
    let mut order: Vec<usize> = (0..cands.len()).collect();
    order.sort_by(|&a, &b| res[a].total_cmp(&res[b]).then(a.cmp(&b)));
    let best = cands[order[0]];
    let kept: Vec<ModelToCamera> = order
        .iter()
        .take(top_k.max(1))
        .map(|&k| cands[k])
        .filter(|p| rotation_error_deg(&p.cam_r_model, &best.cam_r_model) <= angle_deg)
        .collect();
    fuse(&kept, &Fusion::MeanSo3).map_err(pose_err)
}

fn fuse_with(
    pc: &PoseConfig,
    cands: &[ModelToCamera],
    fit: Option<&FitSet>,
) -> Result<FusionOutcome> {
    let fusion = match pc.fusion {
        FusionMode::Mean => Fusion::Mean,
        FusionMode::MeanSo3 => Fusion::MeanSo3,
        FusionMode::Markley => Fusion::QuaternionMarkley,
        FusionMode::Cluster => Fusion::Cluster {
            angle_deg: pc.cluster_angle_deg as f64,
        },
        FusionMode::BestResidual => {
            let fit = fit.ok_or_else(|| ModelError::Pose("best_residual: no fit set".into()))?;
            return fuse_best_residual(cands, fit, pc.fusion_top_k, pc.cluster_angle_deg as f64);
        }
    };
    fuse(cands, &fusion).map_err(pose_err)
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
        branches[REG] = regression_candidates(&scene_pts, &quats, &off).map_err(pose_err)?;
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
        branches[S2M].extend(c.candidates.iter().map(|s| s.pose));
        let src = vecs(&pred.s2m_xyz);
        branches[S2M].extend(kabsch_candidates(
            &src,
            &scene_pts,
            pc,
            inlier,
            pc.seed.wrapping_add(2),
        )?);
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
        branches[M2S].extend(c.candidates.iter().map(|s| s.pose));
        let dst = vecs(&pred.m2s_xyz);
        branches[M2S].extend(kabsch_candidates(
            &vecs(&model.points),
            &dst,
            pc,
            inlier,
            pc.seed.wrapping_add(3),
        )?);
    }
    let fit = if pc.fusion == FusionMode::BestResidual {
        Some(FitSet::new(
            &scene_pts,
            &vecs(&model.points),
            0.1 * model.diameter.max(1e-6),
        )?)
    } else {
        None
    };
    let all: Vec<ModelToCamera> = branches.iter().flatten().copied().collect();
    let out = fuse_with(pc, &all, fit.as_ref())?;
    let mut branch_poses = [None, None, None];
    for (b, c) in branches.iter().enumerate() {
        if !c.is_empty() {
            branch_poses[b] = fuse_with(pc, c, fit.as_ref()).ok().map(|o| o.pose);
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

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;
    use nalgebra::Rotation3;

    fn cloud(n: usize) -> Vec<Vector3<f64>> {
        (0..n)
            .map(|k| {
                let a = k as f64 * 0.37;
                Vector3::new(
                    0.05 * a.cos(),
                    0.03 * (1.3 * a).sin(),
                    0.02 * (0.7 * a).cos() + 0.001 * k as f64,
                )
            })
            .collect()
    }

    fn pose() -> ModelToCamera {
        ModelToCamera::new(
            *Rotation3::from_euler_angles(0.3, -0.8, 1.9).matrix(),
            Vector3::new(0.01, -0.02, 0.03),
        )
    }

    #[test]
    fn kabsch_candidates_recover_the_pose_despite_outliers() {
        let src = cloud(60);
        let p = pose();
        let mut dst: Vec<_> = src
            .iter()
            .map(|s| p.cam_r_model * s + p.cam_t_model)
            .collect();
        for k in (0..60).step_by(4) {
            dst[k] += Vector3::new(0.08, -0.05, 0.1); // a quarter are wrong
        }
        let mut pc = ModelConfig::tiny().pose;
        pc.kabsch_all = true;
        pc.ransac_triplets = 200;
        let c = kabsch_candidates(&src, &dst, &pc, 0.005, 7).unwrap();
        // all-points (biased by outliers), ⌊0.2·200⌋ triplets, the refit.
        assert_eq!(c.len(), 1 + 40 + 1);
        let refit = c.last().unwrap();
        assert!(rotation_error_deg(&refit.cam_r_model, &p.cam_r_model) < 1e-6);
        assert!((refit.cam_t_model - p.cam_t_model).norm() < 1e-9);
        // Deterministic in the seed.
        assert_eq!(c, kabsch_candidates(&src, &dst, &pc, 0.005, 7).unwrap());
        pc.kabsch_all = false;
        pc.ransac_triplets = 0;
        assert!(kabsch_candidates(&src, &dst, &pc, 0.005, 7)
            .unwrap()
            .is_empty());
    }

    #[test]
    fn best_residual_keeps_the_candidates_that_fit_the_scene() {
        let model = cloud(80);
        let p = pose();
        let scene: Vec<_> = model
            .iter()
            .map(|m| p.cam_r_model * m + p.cam_t_model)
            .collect();
        let fit = FitSet::new(&scene, &model, 0.01).unwrap();
        assert!(fit.residual(&p) < 1e-9);
        let far = ModelToCamera::new(
            Rotation3::from_euler_angles(2.0, 0.0, 0.0)
                .matrix()
                .clone_owned(),
            p.cam_t_model,
        );
        assert!(fit.residual(&far) > 1e-3);
        // Many bad candidates, a few good: the mean would be off, best_residual is not.
        let mut c = vec![far; 30];
        let near = ModelToCamera::new(
            p.cam_r_model * Rotation3::from_euler_angles(0.0, 0.0, 0.01).matrix(),
            p.cam_t_model,
        );
        c.extend([p, near, p]);
        let out = fuse_best_residual(&c, &fit, 10, 10.0).unwrap();
        assert_eq!(out.num_used, 3);
        assert!(rotation_error_deg(&out.pose.cam_r_model, &p.cam_r_model) < 0.5);
        let mean = fuse(&c, &Fusion::MeanSo3).unwrap();
        assert!(rotation_error_deg(&mean.pose.cam_r_model, &p.cam_r_model) > 30.0);
    }
}
