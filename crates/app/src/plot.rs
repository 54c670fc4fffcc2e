//! PNG figures, drawn with the `plotters` crate (bitmap backend, the DejaVu Sans font embedded by
//! the `dejavu` crate, so a machine without fonts draws the same picture):
//!
//! - **Curves** ([`draw_curves`]): for per-instance distances `d_i` (metres; ∞ = no estimate) the
//!   accuracy at threshold `τ` is `A(τ) = |{i : d_i < τ}| / n` ([`bipose_metrics::recall()`]),
//!   drawn for `τ ∈ [0, max]`. Each legend entry shows the curve's AUC as the caller computed it
//!   with `bipose_metrics` (the table's own number, printed with the table's two decimals), so
//!   the picture and `table.md` agree to the printed digit.
//! - **Overlay** ([`draw_overlay_annotated`]): model points `x` posed by `(R, t)` and projected
//!   with the pinhole model `u = fx·X/Z + cx`, `v = fy·Y/Z + cy`, drawn as 3×3 dots on a copy of
//!   the colour image, optionally the GT pose in a second colour, the model axes `R·(L e_k) + t`,
//!   and a caption strip (object id, score, `t` in mm, a colour key).
//!
//! ```
//! use bipose_app::plot::{draw_curves, Curve};
//! let c = Curve { label: "ALL ADD-S".into(), color: [214, 39, 40], distances_m: vec![0.01, 0.03], auc_pct: 80.0 };
//! let img = draw_curves(&[c], 0.1, 400, 300).unwrap();
//! assert_eq!(img.dimensions(), (400, 300));
//! ```

use crate::error::{AppError, AppResult};
use bipose_geom::{CameraIntrinsics, ModelToCamera};
use image::RgbImage;
use nalgebra::Vector3;
use plotters::prelude::*;
use plotters::style::{register_font, FontStyle};
use std::path::Path;
use std::sync::OnceLock;

/// The font family every picture uses (DejaVu Sans, embedded).
pub const FONT: &str = "sans-serif";

/// Registers the embedded DejaVu Sans as plotters' [`FONT`] (once per process).
///
/// # Errors
/// [`AppError::Input`] if the embedded font does not load (never expected).
pub fn ensure_font() -> AppResult<()> {
    static DONE: OnceLock<Result<(), String>> = OnceLock::new();
    DONE.get_or_init(|| {
        register_font(FONT, FontStyle::Normal, dejavu::sans::regular())
            .map_err(|_| "the embedded DejaVu Sans font does not load".to_string())
    })
    .clone()
    .map_err(|detail| AppError::Input {
        what: "pictures".into(),
        detail,
    })
}

fn draw_err(what: &str, e: impl std::fmt::Display) -> AppError {
    AppError::Image {
        path: what.into(),
        detail: e.to_string(),
    }
}

fn rgb(c: [u8; 3]) -> RGBColor {
    RGBColor(c[0], c[1], c[2])
}

/// One curve of an accuracy–threshold plot.
#[derive(Debug, Clone, PartialEq)]
pub struct Curve {
    /// Its name in the legend.
    pub label: String,
    /// Line colour.
    pub color: [u8; 3],
    /// Per-instance distances, metres (∞ for a missing estimate).
    pub distances_m: Vec<f64>,
    /// Its AUC in percent, as the table reports it (`bipose_metrics`).
    pub auc_pct: f64,
}

impl Curve {
    /// The legend text: the label and the AUC with the table's two decimals.
    pub fn legend(&self) -> String {
        format!("{}  {:.2}", self.label, self.auc_pct)
    }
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

/// The title drawn above the curves.
pub const CURVES_TITLE: &str = "ADD(-S) accuracy vs threshold";

/// Samples of the threshold axis per curve.
const CURVE_SAMPLES: usize = 400;

/// Draws the accuracy–threshold curves for `τ ∈ [0, max_m]` on a `width × height` canvas: title,
/// grid, axis labels (threshold in mm, accuracy in %), and a legend with each curve's AUC.
///
/// # Errors
/// [`AppError::Image`] when plotters fails (e.g. a canvas too small to lay out).
pub fn draw_curves(curves: &[Curve], max_m: f64, width: u32, height: u32) -> AppResult<RgbImage> {
    ensure_font()?;
    let max_mm = if max_m.is_finite() && max_m > 0.0 {
        max_m * 1e3
    } else {
        100.0
    };
    let mut buf = vec![255u8; width as usize * height as usize * 3];
    {
        let root = BitMapBackend::with_buffer(&mut buf, (width, height)).into_drawing_area();
        root.fill(&WHITE).map_err(|e| draw_err("curves", e))?;
        let big = width >= 480;
        let mut chart = ChartBuilder::on(&root)
            .caption(CURVES_TITLE, (FONT, if big { 24 } else { 14 }))
            .margin(if big { 14 } else { 6 })
            .x_label_area_size(if big { 44 } else { 26 })
            .y_label_area_size(if big { 56 } else { 34 })
            .build_cartesian_2d(0f64..max_mm, 0f64..100f64)
            .map_err(|e| draw_err("curves", e))?;
        chart
            .configure_mesh()
            .x_desc("threshold (mm)")
            .y_desc("accuracy (%)")
            .x_labels(11)
            .y_labels(11)
            .label_style((FONT, if big { 14 } else { 10 }))
            .draw()
            .map_err(|e| draw_err("curves", e))?;
        for c in curves {
            let colour = rgb(c.color);
            let pts = (0..=CURVE_SAMPLES).map(|k| {
                let tau_mm = max_mm * k as f64 / CURVE_SAMPLES as f64;
                (
                    tau_mm,
                    100.0 * bipose_metrics::recall(&c.distances_m, tau_mm * 1e-3),
                )
            });
            chart
                .draw_series(LineSeries::new(pts, colour.stroke_width(2)))
                .map_err(|e| draw_err("curves", e))?
                .label(c.legend())
                .legend(move |(x, y)| {
                    PathElement::new(vec![(x, y), (x + 18, y)], colour.stroke_width(3))
                });
        }
        if !curves.is_empty() {
            chart
                .configure_series_labels()
                .position(SeriesLabelPosition::LowerRight)
                .label_font((FONT, if big { 14 } else { 10 }))
                .background_style(WHITE.mix(0.85))
                .border_style(BLACK)
                .draw()
                .map_err(|e| draw_err("curves", e))?;
        }
        root.present().map_err(|e| draw_err("curves", e))?;
    }
    RgbImage::from_raw(width, height, buf).ok_or_else(|| draw_err("curves", "buffer size"))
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
    crate::run_dir::write_atomic(path, &bytes)
}

/// Pinhole projection of a model point posed by `pose`; `None` behind the camera.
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

/// Far-off projections are clipped anyway; the bound keeps the drawing short.
fn clamp_px(v: f64) -> i32 {
    v.clamp(-2e4, 2e4).round() as i32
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

/// The posed points as 3×3 dots; returns how many fell inside the `w × h` image.
fn draw_dots<DB: DrawingBackend>(
    area: &DrawingArea<DB, plotters::coord::Shift>,
    camera: &CameraIntrinsics,
    pose: &ModelToCamera,
    points: &[Vector3<f64>],
    color: [u8; 3],
    (w, h): (u32, u32),
) -> AppResult<usize> {
    let c = rgb(color).filled();
    let mut inside = 0;
    for p in points {
        let Some((u, v)) = project(camera, pose, p) else {
            continue;
        };
        let (ui, vi) = (clamp_px(u), clamp_px(v));
        if ui >= 0 && vi >= 0 && (ui as u32) < w && (vi as u32) < h {
            inside += 1;
        }
        area.draw(&Rectangle::new([(ui - 1, vi - 1), (ui + 1, vi + 1)], c))
            .map_err(|e| draw_err("overlay", e))?;
    }
    Ok(inside)
}

/// Draws `points` (model frame, metres) posed by `pose` onto a copy of `rgb`; returns the image
/// and the number of points that fell inside it.
///
/// # Shapes
/// `points`: `[n]`.
///
/// # Errors
/// [`AppError::Image`] when plotters fails.
pub fn draw_overlay(
    rgb_img: &RgbImage,
    camera: &CameraIntrinsics,
    pose: &ModelToCamera,
    points: &[Vector3<f64>],
    color: [u8; 3],
) -> AppResult<(RgbImage, usize)> {
    let (w, h) = rgb_img.dimensions();
    let mut buf = rgb_img.as_raw().clone();
    let inside = {
        let root = BitMapBackend::with_buffer(&mut buf, (w, h)).into_drawing_area();
        let n = draw_dots(&root, camera, pose, points, color, (w, h))?;
        root.present().map_err(|e| draw_err("overlay", e))?;
        n
    };
    let img = RgbImage::from_raw(w, h, buf).ok_or_else(|| draw_err("overlay", "buffer size"))?;
    Ok((img, inside))
}

/// The estimate's model axes `R·(L e_k) + t` projected from the origin (x red, y green, z
/// blue), each over a dark outline; `L` is `opts.axis_length_m` or half the farthest point's
/// distance from the model origin. Nothing when the origin is behind the camera.
fn draw_axes<DB: DrawingBackend>(
    pic: &DrawingArea<DB, plotters::coord::Shift>,
    camera: &CameraIntrinsics,
    pose: &ModelToCamera,
    points: &[Vector3<f64>],
    opts: &OverlayOptions,
) -> AppResult<()> {
    let len = opts.axis_length_m.unwrap_or_else(|| {
        0.5 * points
            .iter()
            .map(|p| p.norm())
            .filter(|n| n.is_finite())
            .fold(0.0, f64::max)
    });
    if let (true, Some(o)) = (len > 0.0, project(camera, pose, &Vector3::zeros())) {
        let o = (clamp_px(o.0), clamp_px(o.1));
        let segs: Vec<_> = AXIS_COLORS
            .iter()
            .enumerate()
            .filter_map(|(k, c)| {
                let mut e = Vector3::zeros();
                e[k] = len;
                project(camera, pose, &e).map(|q| ((clamp_px(q.0), clamp_px(q.1)), *c))
            })
            .collect();
        // Dark outlines first so every axis stays visible over points of its colour.
        for (q, _) in &segs {
            pic.draw(&PathElement::new(vec![o, *q], BLACK.stroke_width(5)))
                .map_err(|e| draw_err("overlay", e))?;
        }
        for (q, c) in &segs {
            pic.draw(&PathElement::new(vec![o, *q], rgb(*c).stroke_width(3)))
                .map_err(|e| draw_err("overlay", e))?;
        }
    }
    Ok(())
}

/// Like [`draw_overlay`] plus a caption strip below the image (object id, score, `t` in mm, a
/// colour key), optionally the ground-truth pose's points in a second colour (drawn first, so
/// the estimate stays on top) and the estimate's model axes `R·(L e_k) + t` projected from the
/// origin (x red, y green, z blue). The returned image is `rgb`'s width and `rgb`'s height plus
/// the strip; the count is the estimate's points that fell inside the picture.
///
/// # Shapes
/// `points`: `[n]`.
///
/// # Errors
/// [`AppError::Image`] when plotters fails.
pub fn draw_overlay_annotated(
    rgb_img: &RgbImage,
    camera: &CameraIntrinsics,
    pose: &ModelToCamera,
    points: &[Vector3<f64>],
    opts: &OverlayOptions,
) -> AppResult<(RgbImage, usize)> {
    ensure_font()?;
    let (w, h) = rgb_img.dimensions();
    let big = w >= 480;
    let font_px: u32 = if big { 18 } else { 10 };
    let row = font_px + 8;
    let strip = 8 + 2 * row;
    let mut buf = vec![20u8; w as usize * (h + strip) as usize * 3];
    buf[..rgb_img.as_raw().len()].copy_from_slice(rgb_img.as_raw());
    let inside = {
        let root = BitMapBackend::with_buffer(&mut buf, (w, h + strip)).into_drawing_area();
        let (pic, cap) = root.split_vertically(h);
        if let Some(gt) = &opts.gt_pose {
            draw_dots(&pic, camera, gt, points, opts.gt_color, (w, h))?;
        }
        let inside = draw_dots(&pic, camera, pose, points, opts.color, (w, h))?;
        if opts.axes {
            draw_axes(&pic, camera, pose, points, opts)?;
        }
        let t = pose.cam_t_model * 1e3;
        let mut caption = Vec::new();
        if let Some(o) = opts.obj_id {
            caption.push(format!("obj {o}"));
        }
        if let Some(sc) = opts.score {
            caption.push(format!("score {sc:.3}"));
        }
        caption.push(format!("t = ({:.1}, {:.1}, {:.1}) mm", t.x, t.y, t.z));
        let style = TextStyle::from((FONT, font_px).into_font()).color(&WHITE);
        cap.draw(&Text::new(caption.join("   "), (8, 6), style.clone()))
            .map_err(|e| draw_err("overlay", e))?;
        // Colour key.
        let y1 = (6 + row) as i32;
        let sq = (font_px * 7 / 10) as i32;
        let mut x = 8i32;
        let key = |x: &mut i32, c: Option<[u8; 3]>, text: &str| -> AppResult<()> {
            if let Some(c) = c {
                cap.draw(&Rectangle::new(
                    [(*x, y1 + 2), (*x + sq, y1 + 2 + sq)],
                    rgb(c).filled(),
                ))
                .map_err(|e| draw_err("overlay", e))?;
                *x += sq + 5;
            }
            cap.draw(&Text::new(text.to_string(), (*x, y1), style.clone()))
                .map_err(|e| draw_err("overlay", e))?;
            let (tw, _) = cap
                .estimate_text_size(text, &style)
                .unwrap_or((6 * text.len() as u32, 0));
            *x += tw as i32 + 14;
            Ok(())
        };
        key(&mut x, Some(opts.color), "estimate")?;
        if opts.gt_pose.is_some() {
            key(&mut x, Some(opts.gt_color), "ground truth")?;
        }
        if opts.axes {
            key(&mut x, None, "axes:")?;
            for (c, n) in AXIS_COLORS.iter().zip(["x", "y", "z"]) {
                key(&mut x, Some(*c), n)?;
            }
        }
        root.present().map_err(|e| draw_err("overlay", e))?;
        inside
    };
    let img =
        RgbImage::from_raw(w, h + strip, buf).ok_or_else(|| draw_err("overlay", "buffer size"))?;
    Ok((img, inside))
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;
    use image::Rgb;
    use nalgebra::Matrix3;

    fn dump(name: &str, img: &RgbImage) {
        // Set BIPOSE_PLOT_DUMP=<dir> to look at the test figures.
        if let Ok(d) = std::env::var("BIPOSE_PLOT_DUMP") {
            let _ = save_png(&Path::new(&d).join(name), img);
        }
    }

    fn count(img: &RgbImage, c: [u8; 3]) -> usize {
        img.pixels().filter(|p| p.0 == c).count()
    }

    #[test]
    fn curves_draw_each_colour_and_the_legend_text_is_the_tables() {
        let curves: Vec<Curve> = (0..10)
            .map(|k| Curve {
                label: format!("obj {k} ADD(-S)"),
                color: PALETTE[k],
                distances_m: (0..50).map(|i| 0.002 * (i + k) as f64).collect(),
                auc_pct: 12.345 + k as f64,
            })
            .collect();
        let img = draw_curves(&curves, 0.1, 800, 560).unwrap();
        dump("curves.png", &img);
        assert_eq!(img.dimensions(), (800, 560));
        for c in &curves {
            assert!(count(&img, c.color) > 30, "colour {:?} missing", c.color);
        }
        // Two decimals, as table.md prints them.
        assert_eq!(curves[0].legend(), "obj 0 ADD(-S)  12.35");
        // Text ink (black) exists: title, ticks, legend.
        assert!(count(&img, [0, 0, 0]) > 500);
        let small = draw_curves(&curves[..1], 0.1, 320, 240).unwrap();
        assert_eq!(small.dimensions(), (320, 240));
        // No curves: still an empty chart, no error.
        assert!(draw_curves(&[], 0.1, 320, 240).is_ok());
    }

    #[test]
    fn a_curve_of_perfect_estimates_reaches_the_top() {
        let all = Curve {
            label: "a".into(),
            color: [255, 0, 0],
            distances_m: vec![0.0, 0.0],
            auc_pct: 100.0,
        };
        let none = Curve {
            label: "b".into(),
            color: [0, 0, 255],
            distances_m: vec![f64::INFINITY],
            auc_pct: 0.0,
        };
        let top = draw_curves(std::slice::from_ref(&all), 0.1, 400, 300).unwrap();
        let bottom = draw_curves(std::slice::from_ref(&none), 0.1, 400, 300).unwrap();
        let rows = |img: &RgbImage, c: [u8; 3]| -> Vec<u32> {
            img.enumerate_pixels()
                .filter(|p| p.2 .0 == c)
                .map(|p| p.1)
                .collect()
        };
        let (t, b) = (rows(&top, [255, 0, 0]), rows(&bottom, [0, 0, 255]));
        let mean = |v: &[u32]| v.iter().map(|&y| f64::from(y)).sum::<f64>() / v.len() as f64;
        // The perfect curve runs along the top of the plot, the failed one along the bottom.
        assert!(mean(&t) < mean(&b) - 100.0, "{} vs {}", mean(&t), mean(&b));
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
        )
        .unwrap();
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
        let (img, inside) = draw_overlay_annotated(&rgb, &cam, &pose, &pts, &opts).unwrap();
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
        let (plain, _) = draw_overlay(&rgb, &cam, &pose, &pts, [0, 255, 0]).unwrap();
        assert_eq!(plain.dimensions(), (640, 480));
    }

    #[test]
    fn annotated_overlay_on_a_real_lmo_frame() {
        // Skips without `../shared/data`, fails instead under `BIPOSE_REQUIRE_DATA=1`.
        let Some(scene_dir) = bipose_testkit::shared_data("lmo/test/000002") else {
            return;
        };
        let root = scene_dir.join("../..");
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
        let (img, inside) = draw_overlay_annotated(&rgb, &cam, &est, &pts, &opts).unwrap();
        dump("overlay-lmo.png", &img);
        assert_eq!(inside, pts.len());
        let count = |c: [u8; 3]| img.pixels().filter(|p| p.0 == c).count();
        assert!(count(opts.gt_color) > 100 && count(opts.color) > 100);
    }
}
