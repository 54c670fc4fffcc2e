//! Softmax and log-softmax over one axis, computed stably (the lane maximum is subtracted first,
//! so logits of ±1e4 stay finite).
//!
//! * softmax: `y_i = e^{x_i − m} / Σ_j e^{x_j − m}`; backward `∂L/∂x = y ⊙ (g − Σ_j g_j y_j)`.
//! * log-softmax: `y_i = x_i − m − ln Σ_j e^{x_j − m}`; backward `∂L/∂x = g − softmax(x) Σ_j g_j`.

use std::sync::Arc;

use ndarray::{Axis, Zip};

use crate::error::check_axis;
use crate::ops::unary::exp_nonpos;
use crate::{Array, Result, Var};

impl<'g> Var<'g> {
    fn softmax_impl(&self, axis: usize, log: bool) -> Result<Var<'g>> {
        let x = self.value();
        check_axis(if log { "log_softmax" } else { "softmax" }, axis, x.shape())?;
        let mut y = Array::zeros(x.raw_dim());
        let n = x.len();
        crate::par::zip2(
            Zip::from(x.lanes(Axis(axis))).and(y.lanes_mut(Axis(axis))),
            n,
            |xl, mut yl| {
                let m = xl.iter().fold(f32::NEG_INFINITY, |a, &b| a.max(b));
                let m = if m.is_finite() { m } else { 0.0 };
                // exp first (a vectorised loop), then the sum.
                yl.zip_mut_with(&xl, |y, &x| *y = exp_nonpos(x - m));
                let s = match yl.as_slice() {
                    Some(ys) => sum8(ys),
                    None => yl.sum(),
                };
                if log {
                    let ls = s.ln();
                    for (y, &x) in yl.iter_mut().zip(xl.iter()) {
                        *y = x - m - ls;
                    }
                } else {
                    let inv = 1.0 / s;
                    yl.mapv_inplace(|v| v * inv);
                }
            },
        );
        let y = Arc::new(y);
        let yv = Arc::clone(&y);
        let id = self.id;
        let shape = x.shape().to_vec();
        Ok(self.g.push_op_arc(y, &[id], move |g, s| {
            if !s.wants(id) {
                return;
            }
            let (slot, _) = s.slot(id, &shape);
            crate::par::zip3(
                Zip::from(slot.lanes_mut(Axis(axis)))
                    .and(g.lanes(Axis(axis)))
                    .and(yv.lanes(Axis(axis))),
                g.len(),
                |mut dl, gl, yl| {
                    if log {
                        let sg: f32 = gl.sum();
                        for ((d, &g), &y) in dl.iter_mut().zip(gl.iter()).zip(yl.iter()) {
                            *d += g - exp_nonpos(y) * sg;
                        }
                    } else {
                        let dot: f32 = gl.iter().zip(yl.iter()).map(|(a, b)| a * b).sum();
                        for ((d, &g), &y) in dl.iter_mut().zip(gl.iter()).zip(yl.iter()) {
                            *d += y * (g - dot);
                        }
                    }
                },
            );
        }))
    }

    /// Softmax over `axis`.
    ///
    /// # Shapes
    /// Any (axis `< ndim`); same shape out, each lane along `axis` sums to 1.
    pub fn softmax(&self, axis: usize) -> Result<Var<'g>> {
        self.softmax_impl(axis, false)
    }

    /// Log-softmax over `axis`.
    ///
    /// # Shapes
    /// As [`Var::softmax`].
    pub fn log_softmax(&self, axis: usize) -> Result<Var<'g>> {
        self.softmax_impl(axis, true)
    }
}

/// `Σ v` with 8 partial sums, so that the loop vectorises.
fn sum8(v: &[f32]) -> f32 {
    let mut acc = [0.0f32; 8];
    let c = v.chunks_exact(8);
    let tail: f32 = c.remainder().iter().sum();
    for x in c {
        for l in 0..8 {
            acc[l] += x[l];
        }
    }
    acc.iter().sum::<f32>() + tail
}
