//! Area-weighted random sampling of a triangle mesh surface.
//!
//! A triangle is picked with probability `area / total_area` (binary search
//! in the cumulative areas), then a uniform point inside it with the
//! barycentric weights `(1 − √r₁, √r₁(1 − r₂), √r₁·r₂)`, r₁, r₂ ~ U(0, 1).
//! The normal is the barycentric interpolation of the vertex normals
//! (renormalised) when the mesh has them, else the face normal
//! `(b − a) × (c − a)` normalised (winding order gives the side); colours are
//! interpolated the same way, or read from the texture at the interpolated texture
//! coordinate when the mesh is textured ([`Mesh::albedo_at`]).
//!
//! ```
//! # use bipose_data::mesh::{Mesh, sample_surface};
//! # use nalgebra::Vector3;
//! let mesh = Mesh {
//!     positions: vec![Vector3::zeros(), Vector3::x(), Vector3::y()],
//!     faces: vec![[0, 1, 2]],
//!     ..Default::default()
//! };
//! let s = sample_surface(&mesh, 100, 7).unwrap();
//! assert!(s.points.iter().all(|p| p.z == 0.0 && p.x + p.y <= 1.0 + 1e-12));
//! assert!(s.normals.iter().all(|n| (n - Vector3::z()).norm() < 1e-12));
//! ```

use nalgebra::Vector3;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use crate::error::DataError;
use crate::mesh::Mesh;

/// Points sampled on a surface, with unit normals and (when the mesh has
/// them) colours; all vectors are parallel.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct SurfacePoints {
    /// Sampled points, same unit and frame as the mesh.
    pub points: Vec<Vector3<f64>>,
    /// Unit normals at the points.
    pub normals: Vec<Vector3<f64>>,
    /// Colours 0..1 at the points; empty when the mesh has no colours.
    pub colors: Vec<Vector3<f64>>,
    /// Index of the triangle each point lies on.
    pub face_index: Vec<u32>,
}

/// Samples `n` points on the surface of `mesh`, area-weighted, reproducibly
/// from `seed` (ChaCha8).
///
/// # Shapes
/// Returns `n` points, `n` normals, `n` or 0 colours.
///
/// # Errors
/// `Invalid` when the mesh has no faces, a face indexes past the vertices, or
/// the total area is zero.
pub fn sample_surface(mesh: &Mesh, n: usize, seed: u64) -> Result<SurfacePoints, DataError> {
    let nv = mesh.positions.len();
    if mesh.faces.is_empty() {
        return Err(DataError::invalid(
            "mesh",
            "no faces to sample a surface from",
        ));
    }
    if let Some(f) = mesh
        .faces
        .iter()
        .find(|f| f.iter().any(|&i| i as usize >= nv))
    {
        return Err(DataError::invalid(
            "mesh",
            format!("face {f:?} indexes past {nv} vertices"),
        ));
    }
    let has_n = mesh.normals.len() == nv;
    let has_c = mesh.colors.len() == nv || mesh.is_textured();
    let p = &mesh.positions;
    let mut cum = Vec::with_capacity(mesh.faces.len());
    let mut total = 0.0f64;
    for f in &mesh.faces {
        let (a, b, c) = (p[f[0] as usize], p[f[1] as usize], p[f[2] as usize]);
        total += 0.5 * (b - a).cross(&(c - a)).norm();
        cum.push(total);
    }
    if !(total > 0.0 && total.is_finite()) {
        return Err(DataError::invalid(
            "mesh",
            format!("total surface area is {total}"),
        ));
    }
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut out = SurfacePoints {
        points: Vec::with_capacity(n),
        normals: Vec::with_capacity(n),
        colors: Vec::with_capacity(if has_c { n } else { 0 }),
        face_index: Vec::with_capacity(n),
    };
    for _ in 0..n {
        let target = rng.random::<f64>() * total;
        let fi = cum.partition_point(|&c| c <= target).min(cum.len() - 1);
        let f = mesh.faces[fi];
        let (ia, ib, ic) = (f[0] as usize, f[1] as usize, f[2] as usize);
        let (r1, r2): (f64, f64) = (rng.random(), rng.random());
        let s = r1.sqrt();
        let (wa, wb, wc) = (1.0 - s, s * (1.0 - r2), s * r2);
        out.points.push(p[ia] * wa + p[ib] * wb + p[ic] * wc);
        let face_n = (p[ib] - p[ia]).cross(&(p[ic] - p[ia]));
        let mut nrm = if has_n {
            mesh.normals[ia] * wa + mesh.normals[ib] * wb + mesh.normals[ic] * wc
        } else {
            face_n
        };
        if nrm.norm() < 1e-12 {
            nrm = face_n;
        }
        out.normals
            .push(nrm.try_normalize(0.0).unwrap_or_else(Vector3::z));
        if has_c {
            out.colors.push(
                mesh.albedo_at(fi, [wa, wb, wc])
                    .unwrap_or_else(|| Vector3::repeat(0.5)),
            );
        }
        out.face_index.push(fi as u32);
    }
    Ok(out)
}
