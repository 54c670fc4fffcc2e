//! Criterion timings of the synthetic renderer on one core: one 640×480 frame with three
//! objects (LM-O ape, duck, glue when `../shared/data` exists, else procedural objects at
//! detail 5), by stage, and whole generated frames (the rows of `benchmarks/synth.md`:
//! benchmark `synth_bench/<stage>`).
//!
//! ```text
//! RAYON_NUM_THREADS=1 cargo bench -p bipose-synth --bench synth_bench
//! ```
//!
//! (quick check: append `-- --test`). Each stage row times that stage alone inside a full
//! frame pipeline (the other stages run untimed), as the former hand-timed example did.

use std::cell::RefCell;
use std::time::{Duration, Instant};

use bipose_geom::ModelToCamera;
use bipose_synth::background::{draw_background, NoiseTexture, TexturedPlane};
use bipose_synth::config::{ModelSource, SynthConfig};
use bipose_synth::models::{load_models, SynthModel};
use bipose_synth::noise::{color_to_rgb8, depth_to_mm};
use bipose_synth::raster::{rasterize_mesh, FrameBuffer};
use bipose_synth::render_frame;
use bipose_synth::seed::{frame_rng, frame_seed, SeedDomain};
use bipose_synth::shading::{shade, Light, Placed};
use criterion::{criterion_group, criterion_main, Criterion};
use nalgebra::{Rotation3, Vector3};

/// Stage names, in pipeline order; "total" is their sum.
const STAGES: [&str; 6] = [
    "clear buffers",
    "rasterise 3 objects",
    "shade",
    "background planes",
    "depth noise",
    "colour noise",
];

fn bench(c: &mut Criterion) {
    let lmo = bipose_testkit::shared_data_root().join("lmo/models");
    let (cfg, label) = if lmo.exists() {
        (
            SynthConfig {
                models: ModelSource::Dir(lmo),
                obj_ids: vec![1, 9, 11],
                ..SynthConfig::default()
            },
            "LM-O objects 1, 9, 11",
        )
    } else {
        (
            SynthConfig {
                procedural_detail: 5,
                obj_ids: vec![1, 3, 5],
                ..SynthConfig::default()
            },
            "procedural 1, 3, 5 (detail 5)",
        )
    };
    let models: Vec<SynthModel> = load_models(&cfg).expect("synth models");
    let tris: Vec<usize> = models.iter().map(|m| m.mesh.faces.len()).collect();
    eprintln!("objects: {label}, triangles {tris:?}");
    let cam = cfg.camera;
    let poses = [
        ModelToCamera::new(
            *Rotation3::from_euler_angles(2.0, 0.3, 0.5).matrix(),
            Vector3::new(0.0, 0.0, 0.8),
        ),
        ModelToCamera::new(
            *Rotation3::from_euler_angles(1.2, -0.4, 2.5).matrix(),
            Vector3::new(0.07, 0.02, 0.7),
        ),
        ModelToCamera::new(
            *Rotation3::from_euler_angles(0.3, 1.0, -0.5).matrix(),
            Vector3::new(-0.08, -0.03, 0.75),
        ),
    ];
    let table = TexturedPlane {
        normal: Vector3::new(0.0, -0.7, -0.7).normalize(),
        offset: Vector3::new(0.0, -0.7, -0.7)
            .normalize()
            .dot(&Vector3::new(0.0, 0.1, 0.9)),
        origin: Vector3::new(0.0, 0.1, 0.9),
        axis_a: Vector3::x(),
        axis_b: Vector3::new(0.0, 0.7, -0.7).normalize(),
        texture: NoiseTexture {
            seed: 1,
            scale: 0.05,
            color_a: Vector3::new(0.6, 0.5, 0.4),
            color_b: Vector3::new(0.2, 0.3, 0.1),
        },
    };
    let sky = NoiseTexture {
        seed: 2,
        scale: 20.0,
        color_a: Vector3::repeat(0.2),
        color_b: Vector3::repeat(0.8),
    };
    let light = Light {
        direction: Vector3::new(0.3, -0.3, -0.9).normalize(),
        ambient: 0.4,
        diffuse: 0.6,
    };
    let fb = RefCell::new(FrameBuffer::for_camera(&cam));
    let rng = RefCell::new(frame_rng(3));
    // One frame through the whole pipeline; the time of each stage.
    let frame = || -> [Duration; 6] {
        let mut fb = fb.borrow_mut();
        let mut rng = rng.borrow_mut();
        let t0 = Instant::now();
        fb.clear();
        let t1 = Instant::now();
        for (k, (m, p)) in models.iter().zip(&poses).enumerate() {
            rasterize_mesh(&mut fb, &cam, &m.mesh, p, k as u16 + 1, 0.05);
        }
        let t2 = Instant::now();
        let placed: Vec<Placed> = models
            .iter()
            .zip(&poses)
            .map(|(m, p)| Placed {
                mesh: &m.mesh,
                pose: *p,
                fallback_color: Vector3::repeat(0.5),
            })
            .collect();
        let mut shaded = shade(&fb, &cam, &placed, &light);
        let t3 = Instant::now();
        draw_background(
            &mut fb,
            &mut shaded,
            &cam,
            &[table],
            &sky,
            &light,
            0.05,
            4.0,
        );
        let t4 = Instant::now();
        let depth = depth_to_mm(&fb.depth, &shaded.normal, &cam, &cfg.depth_noise, &mut *rng);
        let t5 = Instant::now();
        let rgb = color_to_rgb8(&shaded.color, &cfg.color_noise, &mut *rng);
        let t6 = Instant::now();
        std::hint::black_box((&depth, &rgb));
        [t1 - t0, t2 - t1, t3 - t2, t4 - t3, t5 - t4, t6 - t5]
    };
    let mut g = c.benchmark_group("synth_bench");
    g.sample_size(10);
    for (k, name) in STAGES.iter().enumerate() {
        g.bench_function(*name, |b| {
            b.iter_custom(|iters| (0..iters).map(|_| frame()[k]).sum())
        });
    }
    g.bench_function("total, 3 objects", |b| {
        b.iter_custom(|iters| (0..iters).map(|_| frame().iter().sum::<Duration>()).sum())
    });
    // Whole frames as the generator makes them (viewpoint sampling, occluder retries, GT),
    // cycling over the same 30 seeds and 3 targets as before.
    for (name, visib) in [
        ("render_frame, no occluders", None),
        ("render_frame, visib 0.3..0.9", Some((0.3, 0.9))),
    ] {
        let cfg = SynthConfig {
            visib_range: visib,
            ..cfg.clone()
        };
        let mut i = 0u64;
        g.bench_function(name, |b| {
            b.iter(|| {
                let f = render_frame(
                    &models,
                    (i % 3) as usize,
                    &cfg,
                    frame_seed(0, SeedDomain::Bench, 0, i),
                )
                .expect("frame");
                i = (i + 1) % 30;
                f
            })
        });
    }
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
