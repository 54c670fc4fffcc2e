//! The colour CNN (ConvNeXt-style encoder with a small decoder) producing a per-pixel embedding.
//!
//! For a crop `[1, 3, S, S]` (S divisible by 8):
//! - stem: conv 4×4 stride 4 (3 → c₁) + LayerNorm → `[c₁, S/4, S/4]`; stage 1: ConvNeXt blocks at c₁;
//! - downsample: LayerNorm + conv 2×2 stride 2 (c₁ → c₂) → `[c₂, S/8, S/8]`; stage 2: blocks at c₂;
//! - decoder: bilinear upsample ×2, concatenation with stage 1 (`c₂ + c₁`), conv 3×3 → c₁, GELU,
//!   bilinear upsample ×4, conv 3×3 c₁ → E (no activation) → `[1, E, S, S]`.
//!
//! Paper sizes: c₁ = 64, c₂ = 128, two blocks per stage, E = 32.
//!
//! Only the N points' pixels of the embedding are used, so [`ColourCnn::forward_at`] evaluates the
//! last 3×3 convolution at those pixels only: with `U` the upsampled map (zero outside) and
//! `W` the `[E, c₁, 3, 3]` kernel, `emb[i, e] = b_e + Σ_{c,ky,kx} W[e,c,ky,kx]·U[c, v_i+ky−1, u_i+kx−1]`,
//! i.e. a `[N, 9·c₁]` gather of the 3×3 neighbourhoods times the reshaped kernel. It equals
//! gathering the full map ([`ColourCnn::forward`] then [`crate::gather_rows`]) at `N/S²` of the cost.

use crate::convnext::{channel_layer_norm, ConvNextBlock, ConvNextBlockConfig};
use crate::error::{NnError, Result};
use crate::fwd::Fwd;
use crate::init::torch_default;
use bipose_tensor::{concat, Conv2dParams, Init, ParamId, Var, VarBuilder};
use serde::{Deserialize, Serialize};

/// Sizes of the colour CNN.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ColourCnnConfig {
    /// Stage 1 channels (64).
    pub c1: usize,
    /// Stage 2 channels (128).
    pub c2: usize,
    /// ConvNeXt blocks per stage (2).
    pub blocks: usize,
    /// Output embedding channels (32).
    pub emb: usize,
    /// ConvNeXt pixelwise expansion (4).
    pub expansion: usize,
    /// Depthwise kernel (7).
    pub kernel: usize,
    /// Initial layer scale γ (1e-6).
    pub layer_scale_init: f32,
    /// `align_corners` of the decoder's bilinear upsampling [choice: false].
    pub align_corners: bool,
}

impl ColourCnnConfig {
    /// The paper's sizes: 64 / 128 channels, 2 blocks per stage, 32-channel embedding.
    pub fn paper() -> Self {
        Self {
            c1: 64,
            c2: 128,
            blocks: 2,
            emb: 32,
            expansion: 4,
            kernel: 7,
            layer_scale_init: 1e-6,
            align_corners: false,
        }
    }

    fn block(&self, c: usize) -> ConvNextBlockConfig {
        ConvNextBlockConfig {
            channels: c,
            expansion: self.expansion,
            kernel: self.kernel,
            layer_scale_init: self.layer_scale_init,
        }
    }

    /// Number of scalars the CNN registers.
    pub fn num_params(&self) -> usize {
        let (c1, c2, e) = (self.c1, self.c2, self.emb);
        (3 * 16 * c1 + c1) + 2 * c1 // stem + stem_norm
            + self.blocks * self.block(c1).num_params()
            + 2 * c1 + (c1 * 4 * c2 + c2) // down_norm + down
            + self.blocks * self.block(c2).num_params()
            + ((c1 + c2) * 9 * c1 + c1) // dec1
            + (c1 * 9 * e + e) // dec2
    }

    /// Multiply-adds of one forward pass on an `s×s` crop (upsampling and norms not counted).
    pub fn macs(&self, s: usize) -> usize {
        let (c1, c2, e) = (self.c1, self.c2, self.emb);
        let (s4, s8) = (s / 4, s / 8);
        s4 * s4 * 3 * 16 * c1
            + self.blocks * self.block(c1).macs(s4, s4)
            + s8 * s8 * c1 * 4 * c2
            + self.blocks * self.block(c2).macs(s8, s8)
            + s4 * s4 * (c1 + c2) * 9 * c1
            + s * s * c1 * 9 * e
    }

    /// Multiply-adds with the last convolution evaluated at `n` pixels only
    /// ([`ColourCnn::forward_at`]).
    pub fn macs_at(&self, s: usize, n: usize) -> usize {
        self.macs(s) - s * s * self.c1 * 9 * self.emb + n * self.c1 * 9 * self.emb
    }

    /// Registers `stem, stem_norm, stage1.<k>, down_norm, down, stage2.<k>, dec1, dec2`.
    pub fn init(&self, mut vb: VarBuilder<'_>) -> Result<ColourCnn> {
        if self.c1 == 0 || self.c2 == 0 || self.emb == 0 {
            return Err(NnError::Config {
                key: format!("{}.channels", vb.prefix()),
                detail: format!("must be positive, got {self:?}"),
            });
        }
        let conv = |vb: &mut VarBuilder<'_>,
                    name: &str,
                    o: usize,
                    i: usize,
                    k: usize|
         -> Result<(ParamId, ParamId)> {
            let mut v = vb.pp(name);
            let w = v.get("weight", &[o, i, k, k], torch_default(i * k * k))?;
            let b = v.get("bias", &[o], torch_default(i * k * k))?;
            Ok((w, b))
        };
        let norm = |vb: &mut VarBuilder<'_>, name: &str, c: usize| -> Result<(ParamId, ParamId)> {
            let mut v = vb.pp(name);
            Ok((
                v.get("weight", &[c], Init::Ones)?,
                v.get("bias", &[c], Init::Zeros)?,
            ))
        };
        let stem = conv(&mut vb, "stem", self.c1, 3, 4)?;
        let stem_norm = norm(&mut vb, "stem_norm", self.c1)?;
        let mut stage1 = Vec::new();
        {
            let mut sv = vb.pp("stage1");
            for k in 0..self.blocks {
                stage1.push(self.block(self.c1).init(sv.pp(&k.to_string()))?);
            }
        }
        let down_norm = norm(&mut vb, "down_norm", self.c1)?;
        let down = conv(&mut vb, "down", self.c2, self.c1, 2)?;
        let mut stage2 = Vec::new();
        {
            let mut sv = vb.pp("stage2");
            for k in 0..self.blocks {
                stage2.push(self.block(self.c2).init(sv.pp(&k.to_string()))?);
            }
        }
        let dec1 = conv(&mut vb, "dec1", self.c1, self.c1 + self.c2, 3)?;
        let dec2 = conv(&mut vb, "dec2", self.emb, self.c1, 3)?;
        Ok(ColourCnn {
            stem,
            stem_norm,
            stage1,
            down_norm,
            down,
            stage2,
            dec1,
            dec2,
            cfg: *self,
        })
    }
}

/// The colour CNN.
#[derive(Debug, Clone)]
pub struct ColourCnn {
    /// Stem conv (weight, bias).
    pub stem: (ParamId, ParamId),
    /// Stem LayerNorm (weight, bias).
    pub stem_norm: (ParamId, ParamId),
    /// Stage 1 blocks.
    pub stage1: Vec<ConvNextBlock>,
    /// Downsampling LayerNorm.
    pub down_norm: (ParamId, ParamId),
    /// Downsampling conv.
    pub down: (ParamId, ParamId),
    /// Stage 2 blocks.
    pub stage2: Vec<ConvNextBlock>,
    /// Decoder conv 3×3 after the skip concatenation.
    pub dec1: (ParamId, ParamId),
    /// Decoder output conv 3×3.
    pub dec2: (ParamId, ParamId),
    /// The sizes.
    pub cfg: ColourCnnConfig,
}

impl ColourCnn {
    /// The per-pixel embedding of a crop.
    ///
    /// # Shapes
    /// - `rgb`: `[1, 3, S, S]`, S divisible by 8 → `[1, E, S, S]`
    pub fn forward<'g>(&self, f: &Fwd<'g>, rgb: Var<'g>) -> Result<Var<'g>> {
        let x = self.trunk(f, rgb)?; // [1, c1, S, S]
        Ok(x.conv2d(
            f.param(self.dec2.0),
            Some(f.param(self.dec2.1)),
            Conv2dParams {
                stride: 1,
                padding: 1,
                dilation: 1,
                groups: 1,
            },
        )?) // [1, E, S, S]
    }

    /// The embedding at the given flat pixels only (the last convolution evaluated there).
    ///
    /// # Shapes
    /// - `rgb`: `[1, 3, S, S]`, `choose`: N flat indices `v·S + u` → `[N, E]`
    pub fn forward_at<'g>(&self, f: &Fwd<'g>, rgb: Var<'g>, choose: &[usize]) -> Result<Var<'g>> {
        let x = self.trunk(f, rgb)?; // [1, c1, H, W]
        let s = x.shape();
        let (c, h, w) = (s[1], s[2], s[3]);
        let hw = h * w;
        if let Some(&bad) = choose.iter().find(|&&i| i >= hw) {
            return Err(NnError::Index {
                index: bad,
                len: hw,
            });
        }
        let n = choose.len();
        // Index hw stands for the convolution's zero padding; order (point, tap), tap = 3·ky + kx.
        let mut idx = Vec::with_capacity(9 * n);
        for &p in choose {
            for ky in 0..3usize {
                for kx in 0..3usize {
                    let (v, u) = (
                        (p / w) as isize + ky as isize - 1,
                        (p % w) as isize + kx as isize - 1,
                    );
                    idx.push(
                        if v >= 0 && u >= 0 && (v as usize) < h && (u as usize) < w {
                            v as usize * w + u as usize
                        } else {
                            hw
                        },
                    );
                }
            }
        }
        let flat = x.reshape(&[c, hw])?; // [c1, H·W]
        let nb = flat.gather_columns_t(&idx)?.reshape(&[n, 9 * c])?; // [N, 9·c1], column k·c1 + c
        let e = self.cfg.emb;
        let wk = f
            .param(self.dec2.0)
            .reshape(&[e, c, 9])?
            .permute(&[0, 2, 1])?
            .reshape(&[e, 9 * c])?; // [E, 9·c1]
        Ok(nb.linear(wk, Some(f.param(self.dec2.1)))?) // [N, E]
    }

    /// Everything up to the last convolution: the upsampled decoder map.
    ///
    /// # Shapes
    /// - `rgb`: `[1, 3, S, S]` → `[1, c1, S, S]`
    fn trunk<'g>(&self, f: &Fwd<'g>, rgb: Var<'g>) -> Result<Var<'g>> {
        let s = rgb.shape();
        if s.len() != 4
            || s[0] != 1
            || s[1] != 3
            || !s[2].is_multiple_of(8)
            || !s[3].is_multiple_of(8)
            || s[2] == 0
            || s[3] == 0
        {
            return Err(NnError::Shape {
                layer: "colour_cnn".into(),
                expected: "[1, 3, H, W] with H, W multiples of 8".into(),
                got: s,
            });
        }
        let (h, w) = (s[2], s[3]);
        let p = |stride: usize, padding: usize| Conv2dParams {
            stride,
            padding,
            dilation: 1,
            groups: 1,
        };
        let mut x = rgb.conv2d(f.param(self.stem.0), Some(f.param(self.stem.1)), p(4, 0))?; // [1, c1, S/4, S/4]
        x = channel_layer_norm(x, f.param(self.stem_norm.0), f.param(self.stem_norm.1))?;
        for b in &self.stage1 {
            x = b.forward(f, x)?;
        }
        let skip = x; // [1, c1, S/4, S/4]
        x = channel_layer_norm(x, f.param(self.down_norm.0), f.param(self.down_norm.1))?;
        x = x.conv2d(f.param(self.down.0), Some(f.param(self.down.1)), p(2, 0))?; // [1, c2, S/8, S/8]
        for b in &self.stage2 {
            x = b.forward(f, x)?;
        }
        x = x.upsample_bilinear(h / 4, w / 4, self.cfg.align_corners)?; // [1, c2, S/4, S/4]
        x = concat(&[x, skip], 1)?; // [1, c2 + c1, S/4, S/4]
        x = x
            .conv2d(f.param(self.dec1.0), Some(f.param(self.dec1.1)), p(1, 1))?
            .gelu(); // [1, c1, S/4, S/4]
        Ok(x.upsample_bilinear(h, w, self.cfg.align_corners)?) // [1, c1, S, S]
    }
}
