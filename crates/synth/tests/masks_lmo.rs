//! `check_gt_info` on the real LM-O test scene 000002 (`../shared/data/lmo`: 200 images,
//! 1517 GT instances, BOP's own `scene_gt_info.json`, no depth images): the full silhouettes
//! rendered with bop_toolkit's pixel centres reproduce `bbox_obj` and `px_count_all`.
//!
//! Measured on 2026-12-18 (`bipose masks --check-gt-info --root ../shared/data/lmo`, see
//! `benchmarks/accuracy.md`, "Mask pixel convention"): half-integer centres give
//! `bbox_obj` equal on 1512 / 1517 instances (99.7 %; the other five differ by one pixel in one
//! number) and `px_count_all` within 0.09 % everywhere (median 0); integer centres, the mask
//! tool's convention before, `bbox_obj` equal on 6.2 %. The bounds below leave a margin.
//!
//! Skips with a message when the data is absent, fails instead under `BIPOSE_REQUIRE_DATA=1`.

use bipose_synth::masks::check_gt_info;
use bipose_synth::raster::PixelCentre;
use bipose_testkit::{require_paths, shared_data_root};

#[test]
fn lmo_gt_info_is_reproduced_with_bop_pixel_centres() {
    let lmo = shared_data_root().join("lmo");
    let scene = lmo.join("test/000002");
    let mut needed = vec![
        lmo.join("camera.json"),
        lmo.join("models/models_info.json"),
        scene.join("scene_camera.json"),
        scene.join("scene_gt.json"),
        scene.join("scene_gt_info.json"),
    ];
    needed
        .extend([1, 5, 6, 8, 9, 10, 11, 12].map(|id| lmo.join(format!("models/obj_{id:06}.ply"))));
    if require_paths(&needed).is_none() {
        return;
    }
    let half = check_gt_info(&lmo, "test", PixelCentre::HalfInteger, &|_, _| {})
        .unwrap_or_else(|e| panic!("{e}"));
    let s = half.summary;
    assert_eq!(s.instances, 1517, "{s:?}");
    assert!(s.bbox_equal >= 0.99, "{s:?}");
    assert_eq!(s.bbox_within_1px, 1.0, "{s:?}");
    assert_eq!(s.px_within_1pct, 1.0, "{s:?}");
    assert!(s.px_rel_err_max < 0.002, "{s:?}");
    assert!(s.px_rel_err_median < 1e-3, "{s:?}");

    // Integer centres move the silhouette half a pixel: most boxes differ by one pixel.
    let int = check_gt_info(&lmo, "test", PixelCentre::Integer, &|_, _| {})
        .unwrap_or_else(|e| panic!("{e}"));
    assert!(int.summary.bbox_equal < 0.2, "{:?}", int.summary);
    assert!(int.summary.bbox_within_1px > 0.99, "{:?}", int.summary);
}
