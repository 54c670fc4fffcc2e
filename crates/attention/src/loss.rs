//! The attention loss `L_att = mean_{i,j} (M_ij − W_ij)²` against the PPF target `W`
//! (paper eq. 5). `W` is computed outside the graph (crate `bipose-ppf`) and enters as a constant.

use crate::error::{AttentionError, Result};
use bipose_tensor::{Array, Var};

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
