//! Dataset readers, meshes, preprocessing, augmentation and the synthetic
//! BOP-format generator for bipose.

pub mod mesh;

pub use mesh::Mesh;
