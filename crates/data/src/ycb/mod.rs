//! The original YCB-Video layout (`YCB_Video_Dataset`, PoseCNN / DenseFusion).
//!
//! Frames are `ROOT/<entry>-{color.png, depth.png, label.png, meta.mat}` where
//! an entry is a line of the list files, e.g. `data/0048/000001` or
//! `data_syn/000001`. Depth is uint16 with `depth_m = value / factor_depth`
//! (10000, from the meta file). Labels are uint8 class indices (0 =
//! background). Models are `models/<class>/points.xyz` (metres) and
//! `textured.obj`. Classes are the lines of `classes.txt` (1-based); without
//! that file, the sorted model folder names are used (they sort in the same
//! order, 002_master_chef_can … 061_foam_brick).
//!
//! Cameras: videos < 60 and `data_syn` use the "uw" camera, videos ≥ 60 the
//! "cmu" camera ([`camera_for_entry`]); [`YcbVideo::load_frame`] prefers the
//! meta file's `intrinsic_matrix` and falls back to that rule.
//!
//! List files and the toolbox's `keyframe.txt` (`VVVV/FFFFFF` lines → `(video, frame)`):
//! [`list`]. Label images as a predicted-mask source: [`crate::predicted`].

pub mod list;
pub mod meta;

use std::path::{Path, PathBuf};

use bipose_geom::CameraIntrinsics;

use crate::error::DataError;
use crate::frame::{load_depth_mm, load_gray8, load_rgb, Frame, Mask};
use crate::mesh::{load_mesh, Mesh};
pub use list::{parse_keyframe, parse_keyframes, read_keyframes, read_list};
pub use meta::{read_meta, YcbMeta};

/// DenseFusion's symmetric YCB classes (0-based class indices
/// 12, 15, 18, 19, 20 → 1-based 13, 16, 19, 20, 21).
pub const DENSEFUSION_SYMMETRIC_CLASSES: [u32; 5] = [13, 16, 19, 20, 21];

/// The camera of a list entry by its video number: < 60 (and `data_syn`)
/// → uw, ≥ 60 → cmu; `None` when the entry carries no video number.
pub fn camera_for_entry(entry: &str) -> Option<CameraIntrinsics> {
    let parts: Vec<&str> = entry.trim_matches('/').split('/').collect();
    if parts.first() == Some(&"data_syn") {
        return Some(CameraIntrinsics::ycbv_uw());
    }
    let video: u32 = parts.iter().rev().nth(1)?.parse().ok()?;
    Some(if video < 60 {
        CameraIntrinsics::ycbv_uw()
    } else {
        CameraIntrinsics::ycbv_cmu()
    })
}

/// One YCB-Video frame with its annotations.
#[derive(Debug, Clone)]
pub struct YcbFrame {
    /// Colour, depth (mm) and intrinsics.
    pub frame: Frame,
    /// Class index per pixel (0 = background).
    pub label: image::GrayImage,
    /// The meta file.
    pub meta: YcbMeta,
}

impl YcbFrame {
    /// The label mask of class `cls` (1-based).
    pub fn class_mask(&self, cls: u32) -> Mask {
        if cls > 255 {
            return Mask::empty(self.label.width(), self.label.height());
        }
        Mask::from_label(&self.label, cls as u8)
    }
}

/// A YCB-Video dataset root.
#[derive(Debug, Clone)]
pub struct YcbVideo {
    root: PathBuf,
    classes: Vec<String>,
}

impl YcbVideo {
    /// Opens a root and reads the class list (`classes.txt`, also looked
    /// for in `image_sets/`; else the sorted `models/` folder names).
    pub fn open(root: &Path) -> Result<Self, DataError> {
        if !root.is_dir() {
            return Err(DataError::Missing {
                path: root.to_path_buf(),
                what: "YCB-Video root folder".into(),
            });
        }
        let mut classes = Vec::new();
        for p in [
            root.join("classes.txt"),
            root.join("image_sets/classes.txt"),
        ] {
            if p.is_file() {
                classes = read_list(&p)?;
                break;
            }
        }
        if classes.is_empty() {
            let models = root.join("models");
            if models.is_dir() {
                classes = crate::bop::list_dir(&models)?
                    .into_iter()
                    .filter(|p| p.is_dir())
                    .filter_map(|p| p.file_name().map(|n| n.to_string_lossy().into_owned()))
                    .collect();
                classes.sort();
            }
        }
        if classes.is_empty() {
            return Err(DataError::Missing {
                path: root.join("classes.txt"),
                what: "class list (or models/ folders)".into(),
            });
        }
        Ok(Self {
            root: root.to_path_buf(),
            classes,
        })
    }

    /// The root.
    pub fn root(&self) -> &Path {
        &self.root
    }

    /// Class names; class index k (1-based) is `classes()[k − 1]`.
    pub fn classes(&self) -> &[String] {
        &self.classes
    }

    /// Name of class `cls` (1-based).
    pub fn class_name(&self, cls: u32) -> Option<&str> {
        self.classes
            .get((cls as usize).checked_sub(1)?)
            .map(String::as_str)
    }

    fn prefix(&self, entry: &str) -> PathBuf {
        self.root.join(entry.trim_matches('/'))
    }

    fn file(&self, entry: &str, suffix: &str) -> PathBuf {
        let p = self.prefix(entry);
        let name = p
            .file_name()
            .map(|n| n.to_string_lossy().into_owned())
            .unwrap_or_default();
        p.with_file_name(format!("{name}{suffix}"))
    }

    /// Reads `<entry>-meta.mat`.
    pub fn meta(&self, entry: &str) -> Result<YcbMeta, DataError> {
        read_meta(&self.file(entry, "-meta.mat"))
    }

    /// Reads the colour, depth, label and meta files of an entry.
    pub fn load_frame(&self, entry: &str) -> Result<YcbFrame, DataError> {
        let meta = self.meta(entry)?;
        let rgb = load_rgb(&self.file(entry, "-color.png"))?;
        let dpath = self.file(entry, "-depth.png");
        // png / factor_depth metres = png · (1000 / factor_depth) mm
        let (depth_mm, w, h) = load_depth_mm(&dpath, 1000.0 / meta.factor_depth)?;
        if (w, h) != rgb.dimensions() {
            return Err(DataError::ImageFormat {
                path: dpath,
                expected: format!("{}×{}", rgb.width(), rgb.height()),
                got: format!("{w}×{h}"),
            });
        }
        let lpath = self.file(entry, "-label.png");
        let label = load_gray8(&lpath)?;
        if label.dimensions() != (w, h) {
            return Err(DataError::ImageFormat {
                path: lpath,
                expected: format!("{w}×{h}"),
                got: format!("{}×{}", label.width(), label.height()),
            });
        }
        let camera = match meta.intrinsic_matrix {
            Some(k) => CameraIntrinsics::from_k_row_major(&k, w, h),
            None => camera_for_entry(entry).unwrap_or_else(CameraIntrinsics::ycbv_uw),
        };
        Ok(YcbFrame {
            frame: Frame::new(rgb, depth_mm, camera)?,
            label,
            meta,
        })
    }

    /// `models/<class>/points.xyz` of class `cls` (1-based), metres.
    pub fn model_points(&self, cls: u32) -> Result<Mesh, DataError> {
        let name = self.class_name(cls).ok_or_else(|| {
            DataError::invalid(
                "class index",
                format!("{cls} outside 1..={}", self.classes.len()),
            )
        })?;
        load_mesh(&self.root.join("models").join(name).join("points.xyz"), 1.0)
    }

    /// `models/<class>/textured.obj` of class `cls` (1-based), metres.
    pub fn model_mesh(&self, cls: u32) -> Result<Mesh, DataError> {
        let name = self.class_name(cls).ok_or_else(|| {
            DataError::invalid(
                "class index",
                format!("{cls} outside 1..={}", self.classes.len()),
            )
        })?;
        load_mesh(
            &self.root.join("models").join(name).join("textured.obj"),
            1.0,
        )
    }
}
