//! f32 GEMM `C ← α·A·B + β·C` through `matrixmultiply::sgemm`.
//!
//! `sgemm` takes arbitrary row/column strides, so transposed ndarray views (`a.t()`) are passed
//! without copying. Each `sgemm` call is single-threaded; a product with at least
//! [`PAR_MIN_FLOPS`] multiply-adds is split into one block of output rows (or, for short wide
//! outputs, columns) per rayon thread and the blocks run on the current rayon pool. Nested in an
//! outer rayon loop this still uses the one global pool (work stealing), never extra threads.

// The only unsafe code of the crate: the FFI-like call into `matrixmultiply::sgemm`.
#![allow(unsafe_code)]

use ndarray::{ArrayView2, ArrayViewMut2, Axis};
use rayon::prelude::*;

/// Products with at least this many multiply-adds (`m·n·k`) are split across rayon threads.
pub const PAR_MIN_FLOPS: usize = 1 << 21;
/// Smallest row (or column) block handed to one thread.
const MIN_BLOCK: usize = 16;

/// `C ← α·A·B + β·C`, parallel over output blocks when the product is large.
///
/// # Shapes
/// `a: [m, k]`, `b: [k, n]`, `c: [m, n]`; any strides (C's must not alias).
///
/// # Panics
/// If the shapes disagree: callers validate user shapes first, so this is an internal invariant.
pub fn gemm(
    alpha: f32,
    a: ArrayView2<f32>,
    b: ArrayView2<f32>,
    beta: f32,
    mut c: ArrayViewMut2<f32>,
) {
    let (m, k) = a.dim();
    let (k2, n) = b.dim();
    assert!(
        k == k2 && c.dim() == (m, n),
        "gemm: internal shape invariant violated"
    );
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
                .for_each(|(a, c)| gemm_serial(alpha, a, b, beta, c));
            return;
        }
        if n >= 2 * MIN_BLOCK {
            let blocks = threads.min(n / MIN_BLOCK);
            let cols = n.div_ceil(blocks);
            let parts: Vec<_> = b
                .axis_chunks_iter(Axis(1), cols)
                .zip(c.axis_chunks_iter_mut(Axis(1), cols))
                .collect();
            parts
                .into_par_iter()
                .for_each(|(b, c)| gemm_serial(alpha, a, b, beta, c));
            return;
        }
    }
    gemm_serial(alpha, a, b, beta, c);
}

/// Single-threaded `C ← α·A·B + β·C`.
///
/// # Shapes
/// As [`gemm`].
pub fn gemm_serial(
    alpha: f32,
    a: ArrayView2<f32>,
    b: ArrayView2<f32>,
    beta: f32,
    mut c: ArrayViewMut2<f32>,
) {
    let (m, k) = a.dim();
    let (k2, n) = b.dim();
    assert!(
        k == k2 && c.dim() == (m, n),
        "gemm: internal shape invariant violated"
    );
    if m == 0 || n == 0 {
        return;
    }
    if k == 0 {
        if beta == 0.0 {
            c.fill(0.0);
        } else {
            c.mapv_inplace(|x| x * beta);
        }
        return;
    }
    let (rsa, csa) = (a.strides()[0], a.strides()[1]);
    let (rsb, csb) = (b.strides()[0], b.strides()[1]);
    let (rsc, csc) = (c.strides()[0], c.strides()[1]);
    // SAFETY: the pointers come from live ndarray views whose shapes were checked above; the
    // element (i, j) of each view lives at ptr + i*rs + j*cs, exactly what sgemm reads/writes.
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
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;
    use ndarray::Array2;

    fn naive(a: &ArrayView2<f32>, b: &ArrayView2<f32>) -> Array2<f32> {
        let (m, k) = a.dim();
        let n = b.dim().1;
        Array2::from_shape_fn((m, n), |(i, j)| (0..k).map(|p| a[[i, p]] * b[[p, j]]).sum())
    }

    #[test]
    fn strided_and_parallel_match_naive() {
        let a = Array2::from_shape_fn((300, 70), |(i, j)| ((i * 7 + j * 3) % 11) as f32 - 5.0);
        let b = Array2::from_shape_fn((120, 70), |(i, j)| ((i * 5 + j) % 13) as f32 * 0.1);
        // a · bᵀ with bᵀ as a strided view; big enough to go parallel.
        let mut c = Array2::from_elem((300, 120), 1.0);
        gemm(2.0, a.view(), b.t(), 1.0, c.view_mut());
        let r = naive(&a.view(), &b.t());
        for ((i, j), v) in c.indexed_iter() {
            assert!((v - (2.0 * r[[i, j]] + 1.0)).abs() < 1e-3, "{i} {j}");
        }
        // short wide output goes through the column split
        let a1 = a.slice(ndarray::s![..4, ..]);
        let bb = Array2::from_shape_fn((70, 9000), |(i, j)| ((i + j) % 5) as f32);
        let mut c1 = Array2::zeros((4, 9000));
        gemm(1.0, a1, bb.view(), 0.0, c1.view_mut());
        let r1 = naive(&a1, &bb.view());
        assert!(c1.iter().zip(r1.iter()).all(|(x, y)| (x - y).abs() < 1e-3));
    }
}
