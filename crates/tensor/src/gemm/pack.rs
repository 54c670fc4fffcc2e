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
            for i in 0..mr {
                let row = a.at(i, 0);
                if a.cs == 1 {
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
