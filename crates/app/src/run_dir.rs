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

use bipose_model::checkpoint;
use crate::error::{AppError, AppResult};
use bipose_model::error::ModelError;
use bipose_model::network::Network;
use bipose_data::ObjectModel;
use bipose_tensor::{Adam, ParamStore};
use ndarray::Array2;
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::io::Write;
use std::path::{Path, PathBuf};


/// An [`AppError::Io`] for `path`.
pub fn io_err(path: &Path) -> impl FnOnce(std::io::Error) -> AppError + '_ {
    move |source| AppError::Io {
        path: path.to_path_buf(),
        source,
    }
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
    Ok(bipose_model::atomic::write_atomic(path, text.as_bytes())?)
}

/// File name of the resolved run config.
pub const RUN_CONFIG_FILE: &str = "run_config.json";
/// File name of the metrics log.
pub const METRICS_FILE: &str = "metrics.jsonl";
/// File name of the training counters inside a checkpoint.
pub const STATE_FILE: &str = "state.json";
/// File name of the object model points inside a checkpoint.
pub const OBJECTS_FILE: &str = "objects.json";
/// The checkpoint of the last finished epoch.
pub const LAST: &str = "last";
/// The checkpoint with the best validation score.
pub const BEST: &str = "best";

/// The training counters saved with every checkpoint; `--resume` continues from them.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TrainState {
    /// Epochs finished (the next epoch to run is this value).
    pub epochs_done: usize,
    /// Optimiser steps taken.
    pub global_step: u64,
    /// Best validation ADD(-S) < 0.1d so far, percent (`None` before the first validation).
    pub best_val_ad_pct: Option<f64>,
    /// The epoch (0-based) of the best checkpoint.
    pub best_epoch: Option<usize>,
    /// Seed of the run.
    pub seed: u64,
}

/// One line of `metrics.jsonl`.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct EpochRecord {
    /// The epoch (0-based).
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

/// The model points of one object as stored in `objects.json`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct StoredObject {
    /// Object id.
    pub obj_id: u32,
    /// Diameter, metres.
    pub diameter: f64,
    /// ADD-S object.
    pub symmetric: bool,
    /// `[N][3]` model points, metres.
    pub points: Vec<[f32; 3]>,
    /// `[N][3]` unit normals.
    pub normals: Vec<[f32; 3]>,
    /// `[N][3]` colours, 0..1.
    pub colors: Vec<[f32; 3]>,
}

fn rows(a: &Array2<f32>) -> Vec<[f32; 3]> {
    a.outer_iter().map(|r| [r[0], r[1], r[2]]).collect()
}

fn array(v: &[[f32; 3]]) -> Array2<f32> {
    let mut a = Array2::<f32>::zeros((v.len(), 3));
    for (i, p) in v.iter().enumerate() {
        for k in 0..3 {
            a[[i, k]] = p[k];
        }
    }
    a
}

impl StoredObject {
    /// Copies the network-side arrays of an [`ObjectModel`].
    pub fn from_model(m: &ObjectModel) -> Self {
        Self {
            obj_id: m.obj_id,
            diameter: m.diameter,
            symmetric: m.symmetric,
            points: rows(&m.points),
            normals: rows(&m.normals),
            colors: rows(&m.colors),
        }
    }

    /// Back to an [`ObjectModel`]; its `eval_points` are the stored points (f64).
    pub fn to_model(&self) -> ObjectModel {
        let points = array(&self.points);
        let eval_points = self
            .points
            .iter()
            .map(|p| nalgebra::Vector3::new(p[0] as f64, p[1] as f64, p[2] as f64))
            .collect();
        ObjectModel {
            obj_id: self.obj_id,
            points,
            normals: array(&self.normals),
            colors: array(&self.colors),
            eval_points,
            diameter: self.diameter,
            symmetric: self.symmetric,
        }
    }
}

/// A checkpoint folder loaded with its objects and counters.
pub struct LoadedCheckpoint {
    /// The folder it was read from.
    pub dir: PathBuf,
    /// Network, weights and metadata.
    pub loaded: checkpoint::Loaded,
    /// The objects' model points, by id.
    pub objects: BTreeMap<u32, ObjectModel>,
    /// The counters (absent in a checkpoint written by other tools).
    pub state: Option<TrainState>,
}

impl LoadedCheckpoint {
    /// The object `obj_id`, or [`AppError::UnknownObject`].
    pub fn object(&self, obj_id: u32) -> AppResult<&ObjectModel> {
        self.objects
            .get(&obj_id)
            .ok_or_else(|| AppError::UnknownObject {
                obj_id,
                available: self.objects.keys().copied().collect(),
            })
    }
}

/// Writes a complete checkpoint (weights, optimiser, config, objects, state) into `dir`, replacing
/// it atomically (see the module doc).
pub fn save_checkpoint(
    dir: &Path,
    net: &Network,
    store: &ParamStore,
    adam: Option<&Adam>,
    objects: &[ObjectModel],
    state: &TrainState,
) -> AppResult<()> {
    let parent = dir
        .parent()
        .filter(|p| !p.as_os_str().is_empty())
        .unwrap_or(Path::new("."));
    let name = dir
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_else(|| "checkpoint".into());
    let pid = std::process::id();
    let tmp = parent.join(format!("{name}.tmp{pid}"));
    let old = parent.join(format!("{name}.old{pid}"));
    if tmp.exists() {
        std::fs::remove_dir_all(&tmp).map_err(io_err(&tmp))?;
    }
    let mut meta = BTreeMap::new();
    meta.insert(
        "bipose.epochs_done".to_string(),
        state.epochs_done.to_string(),
    );
    meta.insert(
        "bipose.global_step".to_string(),
        state.global_step.to_string(),
    );
    checkpoint::save(&tmp, net, store, adam, &meta)?;
    let stored: Vec<StoredObject> = objects.iter().map(StoredObject::from_model).collect();
    write_json(&tmp.join(OBJECTS_FILE), &stored)?;
    write_json(&tmp.join(STATE_FILE), state)?;
    if dir.exists() {
        std::fs::rename(dir, &old).map_err(io_err(dir))?;
    }
    std::fs::rename(&tmp, dir).map_err(io_err(dir))?;
    if old.exists() {
        std::fs::remove_dir_all(&old).map_err(io_err(&old))?;
    }
    remove_stale_siblings(parent, &name);
    Ok(())
}

/// Removes `NAME.tmp<pid>/` and `NAME.old<pid>/` folders that earlier, killed processes left
/// behind. Called only once `NAME/` is complete, so none of them is needed any more. Best effort:
/// a folder that cannot be removed is left for the next save.
fn remove_stale_siblings(parent: &Path, name: &str) {
    let Ok(rd) = std::fs::read_dir(parent) else {
        return;
    };
    let (tmp, old) = (format!("{name}.tmp"), format!("{name}.old"));
    for e in rd.flatten() {
        let n = e.file_name().to_string_lossy().into_owned();
        let stale = [&tmp, &old].iter().any(|p| {
            n.strip_prefix(p.as_str())
                .is_some_and(|pid| !pid.is_empty() && pid.bytes().all(|b| b.is_ascii_digit()))
        });
        if stale && e.path().is_dir() {
            let _ = std::fs::remove_dir_all(e.path());
        }
    }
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

/// Loads a checkpoint folder (see [`resolve_checkpoint`] for what `path` may name).
pub fn load_checkpoint(path: &Path) -> AppResult<LoadedCheckpoint> {
    let dir = resolve_checkpoint(path)?;
    let loaded = checkpoint::load(&dir).map_err(|e| match e {
        ModelError::Tensor(t) => {
            let preset = bipose_model::config::ModelConfig::load(&dir.join(checkpoint::CONFIG_FILE))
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
        other => other.into(),
    })?;
    let obj_path = dir.join(OBJECTS_FILE);
    let stored: Vec<StoredObject> = read_json(&obj_path)?;
    let n = loaded.net.cfg.n_points;
    let mut objects = BTreeMap::new();
    for s in stored {
        if s.points.len() != n || s.normals.len() != n || s.colors.len() != n {
            return Err(AppError::Checkpoint {
                path: obj_path.clone(),
                expected: format!("{n} points, normals and colours for object {}", s.obj_id),
                got: format!(
                    "{}, {}, {}",
                    s.points.len(),
                    s.normals.len(),
                    s.colors.len()
                ),
            });
        }
        objects.insert(s.obj_id, s.to_model());
    }
    let sp = dir.join(STATE_FILE);
    let state = if sp.is_file() {
        Some(read_json(&sp)?)
    } else {
        None
    };
    Ok(LoadedCheckpoint {
        dir,
        loaded,
        objects,
        state,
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
    /// two renames of [`save_checkpoint`].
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
        Ok(bipose_model::atomic::write_atomic(
            &self.metrics_path(),
            text.as_bytes(),
        )?)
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

    #[test]
    fn stale_tmp_and_old_folders_of_killed_runs_are_removed() {
        let d = std::env::temp_dir().join(format!("bipose-stale-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&d);
        for n in [
            "last",
            "last.tmp123",
            "last.old456",
            "last.tmpx",
            "best.old7",
        ] {
            std::fs::create_dir_all(d.join(n)).unwrap();
        }
        super::remove_stale_siblings(&d, "last");
        let mut left: Vec<String> = std::fs::read_dir(&d)
            .unwrap()
            .flatten()
            .map(|e| e.file_name().to_string_lossy().into_owned())
            .collect();
        left.sort();
        // Only `last.<digits>` siblings go; other names and other checkpoints stay.
        assert_eq!(left, vec!["best.old7", "last", "last.tmpx"]);
        std::fs::remove_dir_all(&d).unwrap();
    }
}
