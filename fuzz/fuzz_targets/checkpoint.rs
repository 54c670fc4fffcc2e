//! Fuzz target: the checkpoint loader (`bipose_model::checkpoint::load`, behind
//! `bipose_app::run_dir::load_checkpoint`): `config.json` (parse + `ModelConfig::validate`
//! + building the network it describes), `weights.safetensors` (safetensors header and
//! tensors, names and shapes checked against that network), `objects.json` and
//! `state.json`.
//!
//! The first byte picks the file the rest of the input replaces; the other files are the
//! repository's shipped checkpoint `weights/synth-lm/best` (the `tiny` preset, 8 objects),
//! linked into a scratch folder under `$BIPOSE_FUZZ_TMP` (the run script uses /dev/shm)
//! once per process. `load` takes a folder, so every input is written there as a file.
//! For `weights.safetensors`, the step of `load` that reads it is called directly,
//! `ParamStore::load_safetensors` into a copy of the shipped network's store built once per
//! process: `load` would rebuild that same network from the same config for every input
//! (about 60 ms of the 130 ms a whole `load` takes in this build).
//! Invariants: no panic; on `Ok`, one object of `n_points` points per stored object and
//! every parameter present; a weights file that loads holds exactly the store's names and
//! shapes.
#![no_main]

use std::path::{Path, PathBuf};
use std::sync::OnceLock;

use bipose_model::checkpoint::{self, CONFIG_FILE, OBJECTS_FILE, STATE_FILE, WEIGHTS_FILE};
use bipose_model::{ModelConfig, Network};
use bipose_tensor::{seeded_rng, ParamStore};
use libfuzzer_sys::fuzz_target;

const FILES: [&str; 4] = [CONFIG_FILE, WEIGHTS_FILE, OBJECTS_FILE, STATE_FILE];

fn shipped() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../weights/synth-lm/best")
}

/// One scratch checkpoint folder per fuzzed file: links to the shipped files.
fn folders() -> &'static Vec<PathBuf> {
    static DIRS: OnceLock<Vec<PathBuf>> = OnceLock::new();
    DIRS.get_or_init(|| {
        let base = std::env::var_os("BIPOSE_FUZZ_TMP")
            .map(PathBuf::from)
            .unwrap_or_else(std::env::temp_dir)
            .join(format!("bipose-fuzz-{}-checkpoint", std::process::id()));
        let src = shipped();
        FILES
            .iter()
            .enumerate()
            .map(|(k, _)| {
                let dir = base.join(k.to_string());
                let _ = std::fs::remove_dir_all(&dir);
                std::fs::create_dir_all(&dir).expect("scratch folder");
                for f in FILES {
                    let target = src.join(f);
                    assert!(target.is_file(), "{} is missing", target.display());
                    std::os::unix::fs::symlink(&target, dir.join(f)).expect("link");
                }
                dir
            })
            .collect()
    })
}

/// The parameter store of the shipped network, as `checkpoint::load` builds it.
fn shipped_store() -> &'static ParamStore {
    static STORE: OnceLock<ParamStore> = OnceLock::new();
    STORE.get_or_init(|| {
        let cfg = ModelConfig::load(&shipped().join(CONFIG_FILE)).expect("shipped config");
        let mut store = ParamStore::new();
        Network::new(&cfg, &mut store, &mut seeded_rng(0)).expect("shipped network");
        store
    })
}

fuzz_target!(|data: &[u8]| {
    let Some((&kind, body)) = data.split_first() else {
        return;
    };
    let k = usize::from(kind) % FILES.len();
    let dir = &folders()[k];
    let file = dir.join(FILES[k]);
    // Replace the link by a plain file holding the input.
    let _ = std::fs::remove_file(&file);
    if std::fs::write(&file, body).is_err() {
        return;
    }
    if k == 1 {
        let want = shipped_store();
        let mut store = want.clone();
        if store.load_safetensors(&file).is_ok() {
            assert_eq!(store.len(), want.len());
            for ((_, n, v), (_, m, w)) in store.iter().zip(want.iter()) {
                assert_eq!((n, v.shape()), (m, w.shape()));
            }
        }
        return;
    }
    if let Ok(ck) = checkpoint::load(dir) {
        let n = ck.net.cfg.n_points;
        for m in ck.objects.values() {
            assert_eq!(m.points.nrows(), n);
            assert_eq!(m.normals.nrows(), n);
            assert_eq!(m.colors.nrows(), n);
        }
        assert!(!ck.store.is_empty());
    }
});
