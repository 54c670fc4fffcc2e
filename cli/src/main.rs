//! The `bipose` command line: argument parsing (clap derive) and progress display only; every
//! command is a call into `bipose_app::{train, eval, infer, demo}` or `bipose_synth`.

mod progress;

use clap::{Args, Parser, Subcommand};
use std::path::PathBuf;
use std::process::ExitCode;

/// bipose: 6D object pose estimation from an RGB-D crop and the object's CAD model
/// (bidirectional prediction with point-wise attention).
#[derive(Parser, Debug)]
#[command(version, about)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand, Debug)]
enum Command {
    /// Train a network from a run config (configs/*.json) into a run folder.
    Train(TrainArgs),
    /// Score a checkpoint, or any method's BOP19 results CSV, on a dataset's test split.
    Eval(EvalArgs),
    /// Estimate the pose of one object in one RGB-D image.
    Infer(InferArgs),
    /// Generate a synthetic BOP-format dataset.
    Synth(SynthArgs),
    /// Compute mask/, mask_visib/ and scene_gt_info.json of a BOP dataset split.
    Masks(MasksArgs),
    /// Generate a small dataset, train the tiny preset, evaluate and infer, in one folder.
    Demo(DemoArgs),
}

#[derive(Args, Debug)]
struct TrainArgs {
    /// Run config (JSON); optional with --resume (the run's own config is used).
    #[arg(long)]
    config: Option<PathBuf>,
    /// Override a config value: key.path=value (JSON or text); `model.X` edits the network config.
    #[arg(long = "set", value_name = "KEY=VALUE")]
    sets: Vec<String>,
    /// Continue the run in this folder from its last checkpoint.
    #[arg(long, value_name = "RUN_DIR")]
    resume: Option<PathBuf>,
    /// Run folder of a new run (default: runs/<config name>).
    #[arg(long)]
    out: Option<PathBuf>,
    /// Dataset root (else $BIPOSE_DATA/<dataset name>, else the config's dataset.root).
    #[arg(long)]
    root: Option<PathBuf>,
    /// Stop after this many epochs in this invocation (the run stays resumable).
    #[arg(long, value_name = "N")]
    stop_after: Option<usize>,
}

#[derive(Args, Debug)]
struct EvalArgs {
    /// linemod, occ-linemod, ycbv or bop:<dir>.
    #[arg(long)]
    dataset: String,
    /// Run folder or checkpoint folder whose network makes the estimates.
    #[arg(long, conflicts_with = "results")]
    checkpoint: Option<PathBuf>,
    /// A BOP19 results CSV to score instead (no network).
    #[arg(long)]
    results: Option<PathBuf>,
    /// Dataset root (else $BIPOSE_DATA/<name>, else the checkpoint run's dataset.root).
    #[arg(long)]
    root: Option<PathBuf>,
    /// Score every GT instance, not only those of test_targets_bop19.json.
    #[arg(long)]
    all_instances: bool,
    /// The split to score.
    #[arg(long, default_value = "test")]
    split: String,
    /// Output folder (table.json, table.md, results.csv, curves.png); default eval-<dataset>.
    #[arg(long)]
    out: Option<PathBuf>,
    /// Score only the first N GT instances.
    #[arg(long, value_name = "N")]
    limit: Option<usize>,
    /// Score only this object id (repeatable).
    #[arg(long = "object", value_name = "ID")]
    objects: Vec<u32>,
    /// Refine each network estimate with point-to-plane ICP on the scene points
    /// (same as --set pose.icp=true).
    #[arg(long)]
    icp: bool,
    /// Change the checkpoint's pose step: pose.fusion=mean|mean_so3|markley|cluster,
    /// pose.icp=true|false, pose.use_regression=false, pose.num_fps=N, ... (the network is fixed).
    #[arg(long = "set", value_name = "KEY=VALUE")]
    sets: Vec<String>,
    /// Skip the BOP19 score (AR_VSD, AR_MSSD, AR_MSPD, AR; on by default, needs test_targets_bop19.json).
    #[arg(long)]
    no_bop_ar: bool,
}

#[derive(Args, Debug)]
struct InferArgs {
    /// Run folder or checkpoint folder.
    #[arg(long)]
    checkpoint: PathBuf,
    /// Colour image (PNG or JPEG).
    #[arg(long)]
    rgb: PathBuf,
    /// 16-bit depth PNG (scaled by camera.json's depth_scale to mm).
    #[arg(long)]
    depth: PathBuf,
    /// Object mask (non-zero = object).
    #[arg(long, conflicts_with = "bbox", required_unless_present = "bbox")]
    mask: Option<PathBuf>,
    /// Object box x,y,w,h in pixels (every pixel with depth inside counts as object).
    #[arg(long)]
    bbox: Option<String>,
    /// BOP camera.json (fx, fy, cx, cy, width, height, depth_scale).
    #[arg(long)]
    camera: PathBuf,
    /// Object id (required when the checkpoint has several objects).
    #[arg(long, required_unless_present = "model")]
    object: Option<u32>,
    /// Object mesh in mm (PLY/OBJ) instead of the checkpoint's stored model points; also enables
    /// the fine ICP stage (`pose.icp_points`), which samples the mesh densely.
    #[arg(long)]
    model: Option<PathBuf>,
    /// Draw the posed model points on the colour image into this PNG.
    #[arg(long)]
    overlay: Option<PathBuf>,
    /// Seed of the scene-point sampling.
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Refine the pose with point-to-plane ICP on the scene points.
    #[arg(long)]
    icp: bool,
}

#[derive(Args, Debug)]
struct SynthArgs {
    /// Generator config (JSON: a SynthConfig, or a run config with dataset.synth); default: the built-in defaults.
    #[arg(long)]
    config: Option<PathBuf>,
    /// Object meshes: `procedural` (the eight built-in objects) or a BOP models/ folder (obj_NNNNNN.ply in mm).
    #[arg(long, value_name = "DIR|procedural")]
    models: Option<String>,
    /// Training frames per object.
    #[arg(long, value_name = "N")]
    train: Option<usize>,
    /// Test frames per object.
    #[arg(long, value_name = "M")]
    test: Option<usize>,
    /// Visible-fraction range of the target, e.g. 0.3..0.9 (places occluders); none = no occluders.
    #[arg(long, value_name = "A..B")]
    visib: Option<String>,
    /// Seed of the generator (same seed, same bytes).
    #[arg(long)]
    seed: Option<u64>,
    /// Override any generator value: key.path=value (applied after the flags above).
    #[arg(long = "set", value_name = "KEY=VALUE")]
    sets: Vec<String>,
    /// Output dataset root.
    #[arg(long)]
    out: PathBuf,
}

impl SynthArgs {
    /// The named flags as `key=value` overrides, followed by the explicit `--set`s.
    fn overrides(&self) -> Result<Vec<String>, String> {
        let mut sets = Vec::new();
        if let Some(m) = &self.models {
            let v = if m == "procedural" {
                "\"procedural\"".to_string()
            } else {
                serde_json::json!({ "dir": m }).to_string()
            };
            sets.push(format!("models={v}"));
        }
        if let Some(n) = self.train {
            sets.push(format!("train_per_object={n}"));
        }
        if let Some(n) = self.test {
            sets.push(format!("test_per_object={n}"));
        }
        if let Some(v) = &self.visib {
            let (a, b) = v
                .split_once("..")
                .ok_or_else(|| format!("--visib {v}: expected A..B, e.g. 0.3..0.9"))?;
            let a: f64 = a
                .trim()
                .parse()
                .map_err(|_| format!("--visib {v}: {a:?} is not a number"))?;
            let b: f64 = b
                .trim()
                .parse()
                .map_err(|_| format!("--visib {v}: {b:?} is not a number"))?;
            sets.push(format!("visib_range=[{a},{b}]"));
        }
        if let Some(s) = self.seed {
            sets.push(format!("seed={s}"));
        }
        sets.extend(self.sets.iter().cloned());
        Ok(sets)
    }
}

#[derive(Args, Debug)]
struct MasksArgs {
    /// BOP dataset root.
    #[arg(long, visible_alias = "dataset")]
    root: PathBuf,
    /// Split (test, train, ...).
    #[arg(long, default_value = "test")]
    split: String,
    /// Visibility tolerance, mm (15; 5 for ITODD and PBR images).
    #[arg(long, default_value_t = 15.0)]
    delta_mm: f64,
}

#[derive(Args, Debug)]
struct DemoArgs {
    /// Output folder.
    #[arg(long, default_value = "out/demo")]
    out: PathBuf,
    /// Override a value of the demo's run config (e.g. train.epochs=2).
    #[arg(long = "set", value_name = "KEY=VALUE")]
    sets: Vec<String>,
    /// Skip the ICP refinement of the estimates in eval and infer.
    #[arg(long)]
    no_icp: bool,
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    bipose_tensor::malloc::keep_freed_memory();
    let result = match cli.command {
        Command::Train(a) => {
            progress::train(a.config, a.sets, a.resume, a.out, a.root, a.stop_after)
        }
        Command::Eval(a) => progress::eval(
            a.dataset,
            a.checkpoint,
            a.results,
            a.root,
            a.all_instances,
            a.split,
            a.out,
            a.limit,
            a.objects,
            a.icp,
            a.sets,
            a.no_bop_ar,
        ),
        Command::Infer(a) => progress::infer(
            a.checkpoint,
            a.rgb,
            a.depth,
            a.mask,
            a.bbox,
            a.camera,
            a.object,
            a.model,
            a.overlay,
            a.seed,
            a.icp,
        ),
        Command::Synth(a) => match a.overrides() {
            Ok(sets) => progress::synth(a.config, sets, a.out),
            Err(e) => Err(anyhow::anyhow!(e)),
        },
        Command::Masks(a) => progress::masks(a.root, a.split, a.delta_mm),
        Command::Demo(a) => progress::demo(a.out, a.sets, !a.no_icp),
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            let msg = format!("{e}").replace('\n', " ");
            eprintln!("error: {msg}");
            ExitCode::FAILURE
        }
    }
}
