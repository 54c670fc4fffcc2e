//! The scored GT instances of an evaluation (BOP19 targets or every instance, `--object`) and
//! their ADD / ADD-S scores.

use super::{EvalEvent, EvalOptions};
use crate::error::{AppError, AppResult};
use bipose_data::{BopDataset, DatasetSource, InstanceId, InstanceRef, Split};
use bipose_metrics::csv::BopEstimate;
use bipose_metrics::evaluate::{evaluate, EvalModel, InstanceResult};
use bipose_metrics::matching::GtInstance;
use bipose_metrics::table::ObjectRecord;
use rayon::prelude::*;
use std::collections::{BTreeMap, HashMap};

/// One scored GT instance: its key as results files name it and its id in the dataset.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct EvalInstance {
    /// `(scene_id, im_id, gt_idx, obj_id)`.
    pub key: InstanceRef,
    /// The instance in the dataset.
    pub id: InstanceId,
}

impl EvalInstance {
    fn of(id: InstanceId) -> Self {
        let (scene_id, im_id, gt_idx, obj_id) = DatasetSource::instance_key(&id);
        Self {
            key: InstanceRef {
                scene_id,
                im_id,
                gt_idx,
                obj_id,
            },
            id,
        }
    }
}

/// The scored GT instances of a BOP split: the BOP19 targets (unless `all`) or every instance.
/// For a target with `inst_count` smaller than the number of GT instances of its object in its
/// image, the `inst_count` most visible ones are taken (highest `visib_fract`, ties by GT index),
/// as bop_toolkit does.
pub fn gt_instances(
    ds: &BopDataset,
    split: &str,
    all: bool,
) -> AppResult<(Vec<InstanceRef>, bool)> {
    let every = ds.instances(split)?;
    if all {
        return Ok((every, false));
    }
    let Some(targets) = ds.test_targets()? else {
        return Ok((every, false));
    };
    let mut by_img: BTreeMap<(u32, u32, u32), Vec<InstanceRef>> = BTreeMap::new();
    for i in &every {
        by_img
            .entry((i.scene_id, i.im_id, i.obj_id))
            .or_default()
            .push(*i);
    }
    let mut out = Vec::new();
    for t in targets {
        let Some(list) = by_img.get(&(t.scene_id, t.im_id, t.obj_id)) else {
            continue;
        };
        let mut ranked: Vec<(f64, InstanceRef)> = Vec::with_capacity(list.len());
        if list.len() > t.inst_count as usize {
            let scene = ds.scene(split, t.scene_id)?;
            for i in list {
                let vf = scene
                    .gt_info
                    .get(&i.im_id)
                    .and_then(|l| l.get(i.gt_idx as usize))
                    .map_or(0.0, |g| g.visib_fract);
                ranked.push((vf, *i));
            }
            // Stable: equal visibility keeps the GT order.
            ranked.sort_by(|a, b| b.0.total_cmp(&a.0));
        } else {
            ranked.extend(list.iter().map(|i| (0.0, *i)));
        }
        out.extend(ranked.into_iter().take(t.inst_count as usize).map(|r| r.1));
    }
    out.sort();
    out.dedup();
    Ok((out, true))
}

/// The scored instances of any layout: a BOP root's targets ([`gt_instances`]); every test
/// instance of the other layouts.
pub fn eval_instances(src: &DatasetSource, all: bool) -> AppResult<(Vec<EvalInstance>, bool)> {
    match src.bop() {
        Some(ds) => {
            let split = src.test_split().to_string();
            let (refs, used) = gt_instances(ds, &split, all)?;
            Ok((
                refs.into_iter()
                    .map(|r| EvalInstance {
                        key: r,
                        id: InstanceId::Bop {
                            split: split.clone(),
                            scene_id: r.scene_id,
                            im_id: r.im_id,
                            gt_idx: r.gt_idx,
                            obj_id: r.obj_id,
                        },
                    })
                    .collect(),
                used,
            ))
        }
        None => Ok((
            src.instances(Split::Test)?
                .into_iter()
                .map(EvalInstance::of)
                .collect(),
            false,
        )),
    }
}

/// Evaluation models of `obj_ids` ([`DatasetSource::eval_points`], the dataset's diameter and
/// symmetric set).
pub fn eval_models(src: &DatasetSource, obj_ids: &[u32]) -> AppResult<HashMap<u32, EvalModel>> {
    obj_ids
        .par_iter()
        .map(|&o| {
            let points = src.eval_points(o)?;
            let m = EvalModel::new(points, src.diameter(o)?, src.is_symmetric(o)).map_err(|e| {
                AppError::Input {
                    what: format!("{} object {o}", src.root().display()),
                    detail: e.to_string(),
                }
            })?;
            Ok((o, m))
        })
        .collect()
}

/// The masks description of a layout's own masks.
pub(super) fn layout_masks(src: &DatasetSource, full: bool) -> String {
    match src {
        DatasetSource::Bop { .. } if full => "GT full masks (BOP mask/)".into(),
        DatasetSource::Bop { .. } => "GT visible masks (BOP mask_visib/)".into(),
        DatasetSource::Linemod { lmo: true, .. } => {
            "GT masks of data/02/mask_all (BiCo-Net's LM-O protocol)".into()
        }
        DatasetSource::Linemod { .. } => {
            "SegNet segmentation (segnet_results/, DenseFusion's LineMOD protocol)".into()
        }
        DatasetSource::Ycb { .. } => "GT label images (-label.png)".into(),
    }
}

/// Step 2: the scored GT instances (targets or all, `--object`), announced.
pub(super) fn select_instances(
    opts: &EvalOptions,
    src: &DatasetSource,
    progress: &mut dyn FnMut(&EvalEvent),
) -> AppResult<(Vec<EvalInstance>, bool)> {
    let (mut insts, used_targets) = eval_instances(src, opts.all_instances)?;
    if !opts.objects.is_empty() {
        insts.retain(|i| opts.objects.contains(&i.key.obj_id));
        if insts.is_empty() {
            return Err(AppError::Input {
                what: "--object".into(),
                detail: format!(
                    "no GT instance of objects {:?} in split `{}`",
                    opts.objects, opts.split
                ),
            });
        }
    }
    if insts.is_empty() {
        return Err(AppError::Input {
            what: src.root().display().to_string(),
            detail: format!("no GT instance to score in the test split `{}`", opts.split),
        });
    }
    let limit = match opts.limit {
        Some(l) if l < insts.len() => format!("; --limit: the first {l} of them"),
        _ => String::new(),
    };
    progress(&EvalEvent::Status(if used_targets {
        format!("scoring the {} GT instances listed in test_targets_bop19.json (BOP19 convention; --all-instances scores every GT instance){limit}", insts.len())
    } else {
        format!(
            "scoring all {} GT instances of split `{}`{limit}",
            insts.len(),
            opts.split
        )
    }));
    Ok((insts, used_targets))
}

/// Step 4: ADD / ADD-S of every scored instance (its best-matching estimate or none), the
/// per-instance records, and the scored object ids.
pub(super) fn add_scores(
    src: &DatasetSource,
    insts: &[EvalInstance],
    estimates: &[BopEstimate],
) -> AppResult<(Vec<ObjectRecord>, Vec<InstanceResult>, Vec<u32>)> {
    let gts: Vec<GtInstance> = insts
        .par_iter()
        .map(|i| {
            Ok(GtInstance {
                scene_id: i.key.scene_id,
                im_id: i.key.im_id,
                obj_id: i.key.obj_id,
                pose: src.gt_pose(&i.id)?,
            })
        })
        .collect::<AppResult<_>>()?;
    let mut obj_ids: Vec<u32> = insts.iter().map(|i| i.key.obj_id).collect();
    obj_ids.sort_unstable();
    obj_ids.dedup();
    let models = eval_models(src, &obj_ids)?;
    let results: Vec<InstanceResult> = evaluate(&gts, estimates, &models)?;
    let records: Vec<ObjectRecord> = results.iter().map(|r| r.record).collect();
    Ok((records, results, obj_ids))
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;
    use bipose_metrics::bop19::dataset::TARGETS_BOP19;
    use std::path::PathBuf;

    /// bop_toolkit's target selection: of repeated instances, the `inst_count` most visible.
    #[test]
    fn targets_take_the_most_visible_repeated_instances() {
        let root = bipose_testkit::ScratchDir::new("targets");
        let scene = root.join("test/000001");
        std::fs::create_dir_all(&scene).unwrap();
        std::fs::create_dir_all(root.join("models")).unwrap();
        let w = |p: PathBuf, v: serde_json::Value| std::fs::write(p, v.to_string()).unwrap();
        w(
            root.join("camera.json"),
            serde_json::json!({"cx": 320.0, "cy": 240.0, "fx": 500.0, "fy": 500.0,
                               "width": 640, "height": 480, "depth_scale": 1.0}),
        );
        w(
            root.join("models/models_info.json"),
            serde_json::json!({"1": {"diameter": 100.0, "min_x": -50.0, "min_y": -50.0,
                "min_z": -50.0, "size_x": 100.0, "size_y": 100.0, "size_z": 100.0}}),
        );
        let gt = |z: f64| {
            serde_json::json!({"cam_R_m2c": [1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0],
                               "cam_t_m2c": [0.0, 0.0, z], "obj_id": 1})
        };
        w(
            scene.join("scene_gt.json"),
            serde_json::json!({"0": [gt(900.0), gt(1000.0), gt(1100.0), gt(1200.0)],
                               "1": [gt(800.0)]}),
        );
        let info = |vf: f64| {
            serde_json::json!({"bbox_obj": [0, 0, 10, 10], "bbox_visib": [0, 0, 10, 10],
                "px_count_all": 100, "px_count_valid": 100, "px_count_visib": 100,
                "visib_fract": vf})
        };
        w(
            scene.join("scene_gt_info.json"),
            serde_json::json!({"0": [info(0.2), info(0.9), info(0.5), info(0.9)],
                               "1": [info(0.1)]}),
        );
        let cam = serde_json::json!({"cam_K": [500.0, 0.0, 320.0, 0.0, 500.0, 240.0, 0.0, 0.0, 1.0],
                                     "depth_scale": 1.0});
        w(
            scene.join("scene_camera.json"),
            serde_json::json!({"0": cam.clone(), "1": cam}),
        );
        w(
            root.join(TARGETS_BOP19),
            serde_json::json!([{"im_id": 0, "inst_count": 2, "obj_id": 1, "scene_id": 1},
                               {"im_id": 1, "inst_count": 1, "obj_id": 1, "scene_id": 1}]),
        );
        let ds = BopDataset::open(&root).unwrap();
        let (insts, used) = gt_instances(&ds, "test", false).unwrap();
        assert!(used);
        let picked: Vec<(u32, u32)> = insts.iter().map(|i| (i.im_id, i.gt_idx)).collect();
        // Image 0: visib 0.9 (GT 1) and 0.9 (GT 3, the tie keeps GT order), not the first two.
        assert_eq!(picked, vec![(0, 1), (0, 3), (1, 0)]);
        let (all, used) = gt_instances(&ds, "test", true).unwrap();
        assert!(!used && all.len() == 5);
    }
}
