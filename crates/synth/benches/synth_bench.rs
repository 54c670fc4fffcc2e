//! Times the synthetic renderer on one core: one 640×480 frame with three
//! objects (LM-O ape, duck, glue when `../shared/data` exists, else
//! procedural objects at detail 5), by stage, and whole generated frames.
//!
//! ```text
//! RAYON_NUM_THREADS=1 cargo run --release -p bipose-data --example synth_bench
//! ```

use std::path::Path;
use std::time::Instant;

use bipose_synth::background::{draw_background, NoiseTexture, TexturedPlane};
use bipose_synth::config::{ModelSource, SynthConfig};
use bipose_synth::models::{load_models, SynthModel};
use bipose_synth::noise::{color_to_rgb8, depth_to_mm};
use bipose_synth::raster::{rasterize_mesh, FrameBuffer};
use bipose_synth::seed::{frame_rng, frame_seed, SeedDomain};
use bipose_synth::shading::{shade, Light, Placed};
use bipose_synth::{render_frame, SynthError};
use bipose_geom::ModelToCamera;
use nalgebra::{Rotation3, Vector3};

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(|a, b| a.total_cmp(b));
    v[v.len() / 2]
}

fn min(v: &[f64]) -> f64 {
    v.iter().copied().fold(f64::INFINITY, f64::min)
}

fn main() -> Result<(), SynthError> {
    let lmo = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../../shared/data/lmo/models");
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
    let models: Vec<SynthModel> = load_models(&cfg)?;
    let tris: Vec<usize> = models.iter().map(|m| m.mesh.faces.len()).collect();
    println!("objects: {label}, triangles {tris:?}");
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
    let mut fb = FrameBuffer::for_camera(&cam);
    let (mut t_clear, mut t_raster, mut t_shade, mut t_bg, mut t_depth, mut t_rgb, mut t_total) =
        (vec![], vec![], vec![], vec![], vec![], vec![], vec![]);
    let mut rng = frame_rng(3);
    for _ in 0..60 {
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
        let depth = depth_to_mm(&fb.depth, &shaded.normal, &cam, &cfg.depth_noise, &mut rng);
        let t5 = Instant::now();
        let rgb = color_to_rgb8(&shaded.color, &cfg.color_noise, &mut rng);
        let t6 = Instant::now();
        std::hint::black_box((&depth, &rgb));
        let ms = |a: Instant, b: Instant| (b - a).as_secs_f64() * 1000.0;
        t_clear.push(ms(t0, t1));
        t_raster.push(ms(t1, t2));
        t_shade.push(ms(t2, t3));
        t_bg.push(ms(t3, t4));
        t_depth.push(ms(t4, t5));
        t_rgb.push(ms(t5, t6));
        t_total.push(ms(t0, t6));
    }
    println!("| stage | median ms | min ms |\n|---|---|---|");
    for (name, v) in [
        ("clear buffers", t_clear),
        ("rasterise 3 objects", t_raster),
        ("shade", t_shade),
        ("background planes", t_bg),
        ("depth noise", t_depth),
        ("colour noise", t_rgb),
        ("total", t_total),
    ] {
        println!("| {name} | {:.2} | {:.2} |", median(v.clone()), min(&v));
    }
    // Whole frames as the generator makes them (viewpoint sampling, occluder retries, GT).
    for (name, visib) in [
        ("render_frame, no occluders", None),
        ("render_frame, visib 0.3..0.9", Some((0.3, 0.9))),
    ] {
        let cfg = SynthConfig {
            visib_range: visib,
            ..cfg.clone()
        };
        let mut times = Vec::new();
        for i in 0..30u64 {
            let t = Instant::now();
            let f = render_frame(
                &models,
                (i % 3) as usize,
                &cfg,
                frame_seed(0, SeedDomain::Bench, 0, i),
            )?;
            times.push(t.elapsed().as_secs_f64() * 1000.0);
            std::hint::black_box(f);
        }
        println!(
            "| {name} (30 frames) | {:.2} | {:.2} |",
            median(times.clone()),
            min(&times)
        );
    }
    Ok(())
}
