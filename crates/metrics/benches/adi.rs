//! ADD-S timing (criterion): KD-tree (per-pose tree, as bop_toolkit; and a prebuilt
//! model-frame tree) against brute force, on 1000 and 10 000 model points (the rows of
//! `benchmarks/metrics.md`: benchmark `<method>/<points> <estimate>`).
//!
//! Run: `cargo bench -p bipose-metrics --bench adi` (quick check: `-- --test`). The ADD-S
//! values of the table (mm) are printed once per row set, before timing.

use std::hint::black_box;

use bipose_geom::{rotation::random_rotation, KdTree3, ModelToCamera};
use bipose_metrics::{adi, adi_brute_force, adi_with_tree};
use bipose_testkit::Rng;
use criterion::{criterion_group, criterion_main, BenchmarkId, Criterion};
use nalgebra::Vector3;

fn bench(c: &mut Criterion) {
    let mut rng = bipose_testkit::rng(2026);
    let mut g = c.benchmark_group("adi");
    g.sample_size(10);
    for n in [1000usize, 10_000] {
        // Uniform in a 10×8×6 cm box (the same points as the former hand-timed bench).
        let pts: Vec<Vector3<f64>> = (0..n)
            .map(|_| {
                Vector3::new(
                    rng.random_range(-0.05..0.05),
                    rng.random_range(-0.04..0.04),
                    rng.random_range(-0.03..0.03),
                )
            })
            .collect();
        let gt = ModelToCamera::new(random_rotation(&mut rng), Vector3::new(0.02, -0.01, 0.8));
        // "near": 2° about a fixed axis and 3 mm off (a typical good estimate);
        // "random": an unrelated rotation.
        let near_r =
            bipose_geom::rotation::axis_angle(&Vector3::new(1.0, 2.0, 3.0), 2f64.to_radians());
        let near = ModelToCamera::new(
            near_r * gt.cam_r_model,
            gt.cam_t_model + Vector3::new(0.003, 0.0, 0.0),
        );
        let far = ModelToCamera::new(random_rotation(&mut rng), Vector3::new(0.025, -0.012, 0.81));
        for (label, est) in [("near", near), ("random", far)] {
            let tree = KdTree3::new(&pts).expect("finite points");
            let (v_tree, v_pre, v_brute) = (
                adi(&est, &gt, &pts),
                adi_with_tree(&est, &gt, &pts, &tree),
                adi_brute_force(&est, &gt, &pts),
            );
            assert!((v_tree - v_brute).abs() < 1e-12 && (v_pre - v_brute).abs() < 1e-12);
            eprintln!("{n} points, {label}: ADD-S {:.3} mm", v_tree * 1e3);
            let row = format!("{n} {label}");
            g.bench_function(
                BenchmarkId::new(
                    "`adi` (KD-tree over estimate-posed points, built per call)",
                    &row,
                ),
                |b| b.iter(|| adi(black_box(&est), &gt, &pts)),
            );
            g.bench_function(
                BenchmarkId::new("`KdTree3::new` alone (tree build)", &row),
                |b| b.iter(|| KdTree3::new(black_box(&pts))),
            );
            g.bench_function(
                BenchmarkId::new("`adi_with_tree` (prebuilt model-frame tree)", &row),
                |b| b.iter(|| adi_with_tree(black_box(&est), &gt, &pts, &tree)),
            );
            g.bench_function(
                BenchmarkId::new("`adi_brute_force` (n² distances)", &row),
                |b| b.iter(|| adi_brute_force(black_box(&est), &gt, &pts)),
            );
        }
    }
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
