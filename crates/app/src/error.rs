//! The application's error type: every variant carries the evidence (file, key, expected vs
//! got); the CLI prints it as one line.

use bipose_model::ModelError;
use std::path::PathBuf;

/// Errors of the application (train, eval, infer, demo, synth, masks); each carries the evidence (file, key, expected vs got).
#[derive(Debug, thiserror::Error)]
pub enum AppError {
    /// The network, a checkpoint or a config of the model crate.
    #[error(transparent)]
    Model(#[from] ModelError),
    /// A dataset file.
    #[error(transparent)]
    Data(#[from] bipose_data::DataError),
    /// The synthetic generator.
    #[error(transparent)]
    Synth(#[from] bipose_synth::SynthError),
    /// Metrics or a results CSV.
    #[error(transparent)]
    Metrics(#[from] bipose_metrics::MetricsError),
    /// Tensor storage (safetensors, optimiser state).
    #[error(transparent)]
    Tensor(#[from] bipose_tensor::TensorError),
    /// A file or folder could not be read or written.
    #[error("{path}: {source}")]
    Io {
        /// The path.
        path: PathBuf,
        /// The OS error.
        source: std::io::Error,
    },
    /// A JSON file that does not parse or has the wrong shape.
    #[error("{path}: {detail}")]
    Json {
        /// The file.
        path: PathBuf,
        /// The parser's message (names the key, line and column).
        detail: String,
    },
    /// A run-config value out of range, or a bad `--set`.
    #[error("invalid config `{key}`: {detail}")]
    Config {
        /// The key path (e.g. `train.epochs`).
        key: String,
        /// What is wrong.
        detail: String,
    },
    /// A command-line `--set key=value` that the config does not accept (an unknown key, a value
    /// of the wrong type or variant); the config file itself is fine.
    #[error("--set {assignment}: {detail}")]
    Set {
        /// The assignment as given (`key=value`).
        assignment: String,
        /// What is wrong (the accepted keys or values when known).
        detail: String,
    },
    /// No dataset root was found.
    #[error("dataset `{name}` not found: tried --root ({root}), $BIPOSE_DATA ({env}), the config's dataset.root ({config})")]
    NoDataset {
        /// The dataset name.
        name: String,
        /// What `--root` gave.
        root: String,
        /// What `$BIPOSE_DATA/<name>` (and the dataset's other folder names) gave.
        env: String,
        /// What the config's field gave.
        config: String,
    },
    /// An object the checkpoint was not trained on.
    #[error("object {obj_id} is not in the checkpoint (it has objects {available:?})")]
    UnknownObject {
        /// The requested object id.
        obj_id: u32,
        /// The checkpoint's objects.
        available: Vec<u32>,
    },
    /// A checkpoint that does not match what is expected of it.
    #[error("checkpoint {path}: expected {expected}, got {got}")]
    Checkpoint {
        /// The checkpoint folder.
        path: PathBuf,
        /// What was expected.
        expected: String,
        /// What was found.
        got: String,
    },
    /// A command-line input that cannot be used.
    #[error("{what}: {detail}")]
    Input {
        /// Which input (e.g. `--bbox`).
        what: String,
        /// What is wrong.
        detail: String,
    },
    /// The run folder is locked by another live process ([`crate::run_lock`]).
    #[error("{path}: the run folder is in use by {} ({detail})", lock_owner(.pid))]
    Locked {
        /// The lock file.
        path: PathBuf,
        /// The owner's process id (`None` when the lock file could not be read).
        pid: Option<u32>,
        /// Where and since when, and what to do.
        detail: String,
    },
    /// An image could not be written.
    #[error("{path}: image: {detail}")]
    Image {
        /// The file.
        path: PathBuf,
        /// The encoder's message.
        detail: String,
    },
}

fn lock_owner(pid: &Option<u32>) -> String {
    pid.map_or_else(|| "another process".to_string(), |p| format!("process {p}"))
}

/// Result alias of the run commands.
pub type AppResult<T> = std::result::Result<T, AppError>;
