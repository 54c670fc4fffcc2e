//! The sensor fit on real YCB-Video frames (`../shared/data/ycbv`, skipped with a message when
//! it is absent): the measured numbers of a few training frames are pinned, the fit of the
//! depth noise agrees with the generator's defaults, and the generator with those defaults
//! reproduces the real statistics on the same scenes (and the legacy model does not).

use std::path::{Path, PathBuf};

use bipose_data::ycb::{read_list, YcbVideo};
use bipose_synth::config::{self, DepthNoise};
use bipose_synth::sensor_fit::{
    fit_depth_noise, measure_generator, ycb_entry, ycb_fit_frame, FitFrame, SensorFit,
    SensorFitAcc, YcbMeshes,
};

// Measured on the six frames of `train_entries` (2026-12-24).
const PIN_MISSING: f64 = 0.0827;
const PIN_EQUAL: f64 = 0.5319;
const PIN_SIGMA: f64 = 1.967;
const PIN_CORR1: f64 = 0.9476;
const PIN_BEHIND20: f64 = 0.0178;

fn root() -> Option<PathBuf> {
    let r = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../../shared/data/ycbv");
    if r.join("image_sets/train.txt").is_file() {
        Some(r)
    } else {
        eprintln!(
            "skipped: no YCB-Video frames at {} (see shared/data/ycbv/SOURCE.md)",
            r.display()
        );
        None
    }
}

/// Every 10th line of train.txt: frames 1 and 11 of videos 0000, 0001 and 0002.
fn train_entries(root: &Path) -> Vec<String> {
    read_list(&root.join("image_sets/train.txt"))
        .expect("train.txt")
        .iter()
        .step_by(10)
        .map(|l| ycb_entry(l))
        .collect()
}

fn load(ds: &YcbVideo, entries: &[String]) -> YcbMeshes {
    let mut meshes = YcbMeshes::default();
    for e in entries {
        meshes
            .load(ds, &ds.meta(e).expect("meta").cls_indexes)
            .expect("meshes");
    }
    meshes
}

fn measure(frames: &[FitFrame<'_>]) -> SensorFit {
    let mut acc = SensorFitAcc::new("real train subset");
    for f in frames {
        acc.add(f);
    }
    acc.finish()
}

fn near(what: &str, got: f64, want: f64, tol: f64) {
    assert!(
        (got - want).abs() <= tol,
        "{what}: got {got:.4}, want {want:.4} ± {tol}"
    );
}

#[test]
fn real_depth_fit_is_pinned_and_generator_matches_it() {
    let Some(root) = root() else { return };
    let ds = YcbVideo::open(&root).expect("opens");
    let entries = train_entries(&root);
    assert_eq!(entries.len(), 6);
    let meshes = load(&ds, &entries);
    let frames: Vec<FitFrame<'_>> = entries
        .iter()
        .map(|e| ycb_fit_frame(&ds, e, &meshes).expect("frame"))
        .collect();
    let real = measure(&frames);
    let t = &real.total;
    eprintln!(
        "real subset: missing {:.4}, equal {:.4}, σ {:.3} (a {:.3}, b {:.3}), corr {:?}, behind20 {:.4}, behind20 within 3 px {:.3}",
        t.missing_share,
        t.equal_neighbour_share,
        t.sigma_mm,
        t.sigma_a_mm,
        t.sigma_b_mm,
        t.corr,
        t.outliers[1].behind_share,
        t.behind20_within_px[2]
    );
    // The measured numbers of these six frames (2026-12-24).
    near("missing share", t.missing_share, PIN_MISSING, 0.005);
    near(
        "equal-neighbour share",
        t.equal_neighbour_share,
        PIN_EQUAL,
        0.01,
    );
    near("noise σ", t.sigma_mm, PIN_SIGMA, 0.05);
    near("corr lag 1", t.corr[0], PIN_CORR1, 0.01);
    near(
        "> 20 mm behind",
        t.outliers[1].behind_share,
        PIN_BEHIND20,
        0.003,
    );
    // YCB-V depth is stored in whole mm at every depth here: the level gap is 1 mm.
    for q in t.quant_by_depth.iter().filter(|q| q.pairs >= 2000) {
        near("level gap", q.level_gap_mm, 1.0, 1e-9);
    }
    // The measured-only fit of these frames lies near the defaults (fitted on all 60 frames
    // and calibrated by simulation, so only the parts the calibration leaves alone).
    let f = fit_depth_noise(&real);
    let d = DepthNoise::default();
    near("σ0", f.sigma_base_mm, d.sigma_base_mm, 0.4);
    near("σ2", f.sigma_quad_mm, d.sigma_quad_mm, 0.5);
    near(
        "grazing start",
        f.grazing_angle_deg,
        d.grazing_angle_deg,
        8.0,
    );
    near("grazing at 90°", f.grazing_dropout, d.grazing_dropout, 0.15);
    near("edge decay", f.edge_decay_px, d.edge_decay_px, 1.5);
    near("bleed decay", f.bleed_decay_px, d.bleed_decay_px, 1.0);
    near(
        "outlier median",
        f.outlier_median_mm,
        d.outlier_median_mm,
        30.0,
    );
    assert_eq!(d.disparity_step_mm, 0.0);
    assert_eq!(d.sigma_base_mm, config::FIT_SIGMA_BASE_MM);

    // The generator on the same scenes: the defaults come near the real statistics, the
    // legacy model does not.
    let gen = measure_generator(&frames, &d, 11, "generator defaults");
    let old = measure_generator(&frames, &DepthNoise::legacy(), 11, "generator legacy");
    let (g, o) = (&gen.total, &old.total);
    eprintln!(
        "generator defaults: missing {:.4}, equal {:.4}, σ {:.3}, corr {:?}, behind20 {:.4}; legacy: missing {:.4}, equal {:.4}, σ {:.3}",
        g.missing_share,
        g.equal_neighbour_share,
        g.sigma_mm,
        g.corr,
        g.outliers[1].behind_share,
        o.missing_share,
        o.equal_neighbour_share,
        o.sigma_mm
    );
    near("generator missing", g.missing_share, t.missing_share, 0.02);
    near("generator σ", g.sigma_mm, t.sigma_mm, 0.15 * t.sigma_mm);
    near(
        "generator > 20 mm behind",
        g.outliers[1].behind_share,
        t.outliers[1].behind_share,
        0.006,
    );
    // The equal-neighbour share comes within 0.15 (legacy: 0.4 below); see
    // benchmarks/sensor-fit.md for what the single-scale smooth noise leaves.
    near(
        "generator equal-neighbour share",
        g.equal_neighbour_share,
        t.equal_neighbour_share,
        0.15,
    );
    assert!(
        (o.equal_neighbour_share - t.equal_neighbour_share).abs()
            > 2.0 * (g.equal_neighbour_share - t.equal_neighbour_share).abs()
    );
    assert!((o.missing_share - t.missing_share).abs() > 0.04);
}

/// Same seed, same bytes; the legacy model is the old one (white noise, no parts beyond it).
#[test]
fn sensor_noise_is_deterministic_and_legacy_is_reachable() {
    use bipose_geom::CameraIntrinsics;
    use bipose_synth::noise::depth_to_mm;
    use rand::SeedableRng;
    let cam = CameraIntrinsics {
        fx: 300.0,
        fy: 300.0,
        cx: 40.0,
        cy: 30.0,
        width: 80,
        height: 60,
    };
    // A plane at 0.8 m with a box at 0.6 m in front of it.
    let mut depth = vec![0.8f32; 80 * 60];
    for v in 20..40 {
        for u in 25..55 {
            depth[v * 80 + u] = 0.6;
        }
    }
    let normals = vec![[0.0f32, 0.0, -1.0]; depth.len()];
    let run = |n: &DepthNoise, seed: u64| {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
        depth_to_mm(&depth, &normals, &cam, n, &mut rng)
    };
    let d = DepthNoise::default();
    assert!(d.has_real_sensor_parts());
    assert!(!DepthNoise::legacy().has_real_sensor_parts());
    assert_eq!(run(&d, 3), run(&d, 3));
    assert_ne!(run(&d, 3), run(&d, 4));
    // Smooth noise: neighbours are mostly equal on the flat plane; white noise: rarely.
    let equal = |img: &[u16]| {
        let (mut e, mut n) = (0, 0);
        for v in 0..60 {
            for u in 0..79 {
                let (a, b) = (img[v * 80 + u], img[v * 80 + u + 1]);
                if a > 0 && b > 0 && (a as i32 - 800).abs() < 30 && (b as i32 - 800).abs() < 30 {
                    n += 1;
                    e += (a == b) as usize;
                }
            }
        }
        e as f64 / n as f64
    };
    assert!(equal(&run(&d, 3)) > 0.3, "{}", equal(&run(&d, 3)));
    assert!(equal(&run(&DepthNoise::legacy(), 3)) < 0.25);
    // Bleed: some box pixels beside its edge read the plane's depth.
    let img = run(&d, 3);
    let bled = (20..40)
        .filter(|&v| (img[v * 80 + 25] as i32 - 800).abs() < 30)
        .count();
    assert!(bled > 0);
    // The disparity quantisation puts depths on levels q·z² apart.
    let q = DepthNoise {
        disparity_step_mm: 8.0,
        sigma_base_mm: 0.0,
        sigma_quad_mm: 0.0,
        ..DepthNoise::legacy()
    };
    assert!(q.has_real_sensor_parts());
    let img = run(&q, 1);
    let plane = img[5 * 80 + 5] as f64;
    // 1/0.8 m⁻¹ rounded to a multiple of 8·10⁻³ m⁻¹: 1.248 → 801.3 mm → 801.
    assert_eq!(plane, 801.0);
}
