//! PNG figures drawn pixel by pixel (no plotting crate): accuracy–threshold curves and pose
//! overlays.
//!
//! - **Curves**: for a list of per-instance distances `d_i` (metres; ∞ = no estimate) the
//!   accuracy at threshold `τ` is `A(τ) = |{i : d_i < τ}| / n`, drawn for `τ ∈ [0, max]` (the
//!   YCB-Video AUC is the area under this curve divided by `max`). The canvas has a grid every
//!   `max/10` along x and every 10 % along y; no text is drawn, the legend (label → colour) goes
//!   into the JSON written next to the PNG.
//! - **Overlay**: model points `x` posed by `(R, t)` and projected with the pinhole model
//!   `u = fx·X/Z + cx`, `v = fy·Y/Z + cy`, drawn as 3×3 dots on a copy of the colour image.
//!
//! ```
//! use bipose_model::plot::accuracy_at;
//! assert!((accuracy_at(&[0.01, 0.03, f64::INFINITY], 0.02) - 1.0 / 3.0).abs() < 1e-12);
//! ```

use crate::run_dir::{RunError, RunResult};
use bipose_geom::{CameraIntrinsics, ModelToCamera};
use image::{Rgb, RgbImage};
use nalgebra::Vector3;
use std::path::Path;

/// One curve of an accuracy–threshold plot.
#[derive(Debug, Clone, PartialEq)]
pub struct Curve {
    /// Its name in the legend.
    pub label: String,
    /// Line colour.
    pub color: [u8; 3],
    /// Per-instance distances, metres (∞ for a missing estimate).
    pub distances_m: Vec<f64>,
}

/// A palette of distinguishable colours for curves.
pub const PALETTE: [[u8; 3]; 8] = [
    [214, 39, 40],
    [31, 119, 180],
    [44, 160, 44],
    [255, 127, 14],
    [148, 103, 189],
    [140, 86, 75],
    [227, 119, 194],
    [23, 190, 207],
];

/// `A(τ)`: the share of distances strictly below `tau`.
pub fn accuracy_at(distances_m: &[f64], tau: f64) -> f64 {
    if distances_m.is_empty() {
        return 0.0;
    }
    distances_m.iter().filter(|d| **d < tau).count() as f64 / distances_m.len() as f64
}

fn put(img: &mut RgbImage, x: i64, y: i64, c: [u8; 3]) {
    if x >= 0 && y >= 0 && (x as u32) < img.width() && (y as u32) < img.height() {
        img.put_pixel(x as u32, y as u32, Rgb(c));
    }
}

/// Draws a line of width `w` (Bresenham, square pen).
fn line(img: &mut RgbImage, (x0, y0): (i64, i64), (x1, y1): (i64, i64), w: i64, c: [u8; 3]) {
    let (dx, dy) = ((x1 - x0).abs(), -(y1 - y0).abs());
    let (sx, sy) = (if x0 < x1 { 1 } else { -1 }, if y0 < y1 { 1 } else { -1 });
    let (mut x, mut y, mut err) = (x0, y0, dx + dy);
    let r = w / 2;
    loop {
        for ox in -r..=(w - 1 - r) {
            for oy in -r..=(w - 1 - r) {
                put(img, x + ox, y + oy, c);
            }
        }
        if x == x1 && y == y1 {
            break;
        }
        let e2 = 2 * err;
        if e2 >= dy {
            err += dy;
            x += sx;
        }
        if e2 <= dx {
            err += dx;
            y += sy;
        }
    }
}

/// Renders accuracy–threshold curves for `τ ∈ [0, max_m]` on a `width × height` canvas.
///
/// # Shapes
/// Each curve: `[n_instances]` distances.
pub fn draw_curves(curves: &[Curve], max_m: f64, width: u32, height: u32) -> RgbImage {
    let mut img = RgbImage::from_pixel(width, height, Rgb([255, 255, 255]));
    let (l, r, t, b) = (50i64, width as i64 - 20, 20i64, height as i64 - 40);
    let xs = |f: f64| l + ((r - l) as f64 * f).round() as i64;
    let ys = |f: f64| b - ((b - t) as f64 * f).round() as i64;
    for k in 0..=10 {
        let f = k as f64 / 10.0;
        let c = if k == 0 { [0, 0, 0] } else { [220, 220, 220] };
        line(&mut img, (xs(f), t), (xs(f), b), 1, c);
        line(&mut img, (l, ys(f)), (r, ys(f)), 1, c);
        // Tick marks below the x axis and left of the y axis.
        line(&mut img, (xs(f), b), (xs(f), b + 5), 1, [0, 0, 0]);
        line(&mut img, (l - 5, ys(f)), (l, ys(f)), 1, [0, 0, 0]);
    }
    line(&mut img, (l, b), (r, b), 1, [0, 0, 0]);
    let steps = (r - l).max(1) as usize;
    for c in curves {
        let mut sorted: Vec<f64> = c.distances_m.clone();
        sorted.sort_by(|a, b| a.total_cmp(b));
        let n = sorted.len().max(1) as f64;
        let mut prev: Option<(i64, i64)> = None;
        let mut idx = 0usize;
        for s in 0..=steps {
            let tau = max_m * s as f64 / steps as f64;
            while idx < sorted.len() && sorted[idx] < tau {
                idx += 1;
            }
            let p = (xs(s as f64 / steps as f64), ys(idx as f64 / n));
            if let Some(q) = prev {
                line(&mut img, q, p, 2, c.color);
            }
            prev = Some(p);
        }
    }
    img
}

/// Encodes `img` as PNG and writes it atomically.
pub fn save_png(path: &Path, img: &RgbImage) -> RunResult<()> {
    let mut bytes = Vec::new();
    img.write_to(
        &mut std::io::Cursor::new(&mut bytes),
        image::ImageFormat::Png,
    )
    .map_err(|e| RunError::Image {
        path: path.to_path_buf(),
        detail: e.to_string(),
    })?;
    Ok(crate::atomic::write_atomic(path, &bytes)?)
}

/// Draws `points` (model frame, metres) posed by `pose` onto a copy of `rgb`; returns the image and
/// the number of points that fell inside it.
///
/// # Shapes
/// `points`: `[n]`.
pub fn draw_overlay(
    rgb: &RgbImage,
    camera: &CameraIntrinsics,
    pose: &ModelToCamera,
    points: &[Vector3<f64>],
    color: [u8; 3],
) -> (RgbImage, usize) {
    let mut img = rgb.clone();
    let mut inside = 0;
    for p in points {
        let x = pose.apply(p);
        if x.z <= 1e-6 {
            continue;
        }
        let (u, v) = (
            camera.fx * x.x / x.z + camera.cx,
            camera.fy * x.y / x.z + camera.cy,
        );
        let (ui, vi) = (u.round() as i64, v.round() as i64);
        if ui >= 0 && vi >= 0 && (ui as u32) < img.width() && (vi as u32) < img.height() {
            inside += 1;
        }
        for ox in -1..=1 {
            for oy in -1..=1 {
                put(&mut img, ui + ox, vi + oy, color);
            }
        }
    }
    (img, inside)
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::Matrix3;

    #[test]
    fn curve_reaches_the_top_only_when_every_instance_is_below_max() {
        let all = Curve {
            label: "a".into(),
            color: [255, 0, 0],
            distances_m: vec![0.0, 0.0],
        };
        let img = draw_curves(&[all], 0.1, 200, 150);
        // At τ = max the curve is at 100 %: the pixel at the right end of the top grid line is red.
        let (r, t) = (200 - 20, 20);
        assert_eq!(img.get_pixel(r as u32, t as u32).0, [255, 0, 0]);
        let none = Curve {
            label: "b".into(),
            color: [0, 0, 255],
            distances_m: vec![f64::INFINITY],
        };
        let img = draw_curves(&[none], 0.1, 200, 150);
        assert_ne!(img.get_pixel(r as u32, t as u32).0, [0, 0, 255]);
        assert!((accuracy_at(&[0.05, 0.2], 0.1) - 0.5).abs() < 1e-12);
    }

    #[test]
    fn overlay_projects_the_origin_to_the_principal_point() {
        let rgb = RgbImage::new(64, 48);
        let cam = CameraIntrinsics {
            fx: 50.0,
            fy: 50.0,
            cx: 32.0,
            cy: 24.0,
            width: 64,
            height: 48,
        };
        let pose = ModelToCamera::new(Matrix3::identity(), Vector3::new(0.0, 0.0, 1.0));
        let (img, inside) = draw_overlay(
            &rgb,
            &cam,
            &pose,
            &[Vector3::zeros(), Vector3::new(10.0, 0.0, 0.0)],
            [0, 255, 0],
        );
        assert_eq!(inside, 1);
        assert_eq!(img.get_pixel(32, 24).0, [0, 255, 0]);
        assert_eq!(img.get_pixel(5, 5).0, [0, 0, 0]);
    }
}
