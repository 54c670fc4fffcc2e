//! PNG figures drawn pixel by pixel (no plotting crate): accuracy–threshold curves and pose
//! overlays, labelled with the embedded bitmap font of [`crate::font`].
//!
//! - **Curves**: for a list of per-instance distances `d_i` (metres; ∞ = no estimate) the
//!   accuracy at threshold `τ` is `A(τ) = |{i : d_i < τ}| / n`, drawn for `τ ∈ [0, max]`. The
//!   YCB-Video AUC is the area under this curve divided by `max`, which for the step curve is
//!   exactly `mean_i clamp(1 − d_i/max, 0, 1)` ([`auc`]). The canvas has a title, a grid every
//!   `max/10` along x (tick numbers in mm) and every 10 % along y (0–100), axis labels, and a
//!   legend box with each curve's colour, label and AUC (in %, header "AUC (%), 0-max mm").
//! - **Overlay**: model points `x` posed by `(R, t)` and projected with the pinhole model
//!   `u = fx·X/Z + cx`, `v = fy·Y/Z + cy`, drawn as 3×3 dots on a copy of the colour image;
//!   [`draw_overlay_annotated`] adds the GT pose in a second colour, the model axes
//!   `R·(L e_k) + t` and a caption strip (object id, score, `t` in mm).
//!
//! ```
//! use bipose_model::plot::accuracy_at;
//! assert!((accuracy_at(&[0.01, 0.03, f64::INFINITY], 0.02) - 1.0 / 3.0).abs() < 1e-12);
//! ```

use crate::font;
use crate::error::{AppError, AppResult};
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
pub const PALETTE: [[u8; 3]; 10] = [
    [214, 39, 40],
    [31, 119, 180],
    [44, 160, 44],
    [255, 127, 14],
    [148, 103, 189],
    [140, 86, 75],
    [227, 119, 194],
    [23, 190, 207],
    [188, 189, 34],
    [127, 127, 127],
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

/// `AUC = (1/max)·∫₀^max A(τ) dτ = mean_i clamp(1 − d_i/max, 0, 1)` (exact for the step curve;
/// 0 for an empty list or `max_m ≤ 0`).
pub fn auc(distances_m: &[f64], max_m: f64) -> f64 {
    if distances_m.is_empty() || max_m <= 0.0 || max_m.is_nan() {
        return 0.0;
    }
    distances_m
        .iter()
        .map(|d| {
            if d.is_nan() {
                0.0
            } else {
                (1.0 - d / max_m).clamp(0.0, 1.0)
            }
        })
        .sum::<f64>()
        / distances_m.len() as f64
}

/// Pixel geometry of a curves canvas: plot rectangle `[l, r] × [t, b]`, text scales and the
/// legend box.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CurvesLayout {
    /// Left edge of the plot area (the y axis), pixels.
    pub l: i64,
    /// Right edge of the plot area.
    pub r: i64,
    /// Top edge (100 %).
    pub t: i64,
    /// Bottom edge (0 %, the x axis).
    pub b: i64,
    /// Scale of the title text.
    pub title_scale: u32,
    /// Scale of tick numbers and axis labels.
    pub text_scale: u32,
    /// Scale of the legend text.
    pub legend_scale: u32,
    /// Legend box `(x, y, width, height)`; zero width when there are no curves.
    pub legend: (i64, i64, i64, i64),
}

/// The title drawn above the curves.
pub const CURVES_TITLE: &str = "ADD(-S) accuracy vs threshold";

fn legend_entry(c: &Curve, max_m: f64) -> String {
    format!("{}  {:.1}", c.label, 100.0 * auc(&c.distances_m, max_m))
}

fn legend_header(max_m: f64) -> String {
    format!("AUC (%), 0-{} mm", fmt_mm(max_m * 1e3))
}

fn fmt_mm(v: f64) -> String {
    if (v - v.round()).abs() < 1e-6 {
        format!("{:.0}", v)
    } else if (v * 10.0 - (v * 10.0).round()).abs() < 1e-6 {
        format!("{:.1}", v)
    } else {
        format!("{:.2}", v)
    }
}

/// Computes where everything goes on a `width × height` canvas for `curves` (the legend sits to
/// the right of the plot; its text shrinks to scale 1 when scale 2 would take over 42 % of the
/// width).
pub fn curves_layout(curves: &[Curve], max_m: f64, width: u32, height: u32) -> CurvesLayout {
    let (w, h) = (width as i64, height as i64);
    let big = width >= 480 && height >= 360;
    let title_scale = if big { 2 } else { 1 };
    let text_scale = if big { 2 } else { 1 };
    let ts = text_scale as i64;
    let th = font::text_height(text_scale) as i64;
    let t = 8 + font::text_height(title_scale) as i64 + 10;
    let b = h - (8 + th + 4 + th + 6);
    let l = 6 + th + 6 + font::text_width("100", text_scale) as i64 + 10;
    let mut rows: Vec<String> = curves.iter().map(|c| legend_entry(c, max_m)).collect();
    rows.push(legend_header(max_m));
    let widest = |s: u32| {
        rows.iter()
            .map(|r| font::text_width(r, s))
            .max()
            .unwrap_or(0) as i64
    };
    let legend_scale = if curves.is_empty() || 24 + widest(2) + 16 <= w * 42 / 100 {
        2.min(text_scale)
    } else {
        1
    };
    let (legend, r) = if curves.is_empty() {
        ((w, t, 0, 0), w - 10 - 4 * ts)
    } else {
        let row_h = font::text_height(legend_scale) as i64 + 5;
        let lw = 8 + 20 + 6 + widest(legend_scale) + 8;
        let lh = 6 + row_h * (curves.len() as i64 + 1) + 2;
        let lx = w - 8 - lw;
        ((lx, t, lw, lh.min(b - t)), lx - 12 - 3 * ts)
    };
    CurvesLayout {
        l,
        r: r.max(l + 1),
        t,
        b: b.max(t + 1),
        title_scale,
        text_scale,
        legend_scale,
        legend,
    }
}

fn fill_rect(img: &mut RgbImage, x: i64, y: i64, w: i64, h: i64, c: [u8; 3]) {
    for yy in y..y + h {
        for xx in x..x + w {
            put(img, xx, yy, c);
        }
    }
}

fn rect_outline(img: &mut RgbImage, x: i64, y: i64, w: i64, h: i64, c: [u8; 3]) {
    line(img, (x, y), (x + w - 1, y), 1, c);
    line(img, (x, y + h - 1), (x + w - 1, y + h - 1), 1, c);
    line(img, (x, y), (x, y + h - 1), 1, c);
    line(img, (x + w - 1, y), (x + w - 1, y + h - 1), 1, c);
}

/// Renders accuracy–threshold curves for `τ ∈ [0, max_m]` on a `width × height` canvas: title,
/// x axis "threshold (mm)" with tick numbers every `max/10` (thinned when they would collide),
/// y axis "accuracy (%)" 0–100, grid, and a legend naming each curve with its colour and its AUC
/// over `[0, max_m]` (see [`auc`]). Sizes around 800 × 560 read best; the geometry is
/// [`curves_layout`].
///
/// # Shapes
/// Each curve: `[n_instances]` distances.
pub fn draw_curves(curves: &[Curve], max_m: f64, width: u32, height: u32) -> RgbImage {
    let mut img = RgbImage::from_pixel(width, height, Rgb([255, 255, 255]));
    let lay = curves_layout(curves, max_m, width, height);
    let (l, r, t, b) = (lay.l, lay.r, lay.t, lay.b);
    let ts = lay.text_scale;
    let th = font::text_height(ts) as i64;
    let black = [0, 0, 0];
    let xs = |f: f64| l + ((r - l) as f64 * f).round() as i64;
    let ys = |f: f64| b - ((b - t) as f64 * f).round() as i64;
    // Title, centred over the plot.
    let tw = font::text_width(CURVES_TITLE, lay.title_scale) as i64;
    font::draw_text(
        &mut img,
        ((l + r - tw) / 2).max(2),
        8,
        CURVES_TITLE,
        black,
        lay.title_scale,
    );
    // Grid, ticks and tick numbers.
    let max_mm = max_m * 1e3;
    let x_labels: Vec<String> = (0..=10).map(|k| fmt_mm(max_mm * k as f64 / 10.0)).collect();
    let widest = x_labels
        .iter()
        .map(|s| font::text_width(s, ts))
        .max()
        .unwrap_or(0) as i64;
    let spacing = ((r - l) as f64 / 10.0).max(1.0);
    let x_step = [1usize, 2, 5, 10]
        .into_iter()
        .find(|s| spacing * *s as f64 >= (widest + 8) as f64)
        .unwrap_or(10);
    let y_step = if spacing_y(t, b) >= (th + 4) as f64 {
        1
    } else {
        2
    };
    for (k, label) in x_labels.iter().enumerate() {
        let f = k as f64 / 10.0;
        let c = if k == 0 { black } else { [225, 225, 225] };
        line(&mut img, (xs(f), t), (xs(f), b), 1, c);
        line(&mut img, (l, ys(f)), (r, ys(f)), 1, c);
        line(&mut img, (xs(f), b), (xs(f), b + 5), 1, black);
        line(&mut img, (l - 5, ys(f)), (l, ys(f)), 1, black);
        if k % x_step == 0 {
            let s = label;
            let w = font::text_width(s, ts) as i64;
            font::draw_text(&mut img, xs(f) - w / 2, b + 8, s, black, ts);
        }
        if k % y_step == 0 {
            let s = format!("{}", k * 10);
            let w = font::text_width(&s, ts) as i64;
            font::draw_text(&mut img, l - 8 - w, ys(f) - th * 7 / 18, &s, black, ts);
        }
    }
    line(&mut img, (l, b), (r, b), 1, black);
    // Axis labels.
    let xl = "threshold (mm)";
    let xw = font::text_width(xl, ts) as i64;
    font::draw_text(&mut img, (l + r - xw) / 2, b + 8 + th + 4, xl, black, ts);
    let yl = "accuracy (%)";
    let yw = font::text_width(yl, ts) as i64;
    font::draw_text_up(&mut img, 6, (t + b + yw) / 2, yl, black, ts);
    // Curves.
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
    // Legend.
    if !curves.is_empty() {
        let (lx, ly, lw, lh) = lay.legend;
        fill_rect(&mut img, lx, ly, lw, lh, [255, 255, 255]);
        rect_outline(&mut img, lx, ly, lw, lh, [120, 120, 120]);
        let ls = lay.legend_scale;
        let row_h = font::text_height(ls) as i64 + 5;
        let mut y = ly + 6;
        let header = legend_header(max_m);
        font::draw_text(&mut img, lx + 8, y, &header, [90, 90, 90], ls);
        y += row_h;
        for c in curves {
            if y + row_h > ly + lh {
                break;
            }
            let mid = y + (7 * ls as i64) / 2;
            line(&mut img, (lx + 8, mid), (lx + 27, mid), 3, c.color);
            font::draw_text(&mut img, lx + 34, y, &legend_entry(c, max_m), black, ls);
            y += row_h;
        }
    }
    img
}

fn spacing_y(t: i64, b: i64) -> f64 {
    (b - t) as f64 / 10.0
}

/// Encodes `img` as PNG and writes it atomically.
pub fn save_png(path: &Path, img: &RgbImage) -> AppResult<()> {
    let mut bytes = Vec::new();
    img.write_to(
        &mut std::io::Cursor::new(&mut bytes),
        image::ImageFormat::Png,
    )
    .map_err(|e| AppError::Image {
        path: path.to_path_buf(),
        detail: e.to_string(),
    })?;
    Ok(bipose_model::atomic::write_atomic(path, &bytes)?)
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

/// Colours of the model axes x, y, z in [`draw_overlay_annotated`].
pub const AXIS_COLORS: [[u8; 3]; 3] = [[255, 0, 0], [0, 255, 0], [0, 90, 255]];

/// Options of [`draw_overlay_annotated`]; `Default` draws the estimate in green, no GT, the
/// model axes and a caption with whatever is known.
#[derive(Debug, Clone, PartialEq)]
pub struct OverlayOptions {
    /// Object id shown in the caption.
    pub obj_id: Option<u32>,
    /// Score / confidence of the estimate shown in the caption.
    pub score: Option<f64>,
    /// Ground-truth pose, drawn (under the estimate) in `gt_color` when known.
    pub gt_pose: Option<ModelToCamera>,
    /// Colour of the estimate's points.
    pub color: [u8; 3],
    /// Colour of the ground-truth points.
    pub gt_color: [u8; 3],
    /// Draw the estimate's model axes (x red, y green, z blue) at the model origin.
    pub axes: bool,
    /// Axis length in metres; `None` = half the largest point distance from the origin.
    pub axis_length_m: Option<f64>,
}

impl Default for OverlayOptions {
    fn default() -> Self {
        Self {
            obj_id: None,
            score: None,
            gt_pose: None,
            color: [0, 255, 0],
            gt_color: [255, 0, 255],
            axes: true,
            axis_length_m: None,
        }
    }
}

fn project(
    camera: &CameraIntrinsics,
    pose: &ModelToCamera,
    p: &Vector3<f64>,
) -> Option<(f64, f64)> {
    let x = pose.apply(p);
    if x.z <= 1e-6 || !x.z.is_finite() {
        return None;
    }
    Some((
        camera.fx * x.x / x.z + camera.cx,
        camera.fy * x.y / x.z + camera.cy,
    ))
}

fn clamp_px(v: f64) -> i64 {
    // Far-off projections are clipped anyway; the bound keeps the line loop short.
    v.clamp(-2e4, 2e4).round() as i64
}

/// Like [`draw_overlay`] plus a caption strip below the image (object id, score, `t` in mm, a
/// colour key), optionally the ground-truth pose's points in a second colour (drawn first, so
/// the estimate stays on top) and the estimate's model axes `R·(L e_k) + t` projected from the
/// origin (x red, y green, z blue). The returned image is `rgb`'s width and `rgb`'s height plus
/// the strip; the count is the estimate's points that fell inside the picture.
///
/// # Shapes
/// `points`: `[n]`.
pub fn draw_overlay_annotated(
    rgb: &RgbImage,
    camera: &CameraIntrinsics,
    pose: &ModelToCamera,
    points: &[Vector3<f64>],
    opts: &OverlayOptions,
) -> (RgbImage, usize) {
    let base = match &opts.gt_pose {
        Some(gt) => draw_overlay(rgb, camera, gt, points, opts.gt_color).0,
        None => rgb.clone(),
    };
    let (mut pic, inside) = draw_overlay(&base, camera, pose, points, opts.color);
    if opts.axes {
        let len = opts.axis_length_m.unwrap_or_else(|| {
            0.5 * points
                .iter()
                .map(|p| p.norm())
                .filter(|n| n.is_finite())
                .fold(0.0, f64::max)
        });
        if len > 0.0 {
            if let Some(o) = project(camera, pose, &Vector3::zeros()) {
                let mut segs = Vec::new();
                for (k, c) in AXIS_COLORS.iter().enumerate() {
                    let mut e = Vector3::zeros();
                    e[k] = len;
                    if let Some(q) = project(camera, pose, &e) {
                        let a = (clamp_px(o.0), clamp_px(o.1));
                        segs.push((a, (clamp_px(q.0), clamp_px(q.1)), *c));
                    }
                }
                // Dark outlines first so every axis stays visible over points of its colour.
                for (a, b, _) in &segs {
                    line(&mut pic, *a, *b, 5, [0, 0, 0]);
                }
                for (a, b, c) in &segs {
                    line(&mut pic, *a, *b, 3, *c);
                }
            }
        }
    }
    let (w, h) = (pic.width(), pic.height());
    let s = if w >= 480 { 2 } else { 1 };
    let row = font::text_height(s) + 6;
    let strip = 6 + 2 * row;
    let mut img = RgbImage::from_pixel(w, h + strip, Rgb([20, 20, 20]));
    image::imageops::replace(&mut img, &pic, 0, 0);
    let t = pose.cam_t_model * 1e3;
    let mut caption = Vec::new();
    if let Some(o) = opts.obj_id {
        caption.push(format!("obj {o}"));
    }
    if let Some(sc) = opts.score {
        caption.push(format!("score {sc:.3}"));
    }
    caption.push(format!("t = ({:.1}, {:.1}, {:.1}) mm", t.x, t.y, t.z));
    let white = [255, 255, 255];
    let y0 = h as i64 + 6;
    font::draw_text(&mut img, 8, y0, &caption.join("  "), white, s);
    // Colour key.
    let y1 = y0 + row as i64;
    let sq = 7 * s as i64;
    let mut x = 8i64;
    let key = |img: &mut RgbImage, x: &mut i64, c: [u8; 3], text: &str| {
        fill_rect(img, *x, y1, sq, sq, c);
        *x += sq + 3 * s as i64;
        *x += font::draw_text(img, *x, y1, text, white, s) as i64 + 12;
    };
    key(&mut img, &mut x, opts.color, "estimate");
    if opts.gt_pose.is_some() {
        key(&mut img, &mut x, opts.gt_color, "ground truth");
    }
    if opts.axes {
        x += 8 + font::draw_text(&mut img, x + 8, y1, "axes:", white, s) as i64 + 8;
        for (c, n) in AXIS_COLORS.iter().zip(["x", "y", "z"]) {
            key(&mut img, &mut x, *c, n);
        }
    }
    (img, inside)
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::Matrix3;

    fn dump(name: &str, img: &RgbImage) {
        // Set BIPOSE_PLOT_DUMP=<dir> to look at the test figures.
        if let Ok(d) = std::env::var("BIPOSE_PLOT_DUMP") {
            let _ = save_png(&Path::new(&d).join(name), img);
        }
    }

    #[test]
    fn curve_reaches_the_top_only_when_every_instance_is_below_max() {
        let all = Curve {
            label: "a".into(),
            color: [255, 0, 0],
            distances_m: vec![0.0, 0.0],
        };
        let lay = curves_layout(std::slice::from_ref(&all), 0.1, 300, 220);
        let img = draw_curves(&[all], 0.1, 300, 220);
        // At τ = max the curve is at 100 %: the right end of the top grid line is red.
        assert_eq!(img.get_pixel(lay.r as u32, lay.t as u32).0, [255, 0, 0]);
        let none = Curve {
            label: "b".into(),
            color: [0, 0, 255],
            distances_m: vec![f64::INFINITY],
        };
        let lay = curves_layout(std::slice::from_ref(&none), 0.1, 300, 220);
        let img = draw_curves(&[none], 0.1, 300, 220);
        assert_ne!(img.get_pixel(lay.r as u32, lay.t as u32).0, [0, 0, 255]);
        assert!((accuracy_at(&[0.05, 0.2], 0.1) - 0.5).abs() < 1e-12);
    }

    #[test]
    fn auc_is_the_mean_area_under_the_step_curve() {
        // d = 0.02 of max 0.1 contributes 0.8, d ≥ max and ∞ contribute 0.
        let d = [0.02, 0.1, f64::INFINITY, 0.0];
        assert!((auc(&d, 0.1) - (0.8 + 0.0 + 0.0 + 1.0) / 4.0).abs() < 1e-12);
        // Riemann sum of A(τ) agrees.
        let n = 100_000;
        let num: f64 = (0..n)
            .map(|k| accuracy_at(&d, 0.1 * (k as f64 + 0.5) / n as f64))
            .sum::<f64>()
            / n as f64;
        assert!((num - auc(&d, 0.1)).abs() < 1e-4);
        assert_eq!(auc(&[], 0.1), 0.0);
    }

    fn curves3() -> Vec<Curve> {
        (0..3)
            .map(|k| Curve {
                label: format!("obj {k} ADD(-S)"),
                color: PALETTE[k],
                distances_m: (0..50).map(|i| 0.002 * i as f64 * (k + 1) as f64).collect(),
            })
            .collect()
    }

    #[test]
    fn curves_png_has_title_ticks_and_a_legend_with_each_colour() {
        let curves = curves3();
        let img = draw_curves(&curves, 0.1, 800, 560);
        dump("curves.png", &img);
        assert_eq!(img.dimensions(), (800, 560));
        let lay = curves_layout(&curves, 0.1, 800, 560);
        assert_eq!(lay.text_scale, 2);
        let (lx, ly, lw, lh) = lay.legend;
        assert!(lx > lay.r && lx + lw <= 800 && ly + lh <= 560);
        let white = [255u8, 255, 255];
        let in_box = |x0: i64, y0: i64, x1: i64, y1: i64, want: Option<[u8; 3]>| {
            let mut n = 0;
            for y in y0.max(0)..y1.min(560) {
                for x in x0.max(0)..x1.min(800) {
                    let p = img.get_pixel(x as u32, y as u32).0;
                    if want.map_or(p != white, |w| p == w) {
                        n += 1;
                    }
                }
            }
            n
        };
        // Every curve's colour appears in the legend box (its swatch), text ink too.
        for c in &curves {
            assert!(
                in_box(lx, ly, lx + lw, ly + lh, Some(c.color)) >= 20,
                "{}",
                c.label
            );
        }
        assert!(in_box(lx + 34, ly + 1, lx + lw - 1, ly + lh - 1, Some([0, 0, 0])) > 100);
        // Title above the plot, tick numbers below the x axis and left of the y axis.
        assert!(in_box(0, 0, 800, lay.t - 2, None) > 100);
        assert!(in_box(lay.l, lay.b + 7, lay.r + 1, 560, None) > 100);
        assert!(in_box(0, lay.t, lay.l - 6, lay.b, None) > 100);
        // Nothing but background right of the legend.
        assert_eq!(in_box(lx + lw + 1, 0, 800, 560, None), 0);
        // A small canvas still lays out inside itself.
        let small = curves_layout(&curves, 0.1, 320, 240);
        assert!(small.l < small.r && small.t < small.b && small.legend.0 + small.legend.2 <= 320);
        assert_eq!(small.legend_scale, 1);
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

    #[test]
    fn annotated_overlay_adds_a_caption_gt_colour_and_axes() {
        let rgb = RgbImage::from_pixel(640, 480, Rgb([60, 60, 60]));
        let cam = CameraIntrinsics {
            fx: 500.0,
            fy: 500.0,
            cx: 320.0,
            cy: 240.0,
            width: 640,
            height: 480,
        };
        let pose = ModelToCamera::new(Matrix3::identity(), Vector3::new(0.0, 0.0, 0.5));
        let gt = ModelToCamera::new(Matrix3::identity(), Vector3::new(0.05, 0.0, 0.5));
        let pts: Vec<Vector3<f64>> = (0..200)
            .map(|k| {
                let a = k as f64 * 0.0314;
                Vector3::new(0.04 * a.cos(), 0.04 * a.sin(), 0.0)
            })
            .collect();
        let opts = OverlayOptions {
            obj_id: Some(8),
            score: Some(0.93),
            gt_pose: Some(gt),
            ..Default::default()
        };
        let (img, inside) = draw_overlay_annotated(&rgb, &cam, &pose, &pts, &opts);
        dump("overlay.png", &img);
        assert_eq!(inside, 200);
        assert_eq!(img.width(), 640);
        assert!(img.height() > 480);
        // u = 1000·X + 320 at Z = 0.5: the estimate's point (0.04, 0, 0) → u = 360, the GT's
        // (0.09, 0, 0) → u = 410 (beyond the estimate's circle).
        assert_eq!(img.get_pixel(360, 240).0, opts.color);
        assert_eq!(img.get_pixel(410, 240).0, opts.gt_color);
        // Axes of length 0.02 m (half the largest radius) → 20 px: x (red) towards +u, y (green)
        // towards +v.
        assert_eq!(img.get_pixel(326, 240).0, [255, 0, 0]);
        assert_eq!(img.get_pixel(320, 246).0, [0, 255, 0]);
        // Caption strip: white text ink, and the GT colour swatch in the key.
        let strip: Vec<[u8; 3]> = (480..img.height())
            .flat_map(|y| (0..640).map(move |x| (x, y)))
            .map(|(x, y)| img.get_pixel(x, y).0)
            .collect();
        assert!(strip.iter().filter(|p| **p == [255, 255, 255]).count() > 200);
        assert!(strip.iter().filter(|p| **p == opts.gt_color).count() >= 49);
        // The plain overlay is unchanged: same size as the input.
        let (plain, _) = draw_overlay(&rgb, &cam, &pose, &pts, [0, 255, 0]);
        assert_eq!(plain.dimensions(), (640, 480));
    }

    #[test]
    fn annotated_overlay_on_a_real_lmo_frame() {
        let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../../shared/data/lmo");
        if !root.join("test/000002").is_dir() {
            eprintln!("skipping: {} not found", root.display());
            return;
        }
        let ds = bipose_data::bop::BopDataset::open(&root).expect("open lmo");
        let scene = ds.scene("test", 2).expect("scene 2");
        let im_id = scene.im_ids()[0];
        let rgb = ds.load_rgb("test", 2, im_id).expect("rgb");
        let cam = scene
            .intrinsics(im_id, rgb.width(), rgb.height())
            .expect("intrinsics");
        let gt_idx = 0;
        let gt = scene.pose(im_id, gt_idx).expect("gt pose");
        let obj_id = scene.gt[&im_id][gt_idx].obj_id;
        let model = ds.load_object_model(obj_id, 400, 0).expect("model");
        let pts: Vec<Vector3<f64>> = model
            .points
            .outer_iter()
            .map(|r| Vector3::new(r[0] as f64, r[1] as f64, r[2] as f64))
            .collect();
        // A wrong estimate: 8° about the camera z axis and 15 mm along x.
        let rz = nalgebra::Rotation3::from_euler_angles(0.0, 0.0, 8f64.to_radians());
        let est = ModelToCamera::new(
            rz.matrix() * gt.cam_r_model,
            gt.cam_t_model + Vector3::new(0.015, 0.0, 0.0),
        );
        let opts = OverlayOptions {
            obj_id: Some(obj_id),
            score: Some(0.5),
            gt_pose: Some(gt),
            ..Default::default()
        };
        let (img, inside) = draw_overlay_annotated(&rgb, &cam, &est, &pts, &opts);
        dump("overlay-lmo.png", &img);
        assert_eq!(inside, pts.len());
        let count = |c: [u8; 3]| img.pixels().filter(|p| p.0 == c).count();
        assert!(count(opts.gt_color) > 100 && count(opts.color) > 100);
    }

    #[test]
    fn ten_curves_fit_the_legend_at_800_by_560() {
        let curves: Vec<Curve> = (0..10)
            .map(|k| Curve {
                label: format!("obj {} ADD(-S)", k + 3),
                color: PALETTE[k % PALETTE.len()],
                distances_m: (0..40).map(|i| 0.0006 * (i * (k + 1)) as f64).collect(),
            })
            .collect();
        let lay = curves_layout(&curves, 0.1, 800, 560);
        assert_eq!(lay.legend_scale, 2);
        let (_, ly, _, lh) = lay.legend;
        let row_h = font::text_height(2) as i64 + 5;
        assert!(ly + 6 + 11 * row_h <= ly + lh && ly + lh <= lay.b);
        let img = draw_curves(&curves, 0.1, 800, 560);
        dump("curves-10.png", &img);
        // The last legend row carries the last curve's swatch.
        let y = ly + 6 + 10 * row_h + 7;
        let x = lay.legend.0 + 15;
        assert_eq!(img.get_pixel(x as u32, y as u32).0, curves[9].color);
    }
}
