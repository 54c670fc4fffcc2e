//! Renders one synthetic RGB-D frame in memory: the target at a LineMOD-like
//! viewpoint, optional occluders placed until the target's visible fraction
//! falls in the requested range, backgrounds, shading and sensor noise, and
//! the BOP ground truth (pose, masks, `scene_gt_info`).
//!
//! # Definitions (BOP `scene_gt_info`)
//! - `px_count_all`: pixels of the target rendered alone;
//! - `px_count_visib`: pixels where the target is the front surface (its visible mask);
//! - `px_count_valid`: pixels of the target rendered alone with a non-zero measured depth;
//! - `visib_fract = px_count_visib / px_count_all` (0 when `px_count_all = 0`);
//! - `bbox_obj` / `bbox_visib`: `[x_min, y_min, x_max − x_min, y_max − y_min]`
//!   of the alone / visible mask (bop_toolkit `calc_2d_bbox`), `[-1; 4]` if empty.
//!
//! # Occluder placement
//! An occluder is centred on the ray of a random target pixel at a fraction
//! `f ∈ depth_fraction_range` of the target's depth there, with a random
//! orientation. The visible fraction of a placement is estimated from the
//! occluders' own z-buffer against the target's (`1 − #occluded / px_count_all`);
//! primitive occluders are grown by 1.3× after a placement that leaves too
//! much visible and shrunk by 0.75× after one that hides too much. A new
//! viewpoint is drawn when `tries_per_view` placements fail; the final frame
//! is accepted only if its exact visible fraction is in range.
//!
//! ```
//! use bipose_synth::frame::mask_bbox;
//! // A 4×3 image with pixels (1, 0) and (2, 2) set: x 1..2, y 0..2.
//! let mut mask = vec![false; 12];
//! mask[1] = true;
//! mask[2 * 4 + 2] = true;
//! assert_eq!(mask_bbox(&mask, 4), [1, 0, 1, 2]);
//! assert_eq!(mask_bbox(&[false; 12], 4), [-1; 4]);
//! ```

use std::borrow::Cow;

use bipose_geom::rotation::random_rotation;
use bipose_geom::{CameraIntrinsics, ModelToCamera};
use nalgebra::{Matrix3, Vector3};
use rand::Rng;

use bipose_data::bop::json::SceneGtInfoEntry;
use bipose_data::mesh::Mesh;

use crate::background::{draw_background, NoiseTexture, TexturedPlane};
use crate::config::SynthConfig;
use crate::error::SynthError;
use crate::models::SynthModel;
use crate::noise::{color_to_rgb8, depth_to_mm};
use crate::primitives::MeshBuilder;
use crate::raster::{rasterize_depth_in_rect, rasterize_mesh, FrameBuffer};
use crate::seed::frame_rng;
use crate::shading::{shade, Light, Placed};
use crate::viewpoint::{sample_view, View};

/// Instance id of the target in the frame buffers.
const TARGET: u16 = 1;

/// One annotated object instance of a rendered frame.
#[derive(Debug, Clone)]
pub struct RenderedTarget {
    /// BOP object id.
    pub obj_id: u32,
    /// Ground-truth pose (metres).
    pub pose: ModelToCamera,
    /// Visible mask (front surface), row-major `[H·W]`.
    pub mask_visib: Vec<bool>,
    /// Mask of the object rendered alone, row-major `[H·W]`.
    pub mask_all: Vec<bool>,
    /// BOP `scene_gt_info` entry.
    pub info: SceneGtInfoEntry,
}

/// One rendered frame.
///
/// # Shapes
/// `rgb [H·W·3]` interleaved, `depth_mm [H·W]` (0 = missing).
#[derive(Debug, Clone)]
pub struct RenderedFrame {
    /// The camera.
    pub camera: CameraIntrinsics,
    /// 8-bit RGB, row-major, interleaved.
    pub rgb: Vec<u8>,
    /// Depth in mm (depth_scale 1), 0 where missing.
    pub depth_mm: Vec<u16>,
    /// The annotated instances (one target per frame).
    pub targets: Vec<RenderedTarget>,
    /// Viewpoints drawn before one was accepted.
    pub attempts: usize,
}

/// BOP bounding box `[x, y, w, h]` of a mask (`[-1; 4]` when empty).
pub fn mask_bbox(mask: &[bool], width: usize) -> [i64; 4] {
    let (mut x0, mut y0, mut x1, mut y1) = (i64::MAX, i64::MAX, i64::MIN, i64::MIN);
    for (i, _) in mask.iter().enumerate().filter(|(_, m)| **m) {
        let (x, y) = ((i % width) as i64, (i / width) as i64);
        x0 = x0.min(x);
        y0 = y0.min(y);
        x1 = x1.max(x);
        y1 = y1.max(y);
    }
    if x0 > x1 {
        [-1; 4]
    } else {
        [x0, y0, x1 - x0, y1 - y0]
    }
}

/// The `scene_gt_info` entry of a target from its masks and the measured depth.
pub fn gt_info(
    mask_all: &[bool],
    mask_visib: &[bool],
    depth_mm: &[u16],
    width: usize,
) -> SceneGtInfoEntry {
    let px_count_all = mask_all.iter().filter(|m| **m).count() as u64;
    let px_count_visib = mask_visib.iter().filter(|m| **m).count() as u64;
    let px_count_valid = mask_all
        .iter()
        .zip(depth_mm)
        .filter(|(m, d)| **m && **d > 0)
        .count() as u64;
    SceneGtInfoEntry {
        bbox_obj: mask_bbox(mask_all, width),
        bbox_visib: mask_bbox(mask_visib, width),
        px_count_all,
        px_count_valid,
        px_count_visib,
        visib_fract: if px_count_all > 0 {
            px_count_visib as f64 / px_count_all as f64
        } else {
            0.0
        },
    }
}

fn random_color(rng: &mut impl Rng) -> Vector3<f64> {
    Vector3::new(
        rng.random_range(0.05..0.95),
        rng.random_range(0.05..0.95),
        rng.random_range(0.05..0.95),
    )
}

/// A random box, cylinder or ellipsoid of about `size` metres, centred at the origin.
fn random_primitive(rng: &mut impl Rng, size: f64) -> Mesh {
    let mut b = MeshBuilder::new();
    let id = Matrix3::identity();
    let z = Vector3::zeros();
    let h = size / 2.0;
    match rng.random_range(0..3u8) {
        0 => {
            let half = Vector3::new(
                h * rng.random_range(0.4..1.0),
                h * rng.random_range(0.4..1.0),
                h * rng.random_range(0.4..1.0),
            );
            let c = random_color(rng);
            let c2 = random_color(rng);
            b.add_box(&id, &z, &half, &[c, c, c2, c2, c, c2], 1);
        }
        1 => {
            let bands = [random_color(rng), random_color(rng)];
            b.add_cylinder(
                &id,
                &z,
                h * rng.random_range(0.3..0.7),
                h * rng.random_range(0.5..1.0),
                24,
                &bands,
                bands[0],
                bands[1],
            );
        }
        _ => {
            let radii = Vector3::new(
                h * rng.random_range(0.5..1.0),
                h * rng.random_range(0.5..1.0),
                h * rng.random_range(0.5..1.0),
            );
            b.add_ellipsoid(&id, &z, &radii, 24, random_color(rng), random_color(rng));
        }
    }
    b.finish()
}

struct Occluder<'a> {
    mesh: Cow<'a, Mesh>,
    pose: ModelToCamera,
    color: Vector3<f64>,
}

fn range(rng: &mut impl Rng, r: (f64, f64)) -> f64 {
    if r.1 > r.0 {
        rng.random_range(r.0..=r.1)
    } else {
        r.0
    }
}

/// Samples occluders over the target pixels `target_px`.
fn sample_occluders<'a>(
    rng: &mut impl Rng,
    cfg: &SynthConfig,
    models: &'a [SynthModel],
    target_index: usize,
    target_px: &[usize],
    target_depth: &[f32],
    scale: f64,
    cam: &CameraIntrinsics,
) -> Vec<Occluder<'a>> {
    let o = &cfg.occluders;
    let w = cam.width as usize;
    let n = rng.random_range(o.count_range.0..=o.count_range.1);
    let diameter = models[target_index].diameter_m();
    let mut out = Vec::with_capacity(n);
    for _ in 0..n {
        let idx = target_px[rng.random_range(0..target_px.len())];
        let (u, v) = ((idx % w) as f64, (idx / w) as f64);
        let f = range(rng, o.depth_fraction_range);
        let centre = cam.back_project(u, v, f * target_depth[idx] as f64);
        let r = random_rotation(rng);
        let use_model = models.len() > 1 && rng.random::<f64>() < o.model_prob;
        let color = random_color(rng);
        let mesh = if use_model {
            let mut k = rng.random_range(0..models.len() - 1);
            if k >= target_index {
                k += 1;
            }
            Cow::Borrowed(&models[k].mesh)
        } else {
            let size = diameter * range(rng, o.size_range) * scale;
            Cow::Owned(random_primitive(rng, size))
        };
        out.push(Occluder {
            mesh,
            pose: ModelToCamera::new(r, centre),
            color,
        });
    }
    out
}

/// Camera-frame background planes (table, wall) of a view.
fn sample_planes<R: Rng>(rng: &mut R, cfg: &SynthConfig, view: &View) -> Vec<TexturedPlane> {
    let b = &cfg.background;
    let mut planes = Vec::new();
    let texture = |rng: &mut R| NoiseTexture {
        seed: rng.random(),
        scale: range(rng, b.texture_scale_range),
        color_a: random_color(rng),
        color_b: random_color(rng),
    };
    let r = view.cam_r_world;
    if rng.random::<f64>() < b.table_prob {
        let normal = r * Vector3::z();
        let origin = view.cam_t_world;
        planes.push(TexturedPlane {
            normal,
            offset: normal.dot(&origin),
            origin,
            axis_a: r * Vector3::x(),
            axis_b: r * Vector3::y(),
            texture: texture(rng),
        });
    }
    if rng.random::<f64>() < b.wall_prob {
        let dist = range(rng, b.wall_distance_range);
        let n_w = Vector3::new(view.azimuth.cos(), view.azimuth.sin(), 0.0);
        let origin = view.world_to_camera(&(view.target_origin_world - dist * n_w));
        let normal = r * n_w;
        planes.push(TexturedPlane {
            normal,
            offset: normal.dot(&origin),
            origin,
            axis_a: r * Vector3::new(-view.azimuth.sin(), view.azimuth.cos(), 0.0),
            axis_b: r * Vector3::z(),
            texture: texture(rng),
        });
    }
    planes
}

fn sample_light(rng: &mut impl Rng, cfg: &SynthConfig) -> Light {
    let l = &cfg.light;
    let alpha = rng.random_range(0.0..=l.max_angle_deg.to_radians());
    let phi = rng.random_range(0.0..std::f64::consts::TAU);
    Light {
        direction: Vector3::new(
            alpha.sin() * phi.cos(),
            alpha.sin() * phi.sin(),
            -alpha.cos(),
        ),
        ambient: range(rng, l.ambient_range),
        diffuse: range(rng, l.diffuse_range),
    }
}

/// The rotation that makes the object rest on another face than its model `z` one: `None`
/// (upright, and no random draw) when `upright_prob ≥ 1`; else upright with probability
/// `upright_prob`, or one of the five other axis-aligned faces up.
fn rest_rotation(rng: &mut impl Rng, upright_prob: f64) -> Option<Matrix3<f64>> {
    if upright_prob >= 1.0 {
        return None;
    }
    if rng.random::<f64>() < upright_prob {
        return Some(Matrix3::identity());
    }
    let half_pi = std::f64::consts::FRAC_PI_2;
    let (axis, angle) = match rng.random_range(0..5u8) {
        0 => (Vector3::x_axis(), std::f64::consts::PI),
        1 => (Vector3::x_axis(), half_pi),
        2 => (Vector3::x_axis(), -half_pi),
        3 => (Vector3::y_axis(), half_pi),
        _ => (Vector3::y_axis(), -half_pi),
    };
    Some(*nalgebra::Rotation3::from_axis_angle(&axis, angle).matrix())
}

/// Renders frame `seed` of target `models[target_index]`; the other models
/// may serve as occluders. `cfg` is checked with [`SynthConfig::validate`].
///
/// # Shapes
/// Output buffers are `[H·W]` (depth, masks) and `[H·W·3]` (RGB) for the
/// camera's `H × W`.
pub fn render_frame(
    models: &[SynthModel],
    target_index: usize,
    cfg: &SynthConfig,
    seed: u64,
) -> Result<RenderedFrame, SynthError> {
    render(models, target_index, cfg, seed, false)
}

/// [`render_frame`] restricted to a window around the target: each viewpoint is rendered with
/// the camera of the sub-image that holds the target's projected vertices plus
/// [`window_margin_px`] on every side (clipped to the full image), instead of the full
/// `cfg.camera` frame.
///
/// The window is an exact sub-image of the full frame (its camera is `cfg.camera` with the
/// principal point shifted by the window's integer origin), so every pixel it holds sees the
/// same geometry, and the crop rule (`bipose_data::preprocess::crop`, the bbox rounded up to
/// multiples of 40 px) and the mask's points fall inside it. The scene, the occluders and the
/// visible fraction follow the same random draws; only the per-pixel noise (which is drawn pixel
/// by pixel) differs. The returned frame's `camera` is the window's. Used for online training
/// frames, where the pixels outside the crop are never read; a full-frame render costs
/// several times more (the per-pixel background, shading and noise passes).
pub fn render_frame_window(
    models: &[SynthModel],
    target_index: usize,
    cfg: &SynthConfig,
    seed: u64,
) -> Result<RenderedFrame, SynthError> {
    render(models, target_index, cfg, seed, true)
}

/// The margin of [`render_frame_window`] around the target's projected bbox: the crop rule
/// adds at most 20 px on a side (a size rounded up to a multiple of 40, centred), plus slack
/// for the rasteriser's coverage of edge pixels and the depth-edge test's neighbours.
pub fn window_margin_px(bbox_w: f64, bbox_h: f64) -> f64 {
    24.0 + 0.1 * bbox_w.max(bbox_h)
}

/// The window camera of [`render_frame_window`]: `full` cut to the target's projected vertices
/// plus the margin; `full` itself when a vertex lies behind the near plane or the window would
/// be empty.
pub fn target_window(
    full: &CameraIntrinsics,
    mesh: &Mesh,
    pose: &ModelToCamera,
    near: f64,
) -> CameraIntrinsics {
    let (mut u_lo, mut u_hi, mut v_lo, mut v_hi) = (f64::MAX, f64::MIN, f64::MAX, f64::MIN);
    for p in &mesh.positions {
        let x = pose.apply(p);
        if !(x.z >= near) {
            return *full;
        }
        let Some(uv) = full.project(&x) else {
            return *full;
        };
        u_lo = u_lo.min(uv.x);
        u_hi = u_hi.max(uv.x);
        v_lo = v_lo.min(uv.y);
        v_hi = v_hi.max(uv.y);
    }
    if !(u_lo.is_finite() && u_hi.is_finite() && v_lo.is_finite() && v_hi.is_finite()) {
        return *full;
    }
    let m = window_margin_px(u_hi - u_lo, v_hi - v_lo);
    let clip = |x: f64, hi: u32| x.clamp(0.0, hi as f64) as u32;
    let (u0, u1) = (
        clip((u_lo - m).floor(), full.width),
        clip((u_hi + m).ceil() + 1.0, full.width),
    );
    let (v0, v1) = (
        clip((v_lo - m).floor(), full.height),
        clip((v_hi + m).ceil() + 1.0, full.height),
    );
    if u1 <= u0 || v1 <= v0 {
        return *full;
    }
    CameraIntrinsics {
        cx: full.cx - u0 as f64,
        cy: full.cy - v0 as f64,
        width: u1 - u0,
        height: v1 - v0,
        ..*full
    }
}

/// The body of [`render_frame`] and [`render_frame_window`].
fn render(
    models: &[SynthModel],
    target_index: usize,
    cfg: &SynthConfig,
    seed: u64,
    window: bool,
) -> Result<RenderedFrame, SynthError> {
    cfg.validate()?;
    let target = models.get(target_index).ok_or_else(|| {
        SynthError::config(
            "target_index",
            format!("< {}", models.len()),
            target_index.to_string(),
        )
    })?;
    let full = cfg.camera;
    let mut rng = frame_rng(seed);
    let mut alone = FrameBuffer::for_camera(&full);
    // The occluders' depth during the visibility trials (read at the target's pixels only).
    let mut trial_depth: Vec<f32> = Vec::new();
    let mut last_visib = 0.0;
    for attempt in 1..=cfg.max_view_attempts {
        let rest = rest_rotation(&mut rng, cfg.view.upright_prob);
        let min_z = match &rest {
            None => target.min_z_m(),
            Some(r) => target
                .mesh
                .positions
                .iter()
                .map(|p| (r * p).z)
                .fold(f64::INFINITY, f64::min),
        };
        let mut view = sample_view(&mut rng, &cfg.view, cfg.distance_range, &full, min_z);
        if let Some(r) = rest {
            view.target = ModelToCamera::new(view.target.cam_r_model * r, view.target.cam_t_model);
        }
        let cam = if window {
            target_window(&full, &target.mesh, &view.target, cfg.near)
        } else {
            full
        };
        let (w, h) = (cam.width as usize, cam.height as usize);
        if (alone.width(), alone.height()) != (w, h) {
            alone = FrameBuffer::new(w, h);
        }
        alone.clear();
        rasterize_mesh(
            &mut alone,
            &cam,
            &target.mesh,
            &view.target,
            TARGET,
            cfg.near,
        );
        let target_px: Vec<usize> = (0..w * h)
            .filter(|&i| alone.instance[i] == TARGET)
            .collect();
        if target_px.len() < cfg.view.min_pixels.max(1) {
            continue;
        }
        let mut occluders = Vec::new();
        if let Some((lo, hi)) = cfg.visib_range {
            // The target's pixel rectangle: the trials rasterise the occluders' depth there only.
            let rect =
                target_px
                    .iter()
                    .fold((usize::MAX, 0, usize::MAX, 0), |(u0, u1, v0, v1), &i| {
                        let (u, v) = (i % w, i / w);
                        (u0.min(u), u1.max(u), v0.min(v), v1.max(v))
                    });
            trial_depth.resize(w * h, f32::INFINITY);
            let mut scale = 1.0f64;
            let mut found = false;
            for _ in 0..cfg.occluders.tries_per_view {
                let occ = sample_occluders(
                    &mut rng,
                    cfg,
                    models,
                    target_index,
                    &target_px,
                    &alone.depth,
                    scale,
                    &cam,
                );
                for v in rect.2..=rect.3 {
                    trial_depth[v * w + rect.0..=v * w + rect.1].fill(f32::INFINITY);
                }
                for o in &occ {
                    rasterize_depth_in_rect(
                        &mut trial_depth,
                        (w, h),
                        alone.pixel_centre(),
                        &cam,
                        &o.mesh,
                        &o.pose,
                        cfg.near,
                        rect,
                    );
                }
                let hidden = target_px
                    .iter()
                    .filter(|&&i| trial_depth[i] < alone.depth[i])
                    .count();
                let visib = 1.0 - hidden as f64 / target_px.len() as f64;
                last_visib = visib;
                if visib >= lo && visib <= hi {
                    occluders = occ;
                    found = true;
                    break;
                }
                scale = if visib > hi {
                    (scale * 1.3).min(4.0)
                } else {
                    (scale * 0.75).max(0.2)
                };
            }
            if !found {
                continue;
            }
        }
        // Compose: target, occluders, background.
        let mut fb = alone.clone();
        for (k, o) in occluders.iter().enumerate() {
            rasterize_mesh(&mut fb, &cam, &o.mesh, &o.pose, k as u16 + 2, cfg.near);
        }
        let mut placed = vec![Placed {
            mesh: &target.mesh,
            pose: view.target,
            fallback_color: Vector3::repeat(0.6),
        }];
        placed.extend(occluders.iter().map(|o| Placed {
            mesh: &o.mesh,
            pose: o.pose,
            fallback_color: o.color,
        }));
        let light = sample_light(&mut rng, cfg);
        let mut shaded = shade(&fb, &cam, &placed, &light);
        let planes = sample_planes(&mut rng, cfg, &view);
        let sky = NoiseTexture {
            seed: rng.random(),
            scale: rng.random_range(8.0..64.0),
            color_a: random_color(&mut rng),
            color_b: random_color(&mut rng),
        };
        draw_background(
            &mut fb,
            &mut shaded,
            &cam,
            &planes,
            &sky,
            &light,
            cfg.near,
            cfg.depth_noise.max_range_m,
        );
        let mask_all: Vec<bool> = alone.instance.iter().map(|&i| i == TARGET).collect();
        let mask_visib: Vec<bool> = fb.instance.iter().map(|&i| i == TARGET).collect();
        let visib = mask_visib.iter().filter(|m| **m).count() as f64 / target_px.len() as f64;
        last_visib = visib;
        if let Some((lo, hi)) = cfg.visib_range {
            if visib < lo || visib > hi {
                continue;
            }
        }
        let depth_mm = depth_to_mm(&fb.depth, &shaded.normal, &cam, &cfg.depth_noise, &mut rng);
        let rgb = color_to_rgb8(&shaded.color, &cfg.color_noise, &mut rng);
        let info = gt_info(&mask_all, &mask_visib, &depth_mm, w);
        return Ok(RenderedFrame {
            camera: cam,
            rgb,
            depth_mm,
            targets: vec![RenderedTarget {
                obj_id: target.obj_id,
                pose: view.target,
                mask_visib,
                mask_all,
                info,
            }],
            attempts: attempt,
        });
    }
    let (lo, hi) = cfg.visib_range.unwrap_or((0.0, 1.0));
    Err(SynthError::VisibilityNotReached {
        obj_id: target.obj_id,
        lo,
        hi,
        attempts: cfg.max_view_attempts,
        last: last_visib,
    })
}
