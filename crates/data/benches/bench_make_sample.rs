//! Times `make_sample` at N = 1000 on the real YCB-Video frames of
//! `shared/data/ycbv-original` (all 7 instances), per normal source, and
//! the LM-O mesh reader and model-point builder on `shared/data/lmo`.
//!
//! Run: `RAYON_NUM_THREADS=1 cargo run --release -p bipose-data --example bench_make_sample`

use std::path::Path;
use std::time::Instant;

use bipose_data::ycb::YcbVideo;
use bipose_data::{make_sample, NormalSource, ObjectInfo, PreprocessConfig, SampleOrigin};
use rand::SeedableRng;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../../shared/data/ycbv-original");
    if !root.exists() {
        eprintln!("skipping: {} not found", root.display());
        return Ok(());
    }
    let ds = YcbVideo::open(&root)?;
    let frames = [ds.load_frame("data/000001")?, ds.load_frame("data/000002")?];
    println!("| normal source | instance | valid px | median ms | min ms |");
    println!("|---|---|---|---|---|");
    for (label, source) in [
        ("depth map r=2", NormalSource::DepthMap { window_radius: 2 }),
        ("depth map r=3", NormalSource::DepthMap { window_radius: 3 }),
        ("sampled points (2 cm, 30)", NormalSource::SampledPoints),
    ] {
        let cfg = PreprocessConfig {
            normal_source: source,
            ..Default::default()
        };
        let mut all = Vec::new();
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
                let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(0);
                let mut times = Vec::new();
                for _ in 0..30 {
                    let t = Instant::now();
                    let s = make_sample(&f.frame, &mask, Some(*pose), &info, &cfg, &mut rng)?;
                    times.push(t.elapsed().as_secs_f64() * 1e3);
                    std::hint::black_box(s);
                }
                times.sort_by(f64::total_cmp);
                all.extend_from_slice(&times);
                println!(
                    "| {label} | {:06}/{cls} | {} | {:.2} | {:.2} |",
                    fi + 1,
                    mask.count(),
                    times[times.len() / 2],
                    times[0]
                );
            }
        }
        all.sort_by(f64::total_cmp);
        println!(
            "| {label} | all | | {:.2} | {:.2} |",
            all[all.len() / 2],
            all[0]
        );
    }
    let lmo = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../../shared/data/lmo");
    if lmo.exists() {
        let ds = bipose_data::BopDataset::open(&lmo)?;
        println!();
        println!("| LM-O object | vertices | load_mesh ascii PLY ms | load_mesh binary eval PLY ms | object model N=1000 ms |");
        println!("|---|---|---|---|---|");
        for id in ds.object_ids() {
            let t = Instant::now();
            let m = bipose_data::mesh::load_mesh(&ds.model_path(id), 0.001)?;
            let t_ascii = t.elapsed().as_secs_f64() * 1e3;
            let t = Instant::now();
            let _ = bipose_data::mesh::load_mesh(&ds.model_eval_path(id), 0.001)?;
            let t_bin = t.elapsed().as_secs_f64() * 1e3;
            let t = Instant::now();
            let _ = bipose_data::object_model::build_object_model(id, &m, 1000, 0, 0.1, false)?;
            let t_om = t.elapsed().as_secs_f64() * 1e3;
            println!(
                "| {id} | {} | {t_ascii:.1} | {t_bin:.1} | {t_om:.1} |",
                m.positions.len()
            );
        }
    }
    Ok(())
}
