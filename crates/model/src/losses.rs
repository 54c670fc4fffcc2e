//! The training losses (architecture.md §4, paper eq. 6–10, BiCo-Net `lib/loss.py`).
//!
//! - Correspondence loss (`L_s` scene→model, `L_m` model→scene):
//!   `mean_i ‖x_i − x̂_i‖ + ε·mean_i ‖n_i − n̂_i‖`, Euclidean (not squared) distances computed as
//!   `sqrt(‖·‖² + 10⁻¹²)` so the gradient stays finite at zero, ε = 0.05.
//! - Pose loss `L_d`: each of the N per-point poses `(R_k, t_k)` transforms the M loss points `P`;
//!   `L_d = mean_{k,m} ‖R_k·p_m + t_k − y_{k,m}‖` with `y_{k,m} = R·p_m + t` (ADD) or, for symmetric
//!   objects, the GT-transformed point nearest to the prediction (ADD-S; the nearest index is found
//!   outside the graph and the target gathered as a constant, [`adds_target`]).
//! - The attention loss is in `bipose_attention::loss`.
//! - `L = φ₁·L_d + φ₂·L_s + φ₃·L_m + φ₄·L_att (+ w_r·L_r)`, `L_r` the optional direct rotation
//!   term ([`rotation_loss`], `loss.rotation_weight`).

use crate::error::{ModelError, Result};
use crate::quat::quat_to_stacked_matrices;
use bipose_tensor::{Array, Var};
use ndarray::{Array2, Array3, ArrayView2};
use rayon::prelude::*;

/// Added under the square root of every Euclidean distance.
pub const DIST_EPS: f32 = 1e-12;

/// `mean_i sqrt(‖a_i − b_i‖² + 10⁻¹²)`.
///
/// # Shapes
/// - `a`, `b`: `[N, 3]` → one element
pub fn mean_distance<'g>(a: Var<'g>, b: Var<'g>) -> Result<Var<'g>> {
    let d = a.sub(b)?; // [N, 3]
    Ok(d.mul(d)?
        .sum_axes(&[1], false)?
        .add_scalar(DIST_EPS)
        .sqrt()
        .mean_all())
}

/// `mean ‖x − x̂‖ + ε·mean ‖n − n̂‖`.
///
/// # Shapes
/// - all four: `[N, 3]` → one element
pub fn correspondence_loss<'g>(
    xyz: Var<'g>,
    nrm: Var<'g>,
    xyz_t: Var<'g>,
    nrm_t: Var<'g>,
    eps: f32,
) -> Result<Var<'g>> {
    Ok(mean_distance(xyz, xyz_t)?.add(mean_distance(nrm, nrm_t)?.mul_scalar(eps))?)
}

/// The per-point-pose loss against `target`.
///
/// # Shapes
/// - `quat`: `[N, 4]` unit rows, `trans`: `[N, 3]`, `points_t`: `[3, M]` (loss points, transposed),
///   `target`: `[1, 3, M]` (ADD, broadcast over the poses) or `[N, 3, M]` (ADD-S) → one element
pub fn pose_loss<'g>(
    quat: Var<'g>,
    trans: Var<'g>,
    points_t: Var<'g>,
    target: Var<'g>,
) -> Result<Var<'g>> {
    pose_loss_matrices(quat_to_stacked_matrices(quat)?, trans, points_t, target)
}

/// [`pose_loss`] with the rotations given as stacked matrices (any rotation representation).
///
/// # Shapes
/// - `r`: `[3N, 3]` (row `3k + r` is row r of `R_k`), the rest as [`pose_loss`] → one element
pub fn pose_loss_matrices<'g>(
    r: Var<'g>,
    trans: Var<'g>,
    points_t: Var<'g>,
    target: Var<'g>,
) -> Result<Var<'g>> {
    let n = trans.shape()[0];
    let m = points_t.shape()[1];
    let pred = r.matmul(points_t)?.reshape(&[n, 3, m])?; // [N, 3, M]
    let pred = pred.add(trans.reshape(&[n, 3, 1])?)?; // [N, 3, M]
    let d = pred.sub(target)?; // [N, 3, M]
    Ok(d.mul(d)?
        .sum_axes(&[1], false)?
        .add_scalar(DIST_EPS)
        .sqrt()
        .mean_all())
}

/// The direct rotation term `mean_k ‖R_k − R_gt‖_F²` (summed over the 9 entries, averaged over
/// the N poses).
///
/// # Shapes
/// - `r`: `[3N, 3]` stacked, `r_gt`: the target rotation → one element
pub fn rotation_loss<'g>(r: Var<'g>, r_gt: &nalgebra::Matrix3<f64>) -> Result<Var<'g>> {
    let n = r.shape()[0] / 3;
    let mut t = Array2::<f32>::zeros((3 * n, 3));
    for k in 0..n {
        for a in 0..3 {
            for b in 0..3 {
                t[[3 * k + a, b]] = r_gt[(a, b)] as f32;
            }
        }
    }
    let d = r.sub(r.graph().constant(t.into_dyn()))?;
    Ok(d.mul(d)?.sum_all().mul_scalar(1.0 / n.max(1) as f32))
}

/// The points `R·p + t` as a `[1, 3, M]` target (ADD).
///
/// # Shapes
/// - `gt_points`: `[M, 3]` (already transformed) → `[1, 3, M]`
pub fn add_target(gt_points: ArrayView2<f32>) -> Array {
    gt_points
        .t()
        .to_owned()
        .insert_axis(ndarray::Axis(0))
        .into_dyn()
}

/// ADD-S targets: for every pose k and loss point m, the GT-transformed point nearest to the
/// prediction `R_k·p_m + t_k` (brute force over the M points, parallel over the poses).
///
/// # Shapes
/// - `quat`: `[N, 4]`, `trans`: `[N, 3]`, `points`: `[M, 3]`, `gt_points`: `[M, 3]` → `[N, 3, M]`
pub fn adds_target(
    quat: &Array,
    trans: &Array,
    points: ArrayView2<f32>,
    gt_points: ArrayView2<f32>,
) -> Result<Array> {
    let n = quat.shape()[0];
    let m = points.nrows();
    if quat.shape() != [n, 4]
        || trans.shape() != [n, 3]
        || gt_points.nrows() != m
        || points.ncols() != 3
        || gt_points.ncols() != 3
    {
        return Err(ModelError::Input {
            field: "adds_target",
            expected: "quat [N, 4], trans [N, 3], points and gt points [M, 3]".into(),
            got: format!(
                "{:?} {:?} {:?} {:?}",
                quat.shape(),
                trans.shape(),
                points.shape(),
                gt_points.shape()
            ),
        });
    }
    let (gx, gy, gz): (Vec<f32>, Vec<f32>, Vec<f32>) = (
        gt_points.column(0).to_vec(),
        gt_points.column(1).to_vec(),
        gt_points.column(2).to_vec(),
    );
    let mut out = Array3::<f32>::zeros((n, 3, m));
    out.outer_iter_mut()
        .into_par_iter()
        .enumerate()
        .for_each(|(k, mut slab)| {
            let q = [
                quat[[k, 0]] as f64,
                quat[[k, 1]] as f64,
                quat[[k, 2]] as f64,
                quat[[k, 3]] as f64,
            ];
            let r = crate::quat::quat_to_matrix(q);
            let t = [trans[[k, 0]], trans[[k, 1]], trans[[k, 2]]];
            for j in 0..m {
                let p = [
                    points[[j, 0]] as f64,
                    points[[j, 1]] as f64,
                    points[[j, 2]] as f64,
                ];
                let mut x = [0f32; 3];
                for (row, xr) in x.iter_mut().enumerate() {
                    *xr = (r[(row, 0)] * p[0] + r[(row, 1)] * p[1] + r[(row, 2)] * p[2]) as f32
                        + t[row];
                }
                let mut best = (f32::INFINITY, 0usize);
                for i in 0..m {
                    let d =
                        (gx[i] - x[0]).powi(2) + (gy[i] - x[1]).powi(2) + (gz[i] - x[2]).powi(2);
                    if d < best.0 {
                        best = (d, i);
                    }
                }
                slab[[0, j]] = gx[best.1];
                slab[[1, j]] = gy[best.1];
                slab[[2, j]] = gz[best.1];
            }
        });
    Ok(out.into_dyn())
}

/// The loss values of one sample.
#[derive(Debug, Clone, Copy, Default, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct LossBreakdown {
    /// `φ₁·L_d + φ₂·L_s + φ₃·L_m + φ₄·L_att`.
    pub total: f32,
    /// `L_d` (ADD or ADD-S of the per-point poses, metres).
    pub pose: f32,
    /// `L_s` (scene→model correspondences).
    pub s2m: f32,
    /// `L_m` (model→scene correspondences).
    pub m2s: f32,
    /// `L_att` (0 without attention).
    pub att: f32,
    /// `L_r` (the direct rotation term, 0 when `loss.rotation_weight = 0`).
    pub rot: f32,
}

impl LossBreakdown {
    /// Element-wise sum.
    pub fn add(&self, o: &LossBreakdown) -> LossBreakdown {
        LossBreakdown {
            total: self.total + o.total,
            pose: self.pose + o.pose,
            s2m: self.s2m + o.s2m,
            m2s: self.m2s + o.m2s,
            att: self.att + o.att,
            rot: self.rot + o.rot,
        }
    }
}

/// Transposes an `[M, 3]` point set to the `[3, M]` layout [`pose_loss`] takes.
pub fn points_transposed(points: ArrayView2<f32>) -> Array {
    let t: Array2<f32> = points.t().to_owned();
    t.into_dyn()
}
