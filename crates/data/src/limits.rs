//! Upper bounds on every size a dataset file can declare.
//!
//! A hostile or corrupt file must give a typed error naming the file and the field, not an
//! allocation of what it claims. Each limit is far above what the real datasets need (the
//! number in each doc comment), so no real file comes near one.
//!
//! | limit | checked by | real datasets |
//! |---|---|---|
//! | [`MAX_MESH_VERTICES`] | [`crate::mesh::ply::parse_ply`] (header `element vertex N`), [`crate::mesh::obj::read_obj`] (`v` lines) | LM-O `models/` ≤ 7 000, YCB-V `textured.obj` ≤ 300 000 |
//! | [`MAX_MESH_FACES`] | the same (`element face N`, `f` lines) | ≤ 600 000 |
//! | [`MAX_IMAGE_SIDE`] | every image load of [`crate::frame`] (before decoding) | 640 × 480, 1 920 × 1 080 |
//! | [`MAX_IMAGES_PER_SCENE`] | [`crate::bop::BopScene::read`] (`scene_camera.json`, `scene_gt.json`, `scene_gt_info.json` keys) | ≤ 50 000 (BOP PBR scenes: 1 000) |
//! | [`MAX_INSTANCES_PER_IMAGE`] | the same (each image's list in `scene_gt.json`, `scene_gt_info.json`) | ≤ 30 |
//! | [`MAX_DETECTIONS`] | [`crate::predicted::Detections::read`] (entries of a BOP detections JSON list) | a few entries per test image and object |
//! | [`MAX_LIST_LINES`] | [`crate::ycb::read_list`], [`crate::ycb::read_keyframes`] (lines of a list file) | `keyframe.txt` 2 949; training lists: one line per frame |
//!
//! COCO RLE masks (`segmentation` of a detections file) are bounded by [`MAX_IMAGE_SIDE`] on each
//! side of `size`, at most `h·w + 1` runs and a run sum of exactly `h·w`
//! ([`crate::predicted::rle`]).
//!
//! Symmetry counts of `models_info.json` are bounded in `bipose_geom::symmetry`
//! (`MAX_DISCRETE`, `MAX_CONTINUOUS`, `MAX_SYMMETRY_COMBINATIONS`).
//!
//! ```
//! use bipose_data::limits::*;
//! assert!(MAX_MESH_VERTICES >= 1_000_000 && MAX_IMAGE_SIDE >= 8192);
//! ```

/// Most vertices of one mesh file (PLY `element vertex`, OBJ `v` lines): 50 million
/// (≈ 1.2 GB of f64 positions).
pub const MAX_MESH_VERTICES: u64 = 50_000_000;

/// Most faces of one mesh file (PLY `element face`, OBJ `f` lines): 100 million.
pub const MAX_MESH_FACES: u64 = 100_000_000;

/// Largest width or height of an image (RGB, depth, mask), in pixels: 32 768. Checked from the
/// file's header before the pixels are decoded.
pub const MAX_IMAGE_SIDE: u32 = 32_768;

/// Most images in one BOP scene (keys of `scene_camera.json`, `scene_gt.json`,
/// `scene_gt_info.json`): one million.
pub const MAX_IMAGES_PER_SCENE: usize = 1_000_000;

/// Most object instances in one image of `scene_gt.json` / `scene_gt_info.json`: 10 000.
pub const MAX_INSTANCES_PER_IMAGE: usize = 10_000;

/// Most entries in one detections JSON list ([`crate::predicted::Detections`]): 10 million.
pub const MAX_DETECTIONS: usize = 10_000_000;

/// Most lines in one list file (YCB-Video `keyframe.txt`, `*_data_list.txt`): 10 million.
pub const MAX_LIST_LINES: usize = 10_000_000;
