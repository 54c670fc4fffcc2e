//! Criterion timings of candidate scoring (2×10⁴ candidates × 1000 points), the full
//! matching branch (2 FPS runs of 100, 9900 pairs, N = 1000), fusion and ICP (the rows of
//! `benchmarks/ppf-pose.md`, section bipose-pose).
//!
//! Run: `cargo bench -p bipose-pose --bench bench_pose` (quick check: `-- --test`;
//! single-thread rows: `RAYON_NUM_THREADS=1`). Criterion measures wall time only; the
//! former CPU-time column is not reproduced.

use std::hint::black_box;

use bipose_geom::rotation::random_rotation;
use bipose_geom::ModelToCamera;
use bipose_pose::{
    correspondence_candidates, fuse, icp_point_to_plane, CandidateParams, Fusion, IcpParams,
    ScoringSet,
};
use bipose_ppf::OrientedPoint;
use bipose_testkit::random_centered;
use criterion::{criterion_group, criterion_main, BenchmarkId, Criterion};
use nalgebra::Vector3;

fn bench(c: &mut Criterion) {
    let mut rng = bipose_testkit::rng(1);
    let n = 1000;
    // Ellipsoid model with normals (directions from the cube, as the former example).
    let a = Vector3::new(0.08, 0.05, 0.03);
    let model: Vec<OrientedPoint> = (0..n)
        .map(|_| {
            let p = random_centered(&mut rng).normalize().component_mul(&a);
            OrientedPoint::new(
                p,
                Vector3::new(p.x / (a.x * a.x), p.y / (a.y * a.y), p.z / (a.z * a.z)).normalize(),
            )
        })
        .collect();
    let gt = ModelToCamera::new(random_rotation(&mut rng), Vector3::new(0.01, 0.02, -0.01));
    let scene: Vec<OrientedPoint> = model
        .iter()
        .map(|m| {
            OrientedPoint::new(
                gt.apply(&m.p) + random_centered(&mut rng) * 0.004,
                gt.rotate(&m.n),
            )
        })
        .collect();
    let xs: Vec<_> = scene.iter().map(|o| o.p).collect();
    let cs: Vec<_> = model.iter().map(|o| o.p).collect();
    let set = ScoringSet::new(&xs, &cs).expect("scoring set");
    let cands: Vec<ModelToCamera> = (0..20_000)
        .map(|_| ModelToCamera::new(random_rotation(&mut rng), random_centered(&mut rng) * 0.1))
        .collect();
    let p = CandidateParams::default();
    let kept: Vec<ModelToCamera> = correspondence_candidates(&scene, &model, &p)
        .map(|o| o.candidates.iter().map(|c| c.pose).collect())
        .unwrap_or_default();
    let three: Vec<ModelToCamera> = kept.iter().cycle().take(3 * kept.len()).copied().collect();
    let n3 = format!("{} candidates", three.len());
    let mp: Vec<_> = model.iter().map(|o| o.p).collect();
    let mn: Vec<_> = model.iter().map(|o| o.n).collect();
    let init = ModelToCamera::new(
        gt.cam_r_model,
        gt.cam_t_model + Vector3::new(0.003, 0.0, 0.0),
    );

    let mut g = c.benchmark_group("bench_pose");
    g.sample_size(20);
    g.bench_function(
        BenchmarkId::new("ScoringSet::residuals", "20000 candidates x 1000 points"),
        |b| b.iter(|| set.residuals(black_box(&cands))),
    );
    g.bench_function(
        BenchmarkId::new(
            "correspondence_candidates (FPS 2x100, pair poses, scoring, keep 10 %)",
            "N = 1000, 9900 pairs",
        ),
        |b| b.iter(|| correspondence_candidates(black_box(&scene), &model, &p)),
    );
    for (name, f) in [
        ("fuse MeanSo3", Fusion::MeanSo3),
        ("fuse QuaternionMarkley", Fusion::QuaternionMarkley),
        ("fuse Cluster 10 deg", Fusion::Cluster { angle_deg: 10.0 }),
    ] {
        g.bench_function(BenchmarkId::new(name, &n3), |b| {
            b.iter(|| fuse(black_box(&three), &f))
        });
    }
    g.bench_function(
        BenchmarkId::new(
            "icp_point_to_plane (init 3 mm off)",
            "1000 model, 1000 scene",
        ),
        |b| b.iter(|| icp_point_to_plane(&mp, &mn, black_box(&xs), &init, &IcpParams::default())),
    );
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
