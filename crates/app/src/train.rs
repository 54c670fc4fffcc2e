//! `bipose train`: a run config → a trained network in a run folder ([`crate::run_dir`]).
//!
//! One epoch = `samples_per_epoch` samples in batches of `accumulate` (the model config's
//! effective batch); each batch is one [`bipose_model::train_step()`] (losses and gradients summed over the
//! samples, BiCo-Net) and one Adam step with the step schedule
//! `lr(e) = lr · f_k`, `(e_k, f_k)` the last milestone with `e_k ≤ e` (`bipose_tensor::StepSchedule`).
//! After each epoch the validation samples are run through [`bipose_model::infer()`] and scored with
//! ADD(-S) < 0.1·diameter, with the per-branch diagnostics of [`crate::diagnostics`] (in
//! `metrics.jsonl` and printed) and `learning_curve.png` redrawn ([`crate::learning_curve`]); the
//! checkpoint goes to `last/`, and to `best/` when the validation score is the best so far (ties:
//! the later epoch). `train.warmup_steps` ramps the learning rate linearly over the first steps.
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
use crate::overrides::apply_set;
use crate::run_config::RunConfig;
use crate::run_dir::{
    load_checkpoint, read_json, write_json, EpochRecord, RunDir, TrainState, BEST, LAST,
};
use bipose_data::{DataError, Sample};
use bipose_model::checkpoint;
use bipose_model::error::ModelError;
use bipose_model::inference::infer;
use bipose_model::losses::LossBreakdown;
use bipose_model::network::{ModelCache, ModelInput, Network};
use bipose_model::train_step::{train_step, TrainItem};
use bipose_tensor::{seeded_rng, Adam, AdamConfig, ParamStore};
use rand::seq::SliceRandom;
use rayon::prelude::*;
use std::path::PathBuf;
use std::time::Instant;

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
                let inf = match infer(net, store, &s, m, &caches[&s.obj_id]) {
                    Ok(i) => i,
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

/// Runs (or resumes) training; see the module doc.
pub fn run(opts: &TrainOptions, progress: &mut dyn FnMut(&TrainEvent)) -> AppResult<TrainReport> {
    let start = Instant::now();
    let run = RunDir::create(&opts.run_dir)?;
    let cfg = if opts.resume {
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
                return Err(AppError::Config { key: "--config".into(), detail: format!("differs from the run's {} (resume with the same config, or without --config)", p.display()) });
            }
            v["train"]["epochs"] = serde_json::json!(c.train.epochs);
        }
        for s in &opts.resume_sets {
            apply_set(&mut v, s)?;
        }
        let c: RunConfig = serde_json::from_value(v).map_err(|e| AppError::Json {
            path: p.clone(),
            detail: e.to_string(),
        })?;
        c.validate()?;
        c
    } else {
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
        if ck.net.cfg != mcfg {
            return Err(AppError::Checkpoint {
                path: last,
                expected: format!("network config `{}` of the run config", mcfg.name),
                got: format!("`{}` (differs)", ck.net.cfg.name),
            });
        }
        net = ck.net;
        store = ck.store;
        if !bipose_model::checkpoint::load_optimizer(&ck.dir, &store, &mut adam)? {
            return Err(AppError::Checkpoint {
                path: ck.dir.clone(),
                expected: "optimizer.safetensors".into(),
                got: "none".into(),
            });
        }
        state = ck.state.ok_or_else(|| AppError::Checkpoint {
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
    let mut samples_total: u64 = run.read_metrics()?.iter().map(|r| r.samples as u64).sum();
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
            let made: Vec<AppResult<Sample>> = ks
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
                    return Err(AppError::Config {
                        key: "training".into(),
                        detail: msg,
                    })
                }
            }
            let Some(mut out) = out else { continue };
            if cfg.train.grad_clip > 0.0 {
                out.grads.clip_global_norm(cfg.train.grad_clip);
            }
            adam.step(
                &mut store,
                &out.grads,
                cfg.lr_at_step(epoch, state.global_step),
            )?;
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
                rot: sum.rot / n,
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
        samples_total += seen as u64;
        let tau = net
            .attention
            .as_ref()
            .and_then(|a| a.log_tau)
            .map(|id| (store.value(id).iter().next().copied().unwrap_or(0.0) as f64).exp());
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
            val_ad_pct: val.as_ref().map(|v| v.ad_pct),
            val_ad_mean_mm: val.as_ref().map(|v| v.ad_mean_mm),
            seconds: t0.elapsed().as_secs_f64(),
            samples_total,
            loss_rot: sum.rot as f64 / n,
            tau,
            diag: val.as_ref().map(|v| v.diag.clone()).unwrap_or_default(),
        };
        if val.is_some() {
            progress(&TrainEvent::Status(format!(
                "epoch {epoch} ({samples_total} samples): {}",
                rec.diag.line()
            )));
        }
        state.epochs_done = epoch + 1;
        let improved = match (val.as_ref().map(|v| v.ad_pct), state.best_val_ad_pct) {
            (None, _) => true,
            (Some(_), None) => true,
            (Some(v), Some(b)) => v >= b,
        };
        if improved {
            state.best_val_ad_pct = val.as_ref().map(|v| v.ad_pct);
            state.best_epoch = Some(epoch);
        }
        checkpoint::save(
            &run.checkpoint(LAST),
            &net,
            &store,
            Some(&adam),
            &objects,
            Some(&state),
        )?;
        if improved {
            checkpoint::save(
                &run.root.join(BEST),
                &net,
                &store,
                None,
                &objects,
                Some(&state),
            )?;
        }
        run.append_metrics(&rec)?;
        let curve = run.root.join(crate::learning_curve::LEARNING_CURVE_FILE);
        if let Err(e) = crate::learning_curve::write(&curve, &run.read_metrics()?, &cfg.name) {
            // The picture is a convenience; a failure to draw it must not stop the run.
            progress(&TrainEvent::Status(format!(
                "learning curve not drawn: {e}"
            )));
        }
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
