//! ADD-S timing: KD-tree (per-pose tree, as bop_toolkit; and a prebuilt model-frame
//! tree) against brute force, on 1000 and 10 000 model points.
//!
//! Run: `cargo bench -p bipose-metrics --bench adi` (release profile). Prints a
//! markdown table of the median over repetitions.

use bipose_geom::{rotation::random_rotation, KdTree3, ModelToCamera};
use bipose_metrics::{adi, adi_brute_force, adi_with_tree};
use nalgebra::Vector3;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use std::hint::black_box;
use std::time::Instant;

fn median_ms(reps: usize, mut f: impl FnMut() -> f64) -> (f64, f64) {
    let mut times = Vec::with_capacity(reps);
    let mut last = 0.0;
    for _ in 0..reps {
        let t = Instant::now();
        last = black_box(f());
        times.push(t.elapsed().as_secs_f64() * 1000.0);
    }
    times.sort_by(f64::total_cmp);
    (times[reps / 2], last)
}

fn main() {
    let mut rng = ChaCha8Rng::seed_from_u64(2026);
    println!("| points | estimate | method | median ms | ADD-S (mm) |");
    println!("|---:|---|---|---:|---:|");
    for n in [1000usize, 10_000] {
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
            let reps_brute = if n > 5000 { 5 } else { 21 };
            let (t_tree, v_tree) = median_ms(21, || adi(&est, &gt, &pts));
            let (t_build, _) = median_ms(21, || KdTree3::new(&pts).map_or(0.0, |t| t.len() as f64));
            let tree = KdTree3::new(&pts).expect("finite points");
            let (t_pre, v_pre) = median_ms(21, || adi_with_tree(&est, &gt, &pts, &tree));
            let (t_brute, v_brute) = median_ms(reps_brute, || adi_brute_force(&est, &gt, &pts));
            assert!((v_tree - v_brute).abs() < 1e-12 && (v_pre - v_brute).abs() < 1e-12);
            let row = |method: &str, t: f64, v: Option<f64>| {
                let v = v.map_or_else(|| "-".to_string(), |v| format!("{:.3}", v * 1e3));
                println!("| {n} | {label} | {method} | {t:.3} | {v} |");
            };
            row(
                "`adi` (KD-tree over estimate-posed points, built per call)",
                t_tree,
                Some(v_tree),
            );
            row("`KdTree3::new` alone (tree build)", t_build, None);
            row(
                "`adi_with_tree` (prebuilt model-frame tree)",
                t_pre,
                Some(v_pre),
            );
            row("`adi_brute_force` (n² distances)", t_brute, Some(v_brute));
        }
    }
}
