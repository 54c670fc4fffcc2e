//! Matrix products through [`crate::gemm::gemm`].
//!
//! * `C = A·B`: `∂L/∂A = G·Bᵀ`, `∂L/∂B = Aᵀ·G` (per batch entry for batched products; a 2-D `B`
//!   shared by a batch gets `Σ_b A_bᵀ·G_b`).
//! * `linear`: `Y = X·Wᵀ + b` (PyTorch `Linear` / pointwise `Conv1d` with `W: [out, in]`):
//!   `∂L/∂X = G·W`, `∂L/∂W = Gᵀ·X`, `∂L/∂b = Σ_rows G`.
//! * `linear_relu`: `Y = max(X·Wᵀ + b, 0)`; the same rules with `G` replaced by `G ⊙ [Y > 0]`.
//!
//! Transposes are strided views handed to `sgemm` (no copies); gradients that already have a
//! buffer are accumulated in place with `β = 1`.

use std::sync::Arc;

use ndarray::{Ix2, IxDyn};
use rayon::prelude::*;

use crate::error::shape_err;
use crate::gemm::gemm;
use crate::graph::Sink;
use crate::{Array, Result, Var};

/// `slot(id) (+)= α·a·b`, allocating the slot if empty (then β = 0).
fn acc_gemm(
    s: &mut Sink,
    id: usize,
    shape: &[usize],
    a: ndarray::ArrayView2<f32>,
    b: ndarray::ArrayView2<f32>,
) {
    let (slot, fresh) = s.slot(id, shape);
    let beta = if fresh { 0.0 } else { 1.0 };
    let rows = a.dim().0;
    let cols = b.dim().1;
    let Ok(c) = slot.view_mut().into_shape_with_order((rows, cols)) else {
        return;
    };
    gemm(1.0, a, b, beta, c);
}

fn as2(a: &Array, r: usize, c: usize) -> Option<ndarray::ArrayView2<'_, f32>> {
    a.view().into_shape_with_order((r, c)).ok()
}

impl<'g> Var<'g> {
    /// Matrix product.
    ///
    /// # Shapes
    /// `[m, k]·[k, n] → [m, n]`; batched `[b, m, k]·[b, k, n] → [b, m, n]`; and
    /// `[b, m, k]·[k, n] → [b, m, n]` (shared right-hand side).
    pub fn matmul(&self, o: Var<'g>) -> Result<Var<'g>> {
        self.same_graph("matmul", &o)?;
        let a = self.value();
        let b = o.value();
        let (sa, sb) = (a.shape().to_vec(), b.shape().to_vec());
        let err = |d: &str| shape_err("matmul", &sa, &sb, d.to_string());
        let (batch, m, k, n, shared_b) = match (sa.len(), sb.len()) {
            (2, 2) => (1, sa[0], sa[1], sb[1], true),
            (3, 3) => {
                if sa[0] != sb[0] {
                    return Err(err("batch sizes differ"));
                }
                (sa[0], sa[1], sa[2], sb[2], false)
            }
            (3, 2) => (sa[0], sa[1], sa[2], sb[1], true),
            _ => {
                return Err(err(
                    "expected [m,k]·[k,n], [b,m,k]·[b,k,n] or [b,m,k]·[k,n]",
                ))
            }
        };
        let kb = if sb.len() == 3 { sb[1] } else { sb[0] };
        if k != kb {
            return Err(err("inner dimensions differ"));
        }
        let out_shape: Vec<usize> = if sa.len() == 2 {
            vec![m, n]
        } else {
            vec![batch, m, n]
        };
        let mut out = Array::zeros(IxDyn(&out_shape));
        if shared_b {
            let a2 = as2(&a, batch * m, k).ok_or_else(|| err("layout"))?;
            let b2 = as2(&b, k, n).ok_or_else(|| err("layout"))?;
            let c2 = out
                .view_mut()
                .into_shape_with_order((batch * m, n))
                .map_err(|e| err(&e.to_string()))?;
            gemm(1.0, a2, b2, 0.0, c2);
        } else {
            let a3 = a
                .view()
                .into_dimensionality::<ndarray::Ix3>()
                .map_err(|e| err(&e.to_string()))?;
            let b3 = b
                .view()
                .into_dimensionality::<ndarray::Ix3>()
                .map_err(|e| err(&e.to_string()))?;
            let mut c3 = out
                .view_mut()
                .into_dimensionality::<ndarray::Ix3>()
                .map_err(|e| err(&e.to_string()))?;
            let parts: Vec<_> = c3
                .outer_iter_mut()
                .zip(a3.outer_iter().zip(b3.outer_iter()))
                .collect();
            parts
                .into_par_iter()
                .for_each(|(c, (a, b))| gemm(1.0, a, b, 0.0, c));
        }
        let (ia, ib) = (self.id, o.id);
        Ok(self.g.push_op(out, &[ia, ib], move |g, s| {
            if shared_b {
                let (Some(g2), Some(a2), Some(b2)) =
                    (as2(g, batch * m, n), as2(&a, batch * m, k), as2(&b, k, n))
                else {
                    return;
                };
                if s.wants(ia) {
                    acc_gemm(s, ia, &sa, g2, b2.t());
                }
                if s.wants(ib) {
                    acc_gemm(s, ib, &sb, a2.t(), g2);
                }
            } else {
                let (Ok(g3), Ok(a3), Ok(b3)) = (
                    g.view().into_dimensionality::<ndarray::Ix3>(),
                    a.view().into_dimensionality::<ndarray::Ix3>(),
                    b.view().into_dimensionality::<ndarray::Ix3>(),
                ) else {
                    return;
                };
                for (id, own, is_a) in [(ia, &sa, true), (ib, &sb, false)] {
                    if !s.wants(id) {
                        continue;
                    }
                    let (slot, fresh) = s.slot(id, own);
                    let beta = if fresh { 0.0 } else { 1.0 };
                    let Ok(mut d3) = slot.view_mut().into_dimensionality::<ndarray::Ix3>() else {
                        continue;
                    };
                    let parts: Vec<_> = d3
                        .outer_iter_mut()
                        .zip(g3.outer_iter().zip(a3.outer_iter().zip(b3.outer_iter())))
                        .collect();
                    parts.into_par_iter().for_each(|(d, (g, (a, b)))| {
                        if is_a {
                            gemm(1.0, g, b.t(), beta, d);
                        } else {
                            gemm(1.0, a.t(), g, beta, d);
                        }
                    });
                }
            }
        }))
    }

    /// Affine map per row: `Y = X·Wᵀ + b` — the pointwise `Conv1d` / `Linear` of PyTorch.
    ///
    /// # Shapes
    /// `self: [.., in]` (leading dims flattened), `w: [out, in]`, `b: [out]` → `[.., out]`.
    pub fn linear(&self, w: Var<'g>, b: Option<Var<'g>>) -> Result<Var<'g>> {
        self.linear_impl(w, b, false)
    }

    /// Fused `Y = relu(X·Wᵀ + b)`: one node instead of a linear and a relu node. The ReLU is applied
    /// in place on the product and the backward pass masks `∂L/∂Y` with `Y > 0` (equivalent to the
    /// pre-activation being positive) before the two products, so the results equal
    /// `self.linear(w, b)?.relu()` exactly.
    ///
    /// # Shapes
    /// As [`Var::linear`].
    pub fn linear_relu(&self, w: Var<'g>, b: Option<Var<'g>>) -> Result<Var<'g>> {
        self.linear_impl(w, b, true)
    }

    fn linear_impl(&self, w: Var<'g>, b: Option<Var<'g>>, relu: bool) -> Result<Var<'g>> {
        let op = if relu { "linear_relu" } else { "linear" };
        self.same_graph(op, &w)?;
        let x = self.value();
        let wv = w.value();
        let sx = x.shape().to_vec();
        let sw = wv.shape().to_vec();
        if sx.is_empty() || sw.len() != 2 || sw[1] != sx[sx.len() - 1] {
            return Err(shape_err(op, &sx, &sw, "need x [.., in] and w [out, in]"));
        }
        let (out_f, in_f) = (sw[0], sw[1]);
        let rows: usize = sx[..sx.len() - 1].iter().product();
        let bv = match &b {
            Some(bb) => {
                self.same_graph(op, bb)?;
                let v = bb.value();
                if v.shape() != [out_f] {
                    return Err(shape_err(op, &sw, v.shape(), "bias must be [out]"));
                }
                Some(v)
            }
            None => None,
        };
        let mut out_shape = sx.clone();
        *out_shape.last_mut().unwrap_or(&mut 0) = out_f;
        // With a bias the output starts as the bias rows (written once, no zero fill), β = 1.
        let (mut y, beta) = match &bv {
            Some(bv) => {
                let b1: Vec<f32> = bv.iter().copied().collect();
                let mut v = Vec::with_capacity(rows * out_f);
                for _ in 0..rows {
                    v.extend_from_slice(&b1);
                }
                let y = Array::from_shape_vec(IxDyn(&[rows, out_f]), v)
                    .map_err(|e| shape_err(op, &sx, &sw, e.to_string()))?;
                (y, 1.0)
            }
            None => (Array::zeros(IxDyn(&[rows, out_f])), 0.0),
        };
        {
            let x2 = as2(&x, rows, in_f).ok_or_else(|| shape_err(op, &sx, &sw, "layout"))?;
            let w2 = wv
                .view()
                .into_dimensionality::<Ix2>()
                .map_err(|e| shape_err(op, &sx, &sw, e.to_string()))?;
            let y2 = y
                .view_mut()
                .into_dimensionality::<Ix2>()
                .map_err(|e| shape_err(op, &sx, &sw, e.to_string()))?;
            gemm(1.0, x2, w2.t(), beta, y2);
        }
        if relu {
            relu_inplace(&mut y);
        }
        let y = y
            .into_shape_with_order(IxDyn(&out_shape))
            .map_err(|e| shape_err(op, &sx, &sw, e.to_string()))?;
        let (ix, iw) = (self.id, w.id);
        let ib = b.map(|bb| bb.id);
        let mut parents = vec![ix, iw];
        parents.extend(ib);
        if !self.g.needs_grad(&parents) {
            return Ok(self.g.push_op_boxed(y, false, None));
        }
        let y = Arc::new(y);
        let yv = relu.then(|| Arc::clone(&y));
        Ok(self.g.push_op_arc(y, &parents, move |g, s| {
            // ∂L/∂(pre-activation): g itself, or g masked where the output is positive.
            let masked;
            let g: &Array = match &yv {
                Some(yv) => {
                    masked = relu_mask(g, yv);
                    &masked
                }
                None => g,
            };
            let (Some(g2), Some(x2), Some(w2)) = (
                as2(g, rows, out_f),
                as2(&x, rows, in_f),
                as2(&wv, out_f, in_f),
            ) else {
                return;
            };
            if s.wants(ix) {
                acc_gemm(s, ix, &sx, g2, w2);
            }
            if s.wants(iw) {
                acc_gemm(s, iw, &sw, g2.t(), x2);
            }
            if let Some(ib) = ib {
                if s.wants(ib) {
                    let (slot, _) = s.slot(ib, &[out_f]);
                    for r in g2.outer_iter() {
                        *slot += &r;
                    }
                }
            }
        }))
    }
}

/// `y ← max(y, 0)` in place, parallel above [`crate::par::PAR_MIN_ELEMS`].
fn relu_inplace(y: &mut Array) {
    if y.len() >= crate::par::PAR_MIN_ELEMS && rayon::current_num_threads() > 1 {
        y.par_mapv_inplace(|v| v.max(0.0));
    } else {
        y.mapv_inplace(|v| v.max(0.0));
    }
}

/// `g · [y > 0]` elementwise (a new array, every element written once).
fn relu_mask(g: &Array, y: &Array) -> Array {
    crate::par::map2(g, y, |g, y| if y > 0.0 { g } else { 0.0 })
}
