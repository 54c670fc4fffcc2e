//! The GCCN-style attention features: instead of a PSN, the attention is computed from the
//! encoders' own per-point features, each row L2-normalised: `A = normalize(F_s)`,
//! `B = normalize(F_m)`, then `M = softmax_rows(A·Bᵀ / τ)` ([`crate::AttentionMap`]). It adds no
//! parameters (paper Table VI compares it with the PSN).

use crate::error::Result;
use crate::psn::NORM_EPS;
use bipose_tensor::Var;

/// Row-normalised encoder features `(normalize(F_s), normalize(F_m))`.
///
/// # Shapes
/// - `f_s`: `[N, C]`, `f_m`: `[M, C]` → `([N, C], [M, C])`, unit rows
pub fn gccn_features<'g>(f_s: Var<'g>, f_m: Var<'g>) -> Result<(Var<'g>, Var<'g>)> {
    Ok((
        f_s.l2_normalize(1, NORM_EPS)?,
        f_m.l2_normalize(1, NORM_EPS)?,
    ))
}
