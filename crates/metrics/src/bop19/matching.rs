//! BOP19 matching and recall (bop_toolkit `eval_calc_scores.py`, `pose_matching.match_poses`,
//! `score.calc_localization_scores`).
//!
//! # Rules
//! 1. **Valid GT instances** of an image ([`valid_gt_mask`]). With `visib_gt_min < 0`
//!    (BOP19's −1): sort the image's GT instances by `visib_fract`, descending (stable:
//!    ties keep file order), and mark an instance valid while its object is a target of
//!    the image with instances left to add (`inst_count` per target). With
//!    `visib_gt_min ≥ 0`: valid when its object is a target and `visib_fract ≥
//!    visib_gt_min`.
//! 2. **Estimates** per target `(scene, image, object)`: the `inst_count` best by score
//!    (descending, stable), each with its error against every GT instance of that object
//!    in the image (valid or not); the rest are not evaluated.
//! 3. **Greedy matching** per target and per correctness threshold `θ` ([`match_greedy`]):
//!    estimates in descending score; each takes the still unmatched *valid* GT instance
//!    with the smallest error, provided it is `< θ` (strict; ties: the lower GT index).
//!    A matched GT is a true positive.
//! 4. **Recall** ([`Recall`]): targets = all valid GT instances, pooled over the dataset;
//!    `recall = TP / targets` (0 when there is none). Per object the same ratio over its
//!    instances (`obj_recalls`); BOP19's AR uses the pooled `recall`.
//!
//! Missing estimates simply leave GT instances unmatched (failures).
//!
//! ```
//! use bipose_metrics::bop19::matching::match_greedy;
//! // Two GT instances (both valid), two estimates already in score order.
//! let errs = [vec![(0, 0.3), (1, 0.1)], vec![(0, 0.2), (1, 0.05)]];
//! // θ = 0.25: the first estimate takes GT 1 (0.1), the second GT 0 (0.2).
//! assert_eq!(match_greedy(&errs, &[true, true], 0.25), vec![true, true]);
//! // θ = 0.15: GT 1 is taken first, GT 0 is at 0.2 ≥ θ for the second one.
//! assert_eq!(match_greedy(&errs, &[true, true], 0.15), vec![false, true]);
//! ```

use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;

/// Which GT instances of one image count (rule 1 of the module docs).
///
/// # Shapes
/// - `gts`: `[n]` pairs `(obj_id, visib_fract)` in file order;
/// - `inst_counts`: target objects of the image → `inst_count`.
///
/// Returns `[n]`.
pub fn valid_gt_mask(
    gts: &[(u32, f64)],
    inst_counts: &BTreeMap<u32, u32>,
    visib_gt_min: f64,
) -> Vec<bool> {
    if visib_gt_min >= 0.0 {
        return gts
            .iter()
            .map(|&(obj, visib)| inst_counts.contains_key(&obj) && visib >= visib_gt_min)
            .collect();
    }
    let mut order: Vec<usize> = (0..gts.len()).collect();
    // Stable sort, descending visibility (Python `sorted(..., reverse=True)` keeps ties
    // in order too). NaN visibilities sort last.
    order.sort_by(|&a, &b| {
        let (va, vb) = (gts[a].1, gts[b].1);
        match (va.is_nan(), vb.is_nan()) {
            (false, false) => vb.total_cmp(&va),
            (true, false) => std::cmp::Ordering::Greater,
            (false, true) => std::cmp::Ordering::Less,
            (true, true) => std::cmp::Ordering::Equal,
        }
    });
    let mut to_add = inst_counts.clone();
    let mut valid = vec![false; gts.len()];
    for i in order {
        if let Some(left) = to_add.get_mut(&gts[i].0) {
            if *left > 0 {
                valid[i] = true;
                *left -= 1;
            }
        }
    }
    valid
}

/// Greedy matching of one target (rule 3).
///
/// # Shapes
/// - `errors`: `[m]` estimates **in descending score order**, each the list of
///   `(gt_index, error)` for the GT instances of its object, ascending `gt_index`;
/// - `valid`: `[n]` for the image's GT instances.
///
/// Returns `[n]`: whether each GT instance was matched. NaN errors never match.
pub fn match_greedy(errors: &[Vec<(usize, f64)>], valid: &[bool], threshold: f64) -> Vec<bool> {
    let mut matched = vec![false; valid.len()];
    for est in errors {
        let mut best: Option<usize> = None;
        let mut best_err = threshold;
        for &(g, e) in est {
            if g < valid.len() && valid[g] && !matched[g] && e < best_err {
                best = Some(g);
                best_err = e;
            }
        }
        if let Some(g) = best {
            matched[g] = true;
        }
    }
    matched
}

/// True positives and targets at one threshold, pooled and per object (rule 4).
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct Recall {
    /// Matched valid GT instances.
    pub tp_count: usize,
    /// Valid GT instances.
    pub targets_count: usize,
    /// Per object: `(tp_count, targets_count)`.
    pub per_object: BTreeMap<u32, (usize, usize)>,
}

impl Recall {
    /// Adds one valid GT instance of `obj_id`, matched or not.
    pub fn add(&mut self, obj_id: u32, matched: bool) {
        let e = self.per_object.entry(obj_id).or_default();
        e.1 += 1;
        self.targets_count += 1;
        if matched {
            e.0 += 1;
            self.tp_count += 1;
        }
    }

    /// `tp_count / targets_count`, 0 without targets (bop_toolkit `calc_recall`).
    pub fn recall(&self) -> f64 {
        ratio(self.tp_count, self.targets_count)
    }

    /// The recall of one object (0 without targets).
    pub fn object_recall(&self, obj_id: u32) -> f64 {
        self.per_object
            .get(&obj_id)
            .map_or(0.0, |&(tp, n)| ratio(tp, n))
    }
}

fn ratio(tp: usize, n: usize) -> f64 {
    if n == 0 {
        0.0
    } else {
        tp as f64 / n as f64
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn most_visible_instances_are_the_valid_ones() {
        // Object 1 three times (visib .2, .9, .9), object 2 once, object 3 (no target).
        let gts = [(1, 0.2), (1, 0.9), (2, 0.0), (1, 0.9), (3, 1.0)];
        let targets = BTreeMap::from([(1, 2), (2, 1)]);
        assert_eq!(
            valid_gt_mask(&gts, &targets, -1.0),
            vec![false, true, true, true, false]
        );
        // Only one instance of object 1 wanted: the first of the two 0.9s.
        let targets = BTreeMap::from([(1, 1)]);
        assert_eq!(
            valid_gt_mask(&gts, &targets, -1.0),
            vec![false, true, false, false, false]
        );
        // Threshold mode.
        let targets = BTreeMap::from([(1, 1), (2, 1)]);
        assert_eq!(
            valid_gt_mask(&gts, &targets, 0.1),
            vec![true, true, false, true, false]
        );
    }

    #[test]
    fn greedy_is_by_score_not_by_error_and_skips_invalid() {
        // The first estimate (higher score) takes GT 0 (0.10 < 0.12), although the
        // second estimate is closer to it (0.01); the second then takes GT 1.
        let errs = [vec![(0, 0.10), (1, 0.12)], vec![(0, 0.01), (1, 0.2)]];
        assert_eq!(match_greedy(&errs, &[true, true], 0.3), vec![true, true]);
        assert_eq!(match_greedy(&errs, &[true, true], 0.15), vec![true, false]);
        // GT 0 invalid: the first estimate takes GT 1, the second finds nothing.
        assert_eq!(match_greedy(&errs, &[false, true], 0.3), vec![false, true]);
        // Equal errors: the lower GT index; errors equal to θ do not count.
        assert_eq!(
            match_greedy(&[vec![(0, 0.1), (1, 0.1)]], &[true, true], 0.2),
            vec![true, false]
        );
        assert_eq!(match_greedy(&[vec![(0, 0.2)]], &[true], 0.2), vec![false]);
        assert_eq!(
            match_greedy(&[vec![(0, f64::NAN)]], &[true], 0.2),
            vec![false]
        );
        assert_eq!(
            match_greedy(&[vec![(0, f64::INFINITY)]], &[true], 0.2),
            vec![false]
        );
    }

    #[test]
    fn recall_pools_over_objects() {
        let mut r = Recall::default();
        r.add(1, true);
        r.add(1, false);
        r.add(2, true);
        assert!((r.recall() - 2.0 / 3.0).abs() < 1e-15);
        assert_eq!(
            (r.object_recall(1), r.object_recall(2), r.object_recall(9)),
            (0.5, 1.0, 0.0)
        );
        assert_eq!(Recall::default().recall(), 0.0);
    }
}
