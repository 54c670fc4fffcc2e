//! Object symmetries from BOP `models_info.json`, expanded as bop_toolkit does.
//!
//! A symmetry `S = (R_s, t_s)` maps the model onto itself: `x ↦ R_s x + t_s`, so a pose
//! `P` and `P ∘ S` render identically. BOP lists *discrete* symmetries as row-major 4×4
//! matrices (t in mm) and *continuous* ones as an axis `a` through an offset point `o`
//! (mm). The expansion follows `bop_toolkit_lib.misc.get_symmetry_transformations`:
//!
//! 1. discrete set `D = [I] ++ discrete`;
//! 2. each continuous symmetry gives `n = ⌈π / max_sym_disc_step⌉` rotations
//!    `R_c = rot(a, i·2π/n)` for `i = 0..n` with `t_c = −R_c·o + o` (rotation about
//!    the axis through `o`); all continuous symmetries are appended into one list `C`;
//! 3. if `C` is empty the result is `D`; otherwise it is every pair, discrete outer and
//!    continuous inner: `R = R_c·R_d`, `t = R_c·t_d + t_c`.
//!
//! Identity comes first in both cases (`i = 0` of the first continuous symmetry times
//! the identity of `D`). Inside bipose translations are metres.
//!
//! ```
//! use bipose_geom::symmetry::Symmetries;
//! // A continuous symmetry about z through the origin; step 0.8 gives ⌈π/0.8⌉ = 4
//! // rotations (0°, 90°, 180°, 270°).
//! let s = Symmetries::from_bop(&[], &[([0.0, 0.0, 1.0], [0.0, 0.0, 0.0])]).unwrap();
//! assert!(s.is_symmetric());
//! assert_eq!(s.transformations(0.8).len(), 4);
//! ```

use crate::{rotation::axis_angle, GeomError, ModelToCamera};
use nalgebra::{Matrix3, Vector3};
use serde::{Deserialize, Serialize};

/// Tolerance on `|RᵀR − I|` (max entry) and `|det R − 1|` for a BOP discrete symmetry
/// (the files carry 6 significant digits).
pub const ROTATION_TOLERANCE: f64 = 1e-3;

/// Upper bound on the number of steps per continuous symmetry, guarding against a
/// tiny or invalid `max_sym_disc_step`.
pub const MAX_CONTINUOUS_STEPS: usize = 100_000;

/// Most discrete symmetries accepted from a file (the BOP objects have at most 15; the cap keeps
/// [`Symmetries::transformations`] bounded on a hostile `models_info.json`).
pub const MAX_DISCRETE: usize = 1024;

/// Most continuous symmetries accepted from a file (a rigid object has at most one axis of
/// continuous symmetry in BOP, three for a sphere).
pub const MAX_CONTINUOUS: usize = 3;

/// Most combinations `(1 + discrete) · max(1, continuous)` accepted from a file. Real objects
/// have either up to 15 discrete symmetries and no axis, or one axis and at most one flip (4);
/// the cap keeps [`Symmetries::transformations`] at most `MAX_SYMMETRY_COMBINATIONS · n`
/// transforms (≈ 31 MB at bop_toolkit's `max_sym_disc_step = 0.01`, `n = 315`), where the two
/// per-kind caps alone would allow 3 075 · n.
pub const MAX_SYMMETRY_COMBINATIONS: usize = MAX_DISCRETE + 1;

/// A model → model rigid symmetry `x ↦ r·x + t`, t in metres.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct SymmetryTransform {
    /// Rotation part.
    pub r: Matrix3<f64>,
    /// Translation part, metres.
    pub t: Vector3<f64>,
}

impl SymmetryTransform {
    /// The identity symmetry.
    pub fn identity() -> Self {
        Self {
            r: Matrix3::identity(),
            t: Vector3::zeros(),
        }
    }

    /// Applies the symmetry to a model point.
    pub fn apply(&self, x_model: &Vector3<f64>) -> Vector3<f64> {
        self.r * x_model + self.t
    }

    /// The symmetric-equivalent pose `pose ∘ self`: `R = R_p·r`, `t = R_p·t + t_p`.
    pub fn apply_to_pose(&self, pose: &ModelToCamera) -> ModelToCamera {
        ModelToCamera::new(
            pose.cam_r_model * self.r,
            pose.cam_r_model * self.t + pose.cam_t_model,
        )
    }
}

/// A continuous rotational symmetry about the line through `offset` along `axis`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct ContinuousSymmetry {
    /// Unit axis direction (normalised by [`Symmetries::from_bop`]).
    pub axis: Vector3<f64>,
    /// A point on the axis, metres.
    pub offset: Vector3<f64>,
}

/// All symmetries of one object (empty for an asymmetric one).
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct Symmetries {
    /// Discrete symmetries, without the identity.
    pub discrete: Vec<SymmetryTransform>,
    /// Continuous symmetries.
    pub continuous: Vec<ContinuousSymmetry>,
}

impl Symmetries {
    /// From the `models_info.json` fields: `symmetries_discrete` (row-major 4×4, t in
    /// mm) and `symmetries_continuous` as `(axis, offset in mm)`.
    ///
    /// Errors (with the entry's index) on non-finite values, a last row other than
    /// `[0, 0, 0, 1]`, a rotation block off SO(3) by more than [`ROTATION_TOLERANCE`],
    /// or a zero axis. Rotation blocks are kept as given (as bop_toolkit does).
    pub fn from_bop(
        discrete_row_major_mm: &[[f64; 16]],
        continuous_mm: &[([f64; 3], [f64; 3])],
    ) -> Result<Self, GeomError> {
        if discrete_row_major_mm.len() > MAX_DISCRETE {
            return Err(GeomError::Symmetry {
                kind: "discrete",
                index: MAX_DISCRETE,
                detail: format!(
                    "{} discrete symmetries, at most {MAX_DISCRETE} are accepted",
                    discrete_row_major_mm.len()
                ),
            });
        }
        if continuous_mm.len() > MAX_CONTINUOUS {
            return Err(GeomError::Symmetry {
                kind: "continuous",
                index: MAX_CONTINUOUS,
                detail: format!(
                    "{} continuous symmetries, at most {MAX_CONTINUOUS} are accepted",
                    continuous_mm.len()
                ),
            });
        }
        let combinations = (1 + discrete_row_major_mm.len()) * continuous_mm.len().max(1);
        if combinations > MAX_SYMMETRY_COMBINATIONS {
            return Err(GeomError::Symmetry {
                kind: "continuous",
                index: 0,
                detail: format!(
                    "{} discrete with {} continuous symmetries make {combinations} combinations, \
                     at most {MAX_SYMMETRY_COMBINATIONS} are accepted",
                    discrete_row_major_mm.len(),
                    continuous_mm.len()
                ),
            });
        }
        let mut discrete = Vec::with_capacity(discrete_row_major_mm.len());
        for (index, m) in discrete_row_major_mm.iter().enumerate() {
            let err = |detail: String| GeomError::Symmetry {
                kind: "discrete",
                index,
                detail,
            };
            if let Some(v) = m.iter().find(|v| !v.is_finite()) {
                return Err(err(format!("non-finite entry {v}")));
            }
            let last = [m[12], m[13], m[14], m[15]];
            if (0..4).any(|j| (last[j] - if j == 3 { 1.0 } else { 0.0 }).abs() > 1e-6) {
                return Err(err(format!("last row must be [0, 0, 0, 1], got {last:?}")));
            }
            let r = Matrix3::new(m[0], m[1], m[2], m[4], m[5], m[6], m[8], m[9], m[10]);
            let ortho = (r.transpose() * r - Matrix3::identity()).abs().max();
            let det = r.determinant();
            if ortho > ROTATION_TOLERANCE || (det - 1.0).abs() > ROTATION_TOLERANCE {
                return Err(err(format!(
                    "rotation block is not a rotation: max |RᵀR − I| = {ortho:e}, det = {det}"
                )));
            }
            discrete.push(SymmetryTransform {
                r,
                t: Vector3::new(m[3], m[7], m[11]) / 1000.0,
            });
        }
        let mut continuous = Vec::with_capacity(continuous_mm.len());
        for (index, (axis, offset)) in continuous_mm.iter().enumerate() {
            let err = |detail: String| GeomError::Symmetry {
                kind: "continuous",
                index,
                detail,
            };
            if axis.iter().chain(offset).any(|v| !v.is_finite()) {
                return Err(err(format!(
                    "non-finite axis {axis:?} or offset {offset:?}"
                )));
            }
            let a = Vector3::new(axis[0], axis[1], axis[2]);
            let norm = a.norm();
            if norm.is_nan() || norm <= 1e-12 {
                return Err(err(format!("zero axis {axis:?}")));
            }
            continuous.push(ContinuousSymmetry {
                axis: a / norm,
                offset: Vector3::new(offset[0], offset[1], offset[2]) / 1000.0,
            });
        }
        Ok(Self {
            discrete,
            continuous,
        })
    }

    /// True when the object has at least one discrete or continuous symmetry.
    pub fn is_symmetric(&self) -> bool {
        !self.discrete.is_empty() || !self.continuous.is_empty()
    }

    /// Number of steps per continuous symmetry for `max_sym_disc_step`:
    /// `⌈π / step⌉`, at least 1, at most [`MAX_CONTINUOUS_STEPS`] (also used for a
    /// step that is NaN or ≤ 0).
    pub fn continuous_steps(max_sym_disc_step: f64) -> usize {
        if max_sym_disc_step.is_nan() || max_sym_disc_step <= 0.0 {
            return MAX_CONTINUOUS_STEPS;
        }
        let n = (std::f64::consts::PI / max_sym_disc_step).ceil();
        if n >= MAX_CONTINUOUS_STEPS as f64 {
            MAX_CONTINUOUS_STEPS
        } else {
            (n as usize).max(1)
        }
    }

    /// The full symmetry set (bop_toolkit `get_symmetry_transformations`), identity first.
    ///
    /// # Shapes
    /// Returns `(1 + discrete.len()) · max(1, continuous.len() · n)` transforms with
    /// `n =` [`Symmetries::continuous_steps`]`(max_sym_disc_step)`.
    pub fn transformations(&self, max_sym_disc_step: f64) -> Vec<SymmetryTransform> {
        let mut trans_disc = Vec::with_capacity(1 + self.discrete.len());
        trans_disc.push(SymmetryTransform::identity());
        trans_disc.extend_from_slice(&self.discrete);
        if self.continuous.is_empty() {
            return trans_disc;
        }
        let n = Self::continuous_steps(max_sym_disc_step);
        let step = std::f64::consts::TAU / n as f64;
        let mut trans_cont = Vec::with_capacity(n * self.continuous.len());
        for c in &self.continuous {
            for i in 0..n {
                let r = axis_angle(&c.axis, i as f64 * step);
                trans_cont.push(SymmetryTransform {
                    r,
                    t: -(r * c.offset) + c.offset,
                });
            }
        }
        let mut out = Vec::with_capacity(trans_disc.len() * trans_cont.len());
        for d in &trans_disc {
            for c in &trans_cont {
                out.push(SymmetryTransform {
                    r: c.r * d.r,
                    t: c.r * d.t + c.t,
                });
            }
        }
        out
    }
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;
    use std::f64::consts::{FRAC_PI_2, PI};

    fn close(a: &Matrix3<f64>, b: &Matrix3<f64>) -> bool {
        approx::abs_diff_eq!(a, b, epsilon = 1e-12)
    }

    #[test]
    fn too_many_symmetries_are_rejected_by_kind() {
        let id = [
            1.0, 0.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 1.0,
        ];
        let many = vec![id; MAX_DISCRETE + 1];
        let e = Symmetries::from_bop(&many, &[]).unwrap_err().to_string();
        assert!(e.contains("discrete") && e.contains("1025"), "{e}");
        assert!(Symmetries::from_bop(&many[..MAX_DISCRETE], &[]).is_ok());
        let axes = vec![([0.0, 0.0, 1.0], [0.0; 3]); MAX_CONTINUOUS + 1];
        let e = Symmetries::from_bop(&[], &axes).unwrap_err().to_string();
        assert!(e.contains("continuous"), "{e}");
    }

    #[test]
    fn too_many_combinations_of_discrete_and_continuous_are_rejected() {
        let id = [
            1.0, 0.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 1.0,
        ];
        let axes = vec![([0.0, 0.0, 1.0], [0.0; 3]); 2];
        // (1 + 512) · 2 = 1026 > MAX_SYMMETRY_COMBINATIONS; (1 + 511) · 2 = 1024 is accepted.
        let many = vec![id; 512];
        let e = Symmetries::from_bop(&many, &axes).unwrap_err().to_string();
        assert!(e.contains("1026 combinations"), "{e}");
        let s = Symmetries::from_bop(&many[..511], &axes).unwrap();
        assert_eq!(s.transformations(1.0).len(), 512 * 2 * 4);
    }

    #[test]
    fn no_symmetry_gives_identity_only() {
        let s = Symmetries::default();
        assert!(!s.is_symmetric());
        let t = s.transformations(0.01);
        assert_eq!(t.len(), 1);
        assert!(close(&t[0].r, &Matrix3::identity()) && t[0].t.norm() == 0.0);
    }

    #[test]
    fn discretisation_hand_case() {
        // Continuous: axis z (given unnormalised) through o = (10, 0, 0) mm; step 0.8 →
        // n = ⌈3.93⌉ = 4 rotations of 90°. For 90° about z, R·o = (0, 10, 0) mm so
        // t_c = o − R·o = (10, −10, 0) mm = (0.01, −0.01, 0) m.
        // Discrete: 180° about x with t = (0, 0, 5) mm.
        let rx = [
            1.0, 0.0, 0.0, 0.0, 0.0, -1.0, 0.0, 0.0, 0.0, 0.0, -1.0, 5.0, 0.0, 0.0, 0.0, 1.0,
        ];
        let s = Symmetries::from_bop(&[rx], &[([0.0, 0.0, 2.0], [10.0, 0.0, 0.0])]).expect("valid");
        assert!((s.continuous[0].axis - Vector3::z()).norm() < 1e-15);
        let t = s.transformations(0.8);
        assert_eq!(t.len(), 8);
        // [0] identity.
        assert!(close(&t[0].r, &Matrix3::identity()) && t[0].t.norm() < 1e-15);
        // [1] 90° about z through o.
        let rz90 = Matrix3::new(0.0, -1.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 1.0);
        assert!(close(&t[1].r, &rz90));
        assert!((t[1].t - Vector3::new(0.01, -0.01, 0.0)).norm() < 1e-12);
        // Points on the axis stay fixed: (10 mm, 0, z) ↦ itself.
        let on_axis = Vector3::new(0.01, 0.0, 0.3);
        for (k, s) in t.iter().take(4).enumerate() {
            assert!((s.apply(&on_axis) - on_axis).norm() < 1e-12, "step {k}");
        }
        // [5] = discrete ∘ continuous step 1: R = Rz90·Rx180, t = Rz90·(0,0,5mm) + t_c.
        let rx180 = Matrix3::new(1.0, 0.0, 0.0, 0.0, -1.0, 0.0, 0.0, 0.0, -1.0);
        assert!(close(&t[5].r, &(rz90 * rx180)));
        assert!((t[5].t - Vector3::new(0.01, -0.01, 0.005)).norm() < 1e-12);
        // [4] = discrete alone (continuous step 0 is the identity).
        assert!(close(&t[4].r, &rx180) && (t[4].t - Vector3::new(0.0, 0.0, 0.005)).norm() < 1e-12);
    }

    #[test]
    fn step_count_follows_bop() {
        // bop_toolkit's default max_sym_disc_step = 0.01 gives ⌈314.16⌉ = 315.
        assert_eq!(Symmetries::continuous_steps(0.01), 315);
        assert_eq!(Symmetries::continuous_steps(PI), 1);
        assert_eq!(Symmetries::continuous_steps(10.0), 1);
        assert_eq!(Symmetries::continuous_steps(FRAC_PI_2 + 1e-9), 2);
        assert_eq!(Symmetries::continuous_steps(f64::NAN), MAX_CONTINUOUS_STEPS);
        assert_eq!(Symmetries::continuous_steps(0.0), MAX_CONTINUOUS_STEPS);
        let s = Symmetries::from_bop(
            &[],
            &[([0.0, 1.0, 0.0], [0.0; 3]), ([1.0, 0.0, 0.0], [0.0; 3])],
        )
        .expect("ok");
        // Two continuous symmetries are appended, not multiplied: 2·315.
        assert_eq!(s.transformations(0.01).len(), 630);
    }

    #[test]
    fn rejects_bad_entries() {
        let mut m = [0.0; 16];
        m[15] = 1.0; // zero rotation block
        assert!(matches!(
            Symmetries::from_bop(&[m], &[]),
            Err(GeomError::Symmetry {
                kind: "discrete",
                index: 0,
                ..
            })
        ));
        let mut id = [
            1.0, 0.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 1.0,
        ];
        id[14] = 0.5; // bad last row
        assert!(Symmetries::from_bop(&[id], &[]).is_err());
        id[14] = 0.0;
        id[3] = f64::NAN;
        assert!(Symmetries::from_bop(&[id], &[]).is_err());
        assert!(matches!(
            Symmetries::from_bop(&[], &[([0.0; 3], [0.0; 3])]),
            Err(GeomError::Symmetry {
                kind: "continuous",
                index: 0,
                ..
            })
        ));
    }

    #[test]
    fn real_lmo_models_info() {
        let Some(path) = bipose_testkit::shared_data("lmo/models/models_info.json") else {
            return;
        };
        let text = std::fs::read_to_string(&path).expect("readable models_info.json");
        let info: serde_json::Value = serde_json::from_str(&text).expect("valid JSON");
        let obj = info.as_object().expect("object");
        let mut n_symmetric = 0;
        for (id, entry) in obj {
            let discrete: Vec<[f64; 16]> = match entry.get("symmetries_discrete") {
                Some(v) => serde_json::from_value(v.clone()).expect("4x4 lists"),
                None => Vec::new(),
            };
            let s = Symmetries::from_bop(&discrete, &[]).expect("real symmetries are valid");
            if s.is_symmetric() {
                n_symmetric += 1;
                assert!(id == "10" || id == "11", "unexpected symmetric object {id}");
                let t = s.transformations(0.01);
                assert_eq!(t.len(), 2);
                // Both are near-180° turns about z (eggbox, glue).
                let angle = crate::rotation::rotation_error_deg(&t[1].r, &Matrix3::identity());
                assert!(
                    approx::abs_diff_eq!(angle, 180.0, epsilon = 2.0),
                    "object {id}: {angle}"
                );
            }
        }
        assert_eq!(n_symmetric, 2);
    }
}
