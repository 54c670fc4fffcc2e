//! Process-wide tuning of glibc's allocator for the network's buffers.
//!
//! A forward pass allocates dozens of short-lived buffers of 1–30 MB (activations `[N, C]`, the
//! `N × N` attention map, im2col matrices). With glibc's defaults each one above the dynamic mmap
//! threshold is a fresh `mmap`, and freed heap tops are trimmed back to the kernel, so every
//! inference page-faults its buffers in again: `perf stat` counted 236 k page faults for 12
//! `paper` inferences, and about 10 % of the time in the kernel's fault handler.
//! [`keep_freed_memory`] raises the mmap threshold to 32 MiB (glibc's maximum on 64-bit) and
//! disables trimming, which brought the count to 58 k and the single-thread inference time down by
//! 14–17 % (benchmarks/model.md). The process keeps its peak heap instead of returning it.
//!
//! This is a process-wide setting, so only binaries call it (the `bipose` CLI, the benchmarks).

/// glibc's upper bound for `M_MMAP_THRESHOLD` on 64-bit targets.
pub const MMAP_THRESHOLD: usize = 32 << 20;

/// Keeps freed memory in the process (see the module doc). Returns whether the allocator
/// accepted both settings; a no-op returning `false` on targets other than Linux/glibc.
pub fn keep_freed_memory() -> bool {
    imp::keep_freed_memory()
}

#[cfg(all(target_os = "linux", target_env = "gnu"))]
mod imp {
    #![allow(unsafe_code)]

    pub fn keep_freed_memory() -> bool {
        // SAFETY: `mallopt` only changes allocator parameters; it is called with valid parameter
        // numbers and values and is documented as thread-safe (it takes the arena locks).
        unsafe {
            libc::mallopt(libc::M_MMAP_THRESHOLD, super::MMAP_THRESHOLD as libc::c_int) == 1
                && libc::mallopt(libc::M_TRIM_THRESHOLD, libc::c_int::MAX) == 1
        }
    }
}

#[cfg(not(all(target_os = "linux", target_env = "gnu")))]
mod imp {
    pub fn keep_freed_memory() -> bool {
        false
    }
}

#[cfg(test)]
mod tests {
    #[test]
    #[cfg(all(target_os = "linux", target_env = "gnu"))]
    fn glibc_accepts_the_settings() {
        assert!(super::keep_freed_memory());
        // Allocations still work afterwards, large and small.
        let v = vec![1.0f32; 8 << 20];
        assert_eq!(v.iter().sum::<f32>(), (8 << 20) as f32);
    }
}
