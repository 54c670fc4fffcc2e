//! The BOP Challenge 2019 score of `bipose eval`: AR = mean(AR_VSD, AR_MSSD, AR_MSPD), computed
//! by [`bipose_metrics::bop19`] on what `bipose-data` reads ([`Bop19Data::read`]), with VSD's
//! depth renders by [`MeshDepthRenderer`] (the synthetic generator's rasteriser over the
//! `models_eval/` meshes, bop_toolkit's half-integer pixel centres) and the split's depth
//! images ([`bipose_metrics::bop19::BopTestDepth`]); a split without depth images gets MSSD
//! and MSPD, and the outcome says why VSD is missing.
//!
//! [`bop_ar`] reads the dataset and scores a list of estimates; `eval` uses the steps
//! ([`read_bop19`], [`score`]) to restrict the targets to the instances it scores.
//! [`markdown`] is the table `bipose eval` prints and writes into `table.md`; [`fmt_ar`]
//! formats every AR value the same way there and in the plot legend
//! ([`crate::recall_plot`]).
//!
//! ```no_run
//! use bipose_app::bop_ar::bop_ar;
//! use bipose_metrics::bop19::Params;
//! use bipose_metrics::csv::read_bop_csv;
//! use std::path::Path;
//! let root = Path::new("data/lmo");
//! let ests = read_bop_csv(Path::new("results_lmo-test.csv")).unwrap();
//! let out = bop_ar(root, "test", &ests, &Params::for_dataset("lmo")).unwrap();
//! println!("AR_MSSD {}, AR_MSPD {}, VSD skipped: {:?}", out.mssd.ar, out.mspd.ar, out.vsd_skipped);
//! ```

use crate::error::AppResult;
use bipose_metrics::bop19::{evaluate_dataset, Bop19Data, MetricOutcome, Outcome, Params};
use bipose_metrics::csv::BopEstimate;
use bipose_synth::vsd::MeshDepthRenderer;
use std::fmt::Write as _;
use std::path::Path;

/// An AR or recall value as `bipose eval` prints it (4 decimals; `-` for none).
pub fn fmt_ar(v: Option<f64>) -> String {
    v.map_or_else(|| "-".to_string(), |x| format!("{x:.4}"))
}

/// Reads what the BOP19 evaluation needs from `root` (targets, GT, cameras, the evaluation
/// meshes, each PLY once).
pub fn read_bop19(root: &Path, split: &str) -> AppResult<Bop19Data> {
    Ok(Bop19Data::read(root, split)?)
}

/// Scores `estimates` on `data` (BOP19 with `params`). VSD is computed when `with_vsd`, every
/// mesh has triangles and the split has depth images; otherwise the outcome's `vsd_skipped`
/// says why and MSSD / MSPD are still there.
pub fn score(
    data: &Bop19Data,
    estimates: &[BopEstimate],
    params: &Params,
    with_vsd: bool,
) -> AppResult<Outcome> {
    let renderer = with_vsd.then(|| MeshDepthRenderer::new(data));
    let renderer = renderer
        .as_ref()
        .map(|r| r as &dyn bipose_metrics::bop19::DepthRenderer);
    Ok(evaluate_dataset(data, estimates, params, renderer)?)
}

/// Reads the dataset at `root` and scores `estimates` with BOP19 `params` (VSD when the split
/// has depth images): see the module doc.
pub fn bop_ar(
    root: &Path,
    split: &str,
    estimates: &[BopEstimate],
    params: &Params,
) -> AppResult<Outcome> {
    let data = read_bop19(root, split)?;
    score(&data, estimates, params, true)
}

/// The one-line summary: `AR 0.xxxx (VSD 0.xxxx, MSSD 0.xxxx, MSPD 0.xxxx)`.
pub fn summary_line(out: &Outcome) -> String {
    format!(
        "BOP19 AR {} (AR_VSD {}, AR_MSSD {}, AR_MSPD {})",
        fmt_ar(out.ar),
        fmt_ar(out.vsd.as_ref().map(|v| v.ar)),
        fmt_ar(Some(out.mssd.ar)),
        fmt_ar(Some(out.mspd.ar))
    )
}

/// The BOP19 table: one row per object (its valid targets and per-object AR of each error,
/// AR = their mean when VSD was computed), then `mean` (over objects, as bop_toolkit's
/// `mean_obj_recall`) and `ALL` (pooled: the challenge score).
pub fn markdown(out: &Outcome) -> String {
    let mut s = String::new();
    let _ = writeln!(
        s,
        "| object | targets | AR_VSD | AR_MSSD | AR_MSPD | AR |\n|---|---:|---:|---:|---:|---:|"
    );
    let obj = |m: &MetricOutcome, o: u32| m.per_object.get(&o).map(|r| r.ar);
    for (&o, r) in &out.mssd.per_object {
        let v = out.vsd.as_ref().and_then(|m| obj(m, o));
        let (ms, mp) = (obj(&out.mssd, o), obj(&out.mspd, o));
        let ar = match (v, ms, mp) {
            (Some(a), Some(b), Some(c)) => Some((a + b + c) / 3.0),
            _ => None,
        };
        let _ = writeln!(
            s,
            "| {o} | {} | {} | {} | {} | {} |",
            r.targets,
            fmt_ar(v),
            fmt_ar(ms),
            fmt_ar(mp),
            fmt_ar(ar)
        );
    }
    let mean_v = out.vsd.as_ref().map(|m| m.mean_obj_ar);
    let mean_ar = mean_v.map(|v| (v + out.mssd.mean_obj_ar + out.mspd.mean_obj_ar) / 3.0);
    let _ = writeln!(
        s,
        "| mean | {} | {} | {} | {} | {} |",
        out.counts.valid_gt_instances,
        fmt_ar(mean_v),
        fmt_ar(Some(out.mssd.mean_obj_ar)),
        fmt_ar(Some(out.mspd.mean_obj_ar)),
        fmt_ar(mean_ar)
    );
    let _ = writeln!(
        s,
        "| ALL | {} | {} | {} | {} | {} |",
        out.counts.valid_gt_instances,
        fmt_ar(out.vsd.as_ref().map(|m| m.ar)),
        fmt_ar(Some(out.mssd.ar)),
        fmt_ar(Some(out.mspd.ar)),
        fmt_ar(out.ar)
    );
    s
}

#[cfg(test)]
mod tests {
    use super::*;
    use bipose_data::Mesh;
    use bipose_geom::symmetry::Symmetries;
    use bipose_geom::{CameraIntrinsics, ModelToCamera};
    use bipose_metrics::bop19::{
        DepthRenderer, EvalObject, ImageGt, ImageGtInstance, PixelRegion, Target,
    };
    use nalgebra::Vector3;
    use std::collections::BTreeMap;

    /// A 40 mm cube (12 triangles) centred at the origin.
    fn cube() -> Mesh {
        let mut b = bipose_synth::primitives::MeshBuilder::new();
        b.add_box(
            &nalgebra::Matrix3::identity(),
            &Vector3::zeros(),
            &Vector3::repeat(20.0),
            &[Vector3::repeat(0.5); 6],
            1,
        );
        b.finish()
    }

    fn camera() -> CameraIntrinsics {
        CameraIntrinsics {
            fx: 500.0,
            fy: 500.0,
            cx: 80.3,
            cy: 60.3,
            width: 160,
            height: 120,
        }
    }

    /// The renderer and the depth images through the evaluation: the GT scores 1 on all three
    /// errors, a pose 30 mm behind it fails the tight thresholds.
    #[test]
    fn gt_scores_one_and_a_shift_along_the_axis_less() {
        let dir = bipose_testkit::ScratchDir::new("bop-ar");
        let depth_dir = dir.join("test/000001/depth");
        std::fs::create_dir_all(&depth_dir).expect("dir");
        let cam = camera();
        let gt = ModelToCamera::from_bop_mm(
            &[1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0],
            &[5.0, -3.0, 500.0],
        );
        let mesh = cube();
        let obj = EvalObject::new(1, mesh.positions.clone(), 69.3, Symmetries::default())
            .and_then(|o| o.with_faces(mesh.faces.clone()))
            .expect("ok");
        let mut data = Bop19Data {
            name: "cube".into(),
            width: 160,
            height: 120,
            objects: BTreeMap::from([(1, obj)]),
            images: BTreeMap::from([(
                (1, 0),
                ImageGt {
                    scene_id: 1,
                    im_id: 0,
                    k: cam.k(),
                    depth_scale: 0.1,
                    depth_path: depth_dir.join("000000.png"),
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
        let full = MeshDepthRenderer::new(&data)
            .render_depth(1, &gt, &cam, PixelRegion::full(160, 120))
            .expect("renders");
        // The measured depth: the cube in front of a wall at 900 mm, PNG in 0.1 mm units.
        let png: Vec<u16> = full
            .depth_mm
            .iter()
            .map(|&z| ((if z > 0.0 { z } else { 900.0 }) * 10.0).round() as u16)
            .collect();
        image::ImageBuffer::<image::Luma<u16>, Vec<u16>>::from_raw(160, 120, png)
            .expect("buffer")
            .save(depth_dir.join("000000.png"))
            .expect("png");
        let est = |pose: ModelToCamera| BopEstimate {
            scene_id: 1,
            im_id: 0,
            obj_id: 1,
            score: 1.0,
            pose,
            time: -1.0,
        };
        let p = Params::default();
        let out = score(&data, &[est(gt)], &p, true).expect("ok");
        assert_eq!(out.vsd_skipped, None);
        assert_eq!(out.ar, Some(1.0));
        let behind = ModelToCamera::new(
            gt.cam_r_model,
            gt.cam_t_model + Vector3::new(0.0, 0.0, 0.03),
        );
        let out = score(&data, &[est(behind)], &p, true).expect("ok");
        let v = out.vsd.as_ref().expect("vsd").ar;
        assert!(v < 1.0 && out.mssd.ar < 1.0, "{v} {}", out.mssd.ar);
        assert!(out.ar.expect("ar") < 1.0);
        // Without VSD: skipped, MSSD / MSPD still there.
        let out = score(&data, &[est(gt)], &p, false).expect("ok");
        assert_eq!((out.mssd.ar, out.mspd.ar, out.ar), (1.0, 1.0, None));
        // Without the depth file: VSD skipped with the path, MSSD / MSPD still there.
        std::fs::remove_file(depth_dir.join("000000.png")).expect("rm");
        let out = score(&data, &[est(gt)], &p, true).expect("ok");
        let why = out.vsd_skipped.as_deref().expect("skipped");
        assert!(
            why.contains("no test depth") && why.contains("test/000001/depth/000000.png"),
            "{why}"
        );
        assert_eq!((out.mssd.ar, out.mspd.ar, out.ar), (1.0, 1.0, None));
        let md = markdown(&out);
        assert!(md.contains("| ALL | 1 | - | 1.0000 | 1.0000 | - |"), "{md}");
        // A mesh without triangles cannot be rendered: VSD skipped, naming the object.
        if let Some(o) = data.objects.get_mut(&1) {
            o.faces.clear();
        }
        let out = score(&data, &[est(gt)], &p, true).expect("ok");
        let why = out.vsd_skipped.as_deref().expect("skipped");
        assert!(why.contains("objects [1] have no triangles"), "{why}");
    }
}
