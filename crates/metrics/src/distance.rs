//! Model-point distances between two poses (bop_toolkit `pose_error.add`, `adi`).
//!
//! With the model points `xᵢ` (metres, model frame), the estimate `(R̂, t̂)` and the
//! ground truth `(R, t)`:
//!
//! - **ADD** `add = (1/n) Σᵢ ‖(R̂xᵢ + t̂) − (Rxᵢ + t)‖`;
//! - **ADD-S** `adi = (1/n) Σᵢ minⱼ ‖(Rxᵢ + t) − (R̂xⱼ + t̂)‖`: for each GT-posed point
//!   the nearest *estimate*-posed point (bop_toolkit builds the KD-tree over the
//!   estimate-posed points and queries the GT-posed ones; so does [`adi`]);
//! - **ADD(-S)** [`ad`]: `adi` for symmetric objects, `add` otherwise (BOP error type `"ad"`).
//!
//! Direction: DenseFusion's `eval_linemod.py` takes the nearest GT-posed point for each
//! *estimate*-posed point, the reverse of bop_toolkit; the two means differ slightly
//! when the poses differ (both vanish for equal or symmetry-equivalent poses). bipose
//! follows bop_toolkit; `adi(gt, est, ..)` with the arguments swapped gives the other.
//!
//! [`adi_with_tree`] reuses one tree over the model-frame points: since `R̂` is a
//! rotation, `‖y − (R̂xⱼ + t̂)‖ = ‖R̂ᵀ(y − t̂) − xⱼ‖`, so the query `R̂ᵀ(y − t̂)` against
//! the model-frame tree gives the same distance without building a tree per pose.
//! When `R̂` is not orthonormal within [`ORTHONORMAL_TOLERANCE`] (real files carry
//! rotations off SO(3) by up to 1e-2, e.g. the LM-O GT written as results), that
//! identity fails and [`adi_with_tree`] falls back to [`adi`], so it always returns
//! bop_toolkit's value.
//!
//! An empty point set or a pose with a non-finite entry gives `f64::INFINITY`, which
//! every score counts as a failure.
//!
//! ```
//! use bipose_geom::ModelToCamera;
//! use bipose_metrics::{add, adi};
//! use nalgebra::{Matrix3, Vector3};
//! let pts = [Vector3::new(0.1, 0.0, 0.0), Vector3::new(-0.1, 0.0, 0.0)];
//! let gt = ModelToCamera::new(Matrix3::identity(), Vector3::new(0.0, 0.0, 1.0));
//! // Turning by 180° about z swaps the two points: ADD = 0.2 m, ADD-S = 0.
//! let est = ModelToCamera::new(Matrix3::from_diagonal(&Vector3::new(-1.0, -1.0, 1.0)), gt.cam_t_model);
//! assert!((add(&est, &gt, &pts) - 0.2).abs() < 1e-12);
//! assert!(adi(&est, &gt, &pts) < 1e-12);
//! ```

use bipose_geom::{KdTree3, ModelToCamera};
use nalgebra::{Matrix3, Vector3};

/// Largest `max |R̂ᵀR̂ − I|` for which [`adi_with_tree`] uses the prebuilt tree.
pub const ORTHONORMAL_TOLERANCE: f64 = 1e-9;

/// ADD: mean distance between corresponding model points under the two poses, metres.
///
/// # Shapes
/// - `pts`: `[n, 3]` model points, metres, model frame. Returns a scalar (∞ when `n = 0`
///   or a pose is not finite).
pub fn add(est: &ModelToCamera, gt: &ModelToCamera, pts: &[Vector3<f64>]) -> f64 {
    if pts.is_empty() || !est.is_finite() || !gt.is_finite() {
        return f64::INFINITY;
    }
    let sum: f64 = pts
        .iter()
        .map(|x| (est.apply(x) - gt.apply(x)).norm())
        .sum();
    sum / pts.len() as f64
}

/// ADD-S (bop_toolkit `adi`): mean over GT-posed points of the distance to the nearest
/// estimate-posed point, metres, through a KD-tree built over the estimate-posed points.
///
/// # Shapes
/// - `pts`: `[n, 3]` model points, metres. Returns a scalar (∞ when `n = 0` or a pose
///   is not finite).
pub fn adi(est: &ModelToCamera, gt: &ModelToCamera, pts: &[Vector3<f64>]) -> f64 {
    if pts.is_empty() || !est.is_finite() || !gt.is_finite() {
        return f64::INFINITY;
    }
    let posed: Vec<Vector3<f64>> = pts.iter().map(|x| est.apply(x)).collect();
    let Ok(tree) = KdTree3::new(&posed) else {
        // Only non-finite or ±f64::MAX coordinates fail; such a pose is a failure.
        return f64::INFINITY;
    };
    let sum: f64 = pts
        .iter()
        .map(|x| tree.nearest_distance(&gt.apply(x)))
        .sum();
    sum / pts.len() as f64
}

/// ADD-S with a prebuilt KD-tree over the **model-frame** `pts` (`KdTree3::new(pts)`,
/// built once per object); equal to [`adi`] up to rounding. Uses the tree when `est`'s
/// rotation is orthonormal within [`ORTHONORMAL_TOLERANCE`] (every pose bipose
/// produces), else falls back to [`adi`]. The caller guarantees that `tree` was built
/// from `pts`.
///
/// # Shapes
/// - `pts`: `[n, 3]` model points, metres; `tree`: the same `n` points.
pub fn adi_with_tree(
    est: &ModelToCamera,
    gt: &ModelToCamera,
    pts: &[Vector3<f64>],
    tree: &KdTree3,
) -> f64 {
    if pts.is_empty() || !est.is_finite() || !gt.is_finite() {
        return f64::INFINITY;
    }
    let r = &est.cam_r_model;
    if (r.transpose() * r - Matrix3::identity()).abs().max() > ORTHONORMAL_TOLERANCE {
        return adi(est, gt, pts);
    }
    // Estimate-frame coordinates of the GT-posed points: R̂ᵀ(R x + t − t̂).
    let (rr, rt) = est.relative_to(gt);
    let sum: f64 = pts
        .iter()
        .map(|x| tree.nearest_distance(&(rr * x + rt)))
        .sum();
    sum / pts.len() as f64
}

/// ADD-S by brute force (all `n²` distances); the reference for tests and benchmarks.
///
/// # Shapes
/// - `pts`: `[n, 3]` model points, metres. Returns a scalar (∞ as for [`adi`]).
pub fn adi_brute_force(est: &ModelToCamera, gt: &ModelToCamera, pts: &[Vector3<f64>]) -> f64 {
    if pts.is_empty() || !est.is_finite() || !gt.is_finite() {
        return f64::INFINITY;
    }
    let posed_est: Vec<Vector3<f64>> = pts.iter().map(|x| est.apply(x)).collect();
    let sum: f64 = pts
        .iter()
        .map(|x| {
            let y = gt.apply(x);
            posed_est
                .iter()
                .map(|p| (p - y).norm_squared())
                .fold(f64::INFINITY, f64::min)
                .sqrt()
        })
        .sum();
    sum / pts.len() as f64
}

/// ADD(-S) (BOP error type `"ad"`): [`adi`] when `symmetric`, else [`add`]; metres.
///
/// # Shapes
/// - `pts`: `[n, 3]` model points, metres.
pub fn ad(est: &ModelToCamera, gt: &ModelToCamera, pts: &[Vector3<f64>], symmetric: bool) -> f64 {
    if symmetric {
        adi(est, gt, pts)
    } else {
        add(est, gt, pts)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use bipose_geom::rotation::{axis_angle, random_rotation};
    use bipose_geom::Symmetries;
    use rand::{Rng, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    fn random_points(rng: &mut ChaCha8Rng, n: usize) -> Vec<Vector3<f64>> {
        (0..n)
            .map(|_| {
                Vector3::new(
                    rng.random_range(-0.05..0.05),
                    rng.random_range(-0.04..0.04),
                    rng.random_range(-0.03..0.03),
                )
            })
            .collect()
    }

    fn random_pose(rng: &mut ChaCha8Rng) -> ModelToCamera {
        let t = Vector3::new(
            rng.random_range(-0.2..0.2),
            rng.random_range(-0.2..0.2),
            rng.random_range(0.5..1.5),
        );
        ModelToCamera::new(random_rotation(rng), t)
    }

    #[test]
    fn add_of_identical_poses_is_zero_and_adi_is_at_most_add() {
        let mut rng = ChaCha8Rng::seed_from_u64(41);
        for case in 0..300 {
            let pts = random_points(&mut rng, 1 + case % 97);
            let (gt, est) = (random_pose(&mut rng), random_pose(&mut rng));
            assert!(add(&gt, &gt, &pts) < 1e-15, "add(T, T) = 0");
            assert!(adi(&gt, &gt, &pts) < 1e-15, "adi(T, T) = 0");
            let (a, s) = (add(&est, &gt, &pts), adi(&est, &gt, &pts));
            assert!(s <= a + 1e-12, "case {case}: adi {s} > add {a}");
            // The prebuilt-tree and brute-force variants agree with the per-pose tree.
            let tree = KdTree3::new(&pts).expect("finite");
            assert!((adi_with_tree(&est, &gt, &pts, &tree) - s).abs() < 1e-12);
            assert!((adi_brute_force(&est, &gt, &pts) - s).abs() < 1e-12);
            assert!(
                (ad(&est, &gt, &pts, true) - s).abs() < 1e-15
                    && (ad(&est, &gt, &pts, false) - a).abs() < 1e-15
            );
        }
    }

    #[test]
    fn add_hand_case_pure_translation() {
        // A translation error of (3, 4, 0) mm moves every point by 5 mm.
        let mut rng = ChaCha8Rng::seed_from_u64(42);
        let pts = random_points(&mut rng, 50);
        let gt = random_pose(&mut rng);
        let est = ModelToCamera::new(
            gt.cam_r_model,
            gt.cam_t_model + Vector3::new(0.003, 0.004, 0.0),
        );
        assert!((add(&est, &gt, &pts) - 0.005).abs() < 1e-12);
    }

    #[test]
    fn adi_of_a_symmetry_turned_pose_is_zero() {
        // A model made symmetric by construction: every point and its image under a
        // 180° turn about the axis z through o = (10, 0, 0) mm, plus a continuous
        // symmetry (rings about the same axis) checked with its discretisation.
        let mut rng = ChaCha8Rng::seed_from_u64(43);
        let o = Vector3::new(0.01, 0.0, 0.0);
        let half = axis_angle(&Vector3::z(), std::f64::consts::PI);
        let mut pts = random_points(&mut rng, 200);
        let images: Vec<_> = pts.iter().map(|x| half * (x - o) + o).collect();
        pts.extend(images);
        // BOP 4×4 row-major, t in mm: t = o − R·o = (20, 0, 0) mm.
        let m = [
            -1.0, 0.0, 0.0, 20.0, 0.0, -1.0, 0.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 1.0,
        ];
        let syms = Symmetries::from_bop(&[m], &[]).expect("valid");
        let gt = random_pose(&mut rng);
        for s in syms.transformations(0.01) {
            let turned = s.apply_to_pose(&gt);
            assert!(adi(&turned, &gt, &pts) < 1e-12);
        }
        let turned = syms.transformations(0.01)[1].apply_to_pose(&gt);
        assert!(add(&turned, &gt, &pts) > 0.01, "ADD must see the turn");

        // Continuous: 8 points per ring about the z axis through o, step π/4 → n = 4.
        let mut ring = Vec::new();
        for k in 0..8 {
            let r = axis_angle(&Vector3::z(), k as f64 * std::f64::consts::FRAC_PI_4);
            for p in [
                Vector3::new(0.03, 0.0, 0.01),
                Vector3::new(0.05, 0.01, -0.02),
            ] {
                ring.push(r * (p - o) + o);
            }
        }
        let cont =
            Symmetries::from_bop(&[], &[([0.0, 0.0, 1.0], [10.0, 0.0, 0.0])]).expect("valid");
        for s in cont.transformations(0.8) {
            assert!(adi(&s.apply_to_pose(&gt), &gt, &ring) < 1e-12);
        }
    }

    #[test]
    fn prebuilt_tree_falls_back_for_non_orthonormal_rotations() {
        let mut rng = ChaCha8Rng::seed_from_u64(44);
        let pts = random_points(&mut rng, 400);
        let tree = KdTree3::new(&pts).expect("finite");
        let gt = random_pose(&mut rng);
        let mut est = random_pose(&mut rng);
        est.cam_r_model *= 1.01; // 1 % scale: not a rotation
        let exact = adi(&est, &gt, &pts);
        assert!((adi_with_tree(&est, &gt, &pts, &tree) - exact).abs() < 1e-12);
        assert!((adi_brute_force(&est, &gt, &pts) - exact).abs() < 1e-12);
    }

    #[test]
    fn degenerate_inputs_are_failures() {
        let gt = ModelToCamera::identity();
        assert_eq!(add(&gt, &gt, &[]), f64::INFINITY);
        assert_eq!(adi(&gt, &gt, &[]), f64::INFINITY);
        let mut bad = gt;
        bad.cam_t_model.x = f64::NAN;
        let pts = [Vector3::new(0.0, 0.0, 0.1)];
        assert_eq!(add(&bad, &gt, &pts), f64::INFINITY);
        assert_eq!(adi(&bad, &gt, &pts), f64::INFINITY);
        assert_eq!(adi_brute_force(&gt, &bad, &pts), f64::INFINITY);
    }
}
