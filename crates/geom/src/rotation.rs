//! Rotations: uniform random sampling, quaternions, axis–angle, angular error.
//!
//! - **Quaternions** are `(w, x, y, z)` unit quaternions. The matrix of `q` is
//!   `R = I + 2w[v]ₓ + 2[v]ₓ²` with `v = (x, y, z)`; `q` and `−q` give the same `R`,
//!   so [`quat_from_matrix`] returns the representative with `w ≥ 0` (Shepperd's
//!   method: pick the largest of `w², x², y², z²` to divide by, for stability).
//! - **Axis–angle** (Rodrigues): `R = I + sin θ [k]ₓ + (1 − cos θ)[k]ₓ²` for the unit
//!   axis `k`.
//! - **Uniform random rotations** (Shoemake 1992): with `u₁, u₂, u₃ ~ U[0, 1)`,
//!   `q = (√u₁ cos 2πu₃, √(1−u₁) sin 2πu₂, √(1−u₁) cos 2πu₂, √u₁ sin 2πu₃)` is uniform
//!   on S³, hence `R(q)` is Haar-uniform on SO(3).
//! - **Angular error** (bop_toolkit `pose_error.re`):
//!   `θ = acos(clamp((tr(R_a R_bᵀ) − 1) / 2, −1, 1))`, in degrees.
//!
//! ```
//! use bipose_geom::rotation::{axis_angle, quat_from_matrix, rotation_error_deg};
//! use nalgebra::{Matrix3, Vector3};
//! // 90° about z: q = (cos 45°, 0, 0, sin 45°).
//! let r = axis_angle(&Vector3::z(), std::f64::consts::FRAC_PI_2);
//! let q = quat_from_matrix(&r);
//! assert!((q[0] - 0.5f64.sqrt()).abs() < 1e-12 && (q[3] - 0.5f64.sqrt()).abs() < 1e-12);
//! assert!((rotation_error_deg(&r, &Matrix3::identity()) - 90.0).abs() < 1e-9);
//! ```

use nalgebra::{Matrix3, Vector3};
use rand::Rng;
use std::f64::consts::TAU;

/// A Haar-uniform random rotation (Shoemake's method); deterministic for a seeded `rng`.
pub fn random_rotation(rng: &mut impl Rng) -> Matrix3<f64> {
    let u1: f64 = rng.random();
    let u2: f64 = rng.random();
    let u3: f64 = rng.random();
    let (a, b) = ((1.0 - u1).sqrt(), u1.sqrt());
    let q = [
        b * (TAU * u3).cos(),
        a * (TAU * u2).sin(),
        a * (TAU * u2).cos(),
        b * (TAU * u3).sin(),
    ];
    matrix_from_quat(&q)
}

/// The unit quaternion `(w, x, y, z)` of a rotation matrix, with `w ≥ 0`.
///
/// The input is assumed to be a rotation; for a slightly non-orthonormal matrix the
/// result is the normalised quaternion of Shepperd's formula (a close rotation).
/// A non-finite matrix gives the identity quaternion `(1, 0, 0, 0)`.
pub fn quat_from_matrix(r: &Matrix3<f64>) -> [f64; 4] {
    if !r.iter().all(|v| v.is_finite()) {
        return [1.0, 0.0, 0.0, 0.0];
    }
    let m = |i: usize, j: usize| r[(i, j)];
    let trace = m(0, 0) + m(1, 1) + m(2, 2);
    let q = if trace > 0.0 {
        let s = 2.0 * (1.0 + trace).sqrt();
        [
            0.25 * s,
            (m(2, 1) - m(1, 2)) / s,
            (m(0, 2) - m(2, 0)) / s,
            (m(1, 0) - m(0, 1)) / s,
        ]
    } else if m(0, 0) >= m(1, 1) && m(0, 0) >= m(2, 2) {
        let s = 2.0 * (1.0 + m(0, 0) - m(1, 1) - m(2, 2)).max(0.0).sqrt();
        [
            (m(2, 1) - m(1, 2)) / s,
            0.25 * s,
            (m(0, 1) + m(1, 0)) / s,
            (m(0, 2) + m(2, 0)) / s,
        ]
    } else if m(1, 1) >= m(2, 2) {
        let s = 2.0 * (1.0 + m(1, 1) - m(0, 0) - m(2, 2)).max(0.0).sqrt();
        [
            (m(0, 2) - m(2, 0)) / s,
            (m(0, 1) + m(1, 0)) / s,
            0.25 * s,
            (m(1, 2) + m(2, 1)) / s,
        ]
    } else {
        let s = 2.0 * (1.0 + m(2, 2) - m(0, 0) - m(1, 1)).max(0.0).sqrt();
        [
            (m(1, 0) - m(0, 1)) / s,
            (m(0, 2) + m(2, 0)) / s,
            (m(1, 2) + m(2, 1)) / s,
            0.25 * s,
        ]
    };
    let norm = q.iter().map(|v| v * v).sum::<f64>().sqrt();
    if !(norm.is_finite() && norm > 0.0) {
        // Only reachable for a zero or degenerate matrix: no rotation to recover.
        return [1.0, 0.0, 0.0, 0.0];
    }
    let sign = if q[0] < 0.0 { -1.0 } else { 1.0 };
    [
        sign * q[0] / norm,
        sign * q[1] / norm,
        sign * q[2] / norm,
        sign * q[3] / norm,
    ]
}

/// The rotation matrix of a quaternion `(w, x, y, z)`; the quaternion is normalised
/// first (it need not be unit). A zero or non-finite quaternion gives the identity.
pub fn matrix_from_quat(q: &[f64; 4]) -> Matrix3<f64> {
    let [w, x, y, z] = *q;
    let n2 = w * w + x * x + y * y + z * z;
    if !(n2.is_finite() && n2 > f64::MIN_POSITIVE) {
        return Matrix3::identity();
    }
    let s = 2.0 / n2;
    Matrix3::new(
        1.0 - s * (y * y + z * z),
        s * (x * y - w * z),
        s * (x * z + w * y),
        s * (x * y + w * z),
        1.0 - s * (x * x + z * z),
        s * (y * z - w * x),
        s * (x * z - w * y),
        s * (y * z + w * x),
        1.0 - s * (x * x + y * y),
    )
}

/// Rotation by `angle` radians about `axis` (normalised here; right-hand rule).
/// A zero or non-finite axis gives the identity.
pub fn axis_angle(axis: &Vector3<f64>, angle: f64) -> Matrix3<f64> {
    let norm = axis.norm();
    if !(norm.is_finite() && norm > 0.0 && angle.is_finite()) {
        return Matrix3::identity();
    }
    let k = axis / norm;
    let kx = Matrix3::new(0.0, -k.z, k.y, k.z, 0.0, -k.x, -k.y, k.x, 0.0);
    Matrix3::identity() + kx * angle.sin() + kx * kx * (1.0 - angle.cos())
}

/// Angle of the relative rotation `a·bᵀ`, in degrees, in `[0, 180]` (bop_toolkit `re`).
///
/// bop_toolkit uses `inv(R_gt)`; for rotations that is the transpose used here. The
/// cosine is clamped to `[−1, 1]` against rounding. Non-finite input gives `NaN`.
pub fn rotation_error_deg(a: &Matrix3<f64>, b: &Matrix3<f64>) -> f64 {
    let cos = 0.5 * ((a * b.transpose()).trace() - 1.0);
    if cos.is_nan() {
        return f64::NAN;
    }
    cos.clamp(-1.0, 1.0).acos().to_degrees()
}

/// Projects a 3×3 matrix onto the nearest rotation (Frobenius norm) through the SVD,
/// `R = U·diag(1, 1, det(U Vᵀ))·Vᵀ`; `None` when the SVD fails or the input is not finite.
pub fn nearest_rotation(m: &Matrix3<f64>) -> Option<Matrix3<f64>> {
    if !m.iter().all(|v| v.is_finite()) {
        return None;
    }
    let svd = m.svd(true, true);
    let (u, vt) = (svd.u?, svd.v_t?);
    let d = (u * vt).determinant().signum();
    let mid = Matrix3::from_diagonal(&Vector3::new(1.0, 1.0, if d == 0.0 { 1.0 } else { d }));
    Some(u * mid * vt)
}

#[cfg(test)]
mod tests {
    use super::*;
    use approx::assert_abs_diff_eq;
    use rand::SeedableRng;
    use rand_chacha::ChaCha8Rng;

    fn orthonormality_error(r: &Matrix3<f64>) -> f64 {
        (r.transpose() * r - Matrix3::identity()).abs().max()
    }

    #[test]
    fn random_rotations_are_orthonormal_with_det_one() {
        let mut rng = ChaCha8Rng::seed_from_u64(1);
        for _ in 0..5000 {
            let r = random_rotation(&mut rng);
            assert!(orthonormality_error(&r) < 1e-12);
            assert_abs_diff_eq!(r.determinant(), 1.0, epsilon = 1e-12);
        }
    }

    #[test]
    fn random_rotations_are_uniform() {
        // Haar measure: E[R] = 0 (every entry has mean 0 and variance 1/3, so the
        // standard error of a mean over 20 000 draws is ≈ 0.004), and the rotation
        // angle has density (1 − cos θ)/π on [0, π], whose mean is π/2 + 2/π ≈ 2.2416.
        let mut rng = ChaCha8Rng::seed_from_u64(7);
        let n = 20_000;
        let mut mean = Matrix3::zeros();
        let mut mean_angle = 0.0;
        for _ in 0..n {
            let r = random_rotation(&mut rng);
            mean += r / n as f64;
            mean_angle += rotation_error_deg(&r, &Matrix3::identity()).to_radians() / n as f64;
        }
        assert!(mean.abs().max() < 0.025, "mean of R = {mean}");
        let expected = std::f64::consts::FRAC_PI_2 + 2.0 / std::f64::consts::PI;
        assert!(
            (mean_angle - expected).abs() < 0.02,
            "mean angle {mean_angle} vs {expected}"
        );
    }

    #[test]
    fn random_rotation_is_deterministic_for_a_seed() {
        let a = random_rotation(&mut ChaCha8Rng::seed_from_u64(3));
        let b = random_rotation(&mut ChaCha8Rng::seed_from_u64(3));
        let c = random_rotation(&mut ChaCha8Rng::seed_from_u64(4));
        assert!((a - b).norm() < 1e-15);
        assert!((a - c).norm() > 1e-6);
    }

    #[test]
    fn quaternion_round_trips() {
        let mut rng = ChaCha8Rng::seed_from_u64(11);
        for i in 0..3000 {
            let r = random_rotation(&mut rng);
            let q = quat_from_matrix(&r);
            let norm: f64 = q.iter().map(|v| v * v).sum::<f64>().sqrt();
            assert_abs_diff_eq!(norm, 1.0, epsilon = 1e-12);
            assert!(q[0] >= 0.0);
            let back = matrix_from_quat(&q);
            assert!(approx::abs_diff_eq!(back, r, epsilon = 1e-12), "case {i}");
            // Quaternion → matrix → quaternion (up to the sign convention w ≥ 0).
            let q2 = quat_from_matrix(&matrix_from_quat(&q));
            assert!(
                approx::abs_diff_eq!(&q[..], &q2[..], epsilon = 1e-12),
                "case {i}: {q:?} vs {q2:?}"
            );
        }
    }

    #[test]
    fn quaternion_of_half_turns_branches() {
        // Rotations by π exercise the three non-trace branches of Shepperd's method.
        for axis in [
            Vector3::x(),
            Vector3::y(),
            Vector3::z(),
            Vector3::new(1.0, -2.0, 0.5),
        ] {
            let r = axis_angle(&axis, std::f64::consts::PI);
            let back = matrix_from_quat(&quat_from_matrix(&r));
            assert!(
                approx::abs_diff_eq!(back, r, epsilon = 1e-12),
                "axis {axis}"
            );
        }
    }

    #[test]
    fn matrix_from_quat_normalises_and_handles_zero() {
        let q = [2.0, 0.0, 0.0, 2.0]; // 90° about z after normalisation
        let r = matrix_from_quat(&q);
        assert_abs_diff_eq!(
            r,
            axis_angle(&Vector3::z(), std::f64::consts::FRAC_PI_2),
            epsilon = 1e-12
        );
        assert!((matrix_from_quat(&[0.0; 4]) - Matrix3::identity()).norm() < 1e-15);
    }

    #[test]
    fn axis_angle_hand_case_and_error() {
        // 90° about z maps x to y.
        let r = axis_angle(&Vector3::new(0.0, 0.0, 3.0), std::f64::consts::FRAC_PI_2);
        assert!((r * Vector3::x() - Vector3::y()).norm() < 1e-12);
        let mut rng = ChaCha8Rng::seed_from_u64(5);
        for _ in 0..500 {
            let axis = random_rotation(&mut rng) * Vector3::x();
            let angle: f64 = rng.random::<f64>() * std::f64::consts::PI;
            let base = random_rotation(&mut rng);
            let turned = axis_angle(&axis, angle) * base;
            let err = rotation_error_deg(&turned, &base);
            assert_abs_diff_eq!(err, angle.to_degrees(), epsilon = 1e-6);
        }
    }

    #[test]
    fn nearest_rotation_recovers_a_perturbed_rotation() {
        let mut rng = ChaCha8Rng::seed_from_u64(9);
        let r = random_rotation(&mut rng);
        let noisy = r + Matrix3::from_fn(|i, j| 1e-4 * ((i * 3 + j) as f64 - 4.0));
        let p = nearest_rotation(&noisy).expect("finite input");
        assert!(orthonormality_error(&p) < 1e-12);
        assert_abs_diff_eq!(p.determinant(), 1.0, epsilon = 1e-12);
        assert!(rotation_error_deg(&p, &r) < 0.05);
        assert!(nearest_rotation(&Matrix3::from_element(f64::NAN)).is_none());
    }
}
