//! Rotation outputs → rotation matrices inside the graph: unit quaternions, and the continuous 6D
//! representation ([`sixd_to_stacked_matrices`]).
//!
//! For `q = (w, x, y, z)` with `‖q‖ = 1` (Hamilton convention, model → camera):
//!
//! ```text
//! R = | 1−2(y²+z²)  2(xy−wz)    2(xz+wy)   |
//!     | 2(xy+wz)    1−2(x²+z²)  2(yz−wx)   |
//!     | 2(xz−wy)    2(yz+wx)    1−2(x²+y²) |
//! ```
//!
//! The N matrices are returned stacked as `[3N, 3]` (row `3k + r` is row r of `R_k`), the layout that
//! lets one matrix product transform a point set by all of them at once.

use crate::error::Result;
use bipose_tensor::{concat, Var};
use nalgebra::{Matrix3, Quaternion, UnitQuaternion};

/// Rotation matrices of unit quaternions, stacked.
///
/// # Shapes
/// - `q`: `[N, 4]` (w, x, y, z), unit rows → `[3N, 3]`
pub fn quat_to_stacked_matrices<'g>(q: Var<'g>) -> Result<Var<'g>> {
    let n = q.shape()[0];
    let c = |i: usize| q.slice(1, i, i + 1); // [N, 1]
    let (w, x, y, z) = (c(0)?, c(1)?, c(2)?, c(3)?);
    let two = |a: Var<'g>, b: Var<'g>| -> Result<Var<'g>> { Ok(a.mul(b)?.mul_scalar(2.0)) };
    let (xx, yy, zz) = (two(x, x)?, two(y, y)?, two(z, z)?);
    let (xy, xz, yz) = (two(x, y)?, two(x, z)?, two(y, z)?);
    let (wx, wy, wz) = (two(w, x)?, two(w, y)?, two(w, z)?);
    let one_minus =
        |a: Var<'g>, b: Var<'g>| -> Result<Var<'g>> { Ok(a.add(b)?.neg().add_scalar(1.0)) };
    let entries = [
        one_minus(yy, zz)?,
        xy.sub(wz)?,
        xz.add(wy)?,
        xy.add(wz)?,
        one_minus(xx, zz)?,
        yz.sub(wx)?,
        xz.sub(wy)?,
        yz.add(wx)?,
        one_minus(xx, yy)?,
    ];
    Ok(concat(&entries, 1)?.reshape(&[3 * n, 3])?) // [3N, 3]
}

/// The same map on plain numbers (f64), normalising the quaternion first.
pub fn quat_to_matrix(q: [f64; 4]) -> Matrix3<f64> {
    let uq = UnitQuaternion::from_quaternion(Quaternion::new(q[0], q[1], q[2], q[3]));
    *uq.to_rotation_matrix().matrix()
}

/// Rotation matrices of the 6D representation (Zhou et al. 2019, Gram–Schmidt), stacked like
/// [`quat_to_stacked_matrices`]: `b₁ = a/‖a‖`, `b₂ = normalize(b − (b₁·b)·b₁)`, `b₃ = b₁ × b₂`,
/// `R = [b₁ b₂ b₃]` (columns), so row r of `R_k` is `(b₁[r], b₂[r], b₃[r])`.
///
/// # Shapes
/// - `x`: `[N, 6]` (`a` = columns 0..3, `b` = 3..6) → `[3N, 3]`
pub fn sixd_to_stacked_matrices<'g>(x: Var<'g>) -> Result<Var<'g>> {
    let n = x.shape()[0];
    const EPS: f32 = 1e-8;
    let b1 = x.slice(1, 0, 3)?.l2_normalize(1, EPS)?; // [N, 3]
    let b = x.slice(1, 3, 6)?; // [N, 3]
    let dot = b1.mul(b)?.sum_axes(&[1], true)?; // [N, 1]
    let b2 = b.sub(b1.mul(dot)?)?.l2_normalize(1, EPS)?; // [N, 3]
    let c = |v: Var<'g>, i: usize| v.slice(1, i, i + 1); // [N, 1]
    let (b1x, b1y, b1z) = (c(b1, 0)?, c(b1, 1)?, c(b1, 2)?);
    let (b2x, b2y, b2z) = (c(b2, 0)?, c(b2, 1)?, c(b2, 2)?);
    let b3x = b1y.mul(b2z)?.sub(b1z.mul(b2y)?)?;
    let b3y = b1z.mul(b2x)?.sub(b1x.mul(b2z)?)?;
    let b3z = b1x.mul(b2y)?.sub(b1y.mul(b2x)?)?;
    let entries = [b1x, b2x, b3x, b1y, b2y, b3y, b1z, b2z, b3z];
    Ok(concat(&entries, 1)?.reshape(&[3 * n, 3])?) // [3N, 3]
}

/// Unit quaternions (w, x, y, z) of stacked rotation matrices, on plain numbers.
///
/// # Shapes
/// - `r`: `[3N, 3]` → `[N, 4]`
pub fn quats_of_stacked(r: &bipose_tensor::Array) -> ndarray::Array2<f32> {
    let n = r.shape()[0] / 3;
    let mut q = ndarray::Array2::<f32>::zeros((n, 4));
    for k in 0..n {
        let m = Matrix3::from_fn(|a, b| r[[3 * k + a, b]] as f64);
        let v = bipose_geom::rotation::quat_from_matrix(&m);
        for c in 0..4 {
            q[[k, c]] = v[c] as f32;
        }
    }
    q
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;
    use bipose_tensor::{Array, Graph};
    use nalgebra::Rotation3;

    #[test]
    fn sixd_of_a_rotation_is_that_rotation_and_orthonormal_otherwise() {
        let r = *Rotation3::from_euler_angles(0.4, -1.1, 2.0).matrix();
        // a = 2·first column + noise along nothing, b = second column + a multiple of the first.
        let a = r.column(0) * 2.0;
        let b = r.column(1) + r.column(0) * 0.7;
        let x = Array::from_shape_vec(
            vec![2, 6],
            vec![
                a[0] as f32,
                a[1] as f32,
                a[2] as f32,
                b[0] as f32,
                b[1] as f32,
                b[2] as f32,
                0.3,
                -0.2,
                0.9,
                0.5,
                0.5,
                -0.1,
            ],
        )
        .unwrap();
        let g = Graph::no_grad();
        let m = sixd_to_stacked_matrices(g.constant(x)).unwrap();
        let v = m.value();
        let first = Matrix3::from_fn(|i, j| v[[i, j]] as f64);
        assert!((first - r).norm() < 1e-5, "{first} vs {r}");
        let second = Matrix3::from_fn(|i, j| v[[3 + i, j]] as f64);
        assert!((second.transpose() * second - Matrix3::identity()).norm() < 1e-5);
        assert!((second.determinant() - 1.0).abs() < 1e-5);
        let q = quats_of_stacked(&v);
        let back = quat_to_matrix([
            q[[0, 0]] as f64,
            q[[0, 1]] as f64,
            q[[0, 2]] as f64,
            q[[0, 3]] as f64,
        ]);
        assert!((back - r).norm() < 1e-5);
    }

    #[test]
    fn quat_and_stacked_matrices_agree() {
        let q = [0.8f64, 0.2, -0.5, 0.1];
        let nq = (q.iter().map(|v| v * v).sum::<f64>()).sqrt();
        let qa =
            Array::from_shape_vec(vec![1, 4], q.iter().map(|v| (v / nq) as f32).collect()).unwrap();
        let g = Graph::no_grad();
        let m = quat_to_stacked_matrices(g.constant(qa))
            .unwrap()
            .value()
            .clone();
        let want = quat_to_matrix(q);
        let got = Matrix3::from_fn(|i, j| m[[i, j]] as f64);
        assert!((got - want).norm() < 1e-5);
    }
}
