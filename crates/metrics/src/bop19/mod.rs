//! The BOP Challenge 2019 pose evaluation (bop_toolkit `scripts/eval_bop19_pose.py`):
//! AR = mean(AR_VSD, AR_MSSD, AR_MSPD).
//!
//! One algorithm per file:
//!
//! - [`mssd`]: maximum symmetry-aware surface distance (mm) over the model's
//!   `models_eval` vertices;
//! - [`mspd`]: maximum symmetry-aware projection distance (px);
//! - [`visibility`]: depth → distance images and the `bop19` visibility masks;
//! - [`vsd`]: visible surface discrepancy over depth maps, and the [`DepthRenderer`] /
//!   [`TestDepth`] traits the application implements to feed it;
//! - [`matching`]: valid GT instances, greedy matching under a correctness threshold,
//!   recall counting (bop_toolkit `pose_matching.match_poses`, `score.calc_recall`);
//! - [`dataset`]: what the evaluation takes from a BOP dataset ([`Bop19Data`], built from
//!   what `bipose-data` reads) and its test depth images ([`BopTestDepth`]);
//! - [`evaluate`](mod@evaluate): [`Params`] in, [`Outcome`] out.
//!
//! # Units
//! Poses are bipose's [`ModelToCamera`] (t in metres), the GT as `bipose-data` reads it and the
//! estimates as [`crate::csv::BopEstimate`] hold them. The errors compute as bop_toolkit does,
//! in **millimetres**: the translations are converted with `t·1000` ([`rt_mm`]); points,
//! diameters, depths and distances are in mm as in the BOP files, projections in pixels.
//!
//! # Symmetries
//! [`bipose_geom::symmetry::Symmetries::transformations`] is bop_toolkit's
//! `misc.get_symmetry_transformations`: identity first, `⌈π / max_sym_disc_step⌉`
//! rotations per continuous symmetry (315 for the BOP19 step 0.01), every discrete ×
//! every continuous `R = R_c·R_d`, `t = R_c·t_d + t_c`. [`symmetries_mm`] converts its
//! output to millimetres.
//!
//! ```
//! use bipose_geom::ModelToCamera;
//! use bipose_metrics::bop19::{mssd::mssd_mm, SymmetryMm};
//! use nalgebra::{Matrix3, Vector3};
//! let pts = [Vector3::new(10.0, 0.0, 0.0), Vector3::new(-10.0, 0.0, 0.0)]; // mm
//! let gt = ModelToCamera::new(Matrix3::identity(), Vector3::new(0.0, 0.0, 0.5)); // m
//! let est = ModelToCamera::new(Matrix3::identity(), Vector3::new(0.003, 0.004, 0.5));
//! // Every vertex moves by the translation error, 5 mm.
//! assert!((mssd_mm(&est, &gt, &pts, &[SymmetryMm::identity()]) - 5.0).abs() < 1e-12);
//! ```

pub mod dataset;
pub mod evaluate;
pub mod matching;
pub mod mspd;
pub mod mssd;
pub mod visibility;
pub mod vsd;

pub use dataset::{
    evaluate_dataset, Bop19Data, BopTestDepth, EvalObject, ImageGt, ImageGtInstance, Target,
};
pub use evaluate::{
    evaluate, Counts, MetricOutcome, ObjectRecall, Outcome, Params, ThresholdRecall, VsdInputs,
};
pub use vsd::{DepthMap, DepthRenderer, PixelRegion, RenderError, TestDepth};

use bipose_geom::symmetry::Symmetries;
use bipose_geom::ModelToCamera;
use nalgebra::{Matrix3, Vector3};
use serde::{Deserialize, Serialize};

/// The rotation and the translation in **millimetres** (`t·1000`) of a bipose pose: the form
/// the BOP19 errors compute with (BOP's unit; the evaluation vertices are in mm).
pub fn rt_mm(pose: &ModelToCamera) -> (Matrix3<f64>, Vector3<f64>) {
    (pose.cam_r_model, pose.cam_t_model * 1000.0)
}

/// A model → model symmetry `x ↦ r·x + t`, t in millimetres.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct SymmetryMm {
    /// Rotation part.
    pub r: Matrix3<f64>,
    /// Translation part, mm.
    pub t_mm: Vector3<f64>,
}

impl SymmetryMm {
    /// The identity.
    pub fn identity() -> Self {
        Self {
            r: Matrix3::identity(),
            t_mm: Vector3::zeros(),
        }
    }

    /// The GT pose `(r_g, t_g_mm)` (t in mm, see [`rt_mm`]) composed with this symmetry:
    /// `R = R_g·r`, `t = R_g·t + t_g` in mm (bop_toolkit `R_gt_sym`, `t_gt_sym`).
    pub fn apply_to(
        &self,
        r_g: &Matrix3<f64>,
        t_g_mm: &Vector3<f64>,
    ) -> (Matrix3<f64>, Vector3<f64>) {
        (r_g * self.r, r_g * self.t_mm + t_g_mm)
    }
}

/// The expanded symmetry set of bop_toolkit `get_symmetry_transformations`, in mm.
///
/// # Shapes
/// Returns `(1 + discrete) · max(1, continuous · ⌈π / max_sym_disc_step⌉)` transforms,
/// identity first (see [`Symmetries::transformations`]).
pub fn symmetries_mm(symmetries: &Symmetries, max_sym_disc_step: f64) -> Vec<SymmetryMm> {
    symmetries
        .transformations(max_sym_disc_step)
        .into_iter()
        .map(|s| SymmetryMm {
            r: s.r,
            t_mm: s.t * 1000.0,
        })
        .collect()
}

/// `np.arange(start, stop, step)` for floats as NumPy computes it: `n = ⌈(stop − start) /
/// step⌉` values `start + i·δ` with `δ = (start + step) − start`. BOP19's thresholds
/// are `np.arange(0.05, 0.51, 0.05)` (so the third is `0.15000000000000002`) and
/// `np.arange(5, 51, 5)`.
pub fn np_arange(start: f64, stop: f64, step: f64) -> Vec<f64> {
    let n = ((stop - start) / step).ceil();
    if !(n.is_finite() && n > 0.0) {
        return Vec::new();
    }
    let delta = (start + step) - start;
    (0..n.min(1e6) as usize)
        .map(|i| {
            if i == 0 {
                start
            } else {
                start + i as f64 * delta
            }
        })
        .collect()
}

/// `np.mean` of a float64 list, bit for bit: NumPy's pairwise summation (blocks of 8
/// accumulated in 8 lanes, combined as `((r₀+r₁)+(r₂+r₃))+((r₄+r₅)+(r₆+r₇))`, the tail
/// added in order, halves of longer lists summed recursively), divided by `n`. bop_toolkit
/// averages the recalls with `np.mean`; a plain left-to-right sum can differ in the last
/// bit. 0 for an empty list (NumPy: NaN).
pub fn np_mean(v: &[f64]) -> f64 {
    if v.is_empty() {
        return 0.0;
    }
    pairwise_sum(v) / v.len() as f64
}

fn pairwise_sum(a: &[f64]) -> f64 {
    let n = a.len();
    if n < 8 {
        // NumPy adds from -0.0 for short arrays; equal to 0.0 for a non-empty sum.
        let mut res = -0.0;
        for &x in a {
            res += x;
        }
        res
    } else if n <= 128 {
        let mut r = [0.0; 8];
        r.copy_from_slice(&a[..8]);
        let mut i = 8;
        while i < n - n % 8 {
            for (j, rj) in r.iter_mut().enumerate() {
                *rj += a[i + j];
            }
            i += 8;
        }
        let mut res = ((r[0] + r[1]) + (r[2] + r[3])) + ((r[4] + r[5]) + (r[6] + r[7]));
        for &x in &a[i..] {
            res += x;
        }
        res
    } else {
        let mut n2 = n / 2;
        n2 -= n2 % 8;
        pairwise_sum(&a[..n2]) + pairwise_sum(&a[n2..])
    }
}

/// `min_s max_i d²(s, i)`: the smallest, over the symmetries, of the largest squared distance
/// over the points (the core of MSSD and MSPD). A symmetry's scan stops as soon as its maximum
/// reaches the best so far, and a symmetry with a NaN distance is skipped; ∞ when none is
/// complete.
pub(crate) fn min_over_symmetries_of_max_sq<I, F>(symmetries: &[SymmetryMm], mut d2_of: F) -> f64
where
    F: FnMut(&SymmetryMm) -> I,
    I: Iterator<Item = f64>,
{
    let mut best2 = f64::INFINITY;
    for s in symmetries {
        let mut worst2: f64 = 0.0;
        let mut complete = true;
        for d2 in d2_of(s) {
            if d2 > worst2 {
                worst2 = d2;
                if worst2 >= best2 {
                    complete = false;
                    break;
                }
            } else if d2.is_nan() {
                complete = false;
                break;
            }
        }
        if complete && worst2 < best2 {
            best2 = worst2;
        }
    }
    best2
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn np_mean_hand_cases() {
        assert_eq!(np_mean(&[]), 0.0);
        assert_eq!(np_mean(&[1.0, 2.0]), 1.5);
        // 0.1 ten times: NumPy's 8-lane order gives exactly 1.0 / 10 · 10 here as well.
        let v = vec![0.1; 10];
        assert_eq!(
            np_mean(&v),
            (((0.1 + 0.1) + (0.1 + 0.1)) + ((0.1 + 0.1) + (0.1 + 0.1)) + 0.1 + 0.1) / 10.0
        );
        let long: Vec<f64> = (0..300).map(|i| i as f64).collect();
        assert_eq!(np_mean(&long), 149.5);
    }

    #[test]
    fn arange_matches_numpy_reprs() {
        let t = np_arange(0.05, 0.51, 0.05);
        assert_eq!(t.len(), 10);
        // Python: [str(x) for x in np.arange(0.05, 0.51, 0.05)]
        let want = [
            "0.05",
            "0.1",
            "0.15000000000000002",
            "0.2",
            "0.25",
            "0.3",
            "0.35000000000000003",
            "0.4",
            "0.45",
            "0.5",
        ];
        for (v, w) in t.iter().zip(want) {
            assert_eq!(*v, w.parse::<f64>().expect("number"), "{w}");
        }
        assert_eq!(
            np_arange(5.0, 51.0, 5.0),
            vec![5.0, 10.0, 15.0, 20.0, 25.0, 30.0, 35.0, 40.0, 45.0, 50.0]
        );
        assert!(np_arange(1.0, 0.0, 0.1).is_empty());
        assert!(np_arange(0.0, 1.0, f64::NAN).is_empty());
    }

    /// bop_toolkit `get_symmetry_transformations`, spelled out independently of
    /// `bipose_geom`: `n = ⌈π / step⌉`, `R = cos θ I + sin θ [a]ₓ + (1 − cos θ) a aᵀ`
    /// (`transform.rotation_matrix`, unit axis), `t = −R o + o`, then for each discrete
    /// (identity first) every continuous: `R_c R_d`, `R_c t_d + t_c`.
    #[test]
    fn expansion_matches_bop_toolkit_formula() {
        let disc = [
            // 180° about z with an offset (mm), and 180° about x.
            [
                -1.0, 0.0, 0.0, 4.0, 0.0, -1.0, 0.0, -2.0, 0.0, 0.0, 1.0, 0.5, 0.0, 0.0, 0.0, 1.0,
            ],
            [
                1.0, 0.0, 0.0, 0.0, 0.0, -1.0, 0.0, 0.0, 0.0, 0.0, -1.0, 0.0, 0.0, 0.0, 0.0, 1.0,
            ],
        ];
        let axis = [0.3, -0.2, 2.0];
        let offset = [5.0, -7.0, 1.0];
        let step = 0.05;
        let s = Symmetries::from_bop(&disc, &[(axis, offset)]).expect("valid");
        let got = symmetries_mm(&s, step);

        let n = (std::f64::consts::PI / step).ceil() as usize;
        assert_eq!(n, 63);
        let a = Vector3::new(axis[0], axis[1], axis[2]).normalize();
        let o = Vector3::new(offset[0], offset[1], offset[2]);
        let skew = Matrix3::new(0.0, -a.z, a.y, a.z, 0.0, -a.x, -a.y, a.x, 0.0);
        let cont: Vec<(Matrix3<f64>, Vector3<f64>)> = (0..n)
            .map(|i| {
                let th = i as f64 * (2.0 * std::f64::consts::PI / n as f64);
                let r = Matrix3::identity() * th.cos()
                    + skew * th.sin()
                    + a * a.transpose() * (1.0 - th.cos());
                (r, -(r * o) + o)
            })
            .collect();
        let mut d: Vec<(Matrix3<f64>, Vector3<f64>)> =
            vec![(Matrix3::identity(), Vector3::zeros())];
        for m in &disc {
            d.push((
                Matrix3::new(m[0], m[1], m[2], m[4], m[5], m[6], m[8], m[9], m[10]),
                Vector3::new(m[3], m[7], m[11]),
            ));
        }
        let mut want = Vec::new();
        for (rd, td) in &d {
            for (rc, tc) in &cont {
                want.push((rc * rd, rc * td + tc));
            }
        }
        assert_eq!(got.len(), want.len());
        assert_eq!(got.len(), 3 * 63);
        for (k, (g, (r, t))) in got.iter().zip(&want).enumerate() {
            assert!((g.r - r).abs().max() < 1e-12, "R of {k}");
            assert!((g.t_mm - t).abs().max() < 1e-9, "t of {k}");
        }
    }

    #[test]
    fn symmetries_in_mm() {
        // 180° about z with t = (2, 4, 0) mm.
        let m = [
            -1.0, 0.0, 0.0, 2.0, 0.0, -1.0, 0.0, 4.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 1.0,
        ];
        let s = Symmetries::from_bop(&[m], &[]).expect("valid");
        let t = symmetries_mm(&s, 0.01);
        assert_eq!(t.len(), 2);
        assert_eq!(t[0], SymmetryMm::identity());
        assert!((t[1].t_mm - Vector3::new(2.0, 4.0, 0.0)).norm() < 1e-12);
    }
}
