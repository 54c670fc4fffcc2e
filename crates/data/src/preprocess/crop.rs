//! The crop of one instance: the BiCo-Net / DenseFusion box rule
//! (`get_bbox`, the same rule in every BiCo-Net loader), bilinear resizing to S×S and
//! per-channel ImageNet normalisation.
//!
//! Box rule, for a box `[x, y, w, h]` in a W×H image:
//! 1. rows `[y, y+h]`, columns `[x, x+w]`, clamped to `[0, H−1]` and `[0, W−1]`;
//! 2. the height `rmax − rmin` and width are rounded **up** to the next multiple
//!    of 40 (an exact multiple is kept);
//! 3. the box is centred at the integer midpoint `⌊(rmin+rmax)/2⌋ ± ⌊size/2⌋`;
//! 4. it is shifted (not shrunk) to lie inside the image; a size larger than
//!    the image is cut to the image.
//!
//! Resizing uses the half-pixel convention (`align_corners = false`): output
//! pixel `i` samples the source at `(i + 0.5)·(src/S) − 0.5`, clamped to the
//! border. Normalisation: `(v/255 − mean_c)/std_c`, mean (0.485, 0.456, 0.406),
//! std (0.229, 0.224, 0.225).
//!
//! ```
//! use bipose_data::preprocess::crop::CropBox;
//! // A 30×50 box at (100, 200) becomes 40 rows × 80 columns centred on it.
//! let b = CropBox::from_bbox([100, 200, 50, 30], 640, 480);
//! assert_eq!((b.rmin, b.rmax, b.cmin, b.cmax), (195, 235, 85, 165));
//! ```

use image::RgbImage;
use ndarray::Array3;

/// ImageNet per-channel mean on the 0..1 scale.
pub const IMAGENET_MEAN: [f32; 3] = [0.485, 0.456, 0.406];
/// ImageNet per-channel standard deviation on the 0..1 scale.
pub const IMAGENET_STD: [f32; 3] = [0.229, 0.224, 0.225];

/// A crop window: rows `rmin..rmax`, columns `cmin..cmax` (exclusive ends).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct CropBox {
    /// First row.
    pub rmin: i64,
    /// One past the last row.
    pub rmax: i64,
    /// First column.
    pub cmin: i64,
    /// One past the last column.
    pub cmax: i64,
}

fn round_up_40(size: i64) -> i64 {
    if size <= 0 {
        40
    } else {
        (size + 39) / 40 * 40
    }
}

impl CropBox {
    /// Applies the box rule to `[x, y, w, h]` in a `width`×`height` image.
    ///
    /// Any `i64` box is accepted: `x + w` and `y + h` saturate instead of
    /// overflowing. A zero-sized image gives the empty box `0..0 × 0..0`.
    pub fn from_bbox(bbox: [i64; 4], width: u32, height: u32) -> Self {
        let (w_img, h_img) = (width as i64, height as i64);
        if w_img == 0 || h_img == 0 {
            return Self {
                rmin: 0,
                rmax: 0,
                cmin: 0,
                cmax: 0,
            };
        }
        let [x, y, w, h] = bbox;
        let rmin = y.clamp(0, h_img - 1);
        let rmax = y.saturating_add(h).clamp(0, h_img - 1);
        let cmin = x.clamp(0, w_img - 1);
        let cmax = x.saturating_add(w).clamp(0, w_img - 1);
        let r_b = round_up_40(rmax - rmin).min(h_img);
        let c_b = round_up_40(cmax - cmin).min(w_img);
        let (rc, cc) = ((rmin + rmax) / 2, (cmin + cmax) / 2);
        let place = |centre: i64, size: i64, limit: i64| {
            let mut lo = centre - size / 2;
            let mut hi = lo + size;
            if lo < 0 {
                hi -= lo;
                lo = 0;
            }
            if hi > limit {
                lo -= hi - limit;
                hi = limit;
            }
            (lo.max(0), hi)
        };
        let (rmin, rmax) = place(rc, r_b, h_img);
        let (cmin, cmax) = place(cc, c_b, w_img);
        Self {
            rmin,
            rmax,
            cmin,
            cmax,
        }
    }

    /// Rows.
    pub fn height(&self) -> i64 {
        self.rmax - self.rmin
    }

    /// Columns.
    pub fn width(&self) -> i64 {
        self.cmax - self.cmin
    }

    /// Whether pixel (u, v) = (column, row) lies inside.
    pub fn contains(&self, u: i64, v: i64) -> bool {
        u >= self.cmin && u < self.cmax && v >= self.rmin && v < self.rmax
    }

    /// Index of full-image pixel (u, v) in the `s`×`s` resized crop,
    /// `row·s + col` (nearest resized pixel whose footprint covers it).
    pub fn resized_index(&self, u: i64, v: i64, s: usize) -> usize {
        let col = (((u - self.cmin) as f64 + 0.5) * s as f64 / self.width() as f64).floor();
        let row = (((v - self.rmin) as f64 + 0.5) * s as f64 / self.height() as f64).floor();
        let col = (col.max(0.0) as usize).min(s - 1);
        let row = (row.max(0.0) as usize).min(s - 1);
        row * s + col
    }
}

/// Crops `img` to `b`, resizes bilinearly to `s`×`s` and normalises.
///
/// # Shapes
/// Result `[3, s, s]`, channels first.
pub fn crop_resize_normalise(img: &RgbImage, b: &CropBox, s: usize) -> Array3<f32> {
    let (w, h) = (img.width() as i64, img.height() as i64);
    let raw = img.as_raw();
    let px = |u: i64, v: i64, c: usize| -> f32 {
        let u = u.clamp(0, w - 1);
        let v = v.clamp(0, h - 1);
        raw[((v * w + u) * 3) as usize + c] as f32
    };
    let sx = b.width() as f64 / s as f64;
    let sy = b.height() as f64 / s as f64;
    // Precompute the horizontal taps.
    let taps = |i: usize, scale: f64, lo: i64, n: i64| {
        let f = ((i as f64 + 0.5) * scale - 0.5).clamp(0.0, (n - 1) as f64);
        let i0 = f.floor() as i64;
        let i1 = (i0 + 1).min(n - 1);
        (lo + i0, lo + i1, (f - i0 as f64) as f32)
    };
    let xt: Vec<_> = (0..s).map(|i| taps(i, sx, b.cmin, b.width())).collect();
    let mut out = Array3::<f32>::zeros((3, s, s));
    for r in 0..s {
        let (v0, v1, fy) = taps(r, sy, b.rmin, b.height());
        for (cidx, &(u0, u1, fx)) in xt.iter().enumerate() {
            for c in 0..3 {
                let top = px(u0, v0, c) * (1.0 - fx) + px(u1, v0, c) * fx;
                let bot = px(u0, v1, c) * (1.0 - fx) + px(u1, v1, c) * fx;
                let v = (top * (1.0 - fy) + bot * fy) / 255.0;
                out[[c, r, cidx]] = (v - IMAGENET_MEAN[c]) / IMAGENET_STD[c];
            }
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn box_rule_rounds_up_centres_and_shifts_inside() {
        // Exact multiple kept.
        let b = CropBox::from_bbox([100, 100, 80, 40], 640, 480);
        assert_eq!((b.width(), b.height()), (80, 40));
        // 41 → 80.
        let b = CropBox::from_bbox([100, 100, 41, 1], 640, 480);
        assert_eq!((b.width(), b.height()), (80, 40));
        // Near the corner: shifted inside, size kept.
        // cols [−30, 40] → [0, 40] (40 wide), rows [470, 500] → [470, 479] → 40 high, shifted up.
        let b = CropBox::from_bbox([-30, 470, 70, 30], 640, 480);
        assert_eq!((b.cmin, b.cmax, b.rmin, b.rmax), (0, 40, 440, 480));
        for bb in [[600, 0, 100, 500], [0, 0, 640, 480], [639, 479, 5, 5]] {
            let b = CropBox::from_bbox(bb, 640, 480);
            assert!(
                b.rmin >= 0 && b.cmin >= 0 && b.rmax <= 480 && b.cmax <= 640,
                "{bb:?} → {b:?}"
            );
            assert!(b.width() % 40 == 0 && b.height() % 40 == 0 && b.width() > 0);
        }
    }

    #[test]
    fn resize_of_a_ramp_is_linear_and_normalised() {
        // Horizontal ramp 0, 2, 4, ... over 80 columns, resized 80 → 40: averages of pairs.
        let img = RgbImage::from_fn(160, 40, |u, _| image::Rgb([(2 * u.min(127)) as u8, 255, 0]));
        let b = CropBox {
            rmin: 0,
            rmax: 40,
            cmin: 0,
            cmax: 80,
        };
        let out = crop_resize_normalise(&img, &b, 40);
        for i in 0..40 {
            let want = (2.0 * (2.0 * i as f32 + 0.5)) / 255.0;
            let got = out[[0, 7, i]] * IMAGENET_STD[0] + IMAGENET_MEAN[0];
            assert!((got - want).abs() < 1e-5, "col {i}: {got} vs {want}");
        }
        let g = out[[1, 3, 3]] * IMAGENET_STD[1] + IMAGENET_MEAN[1];
        assert!((g - 1.0).abs() < 1e-6);
        assert_eq!(b.resized_index(79, 39, 40), 39 * 40 + 39);
        assert_eq!(b.resized_index(0, 0, 40), 0);
        assert_eq!(b.resized_index(2, 1, 40), 41);
    }
}
