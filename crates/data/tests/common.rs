//! Helpers shared by the integration tests (included with `mod common;`).
#![allow(dead_code)]
#![allow(clippy::unwrap_used)]

/// The shared real-data folder, or `None` (with a skip message) when absent; panics
/// instead under `BIPOSE_REQUIRE_DATA=1` (see `bipose_testkit::shared_data`).
#[allow(unused_imports)]
pub use bipose_testkit::shared_data;

/// A fresh, unique temporary folder for fixtures, removed when dropped.
pub fn temp_dir(tag: &str) -> bipose_testkit::ScratchDir {
    bipose_testkit::ScratchDir::new(&format!("data-{tag}"))
}
