//! Average pooling of `[B, C, H, W]` (PyTorch `AvgPool2d(kernel, stride)`, no padding) and global
//! average pooling.
//!
//! `y[i, j] = (1/k²) Σ_{u,v < k} x[i·s + u, j·s + v]`, `H' = ⌊(H − k)/s⌋ + 1`; backward spreads
//! `g/k²` over each window (overlapping windows accumulate).

use ndarray::{Ix4, Zip};

use crate::error::shape_err;
use crate::{Result, TensorError, Var};

impl<'g> Var<'g> {
    /// Windowed average pooling.
    ///
    /// # Shapes
    /// `[B, C, H, W]` → `[B, C, (H−k)/s + 1, (W−k)/s + 1]`; needs `0 < k ≤ H, W` and `s > 0`.
    pub fn avg_pool2d(&self, kernel: usize, stride: usize) -> Result<Var<'g>> {
        let x = self.value();
        let sx = x.shape().to_vec();
        if sx.len() != 4 {
            return Err(shape_err(
                "avg_pool2d",
                &sx,
                &[kernel, stride],
                "need [B,C,H,W]",
            ));
        }
        if kernel == 0 || stride == 0 || kernel > sx[2] || kernel > sx[3] {
            return Err(TensorError::Invalid {
                op: "avg_pool2d",
                detail: format!("kernel {kernel} / stride {stride} invalid for input {sx:?}"),
            });
        }
        let ho = (sx[2] - kernel) / stride + 1;
        let wo = (sx[3] - kernel) / stride + 1;
        let planes = sx[0] * sx[1];
        let inv = 1.0 / (kernel * kernel) as f32;
        let mut y = ndarray::Array4::<f32>::zeros((sx[0], sx[1], ho, wo));
        let err =
            |e: ndarray::ShapeError| shape_err("avg_pool2d", &sx, &[kernel, stride], e.to_string());
        {
            let xp = x
                .view()
                .into_dimensionality::<Ix4>()
                .map_err(err)?
                .into_shape_with_order((planes, sx[2], sx[3]))
                .map_err(err)?;
            let mut yp = y
                .view_mut()
                .into_shape_with_order((planes, ho, wo))
                .map_err(err)?;
            crate::par::zip2(
                Zip::from(yp.outer_iter_mut()).and(xp.outer_iter()),
                x.len(),
                |mut yo, xi| {
                    for i in 0..ho {
                        for j in 0..wo {
                            let mut acc = 0.0;
                            for u in 0..kernel {
                                for v in 0..kernel {
                                    acc += xi[[i * stride + u, j * stride + v]];
                                }
                            }
                            yo[[i, j]] = acc * inv;
                        }
                    }
                },
            );
        }
        let id = self.id;
        Ok(self.g.push_op(y.into_dyn(), &[id], move |g, s| {
            if !s.wants(id) {
                return;
            }
            let (slot, _) = s.slot(id, &sx);
            let (Ok(mut dp), Ok(gp)) = (
                slot.view_mut()
                    .into_shape_with_order((planes, sx[2], sx[3])),
                g.view().into_shape_with_order((planes, ho, wo)),
            ) else {
                return;
            };
            crate::par::zip2(
                Zip::from(dp.outer_iter_mut()).and(gp.outer_iter()),
                slot_len(&sx),
                |mut d, go| {
                    for i in 0..ho {
                        for j in 0..wo {
                            let v = go[[i, j]] * inv;
                            for u in 0..kernel {
                                for w in 0..kernel {
                                    d[[i * stride + u, j * stride + w]] += v;
                                }
                            }
                        }
                    }
                },
            );
        }))
    }

    /// Global average pooling: mean over H and W.
    ///
    /// # Shapes
    /// `[B, C, H, W]` → `[B, C, 1, 1]`.
    pub fn global_avg_pool2d(&self) -> Result<Var<'g>> {
        let sx = self.shape();
        if sx.len() != 4 {
            return Err(shape_err("global_avg_pool2d", &sx, &[], "need [B,C,H,W]"));
        }
        self.mean_axes(&[2, 3], true)
    }
}

fn slot_len(shape: &[usize]) -> usize {
    shape.iter().product()
}
