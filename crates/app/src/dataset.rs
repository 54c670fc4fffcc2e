//! Dataset sources for training and evaluation: a config ([`DatasetConfig`]) → a root folder
//! ([`resolve_root`]) → a [`Source`] that yields preprocessed [`Sample`]s and the per-object
//! [`ObjectModel`]s.
//!
//! Two kinds of source:
//! - **Real** (`kind = real`; `bop` is the old name and still accepted): a dataset on disk, opened
//!   through the one front door [`open_real`] → [`bipose_data::DatasetSource`], whose layout is
//!   detected from the files: BOP (`lm`, `lmo`, `ycbv` or any BOP dataset, any split such as
//!   `train_pbr` / `train_real` / `train_synt`), DenseFusion `Linemod_preprocessed` (LineMOD, and
//!   LM-O through `data/02` when the name is `occ-linemod` / `lmo`), or the YCB-Video original
//!   layout. Training instances are those of `train_splits` (every `val_every`-th one held out
//!   for validation), each read from disk, augmented (`dataset.augment`, on by default:
//!   [`AugmentConfig::real_data`]) and preprocessed (`bipose_data::make_sample`); `crate::eval`
//!   and `crate::infer` read the test split through the same front door.
//! - **Synthetic** (`kind = synth`): the stored test split is generated once under the root
//!   (`bipose_synth::generate_dataset`, train split empty), training frames are rendered on the
//!   fly from the generator's `Online` stream with a running index, and validation frames from the same
//!   stream at indices `VAL_INDEX_BASE + k`, so neither ever coincides with a test frame.
//!
//! Determinism: the sample of (epoch e, position k) is a pure function of `(seed, e, k)`: its
//! rendering index is `e·samples_per_epoch + k` and its preprocessing RNG is seeded with
//! `mix(seed, e, k)` ([`sample_seed`]). Object models are built from the dataset's `models/` folder
//! with seed 0, so training and evaluation see the same fixed farthest-point sample.

use crate::error::{AppError, AppResult};
use bipose_data::augment::AugmentConfig;
use bipose_data::{
    DatasetSource, Frame, InstanceId, Layout, Mask, ObjectInfo, ObjectModel, PreprocessConfig,
    RawInstance, Sample, SampleOrigin, YcbSymmetric,
};
use bipose_geom::symmetry::SymmetryTransform;
use bipose_synth::seed::mix64;
use bipose_synth::{RenderedFrame, SynthConfig, SynthModel};
use bipose_tensor::seeded_rng;
use serde::{Deserialize, Serialize};
use std::collections::{BTreeMap, HashMap};
use std::path::{Path, PathBuf};
use std::sync::{Arc, Mutex};

/// First on-the-fly index of the synthetic validation frames (training uses `0..`).
pub const VAL_INDEX_BASE: u64 = 1 << 40;

/// Seed of the object models' surface sampling (fixed, so every command sees the same points).
pub const MODEL_SEED: u64 = 0;

/// Which kind of dataset.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum DatasetKind {
    /// A dataset on disk in any layout the front door detects (BOP, `Linemod_preprocessed`,
    /// YCB-Video original); `"bop"` is accepted as the old name.
    #[serde(alias = "bop")]
    Real,
    /// The procedural / mesh-based generator: stored test split, training rendered on the fly.
    Synth,
}

/// Which mask selects the scene points.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum MaskKind {
    /// `mask_visib/` (the visible part; the BOP and DenseFusion choice).
    Visib,
    /// `mask/` (the whole silhouette).
    Full,
}

fn default_test_split() -> String {
    "test".into()
}

fn default_mask() -> MaskKind {
    MaskKind::Visib
}

/// The dataset part of a run config.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DatasetConfig {
    /// Dataset name: the folder looked for under `$BIPOSE_DATA`.
    pub name: String,
    /// BOP dataset name for the symmetric-object table (`lm`, `lmo`, `ycbv`); `None` = the root
    /// folder's name (other names: symmetries from `models_info.json`).
    #[serde(default)]
    pub bop_name: Option<String>,
    /// The root, used when neither `--root` nor `$BIPOSE_DATA/<name>` gives one.
    #[serde(default)]
    pub root: Option<PathBuf>,
    /// BOP or synthetic.
    pub kind: DatasetKind,
    /// BOP training splits (e.g. `["train"]`, `["train_real", "train_synt"]`).
    #[serde(default)]
    pub train_splits: Vec<String>,
    /// The test split (`test`).
    #[serde(default = "default_test_split")]
    pub test_split: String,
    /// Object ids to use (empty = every object of the dataset).
    #[serde(default)]
    pub objects: Vec<u32>,
    /// Visible or full masks.
    #[serde(default = "default_mask")]
    pub mask: MaskKind,
    /// BOP: every `val_every`-th training instance is held out for validation (0 = none).
    #[serde(default)]
    pub val_every: usize,
    /// BOP: training instances with a smaller `visib_fract` are skipped (0 = keep all).
    #[serde(default)]
    pub min_visib_fract: f64,
    /// Synthetic: the generator's configuration (`out` is replaced by the root).
    #[serde(default)]
    pub synth: Option<SynthConfig>,
    /// Real data: the training augmentation (`None` = [`AugmentConfig::real_data`]; give
    /// `{"enabled": false}` to turn it off). Synthetic sets carry their own noise and ignore it.
    #[serde(default)]
    pub augment: Option<AugmentConfig>,
    /// YCB-Video: which classes are symmetric (`posecnn`, the literature's five; or `bop`).
    #[serde(default)]
    pub ycb_symmetric: YcbSymmetric,
    /// Synthetic: samples drawn from each rendered training frame per epoch (each with its own
    /// point sample and augmentation). 1 renders a fresh frame for every sample; R > 1 renders
    /// `samples_per_epoch / R` frames per epoch and keeps them in memory (about 2 MB each at
    /// 640×480), which cuts the rendering cost R-fold.
    #[serde(default = "default_frame_reuse")]
    pub frame_reuse: usize,
    /// Synthetic: render each training frame only in the window around its target
    /// (`bipose_synth::frame::render_frame_window`: the target's projected bbox plus the crop
    /// rule's margin) instead of the full camera frame. The crop, the points and the scene are
    /// the same; the per-pixel noise draws differ, so a run with it is not bit-identical to one
    /// without. Validation frames are always rendered full.
    #[serde(default)]
    pub render_window: bool,
    /// Synthetic: real training frames mixed into the rendered stream (`None`: renders only).
    #[serde(default)]
    pub real_mix: Option<RealMix>,
    /// Synthetic: how often each object is the training target, relative to the others
    /// (object id → a whole number ≥ 1; objects not named count 1). `{"6": 4}` makes object 6
    /// the target of four times as many renders as each other object. Empty: every object alike.
    #[serde(default, skip_serializing_if = "BTreeMap::is_empty")]
    pub object_weights: BTreeMap<u32, u32>,
}

/// Real training frames mixed into a synthetic training stream: each training sample is,
/// with probability `share`, a real training instance (augmented) of the same objects
/// instead of a render. The real dataset must use the synthetic set's object ids and model
/// frame (as YCB-Video's class ids and meshes do for a set rendered from its `models/`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RealMix {
    /// The real dataset's name (`ycbv`, `lmo`, ...; selects its layout's protocol).
    pub name: String,
    /// Its root.
    pub root: PathBuf,
    /// The splits its training instances come from (a YCB-Video original root: `train`).
    #[serde(default)]
    pub splits: Vec<String>,
    /// Share of the training samples taken from it, 0..1.
    pub share: f64,
    /// The augmentation of its frames (`None` = [`AugmentConfig::real_data`]).
    #[serde(default)]
    pub augment: Option<AugmentConfig>,
}

/// The opened real part of a mixed synthetic stream.
struct MixSource {
    src: DatasetSource,
    train: Vec<InstanceId>,
    share: f64,
    augment: AugmentConfig,
}

fn default_frame_reuse() -> usize {
    1
}

impl DatasetConfig {
    /// Checks the values; the error names the key.
    pub fn validate(&self) -> AppResult<()> {
        let bad = |key: &str, detail: String| {
            Err(AppError::Config {
                key: format!("dataset.{key}"),
                detail,
            })
        };
        if self.name.trim().is_empty() {
            return bad("name", "must not be empty".into());
        }
        if !(1..=1024).contains(&self.frame_reuse) {
            return bad(
                "frame_reuse",
                format!("must be in 1..=1024, got {}", self.frame_reuse),
            );
        }
        if !(0.0..=1.0).contains(&self.min_visib_fract) {
            return bad(
                "min_visib_fract",
                format!("must be in [0, 1], got {}", self.min_visib_fract),
            );
        }
        if let Some(a) = &self.augment {
            a.validate().map_err(|e| AppError::Config {
                key: "dataset.augment".into(),
                detail: e.to_string(),
            })?;
        }
        if let Some(m) = &self.real_mix {
            if self.kind != DatasetKind::Synth {
                return bad(
                    "real_mix",
                    "only a synthetic set mixes in real frames".into(),
                );
            }
            if !(0.0..=1.0).contains(&m.share) {
                return bad(
                    "real_mix.share",
                    format!("must be in [0, 1], got {}", m.share),
                );
            }
            if let Some(a) = &m.augment {
                a.validate().map_err(|e| AppError::Config {
                    key: "dataset.real_mix.augment".into(),
                    detail: e.to_string(),
                })?;
            }
        }
        match self.kind {
            DatasetKind::Real => {
                if self.train_splits.is_empty() {
                    return bad(
                        "train_splits",
                        "a dataset on disk needs at least one training split (`train` for Linemod_preprocessed and YCB-Video)".into(),
                    );
                }
                if self.synth.is_some() {
                    return bad("synth", "only for kind = synth".into());
                }
            }
            DatasetKind::Synth => match &self.synth {
                None => return bad("synth", "kind = synth needs the generator config".into()),
                Some(s) => s.validate().map_err(|e| AppError::Config {
                    key: "dataset.synth".into(),
                    detail: e.to_string(),
                })?,
            },
        }
        Ok(())
    }
}

/// Keys of `input` that `known` (the parsed value serialised back) lacks, as dotted paths: the
/// generator's config ignores unknown keys, so this is how a misspelt one is caught.
pub fn unknown_keys(
    input: &serde_json::Value,
    known: &serde_json::Value,
    prefix: &str,
) -> Vec<String> {
    let mut out = Vec::new();
    if let (serde_json::Value::Object(i), serde_json::Value::Object(k)) = (input, known) {
        for (key, v) in i {
            let path = if prefix.is_empty() {
                key.clone()
            } else {
                format!("{prefix}.{key}")
            };
            match k.get(key) {
                None => out.push(path),
                Some(kv) => out.extend(unknown_keys(v, kv, &path)),
            }
        }
    }
    out
}

/// Parses a generator config from JSON read from `path` (`SynthConfig`, or a run config whose
/// `dataset.synth` is taken, after its `extends` is resolved), with `--set` assignments applied to
/// the generator config; unknown keys are errors.
pub fn synth_config_from_json(text: &str, path: &Path, sets: &[String]) -> AppResult<SynthConfig> {
    let mut v = crate::overrides::parse_config(text, path)?;
    if let Some(inner) = v.get("dataset").and_then(|d| d.get("synth")) {
        v = inner.clone();
    }
    crate::overrides::parse_with_sets(v, sets, |v| parse_synth_value(&v, path, ""))
}

/// Parses and validates a generator config value, rejecting unknown keys (named with `prefix`).
pub fn parse_synth_value(
    v: &serde_json::Value,
    path: &Path,
    prefix: &str,
) -> AppResult<SynthConfig> {
    let cfg: SynthConfig = serde_json::from_value(v.clone()).map_err(|e| AppError::Json {
        path: path.to_path_buf(),
        detail: e.to_string(),
    })?;
    let back = serde_json::to_value(&cfg).map_err(|e| AppError::Json {
        path: path.to_path_buf(),
        detail: e.to_string(),
    })?;
    if let Some(k) = unknown_keys(v, &back, prefix).into_iter().next() {
        return Err(AppError::Config {
            key: k,
            detail: "unknown key".into(),
        });
    }
    cfg.validate().map_err(|e| AppError::Config {
        key: if prefix.is_empty() {
            "synth".into()
        } else {
            prefix.into()
        },
        detail: e.to_string(),
    })?;
    Ok(cfg)
}

/// The folder names a dataset is looked up under in `$BIPOSE_DATA`: its name, its BOP name, and
/// for the named datasets their other names, BOP's folder names first (`occ-linemod` → `lmo`,
/// `linemod` → `lm`) and then the original releases' folders (`Linemod_preprocessed`,
/// `YCB_Video_Dataset`).
pub fn data_folder_names(name: &str, bop_name: Option<&str>) -> Vec<String> {
    let mut out = vec![name.to_string()];
    out.extend(bop_name.map(str::to_string));
    let more: &[&str] = match canonical_name(name).as_str() {
        "lm" => &["linemod", "lm", "Linemod_preprocessed"],
        "lmo" => &["occ-linemod", "lmo", "Linemod_preprocessed"],
        "ycbv" => &["ycbv", "YCB_Video_Dataset"],
        _ => &[],
    };
    out.extend(more.iter().map(|s| s.to_string()));
    let mut seen = std::collections::BTreeSet::new();
    out.retain(|n| seen.insert(n.clone()));
    out
}

/// Picks the dataset root: `--root`, else `$BIPOSE_DATA/<name>` (or another of its folder names,
/// [`data_folder_names`]), else the config's `root`. For a real dataset the folder must exist; a
/// synthetic one is generated where it is missing. A `--root` that does not exist is the error
/// (it overrides the others); without one, the error names all three places.
pub fn resolve_root(cfg: &DatasetConfig, cli_root: Option<&Path>) -> AppResult<PathBuf> {
    let must_exist = cfg.kind == DatasetKind::Real;
    let ok = |p: &Path| !must_exist || p.is_dir();
    if let Some(r) = cli_root {
        if ok(r) {
            return Ok(r.to_path_buf());
        }
        return Err(AppError::Input {
            what: "--root".into(),
            detail: format!(
                "{} {} (the root of dataset `{}`; --root is used instead of $BIPOSE_DATA and the \
                 config's dataset.root)",
                r.display(),
                if r.exists() {
                    "is not a folder"
                } else {
                    "does not exist"
                },
                cfg.name
            ),
        });
    }
    let names = data_folder_names(&cfg.name, cfg.bop_name.as_deref());
    let data = std::env::var_os("BIPOSE_DATA").map(PathBuf::from);
    let env: Vec<PathBuf> = data
        .iter()
        .flat_map(|d| names.iter().map(move |n| d.join(n)))
        .collect();
    if let Some(e) = env.iter().find(|e| e.is_dir()) {
        return Ok(e.clone());
    }
    if let Some(c) = cfg.root.as_deref().filter(|c| ok(c)) {
        return Ok(c.to_path_buf());
    }
    let show = |p: Option<&Path>, unset: &str| match p {
        Some(p) if p.exists() => format!("{} (not a dataset folder)", p.display()),
        Some(p) => format!("{} does not exist", p.display()),
        None => unset.to_string(),
    };
    let env_text = if data.is_none() {
        format!(
            "BIPOSE_DATA not set; it would be looked up as {}",
            names
                .iter()
                .map(|n| format!("$BIPOSE_DATA/{n}"))
                .collect::<Vec<_>>()
                .join(" or ")
        )
    } else {
        env.iter()
            .map(|e| show(Some(e), ""))
            .collect::<Vec<_>>()
            .join(", ")
    };
    Err(AppError::NoDataset {
        name: cfg.name.clone(),
        root: "not given".into(),
        env: env_text,
        config: show(cfg.root.as_deref(), "not set"),
    })
}

/// The root of the named dataset `name` (`linemod`, `occ-linemod` / `lmo`, `ycbv`, any BOP
/// folder name) without a config: `--root`, else `$BIPOSE_DATA/<name>` ([`resolve_root`]).
pub fn named_root(name: &str, cli_root: Option<&Path>) -> AppResult<PathBuf> {
    let cfg = DatasetConfig {
        name: name.to_string(),
        bop_name: None,
        root: None,
        kind: DatasetKind::Real,
        train_splits: vec![],
        test_split: "test".into(),
        objects: vec![],
        mask: MaskKind::Visib,
        val_every: 0,
        min_visib_fract: 0.0,
        augment: None,
        ycb_symmetric: Default::default(),
        synth: None,
        frame_reuse: 1,
        render_window: false,
        real_mix: None,
        object_weights: Default::default(),
    };
    resolve_root(&cfg, cli_root)
}

/// The preprocessing of a network with `n_points` points and `crop_size`² crops.
pub fn preprocess_config(n_points: usize, crop_size: usize) -> PreprocessConfig {
    PreprocessConfig {
        n_points,
        crop_size,
        ..PreprocessConfig::default()
    }
}

/// The seed of the sample at position `k` of epoch `epoch`.
pub fn sample_seed(seed: u64, epoch: u64, k: u64) -> u64 {
    mix64(mix64(mix64(seed) ^ epoch) ^ k)
}

/// Converts a rendered frame and its first target's visible mask into a [`Frame`] and [`Mask`].
pub fn rendered_to_frame(rf: &RenderedFrame) -> AppResult<(Frame, Mask)> {
    let (w, h) = (rf.camera.width, rf.camera.height);
    let rgb = image::RgbImage::from_raw(w, h, rf.rgb.clone()).ok_or_else(|| AppError::Input {
        what: "rendered frame".into(),
        detail: format!("{} bytes for {w}×{h}", rf.rgb.len()),
    })?;
    let depth: Vec<f32> = rf.depth_mm.iter().map(|&d| d as f32).collect();
    let frame = Frame::new(rgb, depth, rf.camera)?;
    let t = rf.targets.first().ok_or_else(|| AppError::Input {
        what: "rendered frame".into(),
        detail: "no target".into(),
    })?;
    Ok((
        frame,
        Mask {
            width: w,
            height: h,
            pixels: t.mask_visib.clone(),
        },
    ))
}

/// An object's model-frame symmetries `x ↦ r·x + t` (metres, identity first), for
/// `SymmetricTargets::NearestSymmetry`; empty for an asymmetric object and for layouts without
/// `models_info.json` symmetries (LineMOD's and YCB-Video's own layouts).
pub fn symmetry_transforms(src: &DatasetSource, obj_id: u32) -> Vec<SymmetryTransform> {
    match src.bop().and_then(|ds| ds.models_info().get(&obj_id)) {
        Some(info) if info.symmetries.is_symmetric() => info.symmetries.transformations(0.05),
        _ => Vec::new(),
    }
}

/// The canonical dataset name the front door uses for a config name (`linemod` → `lm`,
/// `occ-linemod` / `lmo` → `lmo`, `ycbv` / `ycb` → `ycbv`); other names are kept.
pub fn canonical_name(name: &str) -> String {
    match name {
        "linemod" | "lm" => "lm".into(),
        "occ-linemod" | "lmo" => "lmo".into(),
        "ycbv" | "ycb" => "ycbv".into(),
        other => other.to_string(),
    }
}

/// What the front door needs besides the root.
#[derive(Debug, Clone, Default)]
pub struct OpenOptions {
    /// The dataset's name (`bop_name` of a config, or the `--dataset` name): selects BOP's
    /// symmetric-object table, and LM-O's protocol in a `Linemod_preprocessed` root.
    pub name: Option<String>,
    /// BOP test split folder (`test`).
    pub test_split: Option<String>,
    /// BOP: `mask/` instead of `mask_visib/`.
    pub full_masks: bool,
    /// YCB-Video: a frame list replacing the test list (keyframes).
    pub test_list: Option<PathBuf>,
    /// YCB-Video: the symmetric set.
    pub ycb_symmetric: YcbSymmetric,
}

/// The front door: opens the dataset at `root` in whichever layout its files show (BOP,
/// `Linemod_preprocessed`, YCB-Video original). The error of a folder that is none of them says
/// what was looked for and where.
pub fn open_real(root: &Path, opts: &OpenOptions) -> AppResult<DatasetSource> {
    let layout = bipose_data::source::detect_layout(root)?;
    let name = opts.name.as_deref().map_or_else(
        || {
            root.file_name()
                .map(|n| n.to_string_lossy().to_ascii_lowercase())
                .unwrap_or_default()
        },
        canonical_name,
    );
    let cfg = bipose_data::DatasetConfig {
        name,
        root: root.to_path_buf(),
        layout,
        train_split: None,
        test_split: opts.test_split.clone(),
        full_masks: opts.full_masks,
        test_list: opts.test_list.clone(),
        ycb_symmetric: opts.ycb_symmetric,
    };
    let src = DatasetSource::open(&cfg)?;
    if let Some(n) = &opts.name {
        check_name_fits(n, root, &src)?;
    }
    Ok(src)
}

/// The object ids of the named datasets whose name changes how a folder is read (BOP's
/// symmetric-object list, LM-O's protocol in `Linemod_preprocessed`, YCB-Video's symmetric set).
const KNOWN_OBJECTS: [(&str, &str, &[u32]); 3] = [
    (
        "lm",
        "LineMOD (linemod)",
        &[1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11, 12, 13, 14, 15],
    ),
    ("lmo", "LM-O (occ-linemod)", &[1, 5, 6, 8, 9, 10, 11, 12]),
    (
        "ycbv",
        "YCB-Video (ycbv)",
        &[
            1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11, 12, 13, 14, 15, 16, 17, 18, 19, 20, 21,
        ],
    ),
];

/// Refuses a dataset name that does not fit the folder: a layout the dataset never comes in
/// (LineMOD as a YCB-Video original root, YCB-Video as `Linemod_preprocessed`), or a BOP root
/// whose objects are not the named dataset's (or are exactly another known dataset's). The name
/// picks the symmetric-object list, so a wrong one scores silently with the wrong list. Names
/// other than `lm`, `lmo` and `ycbv` (and their aliases) are not checked.
fn check_name_fits(name: &str, root: &Path, src: &DatasetSource) -> AppResult<()> {
    let name = canonical_name(name);
    let Some(&(_, label, named)) = KNOWN_OBJECTS.iter().find(|k| k.0 == name) else {
        return Ok(());
    };
    let refuse = |found: String| {
        Err(AppError::Input {
            what: format!("dataset `{name}`"),
            detail: format!(
                "{} does not hold {label}: it is {found}. The dataset name picks the symmetric-object \
                 list and the protocol; name the folder's own dataset, or use --dataset bop:DIR for \
                 any BOP folder",
                root.display()
            ),
        })
    };
    match src.layout() {
        Layout::YcbvOriginal if name != "ycbv" => {
            refuse("a YCB-Video original root (classes.txt, image_sets/, -meta.mat frames)".into())
        }
        Layout::Densefusion if name == "ycbv" => {
            refuse("a DenseFusion Linemod_preprocessed root (data/, models/models_info.yml)".into())
        }
        Layout::Bop => {
            let ids = src.object_ids();
            let other = KNOWN_OBJECTS
                .iter()
                .find(|k| k.0 != name && k.2 == ids.as_slice() && k.2 != named);
            let foreign: Vec<u32> = ids.iter().copied().filter(|o| !named.contains(o)).collect();
            match (other, foreign.is_empty()) {
                (Some(&(_, other_label, _)), _) => refuse(format!(
                    "a BOP root whose objects {ids:?} are those of {other_label}"
                )),
                (None, false) => refuse(format!(
                    "a BOP root with objects {foreign:?}, which {label} does not have (its objects: {named:?})"
                )),
                (None, true) => Ok(()),
            }
        }
        _ => Ok(()),
    }
}

/// The name of object `obj` where the dataset has one: a YCB-Video class (`classes.txt`).
/// BOP and LineMOD roots number their objects only.
pub fn object_name(src: &DatasetSource, obj: u32) -> Option<String> {
    match src {
        DatasetSource::Ycb { ds, .. } => ds.class_name(obj).map(str::to_string),
        _ => None,
    }
}

/// Checks that the checkpoint's object `obj` is the dataset's object `obj`
/// ([`crate::run_dir::check_checkpoint_object`]: name and diameter).
pub fn check_dataset_object(
    ck: &crate::run_dir::LoadedCheckpoint,
    src: &DatasetSource,
    obj: u32,
) -> AppResult<()> {
    let name = object_name(src, obj);
    crate::run_dir::check_checkpoint_object(
        ck,
        obj,
        &format!("object {obj} of {}", src.root().display()),
        name.as_deref(),
        src.diameter(obj)?,
    )
}

/// Salt of the draw that picks a real sample in a mixed stream.
const MIX_SALT: u64 = 0x7265_616c_6d69_7821;

/// Opens the real part of a mixed stream: its training instances of `obj_ids`.
fn open_mix(m: &RealMix, obj_ids: &[u32]) -> AppResult<MixSource> {
    let src = open_real(
        &m.root,
        &OpenOptions {
            name: Some(m.name.clone()),
            ..OpenOptions::default()
        },
    )?;
    let train: Vec<InstanceId> = src
        .train_instances(&m.splits)?
        .into_iter()
        .filter(|id| obj_ids.contains(&id.obj_id()))
        .collect();
    if train.is_empty() {
        return Err(AppError::Config {
            key: "dataset.real_mix".into(),
            detail: format!(
                "{} ({:?} layout) has no training instance of objects {obj_ids:?} in splits {:?}",
                m.root.display(),
                src.layout(),
                m.splits
            ),
        });
    }
    Ok(MixSource {
        src,
        train,
        share: m.share,
        augment: m.augment.clone().unwrap_or_else(AugmentConfig::real_data),
    })
}

/// Preprocesses one loaded instance (`DatasetSource::load_instance`), with `mask` replacing its
/// own (predicted segmentation); with `dense`, a second sample of the same frame with another
/// point count (for ICP: `pose.icp_points`).
pub fn real_samples(
    raw: &RawInstance,
    mask: Option<Mask>,
    pre: &PreprocessConfig,
    dense: Option<&PreprocessConfig>,
    seed: u64,
) -> AppResult<(Sample, Option<Sample>)> {
    let m = mask.as_ref().unwrap_or(&raw.mask);
    let mut rng = seeded_rng(seed);
    let net = bipose_data::make_sample(&raw.frame, m, raw.gt, &raw.info, pre, &mut rng)?;
    let dense = match dense {
        Some(d) => Some(bipose_data::make_sample(
            &raw.frame, m, raw.gt, &raw.info, d, &mut rng,
        )?),
        None => None,
    };
    Ok((net, dense))
}

enum Kind {
    Synth {
        cfg: Box<SynthConfig>,
        models: Vec<SynthModel>,
        targets: Vec<usize>,
        mix: Option<Box<MixSource>>,
    },
    Real {
        train: Vec<InstanceId>,
        val: Vec<InstanceId>,
        augment: AugmentConfig,
    },
}

/// A training / validation source with its object models.
pub struct Source {
    /// The dataset root.
    pub root: PathBuf,
    /// The dataset at the root, through the front door (for a synthetic source: its generated
    /// test split, a BOP folder).
    pub src: DatasetSource,
    /// Object ids, ascending; the network's class order.
    pub obj_ids: Vec<u32>,
    /// The network-side model points by object id.
    pub models: BTreeMap<u32, ObjectModel>,
    /// Symmetries (model frame, metres) by object id.
    pub symmetries: BTreeMap<u32, Vec<SymmetryTransform>>,
    /// Preprocessing of the samples.
    pub pre: PreprocessConfig,
    kind: Kind,
    frame_reuse: usize,
    /// Training frames rendered in the target's window (`DatasetConfig::render_window`).
    render_window: bool,
    /// Rendered training frames of the current epoch by frame index (`frame_reuse > 1`).
    frames: Mutex<FrameCache>,
}

/// The rendered frames of one epoch.
#[derive(Default)]
struct FrameCache {
    epoch: usize,
    frames: HashMap<u64, Arc<RenderedFrame>>,
}

/// Whether `root` holds a generated synthetic test split.
fn has_synth_test_set(root: &Path) -> bool {
    root.join("test_targets_bop19.json").is_file()
        && root.join("models").join("models_info.json").is_file()
}

/// Whether `root` is where the config's own test set belongs (`dataset.root` or
/// `$BIPOSE_DATA/<name>`): only there may [`Source::open`] generate it, so that a `--root` naming
/// another split (a validation folder, say) never receives the config's test frames.
fn is_own_root(cfg: &DatasetConfig, root: &Path) -> bool {
    let env = std::env::var_os("BIPOSE_DATA").map(|d| PathBuf::from(d).join(&cfg.name));
    cfg.root.as_deref() == Some(root) || env.as_deref() == Some(root)
}

/// Generates the stored test split of a synthetic dataset at `root` unless it is already there
/// (`test_targets_bop19.json` present). Returns whether it generated.
pub fn ensure_synth_test_set(
    cfg: &SynthConfig,
    root: &Path,
    progress: &(dyn Fn(usize, usize) + Sync),
) -> AppResult<bool> {
    if has_synth_test_set(root) {
        return Ok(false);
    }
    let mut c = cfg.clone();
    c.out = root.to_path_buf();
    c.train_per_object = 0;
    bipose_synth::generate_dataset(&c, progress)?;
    Ok(true)
}

/// The generator config of the test split that [`Source::open`] would render at `root` for
/// `cfg` (a synthetic dataset whose own root lacks it), or `None` when there is nothing to render.
pub fn pending_synth_test_set(cfg: &DatasetConfig, root: &Path) -> Option<SynthConfig> {
    if cfg.kind != DatasetKind::Synth || has_synth_test_set(root) || !is_own_root(cfg, root) {
        return None;
    }
    cfg.synth.clone()
}

/// One line saying what [`render_synth_test_set`] renders, where, and how much.
pub fn describe_synth_test_set(cfg: &SynthConfig, root: &Path) -> String {
    let models = match &cfg.models {
        bipose_synth::ModelSource::Procedural => "the procedural objects".to_string(),
        bipose_synth::ModelSource::Dir(d) => format!("the meshes of {}", d.display()),
    };
    let objects = if cfg.obj_ids.is_empty() {
        format!("every object of {models}")
    } else {
        format!(
            "{} objects {:?} of {models}",
            cfg.obj_ids.len(),
            cfg.obj_ids
        )
    };
    let frames = if cfg.obj_ids.is_empty() {
        format!("{} frames per object", cfg.test_per_object)
    } else {
        format!(
            "{} frames ({} per object)",
            cfg.obj_ids.len() * cfg.test_per_object,
            cfg.test_per_object
        )
    };
    format!(
        "rendering the synthetic test set once (later runs reuse it): {frames}, {objects}, \
         {}×{} RGB-D with masks, seed {}, into {}",
        cfg.camera.width,
        cfg.camera.height,
        cfg.seed,
        root.display()
    )
}

/// [`ensure_synth_test_set`] with `progress(done, total)` (frames) called on this thread about
/// ten times a second while the generator runs on another.
pub fn render_synth_test_set(
    cfg: &SynthConfig,
    root: &Path,
    progress: &mut dyn FnMut(usize, usize),
) -> AppResult<bool> {
    use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};
    let (done, total, finished) = (
        AtomicUsize::new(0),
        AtomicUsize::new(0),
        AtomicBool::new(false),
    );
    std::thread::scope(|scope| {
        let worker = scope.spawn(|| {
            let r = ensure_synth_test_set(cfg, root, &|d, t| {
                done.store(d, Ordering::Relaxed);
                total.store(t, Ordering::Relaxed);
            });
            finished.store(true, Ordering::Release);
            r
        });
        while !finished.load(Ordering::Acquire) {
            std::thread::sleep(std::time::Duration::from_millis(100));
            let t = total.load(Ordering::Relaxed);
            if t > 0 {
                progress(done.load(Ordering::Relaxed), t);
            }
        }
        let r = worker.join().unwrap_or_else(|_| {
            Err(AppError::Input {
                what: root.display().to_string(),
                detail: "the test-set generator stopped unexpectedly".into(),
            })
        });
        let t = total.load(Ordering::Relaxed);
        if r.is_ok() && t > 0 {
            progress(t, t);
        }
        r
    })
}

impl Source {
    /// The objects' names where the data has them (stored in checkpoints): the generator's
    /// model names (procedural objects, YCB-Video classes; BOP `obj_NNNNNN` file stems are
    /// numbers, not names) or the dataset's ([`object_name`]).
    pub fn object_names(&self) -> BTreeMap<u32, String> {
        let bop_stem = |n: &str| {
            n.strip_prefix("obj_")
                .is_some_and(|d| d.bytes().all(|b| b.is_ascii_digit()))
        };
        let mut out = BTreeMap::new();
        for &o in &self.obj_ids {
            let name = match &self.kind {
                Kind::Synth { models, .. } => models
                    .iter()
                    .find(|m| m.obj_id == o)
                    .map(|m| m.name.clone())
                    .filter(|n| !n.is_empty() && !bop_stem(n)),
                Kind::Real { .. } => object_name(&self.src, o),
            };
            if let Some(n) = name {
                out.insert(o, n);
            }
        }
        out
    }

    /// Opens the source (generating a synthetic test split where missing).
    pub fn open(
        cfg: &DatasetConfig,
        root: &Path,
        n_points: usize,
        crop_size: usize,
        progress: &(dyn Fn(usize, usize) + Sync),
    ) -> AppResult<Self> {
        cfg.validate()?;
        if cfg.kind == DatasetKind::Synth {
            prepare_synth_root(cfg, root, progress)?;
        }
        let src = open_real(
            root,
            &OpenOptions {
                name: Some(cfg.bop_name.clone().unwrap_or_else(|| cfg.name.clone())),
                test_split: Some(cfg.test_split.clone()),
                full_masks: cfg.mask == MaskKind::Full,
                test_list: None,
                ycb_symmetric: cfg.ycb_symmetric,
            },
        )?;
        if cfg.kind == DatasetKind::Synth && src.layout() != Layout::Bop {
            return Err(AppError::Input {
                what: root.display().to_string(),
                detail: "a synthetic set's folder must hold its generated BOP test split".into(),
            });
        }
        let obj_ids = checked_objects(cfg, &src, root)?;
        let mut models = BTreeMap::new();
        let mut symmetries = BTreeMap::new();
        for &o in &obj_ids {
            models.insert(o, src.object_model(o, n_points, MODEL_SEED)?);
            symmetries.insert(o, symmetry_transforms(&src, o));
        }
        let kind = match cfg.kind {
            DatasetKind::Synth => synth_kind(cfg, root, &obj_ids)?,
            DatasetKind::Real => real_kind(cfg, &src, root, &obj_ids)?,
        };
        Ok(Self {
            root: root.to_path_buf(),
            src,
            obj_ids,
            models,
            symmetries,
            pre: preprocess_config(n_points, crop_size),
            kind,
            frame_reuse: cfg.frame_reuse.max(1),
            render_window: cfg.render_window,
            frames: Mutex::new(FrameCache::default()),
        })
    }

    /// Number of stored training instances (`None`: an endless synthetic stream).
    pub fn train_len(&self) -> Option<usize> {
        match &self.kind {
            Kind::Synth { .. } => None,
            Kind::Real { train, .. } => Some(train.len()),
        }
    }

    /// The real part of a mixed synthetic stream: `(instances, share of the samples)`.
    pub fn real_mix(&self) -> Option<(usize, f64)> {
        match &self.kind {
            Kind::Synth { mix: Some(m), .. } => Some((m.train.len(), m.share)),
            _ => None,
        }
    }

    /// Number of validation samples available (`None`: endless).
    pub fn val_len(&self) -> Option<usize> {
        match &self.kind {
            Kind::Synth { .. } => None,
            Kind::Real { val, .. } => Some(val.len()),
        }
    }

    fn lock_frames(&self) -> std::sync::MutexGuard<'_, FrameCache> {
        self.frames.lock().unwrap_or_else(|p| p.into_inner())
    }

    /// Training frame `index` of `epoch`, rendered or, with `frame_reuse > 1`, from the cache.
    fn training_frame(
        &self,
        cfg: &SynthConfig,
        models: &[SynthModel],
        target: usize,
        epoch: usize,
        index: u64,
    ) -> AppResult<Arc<RenderedFrame>> {
        let render = |index| {
            if self.render_window {
                bipose_synth::render_training_sample_window(cfg, models, target, index)
            } else {
                bipose_synth::render_training_sample(cfg, models, target, index)
            }
        };
        if self.frame_reuse <= 1 {
            return Ok(Arc::new(render(index)?));
        }
        {
            let mut c = self.lock_frames();
            if c.epoch != epoch {
                c.epoch = epoch;
                c.frames.clear();
            }
            if let Some(f) = c.frames.get(&index) {
                return Ok(Arc::clone(f));
            }
        }
        // Rendered outside the lock; the frame is a pure function of its index, so a race
        // between two threads renders it twice but stores the same frame.
        let f = Arc::new(render(index)?);
        let mut c = self.lock_frames();
        if c.epoch == epoch {
            c.frames.insert(index, Arc::clone(&f));
        }
        Ok(f)
    }

    fn synth_sample(
        &self,
        models: &[SynthModel],
        target: usize,
        rf: &RenderedFrame,
        index: u64,
        seed: u64,
    ) -> AppResult<Sample> {
        let (frame, mask) = rendered_to_frame(rf)?;
        let obj_id = models[target].obj_id;
        let info = ObjectInfo {
            obj_id,
            diameter: self
                .models
                .get(&obj_id)
                .map_or(models[target].diameter_m(), |m| m.diameter),
            symmetric: self.src.is_symmetric(obj_id),
            bbox: None,
            origin: SampleOrigin {
                scene_id: obj_id,
                im_id: (index & 0xffff_ffff) as u32,
                gt_idx: 0,
            },
        };
        let gt = rf.targets.first().map(|t| t.pose);
        let mut rng = seeded_rng(seed);
        Ok(bipose_data::make_sample(
            &frame, &mask, gt, &info, &self.pre, &mut rng,
        )?)
    }

    /// Training sample `k` of epoch `epoch` (`order` is the epoch's permutation of the stored
    /// instances; ignored by a synthetic source, whose frame index is `epoch·per_epoch + k`).
    pub fn train_sample(
        &self,
        seed: u64,
        epoch: usize,
        k: usize,
        per_epoch: usize,
        order: &[usize],
    ) -> AppResult<Sample> {
        let s = sample_seed(seed, epoch as u64, k as u64);
        match &self.kind {
            Kind::Synth {
                cfg,
                models,
                targets,
                mix,
            } => {
                if let Some(m) = mix {
                    let draw = mix64(seed ^ mix64(s ^ MIX_SALT));
                    if (draw >> 11) as f64 / (1u64 << 53) as f64 <= m.share && m.share > 0.0 {
                        let id = &m.train[(mix64(draw) % m.train.len() as u64) as usize];
                        let mut rng = seeded_rng(s);
                        return Ok(m.src.training_sample(
                            id,
                            &self.pre,
                            &m.augment,
                            &[],
                            &mut rng,
                        )?);
                    }
                }
                // With frame reuse R, sample k uses frame k mod ⌈per_epoch / R⌉: the R samples
                // of a frame are spread over the epoch, not packed into one step.
                let frames = per_epoch.div_ceil(self.frame_reuse).max(1);
                let index = (epoch * per_epoch + k % frames) as u64;
                let t = targets[(mix64(seed ^ index) % targets.len() as u64) as usize];
                let mut c = cfg.clone();
                c.seed = cfg.seed ^ mix64(seed);
                let rf = {
                    let _timed = bipose_tensor::profile::scope("sample: render");
                    self.training_frame(&c, models, t, epoch, index)?
                };
                let _timed = bipose_tensor::profile::scope("sample: crop and points");
                self.synth_sample(models, t, &rf, index, s)
            }
            Kind::Real { train, augment, .. } => {
                let id = &train[order.get(k).copied().unwrap_or(k) % train.len()];
                let mut rng = seeded_rng(s);
                Ok(self
                    .src
                    .training_sample(id, &self.pre, augment, &[], &mut rng)?)
            }
        }
    }

    /// Validation sample `k` (a fixed set: the same samples every epoch).
    pub fn val_sample(&self, seed: u64, k: usize) -> AppResult<Sample> {
        let s = sample_seed(seed, u64::MAX, k as u64);
        match &self.kind {
            Kind::Synth {
                cfg,
                models,
                targets,
                ..
            } => {
                let t = targets[k % targets.len()];
                let index = VAL_INDEX_BASE + k as u64;
                let rf = bipose_synth::render_training_sample(cfg, models, t, index)?;
                self.synth_sample(models, t, &rf, index, s)
            }
            Kind::Real { val, .. } => {
                let id = val.get(k).ok_or_else(|| AppError::Input {
                    what: "validation".into(),
                    detail: format!("sample {k} of {}", val.len()),
                })?;
                let raw = self.src.load_instance(id)?;
                Ok(real_samples(&raw, None, &self.pre, None, s)?.0)
            }
        }
    }
}

/// A synthetic set's root before it is opened: it must hold a generated test split unless it is
/// the config's own root (`dataset.root` or `$BIPOSE_DATA/<name>`); the missing test split is
/// generated there.
fn prepare_synth_root(
    cfg: &DatasetConfig,
    root: &Path,
    progress: &(dyn Fn(usize, usize) + Sync),
) -> AppResult<()> {
    let sc = cfg.synth.clone().ok_or_else(|| AppError::Config {
        key: "dataset.synth".into(),
        detail: "missing".into(),
    })?;
    if !has_synth_test_set(root) && !is_own_root(cfg, root) {
        return Err(AppError::Input {
            what: root.display().to_string(),
            detail: format!(
                "holds no generated test split (test_targets_bop19.json, models/models_info.json); \
                 the config generates its own test set (seed {}, {} frames per object) only into \
                 dataset.root ({}) or $BIPOSE_DATA/{}; make this folder with the set's script \
                 (e.g. scripts/{}.sh --val) or drop --root",
                sc.seed,
                sc.test_per_object,
                cfg.root.as_deref().map_or("unset".into(), |r| r.display().to_string()),
                cfg.name,
                cfg.name
            ),
        });
    }
    ensure_synth_test_set(&sc, root, progress)?;
    Ok(())
}

/// The objects of a run (`dataset.objects`, or all the dataset has), each checked to be in it.
fn checked_objects(cfg: &DatasetConfig, src: &DatasetSource, root: &Path) -> AppResult<Vec<u32>> {
    let available = src.object_ids();
    let obj_ids: Vec<u32> = if cfg.objects.is_empty() {
        available.clone()
    } else {
        cfg.objects.clone()
    };
    for &o in &obj_ids {
        if !available.contains(&o) {
            return Err(AppError::Config {
                key: "dataset.objects".into(),
                detail: format!(
                    "object {o} is not in {} (it has {available:?})",
                    root.display()
                ),
            });
        }
    }
    Ok(obj_ids)
}

/// The training targets with each object's index repeated by its `dataset.object_weights`
/// entry (1 when it has none), so that a uniform draw from the list follows the weights.
fn weighted_targets(
    targets: &[usize],
    obj_ids: &[u32],
    weights: &BTreeMap<u32, u32>,
) -> AppResult<Vec<usize>> {
    for (id, w) in weights {
        if !obj_ids.contains(id) {
            return Err(AppError::Config {
                key: format!("dataset.object_weights.{id}"),
                detail: format!("object {id} is not one of the training objects {obj_ids:?}"),
            });
        }
        if *w == 0 {
            return Err(AppError::Config {
                key: format!("dataset.object_weights.{id}"),
                detail: "must be ≥ 1 (leave an object out with dataset.objects)".into(),
            });
        }
    }
    Ok(targets
        .iter()
        .zip(obj_ids)
        .flat_map(|(&t, id)| std::iter::repeat_n(t, weights.get(id).copied().unwrap_or(1) as usize))
        .collect())
}

/// The sample source of a synthetic set: the generator's models at `root`, the targets among
/// them, and the real-data mix (`dataset.real_mix`).
fn synth_kind(cfg: &DatasetConfig, root: &Path, obj_ids: &[u32]) -> AppResult<Kind> {
    let mut sc = cfg.synth.clone().unwrap_or_default();
    sc.out = root.to_path_buf();
    let all = bipose_synth::load_models(&sc)?;
    let targets: Vec<usize> = obj_ids
        .iter()
        .filter_map(|o| all.iter().position(|m| m.obj_id == *o))
        .collect();
    if targets.len() != obj_ids.len() {
        return Err(AppError::Config {
            key: "dataset.objects".into(),
            detail: format!("the generator's models lack some of {obj_ids:?}"),
        });
    }
    let targets = weighted_targets(&targets, obj_ids, &cfg.object_weights)?;
    let mix = match &cfg.real_mix {
        Some(m) => Some(Box::new(open_mix(m, obj_ids)?)),
        None => None,
    };
    Ok(Kind::Synth {
        cfg: Box::new(sc),
        models: all,
        targets,
        mix,
    })
}

/// The sample source of a real dataset: its training instances of `obj_ids` (above
/// `dataset.min_visib_fract`), every `dataset.val_every`-th one held out for validation.
fn real_kind(
    cfg: &DatasetConfig,
    src: &DatasetSource,
    root: &Path,
    obj_ids: &[u32],
) -> AppResult<Kind> {
    let mut train = Vec::new();
    let mut val = Vec::new();
    let mut n = 0usize;
    for id in src.train_instances(&cfg.train_splits)? {
        if !obj_ids.contains(&id.obj_id()) {
            continue;
        }
        if cfg.min_visib_fract > 0.0 && src.visib_fract(&id)?.unwrap_or(1.0) < cfg.min_visib_fract {
            continue;
        }
        if cfg.val_every > 0 && n % cfg.val_every == cfg.val_every - 1 {
            val.push(id);
        } else {
            train.push(id);
        }
        n += 1;
    }
    if train.is_empty() {
        return Err(AppError::Input {
            what: "dataset".into(),
            detail: format!(
                "no training instance of objects {obj_ids:?} in splits {:?} of {} ({:?} layout)",
                cfg.train_splits,
                root.display(),
                src.layout()
            ),
        });
    }
    Ok(Kind::Real {
        train,
        val,
        augment: cfg.augment.clone().unwrap_or_else(AugmentConfig::real_data),
    })
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;

    fn synth_cfg(root: Option<PathBuf>) -> DatasetConfig {
        DatasetConfig {
            name: "bipose-test-nonexistent".into(),
            bop_name: None,
            root,
            kind: DatasetKind::Real,
            train_splits: vec!["train".into()],
            test_split: "test".into(),
            objects: vec![],
            mask: MaskKind::Visib,
            val_every: 0,
            min_visib_fract: 0.0,
            augment: None,
            ycb_symmetric: YcbSymmetric::default(),
            synth: None,
            frame_reuse: 1,
            render_window: false,
            real_mix: None,
            object_weights: Default::default(),
        }
    }

    #[test]
    fn object_weights_repeat_targets_and_name_bad_entries() {
        let ids = [3u32, 6, 9];
        let targets = [0usize, 4, 7];
        let none = BTreeMap::new();
        assert_eq!(
            weighted_targets(&targets, &ids, &none).unwrap(),
            vec![0, 4, 7]
        );
        let w: BTreeMap<u32, u32> = serde_json::from_str(r#"{"6": 3}"#).unwrap();
        assert_eq!(
            weighted_targets(&targets, &ids, &w).unwrap(),
            vec![0, 4, 4, 4, 7]
        );
        for (bad, key) in [
            (r#"{"5": 2}"#, "dataset.object_weights.5"),
            (r#"{"9": 0}"#, "dataset.object_weights.9"),
        ] {
            let w: BTreeMap<u32, u32> = serde_json::from_str(bad).unwrap();
            match weighted_targets(&targets, &ids, &w) {
                Err(AppError::Config { key: k, .. }) => assert_eq!(k, key),
                other => panic!("{bad}: {other:?}"),
            }
        }
    }

    #[test]
    fn synth_test_set_is_generated_only_into_its_own_root() {
        let base = std::env::temp_dir().join(format!("bipose-own-root-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&base);
        let mut cfg = synth_cfg(Some(base.join("synth")));
        cfg.kind = DatasetKind::Synth;
        cfg.train_splits = vec![];
        cfg.synth = Some(SynthConfig {
            test_per_object: 1,
            ..SynthConfig::default()
        });
        // A --root naming another (missing) split: refused, and nothing is written there.
        let other = base.join("synth-val");
        let err = Source::open(&cfg, &other, 64, 32, &|_, _| {})
            .err()
            .expect("a foreign root without a test split must be refused")
            .to_string();
        assert!(
            err.contains("synth-val") && err.contains("--root") && err.contains("seed 0"),
            "{err}"
        );
        assert!(
            !other.exists(),
            "nothing may be generated into {}",
            other.display()
        );
        let _ = std::fs::remove_dir_all(&base);
    }

    #[test]
    fn missing_root_names_all_three_places() {
        let cfg = synth_cfg(Some(PathBuf::from("/nonexistent/cfg-root")));
        let err = resolve_root(&cfg, None).unwrap_err().to_string();
        assert!(
            err.contains("--root") && err.contains("BIPOSE_DATA") && err.contains("dataset.root"),
            "{err}"
        );
        assert!(err.contains("/nonexistent/cfg-root"), "{err}");
        // An explicit --root that does not exist is the error, not the config's root.
        let err = resolve_root(&cfg, Some(Path::new("/nonexistent/cli-root")))
            .unwrap_err()
            .to_string();
        assert!(
            err.starts_with("--root: /nonexistent/cli-root does not exist"),
            "{err}"
        );
        assert!(!err.contains("cfg-root"), "{err}");
    }

    #[test]
    fn bipose_data_folders_include_bop_and_original_names() {
        assert_eq!(
            data_folder_names("occ-linemod", None),
            ["occ-linemod", "lmo", "Linemod_preprocessed"]
        );
        assert_eq!(
            data_folder_names("lmo", None),
            ["lmo", "occ-linemod", "Linemod_preprocessed"]
        );
        assert_eq!(
            data_folder_names("linemod", Some("lm")),
            ["linemod", "lm", "Linemod_preprocessed"]
        );
        assert_eq!(
            data_folder_names("ycbv", None),
            ["ycbv", "YCB_Video_Dataset"]
        );
        assert_eq!(data_folder_names("synth-lmo", None), ["synth-lmo"]);
    }

    #[test]
    fn sample_seeds_differ_per_position() {
        assert_ne!(sample_seed(1, 0, 0), sample_seed(1, 0, 1));
        assert_ne!(sample_seed(1, 0, 1), sample_seed(1, 1, 0));
        assert_eq!(sample_seed(7, 3, 2), sample_seed(7, 3, 2));
    }

    #[test]
    fn bop_without_splits_is_rejected_by_key() {
        let mut cfg = synth_cfg(None);
        cfg.train_splits.clear();
        assert!(cfg
            .validate()
            .unwrap_err()
            .to_string()
            .contains("dataset.train_splits"));
        cfg.kind = DatasetKind::Synth;
        assert!(cfg
            .validate()
            .unwrap_err()
            .to_string()
            .contains("dataset.synth"));
    }
}
