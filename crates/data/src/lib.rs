//! Dataset readers, meshes, preprocessing, augmentation and the synthetic
//! BOP-format generator for bipose.

pub mod bop;
pub mod mesh;
pub mod sample;
pub mod synth;

pub use mesh::Mesh;
pub use sample::{ObjectModel, Sample, SampleOrigin};
