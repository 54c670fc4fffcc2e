//! The JSON files of the BOP format, as serde structs shared by the reader
//! and the synthetic writer. Field names are the BOP names byte for byte
//! (hence the non-snake-case names); units are those of the files (mm, pixels).

#![allow(non_snake_case)]

use serde::{Deserialize, Serialize};

/// `camera.json` at the dataset root.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CameraJson {
    /// Principal point x, pixels.
    pub cx: f64,
    /// Principal point y, pixels.
    pub cy: f64,
    /// `depth_mm = png_value · depth_scale`.
    pub depth_scale: f64,
    /// Focal length x, pixels.
    pub fx: f64,
    /// Focal length y, pixels.
    pub fy: f64,
    /// Image height, pixels.
    pub height: u32,
    /// Image width, pixels.
    pub width: u32,
}

/// One entry of `scene_camera.json` (keyed by image id as a string).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SceneCameraEntry {
    /// Row-major 3×3 intrinsics.
    pub cam_K: [f64; 9],
    /// `depth_mm = png_value · depth_scale`.
    pub depth_scale: f64,
    /// Optional world→camera rotation, row-major.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub cam_R_w2c: Option<[f64; 9]>,
    /// Optional world→camera translation, mm.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub cam_t_w2c: Option<[f64; 3]>,
}

/// One entry of a `scene_gt.json` list (keyed by image id as a string).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SceneGtEntry {
    /// Row-major model→camera rotation.
    pub cam_R_m2c: [f64; 9],
    /// Model→camera translation, mm.
    pub cam_t_m2c: [f64; 3],
    /// Object id.
    pub obj_id: u32,
}

/// One entry of a `scene_gt_info.json` list, parallel to `scene_gt.json`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SceneGtInfoEntry {
    /// Bounding box of the whole projected object `[x, y, w, h]`, `[-1; 4]` if invisible.
    pub bbox_obj: [i64; 4],
    /// Bounding box of the visible part `[x, y, w, h]`.
    pub bbox_visib: [i64; 4],
    /// Pixels of the projected object.
    pub px_count_all: u64,
    /// Pixels of the projected object with valid depth.
    pub px_count_valid: u64,
    /// Visible pixels.
    pub px_count_visib: u64,
    /// `px_count_visib / px_count_all`.
    pub visib_fract: f64,
}

/// A continuous symmetry of `models_info.json`: rotation about `axis` through `offset` (mm).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ContinuousSymmetryJson {
    /// Axis direction (model frame).
    pub axis: [f64; 3],
    /// A point on the axis, mm.
    pub offset: [f64; 3],
}

/// One entry of `models_info.json` (keyed by object id as a string). Lengths in mm.
/// DenseFusion's `Linemod_preprocessed/models/models_info.yml` has the same keys without the
/// symmetries and is read into it as well ([`crate::linemod::LinemodPreprocessed::models_info`]).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ModelInfoJson {
    /// Largest distance between two vertices, mm.
    pub diameter: f64,
    /// Bounding box minimum x, mm.
    pub min_x: f64,
    /// Bounding box minimum y, mm.
    pub min_y: f64,
    /// Bounding box minimum z, mm.
    pub min_z: f64,
    /// Bounding box size x, mm.
    pub size_x: f64,
    /// Bounding box size y, mm.
    pub size_y: f64,
    /// Bounding box size z, mm.
    pub size_z: f64,
    /// Discrete symmetries: row-major 4×4 transforms, translation in mm.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub symmetries_discrete: Option<Vec<[f64; 16]>>,
    /// Continuous symmetries.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub symmetries_continuous: Option<Vec<ContinuousSymmetryJson>>,
}

/// One entry of `test_targets_bop19.json` ([`super::TARGETS_BOP19`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct TestTargetJson {
    /// Image id.
    pub im_id: u32,
    /// Number of instances of the object to be found in the image.
    pub inst_count: u32,
    /// Object id.
    pub obj_id: u32,
    /// Scene id.
    pub scene_id: u32,
}
