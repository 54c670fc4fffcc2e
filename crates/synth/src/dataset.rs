//! Writes a complete BOP-format dataset, and renders on-the-fly training
//! frames from the same generator.
//!
//! Layout written under `cfg.out` (BOP names; 6-digit scene and image ids):
//! `camera.json`, `models/{obj_NNNNNN.ply (ASCII, mm), models_info.json}`,
//! `{train,test}/SSSSSS/{scene_camera.json, scene_gt.json, scene_gt_info.json,
//! rgb/IIIIII.png, depth/IIIIII.png (uint16 mm, depth_scale 1), mask/ and
//! mask_visib/IIIIII_GGGGGG.png}`, `test_targets_bop19.json` and
//! `synth_config.json` (the configuration used). One scene per object, with
//! `scene_id = obj_id`; image ids start at 0.
//!
//! Frame `i` of object `o` in split `s` is rendered from the seed
//! `frame_seed(cfg.seed, s, o, i)` ([`crate::seed`]), so the bytes do not
//! depend on the number of threads or on the order of work.
//!
//! ```
//! use bipose_synth::{config::SynthConfig, dataset::scene_camera_entry};
//! let e = scene_camera_entry(&SynthConfig::default());
//! assert_eq!(e.cam_K[0], 572.4114);
//! assert_eq!(e.depth_scale, 1.0);
//! ```

use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicUsize, Ordering};
use std::time::Instant;

use rayon::prelude::*;

use bipose_data::bop::json::{
    CameraJson, SceneCameraEntry, SceneGtEntry, SceneGtInfoEntry, TestTargetJson,
};
use bipose_data::mesh::{write_ply, Mesh};

use crate::config::SynthConfig;
use crate::error::SynthError;
use crate::frame::{render_frame, RenderedFrame};
use crate::io::{
    create_dir, write_depth_png, write_id_map, write_json, write_mask_png, write_rgb_png,
};
use crate::models::{load_models, SynthModel};
use crate::seed::{frame_seed, SeedDomain};

/// What [`generate_dataset`] wrote.
#[derive(Debug, Clone, PartialEq)]
pub struct SynthReport {
    /// Dataset root.
    pub out: PathBuf,
    /// Object ids.
    pub obj_ids: Vec<u32>,
    /// Frames written to `train/`.
    pub train_frames: usize,
    /// Frames written to `test/`.
    pub test_frames: usize,
    /// Mean `visib_fract` of the test targets (NaN when there is none).
    pub mean_visib_fract_test: f64,
    /// Mean viewpoints drawn per frame (≥ 1).
    pub mean_attempts: f64,
    /// Wall time, seconds.
    pub seconds: f64,
    /// Objects whose mesh could carry a texture but renders without one: `(id, name, why)`.
    pub untextured: Vec<(u32, String, String)>,
}

/// The `scene_camera.json` entry of the configured camera.
pub fn scene_camera_entry(cfg: &SynthConfig) -> SceneCameraEntry {
    let c = &cfg.camera;
    SceneCameraEntry {
        cam_K: [c.fx, 0.0, c.cx, 0.0, c.fy, c.cy, 0.0, 0.0, 1.0],
        depth_scale: 1.0,
        cam_R_w2c: None,
        cam_t_w2c: None,
    }
}

struct FrameRecord {
    im_id: u32,
    gt: Vec<SceneGtEntry>,
    info: Vec<SceneGtInfoEntry>,
    attempts: usize,
}

fn write_frame(
    scene_dir: &Path,
    im_id: u32,
    frame: &RenderedFrame,
    full_masks: bool,
) -> Result<FrameRecord, SynthError> {
    let (w, h) = (frame.camera.width, frame.camera.height);
    write_rgb_png(
        &scene_dir.join("rgb").join(format!("{im_id:06}.png")),
        w,
        h,
        &frame.rgb,
    )?;
    write_depth_png(
        &scene_dir.join("depth").join(format!("{im_id:06}.png")),
        w,
        h,
        &frame.depth_mm,
    )?;
    let mut gt = Vec::new();
    let mut info = Vec::new();
    for (k, t) in frame.targets.iter().enumerate() {
        let name = format!("{im_id:06}_{k:06}.png");
        write_mask_png(
            &scene_dir.join("mask_visib").join(&name),
            w,
            h,
            &t.mask_visib,
        )?;
        if full_masks {
            write_mask_png(&scene_dir.join("mask").join(&name), w, h, &t.mask_all)?;
        }
        let (r, tm) = t.pose.to_bop_mm();
        gt.push(SceneGtEntry {
            cam_R_m2c: r,
            cam_t_m2c: tm,
            obj_id: t.obj_id,
        });
        info.push(t.info.clone());
    }
    Ok(FrameRecord {
        im_id,
        gt,
        info,
        attempts: frame.attempts,
    })
}

/// Renders and writes one split; returns the records per scene.
#[allow(clippy::too_many_arguments)]
fn write_split(
    cfg: &SynthConfig,
    models: &[SynthModel],
    split: &str,
    domain: SeedDomain,
    per_object: usize,
    done: &AtomicUsize,
    total: usize,
    progress: &(dyn Fn(usize, usize) + Sync),
) -> Result<Vec<(u32, Vec<FrameRecord>)>, SynthError> {
    if per_object == 0 {
        return Ok(Vec::new());
    }
    let root = cfg.out.join(split);
    for m in models {
        let scene = root.join(format!("{:06}", m.obj_id));
        for sub in ["rgb", "depth", "mask_visib"] {
            create_dir(&scene.join(sub))?;
        }
        if cfg.write_full_masks {
            create_dir(&scene.join("mask"))?;
        }
    }
    let jobs: Vec<(usize, u32)> = (0..models.len())
        .flat_map(|k| (0..per_object as u32).map(move |i| (k, i)))
        .collect();
    let records: Vec<(usize, FrameRecord)> = jobs
        .par_iter()
        .map(|&(k, im_id)| {
            let m = &models[k];
            let seed = frame_seed(cfg.seed, domain, m.obj_id as u64, im_id as u64);
            let frame = render_frame(models, k, cfg, seed)?;
            let scene = root.join(format!("{:06}", m.obj_id));
            let rec = write_frame(&scene, im_id, &frame, cfg.write_full_masks)?;
            progress(done.fetch_add(1, Ordering::Relaxed) + 1, total);
            Ok((k, rec))
        })
        .collect::<Result<_, SynthError>>()?;
    let mut per_scene: Vec<(u32, Vec<FrameRecord>)> =
        models.iter().map(|m| (m.obj_id, Vec::new())).collect();
    for (k, rec) in records {
        per_scene[k].1.push(rec);
    }
    let cam_entry = scene_camera_entry(cfg);
    for (obj_id, recs) in &mut per_scene {
        recs.sort_by_key(|r| r.im_id);
        let scene = root.join(format!("{obj_id:06}"));
        let cams: Vec<(u32, SceneCameraEntry)> =
            recs.iter().map(|r| (r.im_id, cam_entry.clone())).collect();
        let gts: Vec<(u32, &Vec<SceneGtEntry>)> = recs.iter().map(|r| (r.im_id, &r.gt)).collect();
        let infos: Vec<(u32, &Vec<SceneGtInfoEntry>)> =
            recs.iter().map(|r| (r.im_id, &r.info)).collect();
        write_id_map(&scene.join("scene_camera.json"), &cams)?;
        write_id_map(&scene.join("scene_gt.json"), &gts)?;
        write_id_map(&scene.join("scene_gt_info.json"), &infos)?;
    }
    Ok(per_scene)
}

/// Writes `camera.json` and `models/` for `models`.
fn write_models(cfg: &SynthConfig, models: &[SynthModel]) -> Result<(), SynthError> {
    create_dir(&cfg.out)?;
    let c = &cfg.camera;
    let camera = CameraJson {
        cx: c.cx,
        cy: c.cy,
        depth_scale: 1.0,
        fx: c.fx,
        fy: c.fy,
        height: c.height,
        width: c.width,
    };
    write_json(&cfg.out.join("camera.json"), &camera)?;
    let dir = cfg.out.join("models");
    create_dir(&dir)?;
    for m in models {
        // A textured mesh is written with the texture read at each vertex as its colour
        // (the model points of the written set carry the object's colours).
        let baked;
        let mesh = match m.mesh.texture_vertex_colors() {
            Some(colors) => {
                baked = Mesh {
                    colors,
                    uvs: Vec::new(),
                    texture: None,
                    ..m.mesh.clone()
                };
                &baked
            }
            None => &m.mesh,
        };
        write_ply(
            &dir.join(format!("obj_{:06}.ply", m.obj_id)),
            mesh,
            1000.0,
            false,
        )?;
    }
    let infos: Vec<(u32, &bipose_data::bop::json::ModelInfoJson)> =
        models.iter().map(|m| (m.obj_id, &m.info)).collect();
    write_id_map(&dir.join("models_info.json"), &infos)
}

/// Generates the BOP dataset described by `cfg` (see the module doc for the
/// layout), calling `progress(done, total)` after each frame (from worker
/// threads).
pub fn generate_dataset(
    cfg: &SynthConfig,
    progress: &(dyn Fn(usize, usize) + Sync),
) -> Result<SynthReport, SynthError> {
    let start = Instant::now();
    cfg.validate()?;
    let models = load_models(cfg)?;
    write_models(cfg, &models)?;
    write_json(&cfg.out.join("synth_config.json"), cfg)?;
    let total = models.len() * (cfg.train_per_object + cfg.test_per_object);
    let done = AtomicUsize::new(0);
    let train = write_split(
        cfg,
        &models,
        "train",
        SeedDomain::Train,
        cfg.train_per_object,
        &done,
        total,
        progress,
    )?;
    let test = write_split(
        cfg,
        &models,
        "test",
        SeedDomain::Test,
        cfg.test_per_object,
        &done,
        total,
        progress,
    )?;
    let mut targets = Vec::new();
    let (mut visib_sum, mut visib_n, mut attempts_sum, mut frames) = (0.0, 0usize, 0usize, 0usize);
    for (scene_id, recs) in &test {
        for r in recs {
            for (g, i) in r.gt.iter().zip(&r.info) {
                targets.push(TestTargetJson {
                    im_id: r.im_id,
                    inst_count: 1,
                    obj_id: g.obj_id,
                    scene_id: *scene_id,
                });
                visib_sum += i.visib_fract;
                visib_n += 1;
            }
        }
    }
    for (_, recs) in train.iter().chain(test.iter()) {
        for r in recs {
            attempts_sum += r.attempts;
            frames += 1;
        }
    }
    if cfg.test_per_object > 0 {
        write_json(&cfg.out.join("test_targets_bop19.json"), &targets)?;
    }
    Ok(SynthReport {
        untextured: models
            .iter()
            .filter_map(|m| {
                m.untextured
                    .as_ref()
                    .map(|w| (m.obj_id, m.name.clone(), w.clone()))
            })
            .collect(),
        out: cfg.out.clone(),
        obj_ids: models.iter().map(|m| m.obj_id).collect(),
        train_frames: models.len() * cfg.train_per_object,
        test_frames: models.len() * cfg.test_per_object,
        mean_visib_fract_test: if visib_n > 0 {
            visib_sum / visib_n as f64
        } else {
            f64::NAN
        },
        mean_attempts: if frames > 0 {
            attempts_sum as f64 / frames as f64
        } else {
            0.0
        },
        seconds: start.elapsed().as_secs_f64(),
    })
}

/// Renders training frame `index` of `models[target_index]` in memory (no
/// files), from the [`SeedDomain::Online`] stream, which never coincides with
/// the stored `train`/`test` frames of the same `cfg.seed`.
pub fn render_training_sample(
    cfg: &SynthConfig,
    models: &[SynthModel],
    target_index: usize,
    index: u64,
) -> Result<RenderedFrame, SynthError> {
    render_online(cfg, models, target_index, index, false)
}

/// [`render_training_sample`] rendered only in the window around the target
/// ([`crate::frame::render_frame_window`]): the same seed, scene and crop, several times cheaper.
pub fn render_training_sample_window(
    cfg: &SynthConfig,
    models: &[SynthModel],
    target_index: usize,
    index: u64,
) -> Result<RenderedFrame, SynthError> {
    render_online(cfg, models, target_index, index, true)
}

/// The online frame `index` of `models[target_index]`, full or in the target's window.
fn render_online(
    cfg: &SynthConfig,
    models: &[SynthModel],
    target_index: usize,
    index: u64,
    window: bool,
) -> Result<RenderedFrame, SynthError> {
    let obj_id = models.get(target_index).map(|m| m.obj_id).ok_or_else(|| {
        SynthError::config(
            "target_index",
            format!("< {}", models.len()),
            target_index.to_string(),
        )
    })?;
    let seed = frame_seed(cfg.seed, SeedDomain::Online, obj_id as u64, index);
    if window {
        crate::frame::render_frame_window(models, target_index, cfg, seed)
    } else {
        render_frame(models, target_index, cfg, seed)
    }
}
