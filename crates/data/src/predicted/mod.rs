//! Instance masks from a source other than the ground truth (a detector's or a
//! segmenter's output), for `bipose eval` and `bipose infer`.
//!
//! A source is named by a [`MaskSourceSpec`], parsed from one string:
//!
//! | spec | source | layout |
//! |---|---|---|
//! | `gt` | the dataset's own GT masks | not read here ([`PredictedMasks::open`] refuses it) |
//! | `folder:<dir>` | one PNG per instance | `<dir>/<scene_id:06>/<im_id:06>_<obj_id:06>.png`, any 8-bit grey / RGB(A) PNG, non-zero = object; a missing file = no detection |
//! | `detections:<file.json>` | BOP default detections / segmentations | a JSON list of `{scene_id, image_id, category_id, score, bbox, segmentation?, time?}` with COCO RLE masks ([`detections`], [`rle`]); best score per object |
//! | `ycb-labels:<dir>` | PoseCNN-style label images (YCB-Video) | `<dir>/<video:04>/<frame:06>-label.png` (scene_id = video, im_id = frame), and for scene_id 0 also `<dir>/<frame:06>-label.png`; 8-bit grey, pixel = class index 1..21, 0 = background |
//!
//! In every source, [`PredictedMasks::mask`] answers `None` when the source has no
//! detection of the object in that image, including a mask with no set pixel. A mask
//! whose size is not the frame's is an error naming the file (and, for detections, the
//! entry). For `ycb-labels`, a frame without a label image is an error
//! ([`DataError::Missing`]): PoseCNN writes one per frame, so a missing file means a
//! wrong folder rather than a miss.
//!
//! ```
//! use bipose_data::predicted::{MaskSourceSpec, PredictedMasks};
//! let spec = MaskSourceSpec::parse("folder:/tmp/masks").unwrap();
//! assert_eq!(spec, MaskSourceSpec::Folder("/tmp/masks".into()));
//! assert_eq!(spec.to_string(), "folder:/tmp/masks");
//! assert!(MaskSourceSpec::parse("gt").unwrap().is_gt());
//! assert!(PredictedMasks::open(&MaskSourceSpec::Gt).is_err());
//! ```

pub mod detections;
pub mod rle;

use std::fmt;
use std::path::{Path, PathBuf};
use std::sync::Mutex;

use crate::error::DataError;
use crate::frame::{load_gray8, load_mask, Mask, MaskRule};
pub use detections::{Detection, Detections};
pub use rle::{Rle, RleError};

/// Where instance masks come from (module doc for the layouts).
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum MaskSourceSpec {
    /// The dataset's GT masks (`gt`).
    Gt,
    /// Per-instance mask PNGs (`folder:<dir>`).
    Folder(PathBuf),
    /// A BOP detections JSON file (`detections:<file.json>`).
    Detections(PathBuf),
    /// YCB-Video label images (`ycb-labels:<dir>`).
    YcbLabels(PathBuf),
}

impl MaskSourceSpec {
    /// Parses `gt`, `folder:<dir>`, `detections:<file.json>` or `ycb-labels:<dir>`.
    ///
    /// # Errors
    /// [`DataError::Invalid`] for another prefix or an empty path.
    pub fn parse(s: &str) -> Result<Self, DataError> {
        let s = s.trim();
        if s == "gt" {
            return Ok(Self::Gt);
        }
        let bad = |detail: String| DataError::invalid("mask source", detail);
        let (kind, path) = s.split_once(':').ok_or_else(|| {
            bad(format!(
                "`{s}`: expected gt, folder:<dir>, detections:<file.json> or ycb-labels:<dir>"
            ))
        })?;
        if path.is_empty() {
            return Err(bad(format!("`{s}`: the path after `{kind}:` is empty")));
        }
        let path = PathBuf::from(path);
        match kind {
            "folder" => Ok(Self::Folder(path)),
            "detections" => Ok(Self::Detections(path)),
            "ycb-labels" => Ok(Self::YcbLabels(path)),
            other => Err(bad(format!(
                "`{other}:`: unknown kind (gt, folder:, detections:, ycb-labels:)"
            ))),
        }
    }

    /// Whether this is `gt`.
    pub fn is_gt(&self) -> bool {
        matches!(self, Self::Gt)
    }
}

impl fmt::Display for MaskSourceSpec {
    /// The string [`MaskSourceSpec::parse`] reads back.
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::Gt => f.write_str("gt"),
            Self::Folder(p) => write!(f, "folder:{}", p.display()),
            Self::Detections(p) => write!(f, "detections:{}", p.display()),
            Self::YcbLabels(p) => write!(f, "ycb-labels:{}", p.display()),
        }
    }
}

impl std::str::FromStr for MaskSourceSpec {
    type Err = DataError;
    fn from_str(s: &str) -> Result<Self, DataError> {
        Self::parse(s)
    }
}

/// An opened predicted-mask source (not `gt`).
#[derive(Debug)]
pub struct PredictedMasks {
    source: Source,
}

#[derive(Debug)]
enum Source {
    Folder(PathBuf),
    Detections(Detections),
    /// The folder, and the last label image read (eval asks for every object of a frame
    /// in turn).
    YcbLabels(PathBuf, Mutex<Option<(PathBuf, image::GrayImage)>>),
}

fn require_dir(dir: &Path, what: &str) -> Result<(), DataError> {
    if dir.is_dir() {
        Ok(())
    } else {
        Err(DataError::Missing {
            path: dir.to_path_buf(),
            what: what.into(),
        })
    }
}

fn check_frame_size(
    path: &Path,
    got: (u32, u32),
    width: u32,
    height: u32,
) -> Result<(), DataError> {
    if got == (width, height) {
        return Ok(());
    }
    Err(DataError::ImageFormat {
        path: path.to_path_buf(),
        expected: format!("{width}×{height} (the frame's size)"),
        got: format!("{}×{}", got.0, got.1),
    })
}

impl PredictedMasks {
    /// Opens a source: checks that the folder exists, or reads and checks the whole
    /// detections file.
    ///
    /// # Errors
    /// [`DataError::Invalid`] for [`MaskSourceSpec::Gt`] (GT masks come from the dataset
    /// reader); [`DataError::Missing`] for a folder that is not there; the errors of
    /// [`Detections::read`].
    pub fn open(spec: &MaskSourceSpec) -> Result<Self, DataError> {
        let source = match spec {
            MaskSourceSpec::Gt => {
                return Err(DataError::invalid(
                    "mask source",
                    "`gt` masks come from the dataset reader, not from PredictedMasks",
                ))
            }
            MaskSourceSpec::Folder(dir) => {
                require_dir(dir, "folder of predicted mask PNGs")?;
                Source::Folder(dir.clone())
            }
            MaskSourceSpec::Detections(file) => Source::Detections(Detections::read(file)?),
            MaskSourceSpec::YcbLabels(dir) => {
                require_dir(dir, "folder of YCB-Video label images")?;
                Source::YcbLabels(dir.clone(), Mutex::new(None))
            }
        };
        Ok(Self { source })
    }

    /// The mask of object `obj_id` in image `(scene_id, im_id)` of size `width × height`,
    /// or `None` when the source has no detection of it (module doc).
    ///
    /// # Errors
    /// A mask file that does not decode or whose size is not `width × height`; for
    /// `ycb-labels`, a frame without a label image.
    pub fn mask(
        &self,
        scene_id: u32,
        im_id: u32,
        obj_id: u32,
        width: u32,
        height: u32,
    ) -> Result<Option<Mask>, DataError> {
        match &self.source {
            Source::Folder(dir) => {
                let path = folder_mask_path(dir, scene_id, im_id, obj_id);
                if !path.is_file() {
                    return Ok(None);
                }
                let m = load_mask(&path, MaskRule::NonZero)?;
                check_frame_size(&path, (m.width, m.height), width, height)?;
                Ok((m.count() > 0).then_some(m))
            }
            Source::Detections(d) => match d.get(scene_id, im_id, obj_id) {
                None => Ok(None),
                Some(det) => det.mask(d.path(), width, height),
            },
            Source::YcbLabels(dir, cache) => {
                let Ok(class) = u8::try_from(obj_id) else {
                    return Ok(None);
                };
                if class == 0 {
                    return Ok(None);
                }
                let path = ycb_label_path(dir, scene_id, im_id)?;
                let mut cache = cache.lock().unwrap_or_else(|e| e.into_inner());
                let label = match cache.take() {
                    Some((p, label)) if p == path => label,
                    _ => load_gray8(&path)?,
                };
                check_frame_size(&path, label.dimensions(), width, height)?;
                let m = Mask::from_label(&label, class);
                *cache = Some((path, label));
                Ok((m.count() > 0).then_some(m))
            }
        }
    }

    /// One line for tables, e.g. `detections: /p/x.json (1234 detections, 800 kept: best
    /// score per (scene, image, object))`.
    pub fn describe(&self) -> String {
        match &self.source {
            Source::Folder(dir) => format!(
                "folder: {} (per-instance PNGs <scene:06>/<im:06>_<obj:06>.png, non-zero = object)",
                dir.display()
            ),
            Source::Detections(d) => {
                let mut s = format!(
                    "detections: {} ({} detections, {} kept: best score per (scene, image, object)",
                    d.path().display(),
                    d.entries(),
                    d.kept()
                );
                let n = d.bbox_only();
                if n > 0 && n == d.kept() {
                    s.push_str("; no segmentation: masks are the bbox rectangles");
                } else if n > 0 {
                    s.push_str(&format!(
                        "; {n} without segmentation: their masks are the bbox rectangles"
                    ));
                }
                s.push(')');
                s
            }
            Source::YcbLabels(dir, _) => format!(
                "ycb-labels: {} (label PNGs <video:04>/<frame:06>-label.png, pixel = class index)",
                dir.display()
            ),
        }
    }

    /// The detections, for a `detections:` source.
    pub fn detections(&self) -> Option<&Detections> {
        match &self.source {
            Source::Detections(d) => Some(d),
            _ => None,
        }
    }
}

/// `<dir>/<scene_id:06>/<im_id:06>_<obj_id:06>.png`.
pub fn folder_mask_path(dir: &Path, scene_id: u32, im_id: u32, obj_id: u32) -> PathBuf {
    dir.join(format!("{scene_id:06}"))
        .join(format!("{im_id:06}_{obj_id:06}.png"))
}

/// The label image of frame `im_id` of video `scene_id`: `<dir>/<video:04>/<frame:06>-label.png`,
/// or for video 0 also the flat `<dir>/<frame:06>-label.png` (the nested one is preferred).
///
/// # Errors
/// [`DataError::Missing`] naming the path(s) looked for.
pub fn ycb_label_path(dir: &Path, scene_id: u32, im_id: u32) -> Result<PathBuf, DataError> {
    let name = format!("{im_id:06}-label.png");
    let nested = dir.join(format!("{scene_id:04}")).join(&name);
    if nested.is_file() {
        return Ok(nested);
    }
    if scene_id == 0 {
        let flat = dir.join(&name);
        if flat.is_file() {
            return Ok(flat);
        }
        return Err(DataError::Missing {
            path: nested,
            what: format!(
                "label image of frame {im_id} (nor the flat {})",
                flat.display()
            ),
        });
    }
    Err(DataError::Missing {
        path: nested,
        what: format!("label image of video {scene_id}, frame {im_id}"),
    })
}
