//! Fuzz target: the YCB-Video `-meta.mat` reader (`bipose_data::ycb::read_meta`).
//!
//! `read_meta` only takes a path, so each input is written to a file under
//! `$BIPOSE_FUZZ_TMP` (default: the system temp dir; the run script points it
//! at /dev/shm) and read back: slower than an in-memory entry point but it
//! tests the real function. Invariants: no panic; on `Ok`, one class index
//! per pose, poses finite and `factor_depth` positive and finite.
#![no_main]

use bipose_data::ycb::read_meta;
use libfuzzer_sys::fuzz_target;

fn scratch(name: &str) -> std::path::PathBuf {
    let dir = std::env::var_os("BIPOSE_FUZZ_TMP").map(std::path::PathBuf::from).unwrap_or_else(std::env::temp_dir);
    dir.join(format!("bipose-fuzz-{}-{name}", std::process::id()))
}

fuzz_target!(|data: &[u8]| {
    let path = scratch("meta.mat");
    if std::fs::write(&path, data).is_err() {
        return;
    }
    if let Ok(meta) = read_meta(&path) {
        assert_eq!(meta.poses.len(), meta.cls_indexes.len());
        assert!(meta.poses.iter().all(|p| p.is_finite()));
        assert!(meta.factor_depth.is_finite() && meta.factor_depth > 0.0);
        if let Some(c) = &meta.center {
            assert_eq!(c.len(), meta.poses.len());
        }
    }
});
