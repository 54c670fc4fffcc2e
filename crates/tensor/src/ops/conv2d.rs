//! 2-D convolution (PyTorch `Conv2d` semantics: cross-correlation, zero padding, groups).
//!
//! `y[b, o, i, j] = bias[o] + Σ_{c ∈ group(o)} Σ_{u,v} w[o, c, u, v] · x[b, c, i·s − p + u·d, j·s − p + v·d]`
//! with output size `H' = ⌊(H + 2p − d(kh − 1) − 1)/s⌋ + 1` (same for W).
//!
//! General case: im2col, `cols[(c·kh + u)·kw + v, i·W' + j]`, then per batch entry and group
//! `Y_g = W_g · cols` (GEMM). Backward: `∂L/∂W_g += G_g · colsᵀ`, `∂cols = W_gᵀ · G_g`, scattered
//! back to `∂L/∂x` by col2im; `∂L/∂bias = Σ_{b,i,j} G`. Depthwise convolutions (groups = C = O)
//! use direct loops, parallel over channels.

use ndarray::{s, Array2, Array4, ArrayView3, ArrayView4, ArrayViewMut3, Axis, Ix4, IxDyn};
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
    let hw = g.ho * g.wo;
    let mut cols = Array2::zeros((cg * g.kh * g.kw, hw));
    let xc = x.as_standard_layout();
    let (Some(xs), Some(cs)) = (xc.as_slice(), cols.as_slice_mut()) else {
        // Unreachable: both arrays are in standard layout.
        return cols;
    };
    // One channel's kh·kw rows of `cols` at a time, in parallel for large inputs.
    let per_channel = g.kh * g.kw * hw;
    let channel = |(c, cc): (usize, &mut [f32])| {
        let xplane = &xs[c * g.h * g.w..(c + 1) * g.h * g.w];
        for u in 0..g.kh {
            for v in 0..g.kw {
                let row = u * g.kw + v;
                let off = (v * g.d) as isize - g.p as isize;
                let (lo, hi) = col_range(off, g.s, g.w, g.wo);
                for i in 0..g.ho {
                    let Some(yi) = g.src(i, u, g.h) else { continue };
                    let xrow = &xplane[yi * g.w..(yi + 1) * g.w];
                    let crow = &mut cc[row * hw + i * g.wo..row * hw + (i + 1) * g.wo];
                    for (j, cv) in crow.iter_mut().enumerate().take(hi).skip(lo) {
                        *cv = xrow[((j * g.s) as isize + off) as usize];
                    }
                }
            }
        }
    };
    if per_channel > 0 {
        if cs.len() >= crate::par::PAR_MIN_ELEMS && rayon::current_num_threads() > 1 {
            cs.par_chunks_mut(per_channel).enumerate().for_each(channel);
        } else {
            cs.chunks_mut(per_channel).enumerate().for_each(channel);
        }
    }
    cols
}

/// `dx[cg, h, w] += col2im(dcols)` (the transpose of [`im2col`]).
fn col2im(dcols: &Array2<f32>, mut dx: ArrayViewMut3<f32>, g: &Geo) {
    let cg = dx.dim().0;
    let hw = g.ho * g.wo;
    let (Some(ds), Some(xs)) = (dcols.as_slice(), dx.as_slice_mut()) else {
        // Unreachable: callers pass standard-layout buffers.
        return;
    };
    for c in 0..cg {
        let xplane = &mut xs[c * g.h * g.w..(c + 1) * g.h * g.w];
        for u in 0..g.kh {
            for v in 0..g.kw {
                let row = (c * g.kh + u) * g.kw + v;
                let off = (v * g.d) as isize - g.p as isize;
                let (lo, hi) = col_range(off, g.s, g.w, g.wo);
                for i in 0..g.ho {
                    let Some(yi) = g.src(i, u, g.h) else { continue };
                    let xrow = &mut xplane[yi * g.w..(yi + 1) * g.w];
                    let crow = &ds[row * hw + i * g.wo..row * hw + (i + 1) * g.wo];
                    for (j, cv) in crow.iter().enumerate().take(hi).skip(lo) {
                        xrow[((j * g.s) as isize + off) as usize] += cv;
                    }
                }
            }
        }
    }
}

/// Output columns `[lo, hi)` whose input column `j·s + off` lies in `[0, len)`.
fn col_range(off: isize, s: usize, len: usize, out: usize) -> (usize, usize) {
    let s_i = s as isize;
    let lo = if off >= 0 {
        0
    } else {
        ((-off + s_i - 1) / s_i) as usize
    };
    let last = len as isize - 1 - off;
    let hi = if last < 0 {
        0
    } else {
        ((last / s_i) as usize + 1).min(out)
    };
    (lo.min(hi), hi)
}

/// Calls `f(out_row_index, in_row_index, lo, hi, off, tap)` for every valid (output row, tap)
/// with a non-empty column range `lo < hi`.
#[inline]
fn for_taps(g: &Geo, mut f: impl FnMut(usize, usize, usize, usize, isize, usize)) {
    for u in 0..g.kh {
        for i in 0..g.ho {
            let Some(yi) = g.src(i, u, g.h) else { continue };
            for v in 0..g.kw {
                let off = (v * g.d) as isize - g.p as isize;
                let (lo, hi) = col_range(off, g.s, g.w, g.wo);
                // A tap that misses every input column (planes narrower than the kernel reach)
                // contributes nothing; skipping it also keeps `lo + off` non-negative below.
                if lo < hi {
                    f(i, yi, lo, hi, off, u * g.kw + v);
                }
            }
        }
    }
}

/// Depthwise forward of one plane: `y[i, j] += Σ_tap w[tap] · x[i·s − p + u·d, j·s − p + v·d]`.
fn dw_plane_fwd(x: &[f32], y: &mut [f32], wk: &[f32], g: &Geo) {
    if g.s == 1 {
        return dw_plane_fwd_s1(x, y, wk, g);
    }
    for_taps(g, |i, yi, lo, hi, off, t| {
        let wt = wk[t];
        let xrow = &x[yi * g.w..(yi + 1) * g.w];
        let yrow = &mut y[i * g.wo..(i + 1) * g.wo];
        if g.s == 1 {
            let base = (lo as isize + off) as usize;
            for (yv, xv) in yrow[lo..hi].iter_mut().zip(&xrow[base..base + (hi - lo)]) {
                *yv += wt * xv;
            }
        } else {
            for (j, yv) in yrow.iter_mut().enumerate().take(hi).skip(lo) {
                *yv += wt * xrow[((j * g.s) as isize + off) as usize];
            }
        }
    });
}

/// Depthwise input gradient of one plane (the transpose of [`dw_plane_fwd`]).
fn dw_plane_dx(gr: &[f32], dx: &mut [f32], wk: &[f32], g: &Geo) {
    if g.s == 1 {
        return dw_plane_dx_s1(gr, dx, wk, g);
    }
    for_taps(g, |i, yi, lo, hi, off, t| {
        let wt = wk[t];
        let grow = &gr[i * g.wo..(i + 1) * g.wo];
        let drow = &mut dx[yi * g.w..(yi + 1) * g.w];
        if g.s == 1 {
            let base = (lo as isize + off) as usize;
            for (dv, gv) in drow[base..base + (hi - lo)].iter_mut().zip(&grow[lo..hi]) {
                *dv += wt * gv;
            }
        } else {
            for (j, gv) in grow.iter().enumerate().take(hi).skip(lo) {
                drow[((j * g.s) as isize + off) as usize] += wt * gv;
            }
        }
    });
}

/// Depthwise weight gradient of one plane: `dw[tap] += Σ_ij g[i, j] · x[…]`.
fn dw_plane_dw(gr: &[f32], x: &[f32], dwk: &mut [f32], g: &Geo) {
    if g.s == 1 {
        return dw_plane_dw_s1(gr, x, dwk, g);
    }
    for_taps(g, |i, yi, lo, hi, off, t| {
        let grow = &gr[i * g.wo..(i + 1) * g.wo];
        let xrow = &x[yi * g.w..(yi + 1) * g.w];
        let acc: f32 = if g.s == 1 {
            let base = (lo as isize + off) as usize;
            grow[lo..hi]
                .iter()
                .zip(&xrow[base..base + (hi - lo)])
                .map(|(a, b)| a * b)
                .sum()
        } else {
            grow.iter()
                .enumerate()
                .take(hi)
                .skip(lo)
                .map(|(j, gv)| gv * xrow[((j * g.s) as isize + off) as usize])
                .sum()
        };
        dwk[t] += acc;
    });
}

/// Stride-1 depthwise kernels on a zero-padded copy of the plane: every tap is then one
/// contiguous row update of `wo` elements (no bounds work per tap), which the compiler vectorises.
/// The padded plane is `[h + 2p, w + 2p]`; output `(i, j)` of tap `(u, v)` reads padded
/// `(i + u·d, j + v·d)`.
fn padded_plane(x: &[f32], g: &Geo) -> (Vec<f32>, usize) {
    let wp = g.w + 2 * g.p;
    let mut xp = vec![0.0f32; (g.h + 2 * g.p) * wp];
    for (r, row) in x.chunks_exact(g.w).enumerate() {
        xp[(r + g.p) * wp + g.p..][..g.w].copy_from_slice(row);
    }
    (xp, wp)
}

/// [`dw_plane_fwd`] for stride 1.
fn dw_plane_fwd_s1(x: &[f32], y: &mut [f32], wk: &[f32], g: &Geo) {
    let (xp, wp) = padded_plane(x, g);
    for (i, yrow) in y.chunks_exact_mut(g.wo).enumerate() {
        for u in 0..g.kh {
            let xr = &xp[(i + u * g.d) * wp..];
            for v in 0..g.kw {
                let wt = wk[u * g.kw + v];
                let xs = &xr[v * g.d..v * g.d + g.wo];
                for (yv, xv) in yrow.iter_mut().zip(xs) {
                    *yv += wt * xv;
                }
            }
        }
    }
}

/// [`dw_plane_dx`] for stride 1: scattered into a padded buffer, then the border dropped.
fn dw_plane_dx_s1(gr: &[f32], dx: &mut [f32], wk: &[f32], g: &Geo) {
    let wp = g.w + 2 * g.p;
    let mut dp = vec![0.0f32; (g.h + 2 * g.p) * wp];
    for (i, grow) in gr.chunks_exact(g.wo).enumerate() {
        for u in 0..g.kh {
            let base = (i + u * g.d) * wp;
            for v in 0..g.kw {
                let wt = wk[u * g.kw + v];
                let drow = &mut dp[base + v * g.d..base + v * g.d + g.wo];
                for (dv, gv) in drow.iter_mut().zip(grow) {
                    *dv += wt * gv;
                }
            }
        }
    }
    for (r, row) in dx.chunks_exact_mut(g.w).enumerate() {
        for (d, s) in row.iter_mut().zip(&dp[(r + g.p) * wp + g.p..]) {
            *d += s;
        }
    }
}

/// `Σ a[k]·b[k]` with 8 partial sums (vectorisable, unlike one serial f32 sum).
#[inline]
fn dot8(a: &[f32], b: &[f32]) -> f32 {
    let mut acc = [0.0f32; 8];
    let (ca, cb) = (a.chunks_exact(8), b.chunks_exact(8));
    let tail: f32 = ca
        .remainder()
        .iter()
        .zip(cb.remainder())
        .map(|(x, y)| x * y)
        .sum();
    for (x, y) in ca.zip(cb) {
        for l in 0..8 {
            acc[l] += x[l] * y[l];
        }
    }
    acc.iter().sum::<f32>() + tail
}

/// [`dw_plane_dw`] for stride 1.
fn dw_plane_dw_s1(gr: &[f32], x: &[f32], dwk: &mut [f32], g: &Geo) {
    let (xp, wp) = padded_plane(x, g);
    for u in 0..g.kh {
        for v in 0..g.kw {
            let mut acc = 0.0f32;
            for (i, grow) in gr.chunks_exact(g.wo).enumerate() {
                let off = (i + u * g.d) * wp + v * g.d;
                acc += dot8(grow, &xp[off..off + g.wo]);
            }
            dwk[u * g.kw + v] += acc;
        }
    }
}

/// The validated shapes of one [`Var::conv2d`] call.
#[derive(Clone, Copy)]
struct ConvShape {
    bsz: usize,
    c: usize,
    o: usize,
    /// Input channels per group.
    cg: usize,
    /// Output channels per group.
    og: usize,
    groups: usize,
    geo: Geo,
}

impl ConvShape {
    /// Checks `x: [B, C, H, W]` against `w: [O, C/groups, kh, kw]` and `p`.
    fn new(sx: &[usize], sw: &[usize], p: Conv2dParams) -> Result<Self> {
        if sx.len() != 4 || sw.len() != 4 {
            return Err(shape_err(
                "conv2d",
                sx,
                sw,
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
                sx,
                sw,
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
                sx,
                sw,
                format!("kernel larger than padded input ({p:?})"),
            ));
        }
        let geo = Geo {
            h,
            w: wd,
            kh,
            kw,
            ho: (h + 2 * p.padding - span_h) / p.stride + 1,
            wo: (wd + 2 * p.padding - span_w) / p.stride + 1,
            s: p.stride,
            p: p.padding,
            d: p.dilation,
        };
        Ok(ConvShape {
            bsz,
            c,
            o,
            cg,
            og: o / gr,
            groups: gr,
            geo,
        })
    }

    /// One weight per channel and group (groups = C = O): the direct-loop path.
    fn depthwise(&self) -> bool {
        self.cg == 1 && self.og == 1
    }
}

/// Forward of a depthwise convolution: `y[b, c] = Σ_uv w[c, 0, u, v] x[b, c, ..]`, one task per
/// `(b, c)` plane of the contiguous buffers.
fn forward_depthwise(xs: &[f32], ws: &[f32], ys: &mut [f32], cs: &ConvShape) {
    let g = &cs.geo;
    let kk = g.kh * g.kw;
    ys.par_chunks_mut(g.ho * g.wo)
        .enumerate()
        .for_each(|(pl, yp)| {
            let ch = pl % cs.c;
            dw_plane_fwd(
                &xs[pl * g.h * g.w..(pl + 1) * g.h * g.w],
                yp,
                &ws[ch * kk..(ch + 1) * kk],
                g,
            );
        });
}

/// Forward of the general (grouped) convolution: per batch entry and group, im2col and one GEMM
/// `Y_g = W_g · cols`.
fn forward_grouped(
    x4: ArrayView4<f32>,
    w4: ArrayView4<f32>,
    y: &mut Array4<f32>,
    cs: &ConvShape,
    err: impl Fn(ndarray::ShapeError) -> TensorError,
) -> Result<()> {
    let (cg, og, g) = (cs.cg, cs.og, &cs.geo);
    let wmats: Vec<_> = (0..cs.groups)
        .map(|gi| {
            w4.slice(s![gi * og..(gi + 1) * og, .., .., ..])
                .into_shape_with_order((og, cg * g.kh * g.kw))
                .map_err(&err)
        })
        .collect::<Result<_>>()?;
    let parts: Vec<_> = y.outer_iter_mut().zip(x4.outer_iter()).collect();
    parts.into_par_iter().for_each(|(mut yb, xb)| {
        for (gi, wg) in wmats.iter().enumerate() {
            let cols = im2col(xb.slice(s![gi * cg..(gi + 1) * cg, .., ..]), g);
            // Invariant: a contiguous channel block of a standard-layout array.
            if let Ok(yg) = yb
                .slice_mut(s![gi * og..(gi + 1) * og, .., ..])
                .into_shape_with_order((og, g.ho * g.wo))
            {
                gemm(1.0, wg.view(), cols.view(), 0.0, yg);
            }
        }
    });
    Ok(())
}

/// Adds `bias[o]` to every output plane `o`.
fn add_bias(y: &mut Array4<f32>, bias: &Array) {
    for mut yb in y.outer_iter_mut() {
        for (mut plane, &bo) in yb.outer_iter_mut().zip(bias.iter()) {
            plane += bo;
        }
    }
}

/// Backward of a depthwise convolution into `dx` and/or `dw` (slices of the sink's slots).
fn backward_depthwise(
    gs: &[f32],
    xs: &[f32],
    ws: &[f32],
    dx: Option<&mut [f32]>,
    dw: Option<&mut [f32]>,
    cs: &ConvShape,
) {
    let g = &cs.geo;
    let kk = g.kh * g.kw;
    let (plane_in, plane_out) = (g.h * g.w, g.ho * g.wo);
    if let Some(dxs) = dx {
        dxs.par_chunks_mut(plane_in)
            .enumerate()
            .for_each(|(pl, dp)| {
                let ch = pl % cs.c;
                dw_plane_dx(
                    &gs[pl * plane_out..(pl + 1) * plane_out],
                    dp,
                    &ws[ch * kk..(ch + 1) * kk],
                    g,
                );
            });
    }
    if let Some(dws) = dw {
        dws.par_chunks_mut(kk).enumerate().for_each(|(ch, dwk)| {
            for bi in 0..cs.bsz {
                let pl = bi * cs.c + ch;
                dw_plane_dw(
                    &gs[pl * plane_out..(pl + 1) * plane_out],
                    &xs[pl * plane_in..(pl + 1) * plane_in],
                    dwk,
                    g,
                );
            }
        });
    }
}

/// Backward of the general convolution: one task per batch entry with its own dW partial
/// (`G_g · colsᵀ`) and dx slab (col2im of `W_gᵀ · G_g`); the partials are summed in batch order.
fn backward_grouped(
    g4: ArrayView4<f32>,
    x4: ArrayView4<f32>,
    w4: ArrayView4<f32>,
    sw: &[usize],
    want_x: bool,
    want_w: bool,
    cs: &ConvShape,
) -> (Option<Array>, Option<Array4<f32>>) {
    let (c, cg, og, geo) = (cs.c, cs.cg, cs.og, &cs.geo);
    let k = cg * geo.kh * geo.kw;
    let per_batch: Vec<(Option<Array>, Option<ndarray::Array3<f32>>)> = (0..cs.bsz)
        .into_par_iter()
        .map(|bi| {
            let mut dw = want_w.then(|| Array::zeros(IxDyn(sw)));
            let mut dx = want_x.then(|| ndarray::Array3::<f32>::zeros((c, geo.h, geo.w)));
            for gi in 0..cs.groups {
                let Ok(gg) = g4
                    .slice(s![bi, gi * og..(gi + 1) * og, .., ..])
                    .into_shape_with_order((og, geo.ho * geo.wo))
                else {
                    continue;
                };
                if let Some(dw) = dw.as_mut() {
                    let cols = im2col(x4.slice(s![bi, gi * cg..(gi + 1) * cg, .., ..]), geo);
                    if let Ok(dwg) = dw
                        .slice_axis_mut(Axis(0), ndarray::Slice::from(gi * og..(gi + 1) * og))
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
                        let mut dcols = Array2::<f32>::zeros((k, geo.ho * geo.wo));
                        gemm(1.0, wg.t(), gg, 0.0, dcols.view_mut());
                        col2im(
                            &dcols,
                            dx.slice_mut(s![gi * cg..(gi + 1) * cg, .., ..]),
                            geo,
                        );
                    }
                }
            }
            (dw, dx)
        })
        .collect();
    let mut dw: Option<Array> = None;
    let mut dx = want_x.then(|| Array4::<f32>::zeros((cs.bsz, c, geo.h, geo.w)));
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
    (dw, dx)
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
        let cs = ConvShape::new(&sx, &sw, p)?;
        let bias = match &b {
            Some(bb) => {
                self.same_graph("conv2d", bb)?;
                let v = bb.value();
                if v.shape() != [cs.o] {
                    return Err(shape_err("conv2d", &sw, v.shape(), "bias must be [O]"));
                }
                Some(v)
            }
            None => None,
        };
        let err = |e: ndarray::ShapeError| shape_err("conv2d", &sx, &sw, e.to_string());
        let not_contiguous =
            |what: &str| shape_err("conv2d", &sx, &sw, format!("{what} not contiguous"));
        let mut y = Array4::<f32>::zeros((cs.bsz, cs.o, cs.geo.ho, cs.geo.wo));
        if cs.depthwise() {
            let xs = x.as_slice().ok_or_else(|| not_contiguous("input"))?;
            let ws = wv.as_slice().ok_or_else(|| not_contiguous("weight"))?;
            let ys = y.as_slice_mut().ok_or_else(|| not_contiguous("output"))?;
            forward_depthwise(xs, ws, ys, &cs);
        } else {
            let x4 = x.view().into_dimensionality::<Ix4>().map_err(err)?;
            let w4 = wv.view().into_dimensionality::<Ix4>().map_err(err)?;
            forward_grouped(x4, w4, &mut y, &cs, err)?;
        }
        if let Some(bv) = &bias {
            add_bias(&mut y, bv);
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
            if cs.depthwise() {
                let (Some(xs), Some(ws), Some(gs)) = (x.as_slice(), wv.as_slice(), g.as_slice())
                else {
                    return;
                };
                if want_x {
                    let (slot, _) = s.slot(ix, &sx);
                    if let Some(dxs) = slot.as_slice_mut() {
                        backward_depthwise(gs, xs, ws, Some(dxs), None, &cs);
                    }
                }
                if want_w {
                    let (slot, _) = s.slot(iw, &sw);
                    if let Some(dws) = slot.as_slice_mut() {
                        backward_depthwise(gs, xs, ws, None, Some(dws), &cs);
                    }
                }
                return;
            }
            let (dw, dx) = backward_grouped(g4, x4, w4, &sw, want_x, want_w, &cs);
            if let Some(dw) = dw {
                s.acc(iw, dw);
            }
            if let Some(dx) = dx {
                s.acc(ix, dx.into_dyn());
            }
        }))
    }
}
