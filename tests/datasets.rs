//! Every dataset layout through the one front door, from the CLI, on real files and on
//! fixtures made from renders of the real LM-O meshes.
//!
//! - YCB-Video original layout: the two real frames of `../shared/data/ycbv-original`; their GT
//!   written as a results file scores 100 %; `--keyframes` selects frames; the symmetric set is
//!   PoseCNN's unless `--ycb-symmetric bop`; one epoch of `train` on the same frames.
//! - LM-O BOP root through `--dataset lmo`.
//! - DenseFusion `Linemod_preprocessed`: a fixture converted from a BOP render of the real LM-O
//!   meshes; GT scores 100 %, one epoch of `train`, then `eval --checkpoint` on it.
//! - Augmentation: an augmented training sample differs from the plain one, and its GT still maps
//!   the model onto its points.
//!
//! Without `../shared/data` these tests skip with the reason; with `BIPOSE_REQUIRE_DATA=1` (CI)
//! they fail instead.

#![allow(clippy::unwrap_used)]

use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use bipose_testkit::require_paths;

mod common;
use common::{json, ok_all as ok, run, s, shared};

fn tmp(name: &str) -> bipose_testkit::ScratchDir {
    common::tmp("datasets", name)
}

/// One BOP19 CSV line: pose in metres → R row-major, t in mm.
fn csv_line(
    out: &mut String,
    scene: u32,
    im: u32,
    obj: u32,
    r: &nalgebra::Matrix3<f64>,
    t_m: &nalgebra::Vector3<f64>,
) {
    let rs: Vec<String> = (0..3)
        .flat_map(|i| (0..3).map(move |j| (i, j)))
        .map(|(i, j)| format!("{:.9}", r[(i, j)]))
        .collect();
    let ts: Vec<String> = (0..3).map(|i| format!("{:.6}", t_m[i] * 1000.0)).collect();
    let _ = writeln!(
        out,
        "{scene},{im},{obj},1.0,{},{},1.0",
        rs.join(" "),
        ts.join(" ")
    );
}

fn tiny_run_config(dir: &Path, dataset: serde_json::Value) -> PathBuf {
    let cfg = serde_json::json!({
        "name": "w11-layout",
        "model": {"preset": "tiny"},
        "dataset": dataset,
        "train": {"epochs": 1, "samples_per_epoch": 6, "val_samples": 2, "lr": 1e-3,
                  "lr_milestones": [[0, 1.0]], "seed": 3}
    });
    let p = dir.join("run.json");
    std::fs::write(&p, serde_json::to_string_pretty(&cfg).unwrap()).unwrap();
    p
}

#[test]
fn ycbv_original_layout_scores_gt_selects_keyframes_and_trains() {
    let root = shared().join("ycbv-original");
    if require_paths(&[root.join("data/000001-meta.mat"), root.join("models")]).is_none() {
        return;
    }
    let dir = tmp("ycbv");
    let mut csv = String::from("scene_id,im_id,obj_id,score,R,t,time\n");
    for im in [1u32, 2] {
        let meta =
            bipose_data::ycb::read_meta(&root.join(format!("data/{im:06}-meta.mat"))).unwrap();
        for (cls, pose) in meta.cls_indexes.iter().zip(&meta.poses) {
            csv_line(&mut csv, 0, im, *cls, &pose.cam_r_model, &pose.cam_t_model);
        }
    }
    let gt = dir.join("gt.csv");
    std::fs::write(&gt, csv).unwrap();
    let out = ok(&[
        "eval",
        "--dataset",
        "ycbv",
        "--root",
        s(&root),
        "--results",
        s(&gt),
        "--out",
        s(&dir.join("all")),
    ]);
    assert!(out.contains("YcbvOriginal"), "{out}");
    let t = json(&dir.join("all/table.json"));
    assert_eq!(t["all"]["count"], 7, "the 3 + 4 annotated instances");
    assert_eq!(t["all"]["n_missing"], 0);
    for key in [
        "ad_recall_pct",
        "ad_auc_pct",
        "adi_auc_pct",
        "adi_below_2cm_pct",
    ] {
        assert!(
            (t["all"][key].as_f64().unwrap() - 100.0).abs() < 1e-6,
            "{key}: {t}"
        );
    }
    assert_eq!(t["data"]["layout"], "ycbv-original");
    // Results mode uses no masks: the provenance says where the estimates came from.
    assert!(
        t["data"]["masks"]
            .as_str()
            .unwrap()
            .contains("the estimates are read from"),
        "{t}"
    );
    // PoseCNN's symmetric set: of the scored classes only 061_foam_brick (21).
    assert_eq!(t["data"]["symmetric"], serde_json::json!([21]));
    assert!(
        t["bop19_skipped"].as_str().unwrap().contains("BOP root"),
        "{t}"
    );
    let md = std::fs::read_to_string(dir.join("all/table.md")).unwrap();
    assert!(
        md.contains("ADD(-S) AUC") && md.contains("masks: none (the estimates are read from"),
        "{md}"
    );
    ok(&[
        "eval",
        "--dataset",
        "ycbv",
        "--root",
        s(&root),
        "--results",
        s(&gt),
        "--out",
        s(&dir.join("bop")),
        "--ycb-symmetric",
        "bop",
    ]);
    // BOP's list: 002_master_chef_can (1), 025_mug (14) and 061_foam_brick (21) of these.
    assert_eq!(
        json(&dir.join("bop/table.json"))["data"]["symmetric"],
        serde_json::json!([1, 14, 21])
    );
    // A keyframe list in the toolbox's form selects the frames.
    std::fs::write(dir.join("keyframe.txt"), "000001\n").unwrap();
    ok(&[
        "eval",
        "--dataset",
        "ycbv",
        "--root",
        s(&root),
        "--results",
        s(&gt),
        "--out",
        s(&dir.join("kf")),
        "--keyframes",
        s(&dir.join("keyframe.txt")),
    ]);
    assert_eq!(json(&dir.join("kf/table.json"))["all"]["count"], 3);
    // One epoch of training on the original layout: a root with a training list that points at
    // the shared frames (linked, not copied).
    let troot = dir.join("ycb-root");
    std::fs::create_dir_all(&troot).unwrap();
    #[cfg(unix)]
    {
        std::os::unix::fs::symlink(root.join("data"), troot.join("data")).unwrap();
        std::os::unix::fs::symlink(root.join("models"), troot.join("models")).unwrap();
    }
    std::fs::write(
        troot.join("train_data_list.txt"),
        "data/000001\ndata/000002\n",
    )
    .unwrap();
    let cfg = tiny_run_config(
        &dir,
        serde_json::json!({"name": "ycbv", "kind": "real", "root": troot, "train_splits": ["train"],
                           "objects": [1, 3, 8, 9, 11, 14, 21], "val_every": 3}),
    );
    let run_dir = dir.join("run");
    let out = ok(&["train", "--config", s(&cfg), "--out", s(&run_dir)]);
    assert!(run_dir.join("last").is_dir(), "{out}");
    // Predicted masks: PoseCNN-style label images, and a BOP detections file that
    // has one detection (bbox only, 061_foam_brick in frame 1): the other six instances have
    // no detection and count as failures.
    ok(&[
        "eval",
        "--dataset",
        "ycbv",
        "--root",
        s(&root),
        "--checkpoint",
        s(&run_dir),
        "--out",
        s(&dir.join("labels")),
        "--masks",
        &format!("ycb-labels:{}", s(&root.join("data"))),
        "--set",
        "pose.icp=false",
    ]);
    let t = json(&dir.join("labels/table.json"));
    assert_eq!(t["all"]["count"], 7);
    assert!(
        t["data"]["masks"]
            .as_str()
            .unwrap()
            .starts_with("ycb-labels"),
        "{t}"
    );
    let det = dir.join("detections.json");
    std::fs::write(
        &det,
        serde_json::json!([{"scene_id": 0, "image_id": 1, "category_id": 21, "score": 0.9,
                            "bbox": [378.89, 214.97, 160.65, 189.14], "time": 0.1}])
        .to_string(),
    )
    .unwrap();
    let out = ok(&[
        "eval",
        "--dataset",
        "ycbv",
        "--root",
        s(&root),
        "--checkpoint",
        s(&run_dir),
        "--out",
        s(&dir.join("det")),
        "--masks",
        &format!("detections:{}", s(&det)),
        "--set",
        "pose.icp=false",
    ]);
    let t = json(&dir.join("det/table.json"));
    assert_eq!(t["all"]["count"], 7);
    assert_eq!(t["all"]["n_missing"], 6, "{out}");
    assert_eq!(
        out.matches("no detection of this object").count(),
        6,
        "{out}"
    );
    assert!(
        t["data"]["masks"]
            .as_str()
            .unwrap()
            .starts_with("detections"),
        "{t}"
    );
    // infer on one instance of the layout: the label mask, and the error against its GT.
    let out = ok(&[
        "infer",
        "--checkpoint",
        s(&run_dir),
        "--dataset",
        "ycbv",
        "--root",
        s(&root),
        "--instance",
        "0/1",
        "--object",
        "21",
        "--no-icp",
    ]);
    let j: serde_json::Value = serde_json::from_str(out.trim_start_matches(|c| c != '{')).unwrap();
    assert_eq!(j["obj_id"], 21);
    assert!(j["gt_error"]["te_mm"].as_f64().unwrap().is_finite(), "{j}");
    let o = run(&[
        "infer",
        "--checkpoint",
        s(&run_dir),
        "--dataset",
        "ycbv",
        "--root",
        s(&root),
        "--instance",
        "0/1",
        "--object",
        "1",
        "--no-icp",
    ]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        !o.status.success() && err.contains("object 1") && err.contains("000001-meta.mat"),
        "{err}"
    );
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn lmo_bop_root_is_reachable_as_dataset_lmo() {
    let lmo = shared().join("lmo");
    let csv = shared().join("bop-results/gt-pbrreal-rgb-mmodel_lmo-test_lmo.csv");
    if require_paths(&[lmo.clone(), csv.clone()]).is_none() {
        return;
    }
    let dir = tmp("lmo");
    ok(&[
        "eval",
        "--dataset",
        "lmo",
        "--root",
        s(&lmo),
        "--results",
        s(&csv),
        "--out",
        s(&dir.join("t")),
        "--no-bop-ar",
    ]);
    let t = json(&dir.join("t/table.json"));
    assert_eq!(
        (t["all"]["count"].as_u64(), t["all"]["n_missing"].as_u64()),
        (Some(1445), Some(0))
    );
    assert!((t["all"]["ad_recall_pct"].as_f64().unwrap() - 100.0).abs() < 1e-9);
    assert_eq!(t["data"]["layout"], "bop");
    assert_eq!(t["data"]["symmetric"], serde_json::json!([10, 11]));
    // A folder of no known layout: one line saying what was looked for and where; no outputs.
    let empty = dir.join("empty");
    std::fs::create_dir_all(&empty).unwrap();
    let o = run(&[
        "eval",
        "--dataset",
        "ycbv",
        "--root",
        s(&empty),
        "--results",
        s(&csv),
        "--out",
        s(&dir.join("none")),
    ]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(!o.status.success(), "{err}");
    assert_eq!(err.trim().lines().count(), 1, "{err}");
    assert!(
        err.contains(s(&empty)) && err.contains("meta.mat (YCB-Video)"),
        "{err}"
    );
    assert!(!dir.join("none").exists(), "no partial outputs");
    // The shared LM-O copy has no depth images: a checkpoint run stops at the first frame with
    // one line naming the file, and leaves no output folder behind.
    let weights = Path::new(env!("CARGO_MANIFEST_DIR")).join("../weights/synth-lmo");
    let o = run(&[
        "eval",
        "--dataset",
        "lmo",
        "--root",
        s(&lmo),
        "--checkpoint",
        s(&weights),
        "--out",
        s(&dir.join("nodepth")),
        "--limit",
        "4",
    ]);
    let err = String::from_utf8_lossy(&o.stderr);
    let last = err.trim().lines().last().unwrap_or_default();
    assert!(!o.status.success() && last.starts_with("error:"), "{err}");
    assert!(
        last.contains("missing depth image") && last.contains("000002/depth"),
        "{err}"
    );
    assert!(!dir.join("nodepth").exists(), "no partial outputs: {err}");
    std::fs::remove_dir_all(&dir).ok();
}

/// Converts the BOP render at `bop` (one scene per object, scene id = object id) into a
/// DenseFusion `Linemod_preprocessed` root for objects `objs`; the "SegNet" labels are the GT
/// visible masks. Returns the GT as a results CSV (scene = folder, image = frame).
fn bop_to_linemod_preprocessed(bop: &Path, lp: &Path, objs: &[u32]) -> String {
    let mut csv = String::from("scene_id,im_id,obj_id,score,R,t,time\n");
    std::fs::create_dir_all(lp.join("models")).unwrap();
    let info = json(&bop.join("models/models_info.json"));
    let mut models_info = String::new();
    for &o in objs {
        let e = &info[o.to_string()];
        let f = |k: &str| e[k].as_f64().unwrap();
        let _ = writeln!(
            models_info,
            "{o}: {{diameter: {}, min_x: {}, min_y: {}, min_z: {}, size_x: {}, size_y: {}, size_z: {}}}",
            f("diameter"), f("min_x"), f("min_y"), f("min_z"), f("size_x"), f("size_y"), f("size_z")
        );
        std::fs::copy(
            bop.join(format!("models/obj_{o:06}.ply")),
            lp.join(format!("models/obj_{o:02}.ply")),
        )
        .unwrap();
        let seq = lp.join(format!("data/{o:02}"));
        for sub in ["rgb", "depth", "mask"] {
            std::fs::create_dir_all(seq.join(sub)).unwrap();
        }
        let seg = lp.join(format!("segnet_results/{o:02}_label"));
        std::fs::create_dir_all(&seg).unwrap();
        let mut gt_yml = String::new();
        let (mut train, mut test) = (String::new(), String::new());
        let mut k = 0u32;
        for split in ["train", "test"] {
            let scene = bop.join(format!("{split}/{o:06}"));
            let gt = json(&scene.join("scene_gt.json"));
            let gi = json(&scene.join("scene_gt_info.json"));
            let mut ims: Vec<u32> = gt
                .as_object()
                .unwrap()
                .keys()
                .map(|k| k.parse().unwrap())
                .collect();
            ims.sort_unstable();
            for im in ims {
                let e = &gt[im.to_string()][0];
                let bb = &gi[im.to_string()][0]["bbox_obj"];
                std::fs::copy(
                    scene.join(format!("rgb/{im:06}.png")),
                    seq.join(format!("rgb/{k:04}.png")),
                )
                .unwrap();
                std::fs::copy(
                    scene.join(format!("depth/{im:06}.png")),
                    seq.join(format!("depth/{k:04}.png")),
                )
                .unwrap();
                let m = image::open(scene.join(format!("mask_visib/{im:06}_000000.png")))
                    .unwrap()
                    .to_luma8();
                let m = image::GrayImage::from_fn(m.width(), m.height(), |u, v| {
                    image::Luma([if m.get_pixel(u, v)[0] > 0 { 255 } else { 0 }])
                });
                m.save(seq.join(format!("mask/{k:04}.png"))).unwrap();
                m.save(seg.join(format!("{k:04}_label.png"))).unwrap();
                let f = |v: &serde_json::Value| {
                    v.as_array()
                        .unwrap()
                        .iter()
                        .map(|x| x.to_string())
                        .collect::<Vec<_>>()
                        .join(", ")
                };
                let _ = writeln!(
                    gt_yml,
                    "{k}:\n- cam_R_m2c: [{}]\n  cam_t_m2c: [{}]\n  obj_bb: [{}]\n  obj_id: {o}",
                    f(&e["cam_R_m2c"]),
                    f(&e["cam_t_m2c"]),
                    f(bb)
                );
                let r: Vec<f64> = e["cam_R_m2c"]
                    .as_array()
                    .unwrap()
                    .iter()
                    .map(|x| x.as_f64().unwrap())
                    .collect();
                let t: Vec<f64> = e["cam_t_m2c"]
                    .as_array()
                    .unwrap()
                    .iter()
                    .map(|x| x.as_f64().unwrap())
                    .collect();
                csv_line(
                    &mut csv,
                    o,
                    k,
                    o,
                    &nalgebra::Matrix3::from_row_slice(&r),
                    &(nalgebra::Vector3::from_row_slice(&t) / 1000.0),
                );
                let _ = writeln!(
                    if split == "train" {
                        &mut train
                    } else {
                        &mut test
                    },
                    "{k:04}"
                );
                k += 1;
            }
        }
        std::fs::write(seq.join("gt.yml"), gt_yml).unwrap();
        std::fs::write(seq.join("train.txt"), train).unwrap();
        std::fs::write(seq.join("test.txt"), test).unwrap();
    }
    std::fs::write(lp.join("models/models_info.yml"), models_info).unwrap();
    csv
}

#[test]
fn linemod_preprocessed_fixture_from_renders_scores_trains_and_evaluates() {
    let models = shared().join("lmo/models");
    if require_paths(std::slice::from_ref(&models)).is_none() {
        return;
    }
    let dir = tmp("linemod");
    let synth = dir.join("synth.json");
    std::fs::write(
        &synth,
        serde_json::json!({"models": {"dir": models}, "train_per_object": 3, "test_per_object": 2,
                           "seed": 7, "obj_ids": [1, 5]})
        .to_string(),
    )
    .unwrap();
    let bop = dir.join("bop");
    ok(&["synth", "--config", s(&synth), "--out", s(&bop)]);
    let lp = dir.join("Linemod_preprocessed");
    let csv = bop_to_linemod_preprocessed(&bop, &lp, &[1, 5]);
    let gt = dir.join("gt.csv");
    std::fs::write(&gt, csv).unwrap();
    let out = ok(&[
        "eval",
        "--dataset",
        "linemod",
        "--root",
        s(&lp),
        "--results",
        s(&gt),
        "--out",
        s(&dir.join("gt")),
    ]);
    assert!(out.contains("Densefusion"), "{out}");
    let t = json(&dir.join("gt/table.json"));
    assert_eq!(t["all"]["count"], 4, "test.txt: 2 frames of each object");
    assert!(
        (t["all"]["ad_recall_pct"].as_f64().unwrap() - 100.0).abs() < 1e-9,
        "{t}"
    );
    assert_eq!(t["data"]["layout"], "densefusion");
    assert!(
        t["data"]["masks"]
            .as_str()
            .unwrap()
            .contains("the estimates are read from"),
        "results mode uses no masks: {t}"
    );
    // One epoch of training on the layout, then the checkpoint through eval.
    let cfg = tiny_run_config(
        &dir,
        serde_json::json!({"name": "linemod", "kind": "real", "root": lp, "train_splits": ["train"],
                           "objects": [1, 5], "val_every": 3}),
    );
    let run_dir = dir.join("run");
    ok(&["train", "--config", s(&cfg), "--out", s(&run_dir)]);
    let out = ok(&[
        "eval",
        "--dataset",
        "linemod",
        "--root",
        s(&lp),
        "--checkpoint",
        s(&run_dir),
        "--out",
        s(&dir.join("net")),
    ]);
    let t = json(&dir.join("net/table.json"));
    assert_eq!(t["all"]["count"], 4, "{out}");
    assert!(
        t["data"]["masks"].as_str().unwrap().contains("SegNet"),
        "{t}"
    );
    assert!(dir.join("net/results.csv").is_file());
    // The same render as a BOP root trains through the same door (kind real, split train).
    let cfg = tiny_run_config(
        &dir,
        serde_json::json!({"name": "bop-render", "kind": "real", "root": bop, "train_splits": ["train"],
                           "objects": [1, 5], "val_every": 3}),
    );
    ok(&[
        "train",
        "--config",
        s(&cfg),
        "--out",
        s(&dir.join("run-bop")),
    ]);
    std::fs::remove_dir_all(&dir).ok();
}

/// Item 2: with `dataset.augment` on, a training sample differs from the plain one (colours,
/// points and GT), and its GT still maps the model's surface onto its scene points.
#[test]
fn augmented_training_samples_differ_and_keep_their_gt_consistent() {
    let models = shared().join("lmo/models");
    if require_paths(std::slice::from_ref(&models)).is_none() {
        return;
    }
    let dir = tmp("augment");
    let synth = dir.join("synth.json");
    std::fs::write(
        &synth,
        serde_json::json!({"models": {"dir": models}, "train_per_object": 4, "test_per_object": 1,
                           "seed": 11, "obj_ids": [1]})
        .to_string(),
    )
    .unwrap();
    let bop = dir.join("bop");
    ok(&["synth", "--config", s(&synth), "--out", s(&bop)]);
    let open = |augment: serde_json::Value| {
        let cfg: bipose_app::dataset::DatasetConfig = serde_json::from_value(serde_json::json!({
            "name": "augment-test", "kind": "real", "train_splits": ["train"], "objects": [1],
            "augment": augment
        }))
        .unwrap();
        bipose_app::dataset::Source::open(&cfg, &bop, 256, 32, &|_, _| {}).unwrap()
    };
    let plain = open(serde_json::json!({"enabled": false}));
    let aug = open(serde_json::json!({"depth_noise_mm": 1.0, "depth_dropout": 0.02, "cutouts": 1}));
    let model = &plain.models[&1];
    let order: Vec<usize> = (0..4).collect();
    for k in 0..4 {
        let a = plain.train_sample(9, 0, k, 4, &order).unwrap();
        let b = aug.train_sample(9, 0, k, 4, &order).unwrap();
        assert_ne!(a.rgb_crop, b.rgb_crop, "colour jitter changes the crop");
        assert_ne!(a.gt, b.gt, "pose augmentation changes the GT");
        for s in [&a, &b] {
            // Scene points in the model frame by the (augmented) GT lie on the model surface.
            let gt = s.gt.unwrap();
            let mut d = Vec::new();
            for j in 0..s.scene_points.nrows() {
                let x = nalgebra::Vector3::new(
                    s.scene_points[[j, 0]] as f64,
                    s.scene_points[[j, 1]] as f64,
                    s.scene_points[[j, 2]] as f64,
                ) + s.centroid;
                let p = gt.cam_r_model.transpose() * (x - gt.cam_t_model);
                d.push(
                    model
                        .eval_points
                        .iter()
                        .map(|q| (q - p).norm())
                        .fold(f64::MAX, f64::min),
                );
            }
            d.sort_by(f64::total_cmp);
            let median = d[d.len() / 2];
            assert!(
                median < 0.006,
                "sample {k}: median model distance {median} m"
            );
        }
    }
    std::fs::remove_dir_all(&dir).ok();
}
