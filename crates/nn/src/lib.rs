//! Point-net layers for bipose: the pointwise Conv1d ([`linear`]), MLP stacks ([`mlp`]), the PointNet
//! encoder with dense colour fusion ([`pointnet`]), ConvNeXt blocks ([`convnext`]) and the colour CNN
//! with its decoder ([`colour_cnn`]), plus the per-point gather of the colour embedding ([`gather`]).
//!
//! Every layer follows one pattern: an `XConfig` with the sizes, whose
//! `init(&self, vb.pp("name"))` registers the parameters under hierarchical names
//! (`scene_encoder.geo1.weight`) in a [`bipose_tensor::ParamStore`] and returns the layer, whose
//! `forward(&self, &Fwd, ..)` records the computation on a [`bipose_tensor::Graph`].
//!
//! Point sets are stored as rows: a set of N points with C channels is a `[N, C]` matrix, so a 1×1
//! Conv1d is `X·Wᵀ + b` with `W` in PyTorch's `[out, in]` layout.
#![deny(missing_docs)]

pub mod colour_cnn;
pub mod convnext;
pub mod error;
pub mod fwd;
pub mod gather;
pub mod init;
pub mod linear;
pub mod mlp;
pub mod pointnet;
pub mod split_linear;

pub use colour_cnn::{ColourCnn, ColourCnnConfig};
pub use convnext::{ConvNextBlock, ConvNextBlockConfig};
pub use error::{NnError, Result};
pub use fwd::Fwd;
pub use gather::gather_rows;
pub use linear::{Linear, LinearConfig};
pub use mlp::{Mlp, MlpConfig};
pub use pointnet::{PointNetFusion, PointNetFusionConfig};
pub use split_linear::Input;
