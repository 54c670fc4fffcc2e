//! `bipose infer`: the pose of one object in one RGB-D image.
//!
//! Inputs: a colour PNG/JPEG, a 16-bit depth PNG (`depth_mm = value · depth_scale`, the scale
//! from the BOP `camera.json`), the object's region (a mask PNG, non-zero = object, or a box
//! `x,y,w,h` whose pixels with valid depth are all taken as object points), the intrinsics
//! (`camera.json`: `fx, fy, cx, cy, width, height, depth_scale`) and the object (an id of the
//! checkpoint, whose stored model points are used, or a mesh in millimetres).
//! The sample is preprocessed like the training data (`bipose_data::make_sample`), then
//! [`crate::infer()`] gives the camera-frame pose. Output ([`InferOutput`]): `R` (row-major), `t` in
//! mm, the quaternion (w, x, y, z), a confidence score and the milliseconds of each stage
//! (reading the checkpoint, loading the mesh, reading the images, preprocessing, the model cache,
//! the network, the pose step, ICP; `total` is their sum plus the overlay).
//!
//! Or, instead of the files, one instance of a dataset (`--dataset NAME --root DIR --instance
//! SCENE/IMAGE` with `--object`), read through the front door ([`crate::dataset::open_real`]) in
//! any layout, with the layout's mask (or `--masks`); then the GT is known, and the output also
//! gives the rotation and translation errors against it.
//!
//! The score is `1 / (1 + s/10°)` with `s` the mean angle between the fused candidates and the
//! result ([`bipose_model::estimate::confidence`]): 1 when every candidate agrees, ½ at 10° of
//! spread.

use crate::dataset::{preprocess_config, MODEL_SEED};
use crate::error::{AppError, AppResult};
use crate::plot::{draw_overlay_annotated, save_png, OverlayOptions};
use crate::run_dir::{load_checkpoint, LoadedCheckpoint};
use bipose_data::bop::json::CameraJson;
use bipose_data::frame::{load_depth_mm, load_mask, load_rgb};
use bipose_data::{Frame, Mask, MaskRule, ObjectInfo, ObjectModel, Sample, SampleOrigin};
use bipose_geom::{CameraIntrinsics, ModelToCamera};
use bipose_model::estimate::Estimator;
use bipose_model::network::{ModelCache, ModelInput};
use nalgebra::{Rotation3, UnitQuaternion, Vector3};
use serde::Serialize;
use std::path::{Path, PathBuf};
use std::time::Instant;

/// The object region.
#[derive(Debug, Clone, PartialEq)]
pub enum Region {
    /// A mask image (non-zero = object).
    Mask(PathBuf),
    /// A box `[x, y, w, h]`, pixels.
    BBox([i64; 4]),
}

/// Where the RGB-D frame and the object's region come from.
#[derive(Debug, Clone)]
pub enum InferInput {
    /// Files.
    Files {
        /// Colour image.
        rgb: PathBuf,
        /// 16-bit depth PNG.
        depth: PathBuf,
        /// The object's region.
        region: Region,
        /// BOP `camera.json`.
        camera: PathBuf,
    },
    /// One instance of a dataset (the object is `--object`).
    Dataset {
        /// The dataset root (any layout).
        root: PathBuf,
        /// The dataset's name (`linemod`, `occ-linemod`, `ycbv`, ...), `None` = the folder's.
        name: Option<String>,
        /// `(scene_id, im_id)` as results files name them.
        image: (u32, u32),
        /// Predicted masks instead of the layout's.
        masks: Option<std::sync::Arc<dyn crate::masks::MaskProvider>>,
    },
}

/// What `bipose infer` was asked to do.
#[derive(Debug, Clone)]
pub struct InferOptions {
    /// Run folder or checkpoint folder.
    pub checkpoint: PathBuf,
    /// The frame and the object's region.
    pub input: InferInput,
    /// Object id (class of the network).
    pub object: Option<u32>,
    /// A mesh in mm to use instead of the checkpoint's stored model points (and, sampled with
    /// `pose.icp_points` points, by the fine ICP stage).
    pub model: Option<PathBuf>,
    /// Draw the posed model points on the colour image here.
    pub overlay: Option<PathBuf>,
    /// Seed of the scene-point sampling.
    pub seed: u64,
    /// Refine the pose with point-to-plane ICP ([`bipose_model::estimate::register`]):
    /// `Some(true)` / `Some(false)` turn it on / off, `None` keeps the checkpoint's `pose.icp`.
    pub icp: Option<bool>,
}

/// Milliseconds per stage.
#[derive(Debug, Clone, Copy, Serialize, PartialEq)]
pub struct StageMs {
    /// Reading the checkpoint (weights, config, stored model points).
    pub checkpoint: f64,
    /// Loading the object's mesh (`--model`, or the dataset's mesh for the fine ICP stage) and
    /// sampling its model points (0 when the checkpoint's stored points are used alone).
    pub mesh: f64,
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
    /// Confidence in (0, 1] ([`bipose_model::estimate::confidence`]).
    pub score: f64,
    /// Candidates per branch (regression, scene→model, model→scene).
    pub candidates: [usize; 3],
    /// Scene points of the last ICP stage: 0 without ICP, `pose.icp_points` when its fine stage
    /// ran (it needs `--model`, the mesh), else the network's N.
    pub icp_points: usize,
    /// Milliseconds per stage.
    pub ms: StageMs,
    /// The overlay written, if any.
    pub overlay: Option<PathBuf>,
    /// Against the GT, when the input is a dataset instance.
    pub gt_error: Option<GtError>,
}

/// The errors of an estimate against the GT pose.
#[derive(Debug, Clone, Copy, Serialize, PartialEq)]
pub struct GtError {
    /// Rotation error, degrees.
    pub re_deg: f64,
    /// Translation error, mm.
    pub te_mm: f64,
}

/// Parses `x,y,w,h`.
pub fn parse_bbox(s: &str) -> AppResult<[i64; 4]> {
    let v: Vec<i64> = s
        .split(',')
        .map(|p| p.trim().parse::<i64>())
        .collect::<Result<_, _>>()
        .map_err(|e| AppError::Input {
            what: "--bbox".into(),
            detail: format!("`{s}`: {e} (expected x,y,w,h in pixels)"),
        })?;
    match v.as_slice() {
        [x, y, w, h] if *w > 0 && *h > 0 && *x >= 0 && *y >= 0 => Ok([*x, *y, *w, *h]),
        _ => Err(AppError::Input {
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
pub fn run(opts: &InferOptions) -> AppResult<InferOutput> {
    let t_all = Instant::now();
    let ck = load_checkpoint(&opts.checkpoint)?;
    let checkpoint_ms = t_all.elapsed().as_secs_f64() * 1e3;
    let net = &ck.net;
    let store = &ck.store;
    let obj_id = infer_object(opts, &ck)?;
    let t_mesh = Instant::now();
    let (model, fine_model) = object_models(opts, &ck, obj_id)?;
    let mesh_ms = t_mesh.elapsed().as_secs_f64() * 1e3;
    let t0 = Instant::now();
    let (frame, mask, bbox, gt) = load_input(&opts.input, obj_id)?;
    let load_ms = t0.elapsed().as_secs_f64() * 1e3;
    let t1 = Instant::now();
    let (sample, fine_sample) = infer_samples(
        opts,
        &ck,
        (&frame, &mask, bbox),
        obj_id,
        &model,
        fine_model.as_ref(),
    )?;
    let pre_ms = t1.elapsed().as_secs_f64() * 1e3;
    let t2 = Instant::now();
    let cache = ModelCache::build(
        net,
        store,
        obj_id,
        &ModelInput::from_object(&net.cfg, &model)?,
    )?;
    let cache_ms = t2.elapsed().as_secs_f64() * 1e3;
    let use_icp = opts.icp.unwrap_or(net.cfg.pose.icp);
    let est = Estimator {
        net,
        store,
        register: use_icp,
    }
    .estimate(
        &sample,
        &model,
        &cache,
        fine_sample.as_ref().zip(fine_model.as_ref()),
    )?;
    let inf = &est.network;
    let pose = est.pose();
    let icp_points = match (use_icp, &fine_sample) {
        (false, _) => 0,
        (true, Some(s)) => s.scene_points.nrows(),
        (true, None) => sample.scene_points.nrows(),
    };
    let icp_ms = est.refine_ms;
    let (r, t) = pose.to_bop_mm();
    let q = UnitQuaternion::from_rotation_matrix(&Rotation3::from_matrix(&pose.cam_r_model));
    let overlay = match &opts.overlay {
        Some(p) => {
            write_overlay(p, &frame, &model, obj_id, est.score, &pose)?;
            Some(p.clone())
        }
        None => None,
    };
    Ok(InferOutput {
        obj_id,
        r,
        t_mm: t,
        quaternion_wxyz: [q.w, q.i, q.j, q.k],
        score: est.score,
        candidates: inf.pose_step.num_candidates,
        icp_points,
        ms: StageMs {
            checkpoint: checkpoint_ms,
            mesh: mesh_ms,
            load: load_ms,
            preprocess: pre_ms,
            model_cache: cache_ms,
            network: inf.timings.network_ms,
            pose: inf.timings.pose_ms,
            icp: icp_ms,
            total: t_all.elapsed().as_secs_f64() * 1e3,
        },
        overlay,
        gt_error: gt.map(|g| GtError {
            re_deg: bipose_geom::rotation::rotation_error_deg(&pose.cam_r_model, &g.cam_r_model),
            te_mm: (pose.cam_t_model - g.cam_t_model).norm() * 1000.0,
        }),
    })
}

/// The object to estimate: `--object`, or the checkpoint's only object; checked against the
/// checkpoint and, for a dataset instance, against the dataset's object.
fn infer_object(opts: &InferOptions, ck: &LoadedCheckpoint) -> AppResult<u32> {
    let net = &ck.net;
    let obj_id = match opts.object {
        Some(o) => o,
        None if net.cfg.object_ids.len() == 1 => net.cfg.object_ids[0],
        None => {
            return Err(AppError::Input {
                what: "--object".into(),
                detail: format!(
                    "the checkpoint {} has several objects {:?}: say which one with --object ID",
                    opts.checkpoint.display(),
                    net.cfg.object_ids
                ),
            });
        }
    };
    if net.cfg.class_of(obj_id).is_err() {
        return Err(AppError::UnknownObject {
            obj_id,
            available: net.cfg.object_ids.clone(),
        });
    }
    if let InferInput::Dataset { root, name, .. } = &opts.input {
        crate::dataset::check_dataset_object(ck, &open_dataset(root, name)?, obj_id)?;
    }
    Ok(obj_id)
}

/// The object model the network sees and the fine ICP stage's denser one (`pose.icp_points`,
/// when non-zero): sampled from `--model`'s mesh (checked against the checkpoint), else the
/// checkpoint's stored points with, for a dataset instance, the dataset's mesh for the fine stage.
fn object_models(
    opts: &InferOptions,
    ck: &LoadedCheckpoint,
    obj_id: u32,
) -> AppResult<(ObjectModel, Option<ObjectModel>)> {
    let net = &ck.net;
    let icp_points = net.cfg.pose.icp_points;
    Ok(match &opts.model {
        Some(p) => {
            let mesh = bipose_data::mesh::load_mesh(p, 0.001)?;
            let d = mesh.diameter();
            crate::run_dir::check_checkpoint_object(
                ck,
                obj_id,
                &format!("the mesh {}", p.display()),
                None,
                d,
            )?;
            let build = |n| {
                bipose_data::object_model::build_object_model(
                    obj_id, &mesh, n, MODEL_SEED, d, false,
                )
            };
            let fine = match icp_points {
                0 => None,
                n => Some(build(n)?),
            };
            (build(net.cfg.n_points)?, fine)
        }
        None => {
            // With a dataset instance, the fine ICP stage samples the dataset's mesh as `eval`
            // does, so both commands run the same pipeline; with files, the stored points.
            let fine = match (&opts.input, icp_points) {
                (InferInput::Dataset { root, name, .. }, n) if n > 0 => {
                    Some(open_dataset(root, name)?.object_model(obj_id, n, MODEL_SEED)?)
                }
                _ => None,
            };
            (crate::run_dir::checkpoint_object(ck, obj_id)?.clone(), fine)
        }
    })
}

/// The network's sample of the frame's object region and, with a fine model, the fine ICP
/// stage's denser one (both from the one `--seed` generator, network sample first).
fn infer_samples(
    opts: &InferOptions,
    ck: &LoadedCheckpoint,
    (frame, mask, bbox): (&Frame, &Mask, Option<[i64; 4]>),
    obj_id: u32,
    model: &ObjectModel,
    fine_model: Option<&ObjectModel>,
) -> AppResult<(Sample, Option<Sample>)> {
    let net = &ck.net;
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
    let mut rng = bipose_tensor::seeded_rng(opts.seed);
    let mut sample_with = |n: usize| {
        let mut pre = preprocess_config(n, net.cfg.crop_size);
        pre.depth_filter = net.cfg.depth_filter;
        bipose_data::make_sample(frame, mask, None, &info, &pre, &mut rng).map_err(|e| match e {
            bipose_data::DataError::EmptyMask { what: _, detail } => AppError::Input {
                what: "crop".into(),
                detail: format!("no valid depth inside the object region ({detail})"),
            },
            other => other.into(),
        })
    };
    let sample = sample_with(net.cfg.n_points)?;
    let fine_sample = match fine_model {
        Some(m) => Some(sample_with(m.points.nrows())?),
        None => None,
    };
    Ok((sample, fine_sample))
}

/// Writes `--overlay`: the model's points at the estimated pose over the colour image, with the
/// object id, the score and the axes.
fn write_overlay(
    path: &Path,
    frame: &Frame,
    model: &ObjectModel,
    obj_id: u32,
    score: f64,
    pose: &ModelToCamera,
) -> AppResult<()> {
    let pts: Vec<Vector3<f64>> = model
        .points
        .outer_iter()
        .map(|r| Vector3::new(r[0] as f64, r[1] as f64, r[2] as f64))
        .collect();
    let opts = OverlayOptions {
        obj_id: Some(obj_id),
        score: Some(score),
        axes: true,
        ..OverlayOptions::default()
    };
    let (img, _) = draw_overlay_annotated(&frame.rgb, &frame.camera, pose, &pts, &opts)?;
    save_png(path, &img)
}

/// The frame, the object's mask, the crop box (for `--bbox`) and the GT pose (a dataset
/// instance) of an input.
/// The frame, the mask, the crop box and the GT pose of an input.
type Loaded = (Frame, Mask, Option<[i64; 4]>, Option<ModelToCamera>);

/// The dataset of an `--dataset … --root …` input, through the front door.
fn open_dataset(root: &Path, name: &Option<String>) -> AppResult<bipose_data::DatasetSource> {
    crate::dataset::open_real(
        root,
        &crate::dataset::OpenOptions {
            name: name.clone(),
            ..Default::default()
        },
    )
}

/// What `--camera` takes, for the error messages.
const CAMERA_LAYOUT: &str = "a camera.json: one JSON object {\"fx\", \"fy\", \"cx\", \"cy\", \"width\", \"height\", \"depth_scale\"} (a BOP dataset's root camera.json)";

/// Reads `--camera`: a BOP root `camera.json`. The errors name the file and the layout expected,
/// and tell apart the two files often given instead: a BOP `scene_camera.json` (per-image
/// `cam_K`) and a binary file such as a YCB-Video `-meta.mat`.
pub fn read_camera_json(path: &Path) -> AppResult<CameraJson> {
    let bad = |detail: String| AppError::Input {
        what: "--camera".into(),
        detail: format!("{}: {detail}", path.display()),
    };
    let bytes = std::fs::read(path).map_err(|e| AppError::Io {
        path: path.to_path_buf(),
        source: e,
    })?;
    let Ok(text) = std::str::from_utf8(&bytes) else {
        let kind = if bytes.starts_with(b"MATLAB") {
            "a MATLAB .mat file"
        } else {
            "a binary file"
        };
        return Err(bad(format!(
            "{kind}, not a JSON camera file; --camera takes {CAMERA_LAYOUT}. \
             A YCB-Video -meta.mat frame is read with `--dataset ycbv --root DIR --instance VIDEO/FRAME`"
        )));
    };
    let value: serde_json::Value = serde_json::from_str(text)
        .map_err(|e| bad(format!("not JSON ({e}); --camera takes {CAMERA_LAYOUT}")))?;
    if looks_like_scene_camera(&value) {
        return Err(bad(format!(
            "this is a BOP scene_camera.json (per-image cam_K keyed by image id), a different file; \
             --camera takes {CAMERA_LAYOUT}. To read an image of a BOP scene with its own cam_K, use \
             `--dataset bop:DIR --instance SCENE/IMAGE`"
        )));
    }
    serde_json::from_value(value).map_err(|e| bad(format!("{e}; --camera takes {CAMERA_LAYOUT}")))
}

/// A JSON object whose keys are image ids and whose entries hold `cam_K`: BOP's
/// `scene_camera.json`.
fn looks_like_scene_camera(v: &serde_json::Value) -> bool {
    let Some(map) = v.as_object() else {
        return false;
    };
    !map.is_empty()
        && map.iter().all(|(k, e)| {
            k.parse::<u64>().is_ok() && e.as_object().is_some_and(|o| o.contains_key("cam_K"))
        })
}

fn load_input(input: &InferInput, obj_id: u32) -> AppResult<Loaded> {
    match input {
        InferInput::Files {
            rgb,
            depth,
            region,
            camera,
        } => {
            let cam = read_camera_json(camera)?;
            let rgb_img = load_rgb(rgb)?;
            let (depth_mm, w, h) = load_depth_mm(depth, cam.depth_scale)?;
            if (w, h) != rgb_img.dimensions() {
                return Err(AppError::Input {
                    what: "--depth".into(),
                    detail: format!(
                        "{}: {w}×{h}, the colour image is {}×{}",
                        depth.display(),
                        rgb_img.width(),
                        rgb_img.height()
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
            let frame = Frame::new(rgb_img, depth_mm, camera)?;
            let (mask, bbox) = match region {
                Region::Mask(p) => {
                    let m = load_mask(p, MaskRule::NonZero)?;
                    if (m.width, m.height) != (w, h) {
                        return Err(AppError::Input {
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
            Ok((frame, mask, bbox, None))
        }
        InferInput::Dataset {
            root,
            name,
            image,
            masks,
        } => {
            let src = open_dataset(root, name)?;
            let id = src.find_instance(image.0, image.1, obj_id)?;
            let raw = src.load_instance(&id)?;
            let mask = match masks {
                None => raw.mask,
                Some(p) => {
                    let key = bipose_data::InstanceRef {
                        scene_id: image.0,
                        im_id: image.1,
                        gt_idx: 0,
                        obj_id,
                    };
                    p.mask(&key, raw.frame.width, raw.frame.height)?
                        .ok_or_else(|| AppError::Input {
                            what: "--masks".into(),
                            detail: format!(
                                "{} has no detection of object {obj_id} in scene {} image {}",
                                p.describe(),
                                image.0,
                                image.1
                            ),
                        })?
                }
            };
            Ok((raw.frame, mask, raw.info.bbox, raw.gt))
        }
    }
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;
    use bipose_data::Sample;
    use bipose_geom::ModelToCamera;
    use bipose_model::estimate::confidence;
    use bipose_pose::refine::start_rotations as icp_start_rotations;
    use nalgebra::Matrix3;

    /// The registration of `start` as eval and infer run it.
    fn refine_icp_multi(
        start: &ModelToCamera,
        s: &Sample,
        obj: &ObjectModel,
        fine: Option<(&Sample, &ObjectModel)>,
        pc: &bipose_model::config::PoseConfig,
    ) -> ModelToCamera {
        bipose_model::estimate::register(pc, start, s, obj, fine)
            .unwrap()
            .pose
    }

    /// An L of two boxes (no symmetry): `n` surface points with outward normals, centred.
    fn l_shape(n: usize) -> (Vec<Vector3<f64>>, Vec<Vector3<f64>>) {
        use rand::Rng;
        let boxes: [([f64; 3], [f64; 3]); 2] = [
            ([0.0, 0.0, 0.0], [0.12, 0.03, 0.03]),
            ([0.0, 0.03, 0.0], [0.03, 0.08, 0.03]),
        ];
        let mut rng = bipose_tensor::seeded_rng(7);
        let (mut p, mut nr) = (Vec::new(), Vec::new());
        while p.len() < n {
            let (lo, hi) = boxes[rng.random_range(0..2)];
            let axis = rng.random_range(0..3);
            let side = rng.random_range(0..2);
            let mut q: Vector3<f64> = Vector3::zeros();
            for c in 0..3 {
                q[c] = rng.random_range(lo[c]..hi[c]);
            }
            q[axis] = if side == 0 { lo[axis] } else { hi[axis] };
            // Drop the faces where the two boxes touch.
            if axis == 1 && (q[1] - 0.03).abs() < 1e-9 && q[0] < 0.03 {
                continue;
            }
            let mut nn: Vector3<f64> = Vector3::zeros();
            nn[axis] = if side == 0 { -1.0 } else { 1.0 };
            p.push(q);
            nr.push(nn);
        }
        let c = p.iter().fold(Vector3::zeros(), |a, b| a + b) / n as f64;
        (p.into_iter().map(|q| q - c).collect(), nr)
    }

    #[test]
    fn multi_start_icp_recovers_a_pose_single_start_icp_cannot() {
        let (mp, mn) = l_shape(500);
        let grey = vec![[0.5f32; 3]; mp.len()];
        let obj = object(&mp, &mn, &grey);
        let gt = bipose_model::synthetic::pose([0.4, -0.3, 0.9], [0.02, -0.01, 0.6]);
        // The scene: 400 of the model's own points, posed (so the model origin is exact).
        let s = posed_sample(&mp[..400], &mn[..400], &grey[..400], &gt);
        let err = |p: &ModelToCamera| {
            bipose_geom::rotation::rotation_error_deg(&p.cam_r_model, &gt.cam_r_model)
        };
        // 120° off about a skew axis, translation right.
        let off = bipose_geom::rotation::axis_angle(&Vector3::new(1.0, 2.0, 0.5).normalize(), 2.1);
        let start = ModelToCamera::new(gt.cam_r_model * off, gt.cam_t_model);
        let mut pc = bipose_model::config::ModelConfig::tiny().pose;
        let one = refine_icp_multi(&start, &s, &obj, None, &pc);
        assert!(
            err(&one) > 10.0,
            "one start already succeeds ({:.1}°)",
            err(&one)
        );
        pc.icp_starts = 64;
        let many = refine_icp_multi(&start, &s, &obj, None, &pc);
        assert!(err(&many) < 1.0, "64 starts: {:.2}°", err(&many));
        assert!((many.cam_t_model - gt.cam_t_model).norm() < 1e-3);
        // Without the network's pose, from the centroid.
        pc.icp_init = bipose_model::config::IcpInit::Centroid;
        let c = refine_icp_multi(&start, &s, &obj, None, &pc);
        assert!(err(&c) < 1.0, "centroid start: {:.2}°", err(&c));
        // The start set is fixed: the same rotations on every call, the identity first.
        assert_eq!(icp_start_rotations(5), icp_start_rotations(5));
        assert_eq!(icp_start_rotations(5)[0], Matrix3::identity());
    }

    fn to_arr(v: &[Vector3<f64>]) -> ndarray::Array2<f32> {
        ndarray::Array2::from_shape_fn((v.len(), 3), |(i, c)| v[i][c] as f32)
    }

    /// An object from points, normals and 0..1 colours.
    fn object(mp: &[Vector3<f64>], mn: &[Vector3<f64>], col: &[[f32; 3]]) -> ObjectModel {
        ObjectModel {
            obj_id: 1,
            points: to_arr(mp),
            normals: to_arr(mn),
            colors: ndarray::Array2::from_shape_fn((col.len(), 3), |(i, c)| col[i][c]),
            eval_points: mp.to_vec(),
            diameter: 0.15,
            symmetric: false,
        }
    }

    /// A sample of model-frame points and normals seen at `gt`, each point's 0..1 colour in its
    /// own pixel of a 1-row crop (normalised like the real crops).
    fn posed_sample(
        sp: &[Vector3<f64>],
        sn: &[Vector3<f64>],
        col: &[[f32; 3]],
        gt: &ModelToCamera,
    ) -> Sample {
        use bipose_data::preprocess::crop::{IMAGENET_MEAN, IMAGENET_STD};
        let cam: Vec<Vector3<f64>> = sp.iter().map(|p| gt.apply(p)).collect();
        let centroid = cam.iter().fold(Vector3::zeros(), |a, b| a + b) / cam.len() as f64;
        let centred: Vec<Vector3<f64>> = cam.iter().map(|p| p - centroid).collect();
        let nrm: Vec<Vector3<f64>> = sn.iter().map(|n| gt.rotate(n)).collect();
        let crop = ndarray::Array3::from_shape_fn((3, 1, sp.len()), |(c, _, i)| {
            (col[i][c] - IMAGENET_MEAN[c]) / IMAGENET_STD[c]
        });
        Sample {
            obj_id: 1,
            rgb_crop: crop,
            scene_points: to_arr(&centred),
            scene_normals: to_arr(&nrm),
            choose: (0..sp.len()).collect(),
            centroid,
            gt: Some(*gt),
            diameter: 0.15,
            symmetric: false,
            origin: SampleOrigin {
                scene_id: 0,
                im_id: 0,
                gt_idx: 0,
            },
        }
    }

    #[test]
    fn colour_term_tells_apart_poses_geometry_cannot() {
        // A 10×6×4 cm box (symmetric under half turns about its axes), coloured by octant so
        // that no turn keeps the colours. The start is the true pose turned half a turn about z,
        // which fits the geometry exactly as well.
        let (mp, mn) = box_surface([0.05, 0.03, 0.02], 600, 3);
        let colour = |p: &Vector3<f64>| p.map(|c| if c > 0.0 { 0.8f32 } else { 0.1 }).into();
        let mc: Vec<[f32; 3]> = mp.iter().map(colour).collect();
        let (sp, sn) = box_surface([0.05, 0.03, 0.02], 300, 4);
        // Only the faces toward the camera (+z of the model, which looks at the camera below).
        let vis: Vec<usize> = (0..sp.len())
            .filter(|&i| sn[i].z > 0.5 || sn[i].x.abs() > 0.5)
            .collect();
        let sp: Vec<_> = vis.iter().map(|&i| sp[i]).collect();
        let sn: Vec<_> = vis.iter().map(|&i| sn[i]).collect();
        let sc: Vec<[f32; 3]> = sp.iter().map(|p| colour(p).map(|c| 0.6 * c)).collect(); // shaded
        let gt = bipose_model::synthetic::pose([0.3, 0.2, -0.4], [0.01, 0.02, 0.5]);
        let s = posed_sample(&sp, &sn, &sc, &gt);
        let obj = object(&mp, &mn, &mc);
        let half = bipose_geom::rotation::axis_angle(&Vector3::z(), std::f64::consts::PI);
        let start = ModelToCamera::new(gt.cam_r_model * half, gt.cam_t_model);
        let err = |p: &ModelToCamera| {
            bipose_geom::rotation::rotation_error_deg(&p.cam_r_model, &gt.cam_r_model)
        };
        let mut pc = bipose_model::config::ModelConfig::tiny().pose;
        pc.icp_starts = 64;
        let geo = refine_icp_multi(&start, &s, &obj, None, &pc);
        assert!(err(&geo) > 170.0, "geometry alone: {:.1}°", err(&geo));
        pc.icp_colour_weight = 1.0;
        let col = refine_icp_multi(&start, &s, &obj, None, &pc);
        assert!(err(&col) < 1.0, "with colour: {:.2}°", err(&col));
    }

    #[test]
    fn fine_stage_refines_on_denser_points() {
        // Coarse: 24 model and 24 scene points; fine: 1000 and 600, all different samples of the
        // same L-shaped surface.
        let (all, alln) = l_shape(2600);
        let grey = vec![[0.5f32; 3]; all.len()];
        let gt = bipose_model::synthetic::pose([0.4, -0.3, 0.9], [0.02, -0.01, 0.6]);
        let coarse_obj = object(&all[..24], &alln[..24], &grey[..24]);
        let fine_obj = object(&all[..1000], &alln[..1000], &grey[..1000]);
        let coarse_s = posed_sample(&all[2000..2024], &alln[2000..2024], &grey[..24], &gt);
        let fine_s = posed_sample(&all[2000..2600], &alln[2000..2600], &grey[..600], &gt);
        let off = bipose_geom::rotation::axis_angle(&Vector3::new(1.0, -1.0, 0.5).normalize(), 0.1);
        let start = ModelToCamera::new(
            gt.cam_r_model * off,
            gt.cam_t_model + Vector3::new(0.004, 0.0, -0.003),
        );
        let pc = bipose_model::config::ModelConfig::tiny().pose;
        let t_err = |p: &ModelToCamera| (p.cam_t_model - gt.cam_t_model).norm();
        let r_err = |p: &ModelToCamera| {
            bipose_geom::rotation::rotation_error_deg(&p.cam_r_model, &gt.cam_r_model)
        };
        let coarse = refine_icp_multi(&start, &coarse_s, &coarse_obj, None, &pc);
        let fine = refine_icp_multi(
            &start,
            &coarse_s,
            &coarse_obj,
            Some((&fine_s, &fine_obj)),
            &pc,
        );
        assert!(
            t_err(&fine) < 2e-4 && r_err(&fine) < 0.2,
            "fine: {:.3} mm, {:.3}°",
            1e3 * t_err(&fine),
            r_err(&fine)
        );
        assert!(
            t_err(&fine) < 0.5 * t_err(&coarse),
            "the fine stage should beat the coarse one"
        );
    }

    /// `n` points on the surface of the centred box with half-sides `h`, with outward normals.
    fn box_surface(h: [f64; 3], n: usize, seed: u64) -> (Vec<Vector3<f64>>, Vec<Vector3<f64>>) {
        use rand::Rng;
        let mut rng = bipose_tensor::seeded_rng(seed);
        let (mut p, mut nr) = (Vec::with_capacity(n), Vec::with_capacity(n));
        while p.len() < n {
            let axis = rng.random_range(0..3);
            let sign = if rng.random_bool(0.5) { 1.0 } else { -1.0 };
            let mut q: Vector3<f64> = Vector3::zeros();
            for c in 0..3 {
                q[c] = rng.random_range(-h[c]..h[c]);
            }
            q[axis] = sign * h[axis];
            let mut nn: Vector3<f64> = Vector3::zeros();
            nn[axis] = sign;
            p.push(q);
            nr.push(nn);
        }
        (p, nr)
    }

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
    fn camera_errors_name_the_file_the_layout_and_the_file_given_instead() {
        let d = bipose_testkit::ScratchDir::new("infer-camera");
        let err = |name: &str, bytes: &[u8]| {
            let p = d.join(name);
            std::fs::write(&p, bytes).unwrap();
            read_camera_json(&p).unwrap_err().to_string()
        };
        let scene = err(
            "scene_camera.json",
            br#"{"0": {"cam_K": [572.4, 0, 325.3, 0, 573.6, 242.0, 0, 0, 1], "depth_scale": 1.0}}"#,
        );
        assert!(
            scene.starts_with("--camera: ")
                && scene.contains("scene_camera.json")
                && scene.contains("BOP scene_camera.json")
                && scene.contains("\"cx\""),
            "{scene}"
        );
        let mat = err("x-meta.mat", b"MATLAB 5.0 MAT-file\xff\xfe\x00\x01");
        assert!(
            mat.contains("x-meta.mat")
                && mat.contains("not a JSON camera file")
                && mat.contains("--dataset ycbv"),
            "{mat}"
        );
        let partial = err("cam.json", br#"{"fx": 1.0, "fy": 1.0}"#);
        assert!(
            partial.contains("cam.json")
                && partial.contains("missing field")
                && partial.contains("width"),
            "{partial}"
        );
        let good = d.join("camera.json");
        std::fs::write(
            &good,
            r#"{"fx": 1, "fy": 2, "cx": 3, "cy": 4, "width": 5, "height": 6, "depth_scale": 1}"#,
        )
        .unwrap();
        assert_eq!(read_camera_json(&good).unwrap().width, 5);
    }

    #[test]
    fn confidence_falls_with_spread() {
        assert!((confidence(0.0) - 1.0).abs() < 1e-12);
        assert!((confidence(10.0) - 0.5).abs() < 1e-12);
        assert!(confidence(f64::NAN).abs() < 1e-12);
    }
}
