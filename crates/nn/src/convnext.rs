//! The ConvNeXt block: `y = x + γ ⊙ pw2(gelu(pw1(LN(dw7×7(x)))))`.
//!
//! `dw7×7` is a depthwise 7×7 convolution (padding 3, one filter per channel), `LN` a LayerNorm over
//! the channels of each pixel, `pw1`/`pw2` pixelwise linear maps `C → 4C → C` and `γ` a learnable
//! per-channel layer scale (initialised small, 1e-6 in ConvNeXt). The pixelwise part runs on the
//! feature map as a `[H·W, C]` matrix.

use crate::error::{NnError, Result};
use crate::fwd::Fwd;
use crate::init::torch_default;
use crate::linear::{Linear, LinearConfig};
use bipose_tensor::{Conv2dParams, Init, ParamId, Var, VarBuilder};
use serde::{Deserialize, Serialize};

/// LayerNorm epsilon used by the ConvNeXt layers.
pub const LN_EPS: f32 = 1e-6;

/// Sizes of one ConvNeXt block.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ConvNextBlockConfig {
    /// Channels.
    pub channels: usize,
    /// Expansion of the pixelwise MLP (4).
    pub expansion: usize,
    /// Depthwise kernel size (7).
    pub kernel: usize,
    /// Initial value of the layer scale γ (1e-6).
    pub layer_scale_init: f32,
}

impl ConvNextBlockConfig {
    /// The ConvNeXt defaults (expansion 4, kernel 7, γ = 1e-6) at `channels`.
    pub fn new(channels: usize) -> Self {
        Self {
            channels,
            expansion: 4,
            kernel: 7,
            layer_scale_init: 1e-6,
        }
    }

    /// Number of scalars the block registers.
    pub fn num_params(&self) -> usize {
        let c = self.channels;
        let h = c * self.expansion;
        c * self.kernel * self.kernel + c // depthwise
            + 2 * c // norm
            + LinearConfig::new(c, h).num_params()
            + LinearConfig::new(h, c).num_params()
            + c // gamma
    }

    /// Multiply-adds of one block on an `h×w` map.
    pub fn macs(&self, h: usize, w: usize) -> usize {
        let c = self.channels;
        h * w * (c * self.kernel * self.kernel + 2 * c * c * self.expansion)
    }

    /// Registers `dw, norm, pw1, pw2, gamma` under the builder's prefix.
    pub fn init(&self, mut vb: VarBuilder<'_>) -> Result<ConvNextBlock> {
        if self.channels == 0 || self.expansion == 0 || self.kernel.is_multiple_of(2) {
            return Err(NnError::Config {
                key: vb.prefix().to_string(),
                detail: format!(
                    "channels and expansion must be positive and the kernel odd, got {self:?}"
                ),
            });
        }
        let c = self.channels;
        let k = self.kernel;
        let (dw_w, dw_b) = {
            let mut dv = vb.pp("dw");
            let w = dv.get("weight", &[c, 1, k, k], torch_default(k * k))?;
            let b = dv.get("bias", &[c], torch_default(k * k))?;
            (w, b)
        };
        let (norm_w, norm_b) = {
            let mut nv = vb.pp("norm");
            (
                nv.get("weight", &[c], Init::Ones)?,
                nv.get("bias", &[c], Init::Zeros)?,
            )
        };
        let pw1 = LinearConfig::new(c, c * self.expansion).init(vb.pp("pw1"))?;
        let pw2 = LinearConfig::new(c * self.expansion, c).init(vb.pp("pw2"))?;
        let gamma = vb.get("gamma", &[c], Init::Const(self.layer_scale_init))?;
        Ok(ConvNextBlock {
            dw_w,
            dw_b,
            norm_w,
            norm_b,
            pw1,
            pw2,
            gamma,
            cfg: *self,
        })
    }
}

/// One ConvNeXt block.
#[derive(Debug, Clone)]
pub struct ConvNextBlock {
    /// Depthwise weight `[C, 1, k, k]`.
    pub dw_w: ParamId,
    /// Depthwise bias `[C]`.
    pub dw_b: ParamId,
    /// LayerNorm weight `[C]`.
    pub norm_w: ParamId,
    /// LayerNorm bias `[C]`.
    pub norm_b: ParamId,
    /// Pixelwise `C → 4C`.
    pub pw1: Linear,
    /// Pixelwise `4C → C`.
    pub pw2: Linear,
    /// Layer scale `[C]`.
    pub gamma: ParamId,
    /// The sizes.
    pub cfg: ConvNextBlockConfig,
}

impl ConvNextBlock {
    /// Applies the block.
    ///
    /// # Shapes
    /// - `x`: `[1, C, H, W]` → `[1, C, H, W]`
    pub fn forward<'g>(&self, f: &Fwd<'g>, x: Var<'g>) -> Result<Var<'g>> {
        let s = x.shape();
        if s.len() != 4 || s[0] != 1 || s[1] != self.cfg.channels {
            return Err(NnError::Shape {
                layer: "convnext block".into(),
                expected: format!("[1, {}, H, W]", self.cfg.channels),
                got: s,
            });
        }
        let (c, h, w) = (s[1], s[2], s[3]);
        let p = Conv2dParams {
            stride: 1,
            padding: self.cfg.kernel / 2,
            dilation: 1,
            groups: c,
        };
        let y = x.conv2d(f.param(self.dw_w), Some(f.param(self.dw_b)), p)?; // [1, C, H, W]
        let y = y.reshape(&[c, h * w])?.transpose(0, 1)?; // [H·W, C]
        let y = y.layer_norm(
            1,
            Some(f.param(self.norm_w)),
            Some(f.param(self.norm_b)),
            LN_EPS,
        )?;
        let y = self.pw1.forward(f, y)?.gelu(); // [H·W, 4C]
        let y = self.pw2.forward(f, y)?; // [H·W, C]
        let y = y.mul(f.param(self.gamma))?; // [H·W, C]
        let y = y.transpose(0, 1)?.reshape(&[1, c, h, w])?; // [1, C, H, W]
        Ok(x.add(y)?)
    }
}

/// LayerNorm over the channels of every pixel of a `[1, C, H, W]` map.
///
/// # Shapes
/// - `x`: `[1, C, H, W]`, `weight`, `bias`: `[C]` → `[1, C, H, W]`
pub fn channel_layer_norm<'g>(x: Var<'g>, weight: Var<'g>, bias: Var<'g>) -> Result<Var<'g>> {
    Ok(x.layer_norm(1, Some(weight), Some(bias), LN_EPS)?)
}
