//! RELIABILITY.md §9: a test per size bound of `bipose_data::limits` that a file can reach through
//! a public reader (the OBJ line counts and the images-per-scene check are unit tests in
//! `mesh/obj.rs` and `bop/mod.rs`, where the limits can be lowered or the check called).

use bipose_data::frame::{load_depth_mm, load_gray8};
use bipose_data::limits::{MAX_IMAGE_SIDE, MAX_MESH_FACES, MAX_MESH_VERTICES};
use bipose_data::mesh::ply::parse_ply;
use bipose_data::DataError;
use std::path::Path;

fn ply_header(vertices: u64, faces: u64) -> Vec<u8> {
    format!(
        "ply\nformat binary_little_endian 1.0\nelement vertex {vertices}\nproperty float x\n\
         property float y\nproperty float z\nelement face {faces}\n\
         property list uchar int vertex_indices\nend_header\n"
    )
    .into_bytes()
}

#[test]
fn ply_vertex_and_face_counts_over_the_limits_are_header_errors() {
    let p = Path::new("hostile.ply");
    for (v, f, what) in [
        (MAX_MESH_VERTICES + 1, 0, "element vertex count"),
        (0, MAX_MESH_FACES + 1, "element face count"),
    ] {
        let e = parse_ply(&ply_header(v, f), p).expect_err("over the limit");
        let msg = e.to_string();
        assert!(
            matches!(&e, DataError::Ply { element, .. } if element == "header"),
            "{e:?}"
        );
        assert!(
            msg.contains("hostile.ply") && msg.contains(what) && msg.contains("above the limit"),
            "{msg}"
        );
    }
    // At the limit the header is accepted; the short body is then the error.
    let msg = parse_ply(&ply_header(MAX_MESH_VERTICES, 0), p)
        .expect_err("short body")
        .to_string();
    assert!(!msg.contains("above the limit"), "{msg}");
}

#[test]
fn images_wider_than_the_limit_are_rejected_from_the_header() {
    let dir = bipose_testkit::ScratchDir::new("image-limits");
    let wide = dir.join("wide.png");
    image::GrayImage::new(MAX_IMAGE_SIDE + 1, 1)
        .save(&wide)
        .expect("write png");
    for e in [
        load_gray8(&wide).expect_err("too wide"),
        load_depth_mm(&wide, 1.0).expect_err("too wide"),
    ] {
        let msg = e.to_string();
        assert!(matches!(&e, DataError::Field { .. }), "{e:?}");
        assert!(
            msg.contains("wide.png") && msg.contains(&format!("{} × 1", MAX_IMAGE_SIDE + 1)),
            "{msg}"
        );
    }
    let ok = dir.join("ok.png");
    image::GrayImage::new(MAX_IMAGE_SIDE, 1)
        .save(&ok)
        .expect("write png");
    assert_eq!(
        load_gray8(&ok).expect("at the limit").width(),
        MAX_IMAGE_SIDE
    );
}
