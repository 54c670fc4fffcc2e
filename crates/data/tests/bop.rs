//! BOP reader: the real LM-O files, fixture round trips, bad input.

#![allow(clippy::unwrap_used)]

mod common;

use std::collections::BTreeMap;

use bipose_data::bop::json::{
    CameraJson, ModelInfoJson, SceneCameraEntry, SceneGtEntry, SceneGtInfoEntry,
};
use bipose_data::bop::{read_json, write_json, BopDataset};
use bipose_data::mesh::load_mesh;
use bipose_data::DataError;
use bipose_geom::KdTree3;
use nalgebra::{Matrix3, Vector3};

#[test]
fn lmo_objects_models_info_and_symmetries() {
    let Some(root) = common::shared_data("lmo") else {
        return;
    };
    let ds = BopDataset::open(&root).expect("open lmo");
    assert_eq!(ds.name(), "lmo");
    // Object ids = the model files present.
    let mut from_files: Vec<u32> = std::fs::read_dir(root.join("models"))
        .unwrap()
        .filter_map(|e| {
            let n = e.ok()?.file_name().to_string_lossy().into_owned();
            n.strip_prefix("obj_")?.strip_suffix(".ply")?.parse().ok()
        })
        .collect();
    from_files.sort();
    assert_eq!(ds.object_ids(), from_files);
    assert_eq!(ds.symmetric_ids(), vec![10, 11]);
    for (id, info) in ds.models_info() {
        // diameter (metres) between the longest box side and the box diagonal
        assert!(info.diameter >= info.size.max() - 1e-6, "obj {id}");
        assert!(info.diameter <= info.size.norm() + 1e-6, "obj {id}");
        assert!(
            info.diameter > 0.05 && info.diameter < 0.5,
            "obj {id}: {} m",
            info.diameter
        );
        assert_eq!(
            info.symmetries.is_symmetric(),
            *id == 10 || *id == 11,
            "obj {id}"
        );
    }
    // Each discrete symmetry maps the eval mesh onto itself.
    for id in [10u32, 11] {
        let info = &ds.models_info()[&id];
        assert_eq!(info.symmetries.discrete.len(), 1);
        let s = &info.symmetries.discrete[0];
        // A 180° turn (about z), as the eggbox and the glue have.
        let angle = ((s.r.trace() - 1.0) / 2.0).clamp(-1.0, 1.0).acos();
        assert!(
            (angle - std::f64::consts::PI).abs() < 0.05,
            "obj {id}: {angle}"
        );
        let mesh = load_mesh(&ds.model_eval_path(id), 0.001).expect("eval mesh");
        let tree = KdTree3::new(&mesh.positions).expect("tree");
        let mut dists: Vec<f64> = mesh
            .positions
            .iter()
            .map(|p| tree.nearest(&s.apply(p)).1)
            .collect();
        dists.sort_by(f64::total_cmp);
        let median = dists[dists.len() / 2];
        assert!(
            median < 0.02 * info.diameter,
            "obj {id}: median residual {median} m"
        );
        // A 90° turn about the same axis is not a symmetry: its residual is much larger.
        let axis = nalgebra::Rotation3::from_matrix(&s.r)
            .scaled_axis()
            .normalize();
        let quarter = nalgebra::Rotation3::from_axis_angle(
            &nalgebra::Unit::new_normalize(axis),
            std::f64::consts::FRAC_PI_2,
        );
        let mut wrong: Vec<f64> = mesh
            .positions
            .iter()
            .map(|p| tree.nearest(&(quarter * p)).1)
            .collect();
        wrong.sort_by(f64::total_cmp);
        let wrong_med = wrong[wrong.len() / 2];
        eprintln!("obj {id}: symmetry residual {median:.5} m, 90° residual {wrong_med:.5} m");
        assert!(
            wrong_med > 3.0 * median,
            "obj {id}: {wrong_med} vs {median}"
        );
    }
}

#[test]
fn lmo_scene_files_for_all_images() {
    let Some(root) = common::shared_data("lmo") else {
        return;
    };
    let ds = BopDataset::open(&root).expect("open lmo");
    assert_eq!(ds.scenes("test").expect("scenes"), vec![2]);
    let scene = ds.read_scene("test", 2).expect("scene 2");
    // The independent key count of the raw JSON.
    let raw: serde_json::Value = serde_json::from_str(
        &std::fs::read_to_string(root.join("test/000002/scene_gt.json")).unwrap(),
    )
    .unwrap();
    let n_images = raw.as_object().unwrap().len();
    assert_eq!(n_images, 200);
    assert_eq!(scene.gt.len(), n_images);
    assert_eq!(scene.camera.len(), n_images);
    assert_eq!(scene.gt_info.len(), n_images);
    assert!(scene.gt.keys().eq(scene.camera.keys()));
    let k_ref = CameraJson {
        ..ds.camera().clone()
    };
    for (im, list) in &scene.gt {
        let cam = &scene.camera[im];
        assert!((cam.depth_scale - k_ref.depth_scale).abs() < 1e-12);
        assert!((cam.cam_K[0] - k_ref.fx).abs() < 1e-6 && (cam.cam_K[4] - k_ref.fy).abs() < 1e-6);
        assert_eq!(list.len(), scene.gt_info[im].len());
        for (k, e) in list.iter().enumerate() {
            let pose = scene.pose(*im, k).unwrap();
            let r = pose.cam_r_model;
            // The LM-O GT rotations are printed with few digits: up to ~1e-2 off orthonormal.
            let ortho = (r.transpose() * r - Matrix3::identity()).abs().max();
            assert!(ortho < 2e-2, "im {im} gt {k}: {ortho}");
            assert!((r.determinant() - 1.0).abs() < 2e-2);
            // lmo test camera distances are 346.31–1499.84 mm
            assert!(
                (0.3..1.6).contains(&pose.cam_t_model.norm()),
                "im {im} gt {k}: {}",
                pose.cam_t_model.norm()
            );
            assert!(ds.object_ids().contains(&e.obj_id));
            let info = &scene.gt_info[im][k];
            assert!(info.visib_fract >= 0.0 && info.visib_fract <= 1.0);
            assert!(info.px_count_visib <= info.px_count_all);
        }
    }
    let inst = ds.instances("test").unwrap();
    assert_eq!(
        inst.len(),
        scene.gt.values().map(|l| l.len()).sum::<usize>()
    );
    // test_targets: every target's inst_count equals the GT count of that object in that image.
    let targets = ds.test_targets().unwrap().expect("targets present");
    assert_eq!(targets.len(), 1445);
    for t in &targets {
        let n = scene.gt[&t.im_id]
            .iter()
            .filter(|e| e.obj_id == t.obj_id)
            .count() as u32;
        assert_eq!(n, t.inst_count, "{t:?}");
    }
}

#[test]
fn lmo_gt_posed_meshes_project_inside_bbox_obj() {
    let Some(root) = common::shared_data("lmo") else {
        return;
    };
    let ds = BopDataset::open(&root).expect("open lmo");
    let scene = ds.scene("test", 2).expect("scene");
    let meshes: BTreeMap<u32, _> = ds
        .object_ids()
        .into_iter()
        .map(|id| (id, load_mesh(&ds.model_eval_path(id), 0.001).unwrap()))
        .collect();
    let mut checked = 0;
    let mut worst = 0.0f64;
    for (im, list) in &scene.gt {
        let k = scene.intrinsics(*im, 640, 480).unwrap();
        for (g, e) in list.iter().enumerate() {
            let bb = scene.gt_info[im][g].bbox_obj;
            if bb[2] <= 0 {
                continue;
            }
            let pose = scene.pose(*im, g).unwrap();
            let (mut u0, mut v0, mut u1, mut v1) = (f64::MAX, f64::MAX, f64::MIN, f64::MIN);
            for p in &meshes[&e.obj_id].positions {
                let uv = k.project(&pose.apply(p)).expect("in front");
                u0 = u0.min(uv.x);
                v0 = v0.min(uv.y);
                u1 = u1.max(uv.x);
                v1 = v1.max(uv.y);
            }
            let (x0, y0, x1, y1) = (
                bb[0] as f64,
                bb[1] as f64,
                (bb[0] + bb[2]) as f64,
                (bb[1] + bb[3]) as f64,
            );
            // Projection inside the box (clipped to the image, as bop_toolkit clips), within 3 px.
            let tol = 3.0;
            let (cu0, cv0, cu1, cv1) = (u0.max(0.0), v0.max(0.0), u1.min(639.0), v1.min(479.0));
            assert!(
                cu0 >= x0 - tol && cv0 >= y0 - tol && cu1 <= x1 + tol && cv1 <= y1 + tol,
                "im {im} gt {g}: proj [{cu0:.1},{cv0:.1},{cu1:.1},{cv1:.1}] vs bbox {bb:?}"
            );
            // Fully inside the image: the box is tight around the projection.
            if u0 >= 0.0 && v0 >= 0.0 && u1 <= 639.0 && v1 <= 479.0 {
                let dev = [
                    (u0 - x0).abs(),
                    (v0 - y0).abs(),
                    (u1 - x1).abs(),
                    (v1 - y1).abs(),
                ];
                worst = dev.iter().fold(worst, |a, &b| a.max(b));
            }
            checked += 1;
        }
    }
    assert!(checked > 1000, "{checked}");
    eprintln!("worst bbox deviation {worst:.2} px over {checked} instances");
    assert!(
        worst < 4.0,
        "projected box differs from bbox_obj by {worst} px"
    );
}

#[test]
fn lmo_rgb_frames_and_missing_depth() {
    let Some(root) = common::shared_data("lmo") else {
        return;
    };
    let ds = BopDataset::open(&root).expect("open lmo");
    let img = ds.load_rgb("test", 2, 3).expect("rgb 3");
    assert_eq!(img.dimensions(), (640, 480));
    // The shared copy has no depth: load_frame says which file is missing.
    let err = ds.load_frame("test", 2, 3).expect_err("no depth");
    assert!(matches!(err, DataError::Missing { .. }), "{err}");
    assert!(err.to_string().contains("depth"), "{err}");
    // Image 4 has no RGB in the copy (only 10 of 200 were copied).
    let err = ds.load_rgb("test", 2, 4).expect_err("no rgb");
    assert!(err.to_string().contains("000004"), "{err}");
}

/// Writes a tiny BOP dataset (2×3 images) with depth and masks in a scratch folder (removed
/// when dropped), returning the folder and the dataset's root.
fn write_fixture() -> (bipose_testkit::ScratchDir, std::path::PathBuf) {
    let scratch = common::temp_dir("bop-fixture");
    let root = scratch.join("tiny");
    let scene = root.join("test/000001");
    for d in ["rgb", "depth", "mask_visib"] {
        std::fs::create_dir_all(scene.join(d)).unwrap();
    }
    std::fs::create_dir_all(root.join("models")).unwrap();
    let cam = CameraJson {
        cx: 1.0,
        cy: 0.5,
        depth_scale: 0.1,
        fx: 100.0,
        fy: 100.0,
        height: 2,
        width: 3,
    };
    write_json(&root.join("camera.json"), &cam).unwrap();
    let mut info = BTreeMap::new();
    info.insert(
        "7".to_string(),
        ModelInfoJson {
            diameter: 50.0,
            min_x: -10.0,
            min_y: -10.0,
            min_z: -10.0,
            size_x: 20.0,
            size_y: 20.0,
            size_z: 20.0,
            symmetries_discrete: None,
            symmetries_continuous: Some(vec![bipose_data::bop::json::ContinuousSymmetryJson {
                axis: [0.0, 0.0, 1.0],
                offset: [0.0; 3],
            }]),
        },
    );
    write_json(&root.join("models/models_info.json"), &info).unwrap();
    let mut sc = BTreeMap::new();
    sc.insert(
        "0".to_string(),
        SceneCameraEntry {
            cam_K: [100.0, 0.0, 1.0, 0.0, 100.0, 0.5, 0.0, 0.0, 1.0],
            depth_scale: 0.1,
            cam_R_w2c: None,
            cam_t_w2c: None,
        },
    );
    write_json(&scene.join("scene_camera.json"), &sc).unwrap();
    let mut gt = BTreeMap::new();
    gt.insert(
        "0".to_string(),
        vec![SceneGtEntry {
            cam_R_m2c: [1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0],
            cam_t_m2c: [1.0, 2.0, 500.0],
            obj_id: 7,
        }],
    );
    write_json(&scene.join("scene_gt.json"), &gt).unwrap();
    let mut gi = BTreeMap::new();
    gi.insert(
        "0".to_string(),
        vec![SceneGtInfoEntry {
            bbox_obj: [0, 0, 3, 2],
            bbox_visib: [0, 0, 2, 2],
            px_count_all: 6,
            px_count_valid: 5,
            px_count_visib: 4,
            visib_fract: 4.0 / 6.0,
        }],
    );
    write_json(&scene.join("scene_gt_info.json"), &gi).unwrap();
    let rgb = image::RgbImage::from_fn(3, 2, |u, v| image::Rgb([u as u8 * 50, v as u8 * 100, 7]));
    rgb.save(scene.join("rgb/000000.png")).unwrap();
    bipose_data::frame::write_depth_png(
        &scene.join("depth/000000.png"),
        &[0.0, 500.0, 510.0, 490.5, 500.0, 6553.5],
        3,
        2,
        0.1,
    )
    .unwrap();
    let mask = image::GrayImage::from_raw(3, 2, vec![0, 255, 255, 255, 255, 0]).unwrap();
    mask.save(scene.join("mask_visib/000000_000000.png"))
        .unwrap();
    (scratch, root)
}

#[test]
fn bop_fixture_round_trip() {
    let (_scratch, root) = write_fixture();
    let ds = BopDataset::open(&root).expect("open fixture");
    assert_eq!(ds.name(), "tiny");
    assert_eq!(ds.object_ids(), vec![7]);
    // Not a known dataset: symmetric ids come from models_info.
    assert_eq!(ds.symmetric_ids(), vec![7]);
    assert!((ds.models_info()[&7].diameter - 0.05).abs() < 1e-12);
    let scene = ds.read_scene("test", 1).unwrap();
    let pose = scene.pose(0, 0).unwrap();
    assert!((pose.cam_t_model - Vector3::new(0.001, 0.002, 0.5)).norm() < 1e-12);
    let back: BTreeMap<String, Vec<SceneGtEntry>> =
        read_json(&scene.dir.join("scene_gt.json"), "gt").unwrap();
    assert_eq!(back["0"][0].obj_id, 7);
    let frame = ds.load_frame("test", 1, 0).expect("frame");
    assert_eq!((frame.width, frame.height), (3, 2));
    let want = [0.0, 500.0, 510.0, 490.5, 500.0, 6553.5];
    for (a, b) in frame.depth_mm.iter().zip(want) {
        assert!((a - b).abs() < 1e-3, "{a} vs {b}");
    }
    assert_eq!(frame.rgb.get_pixel(2, 1).0, [100, 100, 7]);
    assert!((frame.camera.fx - 100.0).abs() < 1e-12);
    let m = ds.load_mask_visib("test", 1, 0, 0).unwrap();
    assert_eq!(m.count(), 4);
    assert_eq!(m.bbox(), Some([0, 0, 3, 2]));
    assert_eq!(ds.instances("test").unwrap().len(), 1);
}

#[test]
fn bop_bad_input_is_an_error() {
    let (_scratch, root) = write_fixture();
    let scene = root.join("test/000001");
    // Depth of the wrong bit depth.
    image::GrayImage::new(3, 2)
        .save(scene.join("depth/000000.png"))
        .unwrap();
    let ds = BopDataset::open(&root).unwrap();
    let err = ds.load_frame("test", 1, 0).expect_err("8-bit depth");
    assert!(matches!(err, DataError::ImageFormat { .. }), "{err}");
    assert!(
        err.to_string().contains("depth/000000.png") && err.to_string().contains("L8"),
        "{err}"
    );
    // Malformed JSON names the file.
    std::fs::write(
        scene.join("scene_gt.json"),
        "{\"0\": [{\"cam_R_m2c\": [1, 0]}]}",
    )
    .unwrap();
    let err = ds.read_scene("test", 1).expect_err("bad gt");
    assert!(
        matches!(err, DataError::Json { .. }) && err.to_string().contains("scene_gt.json"),
        "{err}"
    );
    std::fs::write(scene.join("scene_gt.json"), "{\"0\": [").unwrap();
    assert!(ds.read_scene("test", 1).is_err());
    std::fs::write(scene.join("scene_gt.json"), "{\"zero\": []}").unwrap();
    let err = ds.read_scene("test", 1).expect_err("bad key");
    assert!(err.to_string().contains("zero"), "{err}");
    // gt_info not parallel to gt.
    std::fs::write(scene.join("scene_gt.json"), "{\"0\": []}").unwrap();
    let err = ds.read_scene("test", 1).expect_err("not parallel");
    assert!(err.to_string().contains("scene_gt_info.json"), "{err}");
    // A missing mask.
    let err = ds.load_mask_visib("test", 1, 0, 3).expect_err("no mask");
    assert!(matches!(err, DataError::Missing { .. }), "{err}");
    // A bad models_info.
    std::fs::write(root.join("models/models_info.json"), "{\"7\": {\"diameter\": -1, \"min_x\": 0, \"min_y\": 0, \"min_z\": 0, \"size_x\": 0, \"size_y\": 0, \"size_z\": 0}}").unwrap();
    let err = BopDataset::open(&root).expect_err("negative diameter");
    assert!(err.to_string().contains("diameter"), "{err}");
    assert!(BopDataset::open(&root.join("nope")).is_err());
}
