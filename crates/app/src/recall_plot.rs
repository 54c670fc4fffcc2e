//! `bop_recall.png`: recall against the correctness threshold for the three BOP19 errors,
//! drawn with `plotters` into an RGB buffer (embedded DejaVu Sans, so no system font is
//! needed) and PNG-encoded.
//!
//! Three panels, one per error: MSSD (threshold × object diameter), MSPD (px at 640 px image
//! width) and VSD (θ; the recall averaged over the misalignment tolerances τ, whose mean over θ
//! is AR_VSD, with the curves of the smallest and largest τ beside it). Each panel shows the
//! pooled recall (`ALL`, the challenge score) and the mean of the per-object recalls. The
//! legend and title numbers come from the [`Outcome`], formatted by [`fmt_ar`] as in the
//! table `bipose eval` prints. When VSD was skipped its panel says why.

use crate::bop_ar::{fmt_ar, summary_line};
use crate::error::{AppError, AppResult};
use bipose_metrics::bop19::{MetricOutcome, Outcome, ThresholdRecall};
use image::RgbImage;
use plotters::prelude::*;
use std::path::Path;

/// Picture size, pixels.
pub const WIDTH: u32 = 1200;
/// Picture height, pixels.
pub const HEIGHT: u32 = 440;

const BLUE_: RGBColor = RGBColor(31, 119, 180);
const ORANGE_: RGBColor = RGBColor(255, 127, 14);
const GREY_: RGBColor = RGBColor(150, 150, 150);
const GREEN_: RGBColor = RGBColor(44, 160, 44);

/// The embedded font ([`crate::plot::ensure_font`]).
fn font() -> AppResult<()> {
    crate::plot::ensure_font()
}

/// One curve of a panel.
struct Series {
    label: String,
    color: RGBColor,
    width: u32,
    points: Vec<(f64, f64)>,
}

/// One error type's panel.
struct Panel {
    title: String,
    x_desc: String,
    x_max: f64,
    series: Vec<Series>,
    note: Vec<String>,
}

fn points(recalls: &[&ThresholdRecall], pick: fn(&ThresholdRecall) -> f64) -> Vec<(f64, f64)> {
    recalls.iter().map(|r| (r.threshold, pick(r))).collect()
}

fn x_max(m: &MetricOutcome) -> f64 {
    let max = m
        .recalls
        .iter()
        .map(|r| r.threshold)
        .filter(|t| t.is_finite())
        .fold(0.0, f64::max);
    if max > 0.0 {
        max * 1.05
    } else {
        1.0
    }
}

/// MSSD or MSPD: pooled and per-object-mean recall per threshold.
fn plain_panel(m: &MetricOutcome, title: &str, x_desc: &str) -> Panel {
    let rs: Vec<&ThresholdRecall> = m.recalls.iter().collect();
    Panel {
        title: title.to_string(),
        x_desc: x_desc.to_string(),
        x_max: x_max(m),
        series: vec![
            Series {
                label: format!(
                    "ALL: AR_{} {}",
                    m.error_type.to_uppercase(),
                    fmt_ar(Some(m.ar))
                ),
                color: BLUE_,
                width: 3,
                points: points(&rs, |r| r.recall),
            },
            Series {
                label: format!("mean over objects: {}", fmt_ar(Some(m.mean_obj_ar))),
                color: ORANGE_,
                width: 1,
                points: points(&rs, |r| r.mean_obj_recall),
            },
        ],
        note: Vec::new(),
    }
}

/// Mean over τ of the pooled (or per-object-mean) recall at each θ, θ in first-seen order.
fn mean_over_tau(m: &MetricOutcome, pick: fn(&ThresholdRecall) -> f64) -> Vec<(f64, f64)> {
    let mut by_th: Vec<(f64, Vec<f64>)> = Vec::new();
    for r in &m.recalls {
        match by_th.iter_mut().find(|(t, _)| *t == r.threshold) {
            Some((_, v)) => v.push(pick(r)),
            None => by_th.push((r.threshold, vec![pick(r)])),
        }
    }
    by_th
        .into_iter()
        .map(|(t, v)| (t, bipose_metrics::bop19::np_mean(&v)))
        .collect()
}

fn vsd_panel(out: &Outcome) -> Panel {
    let title = "VSD".to_string();
    let x_desc = "threshold θ on VSD (recall averaged over τ)".to_string();
    let Some(m) = &out.vsd else {
        let reason = out.vsd_skipped.as_deref().unwrap_or("not computed");
        return Panel {
            title,
            x_desc,
            x_max: 0.525,
            series: Vec::new(),
            note: wrap(&format!("VSD skipped: {reason}"), 44),
        };
    };
    let taus: Vec<f64> = m.recalls.iter().filter_map(|r| r.tau).collect();
    let (t_lo, t_hi) = (
        taus.iter().copied().fold(f64::INFINITY, f64::min),
        taus.iter().copied().fold(f64::NEG_INFINITY, f64::max),
    );
    let mut series = vec![
        Series {
            label: format!("ALL: AR_VSD {}", fmt_ar(Some(m.ar))),
            color: BLUE_,
            width: 3,
            points: mean_over_tau(m, |r| r.recall),
        },
        Series {
            label: format!("mean over objects: {}", fmt_ar(Some(m.mean_obj_ar))),
            color: ORANGE_,
            width: 1,
            points: mean_over_tau(m, |r| r.mean_obj_recall),
        },
    ];
    let mut extremes = vec![(t_lo, GREY_)];
    if t_hi != t_lo {
        extremes.push((t_hi, GREEN_));
    }
    for (tau, color) in extremes {
        if !tau.is_finite() {
            continue;
        }
        let rs: Vec<&ThresholdRecall> = m.recalls.iter().filter(|r| r.tau == Some(tau)).collect();
        series.push(Series {
            label: format!("ALL at τ = {tau:.2}"),
            color,
            width: 1,
            points: points(&rs, |r| r.recall),
        });
    }
    Panel {
        title,
        x_desc,
        x_max: x_max(m),
        series,
        note: Vec::new(),
    }
}

/// Splits `text` into lines of at most about `n` characters at spaces.
fn wrap(text: &str, n: usize) -> Vec<String> {
    let mut lines = Vec::new();
    let mut cur = String::new();
    for w in text.split_whitespace() {
        if !cur.is_empty() && cur.chars().count() + 1 + w.chars().count() > n {
            lines.push(std::mem::take(&mut cur));
        }
        if !cur.is_empty() {
            cur.push(' ');
        }
        cur.push_str(w);
    }
    if !cur.is_empty() {
        lines.push(cur);
    }
    lines
}

fn paint(buf: &mut [u8], title: &str, panels: &[Panel]) -> Result<(), Box<dyn std::error::Error>> {
    let root = BitMapBackend::with_buffer(buf, (WIDTH, HEIGHT)).into_drawing_area();
    root.fill(&WHITE)?;
    let (top, rest) = root.split_vertically(34);
    top.draw(&Text::new(
        title.to_string(),
        (14, 8),
        ("sans-serif", 19).into_font().color(&BLACK),
    ))?;
    let areas = rest.split_evenly((1, panels.len().max(1)));
    for (area, p) in areas.iter().zip(panels) {
        let mut chart = ChartBuilder::on(area)
            .caption(&p.title, ("sans-serif", 17))
            .margin(12)
            .x_label_area_size(42)
            .y_label_area_size(46)
            .build_cartesian_2d(0f64..p.x_max, 0f64..1.02f64)?;
        chart
            .configure_mesh()
            .x_desc(p.x_desc.as_str())
            .y_desc("recall")
            .label_style(("sans-serif", 12))
            .axis_desc_style(("sans-serif", 13))
            .draw()?;
        for s in &p.series {
            let color = s.color;
            chart
                .draw_series(LineSeries::new(
                    s.points.iter().copied(),
                    color.stroke_width(s.width),
                ))?
                .label(s.label.as_str())
                .legend(move |(x, y)| {
                    PathElement::new(vec![(x, y), (x + 18, y)], color.stroke_width(2))
                });
            chart.draw_series(
                s.points
                    .iter()
                    .map(|&pt| Circle::new(pt, 2 + s.width / 2, color.filled())),
            )?;
        }
        if !p.series.is_empty() {
            chart
                .configure_series_labels()
                .position(SeriesLabelPosition::LowerRight)
                .background_style(WHITE.mix(0.6))
                .border_style(BLACK)
                .label_font(("sans-serif", 12))
                .draw()?;
        }
        for (i, line) in p.note.iter().enumerate() {
            area.draw(&Text::new(
                line.clone(),
                (70, 120 + 18 * i as i32),
                ("sans-serif", 14).into_font().color(&RED),
            ))?;
        }
    }
    root.present()?;
    Ok(())
}

/// The recall-vs-threshold picture of `out` ([`WIDTH`] × [`HEIGHT`]).
pub fn draw_recall(out: &Outcome) -> AppResult<RgbImage> {
    font()?;
    let panels = [
        plain_panel(&out.mssd, "MSSD", "threshold (× object diameter)"),
        plain_panel(&out.mspd, "MSPD", "threshold (px at 640 px image width)"),
        vsd_panel(out),
    ];
    let title = format!("{}: {}", out.dataset, summary_line(out));
    let mut buf = vec![255u8; (WIDTH * HEIGHT * 3) as usize];
    paint(&mut buf, &title, &panels).map_err(|e| AppError::Input {
        what: "bop_recall.png".into(),
        detail: format!("drawing failed: {e}"),
    })?;
    RgbImage::from_raw(WIDTH, HEIGHT, buf).ok_or_else(|| AppError::Input {
        what: "bop_recall.png".into(),
        detail: "buffer size".into(),
    })
}

/// Draws [`draw_recall`] and writes it as PNG to `path` (atomically).
pub fn save_recall_png(path: &Path, out: &Outcome) -> AppResult<()> {
    crate::plot::save_png(path, &draw_recall(out)?)
}

#[cfg(test)]
mod tests {
    use super::*;
    use bipose_geom::symmetry::Symmetries;
    use bipose_geom::ModelToCamera;
    use bipose_metrics::bop19::{
        evaluate, Bop19Data, EvalObject, ImageGt, ImageGtInstance, Params, Target,
    };
    use bipose_metrics::csv::BopEstimate;
    use nalgebra::{Matrix3, Vector3};
    use std::collections::BTreeMap;

    fn outcome() -> Outcome {
        let pts: Vec<Vector3<f64>> = (0..8)
            .map(|c| {
                let s = |b: usize| if c >> b & 1 == 1 { 20.0 } else { -20.0 };
                Vector3::new(s(0), s(1), s(2))
            })
            .collect();
        let at_mm =
            |z: f64| ModelToCamera::new(Matrix3::identity(), Vector3::new(0.0, 0.0, z / 1000.0));
        let gt = at_mm(600.0);
        let data = Bop19Data {
            name: "cube".into(),
            width: 640,
            height: 480,
            objects: BTreeMap::from([(
                1,
                EvalObject::new(1, pts, 69.3, Symmetries::default()).expect("ok"),
            )]),
            images: BTreeMap::from([(
                (1, 0),
                ImageGt {
                    scene_id: 1,
                    im_id: 0,
                    k: Matrix3::new(500.0, 0.0, 320.0, 0.0, 500.0, 240.0, 0.0, 0.0, 1.0),
                    depth_scale: 1.0,
                    depth_path: Default::default(),
                    gts: vec![ImageGtInstance {
                        obj_id: 1,
                        pose: gt,
                        visib_fract: 1.0,
                    }],
                },
            )]),
            targets: vec![Target {
                scene_id: 1,
                im_id: 0,
                obj_id: 1,
                inst_count: 1,
            }],
            warnings: Vec::new(),
        };
        let est = BopEstimate {
            scene_id: 1,
            im_id: 0,
            obj_id: 1,
            score: 1.0,
            pose: at_mm(614.0),
            time: -1.0,
        };
        evaluate(&data, &[est], &Params::default(), None).expect("ok")
    }

    fn not_white(img: &RgbImage) -> usize {
        img.pixels().filter(|p| p.0 != [255, 255, 255]).count()
    }

    #[test]
    fn draws_three_panels_with_or_without_vsd() {
        let mut out = outcome();
        assert!(out.mssd.ar > 0.0 && out.mssd.ar < 1.0);
        let img = draw_recall(&out).expect("draws");
        assert_eq!(img.dimensions(), (WIDTH, HEIGHT));
        let skipped = not_white(&img);
        assert!(skipped > 10_000, "{skipped}");
        // Some red (the VSD-skipped note) in the right third.
        let red = img
            .enumerate_pixels()
            .filter(|(x, _, p)| *x > 2 * WIDTH / 3 && p.0[0] > 200 && p.0[1] < 60 && p.0[2] < 60)
            .count();
        assert!(red > 50, "{red}");
        // A VSD outcome (τ × θ) draws curves instead of the note.
        let mut vsd = out.mssd.clone();
        vsd.error_type = "vsd".into();
        vsd.recalls = [0.05, 0.5]
            .iter()
            .flat_map(|&tau| {
                out.mssd.recalls.iter().map(move |r| ThresholdRecall {
                    tau: Some(tau),
                    ..r.clone()
                })
            })
            .collect();
        out.vsd = Some(vsd);
        out.vsd_skipped = None;
        let img = draw_recall(&out).expect("draws");
        assert!(not_white(&img) != skipped);
        let dir = bipose_testkit::ScratchDir::new("recall");
        let p = dir.join("bop_recall.png");
        save_recall_png(&p, &out).expect("saved");
        let back = image::open(&p).expect("png").to_rgb8();
        assert_eq!(back.dimensions(), (WIDTH, HEIGHT));
    }

    #[test]
    fn wraps_at_spaces() {
        assert_eq!(wrap("aa bb cc", 5), vec!["aa bb", "cc"]);
        assert_eq!(wrap("", 5), Vec::<String>::new());
    }
}
