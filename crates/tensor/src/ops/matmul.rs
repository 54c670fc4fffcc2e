//! Matrix products through [`crate::gemm::gemm`].
//!
//! * `C = A·B`: `∂L/∂A = G·Bᵀ`, `∂L/∂B = Aᵀ·G` (per batch entry for batched products; a 2-D `B`
//!   shared by a batch gets `Σ_b A_bᵀ·G_b`).
//! * `linear`: `Y = X·Wᵀ + b` (PyTorch `Linear` / pointwise `Conv1d` with `W: [out, in]`):
//!   `∂L/∂X = G·W`, `∂L/∂W = Gᵀ·X`, `∂L/∂b = Σ_rows G`.
//! * `linear_relu`: `Y = max(X·Wᵀ + b, 0)`; the same rules with `G` replaced by `G ⊙ [Y > 0]`.
//!
//! Transposes are strided views handed to the GEMM (no copies); gradients that already have a
//! buffer are accumulated in place with `β = 1`. The linear ops' bias add and ReLU are fused into
//! the GEMM's store ([`crate::gemm::Epilogue`]), so their output is written exactly once.

use std::sync::Arc;

use ndarray::{Axis, Ix2, IxDyn};
use rayon::prelude::*;

use crate::error::shape_err;
use crate::gemm::{gemm, gemm_ex, gemm_new, Epilogue};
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
    /// The value of an optional bias `[out]` of a linear op on this graph (`sw`: the weight shape,
    /// for the error).
    fn bias_value(
        &self,
        op: &'static str,
        b: Option<&Var<'g>>,
        sw: &[usize],
        out_f: usize,
    ) -> Result<Option<Arc<Array>>> {
        let Some(bb) = b else {
            return Ok(None);
        };
        self.same_graph(op, bb)?;
        let v = bb.value();
        if v.shape() != [out_f] {
            return Err(shape_err(op, sw, v.shape(), "bias must be [out]"));
        }
        Ok(Some(v))
    }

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
    /// by the GEMM when it stores the product and the backward pass masks `∂L/∂Y` with `Y > 0` (equivalent to the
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
        let bv = self.bias_value(op, b.as_ref(), &sw, out_f)?;
        let mut out_shape = sx.clone();
        *out_shape.last_mut().unwrap_or(&mut 0) = out_f;
        // One GEMM writes the output once, with the bias add and the ReLU fused into its store
        // (no zero fill, no bias rows, no separate ReLU pass).
        let bias = bv.as_deref().map(bias_vec);
        let y = {
            let x2 = as2(&x, rows, in_f).ok_or_else(|| shape_err(op, &sx, &sw, "layout"))?;
            let w2 = wv
                .view()
                .into_dimensionality::<Ix2>()
                .map_err(|e| shape_err(op, &sx, &sw, e.to_string()))?;
            let epi = Epilogue {
                bias: bias.as_deref(),
                relu,
            };
            gemm_new(1.0, x2, w2.t(), epi).into_dyn()
        };
        let y = y
            .into_shape_with_order(IxDyn(&out_shape))
            .map_err(|e| shape_err(op, &sx, &sw, e.to_string()))?;
        let (ix, iw) = (self.id, w.id);
        let ib = b.map(|bb| bb.id);
        let mut parents = vec![ix, iw];
        parents.extend(ib);
        Ok(push_linear(self.g, y, &parents, relu, move |g, s| {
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

impl<'g> Var<'g> {
    /// Linear map through a block of the weight's input columns, accumulated onto an optional
    /// initial value: `Y = Y₀ + X·W[:, c₀..c₀+in]ᵀ + b`, the one-part case of
    /// [`linear_cols_multi`]. The column block is a strided view of `W` handed to the GEMM (no copy
    /// of the weight), and `Y₀` is copied once into the output which the GEMM then accumulates
    /// into (no separate add node). Equal to `init.add(self.linear(w.slice(1, c₀, c₀ + in)?, b)?)`
    /// up to rounding.
    ///
    /// Gradients: `∂L/∂X = G·W[:, c₀..]`, `∂L/∂W[:, c₀..c₀+in] += Gᵀ·X` (other columns untouched),
    /// `∂L/∂b = Σ_rows G`, `∂L/∂Y₀ = G`.
    ///
    /// # Shapes
    /// `self: [rows, in]`, `w: [out, in_w]` with `col_start + in ≤ in_w`, `b: [out]`,
    /// `init: [rows, out]` → `[rows, out]`.
    ///
    /// # Errors
    /// As [`linear_cols_multi`].
    pub fn linear_cols(
        &self,
        w: Var<'g>,
        col_start: usize,
        b: Option<Var<'g>>,
        init: Option<Var<'g>>,
    ) -> Result<Var<'g>> {
        linear_cols_multi(&[(*self, col_start)], w, b, init, false)
    }
}

/// Several column blocks of one weight in one node, with an optional ReLU:
/// `Y = act(Y₀ + Σᵢ Xᵢ·W[:, cᵢ..cᵢ+inᵢ]ᵀ + b)` for `parts = [(Xᵢ, cᵢ)]`. The output is written
/// once (a copy of `Y₀`, or the first part's GEMM) and every further part's GEMM accumulates into it, so a layer split
/// into several inputs costs no copies of the partial sums and no separate ReLU pass. Equal to a
/// chain of [`Var::linear_cols`] followed by [`Var::relu`], up to rounding.
///
/// Gradients, with `G` masked by `Y > 0` when `relu`: `∂L/∂Xᵢ = G·W[:, cᵢ..]`,
/// `∂L/∂W[:, cᵢ..cᵢ+inᵢ] += Gᵀ·Xᵢ`, `∂L/∂b = Σ_rows G`, `∂L/∂Y₀ = G`.
///
/// # Shapes
/// `Xᵢ: [rows, inᵢ]` (the same rows), `w: [out, in_w]` with every `cᵢ + inᵢ ≤ in_w`, `b: [out]`,
/// `init: [rows, out]` → `[rows, out]`.
///
/// # Errors
/// No parts, parts of different graphs or row counts, or a column block outside `w`.
pub fn linear_cols_multi<'g>(
    parts: &[(Var<'g>, usize)],
    w: Var<'g>,
    b: Option<Var<'g>>,
    init: Option<Var<'g>>,
    relu: bool,
) -> Result<Var<'g>> {
    let op = "linear_cols_multi";
    let Some(&(first, _)) = parts.first() else {
        return Err(crate::TensorError::Invalid {
            op,
            detail: "no parts".into(),
        });
    };
    let wv = w.value();
    let sw = wv.shape().to_vec();
    first.same_graph(op, &w)?;
    if sw.len() != 2 {
        return Err(shape_err(op, &first.shape(), &sw, "need w [out, in_w]"));
    }
    let out_f = sw[0];
    let rows = first.shape().first().copied().unwrap_or(0);
    let mut xs = Vec::with_capacity(parts.len());
    for &(x, c0) in parts {
        first.same_graph(op, &x)?;
        let xv = x.value();
        let sx = xv.shape().to_vec();
        if sx.len() != 2 || sx[0] != rows || c0 + sx[1] > sw[1] {
            return Err(shape_err(
                op,
                &sx,
                &sw,
                format!("need x [{rows}, in] and w [out, in_w] with {c0} + in <= in_w"),
            ));
        }
        xs.push((x.id, xv, c0, sx[1]));
    }
    let bv = first.bias_value(op, b.as_ref(), &sw, out_f)?;
    let iv = match &init {
        Some(ii) => {
            first.same_graph(op, ii)?;
            let v = ii.value();
            if v.shape() != [rows, out_f] {
                return Err(shape_err(
                    op,
                    &[rows, out_f],
                    v.shape(),
                    "init must be [rows, out]",
                ));
            }
            Some(v)
        }
        None => None,
    };
    // The output starts as a copy of Y₀ (or is written by the first part's GEMM); every part's
    // GEMM accumulates onto it. The bias is fused into the first part's store and the ReLU into
    // the last part's.
    let bias = bv.as_deref().map(bias_vec);
    let mut y: Option<ndarray::Array2<f32>> = match &iv {
        Some(iv) => Some(
            iv.view()
                .into_dimensionality::<Ix2>()
                .map_err(|e| shape_err(op, &[rows, out_f], iv.shape(), e.to_string()))?
                .to_owned(),
        ),
        None => None,
    };
    {
        let w2 = as2(&wv, out_f, sw[1]).ok_or_else(|| shape_err(op, &sw, &sw, "layout"))?;
        for (pi, (_, xv, c0, in_f)) in xs.iter().enumerate() {
            let x2 =
                as2(xv, rows, *in_f).ok_or_else(|| shape_err(op, xv.shape(), &sw, "layout"))?;
            let wc = w2.slice_axis(Axis(1), ndarray::Slice::from(*c0..c0 + in_f));
            let epi = Epilogue {
                bias: if pi == 0 { bias.as_deref() } else { None },
                relu: relu && pi + 1 == xs.len(),
            };
            match &mut y {
                Some(y) => gemm_ex(1.0, x2, wc.t(), 1.0, y.view_mut(), epi),
                None => y = Some(gemm_new(1.0, x2, wc.t(), epi)),
            }
        }
    }
    let y = y
        .map(ndarray::Array2::into_dyn)
        .unwrap_or_else(|| Array::zeros(IxDyn(&[rows, out_f])));
    let iw = w.id;
    let ib = b.map(|bb| bb.id);
    let ii = init.map(|v| v.id);
    let mut parents: Vec<usize> = xs.iter().map(|x| x.0).collect();
    parents.push(iw);
    parents.extend(ib);
    parents.extend(ii);
    Ok(push_linear(first.g, y, &parents, relu, move |g, s| {
        let (Some(g2), Some(w2)) = (as2(g, rows, out_f), as2(&wv, out_f, sw[1])) else {
            return;
        };
        for (ix, xv, c0, in_f) in &xs {
            let Some(x2) = as2(xv, rows, *in_f) else {
                continue;
            };
            let cols = ndarray::Slice::from(*c0..c0 + in_f);
            if s.wants(*ix) {
                acc_gemm(s, *ix, xv.shape(), g2, w2.slice_axis(Axis(1), cols));
            }
            if s.wants(iw) {
                let (slot, _) = s.slot(iw, &sw);
                if let Ok(mut s2) = slot.view_mut().into_dimensionality::<Ix2>() {
                    // The slot starts as zeros, so β = 1 is right for a fresh buffer too.
                    gemm(1.0, g2.t(), x2, 1.0, s2.slice_axis_mut(Axis(1), cols));
                }
            }
        }
        if let Some(ib) = ib {
            if s.wants(ib) {
                let (slot, _) = s.slot(ib, &[out_f]);
                for r in g2.outer_iter() {
                    *slot += &r;
                }
            }
        }
        if let Some(ii) = ii {
            s.acc_view(ii, g.view());
        }
    }))
}

/// The bias `[out]` as a contiguous slice for the GEMM epilogue.
fn bias_vec(bv: &Array) -> Vec<f32> {
    bv.iter().copied().collect()
}

/// Pushes the output `y` of a linear op (already ReLU'd when `relu`) with parents `parents`. The
/// backward rule `back` receives `∂L/∂(pre-activation)`: the upstream gradient itself, or masked
/// by `y > 0` when `relu` (equivalent to the pre-activation being positive). No rule is stored
/// when no parent needs a gradient.
fn push_linear<'g, F: Fn(&Array, &mut Sink) + 'static>(
    graph: &'g crate::Graph,
    y: Array,
    parents: &[usize],
    relu: bool,
    back: F,
) -> Var<'g> {
    let name = crate::profile::op_name_of::<F>();
    if !graph.needs_grad(parents) {
        return graph.push_op_boxed(y, false, None, name);
    }
    let y = Arc::new(y);
    let yv = relu.then(|| Arc::clone(&y));
    graph.push_op_arc_named(
        y,
        parents,
        move |g, s| match &yv {
            Some(yv) => back(&relu_mask(g, yv), s),
            None => back(g, s),
        },
        name,
    )
}

/// `g · [y > 0]` elementwise (a new array, every element written once).
fn relu_mask(g: &Array, y: &Array) -> Array {
    crate::par::map2(g, y, |g, y| if y > 0.0 { g } else { 0.0 })
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use crate::{Array, Graph};
    use ndarray::IxDyn;

    /// Deterministic pseudo-random values in `[-1, 1)`.
    fn arr(shape: &[usize], seed: u32) -> Array {
        use rand::Rng;
        let n: usize = shape.iter().product();
        let mut rng = crate::seeded_rng(u64::from(seed));
        let v = (0..n).map(|_| rng.random_range(-1.0f32..1.0)).collect();
        Array::from_shape_vec(IxDyn(shape), v).unwrap_or_else(|_| Array::zeros(IxDyn(shape)))
    }

    /// `y`'s value and the gradients of `Σ y²` (a non-uniform upstream gradient) for `vars`.
    fn value_and_grads<'g>(
        g: &'g Graph,
        y: crate::Var<'g>,
        vars: &[crate::Var<'g>],
    ) -> (Array, Vec<Array>) {
        let loss = y.mul(y).unwrap().sum_all();
        let gr = g.backward(loss).unwrap();
        let grads = vars
            .iter()
            .map(|v| {
                gr.get(*v)
                    .cloned()
                    .unwrap_or_else(|| Array::zeros(IxDyn(&[0])))
            })
            .collect();
        (y.value().as_ref().clone(), grads)
    }

    /// Equal shapes and every element within 1e-4 relative.
    fn close(a: &Array, b: &Array) -> bool {
        a.shape() == b.shape()
            && a.iter()
                .zip(b.iter())
                .all(|(p, q)| (p - q).abs() <= 1e-4 * (1.0 + q.abs()))
    }

    /// `linear_cols` against `init + linear(slice of w)`: values and all four gradients, once
    /// at a small size and once at a size that takes the parallel GEMM paths.
    #[test]
    fn linear_cols_matches_slice_linear_add() {
        for &(rows, inw, c0, c, out) in &[
            (3usize, 7usize, 2usize, 3usize, 5usize),
            (600, 80, 16, 48, 96),
        ] {
            let (x, w, b, y0) = (
                arr(&[rows, c], 1),
                arr(&[out, inw], 2),
                arr(&[out], 3),
                arr(&[rows, out], 4),
            );
            let run = |fused: bool| {
                let g = Graph::new();
                let (xv, wv, bv, iv) = (
                    g.variable(x.clone()),
                    g.variable(w.clone()),
                    g.variable(b.clone()),
                    g.variable(y0.clone()),
                );
                let y = if fused {
                    xv.linear_cols(wv, c0, Some(bv), Some(iv)).unwrap()
                } else {
                    let ws = wv.slice(1, c0, c0 + c).unwrap();
                    iv.add(xv.linear(ws, Some(bv)).unwrap()).unwrap()
                };
                value_and_grads(&g, y, &[xv, wv, bv, iv])
            };
            let (y1, g1) = run(true);
            let (y0r, g0) = run(false);
            assert!(close(&y1, &y0r), "values differ at rows {rows}");
            for (k, (a, b)) in g1.iter().zip(&g0).enumerate() {
                assert!(close(a, b), "gradient {k} differs at rows {rows}");
            }
            // Weight columns outside the block get no gradient.
            assert!(g1[1].iter().take(c0).all(|&v| v == 0.0));
        }
    }

    /// `linear_cols_multi` against `relu(init + Σ linear(slice of w) + b)` built from separate
    /// nodes: values and every gradient, with and without each optional input, at a small size
    /// and at one that takes the parallel GEMM paths.
    #[test]
    fn linear_cols_multi_matches_separate_nodes() {
        for &(rows, out) in &[(3usize, 5usize), (600, 96)] {
            // Two parts at columns 0 and 9 of a 20-column weight (columns 7, 8 and 17.. unused).
            let (x1, x2) = (arr(&[rows, 7], 11), arr(&[rows, 8], 12));
            let (w, b, y0) = (arr(&[out, 20], 13), arr(&[out], 14), arr(&[rows, out], 15));
            for (with_b, with_init, relu) in [
                (true, true, true),
                (true, false, true),
                (false, true, false),
                (false, false, false),
            ] {
                let run = |fused: bool| {
                    let g = Graph::new();
                    let v = [&x1, &x2, &w, &b, &y0].map(|a| g.variable(a.clone()));
                    let bv = with_b.then_some(v[3]);
                    let iv = with_init.then_some(v[4]);
                    let y = if fused {
                        super::linear_cols_multi(&[(v[0], 0), (v[1], 9)], v[2], bv, iv, relu)
                            .unwrap()
                    } else {
                        let p1 = v[0].linear(v[2].slice(1, 0, 7).unwrap(), bv).unwrap();
                        let p2 = v[1].linear(v[2].slice(1, 9, 17).unwrap(), None).unwrap();
                        let mut y = p1.add(p2).unwrap();
                        if let Some(i) = iv {
                            y = y.add(i).unwrap();
                        }
                        if relu {
                            y.relu()
                        } else {
                            y
                        }
                    };
                    value_and_grads(&g, y, &v)
                };
                let (y1, g1) = run(true);
                let (y0r, g0) = run(false);
                let case = format!("rows {rows}, bias {with_b}, init {with_init}, relu {relu}");
                assert!(close(&y1, &y0r), "values differ: {case}");
                for (k, (a, b)) in g1.iter().zip(&g0).enumerate() {
                    assert!(close(a, b), "gradient {k} differs: {case}");
                }
                if relu {
                    assert!(y1.iter().all(|&v| v >= 0.0) && y1.iter().any(|&v| v == 0.0));
                }
            }
        }
        let g = Graph::no_grad();
        let w = g.constant(arr(&[4, 5], 6));
        let x = g.constant(arr(&[2, 3], 5));
        let short = g.constant(arr(&[3, 2], 7));
        assert!(super::linear_cols_multi(&[], w, None, None, false).is_err());
        assert!(super::linear_cols_multi(&[(x, 3)], w, None, None, false).is_err());
        assert!(super::linear_cols_multi(&[(x, 0), (short, 3)], w, None, None, false).is_err());
    }

    #[test]
    fn linear_cols_rejects_out_of_range_columns() {
        let g = Graph::no_grad();
        let x = g.constant(arr(&[2, 3], 5));
        let w = g.constant(arr(&[4, 5], 6));
        assert!(x.linear_cols(w, 3, None, None).is_err());
        assert!(x.linear_cols(w, 2, None, None).is_ok());
        let bad = g.constant(arr(&[2, 3], 7));
        assert!(x.linear_cols(w, 0, None, Some(bad)).is_err());
    }
}
