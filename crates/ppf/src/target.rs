//! The point pair feature and the PPF attention target W(i, j) (paper eq. 1–4).
//!
//! Scene points and normals are first mapped into the model frame with the GT
//! pose, `x_i' = Rᵀ(x_i − t)`, `n_i' = Rᵀ n_i` (the caller does this). For a
//! scene point i and a model point j:
//!
//! - `d_ij = ‖x_i' − x_j‖` (metres),
//! - `θ_ij = ∠(n_i', n_j)` (radians),
//! - `θd_ij = ∠(n_i', d⃗_ij)` with `d⃗_ij = x_j − x_i'`, and `θd_ij = 0` when
//!   `d_ij < `[`COINCIDENT_EPS`],
//! - `W_ij = 1 / (1 + γ1·d_ij + γ2·θd_ij + γ3·θ_ij)`, γ = (100, 50, 50); each
//!   term can be switched off (paper Table V).
//!
//! With `unoriented_normals` the sign of the scene normal is treated as
//! unknown, so both angles that involve it become `min(θ, π − θ)`
//! (`acos |cos|`), reference §7.4. Normals are normalised on the way in; a zero
//! or non-finite normal counts as the zero vector, whose angles are π/2.
//!
//! The N_s×N_m loop runs in parallel over rows (rayon), on structure-of-arrays
//! f32 with a branch-free polynomial arccosine (the f32 twin of [`fast_acos`],
//! |error| ≤ 3e-8 rad plus f32 rounding) so it vectorises; W agrees with the
//! exact f64 formula ([`pair_feature`], [`weight_of`]) to about 1e-6.
//!
//! ```
//! use bipose_ppf::target::{ppf_target, PpfTargetParams};
//! use nalgebra::Vector3;
//! let x = vec![Vector3::new(0.0, 0.0, 0.0)];
//! let n = vec![Vector3::new(0.0, 0.0, 1.0)];
//! let w = ppf_target(&x, &n, &x, &n, &PpfTargetParams::default());
//! assert!((w[0] - 1.0).abs() < 1e-6);
//! ```

use nalgebra::Vector3;
use rayon::prelude::*;

use crate::error::PpfError;

/// Below this distance (metres) two points coincide and `θd = 0`.
pub const COINCIDENT_EPS: f64 = 1e-9;

/// Switches and weights of the PPF target.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PpfTargetParams {
    /// (γ1, γ2, γ3) weights of d (per metre), θd and θ (per radian); paper (100, 50, 50).
    pub gamma: [f64; 3],
    /// Include the distance term γ1·d.
    pub use_d: bool,
    /// Include the normal-to-offset angle term γ2·θd.
    pub use_theta_d: bool,
    /// Include the normal-to-normal angle term γ3·θ.
    pub use_theta: bool,
    /// Treat the scene normals' sign as unknown: angles become `min(θ, π − θ)`.
    pub unoriented_normals: bool,
}

impl Default for PpfTargetParams {
    fn default() -> Self {
        Self {
            gamma: [100.0, 50.0, 50.0],
            use_d: true,
            use_theta_d: true,
            use_theta: true,
            unoriented_normals: false,
        }
    }
}

/// The three components of one point pair feature.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PairFeature {
    /// Distance `‖x_i' − x_j‖`, metres.
    pub d: f64,
    /// Angle between the scene normal and the offset `x_j − x_i'`, radians in [0, π].
    pub theta_d: f64,
    /// Angle between the two normals, radians in [0, π].
    pub theta: f64,
}

/// Arccosine on [−1, 1] (inputs outside are clamped), branch-free so loops
/// over it vectorise: `acos(|x|) ≈ √(1 − |x|)·P₇(|x|)` (Abramowitz & Stegun
/// 4.4.46, |error| ≤ 2e-8) and `acos(−x) = π − acos(x)`.
#[inline(always)]
pub fn fast_acos(x: f64) -> f64 {
    let x = x.clamp(-1.0, 1.0);
    let a = x.abs();
    let p = 1.570_796_305_0
        + a * (-0.214_598_801_6
            + a * (0.088_978_987_4
                + a * (-0.050_174_304_6
                    + a * (0.030_891_881_0
                        + a * (-0.017_088_125_6 + a * (0.006_670_090_1 + a * -0.001_262_491_1))))));
    let r = (1.0 - a).sqrt() * p;
    if x < 0.0 {
        std::f64::consts::PI - r
    } else {
        r
    }
}

fn unit_or_zero(n: &Vector3<f64>) -> Vector3<f64> {
    let len = n.norm();
    if len > 0.0 && len.is_finite() {
        n / len
    } else {
        Vector3::zeros()
    }
}

/// The point pair feature of scene point (x_i', n_i') and model point (x_j, n_j),
/// both in the model frame, with exact `acos` (reference implementation).
pub fn pair_feature(
    x_i: &Vector3<f64>,
    n_i: &Vector3<f64>,
    x_j: &Vector3<f64>,
    n_j: &Vector3<f64>,
    unoriented_normals: bool,
) -> PairFeature {
    let (ni, nj) = (unit_or_zero(n_i), unit_or_zero(n_j));
    let dv = x_j - x_i;
    let d = dv.norm();
    let fold = |c: f64| if unoriented_normals { c.abs() } else { c };
    let theta = fold(ni.dot(&nj)).clamp(-1.0, 1.0).acos();
    let theta_d = if d < COINCIDENT_EPS {
        0.0
    } else {
        fold(ni.dot(&dv) / d).clamp(-1.0, 1.0).acos()
    };
    PairFeature { d, theta_d, theta }
}

/// `W = 1 / (1 + γ1·d + γ2·θd + γ3·θ)` of one feature, with the switches of `p`.
pub fn weight_of(f: &PairFeature, p: &PpfTargetParams) -> f64 {
    let [g1, g2, g3] = effective_gamma(p);
    1.0 / (1.0 + g1 * f.d + g2 * f.theta_d + g3 * f.theta)
}

fn effective_gamma(p: &PpfTargetParams) -> [f64; 3] {
    [
        if p.use_d { p.gamma[0] } else { 0.0 },
        if p.use_theta_d { p.gamma[1] } else { 0.0 },
        if p.use_theta { p.gamma[2] } else { 0.0 },
    ]
}

/// [`fast_acos`] in f32 (same polynomial; error ≈ 1e-7 rad from f32 rounding).
#[inline(always)]
fn fast_acos_f32(x: f32) -> f32 {
    let x = x.clamp(-1.0, 1.0);
    let a = x.abs();
    let p = std::f32::consts::FRAC_PI_2
        + a * (-0.214_598_8
            + a * (0.088_978_99
                + a * (-0.050_174_3
                    + a * (0.030_891_88
                        + a * (-0.017_088_126 + a * (0.006_670_09 + a * -0.001_262_491))))));
    let r = (1.0 - a).sqrt() * p;
    if x < 0.0 {
        std::f32::consts::PI - r
    } else {
        r
    }
}

/// Structure-of-arrays f32 copy of the model side (unit normals).
struct ModelSoa {
    x: Vec<f32>,
    y: Vec<f32>,
    z: Vec<f32>,
    nx: Vec<f32>,
    ny: Vec<f32>,
    nz: Vec<f32>,
}

fn model_soa(pts: &[Vector3<f64>], nrm: &[Vector3<f64>]) -> ModelSoa {
    let n: Vec<Vector3<f64>> = (0..pts.len())
        .map(|j| nrm.get(j).map(unit_or_zero).unwrap_or_else(Vector3::zeros))
        .collect();
    ModelSoa {
        x: pts.iter().map(|p| p.x as f32).collect(),
        y: pts.iter().map(|p| p.y as f32).collect(),
        z: pts.iter().map(|p| p.z as f32).collect(),
        nx: n.iter().map(|v| v.x as f32).collect(),
        ny: n.iter().map(|v| v.y as f32).collect(),
        nz: n.iter().map(|v| v.z as f32).collect(),
    }
}

/// One row of W: scene point (x, n) against every model point. f32 so the
/// baseline x86-64 target (SSE2) packs 4 lanes; W itself is f32.
#[inline(never)]
fn target_row(
    x: &Vector3<f64>,
    n: &Vector3<f64>,
    m: &ModelSoa,
    g: [f64; 3],
    fold: bool,
    out: &mut [f32],
) {
    let len = out.len();
    let (mx, my, mz) = (&m.x[..len], &m.y[..len], &m.z[..len]);
    let (mnx, mny, mnz) = (&m.nx[..len], &m.ny[..len], &m.nz[..len]);
    let (px, py, pz) = (x.x as f32, x.y as f32, x.z as f32);
    let (qx, qy, qz) = (n.x as f32, n.y as f32, n.z as f32);
    let (g0, g1, g2) = (g[0] as f32, g[1] as f32, g[2] as f32);
    let eps = COINCIDENT_EPS as f32;
    for j in 0..len {
        let dx = mx[j] - px;
        let dy = my[j] - py;
        let dz = mz[j] - pz;
        let d = (dx * dx + dy * dy + dz * dz).sqrt();
        let c_t = qx * mnx[j] + qy * mny[j] + qz * mnz[j];
        let dot_d = qx * dx + qy * dy + qz * dz;
        let c_d = if d < eps { 1.0 } else { dot_d / d };
        let (c_t, c_d) = if fold {
            (c_t.abs(), c_d.abs())
        } else {
            (c_t, c_d)
        };
        let denom = 1.0 + g0 * d + g1 * fast_acos_f32(c_d) + g2 * fast_acos_f32(c_t);
        out[j] = 1.0 / denom;
    }
}

/// The PPF target W for all N_s × N_m pairs, parallel over rows.
///
/// Inputs are already in the model frame (`x_i' = Rᵀ(x_i − t)`, `n_i' = Rᵀn_i`).
/// Lengths should match (see [`try_ppf_target`] for the checked form); here a
/// missing normal counts as a zero normal (angles π/2).
///
/// # Shapes
/// `scene_pts_model_frame`, `scene_nrm_model_frame`: N_s; `model_pts`,
/// `model_nrm`: N_m (computed in f32); result: N_s·N_m row-major (row i = scene point i over the
/// model points), values in (0, 1].
pub fn ppf_target(
    scene_pts_model_frame: &[Vector3<f64>],
    scene_nrm_model_frame: &[Vector3<f64>],
    model_pts: &[Vector3<f64>],
    model_nrm: &[Vector3<f64>],
    p: &PpfTargetParams,
) -> Vec<f32> {
    let nm = model_pts.len();
    let mut out = vec![0f32; scene_pts_model_frame.len() * nm];
    if nm == 0 {
        return out;
    }
    let m = model_soa(model_pts, model_nrm);
    let g = effective_gamma(p);
    let fold = p.unoriented_normals;
    out.par_chunks_mut(nm).enumerate().for_each(|(i, row)| {
        let x = &scene_pts_model_frame[i];
        let n = scene_nrm_model_frame
            .get(i)
            .map(unit_or_zero)
            .unwrap_or_else(Vector3::zeros);
        target_row(x, &n, &m, g, fold, row);
    });
    out
}

/// [`ppf_target`] with the lengths checked.
///
/// # Shapes
/// As [`ppf_target`].
///
/// # Errors
/// [`PpfError::LengthMismatch`] when a normal slice differs in length from its points.
pub fn try_ppf_target(
    scene_pts_model_frame: &[Vector3<f64>],
    scene_nrm_model_frame: &[Vector3<f64>],
    model_pts: &[Vector3<f64>],
    model_nrm: &[Vector3<f64>],
    p: &PpfTargetParams,
) -> Result<Vec<f32>, PpfError> {
    if scene_nrm_model_frame.len() != scene_pts_model_frame.len() {
        return Err(PpfError::LengthMismatch {
            what: "scene normals vs scene points",
            expected: scene_pts_model_frame.len(),
            got: scene_nrm_model_frame.len(),
        });
    }
    if model_nrm.len() != model_pts.len() {
        return Err(PpfError::LengthMismatch {
            what: "model normals vs model points",
            expected: model_pts.len(),
            got: model_nrm.len(),
        });
    }
    Ok(ppf_target(
        scene_pts_model_frame,
        scene_nrm_model_frame,
        model_pts,
        model_nrm,
        p,
    ))
}

/// [`ppf_target`] on f32 `[x, y, z]` rows (the network's layout).
///
/// # Shapes
/// As [`ppf_target`].
pub fn ppf_target_f32(
    scene_pts_model_frame: &[[f32; 3]],
    scene_nrm_model_frame: &[[f32; 3]],
    model_pts: &[[f32; 3]],
    model_nrm: &[[f32; 3]],
    p: &PpfTargetParams,
) -> Vec<f32> {
    let cv = |s: &[[f32; 3]]| -> Vec<Vector3<f64>> {
        s.iter()
            .map(|a| Vector3::new(a[0] as f64, a[1] as f64, a[2] as f64))
            .collect()
    };
    ppf_target(
        &cv(scene_pts_model_frame),
        &cv(scene_nrm_model_frame),
        &cv(model_pts),
        &cv(model_nrm),
        p,
    )
}

#[cfg(test)]
mod tests {
    use super::*;
    use approx::{abs_diff_eq, assert_abs_diff_eq};
    use std::f64::consts::PI;

    #[test]
    fn fast_acos_accuracy() {
        let mut worst: f64 = 0.0;
        for k in 0..=200_000 {
            let x = -1.0 + 2.0 * k as f64 / 200_000.0;
            worst = worst.max((fast_acos(x) - x.acos()).abs());
        }
        assert!(worst < 3e-8, "worst {worst}");
        assert_abs_diff_eq!(fast_acos(1.5), 0.0, epsilon = 1e-8);
        assert_abs_diff_eq!(fast_acos(-7.0), PI, epsilon = 1e-8);
    }

    #[test]
    fn identical_oriented_points_give_one() {
        let x = vec![Vector3::new(0.1, -0.2, 0.3)];
        let n = vec![Vector3::new(1.0, 2.0, -2.0)];
        let w = ppf_target(&x, &n, &x, &n, &PpfTargetParams::default());
        assert_abs_diff_eq!(w[0], 1.0, epsilon = 1e-6);
    }

    #[test]
    fn hand_case_each_term() {
        // Scene point at origin with normal +z; model point 1 cm along +x with normal +x.
        // d = 0.01, θd = ∠(+z, +x) = π/2, θ = ∠(+z, +x) = π/2.
        let xs = vec![Vector3::zeros()];
        let ns = vec![Vector3::z()];
        let xm = vec![Vector3::new(0.01, 0.0, 0.0)];
        let nm = vec![Vector3::x()];
        let half = PI / 2.0;
        let cases = [
            (true, true, true, 1.0 + 1.0 + 50.0 * half + 50.0 * half),
            (false, true, true, 1.0 + 50.0 * half + 50.0 * half),
            (true, false, true, 1.0 + 1.0 + 50.0 * half),
            (true, true, false, 1.0 + 1.0 + 50.0 * half),
            (true, false, false, 2.0),
            (false, false, false, 1.0),
        ];
        for (ud, utd, ut, denom) in cases {
            let p = PpfTargetParams {
                use_d: ud,
                use_theta_d: utd,
                use_theta: ut,
                ..Default::default()
            };
            let w = ppf_target(&xs, &ns, &xm, &nm, &p);
            assert!(
                abs_diff_eq!(w[0] as f64, 1.0 / denom, epsilon = 1e-6),
                "{ud} {utd} {ut}: {} vs {}",
                w[0],
                1.0 / denom
            );
        }
        // θd and θ differ when the offset is along the scene normal: d⃗ = +z·0.02, n_j = −z.
        let xm2 = vec![Vector3::new(0.0, 0.0, 0.02)];
        let nm2 = vec![-Vector3::z()];
        let f = pair_feature(&xs[0], &ns[0], &xm2[0], &nm2[0], false);
        assert_abs_diff_eq!(f.d, 0.02, epsilon = 1e-12);
        assert_abs_diff_eq!(f.theta_d, 0.0, epsilon = 1e-12);
        assert_abs_diff_eq!(f.theta, PI, epsilon = 1e-12);
        let w = ppf_target(&xs, &ns, &xm2, &nm2, &PpfTargetParams::default());
        assert_abs_diff_eq!(w[0] as f64, 1.0 / (1.0 + 2.0 + 50.0 * PI), epsilon = 1e-6);
        // Unoriented: θ = π folds to 0.
        let pu = PpfTargetParams {
            unoriented_normals: true,
            ..Default::default()
        };
        let wu = ppf_target(&xs, &ns, &xm2, &nm2, &pu);
        assert_abs_diff_eq!(wu[0] as f64, 1.0 / 3.0, epsilon = 1e-6);
        // Flipping the scene normal changes nothing when unoriented.
        let wf = ppf_target(&xs, &[-Vector3::z()], &xm2, &nm2, &pu);
        assert_abs_diff_eq!(wf[0], wu[0], epsilon = 1e-7);
    }

    #[test]
    fn matrix_matches_scalar_reference() {
        let mut rng = bipose_testkit::rng(5);
        let mut v = |s: f64| bipose_testkit::random_centered(&mut rng) * s;
        let xs: Vec<_> = (0..37).map(|_| v(0.1)).collect();
        let ns: Vec<_> = (0..37).map(|_| v(1.0)).collect();
        let mut xm: Vec<_> = (0..23).map(|_| v(0.1)).collect();
        xm[3] = xs[4]; // one coincident pair
        let nm: Vec<_> = (0..23).map(|_| v(1.0)).collect();
        for unoriented in [false, true] {
            let p = PpfTargetParams {
                unoriented_normals: unoriented,
                ..Default::default()
            };
            let w = ppf_target(&xs, &ns, &xm, &nm, &p);
            assert_eq!(w.len(), 37 * 23);
            for i in 0..37 {
                for j in 0..23 {
                    let want = weight_of(
                        &pair_feature(&xs[i], &ns[i], &xm[j], &nm[j], unoriented),
                        &p,
                    );
                    assert!(
                        abs_diff_eq!(w[i * 23 + j] as f64, want, epsilon = 1e-6),
                        "({i},{j})"
                    );
                }
            }
            let wf = ppf_target_f32(
                &xs.iter()
                    .map(|a| [a.x as f32, a.y as f32, a.z as f32])
                    .collect::<Vec<_>>(),
                &ns.iter()
                    .map(|a| [a.x as f32, a.y as f32, a.z as f32])
                    .collect::<Vec<_>>(),
                &xm.iter()
                    .map(|a| [a.x as f32, a.y as f32, a.z as f32])
                    .collect::<Vec<_>>(),
                &nm.iter()
                    .map(|a| [a.x as f32, a.y as f32, a.z as f32])
                    .collect::<Vec<_>>(),
                &p,
            );
            let worst = w
                .iter()
                .zip(&wf)
                .map(|(a, b)| (a - b).abs())
                .fold(0f32, f32::max);
            assert!(worst < 1e-4, "f32 input path differs by {worst}");
        }
    }

    #[test]
    fn lengths_checked() {
        let x = vec![Vector3::zeros(); 3];
        assert!(matches!(
            try_ppf_target(&x, &x[..2], &x, &x, &PpfTargetParams::default()),
            Err(PpfError::LengthMismatch {
                expected: 3,
                got: 2,
                ..
            })
        ));
        assert!(try_ppf_target(&x, &x, &x, &x[..1], &PpfTargetParams::default()).is_err());
        // Unchecked form: a missing normal counts as zero (both angles π/2), no panic.
        let w = ppf_target(
            &x,
            &x[..0],
            &x,
            &[Vector3::z(); 3],
            &PpfTargetParams::default(),
        );
        assert_eq!(w.len(), 9);
        let want = 1.0 / (1.0 + 50.0 * 0.0 + 50.0 * PI / 2.0);
        assert_abs_diff_eq!(w[0] as f64, want, epsilon = 1e-6);
    }
}
