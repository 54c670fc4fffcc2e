//! Fuzz target: the LineMOD `gt.yml` reader (`bipose_data::linemod::read_gt_yml`,
//! serde-saphyr underneath).
//!
//! `read_gt_yml` only takes a path, so each input is written to a file under
//! `$BIPOSE_FUZZ_TMP` (default: the system temp dir; the run script uses
//! /dev/shm). Invariants: no panic, no hang, no runaway allocation (YAML
//! anchors/aliases can expand exponentially: `-rss_limit_mb` and `-timeout`
//! catch that). Non-finite values (`.nan`, `.inf` are YAML floats) are not
//! asserted here; `crates/data/tests/reliability_readers.rs` checks them.
#![no_main]

use bipose_data::linemod::read_gt_yml;
use libfuzzer_sys::fuzz_target;

fn scratch(name: &str) -> std::path::PathBuf {
    let dir = std::env::var_os("BIPOSE_FUZZ_TMP")
        .map(std::path::PathBuf::from)
        .unwrap_or_else(std::env::temp_dir);
    dir.join(format!("bipose-fuzz-{}-{name}", std::process::id()))
}

fuzz_target!(|data: &[u8]| {
    let path = scratch("gt.yml");
    if std::fs::write(&path, data).is_err() {
        return;
    }
    if let Ok(gt) = read_gt_yml(&path) {
        for list in gt.values() {
            for e in list {
                let _ = e.pose();
            }
        }
    }
});
