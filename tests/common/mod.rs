//! Process helpers shared by the end-to-end tests of the `bipose` binary (`tests/cli.rs`,
//! `tests/datasets.rs`): run it, demand success, make a scratch folder, read JSON.
#![allow(dead_code, clippy::unwrap_used)]

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

/// The `bipose` binary of this build.
pub fn bin() -> Command {
    Command::new(env!("CARGO_BIN_EXE_bipose"))
}

/// A fresh, empty scratch folder `bipose-<suite>-<name>-…` under the temp dir, removed when
/// dropped (kept with `BIPOSE_KEEP_SCRATCH=1`).
pub fn tmp(suite: &str, name: &str) -> bipose_testkit::ScratchDir {
    bipose_testkit::ScratchDir::new(&format!("{suite}-{name}"))
}

/// Runs `bipose args…` to completion.
pub fn run(args: &[&str]) -> Output {
    bin().args(args).output().expect("the binary runs")
}

/// Runs `bipose args…`, which must succeed, and returns its stdout.
pub fn ok(args: &[&str]) -> String {
    ok_with_stderr(args).0
}

/// Runs `bipose args…`, which must succeed, and returns `(stdout, stderr)`.
pub fn ok_with_stderr(args: &[&str]) -> (String, String) {
    let o = run(args);
    let (out, err) = (
        String::from_utf8_lossy(&o.stdout).into_owned(),
        String::from_utf8_lossy(&o.stderr).into_owned(),
    );
    assert!(o.status.success(), "bipose {args:?} failed:\n{out}\n{err}");
    (out, err)
}

/// Runs `bipose args…`, which must succeed, and returns stdout followed by stderr.
pub fn ok_all(args: &[&str]) -> String {
    let (out, err) = ok_with_stderr(args);
    out + &err
}

/// A path as `&str` (the tests' paths are UTF-8).
pub fn s(p: &Path) -> &str {
    p.to_str().unwrap()
}

/// A JSON file, parsed.
pub fn json(p: &Path) -> serde_json::Value {
    serde_json::from_str(&std::fs::read_to_string(p).unwrap()).unwrap()
}

/// `../shared/data` (the data-dependent tests skip without it, and fail instead under
/// `BIPOSE_REQUIRE_DATA=1`, which `.ci/run` sets when the folder exists).
pub fn shared() -> PathBuf {
    bipose_testkit::shared_data_root()
}
