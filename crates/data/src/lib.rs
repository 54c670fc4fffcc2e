//! Dataset readers, meshes, preprocessing, augmentation and the synthetic
//! BOP-format generator for bipose.

pub mod augment;
pub mod bop;
pub mod error;
pub mod frame;
pub mod linemod;
pub mod mesh;
pub mod object_model;
pub mod prefetch;
pub mod preprocess;
pub mod sample;
pub mod synth;
pub mod ycb;

pub use augment::AugmentConfig;
pub use bop::{BopDataset, BopScene, InstanceRef, ModelInfo};
pub use error::DataError;
pub use frame::{Frame, Mask, MaskRule};
pub use mesh::Mesh;
pub use prefetch::{item_rng, Prefetcher};
pub use preprocess::{make_sample, NormalSource, ObjectInfo, PreprocessConfig};
pub use sample::{ObjectModel, Sample, SampleOrigin};
