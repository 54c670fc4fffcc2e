//! Rasteriser tests: analytic depth of a tilted plane and a rotated box,
//! perspective-correct attribute interpolation, near-plane culling, and the
//! pixel set of a square under both pixel-centre conventions.

use bipose_data::Mesh;
use bipose_geom::{CameraIntrinsics, ModelToCamera};
use bipose_synth::primitives::MeshBuilder;
use bipose_synth::raster::{
    rasterize_depth_region, rasterize_mesh, FrameBuffer, PixelCentre, NO_INSTANCE,
};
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

/// The covered pixels `(u, v)` of a 0.25 m square at 1 m (f = 64 px: the edges project to
/// `cx ± 8`, `cy ± 8` exactly) rendered with `centre`, as the inclusive column and row ranges
/// of their box, checking that the covered set is exactly that box.
fn square_pixels(cx: f64, cy: f64, centre: PixelCentre) -> ((usize, usize), (usize, usize)) {
    let cam = CameraIntrinsics {
        fx: 64.0,
        fy: 64.0,
        cx,
        cy,
        width: 64,
        height: 48,
    };
    let h = 0.125;
    let mesh = Mesh {
        positions: vec![
            Vector3::new(-h, -h, 0.0),
            Vector3::new(h, -h, 0.0),
            Vector3::new(h, h, 0.0),
            Vector3::new(-h, h, 0.0),
        ],
        faces: vec![[0, 1, 2], [0, 2, 3]],
        ..Default::default()
    };
    let pose = ModelToCamera::new(Matrix3::identity(), Vector3::new(0.0, 0.0, 1.0));
    let mut fb = FrameBuffer::for_camera(&cam).with_pixel_centre(centre);
    rasterize_mesh(&mut fb, &cam, &mesh, &pose, 1, 0.05);
    let covered: Vec<(usize, usize)> = (0..fb.height())
        .flat_map(|v| (0..fb.width()).map(move |u| (u, v)))
        .filter(|&(u, v)| fb.instance[fb.index(u, v)] == 1)
        .collect();
    let us = covered.iter().map(|p| p.0);
    let vs = covered.iter().map(|p| p.1);
    let (u0, u1) = (us.clone().min().unwrap_or(0), us.max().unwrap_or(0));
    let (v0, v1) = (vs.clone().min().unwrap_or(0), vs.max().unwrap_or(0));
    assert_eq!(
        covered.len(),
        (u1 - u0 + 1) * (v1 - v0 + 1),
        "{centre:?}: not a box"
    );
    // The region renderer samples the same points.
    let d = rasterize_depth_region(&cam, &mesh, &pose, (10, 5, 40, 30), 0.05, centre);
    for v in 0..30 {
        for u in 0..40 {
            let inside = (u0..=u1).contains(&(u + 10)) && (v0..=v1).contains(&(v + 5));
            assert_eq!(
                d[v * 40 + u] > 0.0,
                inside,
                "{centre:?}: region pixel ({u}, {v})"
            );
        }
    }
    ((u0, u1), (v0, v1))
}

/// Edges on pixel boundaries (integer coordinates: u ∈ [24, 40], v ∈ [16, 32]): with
/// bop_toolkit's centres (i + ½) the square covers exactly its 16 × 16 px area, columns
/// 24..=39 and rows 16..=31, no centre lies on an edge; with integer centres the centres on
/// the edges count too (17 × 17). Edges through pixel centres (u ∈ [24.5, 40.5]): the half
/// convention now has centres on all four edges, which this rasteriser covers (OpenGL's
/// top-left rule would drop the right column and the bottom row), and the integer one
/// covers 25..=40.
#[test]
fn square_pixel_sets_follow_the_pixel_centre() {
    let half = PixelCentre::HalfInteger;
    let int = PixelCentre::Integer;
    assert_eq!(square_pixels(32.0, 24.0, half), ((24, 39), (16, 31)));
    assert_eq!(square_pixels(32.0, 24.0, int), ((24, 40), (16, 32)));
    assert_eq!(square_pixels(32.5, 24.5, half), ((24, 40), (16, 32)));
    assert_eq!(square_pixels(32.5, 24.5, int), ((25, 40), (17, 32)));
    // A quarter-pixel shift: no ties, both conventions 16 × 16, the half one a pixel left.
    assert_eq!(square_pixels(32.25, 24.25, half), ((24, 39), (16, 31)));
    assert_eq!(square_pixels(32.25, 24.25, int), ((25, 40), (17, 32)));
}

/// The depth-only rectangle rasteriser gives, inside its rectangle, exactly the bits of the
/// full rasteriser's depth (the occlusion trials of the generator rely on it), and leaves the
/// pixels outside alone.
#[test]
fn depth_in_rect_matches_the_full_rasteriser_bit_for_bit() {
    use bipose_synth::procedural::procedural_objects;
    use bipose_synth::raster::rasterize_depth_in_rect;
    let cam = CameraIntrinsics::linemod();
    let objs = procedural_objects(3);
    let rects = [
        (0, 639, 0, 479),
        (250, 390, 180, 300),
        (317, 317, 0, 479),
        (0, 100, 400, 479),
    ];
    let mut checked = 0usize;
    for (k, o) in objs.iter().enumerate() {
        let r = Rotation3::from_euler_angles(0.3 * k as f64, -0.7 + 0.2 * k as f64, 1.1);
        let pose = ModelToCamera::new(
            *r.matrix(),
            Vector3::new(0.01 * k as f64 - 0.03, 0.02, 0.45 + 0.05 * k as f64),
        );
        for centre in [PixelCentre::Integer, PixelCentre::HalfInteger] {
            let mut fb = FrameBuffer::for_camera(&cam).with_pixel_centre(centre);
            rasterize_mesh(&mut fb, &cam, &o.mesh, &pose, 1, 0.05);
            for rect in rects {
                let mut d = vec![-1.0f32; fb.depth.len()];
                for v in rect.2..=rect.3 {
                    d[v * 640 + rect.0..=v * 640 + rect.1].fill(f32::INFINITY);
                }
                rasterize_depth_in_rect(
                    &mut d,
                    (640, 480),
                    centre,
                    &cam,
                    &o.mesh,
                    &pose,
                    0.05,
                    rect,
                );
                for v in 0..480 {
                    for u in 0..640 {
                        let i = v * 640 + u;
                        let inside =
                            (rect.0..=rect.1).contains(&u) && (rect.2..=rect.3).contains(&v);
                        if inside {
                            assert_eq!(
                                d[i].to_bits(),
                                fb.depth[i].to_bits(),
                                "object {k}, pixel ({u}, {v})"
                            );
                            checked += fb.depth[i].is_finite() as usize;
                        } else {
                            assert_eq!(d[i], -1.0, "outside the rectangle: ({u}, {v})");
                        }
                    }
                }
            }
        }
    }
    assert!(checked > 10_000, "the objects cover {checked} pixels");
}
