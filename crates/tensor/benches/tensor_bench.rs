//! GEMM throughput and pointwise-MLP forward+backward timing.
//!
//! Run: `cargo bench -p bipose-tensor --bench tensor_bench`. Prints GFLOP/s (2·m·k·n per product)
//! for four shapes with 1 and 2 rayon threads (local pools), and the time of forward+backward of a
//! pointwise MLP 6→64→128→512→1024 (linear + ReLU) on N = 1000 points. Each number is the median of
//! 7 samples; each sample repeats the work until it lasts at least 50 ms. Also times
//! forward+backward of three colour-CNN convolutions.

#![allow(clippy::unwrap_used)]

use std::time::Instant;

use bipose_tensor::gemm::gemm;
use bipose_tensor::{seeded_rng, Conv2dParams, Graph, Init, ParamStore, VarBuilder};
use ndarray::Array2;

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(|a, b| a.total_cmp(b));
    v[v.len() / 2]
}

/// Median seconds per call of `f`, once per pool, with the pools' samples interleaved (so a
/// change of machine load hits both thread counts alike).
fn time_pools(pools: &[(usize, rayon::ThreadPool)], f: impl Fn() + Sync) -> Vec<f64> {
    let reps: Vec<usize> = pools
        .iter()
        .map(|(_, p)| {
            p.install(|| {
                f();
                let t0 = Instant::now();
                f();
                let one = t0.elapsed().as_secs_f64().max(1e-6);
                ((0.05 / one).ceil() as usize).max(1)
            })
        })
        .collect();
    let mut samples = vec![Vec::new(); pools.len()];
    for _ in 0..7 {
        for (i, (_, p)) in pools.iter().enumerate() {
            let s = p.install(|| {
                let t = Instant::now();
                for _ in 0..reps[i] {
                    f();
                }
                t.elapsed().as_secs_f64() / reps[i] as f64
            });
            samples[i].push(s);
        }
    }
    samples.into_iter().map(median).collect()
}

fn loadavg() -> String {
    std::fs::read_to_string("/proc/loadavg")
        .map(|s| s.split_whitespace().take(3).collect::<Vec<_>>().join(" "))
        .unwrap_or_else(|_| "n/a".into())
}

fn main() {
    let shapes = [
        (1000, 64, 128),
        (1000, 256, 512),
        (1000, 512, 1024),
        (1000, 512, 1000),
    ];
    let pools: Vec<(usize, rayon::ThreadPool)> = [1usize, 2]
        .iter()
        .map(|&n| {
            (
                n,
                rayon::ThreadPoolBuilder::new()
                    .num_threads(n)
                    .build()
                    .unwrap(),
            )
        })
        .collect();
    println!("load average at start: {}", loadavg());
    println!("| product (m×k)·(k×n) | threads | raw gemm GFLOP/s | Var::matmul GFLOP/s |");
    println!("|---|---|---|---|");
    for &(m, k, n) in &shapes {
        let a = Array2::from_shape_fn((m, k), |(i, j)| ((i * 3 + j) % 7) as f32 * 0.1);
        let b = Array2::from_shape_fn((k, n), |(i, j)| ((i + 2 * j) % 5) as f32 * 0.1);
        let flops = 2.0 * (m * k * n) as f64;
        let c = std::sync::Mutex::new(Array2::<f32>::zeros((m, n)));
        let raw = time_pools(&pools, || {
            let mut c = c.lock().unwrap();
            gemm(1.0, a.view(), b.view(), 0.0, c.view_mut());
        });
        let (ad, bd) = (a.clone().into_dyn(), b.clone().into_dyn());
        let var = time_pools(&pools, || {
            let g = Graph::no_grad();
            let y = g
                .constant(ad.clone())
                .matmul(g.constant(bd.clone()))
                .unwrap();
            std::hint::black_box(y.value());
        });
        for (i, (nt, _)) in pools.iter().enumerate() {
            println!(
                "| ({m}×{k})·({k}×{n}) | {nt} | {:.1} | {:.1} |",
                flops / raw[i] / 1e9,
                flops / var[i] / 1e9
            );
        }
    }
    println!("(load average after GEMM: {})", loadavg());

    // Pointwise MLP 6→64→128→512→1024 with ReLU, N = 1000, loss = mean of the output.
    let dims = [6usize, 64, 128, 512, 1024];
    let mut store = ParamStore::new();
    let mut rng = seeded_rng(0);
    let mut vb = VarBuilder::new(&mut store, &mut rng);
    let mut layers = Vec::new();
    for (i, w) in dims.windows(2).enumerate() {
        let mut l = vb.pp(&format!("l{i}"));
        let wt = l
            .get(
                "weight",
                &[w[1], w[0]],
                Init::KaimingUniform { fan_in: w[0] },
            )
            .unwrap();
        let bs = l
            .get("bias", &[w[1]], Init::KaimingUniform { fan_in: w[0] })
            .unwrap();
        layers.push((wt, bs));
    }
    let x = Init::Uniform { lo: -1.0, hi: 1.0 }
        .sample(&[1000, 6], &mut seeded_rng(1))
        .unwrap();
    let fwd_flops: f64 = dims
        .windows(2)
        .map(|w| 2.0 * 1000.0 * (w[0] * w[1]) as f64)
        .sum();
    println!();
    println!("| pointwise MLP 6→64→128→512→1024, N=1000 | threads | median ms | GFLOP/s |");
    println!("|---|---|---|---|");
    let run = |train: bool| {
        let g = if train {
            Graph::new()
        } else {
            Graph::no_grad()
        };
        let mut h = g.constant(x.clone());
        for &(w, b) in &layers {
            h = h
                .linear(g.param(&store, w), Some(g.param(&store, b)))
                .unwrap()
                .relu();
        }
        let loss = h.mean_all();
        if train {
            let gr = g.backward(loss).unwrap();
            std::hint::black_box(gr.params().len());
        } else {
            std::hint::black_box(loss.item().unwrap());
        }
    };
    let fb = time_pools(&pools, || run(true));
    let fo = time_pools(&pools, || run(false));
    for (i, (nt, _)) in pools.iter().enumerate() {
        // backward of the first layer skips dX (its input is a constant): ≈ 3× forward FLOPs
        println!(
            "| forward+backward | {nt} | {:.2} | {:.1} |",
            fb[i] * 1e3,
            3.0 * fwd_flops / fb[i] / 1e9
        );
        println!(
            "| forward only (no_grad) | {nt} | {:.2} | {:.1} |",
            fo[i] * 1e3,
            fwd_flops / fo[i] / 1e9
        );
    }

    // Colour-CNN convolutions (crop 128 → stem stride 4 → 32×32), forward+backward, batch 1.
    println!();
    println!("| conv2d fwd+bwd, batch 1 | threads | median ms |");
    println!("|---|---|---|");
    let convs: [(&str, usize, usize, usize, usize, Conv2dParams); 3] = [
        (
            "stem 4×4/4, 3→64, 128×128",
            3,
            64,
            4,
            128,
            Conv2dParams {
                stride: 4,
                ..Default::default()
            },
        ),
        (
            "depthwise 7×7, 64 ch, 32×32",
            64,
            64,
            7,
            32,
            Conv2dParams {
                padding: 3,
                groups: 64,
                ..Default::default()
            },
        ),
        (
            "3×3, 192→64, 32×32",
            192,
            64,
            3,
            32,
            Conv2dParams {
                padding: 1,
                ..Default::default()
            },
        ),
    ];
    for (name, c, o, k, hw, p) in convs {
        let xs = Init::Uniform { lo: -1.0, hi: 1.0 }
            .sample(&[1, c, hw, hw], &mut seeded_rng(2))
            .unwrap();
        let ws = Init::KaimingUniform {
            fan_in: c / p.groups * k * k,
        }
        .sample(&[o, c / p.groups, k, k], &mut seeded_rng(3))
        .unwrap();
        let t = time_pools(&pools, || {
            let g = Graph::new();
            let w = g.variable(ws.clone());
            let y = g.constant(xs.clone()).conv2d(w, None, p).unwrap();
            let gr = g.backward(y.mean_all()).unwrap();
            std::hint::black_box(gr.get(w).map(|a| a.len()));
        });
        for (i, (nt, _)) in pools.iter().enumerate() {
            println!("| {name} | {nt} | {:.2} |", t[i] * 1e3);
        }
    }
    println!("(load average at the end: {})", loadavg());
}
