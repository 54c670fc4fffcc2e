//! COCO run-length encoding (RLE) of binary masks, as pycocotools writes it
//! (`maskApi.c`: `rleEncode`, `rleToString`, `rleFrString`).
//!
//! **Runs.** A mask of `h × w` pixels is read in **column-major** order (down the
//! first column, then the second, …: pixel `(u, v)` is number `u·h + v`). The
//! counts are the lengths of the runs of equal values, alternating and starting
//! with background: `counts = [c₀, c₁, c₂, …]` means `c₀` background pixels, then
//! `c₁` object pixels, then `c₂` background pixels, and so on; `c₀` is 0 when the
//! first pixel is set. The counts add up to `h·w`.
//!
//! **Compressed string.** Each count `x` is first replaced by a delta for the
//! 4th count on (0-based index `i ≥ 3`): `x = cᵢ − cᵢ₋₂`, which may be negative
//! (`if (i > 2) x -= cnts[i-2]` in `rleToString`). The (signed) value is then
//! written as 5-bit groups, least significant first, one character per group:
//! `char = 48 + (group | 0x20 if more groups follow)`. The last group's bit 0x10
//! is the sign: a decoder sign-extends the value when it is set. The encoder
//! stops once the rest is 0 (positive) or −1 (negative) and the group's sign
//! bit already says so. Characters are therefore `'0'` (48) to `'o'` (111).
//!
//! ```
//! use bipose_data::predicted::rle::Rle;
//! // A 4 × 3 mask; column-major pixels 0 1 1 0 | 0 0 0 1 | 1 0 0 0:
//! // runs [1, 2, 4, 2, 3]; deltas from the 4th count: 2 − 2 = 0 → '0',
//! // 3 − 4 = −1 → group 0x1f (sign bit set, nothing left) → 48 + 31 = 'O'.
//! let rle = Rle::from_compressed(4, 3, "1240O").unwrap();
//! assert_eq!(rle.counts, vec![1, 2, 4, 2, 3]);
//! assert_eq!(rle.to_compressed(), "1240O");
//! let m = rle.to_mask();
//! assert!(m.get(0, 1) && m.get(0, 2) && m.get(1, 3) && m.get(2, 0));
//! assert_eq!(m.count(), 4);
//! ```

pub use crate::error::RleError;
use crate::frame::Mask;

/// A run-length encoded `height × width` mask (module doc: column-major runs,
/// background first).
///
/// # Shapes
/// `counts`: one entry per run; `Σ counts = height·width`.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Rle {
    /// Rows (COCO `size[0]`).
    pub height: u32,
    /// Columns (COCO `size[1]`).
    pub width: u32,
    /// Run lengths, alternating background / object, background first.
    pub counts: Vec<u32>,
}

/// Checks a COCO `size` (`[h, w]`) against [`crate::limits::MAX_IMAGE_SIDE`].
pub fn check_size(height: u64, width: u64) -> Result<(u32, u32), RleError> {
    let max = crate::limits::MAX_IMAGE_SIDE;
    let ok = |s: u64| (1..=u64::from(max)).contains(&s);
    if !(ok(height) && ok(width)) {
        return Err(RleError::BadSize { height, width, max });
    }
    Ok((height as u32, width as u32))
}

impl Rle {
    /// Runs of a list of counts (COCO's uncompressed form), checked: at most
    /// `h·w + 1` runs, summing to `h·w`.
    pub fn from_counts(height: u32, width: u32, counts: Vec<u32>) -> Result<Self, RleError> {
        check_size(u64::from(height), u64::from(width))?;
        let rle = Self {
            height,
            width,
            counts,
        };
        rle.check()?;
        Ok(rle)
    }

    /// Decodes a compressed counts string (module doc), checked like [`Rle::from_counts`].
    pub fn from_compressed(height: u32, width: u32, s: &str) -> Result<Self, RleError> {
        check_size(u64::from(height), u64::from(width))?;
        let max_runs = u64::from(height) * u64::from(width) + 1;
        let bytes = s.as_bytes();
        let mut counts: Vec<u32> = Vec::new();
        let mut p = 0usize;
        while p < bytes.len() {
            let index = counts.len();
            if index as u64 >= max_runs {
                return Err(RleError::TooManyRuns {
                    runs: index + 1,
                    height,
                    width,
                });
            }
            let mut x: i64 = 0;
            let mut k = 0u32;
            loop {
                let Some(&byte) = bytes.get(p) else {
                    return Err(RleError::BadNumber {
                        index,
                        detail: "the string ends inside a number (continuation bit 0x20 set)",
                    });
                };
                if !(48..=111).contains(&byte) {
                    return Err(RleError::BadChar { pos: p, byte });
                }
                if k >= 13 {
                    // 13 groups are 65 bits: no i64 value needs more.
                    return Err(RleError::BadNumber {
                        index,
                        detail: "more than 13 characters (64 bits) in one number",
                    });
                }
                let c = i64::from(byte - 48);
                x |= (c & 0x1f) << (5 * k);
                p += 1;
                k += 1;
                if c & 0x20 == 0 {
                    if c & 0x10 != 0 && 5 * k < 64 {
                        x |= -1i64 << (5 * k);
                    }
                    break;
                }
            }
            if index > 2 {
                x = x.saturating_add(i64::from(counts[index - 2]));
            }
            let value =
                u32::try_from(x).map_err(|_| RleError::CountOutOfRange { index, value: x })?;
            counts.push(value);
        }
        Self::from_counts(height, width, counts)
    }

    fn check(&self) -> Result<(), RleError> {
        let expected = u64::from(self.height) * u64::from(self.width);
        if self.counts.len() as u64 > expected + 1 {
            return Err(RleError::TooManyRuns {
                runs: self.counts.len(),
                height: self.height,
                width: self.width,
            });
        }
        // At most h·w + 1 ≤ 2³⁰ + 1 counts below 2³², so the sum fits in u64.
        let got: u64 = self.counts.iter().map(|&c| u64::from(c)).sum();
        if got != expected {
            return Err(RleError::RunSum {
                expected,
                got,
                height: self.height,
                width: self.width,
            });
        }
        Ok(())
    }

    /// The compressed counts string (module doc), as pycocotools' `rleToString` writes it.
    pub fn to_compressed(&self) -> String {
        let mut s = String::new();
        for (i, &c) in self.counts.iter().enumerate() {
            let mut x = i64::from(c);
            if i > 2 {
                x -= i64::from(self.counts[i - 2]);
            }
            loop {
                let mut c = (x & 0x1f) as u8;
                x >>= 5;
                let more = if c & 0x10 != 0 { x != -1 } else { x != 0 };
                if more {
                    c |= 0x20;
                }
                s.push(char::from(c + 48));
                if !more {
                    break;
                }
            }
        }
        s
    }

    /// Encodes a mask (pycocotools' `rleEncode`: column-major runs, background first).
    pub fn from_mask(mask: &Mask) -> Self {
        let (w, h) = (mask.width as usize, mask.height as usize);
        let mut counts = Vec::new();
        let mut current = false;
        let mut run = 0u32;
        for u in 0..w {
            for v in 0..h {
                // A `Mask` whose pixel count is off (public fields) reads as background there.
                let p = mask.pixels.get(v * w + u).copied().unwrap_or(false);
                if p != current {
                    counts.push(run);
                    run = 0;
                    current = p;
                }
                run += 1;
            }
        }
        counts.push(run);
        Self {
            height: mask.height,
            width: mask.width,
            counts,
        }
    }

    /// The decoded mask (row-major [`Mask`]).
    pub fn to_mask(&self) -> Mask {
        let (w, h) = (self.width as usize, self.height as usize);
        let mut mask = Mask::empty(self.width, self.height);
        let n = w * h;
        let mut k = 0usize;
        for (i, &c) in self.counts.iter().enumerate() {
            let end = (k + c as usize).min(n);
            if i % 2 == 1 {
                for j in k..end {
                    // column-major j = u·h + v → row-major v·w + u
                    mask.pixels[(j % h) * w + j / h] = true;
                }
            }
            k = end;
        }
        mask
    }

    /// Number of object pixels (the sum of the odd-indexed runs).
    pub fn area(&self) -> u64 {
        self.counts
            .iter()
            .skip(1)
            .step_by(2)
            .map(|&c| u64::from(c))
            .sum()
    }
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;

    #[test]
    fn pycocotools_strings_decode() {
        // Golden strings from pycocotools 2.0.11: `mask.encode(np.asfortranarray(a))` with
        // a = zeros((100, 100), uint8); a[:, 0:40] = 1; a[10:12, 60] = 1
        // → b'0Pm3jn1RSLjm1', i.e. runs [0, 4000, 2010, 2, 3988].
        let r = Rle::from_compressed(100, 100, "0Pm3jn1RSLjm1").unwrap();
        assert_eq!(r.counts, vec![0, 4000, 2010, 2, 3988]);
        assert_eq!(r.to_compressed(), "0Pm3jn1RSLjm1");
        assert_eq!(r.area(), 4002);
        // `mask.frPyObjects({'size': [4, 3], 'counts': [1, 2, 4, 1, 1, 3]}, 4, 3)` → b'124OM2'.
        let r = Rle::from_counts(4, 3, vec![1, 2, 4, 1, 1, 3]).unwrap();
        assert_eq!(r.to_compressed(), "124OM2");
    }

    #[test]
    fn sizes_are_bounded() {
        assert!(matches!(
            Rle::from_counts(0, 3, vec![]),
            Err(RleError::BadSize { .. })
        ));
        assert!(matches!(
            Rle::from_compressed(crate::limits::MAX_IMAGE_SIDE + 1, 1, "0"),
            Err(RleError::BadSize { .. })
        ));
    }
}
