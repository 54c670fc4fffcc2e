//! What a BOP19 pose evaluation takes from a BOP dataset (bop_toolkit `eval_calc_errors.py`
//! and `eval_calc_scores.py` with `model_type = "eval"`), built from what `bipose-data` reads.
//! This module reads no file format itself:
//!
//! | file | read by | used for |
//! |---|---|---|
//! | `camera.json`, `models/models_info.json` | [`BopDataset::open`] | image `width`, `height`; the symmetry cross-check |
//! | `models_eval/models_info.json` | [`bipose_data::bop::read_models_info`] | `diameter` (mm), symmetries |
//! | `models_eval/obj_OBJID.ply` | [`bipose_data::mesh::ply::read_ply`] | the evaluation vertices and triangles (mm) |
//! | `models/…` | instead of `models_eval/` when that has no `models_info.json` ([`eval_models_dir`]) | |
//! | `test_targets_bop19.json` | [`BopDataset::test_targets`] | `scene_id`, `im_id`, `obj_id`, `inst_count` |
//! | `SPLIT/SCENE/scene_{gt,gt_info,camera}.json` | [`BopDataset::scene`] | GT poses ([`ModelToCamera`]), `visib_fract`, `cam_K`, `depth_scale` |
//! | `SPLIT/SCENE/depth/IMID.png` | [`BopTestDepth`] ([`load_depth_mm`]) | VSD's test depth |
//!
//! Only the scenes of the target images are read. What this module checks is what the
//! files must agree on for BOP19 (a target's image and object exist, no duplicate target,
//! finite evaluation vertices): a [`MetricsError::Dataset`] naming the file and field; a
//! file that does not read is `bipose-data`'s error ([`MetricsError::Data`]).
//!
//! [`evaluate_dataset`] scores estimates on a [`Bop19Data`] with its [`BopTestDepth`] and the
//! caller's [`DepthRenderer`] (bipose's: `bipose_synth::vsd::MeshDepthRenderer`).

use super::evaluate::{evaluate, Outcome, Params, VsdInputs};
use super::vsd::{DepthMap, DepthRenderer, RenderError, TestDepth};
use crate::csv::BopEstimate;
use crate::error::{MetricsError, Result};
use bipose_data::bop::{known_symmetric_ids, read_models_info, BopDataset};
use bipose_data::frame::load_depth_mm;
use bipose_data::mesh::ply::read_ply;
use bipose_geom::symmetry::Symmetries;
use bipose_geom::ModelToCamera;
use nalgebra::{Matrix3, Vector3};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::sync::Mutex;

pub use bipose_data::bop::json::TestTargetJson as Target;
pub use bipose_data::bop::TARGETS_BOP19;

/// One object: evaluation vertices and triangles, diameter and symmetries, in mm.
#[derive(Debug, Clone, PartialEq)]
pub struct EvalObject {
    /// BOP object id.
    pub obj_id: u32,
    /// `models_eval` vertices, mm, model frame.
    pub points_mm: Vec<Vector3<f64>>,
    /// `models_eval` triangles (indices into `points_mm`); empty for a point set, which
    /// VSD cannot render.
    pub faces: Vec<[u32; 3]>,
    /// `diameter` of `models_info.json`, mm.
    pub diameter_mm: f64,
    /// Discrete and continuous symmetries (empty for none).
    pub symmetries: Symmetries,
}

impl EvalObject {
    /// Checks a non-empty, finite point set and a positive finite diameter; no triangles
    /// (see [`EvalObject::with_faces`]).
    pub fn new(
        obj_id: u32,
        points_mm: Vec<Vector3<f64>>,
        diameter_mm: f64,
        symmetries: Symmetries,
    ) -> Result<Self> {
        let what = || format!("object {obj_id}");
        if points_mm.is_empty() {
            return Err(MetricsError::Input {
                what: what(),
                detail: "no evaluation points".into(),
            });
        }
        if let Some((i, p)) = points_mm
            .iter()
            .enumerate()
            .find(|(_, p)| !p.iter().all(|v| v.is_finite()))
        {
            return Err(MetricsError::Input {
                what: what(),
                detail: format!("point {i} is not finite: {:?}", p.as_slice()),
            });
        }
        if !(diameter_mm.is_finite() && diameter_mm > 0.0) {
            return Err(MetricsError::Input {
                what: what(),
                detail: format!("diameter {diameter_mm} mm; expected a positive number"),
            });
        }
        Ok(Self {
            obj_id,
            points_mm,
            faces: Vec::new(),
            diameter_mm,
            symmetries,
        })
    }

    /// With the mesh's triangles; every index must address a point.
    pub fn with_faces(mut self, faces: Vec<[u32; 3]>) -> Result<Self> {
        let n = self.points_mm.len();
        if let Some((i, f)) = faces
            .iter()
            .enumerate()
            .find(|(_, f)| f.iter().any(|&v| v as usize >= n))
        {
            return Err(MetricsError::Input {
                what: format!("object {}", self.obj_id),
                detail: format!("triangle {i} {f:?} indexes past the {n} points"),
            });
        }
        self.faces = faces;
        Ok(self)
    }
}

/// One GT instance of a target image, in `scene_gt.json` order.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ImageGtInstance {
    /// BOP object id.
    pub obj_id: u32,
    /// The GT pose ([`bipose_data::BopScene::pose`]: `cam_t_m2c / 1000`, metres).
    pub pose: ModelToCamera,
    /// `visib_fract` of `scene_gt_info.json`.
    pub visib_fract: f64,
}

/// The GT and camera of one test image.
#[derive(Debug, Clone, PartialEq)]
pub struct ImageGt {
    /// BOP scene id.
    pub scene_id: u32,
    /// BOP image id.
    pub im_id: u32,
    /// `cam_K` (3×3).
    pub k: Matrix3<f64>,
    /// `depth_scale` (depth PNG value × scale = mm).
    pub depth_scale: f64,
    /// Where its depth image is ([`BopDataset::depth_path`]); it need not exist (the LM-O
    /// sample has none), [`BopTestDepth`] then says so.
    pub depth_path: PathBuf,
    /// All GT instances of the image, in file order (indices are bop_toolkit's `gt_id`).
    pub gts: Vec<ImageGtInstance>,
}

/// Everything the evaluation needs from a dataset.
#[derive(Debug, Clone, PartialEq)]
pub struct Bop19Data {
    /// Dataset name ([`BopDataset::name`]: the root folder's name, e.g. `lmo`).
    pub name: String,
    /// Image width, px (`camera.json`).
    pub width: u32,
    /// Image height, px.
    pub height: u32,
    /// Objects by id (all of the evaluation `models_info.json`).
    pub objects: BTreeMap<u32, EvalObject>,
    /// The target images by `(scene_id, im_id)`.
    pub images: BTreeMap<(u32, u32), ImageGt>,
    /// The targets, in file order.
    pub targets: Vec<Target>,
    /// Doubts about the inputs that do not stop the evaluation (copied to the outcome),
    /// e.g. symmetries in `models/models_info.json` that `models_eval/` lacks.
    pub warnings: Vec<String>,
}

fn dataset_err(path: &Path, field: impl Into<String>, detail: impl Into<String>) -> MetricsError {
    MetricsError::Dataset {
        path: path.to_path_buf(),
        field: field.into(),
        detail: detail.into(),
    }
}

/// The folder of the evaluation meshes and their `models_info.json`: `ROOT/models_eval`
/// (bop_toolkit's `model_type = "eval"`), or `ROOT/models` when the dataset has no
/// `models_eval/models_info.json` (bipose synth writes `models/` only; the evaluation then
/// says so in [`Bop19Data::warnings`]).
pub fn eval_models_dir(root: &Path) -> PathBuf {
    let eval = root.join("models_eval");
    if !eval.join("models_info.json").is_file()
        && root.join("models").join("models_info.json").is_file()
    {
        return root.join("models");
    }
    eval
}

/// Duplicate `(scene_id, im_id, obj_id)` targets are errors.
fn check_targets(path: &Path, targets: &[Target]) -> Result<()> {
    let mut seen = BTreeMap::new();
    for (i, t) in targets.iter().enumerate() {
        if let Some(j) = seen.insert((t.scene_id, t.im_id, t.obj_id), i) {
            return Err(dataset_err(
                path,
                format!("[{i}]"),
                format!(
                    "duplicate target (scene {}, im {}, obj {}), first at [{j}]",
                    t.scene_id, t.im_id, t.obj_id
                ),
            ));
        }
    }
    Ok(())
}

/// Warnings about the symmetry information of `objects` (see [`Bop19Data::warnings`]):
/// `models/models_info.json` against the evaluation one, and bop_toolkit's list of the
/// known datasets ([`known_symmetric_ids`]) against both.
fn symmetry_warnings(ds: &BopDataset, objects: &BTreeMap<u32, EvalObject>) -> Vec<String> {
    let mut out = Vec::new();
    let models_info = ds.root().join("models").join("models_info.json");
    for (id, info) in ds.models_info() {
        if let Some(o) = objects.get(id) {
            let (listed, eval) = (info.symmetries.is_symmetric(), o.symmetries.is_symmetric());
            if listed != eval {
                out.push(format!(
                    "object {id}: {} {} symmetries but models_eval/models_info.json {}; \
                     evaluated with the models_eval entry (as bop_toolkit)",
                    models_info.display(),
                    if listed { "lists" } else { "has no" },
                    if eval { "lists some" } else { "has none" },
                ));
            }
        }
    }
    let name = ds.name();
    if let Some(known) = known_symmetric_ids(name) {
        let have: Vec<u32> = objects
            .values()
            .filter(|o| o.symmetries.is_symmetric())
            .map(|o| o.obj_id)
            .collect();
        if have != known {
            out.push(format!(
                "dataset {name}: bop_toolkit's symmetric objects are {known:?}, \
                 models_eval/models_info.json gives symmetries to {have:?}"
            ));
        }
    }
    out
}

/// The evaluation objects of [`eval_models_dir`]: its `models_info.json` and one PLY each.
fn read_objects(models_dir: &Path) -> Result<BTreeMap<u32, EvalObject>> {
    let info_path = models_dir.join("models_info.json");
    let mut objects = BTreeMap::new();
    for (obj_id, info) in read_models_info(&info_path)? {
        let ply_path = models_dir.join(format!("obj_{obj_id:06}.ply"));
        let ply = read_ply(&ply_path)?;
        let object = EvalObject::new(obj_id, ply.positions, info.raw.diameter, info.symmetries)
            .and_then(|o| o.with_faces(ply.faces))
            .map_err(|e| dataset_err(&ply_path, "vertex", e.to_string()))?;
        objects.insert(obj_id, object);
    }
    Ok(objects)
}

impl Bop19Data {
    /// Opens the BOP dataset at `root` ([`BopDataset::open`]) and reads split `split`
    /// (`test` for BOP19) with its BOP19 targets: see [`Bop19Data::from_dataset`].
    pub fn read(root: &Path, split: &str) -> Result<Self> {
        Self::from_dataset(&BopDataset::open(root)?, split)
    }

    /// The evaluation's view of `ds`: the evaluation objects, the targets, and the GT and
    /// camera of every target image of `split` (see the module docs).
    pub fn from_dataset(ds: &BopDataset, split: &str) -> Result<Self> {
        let root = ds.root();
        let models_dir = eval_models_dir(root);
        let objects = read_objects(&models_dir)?;
        let info_path = models_dir.join("models_info.json");
        let targets_path = root.join(TARGETS_BOP19);
        let targets = ds.test_targets()?.ok_or_else(|| {
            MetricsError::Data(bipose_data::DataError::Missing {
                path: targets_path.clone(),
                what: "BOP19 targets".into(),
            })
        })?;
        check_targets(&targets_path, &targets)?;
        for (i, t) in targets.iter().enumerate() {
            if !objects.contains_key(&t.obj_id) {
                return Err(dataset_err(
                    &targets_path,
                    format!("[{i}].obj_id"),
                    format!("object {} is not in {}", t.obj_id, info_path.display()),
                ));
            }
        }
        let mut wanted: BTreeMap<u32, Vec<u32>> = BTreeMap::new();
        for t in &targets {
            let ims = wanted.entry(t.scene_id).or_default();
            if !ims.contains(&t.im_id) {
                ims.push(t.im_id);
            }
        }
        let mut images = BTreeMap::new();
        for (&scene_id, ims) in &wanted {
            let scene = ds.scene(split, scene_id)?;
            let missing = |file: &str, im_id: u32| {
                dataset_err(
                    &scene.dir.join(file),
                    format!("\"{im_id}\""),
                    "no entry for this target image",
                )
            };
            for &im_id in ims {
                let gt = scene
                    .gt
                    .get(&im_id)
                    .ok_or_else(|| missing("scene_gt.json", im_id))?;
                // `BopScene::read` checked that it is parallel to `scene_gt.json`.
                let info = scene
                    .gt_info
                    .get(&im_id)
                    .ok_or_else(|| missing("scene_gt_info.json", im_id))?;
                let cam = scene
                    .camera
                    .get(&im_id)
                    .ok_or_else(|| missing("scene_camera.json", im_id))?;
                let gts = gt
                    .iter()
                    .zip(info)
                    .map(|(e, vi)| ImageGtInstance {
                        obj_id: e.obj_id,
                        pose: ModelToCamera::from_bop_mm(&e.cam_R_m2c, &e.cam_t_m2c),
                        visib_fract: vi.visib_fract,
                    })
                    .collect();
                images.insert(
                    (scene_id, im_id),
                    ImageGt {
                        scene_id,
                        im_id,
                        k: Matrix3::from_row_slice(&cam.cam_K),
                        depth_scale: cam.depth_scale,
                        depth_path: ds.depth_path(split, scene_id, im_id),
                        gts,
                    },
                );
            }
        }
        let mut warnings = Vec::new();
        if !models_dir.ends_with("models_eval") {
            warnings.push(format!(
                "{} has no models_eval/models_info.json: evaluated with the meshes of {} \
                 (bop_toolkit reads models_eval/)",
                root.display(),
                models_dir.display()
            ));
        }
        warnings.extend(symmetry_warnings(ds, &objects));
        Ok(Self {
            name: ds.name().to_string(),
            width: ds.camera().width,
            height: ds.camera().height,
            objects,
            images,
            targets,
            warnings,
        })
    }

    /// Object ids whose symmetry set is not just the identity.
    pub fn symmetric_objects(&self) -> Vec<u32> {
        self.objects
            .values()
            .filter(|o| o.symmetries.is_symmetric())
            .map(|o| o.obj_id)
            .collect()
    }
}

/// The test depth images of a [`Bop19Data`] as VSD's [`TestDepth`]: [`ImageGt::depth_path`]
/// × the image's `depth_scale`, in mm. A missing file is `Ok(None)`, which makes the
/// evaluation skip VSD and say why.
pub struct BopTestDepth<'a> {
    data: &'a Bop19Data,
    /// The smallest `(scene_id, im_id)` asked for whose file is missing, and its path.
    first_missing: Mutex<Option<((u32, u32), PathBuf)>>,
}

impl<'a> BopTestDepth<'a> {
    /// The depth images of `data`'s target images.
    pub fn new(data: &'a Bop19Data) -> Self {
        Self {
            data,
            first_missing: Mutex::new(None),
        }
    }

    /// The depth file of the first (by scene, then image) image that was asked for and not
    /// found: the image the evaluation's `vsd_skipped` names.
    pub fn first_missing(&self) -> Option<PathBuf> {
        self.first_missing
            .lock()
            .unwrap_or_else(|p| p.into_inner())
            .as_ref()
            .map(|(_, p)| p.clone())
    }
}

impl TestDepth for BopTestDepth<'_> {
    fn test_depth(
        &self,
        scene_id: u32,
        im_id: u32,
    ) -> std::result::Result<Option<DepthMap>, RenderError> {
        let im = self
            .data
            .images
            .get(&(scene_id, im_id))
            .ok_or_else(|| format!("scene {scene_id} image {im_id} is not a target image"))?;
        if !im.depth_path.is_file() {
            let mut first = self.first_missing.lock().unwrap_or_else(|p| p.into_inner());
            if first.as_ref().is_none_or(|(k, _)| (scene_id, im_id) < *k) {
                *first = Some(((scene_id, im_id), im.depth_path.clone()));
            }
            return Ok(None);
        }
        let (depth, w, h) = load_depth_mm(&im.depth_path, im.depth_scale)?;
        Ok(Some(DepthMap::full(w, h, depth)?))
    }
}

/// Scores `estimates` on `data` with BOP19 `params` ([`evaluate()`]), VSD with `renderer` and
/// the dataset's depth images ([`BopTestDepth`]). Without a renderer, when an evaluation mesh
/// has no triangles, or when a target image has no depth file, the outcome has MSSD and MSPD
/// only and `vsd_skipped` says why (with the missing file's path).
pub fn evaluate_dataset(
    data: &Bop19Data,
    estimates: &[BopEstimate],
    params: &Params,
    renderer: Option<&dyn DepthRenderer>,
) -> Result<Outcome> {
    let depth = BopTestDepth::new(data);
    let flat: Vec<u32> = data
        .objects
        .values()
        .filter(|o| o.faces.is_empty())
        .map(|o| o.obj_id)
        .collect();
    let vsd = renderer
        .filter(|_| flat.is_empty())
        .map(|renderer| VsdInputs {
            renderer,
            depth: &depth,
        });
    let mut out = evaluate(data, estimates, params, vsd)?;
    if renderer.is_some() && !flat.is_empty() {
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

#[cfg(test)]
mod tests {
    use super::*;

    fn temp_dir(tag: &str) -> PathBuf {
        let d = std::env::temp_dir().join(format!("bipose-bop19-{tag}-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&d);
        std::fs::create_dir_all(d.join("models_eval")).expect("dir");
        std::fs::create_dir_all(d.join("models")).expect("dir");
        std::fs::create_dir_all(d.join("test/000001")).expect("dir");
        d
    }

    fn write(d: &Path, rel: &str, text: &str) {
        std::fs::write(d.join(rel), text).expect("write");
    }

    /// A `models_info.json` entry for object 3 with `extra` keys (e.g. symmetries).
    fn info(extra: &str) -> String {
        format!(
            r#"{{"3": {{"diameter": 50.0, "min_x": -1, "min_y": -1, "min_z": -1,
                "size_x": 2, "size_y": 2, "size_z": 2{extra}}}}}"#
        )
    }

    const PLY: &str = "ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\n\
                       property float y\nproperty float z\nelement face 1\n\
                       property list uchar int vertex_indices\nend_header\n\
                       1 2 3\n-1 0 0\n0 -1 0\n3 0 1 2\n";

    /// One object (3), one target image (scene 1, image 0), models_info in both folders.
    fn tiny(d: &Path, eval_info: &str) {
        write(
            d,
            "camera.json",
            r#"{"width": 640, "height": 480, "fx": 500, "fy": 500, "cx": 320, "cy": 240,
                "depth_scale": 1.0}"#,
        );
        write(d, "models/models_info.json", &info(""));
        write(d, "models_eval/models_info.json", eval_info);
        write(d, "models/obj_000003.ply", PLY);
        write(d, "models_eval/obj_000003.ply", PLY);
        write(
            d,
            TARGETS_BOP19,
            r#"[{"scene_id": 1, "im_id": 0, "obj_id": 3, "inst_count": 1}]"#,
        );
        write(
            d,
            "test/000001/scene_gt.json",
            r#"{"0": [{"cam_R_m2c": [1,0,0,0,1,0,0,0,1], "cam_t_m2c": [0,0,800], "obj_id": 3}]}"#,
        );
        write(
            d,
            "test/000001/scene_gt_info.json",
            r#"{"0": [{"bbox_obj": [0,0,1,1], "bbox_visib": [0,0,1,1], "px_count_all": 1,
                "px_count_valid": 1, "px_count_visib": 1, "visib_fract": 0.5}]}"#,
        );
        write(
            d,
            "test/000001/scene_camera.json",
            r#"{"0": {"cam_K": [500,0,320,0,500,240,0,0,1], "depth_scale": 0.1}}"#,
        );
    }

    /// A dataset with `models/` only (bipose synth output) is read from `models/`, with a
    /// warning; `models_eval/` wins when both exist.
    #[test]
    fn models_dir_falls_back_to_models_with_a_warning() {
        let d = temp_dir("models-only");
        tiny(&d, &info(""));
        std::fs::remove_dir_all(d.join("models_eval")).expect("rm");
        assert_eq!(eval_models_dir(&d), d.join("models"));
        let data = Bop19Data::read(&d, "test").expect("valid");
        assert_eq!(data.objects[&3].points_mm[0], Vector3::new(1.0, 2.0, 3.0));
        assert_eq!(data.objects[&3].faces, vec![[0, 1, 2]]);
        assert_eq!(data.warnings.len(), 1, "{:?}", data.warnings);
        assert!(
            data.warnings[0].contains("no models_eval"),
            "{:?}",
            data.warnings
        );
        std::fs::create_dir_all(d.join("models_eval")).expect("dir");
        write(&d, "models_eval/models_info.json", &info(""));
        assert_eq!(eval_models_dir(&d), d.join("models_eval"));
        let _ = std::fs::remove_dir_all(&d);
    }

    #[test]
    fn reads_a_tiny_dataset_and_names_bad_fields() {
        let d = temp_dir("ok");
        let cont = r#", "symmetries_continuous": [{"axis": [0,0,1], "offset": [0,0,0]}]"#;
        tiny(&d, &info(cont));
        write(&d, "models/models_info.json", &info(cont));
        let data = Bop19Data::read(&d, "test").expect("valid");
        assert_eq!((data.width, data.height), (640, 480));
        assert_eq!(data.symmetric_objects(), vec![3]);
        let im = &data.images[&(1, 0)];
        assert_eq!(im.gts.len(), 1);
        assert_eq!(im.gts[0].pose.cam_t_model.z, 0.8);
        assert_eq!(im.gts[0].visib_fract, 0.5);
        assert_eq!(im.depth_scale, 0.1);
        assert_eq!(im.depth_path, d.join("test/000001/depth/000000.png"));
        assert_eq!(data.objects[&3].diameter_mm, 50.0);
        assert!(data.warnings.is_empty(), "{:?}", data.warnings);
        // models/models_info.json without the symmetry: flagged, models_eval's is used.
        write(&d, "models/models_info.json", &info(""));
        let data = Bop19Data::read(&d, "test").expect("valid");
        assert_eq!(data.symmetric_objects(), vec![3]);
        assert_eq!(data.warnings.len(), 1);
        assert!(data.warnings[0].contains("object 3"), "{:?}", data.warnings);

        // A target object missing from models_info.
        tiny(&d, &info("").replace("\"3\"", "\"4\""));
        write(&d, "models_eval/obj_000004.ply", PLY);
        let e = Bop19Data::read(&d, "test")
            .expect_err("unknown target object")
            .to_string();
        assert!(
            e.contains("[0].obj_id") && e.contains("test_targets_bop19.json"),
            "{e}"
        );
        // A broken PLY: the data crate's error names it.
        tiny(&d, &info(""));
        write(&d, "models_eval/obj_000003.ply", "ply\nformat ascii 1.0\n");
        let e = Bop19Data::read(&d, "test")
            .expect_err("bad PLY")
            .to_string();
        assert!(e.contains("models_eval/obj_000003.ply"), "{e}");
        // A duplicate target.
        tiny(&d, &info(""));
        write(
            &d,
            TARGETS_BOP19,
            r#"[{"scene_id": 1, "im_id": 0, "obj_id": 3, "inst_count": 1},
                {"scene_id": 1, "im_id": 0, "obj_id": 3, "inst_count": 2}]"#,
        );
        let e = Bop19Data::read(&d, "test").expect_err("duplicate");
        assert!(
            matches!(&e, MetricsError::Dataset { field, .. } if field == "[1]"),
            "{e}"
        );
        // A target image that scene_gt.json lacks.
        tiny(&d, &info(""));
        write(
            &d,
            TARGETS_BOP19,
            r#"[{"scene_id": 1, "im_id": 5, "obj_id": 3, "inst_count": 1}]"#,
        );
        let e = Bop19Data::read(&d, "test")
            .expect_err("no GT image")
            .to_string();
        assert!(e.contains("scene_gt.json") && e.contains("\"5\""), "{e}");
        // No targets file.
        tiny(&d, &info(""));
        std::fs::remove_file(d.join(TARGETS_BOP19)).expect("rm");
        assert!(matches!(
            Bop19Data::read(&d, "test"),
            Err(MetricsError::Data(_))
        ));
        std::fs::remove_dir_all(&d).expect("cleanup");
    }

    /// Depth that is not there: `Ok(None)`, the smallest missing image remembered.
    #[test]
    fn test_depth_remembers_the_first_missing_image() {
        let d = temp_dir("depth");
        tiny(&d, &info(""));
        let mut data = Bop19Data::read(&d, "test").expect("valid");
        let mut other = data.images[&(1, 0)].clone();
        other.im_id = 7;
        other.depth_path = d.join("test/000001/depth/000007.png");
        data.images.insert((1, 7), other);
        let depth = BopTestDepth::new(&data);
        assert!(depth.test_depth(1, 7).expect("ok").is_none());
        assert!(depth.test_depth(1, 0).expect("ok").is_none());
        assert_eq!(
            depth.first_missing(),
            Some(d.join("test/000001/depth/000000.png"))
        );
        assert!(depth.test_depth(9, 9).is_err());
        let _ = std::fs::remove_dir_all(&d);
    }
}
