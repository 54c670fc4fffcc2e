//! Masks and `scene_gt_info` for a BOP dataset that has RGB-D frames, GT
//! poses and models but no masks (`bipose masks --dataset <dir>`).
//!
//! # Maths (bop_toolkit `visibility.estimate_visib_mask_gt`, mode `bop19`)
//! Each GT instance is rendered alone at its pose with the image's `cam_K`,
//! giving the model depth `d_m` (mm, 0 where the object does not project).
//! With the measured depth `d_t = png · depth_scale` (mm) and the tolerance
//! `δ = 15 mm`, a pixel is visible when `d_m > 0` and (`d_m − d_t ≤ δ` or
//! `d_t = 0`): missing measurements count as visible, and the object is
//! hidden only where the measured surface is more than δ in front of it.
//! `px_count_all = #{d_m > 0}`, `px_count_valid = #{d_m > 0 ∧ d_t > 0}`,
//! `px_count_visib = #visible`, `visib_fract = px_count_visib / px_count_all`;
//! the boxes follow [`crate::frame::mask_bbox`].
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

use bipose_geom::CameraIntrinsics;
use rayon::prelude::*;

use bipose_data::bop::json::SceneGtInfoEntry;
use bipose_data::bop::BopDataset;
use bipose_data::frame::load_depth_mm;
use bipose_data::mesh::{load_mesh, Mesh};

use crate::error::SynthError;
use crate::frame::gt_info;
use crate::io::{create_dir, write_id_map, write_mask_png};
use crate::raster::{rasterize_mesh, FrameBuffer};

/// The BOP visibility tolerance for LM, LM-O, YCB-V and most datasets, mm.
pub const VISIB_DELTA_MM: f64 = 15.0;

/// Near plane used when rendering GT poses, metres.
const NEAR_M: f64 = 0.01;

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

/// Renders `mesh` alone at `pose`; returns its depth in mm (0 outside).
///
/// # Shapes
/// → `[H·W]` for the camera's `H × W`.
pub fn render_depth_mm(
    mesh: &Mesh,
    pose: &bipose_geom::ModelToCamera,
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
/// `split` under `dataset_root` with the BOP rule (δ = 15 mm), calling
/// `progress(done, total)` per image.
pub fn compute_masks(
    dataset_root: &Path,
    split: &str,
    progress: &(dyn Fn(usize, usize) + Sync),
) -> Result<MaskReport, SynthError> {
    compute_masks_with(dataset_root, split, VISIB_DELTA_MM, progress)
}

/// [`compute_masks`] with an explicit tolerance `delta_mm` (5 mm for ITODD and PBR images).
pub fn compute_masks_with(
    dataset_root: &Path,
    split: &str,
    delta_mm: f64,
    progress: &(dyn Fn(usize, usize) + Sync),
) -> Result<MaskReport, SynthError> {
    let start = Instant::now();
    if !(delta_mm.is_finite() && delta_mm >= 0.0) {
        return Err(SynthError::config("delta_mm", ">= 0", delta_mm.to_string()));
    }
    let ds = BopDataset::open(dataset_root)?;
    let scene_ids = ds.scenes(split)?;
    let scenes = scene_ids
        .iter()
        .map(|&s| ds.read_scene(split, s))
        .collect::<Result<Vec<_>, _>>()?;
    let mut meshes: BTreeMap<u32, Mesh> = BTreeMap::new();
    for scene in &scenes {
        for e in scene.gt.values().flatten() {
            if let std::collections::btree_map::Entry::Vacant(slot) = meshes.entry(e.obj_id) {
                slot.insert(load_mesh(&ds.model_path(e.obj_id), 0.001)?);
            }
        }
    }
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
            let mut fb = FrameBuffer::new(w as usize, h as usize);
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
                let pose = bipose_geom::ModelToCamera::from_bop_mm(&e.cam_R_m2c, &e.cam_t_m2c);
                let d_model = render_depth_mm(mesh, &pose, &cam, &mut fb);
                let mask_all: Vec<bool> = d_model.iter().map(|&d| d > 0.0).collect();
                let mask_visib = visible_mask(&d_model, &d_test, delta_mm);
                let name = format!("{im_id:06}_{g:06}.png");
                write_mask_png(&scene.dir.join("mask_visib").join(&name), w, h, &mask_visib)?;
                write_mask_png(&scene.dir.join("mask").join(&name), w, h, &mask_all)?;
                infos.push(gt_info(&mask_all, &mask_visib, &depth_u16, w as usize));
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
