//! Elementwise binary ops with numpy broadcasting.
//!
//! `z = a ∘ b` over the broadcast shape. Gradients (then summed over broadcast axes back to each
//! operand's shape):
//! * add: `∂z/∂a = 1`, `∂z/∂b = 1`
//! * sub: `∂z/∂a = 1`, `∂z/∂b = −1`
//! * mul: `∂z/∂a = b`, `∂z/∂b = a`
//! * div: `∂z/∂a = 1/b`, `∂z/∂b = −a/b²`

use ndarray::{IxDyn, Zip};

use super::{broadcast_shape, reduce_to};
use crate::{Array, Result, Var};

#[derive(Clone, Copy)]
enum Bin {
    Add,
    Sub,
    Mul,
    Div,
}

impl Bin {
    fn name(self) -> &'static str {
        match self {
            Bin::Add => "add",
            Bin::Sub => "sub",
            Bin::Mul => "mul",
            Bin::Div => "div",
        }
    }
    #[inline]
    fn f(self, a: f32, b: f32) -> f32 {
        match self {
            Bin::Add => a + b,
            Bin::Sub => a - b,
            Bin::Mul => a * b,
            Bin::Div => a / b,
        }
    }
    /// `g · ∂z/∂a`
    #[inline]
    fn da(self, g: f32, _a: f32, b: f32) -> f32 {
        match self {
            Bin::Add | Bin::Sub => g,
            Bin::Mul => g * b,
            Bin::Div => g / b,
        }
    }
    /// `g · ∂z/∂b`
    #[inline]
    fn db(self, g: f32, a: f32, b: f32) -> f32 {
        match self {
            Bin::Add => g,
            Bin::Sub => -g,
            Bin::Mul => g * a,
            Bin::Div => -g * a / (b * b),
        }
    }
}

impl<'g> Var<'g> {
    fn binary(&self, o: Var<'g>, op: Bin) -> Result<Var<'g>> {
        self.same_graph(op.name(), &o)?;
        let a = self.value();
        let b = o.value();
        let out_shape = broadcast_shape(op.name(), a.shape(), b.shape())?;
        let ab = a.broadcast(IxDyn(&out_shape)).ok_or_else(|| {
            crate::error::shape_err(op.name(), a.shape(), b.shape(), "broadcast failed")
        })?;
        let bb = b.broadcast(IxDyn(&out_shape)).ok_or_else(|| {
            crate::error::shape_err(op.name(), a.shape(), b.shape(), "broadcast failed")
        })?;
        let mut out = Array::zeros(IxDyn(&out_shape));
        let n = out.len();
        crate::par::zip3(Zip::from(&mut out).and(&ab).and(&bb), n, |o, &x, &y| {
            *o = op.f(x, y)
        });
        let (ia, ib) = (self.id, o.id);
        Ok(self.g.push_op(out, &[ia, ib], move |g, s| {
            let shape = g.shape().to_vec();
            // Invariant: both operands broadcast to the output shape (checked in forward).
            let (Some(ab), Some(bb)) = (a.broadcast(IxDyn(&shape)), b.broadcast(IxDyn(&shape)))
            else {
                return;
            };
            for (id, own, is_a) in [(ia, a.shape(), true), (ib, b.shape(), false)] {
                if !s.wants(id) {
                    continue;
                }
                let d = move |g: f32, x: f32, y: f32| {
                    if is_a {
                        op.da(g, x, y)
                    } else {
                        op.db(g, x, y)
                    }
                };
                if own == shape.as_slice() {
                    let (slot, _) = s.slot(id, &shape);
                    crate::par::zip4(
                        Zip::from(slot).and(g).and(&ab).and(&bb),
                        g.len(),
                        |s, &g, &x, &y| *s += d(g, x, y),
                    );
                } else {
                    let mut t = Array::zeros(IxDyn(&shape));
                    crate::par::zip4(
                        Zip::from(&mut t).and(g).and(&ab).and(&bb),
                        g.len(),
                        |s, &g, &x, &y| *s = d(g, x, y),
                    );
                    s.acc(id, reduce_to(t, own));
                }
            }
        }))
    }

    /// `self + o` with broadcasting.
    ///
    /// # Shapes
    /// numpy broadcasting of the two shapes; `Err(Shape)` if they do not broadcast.
    pub fn add(&self, o: Var<'g>) -> Result<Var<'g>> {
        self.binary(o, Bin::Add)
    }

    /// `self − o` with broadcasting.
    ///
    /// # Shapes
    /// As [`Var::add`].
    pub fn sub(&self, o: Var<'g>) -> Result<Var<'g>> {
        self.binary(o, Bin::Sub)
    }

    /// `self ⊙ o` with broadcasting.
    ///
    /// # Shapes
    /// As [`Var::add`].
    pub fn mul(&self, o: Var<'g>) -> Result<Var<'g>> {
        self.binary(o, Bin::Mul)
    }

    /// `self / o` with broadcasting.
    ///
    /// # Shapes
    /// As [`Var::add`].
    pub fn div(&self, o: Var<'g>) -> Result<Var<'g>> {
        self.binary(o, Bin::Div)
    }

    /// `self + s` (`∂/∂x = 1`).
    ///
    /// # Shapes
    /// Any shape; output has the same shape.
    pub fn add_scalar(&self, c: f32) -> Var<'g> {
        self.map_unary(move |x| x + c, |_, _| 1.0)
    }

    /// `self · s` (`∂/∂x = s`).
    ///
    /// # Shapes
    /// Any shape; output has the same shape.
    pub fn mul_scalar(&self, c: f32) -> Var<'g> {
        self.map_unary(move |x| x * c, move |_, _| c)
    }
}
