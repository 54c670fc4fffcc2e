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

use crate::dataset::{
    open_real, preprocess_config, real_samples, MaskKind, OpenOptions, MODEL_SEED,
};
use crate::error::{AppError, AppResult};
use crate::plot::{draw_curves, save_png, Curve, PALETTE};
use crate::run_config::RunConfig;
use crate::run_dir::{load_checkpoint, write_json};
use crate::{bop_ar, recall_plot};
pub use bipose_data::YcbSymmetric;
use bipose_data::{
    BopDataset, DataError, DatasetSource, InstanceId, InstanceRef, Layout, Mask, Split,
};
use bipose_metrics::bop19::dataset::TARGETS_BOP19;
use bipose_metrics::bop19::{Outcome, Params};
use bipose_metrics::csv::{read_bop_csv, write_bop_csv, BopEstimate};
use bipose_metrics::evaluate::{evaluate, EvalModel, InstanceResult};
use bipose_metrics::matching::GtInstance;
use bipose_metrics::table::{build_table, ObjectRecord, Table};
use bipose_model::config::PoseConfig;
use bipose_model::estimate::Estimator;
use bipose_model::network::{ModelCache, ModelInput};
use rayon::prelude::*;
use serde::Serialize;
use std::collections::{BTreeMap, BTreeSet, HashMap};
use std::path::{Path, PathBuf};
use std::time::Instant;

/// Which dataset `--dataset` names.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum DatasetArg {
    /// A known dataset: `linemod`, `occ-linemod` or `ycbv` (root from `--root`,
    /// `$BIPOSE_DATA/<name>` or the checkpoint run's config).
    Named(String),
    /// `bop:<dir>`: any BOP dataset at a folder.
    Bop(PathBuf),
}

impl DatasetArg {
    /// Parses `linemod|occ-linemod|ycbv|bop:<dir>`; `lmo` is an alias of `occ-linemod`, as in the
    /// README.
    pub fn parse(s: &str) -> AppResult<Self> {
        if let Some(d) = s.strip_prefix("bop:") {
            return Ok(Self::Bop(PathBuf::from(d)));
        }
        match s {
            "linemod" | "occ-linemod" | "ycbv" => Ok(Self::Named(s.to_string())),
            "lmo" => Ok(Self::Named("occ-linemod".into())),
            other => Err(AppError::Input {
                what: "--dataset".into(),
                detail: format!(
                    "`{other}`: expected linemod, occ-linemod (or lmo), ycbv or bop:<dir>"
                ),
            }),
        }
    }

    /// The BOP name of a known dataset (`lm`, `lmo`, `ycbv`), for the symmetric-object table.
    pub fn bop_name(&self) -> Option<&'static str> {
        match self {
            Self::Named(n) if n == "linemod" => Some("lm"),
            Self::Named(n) if n == "occ-linemod" => Some("lmo"),
            Self::Named(n) if n == "ycbv" => Some("ycbv"),
            _ => None,
        }
    }
}

/// What `bipose eval` was asked to do.
#[derive(Debug, Clone)]
pub struct EvalOptions {
    /// The dataset.
    pub dataset: DatasetArg,
    /// `--root`.
    pub root: Option<PathBuf>,
    /// Estimate with this checkpoint (run folder or checkpoint folder).
    pub checkpoint: Option<PathBuf>,
    /// Or score this BOP19 results CSV.
    pub results: Option<PathBuf>,
    /// Score every GT instance instead of the BOP19 targets.
    pub all_instances: bool,
    /// The split (`test`).
    pub split: String,
    /// Output folder.
    pub out: PathBuf,
    /// Score at most this many GT instances (the first ones in scene / image order).
    pub limit: Option<usize>,
    /// Score only these object ids (empty = all).
    pub objects: Vec<u32>,
    /// Refine every network estimate with ICP ([`bipose_model::estimate::register`]), whatever the
    /// checkpoint's `pose.icp` says.
    pub icp: bool,
    /// `KEY=VALUE` edits of the checkpoint's pose-step config (`pose.fusion=cluster`,
    /// `pose.icp=false`, ...); the network itself cannot be changed here.
    pub pose_sets: Vec<String>,
    /// Masks, frame lists and the symmetric set.
    pub data: EvalData,
}

/// The data-side choices of an evaluation (all default to the layout's protocol).
#[derive(Debug, Clone, Default)]
pub struct EvalData {
    /// Predicted masks instead of the layout's (`--masks`); `None` = the layout's masks.
    pub masks: Option<std::sync::Arc<dyn MaskProvider>>,
    /// YCB-Video: the frame list to score (`--keyframes keyframe.txt`).
    pub keyframes: Option<PathBuf>,
    /// YCB-Video: the symmetric classes of the tables (`--ycb-symmetric`).
    pub ycb_symmetric: YcbSymmetric,
}

/// A source of predicted instance masks (`--masks`): BOP detections, a folder of masks, YCB-Video
/// label images.
pub trait MaskProvider: std::fmt::Debug + Send + Sync {
    /// The mask of object `key.obj_id` in image `(key.scene_id, key.im_id)` of size
    /// `width`×`height`, or `None` when the source has no detection of it (a failure).
    fn mask(&self, key: &InstanceRef, width: u32, height: u32) -> AppResult<Option<Mask>>;
    /// One line for the tables: which masks these are.
    fn describe(&self) -> String;
}

impl MaskProvider for bipose_data::PredictedMasks {
    fn mask(&self, key: &InstanceRef, width: u32, height: u32) -> AppResult<Option<Mask>> {
        Ok(bipose_data::PredictedMasks::mask(
            self,
            key.scene_id,
            key.im_id,
            key.obj_id,
            width,
            height,
        )?)
    }

    fn describe(&self) -> String {
        bipose_data::PredictedMasks::describe(self)
    }
}

/// The mask source of `--masks SPEC` (`gt`, `folder:<dir>`, `detections:<file.json>`,
/// `ycb-labels:<dir>`; see `bipose_data::predicted`): `None` for `gt` (the layout's own masks).
pub fn open_masks(spec: &str) -> AppResult<Option<std::sync::Arc<dyn MaskProvider>>> {
    let spec = bipose_data::MaskSourceSpec::parse(spec)?;
    if spec.is_gt() {
        return Ok(None);
    }
    Ok(Some(std::sync::Arc::new(
        bipose_data::PredictedMasks::open(&spec)?,
    )))
}

/// One scored GT instance: its key as results files name it and its id in the dataset.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct EvalInstance {
    /// `(scene_id, im_id, gt_idx, obj_id)`.
    pub key: InstanceRef,
    /// The instance in the dataset.
    pub id: InstanceId,
}

impl EvalInstance {
    fn of(id: InstanceId) -> Self {
        let (scene_id, im_id, gt_idx, obj_id) = DatasetSource::instance_key(&id);
        Self {
            key: InstanceRef {
                scene_id,
                im_id,
                gt_idx,
                obj_id,
            },
            id,
        }
    }
}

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

/// An instance without an estimate and why (checkpoint mode).
#[derive(Debug, Clone, Serialize)]
pub struct NoEstimate {
    /// Scene id.
    pub scene_id: u32,
    /// Image id.
    pub im_id: u32,
    /// Object id.
    pub obj_id: u32,
    /// Index of the GT instance in `scene_gt.json`.
    pub gt_idx: u32,
    /// The error, one line.
    pub reason: String,
}

impl NoEstimate {
    fn new(inst: &InstanceRef, e: &AppError) -> Self {
        Self::reason(inst, e.to_string().replace('\n', " "))
    }

    fn reason(inst: &InstanceRef, reason: String) -> Self {
        Self {
            scene_id: inst.scene_id,
            im_id: inst.im_id,
            obj_id: inst.obj_id,
            gt_idx: inst.gt_idx,
            reason,
        }
    }
}

/// The scored GT instances of a BOP split: the BOP19 targets (unless `all`) or every instance.
/// For a target with `inst_count` smaller than the number of GT instances of its object in its
/// image, the `inst_count` most visible ones are taken (highest `visib_fract`, ties by GT index),
/// as bop_toolkit does.
pub fn gt_instances(
    ds: &BopDataset,
    split: &str,
    all: bool,
) -> AppResult<(Vec<InstanceRef>, bool)> {
    let every = ds.instances(split)?;
    if all {
        return Ok((every, false));
    }
    let Some(targets) = ds.test_targets()? else {
        return Ok((every, false));
    };
    let mut by_img: BTreeMap<(u32, u32, u32), Vec<InstanceRef>> = BTreeMap::new();
    for i in &every {
        by_img
            .entry((i.scene_id, i.im_id, i.obj_id))
            .or_default()
            .push(*i);
    }
    let mut out = Vec::new();
    for t in targets {
        let Some(list) = by_img.get(&(t.scene_id, t.im_id, t.obj_id)) else {
            continue;
        };
        let mut ranked: Vec<(f64, InstanceRef)> = Vec::with_capacity(list.len());
        if list.len() > t.inst_count as usize {
            let scene = ds.scene(split, t.scene_id)?;
            for i in list {
                let vf = scene
                    .gt_info
                    .get(&i.im_id)
                    .and_then(|l| l.get(i.gt_idx as usize))
                    .map_or(0.0, |g| g.visib_fract);
                ranked.push((vf, *i));
            }
            // Stable: equal visibility keeps the GT order.
            ranked.sort_by(|a, b| b.0.total_cmp(&a.0));
        } else {
            ranked.extend(list.iter().map(|i| (0.0, *i)));
        }
        out.extend(ranked.into_iter().take(t.inst_count as usize).map(|r| r.1));
    }
    out.sort();
    out.dedup();
    Ok((out, true))
}

/// The scored instances of any layout: a BOP root's targets ([`gt_instances`]); every test
/// instance of the other layouts.
pub fn eval_instances(src: &DatasetSource, all: bool) -> AppResult<(Vec<EvalInstance>, bool)> {
    match src.bop() {
        Some(ds) => {
            let split = src.test_split().to_string();
            let (refs, used) = gt_instances(ds, &split, all)?;
            Ok((
                refs.into_iter()
                    .map(|r| EvalInstance {
                        key: r,
                        id: InstanceId::Bop {
                            split: split.clone(),
                            scene_id: r.scene_id,
                            im_id: r.im_id,
                            gt_idx: r.gt_idx,
                            obj_id: r.obj_id,
                        },
                    })
                    .collect(),
                used,
            ))
        }
        None => Ok((
            src.instances(Split::Test)?
                .into_iter()
                .map(EvalInstance::of)
                .collect(),
            false,
        )),
    }
}

/// Evaluation models of `obj_ids` ([`DatasetSource::eval_points`], the dataset's diameter and
/// symmetric set).
pub fn eval_models(src: &DatasetSource, obj_ids: &[u32]) -> AppResult<HashMap<u32, EvalModel>> {
    obj_ids
        .par_iter()
        .map(|&o| {
            let points = src.eval_points(o)?;
            let m = EvalModel::new(points, src.diameter(o)?, src.is_symmetric(o)).map_err(|e| {
                AppError::Input {
                    what: format!("{} object {o}", src.root().display()),
                    detail: e.to_string(),
                }
            })?;
            Ok((o, m))
        })
        .collect()
}

/// The masks description of a layout's own masks.
fn layout_masks(src: &DatasetSource, full: bool) -> String {
    match src {
        DatasetSource::Bop { .. } if full => "GT full masks (BOP mask/)".into(),
        DatasetSource::Bop { .. } => "GT visible masks (BOP mask_visib/)".into(),
        DatasetSource::Linemod { lmo: true, .. } => {
            "GT masks of data/02/mask_all (BiCo-Net's LM-O protocol)".into()
        }
        DatasetSource::Linemod { .. } => {
            "SegNet segmentation (segnet_results/, DenseFusion's LineMOD protocol)".into()
        }
        DatasetSource::Ycb { .. } => "GT label images (-label.png)".into(),
    }
}

/// Opens the dataset of an evaluation through the front door.
pub fn open_eval_source(opts: &EvalOptions, root: &Path) -> AppResult<DatasetSource> {
    open_real(
        root,
        &OpenOptions {
            name: opts.dataset.bop_name().map(str::to_string),
            test_split: Some(opts.split.clone()),
            full_masks: false,
            test_list: opts.data.keyframes.clone(),
            ycb_symmetric: opts.data.ycb_symmetric,
        },
    )
}

/// The dataset root of an evaluation: `bop:<dir>`, else `--root`, `$BIPOSE_DATA/<name>`, or the
/// dataset root in the checkpoint run's `run_config.json`.
pub fn eval_root(opts: &EvalOptions) -> AppResult<PathBuf> {
    let name = match &opts.dataset {
        DatasetArg::Bop(d) => {
            return if d.is_dir() {
                Ok(d.clone())
            } else {
                Err(AppError::Input {
                    what: "--dataset".into(),
                    detail: format!("bop:{}: no such folder", d.display()),
                })
            };
        }
        DatasetArg::Named(n) => n.clone(),
    };
    let run_cfg = opts.checkpoint.as_ref().and_then(|c| {
        [
            c.join(crate::run_dir::RUN_CONFIG_FILE),
            c.join("..").join(crate::run_dir::RUN_CONFIG_FILE),
        ]
        .into_iter()
        .find(|p| p.is_file())
    });
    let cfg_root = run_cfg
        .and_then(|p| crate::run_dir::read_json::<RunConfig>(&p).ok())
        .and_then(|c| c.dataset.root);
    let dcfg = crate::dataset::DatasetConfig {
        name,
        bop_name: None,
        root: cfg_root,
        kind: crate::dataset::DatasetKind::Real,
        train_splits: vec!["train".into()],
        test_split: opts.split.clone(),
        objects: vec![],
        mask: MaskKind::Visib,
        val_every: 0,
        min_visib_fract: 0.0,
        augment: None,
        ycb_symmetric: opts.data.ycb_symmetric,
        synth: None,
        frame_reuse: 1,
        render_window: false,
        real_mix: None,
    };
    crate::dataset::resolve_root(&dcfg, opts.root.as_deref())
}

/// `bipose eval`'s BOP19 switch. Kept apart from [`EvalOptions`] so that callers that build
/// the options field by field keep compiling; [`run`] uses the default (on).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct BopArOptions {
    /// Compute the BOP19 AR (`--no-bop-ar` turns it off). Needs `test_targets_bop19.json`.
    pub enabled: bool,
}

impl Default for BopArOptions {
    fn default() -> Self {
        Self { enabled: true }
    }
}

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
    let masks = match (&opts.results, &opts.data.masks) {
        (Some(csv), _) => format!("none (the estimates are read from {})", csv.display()),
        (None, Some(m)) => m.describe(),
        (None, None) => layout_masks(&src, false),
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
    let bop19 = if src.layout() != Layout::Bop {
        Bop19Step {
            skipped: Some(format!(
                "BOP19 needs a BOP root; this is a {:?} root",
                src.layout()
            )),
            ..Bop19Step::default()
        }
    } else if bop.enabled {
        bop19_step(opts, &root, &keys, &est.list, progress)
    } else {
        Bop19Step {
            skipped: Some("turned off (--no-bop-ar)".into()),
            ..Bop19Step::default()
        }
    };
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

/// How many estimates of a results CSV name a scored GT instance (scene, image, object), and how
/// many scored instances got one: a plain line, or a loud warning when none or fewer than half
/// of the instances have an estimate (a results file of another dataset, split or layout).
fn results_match_line(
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

/// Step 2: the scored GT instances (targets or all, `--object`), announced.
fn select_instances(
    opts: &EvalOptions,
    src: &DatasetSource,
    progress: &mut dyn FnMut(&EvalEvent),
) -> AppResult<(Vec<EvalInstance>, bool)> {
    let (mut insts, used_targets) = eval_instances(src, opts.all_instances)?;
    if !opts.objects.is_empty() {
        insts.retain(|i| opts.objects.contains(&i.key.obj_id));
        if insts.is_empty() {
            return Err(AppError::Input {
                what: "--object".into(),
                detail: format!(
                    "no GT instance of objects {:?} in split `{}`",
                    opts.objects, opts.split
                ),
            });
        }
    }
    if insts.is_empty() {
        return Err(AppError::Input {
            what: src.root().display().to_string(),
            detail: format!("no GT instance to score in the test split `{}`", opts.split),
        });
    }
    let limit = match opts.limit {
        Some(l) if l < insts.len() => format!("; --limit: the first {l} of them"),
        _ => String::new(),
    };
    progress(&EvalEvent::Status(if used_targets {
        format!("scoring the {} GT instances listed in test_targets_bop19.json (BOP19 convention; --all-instances scores every GT instance){limit}", insts.len())
    } else {
        format!(
            "scoring all {} GT instances of split `{}`{limit}",
            insts.len(),
            opts.split
        )
    }));
    Ok((insts, used_targets))
}

/// One instance's estimate (with its seconds and what registration did) or why there is none.
type InstanceOutcome = Result<(InstanceRef, BopEstimate, f64, Registered), NoEstimate>;

/// What registration did for one estimate.
#[derive(Debug, Clone, Copy, Default)]
struct Registered {
    ms: f64,
    seeded: Option<bipose_pose::SeededOutcome>,
}

/// Which start won the seeded registration of one instance (`pose.icp_init = seeded`), in
/// `seeds.json`.
#[derive(Debug, Clone, Serialize)]
pub struct SeedRecord {
    /// Scene id.
    pub scene_id: u32,
    /// Image id.
    pub im_id: u32,
    /// Object id.
    pub obj_id: u32,
    /// `network`, `branch_<k>`, `candidate`, `flip_<axis>` or `fallback`.
    pub winner: String,
    /// The best seeded fit's score, compared with `pose.icp_accept`.
    pub seeded_score: f64,
    /// The winner's score.
    pub score: f64,
    /// Whether the wide search ran.
    pub fell_back: bool,
}

/// The label of a seeded registration's winner.
pub fn seed_label(s: &bipose_pose::SeededOutcome) -> String {
    use bipose_pose::SeedKind;
    match s.winner_kind {
        None => "fallback".into(),
        Some(SeedKind::Network) => "network".into(),
        Some(SeedKind::Branch(k)) => format!("branch_{}", ["regression", "s2m", "m2s"][k.min(2)]),
        Some(SeedKind::Candidate) => "candidate".into(),
        Some(SeedKind::Flip(k)) => format!("flip_{}", ["x", "y", "z"][k.min(2)]),
    }
}

/// Seed winners counted by label, and how many instances fell back.
#[derive(Debug, Clone, Default, Serialize)]
pub struct SeedSummary {
    /// Instances per winner label.
    pub wins: BTreeMap<String, usize>,
    /// Instances where the wide search ran.
    pub fell_back: usize,
    /// Instances registered with seeds.
    pub total: usize,
}

/// The estimates of an evaluation and what making them produced.
#[derive(Default)]
struct Estimates {
    list: Vec<BopEstimate>,
    ms_per_instance: Option<f64>,
    registration_ms: Option<f64>,
    seeds: Vec<SeedRecord>,
    no_estimates: Vec<NoEstimate>,
    files: Vec<PathBuf>,
}

/// Step 3 (checkpoint mode): the network's estimates of `insts` (restricted to the
/// checkpoint's objects and `--limit`), written to `results.csv`.
fn checkpoint_estimates(
    opts: &EvalOptions,
    src: &DatasetSource,
    insts: &mut Vec<EvalInstance>,
    progress: &mut dyn FnMut(&EvalEvent),
) -> AppResult<Estimates> {
    let mut no_estimates: Vec<NoEstimate> = Vec::new();
    let ck_path = opts.checkpoint.as_ref().ok_or_else(|| AppError::Input {
        what: "--checkpoint".into(),
        detail: "missing".into(),
    })?;
    let mut ck = load_checkpoint(ck_path)?;
    ck.net.cfg.pose = edit_pose_config(&ck.net.cfg.pose, &opts.pose_sets)?;
    ck.net.cfg.validate().map_err(|e| AppError::Config {
        key: "--set".into(),
        detail: e.to_string(),
    })?;
    let use_icp = opts.icp || ck.net.cfg.pose.icp;
    write_json(
        &opts.out.join("eval_config.json"),
        &serde_json::json!({
            "checkpoint": ck_path,
            "pose": &ck.net.cfg.pose,
            "icp": use_icp,
            "split": &opts.split,
            "all_instances": opts.all_instances,
            "limit": opts.limit,
        }),
    )?;
    let known: Vec<u32> = ck.objects.keys().copied().collect();
    let before = insts.len();
    insts.retain(|i| known.contains(&i.key.obj_id));
    if insts.len() < before {
        progress(&EvalEvent::Status(format!("{} of {before} instances are of objects the checkpoint lacks ({known:?}); scoring the other {}", before - insts.len(), insts.len())));
    }
    if let Some(l) = opts.limit {
        insts.truncate(l);
    }
    let scored: BTreeSet<u32> = insts.iter().map(|i| i.key.obj_id).collect();
    for &o in &scored {
        crate::dataset::check_dataset_object(&ck, src, o)?;
    }
    let net = &ck.net;
    let store = &ck.store;
    let mut caches = HashMap::new();
    for (&o, m) in &ck.objects {
        caches.insert(
            o,
            ModelCache::build(net, store, o, &ModelInput::from_object(&net.cfg, m)?)?,
        );
    }
    let mut pre = preprocess_config(net.cfg.n_points, net.cfg.crop_size);
    pre.depth_filter = net.cfg.depth_filter;
    // The fine ICP stage's point sets (`pose.icp_points`): the dataset's meshes, sampled
    // like the checkpoint's objects but denser.
    let icp_points = net.cfg.pose.icp_points;
    let fine_pre = (use_icp && icp_points > 0).then(|| bipose_data::PreprocessConfig {
        depth_filter: net.cfg.depth_filter,
        ..preprocess_config(icp_points, net.cfg.crop_size)
    });
    let mut fine_models = HashMap::new();
    if fine_pre.is_some() {
        for &o in ck.objects.keys() {
            if insts.iter().any(|i| i.key.obj_id == o) {
                fine_models.insert(o, src.object_model(o, icp_points, MODEL_SEED)?);
            }
        }
    }
    let total = insts.len();
    let mut done = 0usize;
    let mut out: Vec<(InstanceRef, BopEstimate, f64, Registered)> = Vec::new();
    let estimator = Estimator {
        net,
        store,
        register: use_icp,
    };
    let masks = opts.data.masks.as_deref();
    for chunk in insts.chunks(16) {
        let part: Vec<AppResult<InstanceOutcome>> = chunk
            .par_iter()
            .map(|ei| {
                let inst = &ei.key;
                let t0 = Instant::now();
                let seed = crate::dataset::sample_seed(
                    0,
                    inst.scene_id as u64,
                    ((inst.im_id as u64) << 16) | inst.gt_idx as u64,
                );
                let raw = src.load_instance(&ei.id)?;
                let mask = match masks {
                    None => None,
                    Some(p) => match p.mask(inst, raw.frame.width, raw.frame.height)? {
                        Some(m) => Some(m),
                        None => {
                            return Ok(Err(NoEstimate::reason(
                                inst,
                                "no detection of this object in this image".into(),
                            )))
                        }
                    },
                };
                let (s, fine_s) = match real_samples(&raw, mask, &pre, fine_pre.as_ref(), seed) {
                    Ok(s) => s,
                    Err(e @ AppError::Data(DataError::EmptyMask { .. })) => {
                        return Ok(Err(NoEstimate::new(inst, &e)))
                    }
                    Err(e) => return Err(e),
                };
                let m = &ck.objects[&inst.obj_id];
                let fine = fine_s.as_ref().zip(fine_models.get(&inst.obj_id));
                let est = match estimator.estimate(&s, m, &caches[&inst.obj_id], fine) {
                    Ok(e) => e,
                    Err(e) => return Ok(Err(NoEstimate::new(inst, &AppError::from(e)))),
                };
                let secs = t0.elapsed().as_secs_f64();
                Ok(Ok((
                    *inst,
                    BopEstimate {
                        scene_id: inst.scene_id,
                        im_id: inst.im_id,
                        obj_id: inst.obj_id,
                        score: est.score,
                        pose: est.pose(),
                        time: secs,
                    },
                    secs,
                    Registered {
                        ms: est.refine_ms,
                        seeded: est.seeded,
                    },
                )))
            })
            .collect();
        for p in part {
            match p? {
                Ok(x) => out.push(x),
                Err(miss) => {
                    progress(&EvalEvent::Status(format!(
                        "no estimate for scene {} image {} object {} (GT {}): {}",
                        miss.scene_id, miss.im_id, miss.obj_id, miss.gt_idx, miss.reason
                    )));
                    no_estimates.push(miss);
                }
            }
        }
        done += chunk.len();
        progress(&EvalEvent::Estimating(done, total));
    }
    // BOP: every estimate of an image carries the image's total time.
    let mut per_image: BTreeMap<(u32, u32), f64> = BTreeMap::new();
    for (i, _, s, _) in &out {
        *per_image.entry((i.scene_id, i.im_id)).or_default() += s;
    }
    let ms_per_instance =
        (!out.is_empty()).then(|| 1000.0 * out.iter().map(|x| x.2).sum::<f64>() / out.len() as f64);
    let registration_ms = (use_icp && !out.is_empty())
        .then(|| out.iter().map(|x| x.3.ms).sum::<f64>() / out.len() as f64);
    let seeds: Vec<SeedRecord> = out
        .iter()
        .filter_map(|(i, _, _, r)| {
            r.seeded.as_ref().map(|s| SeedRecord {
                scene_id: i.scene_id,
                im_id: i.im_id,
                obj_id: i.obj_id,
                winner: seed_label(s),
                seeded_score: s.seeded_score,
                score: s.score,
                fell_back: s.fell_back,
            })
        })
        .collect();
    let list: Vec<BopEstimate> = out
        .into_iter()
        .map(|(i, mut e, _, _)| {
            e.time = per_image[&(i.scene_id, i.im_id)];
            e
        })
        .collect();
    let csv = opts.out.join("results.csv");
    write_bop_csv(&csv, &list)?;
    let mut files = vec![csv];
    if !seeds.is_empty() {
        let p = opts.out.join("seeds.json");
        write_json(&p, &seeds)?;
        files.push(p);
    }
    Ok(Estimates {
        list,
        ms_per_instance,
        registration_ms,
        seeds,
        no_estimates,
        files,
    })
}

/// Counts the seed winners of an evaluation.
pub fn summarise_seeds(seeds: &[SeedRecord]) -> SeedSummary {
    let mut out = SeedSummary {
        total: seeds.len(),
        ..SeedSummary::default()
    };
    for s in seeds {
        *out.wins.entry(s.winner.clone()).or_default() += 1;
        out.fell_back += usize::from(s.fell_back);
    }
    out
}

/// Step 4: ADD / ADD-S of every scored instance (its best-matching estimate or none), the
/// per-instance records, and the scored object ids.
fn add_scores(
    src: &DatasetSource,
    insts: &[EvalInstance],
    estimates: &[BopEstimate],
) -> AppResult<(Vec<ObjectRecord>, Vec<InstanceResult>, Vec<u32>)> {
    let gts: Vec<GtInstance> = insts
        .par_iter()
        .map(|i| {
            Ok(GtInstance {
                scene_id: i.key.scene_id,
                im_id: i.key.im_id,
                obj_id: i.key.obj_id,
                pose: src.gt_pose(&i.id)?,
            })
        })
        .collect::<AppResult<_>>()?;
    let mut obj_ids: Vec<u32> = insts.iter().map(|i| i.key.obj_id).collect();
    obj_ids.sort_unstable();
    obj_ids.dedup();
    let models = eval_models(src, &obj_ids)?;
    let results: Vec<InstanceResult> = evaluate(&gts, estimates, &models)?;
    let records: Vec<ObjectRecord> = results.iter().map(|r| r.record).collect();
    Ok((records, results, obj_ids))
}

/// What `table.json` says about how the numbers were made.
#[derive(Debug, Clone, Serialize)]
struct Provenance {
    layout: Layout,
    masks: String,
    /// The objects scored with ADD-S.
    symmetric: Vec<u32>,
    used_targets: bool,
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
fn write_outputs(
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
    let tj = opts.out.join("table.json");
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
    files.push(tj);
    let tm = opts.out.join("table.md");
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
    files.push(tm);
    let per: Vec<serde_json::Value> = insts
        .iter()
        .zip(results)
        .map(|(i, r)| serde_json::json!({"scene_id": i.scene_id, "im_id": i.im_id, "gt_idx": i.gt_idx, "obj_id": i.obj_id,
            "add_mm": finite_mm(r.record.add_m), "adi_mm": finite_mm(r.record.adi_m), "re_deg": finite(r.re_deg), "te_mm": finite(r.te_mm)}))
        .collect();
    let ij = opts.out.join("instances.json");
    write_json(&ij, &per)?;
    files.push(ij);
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
    let png = opts.out.join("curves.png");
    save_png(&png, &draw_curves(&curves, table.auc_max_m, 800, 560)?)?;
    files.push(png);
    let legend: Vec<serde_json::Value> = curves
        .iter()
        .map(|c| serde_json::json!({"label": c.label, "rgb": c.color, "auc_pct": c.auc_pct, "legend": c.legend()}))
        .collect();
    let lj = opts.out.join("curves.json");
    write_json(
        &lj,
        &serde_json::json!({"x": "threshold, metres (0 .. 0.1, grid every 0.01)", "y": "accuracy (0 .. 1, grid every 0.1)", "curves": legend}),
    )?;
    files.push(lj);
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

/// The pose-step config with `KEY=VALUE` edits applied (`pose.fusion=cluster` or `fusion=cluster`).
pub fn edit_pose_config(pose: &PoseConfig, sets: &[String]) -> AppResult<PoseConfig> {
    if sets.is_empty() {
        return Ok(*pose);
    }
    let mut v = serde_json::json!({ "pose": pose });
    for s in sets {
        let s = s.trim();
        let full = if s.starts_with("pose.") {
            s.to_string()
        } else {
            format!("pose.{s}")
        };
        let key = full.split('=').next().unwrap_or_default().to_string();
        let field = key.trim_start_matches("pose.");
        if v["pose"].get(field).is_none() {
            return Err(AppError::Set {
                assignment: s.to_string(),
                detail: format!(
                    "unknown key `{key}`: eval can only change the pose step; known keys: {}",
                    pose_keys(pose).join(", ")
                ),
            });
        }
        crate::overrides::apply_set(&mut v, &full)?;
        // Each value is checked as it is applied, so the error names its assignment.
        serde_json::from_value::<PoseConfig>(v["pose"].clone()).map_err(|e| {
            crate::overrides::blame_set(
                &full,
                AppError::Json {
                    path: "--set".into(),
                    detail: e.to_string(),
                },
            )
        })?;
    }
    let out: PoseConfig =
        serde_json::from_value(v["pose"].take()).map_err(|e| AppError::Config {
            key: "--set".into(),
            detail: e.to_string(),
        })?;
    // Choosing how registration starts while it is off would silently run the network alone.
    let sets_init = sets.iter().any(|s| {
        s.trim()
            .trim_start_matches("pose.")
            .starts_with("icp_init=")
    });
    if sets_init && !out.icp {
        return Err(AppError::Config {
            key: "--set pose.icp_init".into(),
            detail: "chooses how registration starts, but registration is off (pose.icp = false): \
                     add --set pose.icp=true"
                .into(),
        });
    }
    Ok(out)
}

fn pose_keys(pose: &PoseConfig) -> Vec<String> {
    match serde_json::to_value(pose) {
        Ok(serde_json::Value::Object(m)) => m.keys().map(|k| format!("pose.{k}")).collect(),
        _ => Vec::new(),
    }
}

fn finite(v: f64) -> Option<f64> {
    v.is_finite().then_some(v)
}

fn finite_mm(v: f64) -> Option<f64> {
    v.is_finite().then_some(v * 1000.0)
}

/// The default output folder of an evaluation: `eval-<dataset>` in the current folder.
pub fn default_out(dataset: &DatasetArg) -> PathBuf {
    match dataset {
        DatasetArg::Named(n) => PathBuf::from(format!("eval-{n}")),
        DatasetArg::Bop(d) => PathBuf::from(format!(
            "eval-{}",
            d.file_name()
                .map(|n| n.to_string_lossy().into_owned())
                .unwrap_or_else(|| "bop".into())
        )),
    }
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;

    #[test]
    fn dataset_names_parse() {
        assert_eq!(
            DatasetArg::parse("occ-linemod").unwrap().bop_name(),
            Some("lmo")
        );
        assert_eq!(
            DatasetArg::parse("lmo").unwrap(),
            DatasetArg::parse("occ-linemod").unwrap(),
            "lmo is the README's alias of occ-linemod"
        );
        assert_eq!(
            DatasetArg::parse("bop:/x/y").unwrap(),
            DatasetArg::Bop(PathBuf::from("/x/y"))
        );
        assert!(DatasetArg::parse("coco")
            .unwrap_err()
            .to_string()
            .contains("--dataset"));
    }

    /// bop_toolkit's target selection: of repeated instances, the `inst_count` most visible.
    #[test]
    fn targets_take_the_most_visible_repeated_instances() {
        let root = std::env::temp_dir().join(format!("bipose-targets-{}", std::process::id()));
        let scene = root.join("test/000001");
        std::fs::create_dir_all(&scene).unwrap();
        std::fs::create_dir_all(root.join("models")).unwrap();
        let w = |p: PathBuf, v: serde_json::Value| std::fs::write(p, v.to_string()).unwrap();
        w(
            root.join("camera.json"),
            serde_json::json!({"cx": 320.0, "cy": 240.0, "fx": 500.0, "fy": 500.0,
                               "width": 640, "height": 480, "depth_scale": 1.0}),
        );
        w(
            root.join("models/models_info.json"),
            serde_json::json!({"1": {"diameter": 100.0, "min_x": -50.0, "min_y": -50.0,
                "min_z": -50.0, "size_x": 100.0, "size_y": 100.0, "size_z": 100.0}}),
        );
        let gt = |z: f64| {
            serde_json::json!({"cam_R_m2c": [1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0],
                               "cam_t_m2c": [0.0, 0.0, z], "obj_id": 1})
        };
        w(
            scene.join("scene_gt.json"),
            serde_json::json!({"0": [gt(900.0), gt(1000.0), gt(1100.0), gt(1200.0)],
                               "1": [gt(800.0)]}),
        );
        let info = |vf: f64| {
            serde_json::json!({"bbox_obj": [0, 0, 10, 10], "bbox_visib": [0, 0, 10, 10],
                "px_count_all": 100, "px_count_valid": 100, "px_count_visib": 100,
                "visib_fract": vf})
        };
        w(
            scene.join("scene_gt_info.json"),
            serde_json::json!({"0": [info(0.2), info(0.9), info(0.5), info(0.9)],
                               "1": [info(0.1)]}),
        );
        let cam = serde_json::json!({"cam_K": [500.0, 0.0, 320.0, 0.0, 500.0, 240.0, 0.0, 0.0, 1.0],
                                     "depth_scale": 1.0});
        w(
            scene.join("scene_camera.json"),
            serde_json::json!({"0": cam.clone(), "1": cam}),
        );
        w(
            root.join(TARGETS_BOP19),
            serde_json::json!([{"im_id": 0, "inst_count": 2, "obj_id": 1, "scene_id": 1},
                               {"im_id": 1, "inst_count": 1, "obj_id": 1, "scene_id": 1}]),
        );
        let ds = BopDataset::open(&root).unwrap();
        let (insts, used) = gt_instances(&ds, "test", false).unwrap();
        assert!(used);
        let picked: Vec<(u32, u32)> = insts.iter().map(|i| (i.im_id, i.gt_idx)).collect();
        // Image 0: visib 0.9 (GT 1) and 0.9 (GT 3, the tie keeps GT order), not the first two.
        assert_eq!(picked, vec![(0, 1), (0, 3), (1, 0)]);
        let (all, used) = gt_instances(&ds, "test", true).unwrap();
        assert!(!used && all.len() == 5);
        std::fs::remove_dir_all(&root).ok();
    }

    #[test]
    fn setting_icp_init_with_registration_off_is_refused() {
        let mut pose = bipose_model::ModelConfig::tiny().pose;
        pose.icp = false;
        let e = edit_pose_config(&pose, &["pose.icp_init=centroid".into()]).unwrap_err();
        assert!(e.to_string().contains("pose.icp=true"), "{e}");
        let ok = edit_pose_config(
            &pose,
            &["pose.icp=true".into(), "pose.icp_init=seeded".into()],
        )
        .unwrap();
        assert!(ok.icp && ok.icp_init == bipose_model::config::IcpInit::Seeded);
        // Turning registration off on a checkpoint that registers from seeds is fine.
        pose.icp = true;
        pose.icp_init = bipose_model::config::IcpInit::Seeded;
        assert!(
            !edit_pose_config(&pose, &["pose.icp=false".into()])
                .unwrap()
                .icp
        );
    }

    #[test]
    fn pose_sets_change_only_the_pose_step() {
        let base = bipose_model::config::ModelConfig::tiny().pose;
        let sets = ["pose.fusion=cluster".to_string(), "icp=true".to_string()];
        let p = edit_pose_config(&base, &sets).unwrap();
        assert_eq!(p.fusion, bipose_pose::Fusion::Cluster { angle_deg: 10.0 });
        assert!(p.icp && !base.icp);
        assert_eq!(p.num_fps, base.num_fps);
        let e = edit_pose_config(&base, &["pose.widths=3".to_string()])
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("pose.widths") && e.contains("pose.fusion"),
            "{e}"
        );
        let e = edit_pose_config(&base, &["pose.fusion=blend".to_string()])
            .unwrap_err()
            .to_string();
        assert!(e.contains("blend"), "{e}");
    }
}
