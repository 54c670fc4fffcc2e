//! Helpers shared by the integration tests (included with `mod common;`).
#![allow(dead_code)]
#![allow(clippy::unwrap_used)]

use std::path::PathBuf;

/// The shared real-data folder, or `None` (with a skip message) when absent; panics
/// instead under `BIPOSE_REQUIRE_DATA=1` (see `bipose_testkit::shared_data`).
#[allow(unused_imports)]
pub use bipose_testkit::shared_data;

/// A fresh, unique temporary folder for fixtures.
pub fn temp_dir(tag: &str) -> PathBuf {
    use std::sync::atomic::{AtomicU64, Ordering};
    static N: AtomicU64 = AtomicU64::new(0);
    let k = N.fetch_add(1, Ordering::Relaxed);
    let nanos = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map(|d| d.as_nanos())
        .unwrap_or(0);
    let p = std::env::temp_dir().join(format!(
        "bipose-data-{tag}-{}-{k}-{nanos}",
        std::process::id()
    ));
    std::fs::create_dir_all(&p).expect("create temp dir");
    p
}
