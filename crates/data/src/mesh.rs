//! Triangle meshes as bipose uses them: positions in **metres**, optional
//! per-vertex normals and colours, triangle faces.
//!
//! Readers (PLY, OBJ, points.xyz) fill this type, with an image texture and per-vertex
//! texture coordinates where the file names one (OBJ `map_Kd`, PLY `comment TextureFile`); the synthetic renderer and
//! the model-point sampler consume it. [`load_mesh`] picks the reader by file
//! extension and multiplies positions by `scale_to_metres` (0.001 for the
//! millimetre BOP / LineMOD models, 1 for YCB-Video `points.xyz`); normals are
//! renormalised to unit length (zero normals stay zero).

pub mod obj;
pub mod ply;
pub mod sampling;
pub mod texture;
pub mod xyz;

use std::path::Path;
use std::sync::Arc;

use nalgebra::Vector3;

use crate::error::DataError;
pub use sampling::{sample_surface, SurfacePoints};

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
    /// Texture coordinates `(u, v)` (OBJ convention, see [`texture`]), parallel to
    /// `positions`; empty when the file has none.
    pub uvs: Vec<[f64; 2]>,
    /// The image that `uvs` index; `None` for an untextured mesh.
    pub texture: Option<Arc<texture::Texture>>,
}

impl Mesh {
    /// Largest distance between two vertices (O(n²); metres).
    pub fn diameter(&self) -> f64 {
        let p = &self.positions;
        let mut best = 0.0f64;
        for i in 0..p.len() {
            for j in i + 1..p.len() {
                best = best.max((p[i] - p[j]).norm_squared());
            }
        }
        best.sqrt()
    }

    /// Whether the mesh has a texture image and a texture coordinate per vertex.
    pub fn is_textured(&self) -> bool {
        self.texture.is_some() && self.uvs.len() == self.positions.len()
    }

    /// The surface colour (0..1 RGB) at barycentric weights `w` of face `face`: the
    /// texture at the interpolated texture coordinate when the mesh is textured, else the
    /// interpolated vertex colour; `None` when the mesh has neither or `face` is out of range.
    pub fn albedo_at(&self, face: usize, w: [f64; 3]) -> Option<Vector3<f64>> {
        let f = self.faces.get(face)?;
        let [a, b, c] = [f[0] as usize, f[1] as usize, f[2] as usize];
        if let (Some(tex), true) = (&self.texture, self.uvs.len() == self.positions.len()) {
            let (ua, ub, uc) = (self.uvs.get(a)?, self.uvs.get(b)?, self.uvs.get(c)?);
            let u = ua[0] * w[0] + ub[0] * w[1] + uc[0] * w[2];
            let v = ua[1] * w[0] + ub[1] * w[1] + uc[1] * w[2];
            return Some(tex.sample(u, v));
        }
        if self.colors.len() == self.positions.len() {
            let k = &self.colors;
            return Some(k.get(a)? * w[0] + k.get(b)? * w[1] + k.get(c)? * w[2]);
        }
        None
    }

    /// Vertex colours read from the texture at each vertex's texture coordinate (a mesh
    /// with a texture coordinate per vertex, as OBJ files read with a single index are);
    /// `None` when the mesh is not textured.
    pub fn texture_vertex_colors(&self) -> Option<Vec<Vector3<f64>>> {
        let tex = self.texture.as_ref()?;
        if self.uvs.len() != self.positions.len() {
            return None;
        }
        Some(self.uvs.iter().map(|uv| tex.sample(uv[0], uv[1])).collect())
    }

    /// Axis-aligned bounding box `(min, max)`; `None` for an empty mesh.
    pub fn bounds(&self) -> Option<(Vector3<f64>, Vector3<f64>)> {
        let first = *self.positions.first()?;
        Some(
            self.positions
                .iter()
                .fold((first, first), |(lo, hi), p| (lo.inf(p), hi.sup(p))),
        )
    }
}

/// Renormalises the normals of `mesh` to unit length (zero normals stay zero), as
/// [`load_mesh`] does.
pub fn normalise_normals(mesh: &mut Mesh) {
    normalise_all(&mut mesh.normals);
}

/// Normalises each non-zero vector in place.
pub(crate) fn normalise_all(v: &mut [Vector3<f64>]) {
    for n in v {
        let l = n.norm();
        if l > 1e-12 {
            *n /= l;
        }
    }
}

/// Loads a mesh by extension: `.ply` ([`ply::read_ply`]), `.obj` (tobj,
/// [`obj::read_obj`]) or `.xyz` ([`xyz::read_xyz`]). Positions are multiplied by
/// `scale_to_metres`; normals are renormalised.
pub fn load_mesh(path: &Path, scale_to_metres: f64) -> Result<Mesh, DataError> {
    if !(scale_to_metres.is_finite() && scale_to_metres > 0.0) {
        return Err(DataError::invalid(
            "scale_to_metres",
            format!("{scale_to_metres} (loading {})", path.display()),
        ));
    }
    let ext = path
        .extension()
        .and_then(|e| e.to_str())
        .map(|e| e.to_ascii_lowercase())
        .unwrap_or_default();
    let mut mesh = match ext.as_str() {
        "ply" => {
            let p = ply::read_ply(path)?;
            // BOP's textured models (e.g. ycbv) name their image in `comment TextureFile`
            // and carry `texture_u texture_v` per vertex.
            let texture = match (&p.texture_file, p.texcoords.len() == p.positions.len()) {
                (Some(name), true) if !p.positions.is_empty() => {
                    let dir = path.parent().unwrap_or(Path::new("."));
                    Some(Arc::new(texture::Texture::load(&dir.join(name.trim()))?))
                }
                _ => None,
            };
            Mesh {
                uvs: if texture.is_some() {
                    p.texcoords
                } else {
                    Vec::new()
                },
                texture,
                positions: p.positions,
                normals: p.normals,
                colors: p.colors,
                faces: p.faces,
            }
        }
        "obj" => obj::read_obj(path)?,
        "xyz" => xyz::read_xyz(path)?,
        other => {
            return Err(DataError::invalid(
                "mesh file",
                format!(
                    "{}: unknown extension `{other}` (expected ply, obj or xyz)",
                    path.display()
                ),
            ))
        }
    };
    for p in &mut mesh.positions {
        *p *= scale_to_metres;
    }
    normalise_all(&mut mesh.normals);
    Ok(mesh)
}

/// Writes `mesh` as PLY (positions times `scale_from_metres`), binary little
/// endian when `binary`, else ASCII. Atomic (temporary file, then rename).
pub fn write_ply(
    path: &Path,
    mesh: &Mesh,
    scale_from_metres: f64,
    binary: bool,
) -> Result<(), DataError> {
    let format = if binary {
        ply::PlyFormat::BinaryLittleEndian
    } else {
        ply::PlyFormat::Ascii
    };
    ply::write_ply_format(path, mesh, scale_from_metres, format)
}
