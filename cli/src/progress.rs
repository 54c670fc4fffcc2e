//! Progress display of the commands (indicatif bars on a terminal, one line per epoch otherwise)
//! and the hand-over of the parsed arguments to the library calls.

use anyhow::Result;
use bipose_app::demo::{DemoEvent, DemoOptions};
use bipose_app::eval::{DatasetArg, EvalEvent, EvalOptions};
use bipose_app::infer::{parse_bbox, InferOptions, Region};
use bipose_app::run_dir::EpochRecord;
use bipose_app::run_config::RunConfig;
use bipose_app::train::{TrainEvent, TrainOptions};
use indicatif::{ProgressBar, ProgressStyle};
use std::io::IsTerminal;
use std::path::PathBuf;

fn bar(len: u64, template: &str) -> ProgressBar {
    if !std::io::stderr().is_terminal() {
        return ProgressBar::hidden();
    }
    let pb = ProgressBar::new(len);
    if let Ok(s) = ProgressStyle::with_template(template) {
        pb.set_style(s.progress_chars("=> "));
    }
    pb
}

fn epoch_line(r: &EpochRecord) -> String {
    let val = match (r.val_ad_pct, r.val_ad_mean_mm) {
        (Some(a), Some(m)) => format!(", val ADD(-S)<0.1d {a:.1} % (mean {m:.1} mm)"),
        _ => String::new(),
    };
    format!(
        "epoch {:>3}: loss {:.4} (L_d {:.4}, L_s {:.4}, L_m {:.4}, L_att {:.4}), lr {:.1e}, {:.1} samples/s, {} skipped, {:.1} s{val}",
        r.epoch, r.loss, r.loss_pose, r.loss_s2m, r.loss_m2s, r.loss_att, r.lr, r.samples_per_s, r.skipped, r.seconds
    )
}

/// Shows the events of one training run.
struct TrainDisplay {
    bar: Option<ProgressBar>,
}

impl TrainDisplay {
    fn on(&mut self, e: &TrainEvent) {
        match e {
            TrainEvent::Status(s) => eprintln!("{s}"),
            TrainEvent::EpochStart {
                epoch,
                epochs,
                samples,
                lr,
            } => {
                let pb = bar(
                    *samples as u64,
                    "{prefix} [{bar:30}] {pos}/{len} {msg} (ETA {eta})",
                );
                pb.set_prefix(format!("epoch {}/{epochs} lr {lr:.1e}", epoch + 1));
                self.bar = Some(pb);
            }
            TrainEvent::Step {
                done,
                samples_per_s,
                mean,
                ..
            } => {
                if let Some(pb) = &self.bar {
                    pb.set_position(*done as u64);
                    pb.set_message(format!(
                        "{samples_per_s:.1}/s loss {:.4} L_d {:.4} L_s {:.4} L_m {:.4} L_att {:.4}",
                        mean.total, mean.pose, mean.s2m, mean.m2s, mean.att
                    ));
                }
            }
            TrainEvent::Validating(d, t) => {
                if let Some(pb) = &self.bar {
                    pb.set_message(format!("validating {d}/{t}"));
                }
            }
            TrainEvent::EpochEnd(r) => {
                if let Some(pb) = self.bar.take() {
                    pb.finish_and_clear();
                }
                eprintln!("{}", epoch_line(r));
            }
        }
    }
}

/// `bipose train`.
pub fn train(
    config: Option<PathBuf>,
    sets: Vec<String>,
    resume: Option<PathBuf>,
    out: Option<PathBuf>,
    root: Option<PathBuf>,
    stop_after: Option<usize>,
) -> Result<()> {
    let (cfg, resume_sets) = match (&config, &resume) {
        (Some(c), _) => (Some(RunConfig::load(c, &sets)?), vec![]),
        (None, Some(_)) => (None, sets),
        (None, None) => anyhow::bail!("train needs --config <file> (or --resume <run dir>)"),
    };
    let run_dir = match (&resume, &out, &cfg) {
        (Some(r), _, _) => r.clone(),
        (None, Some(o), _) => o.clone(),
        (None, None, Some(c)) => PathBuf::from("runs").join(&c.name),
        (None, None, None) => anyhow::bail!("train needs --out or --resume"),
    };
    let opts = TrainOptions {
        config: cfg,
        resume_sets,
        run_dir,
        root,
        resume: resume.is_some(),
        stop_after,
    };
    let mut d = TrainDisplay { bar: None };
    let rep = bipose_app::train::run(&opts, &mut |e| d.on(e))?;
    let best = rep
        .best_val_ad_pct
        .map_or_else(|| "-".to_string(), |b| format!("{b:.1} %"));
    println!(
        "trained {} epochs ({} steps) in {:.1} s; best validation ADD(-S)<0.1d {best}; run folder {}",
        rep.epochs_done,
        rep.global_step,
        rep.seconds,
        rep.run_dir.display()
    );
    Ok(())
}

fn eval_display() -> impl FnMut(&EvalEvent) {
    let mut pb: Option<ProgressBar> = None;
    move |e| match e {
        EvalEvent::Status(s) => eprintln!("{s}"),
        EvalEvent::Estimating(d, t) => {
            let b = pb.get_or_insert_with(|| {
                bar(*t as u64, "estimating [{bar:30}] {pos}/{len} (ETA {eta})")
            });
            b.set_position(*d as u64);
            if d == t {
                b.finish_and_clear();
            }
        }
    }
}

/// `bipose eval`.
#[allow(clippy::too_many_arguments)]
pub fn eval(
    dataset: String,
    checkpoint: Option<PathBuf>,
    results: Option<PathBuf>,
    root: Option<PathBuf>,
    all_instances: bool,
    split: String,
    out: Option<PathBuf>,
    limit: Option<usize>,
    objects: Vec<u32>,
    icp: bool,
    pose_sets: Vec<String>,
    no_bop_ar: bool,
) -> Result<()> {
    let dataset = DatasetArg::parse(&dataset)?;
    let out = out.unwrap_or_else(|| bipose_app::eval::default_out(&dataset));
    let opts = EvalOptions {
        dataset,
        root,
        checkpoint,
        results,
        all_instances,
        split,
        out,
        limit,
        objects,
        icp,
        pose_sets,
    };
    let bop = bipose_app::eval::BopArOptions { enabled: !no_bop_ar };
    let rep = bipose_app::eval::run_with(&opts, bop, &mut eval_display())?;
    print!("{}", rep.table.to_markdown());
    println!(
        "{} GT instances{} ({} without an estimate); ADD(-S)<0.1d ALL {:.2} %, mean over objects {:.2} %",
        rep.instances,
        if rep.used_targets { " from test_targets_bop19.json" } else { "" },
        rep.missing,
        rep.table.all.ad_recall_pct,
        rep.table.mean.ad_recall_pct
    );
    print!("{}", rep.bop19_text.as_deref().unwrap_or_default());
    if let Some(ms) = rep.ms_per_instance {
        println!("{ms:.1} ms per instance (preprocessing, network, pose step, and ICP when on; one of the parallel workers)");
    }
    for f in &rep.files {
        println!("wrote {}", f.display());
    }
    Ok(())
}

/// `bipose infer`.
#[allow(clippy::too_many_arguments)]
pub fn infer(
    checkpoint: PathBuf,
    rgb: PathBuf,
    depth: PathBuf,
    mask: Option<PathBuf>,
    bbox: Option<String>,
    camera: PathBuf,
    object: Option<u32>,
    model: Option<PathBuf>,
    overlay: Option<PathBuf>,
    seed: u64,
    icp: bool,
) -> Result<()> {
    let region = match (mask, bbox) {
        (Some(m), _) => Region::Mask(m),
        (None, Some(b)) => Region::BBox(parse_bbox(&b)?),
        (None, None) => anyhow::bail!("infer needs --mask or --bbox"),
    };
    let opts = InferOptions {
        checkpoint,
        rgb,
        depth,
        region,
        camera,
        object,
        model,
        overlay,
        seed,
        icp,
    };
    let out = bipose_app::infer::run(&opts)?;
    println!("{}", serde_json::to_string_pretty(&out)?);
    Ok(())
}

/// `bipose synth`.
pub fn synth(config: Option<PathBuf>, sets: Vec<String>, out: PathBuf) -> Result<()> {
    let (text, path) = match &config {
        Some(p) => (
            std::fs::read_to_string(p).map_err(|e| anyhow::anyhow!("{}: {e}", p.display()))?,
            p.clone(),
        ),
        None => ("{}".to_string(), PathBuf::from("defaults")),
    };
    let mut cfg = bipose_app::dataset::synth_config_from_json(&text, &path, &sets)?;
    cfg.out = out;
    let pb = bar(0, "rendering [{bar:30}] {pos}/{len} (ETA {eta})");
    let rep = bipose_synth::generate_dataset(&cfg, &|d, t| {
        pb.set_length(t as u64);
        pb.set_position(d as u64);
    })?;
    pb.finish_and_clear();
    println!(
        "wrote {} train and {} test frames of objects {:?} to {} in {:.1} s (mean visib_fract {:.2})",
        rep.train_frames,
        rep.test_frames,
        rep.obj_ids,
        rep.out.display(),
        rep.seconds,
        rep.mean_visib_fract_test
    );
    Ok(())
}

/// `bipose masks`.
pub fn masks(root: PathBuf, split: String, delta_mm: f64) -> Result<()> {
    let pb = bar(0, "masks [{bar:30}] {pos}/{len} (ETA {eta})");
    let rep = bipose_synth::masks::compute_masks_with(&root, &split, delta_mm, &|d, t| {
        pb.set_length(t as u64);
        pb.set_position(d as u64);
    })?;
    pb.finish_and_clear();
    println!(
        "{} scenes, {} images, {} instances (mean visib_fract {:.3}) in {:.1} s",
        rep.scenes, rep.images, rep.instances, rep.mean_visib_fract, rep.seconds
    );
    Ok(())
}

/// `bipose demo`.
pub fn demo(out: PathBuf, sets: Vec<String>, icp: bool) -> Result<()> {
    let mut d = TrainDisplay { bar: None };
    let mut ev = eval_display();
    let rep = bipose_app::demo::run(&DemoOptions { out, sets, icp }, &mut |e| match e {
        DemoEvent::Status(s) => eprintln!("{s}"),
        DemoEvent::Train(t) => d.on(t),
        DemoEvent::Eval(x) => ev(x),
    })?;
    print!("{}", rep.table_markdown);
    println!(
        "demo: ADD(-S)<0.1d on {} held-out test instances: {:.1} % (mean over objects {:.1} %); {} epochs",
        rep.test_instances, rep.test_ad_pct, rep.test_ad_mean_pct, rep.epochs
    );
    println!(
        "time: generate {:.1} s, train {:.1} s, eval {:.1} s, infer {:.1} s, total {:.1} s",
        rep.seconds[0], rep.seconds[1], rep.seconds[2], rep.seconds[3], rep.seconds[4]
    );
    println!(
        "infer on the first test crop: t = {:?} mm, score {:.2}",
        rep.infer.t_mm, rep.infer.score
    );
    println!(
        "wrote {}/{{eval/table.json, eval/curves.png, eval/results.csv, overlay.png, demo.json}}",
        rep.out.display()
    );
    Ok(())
}
