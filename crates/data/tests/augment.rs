//! Augmentation: each part changes what it should and nothing else.

#![allow(clippy::unwrap_used)]

use bipose_data::augment::{
    augment_frame, augment_pose, color_jitter, depth_noise, paste_occluders, random_cutouts,
    replace_background, AugmentConfig, Background, ColorJitter,
};
use bipose_data::{make_sample, Frame, Mask, ObjectInfo, PreprocessConfig, SampleOrigin};
use bipose_geom::{CameraIntrinsics, ModelToCamera};
use nalgebra::{Rotation3, Vector3};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

fn frame() -> Frame {
    let rgb = image::RgbImage::from_fn(64, 48, |u, v| {
        image::Rgb([(u * 3) as u8, (v * 4) as u8, 90])
    });
    let depth = (0..64 * 48).map(|i| 800.0 + (i % 7) as f32).collect();
    Frame::new(
        rgb,
        depth,
        CameraIntrinsics {
            fx: 60.0,
            fy: 60.0,
            cx: 32.0,
            cy: 24.0,
            width: 64,
            height: 48,
        },
    )
    .unwrap()
}

fn square_mask(x0: u32, y0: u32, s: u32) -> Mask {
    let mut m = Mask::empty(64, 48);
    for v in y0..y0 + s {
        for u in x0..x0 + s {
            m.pixels[(v * 64 + u) as usize] = true;
        }
    }
    m
}

#[test]
fn pose_augmentation_keeps_model_frame_coordinates() {
    let f = frame();
    let mask = square_mask(20, 10, 20);
    let gt = ModelToCamera::new(
        *Rotation3::from_euler_angles(0.3, -0.2, 1.0).matrix(),
        Vector3::new(0.01, -0.02, 0.8),
    );
    let info = ObjectInfo {
        obj_id: 1,
        diameter: 0.1,
        symmetric: false,
        bbox: None,
        origin: SampleOrigin {
            scene_id: 0,
            im_id: 0,
            gt_idx: 0,
        },
    };
    let cfg = PreprocessConfig {
        n_points: 200,
        crop_size: 32,
        ..Default::default()
    };
    let mut rng = ChaCha8Rng::seed_from_u64(5);
    let s0 = make_sample(&f, &mask, Some(gt), &info, &cfg, &mut rng).unwrap();
    let mut s1 = s0.clone();
    augment_pose(&mut s1, 5.0, 0.03, &mut rng);
    let g1 = s1.gt.unwrap();
    let rel = g1.cam_r_model * gt.cam_r_model.transpose();
    let angle = Rotation3::from_matrix(&rel).angle().to_degrees();
    assert!(
        angle > 0.01 && angle <= 5.0 * 3f64.sqrt() + 1e-9,
        "{angle}°"
    );
    let dt = g1.cam_t_model - gt.cam_t_model;
    assert!(dt.iter().all(|v| v.abs() <= 0.03 + 1e-12) && dt.norm() > 1e-6);
    let mut mean = Vector3::zeros();
    for j in 0..200 {
        let p = |s: &bipose_data::Sample| {
            Vector3::new(
                s.scene_points[[j, 0]] as f64,
                s.scene_points[[j, 1]] as f64,
                s.scene_points[[j, 2]] as f64,
            ) + s.centroid
        };
        let (x0, x1) = (p(&s0), p(&s1));
        mean += x1 - s1.centroid;
        assert!((gt.camera_to_model(&x0) - g1.camera_to_model(&x1)).norm() < 1e-6);
        let n0 = Vector3::new(
            s0.scene_normals[[j, 0]] as f64,
            s0.scene_normals[[j, 1]] as f64,
            s0.scene_normals[[j, 2]] as f64,
        );
        let n1 = Vector3::new(
            s1.scene_normals[[j, 0]] as f64,
            s1.scene_normals[[j, 1]] as f64,
            s1.scene_normals[[j, 2]] as f64,
        );
        assert!((gt.cam_r_model.transpose() * n0 - g1.cam_r_model.transpose() * n1).norm() < 1e-5);
    }
    assert!(mean.norm() / 200.0 < 1e-6, "re-centred");
}

#[test]
fn colour_jitter_brightness_only_scales_and_zero_is_identity() {
    let f = frame();
    let mut img = f.rgb.clone();
    let off = ColorJitter {
        brightness: 0.0,
        contrast: 0.0,
        saturation: 0.0,
        hue: 0.0,
    };
    color_jitter(&mut img, &off, &mut ChaCha8Rng::seed_from_u64(1));
    assert_eq!(img, f.rgb);
    let only_b = ColorJitter {
        brightness: 0.2,
        ..off
    };
    color_jitter(&mut img, &only_b, &mut ChaCha8Rng::seed_from_u64(1));
    let (a, b) = (f.rgb.get_pixel(40, 40), img.get_pixel(40, 40));
    let ratio = b[0] as f32 / a[0] as f32;
    assert!(
        (0.79..=1.21).contains(&ratio) && (ratio - 1.0).abs() > 1e-3,
        "{ratio}"
    );
    assert!((b[2] as f32 - a[2] as f32 * ratio).abs() <= 1.0);
    // Hue only: the grey level changes little, the colour does.
    let mut h = f.rgb.clone();
    color_jitter(
        &mut h,
        &ColorJitter { hue: 0.05, ..off },
        &mut ChaCha8Rng::seed_from_u64(2),
    );
    assert_ne!(h, f.rgb);
}

#[test]
fn background_occluders_and_depth_noise() {
    let mut f = frame();
    let mask = square_mask(20, 10, 20);
    let orig = f.clone();
    let mut rng = ChaCha8Rng::seed_from_u64(9);
    replace_background(
        &mut f,
        &mask,
        &Background::Images(vec![image::RgbImage::from_pixel(
            8,
            8,
            image::Rgb([1, 2, 3]),
        )]),
        &mut rng,
    );
    for v in 0..48 {
        for u in 0..64 {
            let want = if mask.get(u, v) {
                *orig.rgb.get_pixel(u, v)
            } else {
                image::Rgb([1, 2, 3])
            };
            assert_eq!(*f.rgb.get_pixel(u, v), want);
        }
    }
    // One 6×6 red occluder, pasted onto the target.
    let occ_img = image::RgbImage::from_pixel(64, 48, image::Rgb([255, 0, 0]));
    let occ_mask = square_mask(0, 0, 6);
    let mut m = mask.clone();
    let removed = paste_occluders(&mut f, &mut m, &[(occ_img, occ_mask)], &mut rng);
    assert_eq!(mask.count() - m.count(), removed);
    assert!(removed > 0);
    let red = (0..64 * 48)
        .filter(|&i| mask.pixels[i] && !m.pixels[i])
        .all(|i| *f.rgb.get_pixel(i as u32 % 64, i as u32 / 64) == image::Rgb([255, 0, 0]));
    assert!(red);
    let mut g = orig.clone();
    depth_noise(&mut g, 2.0, 0.25, &mut rng);
    let dropped = g.depth_mm.iter().filter(|&&d| d == 0.0).count() as f64 / g.depth_mm.len() as f64;
    assert!((dropped - 0.25).abs() < 0.03, "{dropped}");
    let diff: f64 = g
        .depth_mm
        .iter()
        .zip(&orig.depth_mm)
        .filter(|(a, _)| **a > 0.0)
        .map(|(a, b)| ((a - b) as f64).powi(2))
        .sum::<f64>();
    let kept = g.depth_mm.iter().filter(|&&d| d > 0.0).count() as f64;
    let sigma = (diff / kept).sqrt();
    assert!((sigma - 2.0).abs() < 0.2, "σ {sigma}");
}

#[test]
fn augment_frame_is_seeded_and_switchable() {
    let mask = square_mask(20, 10, 20);
    let cfg = AugmentConfig {
        background: Background::Noise,
        depth_noise_mm: 1.0,
        ..Default::default()
    };
    let run = |seed: u64, cfg: &AugmentConfig| {
        let mut f = frame();
        let mut m = mask.clone();
        let b = augment_frame(
            &mut f,
            &mut m,
            Some([20, 10, 20, 20]),
            cfg,
            &[],
            &mut ChaCha8Rng::seed_from_u64(seed),
        );
        (f.rgb, f.depth_mm, b)
    };
    let a = run(3, &cfg);
    assert_eq!(a, run(3, &cfg));
    assert_ne!(a.0, run(4, &cfg).0);
    let off = run(3, &AugmentConfig::off());
    assert_eq!(off.0, frame().rgb);
    assert_eq!(off.2, Some([20, 10, 20, 20]));
}

#[test]
fn cutouts_stay_in_the_box_and_leave_the_mask() {
    let mut f = frame();
    let before = f.clone();
    let mut mask = square_mask(20, 10, 20);
    let n0 = mask.pixels.iter().filter(|&&b| b).count();
    let mut rng = ChaCha8Rng::seed_from_u64(3);
    let removed = random_cutouts(&mut f, &mut mask, 3, 0.3, &mut rng);
    let n1 = mask.pixels.iter().filter(|&&b| b).count();
    assert!(removed > 0 && n1 == n0 - removed, "{n0} {n1} {removed}");
    for v in 0..48u32 {
        for u in 0..64u32 {
            let i = (v * 64 + u) as usize;
            let changed = f.depth_mm[i] != before.depth_mm[i];
            if changed {
                // Only inside (and just past) the target box, with no depth left.
                assert!((20..20 + 20 + 6).contains(&u) && (10..10 + 20 + 6).contains(&v));
                assert_eq!(f.depth_mm[i], 0.0);
                assert!(!mask.pixels[i]);
            }
        }
    }
    // An empty mask: nothing happens.
    let mut g = frame();
    let mut empty = Mask::empty(64, 48);
    assert_eq!(random_cutouts(&mut g, &mut empty, 3, 0.3, &mut rng), 0);
    assert_eq!(g.depth_mm, before.depth_mm);
}

#[test]
fn augment_config_is_a_serde_config_with_checked_ranges() {
    let a: AugmentConfig =
        serde_json::from_str(r#"{"depth_noise_mm": 2.0, "cutouts": 2}"#).unwrap();
    assert!(a.enabled && a.cutouts == 2 && a.depth_noise_mm == 2.0);
    assert_eq!(a.bbox_jitter_px, AugmentConfig::default().bbox_jitter_px);
    let off: AugmentConfig = serde_json::from_str(r#"{"enabled": false}"#).unwrap();
    assert!(!off.enabled);
    assert!(serde_json::from_str::<AugmentConfig>(r#"{"depth_nois_mm": 2.0}"#).is_err());
    let back: AugmentConfig =
        serde_json::from_str(&serde_json::to_string(&AugmentConfig::real_data()).unwrap()).unwrap();
    assert_eq!(back, AugmentConfig::real_data());
    AugmentConfig::real_data().validate().unwrap();
    let bad = AugmentConfig {
        depth_dropout: 1.5,
        ..AugmentConfig::default()
    };
    let e = bad.validate().unwrap_err().to_string();
    assert!(e.contains("dataset.augment.depth_dropout"), "{e}");
}
