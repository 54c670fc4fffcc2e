//! `bipose demo`: the whole pipeline on a fresh machine, in one folder.
//!
//! 1. Generates a small procedural BOP dataset (`OUT/data`: two of the built-in objects, a
//!    320×240 camera, `test_per_object` held-out test frames each) with
//!    `bipose_synth::generate_dataset`;
//! 2. trains the `tiny` preset on frames rendered on the fly from the generator's `Online`
//!    stream ([`crate::train`], run folder `OUT/run`), validating on further on-the-fly frames, never
//!    on the test frames;
//! 3. evaluates the best checkpoint on the test split ([`crate::eval`], `OUT/eval`: table,
//!    results CSV, curve PNG), each estimate refined by point-to-plane ICP
//!    ([`crate::infer::refine_icp`]) unless `icp` is off;
//! 4. runs [`crate::infer::run`] on the first test crop and draws the overlay (`OUT/overlay.png`).
//!
//! The settings (20 epochs of 500 on-the-fly samples, lr 1e-3 with ×0.3 and ×0.1 steps, ICP on)
//! were chosen on a separately generated validation set (same generator, seed 9999), not on the
//! demo's test frames.
//!
//! [`demo_config`] is the run config (the same as `configs/demo.json`, checked by a test).

use crate::dataset::{DatasetConfig, DatasetKind, MaskKind};
use crate::error::AppResult;
use crate::eval::{DatasetArg, EvalEvent, EvalOptions, EvalReport};
use crate::infer::{InferInput, InferOptions, InferOutput, Region};
use crate::run_config::{ModelSpec, RunConfig, TrainSettings};
use crate::run_dir::write_json;
use crate::train::{TrainEvent, TrainOptions, TrainReport};
use bipose_synth::SynthConfig;
use serde::Serialize;
use std::path::Path;
use std::path::PathBuf;
use std::time::Instant;

/// The demo's generator: procedural objects 1 and 2 at 320×240, 0.45–0.75 m away.
pub fn demo_synth() -> SynthConfig {
    let mut s = SynthConfig {
        test_per_object: 50,
        seed: 2026,
        obj_ids: vec![1, 2],
        write_full_masks: false,
        // The depth noise the demo's set was defined with (before the real-depth fit).
        depth_noise: bipose_synth::config::DepthNoise::legacy(),
        ..SynthConfig::default()
    };
    s.camera.width = 320;
    s.camera.height = 240;
    s.camera.fx = 286.0;
    s.camera.fy = 287.0;
    s.camera.cx = 160.0;
    s.camera.cy = 120.0;
    s.distance_range = (0.45, 0.75);
    s.view.min_pixels = 150;
    s
}

/// The demo's run config (`configs/demo.json`).
pub fn demo_config() -> RunConfig {
    RunConfig {
        name: "demo".into(),
        model: ModelSpec {
            preset: "tiny".into(),
            // ICP (on unless --no-icp) from 32 starts, then its fine stage on 1024 points:
            // benchmarks/accuracy.md and benchmarks/cli.md.
            overrides: match serde_json::json!({"pose": {"icp_starts": 32, "icp_points": 1024}}) {
                serde_json::Value::Object(m) => m,
                _ => Default::default(),
            },
        },
        dataset: DatasetConfig {
            name: "demo".into(),
            bop_name: None,
            root: Some(PathBuf::from("out/demo/data")),
            kind: DatasetKind::Synth,
            train_splits: vec![],
            test_split: "test".into(),
            objects: vec![1, 2],
            mask: MaskKind::Visib,
            val_every: 0,
            min_visib_fract: 0.0,
            augment: None,
            ycb_symmetric: Default::default(),
            synth: Some(demo_synth()),
            frame_reuse: 4,
            render_window: false,
            real_mix: None,
            object_weights: Default::default(),
        },
        train: TrainSettings {
            epochs: 20,
            samples_per_epoch: 500,
            val_samples: 32,
            lr: 1e-3,
            lr_milestones: vec![(0, 1.0), (12, 0.3), (16, 0.1)],
            warmup_steps: 0,
            grad_clip: 0.0,
            max_bad_steps: 10,
            seed: 1,
        },
    }
}

/// What `bipose demo` was asked to do.
#[derive(Debug, Clone)]
pub struct DemoOptions {
    /// Output folder.
    pub out: PathBuf,
    /// `--set` assignments on top of [`demo_config`] (e.g. `train.epochs=2` for a quick look).
    pub sets: Vec<String>,
    /// Refine the estimates with ICP in eval and infer.
    pub icp: bool,
}

/// Progress of the demo.
#[derive(Debug, Clone)]
pub enum DemoEvent {
    /// A status line.
    Status(String),
    /// Training.
    Train(TrainEvent),
    /// Evaluation.
    Eval(EvalEvent),
}

/// The demo's outcome (also written as `OUT/demo.json`).
#[derive(Debug, Clone, Serialize)]
pub struct DemoReport {
    /// Output folder.
    pub out: PathBuf,
    /// Seconds per stage: generate, train, eval, infer, total.
    pub seconds: [f64; 5],
    /// Epochs trained.
    pub epochs: usize,
    /// Best validation ADD(-S) < 0.1d, percent.
    pub best_val_ad_pct: Option<f64>,
    /// Test ADD(-S) < 0.1d over all test instances, percent.
    pub test_ad_pct: f64,
    /// Test ADD(-S) < 0.1d, mean over the objects, percent.
    pub test_ad_mean_pct: f64,
    /// Test instances scored.
    pub test_instances: usize,
    /// The inference on the first test crop.
    pub infer: InferOutput,
    /// The table as markdown.
    pub table_markdown: String,
}

/// The demo's run config ([`demo_config`]) with `opts.sets` applied.
fn demo_run_config(opts: &DemoOptions) -> AppResult<RunConfig> {
    let base =
        serde_json::to_string(&demo_config()).map_err(|e| crate::error::AppError::Config {
            key: "demo".into(),
            detail: e.to_string(),
        })?;
    RunConfig::from_json(&base, std::path::Path::new("demo config"), &opts.sets)
}

/// Step 3's options: the best checkpoint of `run_dir` on the BOP test split at `data`, into
/// `OUT/eval`.
fn eval_options(opts: &DemoOptions, data: &Path, run_dir: &Path) -> EvalOptions {
    EvalOptions {
        dataset: DatasetArg::Bop(data.to_path_buf()),
        root: None,
        checkpoint: Some(run_dir.to_path_buf()),
        results: None,
        all_instances: false,
        split: "test".into(),
        out: opts.out.join("eval"),
        limit: None,
        objects: Vec::new(),
        icp: opts.icp,
        pose_sets: Vec::new(),
        data: Default::default(),
    }
}

/// Step 4's options: object `obj` in the first test frame of its scene, with its visible mask,
/// the overlay written to `OUT/overlay.png`.
fn infer_options(opts: &DemoOptions, data: &Path, run_dir: &Path, obj: u32) -> InferOptions {
    let scene = data.join("test").join(format!("{obj:06}"));
    InferOptions {
        checkpoint: run_dir.to_path_buf(),
        input: InferInput::Files {
            rgb: scene.join("rgb").join("000000.png"),
            depth: scene.join("depth").join("000000.png"),
            region: Region::Mask(scene.join("mask_visib").join("000000_000000.png")),
            camera: data.join("camera.json"),
        },
        object: Some(obj),
        model: None,
        overlay: Some(opts.out.join("overlay.png")),
        seed: 0,
        icp: Some(opts.icp),
    }
}

/// Runs the demo; see the module doc.
pub fn run(opts: &DemoOptions, progress: &mut dyn FnMut(&DemoEvent)) -> AppResult<DemoReport> {
    let t_all = Instant::now();
    let out = &opts.out;
    std::fs::create_dir_all(out).map_err(crate::run_dir::io_err(out))?;
    let mut cfg = demo_run_config(opts)?;
    let data = out.join("data");
    cfg.dataset.root = Some(data.clone());

    progress(&DemoEvent::Status(format!(
        "generating the procedural test set in {}",
        data.display()
    )));
    let t0 = Instant::now();
    let synth = cfg.dataset.synth.clone().unwrap_or_else(demo_synth);
    crate::dataset::render_synth_test_set(&synth, &data, &mut |d, t| {
        progress(&DemoEvent::Train(TrainEvent::Rendering(d, t)));
    })?;
    let gen_s = t0.elapsed().as_secs_f64();

    let t1 = Instant::now();
    let run_dir = out.join("run");
    if run_dir.exists() {
        std::fs::remove_dir_all(&run_dir).map_err(crate::run_dir::io_err(&run_dir))?;
    }
    let topts = TrainOptions {
        config: Some(cfg.clone()),
        resume_sets: vec![],
        run_dir: run_dir.clone(),
        root: Some(data.clone()),
        resume: false,
        stop_after: None,
        stop: None,
    };
    let tr: TrainReport =
        crate::train::run(&topts, &mut |e| progress(&DemoEvent::Train(e.clone())))?;
    let train_s = t1.elapsed().as_secs_f64();

    let t2 = Instant::now();
    let eopts = eval_options(opts, &data, &run_dir);
    let er: EvalReport = crate::eval::run(&eopts, &mut |e| progress(&DemoEvent::Eval(e.clone())))?;
    let eval_s = t2.elapsed().as_secs_f64();

    let t3 = Instant::now();
    let obj = synth.obj_ids.first().copied().unwrap_or(1);
    let iopts = infer_options(opts, &data, &run_dir, obj);
    let inf = crate::infer::run(&iopts)?;
    let infer_s = t3.elapsed().as_secs_f64();

    let report = DemoReport {
        out: out.clone(),
        seconds: [
            gen_s,
            train_s,
            eval_s,
            infer_s,
            t_all.elapsed().as_secs_f64(),
        ],
        epochs: tr.epochs_done,
        best_val_ad_pct: tr.best_val_ad_pct,
        test_ad_pct: er.table.all.ad_recall_pct,
        test_ad_mean_pct: er.table.mean.ad_recall_pct,
        test_instances: er.instances,
        infer: inf,
        table_markdown: er.table.to_markdown(),
    };
    write_json(&out.join("demo.json"), &report)?;
    Ok(report)
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;
    use crate::dataset::{DatasetConfig, Source};
    use bipose_data::Sample;

    #[test]
    fn frame_reuse_spreads_one_frame_over_the_epoch() {
        let root = std::env::temp_dir().join(format!("bipose-reuse-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&root);
        let mut cfg = demo_config().dataset;
        cfg.frame_reuse = 1;
        // The set's own root, where `Source::open` may generate its test split.
        cfg.root = Some(root.clone());
        let sc = cfg.synth.as_mut().unwrap();
        sc.test_per_object = 1;
        let open = |cfg: &DatasetConfig| Source::open(cfg, &root, 64, 32, &|_, _| {}).unwrap();
        let pose = |s: &Sample| s.gt.unwrap().cam_t_model;
        // No reuse: every sample its own frame.
        let src = open(&cfg);
        let a: Vec<Sample> = (0..4)
            .map(|k| src.train_sample(1, 0, k, 4, &[]).unwrap())
            .collect();
        assert_ne!(pose(&a[0]), pose(&a[2]));
        // Reuse 2 over 4 samples: frames 0, 1, 0, 1; same pose, different points.
        cfg.frame_reuse = 2;
        let src = open(&cfg);
        let b: Vec<Sample> = (0..4)
            .map(|k| src.train_sample(1, 0, k, 4, &[]).unwrap())
            .collect();
        assert_eq!(pose(&b[0]), pose(&b[2]));
        assert_eq!(pose(&b[1]), pose(&b[3]));
        assert_ne!(pose(&b[0]), pose(&b[1]));
        assert_ne!(b[0].scene_points, b[2].scene_points);
        // Frame 0 of an epoch is the same frame with or without reuse, and so is its sample.
        assert_eq!(pose(&a[0]), pose(&b[0]));
        assert_eq!(a[0].scene_points, b[0].scene_points);
        // A new epoch renders new frames.
        let c = src.train_sample(1, 1, 0, 4, &[]).unwrap();
        assert_ne!(pose(&c), pose(&b[0]));
        cfg.frame_reuse = 0;
        assert!(cfg
            .validate()
            .unwrap_err()
            .to_string()
            .contains("dataset.frame_reuse"));
        let _ = std::fs::remove_dir_all(&root);
    }

    #[test]
    fn demo_config_validates_and_matches_the_file() {
        let c = demo_config();
        c.validate().unwrap();
        // A file of the repository: required, never skipped.
        let file = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../configs/demo.json");
        let parsed = RunConfig::load(&file, &[]).unwrap();
        assert_eq!(parsed, c, "configs/demo.json differs from demo_config()");
    }
}
