//! The one checkpoint format: a folder with
//! - `config.json`: the [`ModelConfig`];
//! - `weights.safetensors`: every parameter under its hierarchical name (metadata: the preset,
//!   the epoch and step counters);
//! - `optimizer.safetensors` (optional): Adam's moments and step counts;
//! - `objects.json`: the model points, normals and colours the network was trained with, each
//!   object's diameter and, in checkpoints written since names were added, its name
//!   ([`StoredObject`]; the diameter and name let a dataset's object be checked against the one
//!   the network learnt);
//! - `state.json` (optional): the training counters ([`TrainState`]).
//!
//! [`save`] replaces a folder atomically: it is written completely as `NAME.tmp<pid>/`, the old
//! `NAME/` is renamed away, the new one renamed into place, the old one removed. A reader sees
//! either the old or the new complete folder (a crash between the two renames leaves
//! `NAME.old<pid>/`, which the next save removes). [`load`] checks names and shapes, so a renamed
//! layer or a short object list is an error that names the tensor or the file.

use crate::config::ModelConfig;
use crate::error::{ModelError, Result};
use crate::network::Network;
use bipose_data::ObjectModel;
use bipose_tensor::{seeded_rng, Adam, ParamStore};
use ndarray::Array2;
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

/// File name of the config.
pub const CONFIG_FILE: &str = "config.json";
/// File name of the weights.
pub const WEIGHTS_FILE: &str = "weights.safetensors";
/// File name of the optimiser state.
pub const OPTIMIZER_FILE: &str = "optimizer.safetensors";
/// File name of the object model points.
pub const OBJECTS_FILE: &str = "objects.json";
/// File name of the training counters.
pub const STATE_FILE: &str = "state.json";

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
    /// Progress inside epoch `epochs_done` when training was interrupted there (Ctrl-C); `None`
    /// (and absent from `state.json`) for a checkpoint written at the end of an epoch.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub partial_epoch: Option<PartialEpoch>,
}

/// Where an interrupted epoch stopped: resuming continues it at `next_sample` with these
/// running sums, so the run goes on exactly as if it had not been interrupted (every sample is
/// a function of `(seed, epoch, position)`).
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PartialEpoch {
    /// Position of the next sample in the epoch (the samples before it are done).
    pub next_sample: usize,
    /// Samples trained on so far in the epoch.
    pub seen: usize,
    /// Samples skipped so far (no valid depth, ...).
    pub skipped: usize,
    /// Optimiser steps skipped so far because their loss or gradient was not finite.
    pub bad_steps: usize,
    /// Bad steps in a row at the interruption (the divergence guard's streak).
    pub bad_streak: usize,
    /// Sum of the per-sample losses so far.
    pub loss_sum: crate::losses::LossBreakdown,
    /// Wall seconds the epoch ran before the interruption(s), so that a resumed epoch reports its
    /// whole time and rate (absent in older checkpoints: 0). Timing only; no sample depends on it.
    #[serde(default)]
    pub elapsed_s: f64,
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
    /// The object's name when the training data had one (a YCB-Video class such as
    /// `009_gelatin_box`, a procedural object's name); absent in older checkpoints and for BOP
    /// meshes, which carry only a number.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub name: Option<String>,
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
            name: None,
        }
    }

    /// Back to an [`ObjectModel`]; its `eval_points` are the stored points (f64).
    pub fn to_model(&self) -> ObjectModel {
        let eval_points = self
            .points
            .iter()
            .map(|p| nalgebra::Vector3::new(f64::from(p[0]), f64::from(p[1]), f64::from(p[2])))
            .collect();
        ObjectModel {
            obj_id: self.obj_id,
            points: array(&self.points),
            normals: array(&self.normals),
            colors: array(&self.colors),
            eval_points,
            diameter: self.diameter,
            symmetric: self.symmetric,
        }
    }
}

/// A loaded checkpoint.
pub struct Loaded {
    /// The folder it was read from.
    pub dir: PathBuf,
    /// The network (layer handles).
    pub net: Network,
    /// The parameter values.
    pub store: ParamStore,
    /// The metadata stored with the weights.
    pub metadata: BTreeMap<String, String>,
    /// The objects' model points, by id.
    pub objects: BTreeMap<u32, ObjectModel>,
    /// The objects' names, by id, where `objects.json` has them ([`StoredObject::name`]).
    pub names: BTreeMap<u32, String>,
    /// The counters (absent in a checkpoint written without them).
    pub state: Option<TrainState>,
}

fn io(path: &Path) -> impl FnOnce(std::io::Error) -> ModelError + '_ {
    move |source| ModelError::Io {
        path: path.to_path_buf(),
        source,
    }
}

fn write_json<T: Serialize>(path: &Path, value: &T) -> Result<()> {
    let text = serde_json::to_string_pretty(value).map_err(|e| ModelError::ConfigFile {
        path: path.to_path_buf(),
        detail: e.to_string(),
    })?;
    write_atomic(path, text.as_bytes())
}

/// Writes `bytes` to `path` atomically ([`bipose_geom::io::write_atomic`]).
fn write_atomic(path: &Path, bytes: &[u8]) -> Result<()> {
    bipose_geom::io::write_atomic(path, bytes).map_err(io(path))
}

fn read_json<T: serde::de::DeserializeOwned>(path: &Path) -> Result<T> {
    let text = std::fs::read_to_string(path).map_err(io(path))?;
    serde_json::from_str(&text).map_err(|e| ModelError::ConfigFile {
        path: path.to_path_buf(),
        detail: e.to_string(),
    })
}

/// Writes a complete checkpoint (config, weights, optimiser state when given, objects, counters
/// when given) into `dir`, replacing it atomically (module doc). The objects are stored without
/// names; [`save_named`] adds them.
pub fn save(
    dir: &Path,
    net: &Network,
    store: &ParamStore,
    adam: Option<&Adam>,
    objects: &[ObjectModel],
    state: Option<&TrainState>,
) -> Result<()> {
    save_named(dir, net, store, adam, objects, &BTreeMap::new(), state)
}

/// [`save`] with the objects' names (by id; objects without an entry are stored unnamed).
pub fn save_named(
    dir: &Path,
    net: &Network,
    store: &ParamStore,
    adam: Option<&Adam>,
    objects: &[ObjectModel],
    names: &BTreeMap<u32, String>,
    state: Option<&TrainState>,
) -> Result<()> {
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
        std::fs::remove_dir_all(&tmp).map_err(io(&tmp))?;
    }
    std::fs::create_dir_all(&tmp).map_err(io(&tmp))?;
    if let Err(e) = write_folder(&tmp, net, store, adam, objects, names, state) {
        // E.g. the disk is full: free what was written; `dir` is untouched.
        let _ = std::fs::remove_dir_all(&tmp);
        return Err(e);
    }
    if dir.exists() {
        std::fs::rename(dir, &old).map_err(io(dir))?;
    }
    std::fs::rename(&tmp, dir).map_err(io(dir))?;
    if old.exists() {
        std::fs::remove_dir_all(&old).map_err(io(&old))?;
    }
    remove_stale_siblings(parent, &name);
    Ok(())
}

/// The files of a checkpoint, written into the (new, empty) folder `tmp`.
fn write_folder(
    tmp: &Path,
    net: &Network,
    store: &ParamStore,
    adam: Option<&Adam>,
    objects: &[ObjectModel],
    names: &BTreeMap<u32, String>,
    state: Option<&TrainState>,
) -> Result<()> {
    let mut meta = BTreeMap::new();
    meta.insert("bipose.config".to_string(), net.cfg.name.clone());
    if let Some(s) = state {
        meta.insert("bipose.epochs_done".to_string(), s.epochs_done.to_string());
        meta.insert("bipose.global_step".to_string(), s.global_step.to_string());
    }
    let weights = tmp.join(WEIGHTS_FILE);
    write_atomic(&weights, &store.to_safetensors(&weights, &meta)?)?;
    if let Some(a) = adam {
        let opt = tmp.join(OPTIMIZER_FILE);
        write_atomic(&opt, &a.to_safetensors(store, &opt)?)?;
    }
    net.cfg.save(&tmp.join(CONFIG_FILE))?;
    let stored: Vec<StoredObject> = objects
        .iter()
        .map(|m| StoredObject {
            name: names.get(&m.obj_id).cloned(),
            ..StoredObject::from_model(m)
        })
        .collect();
    write_json(&tmp.join(OBJECTS_FILE), &stored)?;
    if let Some(s) = state {
        write_json(&tmp.join(STATE_FILE), s)?;
    }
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

/// Loads a checkpoint folder: config, weights (names and shapes checked), objects (one entry of
/// `n_points` points, normals and colours per object) and the counters when present.
///
/// # Errors
/// [`ModelError::ConfigFile`] for a config or JSON file that does not parse or has the wrong
/// shape, [`ModelError::Tensor`] for weights that do not match the config, [`ModelError::Io`].
pub fn load(dir: &Path) -> Result<Loaded> {
    let cfg = ModelConfig::load(&dir.join(CONFIG_FILE))?;
    let mut store = ParamStore::new();
    let mut rng = seeded_rng(0);
    let net = Network::new(&cfg, &mut store, &mut rng)?;
    let metadata = store.load_safetensors(&dir.join(WEIGHTS_FILE))?;
    let obj_path = dir.join(OBJECTS_FILE);
    let stored: Vec<StoredObject> = read_json(&obj_path)?;
    let n = cfg.n_points;
    let mut objects = BTreeMap::new();
    let mut names = BTreeMap::new();
    for s in stored {
        if s.points.len() != n || s.normals.len() != n || s.colors.len() != n {
            return Err(ModelError::ConfigFile {
                path: obj_path,
                detail: format!(
                    "object {}: expected {n} points, normals and colours, got {}, {}, {}",
                    s.obj_id,
                    s.points.len(),
                    s.normals.len(),
                    s.colors.len()
                ),
            });
        }
        objects.insert(s.obj_id, s.to_model());
        if let Some(n) = &s.name {
            names.insert(s.obj_id, n.clone());
        }
    }
    let sp = dir.join(STATE_FILE);
    let state = if sp.is_file() {
        Some(read_json(&sp)?)
    } else {
        None
    };
    Ok(Loaded {
        dir: dir.to_path_buf(),
        net,
        store,
        metadata,
        objects,
        names,
        state,
    })
}

/// Restores the optimiser state from `dir`; `Ok(false)` when the checkpoint has none.
pub fn load_optimizer(dir: &Path, store: &ParamStore, adam: &mut Adam) -> Result<bool> {
    let p = dir.join(OPTIMIZER_FILE);
    if !p.exists() {
        return Ok(false);
    }
    adam.load(store, &p)?;
    Ok(true)
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;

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
        remove_stale_siblings(&d, "last");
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
