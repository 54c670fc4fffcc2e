//! Frame tests: back-projected depth lands on the mesh, visible fractions of
//! occluded targets fall in range, GT info matches the masks, seeds reproduce.

use bipose_data::Mesh;
use bipose_synth::config::{ColorNoise, DepthNoise, ModelSource, SynthConfig};
use bipose_synth::frame::{mask_bbox, render_frame};
use bipose_synth::models::{load_models, procedural_models, SynthModel};
use bipose_synth::render_training_sample;
use nalgebra::Vector3;

/// Distance from `p` to triangle `(a, b, c)` (Ericson, Real-Time Collision Detection §5.1.5).
fn point_triangle_distance(
    p: &Vector3<f64>,
    a: &Vector3<f64>,
    b: &Vector3<f64>,
    c: &Vector3<f64>,
) -> f64 {
    let (ab, ac, ap) = (b - a, c - a, p - a);
    let (d1, d2) = (ab.dot(&ap), ac.dot(&ap));
    if d1 <= 0.0 && d2 <= 0.0 {
        return ap.norm();
    }
    let bp = p - b;
    let (d3, d4) = (ab.dot(&bp), ac.dot(&bp));
    if d3 >= 0.0 && d4 <= d3 {
        return bp.norm();
    }
    let vc = d1 * d4 - d3 * d2;
    if vc <= 0.0 && d1 >= 0.0 && d3 <= 0.0 {
        let v = d1 / (d1 - d3);
        return (p - (a + ab * v)).norm();
    }
    let cp = p - c;
    let (d5, d6) = (ab.dot(&cp), ac.dot(&cp));
    if d6 >= 0.0 && d5 <= d6 {
        return cp.norm();
    }
    let vb = d5 * d2 - d1 * d6;
    if vb <= 0.0 && d2 >= 0.0 && d6 <= 0.0 {
        let w = d2 / (d2 - d6);
        return (p - (a + ac * w)).norm();
    }
    let va = d3 * d6 - d5 * d4;
    if va <= 0.0 && (d4 - d3) >= 0.0 && (d5 - d6) >= 0.0 {
        let w = (d4 - d3) / ((d4 - d3) + (d5 - d6));
        return (p - (b + (c - b) * w)).norm();
    }
    let denom = 1.0 / (va + vb + vc);
    let (v, w) = (vb * denom, vc * denom);
    (p - (a + ab * v + ac * w)).norm()
}

/// Distance from `p` to the mesh surface; triangles whose bounding sphere is
/// farther than the best distance so far are skipped.
fn surface_distance(mesh: &Mesh, spheres: &[(Vector3<f64>, f64)], p: &Vector3<f64>) -> f64 {
    let mut best = f64::INFINITY;
    for (f, (c, r)) in mesh.faces.iter().zip(spheres) {
        if (p - c).norm() - r > best {
            continue;
        }
        let [a, b, cc] = f.map(|i| mesh.positions[i as usize]);
        best = best.min(point_triangle_distance(p, &a, &b, &cc));
    }
    best
}

fn bounding_spheres(mesh: &Mesh) -> Vec<(Vector3<f64>, f64)> {
    mesh.faces
        .iter()
        .map(|f| {
            let [a, b, c] = f.map(|i| mesh.positions[i as usize]);
            let centre = (a + b + c) / 3.0;
            let r = (a - centre)
                .norm()
                .max((b - centre).norm())
                .max((c - centre).norm());
            (centre, r)
        })
        .collect()
}

fn clean_cfg() -> SynthConfig {
    SynthConfig {
        depth_noise: DepthNoise::none(),
        color_noise: ColorNoise::none(),
        ..SynthConfig::default()
    }
}

/// Mean distance (mm) of back-projected masked depth to the mesh, over at most 400 pixels.
fn mean_backprojection_error_mm(
    models: &[SynthModel],
    k: usize,
    cfg: &SynthConfig,
    seed: u64,
) -> f64 {
    let frame = render_frame(models, k, cfg, seed).expect("frame renders");
    let t = &frame.targets[0];
    let w = frame.camera.width as usize;
    let px: Vec<usize> = (0..t.mask_visib.len())
        .filter(|&i| t.mask_visib[i] && frame.depth_mm[i] > 0)
        .collect();
    assert!(px.len() > 200, "only {} visible pixels", px.len());
    let step = (px.len() / 400).max(1);
    let spheres = bounding_spheres(&models[k].mesh);
    let mut sum = 0.0;
    let mut n = 0;
    for &i in px.iter().step_by(step) {
        let x_cam = frame.camera.back_project(
            (i % w) as f64,
            (i / w) as f64,
            frame.depth_mm[i] as f64 / 1000.0,
        );
        let x_model = t.pose.camera_to_model(&x_cam);
        sum += surface_distance(&models[k].mesh, &spheres, &x_model);
        n += 1;
    }
    sum / n as f64 * 1000.0
}

#[test]
fn backprojected_depth_lands_on_the_mesh() {
    let models = procedural_models(1).expect("procedural models");
    let cfg = clean_cfg();
    for (k, seed) in [(0usize, 11u64), (3, 12), (6, 13), (7, 14)] {
        let err = mean_backprojection_error_mm(&models, k, &cfg, seed);
        assert!(
            err < 1.0,
            "object {}: mean surface distance {err} mm",
            models[k].obj_id
        );
    }
}

#[test]
fn backprojected_depth_lands_on_lmo_meshes() {
    let Some(dir) = bipose_testkit::shared_data("lmo/models") else {
        return;
    };
    let cfg = SynthConfig {
        models: ModelSource::Dir(dir),
        obj_ids: vec![1],
        ..clean_cfg()
    };
    let models = load_models(&cfg).expect("LM-O ape loads");
    assert!(
        (models[0].info.diameter - 102.099).abs() < 0.01,
        "ape diameter {}",
        models[0].info.diameter
    );
    let err = mean_backprojection_error_mm(&models, 0, &cfg, 5);
    assert!(err < 1.0, "mean surface distance {err} mm");
}

#[test]
fn occluded_targets_reach_the_requested_visible_fraction() {
    let models = procedural_models(1).expect("procedural models");
    let (lo, hi) = (0.3, 0.9);
    let cfg = SynthConfig {
        visib_range: Some((lo, hi)),
        ..SynthConfig::default()
    };
    let mut fractions = Vec::new();
    for k in 0..models.len() {
        let frame = render_frame(&models, k, &cfg, 100 + k as u64).expect("frame renders");
        let t = &frame.targets[0];
        let visib = t.mask_visib.iter().filter(|m| **m).count() as u64;
        let all = t.mask_all.iter().filter(|m| **m).count() as u64;
        assert_eq!(t.info.px_count_visib, visib);
        assert_eq!(t.info.px_count_all, all);
        assert!(
            t.info.visib_fract >= lo && t.info.visib_fract <= hi,
            "visib_fract {}",
            t.info.visib_fract
        );
        // The visible mask is a subset of the full mask.
        assert!(t.mask_visib.iter().zip(&t.mask_all).all(|(v, a)| !v || *a));
        fractions.push(t.info.visib_fract);
    }
    // Occluders really occlude: not every frame sits at the top of the range.
    let mean = fractions.iter().sum::<f64>() / fractions.len() as f64;
    assert!(mean < 0.85, "mean visib_fract {mean}");
}

#[test]
fn unoccluded_frames_are_fully_visible_and_boxes_match_masks() {
    let models = procedural_models(1).expect("procedural models");
    let cfg = SynthConfig::default();
    let frame = render_frame(&models, 1, &cfg, 7).expect("frame renders");
    let t = &frame.targets[0];
    assert!(
        t.info.visib_fract > 0.97,
        "visib_fract {}",
        t.info.visib_fract
    );
    let w = frame.camera.width as usize;
    assert_eq!(t.info.bbox_obj, mask_bbox(&t.mask_all, w));
    let [x, y, bw, bh] = t.info.bbox_obj;
    assert!(x >= 0 && y >= 0 && bw > 5 && bh > 5);
    // Every mask pixel lies in the box, and the box touches the mask on each side.
    for (i, _) in t.mask_all.iter().enumerate().filter(|(_, m)| **m) {
        let (u, v) = ((i % w) as i64, (i / w) as i64);
        assert!(u >= x && u <= x + bw && v >= y && v <= y + bh);
    }
    // Noise leaves most object pixels with depth.
    assert!(
        t.info.px_count_valid * 10 > t.info.px_count_all * 8,
        "{:?}",
        t.info
    );
}

#[test]
fn same_seed_same_frame_and_streams_differ() {
    let models = procedural_models(1).expect("procedural models");
    let cfg = SynthConfig {
        visib_range: Some((0.4, 0.8)),
        ..SynthConfig::default()
    };
    let a = render_training_sample(&cfg, &models, 2, 9).expect("renders");
    let b = render_training_sample(&cfg, &models, 2, 9).expect("renders");
    assert_eq!(a.rgb, b.rgb);
    assert_eq!(a.depth_mm, b.depth_mm);
    assert_eq!(a.targets[0].pose, b.targets[0].pose);
    let c = render_training_sample(&cfg, &models, 2, 10).expect("renders");
    assert_ne!(a.depth_mm, c.depth_mm);
}

#[test]
fn depth_noise_grows_with_depth() {
    // Same scene without and with noise: the per-pixel difference has the model's σ.
    let models = procedural_models(1).expect("procedural models");
    let noisy = SynthConfig {
        depth_noise: DepthNoise {
            grazing_dropout: 0.0,
            edge_dropout: 0.0,
            // The white-noise model whose σ this test checks.
            ..DepthNoise::legacy()
        },
        ..clean_cfg()
    };
    let clean = clean_cfg();
    let a = render_frame(&models, 7, &clean, 3).expect("renders");
    let b = render_frame(&models, 7, &noisy, 3).expect("renders");
    let (mut sq, mut n, mut zsum) = (0.0, 0usize, 0.0);
    for (da, db) in a.depth_mm.iter().zip(&b.depth_mm) {
        if *da > 0 && *db > 0 {
            let d = *db as f64 - *da as f64;
            sq += d * d;
            n += 1;
            zsum += *da as f64 / 1000.0;
        }
    }
    assert!(n > 10_000);
    let rms = (sq / n as f64).sqrt();
    let z = zsum / n as f64;
    let sigma = 1.0 + 1.5 * z * z;
    // Rounding both maps to mm adds about 1/6 mm² of variance.
    assert!(
        (rms - sigma).abs() < 0.25 * sigma,
        "rms {rms} mm vs σ {sigma} mm at z {z} m"
    );
}

/// A window render (online training frames) is the same scene as the full render of the same
/// seed: same pose and attempts, the window camera is the full one with a shifted principal
/// point, the target's masks are the full frame's cut to the window, the crop rule gives the
/// same box, and without noise the depth inside the window is the full frame's.
#[test]
fn window_render_is_the_full_frame_cut_to_the_target() {
    use bipose_data::preprocess::crop::CropBox;
    use bipose_synth::frame::render_frame_window;
    let models = procedural_models(1).expect("procedural models");
    let cfg = SynthConfig {
        visib_range: Some((0.4, 0.8)),
        ..clean_cfg()
    };
    let (w_full, h_full) = (cfg.camera.width as usize, cfg.camera.height as usize);
    let mut smaller = 0;
    for (k, seed) in [(0usize, 3u64), (1, 11), (2, 9), (3, 21), (4, 5)] {
        let full = render_frame(&models, k, &cfg, seed).expect("full renders");
        let win = render_frame_window(&models, k, &cfg, seed).expect("window renders");
        assert_eq!(full.targets[0].pose, win.targets[0].pose, "object {k}");
        assert_eq!(full.attempts, win.attempts);
        let (c, f) = (win.camera, cfg.camera);
        assert_eq!((c.fx, c.fy), (f.fx, f.fy));
        let (u0, v0) = (
            (f.cx - c.cx).round() as usize,
            (f.cy - c.cy).round() as usize,
        );
        assert_eq!(f.cx - u0 as f64, c.cx, "integer shift");
        let (w, h) = (c.width as usize, c.height as usize);
        assert!(u0 + w <= w_full && v0 + h <= h_full);
        if w * h * 2 < w_full * h_full {
            smaller += 1;
        }
        let (ft, wt) = (&full.targets[0], &win.targets[0]);
        // Every target pixel of the full frame lies in the window, and the masks agree there
        // (a pixel whose centre lies on a triangle edge may flip: < 0.5 %).
        let mut differ = 0usize;
        for v in 0..h_full {
            for u in 0..w_full {
                let i = v * w_full + u;
                let inside = (u0..u0 + w).contains(&u) && (v0..v0 + h).contains(&v);
                if !inside {
                    assert!(
                        !ft.mask_all[i],
                        "object {k}: target pixel ({u}, {v}) outside the window"
                    );
                    continue;
                }
                let j = (v - v0) * w + (u - u0);
                differ += usize::from(ft.mask_visib[i] != wt.mask_visib[j]);
                if ft.mask_visib[i] && wt.mask_visib[j] {
                    assert_eq!(
                        full.depth_mm[i], win.depth_mm[j],
                        "object {k} depth at ({u}, {v})"
                    );
                }
            }
        }
        assert!(
            differ as u64 * 200 <= ft.info.px_count_visib.max(1),
            "object {k}: {differ} mask pixels differ"
        );
        // The crop rule's box, in full-frame pixels, is the same.
        let cb_full = CropBox::from_bbox(ft.info.bbox_visib, f.width, f.height);
        let cb_win = CropBox::from_bbox(wt.info.bbox_visib, c.width, c.height);
        assert_eq!(
            (
                cb_win.rmin + v0 as i64,
                cb_win.cmin + u0 as i64,
                cb_win.height(),
                cb_win.width()
            ),
            (
                cb_full.rmin,
                cb_full.cmin,
                cb_full.height(),
                cb_full.width()
            ),
            "object {k}: crop box"
        );
    }
    assert!(
        smaller >= 3,
        "the window should be much smaller than the frame ({smaller} of 5)"
    );
}

/// A `depth_noise` object written before the real-depth fit (only the white-noise model's
/// fields) reads the new parts as off, so old configs and run folders render the same bytes;
/// a generator config without `depth_noise` gets the fitted model.
#[test]
fn old_depth_noise_objects_read_as_the_legacy_model_and_a_missing_one_as_the_fit() {
    let old = r#"{"enabled": true, "sigma_base_mm": 1.0, "sigma_quad_mm": 1.5,
        "grazing_angle_deg": 78.0, "grazing_dropout": 0.7, "edge_threshold_mm": 20.0,
        "edge_dropout": 0.5, "max_range_m": 4.0}"#;
    let n: DepthNoise = serde_json::from_str(old).expect("old depth_noise");
    assert_eq!(n, DepthNoise::legacy());
    assert!(!n.has_real_sensor_parts());
    let cfg: SynthConfig = serde_json::from_str("{}").expect("empty config");
    assert_eq!(cfg.depth_noise, DepthNoise::default());
    assert!(cfg.depth_noise.has_real_sensor_parts());
    // Written out and read back: the same model.
    let back: DepthNoise =
        serde_json::from_str(&serde_json::to_string(&DepthNoise::default()).expect("json"))
            .expect("round trip");
    assert_eq!(back, DepthNoise::default());
}
