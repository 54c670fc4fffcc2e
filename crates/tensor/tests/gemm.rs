//! `gemm` / `gemm_ex` / `gemm_new` against an f64-accumulated triple loop, for every kernel
//! (AVX-512, AVX2, matrixmultiply fallback — forced; a kernel the CPU lacks is clamped to the next
//! one and reported), odd shapes, strided / transposed / stepped / reversed views, α/β combinations
//! (β = 0 over NaN garbage), the fused bias/ReLU epilogue, and determinism across runs and
//! thread counts.

#![allow(clippy::unwrap_used)]

use bipose_tensor::gemm::{gemm, gemm_ex, gemm_new, gemm_with, with_kernel, Epilogue, Kernel};
use ndarray::{s, Array2, ArrayView2, ArrayViewMut2};

const KERNELS: [Kernel; 3] = [Kernel::Avx512, Kernel::Avx2, Kernel::Fallback];

/// Deterministic values in [-1, 1) from the crate's seeded RNG.
fn filled(r: usize, c: usize, seed: u64) -> Array2<f32> {
    use rand::Rng;
    let mut rng = bipose_tensor::seeded_rng(seed);
    Array2::from_shape_simple_fn((r, c), || rng.random_range(-1.0..1.0))
}

fn pool(n: usize) -> rayon::ThreadPool {
    rayon::ThreadPoolBuilder::new()
        .num_threads(n)
        .build()
        .unwrap()
}

/// How an operand of logical shape `[r, c]` is laid out in memory.
#[derive(Clone, Copy, Debug)]
enum Layout {
    /// Row-major.
    Rows,
    /// Transposed view of a row-major `[c, r]` array.
    Trans,
    /// Every 2nd row and 3rd column of a bigger array (non-unit strides both ways).
    Stepped,
    /// Rows in reverse order (negative row stride).
    Reversed,
}

const LAYOUTS: [Layout; 4] = [
    Layout::Rows,
    Layout::Trans,
    Layout::Stepped,
    Layout::Reversed,
];

/// Storage for an `[r, c]` operand with the given layout, filled from `seed`.
fn store(r: usize, c: usize, l: Layout, seed: u64) -> Array2<f32> {
    match l {
        Layout::Rows | Layout::Reversed => filled(r, c, seed),
        Layout::Trans => filled(c, r, seed),
        Layout::Stepped => filled(2 * r.max(1), 3 * c.max(1), seed),
    }
}

fn view(a: &Array2<f32>, r: usize, c: usize, l: Layout) -> ArrayView2<'_, f32> {
    let v = match l {
        Layout::Rows => a.view(),
        Layout::Reversed => a.slice(s![..;-1, ..]),
        Layout::Trans => a.t(),
        Layout::Stepped => a.slice(s![..2 * r;2, ..3 * c;3]),
    };
    assert_eq!(v.dim(), (r, c));
    v
}

fn view_mut(a: &mut Array2<f32>, r: usize, c: usize, l: Layout) -> ArrayViewMut2<'_, f32> {
    let v = match l {
        Layout::Rows => a.view_mut(),
        Layout::Reversed => a.slice_mut(s![..;-1, ..]),
        Layout::Trans => a.view_mut().reversed_axes(),
        Layout::Stepped => a.slice_mut(s![..2 * r;2, ..3 * c;3]),
    };
    assert_eq!(v.dim(), (r, c));
    v
}

/// Checks `got = act(α·A·B + β·C₀ + bias)` against an f64 triple loop, with a tolerance of a few
/// f32 roundings per term of the sum (relative to Σ|terms|, so it grows with K).
#[allow(clippy::too_many_arguments)]
fn check(
    what: &str,
    got: &ArrayView2<f32>,
    alpha: f32,
    a: &ArrayView2<f32>,
    b: &ArrayView2<f32>,
    beta: f32,
    c0: &Array2<f32>,
    epi: Epilogue<'_>,
) {
    let (m, k) = a.dim();
    let n = b.dim().1;
    assert_eq!(got.dim(), (m, n), "{what}: shape");
    for i in 0..m {
        for j in 0..n {
            let (mut s, mut abs) = (0f64, 0f64);
            for p in 0..k {
                let t = f64::from(a[[i, p]]) * f64::from(b[[p, j]]);
                s += t;
                abs += t.abs();
            }
            let mut r = f64::from(alpha) * s;
            abs *= f64::from(alpha).abs();
            if beta != 0.0 {
                r += f64::from(beta) * f64::from(c0[[i, j]]);
                abs += (f64::from(beta) * f64::from(c0[[i, j]])).abs();
            }
            if let Some(bias) = epi.bias {
                r += f64::from(bias[j]);
                abs += f64::from(bias[j]).abs();
            }
            if epi.relu {
                r = r.max(0.0);
            }
            let tol = (k as f64 + 4.0) * 1.2e-7 * abs + 1e-30;
            let g = f64::from(got[[i, j]]);
            assert!(
                g.is_finite() && (g - r).abs() <= tol,
                "{what}: C[{i},{j}] = {g}, want {r} (tol {tol:.2e})"
            );
        }
    }
}

/// One product with the given layouts into a fresh C of layout `lc`, through `gemm_with`.
#[allow(clippy::too_many_arguments)]
fn case(
    kern: Kernel,
    (m, k, n): (usize, usize, usize),
    (la, lb, lc): (Layout, Layout, Layout),
    alpha: f32,
    beta: f32,
    bias: bool,
    relu: bool,
    seed: u64,
) {
    let sa = store(m, k, la, seed);
    let sb = store(k, n, lb, seed + 1);
    let (a, b) = (view(&sa, m, k, la), view(&sb, k, n, lb));
    let bias_v: Vec<f32> = filled(1, n, seed + 2).iter().copied().collect();
    let epi = Epilogue {
        bias: bias.then_some(&bias_v[..]),
        relu,
    };
    // C₀: garbage NaN when β = 0 (must not leak into the result), values otherwise.
    let c0 = if beta == 0.0 {
        Array2::from_elem((m, n), f32::NAN)
    } else {
        filled(m, n, seed + 3)
    };
    let mut sc = match lc {
        Layout::Trans => Array2::from_elem((n, m), f32::NAN),
        Layout::Stepped => Array2::from_elem((2 * m.max(1), 3 * n.max(1)), f32::NAN),
        _ => Array2::from_elem((m, n), f32::NAN),
    };
    view_mut(&mut sc, m, n, lc).assign(&c0);
    gemm_with(kern, alpha, a, b, beta, view_mut(&mut sc, m, n, lc), epi);
    let what = format!(
        "{kern:?} ({m}×{k})·({k}×{n}) {la:?}/{lb:?}/{lc:?} α={alpha} β={beta} bias={bias} relu={relu}"
    );
    let got = view(&sc, m, n, lc);
    check(&what, &got, alpha, &a, &b, beta, &c0, epi);
    // Elements of a stepped C outside the view are untouched.
    if let Layout::Stepped = lc {
        assert!(
            sc.slice(s![1..;2, ..]).iter().all(|v| v.is_nan()),
            "{what}: wrote outside C"
        );
    }
}

fn report_clamps() {
    for k in KERNELS {
        if k.clamped() != k {
            eprintln!(
                "note: {k:?} not available on this CPU; tested as {:?}",
                k.clamped()
            );
        }
    }
}

/// Odd shapes (not multiples of any tile), K = 0, empty outputs, every operand layout.
#[test]
fn odd_shapes_all_layouts_all_kernels() {
    report_clamps();
    let shapes = [
        (1, 1, 1),
        (7, 13, 5),
        (17, 31, 33),
        (100, 1, 100),
        (1, 1000, 1),
        (13, 300, 47),
        (5, 0, 7),
        (0, 5, 3),
        (4, 6, 0),
        (25, 257, 65),
    ];
    let p1 = pool(1);
    let mut seed = 10;
    for kern in KERNELS {
        for &shape in &shapes {
            for la in LAYOUTS {
                for lb in LAYOUTS {
                    seed += 1;
                    let lc = LAYOUTS[(seed % 4) as usize];
                    let (alpha, beta) =
                        [(1.0, 0.0), (1.0, 1.0), (-0.5, 0.25), (2.0, 0.0)][(seed % 4) as usize];
                    let (bias, relu) = [(false, false), (true, false), (false, true), (true, true)]
                        [((seed / 4) % 4) as usize];
                    p1.install(|| {
                        case(kern, shape, (la, lb, lc), alpha, beta, bias, relu, seed);
                    });
                }
            }
        }
    }
}

/// Every α/β and epilogue combination, every C layout, at sizes with several depth and column
/// blocks, on a 2-thread pool (the parallel split) and a 1-thread pool.
#[test]
fn alpha_beta_epilogue_combinations() {
    let combos = [
        (1.0, 0.0),
        (1.0, 1.0),
        (-0.5, 0.0),
        (-0.5, 1.0),
        (0.75, -2.0),
    ];
    for threads in [1, 2] {
        let p = pool(threads);
        for kern in KERNELS {
            for (ci, &(alpha, beta)) in combos.iter().enumerate() {
                for (bias, relu) in [(false, false), (true, false), (false, true), (true, true)] {
                    for lc in LAYOUTS {
                        let shape = if ci % 2 == 0 {
                            (70, 300, 600)
                        } else {
                            (200, 40, 530)
                        };
                        p.install(|| {
                            case(
                                kern,
                                shape,
                                (Layout::Rows, Layout::Trans, lc),
                                alpha,
                                beta,
                                bias,
                                relu,
                                7,
                            );
                        });
                    }
                }
            }
        }
    }
}

/// Large products: several column blocks (n > 512), several depth blocks, the row split, the
/// column split of short outputs, and the transposed-A weight-gradient form.
#[test]
fn large_products_parallel() {
    let p2 = pool(2);
    let cases = [
        ((300, 600, 1100), (Layout::Rows, Layout::Rows, Layout::Rows)),
        ((4, 70, 9000), (Layout::Rows, Layout::Rows, Layout::Rows)),
        (
            (128, 1000, 200),
            (Layout::Trans, Layout::Rows, Layout::Rows),
        ),
        (
            (333, 129, 517),
            (Layout::Rows, Layout::Trans, Layout::Trans),
        ),
    ];
    for kern in KERNELS {
        for (i, &(shape, lay)) in cases.iter().enumerate() {
            p2.install(|| {
                case(
                    kern,
                    shape,
                    lay,
                    1.0,
                    if i % 2 == 0 { 0.0 } else { 1.0 },
                    i == 1,
                    i == 2,
                    40 + i as u64,
                )
            });
        }
    }
}

/// `gemm_new` equals `gemm_ex` into a zeroed output bit for bit, and `with_kernel` forces the
/// kernel of `gemm`/`gemm_ex` on this thread (and restores it).
#[test]
fn gemm_new_and_with_kernel() {
    let before = Kernel::current();
    for kern in KERNELS {
        for &(m, k, n) in &[(1, 1, 1), (37, 0, 9), (300, 200, 260), (1000, 64, 128)] {
            let (a, b) = (filled(m, k, 1), filled(n, k, 2));
            let bias: Vec<f32> = filled(1, n, 3).iter().copied().collect();
            let epi = Epilogue {
                bias: Some(&bias),
                relu: true,
            };
            let fresh = with_kernel(kern, || {
                assert_eq!(Kernel::current(), kern.clamped());
                gemm_new(1.0, a.view(), b.t(), epi)
            });
            let mut c = Array2::zeros((m, n));
            gemm_with(kern, 1.0, a.view(), b.t(), 0.0, c.view_mut(), epi);
            assert_eq!(fresh, c, "{kern:?} {m}×{k}×{n}");
            let mut c2 = Array2::from_elem((m, n), f32::NAN);
            with_kernel(kern, || {
                gemm_ex(1.0, a.view(), b.t(), 0.0, c2.view_mut(), epi)
            });
            assert_eq!(c2, c);
            let mut c3 = Array2::from_elem((m, n), f32::NAN);
            with_kernel(kern, || gemm(1.0, a.view(), b.t(), 0.0, c3.view_mut()));
            check(
                "gemm",
                &c3.view(),
                1.0,
                &a.view(),
                &b.t(),
                0.0,
                &c3,
                Epilogue::default(),
            );
        }
    }
    assert_eq!(Kernel::current(), before);
}

/// Bit-identical results: twice on the same pool, on two separate 1-thread pools, and (for the
/// packed kernels, whose sums never depend on the split) between 1 and 2 threads.
#[test]
fn deterministic_across_runs_and_threads() {
    let (a, b) = (filled(1000, 512, 5), filled(512, 1024, 6));
    let bias: Vec<f32> = filled(1, 1024, 7).iter().copied().collect();
    let epi = Epilogue {
        bias: Some(&bias),
        relu: false,
    };
    let run = |p: &rayon::ThreadPool, kern: Kernel| {
        let mut c = filled(1000, 1024, 8);
        p.install(|| gemm_with(kern, 0.5, a.view(), b.view(), 1.0, c.view_mut(), epi));
        c
    };
    let (p1a, p1b, p2) = (pool(1), pool(1), pool(2));
    for kern in KERNELS {
        let r1 = run(&p1a, kern);
        assert_eq!(r1, run(&p1a, kern), "{kern:?}: same pool twice");
        assert_eq!(r1, run(&p1b, kern), "{kern:?}: two 1-thread pools");
        let r2 = run(&p2, kern);
        assert_eq!(r2, run(&p2, kern), "{kern:?}: 2-thread pool twice");
        if kern.clamped() != Kernel::Fallback {
            assert_eq!(r1, r2, "{kern:?}: 1 vs 2 threads");
        }
    }
}

#[test]
fn fma_peak_probe_reports_a_finite_positive_rate_at_the_widest_kernel_width() {
    use bipose_tensor::gemm::{fma_peak_gflops, Kernel};
    match fma_peak_gflops(0.01) {
        Some((width, g)) => {
            let widest = if Kernel::Avx512.is_available() {
                Kernel::Avx512
            } else {
                Kernel::Avx2
            };
            assert_eq!(width, widest);
            assert!(width.is_available());
            assert!(g.is_finite() && g > 1.0, "{g} GFLOP/s");
        }
        None => assert!(!Kernel::Avx2.is_available() && !Kernel::Avx512.is_available()),
    }
}

/// The parallel driver (independent per-thread blocks of whole row or column panels) is
/// bit-identical to the 1-thread product, for row and column splits, uneven splits (3 threads),
/// several row blocks (m > 768), strided views and every epilogue.
#[test]
fn per_thread_split_equals_one_thread() {
    let shapes = [
        (1000, 300, 700),
        (7, 130, 9001),
        (2000, 513, 129),
        (61, 64, 3000),
    ];
    let pools = [pool(2), pool(3)];
    for kern in [Kernel::Avx512, Kernel::Avx2] {
        if kern.clamped() != kern {
            continue;
        }
        for (i, &(m, k, n)) in shapes.iter().enumerate() {
            let a = filled(m, k, 60 + i as u64);
            let bt = filled(n, k, 70 + i as u64); // B as a transposed view
            let bias: Vec<f32> = filled(1, n, 80 + i as u64).iter().copied().collect();
            let epi = Epilogue {
                bias: (i != 2).then_some(&bias[..]),
                relu: i % 3 == 0,
            };
            let c0 = filled(m, n, 90 + i as u64);
            let run = |p: &rayon::ThreadPool| {
                let mut c = c0.clone();
                p.install(|| gemm_with(kern, 0.75, a.view(), bt.t(), 0.5, c.view_mut(), epi));
                c
            };
            let serial = run(&pool(1));
            check(
                "split",
                &serial.view(),
                0.75,
                &a.view(),
                &bt.t(),
                0.5,
                &c0,
                epi,
            );
            for p in &pools {
                let split = run(p);
                assert!(
                    split
                        .iter()
                        .zip(serial.iter())
                        .all(|(x, y)| x.to_bits() == y.to_bits()),
                    "{kern:?} {m}×{k}×{n}, {} threads",
                    p.current_num_threads()
                );
            }
        }
    }
}
