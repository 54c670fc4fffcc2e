//! Mesh readers and writers: real LM-O models, fixture round trips, bad input.

#![allow(clippy::unwrap_used)]

mod common;

use bipose_data::mesh::ply::{parse_ply, read_ply, write_ply_format, PlyFormat};
use bipose_data::mesh::{load_mesh, sample_surface, write_ply, Mesh};
use bipose_data::DataError;
use nalgebra::Vector3;

/// Reads `element NAME N` from a PLY header as text (independent of the reader).
fn header_count(path: &std::path::Path, name: &str) -> usize {
    let bytes = std::fs::read(path).expect("read");
    let head = String::from_utf8_lossy(&bytes[..bytes.len().min(2000)]).into_owned();
    let key = format!("element {name} ");
    let line = head
        .lines()
        .find(|l| l.starts_with(&key))
        .expect("element line");
    line[key.len()..].trim().parse().expect("count")
}

#[test]
fn lmo_models_load_with_unit_normals_and_colours() {
    let Some(root) = common::shared_data("lmo") else {
        return;
    };
    let ids = [1u32, 5, 6, 8, 9, 10, 11, 12];
    for id in ids {
        let path = root.join(format!("models/obj_{id:06}.ply"));
        let raw = read_ply(&path).expect("ascii model parses");
        assert_eq!(raw.format, PlyFormat::Ascii);
        assert_eq!(
            raw.positions.len(),
            header_count(&path, "vertex"),
            "obj {id} vertices"
        );
        assert_eq!(
            raw.faces.len(),
            header_count(&path, "face"),
            "obj {id} faces"
        );
        assert_eq!(raw.normals.len(), raw.positions.len());
        assert_eq!(raw.colors.len(), raw.positions.len());
        // Normals as stored are unit length (to the file's printing precision).
        for n in &raw.normals {
            assert!(
                (n.norm() - 1.0).abs() < 1e-3,
                "obj {id}: |n| = {}",
                n.norm()
            );
        }
        // Colours in 0..1, and not all equal (the models are coloured).
        assert!(raw
            .colors
            .iter()
            .all(|c| c.iter().all(|v| (0.0..=1.0).contains(v))));
        let c0 = raw.colors[0];
        assert!(
            raw.colors.iter().any(|c| (c - c0).norm() > 0.05),
            "obj {id}: uniform colour"
        );
        // Metres after scaling; the bounding box matches models_info.json within 0.1 mm.
        let mesh = load_mesh(&path, 0.001).expect("load");
        let info: serde_json::Value = serde_json::from_str(
            &std::fs::read_to_string(root.join("models/models_info.json")).unwrap(),
        )
        .unwrap();
        let e = &info[id.to_string()];
        let (lo, hi) = mesh.bounds().expect("non-empty");
        for (k, axis) in ["x", "y", "z"].iter().enumerate() {
            let min = e[format!("min_{axis}")].as_f64().unwrap() / 1000.0;
            let size = e[format!("size_{axis}")].as_f64().unwrap() / 1000.0;
            assert!(
                (lo[k] - min).abs() < 1e-4,
                "obj {id} min_{axis}: {} vs {min}",
                lo[k]
            );
            assert!((hi[k] - lo[k] - size).abs() < 1e-4, "obj {id} size_{axis}");
        }
        // The eval model (binary little endian, xyz only) parses too.
        let ev_path = root.join(format!("models_eval/obj_{id:06}.ply"));
        let ev = read_ply(&ev_path).expect("binary model parses");
        assert_eq!(ev.format, PlyFormat::BinaryLittleEndian);
        assert_eq!(ev.positions.len(), header_count(&ev_path, "vertex"));
        assert_eq!(ev.faces.len(), header_count(&ev_path, "face"));
        assert!(ev.normals.is_empty() && ev.colors.is_empty());
    }
}

#[test]
fn lmo_model_diameter_matches_models_info() {
    let Some(root) = common::shared_data("lmo") else {
        return;
    };
    // obj 1 is the smallest (5841 vertices): O(n²) is fast enough.
    let mesh = load_mesh(&root.join("models/obj_000001.ply"), 0.001).expect("load");
    let info: serde_json::Value = serde_json::from_str(
        &std::fs::read_to_string(root.join("models/models_info.json")).unwrap(),
    )
    .unwrap();
    let d = info["1"]["diameter"].as_f64().unwrap() / 1000.0;
    assert!(
        (mesh.diameter() - d).abs() < 2e-4,
        "{} vs {d}",
        mesh.diameter()
    );
}

fn fixture_mesh() -> Mesh {
    Mesh {
        positions: vec![
            Vector3::new(0.0, 0.0, 0.0),
            Vector3::new(0.1, 0.0, 0.0),
            Vector3::new(0.1, 0.2, 0.0),
            Vector3::new(0.0, 0.2, 0.05),
        ],
        normals: vec![
            Vector3::z(),
            Vector3::z(),
            Vector3::new(0.0, 0.6, 0.8),
            Vector3::x(),
        ],
        colors: vec![
            Vector3::new(1.0, 0.0, 0.0),
            Vector3::new(0.0, 1.0, 0.0),
            Vector3::new(0.0, 0.0, 1.0),
            Vector3::new(128.0 / 255.0, 64.0 / 255.0, 32.0 / 255.0),
        ],
        faces: vec![[0, 1, 2], [0, 2, 3]],
        ..Default::default()
    }
}

fn assert_mesh_close(a: &Mesh, b: &Mesh) {
    assert_eq!(a.positions.len(), b.positions.len());
    assert_eq!(a.faces, b.faces);
    for (p, q) in a.positions.iter().zip(&b.positions) {
        assert!((p - q).norm() < 1e-6, "{p:?} vs {q:?}");
    }
    for (p, q) in a.normals.iter().zip(&b.normals) {
        assert!((p - q).norm() < 1e-6);
    }
    for (p, q) in a.colors.iter().zip(&b.colors) {
        assert!((p - q).norm() < 1e-6);
    }
    assert_eq!(a.normals.len(), b.normals.len());
    assert_eq!(a.colors.len(), b.colors.len());
}

#[test]
fn ply_round_trip_all_formats() {
    let dir = common::temp_dir("ply-rt");
    let mesh = fixture_mesh();
    for (name, fmt) in [
        ("a.ply", PlyFormat::Ascii),
        ("le.ply", PlyFormat::BinaryLittleEndian),
        ("be.ply", PlyFormat::BinaryBigEndian),
    ] {
        let path = dir.join(name);
        write_ply_format(&path, &mesh, 1000.0, fmt).expect("write");
        let raw = read_ply(&path).expect("read back");
        assert_eq!(raw.format, fmt);
        // File is in mm.
        assert!((raw.positions[2] - Vector3::new(100.0, 200.0, 0.0)).norm() < 1e-3);
        let back = load_mesh(&path, 0.001).expect("load");
        assert_mesh_close(&mesh, &back);
    }
    write_ply(&dir.join("w.ply"), &mesh, 1.0, true).expect("write_ply");
    assert_eq!(
        read_ply(&dir.join("w.ply")).unwrap().format,
        PlyFormat::BinaryLittleEndian
    );
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn ply_properties_read_by_name_with_any_type_and_quads() {
    // Shuffled property order, double/short/ushort types, alpha, texcoords, a quad,
    // an extra element and an extra face property.
    let mut bytes = Vec::new();
    bytes.extend_from_slice(
        b"ply\nformat binary_big_endian 1.0\ncomment TextureFile tex.png\nelement vertex 4\n\
          property ushort red\nproperty double z\nproperty float nx\nproperty short x\nproperty uchar alpha\n\
          property float ny\nproperty double y\nproperty float nz\nproperty ushort green\nproperty ushort blue\n\
          property float texture_u\nproperty float texture_v\n\
          element face 1\nproperty uchar flags\nproperty list uchar uint vertex_indices\n\
          element edge 1\nproperty int vertex1\nproperty int vertex2\nend_header\n",
    );
    let verts = [
        (0i16, 0.0f64, 0.0f64),
        (2, 0.0, 0.0),
        (2, 3.0, 0.0),
        (0, 3.0, 1.5),
    ];
    for (i, (x, y, z)) in verts.iter().enumerate() {
        bytes.extend_from_slice(&65535u16.to_be_bytes()); // red
        bytes.extend_from_slice(&z.to_be_bytes());
        bytes.extend_from_slice(&0.0f32.to_be_bytes()); // nx
        bytes.extend_from_slice(&x.to_be_bytes());
        bytes.push(255); // alpha
        bytes.extend_from_slice(&0.0f32.to_be_bytes()); // ny
        bytes.extend_from_slice(&y.to_be_bytes());
        bytes.extend_from_slice(&2.0f32.to_be_bytes()); // nz (not unit on purpose)
        bytes.extend_from_slice(&0u16.to_be_bytes()); // green
        bytes.extend_from_slice(&(i as u16 * 10000).to_be_bytes()); // blue
        bytes.extend_from_slice(&(i as f32 * 0.25).to_be_bytes());
        bytes.extend_from_slice(&0.5f32.to_be_bytes());
    }
    bytes.push(7); // flags
    bytes.push(4);
    for i in 0u32..4 {
        bytes.extend_from_slice(&i.to_be_bytes());
    }
    bytes.extend_from_slice(&0i32.to_be_bytes());
    bytes.extend_from_slice(&1i32.to_be_bytes());
    let ply = parse_ply(&bytes, std::path::Path::new("fixture.ply")).expect("parse");
    assert_eq!(ply.positions[2], Vector3::new(2.0, 3.0, 0.0));
    assert_eq!(ply.positions[3], Vector3::new(0.0, 3.0, 1.5));
    assert_eq!(ply.faces, vec![[0, 1, 2], [0, 2, 3]]);
    assert!((ply.colors[0].x - 1.0).abs() < 1e-12);
    assert!((ply.colors[3].z - 30000.0 / 65535.0).abs() < 1e-12);
    assert!(
        (ply.normals[1].z - 2.0).abs() < 1e-12,
        "raw normals are not renormalised"
    );
    assert!((ply.texcoords[2][0] - 0.5).abs() < 1e-7);
    assert_eq!(ply.texture_file.as_deref(), Some("tex.png"));
}

fn expect_ply_err(bytes: &[u8], needle: &str) -> DataError {
    let err = parse_ply(bytes, std::path::Path::new("bad.ply")).expect_err("must fail");
    let msg = err.to_string();
    assert!(msg.contains("bad.ply"), "error names the file: {msg}");
    assert!(msg.contains(needle), "`{msg}` should mention `{needle}`");
    err
}

const HEAD: &str = "ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\nproperty float y\nproperty float z\n\
                    element face 1\nproperty list uchar int vertex_indices\nend_header\n";

#[test]
fn ply_bad_input_is_an_error_naming_file_element_and_line() {
    // Truncated ASCII body: the face line is missing.
    let err = expect_ply_err(format!("{HEAD}0 0 0\n1 0 0\n0 1 0\n").as_bytes(), "face");
    assert!(matches!(err, DataError::Ply { .. }));
    // Truncated vertex record: the error gives the line.
    let err = expect_ply_err(
        format!("{HEAD}0.000 0.000 0.000\n1.000 0.000\n").as_bytes(),
        "end of file",
    );
    match err {
        DataError::Ply { line, element, .. } => {
            assert!(line >= 11, "line {line}");
            assert_eq!(element, "vertex");
        }
        other => panic!("unexpected {other}"),
    }
    // A header whose counts cannot fit in the file.
    expect_ply_err(format!("{HEAD}0 0 0\n1 0\n").as_bytes(), "bytes remain");
    // Header under-declares: leftover data.
    expect_ply_err(
        format!("{HEAD}0 0 0\n1 0 0\n0 1 0\n3 0 1 2\n5 5 5\n").as_bytes(),
        "after the last",
    );
    // Unknown property type.
    expect_ply_err(
        b"ply\nformat ascii 1.0\nelement vertex 1\nproperty float128 x\nend_header\n0\n",
        "float128",
    );
    // Missing end_header, bad magic, bad format.
    expect_ply_err(b"ply\nformat ascii 1.0\nelement vertex 1\n", "end_header");
    expect_ply_err(b"plx\nformat ascii 1.0\nend_header\n", "magic");
    expect_ply_err(b"ply\nformat text 1.0\nend_header\n", "format");
    // Face index out of range and a non-number.
    expect_ply_err(
        format!("{HEAD}0 0 0\n1 0 0\n0 1 0\n3 0 1 9\n").as_bytes(),
        "outside",
    );
    expect_ply_err(
        format!("{HEAD}0 0 0\n1 zero 0\n0 1 0\n3 0 1 2\n").as_bytes(),
        "zero",
    );
    // Missing x.
    expect_ply_err(
        b"ply\nformat ascii 1.0\nelement vertex 1\nproperty float y\nend_header\n0\n",
        "`x`",
    );
    // A lying binary header (10^12 vertices) fails fast without allocating.
    let mut b =
        b"ply\nformat binary_little_endian 1.0\nelement vertex 1000000000000\nproperty float x\n\
                  property float y\nproperty float z\nend_header\n"
            .to_vec();
    b.extend_from_slice(&[0u8; 24]);
    expect_ply_err(&b, "1000000000000");
    // Truncated binary.
    let mut b = b"ply\nformat binary_little_endian 1.0\nelement vertex 2\nproperty float x\n\
                  property float y\nproperty float z\nend_header\n"
        .to_vec();
    b.extend_from_slice(&[0u8; 20]);
    expect_ply_err(&b, "bytes remain");
}

#[test]
fn ply_missing_file_and_unknown_extension() {
    let dir = common::temp_dir("ply-missing");
    let err = load_mesh(&dir.join("none.ply"), 1.0).expect_err("missing");
    assert!(matches!(err, DataError::Missing { .. }), "{err}");
    std::fs::write(dir.join("m.stl"), b"solid").unwrap();
    assert!(load_mesh(&dir.join("m.stl"), 1.0).is_err());
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn xyz_and_obj_readers() {
    let dir = common::temp_dir("xyz-obj");
    std::fs::write(dir.join("points.xyz"), "0.1 0.2 0.3\n\n-0.1 0 1e-2\n").unwrap();
    let m = load_mesh(&dir.join("points.xyz"), 1.0).expect("xyz");
    assert_eq!(m.positions.len(), 2);
    assert!((m.positions[1] - Vector3::new(-0.1, 0.0, 0.01)).norm() < 1e-12);
    std::fs::write(dir.join("bad.xyz"), "0.1 0.2 0.3\n0.1 oops 0.3\n").unwrap();
    let err = load_mesh(&dir.join("bad.xyz"), 1.0).expect_err("bad xyz");
    assert!(err.to_string().contains("line 2"), "{err}");
    std::fs::write(
        dir.join("m.obj"),
        "v 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\nvn 0 0 1\nf 1//1 2//1 3//1 4//1\n",
    )
    .unwrap();
    let m = load_mesh(&dir.join("m.obj"), 0.5).expect("obj");
    assert_eq!(m.faces.len(), 2, "quad triangulated");
    let (lo, hi) = m.bounds().unwrap();
    assert!((hi - lo - Vector3::new(0.5, 0.5, 0.0)).norm() < 1e-6);
    assert!(m.normals.iter().all(|n| (n - Vector3::z()).norm() < 1e-6));
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn surface_sampling_is_area_weighted_and_reproducible() {
    // Two triangles: areas 1 and 3 (the second is three times larger).
    let mesh = Mesh {
        positions: vec![
            Vector3::new(0.0, 0.0, 0.0),
            Vector3::new(1.0, 0.0, 0.0),
            Vector3::new(0.0, 2.0, 0.0),
            Vector3::new(10.0, 0.0, 0.0),
            Vector3::new(13.0, 0.0, 0.0),
            Vector3::new(10.0, 0.0, 2.0),
        ],
        colors: vec![
            Vector3::x(),
            Vector3::x(),
            Vector3::x(),
            Vector3::y(),
            Vector3::y(),
            Vector3::y(),
        ],
        faces: vec![[0, 1, 2], [3, 5, 4]],
        ..Default::default()
    };
    let n = 8000;
    let s = sample_surface(&mesh, n, 42).expect("sample");
    let on_big = s.face_index.iter().filter(|&&f| f == 1).count() as f64 / n as f64;
    assert!(
        (on_big - 0.75).abs() < 0.03,
        "fraction on the larger face {on_big}"
    );
    for ((p, nrm), (c, f)) in s
        .points
        .iter()
        .zip(&s.normals)
        .zip(s.colors.iter().zip(&s.face_index))
    {
        if *f == 0 {
            assert!(
                p.z.abs() < 1e-12
                    && p.x >= -1e-12
                    && p.y >= -1e-12
                    && p.x + p.y / 2.0 <= 1.0 + 1e-9
            );
            assert!((nrm - Vector3::z()).norm() < 1e-9);
            assert!((c - Vector3::x()).norm() < 1e-9);
        } else {
            assert!(p.y.abs() < 1e-12);
            // winding (3, 5, 4): (5−3)×(4−3) = (0,0,2)×(3,0,0) = (0,6,0) → +y
            assert!((nrm - Vector3::y()).norm() < 1e-9);
        }
    }
    let again = sample_surface(&mesh, n, 42).unwrap();
    assert_eq!(s.points, again.points);
    let other = sample_surface(&mesh, n, 43).unwrap();
    assert_ne!(s.points, other.points);
    assert!(sample_surface(
        &Mesh {
            positions: mesh.positions.clone(),
            ..Default::default()
        },
        3,
        0
    )
    .is_err());
}
