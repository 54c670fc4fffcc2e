//! The BOP19 evaluation: errors, matching per error type and threshold, average recalls
//! (bop_toolkit `scripts/eval_bop19_pose.py` → `eval_calc_errors.py` + `eval_calc_scores.py`).
//!
//! # Steps
//! 1. Every estimate must name an object of the dataset
//!    ([`MetricsError::UnknownResultObject`] otherwise). Estimates of a `(scene, image,
//!    object)` that is not a target are ignored; of a target, the `inst_count` best by
//!    score are evaluated (descending, stable), the others ignored ([`Counts`]).
//! 2. Each evaluated estimate gets its errors against every GT instance of its object in
//!    the image: MSSD / diameter (∞ when `‖t_e − t_g‖ ≥ diameter`), MSPD · 640 / width,
//!    and, when [`VsdInputs`] are given, VSD for each τ (1 when the bounding-sphere
//!    projections do not overlap). Estimates are processed in parallel (rayon; results
//!    do not depend on scheduling).
//! 3. Per error type and threshold θ (and τ for VSD): valid GT instances, greedy matching
//!    with `error < θ`, pooled recall ([`super::matching`]).
//! 4. `AR_MSSD`, `AR_MSPD`: means of the 10 recalls; `AR_VSD`: mean of the 10 × 10;
//!    `AR = (AR_VSD + AR_MSSD + AR_MSPD) / 3` when VSD was computed.
//!
//! Per object the same recalls are reported over its own valid instances (bop_toolkit's
//! `obj_recalls`; an object without targets has recall 0, and `mean_obj_recall`
//! averages over all objects of the dataset as bop_toolkit does). The ranking uses the
//! pooled values.
//!
//! Without [`VsdInputs`], or when [`super::TestDepth`] has no depth for a target image,
//! the outcome has MSSD and MSPD only, `vsd = None` and the reason in `vsd_skipped`.

use super::dataset::Bop19Data;
use super::matching::{match_greedy, valid_gt_mask, Recall};
use super::mspd::mspd_px;
use super::mssd::{mssd_mm, spheres_overlap};
use super::vsd::{
    projected_region, sphere_projections_overlap, vsd_errors, DepthMap, DepthRenderer, PixelRegion,
    TestDepth,
};
use super::{np_arange, np_mean, rt_mm, symmetries_mm, SymmetryMm};
use crate::csv::BopEstimate;
use crate::error::{MetricsError, Result};
use bipose_geom::{CameraIntrinsics, ModelToCamera};
use rayon::prelude::*;
use serde::{Deserialize, Serialize};
use std::collections::{BTreeMap, HashMap};
use std::path::{Path, PathBuf};

/// Evaluation settings; `Default` is BOP19 (`eval_bop19_pose.py`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct Params {
    /// Discretisation of continuous symmetries (bop_toolkit `max_sym_disc_step`): 0.01.
    pub max_sym_disc_step: f64,
    /// MSSD correctness thresholds as fractions of the diameter: 0.05, 0.10, …, 0.50.
    pub mssd_thresholds: Vec<f64>,
    /// MSPD correctness thresholds in px for a 640 px wide image: 5, 10, …, 50.
    pub mspd_thresholds_px: Vec<f64>,
    /// VSD visibility tolerance δ, mm: 15 (ITODD: 5, see [`Params::for_dataset`]).
    pub vsd_delta_mm: f64,
    /// VSD misalignment tolerances τ (× diameter when normalised): 0.05, …, 0.50.
    pub vsd_taus: Vec<f64>,
    /// Whether τ is relative to the diameter: true.
    pub vsd_normalized_by_diameter: bool,
    /// VSD correctness thresholds: 0.05, …, 0.50.
    pub vsd_thresholds: Vec<f64>,
    /// Minimum GT visibility; −1 = the `inst_count` most visible instances per target.
    pub visib_gt_min: f64,
    /// Render only the projected model's bounding box grown by this many pixels
    /// (`Some(2)`); `None` renders whole images.
    pub vsd_region_margin_px: Option<u32>,
}

impl Default for Params {
    fn default() -> Self {
        let fractions = np_arange(0.05, 0.51, 0.05);
        Self {
            max_sym_disc_step: 0.01,
            mssd_thresholds: fractions.clone(),
            mspd_thresholds_px: np_arange(5.0, 51.0, 5.0),
            vsd_delta_mm: 15.0,
            vsd_taus: fractions.clone(),
            vsd_normalized_by_diameter: true,
            vsd_thresholds: fractions,
            visib_gt_min: -1.0,
            vsd_region_margin_px: Some(2),
        }
    }
}

impl Params {
    /// BOP19 settings for a dataset name (`vsd_deltas`: 5 mm for `itodd`, else 15 mm).
    pub fn for_dataset(name: &str) -> Self {
        let mut p = Self::default();
        if name == "itodd" {
            p.vsd_delta_mm = 5.0;
        }
        p
    }

    fn check(&self) -> Result<()> {
        let bad = |what: &str, detail: String| {
            Err(MetricsError::Input {
                what: format!("Params.{what}"),
                detail,
            })
        };
        if !(self.max_sym_disc_step.is_finite() && self.max_sym_disc_step > 0.0) {
            return bad(
                "max_sym_disc_step",
                format!("{}; expected > 0", self.max_sym_disc_step),
            );
        }
        for (name, v) in [
            ("mssd_thresholds", &self.mssd_thresholds),
            ("mspd_thresholds_px", &self.mspd_thresholds_px),
            ("vsd_taus", &self.vsd_taus),
            ("vsd_thresholds", &self.vsd_thresholds),
        ] {
            if v.is_empty() || v.iter().any(|t| t.is_nan()) {
                return bad(name, format!("{v:?}; expected a non-empty list of numbers"));
            }
        }
        if self.vsd_delta_mm.is_nan() || self.visib_gt_min.is_nan() {
            return bad("vsd_delta_mm / visib_gt_min", "NaN".into());
        }
        Ok(())
    }
}

/// What VSD needs from the application.
#[derive(Clone, Copy)]
pub struct VsdInputs<'a> {
    /// Renders one object's depth at a pose.
    pub renderer: &'a dyn DepthRenderer,
    /// Gives the test depth images.
    pub depth: &'a dyn TestDepth,
}

/// The recall at one threshold (and τ for VSD).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ThresholdRecall {
    /// VSD's τ (`None` for MSSD, MSPD).
    pub tau: Option<f64>,
    /// The correctness threshold θ (MSSD: × diameter; MSPD: px at 640 px width; VSD: 0..1).
    pub threshold: f64,
    /// Pooled `tp_count / targets_count` (what AR averages).
    pub recall: f64,
    /// Matched valid GT instances.
    pub tp_count: usize,
    /// Valid GT instances.
    pub targets_count: usize,
    /// Mean of the per-object recalls over all objects of the dataset.
    pub mean_obj_recall: f64,
}

/// One object's recalls.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ObjectRecall {
    /// Valid GT instances of the object.
    pub targets: usize,
    /// Mean of `recalls`.
    pub ar: f64,
    /// Recall at each entry of [`MetricOutcome::recalls`], same order.
    pub recalls: Vec<f64>,
}

/// The outcome of one error type.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct MetricOutcome {
    /// `mssd`, `mspd` or `vsd`.
    pub error_type: String,
    /// Average recall: mean of the pooled recalls.
    pub ar: f64,
    /// Mean over thresholds of `mean_obj_recall`.
    pub mean_obj_ar: f64,
    /// One entry per threshold (VSD: τ-major, then θ).
    pub recalls: Vec<ThresholdRecall>,
    /// Per object (every object of the dataset).
    pub per_object: BTreeMap<u32, ObjectRecall>,
}

/// Estimate and GT bookkeeping.
#[derive(Debug, Clone, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct Counts {
    /// Estimates given.
    pub estimates: usize,
    /// Estimates evaluated (the top `inst_count` of each target).
    pub evaluated: usize,
    /// Estimates of a `(scene, image, object)` that is not a target.
    pub not_target: usize,
    /// Estimates of a target beyond its `inst_count` best.
    pub beyond_inst_count: usize,
    /// Targets (`(scene, image, object)` entries) with no estimate at all.
    pub targets_without_estimate: usize,
    /// GT instances in the target images.
    pub gt_instances: usize,
    /// Valid GT instances (the denominator of the recalls).
    pub valid_gt_instances: usize,
}

/// Everything the BOP19 evaluation reports; serde-serialisable (`table.json`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Outcome {
    /// Dataset name.
    pub dataset: String,
    /// `(AR_VSD + AR_MSSD + AR_MSPD) / 3`; `None` when VSD was not computed.
    pub ar: Option<f64>,
    /// MSSD recalls.
    pub mssd: MetricOutcome,
    /// MSPD recalls.
    pub mspd: MetricOutcome,
    /// VSD recalls, when computed.
    pub vsd: Option<MetricOutcome>,
    /// Why VSD is missing (`None` when computed).
    pub vsd_skipped: Option<String>,
    /// Objects evaluated with symmetries (others: identity only).
    pub symmetric_objects: Vec<u32>,
    /// Mean over images of the per-image time (−1 when an estimate has time < 0), s.
    pub average_time_per_image_s: f64,
    /// Estimate and GT counts.
    pub counts: Counts,
    /// Doubts about the inputs that did not stop the evaluation ([`Bop19Data::warnings`]).
    pub warnings: Vec<String>,
    /// The settings used.
    pub params: Params,
}

impl Outcome {
    /// Pretty JSON.
    pub fn to_json(&self) -> Result<String> {
        serde_json::to_string_pretty(self).map_err(|source| MetricsError::Json {
            path: PathBuf::from("<memory>"),
            source,
        })
    }

    /// Writes [`Outcome::to_json`] to `path` atomically.
    pub fn write_json(&self, path: &Path) -> Result<()> {
        let text = self.to_json().map_err(|e| match e {
            MetricsError::Json { source, .. } => MetricsError::Json {
                path: path.to_path_buf(),
                source,
            },
            other => other,
        })?;
        bipose_geom::io::write_atomic(path, text.as_bytes()).map_err(|source| MetricsError::Io {
            path: path.to_path_buf(),
            source,
        })
    }
}

/// One evaluated estimate and its errors against the GT instances of its object.
struct EstErrors {
    /// GT indices of the image (same object), ascending.
    gt_ids: Vec<usize>,
    /// MSSD / diameter per GT.
    mssd: Vec<f64>,
    /// MSPD · 640 / width per GT.
    mspd: Vec<f64>,
    /// VSD per GT per τ (empty without VSD).
    vsd: Vec<Vec<f64>>,
}

/// One target and its evaluated estimates (indices into the `EstErrors` list, score order).
struct TargetEval {
    key: (u32, u32, u32),
    ests: Vec<usize>,
}

/// Evaluates `estimates` against `data` (see the module docs).
pub fn evaluate(
    data: &Bop19Data,
    estimates: &[BopEstimate],
    params: &Params,
    vsd: Option<VsdInputs<'_>>,
) -> Result<Outcome> {
    params.check()?;
    if data.width == 0 || data.height == 0 {
        return Err(MetricsError::Input {
            what: "dataset".into(),
            detail: format!("image size {}×{}", data.width, data.height),
        });
    }
    let known: Vec<u32> = data.objects.keys().copied().collect();
    for (i, e) in estimates.iter().enumerate() {
        if !data.objects.contains_key(&e.obj_id) {
            return Err(MetricsError::UnknownResultObject {
                obj_id: e.obj_id,
                estimate_index: i,
                known,
            });
        }
    }
    // Targets per image (a later duplicate replaces an earlier one, as in bop_toolkit).
    let mut im_targets: BTreeMap<(u32, u32), BTreeMap<u32, u32>> = BTreeMap::new();
    for t in &data.targets {
        if !data.images.contains_key(&(t.scene_id, t.im_id)) {
            return Err(MetricsError::Input {
                what: "dataset".into(),
                detail: format!(
                    "target (scene {}, im {}, obj {}) has no GT image",
                    t.scene_id, t.im_id, t.obj_id
                ),
            });
        }
        if !data.objects.contains_key(&t.obj_id) {
            return Err(MetricsError::Input {
                what: "dataset".into(),
                detail: format!("target object {} has no model", t.obj_id),
            });
        }
        im_targets
            .entry((t.scene_id, t.im_id))
            .or_default()
            .insert(t.obj_id, t.inst_count);
    }
    let mut groups: HashMap<(u32, u32, u32), Vec<usize>> = HashMap::new();
    for (i, e) in estimates.iter().enumerate() {
        groups
            .entry((e.scene_id, e.im_id, e.obj_id))
            .or_default()
            .push(i);
    }
    let mut counts = Counts {
        estimates: estimates.len(),
        ..Counts::default()
    };
    // Selected estimates, target by target.
    let mut selected: Vec<(usize, (u32, u32, u32))> = Vec::new();
    let mut target_evals: Vec<TargetEval> = Vec::new();
    for (&(scene_id, im_id), objs) in &im_targets {
        for (&obj_id, &inst_count) in objs {
            let key = (scene_id, im_id, obj_id);
            let mut order = groups.get(&key).cloned().unwrap_or_default();
            if order.is_empty() {
                counts.targets_without_estimate += 1;
            }
            order.sort_by(|&a, &b| estimates[b].score.total_cmp(&estimates[a].score));
            let keep = order.len().min(inst_count as usize);
            counts.beyond_inst_count += order.len() - keep;
            let mut ests = Vec::with_capacity(keep);
            for &i in &order[..keep] {
                ests.push(selected.len());
                selected.push((i, key));
            }
            target_evals.push(TargetEval { key, ests });
        }
    }
    counts.evaluated = selected.len();
    counts.not_target = groups
        .iter()
        .filter(|(&(s, i, o), _)| !im_targets.get(&(s, i)).is_some_and(|m| m.contains_key(&o)))
        .map(|(_, v)| v.len())
        .sum();
    // Valid GT masks per target image.
    let mut valid: BTreeMap<(u32, u32), Vec<bool>> = BTreeMap::new();
    for (&im_key, objs) in &im_targets {
        let im = &data.images[&im_key];
        let gts: Vec<(u32, f64)> = im.gts.iter().map(|g| (g.obj_id, g.visib_fract)).collect();
        counts.gt_instances += gts.len();
        let v = valid_gt_mask(&gts, objs, params.visib_gt_min);
        counts.valid_gt_instances += v.iter().filter(|&&b| b).count();
        valid.insert(im_key, v);
    }
    // Symmetry sets per object.
    let syms: BTreeMap<u32, Vec<SymmetryMm>> = data
        .objects
        .iter()
        .map(|(&id, o)| (id, symmetries_mm(&o.symmetries, params.max_sym_disc_step)))
        .collect();
    let width_factor = 640.0 / data.width as f64;
    // MSSD and MSPD.
    let mut errors: Vec<EstErrors> = selected
        .par_iter()
        .map(|&(i, (scene_id, im_id, obj_id))| {
            let est = &estimates[i].pose;
            let im = &data.images[&(scene_id, im_id)];
            let obj = &data.objects[&obj_id];
            let sym = &syms[&obj_id];
            let mut out = EstErrors {
                gt_ids: Vec::new(),
                mssd: Vec::new(),
                mspd: Vec::new(),
                vsd: Vec::new(),
            };
            for (g, gt) in im.gts.iter().enumerate() {
                if gt.obj_id != obj_id {
                    continue;
                }
                out.gt_ids.push(g);
                let e = if spheres_overlap(est, &gt.pose, obj.diameter_mm) {
                    mssd_mm(est, &gt.pose, &obj.points_mm, sym)
                } else {
                    f64::INFINITY
                };
                out.mssd.push(e / obj.diameter_mm);
                let p = mspd_px(est, &gt.pose, &im.k, &obj.points_mm, sym);
                out.mspd.push(width_factor * p);
            }
            out
        })
        .collect();
    // VSD.
    let mut vsd_skipped = None;
    let mut have_vsd = false;
    match vsd {
        None => vsd_skipped = Some("no depth renderer and test depth were given".to_string()),
        Some(inputs) => match compute_vsd(data, estimates, params, &selected, &mut errors, inputs)?
        {
            None => have_vsd = true,
            Some(reason) => vsd_skipped = Some(reason),
        },
    }
    let obj_ids: Vec<u32> = data.objects.keys().copied().collect();
    let score = |error_type: &str,
                 pairs: Vec<(Option<f64>, f64)>,
                 pick: &dyn Fn(&EstErrors, usize, usize) -> f64| {
        let mut recalls = Vec::with_capacity(pairs.len());
        let mut per_obj: BTreeMap<u32, Vec<f64>> =
            obj_ids.iter().map(|&o| (o, Vec::new())).collect();
        let mut obj_targets: BTreeMap<u32, usize> = obj_ids.iter().map(|&o| (o, 0)).collect();
        for (pi, &(tau, th)) in pairs.iter().enumerate() {
            let mut r = Recall::default();
            for t in &target_evals {
                let (scene_id, im_id, obj_id) = t.key;
                let im = &data.images[&(scene_id, im_id)];
                let v = &valid[&(scene_id, im_id)];
                let errs: Vec<Vec<(usize, f64)>> = t
                    .ests
                    .iter()
                    .map(|&e| {
                        let ee = &errors[e];
                        ee.gt_ids
                            .iter()
                            .enumerate()
                            .map(|(slot, &g)| (g, pick(ee, slot, pi)))
                            .collect()
                    })
                    .collect();
                let matched = match_greedy(&errs, v, th);
                for (g, gt) in im.gts.iter().enumerate() {
                    if gt.obj_id == obj_id && v[g] {
                        r.add(obj_id, matched[g]);
                    }
                }
            }
            let obj_recalls: Vec<f64> = obj_ids.iter().map(|&o| r.object_recall(o)).collect();
            for (&o, &rec) in obj_ids.iter().zip(&obj_recalls) {
                if let Some(list) = per_obj.get_mut(&o) {
                    list.push(rec);
                }
                if pi == 0 {
                    obj_targets.insert(o, r.per_object.get(&o).map_or(0, |x| x.1));
                }
            }
            recalls.push(ThresholdRecall {
                tau,
                threshold: th,
                recall: r.recall(),
                tp_count: r.tp_count,
                targets_count: r.targets_count,
                mean_obj_recall: mean(&obj_recalls),
            });
        }
        MetricOutcome {
            error_type: error_type.to_string(),
            ar: mean(&recalls.iter().map(|r| r.recall).collect::<Vec<_>>()),
            mean_obj_ar: mean(
                &recalls
                    .iter()
                    .map(|r| r.mean_obj_recall)
                    .collect::<Vec<_>>(),
            ),
            recalls,
            per_object: per_obj
                .into_iter()
                .map(|(o, rs)| {
                    (
                        o,
                        ObjectRecall {
                            targets: obj_targets.get(&o).copied().unwrap_or(0),
                            ar: mean(&rs),
                            recalls: rs,
                        },
                    )
                })
                .collect(),
        }
    };
    let plain = |ths: &[f64]| ths.iter().map(|&t| (None, t)).collect::<Vec<_>>();
    let mssd = score("mssd", plain(&params.mssd_thresholds), &|e, slot, _| {
        e.mssd[slot]
    });
    let mspd = score("mspd", plain(&params.mspd_thresholds_px), &|e, slot, _| {
        e.mspd[slot]
    });
    let vsd_outcome = if have_vsd {
        let n_th = params.vsd_thresholds.len();
        let pairs: Vec<(Option<f64>, f64)> = params
            .vsd_taus
            .iter()
            .flat_map(|&tau| params.vsd_thresholds.iter().map(move |&th| (Some(tau), th)))
            .collect();
        Some(score("vsd", pairs, &|e, slot, pi| {
            e.vsd
                .get(slot)
                .and_then(|v| v.get(pi / n_th))
                .copied()
                .unwrap_or(f64::INFINITY)
        }))
    } else {
        None
    };
    let ar = vsd_outcome
        .as_ref()
        .map(|v| (v.ar + mssd.ar + mspd.ar) / 3.0);
    Ok(Outcome {
        dataset: data.name.clone(),
        ar,
        mssd,
        mspd,
        vsd: vsd_outcome,
        vsd_skipped,
        symmetric_objects: data.symmetric_objects(),
        average_time_per_image_s: average_time(estimates),
        counts,
        warnings: data.warnings.clone(),
        params: params.clone(),
    })
}

/// Averages as bop_toolkit (`np.mean`).
fn mean(v: &[f64]) -> f64 {
    np_mean(v)
}

/// bop_toolkit's `average_time_per_image`: −1 if any time is negative, else the mean
/// over images of the first time seen for each image.
fn average_time(estimates: &[BopEstimate]) -> f64 {
    let mut times: BTreeMap<(u32, u32), f64> = BTreeMap::new();
    for e in estimates {
        if e.time < 0.0 {
            return -1.0;
        }
        times.entry((e.scene_id, e.im_id)).or_insert(e.time);
    }
    if times.is_empty() {
        return -1.0;
    }
    mean(&times.values().copied().collect::<Vec<_>>())
}

/// Fills `errors[..].vsd`; returns `Some(reason)` when VSD must be skipped.
fn compute_vsd(
    data: &Bop19Data,
    estimates: &[BopEstimate],
    params: &Params,
    selected: &[(usize, (u32, u32, u32))],
    errors: &mut [EstErrors],
    inputs: VsdInputs<'_>,
) -> Result<Option<String>> {
    // Group evaluated estimates by image.
    let mut by_image: BTreeMap<(u32, u32), Vec<usize>> = BTreeMap::new();
    for (k, &(_, (s, i, _))) in selected.iter().enumerate() {
        by_image.entry((s, i)).or_default().push(k);
    }
    let n_tau = params.vsd_taus.len();
    let (w, h) = (data.width, data.height);
    type ImageVsd = std::result::Result<Vec<(usize, Vec<Vec<f64>>)>, Option<String>>;
    let per_image: Vec<Result<ImageVsd>> = by_image
        .par_iter()
        .map(|(&(scene_id, im_id), ks)| -> Result<ImageVsd> {
            let render_err = |obj_id: u32, e: super::RenderError| MetricsError::Render {
                scene_id,
                im_id,
                obj_id,
                detail: e.to_string(),
            };
            let depth = match inputs.depth.test_depth(scene_id, im_id) {
                Ok(Some(d)) => d,
                Ok(None) => {
                    return Ok(Err(Some(format!(
                        "no test depth for scene {scene_id} image {im_id}"
                    ))))
                }
                Err(e) => return Err(render_err(0, e)),
            };
            if depth.region != PixelRegion::full(w, h) {
                return Err(MetricsError::Input {
                    what: format!("VSD test depth of scene {scene_id} image {im_id}"),
                    detail: format!("expected the whole {w}×{h} image, got {:?}", depth.region),
                });
            }
            let im = &data.images[&(scene_id, im_id)];
            let k = &im.k;
            let camera = CameraIntrinsics {
                fx: k[(0, 0)],
                fy: k[(1, 1)],
                cx: k[(0, 2)],
                cy: k[(1, 2)],
                width: w,
                height: h,
            };
            let region_of = |obj_id: u32, pose: &ModelToCamera| match params.vsd_region_margin_px {
                Some(m) => projected_region(&data.objects[&obj_id].points_mm, pose, k, w, h, m),
                None => PixelRegion::full(w, h),
            };
            let render = |obj_id: u32, pose: &ModelToCamera| -> Result<DepthMap> {
                let region = region_of(obj_id, pose);
                if region.is_empty() {
                    return Ok(DepthMap::empty());
                }
                inputs
                    .renderer
                    .render_depth(obj_id, pose, &camera, region)
                    .map_err(|e| render_err(obj_id, e))
            };
            let mut gt_cache: HashMap<usize, DepthMap> = HashMap::new();
            let mut out = Vec::with_capacity(ks.len());
            for &kk in ks {
                let (ei, (_, _, obj_id)) = selected[kk];
                let est = &estimates[ei].pose;
                let t_est_mm = rt_mm(est).1;
                let diameter = data.objects[&obj_id].diameter_mm;
                let norm = params.vsd_normalized_by_diameter.then_some(diameter);
                let mut est_depth: Option<DepthMap> = None;
                let mut per_gt = Vec::new();
                for &g in &errors[kk].gt_ids {
                    let gt = &im.gts[g];
                    let t_gt_mm = rt_mm(&gt.pose).1;
                    if !sphere_projections_overlap(0.5 * diameter, &t_est_mm, &t_gt_mm) {
                        per_gt.push(vec![1.0; n_tau]);
                        continue;
                    }
                    if est_depth.is_none() {
                        est_depth = Some(render(obj_id, est)?);
                    }
                    if let std::collections::hash_map::Entry::Vacant(slot) = gt_cache.entry(g) {
                        slot.insert(render(obj_id, &gt.pose)?);
                    }
                    let (Some(de), Some(dg)) = (est_depth.as_ref(), gt_cache.get(&g)) else {
                        // Unreachable: both were rendered just above.
                        per_gt.push(vec![1.0; n_tau]);
                        continue;
                    };
                    per_gt.push(vsd_errors(
                        &depth,
                        &camera,
                        de,
                        dg,
                        params.vsd_delta_mm,
                        &params.vsd_taus,
                        norm,
                    )?);
                }
                out.push((kk, per_gt));
            }
            Ok(Ok(out))
        })
        .collect();
    let mut skip = None;
    for r in per_image {
        match r? {
            Ok(list) => {
                for (kk, v) in list {
                    errors[kk].vsd = v;
                }
            }
            Err(reason) => {
                if skip.is_none() {
                    skip = reason;
                }
            }
        }
    }
    if skip.is_some() {
        for e in errors.iter_mut() {
            e.vsd.clear();
        }
    }
    Ok(skip)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::bop19::{EvalObject, ImageGt, ImageGtInstance, Target};
    use bipose_geom::symmetry::Symmetries;
    use nalgebra::{Matrix3, Vector3};
    use std::path::PathBuf;

    /// At `x`, `z` mm (as BOP files give it).
    fn at(x: f64, z: f64) -> ModelToCamera {
        ModelToCamera::from_bop_mm(&[1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0], &[x, 0.0, z])
    }

    fn est(im_id: u32, obj_id: u32, score: f64, pose: ModelToCamera) -> BopEstimate {
        BopEstimate {
            scene_id: 1,
            im_id,
            obj_id,
            score,
            pose,
            time: -1.0,
        }
    }

    /// Object 1 three times in image 0 (visibility 0.9, 0.8, 0.05; two wanted), object 2
    /// once (not a target). Cube corners ±10 mm, diameter set to 100 mm.
    fn data() -> Bop19Data {
        let corners: Vec<Vector3<f64>> = (0..8)
            .map(|c| {
                let s = |b: usize| if c >> b & 1 == 1 { 10.0 } else { -10.0 };
                Vector3::new(s(0), s(1), s(2))
            })
            .collect();
        let obj =
            |id| EvalObject::new(id, corners.clone(), 100.0, Symmetries::default()).expect("valid");
        let k = Matrix3::new(500.0, 0.0, 320.0, 0.0, 500.0, 240.0, 0.0, 0.0, 1.0);
        let gt = |obj_id, pose, visib_fract| ImageGtInstance {
            obj_id,
            pose,
            visib_fract,
        };
        let image = ImageGt {
            scene_id: 1,
            im_id: 0,
            k,
            depth_scale: 1.0,
            depth_path: PathBuf::new(),
            gts: vec![
                gt(1, at(0.0, 1000.0), 0.9),
                gt(2, at(0.0, 600.0), 1.0),
                gt(1, at(200.0, 1000.0), 0.8),
                gt(1, at(-200.0, 1000.0), 0.05),
            ],
        };
        Bop19Data {
            name: "cubes".into(),
            width: 640,
            height: 480,
            objects: BTreeMap::from([(1, obj(1)), (2, obj(2))]),
            images: BTreeMap::from([((1, 0), image)]),
            targets: vec![Target {
                scene_id: 1,
                im_id: 0,
                obj_id: 1,
                inst_count: 2,
            }],
            warnings: Vec::new(),
        }
    }

    #[test]
    fn matching_is_per_threshold_top_inst_count_and_most_visible() {
        let data = data();
        let ests = [
            // MSSD to GT 0: 12 mm = 0.12 d.
            est(0, 1, 0.9, at(0.0, 1012.0)),
            // MSSD to GT 0: 4 mm = 0.04 d.
            est(0, 1, 0.8, at(0.0, 1004.0)),
            // Exactly GT 2, but third by score with inst_count 2: not evaluated.
            est(0, 1, 0.1, at(200.0, 1000.0)),
            // Object 2 is not a target; image 5 is not a target image.
            est(0, 2, 1.0, at(0.0, 600.0)),
            est(5, 1, 1.0, at(0.0, 600.0)),
        ];
        let out = evaluate(&data, &ests, &Params::default(), None).expect("ok");
        assert_eq!(
            out.counts,
            Counts {
                estimates: 5,
                evaluated: 2,
                not_target: 2,
                beyond_inst_count: 1,
                targets_without_estimate: 0,
                gt_instances: 4,
                valid_gt_instances: 2,
            }
        );
        // θ = 0.05: the 0.9 estimate (0.12) fails, the 0.8 one takes GT 0. θ ≥ 0.15: the
        // 0.9 estimate takes GT 0 first, the 0.8 one finds GT 2 200 mm away. GT 3 (least
        // visible) is not a target. 1 of 2 at every threshold.
        assert!(out
            .mssd
            .recalls
            .iter()
            .all(|r| r.tp_count == 1 && r.targets_count == 2));
        assert!((out.mssd.ar - 0.5).abs() < 1e-15);
        // Per object: object 2 has no targets, recall 0, and bop_toolkit's mean over all
        // objects includes it.
        assert_eq!(out.mssd.per_object[&1].targets, 2);
        assert_eq!(out.mssd.per_object[&2].targets, 0);
        assert!((out.mssd.mean_obj_ar - 0.25).abs() < 1e-15);
        assert_eq!(out.average_time_per_image_s, -1.0);
        // With visib_gt_min = 0 every instance of object 1 is valid (3 targets).
        let params = Params {
            visib_gt_min: 0.0,
            ..Params::default()
        };
        let out = evaluate(&data, &ests, &params, None).expect("ok");
        assert_eq!(out.counts.valid_gt_instances, 3);
    }

    #[test]
    fn bad_params_and_unknown_objects_are_errors() {
        let data = data();
        let bad = Params {
            mssd_thresholds: vec![],
            ..Params::default()
        };
        assert!(matches!(
            evaluate(&data, &[], &bad, None),
            Err(MetricsError::Input { .. })
        ));
        let bad = Params {
            max_sym_disc_step: 0.0,
            ..Params::default()
        };
        assert!(evaluate(&data, &[], &bad, None).is_err());
        let e = evaluate(
            &data,
            &[est(0, 7, 1.0, at(0.0, 1.0))],
            &Params::default(),
            None,
        )
        .expect_err("object 7 unknown")
        .to_string();
        assert!(
            e.contains("obj_id 7") && e.contains("CSV line 2") && e.contains("[1, 2]"),
            "{e}"
        );
        // No estimates at all: every target fails, recall 0.
        let out = evaluate(&data, &[], &Params::default(), None).expect("ok");
        assert_eq!(
            (
                out.mssd.ar,
                out.mspd.ar,
                out.counts.targets_without_estimate
            ),
            (0.0, 0.0, 1)
        );
    }
}
