//! MSSD, the maximum symmetry-aware surface distance (bop_toolkit `pose_error.mssd`).
//!
//! # Maths
//! For model vertices `xᵢ` (BOP `models_eval`, mm), the estimate `(R_e, t_e)`, the GT
//! `(R_g, t_g)` (translations in mm, [`super::rt_mm`] of the poses) and the object's symmetry
//! set `S` (identity included, see [`super::symmetries_mm`]):
//!
//! `MSSD = min_{(R_s, t_s) ∈ S} maxᵢ ‖(R_e xᵢ + t_e) − (R_g R_s xᵢ + R_g t_s + t_g)‖₂`.
//!
//! BOP19 calls a pose correct at threshold `θ` when `MSSD / diameter < θ`, for
//! `θ ∈ {0.05, 0.10, …, 0.50}`. bop_toolkit `eval_calc_errors.py` skips the computation
//! and stores `∞` when the bounding spheres do not overlap, `‖t_e − t_g‖ ≥ diameter`
//! ([`spheres_overlap`]); [`super::evaluate`](mod@super::evaluate) does the same.
//!
//! # Computation
//! Per symmetry the difference is one affine map, `(R_e − R_g R_s) xᵢ + (t_e − R_g t_s −
//! t_g)`; squared norms are compared and the loop over vertices stops as soon as the
//! running maximum reaches the best (smallest) maximum found so far, which cannot
//! change the minimum. The result equals the plain double loop up to rounding of the
//! affine form (≈1e-13 mm).

use super::{rt_mm, SymmetryMm};
use bipose_geom::ModelToCamera;
use nalgebra::Vector3;

/// MSSD in mm (the unit of `points_mm`; the poses' translations, in metres, are taken in mm).
///
/// # Shapes
/// - `points_mm`: `[n]` model vertices; `symmetries`: `[s]`, identity included.
///
/// Returns `∞` for an empty point set or symmetry set, or non-finite input.
pub fn mssd_mm(
    est: &ModelToCamera,
    gt: &ModelToCamera,
    points_mm: &[Vector3<f64>],
    symmetries: &[SymmetryMm],
) -> f64 {
    if points_mm.is_empty() {
        return f64::INFINITY;
    }
    let ((r_e, t_e), (r_g, t_g)) = (rt_mm(est), rt_mm(gt));
    let best2 = super::min_over_symmetries_of_max_sq(symmetries, |s| {
        let (r, t) = s.apply_to(&r_g, &t_g);
        let (a, b) = (r_e - r, t_e - t);
        points_mm.iter().map(move |x| (a * x + b).norm_squared())
    });
    best2.sqrt()
}

/// bop_toolkit's bounding-sphere test before MSSD (and ADD): `‖t_e − t_g‖ < diameter`, in mm.
pub fn spheres_overlap(est: &ModelToCamera, gt: &ModelToCamera, diameter_mm: f64) -> bool {
    (rt_mm(est).1 - rt_mm(gt).1).norm() < diameter_mm
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::bop19::symmetries_mm;
    use bipose_geom::rotation::{axis_angle, random_rotation};
    use bipose_geom::symmetry::Symmetries;
    use nalgebra::Matrix3;
    use rand::{Rng, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    /// A pose with the translation given in mm.
    fn pose(r: Matrix3<f64>, t_mm: Vector3<f64>) -> ModelToCamera {
        ModelToCamera::new(r, t_mm / 1000.0)
    }

    /// The definition, literally: transform both point sets, max of norms, min over S.
    fn mssd_plain(
        est: &ModelToCamera,
        gt: &ModelToCamera,
        pts: &[Vector3<f64>],
        syms: &[SymmetryMm],
    ) -> f64 {
        let ((r_e, t_e), (r_g, t_g)) = (rt_mm(est), rt_mm(gt));
        syms.iter()
            .map(|s| {
                let (r, t) = s.apply_to(&r_g, &t_g);
                pts.iter()
                    .map(|x| ((r_e * x + t_e) - (r * x + t)).norm())
                    .fold(0.0, f64::max)
            })
            .fold(f64::INFINITY, f64::min)
    }

    fn cloud(rng: &mut ChaCha8Rng, n: usize) -> Vec<Vector3<f64>> {
        (0..n)
            .map(|_| {
                Vector3::new(
                    rng.random_range(-50.0..50.0),
                    rng.random_range(-30.0..30.0),
                    rng.random_range(-20.0..20.0),
                )
            })
            .collect()
    }

    #[test]
    fn equals_the_plain_definition_with_symmetries() {
        let mut rng = ChaCha8Rng::seed_from_u64(5);
        let pts = cloud(&mut rng, 400);
        // A 180° discrete symmetry about z and a continuous one about y (step 0.3 → 11).
        let m = [
            -1.0, 0.0, 0.0, 1.0, 0.0, -1.0, 0.0, -2.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 1.0,
        ];
        let s = Symmetries::from_bop(&[m], &[([0.0, 1.0, 0.0], [0.0, 0.0, 3.0])]).expect("ok");
        let syms = symmetries_mm(&s, 0.3);
        assert_eq!(syms.len(), 2 * 11);
        for _ in 0..50 {
            let gt = pose(random_rotation(&mut rng), Vector3::new(0.0, 0.0, 800.0));
            let est = pose(
                random_rotation(&mut rng),
                Vector3::new(rng.random_range(-20.0..20.0), 0.0, 810.0),
            );
            let fast = mssd_mm(&est, &gt, &pts, &syms);
            let slow = mssd_plain(&est, &gt, &pts, &syms);
            assert!((fast - slow).abs() < 1e-9, "{fast} vs {slow}");
        }
    }

    #[test]
    fn a_symmetric_pose_has_zero_error_and_a_translation_its_length() {
        let mut rng = ChaCha8Rng::seed_from_u64(6);
        let pts = cloud(&mut rng, 100);
        let gt = pose(random_rotation(&mut rng), Vector3::new(10.0, -5.0, 700.0));
        // Rotation by 90° about the continuous axis z (through the origin) is a symmetry
        // present in the discretisation when 4 divides the step count (step 0.8 → 4).
        let s = Symmetries::from_bop(&[], &[([0.0, 0.0, 1.0], [0.0; 3])]).expect("ok");
        let syms = symmetries_mm(&s, 0.8);
        let est = ModelToCamera::new(
            gt.cam_r_model * axis_angle(&Vector3::z(), std::f64::consts::FRAC_PI_2),
            gt.cam_t_model,
        );
        assert!(mssd_mm(&est, &gt, &pts, &syms) < 1e-9);
        assert!(mssd_mm(&est, &gt, &pts, &[SymmetryMm::identity()]) > 1.0);
        let shifted = ModelToCamera::new(
            gt.cam_r_model,
            gt.cam_t_model + Vector3::new(0.0, 0.0, 0.007),
        );
        assert!((mssd_mm(&shifted, &gt, &pts, &syms) - 7.0).abs() < 1e-9);
        assert!(mssd_mm(&shifted, &gt, &[], &syms).is_infinite());
        assert!(mssd_mm(&shifted, &gt, &pts, &[]).is_infinite());
        let nan = ModelToCamera::new(Matrix3::from_element(f64::NAN), gt.cam_t_model);
        assert!(mssd_mm(&nan, &gt, &pts, &syms).is_infinite());
        // ‖Δt‖ = 7 mm up to the rounding of t·1000: overlap for a larger diameter only.
        assert!(spheres_overlap(&shifted, &gt, 7.0 + 1e-9));
        assert!(!spheres_overlap(&shifted, &gt, 7.0 - 1e-9));
    }
}
