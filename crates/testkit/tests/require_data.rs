//! `BIPOSE_REQUIRE_DATA=1` end to end: this test binary runs itself again with the variable
//! set, on a test that asks for a shared-data folder that does not exist. Without the variable
//! that test skips (passes); with it, it must fail and name the missing path. This is what
//! `.ci/run` relies on to keep the data-dependent tests from passing by skipping.

use std::process::Command;

const MISSING: &str = "no-such-folder-for-the-require-data-test";

/// Set by the parent for its child runs; in the ordinary suite the child does nothing (CI
/// runs the suite with `BIPOSE_REQUIRE_DATA=1`, where the child's panic is the point).
const CHILD: &str = "BIPOSE_REQUIRE_DATA_TEST_CHILD";

/// The child: skips without the variable, panics with it.
#[test]
fn child_asks_for_missing_shared_data() {
    if std::env::var_os(CHILD).is_none() {
        return;
    }
    if let Some(p) = bipose_testkit::shared_data(MISSING) {
        panic!("{} exists; this test needs it absent", p.display());
    }
}

#[test]
fn require_data_turns_a_skip_into_a_failure_naming_the_path() {
    let exe = std::env::current_exe().expect("the test binary's path");
    let run = |require: Option<&str>| {
        let mut c = Command::new(&exe);
        c.args([
            "--exact",
            "child_asks_for_missing_shared_data",
            "--test-threads=1",
            // The skip line is printed inside the test: without this the harness swallows it.
            "--nocapture",
        ]);
        c.env_remove("BIPOSE_REQUIRE_DATA").env(CHILD, "1");
        if let Some(v) = require {
            c.env("BIPOSE_REQUIRE_DATA", v);
        }
        c.output().expect("the test binary runs")
    };
    let skipped = run(None);
    let err = String::from_utf8_lossy(&skipped.stderr);
    assert!(skipped.status.success(), "{err}");
    assert!(err.contains("skipping:") && err.contains(MISSING), "{err}");
    // Anything but exactly `1` keeps the skip.
    assert!(run(Some("0")).status.success());
    let failed = run(Some("1"));
    let out = format!(
        "{}{}",
        String::from_utf8_lossy(&failed.stdout),
        String::from_utf8_lossy(&failed.stderr)
    );
    assert!(
        !failed.status.success(),
        "must fail under BIPOSE_REQUIRE_DATA=1:\n{out}"
    );
    assert!(
        out.contains("BIPOSE_REQUIRE_DATA=1") && out.contains(MISSING),
        "{out}"
    );
}
