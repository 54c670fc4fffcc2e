//! Matching estimates to ground-truth instances for evaluation.
//!
//! Rule (the BOP `n_top = inst_count` convention plus greedy assignment, as in
//! bop_toolkit `pose_matching.match_poses` without its correctness threshold):
//!
//! 1. group GT instances and estimates by `(scene_id, im_id, obj_id)`;
//! 2. in each group with `g` GT instances, sort the estimates by score, descending
//!    (ties keep file order), and keep the first `g`;
//! 3. take the kept estimates in that order; each one is assigned to the still
//!    unmatched GT instance with the **lowest error** (ties: the lower GT index);
//! 4. a GT instance left without an estimate is a failure with error ∞.
//!
//! So a lone instance gets its object's best-scoring estimate, and with several
//! instances of one object the most confident estimate picks its closest instance
//! first. Errors come from the caller's function (e.g. ADD(-S)); NaN counts as ∞.
//! Groups are matched in parallel (rayon); the result does not depend on scheduling.
//!
//! ```
//! use bipose_geom::ModelToCamera;
//! use bipose_metrics::csv::BopEstimate;
//! use bipose_metrics::matching::{match_estimates, GtInstance};
//! use nalgebra::{Matrix3, Vector3};
//! let at = |z: f64| ModelToCamera::new(Matrix3::identity(), Vector3::new(0.0, 0.0, z));
//! let gts = [GtInstance { scene_id: 1, im_id: 0, obj_id: 5, pose: at(1.0) },
//!            GtInstance { scene_id: 1, im_id: 0, obj_id: 5, pose: at(2.0) },
//!            GtInstance { scene_id: 1, im_id: 1, obj_id: 5, pose: at(1.0) }];
//! let est = |score, z| BopEstimate { scene_id: 1, im_id: 0, obj_id: 5, score, pose: at(z), time: -1.0 };
//! // The 0.9 estimate (z = 1.9) takes GT 1 (error 0.1), the 0.5 one takes GT 0;
//! // GT 2 (image 1) has no estimate.
//! let ests = [est(0.5, 1.2), est(0.9, 1.9)];
//! let m = match_estimates(&gts, &ests, |g, e| g.pose.translation_error_m(&e.pose));
//! assert_eq!((m[0].estimate, m[1].estimate, m[2].estimate), (Some(0), Some(1), None));
//! assert!((m[1].error - 0.1).abs() < 1e-12 && m[2].error.is_infinite());
//! ```

use crate::csv::BopEstimate;
use bipose_geom::ModelToCamera;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;

/// One ground-truth object instance.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct GtInstance {
    /// BOP scene id.
    pub scene_id: u32,
    /// BOP image id.
    pub im_id: u32,
    /// BOP object id.
    pub obj_id: u32,
    /// The ground-truth pose (t in metres).
    pub pose: ModelToCamera,
}

/// The outcome for one GT instance.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Match {
    /// Index of the assigned estimate in the input slice, if any.
    pub estimate: Option<usize>,
    /// The error of that assignment (∞ when there is none, or when it is NaN).
    pub error: f64,
}

type Key = (u32, u32, u32);

/// Matches `estimates` to `gts` with the rule of the module docs; `error(gt, est)` is
/// the cost to minimise.
///
/// # Shapes
/// - `gts`: `[n_gt]`, `estimates`: `[n_est]`; returns `[n_gt]`, parallel to `gts`.
pub fn match_estimates<F>(gts: &[GtInstance], estimates: &[BopEstimate], error: F) -> Vec<Match>
where
    F: Fn(&GtInstance, &BopEstimate) -> f64 + Sync,
{
    let mut groups: BTreeMap<Key, (Vec<usize>, Vec<usize>)> = BTreeMap::new();
    for (i, g) in gts.iter().enumerate() {
        groups
            .entry((g.scene_id, g.im_id, g.obj_id))
            .or_default()
            .0
            .push(i);
    }
    for (j, e) in estimates.iter().enumerate() {
        if let Some(group) = groups.get_mut(&(e.scene_id, e.im_id, e.obj_id)) {
            group.1.push(j);
        }
    }
    let groups: Vec<(Vec<usize>, Vec<usize>)> = groups.into_values().collect();
    let assigned: Vec<Vec<(usize, Match)>> = groups
        .par_iter()
        .map(|(gt_idx, est_idx)| {
            let mut order = est_idx.clone();
            // Stable sort: equal scores keep file order.
            order.sort_by(|&a, &b| estimates[b].score.total_cmp(&estimates[a].score));
            order.truncate(gt_idx.len());
            let mut out: Vec<(usize, Match)> = gt_idx
                .iter()
                .map(|&g| {
                    (
                        g,
                        Match {
                            estimate: None,
                            error: f64::INFINITY,
                        },
                    )
                })
                .collect();
            for &j in &order {
                let mut best: Option<(usize, f64)> = None;
                for (slot, &(g, m)) in out.iter().enumerate() {
                    if m.estimate.is_some() {
                        continue;
                    }
                    let e = error(&gts[g], &estimates[j]);
                    let e = if e.is_nan() { f64::INFINITY } else { e };
                    if best.is_none_or(|(_, b)| e < b) {
                        best = Some((slot, e));
                    }
                }
                if let Some((slot, e)) = best {
                    out[slot].1 = Match {
                        estimate: Some(j),
                        error: e,
                    };
                }
            }
            out
        })
        .collect();
    let mut result = vec![
        Match {
            estimate: None,
            error: f64::INFINITY
        };
        gts.len()
    ];
    for (g, m) in assigned.into_iter().flatten() {
        result[g] = m;
    }
    result
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::{Matrix3, Vector3};

    fn at(x: f64) -> ModelToCamera {
        ModelToCamera::new(Matrix3::identity(), Vector3::new(x, 0.0, 1.0))
    }
    fn gt(im_id: u32, obj_id: u32, x: f64) -> GtInstance {
        GtInstance {
            scene_id: 2,
            im_id,
            obj_id,
            pose: at(x),
        }
    }
    fn est(im_id: u32, obj_id: u32, score: f64, x: f64) -> BopEstimate {
        BopEstimate {
            scene_id: 2,
            im_id,
            obj_id,
            score,
            pose: at(x),
            time: 1.0,
        }
    }
    fn dist(g: &GtInstance, e: &BopEstimate) -> f64 {
        g.pose.translation_error_m(&e.pose)
    }

    #[test]
    fn single_instance_takes_the_best_score_not_the_best_error() {
        let gts = [gt(0, 1, 0.0)];
        let ests = [
            est(0, 1, 0.3, 0.0),
            est(0, 1, 0.8, 0.5),
            est(0, 2, 1.0, 0.0),
            est(1, 1, 1.0, 0.0),
        ];
        let m = match_estimates(&gts, &ests, dist);
        assert_eq!(m[0].estimate, Some(1));
        assert!((m[0].error - 0.5).abs() < 1e-12);
    }

    #[test]
    fn several_instances_greedy_by_score_then_error() {
        // GTs at x = 0, 1, 2. Estimates by score: 0.9 at 1.1 → GT 1; 0.8 at 1.0 → GT 0 or 2
        // (both 1.0 away; tie → lower index GT 0); 0.7 at 5 → GT 2 (3.0); 0.1 dropped (only 3 kept).
        let gts = [gt(0, 1, 0.0), gt(0, 1, 1.0), gt(0, 1, 2.0), gt(0, 3, 0.0)];
        let ests = [
            est(0, 1, 0.1, 2.0),
            est(0, 1, 0.7, 5.0),
            est(0, 1, 0.9, 1.1),
            est(0, 1, 0.8, 1.0),
        ];
        let m = match_estimates(&gts, &ests, dist);
        assert_eq!(
            m.iter().map(|x| x.estimate).collect::<Vec<_>>(),
            vec![Some(3), Some(2), Some(1), None]
        );
        assert!((m[0].error - 1.0).abs() < 1e-12 && (m[1].error - 0.1).abs() < 1e-12);
        assert!((m[2].error - 3.0).abs() < 1e-12 && m[3].error.is_infinite());
    }

    #[test]
    fn nan_errors_count_as_infinite_and_fewer_estimates_leave_failures() {
        let gts = [gt(0, 1, 0.0), gt(0, 1, 1.0)];
        let ests = [est(0, 1, 0.5, 0.9)];
        let m = match_estimates(&gts, &ests, dist);
        assert_eq!((m[0].estimate, m[1].estimate), (None, Some(0)));
        let m = match_estimates(&gts, &ests, |_, _| f64::NAN);
        assert!(m.iter().all(|x| x.error.is_infinite()));
        assert_eq!(m[0].estimate, Some(0), "an estimate is still assigned");
    }
}
