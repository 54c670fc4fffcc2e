//! A stack of pointwise Conv1d layers with ReLU between them:
//! `h₀ = X`, `hₖ = relu(hₖ₋₁·Wₖᵀ + bₖ)`, the last layer optionally without ReLU.
//! Layer `k` is named `<prefix>.<k>` (`mlp.0.weight`, `mlp.1.bias`, ...).

use crate::error::{NnError, Result};
use crate::fwd::Fwd;
use crate::linear::{Linear, LinearConfig};
use bipose_tensor::{Var, VarBuilder};
use serde::{Deserialize, Serialize};

/// Sizes of an MLP: `dims = [in, h₁, …, out]`.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct MlpConfig {
    /// Channel sizes, input first; at least two entries.
    pub dims: Vec<usize>,
    /// Whether the last layer is followed by a ReLU too.
    pub relu_last: bool,
}

impl MlpConfig {
    /// An MLP over `dims` with ReLU after every layer but the last.
    pub fn new(dims: &[usize]) -> Self {
        Self {
            dims: dims.to_vec(),
            relu_last: false,
        }
    }

    /// Sets whether the last layer has a ReLU.
    pub fn with_relu_last(mut self, on: bool) -> Self {
        self.relu_last = on;
        self
    }

    /// Number of scalars the MLP registers.
    pub fn num_params(&self) -> usize {
        self.dims
            .windows(2)
            .map(|w| LinearConfig::new(w[0], w[1]).num_params())
            .sum()
    }

    /// Registers layers `0 … len−2` under the builder's prefix.
    pub fn init(&self, mut vb: VarBuilder<'_>) -> Result<Mlp> {
        if self.dims.len() < 2 {
            return Err(NnError::Config {
                key: format!("{}.dims", vb.prefix()),
                detail: format!("an MLP needs at least 2 sizes, got {:?}", self.dims),
            });
        }
        let mut layers = Vec::with_capacity(self.dims.len() - 1);
        for (k, w) in self.dims.windows(2).enumerate() {
            layers.push(LinearConfig::new(w[0], w[1]).init(vb.pp(&k.to_string()))?);
        }
        Ok(Mlp {
            layers,
            relu_last: self.relu_last,
        })
    }
}

/// A stack of pointwise Conv1d layers.
#[derive(Debug, Clone)]
pub struct Mlp {
    /// The layers, input first.
    pub layers: Vec<Linear>,
    /// Whether the last layer is followed by a ReLU.
    pub relu_last: bool,
}

impl Mlp {
    /// Applies the stack.
    ///
    /// # Shapes
    /// - `x`: `[N, dims[0]]` → `[N, dims[last]]`
    pub fn forward<'g>(&self, f: &Fwd<'g>, x: Var<'g>) -> Result<Var<'g>> {
        let mut h = x;
        let last = self.layers.len().saturating_sub(1);
        for (k, layer) in self.layers.iter().enumerate() {
            h = if k < last || self.relu_last {
                layer.forward_relu(f, h)?
            } else {
                layer.forward(f, h)?
            };
        }
        Ok(h)
    }
}
