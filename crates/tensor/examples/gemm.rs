//! GEMM throughput: our packed kernel against the `matrixmultiply` fallback path, alternated.
//!
//! ```text
//! cargo run --release -p bipose-tensor --example gemm -- --m 1000 --k 512 --n 1024 --threads 2
//!     [--ta] [--tb] [--samples 9] [--kernel avx512|avx2]
//! ```
//! `--ta`: A is the transposed view of a row-major `[k, m]` array (the weight-gradient form
//! `Gᵀ·X`); `--tb`: B is the transposed view of a row-major `[n, k]` array (the `X·Wᵀ` of a
//! linear layer). Each sample repeats the product until it lasts ≥ 50 ms; the two paths'
//! samples alternate in one process on one rayon pool of `--threads` threads; the table shows
//! the median of `--samples` (≥ 7) samples, GFLOP/s = 2·m·k·n / t. The last line is exactly
//! `gflops=<number>` for our kernel.
//!
//! `--network` instead times our kernel alone on the products the `paper` network's training
//! step spends most of its GEMM time in (the slowest shapes of the `profile` example of
//! `bipose-model`), with the same-run FMA peak measured before and after, and prints the share
//! of the peak per shape; the last line is `worst_share=<percent>`.
//!
//! `--blockings 512,768/256,768/…` times our kernel on the same shapes under each column / row
//! block (`NC,MC`, see `bipose_tensor::gemm::Blocking`), alternated sample by sample in one
//! process, checks that the products are bit-identical, and prints each blocking's time
//! relative to the first.

#![allow(clippy::unwrap_used)]

use std::time::Instant;

use bipose_tensor::gemm::{
    blocking, fma_peak_gflops, fma_peak_pool_gflops, gemm_with, set_blocking, CacheSizes, Epilogue,
    Kernel,
};
use bipose_tensor::profile::loadavg;
use ndarray::{Array2, ArrayView2};

/// CPU time (ns) of all this process's threads so far, from `/proc/self/task/*/schedstat`
/// (0 where unavailable). Unlike wall time it excludes time spent waiting for a CPU, so it shows
/// what the kernel does when it runs, even on a loaded machine.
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

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(|a, b| a.total_cmp(b));
    v[v.len() / 2]
}

/// Deterministic values in [-1, 1) from the crate's seeded RNG.
fn filled(r: usize, c: usize, seed: u64) -> Array2<f32> {
    use rand::Rng;
    let mut rng = bipose_tensor::seeded_rng(seed);
    Array2::from_shape_simple_fn((r, c), || rng.random_range(-1.0..1.0))
}

fn main() {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let mut m = 1000usize;
    let mut k = 512usize;
    let mut n = 1024usize;
    let mut threads = 2usize;
    let mut samples = 9usize;
    let (mut ta, mut tb) = (false, false);
    let mut ours = Kernel::Avx512;
    let mut network = false;
    let mut blockings: Vec<(usize, usize)> = Vec::new();
    let mut it = args.iter();
    while let Some(a) = it.next() {
        let mut num = |name: &str| -> usize {
            it.next()
                .and_then(|v| v.parse().ok())
                .unwrap_or_else(|| panic!("{name} needs a number"))
        };
        match a.as_str() {
            "--m" => m = num("--m"),
            "--k" => k = num("--k"),
            "--n" => n = num("--n"),
            "--threads" => threads = num("--threads"),
            "--samples" => samples = num("--samples").max(7),
            "--network" => network = true,
            "--blockings" => {
                blockings = it
                    .next()
                    .map(|v| parse_blockings(v))
                    .unwrap_or_else(|| panic!("--blockings needs NC,MC/NC,MC…"))
            }
            "--ta" => ta = true,
            "--tb" => tb = true,
            "--kernel" => {
                ours = match it.next().map(String::as_str) {
                    Some("avx2") => Kernel::Avx2,
                    Some("avx512") => Kernel::Avx512,
                    other => panic!("--kernel avx512|avx2, got {other:?}"),
                }
            }
            other => panic!("unknown argument {other}; see the example's doc"),
        }
    }
    let ours = ours.clamped();
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build()
        .unwrap();
    if !blockings.is_empty() {
        compare_blockings(&pool, ours, threads, samples, &blockings);
        return;
    }
    if network {
        network_shapes(&pool, ours, threads, samples);
        return;
    }
    let (a_store, b_store) = shape_operands(m, k, n, ta, tb);
    let (a, b) = (view_of(&a_store, ta), view_of(&b_store, tb));
    let mut c = Array2::<f32>::zeros((m, n));
    let flops = 2.0 * (m as f64) * (k as f64) * (n as f64);
    let paths = [
        (ours, format!("ours ({ours:?})")),
        (Kernel::Fallback, "matrixmultiply path".into()),
    ];
    println!(
        "gemm ({m}×{k})·({k}×{n}){}{}, {threads} thread(s), load average at start: {}",
        if ta { " A=transposed view" } else { "" },
        if tb { " B=transposed view" } else { "" },
        loadavg()
    );
    println!("{}", blocking_line(ours));
    // (wall seconds, CPU seconds of all threads) per call.
    let run = |kern: Kernel, reps: usize, c: &mut Array2<f32>| -> (f64, f64) {
        pool.install(|| {
            let cpu0 = cpu_ns();
            let t = Instant::now();
            for _ in 0..reps {
                gemm_with(kern, 1.0, a, b, 0.0, c.view_mut(), Epilogue::default());
            }
            let wall = t.elapsed().as_secs_f64() / reps as f64;
            (wall, (cpu_ns() - cpu0) as f64 * 1e-9 / reps as f64)
        })
    };
    // Warm-up and repetition count per path (≥ 50 ms per sample).
    let reps: Vec<usize> = paths
        .iter()
        .map(|(kern, _)| reps_for(0.05, |r| run(*kern, r, &mut c).0))
        .collect();
    let mut times = vec![Vec::new(); paths.len()];
    let mut cpu = vec![Vec::new(); paths.len()];
    for _ in 0..samples {
        for (i, (kern, _)) in paths.iter().enumerate() {
            let (w, t) = run(*kern, reps[i], &mut c);
            times[i].push(w);
            cpu[i].push(t);
        }
    }
    // Agreement of the two paths on this product.
    let mut c0 = Array2::<f32>::zeros((m, n));
    let mut c1 = Array2::<f32>::zeros((m, n));
    pool.install(|| {
        gemm_with(ours, 1.0, a, b, 0.0, c0.view_mut(), Epilogue::default());
        gemm_with(
            Kernel::Fallback,
            1.0,
            a,
            b,
            0.0,
            c1.view_mut(),
            Epilogue::default(),
        );
    });
    let maxdiff = c0
        .iter()
        .zip(c1.iter())
        .map(|(x, y)| (x - y).abs())
        .fold(0f32, f32::max);
    println!(
        "| path | median ms | min ms | GFLOP/s (median) | CPU ms (median, all threads) | samples × reps |"
    );
    println!("|---|---|---|---|---|---|");
    let med: Vec<f64> = times.iter().map(|t| median(t.clone())).collect();
    for (i, (_, name)) in paths.iter().enumerate() {
        let min = times[i].iter().copied().fold(f64::INFINITY, f64::min);
        println!(
            "| {name} | {:.3} | {:.3} | {:.1} | {:.3} | {samples} × {} |",
            med[i] * 1e3,
            min * 1e3,
            flops / med[i] / 1e9,
            median(cpu[i].clone()) * 1e3,
            reps[i]
        );
    }
    println!(
        "ratio ours/matrixmultiply (throughput): {:.2}; max |ours − matrixmultiply| = {maxdiff:.2e}",
        med[1] / med[0]
    );
    // The machine's ceiling in the same run: FMA chains on every thread of the pool at once.
    let peaks: Vec<Option<(Kernel, f64)>> = pool.broadcast(|_| fma_peak_gflops(0.3));
    if peaks.iter().all(Option::is_some) {
        let peak: f64 = peaks.iter().flatten().map(|p| p.1).sum();
        let width = peaks.iter().flatten().map(|p| p.0).next().unwrap();
        println!(
            "FMA peak ({width:?} width) of the {threads} thread(s), same run: {peak:.1} GFLOP/s; ours = {:.0} % of it, matrixmultiply path = {:.0} %",
            100.0 * flops / med[0] / 1e9 / peak,
            100.0 * flops / med[1] / 1e9 / peak
        );
    }
    println!("load average at end: {}", loadavg());
    println!("gflops={:.1}", flops / med[0] / 1e9);
}

/// The row-major operand stores of an `m × k × n` product; A is stored `[k, m]` when `ta` (the
/// product uses its transposed view), B `[n, k]` when `tb`.
fn shape_operands(m: usize, k: usize, n: usize, ta: bool, tb: bool) -> (Array2<f32>, Array2<f32>) {
    (
        if ta { filled(k, m, 1) } else { filled(m, k, 1) },
        if tb { filled(n, k, 2) } else { filled(k, n, 2) },
    )
}

/// The store itself or its transposed view.
fn view_of(store: &Array2<f32>, transposed: bool) -> ArrayView2<'_, f32> {
    if transposed {
        store.t()
    } else {
        store.view()
    }
}

/// Repetitions for a sample of at least `seconds`, from `run(reps)` (seconds per product): one
/// warm-up call, then one timed call.
fn reps_for(seconds: f64, mut run: impl FnMut(usize) -> f64) -> usize {
    run(1);
    ((seconds / run(1).max(1e-7)).ceil() as usize).max(1)
}

/// Seconds per product of `reps` products `C = A·B` with `kern` on `pool`.
fn time_gemm(
    pool: &rayon::ThreadPool,
    kern: Kernel,
    a: ArrayView2<f32>,
    b: ArrayView2<f32>,
    c: &mut Array2<f32>,
    reps: usize,
) -> f64 {
    pool.install(|| {
        let t = Instant::now();
        for _ in 0..reps {
            gemm_with(kern, 1.0, a, b, 0.0, c.view_mut(), Epilogue::default());
        }
        t.elapsed().as_secs_f64() / reps as f64
    })
}

/// `NC,MC/NC,MC/…` as pairs.
fn parse_blockings(v: &str) -> Vec<(usize, usize)> {
    v.split('/')
        .map(|p| {
            let (n, m) = p
                .split_once(',')
                .unwrap_or_else(|| panic!("--blockings: {p} is not NC,MC"));
            (n.trim().parse().unwrap(), m.trim().parse().unwrap())
        })
        .collect()
}

/// `--blockings`: our kernel on [`NETWORK_SHAPES`] under each column / row block (`NC,MC`), the
/// blockings alternated sample by sample in this process (the products are bit-identical under
/// all of them: checked here); median ms per blocking and its time relative to the first.
fn compare_blockings(
    pool: &rayon::ThreadPool,
    kern: Kernel,
    threads: usize,
    samples: usize,
    blockings: &[(usize, usize)],
) {
    println!(
        "{kern:?} kernel, {threads} thread(s), host {}; load average at start: {}",
        blocking_line(kern),
        loadavg()
    );
    let names: Vec<String> = blockings
        .iter()
        .map(|&b| {
            set_blocking(Some(b));
            let bl = blocking(kern).unwrap();
            format!("NC {} × MC {}", bl.nc, bl.mc)
        })
        .collect();
    set_blocking(None);
    print!("| m × k × n | operands |");
    for n in &names {
        print!(" {n} ms |");
    }
    println!(" time / first |");
    println!("|---|---|{}---:|", "---:|".repeat(names.len()));
    let mut total = vec![0.0; blockings.len()];
    for (m, k, n, ta, tb) in NETWORK_SHAPES {
        let (a_store, b_store) = shape_operands(m, k, n, ta, tb);
        let (a, b) = (view_of(&a_store, ta), view_of(&b_store, tb));
        let mut outs: Vec<Array2<f32>> = vec![Array2::<f32>::zeros((m, n)); blockings.len()];
        let run = |reps: usize, c: &mut Array2<f32>| time_gemm(pool, kern, a, b, c, reps);
        set_blocking(Some(blockings[0]));
        let reps = reps_for(0.03, |r| run(r, &mut outs[0]));
        let mut times = vec![Vec::new(); blockings.len()];
        for _ in 0..samples {
            for (i, &bl) in blockings.iter().enumerate() {
                set_blocking(Some(bl));
                times[i].push(run(reps, &mut outs[i]));
            }
        }
        set_blocking(None);
        assert!(
            outs.iter().all(|o| *o == outs[0]),
            "blockings gave different products for {m}×{k}×{n}"
        );
        let med: Vec<f64> = times.into_iter().map(median).collect();
        print!(
            "| {m} × {k} × {n} | {}·{} |",
            if ta { "Aᵀ" } else { "A" },
            if tb { "Bᵀ" } else { "B" }
        );
        for (i, t) in med.iter().enumerate() {
            total[i] += t;
            print!(" {:.3} |", t * 1e3);
        }
        let rel: Vec<String> = med
            .iter()
            .skip(1)
            .map(|t| format!("{:.3}", t / med[0]))
            .collect();
        println!(" {} |", rel.join(" / "));
    }
    let rel: Vec<String> = total
        .iter()
        .skip(1)
        .map(|t| format!("{:.3}", t / total[0]))
        .collect();
    println!(
        "sum of medians, time relative to {}: {}; load average at end: {}",
        names[0],
        rel.join(" / "),
        loadavg()
    );
}

/// The block sizes of `kern` and the caches they come from, one line.
fn blocking_line(kern: Kernel) -> String {
    let caches = match CacheSizes::of_host() {
        Some(c) => format!(
            "L1d {} KiB, L2 {} KiB, L3 share {} KiB",
            c.l1d >> 10,
            c.l2 >> 10,
            c.l3_share >> 10
        ),
        None => "cache sizes not readable".into(),
    };
    match blocking(kern) {
        Some(b) => format!(
            "blocking KC {} × NC {} × MC {} ({caches}{})",
            b.kc,
            b.nc,
            b.mc,
            if std::env::var_os("BIPOSE_GEMM_BLOCKING").is_some() {
                "; BIPOSE_GEMM_BLOCKING set"
            } else {
                ""
            }
        ),
        None => format!("{kern:?}: no packed blocking ({caches})"),
    }
}

/// The slowest GEMM shapes of one `paper` training step (`cargo run --release -p bipose-model
/// --example profile -- --preset paper`): `(m, k, n, A transposed, B transposed)`.
const NETWORK_SHAPES: [(usize, usize, usize, bool, bool); 10] = [
    (1000, 512, 1024, false, true),
    (1024, 1000, 512, true, false),
    (1000, 1024, 512, false, false),
    (1024, 1000, 1000, true, false),
    (1000, 1024, 1000, false, false),
    (1000, 1000, 1024, false, true),
    (512, 1000, 1024, true, false),
    (1000, 256, 512, false, true),
    (1000, 512, 512, false, false),
    (128, 128, 64, true, false),
];

/// `--network`: our kernel on [`NETWORK_SHAPES`], share of the same-run FMA peak per shape.
fn network_shapes(pool: &rayon::ThreadPool, kern: Kernel, threads: usize, samples: usize) {
    let peak = || pool.install(|| fma_peak_pool_gflops(0.3));
    let p0 = peak();
    println!(
        "{kern:?} kernel, {threads} thread(s), load average at start: {}",
        loadavg()
    );
    println!("{}", blocking_line(kern));
    println!("| m × k × n | operands | median ms | GFLOP/s | share of peak |");
    println!("|---|---|---:|---:|---:|");
    let mut rows = Vec::new();
    for (m, k, n, ta, tb) in NETWORK_SHAPES {
        let (a_store, b_store) = shape_operands(m, k, n, ta, tb);
        let (a, b) = (view_of(&a_store, ta), view_of(&b_store, tb));
        let mut c = Array2::<f32>::zeros((m, n));
        let run = |reps: usize, c: &mut Array2<f32>| time_gemm(pool, kern, a, b, c, reps);
        let reps = reps_for(0.03, |r| run(r, &mut c));
        let t = median((0..samples).map(|_| run(reps, &mut c)).collect());
        rows.push((m, k, n, ta, tb, t, 2.0 * (m * k * n) as f64 / t / 1e9));
    }
    let p1 = peak();
    let peak = 0.5 * (p0 + p1);
    let mut worst = f64::INFINITY;
    for (m, k, n, ta, tb, t, gf) in rows {
        let share = 100.0 * gf / peak;
        worst = worst.min(share);
        println!(
            "| {m} × {k} × {n} | {}·{} | {:.3} | {gf:.1} | {share:.0} % |",
            if ta { "Aᵀ" } else { "A" },
            if tb { "Bᵀ" } else { "B" },
            t * 1e3
        );
    }
    println!(
        "FMA peak of the {threads} thread(s), same run: {p0:.1} before, {p1:.1} after (GFLOP/s); load average at end: {}",
        loadavg()
    );
    println!("worst_share={worst:.0}");
}
