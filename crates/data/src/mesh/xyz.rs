//! YCB-Video `points.xyz`: one point per line, `x y z` in metres, optionally
//! followed by `nx ny nz`. Blank lines are skipped; anything else is an error.

use std::path::Path;

use nalgebra::Vector3;

use crate::error::{read_text, DataError};
use crate::mesh::Mesh;

/// Reads a points.xyz file as a face-less [`Mesh`] (positions in file units;
/// normals only when every line carries six numbers).
pub fn read_xyz(path: &Path) -> Result<Mesh, DataError> {
    let text = read_text(path, "points.xyz")?;
    let mut positions = Vec::new();
    let mut normals = Vec::new();
    let mut all_have_normals = true;
    for (i, line) in text.lines().enumerate() {
        let vals: Vec<&str> = line.split_whitespace().collect();
        if vals.is_empty() {
            continue;
        }
        if vals.len() != 3 && vals.len() != 6 {
            return Err(DataError::Text {
                path: path.to_path_buf(),
                line: i + 1,
                detail: format!("expected 3 or 6 numbers, got {}", vals.len()),
            });
        }
        let mut v = [0.0f64; 6];
        for (k, s) in vals.iter().enumerate() {
            v[k] = s
                .parse::<f64>()
                .ok()
                .filter(|x| x.is_finite())
                .ok_or_else(|| DataError::Text {
                    path: path.to_path_buf(),
                    line: i + 1,
                    detail: format!("`{s}` is not a finite number"),
                })?;
        }
        positions.push(Vector3::new(v[0], v[1], v[2]));
        if vals.len() == 6 {
            normals.push(Vector3::new(v[3], v[4], v[5]));
        } else {
            all_have_normals = false;
        }
    }
    if positions.is_empty() {
        return Err(DataError::Text {
            path: path.to_path_buf(),
            line: 0,
            detail: "no points".into(),
        });
    }
    if !all_have_normals {
        normals.clear();
    }
    Ok(Mesh {
        positions,
        normals,
        colors: Vec::new(),
        faces: Vec::new(),
        ..Mesh::default()
    })
}
