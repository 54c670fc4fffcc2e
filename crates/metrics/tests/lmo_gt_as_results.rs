//! The LM-O ground truth written as a BOP19 results CSV (bop_toolkit test fixture),
//! evaluated against the LM-O `scene_gt.json`: every BOP'19 target must be matched
//! with zero error, so ADD(-S) recall, AUCs and < 2 cm are all 100 %.
//!
//! The evaluation points here are the 8 corners of each object's 3-D bounding box
//! from `models_info.json` (the meshes need the data crate's PLY reader); any point
//! set gives zero error for identical poses, and the corners make wrong matches show.
//! Skips when `../shared/data` is absent (fails instead with `BIPOSE_REQUIRE_DATA=1`).

use bipose_geom::ModelToCamera;
use bipose_metrics::csv::read_bop_csv;
use bipose_metrics::evaluate::{evaluate, EvalModel};
use bipose_metrics::matching::GtInstance;
use bipose_metrics::table::build_table;
use nalgebra::Vector3;
use std::collections::{HashMap, HashSet};
use std::path::Path;

fn read_json(path: &Path) -> Option<serde_json::Value> {
    let text = std::fs::read_to_string(path).ok()?;
    serde_json::from_str(&text).ok()
}

#[test]
fn lmo_gt_csv_scores_100_percent() {
    use bipose_testkit::shared_data;
    let (Some(csv), Some(info), Some(scene_gt), Some(targets)) = (
        shared_data("bop-results/gt-pbrreal-rgb-mmodel_lmo-test_lmo.csv"),
        shared_data("lmo/models/models_info.json"),
        shared_data("lmo/test/000002/scene_gt.json"),
        shared_data("lmo/test_targets_bop19.json"),
    ) else {
        return;
    };
    let (info, scene_gt, targets) = (
        read_json(&info).expect("valid models_info.json"),
        read_json(&scene_gt).expect("valid scene_gt.json"),
        read_json(&targets).expect("valid test_targets_bop19.json"),
    );
    let f = |v: &serde_json::Value, k: &str| v[k].as_f64().expect("number");
    let mut models = HashMap::new();
    for (id, m) in info.as_object().expect("object") {
        let (min, size) = (
            [f(m, "min_x"), f(m, "min_y"), f(m, "min_z")],
            [f(m, "size_x"), f(m, "size_y"), f(m, "size_z")],
        );
        let corners: Vec<Vector3<f64>> = (0..8)
            .map(|c| {
                let p = |a: usize| (min[a] + if c >> a & 1 == 1 { size[a] } else { 0.0 }) / 1000.0;
                Vector3::new(p(0), p(1), p(2))
            })
            .collect();
        let symmetric = m.get("symmetries_discrete").is_some();
        let model =
            EvalModel::new(corners, f(m, "diameter") / 1000.0, symmetric).expect("finite corners");
        models.insert(id.parse::<u32>().expect("integer id"), model);
    }
    let wanted: HashSet<(u32, u32, u32)> = targets
        .as_array()
        .expect("list")
        .iter()
        .map(|t| {
            (
                t["scene_id"].as_u64().unwrap_or(0) as u32,
                t["im_id"].as_u64().unwrap_or(0) as u32,
                t["obj_id"].as_u64().unwrap_or(0) as u32,
            )
        })
        .collect();
    let mut gts = Vec::new();
    for (im, list) in scene_gt.as_object().expect("object") {
        let im_id: u32 = im.parse().expect("integer key");
        for g in list.as_array().expect("list") {
            let obj_id = g["obj_id"].as_u64().expect("obj_id") as u32;
            if !wanted.contains(&(2, im_id, obj_id)) {
                continue;
            }
            let r: Vec<f64> = serde_json::from_value(g["cam_R_m2c"].clone()).expect("9 floats");
            let t: Vec<f64> = serde_json::from_value(g["cam_t_m2c"].clone()).expect("3 floats");
            let r: [f64; 9] = r.try_into().expect("9");
            let t: [f64; 3] = t.try_into().expect("3");
            gts.push(GtInstance {
                scene_id: 2,
                im_id,
                obj_id,
                pose: ModelToCamera::from_bop_mm(&r, &t),
            });
        }
    }
    assert_eq!(gts.len(), wanted.len(), "one GT instance per LM-O target");
    let estimates = read_bop_csv(&csv).expect("valid CSV");
    let results = evaluate(&gts, &estimates, &models).expect("known objects");
    let worst = results.iter().map(|r| r.record.ad_m()).fold(0.0, f64::max);
    // The CSV rounds R to 8 decimals and t to 1e-8 mm: errors far below 1 µm.
    assert!(worst < 1e-6, "largest ADD(-S) {worst} m");
    let table = build_table(&results.iter().map(|r| r.record).collect::<Vec<_>>(), 0.1);
    assert_eq!(table.rows.len(), 8);
    assert_eq!(table.all.count, wanted.len());
    for row in table.rows.iter().chain([&table.mean, &table.all]) {
        assert!((row.ad_recall_pct - 100.0).abs() < 1e-9, "{}", row.label);
        assert!(
            (row.adi_auc_pct - 100.0).abs() < 1e-9 && (row.adi_below_2cm_pct - 100.0).abs() < 1e-9
        );
    }
}
