//! Backgrounds: textured infinite planes (the table under the object, a wall
//! behind it) ray-cast per pixel, and image-space noise where no plane is hit.
//!
//! # Maths
//! The ray of pixel `(u, v)` is `x(z) = z·((u − cx)/fx, (v − cy)/fy, 1)`, so its
//! camera depth is the ray parameter `z`. A plane `{x : n·x = d}` (camera frame)
//! is hit at `z = d / (n·r)` when `n·r ≠ 0` and `z > near`; the nearest hit wins,
//! and it replaces the rasterised surface only when it is nearer than it.
//! Textures are value noise: lattice values `h(i, j) ∈ [0, 1)` from a hash of
//! the cell, blended with the smoothstep `s(f) = f²(3 − 2f)` over the cell
//! `⌊(a, b)/scale⌋` of the in-plane coordinates `(a, b)` (metres), two octaves,
//! and mapped to colour by `c = (1 − h)·c_a + h·c_b`.
//!
//! ```
//! use bipose_data::synth::background::value_noise;
//! let a = value_noise(3, 0.25, 0.5);
//! assert!((0.0..=1.0).contains(&a));
//! assert_eq!(a, value_noise(3, 0.25, 0.5));
//! ```

use bipose_geom::CameraIntrinsics;
use nalgebra::Vector3;

use super::raster::{FrameBuffer, NO_INSTANCE};
use super::seed::mix64;
use super::shading::{Light, Shaded};

/// Lattice value in `[0, 1)` of cell `(i, j)`: a multiply-xorshift hash.
#[inline]
fn lattice(seed: u64, i: i64, j: i64) -> f64 {
    let mut h = (i as u64).wrapping_mul(0x9E37_79B9_7F4A_7C15) ^ (j as u64).wrapping_mul(0xC2B2_AE3D_27D4_EB4F) ^ seed;
    h ^= h >> 29;
    h = h.wrapping_mul(0xBF58_476D_1CE4_E5B9);
    h ^= h >> 32;
    (h >> 11) as f64 * (1.0 / (1u64 << 53) as f64)
}

/// `⌊x⌋` as an integer without a libm call (|x| < 2⁶³).
#[inline]
fn floor_i64(x: f64) -> i64 {
    let t = x as i64;
    if (t as f64) > x {
        t - 1
    } else {
        t
    }
}

/// Smoothed value noise in `[0, 1]` at `(x, y)` (lattice spacing 1).
pub fn value_noise(seed: u64, x: f64, y: f64) -> f64 {
    let (i, j) = (floor_i64(x), floor_i64(y));
    let (tx, ty) = (x - i as f64, y - j as f64);
    let (sx, sy) = (tx * tx * (3.0 - 2.0 * tx), ty * ty * (3.0 - 2.0 * ty));
    let a = lattice(seed, i, j) * (1.0 - sx) + lattice(seed, i + 1, j) * sx;
    let b = lattice(seed, i, j + 1) * (1.0 - sx) + lattice(seed, i + 1, j + 1) * sx;
    a * (1.0 - sy) + b * sy
}

/// A two-colour, two-octave value-noise texture.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct NoiseTexture {
    /// Hash seed.
    pub seed: u64,
    /// Feature size (same unit as the coordinates).
    pub scale: f64,
    /// Colour at noise 0.
    pub color_a: Vector3<f64>,
    /// Colour at noise 1.
    pub color_b: Vector3<f64>,
}

impl NoiseTexture {
    /// The texture colour at `(a, b)`.
    pub fn color(&self, a: f64, b: f64) -> Vector3<f64> {
        let (x, y) = (a / self.scale, b / self.scale);
        let h = 0.65 * value_noise(self.seed, x, y) + 0.35 * value_noise(mix64(self.seed), 4.0 * x, 4.0 * y);
        self.color_a * (1.0 - h) + self.color_b * h
    }
}

/// An infinite textured plane `{x : normal·x = offset}` in the camera frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TexturedPlane {
    /// Unit normal, camera frame.
    pub normal: Vector3<f64>,
    /// `normal·x` on the plane, metres.
    pub offset: f64,
    /// A point of the plane (texture origin), camera frame.
    pub origin: Vector3<f64>,
    /// In-plane texture axis a (unit), camera frame.
    pub axis_a: Vector3<f64>,
    /// In-plane texture axis b (unit), camera frame.
    pub axis_b: Vector3<f64>,
    /// Its texture.
    pub texture: NoiseTexture,
}

/// Writes the background into the empty or farther pixels of `fb` and `shaded`:
/// plane hits get depth, shaded colour and normal (instance cleared); pixels
/// that hit no plane keep infinite depth and get `sky` in image coordinates.
///
/// # Shapes
/// `fb`, `shaded` buffers `[H·W]`.
#[allow(clippy::too_many_arguments)]
pub fn draw_background(
    fb: &mut FrameBuffer,
    shaded: &mut Shaded,
    camera: &CameraIntrinsics,
    planes: &[TexturedPlane],
    sky: &NoiseTexture,
    light: &Light,
    near: f64,
    far: f64,
) {
    let w = fb.width();
    for idx in 0..fb.depth.len() {
        let (u, v) = ((idx % w) as f64, (idx / w) as f64);
        let r = Vector3::new((u - camera.cx) / camera.fx, (v - camera.cy) / camera.fy, 1.0);
        let mut best: Option<(f64, usize)> = None;
        for (k, p) in planes.iter().enumerate() {
            let denom = p.normal.dot(&r);
            if denom.abs() < 1e-12 {
                continue;
            }
            let z = p.offset / denom;
            if z > near && z < far && best.is_none_or(|(bz, _)| z < bz) {
                best = Some((z, k));
            }
        }
        match best {
            Some((z, k)) if (z as f32) < fb.depth[idx] => {
                let p = &planes[k];
                let x = r * z;
                let d = x - p.origin;
                let albedo = p.texture.color(d.dot(&p.axis_a), d.dot(&p.axis_b));
                let n = if p.normal.dot(&x) > 0.0 { -p.normal } else { p.normal };
                let c = albedo * light.intensity(&n);
                fb.depth[idx] = z as f32;
                fb.instance[idx] = NO_INSTANCE;
                shaded.color[idx] = [c.x as f32, c.y as f32, c.z as f32];
                shaded.normal[idx] = [n.x as f32, n.y as f32, n.z as f32];
            }
            _ if fb.instance[idx] == NO_INSTANCE && !fb.depth[idx].is_finite() => {
                let c = sky.color(u, v);
                shaded.color[idx] = [c.x as f32, c.y as f32, c.z as f32];
            }
            _ => {}
        }
    }
}
