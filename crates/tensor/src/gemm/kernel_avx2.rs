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
    const NC: usize = 512;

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
