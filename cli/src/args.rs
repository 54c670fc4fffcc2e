//! The command line: clap's derive structs (the `///` comments are the `--help` text) and the one
//! place where they become the application's option structs.

use bipose_app::demo::DemoOptions;
use bipose_app::eval::{BopArOptions, DatasetArg, EvalOptions};
use bipose_app::infer::{parse_bbox, InferInput, InferOptions, Region};
use bipose_app::run_config::RunConfig;
use bipose_app::train::TrainOptions;
use bipose_synth::masks::MaskParams;
use bipose_synth::raster::PixelCentre;
use bipose_synth::SynthConfig;
use clap::{Args, Parser, Subcommand, ValueEnum};
use std::path::PathBuf;

/// bipose: 6D object pose estimation from an RGB-D crop and the object's CAD model
/// (bidirectional prediction with point-wise attention).
#[derive(Parser, Debug)]
#[command(version, about)]
pub struct Cli {
    #[command(subcommand)]
    pub command: Command,
}

#[derive(Subcommand, Debug)]
pub enum Command {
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
    /// Measure real depth against GT renders (missing pixels, outliers, bleed, noise, quantisation),
    /// fit the generator's depth noise to the training videos and measure the generator too.
    SensorFit(SensorFitArgs),
    /// Write a run config's training-sample stream as safetensors shards for
    /// `python -m bipose_torch.train` (GPU / multi-machine training; docs/gpu-training.md).
    ///
    /// Draws the samples `bipose train` would draw from a run config (renders or real frames, with
    /// augmentation and the real-frame mix) and writes them as fixed-shape safetensors shards
    /// `OUT/shard-NNNNNN.safetensors` with `index.json`, `objects.json` and `model_config.json`
    /// beside them: the input of `python -m bipose_torch.train --shards OUT --config
    /// OUT/model_config.json`. Sample k of the stream depends only on the config, the seed and k, so
    /// the output is the same whatever the thread count, and disjoint `--shard-range` parts exported
    /// on several machines and copied into one folder equal one full export. Existing complete
    /// shards are checked and kept (re-run the same command to resume); files are written
    /// atomically.
    ExportSamples(ExportSamplesArgs),
}

/// `bipose export-samples` (the help text is the variant's).
#[derive(Args, Debug)]
pub struct ExportSamplesArgs {
    /// Run config (JSON), as for `bipose train`.
    #[arg(long)]
    pub config: PathBuf,
    /// Override a config value: key.path=value (JSON or text); `model.X` edits the network config.
    #[arg(long = "set", value_name = "KEY=VALUE")]
    pub sets: Vec<String>,
    /// Output folder of the shards (created; shared by all parts of one export).
    #[arg(long)]
    pub out: PathBuf,
    /// Samples in the whole stream (all shards, all parts); e.g. epochs × samples_per_epoch.
    #[arg(long, value_name = "N")]
    pub samples: usize,
    /// Samples per shard (every shard but the last holds exactly this many).
    #[arg(long, value_name = "S", default_value_t = 256)]
    pub shard_size: usize,
    /// Write only shards A..B (B exclusive) of the ⌈N / S⌉ shards, e.g. 0..8 on one machine and
    /// 8..16 on another.
    #[arg(long, value_name = "A..B", value_parser = bipose_app::export_samples::parse_shard_range)]
    pub shard_range: Option<std::ops::Range<usize>>,
    /// Seed of the stream (default: the config's train.seed).
    #[arg(long, value_name = "K")]
    pub seed: Option<u64>,
    /// Dataset root (else $BIPOSE_DATA/<dataset name>, else the config's dataset.root).
    #[arg(long)]
    pub root: Option<PathBuf>,
}

impl ExportSamplesArgs {
    /// The export options (the run config loaded with `--set`).
    pub fn into_options(self) -> anyhow::Result<bipose_app::export_samples::ExportOptions> {
        Ok(bipose_app::export_samples::ExportOptions {
            config: RunConfig::load(&self.config, &self.sets)?,
            root: self.root,
            out: self.out,
            samples: self.samples,
            shard_size: self.shard_size,
            shard_range: self.shard_range,
            seed: self.seed,
        })
    }
}

#[derive(Args, Debug)]
pub struct SensorFitArgs {
    /// The dataset: ycbv (a YCB-Video root in the original layout).
    #[arg(long, default_value = "ycbv")]
    pub dataset: String,
    /// Dataset root (else $BIPOSE_DATA/ycbv).
    #[arg(long)]
    pub root: Option<PathBuf>,
    /// Real frames measured: train (image_sets/train.txt, the fit), val (image_sets/val.txt) or both.
    #[arg(long, default_value = "both")]
    pub split: String,
    /// Write the whole report (every bin, per object, the fitted noise) as JSON.
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Rounds of the fit's calibration by simulation (0: the measured fit alone).
    #[arg(long, default_value_t = 3)]
    pub calibrate: usize,
    /// Only the real frames: no generator measurements (and no calibration).
    #[arg(long)]
    pub no_generator: bool,
    /// Seed of the generator's noise.
    #[arg(long, default_value_t = 7)]
    pub seed: u64,
}

impl SensorFitArgs {
    /// The options (the root from --root, else $BIPOSE_DATA/ycbv).
    pub fn into_options(self) -> anyhow::Result<bipose_app::sensor_fit_cmd::SensorFitOptions> {
        if self.dataset != "ycbv" {
            anyhow::bail!(
                "sensor-fit reads YCB-Video only (--dataset ycbv), got {:?}",
                self.dataset
            );
        }
        let root = match self.root {
            Some(r) => r,
            None => match std::env::var_os("BIPOSE_DATA") {
                Some(d) => PathBuf::from(d).join("ycbv"),
                None => anyhow::bail!("sensor-fit needs --root (or $BIPOSE_DATA/ycbv)"),
            },
        };
        Ok(bipose_app::sensor_fit_cmd::SensorFitOptions {
            root,
            split: bipose_app::sensor_fit_cmd::FitSplit::parse(&self.split)?,
            calibrate: self.calibrate,
            no_generator: self.no_generator,
            seed: self.seed,
        })
    }
}

#[derive(Args, Debug)]
pub struct TrainArgs {
    /// Run config (JSON); optional with --resume (the run's own config is used). A config may
    /// name a base with `"extends": "base.json"` (relative to its folder) and set only what differs.
    #[arg(long)]
    pub config: Option<PathBuf>,
    /// Override a config value: key.path=value (JSON or text); `model.X` edits the network config.
    /// With --resume: the schedule (train.epochs, train.lr_milestones, ...), the data, and of the
    /// network config only model.loss.*, model.pose.* and model.crop_size (fine-tuning with another
    /// loss or at another colour resolution)
    #[arg(long = "set", value_name = "KEY=VALUE")]
    pub sets: Vec<String>,
    /// Continue the run in this folder from its last checkpoint.
    #[arg(long, value_name = "RUN_DIR")]
    pub resume: Option<PathBuf>,
    /// Run folder of a new run (default: runs/<config name>).
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Dataset root (else $BIPOSE_DATA/<dataset name>, else the config's dataset.root).
    #[arg(long)]
    pub root: Option<PathBuf>,
    /// Stop after this many epochs in this invocation (the run stays resumable).
    #[arg(long, value_name = "N")]
    pub stop_after: Option<usize>,
}

#[derive(Args, Debug)]
pub struct EvalArgs {
    /// linemod, occ-linemod (or lmo), ycbv or bop:<dir>. The root may be a BOP folder, a
    /// DenseFusion Linemod_preprocessed folder or a YCB-Video original folder (detected).
    #[arg(long)]
    pub dataset: String,
    /// Run folder or checkpoint folder whose network makes the estimates.
    #[arg(long, conflicts_with = "results")]
    pub checkpoint: Option<PathBuf>,
    /// A BOP19 results CSV to score instead (no network).
    #[arg(long)]
    pub results: Option<PathBuf>,
    /// Dataset root (else $BIPOSE_DATA/<name>, else the checkpoint run's dataset.root).
    #[arg(long)]
    pub root: Option<PathBuf>,
    /// Score every GT instance, not only those of test_targets_bop19.json.
    #[arg(long)]
    pub all_instances: bool,
    /// The split to score: a split folder of a BOP root (test, val, ...). LineMOD and YCB-Video
    /// roots in their own layouts score their test list only.
    #[arg(long, default_value = "test")]
    pub split: String,
    /// Output folder (table.json, table.md, instances.json, curves.png, and with --checkpoint
    /// results.csv, the estimates; --results writes no CSV); default runs/eval-<dataset>.
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Score only the first N GT instances.
    #[arg(long, value_name = "N")]
    pub limit: Option<usize>,
    /// Score only this object id (repeatable).
    #[arg(long = "object", value_name = "ID")]
    pub objects: Vec<u32>,
    /// Refine each network estimate with point-to-plane ICP on the scene points
    /// (same as --set pose.icp=true).
    #[arg(long, conflicts_with = "no_icp")]
    pub icp: bool,
    /// The network alone, the paper's method: no registration whatever the checkpoint says
    /// (same as --set pose.icp=false).
    #[arg(long)]
    pub no_icp: bool,
    /// Change the checkpoint's pose step: pose.fusion=mean|mean_so3|markley|cluster,
    /// pose.icp=true|false, pose.use_regression=false, pose.num_fps=N, ... (the network is fixed).
    #[arg(long = "set", value_name = "KEY=VALUE")]
    pub sets: Vec<String>,
    /// Skip the BOP19 score (AR_VSD, AR_MSSD, AR_MSPD, AR; on by default, needs test_targets_bop19.json).
    #[arg(long)]
    pub no_bop_ar: bool,
    /// Masks of the network's input: gt (the layout's own, default), folder:<dir>
    /// (<dir>/<scene:06>/<im:06>_<obj:06>.png), detections:<file.json> (BOP default
    /// detections / segmentations, COCO RLE; best score per object) or ycb-labels:<dir>
    /// (PoseCNN label images, <dir>/<video:04>/<frame:06>-label.png). An object without a
    /// detection counts as a failure.
    #[arg(long, value_name = "SPEC", default_value = "gt")]
    pub masks: String,
    /// YCB-Video original root: score only the frames of this list (the toolbox's keyframe.txt,
    /// lines like 0048/000001).
    #[arg(long, value_name = "FILE")]
    pub keyframes: Option<PathBuf>,
    /// YCB-Video: the classes scored with ADD-S: posecnn (024_bowl, 036_wood_block,
    /// 051_large_clamp, 052_extra_large_clamp, 061_foam_brick; the literature's tables) or bop.
    #[arg(long, value_name = "SET", default_value = "posecnn")]
    pub ycb_symmetric: String,
}

#[derive(Args, Debug)]
pub struct InferArgs {
    /// Run folder or checkpoint folder.
    #[arg(long)]
    pub checkpoint: PathBuf,
    /// Colour image (PNG or JPEG).
    #[arg(long, required_unless_present = "dataset")]
    pub rgb: Option<PathBuf>,
    /// 16-bit depth PNG (scaled by camera.json's depth_scale to mm).
    #[arg(long, required_unless_present = "dataset")]
    pub depth: Option<PathBuf>,
    /// Object mask (non-zero = object).
    #[arg(long, conflicts_with = "bbox")]
    pub mask: Option<PathBuf>,
    /// Object box x,y,w,h in pixels (every pixel with depth inside counts as object).
    #[arg(long)]
    pub bbox: Option<String>,
    /// BOP camera.json (fx, fy, cx, cy, width, height, depth_scale).
    #[arg(long, required_unless_present = "dataset")]
    pub camera: Option<PathBuf>,
    /// Instead of the files: a dataset (linemod, occ-linemod, ycbv or bop:<dir>) whose image
    /// --instance is read with the layout's mask; prints the error against its GT.
    #[arg(long, conflicts_with_all = ["rgb", "depth", "camera", "mask", "bbox"], requires = "instance")]
    pub dataset: Option<String>,
    /// With --dataset: the dataset root (BOP, Linemod_preprocessed or YCB-Video original; else
    /// $BIPOSE_DATA/<name>).
    #[arg(long, requires = "dataset")]
    pub root: Option<PathBuf>,
    /// With --dataset: the mask source (as eval's --masks: gt, folder:, detections:, ycb-labels:).
    #[arg(long, requires = "dataset", value_name = "SPEC", default_value = "gt")]
    pub masks: String,
    /// With --dataset: SCENE/IMAGE as results files name them (BOP scene and image, LineMOD
    /// folder and frame, YCB-Video video and frame; 0/N for a flat YCB-Video data/ folder).
    #[arg(long, requires = "dataset", value_name = "SCENE/IMAGE")]
    pub instance: Option<String>,
    /// Object id, one of the checkpoint's objects; may be left out when the checkpoint has only
    /// one object (that one is used). With --dataset it also picks the GT instance of the image.
    #[arg(long)]
    pub object: Option<u32>,
    /// Object mesh in mm (PLY/OBJ) instead of the checkpoint's stored model points; also enables
    /// the fine ICP stage (`pose.icp_points`), which samples the mesh densely.
    #[arg(long)]
    pub model: Option<PathBuf>,
    /// Draw the posed model points on the colour image into this PNG.
    #[arg(long)]
    pub overlay: Option<PathBuf>,
    /// Seed of the scene-point sampling.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Refine the pose with point-to-plane ICP on the scene points (default: the checkpoint's
    /// `pose.icp`).
    #[arg(long, conflicts_with = "no_icp")]
    pub icp: bool,
    /// No ICP: the network and its pose step alone (the paper's method), even when the
    /// checkpoint's `pose.icp` is on.
    #[arg(long)]
    pub no_icp: bool,
}

#[derive(Args, Debug)]
pub struct SynthArgs {
    /// Generator config (JSON: a SynthConfig, or a run config with dataset.synth); default: the built-in defaults.
    #[arg(long)]
    pub config: Option<PathBuf>,
    /// Object meshes: `procedural` (the eight built-in objects) or a BOP models/ folder (obj_NNNNNN.ply in mm).
    #[arg(long, value_name = "DIR|procedural")]
    pub models: Option<String>,
    /// Training frames per object.
    #[arg(long, value_name = "N")]
    pub train: Option<usize>,
    /// Test frames per object.
    #[arg(long, value_name = "M")]
    pub test: Option<usize>,
    /// Visible-fraction range of the target, e.g. 0.3..0.9 (places occluders); none = no occluders.
    #[arg(long, value_name = "A..B")]
    pub visib: Option<String>,
    /// Seed of the generator (same seed, same bytes).
    #[arg(long)]
    pub seed: Option<u64>,
    /// Override any generator value: key.path=value (applied after the flags above).
    #[arg(long = "set", value_name = "KEY=VALUE")]
    pub sets: Vec<String>,
    /// Output dataset root.
    #[arg(long)]
    pub out: PathBuf,
}

impl SynthArgs {
    /// The named flags as `key=value` overrides, followed by the explicit `--set`s.
    pub fn overrides(&self) -> Result<Vec<String>, String> {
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
pub struct MasksArgs {
    /// BOP dataset root (a folder; elsewhere --dataset is a dataset name, so this flag is
    /// --root, and the old --dataset still works).
    #[arg(long, alias = "dataset", value_name = "DIR")]
    pub root: PathBuf,
    /// Split (test, train, ...).
    #[arg(long, default_value = "test")]
    pub split: String,
    /// Visibility tolerance, mm (15; 5 for ITODD and PBR images).
    #[arg(long, default_value_t = 15.0)]
    pub delta_mm: f64,
    /// Where pixel centres lie: half (i + 0.5, bop_toolkit's OpenGL renderer) or integer (i).
    #[arg(long, value_enum, default_value_t = PixelCentreArg::Half)]
    pub pixel_centre: PixelCentreArg,
    /// Write nothing: compare the rendered full silhouettes with the bbox_obj and px_count_all
    /// of the split's scene_gt_info.json and print the agreement.
    #[arg(long)]
    pub check_gt_info: bool,
}

/// `--pixel-centre` of `bipose masks`.
#[derive(ValueEnum, Clone, Copy, Debug, PartialEq, Eq)]
pub enum PixelCentreArg {
    /// Pixel (i, j) is the point (i + 0.5, j + 0.5).
    Half,
    /// Pixel (i, j) is the point (i, j).
    Integer,
}

impl MasksArgs {
    /// The pixel convention of the mask tool.
    pub fn pixel_centre(&self) -> PixelCentre {
        match self.pixel_centre {
            PixelCentreArg::Half => PixelCentre::HalfInteger,
            PixelCentreArg::Integer => PixelCentre::Integer,
        }
    }

    /// The parameters of `compute_masks_with`.
    pub fn params(&self) -> MaskParams {
        MaskParams {
            delta_mm: self.delta_mm,
            pixel_centre: self.pixel_centre(),
        }
    }
}

#[derive(Args, Debug)]
pub struct DemoArgs {
    /// Output folder.
    #[arg(long, default_value = "out/demo")]
    pub out: PathBuf,
    /// Override a value of the demo's run config (e.g. train.epochs=2).
    #[arg(long = "set", value_name = "KEY=VALUE")]
    pub sets: Vec<String>,
    /// Skip the ICP refinement of the estimates in eval and infer.
    #[arg(long)]
    pub no_icp: bool,
}

impl TrainArgs {
    /// The train options: the run config loaded with `--set` (or, on `--resume`, the sets kept
    /// for the run's own config) and the run folder (`--resume`, `--out`, else `runs/<name>`).
    pub fn into_options(self) -> anyhow::Result<TrainOptions> {
        let (config, resume_sets) = match (&self.config, &self.resume) {
            (Some(c), _) => (Some(RunConfig::load(c, &self.sets)?), vec![]),
            (None, Some(_)) => (None, self.sets),
            (None, None) => anyhow::bail!("train needs --config <file> (or --resume <run dir>)"),
        };
        let run_dir = match (&self.resume, &self.out, &config) {
            (Some(r), _, _) => r.clone(),
            (None, Some(o), _) => o.clone(),
            (None, None, Some(c)) => PathBuf::from("runs").join(&c.name),
            (None, None, None) => anyhow::bail!("train needs --out or --resume"),
        };
        Ok(TrainOptions {
            config,
            resume_sets,
            run_dir,
            root: self.root,
            resume: self.resume.is_some(),
            stop_after: self.stop_after,
            stop: None,
        })
    }
}

impl EvalArgs {
    /// The eval options (`--out` defaults to `eval-<dataset>`) and whether the BOP19 score runs.
    pub fn into_options(self) -> anyhow::Result<(EvalOptions, BopArOptions)> {
        let dataset = DatasetArg::parse(&self.dataset)?;
        let out = self
            .out
            .unwrap_or_else(|| bipose_app::eval::default_out(&dataset));
        let bop = BopArOptions {
            enabled: !self.no_bop_ar,
        };
        Ok((
            EvalOptions {
                dataset,
                root: self.root,
                checkpoint: self.checkpoint,
                results: self.results,
                all_instances: self.all_instances,
                split: self.split,
                out,
                limit: self.limit,
                objects: self.objects,
                icp: self.icp,
                pose_sets: if self.no_icp {
                    let mut v = self.sets;
                    v.push("pose.icp=false".into());
                    v
                } else {
                    self.sets
                },
                data: bipose_app::eval::EvalData {
                    masks: bipose_app::eval::open_masks(&self.masks)?,
                    keyframes: self.keyframes,
                    ycb_symmetric: bipose_app::eval::YcbSymmetric::parse(&self.ycb_symmetric)?,
                },
            },
            bop,
        ))
    }
}

impl InferArgs {
    /// The infer options (the region from `--mask` or `--bbox`).
    pub fn into_options(self) -> anyhow::Result<InferOptions> {
        let input = match (self.dataset, self.rgb, self.depth, self.camera) {
            (Some(d), ..) => {
                let (name, root) = match d.strip_prefix("bop:") {
                    Some(dir) => (None, PathBuf::from(dir)),
                    None => {
                        let root = bipose_app::dataset::named_root(&d, self.root.as_deref())?;
                        (Some(d), root)
                    }
                };
                let inst = self.instance.unwrap_or_default();
                let image = inst
                    .split_once('/')
                    .and_then(|(a, b)| Some((a.trim().parse().ok()?, b.trim().parse().ok()?)))
                    .ok_or_else(|| {
                        anyhow::anyhow!("--instance `{inst}`: expected SCENE/IMAGE, e.g. 2/3")
                    })?;
                InferInput::Dataset {
                    root,
                    name,
                    image,
                    masks: bipose_app::eval::open_masks(&self.masks)?,
                }
            }
            (None, Some(rgb), Some(depth), Some(camera)) => {
                let region = match (self.mask, self.bbox) {
                    (Some(m), _) => Region::Mask(m),
                    (None, Some(b)) => Region::BBox(parse_bbox(&b)?),
                    (None, None) => anyhow::bail!("infer needs --mask or --bbox"),
                };
                InferInput::Files {
                    rgb,
                    depth,
                    region,
                    camera,
                }
            }
            _ => anyhow::bail!("infer needs --rgb, --depth and --camera, or --dataset"),
        };
        Ok(InferOptions {
            checkpoint: self.checkpoint,
            input,
            object: self.object,
            model: self.model,
            overlay: self.overlay,
            seed: self.seed,
            icp: match (self.icp, self.no_icp) {
                (true, _) => Some(true),
                (_, true) => Some(false),
                _ => None,
            },
        })
    }
}

impl SynthArgs {
    /// The generator config: `--config` (or the defaults), the named flags and `--set`, `--out`.
    pub fn into_config(self) -> anyhow::Result<SynthConfig> {
        let sets = self.overrides().map_err(|e| anyhow::anyhow!(e))?;
        let (text, path) = match &self.config {
            Some(p) => (
                std::fs::read_to_string(p).map_err(|e| anyhow::anyhow!("{}: {e}", p.display()))?,
                p.clone(),
            ),
            None => ("{}".to_string(), PathBuf::from("defaults")),
        };
        let mut cfg = bipose_app::dataset::synth_config_from_json(&text, &path, &sets)?;
        cfg.out = self.out;
        Ok(cfg)
    }
}

impl DemoArgs {
    /// The demo options.
    pub fn into_options(self) -> DemoOptions {
        DemoOptions {
            out: self.out,
            sets: self.sets,
            icp: !self.no_icp,
        }
    }
}
