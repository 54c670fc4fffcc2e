//! Writes a synthetic BOP dataset (until the `bipose synth` CLI exists).
//!
//! ```text
//! cargo run --release -p bipose-data --example synth_dataset -- \
//!     --models procedural|<models dir> --out <dir> [--train N] [--test M] \
//!     [--visib a..b] [--seed S] [--objects 1,5,6] [--no-noise | --fitted-noise]
//! ```

use std::path::PathBuf;
use std::process::ExitCode;

use bipose_synth::config::{ColorNoise, DepthNoise, ModelSource, SynthConfig};
use bipose_synth::dataset::generate_dataset;

fn parse(args: &[String]) -> Result<SynthConfig, String> {
    // The named benchmark sets (scripts/synth-lm.sh, synth-lmo.sh) keep the depth noise they
    // were defined with; --fitted-noise renders with the model fitted to real depth.
    let mut cfg = SynthConfig {
        depth_noise: DepthNoise::legacy(),
        ..SynthConfig::default()
    };
    let mut it = args.iter();
    while let Some(flag) = it.next() {
        let mut value = || {
            it.next()
                .cloned()
                .ok_or_else(|| format!("{flag} needs a value"))
        };
        match flag.as_str() {
            "--models" => {
                let v = value()?;
                cfg.models = if v == "procedural" {
                    ModelSource::Procedural
                } else {
                    ModelSource::Dir(PathBuf::from(v))
                };
            }
            "--out" => cfg.out = PathBuf::from(value()?),
            "--train" => {
                cfg.train_per_object = value()?.parse().map_err(|e| format!("--train: {e}"))?
            }
            "--test" => {
                cfg.test_per_object = value()?.parse().map_err(|e| format!("--test: {e}"))?
            }
            "--seed" => cfg.seed = value()?.parse().map_err(|e| format!("--seed: {e}"))?,
            "--visib" => {
                let v = value()?;
                let (a, b) = v
                    .split_once("..")
                    .ok_or_else(|| format!("--visib: expected a..b, got {v}"))?;
                let a: f64 = a.parse().map_err(|e| format!("--visib: {e}"))?;
                let b: f64 = b.parse().map_err(|e| format!("--visib: {e}"))?;
                cfg.visib_range = Some((a, b));
            }
            "--objects" => {
                cfg.obj_ids = value()?
                    .split(',')
                    .map(|s| {
                        s.trim()
                            .parse::<u32>()
                            .map_err(|e| format!("--objects: {e}"))
                    })
                    .collect::<Result<_, _>>()?;
            }
            "--fitted-noise" => cfg.depth_noise = DepthNoise::default(),
            "--no-noise" => {
                cfg.depth_noise = DepthNoise::none();
                cfg.color_noise = ColorNoise::none();
            }
            other => return Err(format!("unknown argument {other}")),
        }
    }
    Ok(cfg)
}

fn main() -> ExitCode {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let cfg = match parse(&args) {
        Ok(c) => c,
        Err(e) => {
            eprintln!("error: {e}");
            return ExitCode::from(2);
        }
    };
    let progress = |done: usize, total: usize| {
        if done == total || done.checked_rem(50) == Some(0) {
            eprintln!("{done}/{total} frames");
        }
    };
    match generate_dataset(&cfg, &progress) {
        Ok(r) => {
            println!(
                "wrote {} train + {} test frames of objects {:?} to {} in {:.1} s (mean test visib_fract {:.3}, {:.2} viewpoints per frame)",
                r.train_frames,
                r.test_frames,
                r.obj_ids,
                r.out.display(),
                r.seconds,
                r.mean_visib_fract_test,
                r.mean_attempts
            );
            ExitCode::SUCCESS
        }
        Err(e) => {
            eprintln!("error: {e}");
            ExitCode::FAILURE
        }
    }
}
