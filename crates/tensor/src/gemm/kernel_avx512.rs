//! AVX-512F micro-kernel: a 12 × 32 tile of C held in 24 `zmm` accumulators.
//!
//! Per step `p` of the packed depth it loads one row of the B micro-panel (32 floats, two
//! vectors), broadcasts the 12 values of the A micro-panel's column and issues 24 FMAs: 14 loads
//! for 24 FMAs, so the two FMA ports (not the load ports) are the limit. Edge tiles (fewer than
//! 32 columns) use masked loads and stores; rows beyond `mr` are computed on the zero padding of
//! the packed A and never stored. Output with a non-unit column stride goes through the scalar
//! tile store.

use std::arch::x86_64::*;

use super::{store_tile_scalar, Micro, Tile};

/// Rows of the micro-tile.
pub(super) const MR: usize = 12;
/// Columns of the micro-tile (two `zmm` vectors).
pub(super) const NR: usize = 32;

/// How many depth steps ahead the kernel prefetches the packed B rows into L1.
const B_AHEAD: usize = 8;

/// The AVX-512 kernel's type for the generic driver.
pub(super) struct Avx512;

impl Micro for Avx512 {
    const MR: usize = MR;
    const NR: usize = NR;
    const KC: usize = 256;
    const SLOT: usize = 0;
    const NC: usize = 512;

    #[inline(always)]
    unsafe fn run(kc: usize, a: *const f32, b: *const f32, t: &Tile) {
        // SAFETY: the driver only selects this kernel after `is_x86_feature_detected!("avx512f")`
        // returned true; the pointer contract is forwarded unchanged.
        unsafe { kernel(kc, a, b, t) }
    }
}

/// `t ← epilogue(Σ_p a[p·12 + i] · b[p·32 + j])` for the `t.mr × t.nr` tile.
///
/// # Safety
/// AVX-512F must be available; `a` must hold `12·kc` floats, `b` `32·kc` floats; `t` must
/// describe a writable `mr × nr` block of C (and `t.bias`, when not null, `nr` readable floats).
#[target_feature(enable = "avx512f")]
unsafe fn kernel(kc: usize, a: *const f32, b: *const f32, t: &Tile) {
    let mut acc = [[_mm512_setzero_ps(); 2]; MR];
    // Prefetch the C tile (read by the epilogue, written by the store) while the depth loop runs.
    if t.cs == 1 {
        for i in 0..t.mr {
            // SAFETY: prefetches never fault; the addresses are rows of the tile.
            unsafe {
                let cp = t.c.offset(i as isize * t.rs).cast::<i8>();
                _mm_prefetch::<_MM_HINT_T0>(cp);
                _mm_prefetch::<_MM_HINT_T0>(cp.add(64));
            }
        }
    }
    // SAFETY: reads stay inside the packed panels (p < kc), per the contract; prefetches beyond
    // the panel's end never fault.
    unsafe {
        for p in 0..kc {
            let bp = b.add(p * NR);
            _mm_prefetch::<_MM_HINT_T0>(bp.add(B_AHEAD * NR).cast::<i8>());
            _mm_prefetch::<_MM_HINT_T0>(bp.add(B_AHEAD * NR + 16).cast::<i8>());
            let b0 = _mm512_loadu_ps(bp);
            let b1 = _mm512_loadu_ps(bp.add(16));
            let ap = a.add(p * MR);
            for (i, row) in acc.iter_mut().enumerate() {
                let ai = _mm512_set1_ps(*ap.add(i));
                row[0] = _mm512_fmadd_ps(ai, b0, row[0]);
                row[1] = _mm512_fmadd_ps(ai, b1, row[1]);
            }
        }
    }
    if t.cs != 1 {
        let mut buf = [0f32; MR * NR];
        for (i, row) in acc.iter().enumerate() {
            // SAFETY: buf has MR·NR floats; row i covers buf[i·NR .. i·NR + 32].
            unsafe {
                _mm512_storeu_ps(buf.as_mut_ptr().add(i * NR), row[0]);
                _mm512_storeu_ps(buf.as_mut_ptr().add(i * NR + 16), row[1]);
            }
        }
        // SAFETY: forwarded tile contract.
        unsafe { store_tile_scalar(&buf, NR, t) };
        return;
    }
    let m0: __mmask16 = if t.nr >= 16 {
        0xffff
    } else {
        ((1u32 << t.nr) - 1) as u16
    };
    let m1: __mmask16 = if t.nr >= 32 {
        0xffff
    } else if t.nr > 16 {
        ((1u32 << (t.nr - 16)) - 1) as u16
    } else {
        0
    };
    let alpha = _mm512_set1_ps(t.alpha);
    let cscale = _mm512_set1_ps(t.cscale);
    let zero = _mm512_setzero_ps();
    let has_bias = !t.bias.is_null();
    // SAFETY: masked loads of the bias read only its first nr floats (masked-off lanes do not
    // fault); the bias pointer is non-null here and valid for nr reads by the contract.
    let (bias0, bias1) = unsafe {
        if has_bias {
            (
                _mm512_maskz_loadu_ps(m0, t.bias),
                _mm512_maskz_loadu_ps(m1, t.bias.add(16)),
            )
        } else {
            (zero, zero)
        }
    };
    // A constant-trip loop with an early exit (not `take(mr)`), so that it is unrolled and the
    // accumulators are stored straight from their registers.
    for (i, row) in acc.iter().enumerate() {
        if i >= t.mr {
            break;
        }
        // SAFETY: row i < mr of the tile; with cs = 1 its nr elements are contiguous from
        // c + i·rs, and the masks cover exactly the first nr of the 32 lanes.
        unsafe {
            let cp = t.c.offset(i as isize * t.rs);
            let mut v0 = _mm512_mul_ps(alpha, row[0]);
            let mut v1 = _mm512_mul_ps(alpha, row[1]);
            if t.cscale != 0.0 {
                v0 = _mm512_fmadd_ps(cscale, _mm512_maskz_loadu_ps(m0, cp), v0);
                v1 = _mm512_fmadd_ps(cscale, _mm512_maskz_loadu_ps(m1, cp.add(16)), v1);
            }
            if has_bias {
                v0 = _mm512_add_ps(v0, bias0);
                v1 = _mm512_add_ps(v1, bias1);
            }
            if t.relu {
                v0 = _mm512_max_ps(v0, zero);
                v1 = _mm512_max_ps(v1, zero);
            }
            _mm512_mask_storeu_ps(cp, m0, v0);
            _mm512_mask_storeu_ps(cp.add(16), m1, v1);
        }
    }
}

/// The machine's AVX-512 FMA throughput probe: 24 independent `zmm` FMA chains (as many
/// accumulators as the micro-kernel keeps) run `iters` times with no memory traffic, written in
/// assembly so the compiler can neither fold nor reorder it. Returns the number of floating-point
/// operations done (2 per lane per FMA).
///
/// # Safety
/// AVX-512F must be available.
#[target_feature(enable = "avx512f")]
pub(super) unsafe fn fma_chains(iters: usize) -> f64 {
    if iters == 0 {
        return 0.0;
    }
    // SAFETY: register-only AVX-512F instructions (checked by the caller); every register it
    // writes is declared as clobbered; no memory is touched.
    unsafe {
        std::arch::asm!(
            "vxorps zmm30, zmm30, zmm30",
            "vxorps zmm31, zmm31, zmm31",
            "2:",
            "vfmadd231ps zmm0, zmm30, zmm31",
            "vfmadd231ps zmm1, zmm30, zmm31",
            "vfmadd231ps zmm2, zmm30, zmm31",
            "vfmadd231ps zmm3, zmm30, zmm31",
            "vfmadd231ps zmm4, zmm30, zmm31",
            "vfmadd231ps zmm5, zmm30, zmm31",
            "vfmadd231ps zmm6, zmm30, zmm31",
            "vfmadd231ps zmm7, zmm30, zmm31",
            "vfmadd231ps zmm8, zmm30, zmm31",
            "vfmadd231ps zmm9, zmm30, zmm31",
            "vfmadd231ps zmm10, zmm30, zmm31",
            "vfmadd231ps zmm11, zmm30, zmm31",
            "vfmadd231ps zmm12, zmm30, zmm31",
            "vfmadd231ps zmm13, zmm30, zmm31",
            "vfmadd231ps zmm14, zmm30, zmm31",
            "vfmadd231ps zmm15, zmm30, zmm31",
            "vfmadd231ps zmm16, zmm30, zmm31",
            "vfmadd231ps zmm17, zmm30, zmm31",
            "vfmadd231ps zmm18, zmm30, zmm31",
            "vfmadd231ps zmm19, zmm30, zmm31",
            "vfmadd231ps zmm20, zmm30, zmm31",
            "vfmadd231ps zmm21, zmm30, zmm31",
            "vfmadd231ps zmm22, zmm30, zmm31",
            "vfmadd231ps zmm23, zmm30, zmm31",
            "dec {n}",
            "jnz 2b",
            n = inout(reg) iters => _,
            out("zmm0") _,
            out("zmm1") _,
            out("zmm2") _,
            out("zmm3") _,
            out("zmm4") _,
            out("zmm5") _,
            out("zmm6") _,
            out("zmm7") _,
            out("zmm8") _,
            out("zmm9") _,
            out("zmm10") _,
            out("zmm11") _,
            out("zmm12") _,
            out("zmm13") _,
            out("zmm14") _,
            out("zmm15") _,
            out("zmm16") _,
            out("zmm17") _,
            out("zmm18") _,
            out("zmm19") _,
            out("zmm20") _,
            out("zmm21") _,
            out("zmm22") _,
            out("zmm23") _,
            out("zmm30") _,
            out("zmm31") _,
            options(nomem, nostack),
        );
    }
    iters as f64 * 24.0 * 16.0 * 2.0
}
