//! DenseFusion Linemod_preprocessed on fixtures written here (no real copy is shared).

#![allow(clippy::unwrap_used)]

mod common;

use std::collections::BTreeMap;

use bipose_data::linemod::{read_gt_yml, write_yaml, LinemodPreprocessed, LmGtEntry};
use bipose_data::mesh::{write_ply, Mesh};
use bipose_data::DataError;
use nalgebra::Vector3;

const GT_02: &str = "0:
- cam_R_m2c: [1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0]
  cam_t_m2c: [10.0, -20.0, 900.0]
  obj_bb: [300, 200, 40, 50]
  obj_id: 1
- cam_R_m2c: [0.0, -1.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 1.0]
  cam_t_m2c: [0.0, 0.0, 1000.0]
  obj_bb: [280, 180, 100, 120]
  obj_id: 2
- cam_R_m2c: [1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0]
  cam_t_m2c: [50.0, 50.0, 800.0]
  obj_bb: [350, 260, 30, 30]
  obj_id: 11
1:
- cam_R_m2c: [1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0]
  cam_t_m2c: [0.0, 0.0, 1000.0]
  obj_bb: [280, 180, 100, 120]
  obj_id: 2
- cam_R_m2c: [1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0]
  cam_t_m2c: [-30.0, 10.0, 950.0]
  obj_bb: [250, 220, 30, 40]
  obj_id: 3
- cam_R_m2c: [1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0]
  cam_t_m2c: [-30.0, 10.0, 950.0]
  obj_bb: [250, 220, 30, 40]
  obj_id: 5
";

/// A tiny Linemod_preprocessed folder in a scratch folder (removed when dropped): the folder
/// and the dataset's root.
fn write_fixture() -> (bipose_testkit::ScratchDir, std::path::PathBuf) {
    let scratch = common::temp_dir("linemod");
    let root = scratch.join("Linemod_preprocessed");
    for obj in ["01", "02"] {
        for sub in ["rgb", "depth", "mask"] {
            std::fs::create_dir_all(root.join("data").join(obj).join(sub)).unwrap();
        }
    }
    std::fs::create_dir_all(root.join("models")).unwrap();
    std::fs::create_dir_all(root.join("segnet_results/01_label")).unwrap();
    std::fs::write(root.join("data/02/gt.yml"), GT_02).unwrap();
    let mut gt1 = BTreeMap::new();
    gt1.insert(
        0u32,
        vec![LmGtEntry {
            cam_R_m2c: [1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0],
            cam_t_m2c: [0.0, 0.0, 700.0],
            obj_bb: [2, 1, 4, 3],
            obj_id: 1,
        }],
    );
    write_yaml(&root.join("data/01/gt.yml"), &gt1).unwrap();
    std::fs::write(root.join("data/01/train.txt"), "0000\n0003\n").unwrap();
    std::fs::write(root.join("data/01/test.txt"), "0001\n").unwrap();
    std::fs::write(
        root.join("models/models_info.yml"),
        "1: {diameter: 102.09865663, min_x: -37.9343, min_y: -38.7996, min_z: -45.8845, size_x: 75.8686, size_y: 77.5992, size_z: 91.769}\n\
         2: {diameter: 247.50624233, min_x: -107.83, min_y: -60.9279, min_z: -109.705, size_x: 215.66, size_y: 121.8557, size_z: 219.41}\n",
    )
    .unwrap();
    let rgb = image::RgbImage::from_fn(8, 6, |u, v| image::Rgb([u as u8, v as u8, 1]));
    rgb.save(root.join("data/01/rgb/0000.png")).unwrap();
    let depth: Vec<f32> = (0..48)
        .map(|i| if i % 5 == 0 { 0.0 } else { 700.0 + i as f32 })
        .collect();
    bipose_data::frame::write_depth_png(&root.join("data/01/depth/0000.png"), &depth, 8, 6, 1.0)
        .unwrap();
    let mask = image::RgbImage::from_fn(8, 6, |u, v| {
        if (2..6).contains(&u) && (1..4).contains(&v) {
            image::Rgb([255, 255, 255])
        } else if u == 7 {
            image::Rgb([255, 0, 0])
        } else {
            image::Rgb([0, 0, 0])
        }
    });
    mask.save(root.join("data/01/mask/0000.png")).unwrap();
    image::GrayImage::from_fn(8, 6, |u, _| image::Luma([if u < 2 { 255 } else { 0 }]))
        .save(root.join("segnet_results/01_label/0000_label.png"))
        .unwrap();
    let mesh = Mesh {
        positions: vec![
            Vector3::zeros(),
            Vector3::new(0.05, 0.0, 0.0),
            Vector3::new(0.0, 0.05, 0.0),
            Vector3::new(0.0, 0.0, 0.05),
        ],
        normals: vec![],
        colors: vec![
            Vector3::x(),
            Vector3::y(),
            Vector3::z(),
            Vector3::repeat(1.0),
        ],
        faces: vec![[0, 2, 1], [0, 1, 3], [0, 3, 2], [1, 2, 3]],
        ..Default::default()
    };
    write_ply(&root.join("models/obj_01.ply"), &mesh, 1000.0, false).unwrap();
    (scratch, root)
}

#[test]
fn linemod_fixture_reads() {
    let (scratch, root) = write_fixture();
    let ds = LinemodPreprocessed::open(&root).expect("open");
    assert_eq!(ds.objects().unwrap(), vec![1, 2]);
    assert_eq!(ds.frame_list(1, "train").unwrap(), vec![0, 3]);
    assert_eq!(ds.frame_list(1, "test").unwrap(), vec![1]);
    assert!((ds.diameter(1).unwrap() - 0.10209865663).abs() < 1e-12);
    // Folder 02: benchvise's entry is found by obj_id, not position.
    let e = ds.instance_gt(2, 0).unwrap();
    assert_eq!(e.obj_id, 2);
    assert!((e.pose().cam_t_model - Vector3::new(0.0, 0.0, 1.0)).norm() < 1e-12);
    assert!((e.pose().cam_r_model[(0, 1)] + 1.0).abs() < 1e-12);
    assert_eq!(ds.instance_gt(1, 0).unwrap().obj_id, 1);
    // LM-O test instances: everything in 02 but obj 2 and non-LM-O objects (3).
    let inst = ds.lmo_test_instances().unwrap();
    let got: Vec<(u32, u32, u32)> = inst.iter().map(|i| (i.im_id, i.gt_idx, i.obj_id)).collect();
    assert_eq!(got, vec![(0, 0, 1), (0, 2, 11), (1, 2, 5)]);
    assert!((ds.lmo_instance_gt(&inst[1]).unwrap().cam_t_m2c[2] - 800.0).abs() < 1e-12);
    // Frame, masks.
    let f = ds.load_frame(1, 0).unwrap();
    assert!((f.depth_mm[1] - 701.0).abs() < 1e-6 && f.depth_mm[0] == 0.0);
    assert!((f.camera.fx - 572.4114).abs() < 1e-9);
    let m = ds.load_mask(1, 0).unwrap();
    assert_eq!(m.count(), 12, "only (255,255,255) pixels");
    assert_eq!(m.bbox(), Some([2, 1, 4, 3]));
    assert_eq!(ds.load_segnet_mask(1, 0).unwrap().count(), 12);
    // Model points from the PLY in mm.
    let om = ds.load_object_model(1, 50, 3).unwrap();
    assert_eq!(om.points.dim(), (50, 3));
    assert!(om
        .points
        .iter()
        .all(|v| (-1e-6..=0.05 + 1e-6).contains(&(*v as f64))));
    assert!(!om.symmetric && LinemodPreprocessed::is_symmetric(10));
    drop(scratch);
}

#[test]
fn gt_yml_round_trip() {
    let dir = common::temp_dir("gtyml");
    let parsed = {
        std::fs::write(dir.join("gt.yml"), GT_02).unwrap();
        read_gt_yml(&dir.join("gt.yml")).unwrap()
    };
    assert_eq!(parsed.len(), 2);
    assert_eq!(parsed[&0].len(), 3);
    write_yaml(&dir.join("out.yml"), &parsed).unwrap();
    let back = read_gt_yml(&dir.join("out.yml")).unwrap();
    assert_eq!(parsed, back);
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn linemod_bad_input_is_an_error() {
    let (scratch, root) = write_fixture();
    std::fs::write(
        root.join("data/02/gt.yml"),
        "0:\n- cam_R_m2c: [1, 0\n  obj_id: [",
    )
    .unwrap();
    let ds = LinemodPreprocessed::open(&root).unwrap();
    let err = ds.gt(2).expect_err("malformed yml");
    assert!(
        matches!(err, DataError::Yaml { .. }) && err.to_string().contains("gt.yml"),
        "{err}"
    );
    std::fs::write(root.join("data/01/test.txt"), "0001\nabc\n").unwrap();
    let err = ds.frame_list(1, "test").expect_err("bad list");
    assert!(err.to_string().contains("line 2"), "{err}");
    let err = ds.load_frame(1, 9).expect_err("missing image");
    assert!(
        matches!(err, DataError::Missing { .. }) && err.to_string().contains("0009.png"),
        "{err}"
    );
    let err = ds.instance_gt(1, 5).expect_err("no entry");
    assert!(err.to_string().contains("gt.yml"), "{err}");
    drop(scratch);
    assert!(LinemodPreprocessed::open(&root).is_err());
}
