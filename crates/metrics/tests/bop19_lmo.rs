//! BOP19 MSSD / MSPD on the real LM-O files against bop_toolkit's published scores
//! (`bop-results/SOURCE.md`: bop_toolkit `tests/eval_bop19_pose_test.py`, BOP sub 4299).
//!
//! - `cnos-fastsammegapose_lmo-test_*.csv` (1645 estimates; SOURCE.md says 1644 rows = `wc -l`): AR_MSSD = 0.49411764705882344,
//!   AR_MSPD = 0.6067128027681661 (to 1e-9);
//! - `gt-pbrreal-rgb-mmodel_lmo-test_lmo.csv` (the GT written as results): 1.0 for both.
//!
//! Reads `../shared/data/{lmo, bop-results}` next to the repository (through `bipose-data`'s
//! BOP reader, [`Bop19Data::read`]). Skips with a message when they are absent, unless
//! `BIPOSE_REQUIRE_DATA=1`, which turns the skip into a failure. The LM-O test split has no
//! depth images, so VSD is not computed here (see `bop19_vsd.rs`). It runs in about a second
//! in release.
//!
//! There is no YCB-V counterpart. bop_toolkit's YCB-V values for the MegaPose CSV (AR_MSSD
//! 0.57756488, AR_MSPD 0.70538443) are over BOP ycbv's 900 test target images, and they need
//! BOP ycbv's `models_eval/` meshes, its `models_info.json` symmetries and its `scene_gt*.json`
//! files. `../shared/data/ycbv` has none of these. It is YCB-Video in the original PoseCNN
//! layout: meta.mat poses in the YCB-V model frame, in metres, for frames 1–20 of video 0049
//! (BOP ycbv test scene 49). Only frame 1 of those is a BOP target image. The meshes there are
//! google_16k scans, not BOP's models. So the toolkit's scores cannot be reproduced from that
//! folder, not even on a subset.

use bipose_metrics::bop19::{evaluate, evaluate_dataset, Bop19Data, Outcome, Params};
use bipose_metrics::csv::{read_bop_csv, BopEstimate};
use bipose_metrics::MetricsError;
use bipose_testkit::{require_paths as require, shared_data_root as shared_data};
use std::path::{Path, PathBuf};
use std::time::Instant;

const AR_MSSD_MEGAPOSE: f64 = 0.49411764705882344;
const AR_MSPD_MEGAPOSE: f64 = 0.6067128027681661;

fn load_dataset(root: &Path) -> Bop19Data {
    Bop19Data::read(root, "test").unwrap_or_else(|e| panic!("{e}"))
}

fn find_csv(dir: &Path, prefix: &str) -> Option<PathBuf> {
    let mut hits: Vec<PathBuf> = std::fs::read_dir(dir)
        .ok()?
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| {
            p.file_name()
                .is_some_and(|n| n.to_string_lossy().starts_with(prefix))
                && p.extension().is_some_and(|x| x == "csv")
        })
        .collect();
    hits.sort();
    hits.into_iter().next()
}

fn run(data: &Bop19Data, ests: &[BopEstimate]) -> Outcome {
    evaluate(data, ests, &Params::default(), None).unwrap_or_else(|e| panic!("{e}"))
}

#[test]
fn lmo_megapose_matches_bop_toolkit_and_gt_scores_one() {
    let data_dir = shared_data();
    let lmo = data_dir.join("lmo");
    let results = data_dir.join("bop-results");
    let megapose = find_csv(&results, "cnos-fastsammegapose_lmo-test_");
    let mut needed = vec![
        lmo.join("models_eval/models_info.json"),
        lmo.join("test/000002/scene_gt.json"),
        lmo.join("test_targets_bop19.json"),
        results.join("gt-pbrreal-rgb-mmodel_lmo-test_lmo.csv"),
    ];
    if megapose.is_none() {
        needed.push(results.join("cnos-fastsammegapose_lmo-test_<uuid>.csv"));
    }
    if require(&needed).is_none() {
        return;
    }
    let Some(megapose) = megapose else { return };
    let t0 = Instant::now();
    let data = load_dataset(&lmo);
    let load_s = t0.elapsed().as_secs_f64();
    assert_eq!(data.symmetric_objects(), vec![10, 11]);
    assert_eq!((data.width, data.height), (640, 480));
    assert!(data.warnings.is_empty(), "{:?}", data.warnings);

    let ests = read_bop_csv(&megapose).unwrap_or_else(|e| panic!("{e}"));
    // 1645 estimates: SOURCE.md's "1644 rows" is `wc -l` of a file without a final newline.
    assert_eq!(ests.len(), 1645);
    let t1 = Instant::now();
    let out = run(&data, &ests);
    let eval_s = t1.elapsed().as_secs_f64();
    eprintln!(
        "LM-O MegaPose: AR_MSSD = {:.17}, AR_MSPD = {:.16} ({} estimates, {} evaluated, {} valid GT); \
         load {load_s:.2} s, evaluate {eval_s:.2} s",
        out.mssd.ar, out.mspd.ar, out.counts.estimates, out.counts.evaluated,
        out.counts.valid_gt_instances
    );
    for r in &out.mssd.recalls {
        eprintln!(
            "  MSSD θ = {:.2}: {}/{}",
            r.threshold, r.tp_count, r.targets_count
        );
    }
    for r in &out.mspd.recalls {
        eprintln!(
            "  MSPD θ = {:>2} px: {}/{}",
            r.threshold, r.tp_count, r.targets_count
        );
    }
    assert!(
        (out.mssd.ar - AR_MSSD_MEGAPOSE).abs() < 1e-9,
        "AR_MSSD {}",
        out.mssd.ar
    );
    assert!(
        (out.mspd.ar - AR_MSPD_MEGAPOSE).abs() < 1e-9,
        "AR_MSPD {}",
        out.mspd.ar
    );
    assert!(out.vsd.is_none() && out.ar.is_none());
    assert!(out
        .vsd_skipped
        .as_deref()
        .is_some_and(|s| s.contains("no depth renderer")));
    assert_eq!(out.mssd.per_object.len(), 8);
    // The outcome round-trips through JSON (table.json).
    let back: Outcome = serde_json::from_str(&out.to_json().expect("json")).expect("parse");
    assert_eq!(back.mssd.ar, out.mssd.ar);
    assert_eq!(back.mssd.per_object.len(), 8);

    // The GT written as results: every valid target matched at every threshold.
    let gt_csv = results.join("gt-pbrreal-rgb-mmodel_lmo-test_lmo.csv");
    let gt_rows = read_bop_csv(&gt_csv).unwrap_or_else(|e| panic!("{e}"));
    let out = run(&data, &gt_rows);
    eprintln!(
        "LM-O GT as results: AR_MSSD = {}, AR_MSPD = {} ({} valid GT)",
        out.mssd.ar, out.mspd.ar, out.counts.valid_gt_instances
    );
    assert!((out.mssd.ar - 1.0).abs() < 1e-9 && (out.mspd.ar - 1.0).abs() < 1e-9);
    assert!(out
        .mssd
        .per_object
        .values()
        .all(|o| (o.ar - 1.0).abs() < 1e-12));
    assert_eq!(out.counts.targets_without_estimate, 0);

    // A results row for an object LM-O does not have is an error naming the row.
    let mut bad = gt_rows.clone();
    bad[7].obj_id = 99;
    match evaluate(&data, &bad, &Params::default(), None) {
        Err(MetricsError::UnknownResultObject {
            obj_id: 99,
            estimate_index: 7,
            ..
        }) => {}
        other => panic!("expected UnknownResultObject, got {other:?}"),
    }

    // With a renderer, through the dataset's depth images, which LM-O lacks: MSSD/MSPD
    // only, and the outcome names the first target image and its missing file.
    struct NeverCalled;
    impl bipose_metrics::bop19::DepthRenderer for NeverCalled {
        fn render_depth(
            &self,
            _: u32,
            _: &bipose_geom::ModelToCamera,
            _: &bipose_geom::CameraIntrinsics,
            _: bipose_metrics::bop19::PixelRegion,
        ) -> Result<bipose_metrics::bop19::DepthMap, bipose_metrics::bop19::RenderError> {
            Err("not expected".into())
        }
    }
    let out =
        evaluate_dataset(&data, &gt_rows, &Params::default(), Some(&NeverCalled)).expect("ok");
    assert!(out.vsd.is_none() && out.ar.is_none());
    let reason = out.vsd_skipped.expect("a reason");
    assert!(
        reason.starts_with("no test depth for scene 2 image 3 (expected ")
            && reason.ends_with("lmo/test/000002/depth/000003.png)"),
        "{reason}"
    );
    assert!((out.mssd.ar - 1.0).abs() < 1e-9);
}
