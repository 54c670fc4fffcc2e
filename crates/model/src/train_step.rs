//! One training step over a batch of samples: data-parallel across cores (rayon), one
//! [`Graph`] per sample on each worker over the shared `&ParamStore`, gradients summed.
//!
//! The loss of a sample is `L = φ₁·L_d + φ₂·L_s + φ₃·L_m + φ₄·L_att (+ w_r·L_r)`
//! ([`crate::losses`]; `L_att` MSE or KL by `attention.loss`); like
//! BiCo-Net the losses (and gradients) of the samples of one optimiser step are summed, not
//! averaged. Gradient accumulation to an effective batch (`accumulate` = 8) is done by the caller
//! with `bipose_tensor::GradAccumulator`.

use crate::config::SymmetricTargets;
use crate::error::{ModelError, Result};
use crate::losses::{
    add_target, adds_target, correspondence_loss, points_transposed, pose_loss_matrices,
    rotation_loss, LossBreakdown,
};
use crate::network::{ModelInput, Network, Outputs, SceneInput};
use crate::targets::{
    centred_gt, correspondence_targets, mean_regression_pose, nearest_symmetric_pose,
};
use bipose_attention::{attention_kl, attention_loss, row_distribution, AttentionLoss};
use bipose_data::{ObjectModel, Sample};
use bipose_nn::Fwd;
use bipose_tensor::{Graph, ParamGrads, ParamStore, Var};
use ndarray::{s, Array2, Axis};
use rayon::prelude::*;
use std::time::Instant;

/// One training sample with its object.
#[derive(Clone, Copy)]
pub struct TrainItem<'a> {
    /// The preprocessed sample (with its GT pose).
    pub sample: &'a Sample,
    /// The object's model points.
    pub model: &'a ObjectModel,
    /// Model-frame symmetries of the object (only used by
    /// `SymmetricTargets::NearestSymmetry`; may be empty).
    pub symmetries: &'a [bipose_geom::symmetry::SymmetryTransform],
}

/// Timings of one sample's step, milliseconds.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct StepTimings {
    /// Forward pass and targets.
    pub forward_ms: f64,
    /// Backward pass.
    pub backward_ms: f64,
}

/// The result of [`train_step`].
#[derive(Clone)]
pub struct StepOutcome {
    /// Loss values per sample, in input order.
    pub losses: Vec<LossBreakdown>,
    /// Per-sample timings, in input order.
    pub timings: Vec<StepTimings>,
    /// Gradients summed over the samples.
    pub grads: ParamGrads,
}

impl StepOutcome {
    /// The summed loss values.
    pub fn total(&self) -> LossBreakdown {
        self.losses
            .iter()
            .fold(LossBreakdown::default(), |a, b| a.add(b))
    }
}

/// The loss of one sample recorded on `f`'s graph, with its values.
///
/// # Shapes
/// The sample must have `n_points` points and a `crop_size`² crop; its object `n_points` model points.
pub fn sample_loss<'g>(
    net: &Network,
    f: &Fwd<'g>,
    item: &TrainItem<'_>,
    epoch: usize,
) -> Result<(Var<'g>, LossBreakdown, Outputs<'g>)> {
    let cfg = &net.cfg;
    let sample = item.sample;
    let scene = SceneInput::from_sample(cfg, sample)?;
    let model = ModelInput::from_object(cfg, item.model)?;
    let cls = cfg.class_of(sample.obj_id)?;
    let out = net.forward_full(f, &scene, &model, cls)?;
    let gt = centred_gt(sample)?;
    let sym = sample.symmetric && epoch >= cfg.loss.symmetric_from_epoch;
    let target_pose = if sym {
        let est = mean_regression_pose(&out.quat.value(), &out.trans.value())?;
        match cfg.loss.symmetric_targets {
            SymmetricTargets::SelfPose => est,
            SymmetricTargets::NearestSymmetry => nearest_symmetric_pose(&gt, item.symmetries, &est),
        }
    } else {
        gt
    };
    let tg = correspondence_targets(
        cfg,
        sample.scene_points.view(),
        sample.scene_normals.view(),
        item.model.points.view(),
        item.model.normals.view(),
        &target_pose,
        out.attention.is_some(),
    );
    let eps = cfg.loss.normal_weight;
    let l_s = correspondence_loss(
        out.s2m_xyz,
        out.s2m_nrm,
        f.constant(tg.s2m_xyz),
        f.constant(tg.s2m_nrm),
        eps,
    )?;
    let l_m = correspondence_loss(
        out.m2s_xyz,
        out.m2s_nrm,
        f.constant(tg.m2s_xyz),
        f.constant(tg.m2s_nrm),
        eps,
    )?;

    // Pose loss on the first `loss_points` model points (a prefix of the fixed FPS order).
    let m = cfg.loss.loss_points.min(item.model.points.nrows());
    let pts = item.model.points.slice(s![..m, ..]);
    let r = gt.cam_r_model.map(|v| v as f32);
    let t = gt.cam_t_model.map(|v| v as f32);
    let mut gt_pts = Array2::<f32>::zeros((m, 3));
    for (j, mut row) in gt_pts.axis_iter_mut(Axis(0)).enumerate() {
        for a in 0..3 {
            row[a] =
                r[(a, 0)] * pts[[j, 0]] + r[(a, 1)] * pts[[j, 1]] + r[(a, 2)] * pts[[j, 2]] + t[a];
        }
    }
    let target = if sym {
        adds_target(&out.quat.value(), &out.trans.value(), pts, gt_pts.view())?
    } else {
        add_target(gt_pts.view())
    };
    let l_d = pose_loss_matrices(
        out.rot,
        out.trans,
        f.constant(points_transposed(pts)),
        f.constant(target),
    )?;

    let phi = cfg.loss.phi;
    let mut total = l_d
        .mul_scalar(phi[0])
        .add(l_s.mul_scalar(phi[1]))?
        .add(l_m.mul_scalar(phi[2]))?;
    let mut att = 0.0;
    if let (Some(map), Some(logits), Some(w)) = (out.attention, out.attention_logits, tg.attention)
    {
        let l_att = match cfg.attention.loss {
            AttentionLoss::Mse => attention_loss(map, f.constant(w))?,
            AttentionLoss::Kl => attention_kl(
                logits,
                &row_distribution(&w, cfg.attention.kl_target_power)?,
            )?,
        };
        att = l_att.item()?;
        total = total.add(l_att.mul_scalar(phi[3]))?;
    }
    let mut rot = 0.0;
    let rw = cfg.loss.rotation_weight;
    let rot_target = if !sample.symmetric {
        Some(gt.cam_r_model)
    } else if sym && cfg.loss.symmetric_targets == SymmetricTargets::NearestSymmetry {
        Some(target_pose.cam_r_model)
    } else {
        None
    };
    if let (true, Some(r_gt)) = (rw > 0.0, rot_target) {
        let l_r = rotation_loss(out.rot, &r_gt)?;
        rot = l_r.item()?;
        total = total.add(l_r.mul_scalar(rw))?;
    }
    let lb = LossBreakdown {
        total: total.item()?,
        pose: l_d.item()?,
        s2m: l_s.item()?,
        m2s: l_m.item()?,
        att,
        rot,
    };
    if !lb.total.is_finite() {
        return Err(ModelError::Numeric {
            what: "loss",
            detail: format!("{lb:?} for object {}", sample.obj_id),
        });
    }
    Ok((total, lb, out))
}

/// Forward, loss and backward of one sample on its own graph.
pub fn sample_grads(
    net: &Network,
    store: &ParamStore,
    item: &TrainItem<'_>,
    epoch: usize,
) -> Result<(LossBreakdown, StepTimings, ParamGrads)> {
    let g = Graph::new();
    let f = Fwd::new(&g, store);
    let t0 = Instant::now();
    let (loss, lb, _) = sample_loss(net, &f, item, epoch)?;
    let t1 = Instant::now();
    let grads = g.backward(loss)?.into_params();
    let t2 = Instant::now();
    let ms = |a: Instant, b: Instant| (b - a).as_secs_f64() * 1e3;
    Ok((
        lb,
        StepTimings {
            forward_ms: ms(t0, t1),
            backward_ms: ms(t1, t2),
        },
        grads,
    ))
}

/// Losses and summed gradients of a batch (samples in parallel, one graph each).
pub fn train_step(
    net: &Network,
    store: &ParamStore,
    items: &[TrainItem<'_>],
    epoch: usize,
) -> Result<StepOutcome> {
    if items.is_empty() {
        return Err(ModelError::Input {
            field: "batch",
            expected: "at least one sample".into(),
            got: "0".into(),
        });
    }
    let per: Vec<(LossBreakdown, StepTimings, ParamGrads)> = items
        .par_iter()
        .map(|it| sample_grads(net, store, it, epoch))
        .collect::<Result<Vec<_>>>()?;
    let mut grads = ParamGrads::default();
    let mut losses = Vec::with_capacity(per.len());
    let mut timings = Vec::with_capacity(per.len());
    for (lb, tm, g) in per {
        grads.add_assign(&g);
        losses.push(lb);
        timings.push(tm);
    }
    Ok(StepOutcome {
        losses,
        timings,
        grads,
    })
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;
    use crate::config::{ModelConfig, RotationRepr};
    use crate::synthetic;
    use bipose_attention::Temperature;
    use bipose_tensor::seeded_rng;

    fn grads_with(cfg: &ModelConfig) -> (LossBreakdown, ParamGrads, ParamStore) {
        let mut store = ParamStore::new();
        let net = Network::new(cfg, &mut store, &mut seeded_rng(3)).unwrap();
        let obj = synthetic::object(cfg.object_ids[0], cfg.n_points, 1);
        let gt = synthetic::pose([0.3, -0.2, 0.5], [0.01, -0.02, 0.7]);
        let s = synthetic::sample(cfg, &obj, &gt, 2);
        let item = TrainItem {
            sample: &s,
            model: &obj,
            symmetries: &[],
        };
        let (lb, _, g) = sample_grads(&net, &store, &item, 0).unwrap();
        (lb, g, store)
    }

    #[test]
    fn six_d_kl_and_rotation_term_give_finite_losses_and_gradients() {
        let mut cfg = ModelConfig::tiny();
        cfg.heads.rotation = RotationRepr::SixD;
        cfg.attention.loss = AttentionLoss::Kl;
        cfg.attention.kl_target_power = 4.0;
        cfg.attention.map.temperature = Temperature::Learnable { init: 0.1 };
        cfg.loss.phi[3] = 1.0;
        cfg.loss.rotation_weight = 0.05;
        let (lb, g, store) = grads_with(&cfg);
        assert!(lb.total.is_finite() && g.is_finite());
        assert!(lb.rot > 0.0 && lb.rot <= 8.0 + 1e-4, "{lb:?}");
        assert!(
            lb.att > 0.0,
            "KL against a non-uniform target is positive: {lb:?}"
        );
        let want = lb.pose + lb.s2m + lb.m2s + lb.att + 0.05 * lb.rot;
        assert!((lb.total - want).abs() < 1e-4 * want.max(1.0), "{lb:?}");
        // The attention temperature and the regression head's last layer get gradients.
        for name in ["attention.log_tau", "head_reg.l4.weight"] {
            let id = store.id(name).unwrap();
            let gv = g
                .get(id)
                .unwrap_or_else(|| panic!("no gradient for {name}"));
            assert!(gv.iter().any(|v| *v != 0.0), "{name}");
        }
        // The paper's defaults: no rotation term, MSE attention.
        let (lb, _, _) = grads_with(&ModelConfig::tiny());
        assert_eq!(lb.rot, 0.0);
        assert!(lb.att > 0.0 && lb.att < 0.1, "{lb:?}");
    }
}
