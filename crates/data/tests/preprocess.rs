//! make_sample on analytic frames: a tilted plane seen by a pinhole camera.

#![allow(clippy::unwrap_used)]

mod common;

use bipose_data::preprocess::crop::{IMAGENET_MEAN, IMAGENET_STD};
use bipose_data::{
    make_sample, DataError, Frame, Mask, NormalSource, ObjectInfo, PreprocessConfig, SampleOrigin,
};
use bipose_geom::{CameraIntrinsics, ModelToCamera};
use nalgebra::Vector3;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

/// Plane n·x = d with n = normalize(0.2, −0.1, −1) (facing the camera), d chosen so z ≈ 0.8 at the centre.
fn plane_frame() -> (Frame, Vector3<f64>) {
    let k = CameraIntrinsics::linemod();
    let n = Vector3::new(0.2, -0.1, -1.0).normalize();
    let d = n.dot(&Vector3::new(0.0, 0.0, 0.8));
    let (w, h) = (640u32, 480u32);
    let mut depth = vec![0.0f32; (w * h) as usize];
    for v in 0..h {
        for u in 0..w {
            // ray r = ((u−cx)/fx, (v−cy)/fy, 1); z = d / (n·r)
            let r = Vector3::new((u as f64 - k.cx) / k.fx, (v as f64 - k.cy) / k.fy, 1.0);
            depth[(v * w + u) as usize] = (1000.0 * d / n.dot(&r)) as f32;
        }
    }
    let rgb =
        image::RgbImage::from_fn(w, h, |u, v| image::Rgb([(u / 3) as u8, (v / 2) as u8, 128]));
    (Frame::new(rgb, depth, k).unwrap(), n)
}

fn disc_mask(cx: i64, cy: i64, r: i64) -> Mask {
    let mut m = Mask::empty(640, 480);
    for v in 0..480i64 {
        for u in 0..640i64 {
            if (u - cx).pow(2) + (v - cy).pow(2) <= r * r {
                m.pixels[(v * 640 + u) as usize] = true;
            }
        }
    }
    m
}

fn info() -> ObjectInfo {
    ObjectInfo {
        obj_id: 5,
        diameter: 0.1,
        symmetric: false,
        bbox: None,
        origin: SampleOrigin {
            scene_id: 1,
            im_id: 2,
            gt_idx: 0,
        },
    }
}

#[test]
fn plane_sample_points_normals_and_choose() {
    let (frame, n_plane) = plane_frame();
    let mask = disc_mask(300, 200, 40);
    let gt = ModelToCamera::new(nalgebra::Matrix3::identity(), Vector3::new(0.0, 0.0, 0.8));
    for source in [
        NormalSource::DepthMap { window_radius: 2 },
        NormalSource::SampledPoints,
    ] {
        let cfg = PreprocessConfig {
            normal_source: source,
            ..Default::default()
        };
        let mut rng = ChaCha8Rng::seed_from_u64(1);
        let s = make_sample(&frame, &mask, Some(gt), &info(), &cfg, &mut rng).expect("sample");
        assert_eq!(s.scene_points.dim(), (1000, 3));
        assert_eq!(s.rgb_crop.dim(), (3, 128, 128));
        // Points are centred.
        for c in 0..3 {
            let mean: f64 = s
                .scene_points
                .column(c)
                .iter()
                .map(|&v| v as f64)
                .sum::<f64>()
                / 1000.0;
            assert!(mean.abs() < 1e-6, "mean {mean}");
        }
        // Every point lies on the plane (camera frame = centred + centroid).
        let d = n_plane.dot(&Vector3::new(0.0, 0.0, 0.8));
        for j in 0..1000 {
            let p = Vector3::new(
                s.scene_points[[j, 0]] as f64,
                s.scene_points[[j, 1]] as f64,
                s.scene_points[[j, 2]] as f64,
            ) + s.centroid;
            assert!((n_plane.dot(&p) - d).abs() < 1e-5, "off plane");
            let nr = Vector3::new(
                s.scene_normals[[j, 0]] as f64,
                s.scene_normals[[j, 1]] as f64,
                s.scene_normals[[j, 2]] as f64,
            );
            assert!((nr.norm() - 1.0).abs() < 1e-5);
            assert!(nr.dot(&(-p)) > 0.0, "{source:?}: normal faces the camera");
            assert!(
                (nr - n_plane).norm() < 1e-3,
                "{source:?}: normal {nr:?} vs {n_plane:?}"
            );
            // choose points at a crop pixel whose colour encodes roughly the same (u, v).
            let uv = frame.camera.project(&p).unwrap();
            let ch = s.choose[j];
            let (row, col) = (ch / 128, ch % 128);
            let red = (s.rgb_crop[[0, row, col]] * IMAGENET_STD[0] + IMAGENET_MEAN[0]) * 255.0;
            assert!(
                (3.0 * red as f64 - uv.x).abs() < 4.0,
                "red {red} vs u {}",
                uv.x
            );
            let green = (s.rgb_crop[[1, row, col]] * IMAGENET_STD[1] + IMAGENET_MEAN[1]) * 255.0;
            assert!(
                (2.0 * green as f64 - uv.y).abs() < 3.0,
                "green {green} vs v {}",
                uv.y
            );
        }
        assert_eq!(s.gt, Some(gt));
        assert_eq!(s.obj_id, 5);
        // Drawn without replacement: all distinct (the disc has ~5000 pixels).
        let mut c = s.choose.clone();
        c.dedup();
        assert!(c.len() > 900);
    }
}

#[test]
fn few_pixels_are_wrap_padded_and_seed_is_deterministic() {
    let (frame, _) = plane_frame();
    let mask = disc_mask(320, 240, 5); // 81 pixels
    let cfg = PreprocessConfig::default();
    let a = make_sample(
        &frame,
        &mask,
        None,
        &info(),
        &cfg,
        &mut ChaCha8Rng::seed_from_u64(3),
    )
    .unwrap();
    let count = mask.count();
    assert!(count < 1000);
    for j in count..1000 {
        for c in 0..3 {
            assert_eq!(a.scene_points[[j, c]], a.scene_points[[j - count, c]]);
        }
    }
    let big = disc_mask(320, 240, 60);
    let x = make_sample(
        &frame,
        &big,
        None,
        &info(),
        &cfg,
        &mut ChaCha8Rng::seed_from_u64(3),
    )
    .unwrap();
    let y = make_sample(
        &frame,
        &big,
        None,
        &info(),
        &cfg,
        &mut ChaCha8Rng::seed_from_u64(3),
    )
    .unwrap();
    let z = make_sample(
        &frame,
        &big,
        None,
        &info(),
        &cfg,
        &mut ChaCha8Rng::seed_from_u64(4),
    )
    .unwrap();
    assert_eq!(x.choose, y.choose);
    assert_ne!(x.choose, z.choose);
}

#[test]
fn empty_masks_and_bad_sizes_are_errors() {
    let (frame, _) = plane_frame();
    let cfg = PreprocessConfig::default();
    let mut rng = ChaCha8Rng::seed_from_u64(0);
    let err = make_sample(
        &frame,
        &Mask::empty(640, 480),
        None,
        &info(),
        &cfg,
        &mut rng,
    )
    .expect_err("empty");
    assert!(matches!(err, DataError::EmptyMask { .. }), "{err}");
    assert!(err.to_string().contains("image 2"), "{err}");
    // Mask set only where depth is invalid.
    let mut f2 = frame.clone();
    let mask = disc_mask(100, 100, 10);
    for (i, m) in mask.pixels.iter().enumerate() {
        if *m {
            f2.depth_mm[i] = 0.0;
        }
    }
    let err = make_sample(&f2, &mask, None, &info(), &cfg, &mut rng).expect_err("no depth");
    assert!(err.to_string().contains("0 with valid depth"), "{err}");
    let err =
        make_sample(&frame, &Mask::empty(10, 10), None, &info(), &cfg, &mut rng).expect_err("size");
    assert!(matches!(err, DataError::Invalid { .. }));
}
