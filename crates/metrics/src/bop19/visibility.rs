//! Distance images and the BOP19 visibility masks (bop_toolkit `misc.depth_im_to_dist_im_fast`,
//! `visibility.estimate_visib_mask_gt` / `estimate_visib_mask_est`, `visib_mode = "bop19"`).
//!
//! # Maths
//! A depth image holds `z` (mm, 0 = no measurement / no surface) at pixel `(x, y)`; its
//! distance image holds the distance from the camera centre,
//! `D = √((x̂ z)² + (ŷ z)² + z²)` with `x̂ = (x − c_x)/f_x`, `ŷ = (y − c_y)/f_y`, so
//! `D = 0` exactly where `z = 0`.
//!
//! With the test distance `D_t`, a rendered model distance `D_m` and the tolerance `δ`
//! (15 mm for LM-O, YCB-V, …; 5 mm for ITODD), a model pixel is visible when
//!
//! `D_m > 0  ∧  (D_m − D_t ≤ δ  ∨  D_t = 0)`
//!
//! — a missing measurement counts as visible (mode `bop19`). The difference is taken
//! in `f32` as bop_toolkit does (`astype(np.float32)`). The estimate's mask also takes
//! every pixel where the GT is visible and the estimate has a surface:
//! `V_e = vis(D_t, D_e) ∨ (V_g ∧ D_e > 0)` (Hodan et al. ECCVW'16, eq. 14).
//!
//! ```
//! use bipose_metrics::bop19::visibility::visible;
//! // Model at 800 mm against: the same surface, an occluder 100 mm in front, no depth.
//! assert!(visible(803.0, 800.0, 15.0) && !visible(700.0, 800.0, 15.0) && visible(0.0, 800.0, 15.0));
//! // No model surface: never visible.
//! assert!(!visible(800.0, 0.0, 15.0));
//! ```

/// The distance from the camera centre of the pixel `(x, y)` with depth `z` (mm);
/// `0` when `z = 0` (bop_toolkit `depth_im_to_dist_im_fast`, in `f64`).
pub fn depth_to_distance(z_mm: f32, x: f64, y: f64, fx: f64, fy: f64, cx: f64, cy: f64) -> f64 {
    let z = z_mm as f64;
    let px = (x - cx) / fx;
    let py = (y - cy) / fy;
    ((px * z) * (px * z) + (py * z) * (py * z) + z * z).sqrt()
}

/// The BOP19 visibility test of one pixel: test distance `d_test`, model distance
/// `d_model` (both mm, 0 = none), tolerance `delta_mm`.
pub fn visible(d_test: f64, d_model: f64, delta_mm: f64) -> bool {
    let diff = d_model as f32 - d_test as f32;
    d_model > 0.0 && (diff <= delta_mm as f32 || d_test == 0.0)
}

/// The GT's mask at one pixel (`estimate_visib_mask_gt`).
pub fn visib_gt(d_test: f64, d_gt: f64, delta_mm: f64) -> bool {
    visible(d_test, d_gt, delta_mm)
}

/// The estimate's mask at one pixel (`estimate_visib_mask_est`), given the GT's mask there.
pub fn visib_est(d_test: f64, d_est: f64, visib_gt: bool, delta_mm: f64) -> bool {
    visible(d_test, d_est, delta_mm) || (visib_gt && d_est > 0.0)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn distance_of_the_principal_point_is_the_depth() {
        assert_eq!(
            depth_to_distance(800.0, 325.0, 242.0, 500.0, 500.0, 325.0, 242.0),
            800.0
        );
        assert_eq!(
            depth_to_distance(0.0, 0.0, 0.0, 500.0, 500.0, 325.0, 242.0),
            0.0
        );
        // (x − cx)/fx = 0.6, (y − cy)/fy = 0.8: D = z·√(1 + 0.36 + 0.64) = z·√2.
        let d = depth_to_distance(100.0, 600.0, 400.0, 500.0, 500.0, 300.0, 0.0);
        assert!((d - 100.0 * 2f64.sqrt()).abs() < 1e-9);
    }

    #[test]
    fn estimate_mask_inherits_the_gt_mask() {
        // Occluded for the estimate's own test (occluder 50 mm in front), but the GT
        // is visible there and the estimate has a surface: visible.
        assert!(!visible(750.0, 800.0, 15.0));
        assert!(visib_est(750.0, 800.0, true, 15.0));
        assert!(!visib_est(750.0, 800.0, false, 15.0));
        assert!(!visib_est(750.0, 0.0, true, 15.0));
        // δ is inclusive: 15 mm behind is still visible, 15.01 is not.
        assert!(visib_gt(800.0, 815.0, 15.0) && !visib_gt(800.0, 815.01, 15.0));
    }
}
