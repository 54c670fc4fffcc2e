//! `bipose sensor-fit`: measures the real depth of a YCB-Video root against the GT renders
//! ([`bipose_synth::sensor_fit`]), fits the generator's depth noise to the training videos
//! (`image_sets/train.txt`) and measures the generator, with the legacy model, the built-in
//! defaults and the fresh fit, on the same scenes (training and validation videos apart).

use std::path::{Path, PathBuf};

use bipose_data::ycb::{read_list, YcbVideo};
use bipose_synth::config::DepthNoise;
use bipose_synth::sensor_fit::{
    calibrate_depth_noise, fit_depth_noise, measure_generator, ycb_entry, ycb_fit_frame, FitFrame,
    ObjectFit, SensorFit, SensorFitAcc, YcbMeshes,
};
use serde::{Deserialize, Serialize};

use crate::error::{AppError, AppResult};

/// Which real frames are measured.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum FitSplit {
    /// `image_sets/train.txt` (the fit).
    Train,
    /// `image_sets/val.txt` (held out).
    Val,
    /// Both.
    Both,
}

impl FitSplit {
    /// `train`, `val` or `both`.
    pub fn parse(s: &str) -> AppResult<Self> {
        match s {
            "train" => Ok(Self::Train),
            "val" => Ok(Self::Val),
            "both" => Ok(Self::Both),
            _ => Err(AppError::Config {
                key: "--split".into(),
                detail: format!("{s:?}: expected train, val or both"),
            }),
        }
    }
}

/// What `bipose sensor-fit` does.
#[derive(Debug, Clone)]
pub struct SensorFitOptions {
    /// The YCB-Video root (original layout).
    pub root: PathBuf,
    /// Which real frames are measured.
    pub split: FitSplit,
    /// Rounds of the fit's calibration by simulation (0: the measured fit alone).
    pub calibrate: usize,
    /// Skip the generator measurements.
    pub no_generator: bool,
    /// Seed of the generator's noise.
    pub seed: u64,
}

/// The generator measured with one noise model on one split's scenes.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct GeneratorFit {
    /// The noise model's name (`legacy`, `defaults`, `fitted`).
    pub model: String,
    /// The split whose scenes were rendered.
    pub split: String,
    /// The noise model.
    pub noise: DepthNoise,
    /// The measurement.
    pub fit: SensorFit,
}

/// The report (also the JSON file).
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct SensorFitReport {
    /// The root.
    pub root: PathBuf,
    /// Its class names (class id k is `classes[k − 1]`).
    pub classes: Vec<String>,
    /// The real training frames.
    pub real_train: Option<SensorFit>,
    /// The real validation frames.
    pub real_val: Option<SensorFit>,
    /// The depth noise fitted to the training frames.
    pub fitted_noise: Option<DepthNoise>,
    /// The generator on the same scenes.
    pub generator: Vec<GeneratorFit>,
    /// Seconds.
    pub seconds: f64,
}

fn load_split(ds: &YcbVideo, list: &Path, meshes: &mut YcbMeshes) -> AppResult<Vec<String>> {
    let entries: Vec<String> = read_list(list)?.iter().map(|l| ycb_entry(l)).collect();
    for e in &entries {
        let meta = ds.meta(e)?;
        meshes.load(ds, &meta.cls_indexes)?;
    }
    Ok(entries)
}

fn measure(frames: &[FitFrame<'_>], label: &str) -> SensorFit {
    let mut acc = SensorFitAcc::new(label);
    for f in frames {
        acc.add(f);
    }
    acc.finish()
}

/// Runs the measurement; `progress` gets one line per step.
pub fn run(opts: &SensorFitOptions, progress: &mut dyn FnMut(&str)) -> AppResult<SensorFitReport> {
    let t0 = std::time::Instant::now();
    let ds = YcbVideo::open(&opts.root)?;
    let mut meshes = YcbMeshes::default();
    let sets = opts.root.join("image_sets");
    let train_entries = load_split(&ds, &sets.join("train.txt"), &mut meshes)?;
    let val_entries = if opts.split != FitSplit::Train {
        load_split(&ds, &sets.join("val.txt"), &mut meshes)?
    } else {
        Vec::new()
    };
    let frames = |entries: &[String]| -> AppResult<Vec<FitFrame<'_>>> {
        entries
            .iter()
            .map(|e| ycb_fit_frame(&ds, e, &meshes).map_err(AppError::from))
            .collect()
    };
    let train = frames(&train_entries)?;
    let val = frames(&val_entries)?;
    let mut report = SensorFitReport {
        root: opts.root.clone(),
        classes: ds.classes().to_vec(),
        real_train: None,
        real_val: None,
        fitted_noise: None,
        generator: Vec::new(),
        seconds: 0.0,
    };
    progress(&format!("measuring {} training frames", train.len()));
    let real_train = measure(&train, "real train");
    if opts.split != FitSplit::Val {
        let n0 = fit_depth_noise(&real_train);
        let fitted = if opts.calibrate > 0 && !opts.no_generator {
            progress("calibrating the fit by simulation on the training scenes");
            calibrate_depth_noise(&real_train, &train, &n0, opts.calibrate, opts.seed)
        } else {
            n0
        };
        report.fitted_noise = Some(fitted);
    }
    if opts.split != FitSplit::Train {
        progress(&format!("measuring {} validation frames", val.len()));
        report.real_val = Some(measure(&val, "real val"));
    }
    if !opts.no_generator {
        let mut models = vec![
            ("legacy".to_string(), DepthNoise::legacy()),
            ("defaults".to_string(), DepthNoise::default()),
        ];
        if let Some(f) = &report.fitted_noise {
            models.push(("fitted".to_string(), f.clone()));
        }
        for (split, fr) in [("train", &train), ("val", &val)] {
            if fr.is_empty() || (split == "train" && opts.split == FitSplit::Val) {
                continue;
            }
            for (name, noise) in &models {
                progress(&format!("generator ({name}) on the {split} scenes"));
                let fit =
                    measure_generator(fr, noise, opts.seed, &format!("generator {name} {split}"));
                report.generator.push(GeneratorFit {
                    model: name.clone(),
                    split: split.to_string(),
                    noise: noise.clone(),
                    fit,
                });
            }
        }
    }
    if opts.split != FitSplit::Val {
        report.real_train = Some(real_train);
    }
    report.seconds = t0.elapsed().as_secs_f64();
    Ok(report)
}

/// "share (median, p90 mm)" of the pixels behind the surface.
fn behind(o: &bipose_synth::sensor_fit::Outliers) -> String {
    format!(
        "{} ({}, {})",
        pct(o.behind_share),
        num(o.behind_median_mm, 0),
        num(o.behind_p90_mm, 0)
    )
}

fn pct(x: f64) -> String {
    if x.is_finite() {
        format!("{:.1}", 100.0 * x)
    } else {
        "-".into()
    }
}

fn num(x: f64, d: usize) -> String {
    if x.is_finite() {
        format!("{x:.d$}")
    } else {
        "-".into()
    }
}

/// A table row: its name and how a total gives its value.
type Row = (&'static str, Box<dyn Fn(&ObjectFit) -> String>);

/// The table rows: (name, value of a total): the missing-depth rows, the outlier rows, then the
/// noise and quantisation rows.
fn rows() -> Vec<Row> {
    let mut out = missing_rows();
    out.extend(outlier_rows());
    out.extend(noise_rows());
    out
}

/// The rows of missing depth: instances, in-mask missing share, by distance inside and angle.
fn missing_rows() -> Vec<Row> {
    vec![
        ("instances", Box::new(|t| t.instances.to_string())),
        ("in-mask missing %", Box::new(|t| pct(t.missing_share))),
        (
            "missing % at 1 / 3 / 10 / >10 px inside",
            Box::new(|t| {
                [0usize, 2, 9, 10]
                    .iter()
                    .map(|&k| pct(t.missing_inside[k].missing_share))
                    .collect::<Vec<_>>()
                    .join(" / ")
            }),
        ),
        (
            "missing % at 60–70° / 70–80° / 80–90° (>10 px inside)",
            Box::new(|t| {
                [6usize, 7, 8]
                    .iter()
                    .map(|&k| pct(t.missing_by_angle_interior[k].2))
                    .collect::<Vec<_>>()
                    .join(" / ")
            }),
        ),
    ]
}

/// The rows of outliers (behind / in front of the render) and of label / render disagreement.
fn outlier_rows() -> Vec<Row> {
    vec![
        (
            "> 10 mm behind % (median, p90 mm)",
            Box::new(|t| behind(&t.outliers[0])),
        ),
        (
            "> 20 mm behind % (median, p90 mm)",
            Box::new(|t| behind(&t.outliers[1])),
        ),
        (
            "> 10 / > 20 mm in front %",
            Box::new(|t| {
                format!(
                    "{} / {}",
                    pct(t.outliers[0].front_share),
                    pct(t.outliers[1].front_share)
                )
            }),
        ),
        (
            "> 20 mm behind: % within 1 / 2 / 3 px of the silhouette",
            Box::new(|t| {
                t.behind20_within_px
                    .iter()
                    .map(|&x| pct(x))
                    .collect::<Vec<_>>()
                    .join(" / ")
            }),
        ),
        (
            "> 20 mm behind at 1 / 2 / 3 / >10 px inside %",
            Box::new(|t| {
                [0usize, 1, 2, 10]
                    .iter()
                    .map(|&k| pct(t.behind20_by_dist[k]))
                    .collect::<Vec<_>>()
                    .join(" / ")
            }),
        ),
        (
            "near-silhouette behind pixels at the background's depth %",
            Box::new(|t| pct(t.bleed_frac[4])),
        ),
        (
            "label without render / render without label % of label",
            Box::new(|t| {
                format!(
                    "{} / {}",
                    pct(t.label_no_render_share + t.label_other_render_share),
                    pct(t.render_no_label_share)
                )
            }),
        ),
    ]
}

/// The rows of the noise model (σ, its depth dependence, correlation) and of depth quantisation.
fn noise_rows() -> Vec<Row> {
    vec![
        ("noise σ mm (1.4826·MAD)", Box::new(|t| num(t.sigma_mm, 2))),
        (
            "σ(z) = a + b·z²: a mm, b mm/m²",
            Box::new(|t| format!("{}, {}", num(t.sigma_a_mm, 2), num(t.sigma_b_mm, 2))),
        ),
        (
            "residual correlation at 1 / 2 / 4 px",
            Box::new(|t| {
                t.corr
                    .iter()
                    .map(|&x| num(x, 3))
                    .collect::<Vec<_>>()
                    .join(" / ")
            }),
        ),
        (
            "equal 4-neighbour depth %",
            Box::new(|t| pct(t.equal_neighbour_share)),
        ),
        (
            "depth level gap mm (q of step = q·z²)",
            Box::new(|t| {
                let gaps: Vec<f64> = t
                    .quant_by_depth
                    .iter()
                    .filter(|q| q.pairs >= 500)
                    .map(|q| q.level_gap_mm)
                    .collect();
                let lo = gaps.iter().copied().fold(f64::INFINITY, f64::min);
                let hi = gaps.iter().copied().fold(f64::NEG_INFINITY, f64::max);
                format!("{}–{} ({})", num(lo, 1), num(hi, 1), num(t.step_q_mm, 2))
            }),
        ),
    ]
}

impl SensorFitReport {
    /// The columns: (header, total).
    fn columns(&self) -> Vec<(String, &ObjectFit)> {
        let mut c = Vec::new();
        if let Some(r) = &self.real_train {
            c.push((format!("real train ({} fr)", r.frames), &r.total));
        }
        for g in self.generator.iter().filter(|g| g.split == "train") {
            c.push((format!("gen. {} (train scenes)", g.model), &g.fit.total));
        }
        if let Some(r) = &self.real_val {
            c.push((format!("real val ({} fr)", r.frames), &r.total));
        }
        for g in self.generator.iter().filter(|g| g.split == "val") {
            c.push((format!("gen. {} (val scenes)", g.model), &g.fit.total));
        }
        c
    }

    /// A markdown table of the totals.
    pub fn to_markdown(&self) -> String {
        let cols = self.columns();
        let mut s = String::from("| measure |");
        for (h, _) in &cols {
            s += &format!(" {h} |");
        }
        s += "\n|---|";
        for _ in &cols {
            s += "---:|";
        }
        s += "\n";
        for (name, f) in rows() {
            s += &format!("| {name} |");
            for (_, t) in &cols {
                s += &format!(" {} |", f(t));
            }
            s += "\n";
        }
        s
    }

    /// Per object of the real frames: one markdown table.
    pub fn per_object_markdown(&self) -> String {
        let classes = &self.classes;
        let mut s = String::from(
            "| split | object | inst. | missing % | >20 mm behind % | >10 mm in front % | σ mm | corr 1 px | equal nb. % |\n|---|---|---:|---:|---:|---:|---:|---:|---:|\n",
        );
        for (split, r) in [("train", &self.real_train), ("val", &self.real_val)] {
            let Some(r) = r else { continue };
            for o in &r.per_object {
                let id = o.obj_id.unwrap_or(0);
                let name = classes
                    .get((id as usize).wrapping_sub(1))
                    .cloned()
                    .unwrap_or_else(|| id.to_string());
                s += &format!(
                    "| {split} | {name} | {} | {} | {} | {} | {} | {} | {} |\n",
                    o.instances,
                    pct(o.missing_share),
                    pct(o.outliers[1].behind_share),
                    pct(o.outliers[0].front_share),
                    num(o.sigma_mm, 2),
                    num(o.corr[0], 3),
                    pct(o.equal_neighbour_share)
                );
            }
        }
        s
    }
}
