//! BOP-format datasets (lm, lmo, ycbv and any other BOP dataset).
//!
//! Layout (bop_toolkit `docs/bop_datasets_format.md`):
//! `ROOT/{camera[_TYPE].json, test_targets_bop19.json, models[_eval]/{models_info.json, obj_OBJID.ply},
//! SPLIT/SCENEID/{scene_camera.json, scene_gt.json, scene_gt_info.json, rgb|gray/, depth/, mask_visib/}}`,
//! ids zero-padded to 6 digits, masks `IMID_GTIDX.png`. Units in the files are
//! mm and pixels; everything returned here is converted to **metres**
//! (poses, diameters, meshes), except `Frame::depth_mm`, which stays in mm:
//! `depth_mm = png_uint16 · depth_scale`.
//!
//! Symmetric objects follow `bop_toolkit_lib/dataset_params.symmetric_obj_ids`
//! for lm `[3, 7, 10, 11]`, lmo `[10, 11]`, ycbv `[1, 13, 14, 16, 18, 19, 20, 21]`;
//! for any other dataset, the objects with symmetries in `models_info.json`.

pub mod json;

use std::collections::{BTreeMap, HashMap};
use std::path::{Path, PathBuf};
use std::sync::{Arc, Mutex};

use bipose_geom::{CameraIntrinsics, ModelToCamera, Symmetries};
use nalgebra::Vector3;
use serde::de::DeserializeOwned;

use crate::error::{read_bytes, DataError};
use crate::frame::{load_depth_mm, load_mask, load_rgb, MaskRule};
pub use crate::frame::{Frame, Mask};
use crate::mesh::load_mesh;
use crate::object_model::build_object_model;
use crate::sample::ObjectModel;
use json::{
    CameraJson, ModelInfoJson, SceneCameraEntry, SceneGtEntry, SceneGtInfoEntry, TestTargetJson,
};

/// The BOP19 targets file at the dataset root.
pub const TARGETS_BOP19: &str = "test_targets_bop19.json";

/// Reads and deserialises a JSON file ([`DataError::Missing`] when absent,
/// [`DataError::Json`] when malformed).
pub fn read_json<T: DeserializeOwned>(path: &Path, what: &str) -> Result<T, DataError> {
    let bytes = read_bytes(path, what)?;
    serde_json::from_slice(&bytes).map_err(|source| DataError::Json {
        path: path.to_path_buf(),
        source,
    })
}

/// Writes a value as pretty JSON, atomically.
pub fn write_json<T: serde::Serialize>(path: &Path, value: &T) -> Result<(), DataError> {
    let bytes = serde_json::to_vec_pretty(value).map_err(|source| DataError::Json {
        path: path.to_path_buf(),
        source,
    })?;
    crate::error::write_atomic(path, &bytes)
}

/// Converts the string keys of a BOP JSON map to integers.
pub fn int_keys<T>(path: &Path, map: BTreeMap<String, T>) -> Result<BTreeMap<u32, T>, DataError> {
    map.into_iter()
        .map(|(k, v)| {
            k.trim()
                .parse::<u32>()
                .map(|id| (id, v))
                .map_err(|_| DataError::Field {
                    path: path.to_path_buf(),
                    field: format!("key \"{k}\""),
                    expected: "a non-negative integer id".into(),
                    got: k.clone(),
                })
        })
        .collect()
}

/// Symmetric object ids of the known BOP datasets (`None` for others).
pub fn known_symmetric_ids(dataset: &str) -> Option<&'static [u32]> {
    match dataset {
        "lm" => Some(&[3, 7, 10, 11]),
        "lmo" => Some(&[10, 11]),
        "ycbv" => Some(&[1, 13, 14, 16, 18, 19, 20, 21]),
        _ => None,
    }
}

/// One object's `models_info.json` entry, converted to metres.
#[derive(Debug, Clone, PartialEq)]
pub struct ModelInfo {
    /// Object id.
    pub obj_id: u32,
    /// Largest vertex distance, metres.
    pub diameter: f64,
    /// Bounding box minimum corner, metres.
    pub min: Vector3<f64>,
    /// Bounding box size, metres.
    pub size: Vector3<f64>,
    /// Symmetries (translations in metres).
    pub symmetries: Symmetries,
    /// The entry as stored (mm).
    pub raw: ModelInfoJson,
}

impl ModelInfo {
    /// Converts a raw entry; `path` labels errors.
    pub fn from_json(path: &Path, obj_id: u32, raw: ModelInfoJson) -> Result<Self, DataError> {
        if !(raw.diameter.is_finite() && raw.diameter > 0.0) {
            return Err(DataError::Field {
                path: path.to_path_buf(),
                field: format!("\"{obj_id}\".diameter"),
                expected: "a positive number (mm)".into(),
                got: raw.diameter.to_string(),
            });
        }
        let disc = raw.symmetries_discrete.clone().unwrap_or_default();
        let cont: Vec<([f64; 3], [f64; 3])> = raw
            .symmetries_continuous
            .iter()
            .flatten()
            .map(|c| (c.axis, c.offset))
            .collect();
        let symmetries = Symmetries::from_bop(&disc, &cont).map_err(|e| DataError::Field {
            path: path.to_path_buf(),
            field: format!("\"{obj_id}\".symmetries"),
            expected: "valid BOP symmetries".into(),
            got: e.to_string(),
        })?;
        Ok(Self {
            obj_id,
            diameter: raw.diameter / 1000.0,
            min: Vector3::new(raw.min_x, raw.min_y, raw.min_z) / 1000.0,
            size: Vector3::new(raw.size_x, raw.size_y, raw.size_z) / 1000.0,
            symmetries,
            raw,
        })
    }
}

/// Reads a `models_info.json`.
pub fn read_models_info(path: &Path) -> Result<BTreeMap<u32, ModelInfo>, DataError> {
    let raw: BTreeMap<String, ModelInfoJson> = read_json(path, "models_info.json")?;
    int_keys(path, raw)?
        .into_iter()
        .map(|(id, r)| Ok((id, ModelInfo::from_json(path, id, r)?)))
        .collect()
}

/// One annotated object instance of a split.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub struct InstanceRef {
    /// Scene id.
    pub scene_id: u32,
    /// Image id.
    pub im_id: u32,
    /// Index in the image's `scene_gt` list.
    pub gt_idx: u32,
    /// Object id.
    pub obj_id: u32,
}

/// The three per-scene JSON files of one scene.
#[derive(Debug, Clone, PartialEq)]
pub struct BopScene {
    /// Scene id.
    pub scene_id: u32,
    /// The scene folder.
    pub dir: PathBuf,
    /// `scene_camera.json` by image id.
    pub camera: BTreeMap<u32, SceneCameraEntry>,
    /// `scene_gt.json` by image id.
    pub gt: BTreeMap<u32, Vec<SceneGtEntry>>,
    /// `scene_gt_info.json` by image id (empty when the file is absent).
    pub gt_info: BTreeMap<u32, Vec<SceneGtInfoEntry>>,
}

/// [`crate::limits::MAX_IMAGES_PER_SCENE`] on the image ids of one scene file.
fn check_images(path: &Path, images: usize) -> Result<(), DataError> {
    if images > crate::limits::MAX_IMAGES_PER_SCENE {
        return Err(DataError::Field {
            path: path.to_path_buf(),
            field: "image ids".into(),
            expected: format!(
                "at most {} images (bipose_data::limits::MAX_IMAGES_PER_SCENE)",
                crate::limits::MAX_IMAGES_PER_SCENE
            ),
            got: images.to_string(),
        });
    }
    Ok(())
}

impl BopScene {
    /// Reads the scene folder `dir` (`scene_gt.json` and `scene_gt_info.json`
    /// are optional; a present gt_info must be parallel to scene_gt).
    pub fn read(dir: &Path, scene_id: u32) -> Result<Self, DataError> {
        let cam_path = dir.join("scene_camera.json");
        let camera: BTreeMap<u32, SceneCameraEntry> =
            int_keys(&cam_path, read_json(&cam_path, "scene_camera.json")?)?;
        check_images(&cam_path, camera.len())?;
        for (im, e) in &camera {
            if !(e.depth_scale.is_finite() && e.depth_scale > 0.0) {
                return Err(DataError::Field {
                    path: cam_path.clone(),
                    field: format!("\"{im}\".depth_scale"),
                    expected: "a positive number".into(),
                    got: e.depth_scale.to_string(),
                });
            }
            let k = &e.cam_K;
            if !(k.iter().all(|v| v.is_finite()) && k[0] > 0.0 && k[4] > 0.0) {
                return Err(DataError::Field {
                    path: cam_path.clone(),
                    field: format!("\"{im}\".cam_K"),
                    expected: "finite entries with fx = K[0] > 0 and fy = K[4] > 0".into(),
                    got: format!("{k:?}"),
                });
            }
        }
        let gt_path = dir.join("scene_gt.json");
        let gt: BTreeMap<u32, Vec<SceneGtEntry>> = if gt_path.exists() {
            int_keys(&gt_path, read_json(&gt_path, "scene_gt.json")?)?
        } else {
            BTreeMap::new()
        };
        let info_path = dir.join("scene_gt_info.json");
        let gt_info: BTreeMap<u32, Vec<SceneGtInfoEntry>> = if info_path.exists() {
            int_keys(&info_path, read_json(&info_path, "scene_gt_info.json")?)?
        } else {
            BTreeMap::new()
        };
        for (path, images, lists) in [
            (
                &gt_path,
                gt.len(),
                gt.iter().map(|(i, l)| (*i, l.len())).collect::<Vec<_>>(),
            ),
            (
                &info_path,
                gt_info.len(),
                gt_info.iter().map(|(i, l)| (*i, l.len())).collect(),
            ),
        ] {
            check_images(path, images)?;
            if let Some((im, n)) = lists
                .into_iter()
                .find(|&(_, n)| n > crate::limits::MAX_INSTANCES_PER_IMAGE)
            {
                return Err(DataError::Field {
                    path: path.clone(),
                    field: format!("\"{im}\""),
                    expected: format!(
                        "at most {} instances (bipose_data::limits::MAX_INSTANCES_PER_IMAGE)",
                        crate::limits::MAX_INSTANCES_PER_IMAGE
                    ),
                    got: format!("{n} entries"),
                });
            }
        }
        if !gt_info.is_empty() {
            for (im, list) in &gt {
                let got = gt_info.get(im).map_or(0, |l| l.len());
                if got != list.len() {
                    return Err(DataError::Field {
                        path: info_path.clone(),
                        field: format!("\"{im}\""),
                        expected: format!("{} entries (parallel to scene_gt.json)", list.len()),
                        got: got.to_string(),
                    });
                }
            }
        }
        Ok(Self {
            scene_id,
            dir: dir.to_path_buf(),
            camera,
            gt,
            gt_info,
        })
    }

    /// Image ids with a camera entry, ascending.
    pub fn im_ids(&self) -> Vec<u32> {
        self.camera.keys().copied().collect()
    }

    /// The GT pose (metres) of instance `gt_idx` of image `im_id`.
    pub fn pose(&self, im_id: u32, gt_idx: usize) -> Option<ModelToCamera> {
        let e = self.gt.get(&im_id)?.get(gt_idx)?;
        Some(ModelToCamera::from_bop_mm(&e.cam_R_m2c, &e.cam_t_m2c))
    }

    /// Intrinsics of image `im_id` for a `width`×`height` image.
    pub fn intrinsics(&self, im_id: u32, width: u32, height: u32) -> Option<CameraIntrinsics> {
        self.camera
            .get(&im_id)
            .map(|e| CameraIntrinsics::from_k_row_major(&e.cam_K, width, height))
    }
}

/// A BOP dataset on disk, with the per-dataset files read at `open` and the
/// per-scene files cached on first use.
#[derive(Debug)]
pub struct BopDataset {
    root: PathBuf,
    name: String,
    camera: CameraJson,
    models_info: BTreeMap<u32, ModelInfo>,
    scene_cache: Mutex<HashMap<(String, u32), Arc<BopScene>>>,
    model_cache: Mutex<HashMap<(u32, usize, u64), Arc<ObjectModel>>>,
}

impl BopDataset {
    /// Opens a BOP dataset; its name (for the symmetric-id table) is the
    /// folder name, lower-cased (`lm`, `lmo`, `ycbv`, ...).
    pub fn open(root: &Path) -> Result<Self, DataError> {
        let name = root
            .canonicalize()
            .unwrap_or_else(|_| root.to_path_buf())
            .file_name()
            .map(|n| n.to_string_lossy().to_ascii_lowercase())
            .unwrap_or_default();
        Self::open_named(root, &name)
    }

    /// Opens a BOP dataset under an explicit name (see [`known_symmetric_ids`]).
    /// Reads `camera.json` (or, when absent, the first `camera_*.json`) and
    /// `models/models_info.json`.
    pub fn open_named(root: &Path, name: &str) -> Result<Self, DataError> {
        if !root.is_dir() {
            return Err(DataError::Missing {
                path: root.to_path_buf(),
                what: "BOP dataset folder".into(),
            });
        }
        let mut cam_path = root.join("camera.json");
        if !cam_path.exists() {
            let mut alts: Vec<PathBuf> = list_dir(root)?
                .into_iter()
                .filter(|p| {
                    let n = p
                        .file_name()
                        .map(|n| n.to_string_lossy().into_owned())
                        .unwrap_or_default();
                    n.starts_with("camera_") && n.ends_with(".json")
                })
                .collect();
            alts.sort();
            if let Some(first) = alts.into_iter().next() {
                cam_path = first;
            }
        }
        let camera: CameraJson = read_json(&cam_path, "camera.json")?;
        let models_info = read_models_info(&root.join("models").join("models_info.json"))?;
        Ok(Self {
            root: root.to_path_buf(),
            name: name.to_string(),
            camera,
            models_info,
            scene_cache: Mutex::new(HashMap::new()),
            model_cache: Mutex::new(HashMap::new()),
        })
    }

    /// The dataset root.
    pub fn root(&self) -> &Path {
        &self.root
    }

    /// The dataset name (`lm`, `lmo`, `ycbv`, ...).
    pub fn name(&self) -> &str {
        &self.name
    }

    /// The dataset-level `camera.json`.
    pub fn camera(&self) -> &CameraJson {
        &self.camera
    }

    /// Object ids in `models_info.json`, ascending.
    pub fn object_ids(&self) -> Vec<u32> {
        self.models_info.keys().copied().collect()
    }

    /// The converted `models_info.json`.
    pub fn models_info(&self) -> &BTreeMap<u32, ModelInfo> {
        &self.models_info
    }

    /// Symmetric object ids: the bop_toolkit table for lm/lmo/ycbv, else the
    /// objects with symmetries in `models_info.json`.
    pub fn symmetric_ids(&self) -> Vec<u32> {
        match known_symmetric_ids(&self.name) {
            Some(ids) => ids.to_vec(),
            None => self
                .models_info
                .values()
                .filter(|m| m.symmetries.is_symmetric())
                .map(|m| m.obj_id)
                .collect(),
        }
    }

    /// Whether `obj_id` is symmetric (see [`Self::symmetric_ids`]).
    pub fn is_symmetric(&self, obj_id: u32) -> bool {
        self.symmetric_ids().contains(&obj_id)
    }

    /// Scene ids of `split` (numeric sub-folders), ascending.
    pub fn scenes(&self, split: &str) -> Result<Vec<u32>, DataError> {
        let dir = self.root.join(split);
        if !dir.is_dir() {
            return Err(DataError::Missing {
                path: dir,
                what: format!("split `{split}`"),
            });
        }
        let mut ids: Vec<u32> = list_dir(&dir)?
            .into_iter()
            .filter(|p| p.is_dir())
            .filter_map(|p| {
                p.file_name()
                    .and_then(|n| n.to_str())
                    .and_then(|n| n.parse().ok())
            })
            .collect();
        ids.sort_unstable();
        Ok(ids)
    }

    fn scene_dir(&self, split: &str, scene_id: u32) -> PathBuf {
        self.root.join(split).join(format!("{scene_id:06}"))
    }

    /// Reads the JSON files of one scene (uncached).
    pub fn read_scene(&self, split: &str, scene_id: u32) -> Result<BopScene, DataError> {
        BopScene::read(&self.scene_dir(split, scene_id), scene_id)
    }

    /// The scene's JSON files, read once and cached.
    pub fn scene(&self, split: &str, scene_id: u32) -> Result<Arc<BopScene>, DataError> {
        let key = (split.to_string(), scene_id);
        if let Some(s) = self
            .scene_cache
            .lock()
            .ok()
            .and_then(|c| c.get(&key).cloned())
        {
            return Ok(s);
        }
        let s = Arc::new(self.read_scene(split, scene_id)?);
        if let Ok(mut c) = self.scene_cache.lock() {
            c.insert(key, s.clone());
        }
        Ok(s)
    }

    /// Every annotated instance of `split`, ordered by scene, image, gt index.
    pub fn instances(&self, split: &str) -> Result<Vec<InstanceRef>, DataError> {
        let mut out = Vec::new();
        for scene_id in self.scenes(split)? {
            let scene = self.scene(split, scene_id)?;
            for (&im_id, list) in &scene.gt {
                for (k, e) in list.iter().enumerate() {
                    out.push(InstanceRef {
                        scene_id,
                        im_id,
                        gt_idx: k as u32,
                        obj_id: e.obj_id,
                    });
                }
            }
        }
        Ok(out)
    }

    /// [`TARGETS_BOP19`], when present.
    pub fn test_targets(&self) -> Result<Option<Vec<TestTargetJson>>, DataError> {
        let p = self.root.join(TARGETS_BOP19);
        if !p.exists() {
            return Ok(None);
        }
        read_json(&p, TARGETS_BOP19).map(Some)
    }

    /// Path of the colour (or grey) image of `im_id`: `rgb/` or `gray/`, png or jpg.
    pub fn rgb_path(&self, split: &str, scene_id: u32, im_id: u32) -> Result<PathBuf, DataError> {
        let dir = self.scene_dir(split, scene_id);
        for sub in ["rgb", "gray"] {
            for ext in ["png", "jpg", "jpeg", "tif"] {
                let p = dir.join(sub).join(format!("{im_id:06}.{ext}"));
                if p.is_file() {
                    return Ok(p);
                }
            }
        }
        Err(DataError::Missing {
            path: dir.join("rgb").join(format!("{im_id:06}.png")),
            what: format!(
                "colour image of scene {scene_id} image {im_id} (rgb/ or gray/, png or jpg)"
            ),
        })
    }

    /// The colour image alone (datasets shipped without depth).
    pub fn load_rgb(
        &self,
        split: &str,
        scene_id: u32,
        im_id: u32,
    ) -> Result<image::RgbImage, DataError> {
        load_rgb(&self.rgb_path(split, scene_id, im_id)?)
    }

    /// The RGB-D frame `im_id` of a scene, with its own `cam_K` and `depth_scale`.
    pub fn load_frame(&self, split: &str, scene_id: u32, im_id: u32) -> Result<Frame, DataError> {
        let scene = self.scene(split, scene_id)?;
        let cam = scene.camera.get(&im_id).ok_or_else(|| DataError::Field {
            path: scene.dir.join("scene_camera.json"),
            field: format!("\"{im_id}\""),
            expected: "an entry for this image".into(),
            got: "none".into(),
        })?;
        let rgb = self.load_rgb(split, scene_id, im_id)?;
        let dpath = self.depth_path(split, scene_id, im_id);
        let (depth_mm, w, h) = load_depth_mm(&dpath, cam.depth_scale)?;
        if (w, h) != rgb.dimensions() {
            return Err(DataError::ImageFormat {
                path: dpath,
                expected: format!("{}×{} (the colour image's size)", rgb.width(), rgb.height()),
                got: format!("{w}×{h}"),
            });
        }
        Frame::new(
            rgb,
            depth_mm,
            CameraIntrinsics::from_k_row_major(&cam.cam_K, w, h),
        )
    }

    /// `SPLIT/SCENE/depth/IMID.png`, the depth image of `im_id` (uint16, × the image's
    /// `depth_scale` = mm).
    pub fn depth_path(&self, split: &str, scene_id: u32, im_id: u32) -> PathBuf {
        self.scene_dir(split, scene_id)
            .join("depth")
            .join(format!("{im_id:06}.png"))
    }

    /// The visible-part mask `mask_visib/IMID_GTIDX.png` (non-zero = object).
    pub fn load_mask_visib(
        &self,
        split: &str,
        scene_id: u32,
        im_id: u32,
        gt_idx: u32,
    ) -> Result<Mask, DataError> {
        load_mask(
            &self.mask_path(split, scene_id, "mask_visib", im_id, gt_idx),
            MaskRule::NonZero,
        )
    }

    /// The full-silhouette mask `mask/IMID_GTIDX.png`.
    pub fn load_mask(
        &self,
        split: &str,
        scene_id: u32,
        im_id: u32,
        gt_idx: u32,
    ) -> Result<Mask, DataError> {
        load_mask(
            &self.mask_path(split, scene_id, "mask", im_id, gt_idx),
            MaskRule::NonZero,
        )
    }

    /// `SCENE/<folder>/IMID_GTIDX.png` (`folder`: `mask` or `mask_visib`).
    fn mask_path(
        &self,
        split: &str,
        scene_id: u32,
        folder: &str,
        im_id: u32,
        gt_idx: u32,
    ) -> PathBuf {
        self.scene_dir(split, scene_id)
            .join(folder)
            .join(format!("{im_id:06}_{gt_idx:06}.png"))
    }

    /// `models/obj_OBJID.ply`.
    pub fn model_path(&self, obj_id: u32) -> PathBuf {
        self.root
            .join("models")
            .join(format!("obj_{obj_id:06}.ply"))
    }

    /// `models_eval/obj_OBJID.ply`.
    pub fn model_eval_path(&self, obj_id: u32) -> PathBuf {
        self.root
            .join("models_eval")
            .join(format!("obj_{obj_id:06}.ply"))
    }

    /// The object's model points (see [`crate::object_model`]), built once per
    /// `(obj_id, n_points, seed)` and cached.
    pub fn load_object_model(
        &self,
        obj_id: u32,
        n_points: usize,
        seed: u64,
    ) -> Result<ObjectModel, DataError> {
        let key = (obj_id, n_points, seed);
        if let Some(m) = self
            .model_cache
            .lock()
            .ok()
            .and_then(|c| c.get(&key).cloned())
        {
            return Ok((*m).clone());
        }
        let info = self
            .models_info
            .get(&obj_id)
            .ok_or_else(|| DataError::Field {
                path: self.root.join("models").join("models_info.json"),
                field: format!("\"{obj_id}\""),
                expected: "an entry for this object".into(),
                got: "none".into(),
            })?;
        let mesh = load_mesh(&self.model_path(obj_id), 0.001)?;
        let model = build_object_model(
            obj_id,
            &mesh,
            n_points,
            seed,
            info.diameter,
            self.is_symmetric(obj_id),
        )?;
        if let Ok(mut c) = self.model_cache.lock() {
            c.insert(key, Arc::new(model.clone()));
        }
        Ok(model)
    }
}

/// The entries of a folder (unsorted).
pub(crate) fn list_dir(dir: &Path) -> Result<Vec<PathBuf>, DataError> {
    let rd = std::fs::read_dir(dir).map_err(|e| DataError::io(dir, "list", e))?;
    let mut out = Vec::new();
    for e in rd {
        out.push(e.map_err(|e| DataError::io(dir, "list", e))?.path());
    }
    Ok(out)
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;

    /// `bipose_data::limits::MAX_IMAGES_PER_SCENE` (a file over it would be tens of MB, so the
    /// check is called directly) and `MAX_INSTANCES_PER_IMAGE` through `BopScene::read`.
    #[test]
    fn scene_lists_over_the_limits_are_field_errors_naming_the_file() {
        use crate::limits::{MAX_IMAGES_PER_SCENE, MAX_INSTANCES_PER_IMAGE};
        let p = Path::new("scene_camera.json");
        assert!(check_images(p, MAX_IMAGES_PER_SCENE).is_ok());
        let e = check_images(p, MAX_IMAGES_PER_SCENE + 1).unwrap_err();
        assert!(
            matches!(&e, DataError::Field { field, .. } if field == "image ids"),
            "{e:?}"
        );
        let dir = std::env::temp_dir().join(format!("bipose-bop-limits-{}", std::process::id()));
        std::fs::create_dir_all(&dir).expect("temp dir");
        std::fs::write(
            dir.join("scene_camera.json"),
            r#"{"7": {"cam_K": [572.4, 0, 325.3, 0, 573.6, 242.0, 0, 0, 1], "depth_scale": 1.0}}"#,
        )
        .expect("write scene_camera");
        let entry = r#"{"cam_R_m2c": [1,0,0,0,1,0,0,0,1], "cam_t_m2c": [0,0,500], "obj_id": 1}"#;
        let gt = |n: usize| format!(r#"{{"7": [{}]}}"#, vec![entry; n].join(","));
        std::fs::write(dir.join("scene_gt.json"), gt(MAX_INSTANCES_PER_IMAGE)).expect("write");
        assert!(BopScene::read(&dir, 0).is_ok());
        std::fs::write(dir.join("scene_gt.json"), gt(MAX_INSTANCES_PER_IMAGE + 1)).expect("write");
        let e = BopScene::read(&dir, 0).expect_err("over the limit");
        let msg = e.to_string();
        assert!(
            matches!(&e, DataError::Field { field, .. } if field == "\"7\""),
            "{e:?}"
        );
        assert!(
            msg.contains("scene_gt.json") && msg.contains("10001 entries"),
            "{msg}"
        );
        let _ = std::fs::remove_dir_all(&dir);
    }

    /// `BopScene::read` rejects a `cam_K` with fx = 0, fy < 0 or all zeros,
    /// naming the image and field, and accepts a valid one.
    #[test]
    fn scene_camera_with_degenerate_cam_k_is_a_field_error() {
        let dir = std::env::temp_dir().join(format!("bipose-bop-camk-{}", std::process::id()));
        std::fs::create_dir_all(&dir).expect("temp dir");
        let write = |k: &str| {
            let text = format!(r#"{{"7": {{"cam_K": {k}, "depth_scale": 1.0}}}}"#);
            std::fs::write(dir.join("scene_camera.json"), text).expect("write scene_camera");
        };
        write("[572.4, 0, 325.3, 0, 573.6, 242.0, 0, 0, 1]");
        let ok = BopScene::read(&dir, 0);
        assert!(ok.is_ok(), "valid cam_K rejected: {ok:?}");
        for bad in [
            "[0, 0, 325.3, 0, 573.6, 242.0, 0, 0, 1]",
            "[572.4, 0, 325.3, 0, -1, 242.0, 0, 0, 1]",
            "[0, 0, 0, 0, 0, 0, 0, 0, 0]",
        ] {
            write(bad);
            match BopScene::read(&dir, 0) {
                Err(DataError::Field { field, .. }) => {
                    assert_eq!(field, "\"7\".cam_K", "{bad}")
                }
                other => panic!("{bad}: expected a cam_K field error, got {other:?}"),
            }
        }
        let _ = std::fs::remove_dir_all(&dir);
    }
}
