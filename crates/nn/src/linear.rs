//! The pointwise Conv1d (a linear map shared by every point): `Y = X·Wᵀ + b`.
//!
//! `X` is `[N, in]` (one row per point), `W` is `[out, in]` (PyTorch layout) and `b` is `[out]`, so a
//! checkpoint of a `Conv1d(in, out, kernel_size = 1)` maps onto it weight for weight.
//!
//! ```
//! use bipose_nn::{Fwd, LinearConfig};
//! use bipose_tensor::{seeded_rng, Graph, ParamStore, VarBuilder};
//! let mut store = ParamStore::new();
//! let mut rng = seeded_rng(0);
//! let mut vb = VarBuilder::new(&mut store, &mut rng);
//! let layer = LinearConfig::new(6, 4).init(vb.pp("geo1")).unwrap();
//! assert!(store.id("geo1.weight").is_some() && store.id("geo1.bias").is_some());
//! let g = Graph::no_grad();
//! let f = Fwd::new(&g, &store);
//! let x = g.constant(ndarray::ArrayD::zeros(vec![10, 6]));
//! // A zero input gives the bias on every row: [10, 4].
//! assert_eq!(layer.forward(&f, x).unwrap().shape(), vec![10, 4]);
//! ```

use crate::error::{NnError, Result};
use crate::fwd::Fwd;
use crate::init::torch_default;
use bipose_tensor::{ParamId, Var, VarBuilder};
use serde::{Deserialize, Serialize};

/// Sizes of a pointwise Conv1d.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct LinearConfig {
    /// Input channels.
    pub in_dim: usize,
    /// Output channels.
    pub out_dim: usize,
    /// Whether the layer has a bias.
    pub bias: bool,
}

impl LinearConfig {
    /// A layer `in_dim → out_dim` with bias.
    pub fn new(in_dim: usize, out_dim: usize) -> Self {
        Self {
            in_dim,
            out_dim,
            bias: true,
        }
    }

    /// Sets whether the layer has a bias.
    pub fn with_bias(mut self, bias: bool) -> Self {
        self.bias = bias;
        self
    }

    /// Number of scalars the layer registers.
    pub fn num_params(&self) -> usize {
        self.in_dim * self.out_dim + if self.bias { self.out_dim } else { 0 }
    }

    /// Registers `weight [out, in]` and `bias [out]` under the builder's prefix
    /// (PyTorch default initialisation, see [`crate::init`]).
    pub fn init(&self, mut vb: VarBuilder<'_>) -> Result<Linear> {
        if self.in_dim == 0 || self.out_dim == 0 {
            return Err(NnError::Config {
                key: format!("{}.dims", vb.prefix()),
                detail: format!(
                    "linear sizes must be positive, got {} → {}",
                    self.in_dim, self.out_dim
                ),
            });
        }
        let weight = vb.get(
            "weight",
            &[self.out_dim, self.in_dim],
            torch_default(self.in_dim),
        )?;
        let bias = if self.bias {
            Some(vb.get("bias", &[self.out_dim], torch_default(self.in_dim))?)
        } else {
            None
        };
        Ok(Linear {
            weight,
            bias,
            in_dim: self.in_dim,
            out_dim: self.out_dim,
        })
    }
}

/// A pointwise Conv1d layer.
#[derive(Debug, Clone)]
pub struct Linear {
    /// `[out, in]`.
    pub weight: ParamId,
    /// `[out]`, when the layer has one.
    pub bias: Option<ParamId>,
    /// Input channels.
    pub in_dim: usize,
    /// Output channels.
    pub out_dim: usize,
}

impl Linear {
    /// `X·Wᵀ + b`.
    ///
    /// # Shapes
    /// - `x`: `[N, in]` → `[N, out]`
    pub fn forward<'g>(&self, f: &Fwd<'g>, x: Var<'g>) -> Result<Var<'g>> {
        self.check_input(&x)?;
        let w = f.param(self.weight);
        let b = self.bias.map(|b| f.param(b));
        Ok(x.linear(w, b)?)
    }

    /// Errors unless `x` is `[N, in]`.
    fn check_input(&self, x: &Var<'_>) -> Result<()> {
        let shape = x.shape();
        if shape.len() != 2 || shape[1] != self.in_dim {
            return Err(NnError::Shape {
                layer: "linear".into(),
                expected: format!("[N, {}]", self.in_dim),
                got: shape,
            });
        }
        Ok(())
    }

    /// `relu(X·Wᵀ + b)`.
    ///
    /// # Shapes
    /// - `x`: `[N, in]` → `[N, out]`
    pub fn forward_relu<'g>(&self, f: &Fwd<'g>, x: Var<'g>) -> Result<Var<'g>> {
        self.check_input(&x)?;
        let w = f.param(self.weight);
        let b = self.bias.map(|b| f.param(b));
        Ok(x.linear_relu(w, b)?) // one fused node (see `Var::linear_relu`)
    }
}
