//! L2 normalisation over one axis (PyTorch `F.normalize(p=2)`):
//! `y = x / max(‖x‖, ε)` per lane along `axis`.
//!
//! Backward: where `‖x‖ > ε`, `∂L/∂x = (g − y (y·g)) / ‖x‖`; where the norm is clamped,
//! `∂L/∂x = g / ε`.

use ndarray::{Axis, Zip};

use crate::error::check_axis;
use crate::{Array, Result, Var};

impl<'g> Var<'g> {
    /// Unit-L2 lanes along `axis` (norm clamped below by `eps`).
    ///
    /// # Shapes
    /// Any with `axis < ndim`; same shape out.
    pub fn l2_normalize(&self, axis: usize, eps: f32) -> Result<Var<'g>> {
        let x = self.value();
        let shape = x.shape().to_vec();
        check_axis("l2_normalize", axis, &shape)?;
        let mut y = Array::zeros(x.raw_dim());
        let mut red = shape.clone();
        red.remove(axis);
        let mut norms = Array::zeros(red);
        crate::par::zip3(
            Zip::from(x.lanes(Axis(axis)))
                .and(y.lanes_mut(Axis(axis)))
                .and(&mut norms),
            x.len(),
            |xl, mut yl, nr| {
                let n = xl.iter().map(|v| v * v).sum::<f32>().sqrt();
                let d = n.max(eps);
                for (y, &x) in yl.iter_mut().zip(xl.iter()) {
                    *y = x / d;
                }
                *nr = n;
            },
        );
        let y = std::sync::Arc::new(y);
        let yv = std::sync::Arc::clone(&y);
        let id = self.id;
        Ok(self.g.push_op_arc(y, &[id], move |g, s| {
            if !s.wants(id) {
                return;
            }
            let (slot, _) = s.slot(id, &shape);
            crate::par::zip4(
                Zip::from(slot.lanes_mut(Axis(axis)))
                    .and(g.lanes(Axis(axis)))
                    .and(yv.lanes(Axis(axis)))
                    .and(&norms),
                g.len(),
                |mut dl, gl, yl, &n| {
                    if n > eps {
                        let dot: f32 = gl.iter().zip(yl.iter()).map(|(a, b)| a * b).sum();
                        for ((d, &g), &y) in dl.iter_mut().zip(gl.iter()).zip(yl.iter()) {
                            *d += (g - y * dot) / n;
                        }
                    } else {
                        for (d, &g) in dl.iter_mut().zip(gl.iter()) {
                            *d += g / eps;
                        }
                    }
                },
            );
        }))
    }
}
