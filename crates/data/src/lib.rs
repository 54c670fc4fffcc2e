//! Dataset readers, meshes, preprocessing and augmentation for bipose (the synthetic
//! generator that writes BOP-format data is the `bipose-synth` crate).
//!
//! | module | what |
//! |---|---|
//! | [`mesh`] | PLY (ASCII / binary LE / BE, properties by name), OBJ, points.xyz; area-weighted surface sampling |
//! | [`bop`] | BOP datasets: camera, scene_camera/gt/gt_info, models_info, masks, frames, test targets |
//! | [`linemod`] | DenseFusion `Linemod_preprocessed` (gt.yml, lists, masks) and BiCo-Net's LM-O split |
//! | [`ycb`] | YCB-Video original layout (`-meta.mat`, labels, points.xyz, cameras, lists, keyframes) |
//! | [`predicted`] | predicted instance masks: mask-PNG folders, BOP detections JSON (COCO RLE), YCB-Video label images |
//! | [`frame`] | `Frame` (RGB + depth mm + K), `Mask`, image readers (16-bit depth checked) |
//! | [`preprocess`] | `make_sample`: crop (40-multiple rule, resize, normalise), scene points, normals |
//! | [`object_model`] | the fixed FPS model points per object |
//! | [`augment`] | colour / bbox / pose / depth / background / occluder augmentation |
//! | [`prefetch`] | `Prefetcher`: ordered, seeded background loading |
//! | [`source`] | `DatasetConfig` → `DatasetSource` over all layouts |
//!
//! Units: metres everywhere in memory, except `Frame::depth_mm` (millimetres)
//! and the raw JSON/YAML structs (the files' mm).
//!
//! ```
//! use bipose_data::preprocess::crop::CropBox;
//! let b = CropBox::from_bbox([0, 0, 41, 40], 640, 480);
//! assert_eq!((b.width(), b.height()), (80, 40));
//! ```
#![deny(missing_docs)]

pub mod augment;
pub mod bop;
pub mod error;
pub mod frame;
pub mod limits;
pub mod linemod;
pub mod mesh;
pub mod object_model;
pub mod predicted;
pub mod prefetch;
pub mod preprocess;
pub mod sample;
pub mod source;
pub mod ycb;

pub use augment::AugmentConfig;
pub use bop::{BopDataset, BopScene, InstanceRef, ModelInfo};
pub use error::DataError;
pub use frame::{Frame, Mask, MaskRule};
pub use mesh::Mesh;
pub use predicted::{Detections, MaskSourceSpec, PredictedMasks};
pub use prefetch::{item_rng, Prefetcher};
pub use preprocess::{make_sample, NormalSource, ObjectInfo, PreprocessConfig};
pub use sample::{ObjectModel, Sample, SampleOrigin};
pub use source::{
    ycb_entry_ids, DatasetConfig, DatasetSource, InstanceId, Layout, RawInstance, Split,
    YcbSymmetric,
};
