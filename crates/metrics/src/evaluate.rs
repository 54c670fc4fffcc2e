//! Evaluation of a results list against ground truth: match, then score each instance.
//!
//! For each GT instance the estimate is chosen by [`crate::matching::match_estimates`]
//! with ADD(-S) as the cost (ADD-S for symmetric objects, else ADD); the instance's
//! record then carries both ADD and ADD-S of that estimate, `re` (degrees) and `te`
//! (mm), or ∞ for all four when no estimate matched. ADD-S uses the per-object
//! model-frame KD-tree ([`crate::adi_with_tree`]), exact for orthonormal estimate
//! rotations. Feed the records to [`crate::table::build_table`].
//!
//! ```
//! use bipose_geom::ModelToCamera;
//! use bipose_metrics::csv::BopEstimate;
//! use bipose_metrics::evaluate::{evaluate, EvalModel};
//! use bipose_metrics::matching::GtInstance;
//! use nalgebra::{Matrix3, Vector3};
//! use std::collections::HashMap;
//! let pts = vec![Vector3::new(0.05, 0.0, 0.0), Vector3::new(0.0, 0.05, 0.0)];
//! let models = HashMap::from([(1, EvalModel::new(pts, 0.1, false).unwrap())]);
//! let pose = ModelToCamera::new(Matrix3::identity(), Vector3::new(0.0, 0.0, 1.0));
//! let gts = [GtInstance { scene_id: 2, im_id: 3, obj_id: 1, pose }];
//! // The estimate is off by 4 mm along x: ADD = 4 mm.
//! let mut shifted = pose;
//! shifted.cam_t_model.x += 0.004;
//! let ests = [BopEstimate { scene_id: 2, im_id: 3, obj_id: 1, score: 1.0, pose: shifted, time: 1.0 }];
//! let out = evaluate(&gts, &ests, &models).unwrap();
//! assert!((out[0].record.add_m - 0.004).abs() < 1e-12 && (out[0].te_mm - 4.0).abs() < 1e-9);
//! ```

use crate::csv::BopEstimate;
use crate::distance::{add, adi_with_tree};
use crate::error::{MetricsError, Result};
use crate::matching::{match_estimates, GtInstance};
use crate::pose_error::{re, te};
use crate::table::ObjectRecord;
use bipose_geom::{GeomError, KdTree3, ModelToCamera};
use nalgebra::Vector3;
use std::collections::HashMap;

/// An object's evaluation points with their model-frame KD-tree.
#[derive(Debug)]
pub struct EvalModel {
    /// Model points, metres, model frame.
    pub points: Vec<Vector3<f64>>,
    /// KD-tree over `points`.
    pub tree: KdTree3,
    /// Diameter, metres.
    pub diameter_m: f64,
    /// Whether ADD(-S) uses ADD-S for this object.
    pub symmetric: bool,
}

impl EvalModel {
    /// Builds the KD-tree; errors on an empty or non-finite point set.
    pub fn new(
        points: Vec<Vector3<f64>>,
        diameter_m: f64,
        symmetric: bool,
    ) -> std::result::Result<Self, GeomError> {
        let tree = KdTree3::new(&points)?;
        Ok(Self {
            points,
            tree,
            diameter_m,
            symmetric,
        })
    }

    /// ADD(-S) of `est` against `gt`, metres.
    pub fn ad(&self, est: &ModelToCamera, gt: &ModelToCamera) -> f64 {
        if self.symmetric {
            adi_with_tree(est, gt, &self.points, &self.tree)
        } else {
            add(est, gt, &self.points)
        }
    }
}

/// The evaluation of one GT instance.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct InstanceResult {
    /// Index of the GT instance in the input.
    pub gt_index: usize,
    /// Index of the matched estimate, if any.
    pub estimate: Option<usize>,
    /// ADD, ADD-S, symmetry flag and diameter for the tables.
    pub record: ObjectRecord,
    /// Rotation error, degrees (∞ when unmatched).
    pub re_deg: f64,
    /// Translation error, mm (∞ when unmatched).
    pub te_mm: f64,
}

/// Matches and scores every GT instance.
///
/// # Shapes
/// - `gts`: `[n_gt]`, `estimates`: `[n_est]`; returns `[n_gt]`, parallel to `gts`.
///
/// Errors with [`MetricsError::UnknownObject`] when a GT object has no entry in `models`.
pub fn evaluate(
    gts: &[GtInstance],
    estimates: &[BopEstimate],
    models: &HashMap<u32, EvalModel>,
) -> Result<Vec<InstanceResult>> {
    for (gt_index, g) in gts.iter().enumerate() {
        if !models.contains_key(&g.obj_id) {
            return Err(MetricsError::UnknownObject {
                obj_id: g.obj_id,
                gt_index,
            });
        }
    }
    let matches = match_estimates(gts, estimates, |g, e| {
        models
            .get(&g.obj_id)
            .map_or(f64::INFINITY, |m| m.ad(&e.pose, &g.pose))
    });
    let mut out = Vec::with_capacity(gts.len());
    for (gt_index, (g, m)) in gts.iter().zip(&matches).enumerate() {
        let model = models.get(&g.obj_id).ok_or(MetricsError::UnknownObject {
            obj_id: g.obj_id,
            gt_index,
        })?;
        let (add_m, adi_m, re_deg, te_mm) = match m.estimate {
            Some(j) => {
                let e = &estimates[j].pose;
                (
                    add(e, &g.pose, &model.points),
                    adi_with_tree(e, &g.pose, &model.points, &model.tree),
                    re(e, &g.pose),
                    te(e, &g.pose),
                )
            }
            None => (f64::INFINITY, f64::INFINITY, f64::INFINITY, f64::INFINITY),
        };
        out.push(InstanceResult {
            gt_index,
            estimate: m.estimate,
            record: ObjectRecord {
                obj_id: g.obj_id,
                add_m,
                adi_m,
                symmetric: model.symmetric,
                diameter_m: model.diameter_m,
            },
            re_deg,
            te_mm,
        });
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::table::build_table;
    use bipose_geom::rotation::random_rotation;
    use rand::{Rng, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    #[test]
    fn unknown_object_is_an_error() {
        let gts = [GtInstance {
            scene_id: 1,
            im_id: 1,
            obj_id: 9,
            pose: ModelToCamera::identity(),
        }];
        assert!(matches!(
            evaluate(&gts, &[], &HashMap::new()),
            Err(MetricsError::UnknownObject {
                obj_id: 9,
                gt_index: 0
            })
        ));
    }

    #[test]
    fn gt_as_estimates_scores_100_and_missing_ones_fail() {
        let mut rng = ChaCha8Rng::seed_from_u64(81);
        let pts: Vec<_> = (0..300)
            .map(|_| {
                Vector3::new(
                    rng.random_range(-0.05..0.05),
                    rng.random_range(-0.05..0.05),
                    rng.random_range(-0.05..0.05),
                )
            })
            .collect();
        let models = HashMap::from([
            (1, EvalModel::new(pts.clone(), 0.17, false).expect("valid")),
            (2, EvalModel::new(pts, 0.17, true).expect("valid")),
        ]);
        let gts: Vec<GtInstance> = (0..40)
            .map(|i| GtInstance {
                scene_id: 2,
                im_id: i / 2,
                obj_id: 1 + i % 2,
                pose: ModelToCamera::new(random_rotation(&mut rng), Vector3::new(0.0, 0.0, 1.0)),
            })
            .collect();
        // Estimates = GT for all but the last 4 instances.
        let ests: Vec<BopEstimate> = gts[..36]
            .iter()
            .map(|g| BopEstimate {
                scene_id: g.scene_id,
                im_id: g.im_id,
                obj_id: g.obj_id,
                score: 1.0,
                pose: g.pose,
                time: 1.0,
            })
            .collect();
        let out = evaluate(&gts, &ests, &models).expect("known objects");
        assert!(out[..36]
            .iter()
            .all(|r| r.record.add_m < 1e-12 && r.record.adi_m < 1e-12 && r.te_mm < 1e-9));
        assert!(out[36..]
            .iter()
            .all(|r| r.estimate.is_none() && r.record.add_m.is_infinite()));
        let records: Vec<ObjectRecord> = out.iter().map(|r| r.record).collect();
        let t = build_table(&records, 0.1);
        assert!((t.all.ad_recall_pct - 90.0).abs() < 1e-9);
        assert!(
            (t.all.adi_auc_pct - 90.0).abs() < 1e-9,
            "36 zeros of 40 → 90"
        );
        assert_eq!(t.all.n_missing, 4);
    }
}
