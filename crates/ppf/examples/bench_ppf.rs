//! Timing of the PPF target W for N_s = N_m = 1000 (and of FPS and normals).
//!
//! Run: `cargo run --release -p bipose-ppf --example bench_ppf`
//! Prints the median over repeated runs, in milliseconds.

use std::time::Instant;

use bipose_geom::CameraIntrinsics;
use bipose_ppf::{
    estimate_normals, farthest_point_sampling, normals_from_depth, ppf_target, NormalParams,
    PpfTargetParams,
};
use nalgebra::Vector3;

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
    let mut s = 99u64;
    let mut r = move || {
        s = s
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        ((s >> 11) as f64) / ((1u64 << 53) as f64) - 0.5
    };
    let n = 1000;
    // Points on a 10 cm sphere (an object-sized cloud) with radial normals.
    let mut sphere = |k: usize| -> (Vec<Vector3<f64>>, Vec<Vector3<f64>>) {
        let nrm: Vec<Vector3<f64>> = (0..k)
            .map(|_| Vector3::new(r(), r(), r()).normalize())
            .collect();
        (nrm.iter().map(|v| v * 0.1).collect(), nrm)
    };
    let (xs, ns) = sphere(n);
    let (xm, nm) = sphere(n);
    let p = PpfTargetParams::default();
    let mut sink = 0f32;
    let t_ppf = median_ms(51, || sink += ppf_target(&xs, &ns, &xm, &nm, &p)[7]);
    let t_fps = median_ms(51, || {
        sink += farthest_point_sampling(&xs, 100, 0)
            .map(|v| v[3] as f32)
            .unwrap_or(0.0)
    });
    let t_nrm = median_ms(21, || {
        sink += estimate_normals(&xs, &NormalParams::default(), &Vector3::zeros())[5].x as f32
    });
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
    let t_d2 = median_ms(5, || {
        sink += normals_from_depth(&depth, w, h, &k, 2)[7]
            .map(|n| n.x as f32)
            .unwrap_or(0.0)
    });
    let t_d6 = median_ms(3, || {
        sink += normals_from_depth(&depth, w, h, &k, 6)[7]
            .map(|n| n.x as f32)
            .unwrap_or(0.0)
    });
    println!("threads: {}", rayon::current_num_threads());
    println!("| operation | size | wall median ms | CPU ms per run (all threads) |");
    println!("|---|---|---|---|");
    println!(
        "| ppf_target (all terms) | 1000 x 1000 | {:.2} | {:.2} |",
        t_ppf.0, t_ppf.1
    );
    println!(
        "| farthest_point_sampling | 100 of 1000 | {:.3} | {:.3} |",
        t_fps.0, t_fps.1
    );
    println!(
        "| estimate_normals (2 cm, 30 nn) | 1000 | {:.3} | {:.3} |",
        t_nrm.0, t_nrm.1
    );
    println!(
        "| normals_from_depth r = 2 | 640 x 480 | {:.1} | {:.1} |",
        t_d2.0, t_d2.1
    );
    println!(
        "| normals_from_depth r = 6 | 640 x 480 | {:.1} | {:.1} |",
        t_d6.0, t_d6.1
    );
    eprintln!("(checksum {sink})");
}
