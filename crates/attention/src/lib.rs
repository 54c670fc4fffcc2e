//! Point-wise attention between the scene and the model point sets, supervised by the PPF target.
//!
//! - [`psn`]: the pseudo-siamese network (two branches with the same layout and separate weights)
//!   producing L2-normalised per-point features `F_sa` (scene) and `F_ma` (model);
//! - [`attention_map`]: `M = softmax_rows(F_sa·F_maᵀ / τ)` with τ fixed or learnable;
//! - [`gccn`]: the GCCN-style variant, the attention computed from the encoders' own features;
//! - [`invariant`]: rotation-invariant point descriptors, an optional PSN input (ours);
//! - [`loss`]: `L_att = mean (M − W)²` (paper) or the row KL divergence against the PPF target `W`.
#![deny(missing_docs)]

pub mod attention_map;
pub mod error;
pub mod gccn;
pub mod invariant;
pub mod loss;
pub mod psn;

pub use attention_map::{AttentionMap, AttentionMapConfig, Temperature};
pub use error::{AttentionError, Result};
pub use gccn::gccn_features;
pub use invariant::{cloud_diameter, invariant_features, PsnInput, INVARIANT_DIM};
pub use loss::{attention_kl, attention_loss, check_target, row_distribution, AttentionLoss};
pub use psn::{Psn, PsnBranch, PsnConfig, PsnLocal};
