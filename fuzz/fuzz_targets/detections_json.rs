//! Fuzz target: the BOP detections / segmentation JSON reader
//! (`bipose_data::predicted::Detections::parse`, what `Detections::read` runs on the
//! file's bytes) and the COCO RLE codec behind it.
//!
//! Invariants: no panic. On `Ok`: at most one kept detection per entry; every kept score
//! and bbox finite (w, h ≥ 0); every RLE's compressed string decodes back to the same
//! runs; for masks of at most 2¹⁶ pixels, the decoded mask has `area()` pixels, re-encodes
//! to the same pixels, and asking for it at another frame size is an `Err`; a bbox-only
//! detection gives a mask at any frame size.
#![no_main]

use std::path::Path;

use bipose_data::predicted::{Detections, Rle};
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    let path = Path::new("fuzz-detections.json");
    let Ok(d) = Detections::parse(data, path) else {
        return;
    };
    assert!(d.kept() <= d.entries());
    assert!(d.bbox_only() <= d.kept());
    for det in d.iter() {
        assert!(det.score.is_finite());
        assert!(det.bbox.iter().all(|v| v.is_finite()) && det.bbox[2] >= 0.0 && det.bbox[3] >= 0.0);
        match &det.rle {
            Some(rle) => {
                let s = rle.to_compressed();
                let back = Rle::from_compressed(rle.height, rle.width, &s)
                    .expect("an accepted RLE re-encodes to a valid string");
                assert_eq!(&back, rle);
                let (w, h) = (rle.width, rle.height);
                if u64::from(w) * u64::from(h) <= 1 << 16 {
                    let m = det.mask(path, w, h).expect("the RLE's own size");
                    let area = rle.area();
                    assert_eq!(m.as_ref().map_or(0, |m| m.count() as u64), area);
                    if let Some(m) = m {
                        let again = Rle::from_mask(&m);
                        assert_eq!(again.area(), area);
                        assert_eq!(again.to_mask(), m);
                    }
                    assert!(det.mask(path, w + 1, h).is_err());
                }
            }
            None => {
                let _ = det.mask(path, 64, 48).expect("bbox-only masks fit any frame");
            }
        }
    }
});
