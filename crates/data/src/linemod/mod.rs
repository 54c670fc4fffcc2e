//! DenseFusion's `Linemod_preprocessed` layout (LineMOD, and LM-O as BiCo-Net
//! reads it).
//!
//! `ROOT/data/NN/{rgb/XXXX.png, depth/XXXX.png, mask/XXXX.png, gt.yml, info.yml,
//! train.txt, test.txt}`, `ROOT/models/{obj_NN.ply, models_info.yml}`,
//! `ROOT/segnet_results/NN_label/XXXX_label.png`; NN 2 digits, XXXX 4 digits.
//! Depth PNGs are uint16 millimetres; the camera is the fixed LineMOD K.
//! `gt.yml` maps a frame id to a list of `{cam_R_m2c, cam_t_m2c (mm), obj_bb
//! [x, y, w, h], obj_id}`; an object's own entry is the first one, except in
//! folder 02, whose frames also carry the other LM-O objects (the entry with
//! `obj_id == 2` is benchvise's). Training masks are RGB with 255 on the object,
//! SegNet test labels single-channel 255.
//!
//! **LM-O (BiCo-Net, reference §5.2)**: objects [1, 5, 6, 8, 9, 10, 11, 12];
//! test samples are every instance in `data/02/gt.yml` whose `obj_id ≠ 2`
//! ([`LinemodPreprocessed::lmo_test_instances`]); training uses those objects'
//! own sequences (train + test lists).

use std::collections::{BTreeMap, HashMap};
use std::path::{Path, PathBuf};
use std::sync::{Arc, Mutex};

use bipose_geom::{CameraIntrinsics, ModelToCamera};
use serde::{Deserialize, Serialize};

use crate::bop::json::ModelInfoJson;
use crate::error::{read_text, DataError};
use crate::frame::{load_depth_mm, load_mask, load_rgb, Frame, Mask, MaskRule};
use crate::mesh::load_mesh;
use crate::object_model::build_object_model;
use crate::sample::ObjectModel;

/// The 13 LineMOD objects DenseFusion and BiCo-Net use (3 and 7 excluded).
pub const LINEMOD_OBJECTS: [u32; 13] = [1, 2, 4, 5, 6, 8, 9, 10, 11, 12, 13, 14, 15];
/// Symmetric among them: eggbox and glue.
pub const LINEMOD_SYMMETRIC: [u32; 2] = [10, 11];
/// The 8 LM-O objects.
pub const LMO_OBJECTS: [u32; 8] = [1, 5, 6, 8, 9, 10, 11, 12];

/// One `gt.yml` entry (sixd / BOP-2017 convention, mm and pixels).
#[allow(non_snake_case)]
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct LmGtEntry {
    /// Row-major model→camera rotation.
    pub cam_R_m2c: [f64; 9],
    /// Translation, mm.
    pub cam_t_m2c: [f64; 3],
    /// Box `[x, y, w, h]`, pixels.
    pub obj_bb: [i64; 4],
    /// Object id.
    pub obj_id: u32,
}

impl LmGtEntry {
    /// The pose in metres.
    pub fn pose(&self) -> ModelToCamera {
        ModelToCamera::from_bop_mm(&self.cam_R_m2c, &self.cam_t_m2c)
    }
}

/// One `info.yml` entry.
#[allow(non_snake_case)]
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct LmInfoEntry {
    /// Row-major 3×3 K.
    pub cam_K: [f64; 9],
    /// Depth scale.
    pub depth_scale: f64,
}

/// Reads a YAML file into `T` ([`DataError::Yaml`] names the file).
pub fn read_yaml<T: serde::de::DeserializeOwned>(path: &Path, what: &str) -> Result<T, DataError> {
    let text = read_text(path, what)?;
    serde_saphyr::from_str(&text).map_err(|e| DataError::Yaml {
        path: path.to_path_buf(),
        detail: e.to_string(),
    })
}

/// Writes `value` as YAML, atomically.
pub fn write_yaml<T: Serialize>(path: &Path, value: &T) -> Result<(), DataError> {
    let text = serde_saphyr::to_string(value).map_err(|e| DataError::Yaml {
        path: path.to_path_buf(),
        detail: e.to_string(),
    })?;
    crate::error::write_atomic(path, text.as_bytes())
}

/// Reads a `gt.yml`.
///
/// YAML float literals `.nan` / `.inf` parse, so every `cam_R_m2c` and
/// `cam_t_m2c` value is checked for finiteness ([`DataError::Field`] naming the
/// frame and entry otherwise).
pub fn read_gt_yml(path: &Path) -> Result<BTreeMap<u32, Vec<LmGtEntry>>, DataError> {
    let gt: BTreeMap<u32, Vec<LmGtEntry>> = read_yaml(path, "gt.yml")?;
    for (frame, list) in &gt {
        for (i, e) in list.iter().enumerate() {
            let bad = |name: &str, vals: &[f64]| DataError::Field {
                path: path.to_path_buf(),
                field: format!("\"{frame}\"[{i}].{name}"),
                expected: "finite numbers".into(),
                got: format!("{vals:?}"),
            };
            if !e.cam_R_m2c.iter().all(|v| v.is_finite()) {
                return Err(bad("cam_R_m2c", &e.cam_R_m2c));
            }
            if !e.cam_t_m2c.iter().all(|v| v.is_finite()) {
                return Err(bad("cam_t_m2c", &e.cam_t_m2c));
            }
        }
    }
    Ok(gt)
}

/// Reads a `train.txt` / `test.txt` (one frame number per line).
pub fn read_frame_list(path: &Path) -> Result<Vec<u32>, DataError> {
    let text = read_text(path, "frame list")?;
    let mut out = Vec::new();
    for (i, l) in text.lines().enumerate() {
        let l = l.trim();
        if l.is_empty() {
            continue;
        }
        out.push(l.parse().map_err(|_| DataError::Text {
            path: path.to_path_buf(),
            line: i + 1,
            detail: format!("`{l}` is not a frame number"),
        })?);
    }
    Ok(out)
}

/// A parsed `gt.yml`: frame id → instances.
pub type GtYml = BTreeMap<u32, Vec<LmGtEntry>>;

/// One LM-O test instance in folder 02.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct LmoInstance {
    /// Frame number.
    pub im_id: u32,
    /// Index in the frame's gt.yml list.
    pub gt_idx: u32,
    /// Object id.
    pub obj_id: u32,
}

/// A `Linemod_preprocessed` root.
#[derive(Debug)]
pub struct LinemodPreprocessed {
    root: PathBuf,
    models_info: BTreeMap<u32, ModelInfoJson>,
    gt_cache: Mutex<HashMap<u32, Arc<GtYml>>>,
}

impl LinemodPreprocessed {
    /// Opens a root and reads `models/models_info.yml`.
    pub fn open(root: &Path) -> Result<Self, DataError> {
        if !root.join("data").is_dir() {
            return Err(DataError::Missing {
                path: root.join("data"),
                what: "Linemod_preprocessed data/ folder".into(),
            });
        }
        let models_info = read_yaml(
            &root.join("models").join("models_info.yml"),
            "models_info.yml",
        )?;
        Ok(Self {
            root: root.to_path_buf(),
            models_info,
            gt_cache: Mutex::new(HashMap::new()),
        })
    }

    /// The root.
    pub fn root(&self) -> &Path {
        &self.root
    }

    /// `models_info.yml` by object id (mm; the BOP `models_info.json` entry, whose symmetry
    /// keys DenseFusion's file does not have).
    pub fn models_info(&self) -> &BTreeMap<u32, ModelInfoJson> {
        &self.models_info
    }

    /// Objects with a `data/NN` folder, ascending.
    pub fn objects(&self) -> Result<Vec<u32>, DataError> {
        let mut ids: Vec<u32> = crate::bop::list_dir(&self.root.join("data"))?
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

    fn dir(&self, obj: u32) -> PathBuf {
        self.root.join("data").join(format!("{obj:02}"))
    }

    /// Frame numbers of `data/NN/{split}.txt` (`split` = "train" or "test").
    pub fn frame_list(&self, obj: u32, split: &str) -> Result<Vec<u32>, DataError> {
        read_frame_list(&self.dir(obj).join(format!("{split}.txt")))
    }

    /// `data/NN/gt.yml`, read once and cached.
    pub fn gt(&self, obj: u32) -> Result<Arc<GtYml>, DataError> {
        if let Some(g) = self.gt_cache.lock().ok().and_then(|c| c.get(&obj).cloned()) {
            return Ok(g);
        }
        let g = Arc::new(read_gt_yml(&self.dir(obj).join("gt.yml"))?);
        if let Ok(mut c) = self.gt_cache.lock() {
            c.insert(obj, g.clone());
        }
        Ok(g)
    }

    /// The GT entry of object `obj` in its own sequence at frame `im`: the
    /// first entry, or in folder 02 the one with `obj_id == 2`.
    pub fn instance_gt(&self, obj: u32, im: u32) -> Result<LmGtEntry, DataError> {
        let gt = self.gt(obj)?;
        let path = self.dir(obj).join("gt.yml");
        let list = gt.get(&im).ok_or_else(|| DataError::Field {
            path: path.clone(),
            field: format!("{im}"),
            expected: "an entry for this frame".into(),
            got: "none".into(),
        })?;
        let e = if obj == 2 {
            list.iter().find(|e| e.obj_id == 2)
        } else {
            list.first()
        };
        e.cloned().ok_or_else(|| DataError::Field {
            path,
            field: format!("{im}"),
            expected: format!("an entry with obj_id {obj}"),
            got: format!("{} entries", list.len()),
        })
    }

    /// The RGB-D frame `im` of sequence `obj` (LineMOD K, depth in mm).
    pub fn load_frame(&self, obj: u32, im: u32) -> Result<Frame, DataError> {
        let d = self.dir(obj);
        let rgb = load_rgb(&d.join("rgb").join(format!("{im:04}.png")))?;
        let dpath = d.join("depth").join(format!("{im:04}.png"));
        let (depth, w, h) = load_depth_mm(&dpath, 1.0)?;
        if (w, h) != rgb.dimensions() {
            return Err(DataError::ImageFormat {
                path: dpath,
                expected: format!("{}×{}", rgb.width(), rgb.height()),
                got: format!("{w}×{h}"),
            });
        }
        Frame::new(rgb, depth, CameraIntrinsics::linemod())
    }

    /// The training mask `data/NN/mask/XXXX.png` (255 in every channel).
    pub fn load_mask(&self, obj: u32, im: u32) -> Result<Mask, DataError> {
        load_mask(
            &self.dir(obj).join("mask").join(format!("{im:04}.png")),
            MaskRule::Equals(255),
        )
    }

    /// The SegNet test label `segnet_results/NN_label/XXXX_label.png` (== 255).
    pub fn load_segnet_mask(&self, obj: u32, im: u32) -> Result<Mask, DataError> {
        let p = self
            .root
            .join("segnet_results")
            .join(format!("{obj:02}_label"))
            .join(format!("{im:04}_label.png"));
        load_mask(&p, MaskRule::Equals(255))
    }

    /// `models/obj_NN.ply`.
    pub fn model_path(&self, obj: u32) -> PathBuf {
        self.root.join("models").join(format!("obj_{obj:02}.ply"))
    }

    /// Diameter of `obj`, metres.
    pub fn diameter(&self, obj: u32) -> Result<f64, DataError> {
        self.models_info
            .get(&obj)
            .map(|m| m.diameter / 1000.0)
            .ok_or_else(|| DataError::Field {
                path: self.root.join("models").join("models_info.yml"),
                field: format!("{obj}"),
                expected: "an entry for this object".into(),
                got: "none".into(),
            })
    }

    /// Whether `obj` is symmetric ([`LINEMOD_SYMMETRIC`]).
    pub fn is_symmetric(obj: u32) -> bool {
        LINEMOD_SYMMETRIC.contains(&obj)
    }

    /// The object's model points (see [`crate::object_model`]).
    pub fn load_object_model(
        &self,
        obj: u32,
        n_points: usize,
        seed: u64,
    ) -> Result<ObjectModel, DataError> {
        let mesh = load_mesh(&self.model_path(obj), 0.001)?;
        build_object_model(
            obj,
            &mesh,
            n_points,
            seed,
            self.diameter(obj)?,
            Self::is_symmetric(obj),
        )
    }

    /// BiCo-Net's LM-O test set: every instance in `data/02/gt.yml` whose
    /// object is an LM-O object other than 2, ordered by frame then index.
    pub fn lmo_test_instances(&self) -> Result<Vec<LmoInstance>, DataError> {
        let gt = self.gt(2)?;
        let mut out = Vec::new();
        for (&im, list) in gt.iter() {
            for (k, e) in list.iter().enumerate() {
                if e.obj_id != 2 && LMO_OBJECTS.contains(&e.obj_id) {
                    out.push(LmoInstance {
                        im_id: im,
                        gt_idx: k as u32,
                        obj_id: e.obj_id,
                    });
                }
            }
        }
        Ok(out)
    }

    /// The pose of an LM-O instance in folder 02.
    pub fn lmo_instance_gt(&self, inst: &LmoInstance) -> Result<LmGtEntry, DataError> {
        let gt = self.gt(2)?;
        gt.get(&inst.im_id)
            .and_then(|l| l.get(inst.gt_idx as usize))
            .cloned()
            .ok_or_else(|| DataError::Field {
                path: self.dir(2).join("gt.yml"),
                field: format!("{}[{}]", inst.im_id, inst.gt_idx),
                expected: "an entry".into(),
                got: "none".into(),
            })
    }
}
