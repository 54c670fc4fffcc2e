//! Fuzz target: the BOP19 results CSV reader (`bipose_metrics::csv::parse_bop_csv`)
//! and the writer round trip.
//!
//! Invariants: the reader never panics; every set of rows it accepts is
//! accepted again by the writer (`format_bop_csv`), and the written text
//! parses back to the same number of rows with the same ids.
#![no_main]

use std::path::Path;

use bipose_metrics::csv::{format_bop_csv, parse_bop_csv};
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    let Ok(text) = std::str::from_utf8(data) else {
        return;
    };
    let Ok(rows) = parse_bop_csv(text, Path::new("fuzz.csv")) else {
        return;
    };
    let out = match format_bop_csv(&rows) {
        Ok(s) => s,
        Err(e) => panic!("rows the reader accepted were rejected by the writer: {e}"),
    };
    let back = match parse_bop_csv(&out, Path::new("<rewritten>")) {
        Ok(b) => b,
        Err(e) => panic!("the writer's output does not parse: {e}\n{out}"),
    };
    assert_eq!(back.len(), rows.len());
    for (a, b) in rows.iter().zip(&back) {
        assert_eq!(
            (a.scene_id, a.im_id, a.obj_id),
            (b.scene_id, b.im_id, b.obj_id)
        );
    }
});
