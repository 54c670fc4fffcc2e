//! Timing of candidate scoring (2×10⁴ candidates × 1000 points), the full
//! matching branch (2 FPS runs of 100, 9900 pairs, N = 1000), fusion and ICP.
//!
//! Run: `cargo run --release -p bipose-pose --example bench_pose`
//! Prints the median over repeated runs, in milliseconds.

use std::time::Instant;

use bipose_geom::rotation::random_rotation;
use bipose_geom::ModelToCamera;
use bipose_pose::{
    correspondence_candidates, fuse, icp_point_to_plane, CandidateParams, Fusion, IcpParams,
    ScoringSet,
};
use bipose_ppf::OrientedPoint;
use nalgebra::Vector3;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// Total CPU time (ns) of all threads of this process, from
/// `/proc/self/task/*/schedstat` (Linux); 0 when unavailable.
fn cpu_ns() -> u64 {
    let Ok(dir) = std::fs::read_dir("/proc/self/task") else {
        return 0;
    };
    dir.filter_map(|e| e.ok())
        .filter_map(|e| std::fs::read_to_string(e.path().join("schedstat")).ok())
        .filter_map(|s| {
            s.split_whitespace()
                .next()
                .and_then(|v| v.parse::<u64>().ok())
        })
        .sum()
}

/// (median wall ms, mean CPU ms over all threads) of `reps` runs after one warm-up.
fn median_ms(reps: usize, mut f: impl FnMut()) -> (f64, f64) {
    f();
    let c0 = cpu_ns();
    let mut t: Vec<f64> = (0..reps)
        .map(|_| {
            let s = Instant::now();
            f();
            s.elapsed().as_secs_f64() * 1e3
        })
        .collect();
    let cpu = (cpu_ns() - c0) as f64 / 1e6 / reps as f64;
    t.sort_by(|a, b| a.total_cmp(b));
    (t[reps / 2], cpu)
}

fn main() {
    let mut rng = ChaCha8Rng::seed_from_u64(1);
    let n = 1000;
    let r3 = |rng: &mut ChaCha8Rng| {
        Vector3::new(
            rng.random::<f64>() - 0.5,
            rng.random::<f64>() - 0.5,
            rng.random::<f64>() - 0.5,
        )
    };
    // Ellipsoid model with normals.
    let a = Vector3::new(0.08, 0.05, 0.03);
    let model: Vec<OrientedPoint> = (0..n)
        .map(|_| {
            let p = r3(&mut rng).normalize().component_mul(&a);
            OrientedPoint::new(
                p,
                Vector3::new(p.x / (a.x * a.x), p.y / (a.y * a.y), p.z / (a.z * a.z)).normalize(),
            )
        })
        .collect();
    let gt = ModelToCamera::new(random_rotation(&mut rng), Vector3::new(0.01, 0.02, -0.01));
    let scene: Vec<OrientedPoint> = model
        .iter()
        .map(|m| OrientedPoint::new(gt.apply(&m.p) + r3(&mut rng) * 0.004, gt.rotate(&m.n)))
        .collect();
    let xs: Vec<_> = scene.iter().map(|o| o.p).collect();
    let cs: Vec<_> = model.iter().map(|o| o.p).collect();
    let set = ScoringSet::new(&xs, &cs).expect("scoring set");
    let cands: Vec<ModelToCamera> = (0..20_000)
        .map(|_| ModelToCamera::new(random_rotation(&mut rng), r3(&mut rng) * 0.1))
        .collect();
    let mut sink = 0.0;
    let t_score = median_ms(21, || sink += set.residuals(&cands)[11]);
    let p = CandidateParams::default();
    let t_branch = median_ms(11, || {
        sink += correspondence_candidates(&scene, &model, &p)
            .map(|o| o.candidates[0].residual)
            .unwrap_or(0.0)
    });
    let kept: Vec<ModelToCamera> = correspondence_candidates(&scene, &model, &p)
        .map(|o| o.candidates.iter().map(|c| c.pose).collect())
        .unwrap_or_default();
    let mut three: Vec<ModelToCamera> = Vec::new();
    for _ in 0..3 {
        three.extend_from_slice(&kept);
    }
    let t_mean = median_ms(21, || {
        sink += fuse(&three, &Fusion::MeanSo3)
            .map(|o| o.spread_deg)
            .unwrap_or(0.0)
    });
    let t_mark = median_ms(21, || {
        sink += fuse(&three, &Fusion::QuaternionMarkley)
            .map(|o| o.spread_deg)
            .unwrap_or(0.0)
    });
    let t_clu = median_ms(11, || {
        sink += fuse(&three, &Fusion::Cluster { angle_deg: 10.0 })
            .map(|o| o.spread_deg)
            .unwrap_or(0.0)
    });
    let mp: Vec<_> = model.iter().map(|o| o.p).collect();
    let mn: Vec<_> = model.iter().map(|o| o.n).collect();
    let init = ModelToCamera::new(
        gt.cam_r_model,
        gt.cam_t_model + Vector3::new(0.003, 0.0, 0.0),
    );
    let t_icp = median_ms(11, || {
        sink += icp_point_to_plane(&mp, &mn, &xs, &init, &IcpParams::default())
            .map(|o| o.rmse)
            .unwrap_or(0.0)
    });
    println!("threads: {}", rayon::current_num_threads());
    println!("| operation | size | wall median ms | CPU ms per run (all threads) |");
    println!("|---|---|---|---|");
    let n3 = three.len();
    let rows = [
        (
            "ScoringSet::residuals".to_string(),
            "20000 candidates x 1000 points".to_string(),
            t_score,
        ),
        (
            "correspondence_candidates (FPS 2x100, pair poses, scoring, keep 10 %)".to_string(),
            "N = 1000, 9900 pairs".to_string(),
            t_branch,
        ),
        (
            "fuse MeanSo3".to_string(),
            format!("{n3} candidates"),
            t_mean,
        ),
        (
            "fuse QuaternionMarkley".to_string(),
            format!("{n3} candidates"),
            t_mark,
        ),
        (
            "fuse Cluster 10 deg".to_string(),
            format!("{n3} candidates"),
            t_clu,
        ),
        (
            "icp_point_to_plane (init 3 mm off)".to_string(),
            "1000 model, 1000 scene".to_string(),
            t_icp,
        ),
    ];
    for (op, size, (wall, cpu)) in rows {
        println!("| {op} | {size} | {wall:.3} | {cpu:.3} |");
    }
    eprintln!("(checksum {sink})");
}
