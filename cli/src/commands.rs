//! What each command does with its parsed arguments: build the options ([`crate::args`]), run the
//! application with a progress display ([`crate::progress`]), print the report.

use crate::args::{
    Cli, Command, DemoArgs, EvalArgs, ExportSamplesArgs, InferArgs, MasksArgs, SensorFitArgs,
    SynthArgs, TrainArgs,
};
use crate::progress::{bar, eval_display, TrainDisplay};
use anyhow::Result;
use bipose_app::demo::DemoEvent;
use std::process::ExitCode;
use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};
use std::sync::Arc;

/// Exit code of a run stopped by Ctrl-C / SIGTERM (128 + SIGINT, the shell's convention).
const INTERRUPTED: u8 = 130;

/// Runs one command; an error is printed as one line and gives exit code 1.
pub fn run(cli: Cli) -> ExitCode {
    bipose_tensor::malloc::keep_freed_memory();
    let done = |r: Result<()>| r.map(|()| ExitCode::SUCCESS);
    let result = match cli.command {
        Command::Train(a) => train(a),
        Command::Eval(a) => done(eval(a)),
        Command::Infer(a) => done(infer(a)),
        Command::Synth(a) => done(synth(a)),
        Command::Masks(a) => done(masks(a)),
        Command::Demo(a) => done(demo(a)),
        Command::SensorFit(a) => done(sensor_fit(a)),
        Command::ExportSamples(a) => done(export_samples(a)),
    };
    match result {
        Ok(code) => code,
        Err(e) => {
            let msg = format!("{e}").replace('\n', " ");
            eprintln!("error: {msg}");
            ExitCode::FAILURE
        }
    }
}

/// The stop flag of `bipose train`: the first Ctrl-C (SIGINT) or SIGTERM raises it (training
/// finishes the running step and writes `last/`); a second one exits at once with code 130.
/// Exiting mid-write is safe: checkpoints and JSON files are replaced atomically, so the old
/// `last/` stays valid, and the run folder's lock, left behind, is taken over as stale.
fn stop_on_ctrl_c() -> Result<Arc<AtomicBool>> {
    let stop = Arc::new(AtomicBool::new(false));
    let flag = Arc::clone(&stop);
    let hits = AtomicUsize::new(0);
    ctrlc::set_handler(move || {
        if hits.fetch_add(1, Ordering::SeqCst) == 0 {
            flag.store(true, Ordering::SeqCst);
            eprintln!(
                "stopping after the current step and saving last/ (press Ctrl-C again to exit at once)"
            );
        } else {
            eprintln!("exiting at once; last/ keeps the previous checkpoint");
            std::process::exit(i32::from(INTERRUPTED));
        }
    })?;
    Ok(stop)
}

/// `bipose train`.
fn train(a: TrainArgs) -> Result<ExitCode> {
    let mut opts = a.into_options()?;
    opts.stop = Some(stop_on_ctrl_c()?);
    let mut d = TrainDisplay::default();
    let rep = bipose_app::train::run(&opts, &mut |e| d.on(e))?;
    d.finish();
    if let Some(i) = &rep.interrupted {
        eprintln!(
            "interrupted: last/ holds epoch {} at sample {}/{} (step {}); resume with: {}",
            i.epoch + 1,
            i.samples_done,
            i.samples,
            i.global_step,
            rep.resume_command()
        );
        return Ok(ExitCode::from(INTERRUPTED));
    }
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
    Ok(ExitCode::SUCCESS)
}

/// `bipose eval`.
fn eval(a: EvalArgs) -> Result<()> {
    let (opts, bop) = a.into_options()?;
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
    if let Some(why) = &rep.bop19_skipped {
        println!("BOP19 score not computed: {why}");
    }
    if let Some(ms) = rep.ms_per_instance {
        println!("{ms:.1} ms per instance (preprocessing, network, pose step, and ICP when on; one of the parallel workers)");
    }
    if let Some(ms) = rep.registration_ms {
        println!("{ms:.1} ms of it registration (ICP, bipose's addition)");
    }
    if let Some(s) = &rep.seeds {
        let wins: Vec<String> = s.wins.iter().map(|(k, n)| format!("{k} {n}")).collect();
        println!(
            "seeded registration: {} ({} of {} fell back to the wide search; per instance in seeds.json)",
            wins.join(", "),
            s.fell_back,
            s.total
        );
    }
    for f in &rep.files {
        println!("wrote {}", f.display());
    }
    if let Some(w) = &rep.results_warning {
        eprintln!("{w}");
    }
    Ok(())
}

/// `bipose infer`.
fn infer(a: InferArgs) -> Result<()> {
    let out = bipose_app::infer::run(&a.into_options()?)?;
    println!("{}", serde_json::to_string_pretty(&out)?);
    Ok(())
}

/// `bipose synth`.
fn synth(a: SynthArgs) -> Result<()> {
    let cfg = a.into_config()?;
    let pb = bar(0, "rendering [{bar:30}] {pos}/{len} (ETA {eta})");
    let rep = bipose_synth::generate_dataset(&cfg, &|d, t| {
        pb.set_length(t as u64);
        pb.set_position(d as u64);
    })?;
    pb.finish_and_clear();
    for (id, name, why) in &rep.untextured {
        eprintln!("note: object {id} ({name}) renders with vertex or flat colour: {why}");
    }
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
fn masks(a: MasksArgs) -> Result<()> {
    if a.check_gt_info {
        return check_gt_info(&a);
    }
    let pb = bar(0, "masks [{bar:30}] {pos}/{len} (ETA {eta})");
    let rep = bipose_synth::masks::compute_masks_with(&a.root, &a.split, &a.params(), &|d, t| {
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

/// `bipose masks --check-gt-info`: one summary line.
fn check_gt_info(a: &MasksArgs) -> Result<()> {
    let pb = bar(0, "gt info [{bar:30}] {pos}/{len} (ETA {eta})");
    let rep = bipose_synth::masks::check_gt_info(&a.root, &a.split, a.pixel_centre(), &|d, t| {
        pb.set_length(t as u64);
        pb.set_position(d as u64);
    })?;
    pb.finish_and_clear();
    let s = &rep.summary;
    println!(
        "{} GT instances of {} ({} scenes, pixel centres {:?}): bbox_obj equal {:.1} %, within ±1 px {:.1} %; \
         px_count_all relative error median {:.3} %, max {:.3} %, within 1 % {:.1} %; {:.1} s",
        s.instances,
        a.split,
        rep.scenes,
        rep.pixel_centre,
        100.0 * s.bbox_equal,
        100.0 * s.bbox_within_1px,
        100.0 * s.px_rel_err_median,
        100.0 * s.px_rel_err_max,
        100.0 * s.px_within_1pct,
        rep.seconds
    );
    Ok(())
}

/// `bipose demo`.
fn demo(a: DemoArgs) -> Result<()> {
    let mut d = TrainDisplay::default();
    let mut ev = eval_display();
    let rep = bipose_app::demo::run(&a.into_options(), &mut |e| match e {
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

/// `bipose sensor-fit`.
fn sensor_fit(a: SensorFitArgs) -> Result<()> {
    let out = a.out.clone();
    let opts = a.into_options()?;
    let rep = bipose_app::sensor_fit_cmd::run(&opts, &mut |s| eprintln!("{s}"))?;
    print!("{}", rep.to_markdown());
    println!();
    print!("{}", rep.per_object_markdown());
    if let Some(n) = &rep.fitted_noise {
        println!(
            "\nfitted depth noise (train): {}",
            serde_json::to_string(n)?
        );
    }
    println!("{:.1} s", rep.seconds);
    if let Some(p) = out {
        std::fs::write(&p, serde_json::to_string_pretty(&rep)?)
            .map_err(|e| anyhow::anyhow!("{}: {e}", p.display()))?;
        println!("wrote {}", p.display());
    }
    Ok(())
}

/// `bipose export-samples`.
fn export_samples(a: ExportSamplesArgs) -> Result<()> {
    use bipose_app::export_samples::ExportEvent;
    let opts = a.into_options()?;
    let pb = bar(0, "export [{bar:30}] {pos}/{len} samples {msg} (ETA {eta})");
    let rep = bipose_app::export_samples::run(&opts, &mut |e| match e {
        ExportEvent::Status(s) => pb.suspend(|| eprintln!("{s}")),
        ExportEvent::Start {
            shards,
            kept,
            samples,
        } => {
            pb.set_length(*samples as u64);
            if *kept > 0 {
                pb.suspend(|| eprintln!("{kept} of {shards} shards already complete: kept"));
            }
        }
        ExportEvent::Progress {
            done,
            samples_per_s,
            ..
        } => {
            pb.set_position(*done as u64);
            pb.set_message(format!("{samples_per_s:.1}/s"));
        }
    })?;
    pb.finish_and_clear();
    println!(
        "wrote {} shards ({} samples, {} redrawn; {} shards kept) of shards {}..{} (of {}) to {} in {:.1} s ({:.1} samples/s)",
        rep.shards_written,
        rep.samples_written,
        rep.redrawn,
        rep.shards_kept,
        rep.range.start,
        rep.range.end,
        rep.shards_total,
        rep.out.display(),
        rep.seconds,
        rep.samples_per_s
    );
    println!(
        "train with: python -m bipose_torch.train --shards {0} --config {0}/model_config.json --out RUN",
        rep.out.display()
    );
    Ok(())
}
