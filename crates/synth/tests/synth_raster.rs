//! Rasteriser tests: analytic depth of a tilted plane and a rotated box,
//! perspective-correct attribute interpolation, near-plane culling.

use bipose_data::Mesh;
use bipose_geom::{CameraIntrinsics, ModelToCamera};
use bipose_synth::primitives::MeshBuilder;
use bipose_synth::raster::{rasterize_mesh, FrameBuffer, NO_INSTANCE};
use bipose_synth::shading::{shade, Light, Placed};
use nalgebra::{Matrix3, Rotation3, Vector3};

fn ray(cam: &CameraIntrinsics, u: usize, v: usize) -> Vector3<f64> {
    Vector3::new(
        (u as f64 - cam.cx) / cam.fx,
        (v as f64 - cam.cy) / cam.fy,
        1.0,
    )
}

/// A square of side `2·half` in the model plane z = 0, split into an n×n grid.
fn grid_plane(half: f64, n: usize) -> Mesh {
    let mut m = Mesh::default();
    for i in 0..=n {
        for j in 0..=n {
            let x = -half + 2.0 * half * i as f64 / n as f64;
            let y = -half + 2.0 * half * j as f64 / n as f64;
            m.positions.push(Vector3::new(x, y, 0.0));
            m.normals.push(Vector3::z());
            // Colour linear in model x: red from 0 to 1 across the plane.
            m.colors
                .push(Vector3::new((x + half) / (2.0 * half), 0.5, 0.0));
        }
    }
    let s = (n + 1) as u32;
    for i in 0..n as u32 {
        for j in 0..n as u32 {
            let a = i * s + j;
            m.faces.push([a, a + s, a + s + 1]);
            m.faces.push([a, a + s + 1, a + 1]);
        }
    }
    m
}

fn tilted_pose() -> ModelToCamera {
    let r = *Rotation3::from_euler_angles(1.0, 0.3, 0.2).matrix();
    ModelToCamera::new(r, Vector3::new(0.02, -0.01, 0.9))
}

#[test]
fn tilted_plane_depth_matches_analytic() {
    let cam = CameraIntrinsics::linemod();
    let mesh = grid_plane(0.25, 3);
    let pose = tilted_pose();
    let mut fb = FrameBuffer::for_camera(&cam);
    let stats = rasterize_mesh(&mut fb, &cam, &mesh, &pose, 1, 0.05);
    assert_eq!(stats.drawn, 18);
    // Plane: n·x = n·t with n = R·ẑ.
    let n = pose.cam_r_model * Vector3::z();
    let d = n.dot(&pose.cam_t_model);
    let mut covered = 0;
    let mut max_err_mm = 0.0f64;
    for v in 0..480 {
        for u in 0..640 {
            let i = fb.index(u, v);
            if fb.instance[i] != 1 {
                continue;
            }
            covered += 1;
            let z = d / n.dot(&ray(&cam, u, v));
            max_err_mm = max_err_mm.max((fb.depth[i] as f64 - z).abs() * 1000.0);
        }
    }
    assert!(covered > 20_000, "plane covers {covered} pixels");
    assert!(max_err_mm < 0.5, "max depth error {max_err_mm} mm");
}

/// Nearest positive ray parameter `z` (camera depth) where the ray `z·r` hits
/// the box of half extents `h` at `pose` (slab method in the box frame).
fn ray_box(pose: &ModelToCamera, h: &Vector3<f64>, r: &Vector3<f64>) -> Option<f64> {
    let o = pose.camera_to_model(&Vector3::zeros());
    let dir = pose.cam_r_model.transpose() * r;
    let (mut t0, mut t1) = (f64::NEG_INFINITY, f64::INFINITY);
    for k in 0..3 {
        if dir[k].abs() < 1e-15 {
            if o[k].abs() > h[k] {
                return None;
            }
            continue;
        }
        let a = (-h[k] - o[k]) / dir[k];
        let b = (h[k] - o[k]) / dir[k];
        t0 = t0.max(a.min(b));
        t1 = t1.min(a.max(b));
    }
    (t0 <= t1 && t0 > 0.0).then_some(t0)
}

#[test]
fn rotated_box_depth_matches_analytic() {
    let cam = CameraIntrinsics::linemod();
    let half = Vector3::new(0.05, 0.03, 0.08);
    let mut b = MeshBuilder::new();
    b.add_box(
        &Matrix3::identity(),
        &Vector3::zeros(),
        &half,
        &[Vector3::repeat(0.5); 6],
        2,
    );
    let mesh = b.finish();
    let r = *Rotation3::from_euler_angles(0.4, -0.7, 1.1).matrix();
    let pose = ModelToCamera::new(r, Vector3::new(-0.03, 0.02, 0.7));
    let mut fb = FrameBuffer::for_camera(&cam);
    rasterize_mesh(&mut fb, &cam, &mesh, &pose, 3, 0.05);
    let (mut covered, mut analytic, mut mismatched) = (0usize, 0usize, 0usize);
    let mut max_err_mm = 0.0f64;
    for v in 0..480 {
        for u in 0..640 {
            let i = fb.index(u, v);
            let hit = ray_box(&pose, &half, &ray(&cam, u, v));
            let drawn = fb.instance[i] == 3;
            covered += drawn as usize;
            analytic += hit.is_some() as usize;
            match (drawn, hit) {
                (true, Some(z)) => {
                    max_err_mm = max_err_mm.max((fb.depth[i] as f64 - z).abs() * 1000.0)
                }
                (true, None) | (false, Some(_)) => mismatched += 1,
                (false, None) => {}
            }
        }
    }
    assert!(analytic > 5000, "box covers {analytic} pixels analytically");
    // Only pixel centres lying exactly on the silhouette may disagree.
    assert!(
        mismatched * 200 < analytic,
        "{mismatched} of {analytic} pixels disagree ({covered} drawn)"
    );
    assert!(max_err_mm < 0.5, "max depth error {max_err_mm} mm");
}

#[test]
fn colours_are_interpolated_perspective_correctly() {
    let cam = CameraIntrinsics::linemod();
    // Two big triangles only, strongly tilted: affine interpolation would be visibly wrong.
    let mesh = grid_plane(0.3, 1);
    let r = *Rotation3::from_euler_angles(0.0, 1.1, 0.0).matrix();
    let pose = ModelToCamera::new(r, Vector3::new(0.0, 0.0, 1.0));
    let mut fb = FrameBuffer::for_camera(&cam);
    rasterize_mesh(&mut fb, &cam, &mesh, &pose, 1, 0.05);
    let light = Light {
        direction: Vector3::new(0.0, 0.0, -1.0),
        ambient: 1.0,
        diffuse: 0.0,
    };
    let shaded = shade(
        &fb,
        &cam,
        &[Placed {
            mesh: &mesh,
            pose,
            fallback_color: Vector3::zeros(),
        }],
        &light,
    );
    let mut checked = 0;
    let mut max_err = 0.0f64;
    for v in (0..480).step_by(7) {
        for u in (0..640).step_by(7) {
            let i = fb.index(u, v);
            if fb.instance[i] != 1 {
                continue;
            }
            let x_cam = ray(&cam, u, v) * fb.depth[i] as f64;
            let x_model = pose.camera_to_model(&x_cam);
            let expected = (x_model.x + 0.3) / 0.6;
            max_err = max_err.max((shaded.color[i][0] as f64 - expected).abs());
            checked += 1;
        }
    }
    assert!(checked > 200, "only {checked} pixels checked");
    assert!(max_err < 1e-4, "colour error {max_err}");
}

#[test]
fn nearest_surface_wins_and_near_plane_culls() {
    let cam = CameraIntrinsics::linemod();
    let mesh = grid_plane(0.2, 1);
    let mut fb = FrameBuffer::for_camera(&cam);
    let far = ModelToCamera::new(Matrix3::identity(), Vector3::new(0.0, 0.0, 1.0));
    let near = ModelToCamera::new(Matrix3::identity(), Vector3::new(0.0, 0.0, 0.5));
    rasterize_mesh(&mut fb, &cam, &mesh, &near, 2, 0.05);
    rasterize_mesh(&mut fb, &cam, &mesh, &far, 1, 0.05);
    let c = fb.index(325, 242);
    assert_eq!(fb.instance[c], 2);
    assert!((fb.depth[c] - 0.5).abs() < 1e-6);
    // A plane through the near plane is culled entirely.
    let tilted = ModelToCamera::new(
        *Rotation3::from_euler_angles(1.5, 0.0, 0.0).matrix(),
        Vector3::new(0.0, 0.0, 0.1),
    );
    let mut fb2 = FrameBuffer::for_camera(&cam);
    let stats = rasterize_mesh(&mut fb2, &cam, &mesh, &tilted, 1, 0.05);
    assert_eq!(stats.culled_near, 2);
    assert_eq!(fb2.count(NO_INSTANCE), 640 * 480);
}
