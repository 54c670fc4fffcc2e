//! The attention loss against the PPF target `W` (computed outside the graph, crate `bipose-ppf`,
//! entering as a constant):
//!
//! - [`AttentionLoss::Mse`] (paper eq. 5, paper-literal): `L_att = mean_{i,j} (M_ij − W_ij)²`. A
//!   softmax row sums to 1 while a row of `W` sums to roughly the number of model points near
//!   scene point i, so this target cannot be matched and its gradient is tiny (`L_att ≈ 1e-4`).
//! - [`AttentionLoss::Kl`]: every row of `W` normalised to a distribution,
//!   `P_ij = W_ij^p / Σ_j W_ij^p` (`p` = `target_power`, 1 = plain normalisation, larger = sharper),
//!   and `L_att = mean_i KL(P_i ‖ M_i) = mean_i Σ_j P_ij (log P_ij − log M_ij)` with
//!   `log M = log_softmax(logits)`: zero exactly when the rows of M equal P, a target a softmax
//!   row can match.

use crate::error::{AttentionError, Result};
use bipose_tensor::{Array, Var};
use serde::{Deserialize, Serialize};

/// Which attention loss (`model.attention.loss`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum AttentionLoss {
    /// `mean (M − W)²` (paper-literal, the default).
    #[default]
    Mse,
    /// `mean over rows of KL(W_row normalised ‖ M_row)`.
    Kl,
}

/// `W` with each row raised to `power` and normalised to sum 1 (rows of zeros become uniform).
///
/// # Shapes
/// - `w`: `[N, M]` → `[N, M]`
pub fn row_distribution(w: &Array, power: f32) -> Result<Array> {
    if w.ndim() != 2 {
        return Err(AttentionError::Shape {
            what: "attention target",
            expected: vec![0, 0],
            got: w.shape().to_vec(),
        });
    }
    let mut p = w.mapv(|v| {
        if power == 1.0 {
            v.max(0.0)
        } else {
            v.max(0.0).powf(power)
        }
    });
    let m = p.shape()[1];
    for mut row in p.outer_iter_mut() {
        let s: f32 = row.iter().sum();
        if s > 0.0 && s.is_finite() {
            row.mapv_inplace(|v| v / s);
        } else {
            row.fill(1.0 / m as f32);
        }
    }
    Ok(p)
}

/// `mean_i Σ_j P_ij (log P_ij − log M_ij)` with `log M = log_softmax_rows(logits)` and `P` a row
/// distribution ([`row_distribution`]).
///
/// # Shapes
/// - `logits`: `[N, M]`, `p`: `[N, M]` (constant, rows summing to 1) → one element
pub fn attention_kl<'g>(logits: Var<'g>, p: &Array) -> Result<Var<'g>> {
    let sl = logits.shape();
    if sl != p.shape() {
        return Err(AttentionError::Shape {
            what: "attention target",
            expected: sl,
            got: p.shape().to_vec(),
        });
    }
    let n = sl[0].max(1);
    // Σ P log P, a constant (0·log 0 = 0).
    let neg_entropy: f32 = p
        .iter()
        .map(|&v| if v > 0.0 { v * v.ln() } else { 0.0 })
        .sum::<f32>()
        / n as f32;
    let log_m = logits.log_softmax(1)?; // [N, M]
    let g = logits.graph();
    let cross = log_m
        .mul(g.constant(p.clone()))?
        .sum_all()
        .mul_scalar(-1.0 / n as f32);
    Ok(cross.add_scalar(neg_entropy))
}

/// The mean squared difference between the attention map and the PPF target.
///
/// # Shapes
/// - `m`: `[N, M]`, `w`: `[N, M]` → scalar `[]` or `[1]` (one element)
pub fn attention_loss<'g>(m: Var<'g>, w: Var<'g>) -> Result<Var<'g>> {
    let (sm, sw) = (m.shape(), w.shape());
    if sm != sw {
        return Err(AttentionError::Shape {
            what: "attention target",
            expected: sm,
            got: sw,
        });
    }
    let d = m.sub(w)?; // [N, M]
    Ok(d.mul(d)?.mean_all())
}

/// Checks that a target array has the attention map's shape `[n, m]` (before it enters a graph).
pub fn check_target(w: &Array, n: usize, m: usize) -> Result<()> {
    if w.shape() != [n, m] {
        return Err(AttentionError::Shape {
            what: "attention target",
            expected: vec![n, m],
            got: w.shape().to_vec(),
        });
    }
    Ok(())
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;
    use bipose_tensor::Graph;

    fn w() -> Array {
        Array::from_shape_vec(vec![2, 3], vec![1.0, 0.5, 0.5, 0.0, 0.2, 0.6]).unwrap()
    }

    #[test]
    fn row_distribution_sums_to_one_and_sharpens() {
        let p = row_distribution(&w(), 1.0).unwrap();
        assert!((p[[0, 0]] - 0.5).abs() < 1e-6 && (p[[1, 2]] - 0.75).abs() < 1e-6);
        let q = row_distribution(&w(), 2.0).unwrap();
        assert!((q[[0, 0]] - 1.0 / 1.5).abs() < 1e-6);
        for r in q.outer_iter() {
            assert!((r.sum() - 1.0).abs() < 1e-6);
        }
        let z = row_distribution(&Array::zeros(vec![1, 4]), 1.0).unwrap();
        assert!(z.iter().all(|&v| (v - 0.25).abs() < 1e-7));
    }

    #[test]
    fn kl_is_zero_at_the_target_and_positive_elsewhere() {
        let p = row_distribution(&w(), 1.0).unwrap();
        let g = Graph::new();
        // logits = log P (+ a per-row constant) give softmax rows equal to P.
        let logits = p.mapv(|v| (v.max(1e-30)).ln() + 3.0);
        let l = attention_kl(g.constant(logits), &p).unwrap();
        assert!(l.item().unwrap().abs() < 1e-5, "{}", l.item().unwrap());
        let flat = attention_kl(g.constant(Array::zeros(vec![2, 3])), &p).unwrap();
        assert!(flat.item().unwrap() > 0.05);
    }

    #[test]
    fn kl_gradient_moves_the_logits_towards_the_target() {
        let p = row_distribution(&w(), 1.0).unwrap();
        let g = Graph::new();
        let x = g.variable(Array::zeros(vec![2, 3]));
        let l = attention_kl(x, &p).unwrap();
        let grads = g.backward(l).unwrap();
        let gx = grads.get(x).unwrap();
        // ∂/∂logit_ij = (softmax_ij − P_ij) / N.
        for i in 0..2 {
            for j in 0..3 {
                let want = (1.0 / 3.0 - p[[i, j]]) / 2.0;
                assert!((gx[[i, j]] - want).abs() < 1e-6, "{i} {j}");
            }
        }
    }
}
