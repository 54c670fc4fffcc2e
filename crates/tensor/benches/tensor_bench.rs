//! Criterion timings of the tensor engine: raw GEMM and `Var::matmul` for four shapes, the
//! forward (+ backward) of a pointwise MLP 6→64→128→512→1024 on N = 1000 points, and forward +
//! backward of three colour-CNN convolutions, each on local rayon pools of 1 and 2 threads.
//!
//! Run: `cargo bench -p bipose-tensor --bench tensor_bench` (quick check: `-- --test`).
//! Criterion reports time per call and, for the GEMMs, throughput in elements = FLOP
//! (2·m·k·n), so "Gelem/s" reads as GFLOP/s. The GEMM-only comparison of the kernels, with
//! the same-run FMA peak, is the `gemm` example (`cargo run --release -p bipose-tensor --example
//! gemm -- --help`).

#![allow(clippy::unwrap_used)]

use std::hint::black_box;

use bipose_tensor::gemm::gemm;
use bipose_tensor::{seeded_rng, Conv2dParams, Graph, Init, ParamStore, VarBuilder};
use criterion::{criterion_group, criterion_main, BenchmarkId, Criterion, Throughput};
use ndarray::Array2;

fn pools() -> Vec<(usize, rayon::ThreadPool)> {
    [1usize, 2]
        .iter()
        .map(|&n| {
            let pool = rayon::ThreadPoolBuilder::new()
                .num_threads(n)
                .build()
                .unwrap();
            (n, pool)
        })
        .collect()
}

fn bench_gemm(c: &mut Criterion) {
    let pools = pools();
    let mut g = c.benchmark_group("gemm");
    for (m, k, n) in [
        (1000, 64, 128),
        (1000, 256, 512),
        (1000, 512, 1024),
        (1000, 512, 1000),
    ] {
        let a = Array2::from_shape_fn((m, k), |(i, j)| ((i * 3 + j) % 7) as f32 * 0.1);
        let b = Array2::from_shape_fn((k, n), |(i, j)| ((i + 2 * j) % 5) as f32 * 0.1);
        let mut out = Array2::<f32>::zeros((m, n));
        let (ad, bd) = (a.clone().into_dyn(), b.clone().into_dyn());
        g.throughput(Throughput::Elements(2 * (m * k * n) as u64));
        for (threads, pool) in &pools {
            let shape = format!("({m}x{k})·({k}x{n}), {threads} thread(s)");
            g.bench_function(BenchmarkId::new("raw gemm", &shape), |bch| {
                bch.iter(|| pool.install(|| gemm(1.0, a.view(), b.view(), 0.0, out.view_mut())))
            });
            g.bench_function(BenchmarkId::new("Var::matmul", &shape), |bch| {
                bch.iter(|| {
                    pool.install(|| {
                        let gr = Graph::no_grad();
                        let y = gr
                            .constant(ad.clone())
                            .matmul(gr.constant(bd.clone()))
                            .unwrap();
                        black_box(y.value());
                    })
                })
            });
        }
    }
    g.finish();
}

fn bench_mlp(c: &mut Criterion) {
    let pools = pools();
    let dims = [6usize, 64, 128, 512, 1024];
    let mut store = ParamStore::new();
    let mut rng = seeded_rng(0);
    let mut vb = VarBuilder::new(&mut store, &mut rng);
    let mut layers = Vec::new();
    for (i, w) in dims.windows(2).enumerate() {
        let mut l = vb.pp(&format!("l{i}"));
        let init = Init::KaimingUniform { fan_in: w[0] };
        let wt = l.get("weight", &[w[1], w[0]], init).unwrap();
        let bs = l.get("bias", &[w[1]], init).unwrap();
        layers.push((wt, bs));
    }
    let x = Init::Uniform { lo: -1.0, hi: 1.0 }
        .sample(&[1000, 6], &mut seeded_rng(1))
        .unwrap();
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
            black_box(g.backward(loss).unwrap().params().len());
        } else {
            black_box(loss.item().unwrap());
        }
    };
    let mut g = c.benchmark_group("pointwise MLP 6-64-128-512-1024, N=1000");
    for (threads, pool) in &pools {
        g.bench_function(BenchmarkId::new("forward+backward", threads), |b| {
            b.iter(|| pool.install(|| run(true)))
        });
        g.bench_function(BenchmarkId::new("forward (no_grad)", threads), |b| {
            b.iter(|| pool.install(|| run(false)))
        });
    }
    g.finish();
}

fn bench_conv(c: &mut Criterion) {
    let pools = pools();
    // Colour-CNN convolutions (crop 128 → stem stride 4 → 32×32), batch 1.
    let convs: [(&str, usize, usize, usize, usize, Conv2dParams); 3] = [
        (
            "stem 4x4/4, 3-64, 128x128",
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
            "depthwise 7x7, 64 ch, 32x32",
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
            "3x3, 192-64, 32x32",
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
    let mut g = c.benchmark_group("conv2d forward+backward");
    for (name, ci, co, k, hw, p) in convs {
        let xs = Init::Uniform { lo: -1.0, hi: 1.0 }
            .sample(&[1, ci, hw, hw], &mut seeded_rng(2))
            .unwrap();
        let fan_in = ci / p.groups * k * k;
        let ws = Init::KaimingUniform { fan_in }
            .sample(&[co, ci / p.groups, k, k], &mut seeded_rng(3))
            .unwrap();
        for (threads, pool) in &pools {
            g.bench_function(BenchmarkId::new(name, threads), |b| {
                b.iter(|| {
                    pool.install(|| {
                        let gr = Graph::new();
                        let w = gr.variable(ws.clone());
                        let y = gr.constant(xs.clone()).conv2d(w, None, p).unwrap();
                        let grads = gr.backward(y.mean_all()).unwrap();
                        black_box(grads.get(w).map(|a| a.len()));
                    })
                })
            });
        }
    }
    g.finish();
}

criterion_group!(benches, bench_gemm, bench_mlp, bench_conv);
criterion_main!(benches);
