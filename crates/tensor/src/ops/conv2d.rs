//! 2-D convolution (PyTorch `Conv2d` semantics: cross-correlation, zero padding, groups).
//!
//! `y[b, o, i, j] = bias[o] + Σ_{c ∈ group(o)} Σ_{u,v} w[o, c, u, v] · x[b, c, i·s − p + u·d, j·s − p + v·d]`
//! with output size `H' = ⌊(H + 2p − d(kh − 1) − 1)/s⌋ + 1` (same for W).
//!
//! General case: im2col, `cols[(c·kh + u)·kw + v, i·W' + j]`, then per batch entry and group
//! `Y_g = W_g · cols` (GEMM). Backward: `∂L/∂W_g += G_g · colsᵀ`, `∂cols = W_gᵀ · G_g`, scattered
//! back to `∂L/∂x` by col2im; `∂L/∂bias = Σ_{b,i,j} G`. Depthwise convolutions (groups = C = O)
//! use direct loops, parallel over channels.

use ndarray::{s, Array2, ArrayView3, ArrayViewMut3, Axis, Ix4, IxDyn};
use rayon::prelude::*;

use crate::error::shape_err;
use crate::gemm::gemm;
use crate::{Array, Result, TensorError, Var};

/// Stride, zero padding, dilation and groups of [`Var::conv2d`] (same value for both spatial axes).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Conv2dParams {
    /// Step between output positions.
    pub stride: usize,
    /// Zeros added on every side.
    pub padding: usize,
    /// Spacing between kernel taps.
    pub dilation: usize,
    /// Channel groups (`C` and `O` divisible by it; `groups = C` is depthwise).
    pub groups: usize,
}

impl Default for Conv2dParams {
    fn default() -> Self {
        Self {
            stride: 1,
            padding: 0,
            dilation: 1,
            groups: 1,
        }
    }
}

#[derive(Clone, Copy)]
struct Geo {
    h: usize,
    w: usize,
    kh: usize,
    kw: usize,
    ho: usize,
    wo: usize,
    s: usize,
    p: usize,
    d: usize,
}

impl Geo {
    /// Input coordinate of output `o` and tap `k` along one axis, if inside the image.
    #[inline]
    fn src(&self, o: usize, k: usize, len: usize) -> Option<usize> {
        let v = (o * self.s + k * self.d) as isize - self.p as isize;
        if v >= 0 && (v as usize) < len {
            Some(v as usize)
        } else {
            None
        }
    }
}

/// cols `[cg·kh·kw, ho·wo]` of the channel block `x: [cg, h, w]`.
fn im2col(x: ArrayView3<f32>, g: &Geo) -> Array2<f32> {
    let cg = x.dim().0;
    let mut cols = Array2::zeros((cg * g.kh * g.kw, g.ho * g.wo));
    for c in 0..cg {
        for u in 0..g.kh {
            for v in 0..g.kw {
                let mut row = cols.row_mut((c * g.kh + u) * g.kw + v);
                for i in 0..g.ho {
                    let Some(yi) = g.src(i, u, g.h) else { continue };
                    for j in 0..g.wo {
                        if let Some(xj) = g.src(j, v, g.w) {
                            row[i * g.wo + j] = x[[c, yi, xj]];
                        }
                    }
                }
            }
        }
    }
    cols
}

/// `dx[cg, h, w] += col2im(dcols)`.
fn col2im(dcols: &Array2<f32>, mut dx: ArrayViewMut3<f32>, g: &Geo) {
    let cg = dx.dim().0;
    for c in 0..cg {
        for u in 0..g.kh {
            for v in 0..g.kw {
                let row = dcols.row((c * g.kh + u) * g.kw + v);
                for i in 0..g.ho {
                    let Some(yi) = g.src(i, u, g.h) else { continue };
                    for j in 0..g.wo {
                        if let Some(xj) = g.src(j, v, g.w) {
                            dx[[c, yi, xj]] += row[i * g.wo + j];
                        }
                    }
                }
            }
        }
    }
}

impl<'g> Var<'g> {
    /// 2-D convolution.
    ///
    /// # Shapes
    /// `self: [B, C, H, W]`, `w: [O, C/groups, kh, kw]`, `b: [O]` → `[B, O, H', W']`.
    pub fn conv2d(&self, w: Var<'g>, b: Option<Var<'g>>, p: Conv2dParams) -> Result<Var<'g>> {
        self.same_graph("conv2d", &w)?;
        let x = self.value();
        let wv = w.value();
        let (sx, sw) = (x.shape().to_vec(), wv.shape().to_vec());
        if sx.len() != 4 || sw.len() != 4 {
            return Err(shape_err(
                "conv2d",
                &sx,
                &sw,
                "need x [B,C,H,W] and w [O,C/groups,kh,kw]",
            ));
        }
        if p.stride == 0 || p.dilation == 0 || p.groups == 0 {
            return Err(TensorError::Invalid {
                op: "conv2d",
                detail: format!("stride, dilation and groups must be > 0, got {p:?}"),
            });
        }
        let (bsz, c, h, wd) = (sx[0], sx[1], sx[2], sx[3]);
        let (o, cg, kh, kw) = (sw[0], sw[1], sw[2], sw[3]);
        let gr = p.groups;
        if c % gr != 0 || o % gr != 0 || cg != c / gr {
            return Err(shape_err(
                "conv2d",
                &sx,
                &sw,
                format!(
                    "groups={gr}: need C % groups == 0, O % groups == 0 and w.shape[1] == C/groups"
                ),
            ));
        }
        let span_h = p.dilation * (kh.max(1) - 1) + 1;
        let span_w = p.dilation * (kw.max(1) - 1) + 1;
        if kh == 0 || kw == 0 || h + 2 * p.padding < span_h || wd + 2 * p.padding < span_w {
            return Err(shape_err(
                "conv2d",
                &sx,
                &sw,
                format!("kernel larger than padded input ({p:?})"),
            ));
        }
        let ho = (h + 2 * p.padding - span_h) / p.stride + 1;
        let wo = (wd + 2 * p.padding - span_w) / p.stride + 1;
        let geo = Geo {
            h,
            w: wd,
            kh,
            kw,
            ho,
            wo,
            s: p.stride,
            p: p.padding,
            d: p.dilation,
        };
        let bias = match &b {
            Some(bb) => {
                self.same_graph("conv2d", bb)?;
                let v = bb.value();
                if v.shape() != [o] {
                    return Err(shape_err("conv2d", &sw, v.shape(), "bias must be [O]"));
                }
                Some(v)
            }
            None => None,
        };
        let err = |e: ndarray::ShapeError| shape_err("conv2d", &sx, &sw, e.to_string());
        let x4 = x.view().into_dimensionality::<Ix4>().map_err(err)?;
        let w4 = wv.view().into_dimensionality::<Ix4>().map_err(err)?;
        let og = o / gr;
        let depthwise = cg == 1 && og == 1;
        let mut y = ndarray::Array4::<f32>::zeros((bsz, o, ho, wo));
        if depthwise {
            // y[b, c] = Σ_uv w[c, 0, u, v] x[b, c, ..]
            let mut yc = y.view_mut().permuted_axes([1, 0, 2, 3]);
            let planes: Vec<_> = yc.outer_iter_mut().enumerate().collect();
            planes.into_par_iter().for_each(|(ch, mut yb)| {
                for bi in 0..bsz {
                    for u in 0..kh {
                        for v in 0..kw {
                            let wt = w4[[ch, 0, u, v]];
                            for i in 0..ho {
                                let Some(yi) = geo.src(i, u, h) else { continue };
                                for j in 0..wo {
                                    if let Some(xj) = geo.src(j, v, wd) {
                                        yb[[bi, i, j]] += wt * x4[[bi, ch, yi, xj]];
                                    }
                                }
                            }
                        }
                    }
                }
            });
        } else {
            let wmats: Vec<_> = (0..gr)
                .map(|gi| {
                    w4.slice(s![gi * og..(gi + 1) * og, .., .., ..])
                        .into_shape_with_order((og, cg * kh * kw))
                        .map_err(err)
                })
                .collect::<Result<_>>()?;
            let parts: Vec<_> = y.outer_iter_mut().zip(x4.outer_iter()).collect();
            parts.into_par_iter().for_each(|(mut yb, xb)| {
                for (gi, wg) in wmats.iter().enumerate() {
                    let cols = im2col(xb.slice(s![gi * cg..(gi + 1) * cg, .., ..]), &geo);
                    // Invariant: a contiguous channel block of a standard-layout array.
                    if let Ok(yg) = yb
                        .slice_mut(s![gi * og..(gi + 1) * og, .., ..])
                        .into_shape_with_order((og, ho * wo))
                    {
                        gemm(1.0, wg.view(), cols.view(), 0.0, yg);
                    }
                }
            });
        }
        if let Some(bv) = &bias {
            for mut yb in y.outer_iter_mut() {
                for (mut plane, &bo) in yb.outer_iter_mut().zip(bv.iter()) {
                    plane += bo;
                }
            }
        }
        let (ix, iw) = (self.id, w.id);
        let ib = b.map(|bb| bb.id);
        let mut parents = vec![ix, iw];
        parents.extend(ib);
        Ok(self.g.push_op(y.into_dyn(), &parents, move |g, s| {
            let (Ok(g4), Ok(x4), Ok(w4)) = (
                g.view().into_dimensionality::<Ix4>(),
                x.view().into_dimensionality::<Ix4>(),
                wv.view().into_dimensionality::<Ix4>(),
            ) else {
                return;
            };
            if let Some(ib) = ib {
                if s.wants(ib) {
                    let db = g4.sum_axis(Axis(3)).sum_axis(Axis(2)).sum_axis(Axis(0));
                    s.acc(ib, db.into_dyn());
                }
            }
            let (want_x, want_w) = (s.wants(ix), s.wants(iw));
            if depthwise {
                if want_x {
                    let (slot, _) = s.slot(ix, &sx);
                    let Ok(dx4) = slot.view_mut().into_dimensionality::<Ix4>() else {
                        return;
                    };
                    let mut dxc = dx4.permuted_axes([1, 0, 2, 3]);
                    let planes: Vec<_> = dxc.outer_iter_mut().enumerate().collect();
                    planes.into_par_iter().for_each(|(ch, mut dxb)| {
                        for bi in 0..bsz {
                            for u in 0..kh {
                                for v in 0..kw {
                                    let wt = w4[[ch, 0, u, v]];
                                    for i in 0..ho {
                                        let Some(yi) = geo.src(i, u, h) else { continue };
                                        for j in 0..wo {
                                            if let Some(xj) = geo.src(j, v, wd) {
                                                dxb[[bi, yi, xj]] += wt * g4[[bi, ch, i, j]];
                                            }
                                        }
                                    }
                                }
                            }
                        }
                    });
                }
                if want_w {
                    let mut dw = ndarray::Array4::<f32>::zeros((o, 1, kh, kw));
                    let chans: Vec<_> = dw.outer_iter_mut().enumerate().collect();
                    chans.into_par_iter().for_each(|(ch, mut dwc)| {
                        for u in 0..kh {
                            for v in 0..kw {
                                let mut acc = 0.0f32;
                                for bi in 0..bsz {
                                    for i in 0..ho {
                                        let Some(yi) = geo.src(i, u, h) else { continue };
                                        for j in 0..wo {
                                            if let Some(xj) = geo.src(j, v, wd) {
                                                acc += g4[[bi, ch, i, j]] * x4[[bi, ch, yi, xj]];
                                            }
                                        }
                                    }
                                }
                                dwc[[0, u, v]] += acc;
                            }
                        }
                    });
                    s.acc(iw, dw.into_dyn());
                }
                return;
            }
            let k = cg * kh * kw;
            // One task per batch entry: its own dW partial and its own dx slab; summed after.
            let per_batch: Vec<(Option<Array>, Option<ndarray::Array3<f32>>)> = (0..bsz)
                .into_par_iter()
                .map(|bi| {
                    let mut dw = want_w.then(|| Array::zeros(IxDyn(&sw)));
                    let mut dx = want_x.then(|| ndarray::Array3::<f32>::zeros((c, h, wd)));
                    for gi in 0..gr {
                        let Ok(gg) = g4
                            .slice(s![bi, gi * og..(gi + 1) * og, .., ..])
                            .into_shape_with_order((og, ho * wo))
                        else {
                            continue;
                        };
                        if let Some(dw) = dw.as_mut() {
                            let cols =
                                im2col(x4.slice(s![bi, gi * cg..(gi + 1) * cg, .., ..]), &geo);
                            if let Ok(dwg) = dw
                                .slice_axis_mut(
                                    Axis(0),
                                    ndarray::Slice::from(gi * og..(gi + 1) * og),
                                )
                                .into_shape_with_order((og, k))
                            {
                                gemm(1.0, gg, cols.t(), 1.0, dwg);
                            }
                        }
                        if let Some(dx) = dx.as_mut() {
                            if let Ok(wg) = w4
                                .slice(s![gi * og..(gi + 1) * og, .., .., ..])
                                .into_shape_with_order((og, k))
                            {
                                let mut dcols = Array2::<f32>::zeros((k, ho * wo));
                                gemm(1.0, wg.t(), gg, 0.0, dcols.view_mut());
                                col2im(
                                    &dcols,
                                    dx.slice_mut(s![gi * cg..(gi + 1) * cg, .., ..]),
                                    &geo,
                                );
                            }
                        }
                    }
                    (dw, dx)
                })
                .collect();
            let mut dw: Option<Array> = None;
            let mut dx = want_x.then(|| ndarray::Array4::<f32>::zeros((bsz, c, h, wd)));
            for (bi, (dwb, dxb)) in per_batch.into_iter().enumerate() {
                if let Some(dwb) = dwb {
                    match dw.as_mut() {
                        Some(d) => *d += &dwb,
                        None => dw = Some(dwb),
                    }
                }
                if let (Some(dx), Some(dxb)) = (dx.as_mut(), dxb) {
                    dx.index_axis_mut(Axis(0), bi).assign(&dxb);
                }
            }
            if let Some(dw) = dw {
                s.acc(iw, dw);
            }
            if let Some(dx) = dx {
                s.acc(ix, dx.into_dyn());
            }
        }))
    }
}
