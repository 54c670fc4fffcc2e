//! Benchmark of the network on procedural samples.
//!
//! `cargo run --release -p bipose-model --example bench -- --preset paper|cpu|tiny [--reps R] [--infer-only] [--default-malloc]`
//!
//! Prints, for the preset: inference latency per sample (network with the per-object cache, pose
//! step, total), training time per sample (forward, backward, Adam; one sample alone and a batch of
//! 2 data-parallel on the 2 cores), peak resident memory (VmHWM), the analytic FLOP count and the
//! achieved GFLOP/s.

use bipose_model::flops::MacCount;
use bipose_model::synthetic::{object, pose, sample};
use bipose_model::{infer, train_step, ModelCache, ModelConfig, ModelInput, Network, TrainItem};
use bipose_tensor::{seeded_rng, Adam, AdamConfig, ParamStore};
use std::time::Instant;

fn vm_hwm_mib() -> f64 {
    std::fs::read_to_string("/proc/self/status")
        .ok()
        .and_then(|s| {
            s.lines()
                .find(|l| l.starts_with("VmHWM:"))
                .and_then(|l| l.split_whitespace().nth(1))
                .and_then(|v| v.parse::<f64>().ok())
        })
        .map(|kb| kb / 1024.0)
        .unwrap_or(f64::NAN)
}

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(|a, b| a.partial_cmp(b).unwrap_or(std::cmp::Ordering::Equal));
    v[v.len() / 2]
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<String> = std::env::args().collect();
    let get = |k: &str| {
        args.iter()
            .position(|a| a == k)
            .and_then(|i| args.get(i + 1))
            .cloned()
    };
    if !args.iter().any(|a| a == "--default-malloc") {
        bipose_tensor::malloc::keep_freed_memory();
    }
    let preset = get("--preset").unwrap_or_else(|| "cpu".into());
    let reps: usize = get("--reps").and_then(|r| r.parse().ok()).unwrap_or(5);
    let cfg = ModelConfig::preset(&preset)?;
    let mut store = ParamStore::new();
    let mut rng = seeded_rng(0);
    let net = Network::new(&cfg, &mut store, &mut rng)?;
    let obj = object(cfg.object_ids[0], cfg.n_points, 1);
    let samples: Vec<_> = (0..2)
        .map(|k| {
            sample(
                &cfg,
                &obj,
                &pose([0.3 + k as f64, -0.2, 0.5], [0.01, -0.02, 0.7]),
                2 + k as u64,
            )
        })
        .collect();
    let macs = MacCount::of(&cfg);
    println!(
        "preset {preset}: {} parameters, N = {}, crop {}",
        store.num_scalars(),
        cfg.n_points,
        cfg.crop_size
    );
    println!("MACs per sample: cnn {:.2} G, scene {:.2} G, model side {:.2} G, attention {:.2} G, heads {:.2} G", macs.cnn as f64 / 1e9, macs.scene as f64 / 1e9, macs.model_side as f64 / 1e9, macs.attention as f64 / 1e9, macs.heads as f64 / 1e9);

    // Inference.
    let t = Instant::now();
    let cache = ModelCache::build(
        &net,
        &store,
        obj.obj_id,
        &ModelInput::from_object(&cfg, &obj)?,
    )?;
    let cache_ms = t.elapsed().as_secs_f64() * 1e3;
    let _ = infer(&net, &store, &samples[0], &obj, &cache)?; // warm-up
    let (mut nw, mut ps, mut tot) = (Vec::new(), Vec::new(), Vec::new());
    for _ in 0..reps {
        let r = infer(&net, &store, &samples[0], &obj, &cache)?;
        nw.push(r.timings.network_ms);
        ps.push(r.timings.pose_ms);
        tot.push(r.timings.total_ms);
    }
    let (nw, ps, tot) = (median(nw), median(ps), median(tot));
    println!("inference (median of {reps}): network {nw:.1} ms, pose step {ps:.1} ms, total {tot:.1} ms; per-object cache {cache_ms:.1} ms");
    println!(
        "inference: {:.2} GFLOP → {:.1} GFLOP/s in the network",
        macs.inference_flops() / 1e9,
        macs.inference_flops() / 1e9 / (nw / 1e3)
    );

    if args.iter().any(|a| a == "--infer-only") {
        return Ok(());
    }

    // Training, one sample.
    let items: Vec<TrainItem<'_>> = samples
        .iter()
        .map(|s| TrainItem {
            sample: s,
            model: &obj,
            symmetries: &[],
        })
        .collect();
    let mut adam = Adam::new(AdamConfig::default());
    let _ = train_step(&net, &store, &items[..1], 0)?; // warm-up
    let (mut fw, mut bw, mut ad, mut one) = (Vec::new(), Vec::new(), Vec::new(), Vec::new());
    for _ in 0..reps {
        let t0 = Instant::now();
        let out = train_step(&net, &store, &items[..1], 0)?;
        let t1 = Instant::now();
        adam.step(&mut store, &out.grads, 1e-4)?;
        let t2 = Instant::now();
        fw.push(out.timings[0].forward_ms);
        bw.push(out.timings[0].backward_ms);
        ad.push((t2 - t1).as_secs_f64() * 1e3);
        one.push((t2 - t0).as_secs_f64() * 1e3);
    }
    let (fw, bw, ad, one) = (median(fw), median(bw), median(ad), median(one));
    println!("training, 1 sample (median of {reps}): forward {fw:.1} ms, backward {bw:.1} ms, Adam {ad:.1} ms, step {one:.1} ms");
    println!(
        "training: {:.2} GFLOP → {:.1} GFLOP/s",
        macs.training_flops() / 1e9,
        macs.training_flops() / 1e9 / ((fw + bw) / 1e3)
    );

    // Training, a batch of 2 on the 2 cores (one graph per sample), Adam once per batch.
    let mut b2 = Vec::new();
    for _ in 0..reps {
        let t0 = Instant::now();
        let out = train_step(&net, &store, &items, 0)?;
        adam.step(&mut store, &out.grads, 1e-4)?;
        b2.push((Instant::now() - t0).as_secs_f64() * 1e3);
    }
    let b2 = median(b2);
    println!(
        "training, batch of 2 in parallel: {b2:.1} ms per step = {:.1} ms per sample",
        b2 / 2.0
    );
    println!("peak memory (VmHWM): {:.0} MiB", vm_hwm_mib());
    Ok(())
}
