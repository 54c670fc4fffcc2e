//! YCB-Video original layout: the two real frames in shared/data/ycbv-original.

#![allow(clippy::unwrap_used)]

mod common;

use bipose_data::ycb::{camera_for_entry, read_list, read_meta, YcbVideo};
use bipose_data::{make_sample, DataError, ObjectInfo, PreprocessConfig, SampleOrigin};
use nalgebra::Matrix3;
use rand::SeedableRng;

#[test]
fn meta_files_poses_classes_factor_depth() {
    let Some(root) = common::shared_data("ycbv-original") else {
        return;
    };
    // SOURCE.md: 000001 → [8, 14, 21], 000002 → [1, 3, 9, 11].
    for (entry, want) in [
        ("data/000001", vec![8u32, 14, 21]),
        ("data/000002", vec![1, 3, 9, 11]),
    ] {
        let meta = read_meta(&root.join(format!("{entry}-meta.mat"))).expect("meta");
        assert_eq!(meta.cls_indexes, want);
        assert_eq!(meta.poses.len(), want.len());
        assert!((meta.factor_depth - 10000.0).abs() < 1e-9);
        for p in &meta.poses {
            let r = p.cam_r_model;
            assert!((r.transpose() * r - Matrix3::identity()).abs().max() < 1e-5);
            assert!((r.determinant() - 1.0).abs() < 1e-5);
            assert!(
                p.cam_t_model.z > 0.3 && p.cam_t_model.z < 2.0,
                "t in metres: {:?}",
                p.cam_t_model
            );
        }
        let k = meta.intrinsic_matrix.expect("K stored");
        assert!(
            (k[8] - 1.0).abs() < 1e-12 && k[1] == 0.0 && k[3] == 0.0,
            "row-major K {k:?}"
        );
        // `center` is the projection of the model origin.
        let kk = bipose_geom::CameraIntrinsics::from_k_row_major(&k, 640, 480);
        for (p, c) in meta.poses.iter().zip(meta.center.as_ref().expect("center")) {
            let uv = kk.project(&p.cam_t_model).unwrap();
            assert!(
                (uv.x - c[0]).abs() < 1.0 && (uv.y - c[1]).abs() < 1.0,
                "{uv:?} vs {c:?}"
            );
        }
    }
}

#[test]
fn gt_posed_points_land_on_their_class_in_the_label_image() {
    let Some(root) = common::shared_data("ycbv-original") else {
        return;
    };
    let ds = YcbVideo::open(&root).expect("open");
    assert_eq!(ds.classes().len(), 21);
    assert_eq!(ds.class_name(8), Some("009_gelatin_box"));
    for entry in ["data/000001", "data/000002"] {
        let f = ds.load_frame(entry).expect("frame");
        assert_eq!((f.frame.width, f.frame.height), (640, 480));
        for (pose, &cls) in f.meta.poses.iter().zip(&f.meta.cls_indexes) {
            let pts = ds.model_points(cls).expect("points.xyz");
            assert_eq!(pts.positions.len(), 2621);
            let (mut visible, mut on_class) = (0usize, 0usize);
            for p in &pts.positions {
                let x = pose.apply(p);
                let Some(uv) = f.frame.camera.project(&x) else {
                    continue;
                };
                let (u, v) = (uv.x.round() as i64, uv.y.round() as i64);
                if u < 0 || v < 0 || u >= 640 || v >= 480 {
                    continue;
                }
                let d = f.frame.depth_m(u as u32, v as u32);
                // visible: measured depth within 2 cm of the point's depth
                if d > 0.0 && (d - x.z).abs() < 0.02 {
                    visible += 1;
                    if f.label.get_pixel(u as u32, v as u32).0[0] as u32 == cls {
                        on_class += 1;
                    }
                }
            }
            let frac = on_class as f64 / visible.max(1) as f64;
            eprintln!(
                "{entry} class {cls}: {visible} visible, {:.1}% on class",
                100.0 * frac
            );
            assert!(
                visible > 50,
                "{entry} class {cls}: only {visible} visible points"
            );
            assert!(frac >= 0.9, "{entry} class {cls}: {frac}");
        }
    }
}

#[test]
fn real_ycb_frames_preprocess() {
    let Some(root) = common::shared_data("ycbv-original") else {
        return;
    };
    let ds = YcbVideo::open(&root).expect("open");
    let f = ds.load_frame("data/000002").expect("frame");
    let cfg = PreprocessConfig::default();
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(0);
    for (k, (pose, &cls)) in f.meta.poses.iter().zip(&f.meta.cls_indexes).enumerate() {
        let mask = f.class_mask(cls);
        let info = ObjectInfo {
            obj_id: cls,
            diameter: ds.model_points(cls).unwrap().diameter(),
            symmetric: false,
            bbox: None,
            origin: SampleOrigin {
                scene_id: 0,
                im_id: 2,
                gt_idx: k as u32,
            },
        };
        let s = make_sample(&f.frame, &mask, Some(*pose), &info, &cfg, &mut rng).expect("sample");
        // The centroid of the observed surface lies within one diameter of the GT origin.
        let off = (s.centroid - pose.cam_t_model).norm();
        assert!(
            off < info.diameter,
            "class {cls}: centroid {off} m from the GT origin"
        );
        // Normals face the camera.
        for j in 0..s.scene_points.nrows() {
            let p = nalgebra::Vector3::new(
                s.scene_points[[j, 0]] as f64,
                s.scene_points[[j, 1]] as f64,
                s.scene_points[[j, 2]] as f64,
            ) + s.centroid;
            let n = nalgebra::Vector3::new(
                s.scene_normals[[j, 0]] as f64,
                s.scene_normals[[j, 1]] as f64,
                s.scene_normals[[j, 2]] as f64,
            );
            // f32 storage: allow rounding for normals almost perpendicular to the ray.
            assert!(
                n.dot(&p.normalize()) <= 1e-5,
                "normal {n:?} at {p:?} faces away"
            );
        }
    }
}

#[test]
fn camera_rule_and_list_files() {
    assert_eq!(
        camera_for_entry("data/0048/000001").unwrap().fx,
        bipose_geom::CameraIntrinsics::ycbv_uw().fx
    );
    assert_eq!(
        camera_for_entry("data/0060/000001").unwrap().fx,
        bipose_geom::CameraIntrinsics::ycbv_cmu().fx
    );
    assert_eq!(
        camera_for_entry("data_syn/000001").unwrap().fx,
        bipose_geom::CameraIntrinsics::ycbv_uw().fx
    );
    assert!(camera_for_entry("000001").is_none());
    let dir = common::temp_dir("ycb-list");
    std::fs::write(dir.join("keyframe.txt"), "0048/000001\n0048/000025\n\n").unwrap();
    assert_eq!(
        read_list(&dir.join("keyframe.txt")).unwrap(),
        vec!["0048/000001", "0048/000025"]
    );
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn bad_mat_files_are_errors() {
    let dir = common::temp_dir("ycb-bad");
    std::fs::write(dir.join("x-meta.mat"), b"MATLAB 5.0 MAT-file, garbage").unwrap();
    let err = read_meta(&dir.join("x-meta.mat")).expect_err("garbage");
    assert!(
        matches!(err, DataError::Mat { .. }) && err.to_string().contains("x-meta.mat"),
        "{err}"
    );
    let err = read_meta(&dir.join("none-meta.mat")).expect_err("missing");
    assert!(matches!(err, DataError::Missing { .. }));
    // A real .mat without `poses`: write a minimal MATLAB v5 file holding only `factor_depth`.
    std::fs::write(
        dir.join("nopose-meta.mat"),
        minimal_mat("factor_depth", 10000.0),
    )
    .unwrap();
    let err = read_meta(&dir.join("nopose-meta.mat")).expect_err("no poses");
    assert!(
        err.to_string().contains("poses") && err.to_string().contains("missing"),
        "{err}"
    );
    std::fs::remove_dir_all(&dir).ok();
}

/// A MATLAB v5 file with one 1×1 double variable (uncompressed miMATRIX).
fn minimal_mat(name: &str, value: f64) -> Vec<u8> {
    let mut out = Vec::new();
    let mut text = b"MATLAB 5.0 MAT-file, written by a bipose test".to_vec();
    text.resize(116, b' ');
    out.extend_from_slice(&text);
    out.extend_from_slice(&[0u8; 8]); // subsystem data offset
    out.extend_from_slice(&0x0100u16.to_le_bytes()); // version
    out.extend_from_slice(b"IM"); // little-endian marker
    let mut body = Vec::new();
    let tag = |ty: u32, n: u32, b: &mut Vec<u8>| {
        b.extend_from_slice(&ty.to_le_bytes());
        b.extend_from_slice(&n.to_le_bytes());
    };
    // array flags: miUINT32, 8 bytes, class mxDOUBLE_CLASS (6)
    tag(6, 8, &mut body);
    body.extend_from_slice(&6u32.to_le_bytes());
    body.extend_from_slice(&0u32.to_le_bytes());
    // dimensions: miINT32, 8 bytes, [1, 1]
    tag(5, 8, &mut body);
    body.extend_from_slice(&1i32.to_le_bytes());
    body.extend_from_slice(&1i32.to_le_bytes());
    // name: miINT8, padded to 8
    tag(1, name.len() as u32, &mut body);
    body.extend_from_slice(name.as_bytes());
    while body.len() % 8 != 0 {
        body.push(0);
    }
    // real part: miDOUBLE, 8 bytes
    tag(9, 8, &mut body);
    body.extend_from_slice(&value.to_le_bytes());
    tag(14, body.len() as u32, &mut out); // miMATRIX
    out.extend_from_slice(&body);
    out
}
