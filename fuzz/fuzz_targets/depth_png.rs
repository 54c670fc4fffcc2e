//! Fuzz target: the image readers behind the frame loader
//! (`bipose_data::frame::load_depth_mm`, `load_mask`, `load_gray8`).
//!
//! They only take paths (the decoder picks the format from the `.png`
//! extension), so each input is written to a file under `$BIPOSE_FUZZ_TMP`
//! (default: the system temp dir; the run script uses /dev/shm).
//! Invariants: no panic, no allocation beyond the decoder's limits; on `Ok`
//! the depth map has `width·height` values and the mask `width·height` pixels.
#![no_main]

use bipose_data::frame::{load_depth_mm, load_gray8, load_mask, MaskRule};
use libfuzzer_sys::fuzz_target;

fn scratch(name: &str) -> std::path::PathBuf {
    let dir = std::env::var_os("BIPOSE_FUZZ_TMP")
        .map(std::path::PathBuf::from)
        .unwrap_or_else(std::env::temp_dir);
    dir.join(format!("bipose-fuzz-{}-{name}", std::process::id()))
}

fuzz_target!(|data: &[u8]| {
    let path = scratch("depth.png");
    if std::fs::write(&path, data).is_err() {
        return;
    }
    if let Ok((d, w, h)) = load_depth_mm(&path, 1.0) {
        assert_eq!(d.len(), w as usize * h as usize);
    }
    if let Ok(m) = load_mask(&path, MaskRule::NonZero) {
        assert_eq!(m.pixels.len(), m.width as usize * m.height as usize);
    }
    let _ = load_gray8(&path);
});
