//! Where a training run's time goes, sample by sample: rendering, crop and point sampling, the
//! network's forward and backward (per op and per GEMM shape), Adam.
//!
//! ```text
//! cargo run --release -p bipose-app --example train_profile -- --config configs/synth-ycbv.json \
//!     [--samples 40] [--threads 1] [--root out/synth-ycbv]
//! ```
//! Opens the run config's dataset as `bipose train` does, builds a fresh network, then takes
//! `--samples` training samples of epoch 0 one by one (one training step and one Adam step
//! each, as a run with `accumulate = 1`) with the timers of `bipose_tensor::profile` on, after
//! two warm-up samples. Prints Markdown tables: the parts of a step, the slowest ops of each pass,
//! the slowest GEMM shapes (GFLOP/s against this run's FMA peak on `--threads` threads).

#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::path::PathBuf;
use std::time::Instant;

use bipose_app::dataset::Source;
use bipose_app::run_config::RunConfig;
use bipose_model::{train_step, Network, TrainItem};
use bipose_tensor::gemm::fma_peak_pool_gflops;
use bipose_tensor::{profile, seeded_rng, Adam, AdamConfig, ParamStore};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<String> = std::env::args().collect();
    let get = |k: &str| {
        args.iter()
            .position(|a| a == k)
            .and_then(|i| args.get(i + 1))
            .cloned()
    };
    bipose_tensor::malloc::keep_freed_memory();
    let config = PathBuf::from(get("--config").unwrap_or_else(|| "configs/synth-ycbv.json".into()));
    let samples: usize = get("--samples").and_then(|r| r.parse().ok()).unwrap_or(40);
    let threads: usize = get("--threads").and_then(|r| r.parse().ok()).unwrap_or(1);
    rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build_global()?;

    let cfg = RunConfig::load(&config, &[])?;
    let root = get("--root")
        .map(PathBuf::from)
        .or_else(|| cfg.dataset.root.clone())
        .expect("the config names no dataset.root: give --root");
    let pre = cfg.model_config(&[])?;
    let mut src = Source::open(&cfg.dataset, &root, pre.n_points, pre.crop_size, &|_, _| {})?;
    src.pre.depth_filter = pre.depth_filter;
    let mcfg = cfg.model_config(&src.obj_ids)?;
    let mut store = ParamStore::new();
    let net = Network::new(&mcfg, &mut store, &mut seeded_rng(cfg.train.seed))?;
    let mut adam = Adam::new(AdamConfig::default());
    let per_epoch = cfg.train.samples_per_epoch;
    let seed = cfg.train.seed;
    let step = |k: usize, store: &mut ParamStore, adam: &mut Adam| {
        let s = src.train_sample(seed, 0, k, per_epoch, &[]).unwrap();
        let items = [TrainItem {
            sample: &s,
            model: &src.models[&s.obj_id],
            symmetries: src.symmetries.get(&s.obj_id).map_or(&[], |v| v.as_slice()),
        }];
        let out = train_step(&net, store, &items, 0).unwrap();
        adam.step(store, &out.grads, 1e-4).unwrap();
    };
    for k in 0..2 {
        step(k, &mut store, &mut adam);
    }
    let peak = fma_peak_pool_gflops(0.3);
    let load0 = profile::loadavg();
    profile::take();
    profile::enable(true);
    let t0 = Instant::now();
    for k in 2..2 + samples {
        step(k, &mut store, &mut adam);
    }
    let wall = t0.elapsed().as_secs_f64() / samples as f64;
    profile::enable(false);
    let rec = profile::take();
    println!(
        "## `{}` training sample ({} points, crop {}), {threads} thread(s)\n",
        cfg.name, mcfg.n_points, mcfg.crop_size
    );
    println!(
        "{} · FMA peak of the {threads} thread(s), same run: {peak:.0} GFLOP/s · load {load0} → {} · {samples} samples, {:.1} samples/s\n",
        profile::cpu_model(),
        profile::loadavg(),
        1.0 / wall
    );
    print!("{}", rec.markdown(samples, wall, peak, 12));
    Ok(())
}
