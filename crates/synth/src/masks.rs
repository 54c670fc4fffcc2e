//! Masks and `scene_gt_info` for a BOP dataset that has RGB-D frames, GT
//! poses and models but no masks (`bipose masks --root <dir>`).
//!
//! # Maths (bop_toolkit `visibility.estimate_visib_mask_gt`, mode `bop19`)
//! Each GT instance is rendered alone at its pose with the image's `cam_K`,
//! giving the model depth `d_m` (mm, 0 where the object does not project).
//! With the measured depth `d_t = png · depth_scale` (mm) and the tolerance
//! `δ = 15 mm`, a pixel is visible when `d_m > 0` and (`d_m − d_t ≤ δ` or
//! `d_t = 0`): missing measurements count as visible, and the object is
//! hidden only where the measured surface is more than δ in front of it.
//! `px_count_valid = #{d_m > 0 ∧ d_t > 0}`, `px_count_visib = #visible`,
//! `visib_fract = px_count_visib / px_count_all`; `bbox_visib` is the box of the
//! visible mask ([`crate::frame::mask_bbox`], `w = x_max − x_min`).
//! `px_count_all` and `bbox_obj` are those of the whole silhouette, parts
//! outside the image included ([`full_silhouette`], as `calc_gt_info.py`), and
//! `bbox_obj` is `[-1; 4]` when no pixel is visible (bop_toolkit's rule).
//!
//! # Pixel convention
//! bop_toolkit renders with OpenGL, whose pixel `(i, j)` is covered when its
//! centre `(i + ½, j + ½)` lies in a projected triangle; the masks here are
//! rendered the same way ([`PixelCentre::HalfInteger`], [`MaskParams`]'s
//! default). [`check_gt_info`] measures the agreement with a dataset's own
//! `scene_gt_info.json`: like `calc_gt_info.py` it renders each GT instance on a
//! canvas of 3 × the image size whose principal point is shifted by one image
//! size, so that `bbox_obj` and `px_count_all` count the whole silhouette,
//! parts outside the image included ([`full_silhouette`]).
//!
//! ```
//! use bipose_synth::masks::visible_mask;
//! // Model at 800 mm; measured: same surface, an occluder 100 mm in front, missing.
//! let vis = visible_mask(&[800.0, 800.0, 800.0, 0.0], &[803.0, 700.0, 0.0, 700.0], 15.0);
//! assert_eq!(vis, vec![true, false, true, false]);
//! ```

use std::collections::BTreeMap;
use std::path::Path;
use std::sync::atomic::{AtomicUsize, Ordering};
use std::time::Instant;

use bipose_geom::{CameraIntrinsics, ModelToCamera};
use rayon::prelude::*;

use bipose_data::bop::json::SceneGtInfoEntry;
use bipose_data::bop::{BopDataset, BopScene};
use bipose_data::frame::load_depth_mm;
use bipose_data::mesh::{load_mesh, Mesh};

use crate::error::SynthError;
use crate::frame::gt_info;
use crate::io::{create_dir, write_id_map, write_mask_png};
use crate::raster::{rasterize_depth_region, rasterize_mesh, FrameBuffer, PixelCentre};

/// The BOP visibility tolerance for LM, LM-O, YCB-V and most datasets, mm.
pub const VISIB_DELTA_MM: f64 = 15.0;

/// Near plane used when rendering GT poses, metres.
const NEAR_M: f64 = 0.01;

/// Parameters of [`compute_masks_with`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MaskParams {
    /// Visibility tolerance δ, mm ([`VISIB_DELTA_MM`]; 5 mm for ITODD and PBR images).
    pub delta_mm: f64,
    /// Where pixel centres lie ([`PixelCentre::HalfInteger`], bop_toolkit's renderer).
    pub pixel_centre: PixelCentre,
}

impl Default for MaskParams {
    fn default() -> Self {
        Self {
            delta_mm: VISIB_DELTA_MM,
            pixel_centre: PixelCentre::HalfInteger,
        }
    }
}

/// What [`compute_masks`] wrote.
#[derive(Debug, Clone, PartialEq)]
pub struct MaskReport {
    /// Scenes processed.
    pub scenes: usize,
    /// Images processed.
    pub images: usize,
    /// GT instances processed.
    pub instances: usize,
    /// Mean `visib_fract` over the instances (NaN when there is none).
    pub mean_visib_fract: f64,
    /// Wall time, seconds.
    pub seconds: f64,
}

/// The BOP19 visible mask from model depth `d_model` and measured depth
/// `d_test` (both mm, 0 = none) with tolerance `delta_mm`.
///
/// # Shapes
/// `d_model [H·W]`, `d_test [H·W]` → `[H·W]`.
pub fn visible_mask(d_model: &[f32], d_test: &[f32], delta_mm: f64) -> Vec<bool> {
    let delta = delta_mm as f32;
    d_model
        .iter()
        .zip(d_test)
        .map(|(&m, &t)| m > 0.0 && (m - t <= delta || t <= 0.0))
        .collect()
}

/// Renders `mesh` alone at `pose` with `fb`'s pixel centres; returns its depth in mm
/// (0 outside).
///
/// # Shapes
/// → `[H·W]` for the camera's `H × W`.
pub fn render_depth_mm(
    mesh: &Mesh,
    pose: &ModelToCamera,
    camera: &CameraIntrinsics,
    fb: &mut FrameBuffer,
) -> Vec<f32> {
    fb.clear();
    rasterize_mesh(fb, camera, mesh, pose, 1, NEAR_M);
    fb.depth
        .iter()
        .map(|&z| if z.is_finite() { z * 1000.0 } else { 0.0 })
        .collect()
}

/// Computes `mask_visib/`, `mask/` and `scene_gt_info.json` for every scene of
/// `split` under `dataset_root` with the BOP rule (δ = 15 mm, bop_toolkit's pixel
/// centres), calling `progress(done, total)` per image.
pub fn compute_masks(
    dataset_root: &Path,
    split: &str,
    progress: &(dyn Fn(usize, usize) + Sync),
) -> Result<MaskReport, SynthError> {
    compute_masks_with(dataset_root, split, &MaskParams::default(), progress)
}

/// [`compute_masks`] with explicit parameters (tolerance, pixel centres).
pub fn compute_masks_with(
    dataset_root: &Path,
    split: &str,
    params: &MaskParams,
    progress: &(dyn Fn(usize, usize) + Sync),
) -> Result<MaskReport, SynthError> {
    let start = Instant::now();
    let delta_mm = params.delta_mm;
    if !(delta_mm.is_finite() && delta_mm >= 0.0) {
        return Err(SynthError::config("delta_mm", ">= 0", delta_mm.to_string()));
    }
    let ds = BopDataset::open(dataset_root)?;
    let scene_ids = ds.scenes(split)?;
    let scenes = scene_ids
        .iter()
        .map(|&s| ds.read_scene(split, s))
        .collect::<Result<Vec<_>, _>>()?;
    let meshes = load_gt_meshes(&ds, &scenes)?;
    let jobs: Vec<(usize, u32)> = scenes
        .iter()
        .enumerate()
        .flat_map(|(k, s)| s.gt.keys().map(move |&im| (k, im)))
        .collect();
    let total = jobs.len();
    let done = AtomicUsize::new(0);
    for s in &scenes {
        create_dir(&s.dir.join("mask_visib"))?;
        create_dir(&s.dir.join("mask"))?;
    }
    let results: Vec<(usize, u32, Vec<SceneGtInfoEntry>)> = jobs
        .par_iter()
        .map(|&(k, im_id)| {
            let scene = &scenes[k];
            let cam_path = scene.dir.join("scene_camera.json");
            let entry = scene.camera.get(&im_id).ok_or_else(|| SynthError::Field {
                path: cam_path.clone(),
                field: format!("\"{im_id}\""),
                expected: "an entry for every image of scene_gt.json".into(),
                got: "none".into(),
            })?;
            let dpath = scene.dir.join("depth").join(format!("{im_id:06}.png"));
            let (d_test, w, h) = load_depth_mm(&dpath, entry.depth_scale)?;
            let cam = CameraIntrinsics::from_k_row_major(&entry.cam_K, w, h);
            let mut fb =
                FrameBuffer::new(w as usize, h as usize).with_pixel_centre(params.pixel_centre);
            let depth_u16: Vec<u16> = d_test
                .iter()
                .map(|&d| if d > 0.0 { 1 } else { 0 })
                .collect();
            let mut infos = Vec::new();
            let gts = scene.gt.get(&im_id).map(|v| v.as_slice()).unwrap_or(&[]);
            for (g, e) in gts.iter().enumerate() {
                let mesh = meshes.get(&e.obj_id).ok_or_else(|| SynthError::Model {
                    what: e.obj_id.to_string(),
                    detail: "not loaded".into(),
                })?;
                let pose = ModelToCamera::from_bop_mm(&e.cam_R_m2c, &e.cam_t_m2c);
                let d_model = render_depth_mm(mesh, &pose, &cam, &mut fb);
                let mask_all: Vec<bool> = d_model.iter().map(|&d| d > 0.0).collect();
                let mask_visib = visible_mask(&d_model, &d_test, delta_mm);
                let name = format!("{im_id:06}_{g:06}.png");
                write_mask_png(&scene.dir.join("mask_visib").join(&name), w, h, &mask_visib)?;
                write_mask_png(&scene.dir.join("mask").join(&name), w, h, &mask_all)?;
                let full = full_silhouette(mesh, &pose, &cam, params.pixel_centre);
                infos.push(bop_gt_info(
                    gt_info(&mask_all, &mask_visib, &depth_u16, w as usize),
                    &full,
                ));
            }
            progress(done.fetch_add(1, Ordering::Relaxed) + 1, total);
            Ok((k, im_id, infos))
        })
        .collect::<Result<_, SynthError>>()?;
    let mut per_scene: Vec<Vec<(u32, Vec<SceneGtInfoEntry>)>> = vec![Vec::new(); scenes.len()];
    let (mut sum, mut n) = (0.0, 0usize);
    for (k, im, infos) in results {
        for i in &infos {
            sum += i.visib_fract;
            n += 1;
        }
        per_scene[k].push((im, infos));
    }
    for (scene, infos) in scenes.iter().zip(&per_scene) {
        write_id_map(&scene.dir.join("scene_gt_info.json"), infos)?;
    }
    Ok(MaskReport {
        scenes: scenes.len(),
        images: total,
        instances: n,
        mean_visib_fract: if n > 0 { sum / n as f64 } else { f64::NAN },
        seconds: start.elapsed().as_secs_f64(),
    })
}

/// The meshes (metres) of every object with a GT pose in `scenes`, read once each.
fn load_gt_meshes(ds: &BopDataset, scenes: &[BopScene]) -> Result<BTreeMap<u32, Mesh>, SynthError> {
    let mut meshes: BTreeMap<u32, Mesh> = BTreeMap::new();
    for scene in scenes {
        for e in scene.gt.values().flatten() {
            if let std::collections::btree_map::Entry::Vacant(slot) = meshes.entry(e.obj_id) {
                slot.insert(load_mesh(&ds.model_path(e.obj_id), 0.001)?);
            }
        }
    }
    Ok(meshes)
}

/// `info` (of the in-image masks) with bop_toolkit's `px_count_all`, `bbox_obj` and
/// `visib_fract` from the whole silhouette `full`.
fn bop_gt_info(info: SceneGtInfoEntry, full: &FullSilhouette) -> SceneGtInfoEntry {
    // The image is part of the canvas; `max` only keeps `visib_fract ≤ 1` should the two
    // renders round a pixel centre on an edge differently.
    let px_count_all = full.px_count_all.max(info.px_count_all);
    SceneGtInfoEntry {
        bbox_obj: if info.px_count_visib > 0 {
            full.bbox_obj
        } else {
            [-1; 4]
        },
        px_count_all,
        visib_fract: if px_count_all > 0 {
            info.px_count_visib as f64 / px_count_all as f64
        } else {
            0.0
        },
        ..info
    }
}

/// The whole silhouette of one object, parts outside the image included (bop_toolkit
/// `calc_gt_info.py`'s `bbox_obj` and `px_count_all`).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct FullSilhouette {
    /// `[x, y, w, h]` in image pixels (`x`, `y` may be negative; `w = x_max − x_min`,
    /// as [`crate::frame::mask_bbox`]); `[-1; 4]` when no pixel is covered.
    pub bbox_obj: [i64; 4],
    /// Covered pixels of the canvas.
    pub px_count_all: u64,
}

/// Renders `mesh` (metres) at `pose` like bop_toolkit's `calc_gt_info.py`: on a canvas
/// of `3W × 3H` pixels whose principal point is `(cx + W, cy + H)`, so canvas pixel
/// `(i, j)` is image pixel `(i − W, j − H)`, with pixel centres at `pixel_centre`.
/// Only the pixels of the projected vertices' bounding box (plus one pixel) are
/// rendered. Vertices closer than 1 cm cull their triangles, as in [`compute_masks`].
///
/// ```
/// use bipose_data::Mesh;
/// use bipose_geom::{CameraIntrinsics, ModelToCamera};
/// use bipose_synth::masks::full_silhouette;
/// use bipose_synth::raster::PixelCentre;
/// use nalgebra::{Matrix3, Vector3};
/// // A 0.2 m square at 1 m, f = 100 px: 20 × 20 px, corners on integer coordinates,
/// // the left half outside a 64 × 48 image whose principal point is (0, 24).
/// let cam = CameraIntrinsics { fx: 100.0, fy: 100.0, cx: 0.0, cy: 24.0, width: 64, height: 48 };
/// let mesh = Mesh {
///     positions: vec![Vector3::new(-0.1, -0.1, 0.0), Vector3::new(0.1, -0.1, 0.0),
///                     Vector3::new(0.1, 0.1, 0.0), Vector3::new(-0.1, 0.1, 0.0)],
///     faces: vec![[0, 1, 2], [0, 2, 3]],
///     ..Default::default()
/// };
/// let pose = ModelToCamera::new(Matrix3::identity(), Vector3::new(0.0, 0.0, 1.0));
/// let s = full_silhouette(&mesh, &pose, &cam, PixelCentre::HalfInteger);
/// assert_eq!(s.px_count_all, 400);
/// assert_eq!(s.bbox_obj, [-10, 14, 19, 19]);
/// ```
pub fn full_silhouette(
    mesh: &Mesh,
    pose: &ModelToCamera,
    camera: &CameraIntrinsics,
    pixel_centre: PixelCentre,
) -> FullSilhouette {
    const EMPTY: FullSilhouette = FullSilhouette {
        bbox_obj: [-1; 4],
        px_count_all: 0,
    };
    let (w, h) = (camera.width as usize, camera.height as usize);
    let (cw, ch) = (3 * w, 3 * h);
    let canvas = CameraIntrinsics {
        cx: camera.cx + w as f64,
        cy: camera.cy + h as f64,
        width: 3 * camera.width,
        height: 3 * camera.height,
        ..*camera
    };
    // The canvas region that the projected vertices in front of the near plane span.
    let (mut lo, mut hi) = ([f64::INFINITY; 2], [f64::NEG_INFINITY; 2]);
    for x in &mesh.positions {
        let c = pose.apply(x);
        if c.z.is_nan() || c.z < NEAR_M {
            continue;
        }
        let p = [
            canvas.fx * c.x / c.z + canvas.cx,
            canvas.fy * c.y / c.z + canvas.cy,
        ];
        for k in 0..2 {
            if p[k].is_finite() {
                lo[k] = lo[k].min(p[k]);
                hi[k] = hi[k].max(p[k]);
            }
        }
    }
    if !(lo[0] <= hi[0] && lo[1] <= hi[1]) {
        return EMPTY;
    }
    let clamp = |x: f64, n: usize| x.clamp(0.0, n as f64) as usize;
    let (x0, x1) = (
        clamp(lo[0].floor() - 1.0, cw),
        clamp(hi[0].ceil() + 2.0, cw),
    );
    let (y0, y1) = (
        clamp(lo[1].floor() - 1.0, ch),
        clamp(hi[1].ceil() + 2.0, ch),
    );
    let (rw, rh) = (x1 - x0, y1 - y0);
    if rw == 0 || rh == 0 {
        return EMPTY;
    }
    let depth = rasterize_depth_region(&canvas, mesh, pose, (x0, y0, rw, rh), NEAR_M, pixel_centre);
    let (mut min, mut max, mut n) = ([usize::MAX; 2], [0usize; 2], 0u64);
    for (i, _) in depth.iter().enumerate().filter(|(_, &d)| d > 0.0) {
        let (u, v) = (i % rw, i / rw);
        min = [min[0].min(u), min[1].min(v)];
        max = [max[0].max(u), max[1].max(v)];
        n += 1;
    }
    if n == 0 {
        return EMPTY;
    }
    let (ox, oy) = (x0 as i64 - w as i64, y0 as i64 - h as i64);
    FullSilhouette {
        bbox_obj: [
            min[0] as i64 + ox,
            min[1] as i64 + oy,
            (max[0] - min[0]) as i64,
            (max[1] - min[1]) as i64,
        ],
        px_count_all: n,
    }
}

/// One GT instance of [`check_gt_info`]: the dataset's `bbox_obj` / `px_count_all`
/// (`bop_`) and the rendered ones.
#[derive(Debug, Clone, PartialEq)]
pub struct GtInfoInstance {
    /// Scene id.
    pub scene_id: u32,
    /// Image id.
    pub im_id: u32,
    /// Index of the instance in the image's `scene_gt.json` list.
    pub gt_idx: usize,
    /// Object id.
    pub obj_id: u32,
    /// `bbox_obj` of `scene_gt_info.json`.
    pub bop_bbox_obj: [i64; 4],
    /// `px_count_all` of `scene_gt_info.json`.
    pub bop_px_count_all: u64,
    /// `px_count_visib` of `scene_gt_info.json`.
    pub bop_px_count_visib: u64,
    /// The rendered silhouette.
    pub ours: FullSilhouette,
}

impl GtInfoInstance {
    /// Our `bbox_obj` by bop_toolkit's rule: the silhouette's box, or `[-1; 4]` when no
    /// pixel is visible. Visibility needs the depth images, which this check does not read
    /// (LM-O's test split has none), so the file's `px_count_visib` decides.
    pub fn bbox_obj(&self) -> [i64; 4] {
        if self.bop_px_count_visib > 0 {
            self.ours.bbox_obj
        } else {
            [-1; 4]
        }
    }

    /// The largest absolute difference of the four `bbox_obj` numbers, pixels.
    pub fn bbox_max_diff(&self) -> i64 {
        let ours = self.bbox_obj();
        self.bop_bbox_obj
            .iter()
            .zip(&ours)
            .map(|(a, b)| (a - b).abs())
            .max()
            .unwrap_or(0)
    }

    /// `|ours − bop| / bop` of `px_count_all` (0 when both are 0, ∞ when only BOP's is).
    pub fn px_count_rel_err(&self) -> f64 {
        let (a, b) = (self.bop_px_count_all as f64, self.ours.px_count_all as f64);
        if a == b {
            0.0
        } else {
            (b - a).abs() / a
        }
    }
}

/// The agreement of [`check_gt_info`] over all instances (fractions in `[0, 1]`, NaN
/// when there is no instance).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GtInfoSummary {
    /// GT instances compared.
    pub instances: usize,
    /// Fraction with `bbox_obj` equal.
    pub bbox_equal: f64,
    /// Fraction with every `bbox_obj` number within ±1 px.
    pub bbox_within_1px: f64,
    /// Median of the `px_count_all` relative errors.
    pub px_rel_err_median: f64,
    /// Largest `px_count_all` relative error.
    pub px_rel_err_max: f64,
    /// Fraction with a `px_count_all` relative error ≤ 1 %.
    pub px_within_1pct: f64,
}

impl GtInfoSummary {
    /// The summary of `instances`.
    pub fn of(instances: &[GtInfoInstance]) -> Self {
        let n = instances.len();
        let frac = |k: usize| if n > 0 { k as f64 / n as f64 } else { f64::NAN };
        let mut err: Vec<f64> = instances.iter().map(|i| i.px_count_rel_err()).collect();
        err.sort_by(f64::total_cmp);
        let median = match n {
            0 => f64::NAN,
            _ if n % 2 == 1 => err[n / 2],
            _ => 0.5 * (err[n / 2 - 1] + err[n / 2]),
        };
        Self {
            instances: n,
            bbox_equal: frac(instances.iter().filter(|i| i.bbox_max_diff() == 0).count()),
            bbox_within_1px: frac(instances.iter().filter(|i| i.bbox_max_diff() <= 1).count()),
            px_rel_err_median: median,
            px_rel_err_max: err.last().copied().unwrap_or(f64::NAN),
            px_within_1pct: frac(err.iter().filter(|&&e| e <= 0.01).count()),
        }
    }
}

/// What [`check_gt_info`] measured.
#[derive(Debug, Clone, PartialEq)]
pub struct GtInfoCheck {
    /// The pixel centres rendered with.
    pub pixel_centre: PixelCentre,
    /// Scenes read.
    pub scenes: usize,
    /// Every GT instance, by scene, image and index.
    pub instances: Vec<GtInfoInstance>,
    /// The agreement over `instances`.
    pub summary: GtInfoSummary,
    /// Wall time, seconds.
    pub seconds: f64,
}

/// Renders the full silhouette of every GT instance of `split` ([`full_silhouette`], the
/// image size of `camera.json`, each image's `cam_K`, the `models/` meshes) and compares
/// it with the `bbox_obj` and `px_count_all` of `scene_gt_info.json`; needs no depth
/// images. Calls `progress(done, total)` per image.
pub fn check_gt_info(
    dataset_root: &Path,
    split: &str,
    pixel_centre: PixelCentre,
    progress: &(dyn Fn(usize, usize) + Sync),
) -> Result<GtInfoCheck, SynthError> {
    let start = Instant::now();
    let ds = BopDataset::open(dataset_root)?;
    let (w, h) = (ds.camera().width, ds.camera().height);
    let scenes = ds
        .scenes(split)?
        .iter()
        .map(|&s| ds.read_scene(split, s))
        .collect::<Result<Vec<_>, _>>()?;
    for s in &scenes {
        if s.gt_info.is_empty() && !s.gt.is_empty() {
            return Err(SynthError::Field {
                path: s.dir.join("scene_gt_info.json"),
                field: "(file)".into(),
                expected: "bbox_obj and px_count_all of every GT instance".into(),
                got: "no file or no entry".into(),
            });
        }
    }
    let meshes = load_gt_meshes(&ds, &scenes)?;
    let jobs: Vec<(usize, u32)> = scenes
        .iter()
        .enumerate()
        .flat_map(|(k, s)| s.gt.keys().map(move |&im| (k, im)))
        .collect();
    let total = jobs.len();
    let done = AtomicUsize::new(0);
    let per_image: Vec<Vec<GtInfoInstance>> = jobs
        .par_iter()
        .map(|&(k, im_id)| {
            let scene = &scenes[k];
            let missing = |file: &str, expected: &str, got: String| SynthError::Field {
                path: scene.dir.join(file),
                field: format!("\"{im_id}\""),
                expected: expected.into(),
                got,
            };
            let cam = scene.intrinsics(im_id, w, h).ok_or_else(|| {
                missing(
                    "scene_camera.json",
                    "an entry for every image of scene_gt.json",
                    "none".into(),
                )
            })?;
            let gts = scene.gt.get(&im_id).map(|v| v.as_slice()).unwrap_or(&[]);
            let infos = scene
                .gt_info
                .get(&im_id)
                .map(|v| v.as_slice())
                .unwrap_or(&[]);
            if infos.len() != gts.len() {
                return Err(missing(
                    "scene_gt_info.json",
                    &format!("{} entries, one per GT instance", gts.len()),
                    infos.len().to_string(),
                ));
            }
            let mut out = Vec::with_capacity(gts.len());
            for (g, (e, info)) in gts.iter().zip(infos).enumerate() {
                let mesh = meshes.get(&e.obj_id).ok_or_else(|| SynthError::Model {
                    what: e.obj_id.to_string(),
                    detail: "not loaded".into(),
                })?;
                let pose = ModelToCamera::from_bop_mm(&e.cam_R_m2c, &e.cam_t_m2c);
                out.push(GtInfoInstance {
                    scene_id: scene.scene_id,
                    im_id,
                    gt_idx: g,
                    obj_id: e.obj_id,
                    bop_bbox_obj: info.bbox_obj,
                    bop_px_count_all: info.px_count_all,
                    bop_px_count_visib: info.px_count_visib,
                    ours: full_silhouette(mesh, &pose, &cam, pixel_centre),
                });
            }
            progress(done.fetch_add(1, Ordering::Relaxed) + 1, total);
            Ok(out)
        })
        .collect::<Result<_, SynthError>>()?;
    let instances: Vec<GtInfoInstance> = per_image.into_iter().flatten().collect();
    Ok(GtInfoCheck {
        pixel_centre,
        scenes: scenes.len(),
        summary: GtInfoSummary::of(&instances),
        instances,
        seconds: start.elapsed().as_secs_f64(),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn instance(bop: [i64; 4], ours: [i64; 4], bop_px: u64, our_px: u64) -> GtInfoInstance {
        GtInfoInstance {
            scene_id: 1,
            im_id: 0,
            gt_idx: 0,
            obj_id: 1,
            bop_bbox_obj: bop,
            bop_px_count_all: bop_px,
            bop_px_count_visib: bop_px,
            ours: FullSilhouette {
                bbox_obj: ours,
                px_count_all: our_px,
            },
        }
    }

    #[test]
    fn summary_counts_equal_boxes_and_relative_errors() {
        let v = [
            instance([1, 2, 3, 4], [1, 2, 3, 4], 100, 100),
            instance([1, 2, 3, 4], [2, 2, 3, 5], 100, 101),
            instance([1, 2, 3, 4], [1, 4, 3, 4], 100, 98),
            instance([-5, 2, 3, 4], [-5, 2, 3, 4], 200, 205),
        ];
        let s = GtInfoSummary::of(&v);
        assert_eq!(s.instances, 4);
        assert!((s.bbox_equal - 0.5).abs() < 1e-12);
        assert!((s.bbox_within_1px - 0.75).abs() < 1e-12);
        // Errors 0, 0.01, 0.02, 0.025: median (0.01 + 0.02) / 2, max 0.025, two within 1 %.
        assert!((s.px_rel_err_median - 0.015).abs() < 1e-12);
        assert!((s.px_rel_err_max - 0.025).abs() < 1e-12);
        assert!((s.px_within_1pct - 0.5).abs() < 1e-12);
        let none = GtInfoSummary::of(&[]);
        assert_eq!(none.instances, 0);
        assert!(none.bbox_equal.is_nan() && none.px_rel_err_median.is_nan());
    }

    /// bop_toolkit writes `bbox_obj = [-1; 4]` for an instance without visible pixels
    /// (LM-O test 000002: images 97, 203 and 1117, instance 5, outside the image).
    #[test]
    fn invisible_instances_have_no_box() {
        let mut i = instance([-1; 4], [656, 261, 72, 84], 4473, 4473);
        i.bop_px_count_visib = 0;
        assert_eq!(i.bbox_obj(), [-1; 4]);
        assert_eq!(i.bbox_max_diff(), 0);
        assert_eq!(i.px_count_rel_err(), 0.0);
        let in_image = SceneGtInfoEntry {
            bbox_obj: [600, 261, 39, 84],
            bbox_visib: [-1; 4],
            px_count_all: 3000,
            px_count_valid: 0,
            px_count_visib: 0,
            visib_fract: 0.0,
        };
        let full = FullSilhouette {
            bbox_obj: [600, 261, 72, 84],
            px_count_all: 4473,
        };
        let info = bop_gt_info(in_image.clone(), &full);
        assert_eq!(info.bbox_obj, [-1; 4]);
        assert_eq!(info.px_count_all, 4473);
        let visible = SceneGtInfoEntry {
            px_count_visib: 1500,
            ..in_image
        };
        let info = bop_gt_info(visible, &full);
        assert_eq!(info.bbox_obj, [600, 261, 72, 84]);
        assert!((info.visib_fract - 1500.0 / 4473.0).abs() < 1e-12);
    }
}
