//! Triangle meshes as bipose uses them: positions in **metres**, optional
//! per-vertex normals and colours, triangle faces.
//!
//! Readers (PLY, OBJ, points.xyz) fill this type; the synthetic renderer and
//! the model-point sampler consume it.

use nalgebra::Vector3;

/// A triangle mesh (or a bare point set when `faces` is empty).
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Mesh {
    /// Vertex positions, metres, model frame.
    pub positions: Vec<Vector3<f64>>,
    /// Unit vertex normals, parallel to `positions` (empty when the file has none).
    pub normals: Vec<Vector3<f64>>,
    /// Vertex colours in 0..1 (RGB), parallel to `positions` (empty when none).
    pub colors: Vec<Vector3<f64>>,
    /// Triangles as vertex indices.
    pub faces: Vec<[u32; 3]>,
}
