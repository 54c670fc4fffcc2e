//! Block sizes of the packed driver, sized from the host's caches read at run time.
//!
//! The driver (module doc of [`super`]) keeps one A micro-panel (`MR × KC` floats) in L1 while
//! the packed B block (`KC × NC`) streams from L2, and packs `MC` rows of A per depth block. The
//! hosts this runs on differ: L2 per core is 512 KiB on a Zen 3, 1 MiB on a Zen 5 and 1–2 MiB on
//! the Xeons seen, so a fixed `NC` either overflows the smaller L2 or leaves half of the larger
//! one unused. [`Blocking::for_caches`] therefore derives the block sizes from [`CacheSizes`]:
//!
//! - `NC`: the B block fills half of L2 (`KC·NC·4 ≤ L2/2`), a multiple of `NR`, 4–128 panels;
//! - `MC`: the A block fills at most half of this core's share of L3 (`MC·KC·4 ≤
//!   L3/(2·sharing)`), a multiple of `MR`, 96–768 rows (1536 rows measured no faster on the
//!   Zen 5: `gemm --blockings`, benchmarks/speed.md);
//! - `KC` stays at the kernel's own value (256 for both kernels: a 12 KiB AVX-512 or 6 KiB AVX2
//!   A micro-panel, at most a third of every L1 seen, 32–48 KiB).
//!
//! `KC` is kept fixed on purpose: it decides where each element's sum is cut into depth blocks,
//! and so its rounding. `NC` and `MC` only decide which tiles are computed when, never the order
//! of any sum, so **a product is bit-identical under every blocking this module returns**, and
//! results do not depend on the host's caches (only on the kernel, as before).
//!
//! `BIPOSE_GEMM_BLOCKING=NC,MC` overrides the two sizes for the process (rounded to the
//! kernel's panel sizes; for measurements); without readable cache sizes (non-Linux hosts) the
//! kernel's built-in sizes are used.

use std::path::Path;

/// Data / unified cache sizes of one core, in bytes.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct CacheSizes {
    /// Level-1 data cache.
    pub l1d: usize,
    /// Level-2 cache.
    pub l2: usize,
    /// This core's share of the level-3 cache (its size over the CPUs sharing it); 0 when the
    /// host reports none.
    pub l3_share: usize,
}

impl CacheSizes {
    /// The caches of CPU 0 from `/sys/devices/system/cpu/cpu0/cache`; `None` when they cannot
    /// be read (not Linux, no sysfs) or L1d / L2 are missing.
    pub fn of_host() -> Option<Self> {
        Self::from_sysfs(Path::new("/sys/devices/system/cpu/cpu0/cache"))
    }

    /// The caches described by a sysfs `cache` folder (`index*/{level,type,size,
    /// shared_cpu_list}`); `None` when L1d or L2 is missing or unreadable.
    pub fn from_sysfs(dir: &Path) -> Option<Self> {
        let (mut l1d, mut l2, mut l3_share) = (None, None, 0);
        for entry in std::fs::read_dir(dir).ok()?.flatten() {
            let p = entry.path();
            if !entry.file_name().to_string_lossy().starts_with("index") {
                continue;
            }
            let read = |f: &str| std::fs::read_to_string(p.join(f)).ok();
            let (Some(level), Some(kind), Some(size)) = (read("level"), read("type"), read("size"))
            else {
                continue;
            };
            let Some(bytes) = parse_size(&size) else {
                continue;
            };
            match (level.trim(), kind.trim()) {
                ("1", "Data") | ("1", "Unified") => l1d = Some(bytes),
                ("2", "Unified") | ("2", "Data") => l2 = Some(bytes),
                ("3", "Unified") => {
                    let sharing = read("shared_cpu_list")
                        .and_then(|s| count_cpus(&s))
                        .unwrap_or(1);
                    l3_share = bytes / sharing.max(1);
                }
                _ => {}
            }
        }
        Some(Self {
            l1d: l1d?,
            l2: l2?,
            l3_share,
        })
    }
}

/// A sysfs cache size (`48K`, `1024K`, `32M`, or bytes) in bytes.
pub fn parse_size(s: &str) -> Option<usize> {
    let s = s.trim();
    let (num, mult) = match s.chars().last()? {
        'K' | 'k' => (&s[..s.len() - 1], 1 << 10),
        'M' | 'm' => (&s[..s.len() - 1], 1 << 20),
        'G' | 'g' => (&s[..s.len() - 1], 1 << 30),
        _ => (s, 1),
    };
    num.trim()
        .parse::<usize>()
        .ok()
        .and_then(|v| v.checked_mul(mult))
        .filter(|&v| v > 0)
}

/// The number of CPUs in a sysfs CPU list (`0-1`, `0,2,4-7`).
pub fn count_cpus(list: &str) -> Option<usize> {
    let mut n = 0;
    for part in list.trim().split(',').filter(|p| !p.is_empty()) {
        n += match part.split_once('-') {
            Some((a, b)) => {
                let (a, b) = (
                    a.trim().parse::<usize>().ok()?,
                    b.trim().parse::<usize>().ok()?,
                );
                b.checked_sub(a)? + 1
            }
            None => {
                part.trim().parse::<usize>().ok()?;
                1
            }
        };
    }
    (n > 0).then_some(n)
}

/// Block sizes of the packed driver for one micro-kernel.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Blocking {
    /// Depth block (the kernel's own).
    pub kc: usize,
    /// Column block, a multiple of the kernel's `NR`.
    pub nc: usize,
    /// Row block, a multiple of the kernel's `MR`.
    pub mc: usize,
}

/// Fewest and most B micro-panels in a column block.
const NC_PANELS: (usize, usize) = (4, 128);
/// Fewest and most rows in a row block (rounded to `MR`).
const MC_ROWS: (usize, usize) = (96, 768);

impl Blocking {
    /// The block sizes for a kernel with micro-tile `mr × nr` on a host with `caches` (module
    /// doc), keeping `fixed.kc`; `fixed` when `caches` is `None`.
    pub fn for_caches(mr: usize, nr: usize, caches: Option<&CacheSizes>, fixed: Self) -> Self {
        let Some(c) = caches else {
            return fixed;
        };
        let floats = |bytes: usize| bytes / std::mem::size_of::<f32>();
        let nc_panels = (floats(c.l2 / 2) / fixed.kc / nr).clamp(NC_PANELS.0, NC_PANELS.1);
        let mc = if c.l3_share == 0 {
            fixed.mc
        } else {
            (floats(c.l3_share / 2) / fixed.kc).clamp(MC_ROWS.0, MC_ROWS.1)
        };
        fixed.with_sizes(nc_panels * nr, mc, mr, nr)
    }

    /// `self` with column block `nc` and row block `mc` rounded down to whole `nr`-wide and
    /// `mr`-high panels (at least one each).
    pub fn with_sizes(self, nc: usize, mc: usize, mr: usize, nr: usize) -> Self {
        Self {
            kc: self.kc,
            nc: (nc / nr).max(1) * nr,
            mc: (mc / mr).max(1) * mr,
        }
    }

    /// `self` with `NC,MC` from an override string (`"512,768"`), rounded as
    /// [`Blocking::with_sizes`] rounds; `None` when it does not parse.
    pub fn with_override(self, s: &str, mr: usize, nr: usize) -> Option<Self> {
        let (nc, mc) = s.split_once(',')?;
        let (nc, mc) = (
            nc.trim().parse::<usize>().ok()?,
            mc.trim().parse::<usize>().ok()?,
        );
        Some(self.with_sizes(nc, mc, mr, nr))
    }
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;

    fn write_cache(dir: &Path, index: usize, level: &str, kind: &str, size: &str, shared: &str) {
        let d = dir.join(format!("index{index}"));
        std::fs::create_dir_all(&d).unwrap();
        for (f, v) in [
            ("level", level),
            ("type", kind),
            ("size", size),
            ("shared_cpu_list", shared),
        ] {
            std::fs::write(d.join(f), format!("{v}\n")).unwrap();
        }
    }

    #[test]
    fn sysfs_cache_sizes_are_read() {
        let dir = std::env::temp_dir().join(format!("bipose-cache-{}", std::process::id()));
        write_cache(&dir, 0, "1", "Data", "48K", "0");
        write_cache(&dir, 1, "1", "Instruction", "32K", "0");
        write_cache(&dir, 2, "2", "Unified", "1024K", "0");
        write_cache(&dir, 3, "3", "Unified", "32768K", "0-1");
        let c = CacheSizes::from_sysfs(&dir);
        std::fs::remove_dir_all(&dir).unwrap();
        assert_eq!(
            c,
            Some(CacheSizes {
                l1d: 48 << 10,
                l2: 1 << 20,
                l3_share: 16 << 20
            })
        );
        assert_eq!(
            CacheSizes::from_sysfs(Path::new("/nonexistent/cache")),
            None
        );
    }

    #[test]
    fn sizes_and_cpu_lists_parse() {
        assert_eq!(parse_size("48K\n"), Some(49_152));
        assert_eq!(parse_size("32M"), Some(32 << 20));
        assert_eq!(parse_size("512"), Some(512));
        assert_eq!(parse_size("K"), None);
        assert_eq!(parse_size("0K"), None);
        assert_eq!(count_cpus("0-1\n"), Some(2));
        assert_eq!(count_cpus("0,2,4-7"), Some(6));
        assert_eq!(count_cpus("3-1"), None);
        assert_eq!(count_cpus(""), None);
    }

    #[test]
    fn blocks_follow_the_caches() {
        let fixed = Blocking {
            kc: 256,
            nc: 512,
            mc: 768,
        };
        let at = |l2: usize, l3_share: usize| {
            let c = CacheSizes {
                l1d: 48 << 10,
                l2,
                l3_share,
            };
            Blocking::for_caches(12, 32, Some(&c), fixed)
        };
        // Zen 5 (1 MiB L2, 16 MiB L3 share): a 512 KiB B block, the largest A block.
        assert_eq!(
            at(1 << 20, 16 << 20),
            Blocking {
                kc: 256,
                nc: 512,
                mc: 768
            }
        );
        // Zen 3 (512 KiB L2, 16 MiB L3 share): NC halves.
        assert_eq!(at(512 << 10, 16 << 20).nc, 256);
        // 2 MiB L2: NC doubles; a small L3 share bounds MC (1 MiB / 2 / 1 KiB = 512 rows).
        assert_eq!(
            at(2 << 20, 1 << 20),
            Blocking {
                kc: 256,
                nc: 1024,
                mc: 504
            }
        );
        // Tiny caches stay within the panel bounds; no L3 keeps the fixed MC.
        assert_eq!(
            at(16 << 10, 0),
            Blocking {
                kc: 256,
                nc: 128,
                mc: 768
            }
        );
        assert_eq!(Blocking::for_caches(12, 32, None, fixed), fixed);
        // Overrides round to whole panels.
        assert_eq!(
            fixed.with_override("100,50", 12, 32),
            Some(Blocking {
                kc: 256,
                nc: 96,
                mc: 48
            })
        );
        assert_eq!(fixed.with_override("x", 12, 32), None);
    }
}
