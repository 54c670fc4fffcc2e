//! One front door for every dataset layout: a serde [`DatasetConfig`]
//! (name, root, layout) opens a [`DatasetSource`], which lists train/test
//! instances and turns them into [`Sample`]s.
//!
//! CLI names ([`DatasetConfig::from_cli`]): `linemod`, `occ-linemod` (alias
//! `lmo`), `ycbv`, and `bop:<dir>` for any BOP dataset. The layout of a named
//! dataset is detected from its root: `camera*.json` + `models/models_info.json`
//! → BOP; `data/` + `models/models_info.yml` → DenseFusion
//! `Linemod_preprocessed`; `classes.txt` / `image_sets/` / `*-meta.mat` frames
//! → YCB-Video original.
//!
//! Instances per layout:
//! - BOP: every `scene_gt` entry of the split (`test`, `train`, `train_pbr`, ...),
//!   mask `mask_visib`, crop from the mask; objects with no `models_info` entry skipped.
//! - DenseFusion LineMOD: each object's own sequence, `train.txt` / `test.txt`,
//!   GT `obj_bb` as crop box, training mask for train, SegNet label for test.
//! - DenseFusion LM-O (name `lmo`/`occ-linemod`): train = the 8 objects'
//!   sequences (train + test lists); test = the other objects of `data/02`
//!   (reference §5.2), mask `data/02/mask_all/XXXX.png` at the object's grey
//!   value (21, 106, 128, 170, 191, 213, 234, 255 in object order).
//! - YCB-Video: the frames of the list file (`train_data_list.txt` /
//!   `test_data_list.txt`, or `image_sets/{train,keyframe}.txt`), every
//!   annotated instance of each frame (the meta files are read when listing).

use std::path::{Path, PathBuf};

use bipose_geom::ModelToCamera;
use rand::Rng;
use serde::{Deserialize, Serialize};

use crate::bop::BopDataset;
use crate::error::DataError;
use crate::frame::{load_mask, Frame, Mask, MaskRule};
use crate::linemod::{LinemodPreprocessed, LINEMOD_OBJECTS, LMO_OBJECTS};
use crate::preprocess::{make_sample, ObjectInfo, PreprocessConfig};
use crate::sample::{ObjectModel, Sample, SampleOrigin};
use crate::ycb::{read_list, YcbVideo, DENSEFUSION_SYMMETRIC_CLASSES};

/// The on-disk layout of a dataset.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Layout {
    /// BOP format.
    Bop,
    /// DenseFusion `Linemod_preprocessed`.
    Densefusion,
    /// Original `YCB_Video_Dataset`.
    YcbvOriginal,
}

/// Which YCB-Video classes count as symmetric (scored with ADD-S).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum YcbSymmetric {
    /// PoseCNN's five classes (024_bowl, 036_wood_block, 051_large_clamp,
    /// 052_extra_large_clamp, 061_foam_brick = 13, 16, 19, 20, 21): the
    /// literature's YCB-V tables (PoseCNN, DenseFusion, BiCo-Net).
    #[default]
    Posecnn,
    /// BOP's list ([`crate::bop::known_symmetric_ids`] of `ycbv`:
    /// 1, 13, 14, 16, 18, 19, 20, 21).
    Bop,
}

impl YcbSymmetric {
    /// The 1-based class ids of the set.
    pub fn ids(self) -> Vec<u32> {
        match self {
            YcbSymmetric::Posecnn => DENSEFUSION_SYMMETRIC_CLASSES.to_vec(),
            YcbSymmetric::Bop => crate::bop::known_symmetric_ids("ycbv")
                .map(<[u32]>::to_vec)
                .unwrap_or_default(),
        }
    }

    /// Parses `posecnn` or `bop`.
    pub fn parse(s: &str) -> Result<Self, DataError> {
        match s {
            "posecnn" => Ok(Self::Posecnn),
            "bop" => Ok(Self::Bop),
            other => Err(DataError::invalid(
                "YCB-V symmetric set",
                format!("`{other}` (expected posecnn or bop)"),
            )),
        }
    }
}

/// A dataset to open.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct DatasetConfig {
    /// `linemod`, `lmo`, `ycbv` or a BOP dataset's name.
    pub name: String,
    /// The root folder.
    pub root: PathBuf,
    /// The layout.
    pub layout: Layout,
    /// BOP split used for training (default `train`).
    #[serde(default)]
    pub train_split: Option<String>,
    /// BOP split used for testing (default `test`).
    #[serde(default)]
    pub test_split: Option<String>,
    /// BOP: the full silhouette `mask/` instead of `mask_visib/`.
    #[serde(default)]
    pub full_masks: bool,
    /// YCB-Video: a frame list that replaces the default test list, e.g. the
    /// toolbox's `keyframe.txt` (lines `0048/000001`).
    #[serde(default)]
    pub test_list: Option<PathBuf>,
    /// YCB-Video (either layout; a BOP root named `ycbv`): which classes are
    /// symmetric. The BOP19 score keeps `models_info.json`'s symmetries.
    #[serde(default)]
    pub ycb_symmetric: YcbSymmetric,
}

/// Whether `dir` holds a `*-meta.mat` file.
fn has_meta_mat(dir: &Path) -> bool {
    crate::bop::list_dir(dir)
        .map(|l| {
            l.iter().any(|p| {
                p.file_name()
                    .is_some_and(|n| n.to_string_lossy().ends_with("-meta.mat"))
            })
        })
        .unwrap_or(false)
}

/// Detects the layout of `root` (see the module doc). The error says what
/// was looked for, for each layout, and where.
pub fn detect_layout(root: &Path) -> Result<Layout, DataError> {
    if !root.is_dir() {
        return Err(DataError::Missing {
            path: root.to_path_buf(),
            what: "dataset folder".into(),
        });
    }
    let has_bop_cam = root.join("camera.json").is_file()
        || crate::bop::list_dir(root)
            .map(|l| {
                l.iter().any(|p| {
                    p.file_name()
                        .is_some_and(|n| n.to_string_lossy().starts_with("camera_"))
                })
            })
            .unwrap_or(false);
    if has_bop_cam && root.join("models/models_info.json").is_file() {
        return Ok(Layout::Bop);
    }
    let data = root.join("data");
    if data.is_dir() && root.join("models/models_info.yml").is_file() {
        return Ok(Layout::Densefusion);
    }
    let ycb_frames = data.is_dir()
        && (has_meta_mat(&data)
            || crate::bop::list_dir(&data)
                .map(|l| l.iter().any(|p| p.is_dir() && has_meta_mat(p)))
                .unwrap_or(false));
    if root.join("classes.txt").is_file() || root.join("image_sets").is_dir() || ycb_frames {
        return Ok(Layout::YcbvOriginal);
    }
    Err(DataError::Missing {
        path: root.to_path_buf(),
        what: "a dataset layout: camera.json + models/models_info.json (BOP), \
               data/ + models/models_info.yml (DenseFusion Linemod_preprocessed), \
               or classes.txt / image_sets/ / data/[NNNN/]NNNNNN-meta.mat (YCB-Video)"
            .into(),
    })
}

impl DatasetConfig {
    /// From a CLI name (`linemod`, `occ-linemod`/`lmo`, `ycbv`, `bop:<dir>`)
    /// and a root (required except for `bop:<dir>`, whose dir is the root).
    pub fn from_cli(name: &str, root: Option<&Path>) -> Result<Self, DataError> {
        let (canon, root) = if let Some(dir) = name.strip_prefix("bop:") {
            let r = PathBuf::from(dir);
            let n = r
                .file_name()
                .map(|n| n.to_string_lossy().to_ascii_lowercase())
                .unwrap_or_default();
            (n, root.map(Path::to_path_buf).unwrap_or(r))
        } else {
            let canon = match name {
                "linemod" | "lm" => "lm",
                "occ-linemod" | "lmo" => "lmo",
                "ycbv" | "ycb" => "ycbv",
                other => {
                    return Err(DataError::invalid(
                        "dataset name",
                        format!(
                            "`{other}` (expected linemod, occ-linemod, lmo, ycbv or bop:<dir>)"
                        ),
                    ))
                }
            };
            let root = root.ok_or_else(|| {
                DataError::invalid("dataset root", format!("`{name}` needs a root folder"))
            })?;
            (canon.to_string(), root.to_path_buf())
        };
        let layout = detect_layout(&root)?;
        Ok(Self {
            name: canon,
            root,
            layout,
            train_split: None,
            test_split: None,
            full_masks: false,
            test_list: None,
            ycb_symmetric: YcbSymmetric::default(),
        })
    }
}

/// Train or test.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Split {
    /// Training instances.
    Train,
    /// Test instances.
    Test,
}

/// One instance of any layout.
#[derive(Debug, Clone, PartialEq, Eq, Hash)]
pub enum InstanceId {
    /// A BOP `scene_gt` entry.
    Bop {
        /// Split folder.
        split: String,
        /// Scene id.
        scene_id: u32,
        /// Image id.
        im_id: u32,
        /// Index in the image's list.
        gt_idx: u32,
        /// Object id.
        obj_id: u32,
    },
    /// A DenseFusion LineMOD frame (`folder` = sequence; 2 for LM-O test).
    Linemod {
        /// `data/NN` folder.
        folder: u32,
        /// Frame number.
        im_id: u32,
        /// Index in the frame's gt.yml list.
        gt_idx: u32,
        /// Object id.
        obj_id: u32,
        /// Test instance (SegNet / mask_all mask) rather than training.
        test: bool,
    },
    /// A YCB-Video frame instance.
    Ycb {
        /// List entry, e.g. `data/0048/000001`.
        entry: String,
        /// Index in the meta file.
        inst_idx: u32,
        /// 1-based class index (= object id).
        cls: u32,
    },
}

impl InstanceId {
    /// The object id.
    pub fn obj_id(&self) -> u32 {
        match self {
            InstanceId::Bop { obj_id, .. } | InstanceId::Linemod { obj_id, .. } => *obj_id,
            InstanceId::Ycb { cls, .. } => *cls,
        }
    }
}

/// The images and annotation of one instance, before preprocessing.
#[derive(Debug, Clone)]
pub struct RawInstance {
    /// The RGB-D frame.
    pub frame: Frame,
    /// The instance mask.
    pub mask: Mask,
    /// The GT pose, metres.
    pub gt: Option<ModelToCamera>,
    /// Object facts and the crop box.
    pub info: ObjectInfo,
}

/// An opened dataset of any layout.
#[derive(Debug)]
pub enum DatasetSource {
    /// BOP.
    Bop {
        /// The dataset.
        ds: BopDataset,
        /// Training split folder.
        train_split: String,
        /// Test split folder.
        test_split: String,
        /// `mask/` instead of `mask_visib/`.
        full_masks: bool,
        /// The symmetric ids when they replace BOP's (YCB-V: [`YcbSymmetric`]).
        symmetric: Option<Vec<u32>>,
    },
    /// DenseFusion `Linemod_preprocessed` (LineMOD, or LM-O when `lmo`).
    Linemod {
        /// The dataset.
        ds: LinemodPreprocessed,
        /// BiCo-Net's LM-O protocol.
        lmo: bool,
    },
    /// YCB-Video original.
    Ycb {
        /// The dataset.
        ds: YcbVideo,
        /// The symmetric classes (1-based).
        symmetric: Vec<u32>,
        /// A test frame list replacing the default one (keyframes).
        test_list: Option<PathBuf>,
    },
}

/// Normalises a list entry: `0048/000001` (the toolbox's `image_sets` form) →
/// `data/0048/000001`; entries that already start with `data` are kept.
fn ycb_entry(e: String) -> String {
    if e.starts_with("data") {
        e
    } else {
        format!("data/{e}")
    }
}

/// Every `*-meta.mat` frame under `root/data` (one level of video folders, or
/// flat), as list entries, sorted: the test list of a root without list files.
fn ycb_scan(root: &Path) -> Result<Vec<String>, DataError> {
    let data = root.join("data");
    let mut out = Vec::new();
    let mut push = |dir: &Path, prefix: &str| -> Result<(), DataError> {
        for p in crate::bop::list_dir(dir)? {
            let name = p
                .file_name()
                .map(|n| n.to_string_lossy().into_owned())
                .unwrap_or_default();
            if let Some(stem) = name.strip_suffix("-meta.mat") {
                out.push(format!("{prefix}{stem}"));
            }
        }
        Ok(())
    };
    if data.is_dir() {
        push(&data, "data/")?;
        for p in crate::bop::list_dir(&data)? {
            if p.is_dir() {
                let v = p
                    .file_name()
                    .map(|n| n.to_string_lossy().into_owned())
                    .unwrap_or_default();
                push(&p, &format!("data/{v}/"))?;
            }
        }
    }
    out.sort();
    Ok(out)
}

/// Parses the (video, frame) numbers of a list entry (`data/0048/000001` →
/// (48, 1); a flat `data/000001` → (0, 1)).
pub fn ycb_entry_ids(entry: &str) -> (u32, u32) {
    let mut parts = entry.trim_matches('/').rsplit('/');
    let im = parts.next().and_then(|s| s.parse().ok()).unwrap_or(0);
    let scene = parts.next().and_then(|s| s.parse().ok()).unwrap_or(0);
    (scene, im)
}

fn ycb_list(root: &Path, split: Split, test_list: Option<&Path>) -> Result<Vec<String>, DataError> {
    if let (Split::Test, Some(p)) = (split, test_list) {
        return Ok(read_list(p)?.into_iter().map(ycb_entry).collect());
    }
    let names: &[&str] = match split {
        Split::Train => &["train_data_list.txt", "image_sets/train.txt"],
        Split::Test => &["test_data_list.txt", "image_sets/keyframe.txt"],
    };
    for n in names {
        let p = root.join(n);
        if p.is_file() {
            // image_sets lists are `0048/000001`: prefix data/.
            return Ok(read_list(&p)?.into_iter().map(ycb_entry).collect());
        }
    }
    if split == Split::Test {
        let found = ycb_scan(root)?;
        if !found.is_empty() {
            return Ok(found);
        }
    }
    Err(DataError::Missing {
        path: root.join(names[0]),
        what: format!("{split:?} frame list"),
    })
}

/// The instances of BOP split `name` whose object has a model, in the dataset's order.
fn bop_instances(ds: &BopDataset, name: &str) -> Result<Vec<InstanceId>, DataError> {
    let known = ds.object_ids();
    Ok(ds
        .instances(name)?
        .into_iter()
        .filter(|i| known.contains(&i.obj_id))
        .map(|i| InstanceId::Bop {
            split: name.to_string(),
            scene_id: i.scene_id,
            im_id: i.im_id,
            gt_idx: i.gt_idx,
            obj_id: i.obj_id,
        })
        .collect())
}

impl DatasetSource {
    /// Opens the dataset of `cfg`.
    pub fn open(cfg: &DatasetConfig) -> Result<Self, DataError> {
        Ok(match cfg.layout {
            Layout::Bop => DatasetSource::Bop {
                ds: BopDataset::open_named(&cfg.root, &cfg.name)?,
                train_split: cfg.train_split.clone().unwrap_or_else(|| "train".into()),
                test_split: cfg.test_split.clone().unwrap_or_else(|| "test".into()),
                full_masks: cfg.full_masks,
                symmetric: (cfg.name == "ycbv").then(|| cfg.ycb_symmetric.ids()),
            },
            Layout::Densefusion => DatasetSource::Linemod {
                ds: LinemodPreprocessed::open(&cfg.root)?,
                lmo: cfg.name == "lmo",
            },
            Layout::YcbvOriginal => DatasetSource::Ycb {
                ds: YcbVideo::open(&cfg.root)?,
                symmetric: cfg.ycb_symmetric.ids(),
                test_list: cfg.test_list.clone(),
            },
        })
    }

    /// Object ids of the dataset.
    pub fn object_ids(&self) -> Vec<u32> {
        match self {
            DatasetSource::Bop { ds, .. } => ds.object_ids(),
            DatasetSource::Linemod { lmo: true, .. } => LMO_OBJECTS.to_vec(),
            DatasetSource::Linemod { .. } => LINEMOD_OBJECTS.to_vec(),
            DatasetSource::Ycb { ds, .. } => (1..=ds.classes().len() as u32).collect(),
        }
    }

    /// Whether `obj` is symmetric.
    pub fn is_symmetric(&self, obj: u32) -> bool {
        match self {
            DatasetSource::Bop {
                symmetric: Some(ids),
                ..
            } => ids.contains(&obj),
            DatasetSource::Bop { ds, .. } => ds.is_symmetric(obj),
            DatasetSource::Linemod { .. } => LinemodPreprocessed::is_symmetric(obj),
            DatasetSource::Ycb { symmetric, .. } => symmetric.contains(&obj),
        }
    }

    /// Diameter of `obj`, metres (YCB: computed from `points.xyz`).
    pub fn diameter(&self, obj: u32) -> Result<f64, DataError> {
        match self {
            DatasetSource::Bop { ds, .. } => ds
                .models_info()
                .get(&obj)
                .map(|m| m.diameter)
                .ok_or_else(|| DataError::Field {
                    path: ds.root().join("models/models_info.json"),
                    field: format!("\"{obj}\""),
                    expected: "an entry".into(),
                    got: "none".into(),
                }),
            DatasetSource::Linemod { ds, .. } => ds.diameter(obj),
            DatasetSource::Ycb { ds, .. } => Ok(ds.model_points(obj)?.diameter()),
        }
    }

    /// The model points of `obj` (`n` points, fixed by `seed`).
    pub fn object_model(&self, obj: u32, n: usize, seed: u64) -> Result<ObjectModel, DataError> {
        match self {
            DatasetSource::Bop { ds, .. } => {
                let mut m = ds.load_object_model(obj, n, seed)?;
                m.symmetric = self.is_symmetric(obj);
                Ok(m)
            }
            DatasetSource::Linemod { ds, .. } => ds.load_object_model(obj, n, seed),
            DatasetSource::Ycb { ds, .. } => {
                // `points.xyz` is the protocol's point set (ADD/ADD-S and the diameter); the
                // network's and ICP's points are sampled on the textured mesh, so they carry
                // the object's colours. Without `textured.obj` they come from `points.xyz`
                // (uncoloured).
                let xyz = ds.model_points(obj)?;
                let d = xyz.diameter();
                let sym = self.is_symmetric(obj);
                let mesh = match ds.model_mesh(obj) {
                    Ok(mesh) => mesh,
                    Err(DataError::Missing { .. }) => xyz.clone(),
                    Err(e) => return Err(e),
                };
                let mut m = crate::object_model::build_object_model(obj, &mesh, n, seed, d, sym)?;
                m.eval_points = xyz.positions;
                Ok(m)
            }
        }
    }

    /// The instances of a split, in a fixed order.
    pub fn instances(&self, split: Split) -> Result<Vec<InstanceId>, DataError> {
        match self {
            DatasetSource::Bop {
                ds,
                train_split,
                test_split,
                ..
            } => {
                let name = if split == Split::Train {
                    train_split
                } else {
                    test_split
                };
                bop_instances(ds, name)
            }
            DatasetSource::Linemod { ds, lmo } => {
                let mut out = Vec::new();
                if *lmo && split == Split::Test {
                    for i in ds.lmo_test_instances()? {
                        out.push(InstanceId::Linemod {
                            folder: 2,
                            im_id: i.im_id,
                            gt_idx: i.gt_idx,
                            obj_id: i.obj_id,
                            test: true,
                        });
                    }
                    return Ok(out);
                }
                let objs = if *lmo {
                    LMO_OBJECTS.to_vec()
                } else {
                    LINEMOD_OBJECTS.to_vec()
                };
                let present = ds.objects()?;
                for obj in objs.into_iter().filter(|o| present.contains(o)) {
                    let lists: &[&str] = match (lmo, split) {
                        (true, _) => &["train", "test"],
                        (false, Split::Train) => &["train"],
                        (false, Split::Test) => &["test"],
                    };
                    let gt = ds.gt(obj)?;
                    for l in lists {
                        for im in ds.frame_list(obj, l)? {
                            let gt_idx = match gt.get(&im) {
                                Some(list) if obj == 2 => {
                                    list.iter().position(|e| e.obj_id == 2).unwrap_or(0)
                                }
                                _ => 0,
                            } as u32;
                            out.push(InstanceId::Linemod {
                                folder: obj,
                                im_id: im,
                                gt_idx,
                                obj_id: obj,
                                test: split == Split::Test && !*lmo,
                            });
                        }
                    }
                }
                Ok(out)
            }
            DatasetSource::Ycb { ds, test_list, .. } => {
                let mut out = Vec::new();
                for entry in ycb_list(ds.root(), split, test_list.as_deref())? {
                    let meta = ds.meta(&entry)?;
                    for (k, &cls) in meta.cls_indexes.iter().enumerate() {
                        out.push(InstanceId::Ycb {
                            entry: entry.clone(),
                            inst_idx: k as u32,
                            cls,
                        });
                    }
                }
                Ok(out)
            }
        }
    }

    /// Loads the images and annotation of one instance.
    pub fn load_instance(&self, id: &InstanceId) -> Result<RawInstance, DataError> {
        let obj = id.obj_id();
        let diameter = self.diameter(obj)?;
        let symmetric = self.is_symmetric(obj);
        match (self, id) {
            (
                DatasetSource::Bop { ds, full_masks, .. },
                InstanceId::Bop {
                    split,
                    scene_id,
                    im_id,
                    gt_idx,
                    ..
                },
            ) => {
                let scene = ds.scene(split, *scene_id)?;
                let frame = ds.load_frame(split, *scene_id, *im_id)?;
                let mask = if *full_masks {
                    ds.load_mask(split, *scene_id, *im_id, *gt_idx)?
                } else {
                    ds.load_mask_visib(split, *scene_id, *im_id, *gt_idx)?
                };
                let info = ObjectInfo {
                    obj_id: obj,
                    diameter,
                    symmetric,
                    bbox: None,
                    origin: SampleOrigin {
                        scene_id: *scene_id,
                        im_id: *im_id,
                        gt_idx: *gt_idx,
                    },
                };
                Ok(RawInstance {
                    frame,
                    mask,
                    gt: scene.pose(*im_id, *gt_idx as usize),
                    info,
                })
            }
            (
                DatasetSource::Linemod { ds, lmo },
                InstanceId::Linemod {
                    folder,
                    im_id,
                    gt_idx,
                    test,
                    ..
                },
            ) => {
                let gt = ds.gt(*folder)?;
                let entry = gt
                    .get(im_id)
                    .and_then(|l| l.get(*gt_idx as usize))
                    .cloned()
                    .ok_or_else(|| DataError::Field {
                        path: ds.root().join(format!("data/{folder:02}/gt.yml")),
                        field: format!("{im_id}[{gt_idx}]"),
                        expected: "an entry".into(),
                        got: "none".into(),
                    })?;
                let frame = ds.load_frame(*folder, *im_id)?;
                let mask = if *lmo && *folder == 2 && *test {
                    let pos = LMO_OBJECTS.iter().position(|&o| o == obj).unwrap_or(0);
                    let grey = [21u8, 106, 128, 170, 191, 213, 234, 255][pos];
                    load_mask(
                        &ds.root().join(format!("data/02/mask_all/{im_id:04}.png")),
                        MaskRule::Equals(grey),
                    )?
                } else if *test {
                    ds.load_segnet_mask(*folder, *im_id)?
                } else {
                    ds.load_mask(*folder, *im_id)?
                };
                // The GT box crops training frames (DenseFusion); test crops come from
                // the mask, as with predicted segmentation.
                let info = ObjectInfo {
                    obj_id: obj,
                    diameter,
                    symmetric,
                    bbox: (!*test).then_some(entry.obj_bb),
                    origin: SampleOrigin {
                        scene_id: *folder,
                        im_id: *im_id,
                        gt_idx: *gt_idx,
                    },
                };
                Ok(RawInstance {
                    frame,
                    mask,
                    gt: Some(entry.pose()),
                    info,
                })
            }
            (
                DatasetSource::Ycb { ds, .. },
                InstanceId::Ycb {
                    entry,
                    inst_idx,
                    cls,
                },
            ) => {
                let f = ds.load_frame(entry)?;
                let gt = f.meta.poses.get(*inst_idx as usize).copied();
                let mask = f.class_mask(*cls);
                let (scene_id, im_id) = ycb_entry_ids(entry);
                let info = ObjectInfo {
                    obj_id: *cls,
                    diameter,
                    symmetric,
                    bbox: None,
                    origin: SampleOrigin {
                        scene_id,
                        im_id,
                        gt_idx: *inst_idx,
                    },
                };
                Ok(RawInstance {
                    frame: f.frame,
                    mask,
                    gt,
                    info,
                })
            }
            _ => Err(DataError::invalid(
                "instance",
                format!("{id:?} does not belong to this dataset's layout"),
            )),
        }
    }

    /// Loads, augments ([`crate::augment::augment_frame`] with `occluders`,
    /// the `(rgb, mask)` pairs of other instances), preprocesses, and applies the
    /// pose augmentation ([`crate::augment::augment_pose`]) of one training instance.
    pub fn training_sample(
        &self,
        id: &InstanceId,
        pcfg: &PreprocessConfig,
        acfg: &crate::augment::AugmentConfig,
        occluders: &[(image::RgbImage, Mask)],
        rng: &mut impl Rng,
    ) -> Result<Sample, DataError> {
        let mut raw = self.load_instance(id)?;
        raw.info.bbox = crate::augment::augment_frame(
            &mut raw.frame,
            &mut raw.mask,
            raw.info.bbox,
            acfg,
            occluders,
            rng,
        );
        let mut s = make_sample(&raw.frame, &raw.mask, raw.gt, &raw.info, pcfg, rng)?;
        if acfg.enabled {
            crate::augment::augment_pose(&mut s, acfg.pose_rot_deg, acfg.pose_trans_m, rng);
        }
        Ok(s)
    }

    /// The layout.
    pub fn layout(&self) -> Layout {
        match self {
            DatasetSource::Bop { .. } => Layout::Bop,
            DatasetSource::Linemod { .. } => Layout::Densefusion,
            DatasetSource::Ycb { .. } => Layout::YcbvOriginal,
        }
    }

    /// The root folder.
    pub fn root(&self) -> &Path {
        match self {
            DatasetSource::Bop { ds, .. } => ds.root(),
            DatasetSource::Linemod { ds, .. } => ds.root(),
            DatasetSource::Ycb { ds, .. } => ds.root(),
        }
    }

    /// The BOP dataset, for a BOP layout.
    pub fn bop(&self) -> Option<&BopDataset> {
        match self {
            DatasetSource::Bop { ds, .. } => Some(ds),
            _ => None,
        }
    }

    /// The test split's folder name (BOP), or `test`.
    pub fn test_split(&self) -> &str {
        match self {
            DatasetSource::Bop { test_split, .. } => test_split,
            _ => "test",
        }
    }

    /// The instances of several training splits: for BOP each named split
    /// folder in turn (`train`, `train_pbr`, ...); the other layouts have one
    /// training list each and take no split names (an error names the
    /// layout when some are given other than `train`).
    pub fn train_instances(&self, splits: &[String]) -> Result<Vec<InstanceId>, DataError> {
        match self {
            DatasetSource::Bop { ds, .. } => {
                let mut out = Vec::new();
                for name in splits {
                    out.extend(bop_instances(ds, name)?);
                }
                Ok(out)
            }
            _ => {
                if let Some(other) = splits.iter().find(|s| s.as_str() != "train") {
                    return Err(DataError::invalid(
                        "dataset.train_splits",
                        format!(
                            "`{other}`: a {:?} root has one training list, `train` (--set 'dataset.train_splits=[\"train\"]')",
                            self.layout()
                        ),
                    ));
                }
                self.instances(Split::Train)
            }
        }
    }

    /// `(scene_id, im_id, gt_idx, obj_id)` of an instance as results files
    /// name it: BOP scene and image; LineMOD `data/NN` folder and frame;
    /// YCB-Video video and frame ([`ycb_entry_ids`]).
    pub fn instance_key(id: &InstanceId) -> (u32, u32, u32, u32) {
        match id {
            InstanceId::Bop {
                scene_id,
                im_id,
                gt_idx,
                obj_id,
                ..
            } => (*scene_id, *im_id, *gt_idx, *obj_id),
            InstanceId::Linemod {
                folder,
                im_id,
                gt_idx,
                obj_id,
                ..
            } => (*folder, *im_id, *gt_idx, *obj_id),
            InstanceId::Ycb {
                entry,
                inst_idx,
                cls,
            } => {
                let (s, i) = ycb_entry_ids(entry);
                (s, i, *inst_idx, *cls)
            }
        }
    }

    /// The instance of object `obj` in image `(scene, im)` as results files name it
    /// ([`Self::instance_key`]; the first one when the image has several), found from the
    /// annotation without listing the dataset. BOP: the test split; LineMOD: the sequence's
    /// test mask (SegNet, or LM-O's `mask_all` in `data/02`); YCB-Video: `data/<scene:04>/<im:06>`,
    /// or the flat `data/<im:06>` for scene 0.
    pub fn find_instance(&self, scene: u32, im: u32, obj: u32) -> Result<InstanceId, DataError> {
        let none = |path: PathBuf| DataError::Field {
            path,
            field: format!("image {im}"),
            expected: format!("an instance of object {obj}"),
            got: "none".into(),
        };
        match self {
            DatasetSource::Bop { ds, test_split, .. } => {
                let sc = ds.scene(test_split, scene)?;
                let k = sc
                    .gt
                    .get(&im)
                    .and_then(|l| l.iter().position(|e| e.obj_id == obj))
                    .ok_or_else(|| none(sc.dir.join("scene_gt.json")))?;
                Ok(InstanceId::Bop {
                    split: test_split.clone(),
                    scene_id: scene,
                    im_id: im,
                    gt_idx: k as u32,
                    obj_id: obj,
                })
            }
            DatasetSource::Linemod { ds, lmo } => {
                let gt = ds.gt(scene)?;
                let k = gt
                    .get(&im)
                    .and_then(|l| l.iter().position(|e| e.obj_id == obj))
                    .ok_or_else(|| none(ds.root().join(format!("data/{scene:02}/gt.yml"))))?;
                Ok(InstanceId::Linemod {
                    folder: scene,
                    im_id: im,
                    gt_idx: k as u32,
                    obj_id: obj,
                    test: !*lmo || scene == 2,
                })
            }
            DatasetSource::Ycb { ds, .. } => {
                let entry = if scene == 0 {
                    format!("data/{im:06}")
                } else {
                    format!("data/{scene:04}/{im:06}")
                };
                let meta = ds.meta(&entry)?;
                let k = meta
                    .cls_indexes
                    .iter()
                    .position(|&c| c == obj)
                    .ok_or_else(|| none(ds.root().join(format!("{entry}-meta.mat"))))?;
                Ok(InstanceId::Ycb {
                    entry,
                    inst_idx: k as u32,
                    cls: obj,
                })
            }
        }
    }

    /// The GT pose of an instance, read from the annotation only (no image).
    pub fn gt_pose(&self, id: &InstanceId) -> Result<ModelToCamera, DataError> {
        let missing = |path: PathBuf, field: String| DataError::Field {
            path,
            field,
            expected: "a GT pose".into(),
            got: "none".into(),
        };
        match (self, id) {
            (
                DatasetSource::Bop { ds, .. },
                InstanceId::Bop {
                    split,
                    scene_id,
                    im_id,
                    gt_idx,
                    ..
                },
            ) => ds
                .scene(split, *scene_id)?
                .pose(*im_id, *gt_idx as usize)
                .ok_or_else(|| {
                    missing(
                        ds.root()
                            .join(format!("{split}/{scene_id:06}/scene_gt.json")),
                        format!("{im_id}[{gt_idx}]"),
                    )
                }),
            (
                DatasetSource::Linemod { ds, .. },
                InstanceId::Linemod {
                    folder,
                    im_id,
                    gt_idx,
                    ..
                },
            ) => ds
                .gt(*folder)?
                .get(im_id)
                .and_then(|l| l.get(*gt_idx as usize))
                .map(|e| e.pose())
                .ok_or_else(|| {
                    missing(
                        ds.root().join(format!("data/{folder:02}/gt.yml")),
                        format!("{im_id}[{gt_idx}]"),
                    )
                }),
            (
                DatasetSource::Ycb { ds, .. },
                InstanceId::Ycb {
                    entry, inst_idx, ..
                },
            ) => ds
                .meta(entry)?
                .poses
                .get(*inst_idx as usize)
                .copied()
                .ok_or_else(|| {
                    missing(
                        ds.root().join(format!("{entry}-meta.mat")),
                        format!("poses[{inst_idx}]"),
                    )
                }),
            _ => Err(DataError::invalid(
                "instance",
                format!("{id:?} does not belong to this dataset's layout"),
            )),
        }
    }

    /// The points ADD / ADD-S are computed on, metres: BOP `models_eval/`
    /// (else `models/`) vertices, LineMOD `models/obj_NN.ply` vertices,
    /// YCB-Video `points.xyz` (the points PoseCNN's and DenseFusion's
    /// evaluation use).
    pub fn eval_points(&self, obj: u32) -> Result<Vec<nalgebra::Vector3<f64>>, DataError> {
        let mesh = match self {
            DatasetSource::Bop { ds, .. } => {
                let p = if ds.model_eval_path(obj).is_file() {
                    ds.model_eval_path(obj)
                } else {
                    ds.model_path(obj)
                };
                crate::mesh::load_mesh(&p, 0.001)?
            }
            DatasetSource::Linemod { ds, .. } => {
                crate::mesh::load_mesh(&ds.model_path(obj), 0.001)?
            }
            DatasetSource::Ycb { ds, .. } => ds.model_points(obj)?,
        };
        Ok(mesh.positions)
    }

    /// The visible fraction of a BOP instance (`scene_gt_info.json`); `None`
    /// for the other layouts or when the file lacks the entry.
    pub fn visib_fract(&self, id: &InstanceId) -> Result<Option<f64>, DataError> {
        match (self, id) {
            (
                DatasetSource::Bop { ds, .. },
                InstanceId::Bop {
                    split,
                    scene_id,
                    im_id,
                    gt_idx,
                    ..
                },
            ) => Ok(ds
                .scene(split, *scene_id)?
                .gt_info
                .get(im_id)
                .and_then(|l| l.get(*gt_idx as usize))
                .map(|i| i.visib_fract)),
            _ => Ok(None),
        }
    }

    /// Loads and preprocesses one instance (no augmentation).
    pub fn sample(
        &self,
        id: &InstanceId,
        cfg: &PreprocessConfig,
        rng: &mut impl Rng,
    ) -> Result<Sample, DataError> {
        let raw = self.load_instance(id)?;
        make_sample(&raw.frame, &raw.mask, raw.gt, &raw.info, cfg, rng)
    }
}
