//! Bilinear upsampling of `[B, C, H, W]` (PyTorch `F.interpolate(mode="bilinear")`).
//!
//! Along each axis, output index `o` samples source coordinate
//! * `align_corners = true`: `src = o · (in − 1)/(out − 1)` (0 when `out = 1`);
//! * `align_corners = false`: `src = max(0, (o + ½) · in/out − ½)`.
//!
//! With `i₀ = ⌊src⌋`, `i₁ = min(i₀ + 1, in − 1)`, `λ = src − i₀`, the output is the separable blend
//! `y = (1−λ_y)((1−λ_x) x[i₀,j₀] + λ_x x[i₀,j₁]) + λ_y((1−λ_x) x[i₁,j₀] + λ_x x[i₁,j₁])`.
//! The map is linear in `x`; backward scatters `g` with the same four weights.

use ndarray::{Ix4, Zip};

use crate::error::shape_err;
use crate::{Result, TensorError, Var};

/// `(i0, i1, λ)` per output index.
fn taps(inp: usize, out: usize, align_corners: bool) -> Vec<(usize, usize, f32)> {
    (0..out)
        .map(|o| {
            let src = if align_corners {
                if out > 1 {
                    o as f32 * (inp as f32 - 1.0) / (out as f32 - 1.0)
                } else {
                    0.0
                }
            } else {
                ((o as f32 + 0.5) * inp as f32 / out as f32 - 0.5).max(0.0)
            };
            let i0 = (src.floor() as usize).min(inp - 1);
            let i1 = (i0 + 1).min(inp - 1);
            (i0, i1, src - i0 as f32)
        })
        .collect()
}

impl<'g> Var<'g> {
    /// Bilinear resize to `out_h × out_w`.
    ///
    /// # Shapes
    /// `[B, C, H, W]` → `[B, C, out_h, out_w]` (H, W, out_h, out_w > 0).
    pub fn upsample_bilinear(
        &self,
        out_h: usize,
        out_w: usize,
        align_corners: bool,
    ) -> Result<Var<'g>> {
        let x = self.value();
        let sx = x.shape().to_vec();
        if sx.len() != 4 {
            return Err(shape_err(
                "upsample_bilinear",
                &sx,
                &[out_h, out_w],
                "need [B,C,H,W]",
            ));
        }
        if sx[2] == 0 || sx[3] == 0 || out_h == 0 || out_w == 0 {
            return Err(TensorError::Invalid {
                op: "upsample_bilinear",
                detail: format!("empty spatial size: input {sx:?}, output {out_h}x{out_w}"),
            });
        }
        let ty = taps(sx[2], out_h, align_corners);
        let tx = taps(sx[3], out_w, align_corners);
        let x4 = x
            .view()
            .into_dimensionality::<Ix4>()
            .map_err(|e| shape_err("upsample_bilinear", &sx, &[out_h, out_w], e.to_string()))?;
        let mut y = ndarray::Array4::<f32>::zeros((sx[0], sx[1], out_h, out_w));
        {
            let xp = x4.into_shape_with_order((sx[0] * sx[1], sx[2], sx[3]));
            let yp = y
                .view_mut()
                .into_shape_with_order((sx[0] * sx[1], out_h, out_w));
            let ylen = out_h * out_w * sx[0] * sx[1];
            if let (Ok(xp), Ok(mut yp)) = (xp, yp) {
                crate::par::zip2(
                    Zip::from(yp.outer_iter_mut()).and(xp.outer_iter()),
                    ylen,
                    |mut yo, xi| {
                        for (i, &(y0, y1, ly)) in ty.iter().enumerate() {
                            for (j, &(x0, x1, lx)) in tx.iter().enumerate() {
                                let top = (1.0 - lx) * xi[[y0, x0]] + lx * xi[[y0, x1]];
                                let bot = (1.0 - lx) * xi[[y1, x0]] + lx * xi[[y1, x1]];
                                yo[[i, j]] = (1.0 - ly) * top + ly * bot;
                            }
                        }
                    },
                );
            }
        }
        let id = self.id;
        Ok(self.g.push_op(y.into_dyn(), &[id], move |g, s| {
            if !s.wants(id) {
                return;
            }
            let (slot, _) = s.slot(id, &sx);
            let planes = sx[0] * sx[1];
            let (Ok(mut dp), Ok(gp)) = (
                slot.view_mut()
                    .into_shape_with_order((planes, sx[2], sx[3])),
                g.view().into_shape_with_order((planes, out_h, out_w)),
            ) else {
                return;
            };
            crate::par::zip2(
                Zip::from(dp.outer_iter_mut()).and(gp.outer_iter()),
                g.len(),
                |mut d, go| {
                    for (i, &(y0, y1, ly)) in ty.iter().enumerate() {
                        for (j, &(x0, x1, lx)) in tx.iter().enumerate() {
                            let v = go[[i, j]];
                            d[[y0, x0]] += (1.0 - ly) * (1.0 - lx) * v;
                            d[[y0, x1]] += (1.0 - ly) * lx * v;
                            d[[y1, x0]] += ly * (1.0 - lx) * v;
                            d[[y1, x1]] += ly * lx * v;
                        }
                    }
                },
            );
        }))
    }
}
