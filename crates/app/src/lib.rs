//! The bipose application: what the `bipose` commands run, above the network core
//! (`bipose-model`), the readers (`bipose-data`), the generator (`bipose-synth`) and the metrics.
//!
//! | module | what |
//! |---|---|
//! | [`error`] | [`AppError`], the one error type of the application |
//! | [`overrides`] | `--set key.path=value` on JSON configs |
//! | [`dataset`] | the dataset part of a run config, root resolution, the sample source of training and validation |
//! | [`masks`] | predicted instance masks (`--masks`) of `bipose eval` and `bipose infer` |
//! | [`run_config`] | the run config of `bipose train` (network, dataset, schedule), validated |
//! | [`diagnostics`] | per-branch validation diagnostics of training (accuracy, correspondence errors, attention) |
//! | [`run_dir`] | the run folder: `run_config.json`, `metrics.jsonl`, `last/`, `best/` checkpoints |
//! | [`run_lock`] | one writer per run folder: the `RUN/.lock` file of `bipose train` |
//! | [`plot`] | pictures: accuracy curves, pose overlays |
//! | [`bop_ar`] | the BOP19 score (AR_VSD, AR_MSSD, AR_MSPD) with the rasteriser and dataset-depth adapters |
//! | [`recall_plot`] | `bop_recall.png`: BOP19 recall vs threshold (plotters) |
//! | [`learning_curve`] | `learning_curve.png` of a run: per-branch validation accuracy vs samples seen |
//! | [`sensor_fit_cmd`] | `bipose sensor-fit`: real depth against GT renders, the generator's depth noise fitted to it |
//! | [`export_samples`] | `bipose export-samples`: the training-sample stream as safetensors shards for `python -m bipose_torch.train` |
//! | [`train`], [`eval`], [`infer`], [`demo`] | the run loops of the commands; each estimates through `bipose_model::estimate` (network → pose step → optional registration) |
//!
//! Modules import downwards in this table only (no module imports one that imports it back).
#![deny(missing_docs)]

pub mod bop_ar;
pub mod dataset;
pub mod demo;
pub mod diagnostics;
pub mod error;
pub mod eval;
pub mod export_samples;
pub mod infer;
pub mod learning_curve;
pub mod masks;
pub mod overrides;
pub mod plot;
pub mod recall_plot;
pub mod run_config;
pub mod run_dir;
pub mod run_lock;
pub mod sensor_fit_cmd;
pub mod train;

pub use error::{AppError, AppResult};
pub use run_config::RunConfig;
