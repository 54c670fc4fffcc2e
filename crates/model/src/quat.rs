//! Unit quaternion → rotation matrix inside the graph.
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
