//! Dataset tests: files written by the generator are read back by the BOP
//! reader, the same seed gives the same bytes, and `compute_masks` on a
//! rendered dataset reproduces the renderer's own masks with the renderer's
//! pixel centres (and, with bop_toolkit's, masks half a pixel up and left).

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use bipose_data::bop::BopDataset;
use bipose_data::mesh::load_mesh;
use bipose_synth::config::{ColorNoise, DepthNoise, SynthConfig};
use bipose_synth::masks::{compute_masks, compute_masks_with, MaskParams};
use bipose_synth::raster::PixelCentre;
use bipose_synth::{generate_dataset, SynthReport};

/// A fresh scratch folder, removed when dropped.
fn temp_dir(tag: &str) -> bipose_testkit::ScratchDir {
    bipose_testkit::ScratchDir::new(&format!("synth-{tag}"))
}

fn small_cfg(out: &Path) -> SynthConfig {
    SynthConfig {
        out: out.to_path_buf(),
        obj_ids: vec![2, 8],
        train_per_object: 1,
        test_per_object: 2,
        visib_range: Some((0.3, 0.9)),
        seed: 77,
        ..SynthConfig::default()
    }
}

fn generate(cfg: &SynthConfig) -> SynthReport {
    let calls = std::sync::atomic::AtomicUsize::new(0);
    let progress = |_done: usize, total: usize| {
        assert_eq!(total, 6);
        calls.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
    };
    let report = generate_dataset(cfg, &progress).expect("dataset generates");
    assert_eq!(calls.load(std::sync::atomic::Ordering::Relaxed), 6);
    report
}

fn files_under(root: &Path) -> BTreeMap<PathBuf, Vec<u8>> {
    let mut out = BTreeMap::new();
    let mut stack = vec![root.to_path_buf()];
    while let Some(dir) = stack.pop() {
        for e in std::fs::read_dir(&dir).expect("list") {
            let p = e.expect("entry").path();
            if p.is_dir() {
                stack.push(p);
            } else {
                let rel = p.strip_prefix(root).expect("under root").to_path_buf();
                out.insert(rel, std::fs::read(&p).expect("read"));
            }
        }
    }
    out
}

#[test]
fn written_dataset_reads_back_through_the_bop_reader() {
    let out = temp_dir("readback");
    let cfg = small_cfg(&out);
    let report = generate(&cfg);
    assert_eq!((report.train_frames, report.test_frames), (2, 4));
    let ds = BopDataset::open(&out).expect("BOP reader opens the dataset");
    assert_eq!(ds.object_ids(), vec![2, 8]);
    assert_eq!(ds.camera().width, 640);
    assert!((ds.camera().fx - 572.4114).abs() < 1e-9);
    assert_eq!(ds.symmetric_ids(), vec![8]);
    assert_eq!(ds.scenes("test").expect("test scenes"), vec![2, 8]);
    assert_eq!(ds.scenes("train").expect("train scenes"), vec![2, 8]);
    let targets = ds
        .test_targets()
        .expect("targets parse")
        .expect("targets exist");
    assert_eq!(targets.len(), 4);
    for scene_id in [2u32, 8] {
        let scene = ds.read_scene("test", scene_id).expect("scene reads");
        assert_eq!(scene.im_ids(), vec![0, 1]);
        for im in [0u32, 1] {
            let gt = &scene.gt[&im];
            assert_eq!(gt.len(), 1);
            assert_eq!(gt[0].obj_id, scene_id);
            let pose = scene.pose(im, 0).expect("pose");
            let d = pose.cam_t_model.norm();
            assert!((0.55..1.2).contains(&d), "distance {d} m");
            let info = &scene.gt_info[&im][0];
            assert!(
                (0.3..=0.9).contains(&info.visib_fract),
                "visib {}",
                info.visib_fract
            );
            let mask = ds
                .load_mask_visib("test", scene_id, im, 0)
                .expect("mask_visib reads");
            assert_eq!(mask.count() as u64, info.px_count_visib);
            let full = ds.load_mask("test", scene_id, im, 0).expect("mask reads");
            assert_eq!(full.count() as u64, info.px_count_all);
            let frame = ds
                .load_frame("test", scene_id, im)
                .expect("RGB-D frame reads");
            let valid = full
                .pixels
                .iter()
                .zip(&frame.depth_mm)
                .filter(|(m, d)| **m && **d > 0.0)
                .count();
            assert_eq!(valid as u64, info.px_count_valid);
        }
    }
    // Models: PLY in mm with the written diameters.
    for id in [2u32, 8] {
        let mesh = load_mesh(&ds.model_path(id), 0.001).expect("model PLY reads");
        let info = &ds.models_info()[&id];
        let (lo, hi) = mesh.bounds().expect("non-empty");
        assert!(
            ((hi - lo) - info.size).norm() < 1e-6,
            "{:?} vs {:?}",
            hi - lo,
            info.size
        );
        assert!(
            (mesh.diameter() - info.diameter).abs() < 1e-6,
            "{} vs {}",
            mesh.diameter(),
            info.diameter
        );
    }
    std::fs::remove_dir_all(&out).ok();
}

#[test]
fn same_seed_gives_the_same_bytes() {
    let (a, b) = (temp_dir("bytes-a"), temp_dir("bytes-b"));
    generate(&small_cfg(&a));
    // A different thread count must not change anything.
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(1)
        .build()
        .expect("pool");
    pool.install(|| generate(&small_cfg(&b)));
    let (fa, fb) = (files_under(&a), files_under(&b));
    assert_eq!(fa.keys().collect::<Vec<_>>(), fb.keys().collect::<Vec<_>>());
    assert!(fa.len() > 30, "{} files", fa.len());
    for (k, bytes) in &fa {
        if k.ends_with("synth_config.json") {
            continue; // holds the output path
        }
        assert!(bytes == &fb[k], "{} differs", k.display());
    }
    // And a different seed changes the images.
    let c = temp_dir("bytes-c");
    generate(&SynthConfig {
        seed: 78,
        ..small_cfg(&c)
    });
    let fc = files_under(&c);
    let rgb = Path::new("test/000002/rgb/000000.png");
    assert!(fa[rgb] != fc[rgb]);
    for d in [a, b, c] {
        std::fs::remove_dir_all(&d).ok();
    }
}

fn iou(a: &[bool], b: &[bool]) -> f64 {
    let inter = a.iter().zip(b).filter(|(x, y)| **x && **y).count();
    let union = a.iter().zip(b).filter(|(x, y)| **x || **y).count();
    if union == 0 {
        1.0
    } else {
        inter as f64 / union as f64
    }
}

/// Recomputes the masks of the test split of `cfg.out` with the generator's pixel
/// centres and compares them with the generator's own; with `bop_too`, recomputes them
/// once more with bop_toolkit's centres (`compute_masks`' default) and checks that the
/// full masks move by at most one pixel.
fn masks_match_renderer(cfg: &SynthConfig, min_iou: f64, max_visib_diff: f64, bop_too: bool) {
    generate(cfg);
    let ds = BopDataset::open(&cfg.out).expect("opens");
    // Keep the renderer's masks, then remove them and recompute.
    let mut own = Vec::new();
    for scene_id in [2u32, 8] {
        for im in [0u32, 1] {
            let v = ds
                .load_mask_visib("test", scene_id, im, 0)
                .expect("mask")
                .pixels;
            let a = ds.load_mask("test", scene_id, im, 0).expect("mask").pixels;
            let info = ds.read_scene("test", scene_id).expect("scene").gt_info[&im][0].clone();
            own.push((scene_id, im, v, a, info));
        }
        let dir = cfg.out.join("test").join(format!("{scene_id:06}"));
        std::fs::remove_dir_all(dir.join("mask_visib")).expect("rm");
        std::fs::remove_dir_all(dir.join("mask")).expect("rm");
        std::fs::remove_file(dir.join("scene_gt_info.json")).expect("rm");
    }
    let generator_centres = MaskParams {
        pixel_centre: PixelCentre::Integer,
        ..MaskParams::default()
    };
    let report =
        compute_masks_with(&cfg.out, "test", &generator_centres, &|_, _| {}).expect("masks");
    assert_eq!((report.scenes, report.images, report.instances), (2, 4, 4));
    let ds = BopDataset::open(&cfg.out).expect("opens");
    for (scene_id, im, visib, all, info) in &own {
        let (scene_id, im) = (*scene_id, *im);
        let v = ds
            .load_mask_visib("test", scene_id, im, 0)
            .expect("recomputed mask")
            .pixels;
        let a = ds
            .load_mask("test", scene_id, im, 0)
            .expect("recomputed mask")
            .pixels;
        let new_info = ds.read_scene("test", scene_id).expect("scene").gt_info[&im][0].clone();
        let (iv, ia) = (iou(visib, &v), iou(all, &a));
        assert!(iv > min_iou, "scene {scene_id} im {im}: visible IoU {iv}");
        assert!(ia > 0.999, "scene {scene_id} im {im}: full IoU {ia}");
        assert!(
            (new_info.visib_fract - info.visib_fract).abs() < max_visib_diff,
            "{new_info:?} vs {info:?}"
        );
        assert_eq!(new_info.px_count_valid, info.px_count_valid);
    }
    if bop_too {
        // Pixel (i, j) now samples (i + ½, j + ½): the silhouette's pixels move by half a
        // pixel towards the top left, so each box edge moves by 0 or 1 pixel.
        compute_masks(&cfg.out, "test", &|_, _| {}).expect("masks");
        let ds = BopDataset::open(&cfg.out).expect("opens");
        for (scene_id, im, _, all, info) in &own {
            let a = ds
                .load_mask("test", *scene_id, *im, 0)
                .expect("mask")
                .pixels;
            let new_info = ds.read_scene("test", *scene_id).expect("scene").gt_info[im][0].clone();
            let ia = iou(all, &a);
            assert!(
                ia > 0.9 && ia < 1.0,
                "scene {scene_id} im {im}: full IoU {ia}"
            );
            for k in 0..4 {
                let d = new_info.bbox_obj[k] - info.bbox_obj[k];
                assert!(
                    (-1..=1).contains(&d),
                    "{:?} vs {:?}",
                    new_info.bbox_obj,
                    info.bbox_obj
                );
            }
        }
    }
    std::fs::remove_dir_all(&cfg.out).ok();
}

#[test]
fn compute_masks_matches_the_renderer_without_noise() {
    let out = temp_dir("masks-clean");
    masks_match_renderer(
        &SynthConfig {
            depth_noise: DepthNoise::none(),
            color_noise: ColorNoise::none(),
            ..small_cfg(&out)
        },
        0.99,
        0.01,
        true,
    );
}

/// With sensor noise the BOP19 rule counts pixels with missing depth as
/// visible, and the noise model drops depth along the occluders' edges, so
/// part of each occluder's rim joins the recomputed visible mask: the IoU is
/// lower than on clean depth (about 0.95 here) by construction of the rule.
#[test]
fn compute_masks_matches_the_renderer_with_noise() {
    let out = temp_dir("masks-noisy");
    // The BOP mask rule counts pixels without depth as visible; the model fitted to real depth
    // drops depth in a band along every edge, so the bound holds for the white-noise model.
    let cfg = SynthConfig {
        depth_noise: DepthNoise::legacy(),
        ..small_cfg(&out)
    };
    masks_match_renderer(&cfg, 0.9, 0.06, false);
}
