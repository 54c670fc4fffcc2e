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
//! `⌊(a, b)/scale⌋` of the in-plane coordinates `(a, b)` (metres), plus an
//! uninterpolated grain `h(⌊4a/scale⌋, ⌊4b/scale⌋)` (weights 0.75 / 0.25), mapped
//! to colour by `c = (1 − h)·c_a + h·c_b`.
//!
//! ```
//! use bipose_synth::background::value_noise;
//! let a = value_noise(3, 0.25, 0.5);
//! assert!((0.0..=1.0).contains(&a));
//! assert_eq!(a, value_noise(3, 0.25, 0.5));
//! ```

use bipose_geom::CameraIntrinsics;
use nalgebra::Vector3;

use crate::raster::{FrameBuffer, NO_INSTANCE};
use crate::seed::mix64;
use crate::shading::{Light, Shaded};

/// Lattice value in `[0, 1)` of cell `(i, j)`: a multiply-xorshift hash.
#[inline]
fn lattice(seed: u64, i: i64, j: i64) -> f64 {
    let mut h = (i as u64).wrapping_mul(0x9E37_79B9_7F4A_7C15)
        ^ (j as u64).wrapping_mul(0xC2B2_AE3D_27D4_EB4F)
        ^ seed;
    h ^= h >> 29;
    h = h.wrapping_mul(0xBF58_476D_1CE4_E5B9);
    h ^= h >> 32;
    // `h >> 11 < 2⁵³` converts exactly through i64 (one instruction).
    ((h >> 11) as i64) as f64 * (1.0 / (1u64 << 53) as f64)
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
        // One smooth octave plus an uninterpolated grain at a quarter of the feature size.
        let grain = lattice(mix64(self.seed), floor_i64(4.0 * x), floor_i64(4.0 * y));
        let h = 0.75 * value_noise(self.seed, x, y) + 0.25 * grain;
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
/// Depth is exact per pixel; the texture is evaluated once per 2×2 pixel
/// block (at the ray of the block's top-left pixel), which is invisible at
/// the texture scales used and quarters the cost. Does nothing when `shaded`
/// does not have `fb`'s pixel count (it must come from [`crate::shading::shade`] on `fb`).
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
    const SKY: usize = usize::MAX;
    let w = fb.width();
    let h = fb.height();
    let n = w * h;
    if shaded.color.len() != n || shaded.normal.len() != n || fb.depth.len() != n {
        return;
    }
    let ray = |u: usize, v: usize| {
        Vector3::new(
            (u as f64 - camera.cx) / camera.fx,
            (v as f64 - camera.cy) / camera.fy,
            1.0,
        )
    };
    let hit = |r: &Vector3<f64>| -> Option<(f64, usize)> {
        let mut best: Option<(f64, usize)> = None;
        for (k, p) in planes.iter().enumerate() {
            let denom = p.normal.dot(r);
            if denom.abs() < 1e-12 {
                continue;
            }
            let z = p.offset / denom;
            if z > near && z < far && best.is_none_or(|(bz, _)| z < bz) {
                best = Some((z, k));
            }
        }
        best
    };
    // Camera-facing normal and light intensity of each plane (constant over the plane,
    // since the camera centre lies on one side of it).
    let facing: Vec<(Vector3<f64>, f64)> = planes
        .iter()
        .map(|p| {
            let n = if p.offset > 0.0 { -p.normal } else { p.normal };
            (n, light.intensity(&n))
        })
        .collect();
    // Shaded colour of plane `k` (or the sky) for the block whose top-left pixel is (u0, v0).
    let block_color = |k: usize, u0: usize, v0: usize| -> [f32; 3] {
        let c = if k == SKY {
            sky.color(u0 as f64, v0 as f64)
        } else {
            let p = &planes[k];
            let r = ray(u0, v0);
            let denom = p.normal.dot(&r);
            let z = if denom.abs() < 1e-12 {
                0.0
            } else {
                p.offset / denom
            };
            let d = r * z - p.origin;
            p.texture.color(d.dot(&p.axis_a), d.dot(&p.axis_b)) * facing[k].1
        };
        [c.x as f32, c.y as f32, c.z as f32]
    };
    let mut cache: Vec<(usize, [f32; 3])> = vec![(usize::MAX - 1, [0.0; 3]); w.div_ceil(2)];
    for v in 0..h {
        if v % 2 == 0 {
            cache.fill((usize::MAX - 1, [0.0; 3]));
        }
        for u in 0..w {
            let idx = v * w + u;
            let r = ray(u, v);
            let key = match hit(&r) {
                Some((z, k)) if (z as f32) < fb.depth[idx] => {
                    let n = facing[k].0;
                    fb.depth[idx] = z as f32;
                    fb.instance[idx] = NO_INSTANCE;
                    shaded.normal[idx] = [n.x as f32, n.y as f32, n.z as f32];
                    k
                }
                _ if fb.instance[idx] == NO_INSTANCE && !fb.depth[idx].is_finite() => SKY,
                _ => continue,
            };
            let slot = &mut cache[u / 2];
            if slot.0 != key {
                *slot = (key, block_color(key, u & !1, v & !1));
            }
            shaded.color[idx] = slot.1;
        }
    }
}
