//! Fuzz target: the YCB-Video keyframe list reader (`bipose_data::ycb::parse_keyframes`,
//! what `read_keyframes` runs on the file's text; the same line splitting and bound as
//! `read_list`).
//!
//! Invariants: no panic; on `Ok`, at most one keyframe per line, and every keyframe
//! printed as `VVVV/FFFFFF` parses back to itself.
#![no_main]

use std::path::Path;

use bipose_data::ycb::{parse_keyframe, parse_keyframes};
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    let Ok(text) = std::str::from_utf8(data) else {
        return;
    };
    let Ok(k) = parse_keyframes(text, Path::new("keyframe.txt")) else {
        return;
    };
    assert!(k.len() <= text.lines().count());
    for &(video, frame) in &k {
        assert_eq!(parse_keyframe(&format!("{video:04}/{frame:06}")), Ok((video, frame)));
    }
});
