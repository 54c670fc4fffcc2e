//! f32 GEMM `C ← act(α·A·B + β·C + bias)` with packed panels and register-blocked SIMD kernels.
//!
//! # Algorithm (BLIS-style, row-major orientation)
//! ```text
//! split C into one block of whole row panels per rayon thread (or of whole column panels, for
//! short outputs); per thread, independently:
//!   for ic in 0..m step MC                  (row block of A and C, ≤ 768 rows)
//!     for pc in 0..k step KC                (depth block)
//!       pack A[ic.., pc..] into MR-high micro-panels (once per row and depth block)
//!       for jc in 0..n step NC              (column block of B and C)
//!         pack B[pc.., jc..] into NR-wide micro-panels
//!         for each row panel ir (MR rows):   the A micro-panel stays in L1
//!           for each column panel jr (NR columns): micro-kernel on the MR × NR tile of C
//! ```
//! The B micro-panels stream from the packed B block, sized to stay in the L2 of each core: NC
//! and MC come from the host's cache sizes read at run time ([`Blocking`]: KC × NC floats fill
//! half of L2, e.g. 256 × 512 = 512 KiB of a Zen 5's 1 MiB, 256 × 256 of a Zen 3's 512 KiB),
//! and a product is bit-identical under any of them. Each A micro-panel is read from the packed
//! A block once per column block and then reused for every column panel.
//!
//! One fork and one join per product: each thread packs the panels it needs itself (no shared
//! buffer, no barrier inside the product). On the 2-vCPU Zen 3 host, (1000×512)·(512×1024) on 2
//! threads runs at the same speed as the earlier driver (one packed B shared by the threads, two
//! fork-joins per block) within the host's ±10 % noise; the `cpu` preset's 1-sample training
//! step, whose GEMMs are split over both threads, is about 1.07× faster (BENCHMARKS.md).
//!
//! The micro-kernels ([`Kernel::Avx512`]: 12 × 32 tile, [`Kernel::Avx2`]: 6 × 16) accumulate one
//! depth block in registers and apply the epilogue when they store the tile: `α·acc + β·C + bias`
//! on the first depth block (C is not read when β = 0, so garbage/NaN in C is overwritten),
//! `α·acc + C` on later ones, and the ReLU on the last. Edge tiles use AVX-512 masked loads and
//! stores (AVX2 and strided outputs: a scalar store of a register tile). [`Kernel::Fallback`] is
//! the previous `matrixmultiply::sgemm` path (module `fallback`), used on CPUs without AVX2+FMA
//! and on non-x86 targets.
//!
//! # Determinism
//! Every element of C is produced by one kernel call per depth block, which sums its `p` in order,
//! and the depth blocks are applied in order; the split of tiles across threads only decides *who*
//! computes a tile, never the order of any sum. Results are therefore bit-identical run to run and
//! for any thread count (for a fixed kernel). No atomics, no reductions across threads.
//!
//! The kernel is chosen once per process by runtime feature detection (overridable with the
//! environment variable `BIPOSE_GEMM=avx512|avx2|fallback`, clamped to what the CPU supports),
//! and per call with [`gemm_with`] or per scope with [`with_kernel`] (tests, benchmarks).

// The GEMM is the crate's unsafe code: SIMD intrinsics and raw-pointer packing / tile stores.
#![allow(unsafe_code)]

mod blocking;
mod fallback;
#[cfg(target_arch = "x86_64")]
mod kernel_avx2;
#[cfg(target_arch = "x86_64")]
mod kernel_avx512;
mod pack;

use std::cell::Cell;
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::OnceLock;

use ndarray::{Array2, ArrayView2, ArrayViewMut2};
use rayon::prelude::*;

use pack::MatPtr;

pub use blocking::{Blocking, CacheSizes};

/// The FMA throughput of the core this thread runs on, in GFLOP/s, at the widest SIMD width a
/// packed kernel uses here: independent `zmm` (AVX-512F) or, without AVX-512, `ymm` (AVX2+FMA)
/// FMA chains with no memory traffic, repeated for about `seconds` and timed by wall clock. This
/// is the ceiling a GEMM kernel is measured against on the same machine, in the same run (the
/// host's speed varies from day to day). Returns the width probed (`Avx512` or `Avx2`) with the
/// rate; `None` where neither kernel is available.
pub fn fma_peak_gflops(seconds: f64) -> Option<(Kernel, f64)> {
    #[cfg(target_arch = "x86_64")]
    for kern in [Kernel::Avx512, Kernel::Avx2] {
        if !kern.is_available() {
            continue;
        }
        let start = std::time::Instant::now();
        let mut flops = 0.0f64;
        while start.elapsed().as_secs_f64() < seconds {
            // SAFETY: the probe's CPU features were checked by `is_available` just above.
            flops += unsafe {
                match kern {
                    Kernel::Avx512 => kernel_avx512::fma_chains(1 << 16),
                    _ => kernel_avx2::fma_chains(1 << 16),
                }
            };
        }
        return Some((kern, flops / start.elapsed().as_secs_f64() / 1e9));
    }
    let _ = seconds;
    None
}

/// The same-run FMA peak of the current rayon pool: [`fma_peak_gflops`] on every thread of the
/// pool at once, summed (0 where no packed kernel is available). Call it inside
/// `pool.install(…)` for another pool than the global one.
pub fn fma_peak_pool_gflops(seconds: f64) -> f64 {
    rayon::broadcast(|_| fma_peak_gflops(seconds).map_or(0.0, |p| p.1))
        .iter()
        .sum()
}

/// Products with at least this many multiply-adds (`m·n·k`) are split across rayon threads.
pub const PAR_MIN_FLOPS: usize = 1 << 21;
/// Smallest row (or column) block handed to one thread by the fallback path.
const MIN_BLOCK: usize = 16;

/// Fused work done when the GEMM stores C: `C ← act(α·A·B + β·C + bias)`.
#[derive(Clone, Copy, Debug, Default)]
pub struct Epilogue<'a> {
    /// Added to every row of C (one value per column of C, i.e. per output channel); length `n`.
    pub bias: Option<&'a [f32]>,
    /// `max(·, 0)` after the bias (NaN becomes 0, as with `f32::max`).
    pub relu: bool,
}

/// The GEMM implementation used for a call.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Kernel {
    /// Packed panels, AVX-512F 12 × 32 micro-kernel.
    Avx512,
    /// Packed panels, AVX2+FMA 6 × 16 micro-kernel.
    Avx2,
    /// `matrixmultiply::sgemm` per thread block, epilogue as a separate pass.
    Fallback,
}

impl Kernel {
    /// Whether this CPU can run the kernel.
    pub fn is_available(self) -> bool {
        match self {
            Kernel::Fallback => true,
            #[cfg(target_arch = "x86_64")]
            Kernel::Avx512 => std::arch::is_x86_feature_detected!("avx512f"),
            #[cfg(target_arch = "x86_64")]
            Kernel::Avx2 => {
                std::arch::is_x86_feature_detected!("avx2")
                    && std::arch::is_x86_feature_detected!("fma")
            }
            #[cfg(not(target_arch = "x86_64"))]
            _ => false,
        }
    }

    /// This kernel if available, else the best available one below it
    /// (AVX-512 → AVX2 → fallback).
    pub fn clamped(self) -> Kernel {
        let order = [Kernel::Avx512, Kernel::Avx2, Kernel::Fallback];
        let start = order.iter().position(|&k| k == self).unwrap_or(2);
        order[start..]
            .iter()
            .copied()
            .find(|k| k.is_available())
            .unwrap_or(Kernel::Fallback)
    }

    /// The process default: the best kernel the CPU supports, or `BIPOSE_GEMM`
    /// (`avx512`, `avx2`, `fallback`) clamped to what it supports. Detected once.
    pub fn default_kernel() -> Kernel {
        static DEFAULT: OnceLock<Kernel> = OnceLock::new();
        *DEFAULT.get_or_init(|| {
            let want = match std::env::var("BIPOSE_GEMM").as_deref() {
                Ok("avx2") => Kernel::Avx2,
                Ok("fallback") | Ok("matrixmultiply") => Kernel::Fallback,
                _ => Kernel::Avx512,
            };
            want.clamped()
        })
    }

    /// The kernel a [`gemm`] call on this thread uses now: the [`with_kernel`] override if one is
    /// active, else [`Kernel::default_kernel`].
    pub fn current() -> Kernel {
        FORCED
            .with(Cell::get)
            .unwrap_or_else(Kernel::default_kernel)
    }
}

thread_local! {
    static FORCED: Cell<Option<Kernel>> = const { Cell::new(None) };
    /// The packed A and B blocks of the serial products run on this thread (taken while in use,
    /// so a nested GEMM run by work stealing on the same thread simply allocates its own).
    static PACK_BUF: Cell<Vec<f32>> = const { Cell::new(Vec::new()) };
}

/// Runs `f` with every [`gemm`] / [`gemm_ex`] call *started on this thread* using `kernel`
/// (clamped to what the CPU supports). Calls started on other rayon threads inside `f` (e.g. an
/// outer `par_iter` over GEMMs) keep the default. Restores the previous setting afterwards.
pub fn with_kernel<R>(kernel: Kernel, f: impl FnOnce() -> R) -> R {
    struct Restore(Option<Kernel>);
    impl Drop for Restore {
        fn drop(&mut self) {
            FORCED.with(|c| c.set(self.0));
        }
    }
    let _restore = Restore(FORCED.with(|c| c.replace(Some(kernel.clamped()))));
    f()
}

/// `C ← α·A·B + β·C`, parallel over the current rayon pool when the product is large.
///
/// # Shapes
/// `a: [m, k]`, `b: [k, n]`, `c: [m, n]`; any strides, including transposed and stepped views
/// (C's must not alias — guaranteed for an `ArrayViewMut2`).
///
/// # Panics
/// If the shapes disagree: callers validate user shapes first, so this is an internal invariant.
pub fn gemm(alpha: f32, a: ArrayView2<f32>, b: ArrayView2<f32>, beta: f32, c: ArrayViewMut2<f32>) {
    gemm_with(Kernel::current(), alpha, a, b, beta, c, Epilogue::default());
}

/// `C ← act(α·A·B + β·C + bias)` with the fused [`Epilogue`].
///
/// # Shapes
/// As [`gemm`]; `epi.bias` has length `n`.
///
/// # Panics
/// If the shapes disagree.
pub fn gemm_ex(
    alpha: f32,
    a: ArrayView2<f32>,
    b: ArrayView2<f32>,
    beta: f32,
    c: ArrayViewMut2<f32>,
    epi: Epilogue<'_>,
) {
    gemm_with(Kernel::current(), alpha, a, b, beta, c, epi);
}

/// Single-threaded `C ← α·A·B + β·C` (the current kernel, no rayon).
///
/// # Shapes
/// As [`gemm`].
pub fn gemm_serial(
    alpha: f32,
    a: ArrayView2<f32>,
    b: ArrayView2<f32>,
    beta: f32,
    c: ArrayViewMut2<f32>,
) {
    run_kernel(
        Kernel::current(),
        alpha,
        a,
        b,
        beta,
        c,
        Epilogue::default(),
        true,
    );
}

/// The timers' key of a product: its shape and which operands are transposed views.
fn shape_of(a: &ArrayView2<f32>, b: &ArrayView2<f32>) -> crate::profile::GemmShape {
    let transposed = |v: &ArrayView2<f32>| v.strides()[0] == 1 && v.strides()[1] != 1;
    crate::profile::GemmShape {
        m: a.dim().0,
        k: a.dim().1,
        n: b.dim().1,
        ta: transposed(a),
        tb: transposed(b),
    }
}

/// One product on `kernel` (already clamped to the CPU): on this thread only when `serial`,
/// else split across the rayon threads as [`threads_for`] decides.
#[allow(clippy::too_many_arguments)]
fn run_kernel(
    kernel: Kernel,
    alpha: f32,
    a: ArrayView2<f32>,
    b: ArrayView2<f32>,
    beta: f32,
    mut c: ArrayViewMut2<f32>,
    epi: Epilogue<'_>,
    serial: bool,
) {
    let (m, n, k) = check(&a, &b, c.dim(), epi);
    let timer = crate::profile::is_enabled().then(|| (shape_of(&a, &b), std::time::Instant::now()));
    match kernel {
        Kernel::Fallback if serial => fallback::serial(alpha, a, b, beta, c, epi),
        Kernel::Fallback => fallback::gemm(alpha, a, b, beta, c, epi),
        kern => {
            let threads = if serial { 1 } else { threads_for(m, n, k) };
            let cm = MatMut::of(&mut c);
            // SAFETY: `cm` addresses the live, uniquely borrowed `c` of shape (m, n).
            unsafe {
                packed(
                    kern,
                    m,
                    n,
                    k,
                    alpha,
                    MatPtr::of(&a),
                    MatPtr::of(&b),
                    beta,
                    cm,
                    epi,
                    threads,
                )
            }
        }
    }
    if let Some((shape, t)) = timer {
        crate::profile::add_gemm(shape, t.elapsed().as_secs_f64());
    }
}

/// [`gemm_ex`] with an explicit kernel (clamped to what the CPU supports).
///
/// # Shapes
/// As [`gemm_ex`].
///
/// # Panics
/// If the shapes disagree.
pub fn gemm_with(
    kernel: Kernel,
    alpha: f32,
    a: ArrayView2<f32>,
    b: ArrayView2<f32>,
    beta: f32,
    c: ArrayViewMut2<f32>,
    epi: Epilogue<'_>,
) {
    run_kernel(kernel.clamped(), alpha, a, b, beta, c, epi, false);
}

/// A new `[m, n]` array `act(α·A·B + bias)`, every element written once by the GEMM (no zero
/// fill first).
///
/// # Shapes
/// `a: [m, k]`, `b: [k, n]`, `epi.bias` of length `n`.
///
/// # Panics
/// If the shapes disagree.
pub fn gemm_new(
    alpha: f32,
    a: ArrayView2<f32>,
    b: ArrayView2<f32>,
    epi: Epilogue<'_>,
) -> Array2<f32> {
    let (m, n) = (a.dim().0, b.dim().1);
    let (_, _, k) = check(&a, &b, (m, n), epi);
    let timer = crate::profile::is_enabled().then(|| (shape_of(&a, &b), std::time::Instant::now()));
    let c = match Kernel::current() {
        Kernel::Fallback => {
            let mut c = Array2::zeros((m, n));
            fallback::gemm(alpha, a, b, 0.0, c.view_mut(), epi);
            c
        }
        kern => {
            let mut c = Array2::<f32>::uninit((m, n));
            let cm = MatMut {
                ptr: c.as_mut_ptr().cast::<f32>(),
                rs: n as isize,
                cs: 1,
            };
            // SAFETY: `cm` addresses the standard-layout (m, n) buffer of `c`. With β = 0 the
            // packed path never reads C, and it writes every element (each tile of the first
            // depth block, or the K = 0 fill), so `c` is fully initialised afterwards;
            // `MaybeUninit<f32>` has the layout of `f32`.
            unsafe {
                packed(
                    kern,
                    m,
                    n,
                    k,
                    alpha,
                    MatPtr::of(&a),
                    MatPtr::of(&b),
                    0.0,
                    cm,
                    epi,
                    threads_for(m, n, k),
                );
                c.assume_init()
            }
        }
    };
    if let Some((shape, t)) = timer {
        crate::profile::add_gemm(shape, t.elapsed().as_secs_f64());
    }
    c
}

/// Shape check shared by the entry points; returns `(m, n, k)`.
fn check(
    a: &ArrayView2<f32>,
    b: &ArrayView2<f32>,
    cdim: (usize, usize),
    epi: Epilogue<'_>,
) -> (usize, usize, usize) {
    let (m, k) = a.dim();
    let (k2, n) = b.dim();
    assert!(
        k == k2 && cdim == (m, n) && epi.bias.is_none_or(|v| v.len() == n),
        "gemm: internal shape invariant violated"
    );
    (m, n, k)
}

/// Threads to split a product over: the current pool's size for products of at least
/// [`PAR_MIN_FLOPS`] multiply-adds, else 1.
fn threads_for(m: usize, n: usize, k: usize) -> usize {
    if m.saturating_mul(n).saturating_mul(k) >= PAR_MIN_FLOPS {
        rayon::current_num_threads().max(1)
    } else {
        1
    }
}

/// A writable strided matrix: element `(i, j)` at `ptr + i·rs + j·cs`.
#[derive(Clone, Copy)]
struct MatMut {
    ptr: *mut f32,
    rs: isize,
    cs: isize,
}

// SAFETY: built only from a uniquely borrowed view that outlives the GEMM; the driver hands
// disjoint tiles of it to different threads, so no element is accessed by two threads.
unsafe impl Send for MatMut {}
// SAFETY: as above (threads write disjoint tiles only).
unsafe impl Sync for MatMut {}

impl MatMut {
    fn of(c: &mut ArrayViewMut2<f32>) -> MatMut {
        MatMut {
            ptr: c.as_mut_ptr(),
            rs: c.strides()[0],
            cs: c.strides()[1],
        }
    }

    /// Pointer to element `(i, j)`.
    ///
    /// # Safety
    /// `(i, j)` must lie inside the matrix.
    #[inline(always)]
    unsafe fn at(self, i: usize, j: usize) -> *mut f32 {
        // SAFETY: the caller keeps (i, j) inside the matrix, so the offset stays in its buffer.
        unsafe { self.ptr.offset(i as isize * self.rs + j as isize * self.cs) }
    }
}

impl MatPtr {
    fn of(a: &ArrayView2<f32>) -> MatPtr {
        MatPtr {
            ptr: a.as_ptr(),
            rs: a.strides()[0],
            cs: a.strides()[1],
        }
    }
}

/// One output tile handed to a micro-kernel, with its epilogue.
pub(crate) struct Tile {
    /// Element (0, 0) of the tile in C.
    c: *mut f32,
    rs: isize,
    cs: isize,
    /// Valid rows (≤ MR) and columns (≤ NR).
    mr: usize,
    nr: usize,
    alpha: f32,
    /// Factor of the old C value; 0 means C is not read.
    cscale: f32,
    /// The bias of the tile's first column, or null.
    bias: *const f32,
    relu: bool,
}

/// A register-blocked micro-kernel and its blocking parameters.
pub(crate) trait Micro {
    /// Rows of the micro-tile (A micro-panel height).
    const MR: usize;
    /// Columns of the micro-tile (B micro-panel width).
    const NR: usize;
    /// Depth block.
    const KC: usize;
    /// Column block (a multiple of `NR`) where the host's caches cannot be read.
    const NC: usize;
    /// Index of this kernel's host blocking in the per-process table of [`blocking_of`].
    const SLOT: usize;
    /// Computes one tile over a packed depth block `kc` and stores it with its epilogue.
    ///
    /// # Safety
    /// The kernel's CPU features must be available; `a` holds `MR·kc` packed floats, `b`
    /// `NR·kc`; `t` describes a writable `mr × nr` block of C (and `nr` bias floats if set).
    unsafe fn run(kc: usize, a: *const f32, b: *const f32, t: &Tile);
}

/// Scalar store of a register tile `buf` (row stride `ld`) with the epilogue of `t`; the same
/// operations and rounding as the kernels' vector stores (`α·acc`, then one FMA with the old C).
///
/// # Safety
/// `t` describes a writable `mr × nr` block of C (and `nr` bias floats if set); `buf` holds at
/// least `mr` rows of `ld ≥ nr` floats.
pub(crate) unsafe fn store_tile_scalar(buf: &[f32], ld: usize, t: &Tile) {
    for i in 0..t.mr {
        for j in 0..t.nr {
            // SAFETY: (i, j) is inside the tile by the loop bounds and the contract.
            unsafe {
                let cp = t.c.offset(i as isize * t.rs + j as isize * t.cs);
                let mut v = t.alpha * buf[i * ld + j];
                if t.cscale != 0.0 {
                    v = t.cscale.mul_add(*cp, v);
                }
                if !t.bias.is_null() {
                    v += *t.bias.add(j);
                }
                if t.relu {
                    v = v.max(0.0);
                }
                *cp = v;
            }
        }
    }
}

/// `C ← act(β·C + bias)` (the K = 0 product), never reading C when β = 0.
///
/// # Safety
/// `c` addresses a writable `m × n` matrix.
unsafe fn scale_only_raw(beta: f32, c: MatMut, m: usize, n: usize, epi: Epilogue<'_>) {
    for i in 0..m {
        for j in 0..n {
            // SAFETY: (i, j) inside the m × n matrix.
            unsafe {
                let cp = c.at(i, j);
                let mut v = if beta == 0.0 { 0.0 } else { beta * *cp };
                if let Some(bias) = epi.bias {
                    v += bias[j];
                }
                if epi.relu {
                    v = v.max(0.0);
                }
                *cp = v;
            }
        }
    }
}

/// Safe wrapper of [`scale_only_raw`] for the fallback path.
fn scale_only(beta: f32, mut c: ArrayViewMut2<f32>, epi: Epilogue<'_>) {
    let (m, n) = c.dim();
    let cm = MatMut::of(&mut c);
    // SAFETY: `cm` addresses the live, uniquely borrowed (m, n) view `c`.
    unsafe { scale_only_raw(beta, cm, m, n, epi) }
}

/// Dispatches the packed path to the kernel's monomorphised driver.
///
/// # Safety
/// `a`, `b`, `c` address live `m × k`, `k × n`, `m × n` matrices, C writable and not overlapping
/// A or B; `kern` is available on this CPU and not [`Kernel::Fallback`].
#[allow(clippy::too_many_arguments)]
unsafe fn packed(
    kern: Kernel,
    m: usize,
    n: usize,
    k: usize,
    alpha: f32,
    a: MatPtr,
    b: MatPtr,
    beta: f32,
    c: MatMut,
    epi: Epilogue<'_>,
    threads: usize,
) {
    // SAFETY (all arms): forwarded contract; the kernel was clamped to an available one.
    unsafe {
        match kern {
            #[cfg(target_arch = "x86_64")]
            Kernel::Avx512 => {
                drive::<kernel_avx512::Avx512>(m, n, k, alpha, a, b, beta, c, epi, threads)
            }
            #[cfg(target_arch = "x86_64")]
            Kernel::Avx2 => drive::<kernel_avx2::Avx2>(m, n, k, alpha, a, b, beta, c, epi, threads),
            _ => unreachable!("gemm: packed path without a SIMD kernel"),
        }
    }
}

/// `[start, end)` of part `w` of `total` items split into `parts` near-equal contiguous ranges.
fn split(total: usize, parts: usize, w: usize) -> (usize, usize) {
    (total * w / parts, total * (w + 1) / parts)
}

/// Runs `f(w)` for `w in 0..workers`, on the rayon pool when `workers > 1`.
fn for_workers(workers: usize, f: impl Fn(usize) + Sync + Send) {
    if workers > 1 {
        (0..workers).into_par_iter().for_each(f);
    } else {
        f(0);
    }
}

/// The parallel product as `threads` independent serial products: C is cut into `threads`
/// contiguous blocks of whole row panels (or, for short outputs, of whole column panels), and
/// each worker runs the complete serial loop nest on its block, packing its own B (or A) panels.
/// There is one fork and one join per product, instead of two per (column block, depth block)
/// with a shared packed B; the cost is that each worker packs the B panels (row split) or the A
/// panels (column split) it needs itself. Every element is still one kernel call per depth
/// block with the same blocking, so the result is bit-identical to the serial product.
///
/// # Safety
/// As [`drive`].
#[allow(clippy::too_many_arguments)]
unsafe fn drive_split<K: Micro>(
    m: usize,
    n: usize,
    k: usize,
    alpha: f32,
    a: MatPtr,
    b: MatPtr,
    beta: f32,
    c: MatMut,
    epi: Epilogue<'_>,
    threads: usize,
) {
    let (mp, np) = (m.div_ceil(K::MR), n.div_ceil(K::NR));
    let by_rows = mp.div_ceil(threads) * np <= np.div_ceil(threads) * mp;
    let workers = threads.min(if by_rows { mp } else { np });
    for_workers(workers, |w| {
        // SAFETY (both arms): the block C[i0..i1, ..] (or C[.., j0..j1]) lies inside C and is
        // this worker's alone (the panel ranges of `split` are disjoint); the sub-views of A, B
        // and the bias start at an element inside them and keep their strides; the serial call
        // forwards the contract for that block.
        unsafe {
            if by_rows {
                let (p0, p1) = split(mp, workers, w);
                let (i0, i1) = (p0 * K::MR, (p1 * K::MR).min(m));
                if i0 < i1 {
                    let ab = MatPtr {
                        ptr: a.at(i0, 0),
                        ..a
                    };
                    let cb = MatMut {
                        ptr: c.at(i0, 0),
                        ..c
                    };
                    drive::<K>(i1 - i0, n, k, alpha, ab, b, beta, cb, epi, 1);
                }
            } else {
                let (p0, p1) = split(np, workers, w);
                let (j0, j1) = (p0 * K::NR, (p1 * K::NR).min(n));
                if j0 < j1 {
                    let bb = MatPtr {
                        ptr: b.at(0, j0),
                        ..b
                    };
                    let cb = MatMut {
                        ptr: c.at(0, j0),
                        ..c
                    };
                    let epi_w = Epilogue {
                        bias: epi.bias.map(|v| &v[j0..j1]),
                        relu: epi.relu,
                    };
                    drive::<K>(m, j1 - j0, k, alpha, a, bb, beta, cb, epi_w, 1);
                }
            }
        }
    });
}

/// Rows of A packed together per depth block where the host's caches cannot be read (the A
/// block: `MC_PANELS_ROWS × KC` floats, 768 rows × 256 = 768 KiB for both kernels; it streams
/// from L2/L3 once per column block).
const MC_PANELS_ROWS: usize = 768;

/// The host's cache sizes, read once.
fn host_caches() -> Option<CacheSizes> {
    static CACHES: OnceLock<Option<CacheSizes>> = OnceLock::new();
    *CACHES.get_or_init(CacheSizes::of_host)
}

/// The block sizes of a micro-kernel on this host ([`Blocking::for_caches`], or
/// `BIPOSE_GEMM_BLOCKING=NC,MC`).
fn blocking_for<K: Micro>() -> Blocking {
    let fixed = Blocking {
        kc: K::KC,
        nc: K::NC,
        mc: MC_PANELS_ROWS,
    };
    let b = Blocking::for_caches(K::MR, K::NR, host_caches().as_ref(), fixed);
    match std::env::var("BIPOSE_GEMM_BLOCKING") {
        Ok(s) => b.with_override(&s, K::MR, K::NR).unwrap_or(b),
        Err(_) => b,
    }
}

/// Column and row block set by [`set_blocking`] (0: none).
static FORCED_NC: AtomicUsize = AtomicUsize::new(0);
static FORCED_MC: AtomicUsize = AtomicUsize::new(0);

/// Sets (`Some((nc, mc))`) or clears (`None`) a process-wide column and row block for the
/// packed driver, rounded to each kernel's panel sizes, in place of the host's
/// ([`blocking`]). For benchmarks that compare blockings in one process: the products stay
/// bit-identical under any blocking (see [`Blocking`]), only their speed changes.
pub fn set_blocking(nc_mc: Option<(usize, usize)>) {
    let (nc, mc) = nc_mc.map_or((0, 0), |(n, m)| (n.max(1), m.max(1)));
    FORCED_NC.store(nc, Ordering::Relaxed);
    FORCED_MC.store(mc, Ordering::Relaxed);
}

/// The block sizes of micro-kernel `K` now: its host blocking (decided once per process by
/// [`blocking_for`]), or that of [`set_blocking`] rounded to `K`'s panels.
fn blocking_of<K: Micro>() -> Blocking {
    static BLOCKS: [OnceLock<Blocking>; 2] = [OnceLock::new(), OnceLock::new()];
    let b = *BLOCKS[K::SLOT].get_or_init(blocking_for::<K>);
    match FORCED_NC.load(Ordering::Relaxed) {
        0 => b,
        nc => b.with_sizes(nc, FORCED_MC.load(Ordering::Relaxed), K::MR, K::NR),
    }
}

/// The block sizes the packed driver uses for `kernel` now: decided once per process from the
/// host's caches ([`Blocking::for_caches`]; `BIPOSE_GEMM_BLOCKING=NC,MC` overrides them), or
/// those of [`set_blocking`]; `None` for the fallback path, which has its own.
pub fn blocking(kernel: Kernel) -> Option<Blocking> {
    match kernel.clamped() {
        #[cfg(target_arch = "x86_64")]
        Kernel::Avx512 => Some(blocking_of::<kernel_avx512::Avx512>()),
        #[cfg(target_arch = "x86_64")]
        Kernel::Avx2 => Some(blocking_of::<kernel_avx2::Avx2>()),
        _ => None,
    }
}

/// The serial packed driver (see the module doc for the loop nest): A is packed once per
/// (row block, depth block) and B once per (row block, depth block, column block).
///
/// # Safety
/// As [`packed`], with `K`'s CPU features available.
#[allow(clippy::too_many_arguments)]
unsafe fn drive<K: Micro>(
    m: usize,
    n: usize,
    k: usize,
    alpha: f32,
    a: MatPtr,
    b: MatPtr,
    beta: f32,
    c: MatMut,
    epi: Epilogue<'_>,
    threads: usize,
) {
    if m == 0 || n == 0 {
        return;
    }
    if k == 0 {
        // SAFETY: forwarded contract.
        unsafe { scale_only_raw(beta, c, m, n, epi) };
        return;
    }
    if threads > 1 {
        // SAFETY: forwarded contract.
        unsafe { drive_split::<K>(m, n, k, alpha, a, b, beta, c, epi, threads) };
        return;
    }
    let bl = blocking_of::<K>();
    debug_assert!(bl.nc.is_multiple_of(K::NR) && bl.mc.is_multiple_of(K::MR));
    let (mr_max, nr_max) = (K::MR, K::NR);
    let nc_max = bl.nc.min(n.div_ceil(nr_max) * nr_max);
    let kc_max = bl.kc.min(k);
    let mc_max = bl.mc.min(m.div_ceil(mr_max) * mr_max);
    // One buffer for the packed B block (kc·nc) and, 64-byte aligned after it, the packed A
    // block (mc·kc); reused across calls on this thread.
    let b_len = (kc_max * nc_max).next_multiple_of(16);
    let need = b_len + mc_max * kc_max + 16;
    let mut buf = PACK_BUF.with(Cell::take);
    if buf.len() < need {
        buf = vec![0.0; need];
    }
    let align = buf.as_ptr().align_offset(64).min(15);
    let bbuf = buf[align..].as_mut_ptr();
    // SAFETY: b_len + mc_max·kc_max ≤ need − 16 ≤ buf.len() − align.
    let abuf = unsafe { bbuf.add(b_len) };
    let bias = epi.bias.map_or(std::ptr::null(), <[f32]>::as_ptr);

    for ic in (0..m).step_by(mc_max) {
        let mc = mc_max.min(m - ic);
        let mp = mc.div_ceil(mr_max);
        for pc in (0..k).step_by(kc_max) {
            let kc = kc_max.min(k - pc);
            let (first, last) = (pc == 0, pc + kc == k);
            for ip in 0..mp {
                let i = ip * mr_max;
                // SAFETY: A[ic + i.., pc..] of mr × kc lies inside A; panel ip of the A block
                // (MR·kc floats at ip·MR·kc) lies inside it (mp·MR·kc ≤ mc_max·kc_max).
                unsafe {
                    let src = MatPtr {
                        ptr: a.at(ic + i, pc),
                        ..a
                    };
                    pack::pack_a(
                        src,
                        mr_max.min(mc - i),
                        kc,
                        mr_max,
                        abuf.add(ip * mr_max * kc),
                    );
                }
            }
            for jc in (0..n).step_by(nc_max) {
                let nc = nc_max.min(n - jc);
                let np = nc.div_ceil(nr_max);
                for jp in 0..np {
                    let j = jp * nr_max;
                    // SAFETY: B[pc.., jc + j..] of kc × nr lies inside B; panel jp of the B
                    // block (kc·NR floats at jp·kc·NR) lies inside it (np·NR·kc ≤ b_len).
                    unsafe {
                        let src = MatPtr {
                            ptr: b.at(pc, jc + j),
                            ..b
                        };
                        pack::pack_b(src, kc, nr_max.min(nc - j), nr_max, bbuf.add(j * kc));
                    }
                }
                for ip in 0..mp {
                    let i = ip * mr_max;
                    let mr = mr_max.min(mc - i);
                    for jp in 0..np {
                        let j = jp * nr_max;
                        let nr = nr_max.min(nc - j);
                        // SAFETY: the tile C[ic+i..+mr, jc+j..+nr] lies inside C; the bias has
                        // n ≥ jc + j + nr floats; both packed panels were written above; K's
                        // features are available (contract).
                        unsafe {
                            let t = Tile {
                                c: c.at(ic + i, jc + j),
                                rs: c.rs,
                                cs: c.cs,
                                mr,
                                nr,
                                alpha,
                                cscale: if first { beta } else { 1.0 },
                                bias: if first && !bias.is_null() {
                                    bias.add(jc + j)
                                } else {
                                    std::ptr::null()
                                },
                                relu: last && epi.relu,
                            };
                            K::run(kc, abuf.add(ip * mr_max * kc), bbuf.add(j * kc), &t);
                        }
                    }
                }
            }
        }
    }
    PACK_BUF.with(|cell| {
        let old = cell.take();
        cell.set(if old.len() > buf.len() { old } else { buf });
    });
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;
    use ndarray::Array2;

    fn naive(a: &ArrayView2<f32>, b: &ArrayView2<f32>) -> Array2<f32> {
        let (m, k) = a.dim();
        let n = b.dim().1;
        Array2::from_shape_fn((m, n), |(i, j)| (0..k).map(|p| a[[i, p]] * b[[p, j]]).sum())
    }

    #[test]
    fn strided_and_parallel_match_naive() {
        let a = Array2::from_shape_fn((300, 70), |(i, j)| ((i * 7 + j * 3) % 11) as f32 - 5.0);
        let b = Array2::from_shape_fn((120, 70), |(i, j)| ((i * 5 + j) % 13) as f32 * 0.1);
        // a · bᵀ with bᵀ as a strided view; big enough to go parallel.
        let mut c = Array2::from_elem((300, 120), 1.0);
        gemm(2.0, a.view(), b.t(), 1.0, c.view_mut());
        let r = naive(&a.view(), &b.t());
        for ((i, j), v) in c.indexed_iter() {
            assert!((v - (2.0 * r[[i, j]] + 1.0)).abs() < 1e-3, "{i} {j}");
        }
        // short wide output goes through the column split
        let a1 = a.slice(ndarray::s![..4, ..]);
        let bb = Array2::from_shape_fn((70, 9000), |(i, j)| ((i + j) % 5) as f32);
        let mut c1 = Array2::zeros((4, 9000));
        gemm(1.0, a1, bb.view(), 0.0, c1.view_mut());
        let r1 = naive(&a1, &bb.view());
        assert!(c1.iter().zip(r1.iter()).all(|(x, y)| (x - y).abs() < 1e-3));
    }

    #[test]
    fn products_are_bit_identical_under_every_blocking() {
        use rand::Rng;
        let mut rng = crate::seeded_rng(7);
        let mut fill = |r: usize, c: usize| {
            Array2::from_shape_simple_fn((r, c), || rng.random_range(-1.0f32..1.0))
        };
        // Deep enough for two depth blocks, wider and taller than the small blocks below.
        let (a, b, bias) = (fill(203, 600), fill(600, 170), fill(1, 170));
        let epi = Epilogue {
            bias: bias.as_slice(),
            relu: true,
        };
        for kern in [Kernel::Avx512, Kernel::Avx2] {
            if !kern.is_available() {
                continue;
            }
            let product = |serial: bool| {
                let mut c = Array2::from_elem((203, 170), 0.5f32);
                run_kernel(
                    kern,
                    1.5,
                    a.view(),
                    b.view(),
                    0.25,
                    c.view_mut(),
                    epi,
                    serial,
                );
                c
            };
            let host = (product(true), product(false));
            for bl in [(1, 1), (32, 12), (64, 96), (4096, 4096)] {
                set_blocking(Some(bl));
                let got = (product(true), product(false));
                set_blocking(None);
                assert!(got.0 == host.0 && got.1 == host.1, "{kern:?} {bl:?}");
            }
            let b0 = blocking(kern).unwrap();
            assert!(
                b0.nc.is_multiple_of(16) && b0.mc > 0 && b0.kc == 256,
                "{b0:?}"
            );
        }
        assert_eq!(blocking(Kernel::Fallback), None);
    }
}
