//! Sensor noise: depth noise that grows with depth, missing depth at grazing
//! angles and at depth edges, and colour noise.
//!
//! # Maths
//! - Depth: `z' = z + ε`, `ε ~ N(0, σ(z)²)` (per-pixel variates come from a
//!   fast [`PixelRng`] stream seeded by the frame's generator; the normal is
//!   the Irwin–Hall approximation of [`PixelRng::normal`], exact in mean and variance), `σ(z) = σ0 + σ2·z²` (σ in mm, z in m),
//!   stored as `round(z' [mm])` in a uint16 (0 = missing).
//! - Grazing angles: with the unit ray `r̂` and the camera-facing normal `n`, a
//!   pixel with `|n·r̂| < cos θ_g` loses its depth with probability `p_g`.
//! - Depth edges: a pixel whose 4-neighbour depth differs by more than `δ_e`
//!   (or is missing) loses its depth with probability `p_e`.
//! - Colour: `c' = clamp(g_ch·c + b + N(0, σ_c²), 0, 1)` with a per-image,
//!   per-channel gain `g_ch` and bias `b`, quantised to 8 bits.
//!
//! ```
//! use bipose_synth::noise::depth_sigma_mm;
//! use bipose_synth::config::DepthNoise;
//! let n = DepthNoise::default();
//! assert!((depth_sigma_mm(&n, 1.0) - 2.5).abs() < 1e-12);
//! ```

use bipose_geom::CameraIntrinsics;
use rand::Rng;

use crate::config::{ColorNoise, DepthNoise};
use crate::seed::PixelRng;

/// `σ(z) = σ0 + σ2·z²`, mm, for a depth `z` in metres.
pub fn depth_sigma_mm(params: &DepthNoise, z_m: f64) -> f64 {
    params.sigma_base_mm + params.sigma_quad_mm * z_m * z_m
}

/// Converts clean depth (metres, non-finite = empty) into a uint16 mm depth
/// map with the noise model of `params` (when enabled).
///
/// # Shapes
/// `depth_m [H·W]`, `normals [H·W]` → `[H·W]`.
pub fn depth_to_mm(
    depth_m: &[f32],
    normals: &[[f32; 3]],
    camera: &CameraIntrinsics,
    params: &DepthNoise,
    rng: &mut impl Rng,
) -> Vec<u16> {
    let w = camera.width as usize;
    let h = camera.height as usize;
    let valid = |z: f32| z.is_finite() && z > 0.0 && (z as f64) <= params.max_range_m;
    let mut out = vec![0u16; depth_m.len()];
    let cos_g = params.grazing_angle_deg.to_radians().cos();
    let edge_m = (params.edge_threshold_mm / 1000.0) as f32;
    let mut px_rng = PixelRng::new(rng.random());
    let rng = &mut px_rng;
    for idx in 0..depth_m.len() {
        let z = depth_m[idx];
        if !valid(z) {
            continue;
        }
        if !params.enabled {
            // `as u16` saturates; +0.5 rounds the positive value half up.
            out[idx] = (z as f64 * 1000.0 + 0.5) as u16;
            continue;
        }
        let (u, v) = (idx % w, idx / w);
        let mut edge = false;
        for (du, dv) in [(-1i64, 0i64), (1, 0), (0, -1), (0, 1)] {
            let (nu, nv) = (u as i64 + du, v as i64 + dv);
            if nu < 0 || nv < 0 || nu >= w as i64 || nv >= h as i64 {
                continue;
            }
            let zn = depth_m
                .get(nv as usize * w + nu as usize)
                .copied()
                .unwrap_or(f32::NAN);
            if !valid(zn) || (zn - z).abs() > edge_m {
                edge = true;
                break;
            }
        }
        // Draw the same number of variates for every valid pixel, so that a
        // change in one pixel's branch does not shift the others' noise.
        let (p_edge, p_graze) = rng.two_uniforms();
        let eps = rng.normal();
        if edge && p_edge < params.edge_dropout {
            continue;
        }
        if let Some(n) = normals.get(idx) {
            // |n·r̂| < cos θ_g  ⇔  (n·r)² < cos² θ_g · ‖r‖² for a unit n (no square root).
            let (rx, ry) = (
                (u as f64 - camera.cx) / camera.fx,
                (v as f64 - camera.cy) / camera.fy,
            );
            let (nx, ny, nz) = (n[0] as f64, n[1] as f64, n[2] as f64);
            let dot = nx * rx + ny * ry + nz;
            let r2 = rx * rx + ry * ry + 1.0;
            let n2 = nx * nx + ny * ny + nz * nz;
            if n2 > 0.5 && dot * dot < cos_g * cos_g * r2 * n2 && p_graze < params.grazing_dropout {
                continue;
            }
        }
        let mm = z as f64 * 1000.0 + depth_sigma_mm(params, z as f64) * eps;
        out[idx] = (mm + 0.5).max(0.0) as u16;
    }
    out
}

/// Quantises linear colours to 8-bit RGB with the noise model of `params`.
///
/// # Shapes
/// `color [H·W]` → `[H·W·3]` (interleaved RGB).
pub fn color_to_rgb8(color: &[[f32; 3]], params: &ColorNoise, rng: &mut impl Rng) -> Vec<u8> {
    let mut out = Vec::with_capacity(color.len() * 3);
    if !params.enabled {
        for c in color {
            for ch in c {
                out.push((ch.clamp(0.0, 1.0) * 255.0 + 0.5) as u8);
            }
        }
        return out;
    }
    let mut gain = [1.0f64; 3];
    for g in &mut gain {
        *g = rng.random_range(params.gain_range.0..=params.gain_range.1);
    }
    let bias = rng.random_range(params.bias_range.0..=params.bias_range.1);
    let mut px_rng = PixelRng::new(rng.random());
    for c in color {
        for ch in 0..3 {
            let e = px_rng.normal();
            let x = gain[ch] * c[ch] as f64 + bias + params.sigma * e;
            out.push((x.clamp(0.0, 1.0) * 255.0 + 0.5) as u8);
        }
    }
    out
}
