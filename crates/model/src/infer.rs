//! `bipose infer`: the pose of one object in one RGB-D image.
//!
//! Inputs: a colour PNG/JPEG, a 16-bit depth PNG (`depth_mm = value · depth_scale`, the scale
//! from the BOP `camera.json`), the object's region (a mask PNG, non-zero = object, or a box
//! `x,y,w,h` whose pixels with valid depth are all taken as object points), the intrinsics
//! (`camera.json`: `fx, fy, cx, cy, width, height, depth_scale`) and the object (an id of the
//! checkpoint, whose stored model points are used, or a mesh in millimetres).
//! The sample is preprocessed like the training data (`bipose_data::make_sample`), then
//! [`crate::infer`] gives the camera-frame pose. Output ([`InferOutput`]): `R` (row-major), `t` in
//! mm, the quaternion (w, x, y, z), a confidence score and the milliseconds of each stage.
//!
//! The score is `1 / (1 + s/10°)` with `s` the mean angle between the fused candidates and the
//! result ([`confidence`]): 1 when every candidate agrees, ½ at 10° of spread.

use crate::dataset::{preprocess_config, MODEL_SEED};
use crate::inference::infer as network_infer;
use crate::network::{ModelCache, ModelInput};
use crate::plot::{draw_overlay_annotated, save_png, OverlayOptions};
use crate::run_dir::{load_checkpoint, read_json, RunError, RunResult};
use bipose_data::bop::json::CameraJson;
use bipose_data::frame::{load_depth_mm, load_mask, load_rgb};
use bipose_data::Sample;
use bipose_data::{Frame, Mask, MaskRule, ObjectInfo, ObjectModel, SampleOrigin};
use bipose_geom::{CameraIntrinsics, ModelToCamera};
use nalgebra::{Rotation3, UnitQuaternion, Vector3};
use serde::Serialize;
use std::path::PathBuf;
use std::time::Instant;

/// The object region.
#[derive(Debug, Clone, PartialEq)]
pub enum Region {
    /// A mask image (non-zero = object).
    Mask(PathBuf),
    /// A box `[x, y, w, h]`, pixels.
    BBox([i64; 4]),
}

/// What `bipose infer` was asked to do.
#[derive(Debug, Clone)]
pub struct InferOptions {
    /// Run folder or checkpoint folder.
    pub checkpoint: PathBuf,
    /// Colour image.
    pub rgb: PathBuf,
    /// 16-bit depth PNG.
    pub depth: PathBuf,
    /// The object's region.
    pub region: Region,
    /// BOP `camera.json`.
    pub camera: PathBuf,
    /// Object id (class of the network).
    pub object: Option<u32>,
    /// A mesh in mm to use instead of the checkpoint's stored model points.
    pub model: Option<PathBuf>,
    /// Draw the posed model points on the colour image here.
    pub overlay: Option<PathBuf>,
    /// Seed of the scene-point sampling.
    pub seed: u64,
    /// Refine the pose with point-to-plane ICP ([`refine_icp`]).
    pub icp: bool,
}

/// Milliseconds per stage.
#[derive(Debug, Clone, Copy, Serialize, PartialEq)]
pub struct StageMs {
    /// Reading the images.
    pub load: f64,
    /// Crop, points, normals.
    pub preprocess: f64,
    /// The model-side cache (once per object).
    pub model_cache: f64,
    /// The network forward pass.
    pub network: f64,
    /// Candidates and fusion.
    pub pose: f64,
    /// ICP refinement (0 without `--icp`).
    pub icp: f64,
    /// Everything.
    pub total: f64,
}

/// The printed result.
#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct InferOutput {
    /// Object id.
    pub obj_id: u32,
    /// Rotation, row-major 3×3 (model → camera).
    #[serde(rename = "R")]
    pub r: [f64; 9],
    /// Translation, mm.
    pub t_mm: [f64; 3],
    /// The rotation as a unit quaternion (w, x, y, z).
    pub quaternion_wxyz: [f64; 4],
    /// Confidence in (0, 1] ([`confidence`]).
    pub score: f64,
    /// Candidates per branch (regression, scene→model, model→scene).
    pub candidates: [usize; 3],
    /// Milliseconds per stage.
    pub ms: StageMs,
    /// The overlay written, if any.
    pub overlay: Option<PathBuf>,
}

/// Point-to-plane ICP refinement (`bipose_pose::icp_point_to_plane`) of a camera-frame pose
/// against the sample's scene points (centroid added back), with the object's model points and
/// normals: a coarse pass with correspondences up to `0.2·diameter`, then a fine one up to
/// `0.05·diameter`. A pass that fails, or that moves the translation by more than half a
/// diameter, is dropped (the previous pose is kept).
///
/// # Shapes
/// `sample.scene_points [N, 3]`, `model.points [M, 3]`, `model.normals [M, 3]`.
pub fn refine_icp(pose: &ModelToCamera, sample: &Sample, model: &ObjectModel) -> ModelToCamera {
    let v = |a: &ndarray::Array2<f32>| -> Vec<Vector3<f64>> {
        a.outer_iter()
            .map(|r| Vector3::new(r[0] as f64, r[1] as f64, r[2] as f64))
            .collect()
    };
    let (mp, mn) = (v(&model.points), v(&model.normals));
    let scene: Vec<Vector3<f64>> = v(&sample.scene_points)
        .into_iter()
        .map(|p| p + sample.centroid)
        .collect();
    let d = model.diameter.max(1e-3);
    let mut cur = *pose;
    for k in [0.2, 0.05] {
        let params = bipose_pose::IcpParams {
            max_iterations: 30,
            max_correspondence_dist: k * d,
            convergence: 1e-7,
        };
        if let Ok(out) = bipose_pose::icp_point_to_plane(&mp, &mn, &scene, &cur, &params) {
            if out.pose.is_finite() && (out.pose.cam_t_model - cur.cam_t_model).norm() < 0.5 * d {
                cur = out.pose;
            }
        }
    }
    cur
}

/// The confidence score from the candidates' spread (degrees): `1 / (1 + spread/10)`.
pub fn confidence(spread_deg: f64) -> f64 {
    if spread_deg.is_finite() {
        1.0 / (1.0 + spread_deg.max(0.0) / 10.0)
    } else {
        0.0
    }
}

/// Parses `x,y,w,h`.
pub fn parse_bbox(s: &str) -> RunResult<[i64; 4]> {
    let v: Vec<i64> = s
        .split(',')
        .map(|p| p.trim().parse::<i64>())
        .collect::<Result<_, _>>()
        .map_err(|e| RunError::Input {
            what: "--bbox".into(),
            detail: format!("`{s}`: {e} (expected x,y,w,h in pixels)"),
        })?;
    match v.as_slice() {
        [x, y, w, h] if *w > 0 && *h > 0 && *x >= 0 && *y >= 0 => Ok([*x, *y, *w, *h]),
        _ => Err(RunError::Input {
            what: "--bbox".into(),
            detail: format!("`{s}`: expected x,y,w,h with x, y ≥ 0 and w, h > 0"),
        }),
    }
}

fn bbox_mask(b: [i64; 4], w: u32, h: u32) -> Mask {
    let mut m = Mask::empty(w, h);
    for v in b[1].max(0)..(b[1] + b[3]).min(h as i64) {
        for u in b[0].max(0)..(b[0] + b[2]).min(w as i64) {
            m.pixels[(v * w as i64 + u) as usize] = true;
        }
    }
    m
}

/// Runs inference on one image; see the module doc.
pub fn run(opts: &InferOptions) -> RunResult<InferOutput> {
    let t_all = Instant::now();
    let ck = load_checkpoint(&opts.checkpoint)?;
    let net = &ck.loaded.net;
    let store = &ck.loaded.store;
    let obj_id = match opts.object {
        Some(o) => o,
        None if net.cfg.object_ids.len() == 1 => net.cfg.object_ids[0],
        None => {
            return Err(RunError::Input {
                what: "--object".into(),
                detail: format!(
                    "the checkpoint has several objects {:?}: say which one",
                    net.cfg.object_ids
                ),
            });
        }
    };
    if net.cfg.class_of(obj_id).is_err() {
        return Err(RunError::UnknownObject {
            obj_id,
            available: net.cfg.object_ids.clone(),
        });
    }
    let model: ObjectModel = match &opts.model {
        Some(p) => {
            let mesh = bipose_data::mesh::load_mesh(p, 0.001)?;
            let d = mesh.diameter();
            bipose_data::object_model::build_object_model(
                obj_id,
                &mesh,
                net.cfg.n_points,
                MODEL_SEED,
                d,
                false,
            )?
        }
        None => ck.object(obj_id)?.clone(),
    };
    let t0 = Instant::now();
    let cam: CameraJson = read_json(&opts.camera)?;
    let rgb = load_rgb(&opts.rgb)?;
    let (depth, w, h) = load_depth_mm(&opts.depth, cam.depth_scale)?;
    if (w, h) != rgb.dimensions() {
        return Err(RunError::Input {
            what: "--depth".into(),
            detail: format!(
                "{}: {w}×{h}, the colour image is {}×{}",
                opts.depth.display(),
                rgb.width(),
                rgb.height()
            ),
        });
    }
    let camera = CameraIntrinsics {
        fx: cam.fx,
        fy: cam.fy,
        cx: cam.cx,
        cy: cam.cy,
        width: w,
        height: h,
    };
    let frame = Frame::new(rgb, depth, camera)?;
    let (mask, bbox) = match &opts.region {
        Region::Mask(p) => {
            let m = load_mask(p, MaskRule::NonZero)?;
            if (m.width, m.height) != (w, h) {
                return Err(RunError::Input {
                    what: "--mask".into(),
                    detail: format!(
                        "{}: {}×{}, the image is {w}×{h}",
                        p.display(),
                        m.width,
                        m.height
                    ),
                });
            }
            (m, None)
        }
        Region::BBox(b) => (bbox_mask(*b, w, h), Some(*b)),
    };
    let load_ms = t0.elapsed().as_secs_f64() * 1e3;
    let t1 = Instant::now();
    let info = ObjectInfo {
        obj_id,
        diameter: model.diameter,
        symmetric: model.symmetric,
        bbox,
        origin: SampleOrigin {
            scene_id: 0,
            im_id: 0,
            gt_idx: 0,
        },
    };
    let pre = preprocess_config(net.cfg.n_points, net.cfg.crop_size);
    let sample = bipose_data::make_sample(
        &frame,
        &mask,
        None,
        &info,
        &pre,
        &mut bipose_tensor::seeded_rng(opts.seed),
    )
    .map_err(|e| match e {
        bipose_data::DataError::EmptyMask { what: _, detail } => RunError::Input {
            what: "crop".into(),
            detail: format!("no valid depth inside the object region ({detail})"),
        },
        other => other.into(),
    })?;
    let pre_ms = t1.elapsed().as_secs_f64() * 1e3;
    let t2 = Instant::now();
    let cache = ModelCache::build(
        net,
        store,
        obj_id,
        &ModelInput::from_object(&net.cfg, &model)?,
    )?;
    let cache_ms = t2.elapsed().as_secs_f64() * 1e3;
    let inf = network_infer(net, store, &sample, &model, &cache)?;
    let t_icp = Instant::now();
    let pose = if opts.icp || net.cfg.pose.icp {
        refine_icp(&inf.pose, &sample, &model)
    } else {
        inf.pose
    };
    let icp_ms = t_icp.elapsed().as_secs_f64() * 1e3;
    let (r, t) = pose.to_bop_mm();
    let q = UnitQuaternion::from_rotation_matrix(&Rotation3::from_matrix(&pose.cam_r_model));
    let overlay = match &opts.overlay {
        Some(p) => {
            let pts: Vec<Vector3<f64>> = model
                .points
                .outer_iter()
                .map(|r| Vector3::new(r[0] as f64, r[1] as f64, r[2] as f64))
                .collect();
            let opts = OverlayOptions {
                obj_id: Some(obj_id),
                score: Some(confidence(inf.pose_step.spread_deg)),
                axes: true,
                ..OverlayOptions::default()
            };
            let (img, _) = draw_overlay_annotated(&frame.rgb, &frame.camera, &pose, &pts, &opts);
            save_png(p, &img)?;
            Some(p.clone())
        }
        None => None,
    };
    Ok(InferOutput {
        obj_id,
        r,
        t_mm: t,
        quaternion_wxyz: [q.w, q.i, q.j, q.k],
        score: confidence(inf.pose_step.spread_deg),
        candidates: inf.pose_step.num_candidates,
        ms: StageMs {
            load: load_ms,
            preprocess: pre_ms,
            model_cache: cache_ms,
            network: inf.timings.network_ms,
            pose: inf.timings.pose_ms,
            icp: icp_ms,
            total: t_all.elapsed().as_secs_f64() * 1e3,
        },
        overlay,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn bbox_parsing_checks_every_field() {
        assert_eq!(parse_bbox("1, 2,30,40").unwrap(), [1, 2, 30, 40]);
        for bad in ["1,2,3", "a,b,c,d", "1,2,0,4", "-1,2,3,4"] {
            assert!(
                parse_bbox(bad).unwrap_err().to_string().contains("--bbox"),
                "{bad}"
            );
        }
        let m = bbox_mask([2, 1, 3, 2], 8, 4);
        assert_eq!(m.count(), 6);
        assert!(m.get(2, 1) && m.get(4, 2) && !m.get(5, 2));
    }

    #[test]
    fn confidence_falls_with_spread() {
        assert!((confidence(0.0) - 1.0).abs() < 1e-12);
        assert!((confidence(10.0) - 0.5).abs() < 1e-12);
        assert!(confidence(f64::NAN).abs() < 1e-12);
    }
}
