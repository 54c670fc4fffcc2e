//! The prediction heads: `in → h₁ → h₂ → h₃ → num_obj·k` pointwise layers with ReLU between and an
//! object-specific last layer (BiCo-Net): for the object of class `c` only rows `[c·k, (c+1)·k)` of
//! the last weight and bias are used, `y = relu(h₃)·W₄[c·k..(c+1)·k]ᵀ + b₄[c·k..(c+1)·k]`.
//!
//! The first layer takes a channel concatenation of per-point blocks and broadcast vectors; it is
//! computed per block ([`bipose_nn::split_linear`]) so that the broadcast vectors cost one row.

use crate::error::{ModelError, Result};
use bipose_nn::{Fwd, Input, Linear, LinearConfig};
use bipose_tensor::{Var, VarBuilder};

/// Sizes of a head.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct HeadConfig {
    /// Input channels of the first layer.
    pub in_dim: usize,
    /// Hidden widths.
    pub hidden: [usize; 3],
    /// Outputs per point and object.
    pub k: usize,
    /// Number of object classes.
    pub num_obj: usize,
}

impl HeadConfig {
    fn dims(&self) -> [(usize, usize); 4] {
        let [a, b, c] = self.hidden;
        [(self.in_dim, a), (a, b), (b, c), (c, self.num_obj * self.k)]
    }

    /// Number of scalars the head registers.
    pub fn num_params(&self) -> usize {
        self.dims()
            .iter()
            .map(|&(i, o)| LinearConfig::new(i, o).num_params())
            .sum()
    }

    /// Multiply-adds per point, with `per_point_in` of the `in_dim` input channels per point (the
    /// rest are broadcast and cost one row per sample); only the object's `k` outputs counted.
    pub fn macs_per_point(&self, per_point_in: usize) -> usize {
        let [a, b, c] = self.hidden;
        per_point_in * a + a * b + b * c + c * self.k
    }

    /// Registers `l1 … l4` under the builder's prefix.
    pub fn init(&self, mut vb: VarBuilder<'_>) -> Result<Head> {
        let d = self.dims();
        if d.iter().any(|&(i, o)| i == 0 || o == 0) {
            return Err(ModelError::Config {
                key: format!("{}.sizes", vb.prefix()),
                detail: format!("all sizes must be positive, got {self:?}"),
            });
        }
        Ok(Head {
            l1: LinearConfig::new(d[0].0, d[0].1).init(vb.pp("l1"))?,
            l2: LinearConfig::new(d[1].0, d[1].1).init(vb.pp("l2"))?,
            l3: LinearConfig::new(d[2].0, d[2].1).init(vb.pp("l3"))?,
            l4: LinearConfig::new(d[3].0, d[3].1).init(vb.pp("l4"))?,
            cfg: *self,
        })
    }
}

/// A head.
#[derive(Debug, Clone)]
pub struct Head {
    /// First layer (on the concatenated input).
    pub l1: Linear,
    /// Second layer.
    pub l2: Linear,
    /// Third layer.
    pub l3: Linear,
    /// Object-specific output layer (`num_obj·k` outputs).
    pub l4: Linear,
    /// The sizes.
    pub cfg: HeadConfig,
}

impl Head {
    /// The first layer's activation `relu(l1(parts))` from the input blocks, fast (one node with
    /// the ReLU fused) or paper-literal.
    ///
    /// # Shapes
    /// - `parts`: blocks adding up to `in_dim` channels, `n` = N → `[N, h₁]`
    pub fn first<'g>(
        &self,
        f: &Fwd<'g>,
        n: usize,
        parts: &[Input<'g>],
        broadcast_as_bias: bool,
    ) -> Result<Var<'g>> {
        if broadcast_as_bias {
            Ok(self.l1.forward_parts_relu(f, parts)?)
        } else {
            Ok(self.l1.forward_concat(f, n, parts)?.relu())
        }
    }

    /// The rest of the head after the first layer's activation ([`Head::first`]), for class `cls`.
    ///
    /// # Shapes
    /// - `h1`: `[N, h₁]` → `[N, k]`
    pub fn finish<'g>(&self, f: &Fwd<'g>, h1: Var<'g>, cls: usize) -> Result<Var<'g>> {
        let k = self.cfg.k;
        if cls >= self.cfg.num_obj {
            return Err(ModelError::Input {
                field: "class",
                expected: format!("< {}", self.cfg.num_obj),
                got: cls.to_string(),
            });
        }
        let h = self.l2.forward_relu(f, h1)?; // [N, h₂]
        let h = self.l3.forward_relu(f, h)?; // [N, h₃]
        let w = f.param(self.l4.weight).slice(0, cls * k, (cls + 1) * k)?; // [k, h₃]
        let b = match self.l4.bias {
            Some(b) => Some(f.param(b).slice(0, cls * k, (cls + 1) * k)?), // [k]
            None => None,
        };
        Ok(h.linear(w, b)?) // [N, k]
    }
}
