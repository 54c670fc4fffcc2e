//! `bipose train`: a run config → a trained network in a run folder ([`crate::run_dir`]).
//!
//! One epoch = `samples_per_epoch` samples in batches of `accumulate` (the model config's
//! effective batch); each batch is one [`crate::train_step()`] (losses and gradients summed over the
//! samples, BiCo-Net) and one Adam step with the step schedule
//! `lr(e) = lr · f_k`, `(e_k, f_k)` the last milestone with `e_k ≤ e` (`bipose_tensor::StepSchedule`).
//! After each epoch the validation samples are run through [`crate::infer()`] and scored with
//! ADD(-S) < 0.1·diameter; the checkpoint goes to `last/`, and to `best/` when the validation
//! score is the best so far (ties: the later epoch).
//!
//! **Resume.** Every random choice is a function of `(seed, epoch, position)`
//! ([`crate::dataset::sample_seed`]), the network is initialised from `seed`, and the checkpoint
//! holds Adam's moments and the epoch / step counters. A run stopped after epoch `e` and resumed
//! therefore computes exactly the same epochs `e+1, …` as an uninterrupted run: the final weights
//! are bit-identical.
//!
//! Run configs are JSON with unknown keys rejected; `--set a.b=v` edits the JSON before parsing
//! (`model.X` is shorthand for `model.overrides.X`), and [`RunConfig::validate`] range-checks the
//! values, naming the key.

use crate::config::ModelConfig;
use crate::dataset::{resolve_root, sample_seed, DatasetConfig, Source};
use crate::error::ModelError;
use crate::inference::infer;
use crate::losses::LossBreakdown;
use crate::network::{ModelCache, ModelInput, Network};
use crate::run_dir::{
    load_checkpoint, read_json, save_checkpoint, write_json, EpochRecord, RunDir, RunError,
    RunResult, TrainState, BEST, LAST,
};
use crate::train_step::{train_step, TrainItem};
use bipose_data::{DataError, Sample};
use bipose_tensor::{seeded_rng, Adam, AdamConfig, ParamStore, StepSchedule};
use rand::seq::SliceRandom;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};
use serde_json::Value;
use std::path::{Path, PathBuf};
use std::time::Instant;

/// The network part of a run config: a preset and JSON overrides of its fields.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ModelSpec {
    /// `paper`, `cpu` or `tiny`.
    pub preset: String,
    /// Fields of [`ModelConfig`] to replace (nested objects are merged); `object_ids` is always
    /// set from the dataset.
    #[serde(default)]
    pub overrides: serde_json::Map<String, Value>,
}

/// The training schedule.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TrainSettings {
    /// Number of epochs.
    pub epochs: usize,
    /// Samples per epoch (0 = every stored training instance once; required > 0 for a synthetic
    /// source).
    pub samples_per_epoch: usize,
    /// Validation samples scored after each epoch (0 = none; `best/` then follows `last/`).
    pub val_samples: usize,
    /// Base learning rate.
    pub lr: f32,
    /// `(first epoch, factor)` milestones of the step schedule.
    pub lr_milestones: Vec<(usize, f32)>,
    /// Clip the global gradient norm of each step to this value (0 = off).
    #[serde(default)]
    pub grad_clip: f32,
    /// Stop the run after this many optimiser steps in a row whose loss or gradient is not
    /// finite (each such step is skipped and logged; the last good checkpoint is kept).
    #[serde(default = "default_max_bad_steps")]
    pub max_bad_steps: usize,
    /// Seed of every random choice of the run.
    pub seed: u64,
}

fn default_max_bad_steps() -> usize {
    10
}

/// Tracks optimiser steps whose loss or gradient is not finite: each one is skipped; after
/// `max_in_a_row` of them in a row the run stops (W8: a diverging run must not write NaN weights).
#[derive(Debug, Clone, Default)]
pub struct BadStepGuard {
    max_in_a_row: usize,
    streak: usize,
    total: usize,
}

/// What the training loop does with a step, as decided by [`BadStepGuard::check`].
#[derive(Debug, Clone, PartialEq)]
pub enum StepVerdict {
    /// Finite loss and gradient: apply the optimiser step.
    Apply,
    /// Not finite: skip this step (the message says why), keep training.
    Skip(String),
    /// Too many bad steps in a row: stop the run with this message.
    Stop(String),
}

impl BadStepGuard {
    /// A guard that stops after `max_in_a_row` consecutive bad steps (at least 1).
    pub fn new(max_in_a_row: usize) -> Self {
        Self {
            max_in_a_row: max_in_a_row.max(1),
            streak: 0,
            total: 0,
        }
    }

    /// Bad steps so far in the run.
    pub fn total(&self) -> usize {
        self.total
    }

    /// Classifies one step: `problem` is `None` for a finite step, else what was not finite.
    pub fn check(&mut self, global_step: u64, problem: Option<String>) -> StepVerdict {
        match problem {
            None => {
                self.streak = 0;
                StepVerdict::Apply
            }
            Some(what) => {
                self.streak += 1;
                self.total += 1;
                let msg = format!(
                    "step {global_step}: {what}; step skipped ({} bad in a row, {} in the run)",
                    self.streak, self.total
                );
                if self.streak >= self.max_in_a_row {
                    StepVerdict::Stop(format!(
                        "training diverged: {} optimiser steps in a row had a non-finite loss or gradient \
                         (last: {what}); the last good checkpoint is kept (lower train.lr or set train.grad_clip, then --resume)",
                        self.streak
                    ))
                } else {
                    StepVerdict::Skip(msg)
                }
            }
        }
    }
}

/// A whole run config (`configs/*.json`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RunConfig {
    /// Name of the run config.
    pub name: String,
    /// The network.
    pub model: ModelSpec,
    /// The data.
    pub dataset: DatasetConfig,
    /// The schedule.
    pub train: TrainSettings,
}

/// Deep-merges `patch` into `base` (objects merged key by key, everything else replaced). An
/// object whose `kind` tag differs from the base's (a tagged enum such as the temperature
/// `{"kind": "learnable", "init": 1.0}`) replaces the base object whole.
pub fn merge_json(base: &mut Value, patch: &Value) {
    match (base, patch) {
        (Value::Object(b), Value::Object(p))
            if p.get("kind").is_some_and(|k| b.get("kind") != Some(k)) =>
        {
            *b = p.clone();
        }
        (Value::Object(b), Value::Object(p)) => {
            for (k, v) in p {
                match b.get_mut(k) {
                    Some(slot) => merge_json(slot, v),
                    None => {
                        b.insert(k.clone(), v.clone());
                    }
                }
            }
        }
        (b, p) => *b = p.clone(),
    }
}

/// Applies one `key.path=value` assignment (the value parsed as JSON, else taken as a string).
pub fn apply_set(root: &mut Value, assignment: &str) -> RunResult<()> {
    let (key, raw) = assignment.split_once('=').ok_or_else(|| RunError::Config {
        key: assignment.into(),
        detail: "--set expects key=value".into(),
    })?;
    let mut path: Vec<&str> = key.trim().split('.').filter(|s| !s.is_empty()).collect();
    if path.is_empty() {
        return Err(RunError::Config {
            key: assignment.into(),
            detail: "empty key".into(),
        });
    }
    if path[0] == "model" && path.len() > 1 && path[1] != "preset" && path[1] != "overrides" {
        path.insert(1, "overrides");
    }
    let value: Value =
        serde_json::from_str(raw.trim()).unwrap_or_else(|_| Value::String(raw.trim().to_string()));
    let mut cur = root;
    for (i, seg) in path.iter().enumerate() {
        let obj = match cur {
            Value::Object(o) => o,
            other => {
                return Err(RunError::Config {
                    key: key.into(),
                    detail: format!("`{}` is not an object ({other})", path[..i].join(".")),
                });
            }
        };
        if i + 1 == path.len() {
            obj.insert(seg.to_string(), value);
            return Ok(());
        }
        cur = obj
            .entry(seg.to_string())
            .or_insert_with(|| Value::Object(Default::default()));
    }
    Ok(())
}

impl RunConfig {
    /// Parses a run config from JSON text with `--set` assignments applied, and validates it.
    pub fn from_json(text: &str, path: &Path, sets: &[String]) -> RunResult<Self> {
        let mut v: Value = serde_json::from_str(text).map_err(|e| RunError::Json {
            path: path.to_path_buf(),
            detail: e.to_string(),
        })?;
        for s in sets {
            apply_set(&mut v, s)?;
        }
        if let Some(sv) = v
            .get("dataset")
            .and_then(|d| d.get("synth"))
            .filter(|s| !s.is_null())
        {
            crate::dataset::parse_synth_value(sv, path, "dataset.synth")?;
        }
        let cfg: Self = serde_json::from_value(v).map_err(|e| RunError::Json {
            path: path.to_path_buf(),
            detail: e.to_string(),
        })?;
        cfg.validate()?;
        Ok(cfg)
    }

    /// Reads a run config file (see [`Self::from_json`]).
    pub fn load(path: &Path, sets: &[String]) -> RunResult<Self> {
        let text = std::fs::read_to_string(path).map_err(crate::run_dir::io_err(path))?;
        Self::from_json(&text, path, sets)
    }

    /// Range checks; the error names the key. Also resolves the network config once.
    pub fn validate(&self) -> RunResult<()> {
        let bad = |key: &str, detail: String| {
            Err(RunError::Config {
                key: key.into(),
                detail,
            })
        };
        let t = &self.train;
        if t.epochs == 0 || t.epochs > 100_000 {
            return bad(
                "train.epochs",
                format!("must be in 1..=100000, got {}", t.epochs),
            );
        }
        if !(t.lr.is_finite() && t.lr > 0.0 && t.lr < 1.0) {
            return bad("train.lr", format!("must be in (0, 1), got {}", t.lr));
        }
        if let Some((e, f)) = t
            .lr_milestones
            .iter()
            .find(|(_, f)| !(f.is_finite() && *f > 0.0))
        {
            return bad(
                "train.lr_milestones",
                format!("factors must be positive, got ({e}, {f})"),
            );
        }
        if !(t.grad_clip.is_finite() && t.grad_clip >= 0.0) {
            return bad(
                "train.grad_clip",
                format!("must be ≥ 0, got {}", t.grad_clip),
            );
        }
        if self.dataset.kind == crate::dataset::DatasetKind::Synth && t.samples_per_epoch == 0 {
            return bad(
                "train.samples_per_epoch",
                "must be > 0 for a synthetic dataset (its stream is endless)".into(),
            );
        }
        self.dataset.validate()?;
        self.model_config(&[])?;
        Ok(())
    }

    /// The network config: the preset with the overrides merged, `object_ids` replaced by
    /// `obj_ids` when not empty, validated.
    pub fn model_config(&self, obj_ids: &[u32]) -> RunResult<ModelConfig> {
        let base = ModelConfig::preset(&self.model.preset).map_err(|e| RunError::Config {
            key: "model.preset".into(),
            detail: e.to_string(),
        })?;
        let mut v = serde_json::to_value(&base).map_err(|e| RunError::Config {
            key: "model".into(),
            detail: e.to_string(),
        })?;
        merge_json(&mut v, &Value::Object(self.model.overrides.clone()));
        if !obj_ids.is_empty() {
            v["object_ids"] = serde_json::json!(obj_ids);
        }
        ModelConfig::from_json(&v.to_string(), Path::new("model.overrides")).map_err(|e| {
            RunError::Config {
                key: "model.overrides".into(),
                detail: e.to_string(),
            }
        })
    }

    /// The step schedule.
    pub fn schedule(&self) -> StepSchedule {
        StepSchedule {
            base_lr: self.train.lr,
            milestones: self.train.lr_milestones.clone(),
        }
    }
}

/// What `bipose train` was asked to do.
#[derive(Debug, Clone)]
pub struct TrainOptions {
    /// The run config (with `--set` applied). On resume, `None` reads `RUN/run_config.json`.
    pub config: Option<RunConfig>,
    /// `--set` assignments applied on top of a resumed run's config (e.g. more epochs).
    pub resume_sets: Vec<String>,
    /// The run folder.
    pub run_dir: PathBuf,
    /// `--root`.
    pub root: Option<PathBuf>,
    /// Continue the run in `run_dir` from its `last/` checkpoint.
    pub resume: bool,
    /// Stop after this many epochs in this invocation (the run stays resumable).
    pub stop_after: Option<usize>,
}

/// Progress of a run, for the CLI's display.
#[derive(Debug, Clone)]
pub enum TrainEvent {
    /// A free-form status line.
    Status(String),
    /// An epoch starts.
    EpochStart {
        /// The epoch (0-based).
        epoch: usize,
        /// Total epochs.
        epochs: usize,
        /// Samples in the epoch.
        samples: usize,
        /// Learning rate.
        lr: f32,
    },
    /// A batch finished.
    Step {
        /// Samples done in this epoch.
        done: usize,
        /// Samples in this epoch.
        total: usize,
        /// Throughput so far in this epoch.
        samples_per_s: f64,
        /// Mean losses per sample of this epoch so far.
        mean: LossBreakdown,
    },
    /// Validation: `(done, total)` samples.
    Validating(usize, usize),
    /// An epoch finished (the record written to `metrics.jsonl`).
    EpochEnd(EpochRecord),
}

/// The outcome of a run.
#[derive(Debug, Clone)]
pub struct TrainReport {
    /// The run folder.
    pub run_dir: PathBuf,
    /// Epochs finished in total.
    pub epochs_done: usize,
    /// Optimiser steps in total.
    pub global_step: u64,
    /// The best validation ADD(-S) < 0.1d, percent.
    pub best_val_ad_pct: Option<f64>,
    /// The records of the epochs run in this invocation.
    pub records: Vec<EpochRecord>,
    /// Wall time of this invocation, seconds.
    pub seconds: f64,
}

/// Validation score: (ADD(-S) < 0.1d percent, mean ADD(-S) mm) over `n` samples.
pub fn validate_network(
    net: &Network,
    store: &ParamStore,
    source: &Source,
    seed: u64,
    n: usize,
    progress: &mut dyn FnMut(&TrainEvent),
) -> RunResult<Option<(f64, f64)>> {
    let n = source.val_len().map_or(n, |l| l.min(n));
    if n == 0 {
        return Ok(None);
    }
    let mut caches = std::collections::BTreeMap::new();
    for (&o, m) in &source.models {
        caches.insert(
            o,
            ModelCache::build(net, store, o, &ModelInput::from_object(&net.cfg, m)?)?,
        );
    }
    let mut hits = 0usize;
    let mut sum = 0.0;
    let mut scored = 0usize;
    let chunk = rayon::current_num_threads().max(1) * 2;
    let mut k0 = 0;
    while k0 < n {
        let ks: Vec<usize> = (k0..(k0 + chunk).min(n)).collect();
        let res: Vec<RunResult<Option<(f64, f64)>>> = ks
            .par_iter()
            .map(|&k| {
                let s = match source.val_sample(seed, k) {
                    Ok(s) => s,
                    Err(RunError::Data(DataError::EmptyMask { .. })) => return Ok(None),
                    Err(e) => return Err(e),
                };
                let m = &source.models[&s.obj_id];
                let gt = s.gt.ok_or_else(|| RunError::Input {
                    what: "validation".into(),
                    detail: "sample without GT".into(),
                })?;
                let est = match infer(net, store, &s, m, &caches[&s.obj_id]) {
                    Ok(i) => i.pose,
                    Err(_) => return Ok(Some((f64::INFINITY, s.diameter))),
                };
                let d = bipose_metrics::ad(&est, &gt, &m.eval_points, m.symmetric);
                Ok(Some((d, m.diameter)))
            })
            .collect();
        for r in res {
            if let Some((d, diam)) = r? {
                scored += 1;
                if d < 0.1 * diam {
                    hits += 1;
                }
                if d.is_finite() {
                    sum += d;
                }
            }
        }
        k0 += ks.len();
        progress(&TrainEvent::Validating(k0, n));
    }
    if scored == 0 {
        return Ok(None);
    }
    Ok(Some((
        100.0 * hits as f64 / scored as f64,
        1000.0 * sum / scored as f64,
    )))
}

fn is_skippable(e: &RunError) -> bool {
    matches!(e, RunError::Data(DataError::EmptyMask { .. }))
}

/// Runs (or resumes) training; see the module doc.
pub fn run(opts: &TrainOptions, progress: &mut dyn FnMut(&TrainEvent)) -> RunResult<TrainReport> {
    let start = Instant::now();
    let run = RunDir::create(&opts.run_dir)?;
    let cfg = if opts.resume {
        let p = run.run_config_path();
        if !p.is_file() {
            return Err(RunError::Input {
                what: "--resume".into(),
                detail: format!(
                    "{} has no {}",
                    opts.run_dir.display(),
                    crate::run_dir::RUN_CONFIG_FILE
                ),
            });
        }
        let saved: RunConfig = read_json(&p)?;
        let mut v = serde_json::to_value(&saved).map_err(|e| RunError::Json {
            path: p.clone(),
            detail: e.to_string(),
        })?;
        if let Some(c) = &opts.config {
            // An explicit config on resume must be the run's own config, except for the schedule length.
            let mut a = c.clone();
            a.train.epochs = saved.train.epochs;
            if a != saved {
                return Err(RunError::Config { key: "--config".into(), detail: format!("differs from the run's {} (resume with the same config, or without --config)", p.display()) });
            }
            v["train"]["epochs"] = serde_json::json!(c.train.epochs);
        }
        for s in &opts.resume_sets {
            apply_set(&mut v, s)?;
        }
        let c: RunConfig = serde_json::from_value(v).map_err(|e| RunError::Json {
            path: p.clone(),
            detail: e.to_string(),
        })?;
        c.validate()?;
        c
    } else {
        let c = opts.config.clone().ok_or_else(|| RunError::Input {
            what: "--config".into(),
            detail: "needed unless --resume".into(),
        })?;
        if run.checkpoint(LAST).exists() {
            return Err(RunError::Input {
                what: "--out".into(),
                detail: format!(
                    "{} already holds a run (use --resume to continue it, or another --out)",
                    opts.run_dir.display()
                ),
            });
        }
        c
    };
    let root = resolve_root(&cfg.dataset, opts.root.as_deref())?;
    let pre_cfg = cfg.model_config(&[])?;
    progress(&TrainEvent::Status(format!(
        "dataset {} at {}",
        cfg.dataset.name,
        root.display()
    )));
    let source = Source::open(
        &cfg.dataset,
        &root,
        pre_cfg.n_points,
        pre_cfg.crop_size,
        &|d, t| {
            let _ = (d, t);
        },
    )?;
    let mcfg = cfg.model_config(&source.obj_ids)?;
    let seed = cfg.train.seed;

    let mut store = ParamStore::new();
    let mut net = Network::new(&mcfg, &mut store, &mut seeded_rng(seed))?;
    let mut adam = Adam::new(AdamConfig {
        lr: cfg.train.lr,
        ..AdamConfig::default()
    });
    let mut state = TrainState {
        epochs_done: 0,
        global_step: 0,
        best_val_ad_pct: None,
        best_epoch: None,
        seed,
    };
    if opts.resume {
        let last = run.checkpoint(LAST);
        let ck = load_checkpoint(&last)?;
        if ck.loaded.net.cfg != mcfg {
            return Err(RunError::Checkpoint {
                path: last,
                expected: format!("network config `{}` of the run config", mcfg.name),
                got: format!("`{}` (differs)", ck.loaded.net.cfg.name),
            });
        }
        net = ck.loaded.net;
        store = ck.loaded.store;
        if !crate::checkpoint::load_optimizer(&ck.dir, &store, &mut adam)? {
            return Err(RunError::Checkpoint {
                path: ck.dir.clone(),
                expected: "optimizer.safetensors".into(),
                got: "none".into(),
            });
        }
        state = ck.state.ok_or_else(|| RunError::Checkpoint {
            path: ck.dir.clone(),
            expected: "state.json".into(),
            got: "none".into(),
        })?;
        let kept: Vec<EpochRecord> = run
            .read_metrics()?
            .into_iter()
            .filter(|r| r.epoch < state.epochs_done)
            .collect();
        run.write_metrics(&kept)?;
        write_json(&run.run_config_path(), &cfg)?;
        progress(&TrainEvent::Status(format!(
            "resuming after epoch {} (step {})",
            state.epochs_done, state.global_step
        )));
    } else {
        write_json(&run.run_config_path(), &cfg)?;
        run.write_metrics(&[])?;
    }
    let objects: Vec<_> = source
        .obj_ids
        .iter()
        .map(|o| source.models[o].clone())
        .collect();
    let per_epoch = if cfg.train.samples_per_epoch > 0 {
        cfg.train.samples_per_epoch
    } else {
        source.train_len().unwrap_or(0)
    };
    let batch = mcfg.accumulate.max(1);
    let schedule = cfg.schedule();
    let mut guard = BadStepGuard::new(cfg.train.max_bad_steps);
    let mut records = Vec::new();
    let mut ran = 0usize;
    for epoch in state.epochs_done..cfg.train.epochs {
        if opts.stop_after.is_some_and(|s| ran >= s) {
            break;
        }
        let t0 = Instant::now();
        let lr = schedule.lr_at(epoch);
        progress(&TrainEvent::EpochStart {
            epoch,
            epochs: cfg.train.epochs,
            samples: per_epoch,
            lr,
        });
        let mut order: Vec<usize> = (0..source.train_len().unwrap_or(0)).collect();
        order.shuffle(&mut seeded_rng(sample_seed(seed, epoch as u64, u64::MAX)));
        let mut sum = LossBreakdown::default();
        let (mut seen, mut skipped, mut bad_steps) = (0usize, 0usize, 0usize);
        let mut k0 = 0;
        while k0 < per_epoch {
            let ks: Vec<usize> = (k0..(k0 + batch).min(per_epoch)).collect();
            let made: Vec<RunResult<Sample>> = ks
                .par_iter()
                .map(|&k| source.train_sample(seed, epoch, k, per_epoch, &order))
                .collect();
            let mut samples = Vec::with_capacity(made.len());
            for m in made {
                match m {
                    Ok(s) => samples.push(s),
                    Err(e) if is_skippable(&e) => skipped += 1,
                    Err(e) => return Err(e),
                }
            }
            k0 += ks.len();
            if samples.is_empty() {
                continue;
            }
            let items: Vec<TrainItem<'_>> = samples
                .iter()
                .map(|s| TrainItem {
                    sample: s,
                    model: &source.models[&s.obj_id],
                    symmetries: source
                        .symmetries
                        .get(&s.obj_id)
                        .map_or(&[], |v| v.as_slice()),
                })
                .collect();
            let (out, problem) = match train_step(&net, &store, &items, epoch) {
                Ok(out) if out.grads.is_finite() => (Some(out), None),
                Ok(_) => (None, Some("non-finite gradient".to_string())),
                Err(ModelError::Numeric { what, detail }) => {
                    (None, Some(format!("non-finite {what} ({detail})")))
                }
                Err(e) => return Err(e.into()),
            };
            match guard.check(state.global_step, problem) {
                StepVerdict::Apply => {}
                StepVerdict::Skip(msg) => {
                    progress(&TrainEvent::Status(msg));
                    bad_steps += 1;
                    continue;
                }
                StepVerdict::Stop(msg) => {
                    return Err(RunError::Config {
                        key: "training".into(),
                        detail: msg,
                    })
                }
            }
            let Some(mut out) = out else { continue };
            if cfg.train.grad_clip > 0.0 {
                out.grads.clip_global_norm(cfg.train.grad_clip);
            }
            adam.step(&mut store, &out.grads, lr)?;
            state.global_step += 1;
            sum = sum.add(&out.total());
            seen += samples.len();
            let n = seen.max(1) as f32;
            let mean = LossBreakdown {
                total: sum.total / n,
                pose: sum.pose / n,
                s2m: sum.s2m / n,
                m2s: sum.m2s / n,
                att: sum.att / n,
            };
            progress(&TrainEvent::Step {
                done: k0,
                total: per_epoch,
                samples_per_s: k0 as f64 / t0.elapsed().as_secs_f64().max(1e-9),
                mean,
            });
        }
        let train_s = t0.elapsed().as_secs_f64();
        let val = validate_network(&net, &store, &source, seed, cfg.train.val_samples, progress)?;
        let n = seen.max(1) as f64;
        let rec = EpochRecord {
            epoch,
            global_step: state.global_step,
            lr,
            samples: seen,
            skipped,
            bad_steps,
            loss: sum.total as f64 / n,
            loss_pose: sum.pose as f64 / n,
            loss_s2m: sum.s2m as f64 / n,
            loss_m2s: sum.m2s as f64 / n,
            loss_att: sum.att as f64 / n,
            samples_per_s: (seen + skipped) as f64 / train_s.max(1e-9),
            val_ad_pct: val.map(|v| v.0),
            val_ad_mean_mm: val.map(|v| v.1),
            seconds: t0.elapsed().as_secs_f64(),
        };
        state.epochs_done = epoch + 1;
        let improved = match (val, state.best_val_ad_pct) {
            (None, _) => true,
            (Some(_), None) => true,
            (Some((v, _)), Some(b)) => v >= b,
        };
        if improved {
            state.best_val_ad_pct = val.map(|v| v.0);
            state.best_epoch = Some(epoch);
        }
        save_checkpoint(
            &run.checkpoint(LAST),
            &net,
            &store,
            Some(&adam),
            &objects,
            &state,
        )?;
        if improved {
            save_checkpoint(&run.root.join(BEST), &net, &store, None, &objects, &state)?;
        }
        run.append_metrics(&rec)?;
        progress(&TrainEvent::EpochEnd(rec.clone()));
        records.push(rec);
        ran += 1;
    }
    Ok(TrainReport {
        run_dir: opts.run_dir.clone(),
        epochs_done: state.epochs_done,
        global_step: state.global_step,
        best_val_ad_pct: state.best_val_ad_pct,
        records,
        seconds: start.elapsed().as_secs_f64(),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn merge_replaces_a_tagged_object_whose_kind_changes() {
        let mut base =
            serde_json::json!({"t": {"kind": "fixed", "tau": 1.0}, "k": {"a": 1, "b": 2}});
        merge_json(
            &mut base,
            &serde_json::json!({"t": {"kind": "learnable", "init": 0.5}, "k": {"b": 3}}),
        );
        assert_eq!(
            base["t"],
            serde_json::json!({"kind": "learnable", "init": 0.5})
        );
        assert_eq!(base["k"], serde_json::json!({"a": 1, "b": 3}));
        // Same kind: merged field by field.
        merge_json(
            &mut base,
            &serde_json::json!({"t": {"kind": "learnable", "init": 2.0}}),
        );
        assert_eq!(
            base["t"],
            serde_json::json!({"kind": "learnable", "init": 2.0})
        );
    }

    #[test]
    fn learnable_temperature_from_the_command_line() {
        let c = RunConfig::from_json(
            &demo_json(),
            Path::new("t.json"),
            &[r#"model.attention.map.temperature={"kind":"learnable","init":1.0}"#.to_string()],
        )
        .unwrap();
        let m = c.model_config(&[1, 2]).unwrap();
        assert!(matches!(
            m.attention.map.temperature,
            bipose_attention::Temperature::Learnable { .. }
        ));
    }

    fn demo_json() -> String {
        serde_json::json!({
            "name": "t",
            "model": {"preset": "tiny"},
            "dataset": {"name": "x", "kind": "synth", "synth": {}},
            "train": {"epochs": 2, "samples_per_epoch": 8, "val_samples": 4, "lr": 1e-3, "lr_milestones": [[0, 1.0], [1, 0.3]], "seed": 1}
        })
        .to_string()
    }

    #[test]
    fn shipped_run_configs_validate() {
        let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../configs");
        if !dir.is_dir() {
            eprintln!("skipping: {} not found", dir.display());
            return;
        }
        for name in [
            "demo",
            "synth-lm",
            "synth-lmo",
            "linemod",
            "occ-linemod",
            "ycbv",
        ] {
            let c = RunConfig::load(&dir.join(format!("{name}.json")), &[])
                .unwrap_or_else(|e| panic!("{name}: {e}"));
            assert_eq!(c.name, name);
        }
        let paper = RunConfig::load(&dir.join("linemod.json"), &[]).unwrap();
        assert_eq!(
            paper.schedule(),
            StepSchedule::paper(),
            "the real-data configs use the paper's schedule"
        );
        assert_eq!(paper.model_config(&[1]).unwrap().n_points, 1000);
    }

    #[test]
    fn set_reaches_nested_keys_and_model_overrides() {
        let c = RunConfig::from_json(
            &demo_json(),
            Path::new("t.json"),
            &[
                "train.epochs=5".into(),
                "model.n_points=64".into(),
                "model.loss.loss_points=32".into(),
            ],
        )
        .unwrap();
        assert_eq!(c.train.epochs, 5);
        let m = c.model_config(&[3, 4]).unwrap();
        assert_eq!(m.n_points, 64);
        assert_eq!(m.loss.loss_points, 32);
        assert_eq!(m.object_ids, vec![3, 4]);
        assert!((c.schedule().lr_at(1) - 3e-4).abs() < 1e-9);
    }

    #[test]
    fn unknown_and_out_of_range_keys_are_named() {
        let e = RunConfig::from_json(
            &demo_json(),
            Path::new("t.json"),
            &["train.epochz=5".into()],
        )
        .unwrap_err()
        .to_string();
        assert!(e.contains("epochz"), "{e}");
        let e = RunConfig::from_json(&demo_json(), Path::new("t.json"), &["train.lr=2".into()])
            .unwrap_err()
            .to_string();
        assert!(e.contains("train.lr"), "{e}");
        let e = RunConfig::from_json(
            &demo_json(),
            Path::new("t.json"),
            &["model.crop_size=30".into()],
        )
        .unwrap_err()
        .to_string();
        assert!(e.contains("crop_size"), "{e}");
        let e = RunConfig::from_json(
            &demo_json(),
            Path::new("t.json"),
            &["dataset.synth.test_per_objekt=3".into()],
        )
        .unwrap_err()
        .to_string();
        assert!(e.contains("dataset.synth.test_per_objekt"), "{e}");
        let e = RunConfig::from_json(
            &demo_json(),
            Path::new("t.json"),
            &["model.preset=huge".into()],
        )
        .unwrap_err()
        .to_string();
        assert!(e.contains("model.preset"), "{e}");
    }
}

#[cfg(test)]
mod bad_step_tests {
    use super::{BadStepGuard, StepVerdict};

    #[test]
    fn bad_steps_are_skipped_then_the_run_stops_after_k_in_a_row() {
        let mut g = BadStepGuard::new(3);
        assert_eq!(g.check(0, None), StepVerdict::Apply);
        assert!(matches!(
            g.check(1, Some("non-finite loss".into())),
            StepVerdict::Skip(_)
        ));
        assert!(matches!(
            g.check(1, Some("non-finite gradient".into())),
            StepVerdict::Skip(_)
        ));
        // A good step resets the streak.
        assert_eq!(g.check(1, None), StepVerdict::Apply);
        assert!(matches!(g.check(2, Some("x".into())), StepVerdict::Skip(_)));
        assert!(matches!(g.check(2, Some("x".into())), StepVerdict::Skip(_)));
        match g.check(2, Some("non-finite loss".into())) {
            StepVerdict::Stop(msg) => {
                assert!(msg.contains("3 optimiser steps in a row"), "{msg}");
                assert!(msg.contains("last good checkpoint"), "{msg}");
            }
            v => panic!("expected Stop, got {v:?}"),
        }
        assert_eq!(g.total(), 5);
    }
}
