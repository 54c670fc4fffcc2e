//! MSPD, the maximum symmetry-aware projection distance (bop_toolkit `pose_error.mspd`).
//!
//! # Maths
//! With the 3×3 intrinsics `K` and `π(P, x) = (p₁/p₃, p₂/p₃)` for `p = K (R x + t)`
//! (bop_toolkit `misc.project_pts`, no clipping, no test of `p₃ > 0`):
//!
//! `MSPD = min_{(R_s, t_s) ∈ S} maxᵢ ‖π(P_e, xᵢ) − π(P_g ∘ S, xᵢ)‖₂` in pixels.
//!
//! BOP19 calls a pose correct at `θ ∈ {5, 10, …, 50}` px when `MSPD · 640 / w < θ`,
//! `w` the image width (bop_toolkit `eval_calc_scores.py`, `normalized_by_im_width`).
//! There is no bounding-sphere shortcut for MSPD in bop_toolkit.
//!
//! # Computation
//! The estimate's projections are computed once (`[n]` pixel pairs); per symmetry the
//! loop stops when its running maximum reaches the best maximum so far (the minimum
//! over `S` cannot change). A projection with `p₃ = 0` gives ∞ or NaN, and such a
//! symmetry never wins; if none gives a finite value the result is ∞.

use super::{rt_mm, SymmetryMm};
use bipose_geom::ModelToCamera;
use nalgebra::{Matrix3, Vector2, Vector3};

/// `K (R x + t)` divided by its third coordinate.
fn project(m: &Matrix3<f64>, c: &Vector3<f64>, x: &Vector3<f64>) -> Vector2<f64> {
    let p = m * x + c;
    Vector2::new(p.x / p.z, p.y / p.z)
}

/// The pixel projections of `points_mm` under `pose` (its translation taken in mm,
/// [`rt_mm`]) and `k` (bop_toolkit `project_pts`).
///
/// # Shapes
/// `points_mm [n]` → `[n]`.
pub fn project_points(
    k: &Matrix3<f64>,
    pose: &ModelToCamera,
    points_mm: &[Vector3<f64>],
) -> Vec<Vector2<f64>> {
    let (r, t) = rt_mm(pose);
    let (m, c) = (k * r, k * t);
    points_mm.iter().map(|x| project(&m, &c, x)).collect()
}

/// MSPD in pixels.
///
/// # Shapes
/// - `k`: the 3×3 intrinsic matrix (`cam_K`); `points_mm`: `[n]`; `symmetries`: `[s]`,
///   identity included.
///
/// Returns ∞ for empty input or when no symmetry gives a finite maximum.
pub fn mspd_px(
    est: &ModelToCamera,
    gt: &ModelToCamera,
    k: &Matrix3<f64>,
    points_mm: &[Vector3<f64>],
    symmetries: &[SymmetryMm],
) -> f64 {
    if points_mm.is_empty() {
        return f64::INFINITY;
    }
    let proj_est = project_points(k, est, points_mm);
    let (r_g, t_g) = rt_mm(gt);
    let best2 = super::min_over_symmetries_of_max_sq(symmetries, |s| {
        let (r, t) = s.apply_to(&r_g, &t_g);
        let (m, c) = (k * r, k * t);
        points_mm
            .iter()
            .zip(&proj_est)
            .map(move |(x, pe)| (pe - project(&m, &c, x)).norm_squared())
    });
    best2.sqrt()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::bop19::symmetries_mm;
    use bipose_geom::rotation::random_rotation;
    use bipose_geom::symmetry::Symmetries;
    use rand::{Rng, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    /// A pose with the translation given in mm.
    fn pose(r: Matrix3<f64>, t_mm: Vector3<f64>) -> ModelToCamera {
        ModelToCamera::new(r, t_mm / 1000.0)
    }

    fn k_lmo() -> Matrix3<f64> {
        Matrix3::new(
            572.4114, 0.0, 325.2611, 0.0, 573.57043, 242.04899, 0.0, 0.0, 1.0,
        )
    }

    #[test]
    fn hand_case_shift_parallel_to_the_image() {
        // Shifting by 2 mm in x at depth 1000 mm moves every projection by fx·2/1000 px.
        let pts = [Vector3::new(0.0, 0.0, 0.0), Vector3::new(10.0, 20.0, 0.0)];
        let gt = pose(Matrix3::identity(), Vector3::new(0.0, 0.0, 1000.0));
        let est = pose(Matrix3::identity(), Vector3::new(2.0, 0.0, 1000.0));
        let e = mspd_px(&est, &gt, &k_lmo(), &pts, &[SymmetryMm::identity()]);
        assert!((e - 572.4114 * 2.0 / 1000.0).abs() < 1e-9, "{e}");
        assert!(mspd_px(&est, &gt, &k_lmo(), &[], &[SymmetryMm::identity()]).is_infinite());
        // A point at the camera centre projects to 0/0: no finite maximum, ∞.
        let centre = pose(Matrix3::identity(), Vector3::zeros());
        let e = mspd_px(
            &centre,
            &gt,
            &k_lmo(),
            &[Vector3::zeros()],
            &[SymmetryMm::identity()],
        );
        assert!(e.is_infinite());
    }

    #[test]
    fn equals_the_plain_definition() {
        let mut rng = ChaCha8Rng::seed_from_u64(9);
        let pts: Vec<Vector3<f64>> = (0..300)
            .map(|_| {
                Vector3::new(
                    rng.random_range(-40.0..40.0),
                    rng.random_range(-40.0..40.0),
                    rng.random_range(-40.0..40.0),
                )
            })
            .collect();
        let s = Symmetries::from_bop(&[], &[([1.0, 1.0, 0.0], [5.0, 0.0, 0.0])]).expect("ok");
        let syms = symmetries_mm(&s, 0.25);
        let k = k_lmo();
        for _ in 0..30 {
            let gt = pose(random_rotation(&mut rng), Vector3::new(30.0, 10.0, 900.0));
            let est = pose(random_rotation(&mut rng), Vector3::new(25.0, 12.0, 905.0));
            let plain = syms
                .iter()
                .map(|s| {
                    let (r_g, t_g) = rt_mm(&gt);
                    let (r, t) = s.apply_to(&r_g, &t_g);
                    let pe = project_points(&k, &est, &pts);
                    let pg = project_points(&k, &ModelToCamera::new(r, t / 1000.0), &pts);
                    pe.iter()
                        .zip(&pg)
                        .map(|(a, b)| (a - b).norm())
                        .fold(0.0, f64::max)
                })
                .fold(f64::INFINITY, f64::min);
            let fast = mspd_px(&est, &gt, &k, &pts, &syms);
            assert!((fast - plain).abs() < 1e-9, "{fast} vs {plain}");
        }
    }
}
