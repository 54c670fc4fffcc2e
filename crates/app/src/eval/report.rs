//! What an evaluation writes and prints: the BOP19 step and its text, the results-file match
//! line, and the output files (`table.json`, `table.md`, `instances.json`, `curves.png`,
//! `curves.json`, `bop_recall.png`).

use super::{EvalEvent, EvalInstance, EvalOptions};
use crate::error::{AppError, AppResult};
use crate::plot::{draw_curves, save_png, Curve, PALETTE};
use crate::run_dir::write_json;
use crate::{bop_ar, recall_plot};
use bipose_data::{InstanceRef, Layout};
use bipose_metrics::bop19::dataset::TARGETS_BOP19;
use bipose_metrics::bop19::{Outcome, Params};
use bipose_metrics::csv::BopEstimate;
use bipose_metrics::evaluate::InstanceResult;
use bipose_metrics::table::{ObjectRecord, Table};
use serde::Serialize;
use std::collections::BTreeSet;
use std::path::{Path, PathBuf};
use std::time::Instant;

/// The BOP19 part of an evaluation: the outcome, or why there is none.
#[derive(Debug, Clone, Default)]
pub struct Bop19Step {
    /// The BOP19 outcome (AR_MSSD, AR_MSPD, and AR_VSD / AR when the split has depth).
    pub outcome: Option<Outcome>,
    /// Why the BOP19 score was not computed (`--no-bop-ar`, no targets, a bad input).
    pub skipped: Option<String>,
    /// Seconds spent reading the dataset and scoring.
    pub seconds: f64,
}

/// How many estimates of a results CSV name a scored GT instance (scene, image, object), and how
/// many scored instances got one: a plain line, or a loud warning when none or fewer than half
/// of the instances have an estimate (a results file of another dataset, split or layout).
pub(super) fn results_match_line(
    csv: &Path,
    root: &Path,
    insts: &[EvalInstance],
    estimates: &[BopEstimate],
    missing: usize,
) -> String {
    let keys: BTreeSet<(u32, u32, u32)> = insts
        .iter()
        .map(|i| (i.key.scene_id, i.key.im_id, i.key.obj_id))
        .collect();
    let matched = estimates
        .iter()
        .filter(|e| keys.contains(&(e.scene_id, e.im_id, e.obj_id)))
        .count();
    let with = insts.len() - missing;
    let counts = format!(
        "{matched} of the {} estimates in {} name a scored GT instance (scene, image, object); \
         {with} of the {} scored GT instances have an estimate",
        estimates.len(),
        csv.display(),
        insts.len()
    );
    if with == 0 || 2 * with < insts.len() {
        format!(
            "WARNING: {counts}. The results file may be of another dataset, split or layout than \
             {} (scene ids of BOP roots and of the original LineMOD / YCB-Video layouts differ); \
             every GT instance without an estimate counts as a failure",
            root.display()
        )
    } else {
        format!("results: {counts}")
    }
}

/// What `table.json` says about how the numbers were made.
#[derive(Debug, Clone, Serialize)]
pub(super) struct Provenance {
    pub(super) layout: Layout,
    pub(super) masks: String,
    /// The objects scored with ADD-S.
    pub(super) symmetric: Vec<u32>,
    pub(super) used_targets: bool,
}

/// Step 5: the BOP19 score of `estimates` over the targets of the scored instances
/// ([`crate::bop_ar`]). Never fails: a problem (no targets file, a result for an unknown
/// object, a bad models_info, unreadable depth) becomes one status line and `skipped`, so
/// the ADD tables still come out.
pub fn bop19_step(
    opts: &EvalOptions,
    root: &Path,
    insts: &[InstanceRef],
    estimates: &[BopEstimate],
    progress: &mut dyn FnMut(&EvalEvent),
) -> Bop19Step {
    let t0 = Instant::now();
    let result = (|| -> AppResult<Result<Outcome, String>> {
        if !root.join(TARGETS_BOP19).is_file() {
            return Ok(Err(format!(
                "{} has no {TARGETS_BOP19} (BOP19 scores its targets)",
                root.display()
            )));
        }
        let mut data = bop_ar::read_bop19(root, &opts.split)?;
        let keys: BTreeSet<(u32, u32, u32)> = insts
            .iter()
            .map(|i| (i.scene_id, i.im_id, i.obj_id))
            .collect();
        let all = data.targets.len();
        data.targets
            .retain(|t| keys.contains(&(t.scene_id, t.im_id, t.obj_id)));
        if data.targets.len() < all {
            progress(&EvalEvent::Status(format!(
                "BOP19: scoring the {} of {all} targets whose instances are scored here",
                data.targets.len()
            )));
        }
        let name = opts
            .dataset
            .bop_name()
            .map_or_else(|| data.name.clone(), str::to_string);
        let params = Params::for_dataset(&name);
        let out = bop_ar::score(&data, estimates, &params, true)?;
        Ok(Ok(out))
    })();
    let seconds = t0.elapsed().as_secs_f64();
    let (outcome, skipped) = match result {
        Ok(Ok(out)) => {
            for w in &out.warnings {
                progress(&EvalEvent::Status(format!("BOP19 warning: {w}")));
            }
            if let Some(why) = &out.vsd_skipped {
                progress(&EvalEvent::Status(format!(
                    "BOP19: VSD skipped: {why}; AR needs VSD, so only AR_MSSD and AR_MSPD are given"
                )));
            }
            progress(&EvalEvent::Status(format!(
                "BOP19: {} valid targets scored in {seconds:.1} s",
                out.counts.valid_gt_instances
            )));
            (Some(out), None)
        }
        Ok(Err(why)) => (None, Some(why)),
        Err(e) => (None, Some(e.to_string().replace('\n', " "))),
    };
    if let Some(why) = &skipped {
        progress(&EvalEvent::Status(format!(
            "BOP19 AR not computed: {why}; the ADD tables follow"
        )));
    }
    Bop19Step {
        outcome,
        skipped,
        seconds,
    }
}

/// The BOP19 lines `bipose eval` prints and appends to `table.md`: the summary line, the VSD
/// skip reason when there is one, and the per-object table.
pub fn bop19_text(out: &Outcome) -> String {
    let mut s = format!("\n{}\n", bop_ar::summary_line(out));
    if let Some(why) = &out.vsd_skipped {
        s.push_str(&format!("VSD skipped: {why}\n"));
    }
    s.push('\n');
    s.push_str(&bop_ar::markdown(out));
    s
}

/// Step 6: `table.json` (the ADD table with `bop19` and `bop19_skipped`), `table.md`,
/// `instances.json`, `curves.png` + `curves.json`, and `bop_recall.png` when BOP19 ran.
#[allow(clippy::too_many_arguments)]
pub(super) fn write_outputs(
    opts: &EvalOptions,
    table: &Table,
    bop19: &Bop19Step,
    about: &Provenance,
    insts: &[InstanceRef],
    results: &[InstanceResult],
    records: &[ObjectRecord],
    obj_ids: &[u32],
    progress: &mut dyn FnMut(&EvalEvent),
) -> AppResult<Vec<PathBuf>> {
    let mut files = Vec::new();
    files.push(write_table_json(&opts.out, table, bop19, about)?);
    files.push(write_table_md(&opts.out, table, bop19, about)?);
    files.push(write_instances_json(&opts.out, insts, results)?);
    files.extend(write_curves(&opts.out, table, records, obj_ids)?);
    if let Some(out) = &bop19.outcome {
        let bp = opts.out.join("bop_recall.png");
        match recall_plot::save_recall_png(&bp, out) {
            Ok(()) => files.push(bp),
            Err(e) => progress(&EvalEvent::Status(format!(
                "bop_recall.png not written: {e}"
            ))),
        }
    }
    Ok(files)
}

/// `table.json`: the ADD table with the BOP19 outcome (`bop19`), why it is missing
/// (`bop19_skipped`) and how the numbers were made (`data`).
fn write_table_json(
    out: &Path,
    table: &Table,
    bop19: &Bop19Step,
    about: &Provenance,
) -> AppResult<PathBuf> {
    let tj = out.join("table.json");
    let mut tv = serde_json::to_value(table).map_err(|e| AppError::Json {
        path: tj.clone(),
        detail: e.to_string(),
    })?;
    if let Some(obj) = tv.as_object_mut() {
        obj.insert(
            "bop19".into(),
            serde_json::to_value(&bop19.outcome).map_err(|e| AppError::Json {
                path: tj.clone(),
                detail: e.to_string(),
            })?,
        );
        obj.insert("bop19_skipped".into(), serde_json::json!(bop19.skipped));
        obj.insert(
            "data".into(),
            serde_json::to_value(about).map_err(|e| AppError::Json {
                path: tj.clone(),
                detail: e.to_string(),
            })?,
        );
    }
    write_json(&tj, &tv)?;
    Ok(tj)
}

/// `table.md`: a provenance line, the ADD table and the BOP19 text (or why it is missing).
fn write_table_md(
    out: &Path,
    table: &Table,
    bop19: &Bop19Step,
    about: &Provenance,
) -> AppResult<PathBuf> {
    let tm = out.join("table.md");
    let mut md = format!(
        "{:?} layout; masks: {}; symmetric (ADD-S): {:?}; {}\n\n",
        about.layout,
        about.masks,
        about.symmetric,
        if about.used_targets {
            "instances: test_targets_bop19.json"
        } else {
            "instances: every GT instance of the test split"
        }
    );
    md.push_str(&table.to_markdown());
    match (&bop19.outcome, &bop19.skipped) {
        (Some(out), _) => md.push_str(&bop19_text(out)),
        (None, Some(why)) => md.push_str(&format!("\nBOP19 AR not computed: {why}\n")),
        (None, None) => {}
    }
    crate::run_dir::write_atomic(&tm, md.as_bytes())?;
    Ok(tm)
}

/// `instances.json`: per scored instance, its key and errors (ADD, ADD-S in mm, rotation and
/// translation errors; `null` for a miss).
fn write_instances_json(
    out: &Path,
    insts: &[InstanceRef],
    results: &[InstanceResult],
) -> AppResult<PathBuf> {
    let per: Vec<serde_json::Value> = insts
        .iter()
        .zip(results)
        .map(|(i, r)| serde_json::json!({"scene_id": i.scene_id, "im_id": i.im_id, "gt_idx": i.gt_idx, "obj_id": i.obj_id,
            "add_mm": finite_mm(r.record.add_m), "adi_mm": finite_mm(r.record.adi_m), "re_deg": finite(r.re_deg), "te_mm": finite(r.te_mm)}))
        .collect();
    let ij = out.join("instances.json");
    write_json(&ij, &per)?;
    Ok(ij)
}

/// `curves.png` (accuracy vs threshold: ADD-S and ADD over all instances, ADD(-S) per object)
/// and its legend `curves.json`.
fn write_curves(
    out: &Path,
    table: &Table,
    records: &[ObjectRecord],
    obj_ids: &[u32],
) -> AppResult<[PathBuf; 2]> {
    let mut curves = vec![
        Curve {
            label: "ALL ADD-S".into(),
            color: PALETTE[0],
            distances_m: records.iter().map(|r| r.adi_m).collect(),
            auc_pct: table.all.adi_auc_pct,
        },
        Curve {
            label: "ALL ADD".into(),
            color: PALETTE[1],
            distances_m: records.iter().map(|r| r.add_m).collect(),
            auc_pct: table.all.add_auc_pct,
        },
    ];
    for (k, o) in obj_ids.iter().enumerate() {
        let distances_m: Vec<f64> = records
            .iter()
            .filter(|r| r.obj_id == *o)
            .map(|r| r.ad_m())
            .collect();
        curves.push(Curve {
            label: format!("obj {o} ADD(-S)"),
            color: PALETTE[(2 + k) % PALETTE.len()],
            auc_pct: bipose_metrics::ycb_auc(&distances_m, table.auc_max_m),
            distances_m,
        });
    }
    let png = out.join("curves.png");
    save_png(&png, &draw_curves(&curves, table.auc_max_m, 800, 560)?)?;
    let legend: Vec<serde_json::Value> = curves
        .iter()
        .map(|c| serde_json::json!({"label": c.label, "rgb": c.color, "auc_pct": c.auc_pct, "legend": c.legend()}))
        .collect();
    let lj = out.join("curves.json");
    write_json(
        &lj,
        &serde_json::json!({"x": "threshold, metres (0 .. 0.1, grid every 0.01)", "y": "accuracy (0 .. 1, grid every 0.1)", "curves": legend}),
    )?;
    Ok([png, lj])
}

fn finite(v: f64) -> Option<f64> {
    v.is_finite().then_some(v)
}

fn finite_mm(v: f64) -> Option<f64> {
    v.is_finite().then_some(v * 1000.0)
}
