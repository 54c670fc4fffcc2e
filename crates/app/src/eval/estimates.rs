//! Producing the estimates of an evaluation from a checkpoint: the network (and registration)
//! on every scored instance, `results.csv`, `seeds.json` and the instances without an estimate.

use super::{edit_pose_config, EvalEvent, EvalInstance, EvalOptions};
use crate::dataset::{preprocess_config, real_samples, MODEL_SEED};
use crate::error::{AppError, AppResult};
use crate::masks::MaskProvider;
use crate::run_dir::{load_checkpoint, write_json, LoadedCheckpoint};
use bipose_data::{DataError, DatasetSource, InstanceRef, ObjectModel, PreprocessConfig};
use bipose_metrics::csv::{write_bop_csv, BopEstimate};
use bipose_model::estimate::Estimator;
use bipose_model::network::{ModelCache, ModelInput};
use rayon::prelude::*;
use serde::Serialize;
use std::collections::{BTreeMap, BTreeSet, HashMap};
use std::path::PathBuf;
use std::time::Instant;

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

/// One instance's estimate with its seconds and what registration did.
type Estimated = (InstanceRef, BopEstimate, f64, Registered);

/// One instance's estimate (with its seconds and what registration did) or why there is none.
type InstanceOutcome = Result<Estimated, NoEstimate>;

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
pub(super) struct Estimates {
    pub(super) list: Vec<BopEstimate>,
    pub(super) ms_per_instance: Option<f64>,
    pub(super) registration_ms: Option<f64>,
    pub(super) seeds: Vec<SeedRecord>,
    pub(super) no_estimates: Vec<NoEstimate>,
    pub(super) files: Vec<PathBuf>,
}

/// Step 3 (checkpoint mode): the network's estimates of `insts` (restricted to the
/// checkpoint's objects and `--limit`), written to `results.csv`.
pub(super) fn checkpoint_estimates(
    opts: &EvalOptions,
    src: &DatasetSource,
    insts: &mut Vec<EvalInstance>,
    progress: &mut dyn FnMut(&EvalEvent),
) -> AppResult<Estimates> {
    let (ck, use_icp) = load_eval_checkpoint(opts)?;
    restrict_to_checkpoint(opts, src, &ck, insts, progress)?;
    let setup = EstimateSetup::new(opts, src, &ck, insts, use_icp)?;
    let (out, no_estimates) = estimate_all(&setup, insts, progress)?;
    finish_estimates(opts, out, no_estimates, use_icp)
}

/// The checkpoint of `--checkpoint` with the `--set pose.KEY=VALUE` edits applied and checked,
/// and whether registration runs (`--icp` or the checkpoint's `pose.icp`); writes
/// `eval_config.json`.
fn load_eval_checkpoint(opts: &EvalOptions) -> AppResult<(LoadedCheckpoint, bool)> {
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
    Ok((ck, use_icp))
}

/// Keeps the instances of objects the checkpoint knows (announcing the others), then the first
/// `--limit`, and checks each scored object against the dataset's.
fn restrict_to_checkpoint(
    opts: &EvalOptions,
    src: &DatasetSource,
    ck: &LoadedCheckpoint,
    insts: &mut Vec<EvalInstance>,
    progress: &mut dyn FnMut(&EvalEvent),
) -> AppResult<()> {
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
        crate::dataset::check_dataset_object(ck, src, o)?;
    }
    Ok(())
}

/// What estimating one instance needs, built once per evaluation: the estimator, the model
/// caches of the checkpoint's objects, the preprocessing configs and the fine ICP models.
struct EstimateSetup<'a> {
    ck: &'a LoadedCheckpoint,
    src: &'a DatasetSource,
    estimator: Estimator<'a>,
    caches: HashMap<u32, ModelCache>,
    pre: PreprocessConfig,
    /// The fine ICP stage's preprocessing (`pose.icp_points`), when it runs.
    fine_pre: Option<PreprocessConfig>,
    fine_models: HashMap<u32, ObjectModel>,
    masks: Option<&'a dyn MaskProvider>,
}

impl<'a> EstimateSetup<'a> {
    /// Builds the model caches and preprocessing of `ck` for the scored `insts`.
    fn new(
        opts: &'a EvalOptions,
        src: &'a DatasetSource,
        ck: &'a LoadedCheckpoint,
        insts: &[EvalInstance],
        use_icp: bool,
    ) -> AppResult<Self> {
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
        Ok(Self {
            ck,
            src,
            estimator: Estimator {
                net,
                store,
                register: use_icp,
            },
            caches,
            pre,
            fine_pre,
            fine_models,
            masks: opts.data.masks.as_deref(),
        })
    }

    /// The estimate of one instance, or why there is none (no detection, an empty mask, a
    /// failed estimate); `Err` only for errors that stop the evaluation.
    fn estimate_one(&self, ei: &EvalInstance) -> AppResult<InstanceOutcome> {
        let inst = &ei.key;
        let t0 = Instant::now();
        let seed = crate::dataset::sample_seed(
            0,
            inst.scene_id as u64,
            ((inst.im_id as u64) << 16) | inst.gt_idx as u64,
        );
        let raw = self.src.load_instance(&ei.id)?;
        let mask = match self.masks {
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
        let (s, fine_s) = match real_samples(&raw, mask, &self.pre, self.fine_pre.as_ref(), seed) {
            Ok(s) => s,
            Err(e @ AppError::Data(DataError::EmptyMask { .. })) => {
                return Ok(Err(NoEstimate::new(inst, &e)))
            }
            Err(e) => return Err(e),
        };
        let m = &self.ck.objects[&inst.obj_id];
        let fine = fine_s.as_ref().zip(self.fine_models.get(&inst.obj_id));
        let est = match self
            .estimator
            .estimate(&s, m, &self.caches[&inst.obj_id], fine)
        {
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
    }
}

/// Estimates every instance, 16 at a time in parallel, announcing each instance without an
/// estimate and the progress after each chunk.
fn estimate_all(
    setup: &EstimateSetup<'_>,
    insts: &[EvalInstance],
    progress: &mut dyn FnMut(&EvalEvent),
) -> AppResult<(Vec<Estimated>, Vec<NoEstimate>)> {
    let mut no_estimates: Vec<NoEstimate> = Vec::new();
    let total = insts.len();
    let mut done = 0usize;
    let mut out: Vec<Estimated> = Vec::new();
    for chunk in insts.chunks(16) {
        let part: Vec<AppResult<InstanceOutcome>> =
            chunk.par_iter().map(|ei| setup.estimate_one(ei)).collect();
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
    Ok((out, no_estimates))
}

/// The timings and seed records of the estimates, the estimates with BOP's per-image times,
/// written to `results.csv` (and `seeds.json` with seeded registration).
fn finish_estimates(
    opts: &EvalOptions,
    out: Vec<Estimated>,
    no_estimates: Vec<NoEstimate>,
    use_icp: bool,
) -> AppResult<Estimates> {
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
