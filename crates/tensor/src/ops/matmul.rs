//! Matrix products through [`crate::gemm::gemm`].
//!
//! * `C = A·B`: `∂L/∂A = G·Bᵀ`, `∂L/∂B = Aᵀ·G` (per batch entry for batched products; a 2-D `B`
//!   shared by a batch gets `Σ_b A_bᵀ·G_b`).
//! * `linear`: `Y = X·Wᵀ + b` (PyTorch `Linear` / pointwise `Conv1d` with `W: [out, in]`):
//!   `∂L/∂X = G·W`, `∂L/∂W = Gᵀ·X`, `∂L/∂b = Σ_rows G`.
//!
//! Transposes are strided views handed to `sgemm` (no copies); gradients that already have a
//! buffer are accumulated in place with `β = 1`.

use ndarray::{Axis, Ix2, IxDyn};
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
        self.same_graph("linear", &w)?;
        let x = self.value();
        let wv = w.value();
        let sx = x.shape().to_vec();
        let sw = wv.shape().to_vec();
        if sx.is_empty() || sw.len() != 2 || sw[1] != sx[sx.len() - 1] {
            return Err(shape_err(
                "linear",
                &sx,
                &sw,
                "need x [.., in] and w [out, in]",
            ));
        }
        let (out_f, in_f) = (sw[0], sw[1]);
        let rows: usize = sx[..sx.len() - 1].iter().product();
        let bv = match &b {
            Some(bb) => {
                self.same_graph("linear", bb)?;
                let v = bb.value();
                if v.shape() != [out_f] {
                    return Err(shape_err("linear", &sw, v.shape(), "bias must be [out]"));
                }
                Some(v)
            }
            None => None,
        };
        let mut out_shape = sx.clone();
        *out_shape.last_mut().unwrap_or(&mut 0) = out_f;
        let mut y = Array::zeros(IxDyn(&[rows, out_f]));
        let beta = if let Some(bv) = &bv {
            let b1 = bv
                .view()
                .into_dimensionality::<ndarray::Ix1>()
                .map_err(|e| shape_err("linear", &sw, bv.shape(), e.to_string()))?;
            y.axis_iter_mut(Axis(0)).for_each(|mut r| r.assign(&b1));
            1.0
        } else {
            0.0
        };
        {
            let x2 = as2(&x, rows, in_f).ok_or_else(|| shape_err("linear", &sx, &sw, "layout"))?;
            let w2 = wv
                .view()
                .into_dimensionality::<Ix2>()
                .map_err(|e| shape_err("linear", &sx, &sw, e.to_string()))?;
            let y2 = y
                .view_mut()
                .into_dimensionality::<Ix2>()
                .map_err(|e| shape_err("linear", &sx, &sw, e.to_string()))?;
            gemm(1.0, x2, w2.t(), beta, y2);
        }
        let y = y
            .into_shape_with_order(IxDyn(&out_shape))
            .map_err(|e| shape_err("linear", &sx, &sw, e.to_string()))?;
        let (ix, iw) = (self.id, w.id);
        let ib = b.map(|bb| bb.id);
        let mut parents = vec![ix, iw];
        parents.extend(ib);
        Ok(self.g.push_op(y, &parents, move |g, s| {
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
