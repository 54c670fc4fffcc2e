//! Reductions over axes.
//!
//! * `sum`: `y = Σ_{axes} x`, `∂y/∂x = 1` (the gradient is broadcast back over the reduced axes).
//! * `mean`: `y = (1/n) Σ_{axes} x` with `n` the number of reduced elements, `∂y/∂x = 1/n`.
//! * `max`: `y = max_axis x`; the gradient goes to the first maximal element of each lane only.

use ndarray::{Axis, IxDyn, Zip};

use crate::error::check_axis;
use crate::{Array, Result, TensorError, Var};

fn keep_shape(shape: &[usize], axes: &[usize]) -> Vec<usize> {
    shape
        .iter()
        .enumerate()
        .map(|(i, &d)| if axes.contains(&i) { 1 } else { d })
        .collect()
}

fn validate_axes(op: &'static str, axes: &[usize], shape: &[usize]) -> Result<Vec<usize>> {
    let mut sorted = axes.to_vec();
    sorted.sort_unstable();
    for w in sorted.windows(2) {
        if w[0] == w[1] {
            return Err(TensorError::Invalid {
                op,
                detail: format!("axis {} repeated in {axes:?}", w[0]),
            });
        }
    }
    for &a in &sorted {
        check_axis(op, a, shape)?;
    }
    Ok(sorted)
}

impl<'g> Var<'g> {
    fn reduce_sum(
        &self,
        op: &'static str,
        axes: &[usize],
        keepdim: bool,
        scale_by_n: bool,
    ) -> Result<Var<'g>> {
        let x = self.value();
        let in_shape = x.shape().to_vec();
        let axes = validate_axes(op, axes, &in_shape)?;
        let n: usize = axes.iter().map(|&a| in_shape[a]).product();
        let scale = if scale_by_n {
            1.0 / n.max(1) as f32
        } else {
            1.0
        };
        // The first reduction reads the input in place (no copy of it).
        let mut rev = axes.iter().rev();
        let mut r: Array = match rev.next() {
            Some(&a) => x.sum_axis(Axis(a)),
            None => (*x).clone(),
        };
        for &a in rev {
            r = r.sum_axis(Axis(a));
        }
        if scale != 1.0 {
            r.mapv_inplace(|v| v * scale);
        }
        let kshape = keep_shape(&in_shape, &axes);
        let out_shape: Vec<usize> = if keepdim {
            kshape.clone()
        } else {
            r.shape().to_vec()
        };
        let r = r
            .into_shape_with_order(out_shape)
            .map_err(|e| crate::error::shape_err(op, &in_shape, &axes, e.to_string()))?;
        let id = self.id;
        Ok(self.g.push_op(r, &[id], move |g, s| {
            if !s.wants(id) {
                return;
            }
            let Ok(gk) = g.view().into_shape_with_order(IxDyn(&kshape)) else {
                return;
            };
            let Some(gb) = gk.broadcast(IxDyn(&in_shape)) else {
                return;
            };
            if scale == 1.0 {
                s.acc_view(id, gb);
            } else {
                let (slot, _) = s.slot(id, &in_shape);
                Zip::from(slot).and(&gb).for_each(|s, &g| *s += g * scale);
            }
        }))
    }

    /// Sum over `axes` (distinct, each `< ndim`).
    ///
    /// # Shapes
    /// `[d0, …]` → the reduced axes removed (or kept as 1 with `keepdim`).
    pub fn sum_axes(&self, axes: &[usize], keepdim: bool) -> Result<Var<'g>> {
        self.reduce_sum("sum_axes", axes, keepdim, false)
    }

    /// Mean over `axes`.
    ///
    /// # Shapes
    /// As [`Var::sum_axes`].
    pub fn mean_axes(&self, axes: &[usize], keepdim: bool) -> Result<Var<'g>> {
        self.reduce_sum("mean_axes", axes, keepdim, true)
    }

    fn reduce_all(&self, scale_by_n: bool) -> Var<'g> {
        let x = self.value();
        let shape = x.shape().to_vec();
        let scale = if scale_by_n {
            1.0 / x.len().max(1) as f32
        } else {
            1.0
        };
        let total = x.iter().map(|&v| v as f64).sum::<f64>() as f32 * scale;
        let id = self.id;
        self.g
            .push_op(Array::from_elem(IxDyn(&[]), total), &[id], move |g, s| {
                if !s.wants(id) {
                    return;
                }
                // g has shape []; every input element receives g · scale.
                let gv = g.iter().next().copied().unwrap_or(0.0) * scale;
                let (slot, _) = s.slot(id, &shape);
                slot.mapv_inplace(|v| v + gv);
            })
    }

    /// Sum of all elements (accumulated in f64).
    ///
    /// # Shapes
    /// Any → `[]`.
    pub fn sum_all(&self) -> Var<'g> {
        self.reduce_all(false)
    }

    /// Mean of all elements (accumulated in f64).
    ///
    /// # Shapes
    /// Any → `[]`.
    pub fn mean_all(&self) -> Var<'g> {
        self.reduce_all(true)
    }

    /// Maximum over one axis; the gradient flows to the first maximal element of each lane.
    ///
    /// # Shapes
    /// `[…, d_axis, …]` → axis removed (or kept as 1 with `keepdim`); `d_axis` must be > 0.
    pub fn max_axis(&self, axis: usize, keepdim: bool) -> Result<Var<'g>> {
        let x = self.value();
        let in_shape = x.shape().to_vec();
        check_axis("max_axis", axis, &in_shape)?;
        if in_shape[axis] == 0 {
            return Err(TensorError::Invalid {
                op: "max_axis",
                detail: format!("axis {axis} of shape {in_shape:?} is empty"),
            });
        }
        let mut red_shape = in_shape.clone();
        red_shape.remove(axis);
        let mut vals = Array::zeros(IxDyn(&red_shape));
        let mut arg = ndarray::ArrayD::<usize>::zeros(IxDyn(&red_shape));
        Zip::from(x.lanes(Axis(axis)))
            .and(&mut vals)
            .and(&mut arg)
            .for_each(|lane, v, a| {
                let mut best = 0usize;
                let mut bv = f32::NEG_INFINITY;
                for (i, &e) in lane.iter().enumerate() {
                    if e > bv || e.is_nan() {
                        best = i;
                        bv = e;
                        if e.is_nan() {
                            break;
                        }
                    }
                }
                if bv == f32::NEG_INFINITY {
                    best = 0;
                    bv = lane[0];
                }
                *v = bv;
                *a = best;
            });
        let out = if keepdim {
            vals.insert_axis(Axis(axis))
        } else {
            vals
        };
        let id = self.id;
        Ok(self.g.push_op(out, &[id], move |g, s| {
            if !s.wants(id) {
                return;
            }
            let (slot, _) = s.slot(id, &in_shape);
            let gr = if keepdim {
                g.index_axis(Axis(axis), 0)
            } else {
                g.view()
            };
            Zip::from(slot.lanes_mut(Axis(axis)))
                .and(&arg)
                .and(&gr)
                .for_each(|mut lane, &a, &g| lane[a] += g);
        }))
    }
}
