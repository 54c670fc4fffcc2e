//! Fuzz target: the OBJ reader with its material library and texture image
//! (`bipose_data::mesh::obj::read_obj_report`, through `tobj`, the MTL parser and the image
//! decoder), and the textured mesh → model-point pipeline.
//!
//! The input is split at the first two `\0` bytes into the OBJ text, the MTL text and the
//! texture bytes, written as `m.obj`, `m.mtl` and `t.png` into a folder of this process (the
//! MTL names `t.png` whenever it has a `map_Kd` line).
//!
//! Invariants checked (a violation panics, which libFuzzer reports):
//! - the reader returns `Ok` or `Err`, never panics or over-allocates
//!   (`-malloc_limit_mb`, see `scripts/fuzz-run.sh`);
//! - on `Ok`: positions are finite, every face index addresses a vertex, normals / colours /
//!   texture coordinates are empty or parallel to the positions, and a texture comes with a
//!   texture coordinate per vertex;
//! - `sample_surface` and `build_object_model` on the mesh return `Ok` or `Err` without
//!   panicking, and sampled colours are finite.
#![no_main]

use std::path::PathBuf;
use std::sync::OnceLock;

use bipose_data::mesh::obj::read_obj_report;
use bipose_data::mesh::sample_surface;
use bipose_data::object_model::build_object_model;
use libfuzzer_sys::fuzz_target;

fn dir() -> &'static PathBuf {
    static DIR: OnceLock<PathBuf> = OnceLock::new();
    DIR.get_or_init(|| {
        let base = std::env::var_os("BIPOSE_FUZZ_TMP")
            .map(PathBuf::from)
            .unwrap_or_else(std::env::temp_dir);
        let d = base.join(format!("bipose-fuzz-obj-{}", std::process::id()));
        std::fs::create_dir_all(&d).expect("fuzz dir");
        d
    })
}

fuzz_target!(|data: &[u8]| {
    let mut parts = data.splitn(3, |&b| b == 0);
    let obj = parts.next().unwrap_or_default();
    let mtl = parts.next().unwrap_or_default();
    let png = parts.next().unwrap_or_default();
    let d = dir();
    let (po, pm, pt) = (d.join("m.obj"), d.join("m.mtl"), d.join("t.png"));
    if std::fs::write(&po, obj).is_err()
        || std::fs::write(&pm, mtl).is_err()
        || std::fs::write(&pt, png).is_err()
    {
        return;
    }
    let Ok((mesh, _why)) = read_obj_report(&po) else {
        return;
    };
    let n = mesh.positions.len();
    assert!(
        mesh.positions.iter().all(|p| p.iter().all(|v| v.is_finite())),
        "non-finite position accepted"
    );
    assert!(
        mesh.faces.iter().all(|f| f.iter().all(|&i| (i as usize) < n)),
        "face index out of range accepted"
    );
    for (what, len) in [
        ("normals", mesh.normals.len()),
        ("colors", mesh.colors.len()),
        ("uvs", mesh.uvs.len()),
    ] {
        assert!(len == 0 || len == n, "{what}: {len} for {n} vertices");
    }
    assert!(
        mesh.texture.is_none() || mesh.uvs.len() == n,
        "a texture without a texture coordinate per vertex"
    );
    if n > 2000 || mesh.faces.len() > 4000 {
        return;
    }
    if let Ok(s) = sample_surface(&mesh, 32, 1) {
        assert!(
            s.colors.iter().all(|c| c.iter().all(|v| v.is_finite())),
            "non-finite sampled colour"
        );
    }
    let _ = build_object_model(1, &mesh, 8, 1, 0.1, false);
});
