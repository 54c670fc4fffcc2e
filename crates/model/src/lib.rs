//! The bipose network (architecture.md §3), its losses (§4), the batched training step, the
//! estimation path (network with the per-object cache → pose step (§6) → optional registration),
//! and checkpoints.
//!
//! Entry points other crates call:
//! - [`ModelConfig::preset`] / [`ModelConfig::load`] → [`Network::new`] (parameters in a
//!   `bipose_tensor::ParamStore`);
//! - [`train_step()`] (a batch of samples → losses + summed gradients);
//! - [`ModelCache::build`] then [`Estimator::estimate`] (a sample → camera-frame pose, refined
//!   when asked, + timings) or [`infer()`] (the network's pose alone), in [`estimate`];
//! - [`checkpoint::save`] / [`checkpoint::load`].
#![deny(missing_docs)]

pub mod checkpoint;
pub mod config;
pub mod error;
pub mod estimate;
pub mod flops;
pub mod heads;
pub mod losses;
pub mod network;
pub mod pose_step;
pub mod predictions;
pub mod quat;
pub mod synthetic;
pub mod targets;
pub mod train_step;

pub use config::ModelConfig;
pub use error::{ModelError, Result};
pub use estimate::{infer, Estimate, Estimator, InferTimings, Inference};
pub use losses::LossBreakdown;
pub use network::{ModelCache, ModelInput, ModelSide, Network, Outputs, SceneInput};
pub use pose_step::{pose_step, PoseStepOutcome};
pub use predictions::Predictions;
pub use train_step::{sample_grads, sample_loss, train_step, StepOutcome, StepTimings, TrainItem};
