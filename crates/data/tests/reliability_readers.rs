//! Reliability of the dataset readers under corrupted input (RELIABILITY.md §1):
//! PLY, BOP JSON, LineMOD `gt.yml`, YCB `-meta.mat` and depth / mask PNGs.
//!
//! Bounded, seeded mutation checks that CI runs: each valid fixture (built here,
//! plus cut-down real files from `../shared/data` when present) is mutated a
//! fixed number of times with a ChaCha8 stream (bit flips, interesting bytes,
//! inserted / deleted / duplicated ranges, and — for text formats — numeric
//! tokens replaced by extreme values such as `1e309`, `nan`, `-1`, `2^32`). Every
//! mutant is fed to the reader inside `catch_unwind`; the property is
//! **"returns `Ok` or `Err`, never panics"**, plus the reader's documented
//! invariants on `Ok` (finite positions, face indices in range, parallel arrays).
//! A failing mutant is printed (seed, case number, bytes) so it can become a
//! regression test. The long-running counterpart is the cargo-fuzz crate in
//! `fuzz/` (see RELIABILITY.md).
//!
//! Specific regression tests below pin individual hostile inputs, e.g. a PLY
//! header claiming 10¹² vertices (see also `reliability_alloc.rs`, which checks
//! the allocation size itself). A test pinning a bug found here names the
//! input, the cause and the fix in its doc comment; such tests were `#[ignore]`d
//! until the owning crate fixed the bug (all have been fixed; RELIABILITY.md
//! lists them).

use std::collections::BTreeMap;
use std::panic::{catch_unwind, AssertUnwindSafe};
use std::path::Path;

use bipose_data::bop::{read_models_info, BopScene};
use bipose_data::frame::{load_depth_mm, load_mask, write_depth_png, MaskRule};
use bipose_data::linemod::read_gt_yml;
use bipose_data::mesh::ply::parse_ply;
use bipose_data::mesh::{load_mesh, write_ply, Mesh};
use bipose_data::ycb::read_meta;
use nalgebra::Vector3;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

// ---------------------------------------------------------------- helpers

// The shared real-data folder, or `None` (with a skip message) when absent; panics
// instead under `BIPOSE_REQUIRE_DATA=1`.
use bipose_testkit::shared_data as shared;

/// A fresh temporary folder, removed on drop.
fn temp_dir(tag: &str) -> bipose_testkit::ScratchDir {
    bipose_testkit::ScratchDir::new(&format!("reliability-{tag}"))
}

/// Values that break parsers: boundaries, overflow, non-finite literals.
const EXTREME_TOKENS: [&str; 14] = [
    "0",
    "-1",
    "1e309",
    "-1e309",
    "nan",
    "inf",
    "4294967296",
    "18446744073709551616",
    "1000000000000",
    "-0",
    "2147483648",
    "1e-320",
    "255",
    "65536",
];

/// Bytes that often sit on a branch: zero, 0xff, sign bits, ASCII separators.
const INTERESTING_BYTES: [u8; 10] = [0x00, 0xff, 0x7f, 0x80, b'\n', b' ', b',', b'-', b'9', b'e'];

/// One seeded mutation of `input` (1–4 stacked edits).
fn mutate(input: &[u8], rng: &mut ChaCha8Rng, text: bool) -> Vec<u8> {
    let mut v = input.to_vec();
    for _ in 0..rng.random_range(1..=4) {
        let len = v.len();
        let kind = rng.random_range(0..if text { 7 } else { 6 });
        match kind {
            0 if len > 0 => {
                let i = rng.random_range(0..len);
                v[i] ^= 1 << rng.random_range(0..8);
            }
            1 if len > 0 => {
                let i = rng.random_range(0..len);
                v[i] = INTERESTING_BYTES[rng.random_range(0..INTERESTING_BYTES.len())];
            }
            2 => {
                let i = rng.random_range(0..=len);
                let n = rng.random_range(1..=8);
                let bytes: Vec<u8> = (0..n).map(|_| rng.random()).collect();
                v.splice(i..i, bytes);
            }
            3 if len > 0 => {
                let i = rng.random_range(0..len);
                let n = rng.random_range(1..=(len - i).min(64));
                v.drain(i..i + n);
            }
            4 if len > 0 => {
                let i = rng.random_range(0..len);
                let n = rng.random_range(1..=(len - i).min(64));
                let chunk = v[i..i + n].to_vec();
                let j = rng.random_range(0..=len);
                v.splice(j..j, chunk);
            }
            5 if len > 0 => {
                // Truncate.
                let i = rng.random_range(0..len);
                v.truncate(i);
            }
            6 => replace_number_token(&mut v, rng),
            _ => {}
        }
    }
    v
}

/// Replaces one ASCII numeric token with an extreme value.
fn replace_number_token(v: &mut Vec<u8>, rng: &mut ChaCha8Rng) {
    let is_num = |b: u8| b.is_ascii_digit() || b == b'.' || b == b'-' || b == b'e' || b == b'+';
    let starts: Vec<usize> = (0..v.len())
        .filter(|&i| v[i].is_ascii_digit() && (i == 0 || !is_num(v[i - 1])))
        .collect();
    if starts.is_empty() {
        return;
    }
    let s = starts[rng.random_range(0..starts.len())];
    let mut e = s;
    while e < v.len() && is_num(v[e]) {
        e += 1;
    }
    let tok = EXTREME_TOKENS[rng.random_range(0..EXTREME_TOKENS.len())];
    v.splice(s..e, tok.bytes());
}

/// Runs `check` on `cases` mutants of `seed_input`; panics (listing the first
/// offending mutants) if any call panicked.
fn fuzz_bounded(
    name: &str,
    seed_input: &[u8],
    seed: u64,
    cases: usize,
    text: bool,
    mut check: impl FnMut(&[u8]),
) {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut failures: Vec<(usize, Vec<u8>, String)> = Vec::new();
    // Silence the default hook's backtraces while probing; restore afterwards.
    let hook = std::panic::take_hook();
    std::panic::set_hook(Box::new(|_| {}));
    for case in 0..cases {
        let m = mutate(seed_input, &mut rng, text);
        if let Err(p) = catch_unwind(AssertUnwindSafe(|| check(&m))) {
            let msg = p
                .downcast_ref::<String>()
                .cloned()
                .or_else(|| p.downcast_ref::<&str>().map(|s| s.to_string()))
                .unwrap_or_default();
            failures.push((case, m, msg));
        }
    }
    std::panic::set_hook(hook);
    if let Some((case, m, msg)) = failures.first() {
        let shown = if text {
            format!("{:?}", String::from_utf8_lossy(m))
        } else {
            format!("{m:02x?}")
        };
        panic!(
            "{name}: {} of {cases} mutants panicked (seed {seed}); first: case {case}: {msg}\ninput ({} bytes): {shown}",
            failures.len(),
            m.len()
        );
    }
}

// ---------------------------------------------------------------- fixtures

fn ply_ascii() -> Vec<u8> {
    b"ply\nformat ascii 1.0\ncomment fixture\nelement vertex 4\nproperty float x\nproperty float y\nproperty float z\n\
property float nx\nproperty float ny\nproperty float nz\nproperty uchar red\nproperty uchar green\nproperty uchar blue\n\
property uchar alpha\nelement face 2\nproperty list uchar int vertex_indices\nend_header\n\
0 0 0 0 0 1 255 0 0 255\n10 0 0 0 0 1 0 255 0 255\n10 10 0 0 0 1 0 0 255 255\n0 10 5 0 0.6 0.8 9 9 9 255\n\
3 0 1 2\n4 0 2 3 1\n"
        .to_vec()
}

fn ply_binary(big_endian: bool) -> Vec<u8> {
    let fmt = if big_endian {
        "binary_big_endian"
    } else {
        "binary_little_endian"
    };
    let mut b = format!(
        "ply\nformat {fmt} 1.0\nelement vertex 4\nproperty float x\nproperty float y\nproperty float z\n\
property double nx\nproperty double ny\nproperty double nz\nproperty ushort red\nproperty ushort green\nproperty ushort blue\n\
element face 2\nproperty list uchar uint vertex_indices\nelement extra 1\nproperty list ushort short junk\nend_header\n"
    )
    .into_bytes();
    let f32b = |x: f32| {
        if big_endian {
            x.to_be_bytes()
        } else {
            x.to_le_bytes()
        }
    };
    let f64b = |x: f64| {
        if big_endian {
            x.to_be_bytes()
        } else {
            x.to_le_bytes()
        }
    };
    for (p, n) in [
        ([0.0f32, 0.0, 0.0], [0.0f64, 0.0, 1.0]),
        ([1.0, 0.0, 0.0], [0.0, 0.0, 1.0]),
        ([1.0, 1.0, 0.0], [0.0, 1.0, 0.0]),
        ([0.0, 1.0, 0.5], [1.0, 0.0, 0.0]),
    ] {
        for x in p {
            b.extend_from_slice(&f32b(x));
        }
        for x in n {
            b.extend_from_slice(&f64b(x));
        }
        for c in [1000u16, 20000, 65535] {
            b.extend_from_slice(&if big_endian {
                c.to_be_bytes()
            } else {
                c.to_le_bytes()
            });
        }
    }
    for face in [[0u32, 1, 2], [0, 2, 3]] {
        b.push(3);
        for i in face {
            b.extend_from_slice(&if big_endian {
                i.to_be_bytes()
            } else {
                i.to_le_bytes()
            });
        }
    }
    b.extend_from_slice(&if big_endian {
        2u16.to_be_bytes()
    } else {
        2u16.to_le_bytes()
    });
    b.extend_from_slice(&[0, 1, 0, 2]);
    b
}

/// The first `nv` vertices of a real PLY and the faces among them, as a new file.
fn real_ply_cut(path: &Path, nv: usize) -> Option<Vec<u8>> {
    let mesh = load_mesh(path, 1.0).ok()?;
    let faces: Vec<[u32; 3]> = mesh
        .faces
        .iter()
        .copied()
        .filter(|f| f.iter().all(|&i| (i as usize) < nv))
        .take(80)
        .collect();
    let cut = Mesh {
        positions: mesh.positions[..nv].to_vec(),
        normals: if mesh.normals.is_empty() {
            vec![]
        } else {
            mesh.normals[..nv].to_vec()
        },
        colors: if mesh.colors.is_empty() {
            vec![]
        } else {
            mesh.colors[..nv].to_vec()
        },
        faces,
        ..Default::default()
    };
    let dir = temp_dir("plycut");
    let out = dir.join("cut.ply");
    write_ply(&out, &cut, 1.0, false).ok()?;
    std::fs::read(&out).ok()
}

fn check_ply(bytes: &[u8]) {
    if let Ok(p) = parse_ply(bytes, Path::new("mutant.ply")) {
        let n = p.positions.len();
        assert!(
            p.positions.iter().all(|v| v.iter().all(|c| c.is_finite())),
            "non-finite position accepted"
        );
        assert!(
            p.faces.iter().all(|f| f.iter().all(|&i| (i as usize) < n)),
            "face index out of range accepted"
        );
        assert!(
            p.normals.is_empty() || p.normals.len() == n,
            "normals not parallel"
        );
        assert!(
            p.colors.is_empty() || p.colors.len() == n,
            "colours not parallel"
        );
    }
}

// ------------------------------------------------------- MAT v5 fixture

fn pad8(v: &mut Vec<u8>) {
    while !v.len().is_multiple_of(8) {
        v.push(0);
    }
}

/// A MAT v5 data element: tag (type, byte count) + payload padded to 8 bytes.
fn mat_element(ty: u32, payload: &[u8]) -> Vec<u8> {
    let mut v = Vec::with_capacity(8 + payload.len() + 7);
    v.extend_from_slice(&ty.to_le_bytes());
    v.extend_from_slice(&(payload.len() as u32).to_le_bytes());
    v.extend_from_slice(payload);
    pad8(&mut v);
    v
}

/// A double (class 6, miDOUBLE) matrix variable, column-major `values`.
fn mat_double(name: &str, dims: &[i32], values: &[f64]) -> Vec<u8> {
    let mut body = mat_element(6, &[6u32.to_le_bytes(), 0u32.to_le_bytes()].concat());
    body.extend(mat_element(
        5,
        &dims
            .iter()
            .flat_map(|d| d.to_le_bytes())
            .collect::<Vec<u8>>(),
    ));
    body.extend(mat_element(1, name.as_bytes()));
    body.extend(mat_element(
        9,
        &values
            .iter()
            .flat_map(|d| d.to_le_bytes())
            .collect::<Vec<u8>>(),
    ));
    mat_element(14, &body)
}

fn mat_header() -> Vec<u8> {
    let mut h = b"MATLAB 5.0 MAT-file, bipose reliability fixture".to_vec();
    h.resize(116, b' ');
    h.extend_from_slice(&[0u8; 8]);
    h.extend_from_slice(&0x0100u16.to_le_bytes());
    h.extend_from_slice(b"IM");
    h
}

/// A YCB-like meta.mat: 2 poses, classes, factor_depth, K, centres.
fn meta_fixture() -> Vec<u8> {
    let pose = [1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0, 0.1, -0.05, 0.8]; // column-major 3×4
    let mut poses = pose.to_vec();
    poses.extend_from_slice(&pose);
    let mut f = mat_header();
    f.extend(mat_double("poses", &[3, 4, 2], &poses));
    f.extend(mat_double("cls_indexes", &[2, 1], &[1.0, 13.0]));
    f.extend(mat_double("factor_depth", &[1, 1], &[10000.0]));
    f.extend(mat_double(
        "intrinsic_matrix",
        &[3, 3],
        &[1066.8, 0.0, 0.0, 0.0, 1067.5, 0.0, 312.9, 241.3, 1.0],
    ));
    f.extend(mat_double("center", &[2, 2], &[320.0, 100.0, 240.0, 50.0]));
    f
}

// ------------------------------------------------------------ tests: PLY

#[test]
fn ply_fixtures_parse_before_mutation() {
    // The fixtures themselves are valid, so the mutation tests start from real structure.
    for (name, bytes) in [
        ("ascii", ply_ascii()),
        ("le", ply_binary(false)),
        ("be", ply_binary(true)),
    ] {
        let p = parse_ply(&bytes, Path::new(name)).unwrap_or_else(|e| panic!("{name}: {e}"));
        assert_eq!(p.positions.len(), 4, "{name}");
        assert_eq!(p.faces.len(), if name == "ascii" { 3 } else { 2 }, "{name}");
        assert_eq!(p.normals.len(), 4);
        assert_eq!(p.colors.len(), 4);
    }
}

#[test]
fn ply_mutants_never_panic() {
    fuzz_bounded("ply ascii", &ply_ascii(), 1, 4000, true, check_ply);
    fuzz_bounded(
        "ply binary le",
        &ply_binary(false),
        2,
        4000,
        false,
        check_ply,
    );
    fuzz_bounded(
        "ply binary be",
        &ply_binary(true),
        3,
        4000,
        false,
        check_ply,
    );
}

#[test]
fn real_ply_mutants_never_panic() {
    let Some(dir) = shared("lmo/models") else {
        return;
    };
    let Some(cut) = real_ply_cut(&dir.join("obj_000001.ply"), 60) else {
        panic!("could not cut obj_000001.ply");
    };
    assert!(parse_ply(&cut, Path::new("cut.ply")).is_ok());
    fuzz_bounded("lmo obj 1 (cut, ascii)", &cut, 4, 1500, true, check_ply);
    let Some(dir) = shared("lmo/models_eval") else {
        return;
    };
    if let Some(cut) = real_ply_cut(&dir.join("obj_000005.ply"), 60) {
        fuzz_bounded("lmo eval obj 5 (cut)", &cut, 5, 1500, true, check_ply);
    }
}

#[test]
fn ply_header_claiming_1e12_vertices_is_an_error_without_allocating() {
    // 10¹² records × 12 bytes would be 12 TB; the body has 24 bytes. The reader must
    // compare the claim with the bytes left before reserving (it does: see
    // reliability_alloc.rs for the allocation measurement).
    for (fmt, body) in [
        ("binary_little_endian", vec![0u8; 24]),
        ("ascii", b"0 0 0\n1 1 1\n".to_vec()),
    ] {
        let mut f = format!(
            "ply\nformat {fmt} 1.0\nelement vertex 1000000000000\nproperty float x\nproperty float y\nproperty float z\n\
element face 1000000000000\nproperty list uchar int vertex_indices\nend_header\n"
        )
        .into_bytes();
        f.extend_from_slice(&body);
        let t = std::time::Instant::now();
        let r = parse_ply(&f, Path::new("huge.ply"));
        assert!(r.is_err(), "{fmt}: accepted a 10^12-vertex header");
        assert!(
            t.elapsed().as_secs_f64() < 1.0,
            "{fmt}: took {:?}",
            t.elapsed()
        );
    }
    // u64 overflow of count × record size, and a count past u64.
    let f = b"ply\nformat binary_little_endian 1.0\nelement vertex 18446744073709551615\nproperty double x\n\
property double y\nproperty double z\nend_header\n";
    assert!(parse_ply(f, Path::new("max.ply")).is_err());
    let f = b"ply\nformat ascii 1.0\nelement vertex 18446744073709551616\nproperty float x\nend_header\n";
    assert!(parse_ply(f, Path::new("over.ply")).is_err());
}

#[test]
fn ply_list_lengths_beyond_the_file_are_errors() {
    // A face claiming 4·10⁹ indices, and an unknown element's list claiming 65535 items.
    let f = b"ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\nproperty float y\nproperty float z\n\
element face 1\nproperty list uint int vertex_indices\nend_header\n0 0 0\n1 0 0\n0 1 0\n4000000000 0 1 2\n";
    assert!(parse_ply(f, Path::new("face.ply")).is_err());
    let mut b = b"ply\nformat binary_little_endian 1.0\nelement vertex 1\nproperty float x\nproperty float y\n\
property float z\nelement junk 1\nproperty list ushort double v\nend_header\n"
        .to_vec();
    b.extend_from_slice(&[0u8; 12]);
    b.extend_from_slice(&65535u16.to_le_bytes());
    assert!(parse_ply(&b, Path::new("junk.ply")).is_err());
}

/// Found by reading `crates/data/src/mesh/ply.rs` (`Body::read`, ASCII branch:
/// `tok.parse::<f64>()` accepts `nan`/`inf`) and `mesh.rs::normalise_all`
/// (a NaN length fails `l > 1e-12`, so the NaN stays): a PLY whose normals are
/// `nan` or `inf` loads with non-finite normals, which then reach the model
/// points through `sample_surface`/`build_object_model`. Binary files can carry
/// NaN bit patterns the same way. Only positions were checked for finiteness.
/// Fixed in `ply.rs` (normals, colours and texture coordinates are now checked
/// like positions); this test keeps it fixed.
#[test]
fn ply_non_finite_normals_are_rejected_or_zeroed() {
    let dir = temp_dir("nan-normals");
    let p = dir.join("nan.ply");
    let text = "ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\nproperty float y\nproperty float z\n\
property float nx\nproperty float ny\nproperty float nz\nelement face 1\nproperty list uchar int vertex_indices\nend_header\n\
0 0 0 nan 0 1\n1 0 0 inf 0 0\n0 1 0 0 0 1\n3 0 1 2\n";
    std::fs::write(&p, text).expect("write fixture");
    match load_mesh(&p, 0.001) {
        Err(_) => {}
        Ok(m) => assert!(
            m.normals.iter().all(|n| n.iter().all(|v| v.is_finite())),
            "load_mesh returned non-finite normals: {:?}",
            m.normals
        ),
    }
}

// ------------------------------------------------------- tests: BOP JSON

fn scene_camera_json() -> String {
    r#"{"0": {"cam_K": [572.4114, 0.0, 325.2611, 0.0, 573.57043, 242.04899, 0.0, 0.0, 1.0], "depth_scale": 1.0},
 "3": {"cam_K": [572.4114, 0.0, 325.2611, 0.0, 573.57043, 242.04899, 0.0, 0.0, 1.0], "depth_scale": 0.1,
       "cam_R_w2c": [1, 0, 0, 0, 1, 0, 0, 0, 1], "cam_t_w2c": [0, 0, 0]}}"#
        .to_string()
}

fn scene_gt_json() -> String {
    r#"{"0": [{"cam_R_m2c": [1, 0, 0, 0, 1, 0, 0, 0, 1], "cam_t_m2c": [10.5, -20, 900], "obj_id": 1},
       {"cam_R_m2c": [0, -1, 0, 1, 0, 0, 0, 0, 1], "cam_t_m2c": [0, 0, 1000], "obj_id": 5}],
 "3": [{"cam_R_m2c": [1, 0, 0, 0, 1, 0, 0, 0, 1], "cam_t_m2c": [1, 2, 3], "obj_id": 1}]}"#
        .to_string()
}

fn scene_gt_info_json() -> String {
    r#"{"0": [{"bbox_obj": [1, 2, 30, 40], "bbox_visib": [1, 2, 30, 40], "px_count_all": 900, "px_count_valid": 800, "px_count_visib": 700, "visib_fract": 0.77},
       {"bbox_obj": [-1, -1, -1, -1], "bbox_visib": [-1, -1, -1, -1], "px_count_all": 0, "px_count_valid": 0, "px_count_visib": 0, "visib_fract": 0.0}],
 "3": [{"bbox_obj": [5, 6, 7, 8], "bbox_visib": [5, 6, 7, 8], "px_count_all": 56, "px_count_valid": 56, "px_count_visib": 56, "visib_fract": 1.0}]}"#
        .to_string()
}

fn models_info_json() -> String {
    r#"{"1": {"diameter": 102.099, "min_x": -37.9343, "min_y": -38.7996, "min_z": -45.8845, "size_x": 75.8686, "size_y": 77.5992, "size_z": 91.769},
 "10": {"diameter": 164.628, "min_x": -50.0, "min_y": -50.0, "min_z": -20.0, "size_x": 100.0, "size_y": 100.0, "size_z": 40.0,
        "symmetries_discrete": [[-1, 0, 0, 0, 0, -1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1]]},
 "11": {"diameter": 80.0, "min_x": -10.0, "min_y": -10.0, "min_z": -40.0, "size_x": 20.0, "size_y": 20.0, "size_z": 80.0,
        "symmetries_continuous": [{"axis": [0, 0, 1], "offset": [0, 0, 0]}]}}"#
        .to_string()
}

#[test]
fn bop_scene_mutants_never_panic() {
    let dir = temp_dir("bopscene");
    let files = [
        ("scene_camera.json", scene_camera_json()),
        ("scene_gt.json", scene_gt_json()),
        ("scene_gt_info.json", scene_gt_info_json()),
    ];
    for (name, text) in &files {
        std::fs::write(dir.join(name), text).expect("write fixture");
    }
    let ok = BopScene::read(&dir, 2).expect("fixture scene reads");
    assert_eq!(ok.im_ids(), vec![0, 3]);
    for (k, (name, text)) in files.iter().enumerate() {
        let path = dir.join(name);
        fuzz_bounded(name, text.as_bytes(), 10 + k as u64, 700, true, |m| {
            std::fs::write(&path, m).expect("write mutant");
            if let Ok(scene) = BopScene::read(&dir, 2) {
                for (&im, list) in &scene.gt {
                    for g in 0..list.len() {
                        let pose = scene.pose(im, g).expect("listed instance has a pose");
                        assert!(pose.is_finite(), "non-finite pose accepted");
                    }
                }
                for im in scene.im_ids() {
                    let _ = scene.intrinsics(im, 640, 480);
                    let d = scene.camera[&im].depth_scale;
                    assert!(d.is_finite() && d > 0.0, "depth_scale {d} accepted");
                }
            }
        });
        std::fs::write(&path, text).expect("restore fixture");
    }
}

#[test]
fn models_info_mutants_never_panic() {
    let dir = temp_dir("modelsinfo");
    let path = dir.join("models_info.json");
    let text = models_info_json();
    std::fs::write(&path, &text).expect("write fixture");
    let ok = read_models_info(&path).expect("fixture reads");
    assert_eq!(ok.len(), 3);
    assert!(ok[&10].symmetries.is_symmetric() && ok[&11].symmetries.is_symmetric());
    fuzz_bounded("models_info.json", text.as_bytes(), 20, 1500, true, |m| {
        std::fs::write(&path, m).expect("write mutant");
        if let Ok(map) = read_models_info(&path) {
            for info in map.values() {
                assert!(
                    info.diameter.is_finite() && info.diameter > 0.0,
                    "diameter {}",
                    info.diameter
                );
            }
        }
    });
    if let Some(real) = shared("lmo/models/models_info.json") {
        let text = std::fs::read(&real).expect("read real models_info");
        fuzz_bounded("lmo models_info.json", &text, 21, 800, true, |m| {
            std::fs::write(&path, m).expect("write mutant");
            let _ = read_models_info(&path);
        });
    }
}

// --------------------------------------------------------- tests: gt.yml

fn gt_yml_fixture() -> String {
    "0:\n- cam_R_m2c: [0.0963, 0.9940, 0.0510, 0.5733, -0.0135, -0.8192, -0.8136, 0.1081, -0.5712]\n  \
cam_t_m2c: [-105.3577, -117.5229, 1014.8497]\n  obj_bb: [244, 150, 44, 58]\n  obj_id: 1\n\
1:\n- cam_R_m2c: [1, 0, 0, 0, 1, 0, 0, 0, 1]\n  cam_t_m2c: [0, 0, 1000]\n  obj_bb: [0, 0, 10, 10]\n  obj_id: 2\n\
- {cam_R_m2c: [1, 0, 0, 0, 1, 0, 0, 0, 1], cam_t_m2c: [1, 2, 3], obj_bb: [1, 2, 3, 4], obj_id: 9}\n"
        .to_string()
}

#[test]
fn gt_yml_mutants_never_panic() {
    let dir = temp_dir("gtyml");
    let p = dir.join("gt.yml");
    std::fs::write(&p, gt_yml_fixture()).expect("write fixture");
    let ok = read_gt_yml(&p).expect("fixture reads");
    assert_eq!(ok.len(), 2);
    assert_eq!(ok[&1].len(), 2);
    assert!((ok[&0][0].pose().cam_t_model.z - 1.0148497).abs() < 1e-9);
    fuzz_bounded("gt.yml", gt_yml_fixture().as_bytes(), 50, 2500, true, |m| {
        std::fs::write(&p, m).expect("write mutant");
        if let Ok(gt) = read_gt_yml(&p) {
            for list in gt.values() {
                for e in list {
                    let _ = e.pose();
                }
            }
        }
    });
}

#[test]
fn gt_yml_alias_expansion_is_bounded() {
    // "Billion laughs": nine levels of 9 aliases each would expand to 9⁹ entries.
    let mut y = String::from("a0: &a0 [1, 1, 1, 1, 1, 1, 1, 1, 1]\n");
    for k in 1..9 {
        let refs = vec![format!("*a{}", k - 1); 9].join(", ");
        y.push_str(&format!("a{k}: &a{k} [{refs}]\n"));
    }
    let dir = temp_dir("gtyml-bomb");
    let p = dir.join("gt.yml");
    std::fs::write(&p, &y).expect("write bomb");
    let t = std::time::Instant::now();
    let r = read_gt_yml(&p);
    assert!(r.is_err(), "accepted a non-gt.yml document");
    assert!(t.elapsed().as_secs_f64() < 5.0, "took {:?}", t.elapsed());
}

/// Found by reading `crates/data/src/linemod/mod.rs::read_gt_yml`: YAML has
/// float literals `.nan` and `.inf`, serde-saphyr maps them to f64 NaN / ∞, and
/// nothing checks `cam_R_m2c` / `cam_t_m2c`, so `LmGtEntry::pose` returns a
/// non-finite ground-truth pose (which then reaches the training targets).
/// Suggested fix: check every `cam_R_m2c` / `cam_t_m2c` value for finiteness in
/// `read_gt_yml` and return `DataError::Field` naming the frame and entry.
#[test]
fn gt_yml_non_finite_values_are_rejected() {
    let dir = temp_dir("gtyml-nan");
    let p = dir.join("gt.yml");
    for bad in ["[.nan, 0, 1000]", "[0, .inf, 1000]", "[0, 0, -.inf]"] {
        let y = format!("0:\n- cam_R_m2c: [1, 0, 0, 0, 1, 0, 0, 0, 1]\n  cam_t_m2c: {bad}\n  obj_bb: [0, 0, 1, 1]\n  obj_id: 1\n");
        std::fs::write(&p, y).expect("write");
        if let Ok(gt) = read_gt_yml(&p) {
            assert!(
                gt[&0][0].pose().is_finite(),
                "{bad}: non-finite pose accepted"
            );
        }
    }
}

// -------------------------------------------------------- tests: meta.mat

#[test]
fn meta_mat_fixture_reads() {
    let dir = temp_dir("meta-ok");
    let p = dir.join("x-meta.mat");
    std::fs::write(&p, meta_fixture()).expect("write fixture");
    let m = read_meta(&p).expect("fixture reads");
    assert_eq!(m.cls_indexes, vec![1, 13]);
    assert!((m.factor_depth - 10000.0).abs() < 1e-9);
    assert!((m.poses[1].cam_t_model - Vector3::new(0.1, -0.05, 0.8)).norm() < 1e-12);
    assert_eq!(m.center.as_ref().map(Vec::len), Some(2));
    let k = m.intrinsic_matrix.expect("K stored");
    assert!((k[2] - 312.9).abs() < 1e-9 && (k[4] - 1067.5).abs() < 1e-9);
}

// Before `read_meta` caught matfile's overflow panics
// (`meta_mat_dimension_product_overflow_is_an_error` below), this check failed in
// builds with debug assertions; it now runs in every profile.
#[test]
fn meta_mat_mutants_never_panic() {
    let dir = temp_dir("meta-fuzz");
    let p = dir.join("x-meta.mat");
    fuzz_bounded("meta.mat", &meta_fixture(), 30, 3000, false, |m| {
        std::fs::write(&p, m).expect("write mutant");
        if let Ok(meta) = read_meta(&p) {
            assert_eq!(meta.poses.len(), meta.cls_indexes.len());
            assert!(meta.factor_depth.is_finite() && meta.factor_depth > 0.0);
        }
    });
}

/// Found by reading `crates/data/src/ycb/meta.rs` (`read_meta`): `factor_depth`
/// only has to be positive and finite, so a tiny value such as 1e-40 passes;
/// `YcbVideo::load_frame` then calls `load_depth_mm(path, 1000 / factor_depth)`,
/// `frame.rs::load_depth_mm` casts that scale to f32 (`depth_scale as f32` = +∞)
/// and every invalid (0) pixel becomes `0 · ∞ = NaN`. The same happens with a
/// BOP `depth_scale` above f32::MAX (e.g. 1e39), which `BopScene::read` accepts.
/// Fixed in `frame.rs::load_depth_mm` (the product is taken in f64 and 0 stays
/// 0); this test keeps it fixed.
#[test]
fn depth_scale_overflowing_f32_never_gives_nan_depth() {
    let dir = temp_dir("depth-scale");
    let p = dir.join("d.png");
    write_depth_png(&p, &[0.0, 1000.0, 0.0, 2000.0], 2, 2, 1.0).expect("write depth");
    let (d, _, _) = load_depth_mm(&p, 1e39).expect("loads");
    assert!(d.iter().all(|v| !v.is_nan()), "depth with NaN: {d:?}");
}

/// Found by fuzzing (`fuzz/` target `meta_mat`, artifact
/// crash-b616b447abbc8fb87b8616796aa7673e4ae62c5b, 10 s into the first run):
/// matfile 0.5.0 `src/parse.rs:617` computes the element count as
/// `dimensions.iter().product::<i32>()`, which overflows for dimensions such as
/// `[65536, 65536, 1]`; and `src/parse.rs:185` (`ceil_to_multiple`) rounds a
/// tag's byte count up to a multiple of 8 in `u32`, which overflows for a
/// count above `u32::MAX − 7` (second run). With debug assertions (`cargo test`, `cargo build`) that
/// is a panic inside `MatFile::parse`, reached from `bipose_data::ycb::read_meta`
/// on any corrupt `-meta.mat`; in release builds it wraps and the file is
/// rejected (so before the fix this test failed only without `--release`).
/// Suggested fix in `crates/data/src/ycb/meta.rs::read_meta`: run
/// `MatFile::parse` inside `std::panic::catch_unwind` and map a panic to
/// `DataError::Mat` (matfile is "alpha quality"), and/or set
/// `[profile.dev.package.matfile] overflow-checks = false` in the root Cargo.toml.
#[test]
fn meta_mat_dimension_product_overflow_is_an_error() {
    let dir = temp_dir("meta-overflow");
    let p = dir.join("x-meta.mat");
    let mut f = mat_header();
    f.extend(mat_double("poses", &[65536, 65536, 1], &[0.0; 12]));
    f.extend(mat_double("cls_indexes", &[1, 1], &[1.0]));
    f.extend(mat_double("factor_depth", &[1, 1], &[10000.0]));
    std::fs::write(&p, &f).expect("write fixture");
    let r = catch_unwind(AssertUnwindSafe(|| read_meta(&p).map(|m| m.poses.len())));
    match r {
        Ok(res) => assert!(res.is_err(), "accepted a 65536×65536 pose array: {res:?}"),
        Err(_) => panic!("read_meta panicked on a dimension product that overflows i32"),
    }
    // Second overflow (400 of the second run's artifacts, e.g.
    // crash-8bbc398f0a68f1c6de2b698894856ef9e51a3a3a): a tag whose byte count is
    // above u32::MAX − 7 overflows `ceil_to_multiple` (matfile `src/parse.rs:185`).
    let mut g = mat_header();
    g.extend_from_slice(&14u32.to_le_bytes());
    g.extend_from_slice(&u32::MAX.to_le_bytes());
    g.extend_from_slice(&[0u8; 16]);
    std::fs::write(&p, &g).expect("write fixture");
    assert!(
        catch_unwind(AssertUnwindSafe(|| read_meta(&p).is_err())).unwrap_or(false),
        "read_meta panicked (or accepted) a tag claiming u32::MAX bytes"
    );
    // The first fuzz artifact, rebuilt (MAT header + 3 variables).
    let crash = fuzz_artifact_meta();
    std::fs::write(&p, &crash).expect("write artifact");
    assert!(
        catch_unwind(AssertUnwindSafe(|| read_meta(&p).is_ok())).is_ok(),
        "read_meta panicked on the fuzz artifact"
    );
}

/// The fuzz artifact of `meta_mat_dimension_product_overflow_is_an_error`: the
/// synthetic seed of `scripts/fuzz-seeds.sh` with the `poses` dimensions
/// mutated to `[0xad000003, 4, 2]` and the `intrinsic_matrix` data partly
/// overwritten. Rebuilt here from the fixture writer (only those bytes differ
/// in ways the reader looks at).
fn fuzz_artifact_meta() -> Vec<u8> {
    let pose = [1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0, 0.1, -0.05, 0.8];
    let mut poses = pose.to_vec();
    poses.extend_from_slice(&pose);
    let mut f = mat_header();
    let mut m = mat_double("poses", &[3, 4, 2], &poses);
    // dims subelement: tag (8) + flags subelement (16) = offset 24; first dim at 32.
    m[32..36].copy_from_slice(&0xad00_0003u32.to_le_bytes());
    f.extend(m);
    f.extend(mat_double("cls_indexes", &[2, 1], &[1.0, 13.0]));
    f.extend(mat_double("factor_depth", &[1, 1], &[10000.0]));
    f
}

/// Found by fuzzing (`fuzz/` target `ply`, artifact
/// crash-45cc1bf6b8638ba62ed6eb8c550b7c98c4aebb8a, first run): `parse_ply`
/// accepts a file with **two** `vertex` elements. Positions of both are
/// appended, but normals (and colours, texture coordinates) only for an element
/// that declares them, so `PlyData.normals` ends up shorter than `positions`
/// (the artifact gives 8 positions and 4 normals), breaking the documented
/// "parallel to positions" invariant; `load_mesh` passes that on in `Mesh`.
/// Suggested fix in `crates/data/src/mesh/ply.rs::parse_ply`: reject a second
/// `vertex` (and `face`) element with a header error, or pad the missing
/// attributes per element.
#[test]
fn ply_with_two_vertex_elements_keeps_attributes_parallel() {
    let f = b"ply\nformat ascii 1.0\nelement vertex 1\nproperty float x\nproperty float y\nproperty float z\n\
property float nx\nproperty float ny\nproperty float nz\nelement vertex 1\nproperty float x\nproperty float y\n\
property float z\nend_header\n0 0 0 0 0 1\n1 1 1\n";
    match parse_ply(f, Path::new("two.ply")) {
        Err(_) => {}
        Ok(p) => assert!(
            p.normals.is_empty() || p.normals.len() == p.positions.len(),
            "{} positions, {} normals",
            p.positions.len(),
            p.normals.len()
        ),
    }
}

// ------------------------------------------------------------ tests: PNG

#[test]
fn depth_png_mutants_never_panic() {
    let dir = temp_dir("png");
    let src = dir.join("src.png");
    let (w, h) = (16u32, 12u32);
    let depth: Vec<f32> = (0..w * h)
        .map(|i| if i % 7 == 0 { 0.0 } else { 500.0 + i as f32 })
        .collect();
    write_depth_png(&src, &depth, w, h, 1.0).expect("write fixture");
    let png = std::fs::read(&src).expect("read fixture");
    let (back, bw, bh) = load_depth_mm(&src, 1.0).expect("fixture loads");
    assert_eq!((bw, bh), (w, h));
    assert!(back.iter().zip(&depth).all(|(a, b)| (a - b).abs() < 0.5));
    let p = dir.join("mutant.png");
    fuzz_bounded("depth png", &png, 40, 2500, false, |m| {
        std::fs::write(&p, m).expect("write mutant");
        if let Ok((d, w, h)) = load_depth_mm(&p, 1.0) {
            assert_eq!(d.len(), w as usize * h as usize);
        }
        if let Ok(mask) = load_mask(&p, MaskRule::NonZero) {
            assert_eq!(
                mask.pixels.len(),
                mask.width as usize * mask.height as usize
            );
        }
    });
    if let Some(real) = shared("ycbv-original/data/000001-label.png") {
        let bytes = std::fs::read(real).expect("read label png");
        fuzz_bounded("ycbv label png", &bytes, 41, 600, false, |m| {
            std::fs::write(&p, m).expect("write mutant");
            let _ = load_mask(&p, MaskRule::Equals(1));
            let _ = load_depth_mm(&p, 1.0);
        });
    }
}

#[test]
fn png_header_claiming_a_huge_image_is_an_error() {
    // A valid 65535×65535 16-bit IHDR (8 GiB decoded) with a one-row IDAT: the
    // decoder's default limits must refuse it before allocating.
    fn chunk(out: &mut Vec<u8>, ty: &[u8; 4], body: &[u8]) {
        out.extend_from_slice(&(body.len() as u32).to_be_bytes());
        let start = out.len();
        out.extend_from_slice(ty);
        out.extend_from_slice(body);
        let crc = crc32(&out[start..]);
        out.extend_from_slice(&crc.to_be_bytes());
    }
    fn crc32(b: &[u8]) -> u32 {
        let mut c = 0xffff_ffffu32;
        for &x in b {
            c ^= x as u32;
            for _ in 0..8 {
                c = if c & 1 != 0 {
                    0xedb8_8320 ^ (c >> 1)
                } else {
                    c >> 1
                };
            }
        }
        !c
    }
    let mut png = b"\x89PNG\r\n\x1a\n".to_vec();
    let mut ihdr = Vec::new();
    ihdr.extend_from_slice(&65535u32.to_be_bytes());
    ihdr.extend_from_slice(&65535u32.to_be_bytes());
    ihdr.extend_from_slice(&[16, 0, 0, 0, 0]);
    chunk(&mut png, b"IHDR", &ihdr);
    // zlib stream of one empty stored block: 78 01 | 01 00 00 ff ff | adler 00 00 00 01
    chunk(
        &mut png,
        b"IDAT",
        &[
            0x78, 0x01, 0x01, 0x00, 0x00, 0xff, 0xff, 0x00, 0x00, 0x00, 0x01,
        ],
    );
    chunk(&mut png, b"IEND", &[]);
    let dir = temp_dir("huge-png");
    let p = dir.join("huge.png");
    std::fs::write(&p, &png).expect("write");
    let t = std::time::Instant::now();
    assert!(load_depth_mm(&p, 1.0).is_err());
    assert!(load_mask(&p, MaskRule::NonZero).is_err());
    assert!(t.elapsed().as_secs_f64() < 2.0, "took {:?}", t.elapsed());
}

#[test]
fn parsed_values_fixture_sanity() {
    // Guards the fixtures above: a BTreeMap of the scene files' keys round-trips.
    let cam: BTreeMap<String, serde_json::Value> =
        serde_json::from_str(&scene_camera_json()).expect("json");
    assert_eq!(cam.len(), 2);
    let gt: BTreeMap<String, serde_json::Value> =
        serde_json::from_str(&scene_gt_json()).expect("json");
    assert_eq!(gt.len(), 2);
}
