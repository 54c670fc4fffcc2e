#![allow(clippy::unwrap_used)]
//! Disk full (RELIABILITY.md §8): a checkpoint save and an atomic file write that run out of space
//! on a small tmpfs. The previous checkpoint must stay loadable, the error must be typed and name
//! the file, nothing half-written may be left behind, and a file written with `write_atomic` (every
//! eval output: `table.json`, `results.csv`, ...) is either complete or absent.
//!
//! Needs `mount -t tmpfs` (root, as in the project's VMs and CI). Where mounting is not possible
//! the test prints why and returns: the one allowed skip.

mod common;

use bipose_model::config::ModelConfig;
use bipose_model::error::ModelError;
use bipose_model::{checkpoint, Network};
use bipose_tensor::{seeded_rng, ParamStore};
use std::path::{Path, PathBuf};
use std::process::Command;

/// A mounted tmpfs, unmounted (and its mount point removed) on drop.
struct Tmpfs(PathBuf);

impl Tmpfs {
    /// Mounts a tmpfs of `size` (e.g. `8m`); `Err(reason)` when that is not possible here.
    fn mount(size: &str) -> Result<Self, String> {
        let dir = std::env::temp_dir().join(format!("bipose-disk-full-{}", std::process::id()));
        std::fs::create_dir_all(&dir).map_err(|e| e.to_string())?;
        let out = Command::new("mount")
            .args(["-t", "tmpfs", "-o", &format!("size={size}"), "tmpfs"])
            .arg(&dir)
            .output()
            .map_err(|e| format!("mount: {e}"))?;
        if !out.status.success() {
            let _ = std::fs::remove_dir(&dir);
            return Err(format!(
                "mount -t tmpfs failed ({}): {}",
                out.status,
                String::from_utf8_lossy(&out.stderr).trim()
            ));
        }
        Ok(Self(dir))
    }
}

impl Drop for Tmpfs {
    fn drop(&mut self) {
        let _ = Command::new("umount").arg(&self.0).status();
        let _ = std::fs::remove_dir(&self.0);
    }
}

/// Fills the file system of `dir` until at most `leave` bytes are free.
fn fill(dir: &Path, leave: usize) {
    use std::io::Write;
    let mut f = std::fs::File::create(dir.join("filler")).unwrap();
    let chunk = vec![0u8; 64 * 1024];
    loop {
        let free = available(dir);
        if free <= leave {
            return;
        }
        let n = chunk.len().min(free - leave);
        if f.write_all(&chunk[..n])
            .and_then(|()| f.sync_all())
            .is_err()
        {
            return;
        }
    }
}

/// Free bytes of the file system of `dir` (`df --output=avail -B1`).
fn available(dir: &Path) -> usize {
    let out = Command::new("df")
        .args(["--output=avail", "-B1"])
        .arg(dir)
        .output()
        .unwrap();
    String::from_utf8_lossy(&out.stdout)
        .lines()
        .nth(1)
        .and_then(|l| l.trim().parse().ok())
        .unwrap()
}

#[test]
fn a_full_disk_keeps_the_previous_checkpoint_and_names_the_file() {
    let fs = match Tmpfs::mount("16m") {
        Ok(fs) => fs,
        Err(why) => {
            eprintln!("skipping the disk-full test: {why}");
            return;
        }
    };
    let cfg = ModelConfig::tiny();
    let mut store = ParamStore::new();
    let net = Network::new(&cfg, &mut store, &mut seeded_rng(7)).unwrap();
    let obj = common::object(cfg.object_ids[0], cfg.n_points, 5);
    let adam = bipose_tensor::Adam::new(bipose_tensor::AdamConfig::default());
    let state = checkpoint::TrainState {
        epochs_done: 1,
        global_step: 4,
        best_val_ad_pct: None,
        best_epoch: None,
        seed: 7,
        partial_epoch: None,
    };
    let last = fs.0.join("last");
    let objs = std::slice::from_ref(&obj);
    checkpoint::save(&last, &net, &store, Some(&adam), objs, Some(&state)).unwrap();
    let before = std::fs::read(last.join(checkpoint::WEIGHTS_FILE)).unwrap();

    // Leave less room than one more weights file needs.
    fill(&fs.0, before.len() / 2);
    let mut later = state.clone();
    later.epochs_done = 2;
    let err = checkpoint::save(&last, &net, &store, Some(&adam), objs, Some(&later)).unwrap_err();
    let msg = err.to_string();
    assert!(
        matches!(
            &err,
            ModelError::Io { .. } | ModelError::Tensor(bipose_tensor::TensorError::Io { .. })
        ),
        "{err:?}"
    );
    assert!(
        msg.contains("last.tmp"),
        "the error names the file being written: {msg}"
    );
    assert!(!msg.contains('\n'), "{msg}");
    // The previous checkpoint is complete and loads; the half-written one is gone.
    let loaded = checkpoint::load(&last).unwrap();
    assert_eq!(loaded.state.as_ref(), Some(&state));
    assert_eq!(
        std::fs::read(last.join(checkpoint::WEIGHTS_FILE)).unwrap(),
        before
    );
    let names: Vec<String> = std::fs::read_dir(&fs.0)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    assert!(names.iter().all(|n| !n.contains(".tmp")), "{names:?}");

    // An output file written atomically is complete or absent: a new one stays absent, an old
    // one keeps its old content, and no temporary file is left.
    let big = vec![b'x'; before.len()];
    let table = fs.0.join("table.json");
    let e = bipose_geom::io::write_atomic(&table, &big).unwrap_err();
    assert!(e.raw_os_error().is_some(), "{e}");
    assert!(!table.exists());
    std::fs::remove_file(fs.0.join("filler")).unwrap();
    bipose_geom::io::write_atomic(&table, b"{\"old\": true}").unwrap();
    fill(&fs.0, before.len() / 2);
    assert!(bipose_geom::io::write_atomic(&table, &big).is_err());
    assert_eq!(std::fs::read(&table).unwrap(), b"{\"old\": true}");
    let names: Vec<String> = std::fs::read_dir(&fs.0)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    assert_eq!(names.len(), 3, "last/, table.json, filler only: {names:?}");
}
