//! Validation diagnostics of training, computed on every validation sample and averaged per
//! epoch into `metrics.jsonl` ([`ValDiagnostics`], flattened into `EpochRecord`):
//!
//! - **per-branch accuracy**: ADD(-S) < 0.1·d of each branch's candidates fused alone
//!   (regression, scene→model, model→scene; `bipose_model::Inference::branch_poses`) beside the
//!   fused pose, and the *oracle* rate: some candidate of the branch is within 0.1·d (the branch
//!   could give the right pose if fusion picked it);
//! - **correspondence errors** of both matching branches against their GT targets
//!   (`bipose_model::targets::correspondence_targets` with the GT pose): mean `‖x̂ − x_gt‖` in mm
//!   and mean angle between predicted and GT normal in degrees;
//! - **rotation error** (degrees, mean over the asymmetric samples) of each branch's pose;
//! - **attention**: mean row entropy `−Σ_j M_ij log M_ij` (log N = uniform rows), and the fraction
//!   of rows whose argmax model point lies within 0.1·d of the model point nearest (under the GT
//!   pose) to that scene point.
//!
//! Symmetric objects: the correspondence targets use the GT pose, not the nearest symmetric one,
//! so their coordinate errors are upper bounds.

use bipose_data::{ObjectModel, Sample};
use bipose_geom::kdtree::KdTree3;
use bipose_geom::rotation::rotation_error_deg;
use bipose_geom::ModelToCamera;
use bipose_model::targets::{correspondence_targets, CorrespondenceTargets};
use bipose_model::{Inference, ModelConfig, ModelInput, SceneInput};
use nalgebra::Vector3;
use ndarray::{Array2, ArrayView2};
use serde::{Deserialize, Serialize};

/// Index of the fused pose in the 4-entry per-branch arrays (after reg, s2m, m2s).
pub const FUSED: usize = 3;

/// Eval points used for the oracle (every candidate is scored; a stride keeps it cheap).
const ORACLE_POINTS: usize = 128;

/// What one validation sample says.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct SampleDiagnostics {
    /// ADD(-S) < 0.1d of (reg, s2m, m2s, fused); a missing branch pose counts as a miss, a branch
    /// that is off as `None`.
    pub hit: [Option<bool>; 4],
    /// Some candidate of (reg, s2m, m2s) within 0.1d (`None`: no candidates).
    pub oracle: [Option<bool>; 3],
    /// Rotation error of (reg, s2m, m2s, fused), degrees (`None` for symmetric objects or a
    /// missing pose).
    pub rot_err_deg: [Option<f64>; 4],
    /// Scene→model coordinate error, mm.
    pub s2m_xyz_mm: f64,
    /// Scene→model normal error, degrees.
    pub s2m_nrm_deg: f64,
    /// Model→scene coordinate error, mm.
    pub m2s_xyz_mm: f64,
    /// Model→scene normal error, degrees.
    pub m2s_nrm_deg: f64,
    /// Mean row entropy of the attention map, nats.
    pub att_entropy: Option<f64>,
    /// log of the number of columns (entropy of uniform rows).
    pub att_log_n: Option<f64>,
    /// Fraction of rows whose argmax lies within 0.1d of the GT-nearest model point.
    pub att_hit: Option<f64>,
    /// Mean row entropy of the attention target the loss compares with: the PPF target `W`
    /// normalised per row (raised to `attention.kl_target_power` for `loss = kl`), nats. Where it
    /// is near log N the target itself is nearly uniform, and so will M be.
    pub att_target_entropy: Option<f64>,
    /// The same hit rate as `att_hit` for the target's rows: the ceiling a map that matched its
    /// target exactly would reach.
    pub att_target_hit: Option<f64>,
    /// With `attention.psn_input = invariant`: the same hit rate for matching each scene point
    /// to the model point with the nearest invariant descriptor (L2, no learning), the
    /// correspondence the PSN's input carries by itself.
    pub att_descriptor_hit: Option<f64>,
}

/// The epoch's validation diagnostics (means over the scored samples), as stored in
/// `metrics.jsonl`; every field is `None` in files written before it existed.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
#[serde(default)]
pub struct ValDiagnostics {
    /// Validation samples the diagnostics are over.
    pub val_diag_samples: Option<usize>,
    /// ADD(-S) < 0.1d of the regression branch alone, percent.
    pub val_ad_pct_reg: Option<f64>,
    /// … of the scene→model branch alone.
    pub val_ad_pct_s2m: Option<f64>,
    /// … of the model→scene branch alone.
    pub val_ad_pct_m2s: Option<f64>,
    /// … of the fused pose (as `val_ad_pct`, network alone: no ICP).
    pub val_ad_pct_fused: Option<f64>,
    /// Oracle rate of the regression candidates, percent.
    pub val_oracle_pct_reg: Option<f64>,
    /// Oracle rate of the scene→model candidates, percent.
    pub val_oracle_pct_s2m: Option<f64>,
    /// Oracle rate of the model→scene candidates, percent.
    pub val_oracle_pct_m2s: Option<f64>,
    /// Mean rotation error (asymmetric samples) of the regression pose, degrees.
    pub val_rot_deg_reg: Option<f64>,
    /// … of the scene→model pose.
    pub val_rot_deg_s2m: Option<f64>,
    /// … of the model→scene pose.
    pub val_rot_deg_m2s: Option<f64>,
    /// … of the fused pose.
    pub val_rot_deg_fused: Option<f64>,
    /// Scene→model coordinate error, mm.
    pub val_s2m_xyz_mm: Option<f64>,
    /// Scene→model normal error, degrees.
    pub val_s2m_nrm_deg: Option<f64>,
    /// Model→scene coordinate error, mm.
    pub val_m2s_xyz_mm: Option<f64>,
    /// Model→scene normal error, degrees.
    pub val_m2s_nrm_deg: Option<f64>,
    /// Mean attention row entropy, nats.
    pub val_att_entropy: Option<f64>,
    /// log N (entropy of uniform rows).
    pub val_att_log_n: Option<f64>,
    /// Attention argmax hit rate, percent.
    pub val_att_hit_pct: Option<f64>,
    /// Mean row entropy of the row-normalised attention target, nats.
    pub val_att_target_entropy: Option<f64>,
    /// Argmax hit rate of the attention target's rows, percent (the ceiling of `val_att_hit_pct`
    /// for a map equal to its target).
    pub val_att_target_hit_pct: Option<f64>,
    /// Nearest-invariant-descriptor hit rate, percent (`attention.psn_input = invariant` only).
    pub val_att_descriptor_hit_pct: Option<f64>,
}

fn rows(a: ArrayView2<f32>) -> Vec<Vector3<f64>> {
    a.outer_iter()
        .map(|r| Vector3::new(r[0] as f64, r[1] as f64, r[2] as f64))
        .collect()
}

/// Mean `‖p_i − t_i‖` (same units as the inputs) and mean angle between the normals `n_i`, `m_i`
/// in degrees (normals are normalised first; a zero normal counts as 90°).
///
/// # Shapes
/// all four `[N, 3]`
pub fn correspondence_errors(
    p: ArrayView2<f32>,
    n: ArrayView2<f32>,
    pt: ArrayView2<f32>,
    nt: ArrayView2<f32>,
) -> (f64, f64) {
    let (p, n, pt, nt) = (rows(p), rows(n), rows(pt), rows(nt));
    let k = p.len().max(1) as f64;
    let xyz = p.iter().zip(&pt).map(|(a, b)| (a - b).norm()).sum::<f64>() / k;
    let ang = n
        .iter()
        .zip(&nt)
        .map(|(a, b)| {
            let d = a.norm() * b.norm();
            if d > 0.0 {
                (a.dot(b) / d).clamp(-1.0, 1.0).acos().to_degrees()
            } else {
                90.0
            }
        })
        .sum::<f64>()
        / n.len().max(1) as f64;
    (xyz, ang)
}

/// Mean row entropy (nats) of a row-stochastic map and the fraction of rows whose argmax column
/// `ĵ` has `‖y_ĵ − y_{j*(i)}‖ < thresh`, `j*(i)` the model point nearest to `scene_model[i]`
/// (scene point i in the model frame under the GT pose).
///
/// # Shapes
/// - `m`: `[N, M]`, `scene_model`: N points, `model`: M points
pub fn attention_stats(
    m: &Array2<f32>,
    scene_model: &[Vector3<f64>],
    model: &[Vector3<f64>],
    thresh: f64,
) -> Option<(f64, f64)> {
    if m.nrows() == 0 || m.nrows() != scene_model.len() || m.ncols() != model.len() {
        return None;
    }
    let tree = KdTree3::new(model).ok()?;
    let mut ent = 0.0;
    let mut hits = 0usize;
    for (i, row) in m.outer_iter().enumerate() {
        let mut h = 0.0;
        let mut best = (f32::NEG_INFINITY, 0usize);
        for (j, &v) in row.iter().enumerate() {
            if v > 0.0 {
                h -= v as f64 * (v as f64).ln();
            }
            if v > best.0 {
                best = (v, j);
            }
        }
        ent += h;
        let (jstar, _) = tree.nearest(&scene_model[i]);
        if (model[best.1] - model[jstar]).norm() < thresh {
            hits += 1;
        }
    }
    let n = m.nrows() as f64;
    Some((ent / n, hits as f64 / n))
}

/// The diagnostics of one validation sample from its inference (`gt` in the camera frame).
pub fn sample_diagnostics(
    cfg: &ModelConfig,
    inf: &Inference,
    sample: &Sample,
    model: &ObjectModel,
    gt: &ModelToCamera,
) -> SampleDiagnostics {
    let d = model.diameter;
    let thr = 0.1 * d;
    let ad =
        |p: &ModelToCamera, pts: &[Vector3<f64>]| bipose_metrics::ad(p, gt, pts, model.symmetric);
    let all = &model.eval_points;
    let mut out = SampleDiagnostics::default();
    let on = [cfg.pose.use_regression, cfg.pose.use_s2m, cfg.pose.use_m2s];
    for (b, &on_b) in on.iter().enumerate() {
        if on_b {
            out.hit[b] = Some(inf.branch_poses[b].is_some_and(|p| ad(&p, all) < thr));
            if !model.symmetric {
                out.rot_err_deg[b] = inf.branch_poses[b]
                    .map(|p| rotation_error_deg(&p.cam_r_model, &gt.cam_r_model));
            }
        }
    }
    out.hit[FUSED] = Some(ad(&inf.pose, all) < thr);
    if !model.symmetric {
        out.rot_err_deg[FUSED] = Some(rotation_error_deg(&inf.pose.cam_r_model, &gt.cam_r_model));
    }
    // Oracle: candidates are centred-frame poses; compare with the centred GT.
    let gt_c = ModelToCamera::new(gt.cam_r_model, gt.cam_t_model - sample.centroid);
    let stride = all.len().div_ceil(ORACLE_POINTS).max(1);
    let few: Vec<Vector3<f64>> = all.iter().step_by(stride).copied().collect();
    for b in 0..3 {
        let c = &inf.pose_step.candidates[b];
        if !c.is_empty() {
            out.oracle[b] = Some(
                c.iter()
                    .any(|p| bipose_metrics::ad(p, &gt_c, &few, model.symmetric) < thr),
            );
        }
    }
    let tg = correspondence_targets(
        cfg,
        sample.scene_points.view(),
        sample.scene_normals.view(),
        model.points.view(),
        model.normals.view(),
        &gt_c,
        pr_has_attention(inf),
    );
    let pr = &inf.predictions;
    let (a, b) = correspondence_errors(
        pr.s2m_xyz.view(),
        pr.s2m_nrm.view(),
        as_2d(&tg.s2m_xyz).view(),
        as_2d(&tg.s2m_nrm).view(),
    );
    out.s2m_xyz_mm = 1000.0 * a;
    out.s2m_nrm_deg = b;
    let (a, b) = correspondence_errors(
        pr.m2s_xyz.view(),
        pr.m2s_nrm.view(),
        as_2d(&tg.m2s_xyz).view(),
        as_2d(&tg.m2s_nrm).view(),
    );
    out.m2s_xyz_mm = 1000.0 * a;
    out.m2s_nrm_deg = b;
    if let Some(m) = &pr.attention {
        attention_diagnostics(&mut out, cfg, m, &tg, sample, model, thr);
    }
    out
}

/// A target tensor as `[N, 3]` rows (empty when it is not two-dimensional).
fn as_2d(a: &bipose_tensor::Array) -> Array2<f32> {
    a.clone()
        .into_dimensionality::<ndarray::Ix2>()
        .unwrap_or_else(|_| Array2::zeros((0, 3)))
}

/// The attention part of [`sample_diagnostics`]: the predicted map `m`'s entropy and hit rate,
/// the target distribution's, and (invariant PSN input) the descriptor map's hit rate.
fn attention_diagnostics(
    out: &mut SampleDiagnostics,
    cfg: &ModelConfig,
    m: &Array2<f32>,
    tg: &CorrespondenceTargets,
    sample: &Sample,
    model: &ObjectModel,
    thr: f64,
) {
    let scene_model = rows(as_2d(&tg.s2m_xyz).view());
    let model_rows = rows(model.points.view());
    if let Some((h, hit)) = attention_stats(m, &scene_model, &model_rows, thr) {
        out.att_entropy = Some(h);
        out.att_log_n = Some((m.ncols() as f64).ln());
        out.att_hit = Some(hit);
    }
    let power = match cfg.attention.loss {
        bipose_attention::AttentionLoss::Kl => cfg.attention.kl_target_power,
        bipose_attention::AttentionLoss::Mse => 1.0,
    };
    if let Some(p) = tg
        .attention
        .as_ref()
        .and_then(|w| bipose_attention::row_distribution(w, power).ok())
    {
        let n = p.shape()[0].max(1) as f64;
        let h: f64 = p
            .iter()
            .map(|&v| {
                if v > 0.0 {
                    -(v as f64) * (v as f64).ln()
                } else {
                    0.0
                }
            })
            .sum();
        out.att_target_entropy = Some(h / n);
        if let Ok(p2) = p.into_dimensionality::<ndarray::Ix2>() {
            out.att_target_hit =
                attention_stats(&p2, &scene_model, &model_rows, thr).map(|(_, hit)| hit);
        }
    }
    if cfg.attention.psn_input == bipose_attention::PsnInput::Invariant {
        out.att_descriptor_hit = descriptor_map(cfg, sample, model)
            .and_then(|m| attention_stats(&m, &scene_model, &model_rows, thr))
            .map(|(_, hit)| hit);
    }
}

/// `[N, M]` one-hot rows: scene point i → the model point whose invariant descriptor
/// (`bipose_attention::invariant`, at the model cloud's diameter) is nearest to its own, from the
/// same `[xyz, normal]` inputs the network builds.
fn descriptor_map(cfg: &ModelConfig, sample: &Sample, model: &ObjectModel) -> Option<Array2<f32>> {
    let s_geo = SceneInput::from_sample(cfg, sample).ok()?.geo;
    let m_geo = ModelInput::from_object(cfg, model).ok()?.geo;
    let scale = bipose_attention::cloud_diameter(&m_geo).ok()?;
    let fs = bipose_attention::invariant_features(&s_geo, scale).ok()?;
    let fm = bipose_attention::invariant_features(&m_geo, scale).ok()?;
    let fs = fs.into_dimensionality::<ndarray::Ix2>().ok()?;
    let fm = fm.into_dimensionality::<ndarray::Ix2>().ok()?;
    let mut out = Array2::zeros((fs.nrows(), fm.nrows()));
    for (i, a) in fs.outer_iter().enumerate() {
        let mut best = (f32::INFINITY, 0usize);
        for (j, b) in fm.outer_iter().enumerate() {
            let d: f32 = a.iter().zip(b.iter()).map(|(x, y)| (x - y) * (x - y)).sum();
            if d < best.0 {
                best = (d, j);
            }
        }
        out[[i, best.1]] = 1.0;
    }
    Some(out)
}

fn pr_has_attention(inf: &Inference) -> bool {
    inf.predictions.attention.is_some()
}

fn mean(v: impl Iterator<Item = f64>) -> Option<f64> {
    let (s, n) = v.fold((0.0, 0usize), |(s, n), x| (s + x, n + 1));
    (n > 0).then(|| s / n as f64)
}

fn pct(v: impl Iterator<Item = bool>) -> Option<f64> {
    mean(v.map(|b| if b { 100.0 } else { 0.0 }))
}

impl ValDiagnostics {
    /// Means over the samples (`None` where no sample has the value).
    pub fn aggregate(s: &[SampleDiagnostics]) -> Self {
        if s.is_empty() {
            return Self::default();
        }
        let hit = |b: usize| pct(s.iter().filter_map(|d| d.hit[b]));
        let orc = |b: usize| pct(s.iter().filter_map(|d| d.oracle[b]));
        let rot = |b: usize| mean(s.iter().filter_map(|d| d.rot_err_deg[b]));
        Self {
            val_diag_samples: Some(s.len()),
            val_ad_pct_reg: hit(0),
            val_ad_pct_s2m: hit(1),
            val_ad_pct_m2s: hit(2),
            val_ad_pct_fused: hit(FUSED),
            val_oracle_pct_reg: orc(0),
            val_oracle_pct_s2m: orc(1),
            val_oracle_pct_m2s: orc(2),
            val_rot_deg_reg: rot(0),
            val_rot_deg_s2m: rot(1),
            val_rot_deg_m2s: rot(2),
            val_rot_deg_fused: rot(FUSED),
            val_s2m_xyz_mm: mean(s.iter().map(|d| d.s2m_xyz_mm)),
            val_s2m_nrm_deg: mean(s.iter().map(|d| d.s2m_nrm_deg)),
            val_m2s_xyz_mm: mean(s.iter().map(|d| d.m2s_xyz_mm)),
            val_m2s_nrm_deg: mean(s.iter().map(|d| d.m2s_nrm_deg)),
            val_att_entropy: mean(s.iter().filter_map(|d| d.att_entropy)),
            val_att_log_n: mean(s.iter().filter_map(|d| d.att_log_n)),
            val_att_hit_pct: mean(s.iter().filter_map(|d| d.att_hit)).map(|v| 100.0 * v),
            val_att_target_entropy: mean(s.iter().filter_map(|d| d.att_target_entropy)),
            val_att_target_hit_pct: mean(s.iter().filter_map(|d| d.att_target_hit))
                .map(|v| 100.0 * v),
            val_att_descriptor_hit_pct: mean(s.iter().filter_map(|d| d.att_descriptor_hit))
                .map(|v| 100.0 * v),
        }
    }

    /// One line for the console.
    pub fn line(&self) -> String {
        let f = |v: Option<f64>| v.map_or("-".to_string(), |x| format!("{x:.1}"));
        format!(
            "val ADD(-S)<0.1d %: reg {} s2m {} m2s {} fused {} | oracle %: reg {} s2m {} m2s {} | \
             rot err °: reg {} s2m {} m2s {} fused {} | s2m {} mm {}° | m2s {} mm {}° | \
             attention H {} / log N {} (target {}), argmax hit {} % (target {} %{})",
            f(self.val_ad_pct_reg),
            f(self.val_ad_pct_s2m),
            f(self.val_ad_pct_m2s),
            f(self.val_ad_pct_fused),
            f(self.val_oracle_pct_reg),
            f(self.val_oracle_pct_s2m),
            f(self.val_oracle_pct_m2s),
            f(self.val_rot_deg_reg),
            f(self.val_rot_deg_s2m),
            f(self.val_rot_deg_m2s),
            f(self.val_rot_deg_fused),
            f(self.val_s2m_xyz_mm),
            f(self.val_s2m_nrm_deg),
            f(self.val_m2s_xyz_mm),
            f(self.val_m2s_nrm_deg),
            self.val_att_entropy
                .map_or("-".into(), |v| format!("{v:.3}")),
            self.val_att_log_n.map_or("-".into(), |v| format!("{v:.3}")),
            self.val_att_target_entropy
                .map_or("-".into(), |v| format!("{v:.3}")),
            f(self.val_att_hit_pct),
            f(self.val_att_target_hit_pct),
            self.val_att_descriptor_hit_pct
                .map_or(String::new(), |v| format!(", nearest descriptor {v:.1} %")),
        )
    }
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;
    use ndarray::array;

    #[test]
    fn perfect_correspondences_have_zero_error() {
        let p = array![[0.1f32, 0.0, 0.2], [0.0, -0.3, 0.05]];
        let n = array![[0.0f32, 0.0, 1.0], [0.6, 0.8, 0.0]];
        let (e, a) = correspondence_errors(p.view(), n.view(), p.view(), n.view());
        assert!(e.abs() < 1e-12 && a.abs() < 1e-3, "{e} {a}");
        // One point off by 3 cm, one normal turned 90°: mean 15 mm, 45°.
        let q = array![[0.1f32, 0.03, 0.2], [0.0, -0.3, 0.05]];
        let m = array![[1.0f32, 0.0, 0.0], [0.6, 0.8, 0.0]];
        let (e, a) = correspondence_errors(q.view(), m.view(), p.view(), n.view());
        assert!(
            (1000.0 * e - 15.0).abs() < 1e-3 && (a - 45.0).abs() < 1e-3,
            "{e} {a}"
        );
    }

    fn points(k: usize) -> Vec<Vector3<f64>> {
        (0..k)
            .map(|i| Vector3::new(0.01 * i as f64, 0.02 * (i % 3) as f64, 0.0))
            .collect()
    }

    #[test]
    fn uniform_attention_has_entropy_log_n() {
        let model = points(16);
        let m = Array2::<f32>::from_elem((5, 16), 1.0 / 16.0);
        let (h, _) = attention_stats(&m, &model[..5], &model, 0.001).unwrap();
        assert!((h - (16f64).ln()).abs() < 1e-5, "{h}");
    }

    #[test]
    fn attention_on_the_gt_nearest_point_hits_every_row_with_zero_entropy() {
        let model = points(16);
        let scene: Vec<_> = [3usize, 7, 11]
            .iter()
            .map(|&j| model[j] + Vector3::new(0.0, 0.0, 1e-4))
            .collect();
        let mut m = Array2::<f32>::zeros((3, 16));
        for (i, &j) in [3usize, 7, 11].iter().enumerate() {
            m[[i, j]] = 1.0;
        }
        let (h, hit) = attention_stats(&m, &scene, &model, 0.001).unwrap();
        assert!(h.abs() < 1e-12 && (hit - 1.0).abs() < 1e-12);
        // Every row pointing at a far point: no hits.
        let mut far = Array2::<f32>::zeros((3, 16));
        for i in 0..3 {
            far[[i, 15]] = 1.0;
        }
        let (_, hit) = attention_stats(&far, &scene, &model, 0.001).unwrap();
        assert_eq!(hit, 0.0);
    }

    #[test]
    fn perfect_predictions_give_zero_errors_and_full_hit_rates() {
        use bipose_model::synthetic;
        let cfg = ModelConfig::tiny();
        let obj = synthetic::object(cfg.object_ids[0], cfg.n_points, 3);
        let gt = synthetic::pose([0.4, -0.3, 1.2], [0.02, -0.01, 0.6]);
        let s = synthetic::sample(&cfg, &obj, &gt, 5);
        let gt_c = ModelToCamera::new(gt.cam_r_model, gt.cam_t_model - s.centroid);
        let tg = correspondence_targets(
            &cfg,
            s.scene_points.view(),
            s.scene_normals.view(),
            obj.points.view(),
            obj.normals.view(),
            &gt_c,
            false,
        );
        let two = |a: bipose_tensor::Array| a.into_dimensionality::<ndarray::Ix2>().unwrap();
        let n = cfg.n_points;
        let q = bipose_geom::rotation::quat_from_matrix(&gt.cam_r_model);
        let quat = Array2::from_shape_fn((n, 4), |(_, c)| q[c] as f32);
        let trans = Array2::from_shape_fn((n, 3), |(_, c)| gt_c.cam_t_model[c] as f32);
        let s2m_xyz = two(tg.s2m_xyz);
        // Attention: each row one-hot on the model point nearest to its GT model-frame point.
        let model_pts = rows(obj.points.view());
        let tree = KdTree3::new(&model_pts).unwrap();
        let mut att = Array2::<f32>::zeros((n, n));
        for (i, p) in rows(s2m_xyz.view()).iter().enumerate() {
            att[[i, tree.nearest(p).0]] = 1.0;
        }
        let pred = bipose_model::Predictions {
            s2m_xyz,
            s2m_nrm: two(tg.s2m_nrm),
            quat,
            trans,
            m2s_xyz: two(tg.m2s_xyz),
            m2s_nrm: two(tg.m2s_nrm),
            attention: Some(att),
        };
        let step = bipose_model::pose_step(&cfg, &pred, &s, &obj).unwrap();
        let unc = |p: &ModelToCamera| ModelToCamera::new(p.cam_r_model, p.cam_t_model + s.centroid);
        let inf = Inference {
            pose: unc(&step.pose),
            pose_centred: step.pose,
            branch_poses: step.branch_poses.map(|b| b.as_ref().map(unc)),
            pose_step: step,
            predictions: pred,
            timings: Default::default(),
        };
        let d = sample_diagnostics(&cfg, &inf, &s, &obj, &gt);
        assert_eq!(d.hit, [Some(true); 4]);
        assert_eq!(d.oracle, [Some(true); 3]);
        assert!(d.s2m_xyz_mm < 1e-3 && d.m2s_xyz_mm < 1e-3, "{d:?}");
        assert!(d.s2m_nrm_deg < 0.1 && d.m2s_nrm_deg < 0.1, "{d:?}");
        assert!(d.rot_err_deg.iter().all(|r| r.unwrap() < 0.1), "{d:?}");
        assert!(d.att_entropy.unwrap().abs() < 1e-9);
        assert_eq!(d.att_hit, Some(1.0));
        assert!((d.att_log_n.unwrap() - (n as f64).ln()).abs() < 1e-12);
        let t = d.att_target_hit.unwrap();
        assert!((0.0..=1.0).contains(&t), "{t}");
        // A distance-only PPF target peaks at the GT-nearest model point in every row.
        let mut cfg_d = cfg.clone();
        cfg_d.ppf.use_theta_d = false;
        cfg_d.ppf.use_theta = false;
        let dd = sample_diagnostics(&cfg_d, &inf, &s, &obj, &gt);
        assert_eq!(dd.att_target_hit, Some(1.0));
        // The nearest-descriptor rate exists only for the invariant PSN input.
        assert_eq!(d.att_descriptor_hit, None);
        let mut cfg_i = cfg.clone();
        cfg_i.attention.psn_input = bipose_attention::PsnInput::Invariant;
        let di = sample_diagnostics(&cfg_i, &inf, &s, &obj, &gt);
        let h = di.att_descriptor_hit.unwrap();
        assert!((0.0..=1.0).contains(&h), "{h}");
    }

    /// A scene that is the whole model cloud, rotated: every point's nearest descriptor is its
    /// own, so every row hits.
    #[test]
    fn descriptors_of_a_rotated_copy_match_every_point() {
        use bipose_model::synthetic;
        let cfg = ModelConfig::tiny();
        let obj = synthetic::object(cfg.object_ids[0], cfg.n_points, 3);
        let gt = synthetic::pose([0.4, -0.3, 1.2], [0.02, -0.01, 0.6]);
        let mut s = synthetic::sample(&cfg, &obj, &gt, 5);
        let r = gt.cam_r_model;
        for (i, (p, n)) in rows(obj.points.view())
            .iter()
            .zip(rows(obj.normals.view()))
            .enumerate()
        {
            let (p, n) = (r * p, r * n);
            for c in 0..3 {
                s.scene_points[[i, c]] = p[c] as f32;
                s.scene_normals[[i, c]] = n[c] as f32;
            }
        }
        let m = descriptor_map(&cfg, &s, &obj).unwrap();
        let model = rows(obj.points.view());
        let (_, hit) = attention_stats(&m, &model, &model, 1e-6).unwrap();
        assert_eq!(hit, 1.0);
        // Reversing the scene's order moves every one-hot column with it.
        let mut rev = s.clone();
        for i in 0..cfg.n_points {
            for c in 0..3 {
                rev.scene_points[[i, c]] = s.scene_points[[cfg.n_points - 1 - i, c]];
                rev.scene_normals[[i, c]] = s.scene_normals[[cfg.n_points - 1 - i, c]];
            }
        }
        let m = descriptor_map(&cfg, &rev, &obj).unwrap();
        let (_, hit) = attention_stats(&m, &model, &model, 1e-6).unwrap();
        assert!(hit < 0.1, "{hit}");
    }

    #[test]
    fn aggregate_means_and_percentages() {
        let a = SampleDiagnostics {
            hit: [Some(true), Some(false), None, Some(true)],
            oracle: [Some(true), Some(true), None],
            rot_err_deg: [Some(10.0), None, None, Some(2.0)],
            s2m_xyz_mm: 4.0,
            att_entropy: Some(1.0),
            att_hit: Some(0.5),
            att_target_hit: Some(0.25),
            ..Default::default()
        };
        let b = SampleDiagnostics {
            hit: [Some(false), Some(false), None, Some(true)],
            oracle: [Some(false), Some(true), None],
            rot_err_deg: [Some(20.0), None, None, Some(4.0)],
            s2m_xyz_mm: 8.0,
            ..Default::default()
        };
        let v = ValDiagnostics::aggregate(&[a, b]);
        assert_eq!(v.val_ad_pct_reg, Some(50.0));
        assert_eq!(v.val_ad_pct_s2m, Some(0.0));
        assert_eq!(v.val_ad_pct_m2s, None);
        assert_eq!(v.val_ad_pct_fused, Some(100.0));
        assert_eq!(v.val_oracle_pct_reg, Some(50.0));
        assert_eq!(v.val_rot_deg_reg, Some(15.0));
        assert_eq!(v.val_s2m_xyz_mm, Some(6.0));
        assert_eq!(v.val_att_entropy, Some(1.0));
        assert_eq!(v.val_att_hit_pct, Some(50.0));
        assert_eq!(v.val_att_target_hit_pct, Some(25.0));
        assert!(v.line().contains("fused 100.0"));
        assert!(v.line().contains("(target 25.0 %)"), "{}", v.line());
        // Old records (no such keys) deserialise to all-None.
        let old: ValDiagnostics = serde_json::from_str("{}").unwrap();
        assert_eq!(old, ValDiagnostics::default());
    }
}
