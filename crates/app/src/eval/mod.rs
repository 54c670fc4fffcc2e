//! `bipose eval`: scores pose estimates on a dataset's test split.
//!
//! The dataset is opened through the front door ([`crate::dataset::open_real`]): a BOP root, a
//! DenseFusion `Linemod_preprocessed` root or a YCB-Video original root, detected from its files.
//! Results files and tables name an instance by `(scene_id, im_id, obj_id)`: BOP scene and image,
//! LineMOD `data/NN` folder and frame, YCB-Video video and frame
//! ([`bipose_data::DatasetSource::instance_key`]).
//!
//! Estimates come either from a checkpoint (every scored GT instance is preprocessed with the
//! layout's mask — BOP `mask_visib`, LineMOD SegNet labels (DenseFusion's protocol) or LM-O
//! `mask_all`, YCB-Video label images — or with a predicted mask (`--masks`, [`MaskProvider`]),
//! and run through [`bipose_model::Estimator`]; an instance whose mask is empty, has no detection
//! or whose crop has no valid depth gets no estimate and counts as a failure) or from any method's
//! BOP19 results CSV (`--results`). GT instances are, for a BOP root, the ones listed in
//! `test_targets_bop19.json` when the dataset has it (bop_toolkit's convention: for each target
//! `(scene, image, object, inst_count)` the `inst_count` most visible GT instances of that object
//! in that image, by `visib_fract`), or every GT instance with `--all-instances`; for the other
//! layouts every instance of the test list (YCB-Video: `--keyframes` selects the frames).
//! Estimates are matched to GT
//! instances per (scene, image, object) by `bipose_metrics::evaluate::evaluate` (lowest ADD(-S)
//! first); a GT instance without an estimate counts as a failure (ADD = ADD-S = ∞).
//!
//! Scores (`bipose_metrics::table`): per object and mean / ALL, ADD and ADD-S means, ADD(-S) <
//! 0.1·diameter, ADD-S and ADD AUC up to 0.1 m, ADD-S < 2 cm. Outputs in `--out`: `table.json`,
//! `table.md`, `results.csv` (the estimates, BOP19 format; checkpoint mode only), `curves.png`
//! (accuracy vs threshold of ADD-S and ADD over all instances, and ADD(-S) per object) with its
//! legend in `curves.json`, and `instances.json` (per-instance errors).
//!
//! BOP19 (on by default, [`BopArOptions`]; `--no-bop-ar` skips it): the same estimates are
//! scored as bop_toolkit's `eval_bop19_pose.py` does ([`crate::bop_ar`]) over the targets of the
//! scored instances: AR_MSSD, AR_MSPD, and AR_VSD and AR when the split has depth images.
//! `table.json` gets a `bop19` field (the [`Outcome`]: AR per error, per object, the recall at
//! each threshold, counts, warnings, params; `null` when not computed) and `bop19_skipped`
//! (why, or `null`); `table.md` and the printed output get the BOP19 table, and
//! `bop_recall.png` the recall-vs-threshold curves ([`crate::recall_plot`]). A BOP19 problem
//! (no targets file, a result for an object the dataset lacks, unreadable models) is one
//! status line; the ADD tables come out regardless.
//!
//! The pieces: `options` (what is asked: [`EvalOptions`], [`DatasetArg`], the root, the pose-step
//! edits), `instances` (the scored GT instances and their ADD / ADD-S scores), `estimates` (the
//! network's estimates of a checkpoint) and `report` (the BOP19 step, the printed text and the
//! output files); this module runs them in order ([`run_with`]). The `--masks` sources are in
//! [`crate::masks`], shared with `bipose infer`.

mod estimates;
mod instances;
mod options;
mod report;

pub use crate::masks::{open_masks, MaskProvider};
pub use bipose_data::YcbSymmetric;
pub use estimates::{seed_label, summarise_seeds, NoEstimate, SeedRecord, SeedSummary};
pub use instances::{eval_instances, eval_models, gt_instances, EvalInstance};
pub use options::{
    default_out, edit_pose_config, eval_root, open_eval_source, BopArOptions, DatasetArg, EvalData,
    EvalOptions,
};
pub use report::{bop19_step, bop19_text, Bop19Step};

use estimates::{checkpoint_estimates, Estimates};
use instances::{add_scores, layout_masks, select_instances};
use report::{results_match_line, write_outputs, Provenance};

use crate::error::{AppError, AppResult};
use bipose_data::DatasetSource;
use bipose_data::{InstanceRef, Layout};
use bipose_metrics::bop19::Outcome;
use bipose_metrics::csv::{read_bop_csv, BopEstimate};
use bipose_metrics::table::{build_table, Table};
use serde::Serialize;
use std::path::{Path, PathBuf};

/// Progress of an evaluation.
#[derive(Debug, Clone)]
pub enum EvalEvent {
    /// A status line.
    Status(String),
    /// Network estimates: `(done, total)` instances.
    Estimating(usize, usize),
}

/// The outcome of an evaluation.
#[derive(Debug, Clone, Serialize)]
pub struct EvalReport {
    /// The dataset root.
    pub root: PathBuf,
    /// The detected layout.
    pub layout: Layout,
    /// Which masks the estimates used (also `masks` in `table.json`).
    pub masks: String,
    /// Whether the BOP19 targets selected the instances.
    pub used_targets: bool,
    /// GT instances scored.
    pub instances: usize,
    /// Of them, without an estimate.
    pub missing: usize,
    /// The score table.
    pub table: Table,
    /// Files written.
    pub files: Vec<PathBuf>,
    /// Mean network + pose time per estimate, milliseconds (checkpoint mode).
    pub ms_per_instance: Option<f64>,
    /// Of it, the mean registration time, milliseconds (when registration ran).
    pub registration_ms: Option<f64>,
    /// With seeded registration: which start won, counted (per instance in `seeds.json`).
    pub seeds: Option<SeedSummary>,
    /// The instances the network gave no estimate for, with the reason (counted as misses).
    pub no_estimates: Vec<NoEstimate>,
    /// The BOP19 score ([`crate::bop_ar`]), also in `table.json` as `bop19`.
    pub bop19: Option<Outcome>,
    /// Why there is no BOP19 score (also `bop19_skipped` in `table.json`).
    pub bop19_skipped: Option<String>,
    /// The BOP19 summary line and per-object table as printed ([`bop19_text`]).
    pub bop19_text: Option<String>,
    /// With `--results`: the warning that few or none of the scored GT instances have an
    /// estimate in the file (also printed as a status line).
    pub results_warning: Option<String>,
}

/// Runs the evaluation with the BOP19 AR on; see the module doc.
pub fn run(opts: &EvalOptions, progress: &mut dyn FnMut(&EvalEvent)) -> AppResult<EvalReport> {
    run_with(opts, BopArOptions::default(), progress)
}

/// Runs the evaluation; see the module doc. Steps: open the dataset, select the GT instances,
/// get the estimates (results CSV or checkpoint), score ADD / ADD-S, score BOP19, write the
/// outputs.
pub fn run_with(
    opts: &EvalOptions,
    bop: BopArOptions,
    progress: &mut dyn FnMut(&EvalEvent),
) -> AppResult<EvalReport> {
    // No partial outputs: an output folder this run created goes away when the run fails.
    let created = !opts.out.exists();
    let r = run_inner(opts, bop, progress);
    if r.is_err() && created && opts.out.is_dir() {
        let _ = std::fs::remove_dir_all(&opts.out);
    }
    r
}

fn run_inner(
    opts: &EvalOptions,
    bop: BopArOptions,
    progress: &mut dyn FnMut(&EvalEvent),
) -> AppResult<EvalReport> {
    if opts.checkpoint.is_some() == opts.results.is_some() {
        return Err(AppError::Input {
            what: "eval".into(),
            detail: "give exactly one of --checkpoint and --results".into(),
        });
    }
    let root = eval_root(opts)?;
    let src = open_eval_source(opts, &root)?;
    check_layout_options(opts, &root, &src)?;
    let masks = announce_source(opts, &root, &src, progress);
    let (mut insts, used_targets) = select_instances(opts, &src, progress)?;
    std::fs::create_dir_all(&opts.out).map_err(crate::run_dir::io_err(&opts.out))?;
    let mut files = Vec::new();
    let est = match &opts.results {
        Some(csv) => {
            if let Some(l) = opts.limit {
                insts.truncate(l);
            }
            Estimates {
                list: read_bop_csv(csv)?,
                ..Estimates::default()
            }
        }
        None => checkpoint_estimates(opts, &src, &mut insts, progress)?,
    };
    files.extend(est.files.iter().cloned());
    let (records, results, obj_ids) = add_scores(&src, &insts, &est.list)?;
    let table = build_table(&records, 0.1);
    let missing = results.iter().filter(|r| r.estimate.is_none()).count();
    let mut results_warning = None;
    if let Some(csv) = &opts.results {
        let line = results_match_line(csv, &root, &insts, &est.list, missing);
        progress(&EvalEvent::Status(line.clone()));
        if line.starts_with("WARNING") {
            results_warning = Some(line);
        }
    }
    let keys: Vec<InstanceRef> = insts.iter().map(|i| i.key).collect();
    let bop19 = bop19_for(opts, bop, &root, &src, &keys, &est.list, progress);
    let about = Provenance {
        layout: src.layout(),
        masks: masks.clone(),
        symmetric: obj_ids
            .iter()
            .copied()
            .filter(|&o| src.is_symmetric(o))
            .collect(),
        used_targets,
    };
    files.extend(write_outputs(
        opts, &table, &bop19, &about, &keys, &results, &records, &obj_ids, progress,
    )?);
    Ok(EvalReport {
        root,
        layout: src.layout(),
        masks,
        used_targets,
        instances: insts.len(),
        missing,
        table,
        files,
        ms_per_instance: est.ms_per_instance,
        registration_ms: est.registration_ms,
        seeds: (!est.seeds.is_empty()).then(|| summarise_seeds(&est.seeds)),
        no_estimates: est.no_estimates,
        bop19_text: bop19.outcome.as_ref().map(bop19_text),
        bop19: bop19.outcome,
        bop19_skipped: bop19.skipped,
        results_warning,
    })
}

/// Refuses the options a non-BOP layout does not take: `--keyframes` off a YCB-Video original
/// root, `--split` off a BOP root.
fn check_layout_options(opts: &EvalOptions, root: &Path, src: &DatasetSource) -> AppResult<()> {
    if opts.data.keyframes.is_some() && src.layout() != Layout::YcbvOriginal {
        return Err(AppError::Input {
            what: "--keyframes".into(),
            detail: format!(
                "only for a YCB-Video original root; {} is {:?}",
                root.display(),
                src.layout()
            ),
        });
    }
    if src.layout() != Layout::Bop && opts.split != "test" {
        return Err(AppError::Input {
            what: "--split".into(),
            detail: format!(
                "`{}`: {} is a {:?} root, whose scored instances are its test list; \
                 --split picks a split folder of a BOP root only (leave it out here)",
                opts.split,
                root.display(),
                src.layout()
            ),
        });
    }
    Ok(())
}

/// Which masks the estimates use (the line of `table.json`), with the status line that names
/// the root, its layout and where the estimates come from.
fn announce_source(
    opts: &EvalOptions,
    root: &Path,
    src: &DatasetSource,
    progress: &mut dyn FnMut(&EvalEvent),
) -> String {
    let masks = match (&opts.results, &opts.data.masks) {
        (Some(csv), _) => format!("none (the estimates are read from {})", csv.display()),
        (None, Some(m)) => m.describe(),
        (None, None) => layout_masks(src, false),
    };
    progress(&EvalEvent::Status(match &opts.results {
        Some(csv) => format!(
            "{} ({:?} layout); estimates from {}",
            root.display(),
            src.layout(),
            csv.display()
        ),
        None => format!(
            "{} ({:?} layout); masks: {masks}",
            root.display(),
            src.layout()
        ),
    }));
    masks
}

/// Step 5 as the layout and `--no-bop-ar` allow: [`bop19_step`] on a BOP root with BOP19 on,
/// else why it was skipped.
fn bop19_for(
    opts: &EvalOptions,
    bop: BopArOptions,
    root: &Path,
    src: &DatasetSource,
    keys: &[InstanceRef],
    estimates: &[BopEstimate],
    progress: &mut dyn FnMut(&EvalEvent),
) -> Bop19Step {
    if src.layout() != Layout::Bop {
        Bop19Step {
            skipped: Some(format!(
                "BOP19 needs a BOP root; this is a {:?} root",
                src.layout()
            )),
            ..Bop19Step::default()
        }
    } else if bop.enabled {
        bop19_step(opts, root, keys, estimates, progress)
    } else {
        Bop19Step {
            skipped: Some("turned off (--no-bop-ar)".into()),
            ..Bop19Step::default()
        }
    }
}
