//! Training augmentation (BiCo-Net's `add_noise=True` training path), each part switchable
//! and driven by the caller's seeded generator.
//!
//! - **Colour jitter** (torchvision `ColorJitter(0.2, 0.2, 0.2, 0.05)` applied
//!   in the order brightness, contrast, saturation, hue): brightness
//!   `v·b`, contrast `(v − ḡ)·c + ḡ` with ḡ the mean grey level, saturation
//!   `(v − g)·s + g` with g the pixel's grey (ITU-R 601 weights), factors
//!   uniform in `[1 − x, 1 + x]`; hue: the HSV hue shifted by `h ~ U(−0.05, 0.05)` turns.
//! - **Bbox jitter**: each of `[x, y, w, h]` plus an integer in `[−j, j)`.
//! - **Pose augmentation**: `R_aug` from sxyz Euler angles uniform in ±5°,
//!   `δ` uniform ±3 cm per axis; the new GT is `R' = R·R_aug`, `t' = t + δ`,
//!   and every scene point is re-posed, `x' = R'·Rᵀ(x − t) + t'` (normals
//!   `n' = R'Rᵀn`); the cloud is then re-centred. The image is not changed.
//! - **Depth noise**: Gaussian σ (mm) on valid pixels and a fraction of valid
//!   pixels set missing (0).
//! - **Background replacement**: pixels outside the mask become uniform noise
//!   or another image (resized to the frame).
//! - **Occluders**: the masked RGB of other samples pasted at a random offset;
//!   the covered pixels leave the target's mask.
//! - **Cut-outs** ([`random_cutouts`]): rectangles inside the target's box,
//!   each up to `cutout_max_frac` of the box's sides, filled with random
//!   colour and no depth, and removed from the target's mask (an occluder
//!   without a source image).
//!
//! [`AugmentConfig`] is a serde config (`dataset.augment` of a run config);
//! every key has the default of [`AugmentConfig::default`], and the background
//! images are not part of it (they are given in code).

use bipose_geom::ModelToCamera;
use image::RgbImage;
use nalgebra::{Rotation3, Vector3};
use rand::Rng;
use rand_distr::{Distribution, Normal};
use serde::{Deserialize, Serialize};

use crate::frame::{Frame, Mask};
use crate::sample::Sample;

/// ColorJitter strengths.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ColorJitter {
    /// Brightness factor range ±.
    pub brightness: f32,
    /// Contrast factor range ±.
    pub contrast: f32,
    /// Saturation factor range ±.
    pub saturation: f32,
    /// Hue shift range ±, in turns (≤ 0.5).
    pub hue: f32,
}

impl Default for ColorJitter {
    fn default() -> Self {
        Self {
            brightness: 0.2,
            contrast: 0.2,
            saturation: 0.2,
            hue: 0.05,
        }
    }
}

/// What replaces the background.
#[derive(Debug, Clone, PartialEq, Default)]
pub enum Background {
    /// Keep the background.
    #[default]
    Keep,
    /// Uniform random colours.
    Noise,
    /// One of these images, picked at random and resized to the frame.
    Images(Vec<RgbImage>),
}

/// Augmentation switches and strengths.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct AugmentConfig {
    /// Master switch: `false` leaves everything unchanged.
    pub enabled: bool,
    /// Colour jitter (`None` = off).
    pub color_jitter: Option<ColorJitter>,
    /// Bbox jitter in pixels (0 = off; LineMOD 20, LM-O 10).
    pub bbox_jitter_px: i64,
    /// Pose augmentation rotation range ±, degrees (0 = off; LineMOD 5).
    pub pose_rot_deg: f64,
    /// Pose augmentation translation range ±, metres (0 = off; LineMOD 0.03).
    pub pose_trans_m: f64,
    /// Gaussian depth noise σ, mm (0 = off).
    pub depth_noise_mm: f32,
    /// Fraction of valid depth pixels set missing (0 = off).
    pub depth_dropout: f32,
    /// Background replacement (set in code; not part of the serde config).
    #[serde(skip)]
    pub background: Background,
    /// Number of occluders pasted from other samples (0 = off; LM-O 3).
    pub occluders: usize,
    /// Random cut-outs per sample ([`random_cutouts`]; 0 = off).
    pub cutouts: usize,
    /// Largest cut-out side as a fraction of the target box's side (0..=1).
    pub cutout_max_frac: f64,
}

impl Default for AugmentConfig {
    /// The LineMOD training recipe: colour jitter, ±20 px bbox jitter,
    /// ±5° / ±3 cm pose augmentation; no depth noise, background or occluders.
    fn default() -> Self {
        Self {
            enabled: true,
            color_jitter: Some(ColorJitter::default()),
            bbox_jitter_px: 20,
            pose_rot_deg: 5.0,
            pose_trans_m: 0.03,
            depth_noise_mm: 0.0,
            depth_dropout: 0.0,
            background: Background::Keep,
            occluders: 0,
            cutouts: 0,
            cutout_max_frac: 0.3,
        }
    }
}

impl AugmentConfig {
    /// Everything off.
    pub fn off() -> Self {
        Self {
            enabled: false,
            ..Self::default()
        }
    }

    /// The real-data training recipe of the shipped configs: the LineMOD
    /// recipe ([`AugmentConfig::default`]) plus depth noise (σ 1 mm, 2 %
    /// dropout) and one cut-out of up to 30 % of the box's sides.
    pub fn real_data() -> Self {
        Self {
            depth_noise_mm: 1.0,
            depth_dropout: 0.02,
            cutouts: 1,
            ..Self::default()
        }
    }

    /// Checks the ranges; the error names the key (`dataset.augment.<key>`).
    pub fn validate(&self) -> Result<(), crate::error::DataError> {
        let bad = |key: &str, detail: String| {
            Err(crate::error::DataError::invalid(
                format!("dataset.augment.{key}"),
                detail,
            ))
        };
        let finite_nonneg = |v: f64| v.is_finite() && v >= 0.0;
        if !finite_nonneg(self.pose_rot_deg) || self.pose_rot_deg > 180.0 {
            return bad(
                "pose_rot_deg",
                format!("must be in [0, 180], got {}", self.pose_rot_deg),
            );
        }
        if !finite_nonneg(self.pose_trans_m) || self.pose_trans_m > 1.0 {
            return bad(
                "pose_trans_m",
                format!("must be in [0, 1] m, got {}", self.pose_trans_m),
            );
        }
        if !finite_nonneg(self.depth_noise_mm as f64) || self.depth_noise_mm > 100.0 {
            return bad(
                "depth_noise_mm",
                format!("must be in [0, 100], got {}", self.depth_noise_mm),
            );
        }
        if !(0.0..=1.0).contains(&self.depth_dropout) {
            return bad(
                "depth_dropout",
                format!("must be in [0, 1], got {}", self.depth_dropout),
            );
        }
        if !(0.0..=1.0).contains(&self.cutout_max_frac) {
            return bad(
                "cutout_max_frac",
                format!("must be in [0, 1], got {}", self.cutout_max_frac),
            );
        }
        if self.bbox_jitter_px < 0 || self.bbox_jitter_px > 1000 {
            return bad(
                "bbox_jitter_px",
                format!("must be in 0..=1000, got {}", self.bbox_jitter_px),
            );
        }
        if self.cutouts > 64 || self.occluders > 64 {
            return bad("cutouts", "at most 64 cut-outs and 64 occluders".into());
        }
        if let Some(cj) = &self.color_jitter {
            let ok = |v: f32| v.is_finite() && (0.0..=1.0).contains(&v);
            if !(ok(cj.brightness)
                && ok(cj.contrast)
                && ok(cj.saturation)
                && ok(cj.hue)
                && cj.hue <= 0.5)
            {
                return bad(
                    "color_jitter",
                    "each strength must be in [0, 1] (hue ≤ 0.5)".into(),
                );
            }
        }
        Ok(())
    }
}

/// Paints `n` random rectangles inside the mask's box with random colours,
/// clears their depth and removes them from `mask` (module doc). Each side
/// is uniform in `[1, max_frac · box side]` pixels. Returns the mask pixels
/// removed. Nothing happens on an empty mask.
pub fn random_cutouts(
    frame: &mut Frame,
    mask: &mut Mask,
    n: usize,
    max_frac: f64,
    rng: &mut impl Rng,
) -> usize {
    let Some([bx, by, bw, bh]) = mask.bbox() else {
        return 0;
    };
    let (w, h) = (frame.width as i64, frame.height as i64);
    let mut removed = 0;
    for _ in 0..n {
        let cw = ((bw as f64 * max_frac).floor() as i64).max(1);
        let ch = ((bh as f64 * max_frac).floor() as i64).max(1);
        let (cw, ch) = (rng.random_range(1..=cw), rng.random_range(1..=ch));
        let x0 = bx + rng.random_range(0..bw.max(1));
        let y0 = by + rng.random_range(0..bh.max(1));
        let colour = image::Rgb([rng.random(), rng.random(), rng.random()]);
        for v in y0.max(0)..(y0 + ch).min(h) {
            for u in x0.max(0)..(x0 + cw).min(w) {
                frame.rgb.put_pixel(u as u32, v as u32, colour);
                let i = (v * w + u) as usize;
                if let Some(d) = frame.depth_mm.get_mut(i) {
                    *d = 0.0;
                }
                if mask.pixels[i] {
                    mask.pixels[i] = false;
                    removed += 1;
                }
            }
        }
    }
    removed
}

fn factor(rng: &mut impl Rng, x: f32) -> f32 {
    if x <= 0.0 {
        1.0
    } else {
        rng.random_range((1.0 - x).max(0.0)..=1.0 + x)
    }
}

fn grey(p: [f32; 3]) -> f32 {
    0.299 * p[0] + 0.587 * p[1] + 0.114 * p[2]
}

fn rgb_to_hsv(p: [f32; 3]) -> [f32; 3] {
    let (r, g, b) = (p[0], p[1], p[2]);
    let max = r.max(g).max(b);
    let min = r.min(g).min(b);
    let d = max - min;
    let h = if d <= 0.0 {
        0.0
    } else if max == r {
        ((g - b) / d).rem_euclid(6.0) / 6.0
    } else if max == g {
        ((b - r) / d + 2.0) / 6.0
    } else {
        ((r - g) / d + 4.0) / 6.0
    };
    let s = if max <= 0.0 { 0.0 } else { d / max };
    [h, s, max]
}

fn hsv_to_rgb(hsv: [f32; 3]) -> [f32; 3] {
    let [h, s, v] = hsv;
    let h6 = h.rem_euclid(1.0) * 6.0;
    let c = v * s;
    let x = c * (1.0 - (h6.rem_euclid(2.0) - 1.0).abs());
    let (r, g, b) = match h6 as u32 {
        0 => (c, x, 0.0),
        1 => (x, c, 0.0),
        2 => (0.0, c, x),
        3 => (0.0, x, c),
        4 => (x, 0.0, c),
        _ => (c, 0.0, x),
    };
    let m = v - c;
    [r + m, g + m, b + m]
}

/// Colour jitter of a whole image (see the module doc).
pub fn color_jitter(img: &mut RgbImage, cj: &ColorJitter, rng: &mut impl Rng) {
    let b = factor(rng, cj.brightness);
    let c = factor(rng, cj.contrast);
    let s = factor(rng, cj.saturation);
    let h = if cj.hue > 0.0 {
        rng.random_range(-cj.hue..=cj.hue)
    } else {
        0.0
    };
    let n = (img.width() * img.height()).max(1) as f32;
    // Mean grey after brightness (torchvision uses the adjusted image's mean).
    let mean = img
        .pixels()
        .map(|p| grey([p[0] as f32, p[1] as f32, p[2] as f32]) * b)
        .sum::<f32>()
        / n;
    for p in img.pixels_mut() {
        let mut v = [p[0] as f32 * b, p[1] as f32 * b, p[2] as f32 * b];
        for x in &mut v {
            *x = ((*x - mean) * c + mean).clamp(0.0, 255.0);
        }
        let g = grey(v);
        for x in &mut v {
            *x = ((*x - g) * s + g).clamp(0.0, 255.0);
        }
        if h != 0.0 {
            let mut hsv = rgb_to_hsv([v[0] / 255.0, v[1] / 255.0, v[2] / 255.0]);
            hsv[0] += h;
            let rgb = hsv_to_rgb(hsv);
            v = [rgb[0] * 255.0, rgb[1] * 255.0, rgb[2] * 255.0];
        }
        for k in 0..3 {
            p[k] = v[k].round().clamp(0.0, 255.0) as u8;
        }
    }
}

/// Adds an integer in `[−j, j)` to each of `[x, y, w, h]` (w, h kept ≥ 1).
pub fn jitter_bbox(bbox: [i64; 4], j: i64, rng: &mut impl Rng) -> [i64; 4] {
    if j <= 0 {
        return bbox;
    }
    let mut out = bbox;
    for v in &mut out {
        *v += rng.random_range(-j..j);
    }
    out[2] = out[2].max(1);
    out[3] = out[3].max(1);
    out
}

/// Gaussian noise (σ mm) on valid depth and a random fraction of valid pixels dropped.
pub fn depth_noise(frame: &mut Frame, sigma_mm: f32, dropout: f32, rng: &mut impl Rng) {
    let normal = Normal::new(0.0f32, sigma_mm.max(0.0)).ok();
    for d in &mut frame.depth_mm {
        if *d <= 0.0 {
            continue;
        }
        if dropout > 0.0 && rng.random::<f32>() < dropout {
            *d = 0.0;
            continue;
        }
        if let (Some(nd), true) = (normal.as_ref(), sigma_mm > 0.0) {
            *d = (*d + nd.sample(rng)).max(0.0);
        }
    }
}

/// Replaces every pixel outside `mask` (see [`Background`]).
pub fn replace_background(frame: &mut Frame, mask: &Mask, bg: &Background, rng: &mut impl Rng) {
    let (w, h) = (frame.width, frame.height);
    let src = match bg {
        Background::Keep => return,
        Background::Noise => None,
        Background::Images(list) if list.is_empty() => return,
        Background::Images(list) => {
            let pick = &list[rng.random_range(0..list.len())];
            Some(if pick.dimensions() == (w, h) {
                pick.clone()
            } else {
                image::imageops::resize(pick, w, h, image::imageops::FilterType::Triangle)
            })
        }
    };
    for v in 0..h {
        for u in 0..w {
            if mask.get(u, v) {
                continue;
            }
            let px = match &src {
                Some(img) => *img.get_pixel(u, v),
                None => image::Rgb([rng.random(), rng.random(), rng.random()]),
            };
            frame.rgb.put_pixel(u, v, px);
        }
    }
}

/// Pastes each occluder's masked RGB at a random offset (anywhere the
/// occluder's box overlaps the target's box, when the target is non-empty)
/// and clears the covered pixels from `mask`. Returns the pixels removed.
pub fn paste_occluders(
    frame: &mut Frame,
    mask: &mut Mask,
    occluders: &[(RgbImage, Mask)],
    rng: &mut impl Rng,
) -> usize {
    let (w, h) = (frame.width as i64, frame.height as i64);
    let target = mask.bbox();
    let mut removed = 0;
    for (img, om) in occluders {
        let Some([ox, oy, ow, oh]) = om.bbox() else {
            continue;
        };
        // Offset so that the occluder's box centre lands inside the target box.
        let (cx, cy) = match target {
            Some([x, y, bw, bh]) => (rng.random_range(x..x + bw), rng.random_range(y..y + bh)),
            None => (rng.random_range(0..w), rng.random_range(0..h)),
        };
        let (dx, dy) = (cx - (ox + ow / 2), cy - (oy + oh / 2));
        for v in oy..oy + oh {
            for u in ox..ox + ow {
                if !om.get(u as u32, v as u32) {
                    continue;
                }
                let (tu, tv) = (u + dx, v + dy);
                if tu < 0
                    || tv < 0
                    || tu >= w
                    || tv >= h
                    || u >= img.width() as i64
                    || v >= img.height() as i64
                {
                    continue;
                }
                frame
                    .rgb
                    .put_pixel(tu as u32, tv as u32, *img.get_pixel(u as u32, v as u32));
                let i = (tv * w + tu) as usize;
                if mask.pixels[i] {
                    mask.pixels[i] = false;
                    removed += 1;
                }
            }
        }
    }
    removed
}

/// The ±rot/±trans pose augmentation of a sample's cloud and GT (module doc).
/// Does nothing when the sample has no GT or both ranges are 0.
pub fn augment_pose(sample: &mut Sample, rot_deg: f64, trans_m: f64, rng: &mut impl Rng) {
    let Some(gt) = sample.gt else { return };
    if rot_deg <= 0.0 && trans_m <= 0.0 {
        return;
    }
    let a = rot_deg.max(0.0).to_radians();
    let mut ang = || {
        if a > 0.0 {
            rng.random_range(-a..=a)
        } else {
            0.0
        }
    };
    let (ex, ey, ez) = (ang(), ang(), ang());
    // sxyz: R = Rz(ez)·Ry(ey)·Rx(ex), as transforms3d euler2mat(ex, ey, ez, 'sxyz').
    let r_aug = *Rotation3::from_euler_angles(ex, ey, ez).matrix();
    let t = trans_m.max(0.0);
    let mut tr = || {
        if t > 0.0 {
            rng.random_range(-t..=t)
        } else {
            0.0
        }
    };
    let delta = Vector3::new(tr(), tr(), tr());
    let new_gt = ModelToCamera::new(gt.cam_r_model * r_aug, gt.cam_t_model + delta);
    let rel = new_gt.cam_r_model * gt.cam_r_model.transpose();
    let n = sample.scene_points.nrows();
    let mut pts = Vec::with_capacity(n);
    for j in 0..n {
        let x = Vector3::new(
            sample.scene_points[[j, 0]] as f64,
            sample.scene_points[[j, 1]] as f64,
            sample.scene_points[[j, 2]] as f64,
        ) + sample.centroid;
        pts.push(rel * (x - gt.cam_t_model) + new_gt.cam_t_model);
        let nr = Vector3::new(
            sample.scene_normals[[j, 0]] as f64,
            sample.scene_normals[[j, 1]] as f64,
            sample.scene_normals[[j, 2]] as f64,
        );
        let nr = rel * nr;
        for c in 0..3 {
            sample.scene_normals[[j, c]] = nr[c] as f32;
        }
    }
    let centroid = pts.iter().sum::<Vector3<f64>>() / n.max(1) as f64;
    for (j, p) in pts.iter().enumerate() {
        let d = p - centroid;
        for c in 0..3 {
            sample.scene_points[[j, c]] = d[c] as f32;
        }
    }
    sample.centroid = centroid;
    sample.gt = Some(new_gt);
}

/// The image-level augmentations in order: background, occluders, cut-outs,
/// colour jitter, depth noise; returns the jittered bbox (when given). The caller
/// then runs [`crate::preprocess::make_sample`] and [`augment_pose`].
pub fn augment_frame(
    frame: &mut Frame,
    mask: &mut Mask,
    bbox: Option<[i64; 4]>,
    cfg: &AugmentConfig,
    occluders: &[(RgbImage, Mask)],
    rng: &mut impl Rng,
) -> Option<[i64; 4]> {
    if !cfg.enabled {
        return bbox;
    }
    replace_background(frame, mask, &cfg.background, rng);
    if cfg.occluders > 0 && !occluders.is_empty() {
        let k = cfg.occluders.min(occluders.len());
        let picks = rand::seq::index::sample(rng, occluders.len(), k).into_vec();
        let chosen: Vec<(RgbImage, Mask)> =
            picks.into_iter().map(|i| occluders[i].clone()).collect();
        paste_occluders(frame, mask, &chosen, rng);
    }
    if cfg.cutouts > 0 {
        random_cutouts(frame, mask, cfg.cutouts, cfg.cutout_max_frac, rng);
    }
    if let Some(cj) = &cfg.color_jitter {
        color_jitter(&mut frame.rgb, cj, rng);
    }
    if cfg.depth_noise_mm > 0.0 || cfg.depth_dropout > 0.0 {
        depth_noise(frame, cfg.depth_noise_mm, cfg.depth_dropout, rng);
    }
    bbox.map(|b| jitter_bbox(b, cfg.bbox_jitter_px, rng))
}
