//! The run folder of `bipose train`.
//!
//! Layout of a run folder `RUN/`:
//! - `run_config.json`: the resolved [`crate::run_config::RunConfig`] (after `--set`);
//! - `metrics.jsonl`: one JSON object per finished epoch ([`EpochRecord`]), appended;
//! - `last/`: the checkpoint after the last finished epoch: `config.json`, `weights.safetensors`,
//!   `optimizer.safetensors` (Adam moments and step counts), `objects.json` (the model points the
//!   network was trained with) and `state.json` ([`TrainState`]: epoch and step counters, best
//!   validation score);
//! - `best/`: the same files for the epoch with the best validation ADD(-S) recall.
//!
//! A checkpoint folder is replaced atomically: it is written completely as `NAME.tmp<pid>/`, the
//! old `NAME/` is renamed away, the new one renamed into place, the old one removed. A reader sees
//! either the old or the new complete folder (between the two renames, neither: a crash there
//! leaves `NAME.old<pid>/`, which [`RunDir::checkpoint`] falls back to).

use crate::error::{AppError, AppResult};
use bipose_data::ObjectModel;
use bipose_model::checkpoint;
pub use bipose_model::checkpoint::{StoredObject, TrainState};
use bipose_model::error::ModelError;
use serde::{Deserialize, Serialize};
use std::io::Write;
use std::path::{Path, PathBuf};

/// An [`AppError::Io`] for `path`.
pub fn io_err(path: &Path) -> impl FnOnce(std::io::Error) -> AppError + '_ {
    move |source| AppError::Io {
        path: path.to_path_buf(),
        source,
    }
}

/// Writes `bytes` to `path` atomically ([`bipose_geom::io::write_atomic`], the one
/// implementation), with the path in the error.
pub fn write_atomic(path: &Path, bytes: &[u8]) -> AppResult<()> {
    bipose_geom::io::write_atomic(path, bytes).map_err(io_err(path))
}

/// Reads and parses a JSON file into `T`.
pub fn read_json<T: serde::de::DeserializeOwned>(path: &Path) -> AppResult<T> {
    let text = std::fs::read_to_string(path).map_err(io_err(path))?;
    serde_json::from_str(&text).map_err(|e| AppError::Json {
        path: path.to_path_buf(),
        detail: e.to_string(),
    })
}

/// Writes `value` as pretty JSON, atomically.
pub fn write_json<T: Serialize>(path: &Path, value: &T) -> AppResult<()> {
    let text = serde_json::to_string_pretty(value).map_err(|e| AppError::Json {
        path: path.to_path_buf(),
        detail: e.to_string(),
    })?;
    write_atomic(path, text.as_bytes())
}

/// File name of the resolved run config.
pub const RUN_CONFIG_FILE: &str = "run_config.json";
/// File name of the metrics log.
pub const METRICS_FILE: &str = "metrics.jsonl";
/// File name of the training counters inside a checkpoint.
pub const STATE_FILE: &str = checkpoint::STATE_FILE;
/// File name of the object model points inside a checkpoint.
pub const OBJECTS_FILE: &str = checkpoint::OBJECTS_FILE;
/// The checkpoint of the last finished epoch.
pub const LAST: &str = "last";
/// The checkpoint with the best validation score.
pub const BEST: &str = "best";

/// One line of `metrics.jsonl`.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct EpochRecord {
    /// The epoch, a 0-based index (the console counts from 1: `epoch k/N` is index k − 1).
    pub epoch: usize,
    /// Optimiser steps after this epoch.
    pub global_step: u64,
    /// Learning rate of the epoch.
    pub lr: f32,
    /// Training samples seen in the epoch.
    pub samples: usize,
    /// Training samples skipped (no valid depth, ...).
    pub skipped: usize,
    /// Optimiser steps skipped because their loss or gradient was not finite.
    #[serde(default)]
    pub bad_steps: usize,
    /// Mean total loss per sample.
    pub loss: f64,
    /// Mean `L_d` per sample.
    pub loss_pose: f64,
    /// Mean `L_s` per sample.
    pub loss_s2m: f64,
    /// Mean `L_m` per sample.
    pub loss_m2s: f64,
    /// Mean `L_att` per sample.
    pub loss_att: f64,
    /// Training throughput, samples per second (data + step).
    pub samples_per_s: f64,
    /// Validation ADD(-S) < 0.1d, percent (`None` without validation).
    pub val_ad_pct: Option<f64>,
    /// Validation mean ADD(-S), mm.
    pub val_ad_mean_mm: Option<f64>,
    /// Wall time of the epoch, seconds.
    pub seconds: f64,
    /// Training samples seen from the start of the run to the end of this epoch.
    #[serde(default)]
    pub samples_total: u64,
    /// Mean `L_r` (direct rotation term) per sample.
    #[serde(default)]
    pub loss_rot: f64,
    /// The learnable attention temperature τ at the end of the epoch (`None`: fixed or none).
    #[serde(default)]
    pub tau: Option<f64>,
    /// Validation diagnostics per branch (keys `val_ad_pct_reg`, … flattened into the line).
    #[serde(default, flatten)]
    pub diag: crate::diagnostics::ValDiagnostics,
}

/// Resolves what `--checkpoint` names: a run folder (its `best/`, else `last/`) or a checkpoint
/// folder (one with `config.json`).
pub fn resolve_checkpoint(path: &Path) -> AppResult<PathBuf> {
    if !path.exists() {
        return Err(AppError::Input {
            what: "--checkpoint".into(),
            detail: format!("{} does not exist", path.display()),
        });
    }
    if path.join(checkpoint::CONFIG_FILE).is_file() {
        return Ok(path.to_path_buf());
    }
    for sub in [BEST, LAST] {
        let d = path.join(sub);
        if d.join(checkpoint::CONFIG_FILE).is_file() {
            return Ok(d);
        }
    }
    Err(AppError::Checkpoint {
        path: path.to_path_buf(),
        expected: format!(
            "a checkpoint folder with {} or a run folder with best/ or last/",
            checkpoint::CONFIG_FILE
        ),
        got: "neither".into(),
    })
}

/// A loaded checkpoint (the one format: `bipose_model::checkpoint`).
pub type LoadedCheckpoint = checkpoint::Loaded;

/// The object `obj_id` of a checkpoint, or [`AppError::UnknownObject`].
pub fn checkpoint_object(ck: &LoadedCheckpoint, obj_id: u32) -> AppResult<&ObjectModel> {
    ck.objects
        .get(&obj_id)
        .ok_or_else(|| AppError::UnknownObject {
            obj_id,
            available: ck.objects.keys().copied().collect(),
        })
}

/// Largest relative difference of two diameters of the same object (meshes of another
/// resolution, a diameter computed from another point set); the objects of two datasets that
/// share an id differ by far more (LM-O's driller, 261 mm, against YCB-V's gelatin box, 114 mm).
pub const SAME_OBJECT_DIAMETER_TOLERANCE: f64 = 0.05;

/// Refuses to run the checkpoint's network for object `obj_id` on an object that is not the one
/// it was trained on: `what` (e.g. `object 8 of DIR`) is named `name` (when the data has a name)
/// and measures `diameter_m`. The diameter is compared always (every checkpoint stores it); the
/// name when both the checkpoint and the data have one (checkpoints written before names were
/// stored have none, and are then checked by the diameter alone, as the error says).
pub fn check_checkpoint_object(
    ck: &LoadedCheckpoint,
    obj_id: u32,
    what: &str,
    name: Option<&str>,
    diameter_m: f64,
) -> AppResult<()> {
    let stored = checkpoint_object(ck, obj_id)?;
    let stored_name = ck.names.get(&obj_id).map(String::as_str);
    let rel = (stored.diameter - diameter_m).abs() / stored.diameter.max(diameter_m).max(1e-9);
    let names_differ = matches!((stored_name, name), (Some(a), Some(b)) if a != b);
    if rel <= SAME_OBJECT_DIAMETER_TOLERANCE && !names_differ {
        return Ok(());
    }
    let trained = match stored_name {
        Some(n) => format!("{n}, diameter {:.1} mm", stored.diameter * 1e3),
        None => format!(
            "diameter {:.1} mm; the checkpoint stores no object names (written before they were \
             recorded), so the diameter is compared",
            stored.diameter * 1e3
        ),
    };
    let given = match name {
        Some(n) => format!("{n}, diameter {:.1} mm", diameter_m * 1e3),
        None => format!("diameter {:.1} mm", diameter_m * 1e3),
    };
    Err(AppError::Input {
        what: format!("checkpoint {}", ck.dir.display()),
        detail: format!(
            "its object {obj_id} was trained on another object than {what}: trained on ({trained}), \
             {what} is ({given}). Objects are matched by number, so this network would estimate \
             the pose of the wrong object; use a checkpoint trained on this dataset"
        ),
    })
}

/// Loads a checkpoint folder (see [`resolve_checkpoint`] for what `path` may name).
pub fn load_checkpoint(path: &Path) -> AppResult<LoadedCheckpoint> {
    let dir = resolve_checkpoint(path)?;
    checkpoint::load(&dir).map_err(|e| match e {
        ModelError::Tensor(t) => {
            let preset =
                bipose_model::config::ModelConfig::load(&dir.join(checkpoint::CONFIG_FILE))
                    .map(|c| c.name)
                    .unwrap_or_default();
            AppError::Checkpoint {
                path: dir.clone(),
                expected: format!(
                    "weights of the network its {} describes (preset `{preset}`)",
                    checkpoint::CONFIG_FILE
                ),
                got: t.to_string(),
            }
        }
        ModelError::ConfigFile { path, detail } if path.ends_with(checkpoint::OBJECTS_FILE) => {
            AppError::Checkpoint {
                path,
                expected: "the objects the network was trained with".into(),
                got: detail,
            }
        }
        other => other.into(),
    })
}

/// A run folder.
#[derive(Debug, Clone)]
pub struct RunDir {
    /// The folder.
    pub root: PathBuf,
}

impl RunDir {
    /// Creates (or opens) the run folder.
    pub fn create(root: &Path) -> AppResult<Self> {
        std::fs::create_dir_all(root).map_err(io_err(root))?;
        Ok(Self {
            root: root.to_path_buf(),
        })
    }

    /// `RUN/run_config.json`.
    pub fn run_config_path(&self) -> PathBuf {
        self.root.join(RUN_CONFIG_FILE)
    }

    /// `RUN/metrics.jsonl`.
    pub fn metrics_path(&self) -> PathBuf {
        self.root.join(METRICS_FILE)
    }

    /// `RUN/last` or `RUN/best`; falls back to a `NAME.old*` folder left by a crash between the
    /// two renames of `bipose_model::checkpoint::save`.
    pub fn checkpoint(&self, name: &str) -> PathBuf {
        let p = self.root.join(name);
        if p.exists() {
            return p;
        }
        if let Ok(rd) = std::fs::read_dir(&self.root) {
            for e in rd.flatten() {
                let n = e.file_name().to_string_lossy().into_owned();
                if n.starts_with(&format!("{name}.old")) {
                    return e.path();
                }
            }
        }
        p
    }

    /// The metrics log, one record per finished epoch.
    pub fn read_metrics(&self) -> AppResult<Vec<EpochRecord>> {
        let p = self.metrics_path();
        if !p.exists() {
            return Ok(Vec::new());
        }
        let text = std::fs::read_to_string(&p).map_err(io_err(&p))?;
        text.lines()
            .enumerate()
            .filter(|(_, l)| !l.trim().is_empty())
            .map(|(i, l)| {
                serde_json::from_str(l).map_err(|e| AppError::Json {
                    path: p.clone(),
                    detail: format!("line {}: {e}", i + 1),
                })
            })
            .collect()
    }

    /// Rewrites the metrics log as `records` (atomically); used on resume to drop the lines of
    /// epochs after the checkpoint.
    pub fn write_metrics(&self, records: &[EpochRecord]) -> AppResult<()> {
        let mut text = String::new();
        for r in records {
            let line = serde_json::to_string(r).map_err(|e| AppError::Json {
                path: self.metrics_path(),
                detail: e.to_string(),
            })?;
            text.push_str(&line);
            text.push('\n');
        }
        write_atomic(&self.metrics_path(), text.as_bytes())
    }

    /// Appends one record to the metrics log (one `write` of a whole line, then `fsync`).
    pub fn append_metrics(&self, record: &EpochRecord) -> AppResult<()> {
        let p = self.metrics_path();
        let mut line = serde_json::to_string(record).map_err(|e| AppError::Json {
            path: p.clone(),
            detail: e.to_string(),
        })?;
        line.push('\n');
        let mut f = std::fs::OpenOptions::new()
            .create(true)
            .append(true)
            .open(&p)
            .map_err(io_err(&p))?;
        f.write_all(line.as_bytes()).map_err(io_err(&p))?;
        f.sync_all().map_err(io_err(&p))
    }
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;

    fn record(epoch: usize) -> EpochRecord {
        EpochRecord {
            epoch,
            global_step: epoch as u64 * 3,
            lr: 1e-3,
            samples: 4,
            skipped: 0,
            bad_steps: 0,
            loss: 1.5 / (epoch + 1) as f64,
            loss_pose: 0.1,
            loss_s2m: 0.2,
            loss_m2s: 0.3,
            loss_att: 0.01,
            samples_per_s: 2.0,
            val_ad_pct: Some(50.0),
            val_ad_mean_mm: Some(12.0),
            seconds: 1.0,
            ..Default::default()
        }
    }

    #[test]
    fn metrics_log_appends_and_truncates() {
        let dir = std::env::temp_dir().join(format!("bipose-rundir-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        let run = RunDir::create(&dir).unwrap();
        for e in 0..3 {
            run.append_metrics(&record(e)).unwrap();
        }
        let back = run.read_metrics().unwrap();
        assert_eq!(back.len(), 3);
        assert!((back[2].loss - 0.5).abs() < 1e-12);
        run.write_metrics(&back[..1]).unwrap();
        assert_eq!(run.read_metrics().unwrap().len(), 1);
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn resolve_checkpoint_rejects_an_empty_folder() {
        let dir = std::env::temp_dir().join(format!("bipose-rundir-empty-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let err = resolve_checkpoint(&dir).unwrap_err().to_string();
        assert!(err.contains("config.json"), "{err}");
        assert!(resolve_checkpoint(&dir.join("nope"))
            .unwrap_err()
            .to_string()
            .contains("does not exist"));
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
