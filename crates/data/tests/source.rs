//! DatasetConfig / DatasetSource / Prefetcher over the real YCB frames and the LM-O files.

#![allow(clippy::unwrap_used)]

mod common;

use std::sync::Arc;

use bipose_data::{
    DatasetConfig, DatasetSource, InstanceId, Layout, Prefetcher, PreprocessConfig, Split,
};

#[test]
fn cli_names_and_layout_detection() {
    assert!(DatasetConfig::from_cli("mnist", Some(std::path::Path::new("."))).is_err());
    assert!(DatasetConfig::from_cli("linemod", None).is_err());
    let dir = common::temp_dir("nolayout");
    let e = DatasetConfig::from_cli("lmo", Some(&dir))
        .unwrap_err()
        .to_string();
    // One line that says what was looked for, per layout, and where.
    assert!(
        e.contains(&dir.display().to_string())
            && e.contains("models_info.json (BOP)")
            && e.contains("Linemod_preprocessed")
            && e.contains("meta.mat (YCB-Video)")
            && !e.contains('\n'),
        "{e}"
    );
    std::fs::remove_dir_all(&dir).ok();
    let Some(lmo) = common::shared_data("lmo") else {
        return;
    };
    let cfg = DatasetConfig::from_cli(&format!("bop:{}", lmo.display()), None).unwrap();
    assert_eq!((cfg.layout, cfg.name.as_str()), (Layout::Bop, "lmo"));
    let cfg2 = DatasetConfig::from_cli("occ-linemod", Some(&lmo)).unwrap();
    assert_eq!((cfg2.layout, cfg2.name.as_str()), (Layout::Bop, "lmo"));
    // serde round trip of the config (what a run's config file holds)
    let json = serde_json::to_string(&cfg).unwrap();
    assert!(json.contains("\"layout\":\"bop\""), "{json}");
    let back: DatasetConfig = serde_json::from_str(&json).unwrap();
    assert_eq!(back, cfg);
    let src = DatasetSource::open(&cfg).unwrap();
    assert_eq!(src.object_ids(), vec![1, 5, 6, 8, 9, 10, 11, 12]);
    assert!(src.is_symmetric(10) && !src.is_symmetric(1));
    let test = src.instances(Split::Test).unwrap();
    // Every scene_gt entry, counted from the raw JSON.
    let raw: serde_json::Value = serde_json::from_str(
        &std::fs::read_to_string(lmo.join("test/000002/scene_gt.json")).unwrap(),
    )
    .unwrap();
    let n: usize = raw
        .as_object()
        .unwrap()
        .values()
        .map(|l| l.as_array().unwrap().len())
        .sum();
    assert_eq!(test.len(), n);
    assert!(test
        .iter()
        .all(|i| matches!(i, InstanceId::Bop { scene_id: 2, .. })));
    // No depth in the shared copy: loading says so.
    let err = src.load_instance(&test[0]).unwrap_err();
    assert!(err.to_string().contains("depth"), "{err}");
    // The object model: N FPS points in metres with unit normals, spread over the object.
    let m = src.object_model(1, 256, 0).unwrap();
    assert_eq!(m.points.dim(), (256, 3));
    for j in 0..256 {
        let n = (0..3)
            .map(|c| (m.normals[[j, c]] as f64).powi(2))
            .sum::<f64>()
            .sqrt();
        assert!((n - 1.0).abs() < 1e-4);
        assert!((0..3).all(|c| (0.0..=1.0).contains(&m.colors[[j, c]])));
    }
    let max_r = (0..256)
        .map(|j| {
            (0..3)
                .map(|c| (m.points[[j, c]] as f64).powi(2))
                .sum::<f64>()
                .sqrt()
        })
        .fold(0.0, f64::max);
    assert!(
        max_r < m.diameter && max_r > 0.3 * m.diameter,
        "{max_r} vs {}",
        m.diameter
    );
    // FPS spacing: the minimum pairwise distance is far above that of random points.
    let mut min_d = f64::MAX;
    for a in 0..256 {
        for b in a + 1..256 {
            let d: f64 = (0..3)
                .map(|c| ((m.points[[a, c]] - m.points[[b, c]]) as f64).powi(2))
                .sum::<f64>()
                .sqrt();
            min_d = min_d.min(d);
        }
    }
    assert!(min_d > 0.003, "FPS min spacing {min_d}");
    let again = src.object_model(1, 256, 0).unwrap();
    assert_eq!(again.points, m.points, "fixed order");
}

#[test]
fn ycb_source_samples_through_the_prefetcher_deterministically() {
    let Some(root) = common::shared_data("ycbv-original") else {
        return;
    };
    let cfg = DatasetConfig::from_cli("ycbv", Some(&root)).unwrap();
    assert_eq!(cfg.layout, Layout::YcbvOriginal);
    let src = Arc::new(DatasetSource::open(&cfg).unwrap());
    // The shared copy has no list files: the test split is every `*-meta.mat` frame under
    // data/ (flat here), each annotated instance of each.
    let scanned = src.instances(Split::Test).unwrap();
    assert_eq!(scanned.len(), 7);
    assert!(src.instances(Split::Train).is_err(), "no training list");
    let e = src
        .train_instances(&["train_pbr".to_string()])
        .unwrap_err()
        .to_string();
    assert!(e.contains("train_pbr") && e.contains("YcbvOriginal"), "{e}");
    // Keys as results files name them: flat entries are video 0.
    assert_eq!(
        DatasetSource::instance_key(&scanned[0]),
        (0, 1, 0, 8),
        "{:?}",
        scanned[0]
    );
    assert_eq!(bipose_data::ycb_entry_ids("data/0048/000123"), (48, 123));
    // The annotation-only GT pose equals the one loaded with the images.
    for id in &scanned {
        let raw = src.load_instance(id).unwrap();
        assert_eq!(Some(src.gt_pose(id).unwrap()), raw.gt);
    }
    // ADD points are points.xyz (2621 per class in this copy), in metres.
    let pts = src.eval_points(21).unwrap();
    assert_eq!(pts.len(), 2621);
    assert!(pts.iter().all(|p| p.norm() < 0.2));
    // PoseCNN's symmetric set by default, BOP's on request.
    assert!(src.is_symmetric(21) && !src.is_symmetric(1));
    let mut bop_cfg = cfg.clone();
    bop_cfg.ycb_symmetric = bipose_data::YcbSymmetric::Bop;
    let bop_src = DatasetSource::open(&bop_cfg).unwrap();
    assert!(bop_src.is_symmetric(21) && bop_src.is_symmetric(1) && !bop_src.is_symmetric(9));
    assert!(bipose_data::YcbSymmetric::parse("posecnn").is_ok());
    assert!(bipose_data::YcbSymmetric::parse("dense").is_err());
    // A keyframe list replaces the scanned frames.
    let dir = common::temp_dir("keyframes");
    std::fs::write(dir.join("keyframe.txt"), "000002\n").unwrap();
    let mut kf = cfg.clone();
    kf.test_list = Some(dir.join("keyframe.txt"));
    let kf_src = DatasetSource::open(&kf).unwrap();
    let ids = kf_src.instances(Split::Test).unwrap();
    assert_eq!(ids.len(), 4);
    assert!(ids.iter().all(|i| DatasetSource::instance_key(i).1 == 2));
    std::fs::remove_dir_all(&dir).ok();
    let ids: Vec<InstanceId> = [
        ("data/000001", [8u32, 14, 21].to_vec()),
        ("data/000002", vec![1, 3, 9, 11]),
    ]
    .into_iter()
    .flat_map(|(e, cls)| {
        cls.into_iter()
            .enumerate()
            .map(move |(k, c)| InstanceId::Ycb {
                entry: e.into(),
                inst_idx: k as u32,
                cls: c,
            })
    })
    .collect();
    let ids = Arc::new(ids);
    let run = |workers: usize| {
        let (src, ids) = (src.clone(), ids.clone());
        let pcfg = PreprocessConfig {
            n_points: 300,
            crop_size: 64,
            ..Default::default()
        };
        Prefetcher::new(ids.len(), 11, 2, workers, move |i, rng| {
            src.sample(&ids[i], &pcfg, rng)
        })
        .map(|r| r.unwrap())
        .collect::<Vec<_>>()
    };
    let a = run(1);
    let b = run(2);
    assert_eq!(a.len(), 7);
    for (x, y) in a.iter().zip(&b) {
        assert_eq!(x.choose, y.choose);
        assert_eq!(x.scene_points, y.scene_points);
        assert_eq!(x.origin, y.origin);
    }
    assert_eq!(a[2].obj_id, 21);
    assert!(
        a[2].symmetric,
        "061_foam_brick is symmetric for DenseFusion"
    );
    assert!(a[0].gt.is_some());
    // Training path: augmented, still valid, GT moved by at most 3 cm per axis.
    let acfg = bipose_data::AugmentConfig {
        background: bipose_data::augment::Background::Noise,
        ..Default::default()
    };
    let pcfg = PreprocessConfig {
        n_points: 300,
        crop_size: 64,
        ..Default::default()
    };
    let mut rng = bipose_data::item_rng(1, 0);
    let t = src
        .training_sample(&ids[0], &pcfg, &acfg, &[], &mut rng)
        .unwrap();
    let d = t.gt.unwrap().cam_t_model - a[0].gt.unwrap().cam_t_model;
    assert!(d.iter().all(|v| v.abs() <= 0.03 + 1e-9) && d.norm() > 0.0);
    assert_eq!(t.scene_points.dim(), (300, 3));
}
