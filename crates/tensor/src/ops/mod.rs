//! Differentiable ops on [`Var`]; one family per file.
//!
//! This module holds the basic `Var` accessors (`value`, `shape`, `item`, `detach`) and helpers
//! shared by the op files.

use std::sync::Arc;

use crate::{Array, Result, TensorError, Var};

pub mod binary;
pub mod conv2d;
pub mod dropout;
pub mod l2_normalize;
pub mod layer_norm;
pub mod matmul;
pub mod pool;
pub mod reduce;
pub mod shape;
pub mod softmax;
pub mod unary;
pub mod upsample;

impl<'g> Var<'g> {
    /// The value (shared; cloning the `Arc` is free).
    pub fn value(&self) -> Arc<Array> {
        self.g.value_of(self.id)
    }

    /// The shape.
    pub fn shape(&self) -> Vec<usize> {
        self.value().shape().to_vec()
    }

    /// Number of dimensions.
    pub fn ndim(&self) -> usize {
        self.value().ndim()
    }

    /// The only element; `Err(NotScalar)` unless exactly one element.
    pub fn item(&self) -> Result<f32> {
        let v = self.value();
        if v.len() != 1 {
            return Err(TensorError::NotScalar {
                op: "item",
                shape: v.shape().to_vec(),
            });
        }
        v.iter().next().copied().ok_or(TensorError::NotScalar {
            op: "item",
            shape: v.shape().to_vec(),
        })
    }

    /// Whether gradients flow into this node.
    pub fn requires_grad(&self) -> bool {
        self.g.requires_grad(self.id)
    }

    /// The graph this variable belongs to.
    pub fn graph(&self) -> &'g crate::Graph {
        self.g
    }

    /// The same value as a constant: gradients stop here.
    pub fn detach(&self) -> Var<'g> {
        self.g.constant_arc(self.value())
    }

    pub(crate) fn same_graph(&self, op: &'static str, o: &Var<'_>) -> Result<()> {
        if std::ptr::eq(self.g, o.g) {
            Ok(())
        } else {
            Err(TensorError::ForeignVar { op })
        }
    }
}

/// Sums `g` (of a broadcast shape) down to `shape` (numpy broadcasting in reverse).
pub(crate) fn reduce_to(g: Array, shape: &[usize]) -> Array {
    if g.shape() == shape {
        return g;
    }
    let nd = g.ndim();
    let lead = nd - shape.len();
    let mut t = g;
    for ax in (0..nd).rev() {
        let target = if ax < lead { 1 } else { shape[ax - lead] };
        if target == 1 && t.shape()[ax] != 1 {
            t = t.sum_axis(ndarray::Axis(ax)).insert_axis(ndarray::Axis(ax));
        }
    }
    // Invariant: after the sums the element count equals that of `shape`, so the reshape (which
    // only drops leading unit axes) cannot fail.
    t.into_shape_with_order(shape.to_vec())
        .expect("reduce_to: element counts agree by construction")
}

/// Numpy broadcast of two shapes.
pub(crate) fn broadcast_shape(op: &'static str, a: &[usize], b: &[usize]) -> Result<Vec<usize>> {
    let nd = a.len().max(b.len());
    let mut out = vec![0; nd];
    for i in 0..nd {
        let da = if i + a.len() >= nd {
            a[i + a.len() - nd]
        } else {
            1
        };
        let db = if i + b.len() >= nd {
            b[i + b.len() - nd]
        } else {
            1
        };
        out[i] = if da == db || db == 1 {
            da
        } else if da == 1 {
            db
        } else {
            return Err(crate::error::shape_err(
                op,
                a,
                b,
                format!(
                    "dimension {i} (from the right-aligned view): {da} vs {db} do not broadcast"
                ),
            ));
        };
    }
    Ok(out)
}
