//! The BOP dataset files a BOP19 pose evaluation reads (bop_toolkit `eval_calc_errors.py`
//! and `eval_calc_scores.py` with `model_type = "eval"`).
//!
//! Under the dataset root (e.g. `…/lmo`):
//!
//! | file | used for |
//! |---|---|
//! | `camera.json` | image `width`, `height` (MSPD's `640 / width` factor, VSD sizes) |
//! | `models_eval/models_info.json` | `diameter` (mm), `symmetries_discrete`, `symmetries_continuous` |
//! | `models_eval/obj_OBJID.ply` | the evaluation vertices (mm), read by the caller's loader |
//! | `models/…` | instead of `models_eval/` when that has no `models_info.json` ([`eval_models_dir`]) |
//! | `test_targets_bop19.json` | `scene_id`, `im_id`, `obj_id`, `inst_count` |
//! | `SPLIT/SCENE/scene_gt.json` | GT `cam_R_m2c`, `cam_t_m2c` (mm), `obj_id` per image |
//! | `SPLIT/SCENE/scene_gt_info.json` | `visib_fract` per GT instance |
//! | `SPLIT/SCENE/scene_camera.json` | `cam_K` per image, `depth_scale` |
//!
//! Only the scenes and images named by the targets are read. A models_info entry with
//! neither symmetry key is an object without symmetries, as in bop_toolkit. Every
//! problem is a [`MetricsError::Dataset`] naming the file and the field. The PLY reader
//! lives outside this crate: [`Bop19Data::read`] takes a loader closure (bipose's is
//! `bipose_data::mesh::ply::read_ply`).

use super::PoseMm;
use crate::error::{MetricsError, Result};
use bipose_geom::symmetry::Symmetries;
use nalgebra::{Matrix3, Vector3};
use serde::de::DeserializeOwned;
use serde::Deserialize;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

/// The BOP19 targets file name.
pub const TARGETS_BOP19: &str = "test_targets_bop19.json";

/// One object: evaluation vertices, diameter and symmetries, in mm.
#[derive(Debug, Clone, PartialEq)]
pub struct EvalObject {
    /// BOP object id.
    pub obj_id: u32,
    /// `models_eval` vertices, mm, model frame.
    pub points_mm: Vec<Vector3<f64>>,
    /// `diameter` of `models_info.json`, mm.
    pub diameter_mm: f64,
    /// Discrete and continuous symmetries (empty for none).
    pub symmetries: Symmetries,
}

impl EvalObject {
    /// Checks a non-empty, finite point set and a positive finite diameter.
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
            diameter_mm,
            symmetries,
        })
    }
}

/// One GT instance of an image, in file order.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GtInstanceMm {
    /// BOP object id.
    pub obj_id: u32,
    /// The GT pose, t in mm.
    pub pose: PoseMm,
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
    /// `depth_scale` (depth PNG value × scale = mm); 1 when absent.
    pub depth_scale: f64,
    /// All GT instances of the image, in file order (indices are bop_toolkit's `gt_id`).
    pub gts: Vec<GtInstanceMm>,
}

/// One entry of `test_targets_bop19.json`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize, serde::Serialize)]
pub struct Target {
    /// BOP scene id.
    pub scene_id: u32,
    /// BOP image id.
    pub im_id: u32,
    /// BOP object id.
    pub obj_id: u32,
    /// Number of instances of the object to find in the image.
    pub inst_count: u32,
}

/// Everything the evaluation needs from a dataset.
#[derive(Debug, Clone, PartialEq)]
pub struct Bop19Data {
    /// Dataset name (the root folder's name, e.g. `lmo`).
    pub name: String,
    /// Image width, px (`camera.json`).
    pub width: u32,
    /// Image height, px.
    pub height: u32,
    /// Objects by id (all of `models_info.json`).
    pub objects: BTreeMap<u32, EvalObject>,
    /// The target images by `(scene_id, im_id)`.
    pub images: BTreeMap<(u32, u32), ImageGt>,
    /// The targets, in file order.
    pub targets: Vec<Target>,
    /// Doubts about the inputs that do not stop the evaluation (copied to the outcome),
    /// e.g. symmetries in `models/models_info.json` that `models_eval/` lacks.
    pub warnings: Vec<String>,
}

/// Symmetric object ids of known BOP datasets (bop_toolkit `dataset_params`
/// `symmetric_obj_ids`), used only to warn when `models_info.json` disagrees.
pub fn known_symmetric_ids(dataset: &str) -> Option<&'static [u32]> {
    match dataset {
        "lm" => Some(&[3, 7, 10, 11]),
        "lmo" => Some(&[10, 11]),
        "ycbv" => Some(&[1, 13, 14, 16, 18, 19, 20, 21]),
        _ => None,
    }
}

/// Warnings about the symmetry information of `objects` (see [`Bop19Data::warnings`]).
fn symmetry_warnings(root: &Path, name: &str, objects: &BTreeMap<u32, EvalObject>) -> Vec<String> {
    let mut out = Vec::new();
    let models_info = root.join("models").join("models_info.json");
    if models_info.exists() {
        match read_models_info(&models_info) {
            Ok(info) => {
                for (id, (_, sym)) in info {
                    if let Some(o) = objects.get(&id) {
                        if sym.is_symmetric() != o.symmetries.is_symmetric() {
                            out.push(format!(
                                "object {id}: {} {} symmetries but models_eval/models_info.json {}; \
                                 evaluated with the models_eval entry (as bop_toolkit)",
                                models_info.display(),
                                if sym.is_symmetric() { "lists" } else { "has no" },
                                if o.symmetries.is_symmetric() { "lists some" } else { "has none" },
                            ));
                        }
                    }
                }
            }
            Err(e) => out.push(format!("could not cross-check symmetries: {e}")),
        }
    }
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

fn dataset_err(path: &Path, field: impl Into<String>, detail: impl Into<String>) -> MetricsError {
    MetricsError::Dataset {
        path: path.to_path_buf(),
        field: field.into(),
        detail: detail.into(),
    }
}

fn read_json<T: DeserializeOwned>(path: &Path) -> Result<T> {
    let text = std::fs::read_to_string(path).map_err(|source| MetricsError::Io {
        path: PathBuf::from(path),
        source,
    })?;
    serde_json::from_str(&text).map_err(|e| dataset_err(path, "<json>", e.to_string()))
}

fn int_key(path: &Path, key: &str) -> Result<u32> {
    key.parse::<u32>().map_err(|_| {
        dataset_err(
            path,
            format!("key \"{key}\""),
            "expected a non-negative integer id",
        )
    })
}

fn fixed<const N: usize>(path: &Path, field: String, v: &[f64]) -> Result<[f64; N]> {
    if v.len() != N || !v.iter().all(|x| x.is_finite()) {
        return Err(dataset_err(
            path,
            field,
            format!("expected {N} finite numbers, got {v:?}"),
        ));
    }
    let mut out = [0.0; N];
    out.copy_from_slice(v);
    Ok(out)
}

#[derive(Deserialize)]
struct CameraRaw {
    width: u32,
    height: u32,
}

#[derive(Deserialize)]
struct ContinuousRaw {
    axis: Vec<f64>,
    offset: Vec<f64>,
}

#[derive(Deserialize)]
struct ModelInfoRaw {
    diameter: Option<f64>,
    #[serde(default)]
    symmetries_discrete: Option<Vec<Vec<f64>>>,
    #[serde(default)]
    symmetries_continuous: Option<Vec<ContinuousRaw>>,
}

#[derive(Deserialize)]
#[allow(non_snake_case)]
struct GtRaw {
    cam_R_m2c: Vec<f64>,
    cam_t_m2c: Vec<f64>,
    obj_id: u32,
}

#[derive(Deserialize)]
struct GtInfoRaw {
    visib_fract: f64,
}

#[derive(Deserialize)]
#[allow(non_snake_case)]
struct SceneCameraRaw {
    cam_K: Vec<f64>,
    #[serde(default)]
    depth_scale: Option<f64>,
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

/// Reads `models_eval/models_info.json` into diameters (mm) and symmetries.
pub fn read_models_info(path: &Path) -> Result<BTreeMap<u32, (f64, Symmetries)>> {
    let raw: BTreeMap<String, ModelInfoRaw> = read_json(path)?;
    let mut out = BTreeMap::new();
    for (key, m) in raw {
        let obj_id = int_key(path, &key)?;
        let diameter = m.diameter.ok_or_else(|| {
            dataset_err(path, format!("\"{key}\".diameter"), "missing (mm expected)")
        })?;
        if !(diameter.is_finite() && diameter > 0.0) {
            return Err(dataset_err(
                path,
                format!("\"{key}\".diameter"),
                format!("expected a positive number of mm, got {diameter}"),
            ));
        }
        let mut discrete = Vec::new();
        for (i, d) in m.symmetries_discrete.iter().flatten().enumerate() {
            discrete.push(fixed::<16>(
                path,
                format!("\"{key}\".symmetries_discrete[{i}]"),
                d,
            )?);
        }
        let mut continuous = Vec::new();
        for (i, c) in m.symmetries_continuous.iter().flatten().enumerate() {
            let field = |f: &str| format!("\"{key}\".symmetries_continuous[{i}].{f}");
            continuous.push((
                fixed::<3>(path, field("axis"), &c.axis)?,
                fixed::<3>(path, field("offset"), &c.offset)?,
            ));
        }
        let symmetries = Symmetries::from_bop(&discrete, &continuous)
            .map_err(|e| dataset_err(path, format!("\"{key}\".symmetries"), e.to_string()))?;
        out.insert(obj_id, (diameter, symmetries));
    }
    Ok(out)
}

/// Reads a targets file (`test_targets_bop19.json`); duplicates are errors.
pub fn read_targets(path: &Path) -> Result<Vec<Target>> {
    let targets: Vec<Target> = read_json(path)?;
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
    Ok(targets)
}

impl Bop19Data {
    /// Reads the dataset at `root` (split `test` for BOP19) with the BOP19 targets;
    /// `load_points(obj_id, ply_path)` returns an object's `models_eval` vertices in mm.
    pub fn read<F>(root: &Path, split: &str, load_points: F) -> Result<Self>
    where
        F: FnMut(u32, &Path) -> std::result::Result<Vec<Vector3<f64>>, String>,
    {
        Self::read_with_targets(root, split, TARGETS_BOP19, load_points)
    }

    /// [`Bop19Data::read`] with another targets file (relative to `root`).
    pub fn read_with_targets<F>(
        root: &Path,
        split: &str,
        targets_file: &str,
        mut load_points: F,
    ) -> Result<Self>
    where
        F: FnMut(u32, &Path) -> std::result::Result<Vec<Vector3<f64>>, String>,
    {
        let camera: CameraRaw = read_json(&root.join("camera.json"))?;
        let models_dir = eval_models_dir(root);
        let info_path = models_dir.join("models_info.json");
        let infos = read_models_info(&info_path)?;
        let mut objects = BTreeMap::new();
        for (obj_id, (diameter_mm, symmetries)) in infos {
            let ply = models_dir.join(format!("obj_{obj_id:06}.ply"));
            let points = load_points(obj_id, &ply).map_err(|e| dataset_err(&ply, "vertex", e))?;
            let object = EvalObject::new(obj_id, points, diameter_mm, symmetries)
                .map_err(|e| dataset_err(&ply, "vertex", e.to_string()))?;
            objects.insert(obj_id, object);
        }
        let targets_path = root.join(targets_file);
        let targets = read_targets(&targets_path)?;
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
            let dir = root.join(split).join(format!("{scene_id:06}"));
            let gt_path = dir.join("scene_gt.json");
            let info_path = dir.join("scene_gt_info.json");
            let cam_path = dir.join("scene_camera.json");
            let gt: BTreeMap<String, Vec<GtRaw>> = read_json(&gt_path)?;
            let info: BTreeMap<String, Vec<GtInfoRaw>> = read_json(&info_path)?;
            let cams: BTreeMap<String, SceneCameraRaw> = read_json(&cam_path)?;
            let by_id = |path: &Path, keys: Vec<&String>| -> Result<BTreeMap<u32, String>> {
                keys.into_iter()
                    .map(|k| int_key(path, k).map(|id| (id, k.clone())))
                    .collect()
            };
            let gt_keys = by_id(&gt_path, gt.keys().collect())?;
            let info_keys = by_id(&info_path, info.keys().collect())?;
            let cam_keys = by_id(&cam_path, cams.keys().collect())?;
            for &im_id in ims {
                let missing = |p: &Path| {
                    dataset_err(p, format!("\"{im_id}\""), "no entry for this target image")
                };
                let gk = gt_keys.get(&im_id).ok_or_else(|| missing(&gt_path))?;
                let ik = info_keys.get(&im_id).ok_or_else(|| missing(&info_path))?;
                let ck = cam_keys.get(&im_id).ok_or_else(|| missing(&cam_path))?;
                let (g, inf, c) = (&gt[gk], &info[ik], &cams[ck]);
                if g.len() != inf.len() {
                    return Err(dataset_err(
                        &info_path,
                        format!("\"{ik}\""),
                        format!("{} entries, but scene_gt.json has {}", inf.len(), g.len()),
                    ));
                }
                let k = fixed::<9>(&cam_path, format!("\"{ck}\".cam_K"), &c.cam_K)?;
                let mut gts = Vec::with_capacity(g.len());
                for (j, (e, vi)) in g.iter().zip(inf).enumerate() {
                    let r = fixed::<9>(&gt_path, format!("\"{gk}\"[{j}].cam_R_m2c"), &e.cam_R_m2c)?;
                    let t = fixed::<3>(&gt_path, format!("\"{gk}\"[{j}].cam_t_m2c"), &e.cam_t_m2c)?;
                    gts.push(GtInstanceMm {
                        obj_id: e.obj_id,
                        pose: PoseMm::from_bop(&r, &t),
                        visib_fract: vi.visib_fract,
                    });
                }
                images.insert(
                    (scene_id, im_id),
                    ImageGt {
                        scene_id,
                        im_id,
                        k: Matrix3::from_row_slice(&k),
                        depth_scale: c.depth_scale.unwrap_or(1.0),
                        gts,
                    },
                );
            }
        }
        let name = root
            .file_name()
            .map(|n| n.to_string_lossy().into_owned())
            .unwrap_or_default();
        let mut warnings = Vec::new();
        if !models_dir.ends_with("models_eval") {
            warnings.push(format!(
                "{} has no models_eval/models_info.json: evaluated with the meshes of {} \
                 (bop_toolkit reads models_eval/)",
                root.display(),
                models_dir.display()
            ));
        }
        warnings.extend(symmetry_warnings(root, &name, &objects));
        Ok(Self {
            name,
            width: camera.width,
            height: camera.height,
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

#[cfg(test)]
mod tests {
    use super::*;

    fn temp_dir(tag: &str) -> PathBuf {
        let d = std::env::temp_dir().join(format!("bipose-bop19-{tag}-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&d);
        std::fs::create_dir_all(d.join("models_eval")).expect("dir");
        std::fs::create_dir_all(d.join("test/000001")).expect("dir");
        d
    }

    fn write(d: &Path, rel: &str, text: &str) {
        std::fs::write(d.join(rel), text).expect("write");
    }

    fn tiny(d: &Path, info: &str) {
        write(
            d,
            "camera.json",
            r#"{"width": 640, "height": 480, "fx": 500, "fy": 500, "cx": 320, "cy": 240}"#,
        );
        write(d, "models_eval/models_info.json", info);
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
            r#"{"0": [{"visib_fract": 0.5}]}"#,
        );
        write(
            d,
            "test/000001/scene_camera.json",
            r#"{"0": {"cam_K": [500,0,320,0,500,240,0,0,1], "depth_scale": 0.1}}"#,
        );
    }

    fn pts(_: u32, _: &Path) -> std::result::Result<Vec<Vector3<f64>>, String> {
        Ok(vec![Vector3::new(1.0, 2.0, 3.0)])
    }

    /// A dataset with `models/` only (bipose synth output) is read from `models/`, with a
    /// warning; `models_eval/` wins when both exist.
    #[test]
    fn models_dir_falls_back_to_models_with_a_warning() {
        let d = temp_dir("models-only");
        tiny(&d, r#"{"3": {"diameter": 50.0}}"#);
        std::fs::create_dir_all(d.join("models")).expect("dir");
        std::fs::rename(
            d.join("models_eval/models_info.json"),
            d.join("models/models_info.json"),
        )
        .expect("move");
        assert_eq!(eval_models_dir(&d), d.join("models"));
        let mut seen = Vec::new();
        let data = Bop19Data::read(&d, "test", |id, p| {
            seen.push((id, p.to_path_buf()));
            pts(id, p)
        })
        .expect("valid");
        assert_eq!(seen, vec![(3, d.join("models").join("obj_000003.ply"))]);
        assert_eq!(data.warnings.len(), 1, "{:?}", data.warnings);
        assert!(
            data.warnings[0].contains("no models_eval"),
            "{:?}",
            data.warnings
        );
        write(
            &d,
            "models_eval/models_info.json",
            r#"{"3": {"diameter": 50.0}}"#,
        );
        assert_eq!(eval_models_dir(&d), d.join("models_eval"));
        let _ = std::fs::remove_dir_all(&d);
    }

    #[test]
    fn reads_a_tiny_dataset_and_names_bad_fields() {
        let d = temp_dir("ok");
        tiny(
            &d,
            r#"{"3": {"diameter": 50.0, "symmetries_continuous": [{"axis": [0,0,1], "offset": [0,0,0]}]}}"#,
        );
        let data = Bop19Data::read(&d, "test", pts).expect("valid");
        assert_eq!((data.width, data.height), (640, 480));
        assert_eq!(data.symmetric_objects(), vec![3]);
        let im = &data.images[&(1, 0)];
        assert_eq!(im.gts.len(), 1);
        assert_eq!(im.gts[0].pose.t_mm.z, 800.0);
        assert_eq!(im.depth_scale, 0.1);
        assert!(data.warnings.is_empty(), "{:?}", data.warnings);
        // models/models_info.json without the symmetry: flagged, models_eval's is used.
        std::fs::create_dir_all(d.join("models")).expect("dir");
        write(
            &d,
            "models/models_info.json",
            r#"{"3": {"diameter": 50.0}}"#,
        );
        let data = Bop19Data::read(&d, "test", pts).expect("valid");
        assert_eq!(data.symmetric_objects(), vec![3]);
        assert_eq!(data.warnings.len(), 1);
        assert!(data.warnings[0].contains("object 3"), "{:?}", data.warnings);
        std::fs::remove_file(d.join("models/models_info.json")).expect("rm");

        // A discrete symmetry with 15 values.
        tiny(
            &d,
            r#"{"3": {"diameter": 50.0, "symmetries_discrete": [[1,0,0,0, 0,1,0,0, 0,0,1,0, 0,0,0]]}}"#,
        );
        let e = Bop19Data::read(&d, "test", pts).expect_err("bad symmetry");
        assert!(
            matches!(&e, MetricsError::Dataset { field, .. } if field == "\"3\".symmetries_discrete[0]"),
            "{e}"
        );
        // No diameter.
        tiny(&d, r#"{"3": {"min_x": 0}}"#);
        let e = Bop19Data::read(&d, "test", pts)
            .expect_err("no diameter")
            .to_string();
        assert!(
            e.contains("\"3\".diameter") && e.contains("models_info.json"),
            "{e}"
        );
        // A target object missing from models_info.
        tiny(&d, r#"{"4": {"diameter": 50.0}}"#);
        let e = Bop19Data::read(&d, "test", pts)
            .expect_err("unknown target object")
            .to_string();
        assert!(
            e.contains("[0].obj_id") && e.contains("test_targets_bop19.json"),
            "{e}"
        );
        // The loader's failure names the PLY.
        tiny(&d, r#"{"3": {"diameter": 50.0}}"#);
        let e = Bop19Data::read(&d, "test", |_, _| Err("truncated".to_string()))
            .expect_err("loader failed")
            .to_string();
        assert!(
            e.contains("obj_000003.ply") && e.contains("truncated"),
            "{e}"
        );
        // scene_gt_info shorter than scene_gt.
        write(&d, "test/000001/scene_gt_info.json", r#"{"0": []}"#);
        let e = Bop19Data::read(&d, "test", pts)
            .expect_err("short info")
            .to_string();
        assert!(
            e.contains("scene_gt_info.json") && e.contains("\"0\""),
            "{e}"
        );
        std::fs::remove_dir_all(&d).expect("cleanup");
    }
}
