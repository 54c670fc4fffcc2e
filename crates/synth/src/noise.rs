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
//! - The real-sensor parts (each a switch of [`DepthNoise`]; defaults fitted to YCB-Video's
//!   real depth by [`crate::sensor_fit`]):
//!   - smooth noise: `ε = √c·F + √(1−c)·w` with white `w` and `F` white noise blurred twice
//!     by a box of radius `r` (per axis) and scaled to unit variance; the correlation of `F`
//!     at lag `l` along an axis is `Σ_i k_i k_{i+l} / Σ_i k_i²` for the 1-D kernel `k`;
//!   - missing pixels: a pixel is dropped when `U < 1 − (1 − p_base)(1 − p_graze(θ))(1 −
//!     p_edge(d))` where `U = Φ(G)` is uniform, `G` a smooth unit normal field (so holes come
//!     in blobs), `θ` the grazing angle (`p_graze` a ramp from `θ_g` to 90°) and `d` the
//!     chamfer distance in pixels to a depth-edge pixel (`p_edge = p_e·exp(−(d − 1)/λ_e)` for
//!     `d ≤` the band);
//!   - edge bleed: a pixel within the bleed band of a farther surface (the max depth of the
//!     `(2d+1)²` window exceeds it by `δ_e`) shows that far depth (missing, when nothing is
//!     there) with probability `p_b·exp(−(d − 1)/λ_b)`; a share of them (flying pixels) show
//!     a uniform mix of the two depths;
//!   - outliers: with probability `p_o` (read from a second smooth uniform field) a pixel
//!     lies `m·exp(s·n)` mm behind its surface;
//!   - disparity quantisation: `1/z` rounded to multiples of `q·10⁻³ m⁻¹` (levels `q·z²` mm
//!     apart) before the noise-free rounding to whole mm.
//! - Colour: `c' = clamp(g_ch·c + b + N(0, σ_c²), 0, 1)` with a per-image,
//!   per-channel gain `g_ch` and bias `b`, quantised to 8 bits.
//!
//! ```
//! use bipose_synth::noise::depth_sigma_mm;
//! use bipose_synth::config::DepthNoise;
//! let n = DepthNoise::legacy();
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
/// map with the noise model of `params` (when enabled). With none of the parts of
/// [`DepthNoise::has_real_sensor_parts`] on, this is the legacy model, byte for byte.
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
    if params.enabled && params.has_real_sensor_parts() {
        return depth_to_mm_sensor(depth_m, normals, camera, params, rng);
    }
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

/// The 1-D kernel of a box of radius `r` applied twice (sums to 1; `[1]` for `r = 0`).
pub fn double_box_kernel(r: usize) -> Vec<f64> {
    let b = 2 * r + 1;
    let mut k = vec![0.0; 2 * b - 1];
    for i in 0..b {
        for j in 0..b {
            k[i + j] += 1.0 / (b * b) as f64;
        }
    }
    k
}

/// Correlation at lag `l` (along one axis) of white noise blurred by the separable kernel
/// `k ⊗ k`: `Σ_i k_i k_{i+l} / Σ_i k_i²`.
///
/// ```
/// use bipose_synth::noise::{double_box_kernel, kernel_correlation};
/// let k = double_box_kernel(2);
/// assert!((kernel_correlation(&k, 0) - 1.0).abs() < 1e-12);
/// assert_eq!(kernel_correlation(&k, k.len()), 0.0);
/// ```
pub fn kernel_correlation(k: &[f64], lag: usize) -> f64 {
    let n2: f64 = k.iter().map(|x| x * x).sum();
    let c: f64 = (0..k.len().saturating_sub(lag))
        .map(|i| k[i] * k[i + lag])
        .sum();
    c / n2
}

/// Box sums of radius `r` along rows (`stride` 1) or columns of a `w × h` grid, in place.
fn box_pass(x: &mut [f32], w: usize, h: usize, r: usize, along_rows: bool) {
    let (n_lines, len, step, line_step) = if along_rows {
        (h, w, 1, w)
    } else {
        (w, h, w, 1)
    };
    let mut buf = vec![0f32; len];
    for l in 0..n_lines {
        let base = l * line_step;
        let mut acc = 0f64;
        let at = |i: usize| base + i * step;
        // Running sum over [i − r, i + r] ∩ [0, len).
        for i in 0..r.min(len) {
            acc += x[at(i)] as f64;
        }
        for (i, b) in buf.iter_mut().enumerate() {
            if i + r < len {
                acc += x[at(i + r)] as f64;
            }
            if i > r {
                acc -= x[at(i - r - 1)] as f64;
            }
            *b = acc as f32;
        }
        for (i, b) in buf.iter().enumerate() {
            x[at(i)] = *b;
        }
    }
}

/// A unit-variance Gaussian field on `w × h` pixels: white noise on a grid padded by `2r`,
/// box-blurred twice per axis (radius `r`), cut to the image (every pixel has the full kernel)
/// and divided by `Σk²` of the 1-D kernel. White noise for `r = 0`.
pub fn smooth_normal_field(w: usize, h: usize, r: usize, rng: &mut PixelRng) -> Vec<f32> {
    if r == 0 {
        return (0..w * h).map(|_| rng.normal() as f32).collect();
    }
    let p = 2 * r;
    let (pw, ph) = (w + 2 * p, h + 2 * p);
    let mut g: Vec<f32> = (0..pw * ph).map(|_| rng.normal() as f32).collect();
    for _ in 0..2 {
        box_pass(&mut g, pw, ph, r, true);
    }
    for _ in 0..2 {
        box_pass(&mut g, pw, ph, r, false);
    }
    let k = double_box_kernel(r);
    let b2 = ((2 * r + 1) * (2 * r + 1)) as f64;
    // The box sums are unnormalised: the 1-D kernel is b²·k, the 2-D one b⁴·k⊗k.
    let n2: f64 = k.iter().map(|x| x * x).sum();
    let scale = (1.0 / (b2 * b2 * n2)) as f32;
    let mut out = Vec::with_capacity(w * h);
    for v in 0..h {
        let row = (v + p) * pw + p;
        out.extend(g[row..row + w].iter().map(|x| x * scale));
    }
    out
}

/// The standard normal CDF (Abramowitz & Stegun 7.1.26, |error| < 1.5·10⁻⁷).
pub fn normal_cdf(x: f64) -> f64 {
    let z = x.abs() / std::f64::consts::SQRT_2;
    let t = 1.0 / (1.0 + 0.327_591_1 * z);
    let poly = t
        * (0.254_829_592
            + t * (-0.284_496_736
                + t * (1.421_413_741 + t * (-1.453_152_027 + t * 1.061_405_429))));
    let erf = 1.0 - poly * (-z * z).exp();
    if x >= 0.0 {
        0.5 * (1.0 + erf)
    } else {
        0.5 * (1.0 - erf)
    }
}

/// Chamfer distance (1, √2) of each pixel to the nearest pixel of `set` (∞ without one).
fn chamfer(set: &[bool], w: usize, h: usize) -> Vec<f32> {
    crate::sensor_fit::distance_to(set, w, h)
}

/// The edge-aware Gaussian smoothing of `depth_to_mm`'s `smooth_sigma_px`: a pass along rows,
/// then one along columns; each output pixel is the Gaussian-weighted mean of the finite
/// neighbours in its row (column) within `edge_m` of it, itself included. Empty pixels (∞) stay
/// empty and are never averaged in.
///
/// Each pass works a whole line (a row of the image) at a time: for every tap `k` it adds the
/// neighbour `k` before, then the one `k` after, to every pixel of the line, so the loops run
/// over contiguous memory and vectorise, and each pixel's sums are formed in the same order as
/// a pixel-by-pixel filter would (`g₀·z`, then `k = 1` before / after, `k = 2`, …): the same bits.
pub fn smooth_surface(z: &[f32], w: usize, h: usize, sigma: f64, edge_m: f32) -> Vec<f32> {
    let n = w * h;
    if z.len() < n || n == 0 {
        return z.to_vec();
    }
    let r = (3.0 * sigma).ceil() as usize;
    let g: Vec<f32> = (0..=r)
        .map(|k| (-((k * k) as f64) / (2.0 * sigma * sigma)).exp() as f32)
        .collect();
    let (mut num, mut den) = (vec![0.0f32; w], vec![0.0f32; w]);
    // One neighbour line `nb` (aligned with the centre line `c`) added with weight `gk`: only
    // where it lies within `edge_m` of the centre (never for an empty centre or neighbour:
    // |∞ − x| and ∞ − ∞ fail the test).
    let add = |num: &mut [f32], den: &mut [f32], c: &[f32], nb: &[f32], gk: f32| {
        for (((nm, dn), &cv), &v) in num.iter_mut().zip(den.iter_mut()).zip(c).zip(nb) {
            let near = (v - cv).abs() <= edge_m;
            *nm = if near { *nm + gk * v } else { *nm };
            *dn = if near { *dn + gk } else { *dn };
        }
    };
    let finish = |out: &mut [f32], c: &[f32], num: &[f32], den: &[f32]| {
        for (((o, &cv), &nm), &dn) in out.iter_mut().zip(c).zip(num).zip(den) {
            *o = if cv.is_finite() { nm / dn } else { cv };
        }
    };
    let start = |num: &mut [f32], den: &mut [f32], c: &[f32]| {
        for ((nm, dn), &cv) in num.iter_mut().zip(den.iter_mut()).zip(c) {
            *nm = cv * g[0];
            *dn = g[0];
        }
    };
    // Along rows: the neighbours of pixel u are u − k and u + k of the same row.
    let mut rows = vec![0.0f32; w * h];
    for (line, out) in z[..n].chunks_exact(w).zip(rows.chunks_exact_mut(w)) {
        start(&mut num, &mut den, line);
        for (k, &gk) in g.iter().enumerate().skip(1).take_while(|&(k, _)| k < w) {
            add(&mut num[k..], &mut den[k..], &line[k..], &line[..w - k], gk);
            add(
                &mut num[..w - k],
                &mut den[..w - k],
                &line[..w - k],
                &line[k..],
                gk,
            );
        }
        finish(out, line, &num, &den);
    }
    // Along columns: the neighbours of row a are rows a − k and a + k.
    let mut out = vec![0.0f32; w * h];
    for a in 0..h {
        let c = &rows[a * w..(a + 1) * w];
        start(&mut num, &mut den, c);
        for (k, &gk) in g.iter().enumerate().skip(1) {
            if let Some(b) = a.checked_sub(k) {
                add(&mut num, &mut den, c, &rows[b * w..(b + 1) * w], gk);
            }
            if a + k < h {
                add(
                    &mut num,
                    &mut den,
                    c,
                    &rows[(a + k) * w..(a + k + 1) * w],
                    gk,
                );
            }
        }
        finish(&mut out[a * w..(a + 1) * w], c, &num, &den);
    }
    out
}

/// The real-sensor model of [`depth_to_mm`].
fn depth_to_mm_sensor(
    depth_m: &[f32],
    normals: &[[f32; 3]],
    camera: &CameraIntrinsics,
    params: &DepthNoise,
    rng: &mut impl Rng,
) -> Vec<u16> {
    let w = camera.width as usize;
    let h = camera.height as usize;
    let n = depth_m.len().min(w * h);
    let valid = |z: f32| z.is_finite() && z > 0.0 && (z as f64) <= params.max_range_m;
    // Clean depth with empty = +∞ (far), so that a bleed into nothing is a hole.
    let mut z: Vec<f32> = (0..n)
        .map(|i| {
            if valid(depth_m[i]) {
                depth_m[i]
            } else {
                f32::INFINITY
            }
        })
        .collect();
    let edge_m = (params.edge_threshold_mm / 1000.0) as f32;
    if params.smooth_sigma_px > 0.0 && n == w * h {
        z = smooth_surface(&z, w, h, params.smooth_sigma_px, edge_m);
    }
    // Depth-edge pixels: a 4-neighbour missing or farther/nearer by more than δ_e.
    let mut edge = vec![false; n];
    for i in 0..n {
        if !z[i].is_finite() {
            continue;
        }
        let (u, v) = (i % w, i / w);
        for j in [
            (u > 0).then(|| i - 1),
            (u + 1 < w).then(|| i + 1),
            (v > 0).then(|| i - w),
            (v + 1 < h).then(|| i + w),
        ]
        .into_iter()
        .flatten()
        {
            if !z[j].is_finite() || (z[j] - z[i]).abs() > edge_m {
                edge[i] = true;
                break;
            }
        }
    }
    let edge_dist: Vec<f32> = if params.edge_band_px > 0 {
        chamfer(&edge, w, h).into_iter().map(|d| d + 1.0).collect()
    } else {
        edge.iter()
            .map(|&e| if e { 1.0 } else { f32::INFINITY })
            .collect()
    };
    // far[d − 1][i]: the largest depth within the (2d+1)² window (∞ = nothing there).
    let band = if params.bleed_prob > 0.0 {
        params.bleed_band_px
    } else {
        0
    };
    let mut far: Vec<Vec<f32>> = Vec::with_capacity(band);
    let mut cur = z.clone();
    for _ in 0..band {
        let mut tmp = cur.clone();
        for v in 0..h {
            for u in 0..w {
                let i = v * w + u;
                let mut m = cur[i];
                if u > 0 {
                    m = m.max(cur[i - 1]);
                }
                if u + 1 < w {
                    m = m.max(cur[i + 1]);
                }
                tmp[i] = m;
            }
        }
        let mut next = tmp.clone();
        for v in 0..h {
            for u in 0..w {
                let i = v * w + u;
                let mut m = tmp[i];
                if v > 0 {
                    m = m.max(tmp[i - w]);
                }
                if v + 1 < h {
                    m = m.max(tmp[i + w]);
                }
                next[i] = m;
            }
        }
        far.push(next.clone());
        cur = next;
    }
    // Random fields, drawn in a fixed order from one seed.
    let mut px = PixelRng::new(rng.random());
    let c = if params.correlated_radius_px > 0 {
        params.correlated_share
    } else {
        0.0
    };
    let field = if c > 0.0 {
        smooth_normal_field(w, h, params.correlated_radius_px, &mut px)
    } else {
        Vec::new()
    };
    let hole = smooth_normal_field(w, h, params.dropout_radius_px, &mut px);
    let outl = smooth_normal_field(w, h, params.dropout_radius_px, &mut px);
    let (sc, sw) = (c.sqrt(), (1.0 - c).sqrt());
    let cos_g = params.grazing_angle_deg.to_radians().cos();
    let span = (90.0 - params.grazing_angle_deg).max(1e-9);
    let dq = params.disparity_step_mm * 1e-3;
    let mut out = vec![0u16; depth_m.len()];
    for i in 0..n {
        // Every valid pixel draws the same variates, so one pixel's branch never shifts another's.
        let white = px.normal();
        let (p_bleed, p_fly) = px.two_uniforms();
        let n_out = px.normal();
        let zi = z[i];
        if !zi.is_finite() {
            continue;
        }
        let (u, v) = (i % w, i / w);
        // Dropout.
        let mut keep = 1.0 - params.base_dropout;
        if let Some(nrm) = normals.get(i) {
            let (rx, ry) = (
                (u as f64 - camera.cx) / camera.fx,
                (v as f64 - camera.cy) / camera.fy,
            );
            let (nx, ny, nz) = (nrm[0] as f64, nrm[1] as f64, nrm[2] as f64);
            let n2 = nx * nx + ny * ny + nz * nz;
            if n2 > 0.5 {
                let r2 = rx * rx + ry * ry + 1.0;
                let cosang = ((nx * rx + ny * ry + nz).abs() / (r2 * n2).sqrt()).min(1.0);
                if cosang < cos_g {
                    let p = if params.grazing_ramp {
                        let ang = cosang.acos().to_degrees();
                        params.grazing_dropout * ((ang - params.grazing_angle_deg) / span).min(1.0)
                    } else {
                        params.grazing_dropout
                    };
                    keep *= 1.0 - p.max(0.0);
                }
            }
        }
        let d = edge_dist[i];
        if d.is_finite() {
            let p = if params.edge_band_px > 0 {
                if d <= params.edge_band_px as f32 {
                    params.edge_dropout * (-((d - 1.0) as f64) / params.edge_decay_px).exp()
                } else {
                    0.0
                }
            } else {
                params.edge_dropout
            };
            keep *= 1.0 - p;
        }
        if normal_cdf(hole[i] as f64) < 1.0 - keep {
            continue;
        }
        // Bleed toward a farther surface within the band.
        let mut zz = zi as f64;
        for (k, f) in far.iter().enumerate() {
            let zf = f[i];
            if zf > zi + edge_m {
                let p = params.bleed_prob * (-(k as f64) / params.bleed_decay_px).exp();
                if p_bleed < p {
                    if p_fly < params.flying_share && zf.is_finite() {
                        let t = p_fly / params.flying_share.max(1e-12);
                        zz = zi as f64 + t * (zf - zi) as f64;
                    } else {
                        zz = zf as f64;
                    }
                }
                break;
            }
        }
        if !zz.is_finite() || zz > params.max_range_m {
            continue;
        }
        if params.outlier_prob > 0.0 && normal_cdf(outl[i] as f64) < params.outlier_prob {
            zz += params.outlier_median_mm * 1e-3 * (params.outlier_log_sigma * n_out).exp();
        }
        let eps = if c > 0.0 {
            sc * field[i] as f64 + sw * white
        } else {
            white
        };
        let mut mm = zz * 1000.0 + depth_sigma_mm(params, zz) * eps;
        if dq > 0.0 && mm > 0.0 {
            let s = 1000.0 / mm;
            mm = 1000.0 / ((s / dq).round().max(1.0) * dq);
        }
        out[i] = (mm + 0.5).clamp(0.0, u16::MAX as f64) as u16;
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

#[cfg(test)]
mod tests {
    use super::smooth_surface;

    /// The filter written pixel by pixel (the definition [`smooth_surface`] must equal).
    fn smooth_surface_per_pixel(
        z: &[f32],
        w: usize,
        h: usize,
        sigma: f64,
        edge_m: f32,
    ) -> Vec<f32> {
        let r = (3.0 * sigma).ceil() as usize;
        let g: Vec<f32> = (0..=r)
            .map(|k| (-((k * k) as f64) / (2.0 * sigma * sigma)).exp() as f32)
            .collect();
        let pass = |src: &[f32], along_rows: bool| -> Vec<f32> {
            let (len, lines, step, line_step) = if along_rows {
                (w, h, 1, w)
            } else {
                (h, w, w, 1)
            };
            let mut out = src.to_vec();
            for line in 0..lines {
                let base = line * line_step;
                for a in 0..len {
                    let i = base + a * step;
                    let c = src[i];
                    if !c.is_finite() {
                        continue;
                    }
                    let (mut num, mut den) = (c * g[0], g[0]);
                    for (k, &gk) in g.iter().enumerate().skip(1) {
                        for b in [a.checked_sub(k), (a + k < len).then_some(a + k)]
                            .into_iter()
                            .flatten()
                        {
                            let v = src[base + b * step];
                            if v.is_finite() && (v - c).abs() <= edge_m {
                                num += gk * v;
                                den += gk;
                            }
                        }
                    }
                    out[i] = num / den;
                }
            }
            out
        };
        pass(&pass(z, true), false)
    }

    /// `cargo test --release -p bipose-synth --lib -- --ignored smoothing_speed --nocapture`:
    /// the line-wise filter against the per-pixel one on a 640 × 480 depth image (σ = 5 px, a
    /// sixth of it empty), alternated for 5 rounds, medians.
    #[test]
    #[ignore = "prints a timing"]
    fn smoothing_speed() {
        let (w, h) = (640usize, 480usize);
        let z: Vec<f32> = (0..w * h)
            .map(|i| {
                let (u, v) = (i % w, i / w);
                if v < h / 6 {
                    f32::INFINITY
                } else {
                    0.9 + 0.0002 * u as f32 + if u > w / 2 { 0.05 } else { 0.0 }
                }
            })
            .collect();
        let time = |f: &dyn Fn() -> Vec<f32>| {
            let t = std::time::Instant::now();
            std::hint::black_box(f());
            t.elapsed().as_secs_f64() * 1e3
        };
        let (mut lines, mut pixels) = (Vec::new(), Vec::new());
        for _ in 0..5 {
            lines.push(time(&|| smooth_surface(&z, w, h, 5.0, 0.02)));
            pixels.push(time(&|| smooth_surface_per_pixel(&z, w, h, 5.0, 0.02)));
        }
        let med = |v: &mut Vec<f64>| {
            v.sort_by(f64::total_cmp);
            v[v.len() / 2]
        };
        let (a, b) = (med(&mut lines), med(&mut pixels));
        println!(
            "640x480, sigma 5 px: by lines {a:.2} ms, per pixel {b:.2} ms, {:.2}x",
            b / a
        );
    }

    #[test]
    fn surface_smoothing_by_lines_equals_the_per_pixel_filter_bit_for_bit() {
        use rand::{Rng, SeedableRng};
        let mut rng = rand::rngs::StdRng::seed_from_u64(7);
        // Noisy surfaces with steps, holes and lines shorter than the kernel.
        for (w, h, sigma) in [
            (64, 48, 5.0),
            (7, 50, 5.0),
            (33, 3, 2.5),
            (1, 9, 1.0),
            (40, 40, 0.7),
        ] {
            let z: Vec<f32> = (0..w * h)
                .map(|i| {
                    if rng.random::<f32>() < 0.08 {
                        f32::INFINITY
                    } else {
                        let step = if (i % w) * 3 > w { 0.05 } else { 0.0 };
                        0.7 + step + 0.004 * rng.random::<f32>()
                    }
                })
                .collect();
            let a = smooth_surface(&z, w, h, sigma, 0.02);
            let b = smooth_surface_per_pixel(&z, w, h, sigma, 0.02);
            for (i, (x, y)) in a.iter().zip(&b).enumerate() {
                assert_eq!(x.to_bits(), y.to_bits(), "{w}×{h} pixel {i}: {x} vs {y}");
            }
        }
    }

    #[test]
    fn surface_smoothing_keeps_planes_and_steps_and_rounds_creases() {
        let (w, h) = (40usize, 30usize);
        // A tilted plane (linear in u and v) is its own Gaussian mean away from the border.
        let plane: Vec<f32> = (0..w * h)
            .map(|i| 0.8 + 0.001 * (i % w) as f32 + 0.0005 * (i / w) as f32)
            .collect();
        let out = smooth_surface(&plane, w, h, 2.0, 0.02);
        for v in 8..h - 8 {
            for u in 8..w - 8 {
                assert!((out[v * w + u] - plane[v * w + u]).abs() < 1e-5);
            }
        }
        // A 5 cm step (beyond the 2 cm edge threshold) between two flat sides stays a step,
        // and the empty pixels stay empty.
        let mut step: Vec<f32> = (0..w * h)
            .map(|i| if i % w < 20 { 0.8 } else { 0.85 })
            .collect();
        step[5 * w + 5] = f32::INFINITY;
        let out = smooth_surface(&step, w, h, 2.0, 0.02);
        for i in 0..w * h {
            if i == 5 * w + 5 {
                assert!(out[i].is_infinite());
            } else {
                assert!((out[i] - step[i]).abs() < 1e-6, "pixel {i}: {}", out[i]);
            }
        }
        // A crease (a roof 1 cm high over 10 pixels, under the threshold) is rounded: its
        // ridge sinks, its flanks keep their slope away from it.
        let roof: Vec<f32> = (0..w * h)
            .map(|i| 0.8 - 0.001 * ((i % w) as f32 - 20.0).abs())
            .collect();
        let out = smooth_surface(&roof, w, h, 3.0, 0.02);
        let ridge = 15 * w + 20;
        assert!(
            roof[ridge] - out[ridge] > 0.0015,
            "{} vs {}",
            out[ridge],
            roof[ridge]
        );
        let flank = 15 * w + 30;
        assert!((out[flank] - roof[flank]).abs() < 1e-5);
    }
}
