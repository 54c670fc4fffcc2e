//! Criterion timings of `make_sample` at N = 1000 on the real YCB-Video frames of
//! `shared/data/ycbv-original` (all 7 instances), per normal source, and of the LM-O mesh
//! reader and model-point builder on `shared/data/lmo` (the rows of `benchmarks/data.md`:
//! benchmark `<normal source>/<frame>/<class>`, `<column>/<LM-O object>`).
//!
//! Run: `RAYON_NUM_THREADS=1 cargo bench -p bipose-data --bench bench_make_sample`
//! (quick check: `-- --test`). Without the shared data it prints `skipping: …` and
//! measures nothing (with `BIPOSE_REQUIRE_DATA=1` it fails instead). The former
//! "all" row (median over every instance's calls) is here one iteration over all 7
//! instances, i.e. 7 × the mean.

use std::hint::black_box;

use bipose_data::ycb::YcbVideo;
use bipose_data::{make_sample, NormalSource, ObjectInfo, PreprocessConfig, SampleOrigin};
use criterion::{criterion_group, criterion_main, BenchmarkId, Criterion};

fn bench_make_sample(c: &mut Criterion) {
    let Some(root) = bipose_testkit::shared_data("ycbv-original") else {
        return;
    };
    let ds = YcbVideo::open(&root).expect("YCB-Video layout");
    let frames = [
        ds.load_frame("data/000001").expect("frame 000001"),
        ds.load_frame("data/000002").expect("frame 000002"),
    ];
    // (frame, mask, pose, info) of every annotated instance.
    let mut instances = Vec::new();
    for (fi, f) in frames.iter().enumerate() {
        for (k, (pose, &cls)) in f.meta.poses.iter().zip(&f.meta.cls_indexes).enumerate() {
            let mask = f.class_mask(cls);
            let info = ObjectInfo {
                obj_id: cls,
                diameter: 0.1,
                symmetric: false,
                bbox: None,
                origin: SampleOrigin {
                    scene_id: 0,
                    im_id: fi as u32 + 1,
                    gt_idx: k as u32,
                },
            };
            eprintln!("{:06}/{cls}: {} valid px", fi + 1, mask.count());
            instances.push((format!("{:06}/{cls}", fi + 1), &f.frame, mask, *pose, info));
        }
    }
    let mut g = c.benchmark_group("make_sample");
    g.sample_size(30);
    for (label, source) in [
        ("depth map r=2", NormalSource::DepthMap { window_radius: 2 }),
        ("depth map r=3", NormalSource::DepthMap { window_radius: 3 }),
        ("sampled points (2 cm, 30)", NormalSource::SampledPoints),
    ] {
        let cfg = PreprocessConfig {
            normal_source: source,
            ..Default::default()
        };
        for (name, frame, mask, pose, info) in &instances {
            let mut rng = bipose_testkit::rng(0);
            g.bench_function(BenchmarkId::new(label, name), |b| {
                b.iter(|| {
                    make_sample(black_box(frame), mask, Some(*pose), info, &cfg, &mut rng)
                        .expect("sample")
                })
            });
        }
        let mut rng = bipose_testkit::rng(0);
        g.bench_function(BenchmarkId::new(label, "all (7 instances)"), |b| {
            b.iter(|| {
                for (_, frame, mask, pose, info) in &instances {
                    black_box(
                        make_sample(frame, mask, Some(*pose), info, &cfg, &mut rng)
                            .expect("sample"),
                    );
                }
            })
        });
    }
    g.finish();
}

fn bench_lmo_models(c: &mut Criterion) {
    let Some(lmo) = bipose_testkit::shared_data("lmo") else {
        return;
    };
    let ds = bipose_data::BopDataset::open(&lmo).expect("LM-O layout");
    let mut g = c.benchmark_group("lmo_models");
    g.sample_size(10);
    for id in ds.object_ids() {
        let m = bipose_data::mesh::load_mesh(&ds.model_path(id), 0.001).expect("mesh");
        eprintln!("LM-O object {id}: {} vertices", m.positions.len());
        let id_label = id.to_string();
        g.bench_function(BenchmarkId::new("load_mesh ascii PLY", &id_label), |b| {
            b.iter(|| bipose_data::mesh::load_mesh(black_box(&ds.model_path(id)), 0.001))
        });
        g.bench_function(
            BenchmarkId::new("load_mesh binary eval PLY", &id_label),
            |b| b.iter(|| bipose_data::mesh::load_mesh(black_box(&ds.model_eval_path(id)), 0.001)),
        );
        g.bench_function(BenchmarkId::new("object model N=1000", &id_label), |b| {
            b.iter(|| {
                bipose_data::object_model::build_object_model(
                    id,
                    black_box(&m),
                    1000,
                    0,
                    0.1,
                    false,
                )
            })
        });
    }
    g.finish();
}

criterion_group!(benches, bench_make_sample, bench_lmo_models);
criterion_main!(benches);
