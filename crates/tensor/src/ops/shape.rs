//! Shape ops: reshape, permute/transpose, slice, concat, broadcast, index-select.
//!
//! All are linear maps `y = P x` that only move elements, so `∂L/∂x = Pᵀ ∂L/∂y`:
//! reshape/permute apply the inverse reshape/permutation, slice writes the gradient into the sliced
//! window, concat splits it, broadcast sums it over the broadcast axes, and index-select
//! (gather) scatter-adds it back to the selected indices (repeated indices accumulate).

use ndarray::{Axis, IxDyn, Slice};

use crate::error::{check_axis, shape_err};
use crate::{Result, TensorError, Var};

impl<'g> Var<'g> {
    /// Same elements in row-major order, new shape.
    ///
    /// # Shapes
    /// `[..]` → `shape`; the element counts must agree.
    pub fn reshape(&self, shape: &[usize]) -> Result<Var<'g>> {
        let x = self.value();
        let in_shape = x.shape().to_vec();
        if shape.iter().product::<usize>() != x.len() {
            return Err(shape_err(
                "reshape",
                &in_shape,
                shape,
                "element counts differ",
            ));
        }
        let y = (*x)
            .clone()
            .into_shape_with_order(IxDyn(shape))
            .map_err(|e| shape_err("reshape", &in_shape, shape, e.to_string()))?;
        let id = self.id;
        Ok(self.g.push_op(y, &[id], move |g, s| {
            if let Ok(v) = g.view().into_shape_with_order(IxDyn(&in_shape)) {
                s.acc_view(id, v);
            }
        }))
    }

    /// Inserts a unit axis at `axis` (`axis ≤ ndim`).
    ///
    /// # Shapes
    /// `[d_0, …]` → `[…, 1 (at axis), …]`.
    pub fn unsqueeze(&self, axis: usize) -> Result<Var<'g>> {
        let mut shape = self.shape();
        if axis > shape.len() {
            return Err(TensorError::Axis {
                op: "unsqueeze",
                axis,
                shape,
            });
        }
        shape.insert(axis, 1);
        self.reshape(&shape)
    }

    /// Removes the unit axis `axis`.
    ///
    /// # Shapes
    /// `[…, 1 (at axis), …]` → `[…]`.
    pub fn squeeze(&self, axis: usize) -> Result<Var<'g>> {
        let mut shape = self.shape();
        check_axis("squeeze", axis, &shape)?;
        if shape[axis] != 1 {
            return Err(shape_err(
                "squeeze",
                &shape,
                &[axis],
                format!("axis {axis} has size {}", shape[axis]),
            ));
        }
        shape.remove(axis);
        self.reshape(&shape)
    }

    /// Reorders axes: output axis `i` is input axis `perm[i]`.
    ///
    /// # Shapes
    /// `[d_0, …]` → `[d_perm[0], …]`.
    pub fn permute(&self, perm: &[usize]) -> Result<Var<'g>> {
        let x = self.value();
        let nd = x.ndim();
        let mut seen = vec![false; nd];
        if perm.len() != nd
            || perm
                .iter()
                .any(|&p| p >= nd || std::mem::replace(&mut seen[p], true))
        {
            return Err(shape_err(
                "permute",
                x.shape(),
                perm,
                "not a permutation of the axes",
            ));
        }
        let y = x
            .view()
            .permuted_axes(IxDyn(perm))
            .as_standard_layout()
            .into_owned();
        let mut inv = vec![0; nd];
        for (i, &p) in perm.iter().enumerate() {
            inv[p] = i;
        }
        let id = self.id;
        Ok(self.g.push_op(y, &[id], move |g, s| {
            s.acc_view(id, g.view().permuted_axes(IxDyn(&inv)));
        }))
    }

    /// Swaps axes `a` and `b`.
    ///
    /// # Shapes
    /// `[…, d_a, …, d_b, …]` → `[…, d_b, …, d_a, …]`.
    pub fn transpose(&self, a: usize, b: usize) -> Result<Var<'g>> {
        let shape = self.shape();
        check_axis("transpose", a, &shape)?;
        check_axis("transpose", b, &shape)?;
        let mut perm: Vec<usize> = (0..shape.len()).collect();
        perm.swap(a, b);
        self.permute(&perm)
    }

    /// `x[.., start..end, ..]` along `axis`.
    ///
    /// # Shapes
    /// `[…, d, …]` → `[…, end − start, …]`; needs `start ≤ end ≤ d`.
    pub fn slice(&self, axis: usize, start: usize, end: usize) -> Result<Var<'g>> {
        let x = self.value();
        let in_shape = x.shape().to_vec();
        check_axis("slice", axis, &in_shape)?;
        if start > end || end > in_shape[axis] {
            return Err(shape_err(
                "slice",
                &in_shape,
                &[start, end],
                format!("need start <= end <= {} on axis {axis}", in_shape[axis]),
            ));
        }
        let sl = Slice::from(start..end);
        let y = x.slice_axis(Axis(axis), sl).to_owned();
        let id = self.id;
        Ok(self.g.push_op(y, &[id], move |g, s| {
            if !s.wants(id) {
                return;
            }
            let (slot, _) = s.slot(id, &in_shape);
            let mut w = slot.slice_axis_mut(Axis(axis), sl);
            w += g;
        }))
    }

    /// Broadcasts to `shape` (numpy rules: `self`'s shape right-aligned, dims equal or 1).
    ///
    /// # Shapes
    /// `[..]` → `shape`.
    pub fn broadcast_to(&self, shape: &[usize]) -> Result<Var<'g>> {
        let x = self.value();
        let in_shape = x.shape().to_vec();
        let b = super::broadcast_shape("broadcast_to", &in_shape, shape)?;
        if b != shape {
            return Err(shape_err(
                "broadcast_to",
                &in_shape,
                shape,
                "target is not the broadcast shape",
            ));
        }
        let y = x
            .broadcast(IxDyn(shape))
            .ok_or_else(|| shape_err("broadcast_to", &in_shape, shape, "broadcast failed"))?
            .to_owned();
        let id = self.id;
        Ok(self.g.push_op(y, &[id], move |g, s| {
            if s.wants(id) {
                s.acc(id, super::reduce_to(g.clone(), &in_shape));
            }
        }))
    }

    /// Gathers entries `idx` along `axis` (indices may repeat).
    ///
    /// # Shapes
    /// `[…, d, …]` → `[…, idx.len(), …]`; every index `< d`.
    pub fn index_select(&self, axis: usize, idx: &[usize]) -> Result<Var<'g>> {
        let x = self.value();
        let in_shape = x.shape().to_vec();
        check_axis("index_select", axis, &in_shape)?;
        if let Some(&bad) = idx.iter().find(|&&i| i >= in_shape[axis]) {
            return Err(TensorError::Invalid {
                op: "index_select",
                detail: format!("index {bad} out of range for axis {axis} of shape {in_shape:?}"),
            });
        }
        let y = x.select(Axis(axis), idx);
        let idx = idx.to_vec();
        let id = self.id;
        Ok(self.g.push_op(y, &[id], move |g, s| {
            if !s.wants(id) {
                return;
            }
            let (slot, _) = s.slot(id, &in_shape);
            for (k, &i) in idx.iter().enumerate() {
                let mut dst = slot.index_axis_mut(Axis(axis), i);
                dst += &g.index_axis(Axis(axis), k);
            }
        }))
    }
}

impl<'g> Var<'g> {
    /// Gathers columns of a matrix as rows, with zero padding: `y[k, :] = x[:, idx[k]]`, and
    /// `y[k, :] = 0` where `idx[k] == d` (one past the last column, e.g. a convolution's zero
    /// padding). The backward pass scatter-adds `∂L/∂y[k, :]` onto column `idx[k]` (padding rows
    /// are dropped). Equal to `concat([x, 0], 1).index_select(1, idx).transpose(0, 1)` without
    /// materialising any of the intermediates.
    ///
    /// # Shapes
    /// `self: [c, d]`, `idx`: L indices in `0..=d` → `[L, c]`.
    pub fn gather_columns_t(&self, idx: &[usize]) -> Result<Var<'g>> {
        let x = self.value();
        let in_shape = x.shape().to_vec();
        if in_shape.len() != 2 {
            return Err(shape_err(
                "gather_columns_t",
                &in_shape,
                &[idx.len()],
                "need [c, d]",
            ));
        }
        let (c, d) = (in_shape[0], in_shape[1]);
        if let Some(&bad) = idx.iter().find(|&&i| i > d) {
            return Err(TensorError::Invalid {
                op: "gather_columns_t",
                detail: format!("index {bad} out of range 0..={d} for shape {in_shape:?}"),
            });
        }
        let x2 = x
            .view()
            .into_dimensionality::<ndarray::Ix2>()
            .map_err(|e| shape_err("gather_columns_t", &in_shape, &[c, d], e.to_string()))?;
        let xs = x2.as_standard_layout();
        let v = gather_columns_t_fwd(xs.as_slice().unwrap_or(&[]), c, d, idx);
        let y = crate::Array::from_shape_vec(IxDyn(&[idx.len(), c]), v).map_err(|e| {
            shape_err(
                "gather_columns_t",
                &in_shape,
                &[idx.len(), c],
                e.to_string(),
            )
        })?;
        let idx = idx.to_vec();
        let id = self.id;
        Ok(self.g.push_op(y, &[id], move |g, s| {
            if !s.wants(id) {
                return;
            }
            let (slot, _) = s.slot(id, &in_shape);
            let (Ok(mut s2), Ok(g2)) = (
                slot.view_mut().into_dimensionality::<ndarray::Ix2>(),
                g.view().into_dimensionality::<ndarray::Ix2>(),
            ) else {
                return;
            };
            for (k, &i) in idx.iter().enumerate() {
                if i < d {
                    let mut dst = s2.column_mut(i);
                    dst += &g2.row(k);
                }
            }
        }))
    }
}

/// `out[k, ch] = x[ch, idx[k]]` (0 for `idx[k] == d`) of a row-major `x [c, d]`, parallel over
/// blocks of output rows. Within a block the channels go 16 at a time, so that each output cache
/// line is written whole while its 16 source rows stay in cache; reading `x`'s columns one after
/// the other instead strides by `d` floats on every element.
fn gather_columns_t_fwd(xs: &[f32], c: usize, d: usize, idx: &[usize]) -> Vec<f32> {
    use rayon::prelude::*;
    const ROWS: usize = 256;
    const CH: usize = 16;
    let mut v = vec![0.0f32; idx.len() * c];
    if c == 0 || xs.len() != c * d {
        return v;
    }
    let block = |(out, ids): (&mut [f32], &[usize])| {
        for cb in (0..c).step_by(CH) {
            let ce = (cb + CH).min(c);
            for (r, &i) in ids.iter().enumerate() {
                if i < d {
                    for (j, o) in out[r * c + cb..r * c + ce].iter_mut().enumerate() {
                        *o = xs[(cb + j) * d + i];
                    }
                }
            }
        }
    };
    if v.len() >= crate::par::PAR_MIN_ELEMS && rayon::current_num_threads() > 1 {
        v.par_chunks_mut(ROWS * c)
            .zip(idx.par_chunks(ROWS))
            .for_each(block);
    } else {
        v.chunks_mut(ROWS * c).zip(idx.chunks(ROWS)).for_each(block);
    }
    v
}

/// Concatenates along `axis`.
///
/// # Shapes
/// Every input has the same rank and the same dims except `axis` → dims summed on `axis`.
pub fn concat<'g>(xs: &[Var<'g>], axis: usize) -> Result<Var<'g>> {
    let first = xs.first().ok_or(TensorError::Invalid {
        op: "concat",
        detail: "no inputs".into(),
    })?;
    let vals: Vec<_> = xs.iter().map(|v| v.value()).collect();
    let s0 = vals[0].shape().to_vec();
    check_axis("concat", axis, &s0)?;
    for (v, x) in vals.iter().zip(xs) {
        first.same_graph("concat", x)?;
        let s = v.shape();
        let ok = s.len() == s0.len()
            && s.iter()
                .zip(&s0)
                .enumerate()
                .all(|(i, (a, b))| i == axis || a == b);
        if !ok {
            return Err(shape_err(
                "concat",
                &s0,
                s,
                format!("dims must agree except on axis {axis}"),
            ));
        }
    }
    let views: Vec<_> = vals.iter().map(|v| v.view()).collect();
    let y = ndarray::concatenate(Axis(axis), &views)
        .map_err(|e| shape_err("concat", &s0, vals[vals.len() - 1].shape(), e.to_string()))?;
    let ids: Vec<usize> = xs.iter().map(|v| v.id).collect();
    let lens: Vec<usize> = vals.iter().map(|v| v.shape()[axis]).collect();
    let g0 = first.g;
    Ok(g0.push_op(y, &ids.clone(), move |g, s| {
        let mut off = 0;
        for (&id, &len) in ids.iter().zip(&lens) {
            if s.wants(id) {
                s.acc_view(id, g.slice_axis(Axis(axis), Slice::from(off..off + len)));
            }
            off += len;
        }
    }))
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod gather_columns_t_tests {
    use crate::{concat, Array, Graph};
    use ndarray::IxDyn;

    /// Against `concat([x, 0]).index_select(1, idx).transpose(0, 1)`: values and the gradient
    /// (with repeated indices and padding entries).
    #[test]
    fn gather_columns_t_matches_composite() {
        check(3, 5, &[4, 0, 5, 2, 4, 5, 1]);
        // Above the parallel threshold, with a channel count that is not a multiple of 16.
        let idx: Vec<usize> = (0..1500).map(|k| (k * 7919) % 301).collect();
        check(37, 300, &idx);
    }

    fn check(c: usize, d: usize, idx: &[usize]) {
        let xv = Array::from_shape_vec(
            IxDyn(&[c, d]),
            (0..c * d).map(|i| (i as f32 * 0.37).sin()).collect(),
        )
        .unwrap_or_else(|_| Array::zeros(IxDyn(&[c, d])));
        let wv = Array::from_shape_vec(
            IxDyn(&[idx.len(), c]),
            (0..idx.len() * c).map(|i| 1.0 + i as f32 * 0.1).collect(),
        )
        .unwrap_or_else(|_| Array::zeros(IxDyn(&[idx.len(), c])));
        let run = |fused: bool| {
            let g = Graph::new();
            let x = g.variable(xv.clone());
            let y = if fused {
                x.gather_columns_t(idx).unwrap()
            } else {
                let z = g.constant(Array::zeros(IxDyn(&[c, 1])));
                concat(&[x, z], 1)
                    .unwrap()
                    .index_select(1, idx)
                    .unwrap()
                    .transpose(0, 1)
                    .unwrap()
            };
            let loss = y.mul(g.constant(wv.clone())).unwrap().sum_all();
            let gr = g.backward(loss).unwrap();
            (
                y.value().as_standard_layout().into_owned(),
                gr.get(x)
                    .cloned()
                    .unwrap_or_else(|| Array::zeros(IxDyn(&[0]))),
            )
        };
        let (y1, g1) = run(true);
        let (y0, g0) = run(false);
        assert_eq!(y1.shape(), &[idx.len(), c]);
        assert!(y1.iter().zip(y0.iter()).all(|(a, b)| (a - b).abs() <= 1e-6));
        for (k, &i) in idx.iter().enumerate() {
            assert_eq!(
                y1.row_is_zero(k),
                i == d || (0..c).all(|ch| xv[[ch, i]] == 0.0)
            );
        }
        assert_eq!(g1.shape(), g0.shape());
        assert!(g1.iter().zip(g0.iter()).all(|(a, b)| (a - b).abs() <= 1e-5));
        let g = Graph::no_grad();
        assert!(g.constant(xv.clone()).gather_columns_t(&[d + 1]).is_err());
    }

    trait RowZero {
        fn row_is_zero(&self, r: usize) -> bool;
    }
    impl RowZero for Array {
        fn row_is_zero(&self, r: usize) -> bool {
            self.index_axis(ndarray::Axis(0), r)
                .iter()
                .all(|&v| v == 0.0)
        }
    }
}
