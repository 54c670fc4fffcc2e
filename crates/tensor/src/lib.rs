//! bipose-tensor: f32 tensors on ndarray storage with a reverse-mode autograd tape, the ops the
//! bipose network needs, Adam/AdamW, Kaiming-uniform initialisation and safetensors I/O.
//!
//! The maths of each op is stated in its module (`ops::*`). The tape is described in [`graph`].
//!
//! ```
//! use bipose_tensor::{seeded_rng, Graph, Init, ParamStore, VarBuilder, Array};
//! let mut store = ParamStore::new();
//! let mut rng = seeded_rng(0);
//! let mut vb = VarBuilder::new(&mut store, &mut rng);
//! let w = vb.get("w", &[3, 2], Init::KaimingUniform { fan_in: 2 }).unwrap();
//! let g = Graph::new();
//! let x = g.constant(Array::ones(vec![4, 2]));
//! let y = x.linear(g.param(&store, w), None).unwrap(); // [4, 3]
//! let grads = g.backward(y.sum_all()).unwrap();
//! assert_eq!(grads.params().get(w).unwrap().shape(), &[3, 2]);
//! ```
#![deny(missing_docs)]

pub mod accumulate;
pub mod adam;
pub mod error;
pub mod gemm;
pub mod graph;
pub mod init;
pub mod malloc;
pub mod ops;
pub mod par;
pub mod param_grads;
pub mod profile;
pub mod safetensors_io;
pub mod schedule;
pub mod store;

/// The storage type of every tensor value.
pub type Array = ndarray::ArrayD<f32>;

pub use accumulate::GradAccumulator;
pub use adam::{Adam, AdamConfig};
pub use error::{Result, TensorError};
pub use graph::{Grads, Graph, Var};
pub use init::{seeded_rng, Init, VarBuilder};
pub use ops::conv2d::Conv2dParams;
pub use ops::matmul::linear_cols_multi;
pub use ops::shape::concat;
pub use param_grads::ParamGrads;
pub use schedule::StepSchedule;
pub use store::{ParamId, ParamStore};
