//! Normals on a real YCB-Video depth frame (`shared/data/ycbv-original`,
//! frame 000001, camera 1 intrinsics, depth = png / 10000 m). Skips when the
//! data folder is absent (fails instead with `BIPOSE_REQUIRE_DATA=1`).
//!
//! Checks: every valid pixel gets a unit normal facing the camera; on the
//! gelatin box (class 8, a box with planar faces) the depth-map normals and
//! the point-cloud normals (Open3D-style, 2 cm / 30 nn) of 1000 FPS-sampled
//! object points agree closely (median angle), as two estimates of the same
//! surface should.

#![allow(clippy::unwrap_used, clippy::expect_used)]

use bipose_geom::CameraIntrinsics;
use bipose_ppf::{estimate_normals, farthest_point_sampling, normals_from_depth, NormalParams};
use nalgebra::Vector3;

#[test]
fn ycbv_depth_normals_agree_with_cloud_normals() {
    let (Some(dp), Some(lp)) = (
        bipose_testkit::shared_data("ycbv-original/data/000001-depth.png"),
        bipose_testkit::shared_data("ycbv-original/data/000001-label.png"),
    ) else {
        return;
    };
    let depth_img = image::open(&dp).expect("depth png");
    let depth16 = depth_img.as_luma16().expect("16-bit depth");
    let label_img = image::open(&lp).expect("label png");
    let label = label_img.to_luma8();
    let (w, h) = (depth16.width() as usize, depth16.height() as usize);
    let depth: Vec<f32> = depth16
        .as_raw()
        .iter()
        .map(|&d| d as f32 / 10000.0)
        .collect();
    let k = CameraIntrinsics::ycbv_uw();
    // Window radius 6 (13×13 px ≈ 1.3 cm at 1 m with fx ≈ 1067): measured median
    // angles to the cloud normals were 10.8° (r = 2), 7.1° (4), 4.7° (6), 3.3° (8),
    // i.e. small windows are dominated by the sensor's depth noise.
    let nr = normals_from_depth(&depth, w, h, &k, 6);
    assert_eq!(nr.len(), w * h);
    let mut valid = 0;
    for (i, n) in nr.iter().enumerate() {
        let z = depth[i];
        assert_eq!(n.is_some(), z > 0.0, "pixel {i}");
        if let Some(n) = n {
            let p = k.back_project((i % w) as f64, (i / w) as f64, z as f64);
            assert!((n.norm() - 1.0).abs() < 1e-9);
            assert!(n.dot(&-p) >= 0.0, "pixel {i} faces away");
            valid += 1;
        }
    }
    assert!(valid > w * h / 2, "only {valid} valid pixels");

    // Gelatin box pixels with depth.
    let obj: Vec<usize> = (0..w * h)
        .filter(|&i| label.as_raw()[i] == 8 && depth[i] > 0.0)
        .collect();
    assert!(obj.len() > 1000, "{} object pixels", obj.len());
    let pts: Vec<Vector3<f64>> = obj
        .iter()
        .map(|&i| k.back_project((i % w) as f64, (i / w) as f64, depth[i] as f64))
        .collect();
    let pick = farthest_point_sampling(&pts, 1000, 0).unwrap();
    let sample: Vec<Vector3<f64>> = pick.iter().map(|&j| pts[j]).collect();
    let cloud_n = estimate_normals(&sample, &NormalParams::default(), &Vector3::zeros());
    let mut angles: Vec<f64> = pick
        .iter()
        .zip(&cloud_n)
        .map(|(&j, c)| {
            let d = nr[obj[j]].unwrap();
            d.dot(c).clamp(-1.0, 1.0).acos().to_degrees()
        })
        .collect();
    angles.sort_by(|a, b| a.total_cmp(b));
    let median = angles[angles.len() / 2];
    eprintln!("gelatin box: median angle depth-map vs cloud normals {median:.2} deg");
    assert!(median < 8.0, "median angle {median}");
}
