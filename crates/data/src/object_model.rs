//! The per-object model points the network sees ([`ObjectModel`]): a fixed
//! farthest-point sample of the surface.
//!
//! For a mesh with faces, `oversample·n` points are first drawn on the surface
//! (area-weighted, [`crate::mesh::sample_surface`], seeded), then
//! `bipose_ppf::fps::farthest_point_sampling` picks `n` of them starting from
//! index 0, so the set and its order are a pure function of (mesh, n, seed).
//! For a bare point set (YCB `points.xyz`) FPS runs on the vertices and the
//! normals come from PCA (`bipose_ppf::normals::estimate_normals`), oriented
//! **away from the centroid** (toward the centroid, then negated), which is
//! outward for star-shaped objects. Colours missing from the file are 0.5 grey.

use bipose_ppf::fps::farthest_point_sampling;
use bipose_ppf::normals::{estimate_normals, NormalParams};
use nalgebra::Vector3;
use ndarray::Array2;

use crate::error::DataError;
use crate::mesh::{sample_surface, Mesh};
use crate::sample::ObjectModel;

/// Surface points drawn per requested model point before FPS.
pub const DEFAULT_OVERSAMPLE: usize = 20;

fn to_array(v: &[Vector3<f64>]) -> Array2<f32> {
    let mut a = Array2::<f32>::zeros((v.len(), 3));
    for (i, p) in v.iter().enumerate() {
        for k in 0..3 {
            a[[i, k]] = p[k] as f32;
        }
    }
    a
}

/// Builds the model points of one object from its mesh (metres).
///
/// # Shapes
/// Result: `points`, `normals`, `colors` are `[n, 3]`; `eval_points` holds every mesh vertex.
///
/// # Errors
/// `Invalid` when the mesh is empty, has fewer than `n` vertices and no faces,
/// or FPS rejects the points.
pub fn build_object_model(
    obj_id: u32,
    mesh: &Mesh,
    n: usize,
    seed: u64,
    diameter: f64,
    symmetric: bool,
) -> Result<ObjectModel, DataError> {
    if mesh.positions.is_empty() {
        return Err(DataError::invalid(
            "mesh",
            format!("object {obj_id} has no vertices"),
        ));
    }
    let fps_err = |e: bipose_ppf::PpfError| {
        DataError::invalid("farthest point sampling", format!("object {obj_id}: {e}"))
    };
    let (points, normals, colors) = if mesh.faces.is_empty() {
        let idx = farthest_point_sampling(&mesh.positions, n, 0).map_err(fps_err)?;
        let pts: Vec<_> = idx.iter().map(|&i| mesh.positions[i]).collect();
        let nrm: Vec<_> = if mesh.normals.len() == mesh.positions.len() {
            idx.iter().map(|&i| mesh.normals[i]).collect()
        } else {
            let centroid =
                mesh.positions.iter().sum::<Vector3<f64>>() / mesh.positions.len() as f64;
            let spacing = (diameter.max(1e-6)) * 0.05;
            let params = NormalParams {
                radius: spacing,
                max_nn: 30,
            };
            let all = estimate_normals(&mesh.positions, &params, &centroid);
            idx.iter().map(|&i| -all[i]).collect()
        };
        let col: Vec<_> = if mesh.colors.len() == mesh.positions.len() {
            idx.iter().map(|&i| mesh.colors[i]).collect()
        } else {
            vec![Vector3::repeat(0.5); n]
        };
        (pts, nrm, col)
    } else {
        let dense = sample_surface(mesh, n.saturating_mul(DEFAULT_OVERSAMPLE).max(n), seed)?;
        let idx = farthest_point_sampling(&dense.points, n, 0).map_err(fps_err)?;
        let pts = idx.iter().map(|&i| dense.points[i]).collect();
        let nrm = idx.iter().map(|&i| dense.normals[i]).collect();
        let col = if dense.colors.is_empty() {
            vec![Vector3::repeat(0.5); n]
        } else {
            idx.iter().map(|&i| dense.colors[i]).collect()
        };
        (pts, nrm, col)
    };
    Ok(ObjectModel {
        obj_id,
        points: to_array(&points),
        normals: to_array(&normals),
        colors: to_array(&colors),
        eval_points: mesh.positions.clone(),
        diameter,
        symmetric,
    })
}
