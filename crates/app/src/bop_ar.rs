//! The BOP Challenge 2019 score of `bipose eval`: AR = mean(AR_VSD, AR_MSSD, AR_MSPD), computed
//! by [`bipose_metrics::bop19`] with the two adapters VSD needs.
//!
//! - [`MeshDepthRenderer`]: the synthetic generator's CPU z-buffer
//!   ([`bipose_synth::raster::rasterize_depth_region`]) as a [`DepthRenderer`]. It renders the
//!   `models_eval/` meshes (bop_toolkit's `model_type = "eval"`; `models/` for a dataset without
//!   `models_eval/`, see [`bipose_metrics::bop19::dataset::eval_models_dir`]) in millimetres,
//!   and only the requested pixel region (the projected bounding box + margin), so a VSD
//!   render costs the object's pixels, not the image's. Each mesh is read once, when
//!   the dataset is read, and shared read-only by the rayon workers.
//! - [`DatasetDepth`]: the test depth images `SPLIT/SCENE/depth/IMAGE.png` × the image's
//!   `depth_scale` (`scene_camera.json`) in mm, as a [`TestDepth`]; a missing file is
//!   `Ok(None)`, which makes the evaluation skip VSD and say why.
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
use bipose_data::frame::load_depth_mm;
use bipose_data::mesh::ply::read_ply;
use bipose_data::Mesh;
use bipose_geom::{CameraIntrinsics, ModelToCamera};
use bipose_metrics::bop19::{
    evaluate, Bop19Data, DepthMap, DepthRenderer, MetricOutcome, Outcome, Params, PixelRegion,
    RenderError, TestDepth, VsdInputs,
};
use bipose_metrics::csv::BopEstimate;
use bipose_synth::raster::{rasterize_depth_region, PixelCentre};
use std::collections::BTreeMap;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};

/// Near plane of the VSD renders, mm: triangles with a vertex closer are culled (BOP test
/// poses are hundreds of mm away).
pub const NEAR_MM: f64 = 1.0;

/// An AR or recall value as `bipose eval` prints it (4 decimals; `-` for none).
pub fn fmt_ar(v: Option<f64>) -> String {
    v.map_or_else(|| "-".to_string(), |x| format!("{x:.4}"))
}

/// The evaluation meshes by object id, in mm (positions and triangles of the PLY files).
pub type EvalMeshes = BTreeMap<u32, Mesh>;

/// Renders depth (mm) of the evaluation meshes with the CPU rasteriser (see the module doc).
pub struct MeshDepthRenderer<'a> {
    meshes: &'a EvalMeshes,
}

impl<'a> MeshDepthRenderer<'a> {
    /// A renderer over `meshes` (mm).
    pub fn new(meshes: &'a EvalMeshes) -> Self {
        Self { meshes }
    }
}

impl DepthRenderer for MeshDepthRenderer<'_> {
    fn render_depth(
        &self,
        obj_id: u32,
        pose: &ModelToCamera,
        camera: &CameraIntrinsics,
        region: PixelRegion,
    ) -> Result<DepthMap, RenderError> {
        let mesh = self
            .meshes
            .get(&obj_id)
            .ok_or_else(|| format!("object {obj_id}: no evaluation mesh was loaded"))?;
        if !region.fits(camera.width, camera.height) {
            return Err(format!(
                "region {region:?} is not inside the {}×{} image",
                camera.width, camera.height
            )
            .into());
        }
        // The mesh is in mm: the pose's translation (m) goes to mm as well.
        let pose_mm = ModelToCamera::new(pose.cam_r_model, pose.cam_t_model * 1000.0);
        let depth = rasterize_depth_region(
            camera,
            mesh,
            &pose_mm,
            (
                region.x0 as usize,
                region.y0 as usize,
                region.width as usize,
                region.height as usize,
            ),
            NEAR_MM,
            // bop_toolkit's VSD renders with OpenGL's half-integer pixel centres; so does this,
            // so that AR_VSD equals the toolkit's.
            PixelCentre::HalfInteger,
        );
        Ok(DepthMap::new(region, depth)?)
    }
}

/// The test depth images of a BOP split (see the module doc).
pub struct DatasetDepth<'a> {
    root: PathBuf,
    split: String,
    data: &'a Bop19Data,
    first_missing: std::sync::Mutex<Option<PathBuf>>,
}

impl<'a> DatasetDepth<'a> {
    /// Depth of `root/split`, scaled by the `depth_scale` of `data`'s images.
    pub fn new(root: &Path, split: &str, data: &'a Bop19Data) -> Self {
        Self {
            root: root.to_path_buf(),
            split: split.to_string(),
            data,
            first_missing: std::sync::Mutex::new(None),
        }
    }

    /// The first depth image that was asked for and not found.
    pub fn first_missing(&self) -> Option<PathBuf> {
        self.first_missing
            .lock()
            .unwrap_or_else(|p| p.into_inner())
            .clone()
    }

    /// `ROOT/SPLIT/SSSSSS/depth/IIIIII.png`.
    pub fn path(&self, scene_id: u32, im_id: u32) -> PathBuf {
        self.root
            .join(&self.split)
            .join(format!("{scene_id:06}"))
            .join("depth")
            .join(format!("{im_id:06}.png"))
    }
}

impl TestDepth for DatasetDepth<'_> {
    fn test_depth(&self, scene_id: u32, im_id: u32) -> Result<Option<DepthMap>, RenderError> {
        let path = self.path(scene_id, im_id);
        if !path.is_file() {
            self.first_missing
                .lock()
                .unwrap_or_else(|p| p.into_inner())
                .get_or_insert(path);
            return Ok(None);
        }
        let scale = self
            .data
            .images
            .get(&(scene_id, im_id))
            .map_or(1.0, |im| im.depth_scale);
        let (depth, w, h) = load_depth_mm(&path, scale)?;
        Ok(Some(DepthMap::full(w, h, depth)?))
    }
}

/// Reads what the BOP19 evaluation needs from `root` (targets, GT, cameras, models) and the
/// evaluation meshes, each PLY once.
pub fn read_bop19(root: &Path, split: &str) -> AppResult<(Bop19Data, EvalMeshes)> {
    let mut meshes = EvalMeshes::new();
    let data = Bop19Data::read(root, split, |obj_id, path| {
        let ply = read_ply(path).map_err(|e| e.to_string())?;
        let points = ply.positions.clone();
        meshes.insert(
            obj_id,
            Mesh {
                positions: ply.positions,
                faces: ply.faces,
                ..Mesh::default()
            },
        );
        Ok(points)
    })?;
    Ok((data, meshes))
}

/// Scores `estimates` on `data` (BOP19 with `params`). VSD is computed when `with_vsd`, every
/// mesh has triangles and the split has depth images; otherwise the outcome's `vsd_skipped`
/// says why and MSSD / MSPD are still there.
pub fn score(
    data: &Bop19Data,
    meshes: &EvalMeshes,
    root: &Path,
    split: &str,
    estimates: &[BopEstimate],
    params: &Params,
    with_vsd: bool,
) -> AppResult<Outcome> {
    let renderer = MeshDepthRenderer::new(meshes);
    let depth = DatasetDepth::new(root, split, data);
    let flat: Vec<u32> = meshes
        .iter()
        .filter(|(_, m)| m.faces.is_empty())
        .map(|(&o, _)| o)
        .collect();
    let vsd = (with_vsd && flat.is_empty()).then_some(VsdInputs {
        renderer: &renderer,
        depth: &depth,
    });
    let mut out = evaluate(data, estimates, params, vsd)?;
    if !flat.is_empty() && with_vsd {
        out.vsd_skipped = Some(format!(
            "the evaluation meshes of objects {flat:?} have no triangles (VSD renders them)"
        ));
    } else if let Some(reason) = &out.vsd_skipped {
        if let (true, Some(p)) = (reason.starts_with("no test depth"), depth.first_missing()) {
            out.vsd_skipped = Some(format!("{reason} (expected {})", p.display()));
        }
    }
    Ok(out)
}

/// Reads the dataset at `root` and scores `estimates` with BOP19 `params` (VSD when the split
/// has depth images): see the module doc.
pub fn bop_ar(
    root: &Path,
    split: &str,
    estimates: &[BopEstimate],
    params: &Params,
) -> AppResult<Outcome> {
    let (data, meshes) = read_bop19(root, split)?;
    score(&data, &meshes, root, split, estimates, params, true)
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
    use bipose_geom::symmetry::Symmetries;
    use bipose_metrics::bop19::{EvalObject, GtInstanceMm, ImageGt, PoseMm, Target};
    use nalgebra::{Matrix3, Vector3};

    /// A 40 mm cube (12 triangles) centred at the origin.
    fn cube() -> Mesh {
        let h = 20.0;
        let positions: Vec<Vector3<f64>> = (0..8)
            .map(|c| {
                let s = |b: usize| if c >> b & 1 == 1 { h } else { -h };
                Vector3::new(s(0), s(1), s(2))
            })
            .collect();
        let quads = [
            [0, 1, 3, 2],
            [4, 6, 7, 5],
            [0, 4, 5, 1],
            [2, 3, 7, 6],
            [0, 2, 6, 4],
            [1, 5, 7, 3],
        ];
        let faces = quads
            .iter()
            .flat_map(|q| [[q[0], q[1], q[2]], [q[0], q[2], q[3]]])
            .collect();
        Mesh {
            positions,
            faces,
            ..Mesh::default()
        }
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

    #[test]
    fn renders_the_front_face_in_mm_inside_the_region() {
        let meshes = EvalMeshes::from([(1, cube())]);
        let r = MeshDepthRenderer::new(&meshes);
        let pose = ModelToCamera::new(Matrix3::identity(), Vector3::new(0.0, 0.0, 0.5));
        let region = PixelRegion {
            x0: 50,
            y0: 30,
            width: 60,
            height: 60,
        };
        let d = r
            .render_depth(1, &pose, &camera(), region)
            .expect("renders");
        assert_eq!(d.region, region);
        // The front face z = 500 − 20 mm covers |x − 80.3| ≤ 500·20/480 ≈ 20.8 px. Pixel i is
        // sampled at its centre i + ½ (bop_toolkit's OpenGL convention): columns 59..=100
        // (i + ½ ∈ [59.47, 101.13]), rows likewise; integer centres would give 60..=101. The
        // side faces are seen from inside their planes (hidden).
        assert!((d.at(80, 60) - 480.0).abs() < 1e-3, "{}", d.at(80, 60));
        assert_eq!(d.at(58, 60), 0.0);
        assert!(d.at(59, 60) > 0.0);
        assert!(d.at(100, 60) > 0.0);
        assert_eq!(d.at(101, 60), 0.0);
        assert_eq!(d.at(10, 10), 0.0, "outside the region");
        let covered = d.depth_mm.iter().filter(|&&z| z > 0.0).count();
        assert_eq!(covered, 42 * 42);
        assert!(r.render_depth(2, &pose, &camera(), region).is_err());
        let outside = PixelRegion {
            x0: 150,
            y0: 0,
            width: 20,
            height: 1,
        };
        assert!(r.render_depth(1, &pose, &camera(), outside).is_err());
    }

    /// The adapters through the evaluation: the GT scores 1 on all three errors, a pose 30 mm
    /// behind it fails the tight thresholds.
    #[test]
    fn gt_scores_one_and_a_shift_along_the_axis_less() {
        let dir = std::env::temp_dir().join(format!("bipose-bop-ar-{}", std::process::id()));
        let depth_dir = dir.join("test/000001/depth");
        std::fs::create_dir_all(&depth_dir).expect("dir");
        let cam = camera();
        let gt = PoseMm::new(Matrix3::identity(), Vector3::new(5.0, -3.0, 500.0));
        let meshes = EvalMeshes::from([(1, cube())]);
        let r = MeshDepthRenderer::new(&meshes);
        let full = r
            .render_depth(1, &gt.to_pose(), &cam, PixelRegion::full(160, 120))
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
        let k = Matrix3::new(cam.fx, 0.0, cam.cx, 0.0, cam.fy, cam.cy, 0.0, 0.0, 1.0);
        let obj = EvalObject::new(1, cube().positions, 69.3, Symmetries::default()).expect("ok");
        let data = Bop19Data {
            name: "cube".into(),
            width: 160,
            height: 120,
            objects: BTreeMap::from([(1, obj)]),
            images: BTreeMap::from([(
                (1, 0),
                ImageGt {
                    scene_id: 1,
                    im_id: 0,
                    k,
                    depth_scale: 0.1,
                    gts: vec![GtInstanceMm {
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
        let est = |p: PoseMm| BopEstimate {
            scene_id: 1,
            im_id: 0,
            obj_id: 1,
            score: 1.0,
            pose: p.to_pose(),
            time: -1.0,
        };
        let p = Params::default();
        let out = score(&data, &meshes, &dir, "test", &[est(gt)], &p, true).expect("ok");
        assert_eq!(out.vsd_skipped, None);
        assert_eq!(out.ar, Some(1.0));
        let behind = PoseMm::new(gt.r, gt.t_mm + Vector3::new(0.0, 0.0, 30.0));
        let out = score(&data, &meshes, &dir, "test", &[est(behind)], &p, true).expect("ok");
        let v = out.vsd.as_ref().expect("vsd").ar;
        assert!(v < 1.0 && out.mssd.ar < 1.0, "{v} {}", out.mssd.ar);
        assert!(out.ar.expect("ar") < 1.0);
        // Without the depth file: VSD skipped with the path, MSSD / MSPD still there.
        std::fs::remove_file(depth_dir.join("000000.png")).expect("rm");
        let out = score(&data, &meshes, &dir, "test", &[est(gt)], &p, true).expect("ok");
        let why = out.vsd_skipped.as_deref().expect("skipped");
        assert!(
            why.contains("no test depth") && why.contains("test/000001/depth/000000.png"),
            "{why}"
        );
        assert_eq!((out.mssd.ar, out.mspd.ar, out.ar), (1.0, 1.0, None));
        let md = markdown(&out);
        assert!(md.contains("| ALL | 1 | - | 1.0000 | 1.0000 | - |"), "{md}");
        let _ = std::fs::remove_dir_all(&dir);
    }
}
