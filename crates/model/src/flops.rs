//! Analytic multiply-add counts of the network, from the layer sizes (FLOPs = 2 × MACs).
//!
//! Only the matrix products and convolutions are counted (element-wise ops, norms, softmax and
//! upsampling are a few percent). Broadcast vectors are counted once per sample (the network
//! computes them as per-sample biases), and for the object-specific last layer only the object's
//! `k` outputs. The backward pass of a product costs two products, so training ≈ 3 × forward.

use crate::config::{AttentionMode, AttentionSource, ModelConfig};
use crate::heads::HeadConfig;

/// Multiply-adds of one sample.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct MacCount {
    /// The colour CNN.
    pub cnn: usize,
    /// Scene encoder, scene PSN branch, the scene globals.
    pub scene: usize,
    /// Model encoder, `g2`, model PSN branch, the `F_m` columns of the model→scene head
    /// (scene-independent, cached per object at inference).
    pub model_side: usize,
    /// The attention map and the weighted attention features.
    pub attention: usize,
    /// The heads (without the cached `F_m` columns).
    pub heads: usize,
}

impl MacCount {
    /// Counts for a config.
    pub fn of(cfg: &ModelConfig) -> Self {
        let n = cfg.n_points;
        let g = &cfg.global;
        let (fs, fm) = (cfg.scene_encoder.out, cfg.model_encoder.out);
        let glob = |d: usize, w: [usize; 2]| n * (d * w[0] + w[0] * w[1]);
        let psn = if cfg.attention.source == AttentionSource::Psn {
            cfg.attention.psn.macs_branch(n)
        } else {
            0
        };
        let cnn = cfg.cnn.macs_at(cfg.crop_size, n);
        let scene = cfg.scene_encoder.macs_per_sample(n) + glob(fs, g.g1) + glob(fs, g.gp) + psn;
        let h1 = cfg.heads.hidden[0];
        let model_side = cfg.model_encoder.macs_per_sample(n) + glob(fm, g.g2) + psn + n * fm * h1;
        let att = cfg.has_attention();
        let attention = if att {
            let p = if cfg.attention.source == AttentionSource::Psn {
                cfg.attention.psn.out
            } else {
                fs
            };
            n * n * p
                + match cfg.attention.mode {
                    AttentionMode::Rows => 0,
                    AttentionMode::Weighted => n * n * (6 + fm) + n * n * (6 + fs),
                }
        } else {
            0
        };
        let (i_s, i_r, i_m) = cfg.head_inputs();
        let hc = |in_dim, k| HeadConfig {
            in_dim,
            hidden: cfg.heads.hidden,
            k,
            num_obj: cfg.num_obj(),
        };
        let a_s_m = if att && cfg.attention.for_matching {
            cfg.attention_width_scene()
        } else {
            0
        };
        let a_s_r = if att && cfg.attention.for_regression {
            cfg.attention_width_scene()
        } else {
            0
        };
        let a_m = if att && cfg.attention.for_matching {
            cfg.attention_width_model()
        } else {
            0
        };
        let heads = n * hc(i_s, 6).macs_per_point(fs + a_s_m)
            + g.g1[1] * h1
            + n * hc(i_r, cfg.heads.rotation.width() + 3).macs_per_point(fs + a_s_r)
            + (g.g2[1] + g.gp[1]) * h1
            + n * hc(i_m, 6).macs_per_point(a_m)
            + g.gp[1] * h1;
        Self {
            cnn,
            scene,
            model_side,
            attention,
            heads,
        }
    }

    /// All multiply-adds of a full forward pass.
    pub fn forward_total(&self) -> usize {
        self.cnn + self.scene + self.model_side + self.attention + self.heads
    }

    /// Multiply-adds of an inference forward pass with the per-object cache.
    pub fn inference(&self) -> usize {
        self.forward_total() - self.model_side
    }

    /// FLOPs of a full forward pass.
    pub fn forward_flops(&self) -> f64 {
        2.0 * self.forward_total() as f64
    }

    /// FLOPs of a cached inference forward pass.
    pub fn inference_flops(&self) -> f64 {
        2.0 * self.inference() as f64
    }

    /// FLOPs of one training sample (forward + backward ≈ 3 × forward).
    pub fn training_flops(&self) -> f64 {
        3.0 * self.forward_flops()
    }
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;

    #[test]
    fn paper_counts_are_in_the_expected_range() {
        let c = MacCount::of(&ModelConfig::paper());
        // Scene encoder alone: 1000 · (6·64 + 32·64 + 2·64·128 + 2·128·512 + 512·1024 + 384·512) + 1024·512.
        let enc = 1000 * (6 * 64 + 32 * 64 + 2 * 64 * 128 + 2 * 128 * 512 + 512 * 1024 + 384 * 512)
            + 1024 * 512;
        assert_eq!(
            ModelConfig::paper().scene_encoder.macs_per_sample(1000),
            enc
        );
        let gf = c.forward_flops() / 1e9;
        // Below the ≈ 40 GFLOP per sample of the naive concatenation, but well above 10.
        assert!(gf > 10.0 && gf < 40.0, "{gf} GFLOP");
        assert!(c.inference() < c.forward_total());
    }
}
