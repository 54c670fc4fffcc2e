//! The portable path: `matrixmultiply::sgemm` (single-threaded per call), split into one block
//! of output rows (or, for short wide outputs, columns) per rayon thread for big products. This
//! was the crate's only GEMM before the packed kernels; it stays as the fallback for CPUs without
//! AVX2+FMA, for non-x86 targets, and as the reference the benchmark compares against.
//!
//! `sgemm` takes arbitrary row/column strides, so transposed ndarray views (`a.t()`) are passed
//! without copying.

use ndarray::{ArrayView2, ArrayViewMut2, Axis};
use rayon::prelude::*;

use super::{Epilogue, MIN_BLOCK, PAR_MIN_FLOPS};

/// `C ← act(α·A·B + β·C + bias)` through `sgemm`, parallel over output blocks when the product
/// is large; the epilogue is a separate pass over each block after its product.
pub(super) fn gemm(
    alpha: f32,
    a: ArrayView2<f32>,
    b: ArrayView2<f32>,
    beta: f32,
    mut c: ArrayViewMut2<f32>,
    epi: Epilogue<'_>,
) {
    let (m, k) = a.dim();
    let n = b.dim().1;
    let threads = rayon::current_num_threads();
    if threads > 1 && m.saturating_mul(n).saturating_mul(k) >= PAR_MIN_FLOPS {
        if m >= 2 * MIN_BLOCK {
            let blocks = threads.min(m / MIN_BLOCK);
            let rows = m.div_ceil(blocks);
            let parts: Vec<_> = a
                .axis_chunks_iter(Axis(0), rows)
                .zip(c.axis_chunks_iter_mut(Axis(0), rows))
                .collect();
            parts
                .into_par_iter()
                .for_each(|(a, c)| serial(alpha, a, b, beta, c, epi));
            return;
        }
        if n >= 2 * MIN_BLOCK {
            let blocks = threads.min(n / MIN_BLOCK);
            let cols = n.div_ceil(blocks);
            let bias = epi.bias;
            let parts: Vec<_> = b
                .axis_chunks_iter(Axis(1), cols)
                .zip(c.axis_chunks_iter_mut(Axis(1), cols))
                .enumerate()
                .collect();
            parts.into_par_iter().for_each(|(i, (b, c))| {
                let e = Epilogue {
                    bias: bias.map(|v| &v[i * cols..(i * cols + c.dim().1)]),
                    relu: epi.relu,
                };
                serial(alpha, a, b, beta, c, e);
            });
            return;
        }
    }
    serial(alpha, a, b, beta, c, epi);
}

/// Single-threaded `C ← act(α·A·B + β·C + bias)` through `sgemm`.
pub(super) fn serial(
    alpha: f32,
    a: ArrayView2<f32>,
    b: ArrayView2<f32>,
    beta: f32,
    mut c: ArrayViewMut2<f32>,
    epi: Epilogue<'_>,
) {
    let (m, k) = a.dim();
    let n = b.dim().1;
    if m == 0 || n == 0 {
        return;
    }
    if k == 0 {
        super::scale_only(beta, c, epi);
        return;
    }
    let (rsa, csa) = (a.strides()[0], a.strides()[1]);
    let (rsb, csb) = (b.strides()[0], b.strides()[1]);
    let (rsc, csc) = (c.strides()[0], c.strides()[1]);
    // SAFETY: the pointers come from live ndarray views whose shapes were checked by the caller;
    // the element (i, j) of each view lives at ptr + i*rs + j*cs, exactly what sgemm reads/writes.
    // `c` is a unique mutable view, and ndarray guarantees its strides do not alias (m, n > 0).
    unsafe {
        matrixmultiply::sgemm(
            m,
            k,
            n,
            alpha,
            a.as_ptr(),
            rsa,
            csa,
            b.as_ptr(),
            rsb,
            csb,
            beta,
            c.as_mut_ptr(),
            rsc,
            csc,
        );
    }
    if epi.bias.is_some() || epi.relu {
        for mut row in c.outer_iter_mut() {
            match epi.bias {
                Some(bias) => row.iter_mut().zip(bias).for_each(|(v, &bj)| {
                    let t = *v + bj;
                    *v = if epi.relu { t.max(0.0) } else { t };
                }),
                None => row.iter_mut().for_each(|v| *v = v.max(0.0)),
            }
        }
    }
}
