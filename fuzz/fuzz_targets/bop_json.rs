//! Fuzz target: the BOP JSON files. The first byte picks the file kind
//! (`scene_camera.json`, `scene_gt.json`, `scene_gt_info.json`,
//! `models_info.json`, `camera.json`); the rest is the file's bytes.
//!
//! This mirrors `bipose_data::bop::read_json` (which is `serde_json::from_slice`
//! on the file's bytes) followed by the same public conversion steps the
//! readers apply: [`int_keys`], the `BopScene` accessors (`pose`,
//! `intrinsics`) and [`ModelInfo::from_json`] (symmetry validation). The
//! path-taking `BopScene::read` is exercised by the mutation test
//! `crates/data/tests/reliability_readers.rs` instead (file I/O is too slow
//! for libFuzzer). Invariant: no panic; converted values are finite.
#![no_main]

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use bipose_data::bop::json::{
    CameraJson, ModelInfoJson, SceneCameraEntry, SceneGtEntry, SceneGtInfoEntry,
};
use bipose_data::bop::{int_keys, BopScene, ModelInfo};
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    let Some((&kind, body)) = data.split_first() else {
        return;
    };
    let path = Path::new("fuzz.json");
    match kind % 5 {
        0 => {
            let Ok(raw) = serde_json::from_slice::<BTreeMap<String, SceneCameraEntry>>(body) else {
                return;
            };
            let Ok(camera) = int_keys(path, raw) else {
                return;
            };
            let scene = BopScene {
                scene_id: 0,
                dir: PathBuf::new(),
                camera,
                gt: BTreeMap::new(),
                gt_info: BTreeMap::new(),
            };
            for im in scene.im_ids() {
                let _ = scene.intrinsics(im, 640, 480);
            }
        }
        1 => {
            let Ok(raw) = serde_json::from_slice::<BTreeMap<String, Vec<SceneGtEntry>>>(body)
            else {
                return;
            };
            let Ok(gt) = int_keys(path, raw) else { return };
            let scene = BopScene {
                scene_id: 0,
                dir: PathBuf::new(),
                camera: BTreeMap::new(),
                gt,
                gt_info: BTreeMap::new(),
            };
            for (&im, list) in &scene.gt {
                for k in 0..list.len() {
                    let pose = scene.pose(im, k).expect("an entry that exists has a pose");
                    // serde_json rejects NaN/∞ literals, so a parsed pose is finite.
                    assert!(pose.is_finite(), "non-finite pose from JSON");
                }
            }
        }
        2 => {
            let Ok(raw) = serde_json::from_slice::<BTreeMap<String, Vec<SceneGtInfoEntry>>>(body)
            else {
                return;
            };
            let _ = int_keys(path, raw);
        }
        3 => {
            let Ok(raw) = serde_json::from_slice::<BTreeMap<String, ModelInfoJson>>(body) else {
                return;
            };
            let Ok(map) = int_keys(path, raw) else { return };
            for (id, r) in map {
                if let Ok(info) = ModelInfo::from_json(path, id, r) {
                    assert!(info.diameter.is_finite() && info.diameter > 0.0);
                    assert!(info
                        .min
                        .iter()
                        .chain(info.size.iter())
                        .all(|v| v.is_finite()));
                    // One symmetry set, bounded: only when it is small (see RELIABILITY.md
                    // on the size of `transformations`).
                    let s = &info.symmetries;
                    if (1 + s.discrete.len()) * s.continuous.len().max(1) <= 64 {
                        let t = s.transformations(0.5);
                        assert!(!t.is_empty());
                    }
                }
            }
        }
        _ => {
            let _ = serde_json::from_slice::<CameraJson>(body);
        }
    }
});
