//! Gather of per-pixel features at the points' pixels.
//!
//! A feature map `[1, C, H, W]` is flattened to `[C, H·W]`; point `i` with flat pixel index
//! `choose[i] = v·W + u` takes column `choose[i]`: `emb[i, c] = map[c, choose[i]]`. The gradient is
//! the scatter-add of the point gradients back onto their pixels.

use crate::error::{NnError, Result};
use bipose_tensor::Var;

/// Gathers the feature vector of every point's pixel.
///
/// # Shapes
/// - `map`: `[1, C, H, W]`, `choose`: `N` flat indices in `0..H·W` → `[N, C]`
pub fn gather_rows<'g>(map: Var<'g>, choose: &[usize]) -> Result<Var<'g>> {
    let s = map.shape();
    if s.len() != 4 || s[0] != 1 {
        return Err(NnError::Shape {
            layer: "gather".into(),
            expected: "[1, C, H, W]".into(),
            got: s,
        });
    }
    let (c, hw) = (s[1], s[2] * s[3]);
    if let Some(&bad) = choose.iter().find(|&&i| i >= hw) {
        return Err(NnError::Index {
            index: bad,
            len: hw,
        });
    }
    let flat = map.reshape(&[c, hw])?; // [C, H·W]
    let picked = flat.index_select(1, choose)?; // [C, N]
    Ok(picked.transpose(0, 1)?) // [N, C]
}
