//! Checkpoints: a folder with `config.json` (the [`ModelConfig`]), `weights.safetensors` (every
//! parameter under its hierarchical name) and optionally `optimizer.safetensors` (Adam's moments).
//! Every file is written atomically; loading checks names and shapes, so a renamed layer is an
//! error that names the tensor.

use crate::config::ModelConfig;
use crate::error::{ModelError, Result};
use crate::network::Network;
use bipose_tensor::{seeded_rng, Adam, ParamStore};
use std::collections::BTreeMap;
use std::path::Path;

/// File name of the config.
pub const CONFIG_FILE: &str = "config.json";
/// File name of the weights.
pub const WEIGHTS_FILE: &str = "weights.safetensors";
/// File name of the optimiser state.
pub const OPTIMIZER_FILE: &str = "optimizer.safetensors";

/// A loaded checkpoint.
pub struct Loaded {
    /// The network (layer handles).
    pub net: Network,
    /// The parameter values.
    pub store: ParamStore,
    /// The metadata stored with the weights.
    pub metadata: BTreeMap<String, String>,
}

/// Saves config, weights and (when given) the optimiser state into `dir` (created if missing).
pub fn save(
    dir: &Path,
    net: &Network,
    store: &ParamStore,
    adam: Option<&Adam>,
    metadata: &BTreeMap<String, String>,
) -> Result<()> {
    std::fs::create_dir_all(dir).map_err(|source| ModelError::Io {
        path: dir.to_path_buf(),
        source,
    })?;
    let mut meta = metadata.clone();
    meta.insert("bipose.config".into(), net.cfg.name.clone());
    store.save_safetensors(&dir.join(WEIGHTS_FILE), &meta)?;
    if let Some(a) = adam {
        a.save(store, &dir.join(OPTIMIZER_FILE))?;
    }
    net.cfg.save(&dir.join(CONFIG_FILE))
}

/// Loads config and weights from `dir`.
pub fn load(dir: &Path) -> Result<Loaded> {
    let cfg = ModelConfig::load(&dir.join(CONFIG_FILE))?;
    let mut store = ParamStore::new();
    let mut rng = seeded_rng(0);
    let net = Network::new(&cfg, &mut store, &mut rng)?;
    let metadata = store.load_safetensors(&dir.join(WEIGHTS_FILE))?;
    Ok(Loaded {
        net,
        store,
        metadata,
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
