//! Textured meshes: a quad with a known texture renders the known colours (also tilted, where
//! only perspective-correct interpolation keeps the texel boundaries where the geometry puts
//! them), an OBJ + MTL + PNG written here loads textured, and the YCB-Video meshes load with
//! their textures, the diameters BOP publishes and a symmetry for the symmetric classes.

use std::sync::Arc;

use bipose_data::mesh::texture::Texture;
use bipose_data::Mesh;
use bipose_geom::{CameraIntrinsics, ModelToCamera};
use bipose_synth::config::{ModelSource, SynthConfig};
use bipose_synth::model_info::Symmetry;
use bipose_synth::raster::{rasterize_mesh, FrameBuffer};
use bipose_synth::shading::{shade, Light, Placed};
use nalgebra::{Matrix3, Rotation3, Vector3};

/// 4×4 texels in four 2×2 blocks: top-left red, top-right green, bottom-left blue,
/// bottom-right white.
fn quadrant_texture() -> Texture {
    let mut rgb = Vec::new();
    for j in 0..4 {
        for i in 0..4 {
            let c: [u8; 3] = match (i < 2, j < 2) {
                (true, true) => [255, 0, 0],
                (false, true) => [0, 255, 0],
                (true, false) => [0, 0, 255],
                (false, false) => [255, 255, 255],
            };
            rgb.extend_from_slice(&c);
        }
    }
    Texture::from_rgb8(4, 4, &rgb).expect("texture")
}

/// A square of side 2·half in z = 0 with uv = (0, 0) at (−half, −half) and (1, 1) at (half, half).
fn textured_quad(half: f64) -> Mesh {
    Mesh {
        positions: vec![
            Vector3::new(-half, -half, 0.0),
            Vector3::new(half, -half, 0.0),
            Vector3::new(half, half, 0.0),
            Vector3::new(-half, half, 0.0),
        ],
        faces: vec![[0, 1, 2], [0, 2, 3]],
        uvs: vec![[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0]],
        texture: Some(Arc::new(quadrant_texture())),
        ..Default::default()
    }
}

/// The expected block colour at model point (x, y) of the quad, when the point is at least
/// `margin` (as a fraction of the side) inside its block's blend-free core.
fn expected(x: f64, y: f64, half: f64, margin: f64) -> Option<[f32; 3]> {
    let (u, v) = ((x + half) / (2.0 * half), (y + half) / (2.0 * half));
    // Bilinear sampling blends across texel centres 0.125, 0.375 | 0.625, 0.875; the core
    // of each block is [0.125, 0.375] or [0.625, 0.875] per axis.
    let core = |t: f64| {
        (0.125 + margin..=0.375 - margin).contains(&t)
            || (0.625 + margin..=0.875 - margin).contains(&t)
    };
    if !(core(u) && core(v)) {
        return None;
    }
    // v = 1 is the top row of the image.
    Some(match (u < 0.5, v > 0.5) {
        (true, true) => [1.0, 0.0, 0.0],
        (false, true) => [0.0, 1.0, 0.0],
        (true, false) => [0.0, 0.0, 1.0],
        (false, false) => [1.0, 1.0, 1.0],
    })
}

fn render_and_check(pose: ModelToCamera) {
    let cam = CameraIntrinsics::linemod();
    let half = 0.1;
    let mesh = textured_quad(half);
    let mut fb = FrameBuffer::for_camera(&cam);
    rasterize_mesh(&mut fb, &cam, &mesh, &pose, 1, 0.05);
    let light = Light {
        direction: Vector3::new(0.0, 0.0, -1.0),
        ambient: 1.0,
        diffuse: 0.0,
    };
    let placed = [Placed {
        mesh: &mesh,
        pose,
        fallback_color: Vector3::repeat(0.5),
    }];
    let shaded = shade(&fb, &cam, &placed, &light);
    let inv = pose.inverse();
    let (mut checked, mut wrong) = (0usize, 0usize);
    for idx in 0..fb.depth.len() {
        if fb.instance[idx] != 1 {
            continue;
        }
        let (u, v) = ((idx % fb.width()) as f64, (idx / fb.width()) as f64);
        let x_c = cam.back_project(u, v, fb.depth[idx] as f64);
        let x_m = inv.apply(&x_c);
        let Some(want) = expected(x_m.x, x_m.y, half, 0.01) else {
            continue;
        };
        checked += 1;
        let got = shaded.color[idx];
        if (0..3).any(|k| (got[k] - want[k]).abs() > 1e-4) {
            wrong += 1;
        }
    }
    assert!(checked > 2000, "only {checked} pixels checked");
    assert_eq!(
        wrong, 0,
        "{wrong} of {checked} pixels have the wrong colour"
    );
}

#[test]
fn a_facing_quad_renders_its_texture_blocks() {
    render_and_check(ModelToCamera::new(
        Matrix3::identity(),
        Vector3::new(0.0, 0.0, 0.6),
    ));
}

#[test]
fn a_tilted_quad_renders_its_texture_blocks_perspective_correctly() {
    // 60° about x: the far half is foreshortened; affine interpolation would shift the
    // block boundary by several pixels.
    let r = *Rotation3::from_axis_angle(&Vector3::x_axis(), 60f64.to_radians()).matrix();
    render_and_check(ModelToCamera::new(r, Vector3::new(0.0, 0.0, 0.5)));
}

#[test]
fn an_obj_with_mtl_and_png_loads_textured_and_bad_textures_name_the_file() {
    let dir = bipose_testkit::ScratchDir::new("obj-tex");
    let obj = "mtllib m.mtl\nv -1 -1 0\nv 1 -1 0\nv 1 1 0\nv -1 1 0\nvt 0 0\nvt 1 0\nvt 1 1\nvt 0 1\nusemtl mat\nf 1/1 2/2 3/3\nf 1/1 3/3 4/4\n";
    std::fs::write(dir.join("q.obj"), obj).expect("obj");
    std::fs::write(dir.join("m.mtl"), "newmtl mat\nmap_Kd tex.png\n").expect("mtl");
    let t = quadrant_texture();
    let mut bytes = Vec::new();
    for j in 0..4 {
        for i in 0..4 {
            let c = t.texel(i, j);
            bytes.extend(c.iter().map(|v| (v * 255.0).round() as u8));
        }
    }
    image::RgbImage::from_raw(4, 4, bytes)
        .expect("img")
        .save(dir.join("tex.png"))
        .expect("png");
    let mesh = bipose_data::mesh::load_mesh(&dir.join("q.obj"), 1.0).expect("textured obj");
    assert!(mesh.is_textured());
    assert_eq!(mesh.uvs.len(), mesh.positions.len());
    // The centre of the top-left block (u, v) = (0.25, 0.75) is red.
    let c = mesh.texture.as_ref().expect("texture").sample(0.25, 0.75);
    assert_eq!(c, Vector3::new(1.0, 0.0, 0.0));
    // Surface samples carry texture colours, not grey.
    let s = bipose_data::mesh::sample_surface(&mesh, 200, 3).expect("samples");
    assert_eq!(s.colors.len(), 200);
    assert!(s.colors.iter().any(|c| c.x > 0.9 && c.y < 0.1));
    // A texture that does not decode: the error names it.
    std::fs::write(dir.join("tex.png"), b"not a png").expect("bad png");
    let e = bipose_data::mesh::load_mesh(&dir.join("q.obj"), 1.0)
        .expect_err("bad texture")
        .to_string();
    assert!(e.contains("tex.png"), "{e}");
    // A named texture that is missing: the error names it.
    std::fs::remove_file(dir.join("tex.png")).expect("rm");
    let e = bipose_data::mesh::load_mesh(&dir.join("q.obj"), 1.0)
        .expect_err("missing texture")
        .to_string();
    assert!(e.contains("tex.png"), "{e}");
    // No texture coordinates: loads untextured, and says why.
    let plain = "mtllib m.mtl\nv -1 -1 0\nv 1 -1 0\nv 1 1 0\nusemtl mat\nf 1 2 3\n";
    std::fs::write(dir.join("p.obj"), plain).expect("obj");
    let (mesh, why) =
        bipose_data::mesh::obj::read_obj_report(&dir.join("p.obj")).expect("plain obj");
    assert!(!mesh.is_textured());
    assert_eq!(why, Some(bipose_data::mesh::obj::Untextured::NoTexcoords));
}

/// BOP's `models_info.json` diameters of ycbv (mm), objects 1–21.
const BOP_YCBV_DIAMETERS: [f64; 21] = [
    172.063, 269.573, 198.377, 120.543, 196.463, 89.797, 142.543, 114.053, 129.546, 197.796,
    259.534, 259.566, 161.922, 124.990, 226.170, 237.299, 203.973, 121.365, 174.746, 217.094,
    102.903,
];

#[test]
fn ycb_video_meshes_load_textured_with_bop_diameters_and_fitted_symmetries() {
    let Some(models_dir) = bipose_testkit::shared_data("ycbv/models") else {
        return;
    };
    let cfg = SynthConfig {
        models: ModelSource::Dir(models_dir),
        ..SynthConfig::default()
    };
    let models = bipose_synth::load_models(&cfg).expect("YCB-V models");
    assert_eq!(models.len(), 21);
    for (m, bop) in models.iter().zip(BOP_YCBV_DIAMETERS) {
        assert!(m.mesh.is_textured(), "{} untextured", m.name);
        assert!(
            (m.info.diameter - bop).abs() < 1.0,
            "{}: diameter {} mm, BOP {bop}",
            m.name,
            m.info.diameter
        );
        // PoseCNN's five symmetric classes, and only they, carry a symmetry.
        let listed = [13, 16, 19, 20, 21].contains(&m.obj_id);
        assert_eq!(m.is_symmetric(), listed, "{}", m.name);
    }
    // The bowl is continuous about (nearly) the model z axis.
    let bowl = bipose_synth::symmetry_fit::fit_symmetry(&models[12].mesh);
    match bowl.symmetry {
        Symmetry::Continuous { axis, .. } => assert!(axis.z.abs() > 0.99, "{axis:?}"),
        other => panic!("bowl: {other:?}"),
    }
}
