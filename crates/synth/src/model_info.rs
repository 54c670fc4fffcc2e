//! `models_info.json` entries: the exact diameter, the bounding box and the
//! symmetries of a mesh, in millimetres (BOP definitions).
//!
//! # Maths
//! - Diameter: `max_{i<j} ‖x_i − x_j‖` over all vertices (exact; the pairs that
//!   the triangle inequality cannot rule out are scanned, see
//!   [`bipose_data::mesh::diameter_of`]).
//! - Bounding box: `min_x = min_i x_i`, `size_x = max_i x_i − min_i x_i` (same for y, z).
//! - Symmetries: a continuous symmetry is an axis through an offset point; a
//!   discrete one is a row-major 4×4 transform `[R t; 0 1]` with `t` in mm.
//!
//! ```
//! use bipose_synth::model_info::exact_diameter;
//! use nalgebra::Vector3;
//! let pts = [Vector3::new(0.0, 0.0, 0.0), Vector3::new(3.0, 4.0, 0.0), Vector3::new(1.0, 1.0, 0.0)];
//! assert!((exact_diameter(&pts) - 5.0).abs() < 1e-12);
//! ```

use nalgebra::{Matrix4, Vector3};

use bipose_data::bop::json::{ContinuousSymmetryJson, ModelInfoJson};
use bipose_data::mesh::Mesh;

/// The symmetries of an object in its model frame (metres).
#[derive(Debug, Clone, PartialEq)]
pub enum Symmetry {
    /// No symmetry.
    None,
    /// Invariant under every rotation about `axis` through `offset` (metres).
    Continuous {
        /// Unit axis direction.
        axis: Vector3<f64>,
        /// A point on the axis, metres.
        offset: Vector3<f64>,
    },
    /// Invariant under each listed transform (translation in metres).
    Discrete(Vec<Matrix4<f64>>),
}

/// The largest distance between two of `points` (0 for fewer than two): exactly the maximum
/// over all pairs ([`bipose_data::mesh::diameter_of`]).
pub fn exact_diameter(points: &[Vector3<f64>]) -> f64 {
    bipose_data::mesh::diameter_of(points)
}

/// The `models_info.json` entry of `mesh` (positions in metres; output in mm).
/// `None` when the mesh has no vertex.
pub fn model_info_mm(mesh: &Mesh, symmetry: &Symmetry) -> Option<ModelInfoJson> {
    let first = *mesh.positions.first()?;
    let (lo, hi) = mesh
        .positions
        .iter()
        .fold((first, first), |(lo, hi), p| (lo.inf(p), hi.sup(p)));
    let (symmetries_discrete, symmetries_continuous) = match symmetry {
        Symmetry::None => (None, None),
        Symmetry::Continuous { axis, offset } => (
            None,
            Some(vec![ContinuousSymmetryJson {
                axis: [axis.x, axis.y, axis.z],
                offset: [offset.x * 1000.0, offset.y * 1000.0, offset.z * 1000.0],
            }]),
        ),
        Symmetry::Discrete(list) => (
            Some(
                list.iter()
                    .map(|m| {
                        let mut out = [0.0; 16];
                        for i in 0..4 {
                            for j in 0..4 {
                                let scale = if j == 3 && i < 3 { 1000.0 } else { 1.0 };
                                out[4 * i + j] = m[(i, j)] * scale;
                            }
                        }
                        out
                    })
                    .collect(),
            ),
            None,
        ),
    };
    Some(ModelInfoJson {
        diameter: exact_diameter(&mesh.positions) * 1000.0,
        min_x: lo.x * 1000.0,
        min_y: lo.y * 1000.0,
        min_z: lo.z * 1000.0,
        size_x: (hi.x - lo.x) * 1000.0,
        size_y: (hi.y - lo.y) * 1000.0,
        size_z: (hi.z - lo.z) * 1000.0,
        symmetries_discrete,
        symmetries_continuous,
    })
}

/// Translates `mesh` so that its bounding-box centre is the origin; returns
/// the applied shift (metres).
pub fn centre_on_bbox(mesh: &mut Mesh) -> Vector3<f64> {
    let Some(&first) = mesh.positions.first() else {
        return Vector3::zeros();
    };
    let (lo, hi) = mesh
        .positions
        .iter()
        .fold((first, first), |(lo, hi), p| (lo.inf(p), hi.sup(p)));
    let shift = -(lo + hi) / 2.0;
    for p in &mut mesh.positions {
        *p += shift;
    }
    shift
}
