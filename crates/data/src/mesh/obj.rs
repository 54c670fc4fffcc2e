//! Wavefront OBJ through `tobj` (triangulated, single index per vertex), e.g.
//! YCB-Video `textured.obj`. All models of the file are merged into one mesh;
//! per-vertex colours are read when the file carries `v x y z r g b`.
//!
//! Textures: when every model has texture coordinates (`vt`) and the first material
//! that names a diffuse texture (`map_Kd` in the `.mtl` of `mtllib`) resolves to an image,
//! the mesh gets `uvs` and `texture` ([`crate::mesh::texture`]); the texture path is
//! relative to the OBJ's folder. A material file or texture that is named but does not
//! load is an error naming the file; a mesh without texture coordinates or without a
//! texture loads untextured ([`read_obj_report`] says why).

use std::path::Path;

use nalgebra::Vector3;

use crate::error::DataError;
use crate::mesh::Mesh;

/// Counts the `v` and `f` lines (one pass over the file, no allocation per line) against
/// [`crate::limits::MAX_MESH_VERTICES`] and [`crate::limits::MAX_MESH_FACES`] before `tobj`
/// builds the mesh. A face line counts once (triangulating a polygon adds more).
fn check_counts(path: &Path, max_vertices: u64, max_faces: u64) -> Result<(), DataError> {
    use std::io::BufRead;
    let io = |e: std::io::Error| DataError::Text {
        path: path.to_path_buf(),
        line: 0,
        detail: format!("OBJ: {e}"),
    };
    let mut r = std::io::BufReader::new(std::fs::File::open(path).map_err(io)?);
    let (mut v, mut f) = (0u64, 0u64);
    let (mut vt, mut vn) = (0u64, 0u64);
    let mut line = Vec::new();
    let mut line_no = 0usize;
    loop {
        line.clear();
        if r.read_until(b'\n', &mut line).map_err(io)? == 0 {
            return Ok(());
        }
        line_no += 1;
        let text = String::from_utf8_lossy(&line);
        let mut words = text.split_whitespace();
        match words.next() {
            Some("vt") => vt += 1,
            Some("vn") => vn += 1,
            Some("f") => check_face(words, [v, vt, vn]).map_err(|detail| DataError::Text {
                path: path.to_path_buf(),
                line: line_no,
                detail: format!("OBJ: {detail}"),
            })?,
            _ => {}
        }
        let (what, count, limit) = match line.get(..2) {
            Some(b"v " | b"v\t") => {
                v += 1;
                ("vertex (`v`)", v, max_vertices)
            }
            Some(b"f " | b"f\t") => {
                f += 1;
                ("face (`f`)", f, max_faces)
            }
            _ => continue,
        };
        if count > limit {
            return Err(DataError::Text {
                path: path.to_path_buf(),
                line: line_no,
                detail: format!("OBJ: more than {limit} {what} lines (bipose_data::limits)"),
            });
        }
    }
}

/// Checks the `v/vt/vn` indices of one face line against what came before it: 0 is no OBJ
/// index, and a relative (negative) index must not reach before the first element (the parser
/// would compute a wrapped index from it).
fn check_face<'a>(words: impl Iterator<Item = &'a str>, counts: [u64; 3]) -> Result<(), String> {
    const KIND: [&str; 3] = ["vertex", "texture coordinate", "normal"];
    for w in words {
        for (k, part) in w.split('/').enumerate().take(3) {
            if part.is_empty() {
                continue;
            }
            let Ok(i) = part.parse::<i64>() else {
                continue;
            };
            if i == 0 || (i < 0 && i.unsigned_abs() > counts[k]) {
                return Err(format!(
                    "face index `{w}`: {} index {i} with {} defined before it",
                    KIND[k], counts[k]
                ));
            }
        }
    }
    Ok(())
}

/// Why an OBJ mesh was loaded without a texture (see [`read_obj_report`]).
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Untextured {
    /// The file names no material with a diffuse texture (`map_Kd`).
    NoTexture,
    /// A texture is named but some vertices have no texture coordinate (`vt`).
    NoTexcoords,
}

/// Reads an OBJ file into a [`Mesh`] (positions in file units).
pub fn read_obj(path: &Path) -> Result<Mesh, DataError> {
    read_obj_report(path).map(|(m, _)| m)
}

/// [`read_obj`], also saying why the mesh is untextured when it is (`None`: textured).
pub fn read_obj_report(path: &Path) -> Result<(Mesh, Option<Untextured>), DataError> {
    if !path.exists() {
        return Err(DataError::Missing {
            path: path.to_path_buf(),
            what: "OBJ mesh".into(),
        });
    }
    check_counts(
        path,
        crate::limits::MAX_MESH_VERTICES,
        crate::limits::MAX_MESH_FACES,
    )?;
    let opts = tobj::LoadOptions {
        single_index: true,
        triangulate: true,
        ignore_points: true,
        ignore_lines: true,
    };
    check_materials(path)?;
    // tobj is a dependency: should it panic on an input the checks above let through, the
    // panic becomes an error naming the file instead of ending the program.
    let loaded =
        std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| tobj::load_obj(path, &opts)))
            .map_err(|_| DataError::Text {
                path: path.to_path_buf(),
                line: 0,
                detail: "OBJ: the OBJ/MTL parser failed on this file".into(),
            })?;
    let (models, materials) = loaded.map_err(|e| DataError::Text {
        path: path.to_path_buf(),
        line: 0,
        detail: format!("OBJ: {e}"),
    })?;
    let mut mesh = Mesh::default();
    let mut all_normals = true;
    let mut all_colors = true;
    let mut all_uvs = true;
    for m in &models {
        let mm = &m.mesh;
        let nv = mm.positions.len() / 3;
        let base = mesh.positions.len() as u32;
        mesh.positions.extend(
            mm.positions
                .chunks_exact(3)
                .map(|c| Vector3::new(c[0] as f64, c[1] as f64, c[2] as f64)),
        );
        if mm.normals.len() == 3 * nv {
            mesh.normals.extend(
                mm.normals
                    .chunks_exact(3)
                    .map(|c| Vector3::new(c[0] as f64, c[1] as f64, c[2] as f64)),
            );
        } else {
            all_normals = false;
        }
        if mm.texcoords.len() == 2 * nv {
            mesh.uvs.extend(
                mm.texcoords
                    .chunks_exact(2)
                    .map(|c| [c[0] as f64, c[1] as f64]),
            );
        } else {
            all_uvs = false;
        }
        if mm.vertex_color.len() == 3 * nv {
            mesh.colors.extend(
                mm.vertex_color
                    .chunks_exact(3)
                    .map(|c| Vector3::new(c[0] as f64, c[1] as f64, c[2] as f64)),
            );
        } else {
            all_colors = false;
        }
        for (fi, f) in mm.indices.chunks_exact(3).enumerate() {
            if f.iter().any(|&i| i as usize >= nv) {
                return Err(DataError::Text {
                    path: path.to_path_buf(),
                    line: 0,
                    detail: format!(
                        "model `{}` face {fi} indexes past its {nv} vertices",
                        m.name
                    ),
                });
            }
            mesh.faces.push([f[0] + base, f[1] + base, f[2] + base]);
        }
    }
    if let Some(i) = mesh
        .positions
        .iter()
        .position(|p| !p.iter().all(|v| v.is_finite()))
    {
        return Err(DataError::Text {
            path: path.to_path_buf(),
            line: 0,
            detail: format!("vertex {i} is not finite"),
        });
    }
    if mesh.positions.is_empty() {
        return Err(DataError::Text {
            path: path.to_path_buf(),
            line: 0,
            detail: "OBJ holds no vertices".into(),
        });
    }
    if !all_normals {
        mesh.normals.clear();
    }
    // A scanner's mesh may carry undefined normals (`vn nan nan nan` on a degenerate
    // vertex): they read as zero, which every consumer treats as "use the face normal".
    for n in &mut mesh.normals {
        if !n.iter().all(|v| v.is_finite()) {
            *n = Vector3::zeros();
        }
    }
    if !all_colors {
        mesh.colors.clear();
    }
    let texture_name = material_texture(path, materials)?;
    let why = match texture_name {
        None => Some(Untextured::NoTexture),
        Some(_) if !all_uvs => Some(Untextured::NoTexcoords),
        Some(name) => {
            let dir = path.parent().unwrap_or(Path::new("."));
            let tex = crate::mesh::texture::Texture::load(&dir.join(name.trim()))?;
            mesh.texture = Some(std::sync::Arc::new(tex));
            None
        }
    };
    if why.is_some() || !all_uvs {
        mesh.uvs.clear();
    }
    Ok((mesh, why))
}

/// The diffuse texture named by the first material that has one; an `.mtl` file that is
/// named but does not load is an error naming it.
fn material_texture(
    path: &Path,
    materials: Result<Vec<tobj::Material>, tobj::LoadError>,
) -> Result<Option<String>, DataError> {
    match materials {
        Ok(ms) => Ok(ms
            .into_iter()
            .find_map(|m| m.diffuse_texture.filter(|t| !t.trim().is_empty()))),
        // No `mtllib` line at all: tobj reports an empty material list, not an error; a
        // named library that fails to open or parse lands here.
        Err(e) => {
            if mtllib_named(path) {
                Err(DataError::Text {
                    path: path.to_path_buf(),
                    line: 0,
                    detail: format!("OBJ material library (mtllib): {e}"),
                })
            } else {
                Ok(None)
            }
        }
    }
}

/// Checks the material libraries an OBJ names (`mtllib`, relative to its folder) for what the
/// MTL parser cannot take: a colour line (`Ka`, `Kd`, `Ks`, `Ke`) with fewer than three values
/// (tobj 4.0 panics on it). A library that does not exist is left to the parser's error.
fn check_materials(obj: &Path) -> Result<(), DataError> {
    let Ok(bytes) = std::fs::read(obj) else {
        return Ok(());
    };
    let dir = obj.parent().unwrap_or(Path::new("."));
    for l in bytes.split(|&c| c == b'\n') {
        let l = String::from_utf8_lossy(l);
        let mut w = l.split_whitespace();
        if w.next() != Some("mtllib") {
            continue;
        }
        for name in w {
            let mtl = dir.join(name);
            let Ok(text) = std::fs::read(&mtl) else {
                continue;
            };
            for (i, line) in text.split(|&c| c == b'\n').enumerate() {
                let line = String::from_utf8_lossy(line);
                let mut words = line.split_whitespace();
                if let Some(key @ ("Ka" | "Kd" | "Ks" | "Ke")) = words.next() {
                    let n = words.count();
                    if n < 3 {
                        return Err(DataError::Text {
                            path: mtl,
                            line: i + 1,
                            detail: format!("MTL: `{key}` needs three values (r g b), got {n}"),
                        });
                    }
                }
            }
        }
    }
    Ok(())
}

/// Whether the OBJ has a `mtllib` line.
fn mtllib_named(path: &Path) -> bool {
    std::fs::read(path)
        .map(|b| {
            b.split(|&c| c == b'\n')
                .any(|l| l.trim_ascii_start().starts_with(b"mtllib"))
        })
        .unwrap_or(false)
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;

    /// A colour line with one value (the parser would panic on it) is an error naming the MTL
    /// file and its line (found by the fuzz target).
    #[test]
    fn a_short_mtl_colour_line_is_an_error_naming_the_file_and_line() {
        let dir = std::env::temp_dir().join(format!("bipose-obj-mtl-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let p = dir.join("m.obj");
        std::fs::write(&p, "mtllib m.mtl\nv 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n").unwrap();
        std::fs::write(dir.join("m.mtl"), "newmtl a\nKd 0.12345\n").unwrap();
        let e = read_obj(&p).unwrap_err();
        assert!(matches!(e, DataError::Text { line: 2, .. }), "{e:?}");
        assert!(
            e.to_string().contains("m.mtl") && e.to_string().contains("Kd"),
            "{e}"
        );
        std::fs::write(dir.join("m.mtl"), "newmtl a\nKd 0.1 0.2 0.3\n").unwrap();
        assert_eq!(read_obj(&p).unwrap().positions.len(), 3);
        std::fs::remove_dir_all(&dir).unwrap();
    }

    /// A relative face index before the first texture coordinate (found by the fuzz target; the
    /// parser wrapped it) and a zero index are errors naming the line.
    #[test]
    fn face_indices_before_the_first_element_are_errors() {
        let dir = std::env::temp_dir().join(format!("bipose-obj-rel-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let p = dir.join("m.obj");
        std::fs::write(&p, "v 0 0 0\nv 1 0 0\nv 0 1 0\nvt 0 0\nf 1 3/-11 2\n").unwrap();
        let e = read_obj(&p).unwrap_err();
        assert!(matches!(e, DataError::Text { line: 5, .. }), "{e:?}");
        assert!(e.to_string().contains("texture coordinate"), "{e}");
        std::fs::write(&p, "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 0 1 2\n").unwrap();
        assert!(read_obj(&p).is_err());
        // Relative indices that stay inside are fine.
        std::fs::write(&p, "v 0 0 0\nv 1 0 0\nv 0 1 0\nf -3 -2 -1\n").unwrap();
        assert_eq!(read_obj(&p).unwrap().faces.len(), 1);
        std::fs::remove_dir_all(&dir).unwrap();
    }

    /// The count check on lowered limits (a file over the real ones would be gigabytes).
    #[test]
    fn too_many_vertex_or_face_lines_are_an_error_naming_file_and_line() {
        let dir = std::env::temp_dir().join(format!("bipose-obj-limits-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let p = dir.join("m.obj");
        std::fs::write(
            &p,
            "# t\nv 0 0 0\nv 1 0 0\nv 0 1 0\nvn 0 0 1\nf 1 2 3\nf 1 3 2\n",
        )
        .unwrap();
        assert!(check_counts(&p, 3, 2).is_ok());
        let e = check_counts(&p, 2, 2).unwrap_err();
        assert!(matches!(e, DataError::Text { line: 4, .. }), "{e:?}");
        let msg = e.to_string();
        assert!(
            msg.contains("m.obj") && msg.contains("more than 2 vertex"),
            "{msg}"
        );
        let e = check_counts(&p, 3, 1).unwrap_err().to_string();
        assert!(e.contains("more than 1 face"), "{e}");
        // The real limits accept it, and the reader reads it.
        assert_eq!(read_obj(&p).unwrap().positions.len(), 3);
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
