//! Packing of A micro-panels and B micro-panels into the contiguous layouts the micro-kernels
//! read.
//!
//! * A micro-panel (`mr ≤ MR` rows × `kc` columns of A): `dst[p·MR + i] = A[i, p]`, rows
//!   `mr..MR` zero.
//! * B micro-panel (`kc` rows × `nr ≤ NR` columns of B): `dst[p·NR + j] = B[p, j]`, columns
//!   `nr..NR` zero.
//!
//! Sources have arbitrary (possibly negative) element strides; the unit-stride cases that the
//! crate's callers produce (row-major operands and their transposed views) get contiguous inner
//! loops.

/// A read-only strided matrix: element `(i, j)` at `ptr + i·rs + j·cs`.
#[derive(Clone, Copy)]
pub(super) struct MatPtr {
    pub ptr: *const f32,
    pub rs: isize,
    pub cs: isize,
}

// SAFETY: a `MatPtr` is only built from a live `ArrayView2` that outlives the GEMM call and is
// only read through; sharing read-only pointers to `f32` between threads is sound.
unsafe impl Send for MatPtr {}
// SAFETY: as above (read-only access).
unsafe impl Sync for MatPtr {}

impl MatPtr {
    /// The pointer to element `(i, j)`.
    ///
    /// # Safety
    /// `(i, j)` must lie inside the matrix the pointer was built from.
    #[inline(always)]
    pub unsafe fn at(self, i: usize, j: usize) -> *const f32 {
        // SAFETY: the caller keeps (i, j) inside the view, so the offset stays in its allocation.
        unsafe { self.ptr.offset(i as isize * self.rs + j as isize * self.cs) }
    }
}

/// Copies `L` floats from `src` to `dst` with a compile-time length.
///
/// # Safety
/// `src` valid for `L` reads, `dst` for `L` writes, not overlapping.
#[inline(always)]
unsafe fn copy_fixed<const L: usize>(src: *const f32, dst: *mut f32) {
    // SAFETY: forwarded contract.
    unsafe { std::ptr::copy_nonoverlapping(src, dst, L) }
}

/// Packs the A micro-panel at `a` (already offset to its first element) of `mr` rows and `kc`
/// columns into `dst` (`MR·kc` floats).
///
/// # Safety
/// `a` must address an `mr × kc` block of a live matrix; `dst` must be valid for `mr_max · kc`
/// writes; `mr ≤ mr_max`.
pub(super) unsafe fn pack_a(a: MatPtr, mr: usize, kc: usize, mr_max: usize, dst: *mut f32) {
    // SAFETY (whole body): every read is A[i, p] with i < mr, p < kc, inside the block by the
    // contract; every write is dst[p·mr_max + i] with i < mr_max, p < kc, inside dst.
    unsafe {
        if a.rs == 1 && mr == mr_max && (mr_max == 6 || mr_max == 12) {
            // Full column-major panel: a fixed-length copy per column, which compiles to a few
            // vector moves instead of a `memcpy` call for 24 or 48 bytes.
            for p in 0..kc {
                let (src, d) = (a.at(0, p), dst.add(p * mr_max));
                if mr_max == 6 {
                    copy_fixed::<6>(src, d);
                } else {
                    copy_fixed::<12>(src, d);
                }
            }
        } else if a.rs == 1 {
            // Column-major block (e.g. a transposed row-major operand): each column contiguous.
            for p in 0..kc {
                let src = a.at(0, p);
                let d = dst.add(p * mr_max);
                std::ptr::copy_nonoverlapping(src, d, mr);
                for i in mr..mr_max {
                    *d.add(i) = 0.0;
                }
            }
        } else {
            if mr < mr_max {
                for p in 0..kc {
                    for i in mr..mr_max {
                        *dst.add(p * mr_max + i) = 0.0;
                    }
                }
            }
            #[cfg(target_arch = "x86_64")]
            let done = if a.cs == 1 && mr == 12 && mr_max == 12 && avx512() {
                // Row-major A (a point-by-channel activation): 16 × 12 register transposes.
                let p16 = kc - kc % 16;
                let rows: [*const f32; 12] = std::array::from_fn(|i| a.at(i, 0));
                let mut p0 = 0;
                while p0 < p16 {
                    transpose16::<12>(&rows, p0, dst.add(p0 * 12), 12);
                    p0 += 16;
                }
                p16
            } else {
                0
            };
            #[cfg(not(target_arch = "x86_64"))]
            let done = 0;
            for i in 0..mr {
                let row = a.at(i, 0);
                if a.cs == 1 && done > 0 {
                    for p in done..kc {
                        *dst.add(p * mr_max + i) = *row.add(p);
                    }
                } else if a.cs == 1 {
                    for p in 0..kc {
                        *dst.add(p * mr_max + i) = *row.add(p);
                    }
                } else {
                    for p in 0..kc {
                        *dst.add(p * mr_max + i) = *row.offset(p as isize * a.cs);
                    }
                }
            }
        }
    }
}

/// Packs the B micro-panel at `b` (already offset) of `kc` rows and `nr` columns into `dst`
/// (`NR·kc` floats).
///
/// # Safety
/// `b` must address a `kc × nr` block of a live matrix; `dst` must be valid for `nr_max · kc`
/// writes; `nr ≤ nr_max`.
pub(super) unsafe fn pack_b(b: MatPtr, kc: usize, nr: usize, nr_max: usize, dst: *mut f32) {
    // SAFETY (whole body): reads B[p, j] with p < kc, j < nr (inside the block); writes
    // dst[p·nr_max + j] with j < nr_max, p < kc (inside dst).
    unsafe {
        if b.cs == 1 && nr == nr_max && (nr_max == 16 || nr_max == 32) {
            // Full row-major panel: a fixed-length copy per row (see `pack_a`).
            for p in 0..kc {
                let (src, d) = (b.at(p, 0), dst.add(p * nr_max));
                if nr_max == 16 {
                    copy_fixed::<16>(src, d);
                } else {
                    copy_fixed::<32>(src, d);
                }
            }
        } else if b.cs == 1 {
            // Row-major block: each row's nr values contiguous.
            for p in 0..kc {
                let d = dst.add(p * nr_max);
                std::ptr::copy_nonoverlapping(b.at(p, 0), d, nr);
                for j in nr..nr_max {
                    *d.add(j) = 0.0;
                }
            }
        } else {
            if nr < nr_max {
                for p in 0..kc {
                    for j in nr..nr_max {
                        *dst.add(p * nr_max + j) = 0.0;
                    }
                }
            }
            if b.rs == 1 {
                // Column-major block (B = Wᵀ of a row-major weight): transpose in strips of 8
                // columns so each source column is read contiguously and the writes of one
                // p hit one cache line.
                let mut j0 = 0;
                #[cfg(target_arch = "x86_64")]
                if nr_max == 32 && avx512() && kc >= 16 {
                    // 16 × 16 register transposes of 16 columns at a time, the rest of each
                    // column below.
                    let p16 = kc - kc % 16;
                    while j0 + 16 <= nr {
                        let cols: [*const f32; 16] = std::array::from_fn(|t| b.at(0, j0 + t));
                        let mut p0 = 0;
                        while p0 < p16 {
                            transpose16::<16>(&cols, p0, dst.add(p0 * nr_max + j0), nr_max);
                            p0 += 16;
                        }
                        for p in p16..kc {
                            let d = dst.add(p * nr_max + j0);
                            for (t, col) in cols.iter().enumerate() {
                                *d.add(t) = *col.add(p);
                            }
                        }
                        j0 += 16;
                    }
                }
                while j0 + 8 <= nr {
                    let cols: [*const f32; 8] = std::array::from_fn(|t| b.at(0, j0 + t));
                    for p in 0..kc {
                        let d = dst.add(p * nr_max + j0);
                        for (t, col) in cols.iter().enumerate() {
                            *d.add(t) = *col.add(p);
                        }
                    }
                    j0 += 8;
                }
                for j in j0..nr {
                    let col = b.at(0, j);
                    for p in 0..kc {
                        *dst.add(p * nr_max + j) = *col.add(p);
                    }
                }
            } else {
                for p in 0..kc {
                    for j in 0..nr {
                        *dst.add(p * nr_max + j) = *b.at(p, j);
                    }
                }
            }
        }
    }
}

/// Whether this CPU has AVX-512F (detected once; the macro caches it).
#[cfg(target_arch = "x86_64")]
#[inline(always)]
fn avx512() -> bool {
    std::arch::is_x86_feature_detected!("avx512f")
}

/// Transposes `R ≤ 16` source rows of 16 floats each, `rows[r][p0 .. p0 + 16]`, into 16
/// destination rows of `R` floats: `dst[q·ld + r] = rows[r][p0 + q]` for `q < 16`, `r < R`.
/// Rows `R..16` of the register block are zero and not stored.
///
/// # Safety
/// AVX-512F must be available; each `rows[r]` valid for reads of `p0 + 16` floats; `dst` valid
/// for writes of `15·ld + R` floats.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx512f")]
pub(super) unsafe fn transpose16<const R: usize>(
    rows: &[*const f32; R],
    p0: usize,
    dst: *mut f32,
    ld: usize,
) {
    use std::arch::x86_64::*;
    // SAFETY (whole body): loads read rows[r][p0..p0 + 16] (contract); stores write
    // dst[q·ld .. q·ld + R] under the mask of the first R lanes (contract).
    unsafe {
        let mut r = [_mm512_setzero_ps(); 16];
        for (k, row) in rows.iter().enumerate() {
            r[k] = _mm512_loadu_ps(row.add(p0));
        }
        // Pairs of rows interleaved by 32 bits, then by 64 bits: within each 128-bit lane, four
        // consecutive rows of one column.
        let mut t = [_mm512_setzero_ps(); 16];
        for k in 0..8 {
            t[2 * k] = _mm512_unpacklo_ps(r[2 * k], r[2 * k + 1]);
            t[2 * k + 1] = _mm512_unpackhi_ps(r[2 * k], r[2 * k + 1]);
        }
        let lo = |a: __m512, b: __m512| {
            _mm512_castpd_ps(_mm512_unpacklo_pd(_mm512_castps_pd(a), _mm512_castps_pd(b)))
        };
        let hi = |a: __m512, b: __m512| {
            _mm512_castpd_ps(_mm512_unpackhi_pd(_mm512_castps_pd(a), _mm512_castps_pd(b)))
        };
        // u[4g + c]: rows 4g..4g+4; lanes hold columns c, c + 4, c + 8, c + 12.
        let mut u = [_mm512_setzero_ps(); 16];
        for g in 0..4 {
            let (a0, a1, b0, b1) = (t[4 * g], t[4 * g + 1], t[4 * g + 2], t[4 * g + 3]);
            u[4 * g] = lo(a0, b0);
            u[4 * g + 1] = hi(a0, b0);
            u[4 * g + 2] = lo(a1, b1);
            u[4 * g + 3] = hi(a1, b1);
        }
        let mask: __mmask16 = if R >= 16 {
            0xffff
        } else {
            ((1u32 << R) - 1) as u16
        };
        for c in 0..4 {
            let v0 = _mm512_shuffle_f32x4::<0x88>(u[c], u[4 + c]);
            let v1 = _mm512_shuffle_f32x4::<0xdd>(u[c], u[4 + c]);
            let v2 = _mm512_shuffle_f32x4::<0x88>(u[8 + c], u[12 + c]);
            let v3 = _mm512_shuffle_f32x4::<0xdd>(u[8 + c], u[12 + c]);
            let out = [
                (c, _mm512_shuffle_f32x4::<0x88>(v0, v2)),
                (c + 8, _mm512_shuffle_f32x4::<0xdd>(v0, v2)),
                (c + 4, _mm512_shuffle_f32x4::<0x88>(v1, v3)),
                (c + 12, _mm512_shuffle_f32x4::<0xdd>(v1, v3)),
            ];
            for (q, v) in out {
                _mm512_mask_storeu_ps(dst.add(q * ld), mask, v);
            }
        }
    }
}

#[cfg(all(test, target_arch = "x86_64"))]
mod tests {
    #[test]
    fn register_transpose_matches_the_definition() {
        if !super::avx512() {
            return;
        }
        let src: Vec<f32> = (0..16 * 40).map(|k| k as f32 * 0.5 - 7.0).collect();
        let rows: [*const f32; 16] = std::array::from_fn(|r| src[r * 40..].as_ptr());
        let rows12: [*const f32; 12] = std::array::from_fn(|r| src[r * 40..].as_ptr());
        for p0 in [0usize, 3, 24] {
            let mut d = vec![-1.0f32; 16 * 20];
            // SAFETY: AVX-512F checked; rows hold ≥ p0 + 16 floats; d holds 15·20 + 16.
            unsafe { super::transpose16::<16>(&rows, p0, d.as_mut_ptr(), 20) };
            let mut d12 = vec![-1.0f32; 16 * 13];
            // SAFETY: as above with 12 rows and ld 13.
            unsafe { super::transpose16::<12>(&rows12, p0, d12.as_mut_ptr(), 13) };
            for q in 0..16 {
                for r in 0..16 {
                    assert_eq!(d[q * 20 + r], src[r * 40 + p0 + q], "p0 {p0} q {q} r {r}");
                    if r < 12 {
                        assert_eq!(d12[q * 13 + r], src[r * 40 + p0 + q]);
                    } else if r == 12 {
                        // The masked store leaves the 13th slot of each row alone.
                        assert_eq!(d12[q * 13 + r], -1.0);
                    }
                }
            }
        }
    }
}
