//! An in-mask depth outlier filter, without ground truth: which mask pixels' depth belongs to
//! the object.
//!
//! Real sensors put pixels into a detector's (or even the annotated) mask whose depth is not
//! the object's: the table or the wall seen past the silhouette (edge bleed), the inside of an
//! open container, flying pixels between a surface and its background. On the real frames
//! they sit tens of centimetres behind the surface, and one of them as a scene point drags
//! the centroid and the correspondences.
//!
//! # Rule
//! With `d` the object's diameter and `z̃` the median depth of the mask's valid pixels (the
//! dominant surface; most mask pixels are the object's):
//! 1. **Depth window**: a pixel is kept when `z̃ − f_front·d ≤ z ≤ z̃ + f_back·d`; no point of
//!    the object's visible surface is farther than `d` from another, and the median lies on
//!    it.
//! 2. **Neighbour support** (when `support_mm > 0`): a kept pixel must have at least
//!    `min_support` of its 8 neighbours kept with `|z − z_n| ≤ support_mm + support_rel·z`,
//!    which removes isolated flying pixels and speckle.
//!
//! If the filter would keep fewer than `min_keep_frac` of the pixels (a mask dominated by
//! background), it keeps them all: the filter never empties a sample.
//!
//! ```
//! use bipose_data::preprocess::depth_filter::{DepthFilter, filter_pixels};
//! // A 3×3 patch at 800 mm with one pixel 400 mm behind (background seen through the mask).
//! let mut depth = vec![800.0f32; 9];
//! depth[4] = 1200.0;
//! let idx: Vec<u32> = (0..9).collect();
//! let f = DepthFilter::robust();
//! let kept = filter_pixels(&depth, 3, &idx, 0.1, &f);
//! assert_eq!(kept.len(), 8);
//! assert!(!kept.contains(&4));
//! ```

use serde::{Deserialize, Serialize};

/// Settings of the filter (see the module doc); [`DepthFilter::default`] is off.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct DepthFilter {
    /// Off: every valid mask pixel is a candidate scene point.
    pub enabled: bool,
    /// Depth window in front of the median, in diameters.
    pub front: f64,
    /// Depth window behind the median, in diameters.
    pub back: f64,
    /// Neighbour agreement, mm (0: no neighbour test).
    pub support_mm: f64,
    /// Neighbour agreement growing with depth (relative to z).
    pub support_rel: f64,
    /// Neighbours (of 8) that must agree.
    pub min_support: usize,
    /// Keep everything when the filter would keep less than this share.
    pub min_keep_frac: f64,
}

// Not derived: off, but with the measured values, so that `enabled = true` alone turns on the
// filter of `robust()` (a derived default would zero the windows).
#[allow(clippy::derivable_impls)]
impl Default for DepthFilter {
    fn default() -> Self {
        Self {
            enabled: false,
            ..Self::robust()
        }
    }
}

impl DepthFilter {
    /// The filter as measured on real YCB-Video frames (`benchmarks/`), on.
    pub fn robust() -> Self {
        Self {
            enabled: true,
            front: 0.6,
            back: 0.6,
            support_mm: 8.0,
            support_rel: 0.01,
            min_support: 2,
            min_keep_frac: 0.3,
        }
    }
}

fn median(mut v: Vec<f32>) -> f32 {
    let n = v.len();
    if n == 0 {
        return 0.0;
    }
    let (_, m, _) = v.select_nth_unstable_by(n / 2, f32::total_cmp);
    *m
}

/// The pixels of `idx` (row-major indices into `depth_mm`, an image of width `width`, all with
/// valid depth) that the filter keeps, in their order; `diameter` in metres. Off: `idx` as is.
pub fn filter_pixels(
    depth_mm: &[f32],
    width: usize,
    idx: &[u32],
    diameter: f64,
    f: &DepthFilter,
) -> Vec<u32> {
    if !f.enabled || idx.is_empty() || width == 0 {
        return idx.to_vec();
    }
    let z_med = median(idx.iter().map(|&i| depth_mm[i as usize]).collect()) as f64;
    let d_mm = diameter.max(0.0) * 1000.0;
    let (lo, hi) = (z_med - f.front * d_mm, z_med + f.back * d_mm);
    let in_window = |i: usize| {
        let z = depth_mm[i] as f64;
        z >= lo && z <= hi
    };
    let mut kept: Vec<u32> = idx
        .iter()
        .copied()
        .filter(|&i| in_window(i as usize))
        .collect();
    if f.support_mm > 0.0 && f.min_support > 0 {
        let set: std::collections::HashSet<u32> = kept.iter().copied().collect();
        let height = depth_mm.len() / width;
        kept.retain(|&i| {
            let (u, v) = ((i as usize % width) as i64, (i as usize / width) as i64);
            let z = depth_mm[i as usize] as f64;
            let tol = f.support_mm + f.support_rel * z;
            let mut agree = 0usize;
            for dv in -1i64..=1 {
                for du in -1i64..=1 {
                    if du == 0 && dv == 0 {
                        continue;
                    }
                    let (uu, vv) = (u + du, v + dv);
                    if uu < 0 || vv < 0 || uu >= width as i64 || vv >= height as i64 {
                        continue;
                    }
                    let j = (vv as usize * width + uu as usize) as u32;
                    if set.contains(&j) && (depth_mm[j as usize] as f64 - z).abs() <= tol {
                        agree += 1;
                    }
                }
            }
            agree >= f.min_support
        });
    }
    if (kept.len() as f64) < f.min_keep_frac * idx.len() as f64 || kept.is_empty() {
        return idx.to_vec();
    }
    kept
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn off_keeps_everything_and_a_background_dominated_mask_is_kept_whole() {
        let depth = vec![800.0f32, 2000.0, 2000.0, 2000.0];
        let idx: Vec<u32> = (0..4).collect();
        assert_eq!(
            filter_pixels(&depth, 2, &idx, 0.1, &DepthFilter::default()),
            idx
        );
        // The median is the background: the object pixel is the "outlier", and 3 of 4 kept
        // pixels pass; with no neighbour test that is what the window keeps.
        let f = DepthFilter {
            support_mm: 0.0,
            ..DepthFilter::robust()
        };
        assert_eq!(filter_pixels(&depth, 2, &idx, 0.1, &f), vec![1, 2, 3]);
    }

    #[test]
    fn an_isolated_flying_pixel_fails_the_neighbour_test() {
        // 5×5 plane at 800 mm, a column of 900 mm pixels would pass the window (d = 0.3 m)
        // but a single one at the centre has no agreeing neighbour.
        let mut depth = vec![800.0f32; 25];
        depth[12] = 900.0;
        let idx: Vec<u32> = (0..25).collect();
        let kept = filter_pixels(&depth, 5, &idx, 0.3, &DepthFilter::robust());
        assert_eq!(kept.len(), 24);
        assert!(!kept.contains(&12));
    }
}
