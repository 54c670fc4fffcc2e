//! LineMOD-like viewpoints: an object standing upright on a table (world
//! plane `z = 0`), seen from the upper hemisphere at a given distance, with an
//! in-plane rotation and the object projected near the image centre.
//!
//! # Maths
//! The object frame is `x_w = R_z(ψ)·x_m + o` with `o = (0, 0, −min_z)` so its
//! bounding box rests on the table. The camera centre is
//! `c = o + d·(cos e cos a, cos e sin a, sin e)` (distance `d`, elevation `e`,
//! azimuth `a`). The look-at rotation has rows `x̂ = f×ẑ/‖f×ẑ‖`, `ŷ = f×x̂`,
//! `f = (o − c)/d` (OpenCV axes: x right, y down, z forward). It is followed
//! by the in-plane rotation `R_z(θ)` and by the rotation `Q` that takes the
//! optical axis to the ray of a random pixel near the centre, so
//! `R_cw = Q·R_z(θ)·R_look`, `t_cw = −R_cw·c`, and the object origin lands on
//! that pixel at depth `d`. The target pose is `R = R_cw·R_z(ψ)`, `t = R_cw·o + t_cw`.
//!
//! ```
//! use bipose_synth::{config::ViewConfig, viewpoint::sample_view};
//! use bipose_geom::CameraIntrinsics;
//! use rand::SeedableRng;
//! let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(1);
//! let cam = CameraIntrinsics::linemod();
//! let view = sample_view(&mut rng, &ViewConfig::default(), (0.6, 1.1), &cam, -0.05);
//! let d = view.target.cam_t_model.norm();
//! assert!(d >= 0.6 - 1e-9 && d <= 1.1 + 1e-9);
//! ```

use bipose_geom::{CameraIntrinsics, ModelToCamera};
use nalgebra::{Matrix3, Rotation3, Unit, Vector3};
use rand::Rng;

use crate::config::ViewConfig;

/// A sampled viewpoint.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct View {
    /// World → camera rotation.
    pub cam_r_world: Matrix3<f64>,
    /// World → camera translation, metres.
    pub cam_t_world: Vector3<f64>,
    /// The target's model → camera pose.
    pub target: ModelToCamera,
    /// Azimuth of the camera about the object, radians.
    pub azimuth: f64,
    /// World position of the target's model origin.
    pub target_origin_world: Vector3<f64>,
}

impl View {
    /// Maps a world point into the camera frame.
    pub fn world_to_camera(&self, x_w: &Vector3<f64>) -> Vector3<f64> {
        self.cam_r_world * x_w + self.cam_t_world
    }
}

fn range(rng: &mut impl Rng, r: (f64, f64)) -> f64 {
    if r.1 > r.0 {
        rng.random_range(r.0..=r.1)
    } else {
        r.0
    }
}

/// Samples a viewpoint at a distance in `distance_range` (metres) of an object
/// whose lowest model-frame z is `min_z` (metres).
pub fn sample_view(
    rng: &mut impl Rng,
    cfg: &ViewConfig,
    distance_range: (f64, f64),
    camera: &CameraIntrinsics,
    min_z: f64,
) -> View {
    let d = range(rng, distance_range);
    let e = range(rng, cfg.elevation_range_deg).to_radians();
    let a = rng.random_range(0.0..std::f64::consts::TAU);
    let psi = rng.random_range(0.0..std::f64::consts::TAU);
    let theta = range(rng, cfg.inplane_range_deg).to_radians();
    let ju: f64 = rng.random_range(-1.0..=1.0);
    let jv: f64 = rng.random_range(-1.0..=1.0);

    let o = Vector3::new(0.0, 0.0, -min_z);
    let c = o + d * Vector3::new(e.cos() * a.cos(), e.cos() * a.sin(), e.sin());
    let f = (o - c) / d;
    // Elevation < 90° keeps f × ẑ away from zero.
    let right = f.cross(&Vector3::z()).normalize();
    let down = f.cross(&right);
    let r_look = Matrix3::from_rows(&[right.transpose(), down.transpose(), f.transpose()]);
    let r_inplane = *Rotation3::from_axis_angle(&Vector3::z_axis(), theta).matrix();
    let u = camera.cx + ju * cfg.centre_jitter * camera.width as f64 / 2.0;
    let v = camera.cy + jv * cfg.centre_jitter * camera.height as f64 / 2.0;
    let ray = Unit::new_normalize(Vector3::new(
        (u - camera.cx) / camera.fx,
        (v - camera.cy) / camera.fy,
        1.0,
    ));
    let q = Rotation3::rotation_between(&Vector3::z(), &ray.into_inner())
        .map(|r| *r.matrix())
        .unwrap_or(Matrix3::identity());
    let cam_r_world = q * r_inplane * r_look;
    let cam_t_world = -(cam_r_world * c);
    let r_wm = *Rotation3::from_axis_angle(&Vector3::z_axis(), psi).matrix();
    let target = ModelToCamera::new(cam_r_world * r_wm, cam_r_world * o + cam_t_world);
    View {
        cam_r_world,
        cam_t_world,
        target,
        azimuth: a,
        target_origin_world: o,
    }
}
