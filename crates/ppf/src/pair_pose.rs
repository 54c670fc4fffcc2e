//! The Drost point-pair pose (BiCo-Net `lib/pointpair_matching.py`).
//!
//! For an oriented point `p` (position, unit normal n), `T_{p→g}` is the rigid
//! transform that moves `p` to the origin and turns n onto `+x`: its rotation
//! R is the rotation about the axis `(0, n_z, −n_y)/‖·‖` (= n × eₓ) by the angle
//! `acos(n_x)` (Rodrigues; the axis is `(0, 1, 0)` when it is exactly zero) and
//! its translation is `−R·p`. (Here "exactly zero" is widened to
//! `‖axis‖ < 1e-12`, so normals within 1e-12 of ±x cannot underflow to NaN.)
//!
//! For a pair (p1, p2), `q = T_{p1→g}·p2` and `α = atan2(−q_z, q_y)`: the angle
//! of the rotation about x that brings q into the half-plane z = 0, y > 0.
//!
//! Given scene points (s_r, s_i) and their model correspondences (m_r, m_i),
//! `T = T_{s_r→g}⁻¹ · R_x(α_m − α_s) · T_{m_r→g}` maps the model to the scene.
//! Only the position of the second point of each pair is used.
//!
//! ```
//! use bipose_ppf::pair_pose::{pair_pose, OrientedPoint};
//! use nalgebra::Vector3;
//! let m_r = OrientedPoint { p: Vector3::new(0.0, 0.0, 0.0), n: Vector3::new(0.0, 0.0, 1.0) };
//! let m_i = OrientedPoint { p: Vector3::new(0.05, 0.0, 0.0), n: Vector3::new(1.0, 0.0, 0.0) };
//! // The scene is the model shifted by (0, 0, 1).
//! let shift = Vector3::new(0.0, 0.0, 1.0);
//! let s_r = OrientedPoint { p: m_r.p + shift, n: m_r.n };
//! let s_i = OrientedPoint { p: m_i.p + shift, n: m_i.n };
//! let t = pair_pose(&s_r, &s_i, &m_r, &m_i);
//! assert!((t.cam_t_model - shift).norm() < 1e-12);
//! ```

use bipose_geom::ModelToCamera;
use nalgebra::{Matrix3, Rotation3, Unit, Vector3};

/// Below this `‖(0, n_z, −n_y)‖` the normal is treated as ±x (axis +y).
const AXIS_EPS: f64 = 1e-12;

/// `T_{p→g}`: the rigid transform from the frame of an oriented point (the model's or the
/// scene's) to the canonical pair frame g, `x_g = g_r_src · x_src + g_t_src`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ToPairFrame {
    /// Rotation, source frame → g.
    pub g_r_src: Matrix3<f64>,
    /// Translation, metres.
    pub g_t_src: Vector3<f64>,
}

impl ToPairFrame {
    /// The identity (the source frame is g).
    pub fn identity() -> Self {
        Self {
            g_r_src: Matrix3::identity(),
            g_t_src: Vector3::zeros(),
        }
    }

    /// Maps a source-frame point into g.
    pub fn apply(&self, x: &Vector3<f64>) -> Vector3<f64> {
        self.g_r_src * x + self.g_t_src
    }

    /// Rotates a source-frame direction into g.
    pub fn rotate(&self, n: &Vector3<f64>) -> Vector3<f64> {
        self.g_r_src * n
    }
}

/// A point with its unit normal.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct OrientedPoint {
    /// Position (metres).
    pub p: Vector3<f64>,
    /// Unit normal (normalised again on use).
    pub n: Vector3<f64>,
}

impl OrientedPoint {
    /// A new oriented point.
    pub fn new(p: Vector3<f64>, n: Vector3<f64>) -> Self {
        Self { p, n }
    }
}

/// `T_{p→g}`: moves `o.p` to the origin and its normal onto `+x`. A zero or
/// non-finite normal is treated as `+x` (identity rotation).
pub fn to_origin(o: &OrientedPoint) -> ToPairFrame {
    let len = o.n.norm();
    let n = if len > 0.0 && len.is_finite() {
        o.n / len
    } else {
        Vector3::x()
    };
    let axis = Vector3::new(0.0, n.z, -n.y);
    // ‖axis‖ = sin(angle). The reference replaces an exactly zero axis by +y;
    // a tolerance also covers axes whose squared norm underflows (n within
    // 1e-154 of ±x), where the angle is 0 or π and any axis ⊥ x is exact.
    let axis = if axis.norm() < AXIS_EPS {
        Vector3::y()
    } else {
        axis
    };
    let angle = n.x.clamp(-1.0, 1.0).acos();
    let r: Matrix3<f64> = *Rotation3::from_axis_angle(&Unit::new_normalize(axis), angle).matrix();
    ToPairFrame {
        g_r_src: r,
        g_t_src: -(r * o.p),
    }
}

/// `α = atan2(−q_z, q_y)` with `q = T_{p1→g}·p2`, given `T_{p1→g}`.
pub fn alpha(t_p1_g: &ToPairFrame, p2: &Vector3<f64>) -> f64 {
    let q = t_p1_g.apply(p2);
    (-q.z).atan2(q.y)
}

/// Rotation about +x by `a` radians (right-handed).
pub fn rot_x(a: f64) -> Matrix3<f64> {
    let (s, c) = a.sin_cos();
    Matrix3::new(1.0, 0.0, 0.0, 0.0, c, -s, 0.0, s, c)
}

/// Wraps an angle to [−π, π].
fn wrap(a: f64) -> f64 {
    let two_pi = 2.0 * std::f64::consts::PI;
    let w = a - two_pi * (a / two_pi).round();
    w.clamp(-std::f64::consts::PI, std::f64::consts::PI)
}

/// The model→scene pose from one pair of oriented correspondences:
/// `T = T_{s_r→g}⁻¹ · R_x(α_m − α_s) · T_{m_r→g}` (Drost; BiCo-Net).
///
/// Exact when the scene pair is the model pair under a rigid motion and `m_i`
/// is not on the normal line of `m_r`. The result is always a rotation.
///
/// # Shapes
/// Four oriented points in, one pose out (`x_scene = R·x_model + t`).
pub fn pair_pose(
    s_r: &OrientedPoint,
    s_i: &OrientedPoint,
    m_r: &OrientedPoint,
    m_i: &OrientedPoint,
) -> ModelToCamera {
    let t_s = to_origin(s_r);
    let t_m = to_origin(m_r);
    let a = wrap(alpha(&t_m, &m_i.p) - alpha(&t_s, &s_i.p));
    // T = T_s⁻¹ · R_x · T_m, evaluated in the order of the matrix products:
    // rotation R_sᵀ·(R_x·R_m), translation R_sᵀ·(R_x·t_m) − R_sᵀ·t_s.
    let rx = rot_x(a);
    let rs_t = t_s.g_r_src.transpose();
    let r_mid = rx * t_m.g_r_src;
    let t_mid = rx * t_m.g_t_src + Vector3::zeros();
    ModelToCamera::new(rs_t * r_mid, rs_t * t_mid + (-(rs_t * t_s.g_t_src)))
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::{Quaternion, UnitQuaternion};

    /// Uniform values in `[-1, 1)` from the workspace's seeded test RNG.
    fn rng(seed: u64) -> impl FnMut() -> f64 {
        use rand::Rng;
        let mut r = bipose_testkit::rng(seed);
        move || r.random_range(-1.0..1.0)
    }

    fn unit(r: &mut impl FnMut() -> f64) -> Vector3<f64> {
        loop {
            let v = Vector3::new(r(), r(), r());
            let l = v.norm();
            if l > 0.1 && l <= 1.0 {
                return v / l;
            }
        }
    }

    fn rotation(r: &mut impl FnMut() -> f64) -> Matrix3<f64> {
        loop {
            let q = Quaternion::new(r(), r(), r(), r());
            if q.norm() > 0.1 && q.norm() <= 1.0 {
                return *UnitQuaternion::from_quaternion(q)
                    .to_rotation_matrix()
                    .matrix();
            }
        }
    }

    #[test]
    fn to_origin_maps_point_and_normal() {
        let mut r = rng(1);
        let mut specials = vec![
            Vector3::x(),
            -Vector3::x(),
            Vector3::y(),
            -Vector3::z(),
            Vector3::new(-1.0, 0.0, 1e-300),
            Vector3::new(-1.0, 1e-13, 0.0),
            Vector3::new(1.0, -1e-200, 1e-200),
        ];
        for _ in 0..1000 {
            specials.push(unit(&mut r));
        }
        for n in specials {
            let o = OrientedPoint::new(Vector3::new(r(), r(), r()), n);
            let t = to_origin(&o);
            assert!(t.apply(&o.p).norm() < 1e-12);
            assert!((t.rotate(&n) - Vector3::x()).norm() < 1e-12, "n = {n:?}");
            assert!((t.g_r_src.determinant() - 1.0).abs() < 1e-12);
        }
    }

    #[test]
    fn recovers_gt_pose_from_exact_pairs() {
        let mut r = rng(42);
        let mut tested = 0;
        let mut worst: f64 = 0.0;
        for _ in 0..5000 {
            let gt = ModelToCamera::new(rotation(&mut r), Vector3::new(r(), r(), r() + 1.5));
            let m_r = OrientedPoint::new(Vector3::new(r(), r(), r()) * 0.1, unit(&mut r));
            let m_i = OrientedPoint::new(Vector3::new(r(), r(), r()) * 0.1, unit(&mut r));
            // Skip near-degenerate pairs: m_i (almost) on m_r's normal line.
            let off = m_i.p - m_r.p;
            if off.cross(&m_r.n).norm() < 1e-3 {
                continue;
            }
            let s_r = OrientedPoint::new(gt.apply(&m_r.p), gt.rotate(&m_r.n));
            let s_i = OrientedPoint::new(gt.apply(&m_i.p), gt.rotate(&m_i.n));
            let est = pair_pose(&s_r, &s_i, &m_r, &m_i);
            let e = (est.cam_r_model - gt.cam_r_model)
                .norm()
                .max((est.cam_t_model - gt.cam_t_model).norm());
            worst = worst.max(e);
            tested += 1;
        }
        assert!(tested > 4900);
        assert!(worst < 1e-9, "worst error {worst}");
    }

    #[test]
    fn alpha_is_angle_into_xy_half_plane() {
        let t = ToPairFrame::identity();
        for (p, want) in [
            (Vector3::new(0.3, 1.0, 0.0), 0.0),
            (Vector3::new(0.0, 0.0, 1.0), -std::f64::consts::FRAC_PI_2),
            (Vector3::new(0.0, -1.0, 0.0), std::f64::consts::PI),
        ] {
            let a = alpha(&t, &p);
            // Compare on the circle (atan2(−0, −1) = −π ≡ π).
            assert!(wrap(a - want).abs() < 1e-12, "{p:?}: {a}");
            let q = rot_x(a) * p;
            assert!(q.z.abs() < 1e-12 && q.y > 0.0);
        }
    }
}
