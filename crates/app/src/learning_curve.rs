//! `learning_curve.png` in the run folder, redrawn after every epoch: validation ADD(-S) < 0.1d
//! (percent) against the training samples seen so far, one line per branch alone (regression,
//! scene→model, model→scene) and one for the fused pose, from the epoch records of
//! `metrics.jsonl` ([`crate::diagnostics::ValDiagnostics`]). Drawn with `plotters` into an RGB
//! buffer, with DejaVu Sans embedded (no system fonts needed), encoded as PNG with `image`.

use crate::error::{AppError, AppResult};
use crate::run_dir::EpochRecord;
use plotters::prelude::*;
use plotters::style::FontStyle;
use std::path::Path;
use std::sync::Once;

/// File name of the picture in the run folder.
pub const LEARNING_CURVE_FILE: &str = "learning_curve.png";

/// Picture size, pixels.
pub const SIZE: (u32, u32) = (900, 560);

static FONT: Once = Once::new();

fn register_font() {
    FONT.call_once(|| {
        // The embedded font is valid; if registering failed, text would be missing, not wrong.
        let _ = plotters::style::register_font(
            "sans-serif",
            FontStyle::Normal,
            dejavu::sans::regular(),
        );
    });
}

/// One curve: a label and `(cumulative samples, percent)` points.
pub type Curve = (String, Vec<(f64, f64)>);

/// The curves of a run: fused, reg, s2m, m2s (epochs without a value are left out of a curve).
pub fn curves(records: &[EpochRecord]) -> Vec<Curve> {
    let mut seen = 0f64;
    let xs: Vec<f64> = records
        .iter()
        .map(|r| {
            seen += r.samples as f64;
            seen
        })
        .collect();
    let pick = |name: &str, f: &dyn Fn(&EpochRecord) -> Option<f64>| -> Curve {
        (
            name.to_string(),
            records
                .iter()
                .zip(&xs)
                .filter_map(|(r, &x)| f(r).map(|v| (x, v)))
                .collect(),
        )
    };
    vec![
        pick("fused", &|r| r.diag.val_ad_pct_fused.or(r.val_ad_pct)),
        pick("regression", &|r| r.diag.val_ad_pct_reg),
        pick("scene→model", &|r| r.diag.val_ad_pct_s2m),
        pick("model→scene", &|r| r.diag.val_ad_pct_m2s),
    ]
}

fn plot_err(e: impl std::fmt::Display, path: &Path) -> AppError {
    AppError::Image {
        path: path.to_path_buf(),
        detail: e.to_string(),
    }
}

/// Draws the curves into an RGB buffer of [`SIZE`] (row-major, 3 bytes a pixel).
pub fn render(curves: &[Curve], title: &str) -> Result<Vec<u8>, String> {
    register_font();
    let (w, h) = SIZE;
    let mut buf = vec![255u8; (w * h * 3) as usize];
    {
        let root = BitMapBackend::with_buffer(&mut buf, (w, h)).into_drawing_area();
        root.fill(&WHITE).map_err(|e| e.to_string())?;
        let xmax = curves
            .iter()
            .flat_map(|c| c.1.iter().map(|p| p.0))
            .fold(1.0f64, f64::max);
        let mut chart = ChartBuilder::on(&root)
            .caption(title, ("sans-serif", 22))
            .margin(12)
            .x_label_area_size(45)
            .y_label_area_size(55)
            .build_cartesian_2d(0f64..xmax * 1.02, 0f64..100f64)
            .map_err(|e| e.to_string())?;
        chart
            .configure_mesh()
            .x_desc("training samples seen")
            .y_desc("validation ADD(-S) < 0.1d, %")
            .label_style(("sans-serif", 14))
            .x_label_formatter(&|x| format!("{x:.0}"))
            .y_label_formatter(&|y| format!("{y:.0}"))
            .axis_desc_style(("sans-serif", 16))
            .draw()
            .map_err(|e| e.to_string())?;
        // The branches first, the fused line (index 0) last so that it stays visible on top.
        let order: Vec<usize> = (1..curves.len())
            .chain((!curves.is_empty()).then_some(0))
            .collect();
        for k in order {
            let (name, pts) = &curves[k];
            if pts.is_empty() {
                continue;
            }
            let col: RGBColor = match k {
                0 => BLACK,
                1 => RED,
                2 => BLUE,
                _ => RGBColor(0, 150, 0),
            };
            let style = ShapeStyle::from(&col).stroke_width(if k == 0 { 3 } else { 2 });
            chart
                .draw_series(LineSeries::new(pts.iter().copied(), style))
                .map_err(|e| e.to_string())?
                .label(name.as_str())
                .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 24, y)], style));
            chart
                .draw_series(pts.iter().map(|&p| Circle::new(p, 3, col.filled())))
                .map_err(|e| e.to_string())?;
        }
        chart
            .configure_series_labels()
            .position(SeriesLabelPosition::UpperLeft)
            .label_font(("sans-serif", 15))
            .background_style(WHITE.mix(0.85))
            .border_style(BLACK)
            .draw()
            .map_err(|e| e.to_string())?;
        root.present().map_err(|e| e.to_string())?;
    }
    Ok(buf)
}

/// Draws the run's learning curve and writes it atomically to `path` (PNG).
pub fn write(path: &Path, records: &[EpochRecord], title: &str) -> AppResult<()> {
    let buf = render(&curves(records), title).map_err(|e| plot_err(e, path))?;
    let (w, h) = SIZE;
    let img = image::RgbImage::from_raw(w, h, buf)
        .ok_or_else(|| plot_err("buffer size does not match the picture", path))?;
    let mut bytes = Vec::new();
    img.write_to(
        &mut std::io::Cursor::new(&mut bytes),
        image::ImageFormat::Png,
    )
    .map_err(|e| plot_err(e, path))?;
    bipose_geom::io::write_atomic(path, &bytes).map_err(crate::run_dir::io_err(path))?;
    Ok(())
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;

    fn rec(epoch: usize, fused: f64, reg: f64) -> EpochRecord {
        let mut r = EpochRecord {
            epoch,
            samples: 100,
            val_ad_pct: Some(fused),
            ..Default::default()
        };
        r.diag.val_ad_pct_fused = Some(fused);
        r.diag.val_ad_pct_reg = Some(reg);
        r
    }

    #[test]
    fn curves_follow_the_cumulative_samples() {
        let c = curves(&[rec(0, 10.0, 5.0), rec(1, 30.0, 8.0)]);
        assert_eq!(c[0].1, vec![(100.0, 10.0), (200.0, 30.0)]);
        assert_eq!(c[1].1, vec![(100.0, 5.0), (200.0, 8.0)]);
        assert!(c[2].1.is_empty());
        // An old record without diagnostics still gives the fused line from val_ad_pct.
        let old = EpochRecord {
            samples: 50,
            val_ad_pct: Some(12.0),
            ..Default::default()
        };
        assert_eq!(curves(&[old])[0].1, vec![(50.0, 12.0)]);
    }

    #[test]
    fn the_picture_is_a_png_of_the_right_size_with_ink() {
        let dir = bipose_testkit::ScratchDir::new("lc");
        let p = dir.join(LEARNING_CURVE_FILE);
        write(
            &p,
            &[rec(0, 10.0, 5.0), rec(1, 30.0, 8.0), rec(2, 45.0, 9.0)],
            "test",
        )
        .unwrap();
        let img = image::open(&p).unwrap().to_rgb8();
        assert_eq!(img.dimensions(), SIZE);
        let dark = img.pixels().filter(|p| p.0.iter().all(|&v| v < 80)).count();
        let red = img
            .pixels()
            .filter(|p| p.0[0] > 200 && p.0[1] < 60 && p.0[2] < 60)
            .count();
        assert!(dark > 1000, "axes, text and the fused line: {dark}");
        assert!(red > 50, "the regression line: {red}");
    }
}
