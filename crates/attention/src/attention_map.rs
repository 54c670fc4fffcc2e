//! The attention map `M = softmax_rows(A·Bᵀ / τ)`: row i distributes scene point i over the model
//! points. With unit rows `A` and `B` the logits are cosine similarities in `[−1, 1]`.
//!
//! τ is either fixed (paper: 1) or learnable, parametrised as `log τ` (a `[1]` parameter named
//! `log_tau`, initialised at `ln(init)`) so it stays positive: `M = softmax_rows(A·Bᵀ · exp(−log τ))`.

use crate::error::{AttentionError, Result};
use bipose_nn::Fwd;
use bipose_tensor::{Init, ParamId, Var, VarBuilder};
use serde::{Deserialize, Serialize};

/// How the softmax temperature is chosen.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, tag = "kind", rename_all = "snake_case")]
pub enum Temperature {
    /// A constant τ (paper-literal: 1).
    Fixed {
        /// τ, positive.
        tau: f32,
    },
    /// A learnable τ, initial value `init` (0.1).
    Learnable {
        /// Initial τ, positive.
        init: f32,
    },
}

/// Configuration of the attention map.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct AttentionMapConfig {
    /// The temperature.
    pub temperature: Temperature,
}

impl AttentionMapConfig {
    /// Number of scalars registered (1 for a learnable τ, else 0).
    pub fn num_params(&self) -> usize {
        match self.temperature {
            Temperature::Fixed { .. } => 0,
            Temperature::Learnable { .. } => 1,
        }
    }

    /// Registers `log_tau` when τ is learnable.
    pub fn init(&self, mut vb: VarBuilder<'_>) -> Result<AttentionMap> {
        match self.temperature {
            Temperature::Fixed { tau } => {
                if !(tau.is_finite() && tau > 0.0) {
                    return Err(AttentionError::Config {
                        key: "temperature.tau".into(),
                        detail: format!("must be positive and finite, got {tau}"),
                    });
                }
                Ok(AttentionMap { log_tau: None, tau })
            }
            Temperature::Learnable { init } => {
                if !(init.is_finite() && init > 0.0) {
                    return Err(AttentionError::Config {
                        key: "temperature.init".into(),
                        detail: format!("must be positive and finite, got {init}"),
                    });
                }
                let id = vb.get("log_tau", &[1], Init::Const(init.ln()))?;
                Ok(AttentionMap {
                    log_tau: Some(id),
                    tau: init,
                })
            }
        }
    }
}

/// The attention map layer.
#[derive(Debug, Clone)]
pub struct AttentionMap {
    /// `log τ` `[1]` when τ is learnable.
    pub log_tau: Option<ParamId>,
    /// The fixed τ (the initial τ when learnable).
    pub tau: f32,
}

impl AttentionMap {
    /// `softmax_rows(A·Bᵀ / τ)`.
    ///
    /// # Shapes
    /// - `a`: `[N, C]`, `b`: `[M, C]` → `[N, M]`, rows summing to 1
    pub fn forward<'g>(&self, f: &Fwd<'g>, a: Var<'g>, b: Var<'g>) -> Result<Var<'g>> {
        Ok(self.logits(f, a, b)?.softmax(1)?) // [N, M]
    }

    /// The logits `A·Bᵀ / τ` before the row softmax (the KL attention loss takes their
    /// `log_softmax`, which is exact where `log(softmax)` would underflow).
    ///
    /// # Shapes
    /// - `a`: `[N, C]`, `b`: `[M, C]` → `[N, M]`
    pub fn logits<'g>(&self, f: &Fwd<'g>, a: Var<'g>, b: Var<'g>) -> Result<Var<'g>> {
        let (sa, sb) = (a.shape(), b.shape());
        if sa.len() != 2 || sb.len() != 2 || sa[1] != sb[1] {
            return Err(AttentionError::Shape {
                what: "attention features",
                expected: sa,
                got: sb,
            });
        }
        let logits = a.matmul(b.transpose(0, 1)?)?; // [N, M]
        let logits = match self.log_tau {
            Some(id) => logits.mul(f.param(id).neg().exp())?, // · 1/τ
            None => logits.mul_scalar(1.0 / self.tau),
        };
        Ok(logits)
    }
}
