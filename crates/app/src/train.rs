//! `bipose train`: a run config → a trained network in a run folder ([`crate::run_dir`]).
//!
//! One epoch = `samples_per_epoch` samples in batches of `accumulate` (the model config's
//! effective batch); each batch is one [`bipose_model::train_step()`] (losses and gradients summed over the
//! samples, BiCo-Net) and one Adam step with the step schedule
//! `lr(e) = lr · f_k`, `(e_k, f_k)` the last milestone with `e_k ≤ e` (`bipose_tensor::StepSchedule`).
//! After each epoch the validation samples are run through [`bipose_model::Estimator`] (without
//! registration) and scored with ADD(-S) < 0.1·diameter, with the per-branch diagnostics of
//! [`crate::diagnostics`] (in `metrics.jsonl` and printed) and `learning_curve.png` redrawn
//! ([`crate::learning_curve`]); the checkpoint goes to `last/`, and to `best/` when the validation
//! score is the best so far (ties: the later epoch). `train.warmup_steps` ramps the learning rate
//! linearly over the first steps.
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

use crate::dataset::{resolve_root, sample_seed, Source};
use crate::diagnostics::{sample_diagnostics, SampleDiagnostics, ValDiagnostics};
use crate::error::{AppError, AppResult};
use crate::run_config::RunConfig;
use crate::run_dir::{
    load_checkpoint, read_json, write_json, EpochRecord, RunDir, TrainState, BEST, LAST,
};
use crate::run_lock::RunLock;
use bipose_data::{DataError, ObjectModel, Sample};
use bipose_model::checkpoint::{self, PartialEpoch};
use bipose_model::config::ModelConfig;
use bipose_model::error::ModelError;
use bipose_model::estimate::Estimator;
use bipose_model::losses::LossBreakdown;
use bipose_model::network::{ModelCache, ModelInput, Network};
use bipose_model::train_step::{train_step, TrainItem};
use bipose_tensor::{seeded_rng, Adam, AdamConfig, ParamStore};
use rand::seq::SliceRandom;
use rayon::prelude::*;
use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::Instant;

/// Tracks optimiser steps whose loss or gradient is not finite: each one is skipped; after
/// `max_in_a_row` of them in a row the run stops (a diverging run must not write NaN weights).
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
    /// Raised (by the CLI's Ctrl-C handler) to stop after the running optimiser step: `last/`
    /// is then written with the position inside the epoch, and `--resume` continues from there.
    /// The library never installs signal handlers itself.
    pub stop: Option<Arc<AtomicBool>>,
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
    /// The synthetic test set is being rendered (the first run of a synthetic config; a status
    /// line says what and where first): `(done, total)` frames.
    Rendering(usize, usize),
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
    /// `Some` when [`TrainOptions::stop`] ended the run early (`last/` holds where it stopped).
    pub interrupted: Option<Interruption>,
}

/// What the validation of one epoch gives.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Validation {
    /// ADD(-S) < 0.1d of the fused pose, percent.
    pub ad_pct: f64,
    /// Mean ADD(-S), mm.
    pub ad_mean_mm: f64,
    /// The per-branch diagnostics ([`crate::diagnostics`]).
    pub diag: ValDiagnostics,
}

/// Validation of `n` samples: ADD(-S) < 0.1d and mean ADD(-S) of the fused pose, and the
/// per-branch diagnostics ([`crate::diagnostics`]).
pub fn validate_network(
    net: &Network,
    store: &ParamStore,
    source: &Source,
    seed: u64,
    n: usize,
    progress: &mut dyn FnMut(&TrainEvent),
) -> AppResult<Option<Validation>> {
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
    // Validation scores the network's pose: no registration, whatever `pose.icp` says.
    let estimator = Estimator {
        net,
        store,
        register: false,
    };
    let mut hits = 0usize;
    let mut sum = 0.0;
    let mut scored = 0usize;
    let mut diags = Vec::new();
    let chunk = rayon::current_num_threads().max(1) * 2;
    let mut k0 = 0;
    while k0 < n {
        let ks: Vec<usize> = (k0..(k0 + chunk).min(n)).collect();
        type One = Option<(f64, f64, Option<SampleDiagnostics>)>;
        let res: Vec<AppResult<One>> = ks
            .par_iter()
            .map(|&k| {
                let s = match source.val_sample(seed, k) {
                    Ok(s) => s,
                    Err(AppError::Data(DataError::EmptyMask { .. })) => return Ok(None),
                    Err(e) => return Err(e),
                };
                let m = &source.models[&s.obj_id];
                let gt = s.gt.ok_or_else(|| AppError::Input {
                    what: "validation".into(),
                    detail: "sample without GT".into(),
                })?;
                let inf = match estimator.estimate(&s, m, &caches[&s.obj_id], None) {
                    Ok(e) => e.network,
                    Err(_) => return Ok(Some((f64::INFINITY, s.diameter, None))),
                };
                let d = bipose_metrics::ad(&inf.pose, &gt, &m.eval_points, m.symmetric);
                let diag = sample_diagnostics(&net.cfg, &inf, &s, m, &gt);
                Ok(Some((d, m.diameter, Some(diag))))
            })
            .collect();
        for r in res {
            if let Some((d, diam, diag)) = r? {
                scored += 1;
                if d < 0.1 * diam {
                    hits += 1;
                }
                if d.is_finite() {
                    sum += d;
                }
                diags.push(diag.unwrap_or_else(|| SampleDiagnostics {
                    hit: [Some(false); 4],
                    ..Default::default()
                }));
            }
        }
        k0 += ks.len();
        progress(&TrainEvent::Validating(k0, n));
    }
    if scored == 0 {
        return Ok(None);
    }
    Ok(Some(Validation {
        ad_pct: 100.0 * hits as f64 / scored as f64,
        ad_mean_mm: 1000.0 * sum / scored as f64,
        diag: ValDiagnostics::aggregate(&diags),
    }))
}

fn is_skippable(e: &AppError) -> bool {
    matches!(e, AppError::Data(DataError::EmptyMask { .. }))
}

/// Where an interrupted run stopped ([`TrainReport::interrupted`]).
#[derive(Debug, Clone, PartialEq)]
pub struct Interruption {
    /// The epoch (0-based) that was running, or the next one when the stop came between epochs.
    pub epoch: usize,
    /// Samples of that epoch done (0 between epochs).
    pub samples_done: usize,
    /// Samples in the epoch.
    pub samples: usize,
    /// Optimiser steps taken in total.
    pub global_step: u64,
}

impl TrainReport {
    /// The command that continues this run: `bipose train --resume <run dir>`.
    pub fn resume_command(&self) -> String {
        format!("bipose train --resume {}", self.run_dir.display())
    }
}

/// Everything one invocation trains with: the config, the data, the network and optimiser,
/// and the counters that go into the checkpoint.
struct Trainer {
    cfg: RunConfig,
    run: RunDir,
    source: Source,
    net: Network,
    store: ParamStore,
    adam: Adam,
    state: TrainState,
    objects: Vec<ObjectModel>,
    /// Samples per epoch.
    per_epoch: usize,
    /// Samples per optimiser step.
    batch: usize,
    /// Training samples from the start of the run to the end of the last finished epoch.
    samples_total: u64,
    guard: BadStepGuard,
    /// The next batch's samples, made while the previous step ran: `(epoch, first sample
    /// index, samples)`.
    prefetched: Option<(usize, usize, Vec<AppResult<Sample>>)>,
}

/// How [`Trainer::train_epoch`] ended.
enum EpochEnd {
    /// Every sample of the epoch was seen.
    Finished(PartialEpoch),
    /// The stop flag was raised; the epoch stopped after the step that was running.
    Interrupted(PartialEpoch),
}

/// The config of a resumed run: `RUN/run_config.json`, with `--config` (which may change
/// only `train.epochs`) and the `--set` assignments applied.
fn resumed_config(opts: &TrainOptions, run: &RunDir) -> AppResult<RunConfig> {
    let p = run.run_config_path();
    if !p.is_file() {
        return Err(AppError::Input {
            what: "--resume".into(),
            detail: format!(
                "{} has no {}",
                opts.run_dir.display(),
                crate::run_dir::RUN_CONFIG_FILE
            ),
        });
    }
    let saved: RunConfig = read_json(&p)?;
    let mut v = serde_json::to_value(&saved).map_err(|e| AppError::Json {
        path: p.clone(),
        detail: e.to_string(),
    })?;
    if let Some(c) = &opts.config {
        // An explicit config on resume must be the run's own config, except for the schedule length.
        let mut a = c.clone();
        a.train.epochs = saved.train.epochs;
        if a != saved {
            return Err(AppError::Config {
                key: "--config".into(),
                detail: format!(
                    "differs from the run's {} (resume with the same config, or without --config)",
                    p.display()
                ),
            });
        }
        v["train"]["epochs"] = serde_json::json!(c.train.epochs);
    }
    crate::overrides::parse_with_sets(v, &opts.resume_sets, |v| RunConfig::from_value(v, &p))
}

/// The config of a new run (`--config`); the run folder must not hold a run yet.
fn new_config(opts: &TrainOptions, run: &RunDir) -> AppResult<RunConfig> {
    let c = opts.config.clone().ok_or_else(|| AppError::Input {
        what: "--config".into(),
        detail: "needed unless --resume".into(),
    })?;
    if run.checkpoint(LAST).exists() {
        return Err(AppError::Input {
            what: "--out".into(),
            detail: format!(
                "{} already holds a run (use --resume to continue it, or another --out)",
                opts.run_dir.display()
            ),
        });
    }
    Ok(c)
}

/// Opens the dataset of `cfg` (root from `--root`, `$BIPOSE_DATA` or the config).
fn open_source(
    cfg: &RunConfig,
    opts: &TrainOptions,
    progress: &mut dyn FnMut(&TrainEvent),
) -> AppResult<Source> {
    let root = resolve_root(&cfg.dataset, opts.root.as_deref())?;
    let pre_cfg = cfg.model_config(&[])?;
    progress(&TrainEvent::Status(format!(
        "dataset {} at {}",
        cfg.dataset.name,
        root.display()
    )));
    if let Some(sc) = crate::dataset::pending_synth_test_set(&cfg.dataset, &root) {
        progress(&TrainEvent::Status(
            crate::dataset::describe_synth_test_set(&sc, &root),
        ));
        let t0 = Instant::now();
        crate::dataset::render_synth_test_set(&sc, &root, &mut |d, t| {
            progress(&TrainEvent::Rendering(d, t));
        })?;
        progress(&TrainEvent::Status(format!(
            "rendered the test set in {:.1} s",
            t0.elapsed().as_secs_f64()
        )));
    }
    let mut src = Source::open(
        &cfg.dataset,
        &root,
        pre_cfg.n_points,
        pre_cfg.crop_size,
        &|d, t| {
            let _ = (d, t);
        },
    )?;
    src.pre.depth_filter = pre_cfg.depth_filter;
    if let (Some((n, share)), Some(m)) = (src.real_mix(), &cfg.dataset.real_mix) {
        progress(&TrainEvent::Status(format!(
            "mixing in {n} real training instances of {} ({:.0} % of the samples)",
            m.root.display(),
            100.0 * share
        )));
    }
    Ok(src)
}

/// Network config fields that `--resume --set model.…` may change: they say how the weights are
/// trained, how poses are made from the outputs and at which resolution the colour crop is
/// taken (the colour CNN is convolutional with bilinear upsampling, so its weights apply at any
/// crop size that is a multiple of 8), not what the weights are.
const RESUMABLE_CHANGES: [&str; 3] = ["crop_size", "loss", "pose"];

/// The top-level fields in which two network configs differ (as written in `config.json`).
fn network_config_changes(a: &ModelConfig, b: &ModelConfig) -> Vec<String> {
    let (Ok(serde_json::Value::Object(a)), Ok(serde_json::Value::Object(b))) =
        (serde_json::to_value(a), serde_json::to_value(b))
    else {
        return if a == b {
            Vec::new()
        } else {
            vec!["the config".into()]
        };
    };
    let mut keys: Vec<&String> = a.keys().chain(b.keys()).collect();
    keys.sort();
    keys.dedup();
    keys.into_iter()
        .filter(|k| a.get(*k) != b.get(*k))
        .cloned()
        .collect()
}

/// Replaces the fresh network, optimiser and counters with those of `RUN/last/`, checks that
/// the checkpoint belongs to `mcfg`, drops the metrics lines after the checkpoint and rewrites
/// the run config (which `--set` may have changed).
fn resume_from_last(
    run: &RunDir,
    cfg: &RunConfig,
    mcfg: &ModelConfig,
    adam: &mut Adam,
    progress: &mut dyn FnMut(&TrainEvent),
) -> AppResult<(Network, ParamStore, TrainState)> {
    let last = run.checkpoint(LAST);
    let mut ck = load_checkpoint(&last)?;
    let differs = network_config_changes(&ck.net.cfg, mcfg);
    if differs
        .iter()
        .any(|k| !RESUMABLE_CHANGES.contains(&k.as_str()))
    {
        return Err(AppError::Checkpoint {
            path: last,
            expected: format!("network config `{}` of the run config", mcfg.name),
            got: format!(
                "one that differs in {} (only {} may change on resume)",
                differs.join(", "),
                RESUMABLE_CHANGES.join(" and ")
            ),
        });
    }
    // The losses, the pose step and the crop size may change (fine-tuning with another loss or
    // at another colour resolution); the weights mean the same.
    ck.net.cfg = mcfg.clone();
    if !bipose_model::checkpoint::load_optimizer(&ck.dir, &ck.store, adam)? {
        return Err(AppError::Checkpoint {
            path: ck.dir.clone(),
            expected: "optimizer.safetensors".into(),
            got: "none".into(),
        });
    }
    let state = ck.state.ok_or_else(|| AppError::Checkpoint {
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
    write_json(&run.run_config_path(), cfg)?;
    // Counted from 1, as every console line counts epochs (metrics.jsonl's `epoch` is the
    // 0-based index).
    progress(&TrainEvent::Status(match &state.partial_epoch {
        None => format!(
            "resuming after {} of {} epochs (step {})",
            state.epochs_done, cfg.train.epochs, state.global_step
        ),
        Some(p) => format!(
            "resuming epoch {}/{} at sample {} (step {}; interrupted there)",
            state.epochs_done + 1,
            cfg.train.epochs,
            p.next_sample,
            state.global_step
        ),
    }));
    Ok((ck.net, ck.store, state))
}

impl Trainer {
    /// Reads the config, opens the dataset, builds the network from the seed, and on
    /// `--resume` loads `last/`; a new run writes its config and an empty metrics log.
    fn open(
        opts: &TrainOptions,
        run: RunDir,
        progress: &mut dyn FnMut(&TrainEvent),
    ) -> AppResult<Self> {
        let cfg = if opts.resume {
            resumed_config(opts, &run)?
        } else {
            new_config(opts, &run)?
        };
        let source = open_source(&cfg, opts, progress)?;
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
            partial_epoch: None,
        };
        if opts.resume {
            (net, store, state) = resume_from_last(&run, &cfg, &mcfg, &mut adam, progress)?;
        } else {
            write_json(&run.run_config_path(), &cfg)?;
            run.write_metrics(&[])?;
        }
        let objects = source
            .obj_ids
            .iter()
            .map(|o| source.models[o].clone())
            .collect();
        let per_epoch = if cfg.train.samples_per_epoch > 0 {
            cfg.train.samples_per_epoch
        } else {
            source.train_len().unwrap_or(0)
        };
        let samples_total = run.read_metrics()?.iter().map(|r| r.samples as u64).sum();
        let mut guard = BadStepGuard::new(cfg.train.max_bad_steps);
        if let Some(p) = &state.partial_epoch {
            guard.streak = p.bad_streak;
        }
        Ok(Self {
            batch: mcfg.accumulate.max(1),
            cfg,
            run,
            source,
            net,
            store,
            adam,
            state,
            objects,
            per_epoch,
            samples_total,
            guard,
            prefetched: None,
        })
    }

    /// The samples of the batch that starts at sample `k0` of `epoch` (made on the rayon pool).
    fn make_batch(&self, epoch: usize, k0: usize, order: &[usize]) -> Vec<AppResult<Sample>> {
        let (seed, per_epoch) = (self.cfg.train.seed, self.per_epoch);
        let ks: Vec<usize> = (k0..(k0 + self.batch).min(per_epoch)).collect();
        ks.par_iter()
            .map(|&k| self.source.train_sample(seed, epoch, k, per_epoch, order))
            .collect()
    }

    /// Trains epoch `epoch` from `progress_in` (all zero, or where an interrupted invocation
    /// stopped) to its end, or until `stop` is raised (checked after every optimiser step).
    fn train_epoch(
        &mut self,
        epoch: usize,
        t0: Instant,
        mut p: PartialEpoch,
        stop: Option<&AtomicBool>,
        progress: &mut dyn FnMut(&TrainEvent),
    ) -> AppResult<EpochEnd> {
        let seed = self.cfg.train.seed;
        let mut order: Vec<usize> = (0..self.source.train_len().unwrap_or(0)).collect();
        order.shuffle(&mut seeded_rng(sample_seed(seed, epoch as u64, u64::MAX)));
        while p.next_sample < self.per_epoch {
            self.train_batch(epoch, t0, &order, &mut p, progress)?;
            if stop.is_some_and(|s| s.load(Ordering::SeqCst)) && p.next_sample < self.per_epoch {
                p.bad_streak = self.guard.streak;
                p.elapsed_s += t0.elapsed().as_secs_f64();
                return Ok(EpochEnd::Interrupted(p));
            }
        }
        Ok(EpochEnd::Finished(p))
    }

    /// One batch of `batch` samples at `p.next_sample`: the samples, one [`train_step()`], the
    /// divergence guard, one Adam step; updates the epoch's running sums in `p`.
    fn train_batch(
        &mut self,
        epoch: usize,
        t0: Instant,
        order: &[usize],
        p: &mut PartialEpoch,
        progress: &mut dyn FnMut(&TrainEvent),
    ) -> AppResult<()> {
        let per_epoch = self.per_epoch;
        let k0 = p.next_sample;
        let n_batch = (k0 + self.batch).min(per_epoch) - k0;
        let made = match self.prefetched.take() {
            Some((e, k, made)) if e == epoch && k == k0 => made,
            _ => self.make_batch(epoch, k0, order),
        };
        let mut samples = Vec::with_capacity(made.len());
        for m in made {
            match m {
                Ok(s) => samples.push(s),
                Err(e) if is_skippable(&e) => p.skipped += 1,
                Err(e) => return Err(e),
            }
        }
        p.next_sample += n_batch;
        if samples.is_empty() {
            return Ok(());
        }
        let items: Vec<TrainItem<'_>> = samples
            .iter()
            .map(|s| TrainItem {
                sample: s,
                model: &self.source.models[&s.obj_id],
                symmetries: self
                    .source
                    .symmetries
                    .get(&s.obj_id)
                    .map_or(&[], |v| v.as_slice()),
            })
            .collect();
        // The next batch is made while this one trains (on another rayon thread when there is
        // one); a sample depends only on its indices, so the result is the same either way.
        let k_next = p.next_sample;
        let (step, next) = rayon::join(
            || train_step(&self.net, &self.store, &items, epoch),
            || (k_next < per_epoch).then(|| self.make_batch(epoch, k_next, order)),
        );
        self.prefetched = next.map(|made| (epoch, k_next, made));
        let (out, problem) = match step {
            Ok(out) if out.grads.is_finite() => (Some(out), None),
            Ok(_) => (None, Some("non-finite gradient".to_string())),
            Err(ModelError::Numeric { what, detail }) => {
                (None, Some(format!("non-finite {what} ({detail})")))
            }
            Err(e) => return Err(e.into()),
        };
        match self.guard.check(self.state.global_step, problem) {
            StepVerdict::Apply => {}
            StepVerdict::Skip(msg) => {
                progress(&TrainEvent::Status(msg));
                p.bad_steps += 1;
                return Ok(());
            }
            StepVerdict::Stop(msg) => {
                return Err(AppError::Config {
                    key: "training".into(),
                    detail: msg,
                })
            }
        }
        let Some(mut out) = out else { return Ok(()) };
        if self.cfg.train.grad_clip > 0.0 {
            out.grads.clip_global_norm(self.cfg.train.grad_clip);
        }
        self.adam.step(
            &mut self.store,
            &out.grads,
            self.cfg.lr_at_step(epoch, self.state.global_step),
        )?;
        self.state.global_step += 1;
        p.loss_sum = p.loss_sum.add(&out.total());
        p.seen += samples.len();
        let mean = mean_loss(p);
        progress(&TrainEvent::Step {
            done: p.next_sample,
            total: per_epoch,
            samples_per_s: p.next_sample as f64
                / (p.elapsed_s + t0.elapsed().as_secs_f64()).max(1e-9),
            mean,
        });
        Ok(())
    }

    /// The end of epoch `epoch`: validation, the [`EpochRecord`], `last/` (and `best/` when the
    /// validation score is the best so far), the metrics line and the learning curve.
    fn finish_epoch(
        &mut self,
        epoch: usize,
        lr: f32,
        t0: Instant,
        p: &PartialEpoch,
        progress: &mut dyn FnMut(&TrainEvent),
    ) -> AppResult<EpochRecord> {
        let train_s = p.elapsed_s + t0.elapsed().as_secs_f64();
        let (seed, cfg) = (self.cfg.train.seed, &self.cfg);
        let val = validate_network(
            &self.net,
            &self.store,
            &self.source,
            seed,
            cfg.train.val_samples,
            progress,
        )?;
        let (seen, sum) = (p.seen, &p.loss_sum);
        let n = seen.max(1) as f64;
        self.samples_total += seen as u64;
        let tau = self
            .net
            .attention
            .as_ref()
            .and_then(|a| a.log_tau)
            .map(|id| (self.store.value(id).iter().next().copied().unwrap_or(0.0) as f64).exp());
        let rec = EpochRecord {
            epoch,
            global_step: self.state.global_step,
            lr,
            samples: seen,
            skipped: p.skipped,
            bad_steps: p.bad_steps,
            loss: sum.total as f64 / n,
            loss_pose: sum.pose as f64 / n,
            loss_s2m: sum.s2m as f64 / n,
            loss_m2s: sum.m2s as f64 / n,
            loss_att: sum.att as f64 / n,
            samples_per_s: (seen + p.skipped) as f64 / train_s.max(1e-9),
            val_ad_pct: val.as_ref().map(|v| v.ad_pct),
            val_ad_mean_mm: val.as_ref().map(|v| v.ad_mean_mm),
            seconds: p.elapsed_s + t0.elapsed().as_secs_f64(),
            samples_total: self.samples_total,
            loss_rot: sum.rot as f64 / n,
            tau,
            diag: val.as_ref().map(|v| v.diag.clone()).unwrap_or_default(),
        };
        if val.is_some() {
            progress(&TrainEvent::Status(format!(
                "epoch {}/{} ({} samples): {}",
                epoch + 1,
                self.cfg.train.epochs,
                self.samples_total,
                rec.diag.line()
            )));
        }
        self.state.epochs_done = epoch + 1;
        self.state.partial_epoch = None;
        let improved = match (val.as_ref().map(|v| v.ad_pct), self.state.best_val_ad_pct) {
            (None, _) => true,
            (Some(_), None) => true,
            (Some(v), Some(b)) => v >= b,
        };
        if improved {
            self.state.best_val_ad_pct = val.as_ref().map(|v| v.ad_pct);
            self.state.best_epoch = Some(epoch);
        }
        self.save(LAST, true)?;
        if improved {
            self.save(BEST, false)?;
        }
        self.run.append_metrics(&rec)?;
        let curve = self
            .run
            .root
            .join(crate::learning_curve::LEARNING_CURVE_FILE);
        if let Err(e) =
            crate::learning_curve::write(&curve, &self.run.read_metrics()?, &self.cfg.name)
        {
            // The picture is a convenience; a failure to draw it must not stop the run.
            progress(&TrainEvent::Status(format!(
                "learning curve not drawn: {e}"
            )));
        }
        progress(&TrainEvent::EpochEnd(rec.clone()));
        Ok(rec)
    }

    /// Writes the checkpoint `RUN/<name>/` atomically (with Adam's state when `with_optimizer`).
    fn save(&self, name: &str, with_optimizer: bool) -> AppResult<()> {
        let dir = if name == LAST {
            self.run.checkpoint(LAST)
        } else {
            self.run.root.join(name)
        };
        checkpoint::save_named(
            &dir,
            &self.net,
            &self.store,
            with_optimizer.then_some(&self.adam),
            &self.objects,
            &self.source.object_names(),
            Some(&self.state),
        )?;
        Ok(())
    }
}

/// Runs (or resumes) training; see the module doc. Holds the run folder's lock
/// ([`crate::run_lock`]) from start to return.
pub fn run(opts: &TrainOptions, progress: &mut dyn FnMut(&TrainEvent)) -> AppResult<TrainReport> {
    let start = Instant::now();
    let run = RunDir::create(&opts.run_dir)?;
    let (_lock, how) = RunLock::acquire(&run.root)?;
    if let Some(line) = how.report(&run.root.join(crate::run_lock::LOCK_FILE)) {
        progress(&TrainEvent::Status(line));
    }
    let mut t = Trainer::open(opts, run, progress)?;
    let stop = opts.stop.as_deref();
    let stopped = || stop.is_some_and(|s| s.load(Ordering::SeqCst));
    let schedule = t.cfg.schedule();
    let mut records = Vec::new();
    let mut interrupted = None;
    let mut ran = 0usize;
    for epoch in t.state.epochs_done..t.cfg.train.epochs {
        if opts.stop_after.is_some_and(|s| ran >= s) {
            break;
        }
        if stopped() {
            interrupted = Some(Interruption {
                epoch,
                samples_done: 0,
                samples: t.per_epoch,
                global_step: t.state.global_step,
            });
            break;
        }
        let t0 = Instant::now();
        let lr = schedule.lr_at(epoch);
        progress(&TrainEvent::EpochStart {
            epoch,
            epochs: t.cfg.train.epochs,
            samples: t.per_epoch,
            lr,
        });
        let from = t.state.partial_epoch.take().unwrap_or_default();
        match t.train_epoch(epoch, t0, from, stop, progress)? {
            EpochEnd::Finished(p) => {
                records.push(t.finish_epoch(epoch, lr, t0, &p, progress)?);
                ran += 1;
            }
            EpochEnd::Interrupted(p) => {
                interrupted = Some(Interruption {
                    epoch,
                    samples_done: p.next_sample,
                    samples: t.per_epoch,
                    global_step: t.state.global_step,
                });
                t.state.partial_epoch = Some(p);
                t.save(LAST, true)?;
                break;
            }
        }
    }
    Ok(TrainReport {
        run_dir: opts.run_dir.clone(),
        epochs_done: t.state.epochs_done,
        global_step: t.state.global_step,
        best_val_ad_pct: t.state.best_val_ad_pct,
        records,
        seconds: start.elapsed().as_secs_f64(),
        interrupted,
    })
}

/// The epoch's mean loss so far: its running sums over the samples seen (at least one).
fn mean_loss(p: &PartialEpoch) -> LossBreakdown {
    let n = p.seen.max(1) as f32;
    let sum = &p.loss_sum;
    LossBreakdown {
        total: sum.total / n,
        pose: sum.pose / n,
        s2m: sum.s2m / n,
        m2s: sum.m2s / n,
        att: sum.att / n,
        rot: sum.rot / n,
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

#[cfg(test)]
mod resume_tests {
    use super::{network_config_changes, RESUMABLE_CHANGES};
    use bipose_model::config::{ModelConfig, SymmetricTargets};

    #[test]
    fn a_resume_may_change_the_loss_pose_step_and_crop_but_not_the_network() {
        let a = ModelConfig::tiny();
        assert!(network_config_changes(&a, &a).is_empty());
        let mut b = a.clone();
        b.loss.symmetric_targets = SymmetricTargets::NearestSymmetry;
        b.pose.icp_accept = 0.6;
        assert_eq!(network_config_changes(&a, &b), vec!["loss", "pose"]);
        assert!(network_config_changes(&a, &b)
            .iter()
            .all(|k| RESUMABLE_CHANGES.contains(&k.as_str())));
        b.n_points += 1;
        assert_eq!(
            network_config_changes(&a, &b),
            vec!["loss", "n_points", "pose"]
        );
        // A finer colour crop keeps the weights' shapes: resumable.
        let mut c = a.clone();
        c.crop_size = 2 * a.crop_size;
        assert_eq!(network_config_changes(&a, &c), vec!["crop_size"]);
        assert!(RESUMABLE_CHANGES.contains(&"crop_size"));
    }
}
