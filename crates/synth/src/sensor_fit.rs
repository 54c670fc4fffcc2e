//! Measures a depth sensor against rendered ground truth: real RGB-D frames with GT poses and
//! meshes are rendered at the GT (all objects of a frame together, so that they occlude each
//! other), and the real depth is compared with the render inside each object's label mask.
//! The numbers ([`SensorFit`]) are what the generator's depth noise ([`crate::noise`]) is fitted
//! to, and the same measurement run on generator output shows how close it comes.
//!
//! # Definitions (per object instance `k`, label mask `M`, rendered visible region `R`)
//! - residual `r = real − rendered` (mm) on `M ∩ R` where the real depth is present;
//!   "behind by more than X" is `r > X`, "in front" is `r < −X`;
//! - `missing`: share of `M` with no real depth;
//! - silhouette distance: chamfer distance (weights 1, √2) in pixels to the boundary of `R`:
//!   for a pixel of `R` the distance to the nearest pixel outside it, for a pixel outside `R`
//!   the distance to the nearest pixel of `R`;
//! - grazing angle: angle between the view ray and the (mesh face) normal of the rendered
//!   surface, degrees;
//! - noise: the residual of the inliers (`|r − median(r)| < inlier_mm`) minus a per-instance
//!   affine fit `a + b·u + c·v` (it removes the pose error's offset and most of its tilt);
//!   `σ` is 1.4826 × its median absolute deviation per 0.1 m bin of rendered depth, fitted by
//!   `σ(z) = a + b·z²` (weighted least squares, `a, b ≥ 0`);
//! - spatial correlation: Pearson correlation of that detrended residual at horizontal and
//!   vertical lags of 1, 2 and 4 px (both pixels inliers of the same instance);
//! - quantisation: share of 4-neighbour pairs of `M` (both with real depth) whose real depths are
//!   exactly equal, and the histogram of the non-zero differences `|Δ|` at 0.1 mm resolution per
//!   depth bin; and the gaps between consecutive distinct depth values that occur inside the
//!   masks (the sensor's depth levels), per depth bin, fitted by `step(z) = q·z²`.
//!
//! Projector shadow: for background pixels (no rendered object) within 10 px left or right of a
//! rendered object along the row, the share with no real depth, by side and distance.
//!
//! ```
//! use bipose_synth::sensor_fit::{fit_sigma, fit_step};
//! let (a, b) = fit_sigma(&[(0.5, 1.25, 100), (1.0, 2.0, 100)]);
//! assert!((a - 1.0).abs() < 1e-9 && (b - 1.0).abs() < 1e-9);
//! assert!((fit_step(&[(1.0, 2.5, 10)]) - 2.5).abs() < 1e-12);
//! ```

use std::collections::{BTreeMap, BTreeSet};

use bipose_data::mesh::Mesh;
use bipose_data::ycb::YcbVideo;
use bipose_geom::{CameraIntrinsics, ModelToCamera};
use nalgebra::Vector3;
use serde::{Deserialize, Serialize};

use crate::config::DepthNoise;
use crate::error::SynthError;
use crate::noise::depth_to_mm;
use crate::raster::{rasterize_mesh, FrameBuffer, NO_INSTANCE};
use crate::seed::frame_rng;

/// Width of the depth bins, metres.
pub const DEPTH_BIN_M: f64 = 0.1;
/// Lags of the spatial correlation, pixels.
pub const LAGS: [usize; 3] = [1, 2, 4];
/// Thresholds X of the behind / in-front shares, mm.
pub const OUTLIER_MM: [f64; 2] = [10.0, 20.0];
/// Residuals within this distance of the instance median are inliers (noise), mm.
pub const INLIER_MM: f64 = 20.0;
/// Largest silhouette distance binned separately (larger ones go in the last bin), pixels.
pub const MAX_DIST_BIN: usize = 10;
/// Neighbour differences histogrammed at 0.1 mm up to this many mm (larger ones in the last bin).
pub const MAX_DIFF_MM: usize = 10;
/// Grazing-angle bins, degrees wide.
pub const ANGLE_BIN_DEG: f64 = 10.0;
const NEAR_M: f64 = 0.05;

/// One object of a frame: its label mask, GT pose and mesh.
#[derive(Debug, Clone)]
pub struct FitObject<'a> {
    /// Object (class) id.
    pub obj_id: u32,
    /// Label mask, row-major `[H·W]`.
    pub mask: Vec<bool>,
    /// GT pose, metres.
    pub pose: ModelToCamera,
    /// Mesh, metres, in the frame of the pose.
    pub mesh: &'a Mesh,
}

/// One frame: measured depth and its objects.
#[derive(Debug, Clone)]
pub struct FitFrame<'a> {
    /// A name (e.g. `0000/000001`).
    pub name: String,
    /// The camera (its size is the image size).
    pub camera: CameraIntrinsics,
    /// Measured depth, mm, row-major `[H·W]`; 0 = missing.
    pub depth_mm: Vec<f32>,
    /// The annotated objects.
    pub objects: Vec<FitObject<'a>>,
}

/// The rendered GT of a frame.
#[derive(Debug, Clone)]
pub struct RenderedGt {
    /// Depth, metres; `f32::INFINITY` where no object is drawn.
    pub depth_m: Vec<f32>,
    /// `k + 1` for object `k` of the frame, [`NO_INSTANCE`] elsewhere.
    pub instance: Vec<u16>,
    /// Unit camera-frame face normal facing the camera (zero where nothing is drawn).
    pub normal: Vec<[f32; 3]>,
}

/// Renders the objects of `frame` together at their GT poses.
pub fn render_gt(frame: &FitFrame<'_>) -> RenderedGt {
    let cam = &frame.camera;
    let mut fb = FrameBuffer::for_camera(cam);
    for (k, o) in frame.objects.iter().enumerate() {
        rasterize_mesh(&mut fb, cam, o.mesh, &o.pose, k as u16 + 1, NEAR_M);
    }
    let w = cam.width as usize;
    let mut normal = vec![[0.0f32; 3]; fb.depth.len()];
    for (idx, n_out) in normal.iter_mut().enumerate() {
        let inst = fb.instance[idx];
        if inst == NO_INSTANCE {
            continue;
        }
        let o = &frame.objects[inst as usize - 1];
        let Some(f) = o.mesh.faces.get(fb.triangle[idx] as usize) else {
            continue;
        };
        let x = &o.mesh.positions;
        let (i0, i1, i2) = (f[0] as usize, f[1] as usize, f[2] as usize);
        let nm = (x[i1] - x[i0]).cross(&(x[i2] - x[i0]));
        let len = nm.norm();
        if len <= 1e-18 {
            continue;
        }
        let mut n = o.pose.rotate(&(nm / len));
        let ray = cam.back_project((idx % w) as f64, (idx / w) as f64, 1.0);
        if n.dot(&ray) > 0.0 {
            n = -n;
        }
        *n_out = [n.x as f32, n.y as f32, n.z as f32];
    }
    RenderedGt {
        depth_m: fb.depth,
        instance: fb.instance,
        normal,
    }
}

/// Chamfer distance (weights 1, √2) of every pixel to the nearest pixel where `set` is true
/// (0 on the set; `f32::INFINITY` everywhere when the set is empty).
pub fn distance_to(set: &[bool], w: usize, h: usize) -> Vec<f32> {
    const D1: f32 = 1.0;
    const D2: f32 = std::f32::consts::SQRT_2;
    let mut d: Vec<f32> = set
        .iter()
        .map(|&s| if s { 0.0 } else { f32::INFINITY })
        .collect();
    for v in 0..h {
        for u in 0..w {
            let i = v * w + u;
            let mut best = d[i];
            if u > 0 {
                best = best.min(d[i - 1] + D1);
            }
            if v > 0 {
                best = best.min(d[i - w] + D1);
                if u > 0 {
                    best = best.min(d[i - w - 1] + D2);
                }
                if u + 1 < w {
                    best = best.min(d[i - w + 1] + D2);
                }
            }
            d[i] = best;
        }
    }
    for v in (0..h).rev() {
        for u in (0..w).rev() {
            let i = v * w + u;
            let mut best = d[i];
            if u + 1 < w {
                best = best.min(d[i + 1] + D1);
            }
            if v + 1 < h {
                best = best.min(d[i + w] + D1);
                if u + 1 < w {
                    best = best.min(d[i + w + 1] + D2);
                }
                if u > 0 {
                    best = best.min(d[i + w - 1] + D2);
                }
            }
            d[i] = best;
        }
    }
    d
}

/// Bin of a silhouette distance: 1..=MAX_DIST_BIN px → 0..MAX_DIST_BIN−1, larger → MAX_DIST_BIN.
fn dist_bin(d: f32) -> usize {
    (d.round().max(1.0) as usize).min(MAX_DIST_BIN + 1) - 1
}

fn depth_bin(z_m: f64) -> usize {
    (z_m / DEPTH_BIN_M).floor().max(0.0) as usize
}

/// Running sums of one object (or of all objects).
#[derive(Debug, Clone, Default)]
struct Acc {
    instances: usize,
    mask_px: u64,
    mask_missing: u64,
    /// Raw residuals `r` (mm) of `M ∩ R` with real depth.
    residuals: Vec<f32>,
    /// Residual > 20 mm behind, by inside distance bin.
    behind20_by_dist: Vec<u64>,
    /// Valid `M ∩ R` pixels by inside distance bin.
    valid_by_dist: Vec<u64>,
    /// Of the > 20 mm behind pixels within 2 px of the silhouette with a background pixel
    /// (no object, real depth) within 2 px: `(real − render)/(background − render)` in bins
    /// `< 0.25, < 0.5, < 0.75, < 0.9, ≥ 0.9`.
    bleed_frac: [u64; 5],
    /// [n, missing] of R ∩ M pixels more than 10 px inside, by grazing-angle bin.
    miss_angle_interior: Vec<[u64; 2]>,
    label_no_render_bg: u64,
    label_no_render_other: u64,
    label_no_render_dist: Vec<u64>,
    render_no_label: u64,
    render_no_label_dist: Vec<u64>,
    /// Of render-without-label pixels: real depth missing, > 20 mm behind the render.
    render_no_label_missing: u64,
    render_no_label_behind: u64,
    /// [n, missing] of R pixels by inside distance bin.
    miss_inside: Vec<[u64; 2]>,
    /// [n, missing] of background pixels by distance bin to R.
    miss_outside: Vec<[u64; 2]>,
    /// [n, missing] of R ∩ M pixels by grazing-angle bin.
    miss_angle: Vec<[u64; 2]>,
    /// Detrended inlier residuals by depth bin.
    noise_by_depth: BTreeMap<usize, Vec<f32>>,
    /// Per lag: horizontal + vertical pairs [n, Σx, Σy, Σxx, Σyy, Σxy].
    corr: Vec<[f64; 6]>,
    pairs: u64,
    pairs_equal: u64,
    /// Per depth bin: [pairs, equal] and the |Δ| histogram in 0.1 mm.
    pairs_by_depth: BTreeMap<usize, ([u64; 2], Vec<u64>)>,
    /// Distinct depth values in masks, 0.1 mm units.
    levels: BTreeSet<u32>,
    /// [n, missing] of background pixels by (side, distance): side 0 = left of an object.
    shadow: Vec<[[u64; 2]; MAX_DIST_BIN]>,
}

impl Acc {
    fn sized() -> Self {
        Self {
            behind20_by_dist: vec![0; MAX_DIST_BIN + 1],
            valid_by_dist: vec![0; MAX_DIST_BIN + 1],
            miss_angle_interior: vec![[0; 2]; (90.0 / ANGLE_BIN_DEG) as usize],
            label_no_render_dist: vec![0; MAX_DIST_BIN + 1],
            render_no_label_dist: vec![0; MAX_DIST_BIN + 1],
            miss_inside: vec![[0; 2]; MAX_DIST_BIN + 1],
            miss_outside: vec![[0; 2]; MAX_DIST_BIN + 1],
            miss_angle: vec![[0; 2]; (90.0 / ANGLE_BIN_DEG) as usize],
            corr: vec![[0.0; 6]; LAGS.len()],
            shadow: vec![[[0; 2]; MAX_DIST_BIN]; 2],
            ..Self::default()
        }
    }
}

/// Accumulates frames; [`SensorFitAcc::finish`] gives the [`SensorFit`].
#[derive(Debug, Clone)]
pub struct SensorFitAcc {
    label: String,
    frames: usize,
    per_object: BTreeMap<u32, Acc>,
    total: Acc,
}

/// Median of a slice (sorted in place); NaN when empty.
fn median(v: &mut [f32]) -> f64 {
    quantile(v, 0.5)
}

/// Linear-interpolated quantile `q` of a slice (sorted in place); NaN when empty.
fn quantile(v: &mut [f32], q: f64) -> f64 {
    if v.is_empty() {
        return f64::NAN;
    }
    v.sort_by(|a, b| a.total_cmp(b));
    let x = q * (v.len() - 1) as f64;
    let i = x.floor() as usize;
    let j = (i + 1).min(v.len() - 1);
    let f = x - i as f64;
    v[i] as f64 * (1.0 - f) + v[j] as f64 * f
}

/// 1.4826 × median absolute deviation from the median (σ of a normal); NaN when empty.
fn mad_sigma(v: &[f32]) -> f64 {
    let mut a = v.to_vec();
    let m = median(&mut a) as f32;
    let mut d: Vec<f32> = v.iter().map(|x| (x - m).abs()).collect();
    1.4826 * median(&mut d)
}

impl SensorFitAcc {
    /// An empty accumulator; `label` names the data (e.g. `real train`).
    pub fn new(label: impl Into<String>) -> Self {
        Self {
            label: label.into(),
            frames: 0,
            per_object: BTreeMap::new(),
            total: Acc::sized(),
        }
    }

    /// Renders `frame` at its GT and adds its measurements.
    pub fn add(&mut self, frame: &FitFrame<'_>) {
        let gt = render_gt(frame);
        self.add_rendered(frame, &gt);
    }

    /// Adds the measurements of `frame` against an already rendered GT.
    pub fn add_rendered(&mut self, frame: &FitFrame<'_>, gt: &RenderedGt) {
        self.frames += 1;
        let cam = &frame.camera;
        let (w, h) = (cam.width as usize, cam.height as usize);
        let real = &frame.depth_mm;
        let any_obj: Vec<bool> = gt.instance.iter().map(|&i| i != NO_INSTANCE).collect();
        // Projector shadow: background pixels beside any rendered object along the row.
        let mut shadow = vec![[[0u64; 2]; MAX_DIST_BIN]; 2];
        for v in 0..h {
            let row = v * w;
            for u in 0..w {
                let i = row + u;
                if any_obj[i] {
                    continue;
                }
                let miss = (real[i] <= 0.0) as u64;
                // side 0: an object lies to the right (the pixel is left of it).
                for (side, dir) in [(0usize, 1i64), (1, -1)] {
                    for d in 1..=MAX_DIST_BIN {
                        let uu = u as i64 + dir * d as i64;
                        if uu < 0 || uu >= w as i64 {
                            break;
                        }
                        if any_obj[row + uu as usize] {
                            shadow[side][d - 1][0] += 1;
                            shadow[side][d - 1][1] += miss;
                            break;
                        }
                    }
                }
            }
        }
        for (side, s) in shadow.iter().enumerate() {
            for (d, c) in s.iter().enumerate() {
                self.total.shadow[side][d][0] += c[0];
                self.total.shadow[side][d][1] += c[1];
            }
        }
        for (k, o) in frame.objects.iter().enumerate() {
            let inst = k as u16 + 1;
            let acc = self.per_object.entry(o.obj_id).or_insert_with(Acc::sized);
            let r_set: Vec<bool> = gt.instance.iter().map(|&i| i == inst).collect();
            if !r_set.iter().any(|&b| b) && !o.mask.iter().any(|&b| b) {
                continue;
            }
            let not_r: Vec<bool> = r_set.iter().map(|&b| !b).collect();
            let d_out = distance_to(&r_set, w, h);
            let d_in = distance_to(&not_r, w, h);
            let mut inst_acc = Acc::sized();
            measure_instance(
                &mut inst_acc,
                frame,
                gt,
                &o.mask,
                inst,
                &d_in,
                &d_out,
                &any_obj,
            );
            merge(acc, &inst_acc);
            merge(&mut self.total, &inst_acc);
        }
    }

    /// The summary of everything added.
    pub fn finish(&self) -> SensorFit {
        let mut per_object: Vec<ObjectFit> = self
            .per_object
            .iter()
            .map(|(id, a)| summarise(Some(*id), a))
            .collect();
        per_object.retain(|o| o.instances > 0);
        let total = summarise(None, &self.total);
        let shadow = (0..2)
            .map(|s| {
                self.total.shadow[s]
                    .iter()
                    .enumerate()
                    .map(|(d, c)| DistShare {
                        dist_px: d + 1,
                        n: c[0],
                        missing_share: share(c[1], c[0]),
                    })
                    .collect()
            })
            .collect::<Vec<Vec<_>>>();
        SensorFit {
            label: self.label.clone(),
            frames: self.frames,
            total,
            per_object,
            shadow_left_of_object: shadow[0].clone(),
            shadow_right_of_object: shadow[1].clone(),
        }
    }
}

fn share(a: u64, n: u64) -> f64 {
    if n == 0 {
        f64::NAN
    } else {
        a as f64 / n as f64
    }
}

fn merge(dst: &mut Acc, src: &Acc) {
    dst.instances += src.instances;
    dst.mask_px += src.mask_px;
    dst.mask_missing += src.mask_missing;
    dst.residuals.extend_from_slice(&src.residuals);
    let add = |a: &mut Vec<u64>, b: &Vec<u64>| {
        for (x, y) in a.iter_mut().zip(b) {
            *x += y;
        }
    };
    add(&mut dst.behind20_by_dist, &src.behind20_by_dist);
    add(&mut dst.valid_by_dist, &src.valid_by_dist);
    for (x, y) in dst.bleed_frac.iter_mut().zip(&src.bleed_frac) {
        *x += y;
    }
    dst.label_no_render_bg += src.label_no_render_bg;
    dst.label_no_render_other += src.label_no_render_other;
    add(&mut dst.label_no_render_dist, &src.label_no_render_dist);
    dst.render_no_label += src.render_no_label;
    add(&mut dst.render_no_label_dist, &src.render_no_label_dist);
    dst.render_no_label_missing += src.render_no_label_missing;
    dst.render_no_label_behind += src.render_no_label_behind;
    let add2 = |a: &mut Vec<[u64; 2]>, b: &Vec<[u64; 2]>| {
        for (x, y) in a.iter_mut().zip(b) {
            x[0] += y[0];
            x[1] += y[1];
        }
    };
    add2(&mut dst.miss_inside, &src.miss_inside);
    add2(&mut dst.miss_outside, &src.miss_outside);
    add2(&mut dst.miss_angle, &src.miss_angle);
    add2(&mut dst.miss_angle_interior, &src.miss_angle_interior);
    for (b, v) in &src.noise_by_depth {
        dst.noise_by_depth
            .entry(*b)
            .or_default()
            .extend_from_slice(v);
    }
    for (x, y) in dst.corr.iter_mut().zip(&src.corr) {
        for j in 0..6 {
            x[j] += y[j];
        }
    }
    dst.pairs += src.pairs;
    dst.pairs_equal += src.pairs_equal;
    for (b, (c, hist)) in &src.pairs_by_depth {
        let e = dst
            .pairs_by_depth
            .entry(*b)
            .or_insert_with(|| ([0; 2], vec![0; MAX_DIFF_MM * 10 + 1]));
        e.0[0] += c[0];
        e.0[1] += c[1];
        for (x, y) in e.1.iter_mut().zip(hist) {
            *x += y;
        }
    }
    dst.levels.extend(src.levels.iter().copied());
}

#[allow(clippy::too_many_arguments)]
fn measure_instance(
    acc: &mut Acc,
    frame: &FitFrame<'_>,
    gt: &RenderedGt,
    mask: &[bool],
    inst: u16,
    d_in: &[f32],
    d_out: &[f32],
    any_obj: &[bool],
) {
    let cam = &frame.camera;
    let (w, h) = (cam.width as usize, cam.height as usize);
    let real = &frame.depth_mm;
    acc.instances = 1;
    let in_r = |i: usize| gt.instance[i] == inst;
    // Missing by inside distance; background missing by outside distance (projector shadow,
    // edge dropout); label / render disagreement.
    for i in 0..w * h {
        let m = mask[i];
        let r = in_r(i);
        let miss = real[i] <= 0.0;
        if m {
            acc.mask_px += 1;
            acc.mask_missing += miss as u64;
        }
        if r {
            let b = dist_bin(d_in[i]);
            acc.miss_inside[b][0] += 1;
            acc.miss_inside[b][1] += miss as u64;
            if !m {
                acc.render_no_label += 1;
                acc.render_no_label_dist[b] += 1;
                if miss {
                    acc.render_no_label_missing += 1;
                } else if real[i] as f64 - gt.depth_m[i] as f64 * 1000.0 > 20.0 {
                    acc.render_no_label_behind += 1;
                }
            }
        } else {
            if !any_obj[i] && d_out[i] <= MAX_DIST_BIN as f32 {
                let b = dist_bin(d_out[i]);
                acc.miss_outside[b][0] += 1;
                acc.miss_outside[b][1] += miss as u64;
            }
            if m {
                if gt.instance[i] == NO_INSTANCE {
                    acc.label_no_render_bg += 1;
                } else {
                    acc.label_no_render_other += 1;
                }
                acc.label_no_render_dist[dist_bin(d_out[i])] += 1;
            }
        }
    }
    // Residuals on M ∩ R.
    let mut idx_valid = Vec::new();
    for i in 0..w * h {
        if !(mask[i] && in_r(i)) {
            continue;
        }
        let n = gt.normal[i];
        let ray = cam.back_project((i % w) as f64, (i / w) as f64, 1.0);
        let nn = Vector3::new(n[0] as f64, n[1] as f64, n[2] as f64);
        if nn.norm() > 0.5 {
            let c = (nn.dot(&ray).abs() / (nn.norm() * ray.norm())).min(1.0);
            let ang = c.acos().to_degrees();
            let b = ((ang / ANGLE_BIN_DEG) as usize).min(acc.miss_angle.len() - 1);
            acc.miss_angle[b][0] += 1;
            acc.miss_angle[b][1] += (real[i] <= 0.0) as u64;
            if d_in[i] > MAX_DIST_BIN as f32 {
                acc.miss_angle_interior[b][0] += 1;
                acc.miss_angle_interior[b][1] += (real[i] <= 0.0) as u64;
            }
        }
        if real[i] <= 0.0 {
            continue;
        }
        let r = real[i] - gt.depth_m[i] * 1000.0;
        acc.residuals.push(r);
        acc.valid_by_dist[dist_bin(d_in[i])] += 1;
        if r > 20.0 {
            acc.behind20_by_dist[dist_bin(d_in[i])] += 1;
            if d_in[i] <= 2.5 {
                let (u, v) = ((i % w) as i64, (i / w) as i64);
                let mut bg = f32::NEG_INFINITY;
                for dv in -2..=2i64 {
                    for du in -2..=2i64 {
                        let (uu, vv) = (u + du, v + dv);
                        if uu < 0 || vv < 0 || uu >= w as i64 || vv >= h as i64 {
                            continue;
                        }
                        let j = vv as usize * w + uu as usize;
                        if !any_obj[j] && real[j] > 0.0 {
                            bg = bg.max(real[j]);
                        }
                    }
                }
                let fg = gt.depth_m[i] * 1000.0;
                if bg > fg + 20.0 {
                    let f = (real[i] - fg) / (bg - fg);
                    let b = [0.25f32, 0.5, 0.75, 0.9]
                        .iter()
                        .take_while(|&&t| f >= t)
                        .count();
                    acc.bleed_frac[b] += 1;
                }
            }
        }
        idx_valid.push(i);
    }
    let mut rs: Vec<f32> = idx_valid
        .iter()
        .map(|&i| real[i] - gt.depth_m[i] * 1000.0)
        .collect();
    let med = median(&mut rs);
    let inliers: Vec<usize> = idx_valid
        .into_iter()
        .filter(|&i| ((real[i] - gt.depth_m[i] * 1000.0) as f64 - med).abs() < INLIER_MM)
        .collect();
    // Affine detrend of the inlier residual in (u, v).
    let mut detr = vec![f32::NAN; w * h];
    if inliers.len() >= 10 {
        let (u0, v0) = (cam.cx, cam.cy);
        let mut ata = nalgebra::Matrix3::<f64>::zeros();
        let mut atb = Vector3::<f64>::zeros();
        for &i in &inliers {
            let a = Vector3::new(1.0, (i % w) as f64 - u0, (i / w) as f64 - v0);
            let r = (real[i] - gt.depth_m[i] * 1000.0) as f64;
            ata += a * a.transpose();
            atb += a * r;
        }
        let coef = ata
            .try_inverse()
            .map(|inv| inv * atb)
            .unwrap_or_else(|| Vector3::new(med, 0.0, 0.0));
        for &i in &inliers {
            let a = Vector3::new(1.0, (i % w) as f64 - u0, (i / w) as f64 - v0);
            let r = (real[i] - gt.depth_m[i] * 1000.0) as f64;
            let e = r - a.dot(&coef);
            detr[i] = e as f32;
            acc.noise_by_depth
                .entry(depth_bin(gt.depth_m[i] as f64))
                .or_default()
                .push(e as f32);
        }
        for (li, &lag) in LAGS.iter().enumerate() {
            let c = &mut acc.corr[li];
            for &i in &inliers {
                let (u, v) = (i % w, i / w);
                let x = detr[i] as f64;
                for j in [
                    (u + lag < w).then(|| i + lag),
                    (v + lag < h).then(|| i + lag * w),
                ]
                .into_iter()
                .flatten()
                {
                    let y = detr[j];
                    if y.is_nan() {
                        continue;
                    }
                    let y = y as f64;
                    c[0] += 1.0;
                    c[1] += x;
                    c[2] += y;
                    c[3] += x * x;
                    c[4] += y * y;
                    c[5] += x * y;
                }
            }
        }
    }
    // Quantisation: 4-neighbour pairs inside M, both with real depth.
    for i in 0..w * h {
        if !mask[i] || real[i] <= 0.0 {
            continue;
        }
        let q = (real[i] * 10.0).round() as u32;
        acc.levels.insert(q);
        let (u, v) = (i % w, i / w);
        for j in [(u + 1 < w).then(|| i + 1), (v + 1 < h).then(|| i + w)]
            .into_iter()
            .flatten()
        {
            if !mask[j] || real[j] <= 0.0 {
                continue;
            }
            let qj = (real[j] * 10.0).round() as u32;
            let diff = q.abs_diff(qj) as usize;
            acc.pairs += 1;
            acc.pairs_equal += (diff == 0) as u64;
            let e = acc
                .pairs_by_depth
                .entry(depth_bin(real[i] as f64 / 1000.0))
                .or_insert_with(|| ([0; 2], vec![0; MAX_DIFF_MM * 10 + 1]));
            e.0[0] += 1;
            e.0[1] += (diff == 0) as u64;
            if diff > 0 {
                e.1[diff.min(MAX_DIFF_MM * 10)] += 1;
            }
        }
    }
}

/// A share in a distance bin.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct DistShare {
    /// Distance, pixels (the last bin holds everything beyond).
    pub dist_px: usize,
    /// Pixels in the bin.
    pub n: u64,
    /// Share with no real depth.
    pub missing_share: f64,
}

/// Behind / in-front shares for one threshold.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Outliers {
    /// The threshold X, mm.
    pub x_mm: f64,
    /// Share of the valid `M ∩ R` pixels more than X behind the render.
    pub behind_share: f64,
    /// Median and 90th percentile of `r` over those pixels, mm.
    pub behind_median_mm: f64,
    /// 90th percentile, mm.
    pub behind_p90_mm: f64,
    /// Share more than X in front of the render.
    pub front_share: f64,
    /// Median of `−r` over those, mm.
    pub front_median_mm: f64,
    /// 90th percentile of `−r`, mm.
    pub front_p90_mm: f64,
}

/// Noise in one depth bin.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct DepthBin {
    /// Bin start, metres (bins are [`DEPTH_BIN_M`] wide).
    pub z_m: f64,
    /// Pixels (noise) or pairs (quantisation).
    pub n: u64,
    /// Median of the detrended residual, mm.
    pub median_mm: f64,
    /// 1.4826·MAD, mm.
    pub sigma_mm: f64,
}

/// Quantisation in one depth bin.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct QuantBin {
    /// Bin start, metres.
    pub z_m: f64,
    /// 4-neighbour pairs.
    pub pairs: u64,
    /// Share with equal depth.
    pub equal_share: f64,
    /// Most frequent non-zero |Δ|, mm.
    pub mode_step_mm: f64,
    /// Smallest |Δ| holding at least 2 % of the non-zero pairs, mm.
    pub min_step_mm: f64,
    /// Median gap between consecutive distinct depth values of the bin, mm.
    pub level_gap_mm: f64,
    /// Distinct depth values seen in the bin.
    pub levels: usize,
    /// The five most frequent non-zero |Δ| (mm, share of the non-zero pairs).
    pub top_steps: Vec<(f64, f64)>,
}

/// Everything measured for one object (or all of them).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ObjectFit {
    /// Object id (`None`: all objects).
    pub obj_id: Option<u32>,
    /// Instances (object × frame).
    pub instances: usize,
    /// Label pixels.
    pub mask_px: u64,
    /// Share of label pixels with no real depth.
    pub missing_share: f64,
    /// Behind / in front at X = 10 and 20 mm.
    pub outliers: Vec<Outliers>,
    /// Of the pixels > 20 mm behind: share within 1, 2, 3 px of the rendered silhouette.
    pub behind20_within_px: [f64; 3],
    /// Share of the valid `M ∩ R` pixels > 20 mm behind, by distance inside the silhouette
    /// (1..=10, > 10 px).
    pub behind20_by_dist: Vec<f64>,
    /// Of the > 20 mm behind pixels within 2 px of the silhouette that have a background pixel
    /// within 2 px: shares with `(real − render)/(background − render)` in `< 0.25, < 0.5,
    /// < 0.75, < 0.9, ≥ 0.9` (≥ 0.9: the background's depth, bleed; below: flying pixels).
    pub bleed_frac: [f64; 5],
    /// Label pixels where no object is rendered, as a share of the label.
    pub label_no_render_share: f64,
    /// Label pixels where another object is rendered in front, share of the label.
    pub label_other_render_share: f64,
    /// Label-without-render pixels by distance outside the silhouette (counts, 1..=10, >10 px).
    pub label_no_render_dist: Vec<u64>,
    /// Rendered pixels outside the label, as a share of the label.
    pub render_no_label_share: f64,
    /// Rendered-without-label pixels by distance inside the silhouette (counts).
    pub render_no_label_dist: Vec<u64>,
    /// Of the rendered-without-label pixels: share with no real depth.
    pub render_no_label_missing: f64,
    /// Of the rendered-without-label pixels: share > 20 mm behind the render.
    pub render_no_label_behind: f64,
    /// Missing share of rendered pixels by distance inside the silhouette.
    pub missing_inside: Vec<DistShare>,
    /// Missing share of background pixels by distance outside the silhouette.
    pub missing_outside: Vec<DistShare>,
    /// Missing share by grazing angle (bin start in degrees, n, share).
    pub missing_by_angle: Vec<(f64, u64, f64)>,
    /// The same for pixels more than 10 px inside the silhouette.
    pub missing_by_angle_interior: Vec<(f64, u64, f64)>,
    /// σ of the detrended inlier residual over all depths, mm (1.4826·MAD).
    pub sigma_mm: f64,
    /// Per depth bin.
    pub noise_by_depth: Vec<DepthBin>,
    /// `σ(z) = a + b·z²`: a (mm).
    pub sigma_a_mm: f64,
    /// b (mm per m²).
    pub sigma_b_mm: f64,
    /// Correlation of the detrended residual at lag 1, 2, 4 px.
    pub corr: [f64; 3],
    /// Share of 4-neighbour pairs with equal real depth.
    pub equal_neighbour_share: f64,
    /// Quantisation per depth bin.
    pub quant_by_depth: Vec<QuantBin>,
    /// `step(z) = q·z²` from the level gaps: q (mm per m²).
    pub step_q_mm: f64,
}

/// The result of a fit.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SensorFit {
    /// What was measured.
    pub label: String,
    /// Frames.
    pub frames: usize,
    /// All objects together.
    pub total: ObjectFit,
    /// Per object id.
    pub per_object: Vec<ObjectFit>,
    /// Background pixels left of an object (it lies to their right) by distance: missing share.
    pub shadow_left_of_object: Vec<DistShare>,
    /// Background pixels right of an object.
    pub shadow_right_of_object: Vec<DistShare>,
}

/// Weighted least squares `σ = a + b·z²` over `(z, σ, n)` with `a, b ≥ 0`.
pub fn fit_sigma(bins: &[(f64, f64, u64)]) -> (f64, f64) {
    let (mut sw, mut sx, mut sy, mut sxx, mut sxy) = (0.0, 0.0, 0.0, 0.0, 0.0);
    for &(z, s, n) in bins {
        if !s.is_finite() {
            continue;
        }
        let (x, wt) = (z * z, n as f64);
        sw += wt;
        sx += wt * x;
        sy += wt * s;
        sxx += wt * x * x;
        sxy += wt * x * s;
    }
    if sw <= 0.0 {
        return (f64::NAN, f64::NAN);
    }
    let det = sw * sxx - sx * sx;
    let (mut a, mut b) = if det.abs() > 1e-12 {
        ((sxx * sy - sx * sxy) / det, (sw * sxy - sx * sy) / det)
    } else {
        (sy / sw, 0.0)
    };
    if b < 0.0 {
        b = 0.0;
        a = sy / sw;
    }
    if a < 0.0 {
        a = 0.0;
        b = if sxx > 0.0 { sxy / sxx } else { 0.0 };
    }
    (a, b)
}

/// Weighted least squares `step = q·z²` over `(z, step, n)`.
pub fn fit_step(bins: &[(f64, f64, u64)]) -> f64 {
    let (mut num, mut den) = (0.0, 0.0);
    for &(z, s, n) in bins {
        if !s.is_finite() {
            continue;
        }
        let x = z * z;
        num += n as f64 * x * s;
        den += n as f64 * x * x;
    }
    if den > 0.0 {
        num / den
    } else {
        f64::NAN
    }
}

/// Bins with at least this many samples enter the σ and step fits.
const MIN_BIN: u64 = 500;

fn summarise(obj_id: Option<u32>, a: &Acc) -> ObjectFit {
    let mut res = a.residuals.clone();
    let n_res = res.len() as u64;
    let outliers = OUTLIER_MM
        .iter()
        .map(|&x| {
            let mut behind: Vec<f32> = res.iter().copied().filter(|&r| r as f64 > x).collect();
            let mut front: Vec<f32> = res
                .iter()
                .copied()
                .filter(|&r| (r as f64) < -x)
                .map(|r| -r)
                .collect();
            Outliers {
                x_mm: x,
                behind_share: share(behind.len() as u64, n_res),
                behind_median_mm: median(&mut behind),
                behind_p90_mm: quantile(&mut behind, 0.9),
                front_share: share(front.len() as u64, n_res),
                front_median_mm: median(&mut front),
                front_p90_mm: quantile(&mut front, 0.9),
            }
        })
        .collect();
    res.clear();
    let b20: u64 = a.behind20_by_dist.iter().sum();
    let mut within = [0.0; 3];
    let mut cum = 0;
    for (k, w) in within.iter_mut().enumerate() {
        cum += a.behind20_by_dist[k];
        *w = share(cum, b20);
    }
    let dist_shares = |v: &Vec<[u64; 2]>| {
        v.iter()
            .enumerate()
            .map(|(d, c)| DistShare {
                dist_px: d + 1,
                n: c[0],
                missing_share: share(c[1], c[0]),
            })
            .collect::<Vec<_>>()
    };
    let mut all_noise: Vec<f32> = Vec::new();
    let noise_by_depth: Vec<DepthBin> = a
        .noise_by_depth
        .iter()
        .map(|(b, v)| {
            all_noise.extend_from_slice(v);
            let mut s = v.clone();
            DepthBin {
                z_m: *b as f64 * DEPTH_BIN_M,
                n: v.len() as u64,
                median_mm: median(&mut s),
                sigma_mm: mad_sigma(v),
            }
        })
        .collect();
    let sig_bins: Vec<(f64, f64, u64)> = noise_by_depth
        .iter()
        .filter(|b| b.n >= MIN_BIN)
        .map(|b| (b.z_m + DEPTH_BIN_M / 2.0, b.sigma_mm, b.n))
        .collect();
    let (sa, sb) = fit_sigma(&sig_bins);
    let mut corr = [f64::NAN; 3];
    for (k, c) in a.corr.iter().enumerate() {
        let n = c[0];
        if n > 1.0 {
            let cov = c[5] / n - (c[1] / n) * (c[2] / n);
            let vx = c[3] / n - (c[1] / n).powi(2);
            let vy = c[4] / n - (c[2] / n).powi(2);
            corr[k] = cov / (vx * vy).sqrt();
        }
    }
    let levels: Vec<u32> = a.levels.iter().copied().collect();
    let quant_by_depth: Vec<QuantBin> = a
        .pairs_by_depth
        .iter()
        .map(|(b, (c, hist))| {
            let nz: u64 = hist.iter().sum();
            let mode = hist
                .iter()
                .enumerate()
                .skip(1)
                .max_by_key(|(i, n)| (**n, std::cmp::Reverse(*i)))
                .map(|(i, _)| i as f64 / 10.0)
                .unwrap_or(f64::NAN);
            let min_step = hist
                .iter()
                .enumerate()
                .skip(1)
                .find(|(_, n)| **n as f64 >= 0.02 * nz as f64)
                .map(|(i, _)| i as f64 / 10.0)
                .unwrap_or(f64::NAN);
            let mut top: Vec<(usize, u64)> = hist
                .iter()
                .enumerate()
                .skip(1)
                .map(|(i, n)| (i, *n))
                .collect();
            top.sort_by_key(|(i, n)| (std::cmp::Reverse(*n), *i));
            let top_steps = top
                .iter()
                .take(5)
                .filter(|(_, n)| *n > 0)
                .map(|(i, n)| (*i as f64 / 10.0, share(*n, nz)))
                .collect();
            let (lo, hi) = (
                (*b as f64 * DEPTH_BIN_M * 10_000.0) as u32,
                ((*b + 1) as f64 * DEPTH_BIN_M * 10_000.0) as u32,
            );
            let in_bin: Vec<u32> = levels
                .iter()
                .copied()
                .filter(|&q| q >= lo && q < hi)
                .collect();
            let mut gaps: Vec<f32> = in_bin
                .windows(2)
                .map(|p| (p[1] - p[0]) as f32 / 10.0)
                .collect();
            QuantBin {
                z_m: *b as f64 * DEPTH_BIN_M,
                pairs: c[0],
                equal_share: share(c[1], c[0]),
                mode_step_mm: mode,
                min_step_mm: min_step,
                level_gap_mm: median(&mut gaps),
                levels: in_bin.len(),
                top_steps,
            }
        })
        .collect();
    let step_bins: Vec<(f64, f64, u64)> = quant_by_depth
        .iter()
        .filter(|q| q.pairs >= MIN_BIN && q.levels >= 5)
        .map(|q| (q.z_m + DEPTH_BIN_M / 2.0, q.level_gap_mm, q.pairs))
        .collect();
    ObjectFit {
        obj_id,
        instances: a.instances,
        mask_px: a.mask_px,
        missing_share: share(a.mask_missing, a.mask_px),
        outliers,
        behind20_within_px: within,
        behind20_by_dist: a
            .behind20_by_dist
            .iter()
            .zip(&a.valid_by_dist)
            .map(|(b, n)| share(*b, *n))
            .collect(),
        bleed_frac: {
            let n: u64 = a.bleed_frac.iter().sum();
            a.bleed_frac.map(|b| share(b, n))
        },
        label_no_render_share: share(a.label_no_render_bg, a.mask_px),
        label_other_render_share: share(a.label_no_render_other, a.mask_px),
        label_no_render_dist: a.label_no_render_dist.clone(),
        render_no_label_share: share(a.render_no_label, a.mask_px),
        render_no_label_dist: a.render_no_label_dist.clone(),
        render_no_label_missing: share(a.render_no_label_missing, a.render_no_label),
        render_no_label_behind: share(a.render_no_label_behind, a.render_no_label),
        missing_inside: dist_shares(&a.miss_inside),
        missing_outside: dist_shares(&a.miss_outside),
        missing_by_angle: a
            .miss_angle
            .iter()
            .enumerate()
            .map(|(k, c)| (k as f64 * ANGLE_BIN_DEG, c[0], share(c[1], c[0])))
            .collect(),
        missing_by_angle_interior: a
            .miss_angle_interior
            .iter()
            .enumerate()
            .map(|(k, c)| (k as f64 * ANGLE_BIN_DEG, c[0], share(c[1], c[0])))
            .collect(),
        sigma_mm: mad_sigma(&all_noise),
        noise_by_depth,
        sigma_a_mm: sa,
        sigma_b_mm: sb,
        corr,
        equal_neighbour_share: share(a.pairs_equal, a.pairs),
        quant_by_depth,
        step_q_mm: fit_step(&step_bins),
    }
}

/// Meshes of a YCB-Video root, loaded once per class.
#[derive(Debug, Default)]
pub struct YcbMeshes {
    meshes: BTreeMap<u32, Mesh>,
}

impl YcbMeshes {
    /// Loads the `textured.obj` of every class in `classes` that is not loaded yet.
    pub fn load(&mut self, ds: &YcbVideo, classes: &[u32]) -> Result<(), SynthError> {
        for &c in classes {
            if let std::collections::btree_map::Entry::Vacant(e) = self.meshes.entry(c) {
                e.insert(ds.model_mesh(c).map_err(SynthError::from)?);
            }
        }
        Ok(())
    }

    /// The mesh of a class, when loaded.
    pub fn get(&self, cls: u32) -> Option<&Mesh> {
        self.meshes.get(&cls)
    }
}

/// The measured frame of a YCB-Video list entry (`data/0000/000001` or `0000/000001`): depth,
/// label masks per class of `cls_indexes`, GT poses and meshes (which must be loaded).
pub fn ycb_fit_frame<'a>(
    ds: &YcbVideo,
    entry: &str,
    meshes: &'a YcbMeshes,
) -> Result<FitFrame<'a>, SynthError> {
    let f = ds.load_frame(entry).map_err(SynthError::from)?;
    let mut objects = Vec::new();
    for (k, &cls) in f.meta.cls_indexes.iter().enumerate() {
        let Some(mesh) = meshes.get(cls) else {
            continue;
        };
        let Some(pose) = f.meta.poses.get(k) else {
            continue;
        };
        objects.push(FitObject {
            obj_id: cls,
            mask: f.class_mask(cls).pixels,
            pose: *pose,
            mesh,
        });
    }
    Ok(FitFrame {
        name: entry.to_string(),
        camera: f.frame.camera,
        depth_mm: f.frame.depth_mm,
        objects,
    })
}

/// `entry` with the `data/` prefix the YCB-Video reader expects (list files hold `VVVV/FFFFFF`).
pub fn ycb_entry(line: &str) -> String {
    let l = line.trim().trim_matches('/');
    if l.starts_with("data/") || l.starts_with("data_syn/") {
        l.to_string()
    } else {
        format!("data/{l}")
    }
}

/// The generator's depth for a real frame's scene: the objects rendered at the GT poses, the
/// real depth behind them as the background (missing real depth = no surface), the noise of
/// `noise` applied by [`depth_to_mm`] (seeded by `seed`). The masks are the rendered visible
/// regions, as the generator's `mask_visib`. The result is a frame [`SensorFitAcc`] measures
/// like a real one.
pub fn synth_at_gt<'a>(frame: &FitFrame<'a>, noise: &DepthNoise, seed: u64) -> FitFrame<'a> {
    let gt = render_gt(frame);
    let mut clean = gt.depth_m.clone();
    for (i, z) in clean.iter_mut().enumerate() {
        if gt.instance[i] == NO_INSTANCE {
            let r = frame.depth_mm[i];
            *z = if r > 0.0 { r / 1000.0 } else { f32::INFINITY };
        }
    }
    let mut rng = frame_rng(seed);
    let depth = depth_to_mm(&clean, &gt.normal, &frame.camera, noise, &mut rng);
    let objects = frame
        .objects
        .iter()
        .enumerate()
        .map(|(k, o)| FitObject {
            mask: gt.instance.iter().map(|&i| i == k as u16 + 1).collect(),
            ..o.clone()
        })
        .collect();
    FitFrame {
        name: format!("{} (generator)", frame.name),
        camera: frame.camera,
        depth_mm: depth.iter().map(|&d| d as f32).collect(),
        objects,
    }
}

/// The correlated-noise parameters `(radius px, correlated share)` whose lag-1, 2, 4
/// correlations (`share·ρ_k(l)` of [`crate::noise::kernel_correlation`] for the double box of
/// the radius) are nearest, in least squares, to `corr`.
pub fn fit_correlation(corr: [f64; 3]) -> (usize, f64) {
    let mut best = (0usize, 0.0f64, f64::INFINITY);
    for r in 1..=16usize {
        let k = crate::noise::double_box_kernel(r);
        let rho: Vec<f64> = LAGS
            .iter()
            .map(|&l| crate::noise::kernel_correlation(&k, l))
            .collect();
        for s100 in 0..=100 {
            let s = s100 as f64 / 100.0;
            let e: f64 = rho.iter().zip(corr).map(|(p, m)| (s * p - m).powi(2)).sum();
            if e < best.2 {
                best = (r, s, e);
            }
        }
    }
    (best.0, best.1)
}

/// Least-squares line `y = a + b·x` over `(x, y, weight)`.
fn line_fit(pts: &[(f64, f64, f64)]) -> (f64, f64) {
    let (mut sw, mut sx, mut sy, mut sxx, mut sxy) = (0.0, 0.0, 0.0, 0.0, 0.0);
    for &(x, y, wt) in pts {
        sw += wt;
        sx += wt * x;
        sy += wt * y;
        sxx += wt * x * x;
        sxy += wt * x * y;
    }
    let det = sw * sxx - sx * sx;
    if sw <= 0.0 || det.abs() < 1e-12 {
        return (if sw > 0.0 { sy / sw } else { f64::NAN }, 0.0);
    }
    ((sxx * sy - sx * sxy) / det, (sw * sxy - sx * sy) / det)
}

/// A decay `p(d) = p1·exp(−(d − 1)/λ)` fitted (log-linear, weighted by the bin counts) to the
/// positive values `(d, p, n)`; `(p1, λ)`.
fn exp_fit(pts: &[(f64, f64, f64)]) -> (f64, f64) {
    let logs: Vec<(f64, f64, f64)> = pts
        .iter()
        .filter(|p| p.1 > 1e-6)
        .map(|&(d, p, n)| (d - 1.0, p.ln(), n * p))
        .collect();
    let (a, b) = line_fit(&logs);
    let lambda = if b < -1e-6 { -1.0 / b } else { 1e3 };
    (a.exp().min(1.0), lambda)
}

/// The real-sensor depth noise fitted to a measurement of real frames, from the measured
/// statistics alone (before [`calibrate_depth_noise`]): σ(z), the correlation (radius and
/// share), the dropout anywhere (interior pixels at 20–60°), the grazing ramp (interior
/// pixels beyond 60°), the edge dropout and bleed decays, the flying share and the interior
/// outliers. The quantisation stays at whole millimetres (`disparity_step_mm = 0`): the YCB-V
/// depth has every 1 mm level at every depth measured (see `benchmarks/sensor-fit.md`).
pub fn fit_depth_noise(real: &SensorFit) -> DepthNoise {
    let t = &real.total;
    let (radius, share) = fit_correlation(t.corr);
    let ang = &t.missing_by_angle_interior;
    let base_pts: Vec<(f64, f64, f64)> = ang
        .iter()
        .filter(|(a, n, s)| *a >= 20.0 && *a < 60.0 && *n > 0 && s.is_finite())
        .map(|(_, n, s)| (0.0, *s, *n as f64))
        .collect();
    let base = line_fit(&base_pts).0.clamp(0.0, 1.0);
    // Grazing: excess over the base beyond 60°, a line in the bin-centre angle.
    let graze_pts: Vec<(f64, f64, f64)> = ang
        .iter()
        .filter(|(a, n, s)| *a >= 60.0 && *n > 0 && s.is_finite())
        .map(|(a, n, s)| {
            (
                a + ANGLE_BIN_DEG / 2.0,
                ((s - base) / (1.0 - base)).max(0.0),
                *n as f64,
            )
        })
        .collect();
    let (ga, gb) = line_fit(&graze_pts);
    let (theta0, p90) = if gb > 1e-6 {
        let t0 = (-ga / gb).clamp(0.0, 89.0);
        (t0, (gb * (90.0 - t0)).clamp(0.0, 1.0))
    } else {
        (89.0, 0.0)
    };
    // Edge dropout: the excess over the interior missing share, by distance inside.
    let interior = t
        .missing_inside
        .last()
        .map(|d| d.missing_share)
        .unwrap_or(0.0);
    let edge_pts: Vec<(f64, f64, f64)> = t
        .missing_inside
        .iter()
        .take(MAX_DIST_BIN)
        .map(|d| {
            (
                d.dist_px as f64,
                ((d.missing_share - interior) / (1.0 - interior)).max(0.0),
                d.n as f64,
            )
        })
        .collect();
    let (e1, elam) = exp_fit(&edge_pts);
    // Bleed: the > 20 mm behind share by distance, above its interior level.
    let b_int = t.behind20_by_dist.last().copied().unwrap_or(0.0);
    let bleed_pts: Vec<(f64, f64, f64)> = t
        .behind20_by_dist
        .iter()
        .take(6)
        .enumerate()
        .map(|(k, b)| ((k + 1) as f64, (b - b_int).max(0.0), 1.0))
        .collect();
    let (b1, blam) = exp_fit(&bleed_pts);
    let out20 = &t.outliers[1];
    let log_sigma = if out20.behind_p90_mm > out20.behind_median_mm && out20.behind_median_mm > 0.0
    {
        (out20.behind_p90_mm / out20.behind_median_mm).ln() / 1.2816
    } else {
        0.5
    };
    DepthNoise {
        sigma_base_mm: t.sigma_a_mm,
        sigma_quad_mm: t.sigma_b_mm,
        grazing_angle_deg: theta0,
        grazing_dropout: p90,
        edge_dropout: e1,
        correlated_radius_px: radius,
        correlated_share: share,
        disparity_step_mm: 0.0,
        dropout_radius_px: radius,
        base_dropout: base,
        grazing_ramp: true,
        edge_band_px: MAX_DIST_BIN,
        edge_decay_px: elam.clamp(0.25, 50.0),
        bleed_prob: b1,
        bleed_band_px: 6,
        bleed_decay_px: blam.clamp(0.25, 50.0),
        flying_share: 1.0 - t.bleed_frac[4].clamp(0.0, 1.0),
        outlier_prob: b_int,
        outlier_median_mm: out20.behind_median_mm,
        outlier_log_sigma: log_sigma,
        ..DepthNoise::default()
    }
}

/// Measures the generator ([`synth_at_gt`] with `noise`, seeds `seed + k`) on the scenes of
/// `frames`.
pub fn measure_generator(
    frames: &[FitFrame<'_>],
    noise: &DepthNoise,
    seed: u64,
    label: &str,
) -> SensorFit {
    let mut acc = SensorFitAcc::new(label);
    for (k, f) in frames.iter().enumerate() {
        acc.add(&synth_at_gt(f, noise, seed.wrapping_add(k as u64)));
    }
    acc.finish()
}

fn ratio(real: f64, synth: f64) -> f64 {
    if real.is_finite() && synth.is_finite() && synth > 1e-9 {
        (real / synth).clamp(0.25, 4.0)
    } else {
        1.0
    }
}

/// Refines `noise` by simulation on the scenes of `frames`: first the smooth-noise radius
/// (the fitted one − 1 … + 3) and share (0.95, 0.98, 1) whose output matches the real
/// equal-neighbour share and lag correlations best (on every second frame); then
/// `iterations` rounds in which the generator's own measurement is compared with `real` and
/// the edge dropout (missing share
/// within 5 px), the base dropout (missing share beyond 10 px), the bleed (> 20 mm behind
/// within 3 px) and the outliers (> 20 mm behind beyond 10 px) are scaled by real / generator.
/// The dropout parts interact (grazing pixels lie near silhouettes), which the measured
/// profiles alone cannot separate.
pub fn calibrate_depth_noise(
    real: &SensorFit,
    frames: &[FitFrame<'_>],
    noise: &DepthNoise,
    iterations: usize,
    seed: u64,
) -> DepthNoise {
    let mut n = noise.clone();
    let near = |f: &ObjectFit, k: usize| -> f64 {
        let (mut a, mut b) = (0.0, 0.0);
        for d in f.missing_inside.iter().take(k) {
            a += d.missing_share * d.n as f64;
            b += d.n as f64;
        }
        a / b
    };
    let b_near = |f: &ObjectFit| f.behind20_by_dist.iter().take(3).sum::<f64>();
    // The smooth noise: the radius and share whose generator output has the real
    // equal-neighbour share and lag correlations (the whole-mm rounding decorrelates
    // neighbours, which the analytic fit of `fit_correlation` ignores).
    let sub: Vec<FitFrame<'_>> = frames.iter().step_by(2).cloned().collect();
    let (r0, _) = (n.correlated_radius_px.max(1), n.correlated_share);
    let mut best = (f64::INFINITY, n.correlated_radius_px, n.correlated_share);
    for r in r0.saturating_sub(1).max(1)..=r0 + 3 {
        for share in [0.95, 0.98, 1.0] {
            let mut c = n.clone();
            c.correlated_radius_px = r;
            c.correlated_share = share;
            c.dropout_radius_px = r;
            let s = measure_generator(&sub, &c, seed, "generator");
            let (rt, st) = (&real.total, &s.total);
            let mut e = ((st.equal_neighbour_share - rt.equal_neighbour_share) / 0.02).powi(2);
            for (a, b) in st.corr.iter().zip(&rt.corr) {
                e += ((a - b) / 0.03).powi(2);
            }
            if e < best.0 {
                best = (e, r, share);
            }
        }
    }
    n.correlated_radius_px = best.1;
    n.correlated_share = best.2;
    n.dropout_radius_px = best.1;
    for _ in 0..iterations {
        let s = measure_generator(frames, &n, seed, "generator");
        let (rt, st) = (&real.total, &s.total);
        n.edge_dropout = (n.edge_dropout * ratio(near(rt, 5), near(st, 5))).min(1.0);
        let (ri, si) = (
            rt.missing_inside[MAX_DIST_BIN].missing_share,
            st.missing_inside[MAX_DIST_BIN].missing_share,
        );
        n.base_dropout = (n.base_dropout * ratio(ri, si)).min(1.0);
        n.bleed_prob = (n.bleed_prob * ratio(b_near(rt), b_near(st))).min(1.0);
        n.outlier_prob = (n.outlier_prob
            * ratio(
                rt.behind20_by_dist[MAX_DIST_BIN],
                st.behind20_by_dist[MAX_DIST_BIN],
            ))
        .min(1.0);
    }
    n
}
