//! Where one training step's time goes: per op (forward, backward), per GEMM shape, Adam.
//!
//! ```text
//! cargo run --release -p bipose-model --example profile -- --preset tiny|cpu|paper [--steps 5] [--threads 2]
//! ```
//! Runs one warm-up step, then `--steps` one-sample training steps (forward, backward, Adam) of
//! the preset on procedural samples with the timers of `bipose_tensor::profile` on, and prints
//! Markdown tables (ms per step, share of the step; GEMM rows with GFLOP/s and the share of this
//! run's FMA peak on `--threads` threads). The op rows add up to the step; GEMM rows overlap them.

#![allow(clippy::unwrap_used)]

use std::time::Instant;

use bipose_model::synthetic::{object, pose, sample};
use bipose_model::{train_step, ModelConfig, Network, TrainItem};
use bipose_tensor::gemm::fma_peak_pool_gflops;
use bipose_tensor::profile;
use bipose_tensor::{seeded_rng, Adam, AdamConfig, ParamStore};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<String> = std::env::args().collect();
    let get = |k: &str| {
        args.iter()
            .position(|a| a == k)
            .and_then(|i| args.get(i + 1))
            .cloned()
    };
    bipose_tensor::malloc::keep_freed_memory();
    let preset = get("--preset").unwrap_or_else(|| "tiny".into());
    let steps: usize = get("--steps").and_then(|r| r.parse().ok()).unwrap_or(5);
    let threads: usize = get("--threads").and_then(|r| r.parse().ok()).unwrap_or(2);
    rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build_global()?;

    let cfg = ModelConfig::preset(&preset)?;
    let mut store = ParamStore::new();
    let mut rng = seeded_rng(0);
    let net = Network::new(&cfg, &mut store, &mut rng)?;
    let obj = object(cfg.object_ids[0], cfg.n_points, 1);
    let s = sample(&cfg, &obj, &pose([0.3, -0.2, 0.5], [0.01, -0.02, 0.7]), 2);
    let items = [TrainItem {
        sample: &s,
        model: &obj,
        symmetries: &[],
    }];
    let mut adam = Adam::new(AdamConfig::default());
    let out = train_step(&net, &store, &items, 0)?; // warm-up (allocations, caches)
    adam.step(&mut store, &out.grads, 1e-4)?;

    let peak = fma_peak_pool_gflops(0.3);
    let load0 = profile::loadavg();
    profile::take();
    profile::enable(true);
    let t0 = Instant::now();
    for _ in 0..steps {
        let out = train_step(&net, &store, &items, 0)?;
        adam.step(&mut store, &out.grads, 1e-4)?;
    }
    let wall = t0.elapsed().as_secs_f64() / steps as f64;
    profile::enable(false);
    let rec = profile::take();
    println!("## `{preset}` training step, one sample, {threads} thread(s)");
    println!();
    println!(
        "{} · FMA peak of the {threads} thread(s), same run: {peak:.0} GFLOP/s · load {load0} → {} · {steps} steps",
        profile::cpu_model(),
        profile::loadavg()
    );
    println!();
    print!("{}", rec.markdown(steps, wall, peak, 15));
    Ok(())
}
