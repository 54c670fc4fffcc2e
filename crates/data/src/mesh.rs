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
    /// Largest distance between two vertices (in the mesh's unit): [`diameter_of`] its positions.
    pub fn diameter(&self) -> f64 {
        diameter_of(&self.positions)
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

/// Largest distance between two of `p` (0 for fewer than two), exactly the maximum over all
/// pairs. The pairs are visited by decreasing distance `rᵢ` from the bounding-box centre `c`
/// and a pair is skipped once `rᵢ + rⱼ` (which bounds `‖pᵢ − pⱼ‖`) falls below the best
/// distance found so far, so only the vertices near the hull are paired: a few thousand pairs
/// instead of the n²/2 of a 16 000-vertex scan.
pub fn diameter_of(p: &[Vector3<f64>]) -> f64 {
    if p.len() < 2 {
        return 0.0;
    }
    let (lo, hi) = p.iter().fold(
        (
            Vector3::repeat(f64::INFINITY),
            Vector3::repeat(f64::NEG_INFINITY),
        ),
        |(lo, hi), x| (lo.inf(x), hi.sup(x)),
    );
    let c = (lo + hi) / 2.0;
    let mut order: Vec<(f64, usize)> = p
        .iter()
        .enumerate()
        .map(|(i, x)| ((x - c).norm(), i))
        .collect();
    if order.iter().any(|(r, _)| !r.is_finite()) {
        // Non-finite coordinates: no bound holds.
        return diameter_scan(p);
    }
    order.sort_by(|a, b| b.0.total_cmp(&a.0));
    // The bound with a relative margin far above rounding, so a skipped pair is never longer.
    let margin = 1.0 + 1e-9;
    // The largest squared distance so far, and its square root (the bound's other side).
    let (mut best, mut best_len) = (0.0f64, 0.0f64);
    for (a, &(ra, i)) in order.iter().enumerate() {
        if (ra + order.get(a + 1).map_or(0.0, |o| o.0)) * margin < best_len {
            break;
        }
        for &(rb, j) in &order[a + 1..] {
            if (ra + rb) * margin < best_len {
                break;
            }
            let d2 = (p[i] - p[j]).norm_squared();
            if d2 > best {
                (best, best_len) = (d2, d2.sqrt());
            }
        }
    }
    best_len
}

/// [`diameter_of`] by scanning every pair (its definition; used where no bound holds).
fn diameter_scan(p: &[Vector3<f64>]) -> f64 {
    let mut best = 0.0f64;
    for i in 0..p.len() {
        for j in i + 1..p.len() {
            best = best.max((p[i] - p[j]).norm_squared());
        }
    }
    best.sqrt()
}

#[cfg(test)]
mod diameter_tests {
    use super::{diameter_scan as scan, Mesh};
    use nalgebra::Vector3;
    use rand::{Rng, SeedableRng};

    #[test]
    fn pruned_diameter_equals_the_full_scan_bit_for_bit() {
        let mut rng = rand::rngs::StdRng::seed_from_u64(3);
        let mut clouds: Vec<Vec<Vector3<f64>>> = vec![
            vec![],
            vec![Vector3::new(1.0, 2.0, 3.0)],
            vec![Vector3::zeros(); 5],
            // A cube's corners: many pairs tie for the diameter.
            (0..8)
                .map(|k| Vector3::new((k & 1) as f64, ((k >> 1) & 1) as f64, ((k >> 2) & 1) as f64))
                .collect(),
        ];
        for n in [2, 3, 50, 700] {
            // Flat boxes off the origin and points on a sphere.
            clouds.push(
                (0..n)
                    .map(|_| {
                        Vector3::new(
                            rng.random::<f64>() * 0.2,
                            rng.random::<f64>() * 0.05,
                            rng.random::<f64>(),
                        )
                        .add_scalar(3.0)
                    })
                    .collect(),
            );
            clouds.push(
                (0..n)
                    .map(|_| {
                        let v = Vector3::new(
                            rng.random::<f64>() - 0.5,
                            rng.random::<f64>() - 0.5,
                            rng.random::<f64>() - 0.5,
                        );
                        v / v.norm().max(1e-9) * 0.08
                    })
                    .collect(),
            );
        }
        for pts in clouds {
            let m = Mesh {
                positions: pts.clone(),
                ..Mesh::default()
            };
            assert_eq!(
                m.diameter().to_bits(),
                scan(&pts).to_bits(),
                "{} points",
                pts.len()
            );
        }
    }

    #[test]
    fn pruned_diameter_equals_the_full_scan_on_the_ycbv_meshes() {
        let Some(root) = bipose_testkit::shared_data("ycbv") else {
            return;
        };
        let ds = crate::ycb::YcbVideo::open(&root).expect("ycbv");
        for cls in [1, 6, 13, 15, 19] {
            let m = ds.model_mesh(cls).expect("mesh");
            assert_eq!(
                m.diameter().to_bits(),
                scan(&m.positions).to_bits(),
                "class {cls}"
            );
        }
    }
}
