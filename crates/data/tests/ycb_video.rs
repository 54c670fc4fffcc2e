//! The real YCB-Video frames of shared/data/ycbv (original layout): every frame of the
//! validation video 49 and of the training videos reads, the GT poses agree with the measured
//! depth within a few millimetres, and the model points carry the textured mesh's colours.

use bipose_data::{DatasetConfig, DatasetSource, Split};

fn open() -> Option<DatasetSource> {
    let root = bipose_testkit::shared_data("ycbv")?;
    let cfg = DatasetConfig::from_cli("ycbv", Some(&root)).expect("config");
    Some(DatasetSource::open(&cfg).expect("ycbv opens"))
}

/// Median |z − depth| (mm) over the mask pixels hit by the GT-posed points (front-most per
/// pixel) with a valid depth, and how many such pixels there are.
fn gt_depth_agreement(
    raw: &bipose_data::RawInstance,
    points: &[nalgebra::Vector3<f64>],
) -> (f64, usize) {
    let gt = raw.gt.expect("GT pose");
    let cam = raw.frame.camera;
    let w = raw.frame.width as usize;
    let mut front = vec![f64::INFINITY; raw.frame.depth_mm.len()];
    for p in points {
        let x = gt.apply(p);
        let Some(uv) = cam.project(&x) else { continue };
        let (u, v) = (uv.x.round(), uv.y.round());
        if u < 0.0 || v < 0.0 || u >= raw.frame.width as f64 || v >= raw.frame.height as f64 {
            continue;
        }
        let i = v as usize * w + u as usize;
        front[i] = front[i].min(x.z * 1000.0);
    }
    let mut diffs: Vec<f64> = (0..front.len())
        .filter(|&i| raw.mask.pixels[i] && front[i].is_finite() && raw.frame.depth_mm[i] > 0.0)
        .map(|i| (front[i] - raw.frame.depth_mm[i] as f64).abs())
        .collect();
    diffs.sort_by(f64::total_cmp);
    let n = diffs.len();
    (if n == 0 { f64::INFINITY } else { diffs[n / 2] }, n)
}

#[test]
fn every_validation_and_training_frame_reads_and_its_gt_agrees_with_the_depth() {
    let Some(src) = open() else { return };
    for (split, min_instances) in [(Split::Test, 80), (Split::Train, 260)] {
        let ids = src.instances(split).expect("instances");
        assert!(
            ids.len() >= min_instances,
            "{split:?}: {} instances",
            ids.len()
        );
        let mut worst = 0.0f64;
        let video =
            bipose_data::ycb::YcbVideo::open(&bipose_testkit::shared_data("ycbv").expect("root"))
                .expect("video");
        let mut models = std::collections::BTreeMap::new();
        for id in &ids {
            let raw = src.load_instance(id).expect("instance loads");
            assert_eq!((raw.frame.width, raw.frame.height), (640, 480));
            let obj = id.obj_id();
            // Dense samples of the textured mesh, so the front surface covers every pixel.
            let pts = models.entry(obj).or_insert_with(|| {
                let mesh = video.model_mesh(obj).expect("mesh");
                bipose_data::mesh::sample_surface(&mesh, 80_000, 1)
                    .expect("samples")
                    .points
            });
            let (median, n) = gt_depth_agreement(&raw, pts);
            assert!(n >= 20, "{id:?}: only {n} pixels compared");
            worst = worst.max(median);
        }
        // The data's own check (SOURCE.md) finds 0.8–3.7 mm medians over dense renders.
        eprintln!(
            "{split:?}: {} instances, worst median |z − depth| {worst:.2} mm",
            ids.len()
        );
        assert!(
            worst < 6.0,
            "{split:?}: worst median |z − depth| {worst:.2} mm"
        );
    }
}

#[test]
fn model_points_carry_the_textured_mesh_colours_and_points_xyz_stays_the_eval_set() {
    let Some(src) = open() else { return };
    // 004_sugar_box: yellow and white print, not grey.
    let m = src.object_model(3, 256, 0).expect("sugar box");
    let mean: Vec<f32> = (0..3)
        .map(|k| m.colors.column(k).mean().unwrap_or(0.0))
        .collect();
    let spread = (0..3)
        .map(|k| {
            let c = m.colors.column(k);
            let mu = c.mean().unwrap_or(0.0);
            (c.mapv(|v| (v - mu) * (v - mu)).mean().unwrap_or(0.0)).sqrt()
        })
        .fold(0.0f32, f32::max);
    assert!(
        spread > 0.1,
        "colour spread {spread} (grey points?) mean {mean:?}"
    );
    // Yellow dominates: red and green above blue.
    assert!(mean[0] > mean[2] && mean[1] > mean[2], "{mean:?}");
    // ADD's points are the 2621 points of points.xyz (the protocol's set).
    assert_eq!(m.eval_points.len(), 2621);
}
