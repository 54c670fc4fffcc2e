//! Criterion timings of the PPF target W for N_s = N_m = 1000, FPS and normals (the rows
//! of `benchmarks/ppf-pose.md`, section bipose-ppf).
//!
//! Run: `cargo bench -p bipose-ppf --bench bench_ppf` (quick check: `-- --test`).
//! Criterion measures wall time only; the former CPU-time column is not reproduced.

use std::hint::black_box;

use bipose_geom::CameraIntrinsics;
use bipose_ppf::{
    estimate_normals, farthest_point_sampling, normals_from_depth, ppf_target, NormalParams,
    PpfTargetParams,
};
use criterion::{criterion_group, criterion_main, BenchmarkId, Criterion};
use nalgebra::Vector3;

fn bench(c: &mut Criterion) {
    let mut rng = bipose_testkit::rng(99);
    let n = 1000;
    // Points on a 10 cm sphere (an object-sized cloud) with radial normals; directions
    // from the cube [−0.5, 0.5)³ projected to the sphere, as in the former example.
    let mut sphere = |k: usize| -> (Vec<Vector3<f64>>, Vec<Vector3<f64>>) {
        let nrm: Vec<Vector3<f64>> = (0..k)
            .map(|_| bipose_testkit::random_centered(&mut rng).normalize())
            .collect();
        (nrm.iter().map(|v| v * 0.1).collect(), nrm)
    };
    let (xs, ns) = sphere(n);
    let (xm, nm) = sphere(n);
    let p = PpfTargetParams::default();
    let mut g = c.benchmark_group("bench_ppf");
    g.bench_function(
        BenchmarkId::new("ppf_target (all terms)", "1000 x 1000"),
        |b| b.iter(|| ppf_target(black_box(&xs), &ns, &xm, &nm, &p)),
    );
    g.bench_function(
        BenchmarkId::new("farthest_point_sampling", "100 of 1000"),
        |b| b.iter(|| farthest_point_sampling(black_box(&xs), 100, 0)),
    );
    g.bench_function(
        BenchmarkId::new("estimate_normals (2 cm, 30 nn)", "1000"),
        |b| {
            b.iter(|| estimate_normals(black_box(&xs), &NormalParams::default(), &Vector3::zeros()))
        },
    );
    // A full 640×480 frame of a tilted plane (every pixel valid).
    let k = CameraIntrinsics::ycbv_uw();
    let (w, h) = (k.width as usize, k.height as usize);
    let m = Vector3::new(0.2, -0.1, -1.0).normalize();
    let depth: Vec<f32> = (0..w * h)
        .map(|i| {
            let ray = k.back_project((i % w) as f64, (i / w) as f64, 1.0);
            (m.dot(&Vector3::new(0.0, 0.0, 0.9)) / m.dot(&ray)) as f32
        })
        .collect();
    g.sample_size(10);
    for r in [2usize, 6] {
        g.bench_function(
            BenchmarkId::new(format!("normals_from_depth r = {r}"), "640 x 480"),
            |b| b.iter(|| normals_from_depth(black_box(&depth), w, h, &k, r)),
        );
    }
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
