//! AVX2+FMA micro-kernel: a 6 × 16 tile of C held in 12 `ymm` accumulators (two vectors per
//! row), 2 B loads and 6 broadcasts per 12 FMAs. Full tiles with unit column stride are stored
//! with vector loads/stores; edge tiles and strided output go through the scalar tile store.

use std::arch::x86_64::*;

use super::{store_tile_scalar, Micro, Tile};

/// Rows of the micro-tile.
pub(super) const MR: usize = 6;
/// Columns of the micro-tile (two `ymm` vectors).
pub(super) const NR: usize = 16;

/// The AVX2 kernel's type for the generic driver.
pub(super) struct Avx2;

impl Micro for Avx2 {
    const MR: usize = MR;
    const NR: usize = NR;
    const KC: usize = 256;
    const SLOT: usize = 1;
    const NC: usize = 256;

    #[inline(always)]
    unsafe fn run(kc: usize, a: *const f32, b: *const f32, t: &Tile) {
        // SAFETY: the driver only selects this kernel after `is_x86_feature_detected!` reported
        // both "avx2" and "fma"; the pointer contract is forwarded unchanged.
        unsafe { kernel(kc, a, b, t) }
    }
}

/// `t ← epilogue(Σ_p a[p·6 + i] · b[p·16 + j])` for the `t.mr × t.nr` tile.
///
/// # Safety
/// AVX2 and FMA must be available; `a` must hold `6·kc` floats, `b` `16·kc` floats; `t` must
/// describe a writable `mr × nr` block of C (and `t.bias`, when not null, `nr` readable floats).
#[target_feature(enable = "avx2,fma")]
unsafe fn kernel(kc: usize, a: *const f32, b: *const f32, t: &Tile) {
    let mut acc = [[_mm256_setzero_ps(); 2]; MR];
    // SAFETY: reads stay inside the packed panels (p < kc), per the contract.
    unsafe {
        for p in 0..kc {
            let bp = b.add(p * NR);
            let b0 = _mm256_loadu_ps(bp);
            let b1 = _mm256_loadu_ps(bp.add(8));
            let ap = a.add(p * MR);
            for (i, row) in acc.iter_mut().enumerate() {
                let ai = _mm256_broadcast_ss(&*ap.add(i));
                row[0] = _mm256_fmadd_ps(ai, b0, row[0]);
                row[1] = _mm256_fmadd_ps(ai, b1, row[1]);
            }
        }
    }
    if t.cs != 1 || t.mr != MR || t.nr != NR {
        let mut buf = [0f32; MR * NR];
        for (i, row) in acc.iter().enumerate() {
            // SAFETY: buf has MR·NR floats; row i covers buf[i·NR .. i·NR + 16].
            unsafe {
                _mm256_storeu_ps(buf.as_mut_ptr().add(i * NR), row[0]);
                _mm256_storeu_ps(buf.as_mut_ptr().add(i * NR + 8), row[1]);
            }
        }
        // SAFETY: forwarded tile contract.
        unsafe { store_tile_scalar(&buf, NR, t) };
        return;
    }
    let alpha = _mm256_set1_ps(t.alpha);
    let cscale = _mm256_set1_ps(t.cscale);
    let zero = _mm256_setzero_ps();
    let has_bias = !t.bias.is_null();
    // SAFETY: a full tile: the bias (when not null) has NR = 16 readable floats.
    let (bias0, bias1) = unsafe {
        if has_bias {
            (_mm256_loadu_ps(t.bias), _mm256_loadu_ps(t.bias.add(8)))
        } else {
            (zero, zero)
        }
    };
    for (i, row) in acc.iter().enumerate() {
        // SAFETY: a full tile with cs = 1: row i's 16 elements are contiguous from c + i·rs.
        unsafe {
            let cp = t.c.offset(i as isize * t.rs);
            let mut v0 = _mm256_mul_ps(alpha, row[0]);
            let mut v1 = _mm256_mul_ps(alpha, row[1]);
            if t.cscale != 0.0 {
                v0 = _mm256_fmadd_ps(cscale, _mm256_loadu_ps(cp), v0);
                v1 = _mm256_fmadd_ps(cscale, _mm256_loadu_ps(cp.add(8)), v1);
            }
            if has_bias {
                v0 = _mm256_add_ps(v0, bias0);
                v1 = _mm256_add_ps(v1, bias1);
            }
            if t.relu {
                v0 = _mm256_max_ps(v0, zero);
                v1 = _mm256_max_ps(v1, zero);
            }
            _mm256_storeu_ps(cp, v0);
            _mm256_storeu_ps(cp.add(8), v1);
        }
    }
}

/// The machine's AVX2 FMA throughput probe: 12 independent `ymm` FMA chains (as many
/// accumulators as the micro-kernel keeps, enough to cover two FMA pipes of latency 4–5) run
/// `iters` times with no memory traffic, in assembly so the compiler can neither fold nor reorder
/// it. Returns the number of floating-point operations done (2 per lane per FMA).
///
/// # Safety
/// AVX2 and FMA must be available.
#[target_feature(enable = "avx2,fma")]
pub(super) unsafe fn fma_chains(iters: usize) -> f64 {
    if iters == 0 {
        return 0.0;
    }
    // SAFETY: register-only AVX/FMA instructions (checked by the caller); every register it
    // writes is declared as clobbered; no memory is touched.
    unsafe {
        std::arch::asm!(
            "vxorps ymm14, ymm14, ymm14",
            "vxorps ymm15, ymm15, ymm15",
            "2:",
            "vfmadd231ps ymm0, ymm14, ymm15",
            "vfmadd231ps ymm1, ymm14, ymm15",
            "vfmadd231ps ymm2, ymm14, ymm15",
            "vfmadd231ps ymm3, ymm14, ymm15",
            "vfmadd231ps ymm4, ymm14, ymm15",
            "vfmadd231ps ymm5, ymm14, ymm15",
            "vfmadd231ps ymm6, ymm14, ymm15",
            "vfmadd231ps ymm7, ymm14, ymm15",
            "vfmadd231ps ymm8, ymm14, ymm15",
            "vfmadd231ps ymm9, ymm14, ymm15",
            "vfmadd231ps ymm10, ymm14, ymm15",
            "vfmadd231ps ymm11, ymm14, ymm15",
            "dec {n}",
            "jnz 2b",
            n = inout(reg) iters => _,
            out("ymm0") _,
            out("ymm1") _,
            out("ymm2") _,
            out("ymm3") _,
            out("ymm4") _,
            out("ymm5") _,
            out("ymm6") _,
            out("ymm7") _,
            out("ymm8") _,
            out("ymm9") _,
            out("ymm10") _,
            out("ymm11") _,
            out("ymm14") _,
            out("ymm15") _,
            options(nomem, nostack),
        );
    }
    iters as f64 * 12.0 * 8.0 * 2.0
}
