//! Allocation bounds of the readers on hostile headers (RELIABILITY.md §1).
//!
//! A file that *claims* a huge element count must be rejected from the bytes
//! it actually has: the reader may allocate O(file size), never O(claimed
//! count). This test binary installs a counting global allocator (it wraps
//! the system allocator and records the largest single request and the peak
//! of live bytes), parses small files whose headers claim 10¹² records, and
//! asserts that no request exceeded a small multiple of the input size.
//!
//! The allocator is the only `unsafe` in the tests; it forwards every call to
//! [`std::alloc::System`] unchanged, so the `GlobalAlloc` contract holds
//! exactly as for `System`. It lives in its own test binary so no other test
//! runs under it. Tests run one after another here (a mutex), because the
//! counters are process-wide.
#![allow(unsafe_code)]

use std::alloc::{GlobalAlloc, Layout, System};
use std::path::Path;
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::Mutex;

use bipose_data::mesh::ply::parse_ply;

/// Forwards to `System`, recording the largest request and the live-bytes peak.
struct Counting;

static LARGEST: AtomicUsize = AtomicUsize::new(0);
static LIVE: AtomicUsize = AtomicUsize::new(0);
static PEAK: AtomicUsize = AtomicUsize::new(0);

fn record(size: usize) {
    LARGEST.fetch_max(size, Ordering::Relaxed);
    let live = LIVE.fetch_add(size, Ordering::Relaxed) + size;
    PEAK.fetch_max(live, Ordering::Relaxed);
}

// SAFETY: every method forwards its arguments unchanged to `System`, which
// implements `GlobalAlloc` correctly; the bookkeeping only touches atomics and
// never allocates.
unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        record(layout.size());
        // SAFETY: same contract as the caller's.
        unsafe { System.alloc(layout) }
    }

    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        LIVE.fetch_sub(layout.size(), Ordering::Relaxed);
        // SAFETY: `ptr` was returned by `System` for this layout.
        unsafe { System.dealloc(ptr, layout) }
    }

    unsafe fn alloc_zeroed(&self, layout: Layout) -> *mut u8 {
        record(layout.size());
        // SAFETY: same contract as the caller's.
        unsafe { System.alloc_zeroed(layout) }
    }

    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        LIVE.fetch_sub(layout.size(), Ordering::Relaxed);
        record(new_size);
        // SAFETY: `ptr` was returned by `System` for `layout`; same contract as the caller's.
        unsafe { System.realloc(ptr, layout, new_size) }
    }
}

#[global_allocator]
static GLOBAL: Counting = Counting;

static SERIAL: Mutex<()> = Mutex::new(());

/// Runs `f` and returns (largest single request, peak live bytes above the start).
fn measure<T>(f: impl FnOnce() -> T) -> (T, usize, usize) {
    LARGEST.store(0, Ordering::SeqCst);
    let base = LIVE.load(Ordering::SeqCst);
    PEAK.store(base, Ordering::SeqCst);
    let out = f();
    let largest = LARGEST.load(Ordering::SeqCst);
    let peak = PEAK.load(Ordering::SeqCst).saturating_sub(base);
    (out, largest, peak)
}

fn huge_header(format: &str, elements: &str, body: &[u8]) -> Vec<u8> {
    let mut f = format!("ply\nformat {format} 1.0\n{elements}end_header\n").into_bytes();
    f.extend_from_slice(body);
    f
}

#[test]
fn ply_claiming_1e12_records_allocates_only_o_file_size() {
    let _g = SERIAL.lock().unwrap_or_else(|e| e.into_inner());
    let xyz = "property float x\nproperty float y\nproperty float z\n";
    let cases: Vec<(&str, Vec<u8>)> = vec![
        ("vertex, binary", huge_header("binary_little_endian", &format!("element vertex 1000000000000\n{xyz}"), &[0u8; 36])),
        ("vertex, ascii", huge_header("ascii", &format!("element vertex 1000000000000\n{xyz}"), b"0 0 0\n1 1 1\n")),
        (
            "face after a real vertex list",
            huge_header(
                "binary_little_endian",
                &format!("element vertex 3\n{xyz}element face 1000000000000\nproperty list uchar int vertex_indices\n"),
                &[0u8; 36 + 13],
            ),
        ),
        (
            "unknown element with a list",
            huge_header(
                "ascii",
                &format!("element vertex 1\n{xyz}element junk 1000000000000\nproperty list uint double v\n"),
                b"0 0 0\n3 1 2 3\n",
            ),
        ),
    ];
    for (name, file) in cases {
        let (r, largest, peak) =
            measure(|| parse_ply(&file, Path::new("huge.ply")).map(|p| p.positions.len()));
        assert!(r.is_err(), "{name}: accepted ({r:?})");
        // The error message and the header vectors are tiny; 64 KiB is generous and
        // still 10⁸ times below what the claimed count would need.
        assert!(
            largest < 64 * 1024,
            "{name}: largest single allocation {largest} bytes"
        );
        assert!(
            peak < 256 * 1024,
            "{name}: peak live allocation {peak} bytes"
        );
    }
}

#[test]
fn ply_allocation_scales_with_the_file_not_the_claim() {
    let _g = SERIAL.lock().unwrap_or_else(|e| e.into_inner());
    // A valid 1000-vertex binary file: the reader needs about 1000 × 24 bytes per
    // vertex array; the measurement must see that (so the counter works) but not
    // much more.
    let n = 1000usize;
    let mut body = Vec::new();
    for i in 0..n {
        for c in [i as f32, 0.5, -1.0] {
            body.extend_from_slice(&c.to_le_bytes());
        }
    }
    let file = huge_header(
        "binary_little_endian",
        &format!("element vertex {n}\nproperty float x\nproperty float y\nproperty float z\n"),
        &body,
    );
    let (r, largest, peak) =
        measure(|| parse_ply(&file, Path::new("ok.ply")).map(|p| p.positions.len()));
    assert_eq!(r.ok(), Some(n));
    assert!(
        largest >= n * 24,
        "counter saw only {largest} bytes: not measuring?"
    );
    assert!(
        peak < 4 * n * 24 + 64 * 1024,
        "peak {peak} bytes for {n} vertices"
    );
}
