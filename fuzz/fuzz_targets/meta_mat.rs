//! Fuzz target: the YCB-Video `-meta.mat` reader (`bipose_data::ycb::read_meta`).
//!
//! `read_meta` only takes a path, so each input is written to a file under
//! `$BIPOSE_FUZZ_TMP` (default: the system temp dir; the run script points it
//! at /dev/shm) and read back: slower than an in-memory entry point but it
//! tests the real function. Invariants: no panic; on `Ok`, one class index
//! per pose, poses finite and `factor_depth` positive and finite.
//!
//! Known bugs skipped: matfile 0.5.0 multiplies the dimensions of a numeric
//! array with an unchecked `i32` product (`src/parse.rs:617`) and rounds a
//! tag's byte count up to a multiple of 8 in unchecked `u32`
//! (`ceil_to_multiple`, `src/parse.rs:185`); both panic with debug assertions
//! (this target is built with `-a`). Both were found in the first minutes of
//! fuzzing and are pinned by the regression test
//! `meta_mat_dimension_product_overflow_is_an_error` in
//! `crates/data/tests/reliability_readers.rs`; [`known_matfile_overflow`] skips
//! such inputs (uncompressed data only: it cannot see inside compressed
//! variables) so the run can look for other bugs.
#![no_main]

use bipose_data::ycb::read_meta;
use libfuzzer_sys::fuzz_target;

fn scratch(name: &str) -> std::path::PathBuf {
    let dir = std::env::var_os("BIPOSE_FUZZ_TMP")
        .map(std::path::PathBuf::from)
        .unwrap_or_else(std::env::temp_dir);
    dir.join(format!("bipose-fuzz-{}-{name}", std::process::id()))
}

/// True when the input trips one of the two known matfile overflows: a word
/// that, read as a tag byte count, overflows `ceil_to_multiple(x, 8)`, or an
/// uncompressed top-level numeric variable whose dimensions' product
/// overflows `i32`.
fn known_matfile_overflow(data: &[u8]) -> bool {
    let big = data.get(126..128) == Some(b"MI");
    let u32_at = |k: usize| -> Option<u32> {
        let b: [u8; 4] = data.get(k..k + 4)?.try_into().ok()?;
        Some(if big {
            u32::from_be_bytes(b)
        } else {
            u32::from_le_bytes(b)
        })
    };
    if (128..data.len())
        .step_by(4)
        .any(|k| u32_at(k).is_some_and(|w| w > u32::MAX - 7))
    {
        return true;
    }
    let mut pos = 128usize;
    while let (Some(ty), Some(size)) = (u32_at(pos), u32_at(pos + 4)) {
        if ty == 14 {
            // flags subelement (16 bytes), then the dimensions subelement.
            let dpos = pos + 8 + 16;
            if let (Some(5), Some(n)) = (u32_at(dpos), u32_at(dpos + 4)) {
                let mut prod: Option<i32> = Some(1);
                for k in 0..(n as usize / 4).min(64) {
                    let Some(d) = u32_at(dpos + 8 + 4 * k) else {
                        break;
                    };
                    prod = prod.and_then(|p| p.checked_mul(d as i32));
                }
                if prod.is_none() {
                    return true;
                }
            }
        }
        if ty >> 16 != 0 {
            pos += 8; // small data element: tag and data in 8 bytes
            continue;
        }
        let step = 8
            + size as usize
            + if ty == 15 {
                0
            } else {
                (8 - size as usize % 8) % 8
            };
        pos = match pos.checked_add(step) {
            Some(p) => p,
            None => break,
        };
    }
    false
}

fuzz_target!(|data: &[u8]| {
    if known_matfile_overflow(data) {
        return;
    }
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
