//! The bipose network (architecture.md §3), its losses (§4), the batched training step, inference
//! with the per-object cache and the pose step (§6), and checkpoints.
//!
//! Entry points other crates call:
//! - [`ModelConfig::preset`] / [`ModelConfig::load`] → [`Network::new`] (parameters in a
//!   `bipose_tensor::ParamStore`);
//! - [`train_step()`] (a batch of samples → losses + summed gradients);
//! - [`ModelCache::build`] then [`infer()`] (a sample → camera-frame pose + timings);
//! - [`checkpoint::save`] / [`checkpoint::load`].

pub mod checkpoint;
pub mod config;
pub mod error;
pub mod flops;
pub mod heads;
pub mod inference;
pub mod losses;
pub mod network;
pub mod pose_step;
pub mod quat;
pub mod synthetic;
pub mod targets;
pub mod train_step;

pub use config::ModelConfig;
pub use error::{ModelError, Result};
pub use inference::{infer, InferTimings, Inference, Predictions};
pub use losses::LossBreakdown;
pub use network::{ModelCache, ModelInput, ModelSide, Network, Outputs, SceneInput};
pub use pose_step::{pose_step, PoseStepOutcome};
pub use train_step::{sample_grads, sample_loss, train_step, StepOutcome, StepTimings, TrainItem};
