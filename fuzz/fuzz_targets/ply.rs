//! Fuzz target: the PLY reader (`bipose_data::mesh::ply::parse_ply`, bytes in)
//! and the mesh → model-point pipeline behind `load_mesh` for small meshes.
//!
//! Invariants checked (a violation panics, which libFuzzer reports):
//! - the reader returns `Ok` or `Err`, never panics or over-allocates
//!   (run with `-malloc_limit_mb`, see `scripts/fuzz-run.sh`);
//! - on `Ok`: positions are finite, every face index addresses a vertex, and
//!   normals / colours / texture coordinates are empty or parallel to the positions;
//! - `sample_surface` and `build_object_model` on the parsed mesh return `Ok`
//!   or `Err` without panicking.
#![no_main]

use std::path::Path;

use bipose_data::mesh::ply::parse_ply;
use bipose_data::mesh::{sample_surface, Mesh};
use bipose_data::object_model::build_object_model;
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    let Ok(ply) = parse_ply(data, Path::new("fuzz.ply")) else {
        return;
    };
    let n = ply.positions.len();
    assert!(
        ply.positions
            .iter()
            .all(|p| p.iter().all(|v| v.is_finite())),
        "non-finite position accepted"
    );
    assert!(
        ply.faces
            .iter()
            .all(|f| f.iter().all(|&i| (i as usize) < n)),
        "face index out of range accepted"
    );
    for (what, len) in [
        ("normals", ply.normals.len()),
        ("colors", ply.colors.len()),
        ("texcoords", ply.texcoords.len()),
    ] {
        assert!(len == 0 || len == n, "{what}: {len} for {n} vertices");
    }
    // Keep the per-input cost bounded: the pipeline is O(faces + samples·points).
    if n > 2000 || ply.faces.len() > 4000 {
        return;
    }
    let mesh = Mesh {
        positions: ply.positions,
        normals: ply.normals,
        colors: ply.colors,
        faces: ply.faces,
        ..Mesh::default()
    };
    let _ = sample_surface(&mesh, 32, 1);
    let _ = build_object_model(1, &mesh, 8, 1, 0.1, false);
});
