//! BOP19 MSSD / MSPD of a results CSV (bop_toolkit `eval_bop19_pose.py` without VSD,
//! which needs depth images and a renderer: the application provides those).
//!
//! ```text
//! cargo run --release -p bipose-metrics --example bop19 -- \
//!     --dataset ../shared/data/lmo \
//!     --results ../shared/data/bop-results/cnos-fastsammegapose_lmo-test_16ab01bd-f020-4194-9750-d42fc7f875d2.csv \
//!     [--split test] [--json outcome.json]
//! ```
//!
//! Prints AR_MSSD, AR_MSPD, the recall at each threshold, per-object ARs and the times.

use bipose_metrics::bop19::{evaluate, Bop19Data, Params};
use bipose_metrics::csv::read_bop_csv;
use std::path::PathBuf;
use std::time::Instant;

fn main() {
    if let Err(e) = run() {
        eprintln!("error: {e}");
        std::process::exit(1);
    }
}

fn run() -> Result<(), Box<dyn std::error::Error>> {
    let mut dataset = None;
    let mut results = None;
    let mut split = "test".to_string();
    let mut json = None;
    let mut args = std::env::args().skip(1);
    while let Some(a) = args.next() {
        let mut value = || args.next().ok_or_else(|| format!("{a} needs a value"));
        match a.as_str() {
            "--dataset" => dataset = Some(PathBuf::from(value()?)),
            "--results" => results = Some(PathBuf::from(value()?)),
            "--split" => split = value()?,
            "--json" => json = Some(PathBuf::from(value()?)),
            other => return Err(format!("unknown argument {other}").into()),
        }
    }
    let dataset = dataset.ok_or("--dataset DIR is required")?;
    let results = results.ok_or("--results CSV is required")?;

    let t0 = Instant::now();
    let data = Bop19Data::read(&dataset, &split)?;
    let estimates = read_bop_csv(&results)?;
    let load_s = t0.elapsed().as_secs_f64();
    let t1 = Instant::now();
    let out = evaluate(&data, &estimates, &Params::for_dataset(&data.name), None)?;
    let eval_s = t1.elapsed().as_secs_f64();

    println!(
        "dataset {} ({} objects, symmetric {:?})",
        out.dataset,
        data.objects.len(),
        out.symmetric_objects
    );
    println!(
        "estimates {} (evaluated {}, not a target {}, beyond inst_count {}); valid GT instances {}",
        out.counts.estimates,
        out.counts.evaluated,
        out.counts.not_target,
        out.counts.beyond_inst_count,
        out.counts.valid_gt_instances
    );
    for m in [&out.mssd, &out.mspd] {
        let line: Vec<String> = m
            .recalls
            .iter()
            .map(|r| format!("{}:{:.4}", r.threshold, r.recall))
            .collect();
        println!("{} recalls {}", m.error_type, line.join(" "));
        let objs: Vec<String> = m
            .per_object
            .iter()
            .map(|(id, o)| format!("{id}:{:.4}", o.ar))
            .collect();
        println!("{} per-object AR {}", m.error_type, objs.join(" "));
    }
    println!("AR_MSSD {}", out.mssd.ar);
    println!("AR_MSPD {}", out.mspd.ar);
    match out.ar {
        Some(ar) => println!("AR {ar}"),
        None => println!(
            "AR_VSD not computed: {}",
            out.vsd_skipped.as_deref().unwrap_or("unknown reason")
        ),
    }
    println!(
        "time: load {load_s:.3} s, evaluate MSSD+MSPD {eval_s:.3} s ({} rayon threads)",
        rayon::current_num_threads()
    );
    if let Some(path) = json {
        out.write_json(&path)?;
        println!("wrote {}", path.display());
    }
    Ok(())
}
