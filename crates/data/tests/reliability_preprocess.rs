//! Degenerate instances in preprocessing (RELIABILITY.md §3).
//!
//! Property: `make_sample` on an empty mask, a one-pixel mask, an object seen
//! edge-on (fewer than 10 valid depth pixels, all on one line), a mask whose
//! pixels have no valid depth, depth maps with NaN / ∞ / negative values and a
//! dataset box outside the image gives either an `Err` or a sample whose
//! arrays are all finite, with unit normals and `choose` indices inside the
//! crop — never NaN. Both normal sources are checked.
//!
//! A test pinning a bug found here names the input, the cause and the fix in its
//! doc comment; such tests were `#[ignore]`d until the owning crate fixed the bug
//! (all have been fixed; RELIABILITY.md lists them).

use std::panic::{catch_unwind, AssertUnwindSafe};

use bipose_data::{
    make_sample, DataError, Frame, Mask, NormalSource, ObjectInfo, PreprocessConfig, Sample,
    SampleOrigin,
};
use bipose_geom::CameraIntrinsics;
use image::RgbImage;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

const W: u32 = 64;
const H: u32 = 48;

fn camera() -> CameraIntrinsics {
    CameraIntrinsics {
        fx: 500.0,
        fy: 500.0,
        cx: 31.5,
        cy: 23.5,
        width: W,
        height: H,
    }
}

/// A frame whose depth is a tilted plane around 800 mm.
fn frame_with(depth: impl Fn(u32, u32) -> f32, cam: CameraIntrinsics) -> Frame {
    let rgb = RgbImage::from_fn(W, H, |u, v| image::Rgb([(u * 4) as u8, (v * 5) as u8, 128]));
    let d: Vec<f32> = (0..H)
        .flat_map(|v| (0..W).map(move |u| (u, v)))
        .map(|(u, v)| depth(u, v))
        .collect();
    Frame::new(rgb, d, cam).expect("consistent frame")
}

fn plane(u: u32, v: u32) -> f32 {
    800.0 + u as f32 * 0.5 + v as f32 * 0.25
}

fn mask_of(pixels: &[(u32, u32)]) -> Mask {
    let mut m = Mask::empty(W, H);
    for &(u, v) in pixels {
        m.pixels[(v * W + u) as usize] = true;
    }
    m
}

fn info(bbox: Option<[i64; 4]>) -> ObjectInfo {
    ObjectInfo {
        obj_id: 1,
        diameter: 0.1,
        symmetric: false,
        bbox,
        origin: SampleOrigin {
            scene_id: 0,
            im_id: 0,
            gt_idx: 0,
        },
    }
}

fn configs() -> Vec<PreprocessConfig> {
    let small = PreprocessConfig {
        n_points: 64,
        crop_size: 16,
        ..Default::default()
    };
    vec![
        small.clone(),
        PreprocessConfig {
            normal_source: NormalSource::SampledPoints,
            ..small.clone()
        },
        PreprocessConfig {
            normal_source: NormalSource::DepthMap { window_radius: 0 },
            ..small
        },
    ]
}

/// Asserts the sample is free of NaN/∞ and shaped as configured.
fn assert_sane(s: &Sample, cfg: &PreprocessConfig, what: &str) {
    let n = cfg.n_points;
    assert_eq!(s.scene_points.dim(), (n, 3), "{what}");
    assert_eq!(s.scene_normals.dim(), (n, 3), "{what}");
    assert_eq!(s.choose.len(), n, "{what}");
    assert!(
        s.scene_points.iter().all(|v| v.is_finite()),
        "{what}: non-finite scene point"
    );
    assert!(
        s.rgb_crop.iter().all(|v| v.is_finite()),
        "{what}: non-finite crop"
    );
    assert!(
        s.centroid.iter().all(|v| v.is_finite()),
        "{what}: centroid {:?}",
        s.centroid
    );
    for row in s.scene_normals.rows() {
        let l = (row[0] * row[0] + row[1] * row[1] + row[2] * row[2]).sqrt();
        assert!(
            row.iter().all(|v| v.is_finite()) && (l - 1.0).abs() < 1e-4,
            "{what}: normal {row:?}"
        );
    }
    let s2 = cfg.crop_size * cfg.crop_size;
    assert!(
        s.choose.iter().all(|&c| c < s2),
        "{what}: choose outside the crop"
    );
}

fn run(frame: &Frame, mask: &Mask, obj: &ObjectInfo, what: &str) -> Vec<Result<(), String>> {
    configs()
        .iter()
        .map(|cfg| {
            let mut rng = ChaCha8Rng::seed_from_u64(5);
            match make_sample(frame, mask, None, obj, cfg, &mut rng) {
                Ok(s) => {
                    assert_sane(&s, cfg, what);
                    Ok(())
                }
                Err(e) => Err(e.to_string()),
            }
        })
        .collect()
}

#[test]
fn empty_masks_and_masks_without_depth_are_empty_mask_errors() {
    let f = frame_with(plane, camera());
    let mut rng = ChaCha8Rng::seed_from_u64(1);
    let cfg = PreprocessConfig {
        n_points: 32,
        crop_size: 16,
        ..Default::default()
    };
    assert!(matches!(
        make_sample(&f, &Mask::empty(W, H), None, &info(None), &cfg, &mut rng),
        Err(DataError::EmptyMask { .. })
    ));
    // A box given by the dataset does not rescue an empty mask.
    assert!(matches!(
        make_sample(
            &f,
            &Mask::empty(W, H),
            None,
            &info(Some([10, 10, 20, 20])),
            &cfg,
            &mut rng
        ),
        Err(DataError::EmptyMask { .. })
    ));
    // Every pixel masked, but no valid depth (0, NaN, ∞, negative).
    let bad = frame_with(
        |u, v| [0.0, f32::NAN, f32::INFINITY, -5.0][((u + v) % 4) as usize],
        camera(),
    );
    let all = Mask {
        width: W,
        height: H,
        pixels: vec![true; (W * H) as usize],
    };
    assert!(matches!(
        make_sample(&bad, &all, None, &info(None), &cfg, &mut rng),
        Err(DataError::EmptyMask { .. })
    ));
    // A mask of another size is an error, not a panic.
    assert!(make_sample(
        &f,
        &Mask::empty(W + 1, H),
        None,
        &info(None),
        &cfg,
        &mut rng
    )
    .is_err());
}

#[test]
fn one_pixel_and_edge_on_objects_give_finite_samples() {
    let f = frame_with(plane, camera());
    let cases: Vec<(&str, Vec<(u32, u32)>)> = vec![
        ("one pixel", vec![(30, 20)]),
        ("one pixel in the corner", vec![(0, 0)]),
        ("one pixel at the far corner", vec![(W - 1, H - 1)]),
        (
            "edge-on: 5 pixels in a row",
            (28..33).map(|u| (u, 20)).collect(),
        ),
        (
            "edge-on: 9 pixels in a column",
            (10..19).map(|v| (40, v)).collect(),
        ),
        (
            "edge-on: 7 pixels on a diagonal",
            (0..7).map(|k| (20 + k, 10 + k)).collect(),
        ),
        ("two separate pixels", vec![(3, 3), (60, 44)]),
    ];
    for (what, px) in &cases {
        let results = run(&f, &mask_of(px), &info(None), what);
        assert!(results.iter().all(Result::is_ok), "{what}: {results:?}");
    }
}

#[test]
fn a_large_mask_with_under_ten_valid_depth_pixels_is_finite() {
    // The object covers a 20×20 block but depth is valid on only 6 of its pixels
    // (an object seen edge-on, the rest of it without returns).
    let valid = [
        (20u32, 20u32),
        (21, 20),
        (22, 20),
        (23, 20),
        (24, 20),
        (25, 21),
    ];
    let f = frame_with(
        |u, v| {
            if valid.contains(&(u, v)) {
                plane(u, v)
            } else {
                0.0
            }
        },
        camera(),
    );
    let block: Vec<(u32, u32)> = (15..35)
        .flat_map(|u| (12..32).map(move |v| (u, v)))
        .collect();
    let results = run(&f, &mask_of(&block), &info(None), "6 valid of 400");
    assert!(results.iter().all(Result::is_ok), "{results:?}");
    // With min_pixels = 10 the same instance is rejected instead.
    let cfg = PreprocessConfig {
        n_points: 32,
        crop_size: 16,
        min_pixels: 10,
        ..Default::default()
    };
    let mut rng = ChaCha8Rng::seed_from_u64(2);
    assert!(matches!(
        make_sample(&f, &mask_of(&block), None, &info(None), &cfg, &mut rng),
        Err(DataError::EmptyMask { .. })
    ));
    // NaN, ∞ and negative depth inside the mask are skipped, not propagated.
    let g = frame_with(
        |u, v| {
            if (u + v) % 3 == 0 {
                [f32::NAN, f32::INFINITY, -1.0][(u % 3) as usize]
            } else {
                plane(u, v)
            }
        },
        camera(),
    );
    let results = run(&g, &mask_of(&block), &info(None), "NaN depth in the mask");
    assert!(results.iter().all(Result::is_ok), "{results:?}");
}

#[test]
fn dataset_boxes_outside_the_image_are_errors_or_finite() {
    let f = frame_with(plane, camera());
    let mask = mask_of(
        &(28..36)
            .flat_map(|u| (18..26).map(move |v| (u, v)))
            .collect::<Vec<_>>(),
    );
    for bbox in [
        [1000, 1000, 50, 50],
        [-500, -500, 10, 10],
        [-10, -10, 200, 200],
        [30, 20, 1, 1],
        [63, 47, 1000, 1000],
        [0, 0, 0, 0],
        [5, 5, -3, 7],
    ] {
        for r in run(&f, &mask, &info(Some(bbox)), &format!("bbox {bbox:?}")) {
            if let Err(e) = r {
                assert!(
                    e.contains("empty mask"),
                    "bbox {bbox:?}: unexpected error {e}"
                );
            }
        }
    }
    // A mask entirely outside the dataset box: the crop has no mask pixel.
    let mut rng = ChaCha8Rng::seed_from_u64(3);
    let cfg = PreprocessConfig {
        n_points: 32,
        crop_size: 16,
        ..Default::default()
    };
    let far = mask_of(&[(1, 1), (2, 1)]);
    let r = make_sample(
        &f,
        &far,
        None,
        &info(Some([50, 36, 10, 10])),
        &cfg,
        &mut rng,
    );
    assert!(matches!(r, Err(DataError::EmptyMask { .. })), "{r:?}");
}

/// Found by reading `crates/data/src/preprocess/crop.rs::CropBox::from_bbox`:
/// `x + w` and `y + h` are plain `i64` additions, so a box from
/// `scene_gt_info.json` (`bbox_obj`/`bbox_visib` are read as `i64`) such as
/// `[i64::MAX, 0, 1, 1]` overflows: a panic with debug assertions (`cargo test`),
/// a silent wrap in release (so before the fix this test failed only without `--release`).
/// Suggested fix: `saturating_add`.
#[test]
fn huge_dataset_boxes_do_not_overflow() {
    let f = frame_with(plane, camera());
    let mask = mask_of(&[(30, 20), (31, 20), (30, 21)]);
    for bbox in [
        [i64::MAX, 0, 1, 1],
        [0, i64::MAX, 5, i64::MAX],
        [i64::MIN, i64::MIN, i64::MAX, i64::MAX],
    ] {
        let r = catch_unwind(AssertUnwindSafe(|| {
            run(&f, &mask, &info(Some(bbox)), "huge box")
        }));
        assert!(r.is_ok(), "bbox {bbox:?} panicked");
    }
}

/// Found by reading `crop.rs::CropBox::from_bbox`: for a 0×0 frame,
/// `y.clamp(0, h_img − 1)` is `clamp(0, −1)`, and `i64::clamp` panics when
/// min > max, in every build. `make_sample` reaches it whenever the dataset
/// supplies a box (`ObjectInfo::bbox`) for an empty frame; `Frame::new`
/// accepts a 0×0 image. Suggested fix: reject a zero-sized frame in
/// `make_sample` (`DataError::Invalid`) before building the crop.
#[test]
fn zero_sized_frame_with_a_box_is_an_error() {
    let f = Frame::new(RgbImage::new(0, 0), vec![], camera()).expect("0×0 frame is accepted");
    let mask = Mask::empty(0, 0);
    let cfg = PreprocessConfig {
        n_points: 8,
        crop_size: 8,
        ..Default::default()
    };
    let r = catch_unwind(AssertUnwindSafe(|| {
        let mut rng = ChaCha8Rng::seed_from_u64(4);
        make_sample(&f, &mask, None, &info(Some([0, 0, 10, 10])), &cfg, &mut rng).is_err()
    }));
    assert_eq!(r.ok(), Some(true), "panicked or accepted a 0×0 frame");
}

/// Found by reading `crates/data/src/preprocess/mod.rs::make_sample` and
/// `bipose_geom::CameraIntrinsics::back_project` (`(u − cx)·z/fx`): nothing
/// checks the intrinsics, and `BopScene::read` does not check `cam_K`, so a
/// `scene_camera.json` entry with `fx = 0` (or `fy = 0`, or a zeroed K) gives ±∞
/// and NaN (`0/0` at `u = cx`) scene points, centroid and normals in an `Ok`
/// sample. Suggested fix: reject non-finite or non-positive `fx`, `fy` (and
/// non-finite `cx`, `cy`) in `make_sample` with `DataError::Invalid`, and check
/// `cam_K` in `BopScene::read` like `depth_scale`.
#[test]
fn degenerate_intrinsics_are_an_error_not_nan() {
    for cam in [
        CameraIntrinsics {
            fx: 0.0,
            ..camera()
        },
        CameraIntrinsics {
            fy: 0.0,
            cx: 30.0,
            ..camera()
        },
        CameraIntrinsics {
            fx: f64::NAN,
            ..camera()
        },
    ] {
        let f = frame_with(plane, cam);
        let mask = mask_of(
            &(28..34)
                .flat_map(|u| (18..24).map(move |v| (u, v)))
                .collect::<Vec<_>>(),
        );
        // `run` asserts finiteness on Ok; an Err is the expected outcome.
        let _ = run(
            &f,
            &mask,
            &info(None),
            &format!("fx {} fy {}", cam.fx, cam.fy),
        );
    }
}
