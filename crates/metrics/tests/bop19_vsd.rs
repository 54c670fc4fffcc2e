//! VSD on synthetic depth maps: square plates rendered analytically (ray / plane), so the
//! expected errors follow from counting pixels by hand.
//!
//! Camera: f = 500 px, principal point (320.3, 240.3) (off-integer: no pixel centre on a
//! plate edge), 640 × 480. A plate of half-size `a` at depth Z facing the camera covers
//! the pixel columns `x` with `|x − 320.3| ≤ 500·a/Z` (same for rows): for a = 50 mm at
//! Z = 1000 mm columns 296..=345 and rows 216..=265, 50 × 50 pixels.

use bipose_geom::symmetry::Symmetries;
use bipose_geom::{CameraIntrinsics, ModelToCamera};
use bipose_metrics::bop19::vsd::vsd_errors;
use bipose_metrics::bop19::{
    evaluate, rt_mm, Bop19Data, DepthMap, DepthRenderer, EvalObject, ImageGt, ImageGtInstance,
    Params, PixelRegion, RenderError, Target, TestDepth, VsdInputs,
};
use bipose_metrics::csv::BopEstimate;
use nalgebra::{Matrix3, Vector3};
use std::collections::{BTreeMap, HashMap};
use std::path::PathBuf;

const W: u32 = 640;
const H: u32 = 480;

fn camera() -> CameraIntrinsics {
    CameraIntrinsics {
        fx: 500.0,
        fy: 500.0,
        cx: 320.3,
        cy: 240.3,
        width: W,
        height: H,
    }
}

/// Square plates `|x|, |y| ≤ a`, `z = 0` in the model frame, by object id.
struct Plates(BTreeMap<u32, f64>);

impl Plates {
    fn depth_at(
        &self,
        a: f64,
        pose: &ModelToCamera,
        cam: &CameraIntrinsics,
        x: u32,
        y: u32,
    ) -> f32 {
        let (r, t_mm) = rt_mm(pose);
        let d = Vector3::new(
            (x as f64 - cam.cx) / cam.fx,
            (y as f64 - cam.cy) / cam.fy,
            1.0,
        );
        let n = r.column(2).into_owned();
        let denom = n.dot(&d);
        if denom.abs() < 1e-12 {
            return 0.0;
        }
        let s = n.dot(&t_mm) / denom;
        if s <= 0.0 {
            return 0.0;
        }
        let m = r.transpose() * (d * s - t_mm);
        if m.x.abs() <= a && m.y.abs() <= a {
            s as f32
        } else {
            0.0
        }
    }

    /// The whole image, several plates z-buffered, `background` mm elsewhere.
    fn scene(&self, items: &[(u32, ModelToCamera)], background: f32) -> Vec<f32> {
        let cam = camera();
        let mut out = vec![background; (W * H) as usize];
        for (obj, pose) in items {
            let a = self.0[obj];
            for y in 0..H {
                for x in 0..W {
                    let z = self.depth_at(a, pose, &cam, x, y);
                    let o = &mut out[(y * W + x) as usize];
                    if z > 0.0 && (*o == 0.0 || z < *o) {
                        *o = z;
                    }
                }
            }
        }
        out
    }

    fn eval_points(a: f64) -> Vec<Vector3<f64>> {
        let mut pts = Vec::new();
        for i in 0..=4 {
            for j in 0..=4 {
                pts.push(Vector3::new(
                    -a + a * i as f64 / 2.0,
                    -a + a * j as f64 / 2.0,
                    0.0,
                ));
            }
        }
        pts
    }
}

impl DepthRenderer for Plates {
    fn render_depth(
        &self,
        obj_id: u32,
        pose: &ModelToCamera,
        cam: &CameraIntrinsics,
        region: PixelRegion,
    ) -> Result<DepthMap, RenderError> {
        let a = *self.0.get(&obj_id).ok_or("unknown object")?;
        let mut d = Vec::with_capacity(region.len());
        for y in region.y0..region.y0 + region.height {
            for x in region.x0..region.x0 + region.width {
                d.push(self.depth_at(a, pose, cam, x, y));
            }
        }
        Ok(DepthMap::new(region, d)?)
    }
}

/// Test depth images by `(scene, image)`.
struct Depths(HashMap<(u32, u32), Vec<f32>>);

impl TestDepth for Depths {
    fn test_depth(&self, scene_id: u32, im_id: u32) -> Result<Option<DepthMap>, RenderError> {
        match self.0.get(&(scene_id, im_id)) {
            Some(d) => Ok(Some(DepthMap::full(W, H, d.clone())?)),
            None => Ok(None),
        }
    }
}

/// Facing the camera at `(x, y, z)` mm.
fn facing(x: f64, y: f64, z: f64) -> ModelToCamera {
    ModelToCamera::new(Matrix3::identity(), Vector3::new(x, y, z) / 1000.0)
}

fn full(d: Vec<f32>) -> DepthMap {
    DepthMap::full(W, H, d).expect("full image")
}

fn plates() -> Plates {
    Plates(BTreeMap::from([(1, 50.0), (2, 30.0)]))
}

fn dataset(images: Vec<ImageGt>) -> Bop19Data {
    let objects = plates()
        .0
        .iter()
        .map(|(&id, &a)| {
            let o = EvalObject::new(
                id,
                Plates::eval_points(a),
                2.0 * a * 2f64.sqrt(),
                Symmetries::default(),
            )
            .expect("valid");
            (id, o)
        })
        .collect();
    let mut targets = Vec::new();
    for im in &images {
        let mut objs: BTreeMap<u32, u32> = BTreeMap::new();
        for g in &im.gts {
            *objs.entry(g.obj_id).or_default() += 1;
        }
        for (obj_id, inst_count) in objs {
            targets.push(Target {
                scene_id: im.scene_id,
                im_id: im.im_id,
                obj_id,
                inst_count,
            });
        }
    }
    Bop19Data {
        name: "plates".into(),
        width: W,
        height: H,
        objects,
        images: images
            .into_iter()
            .map(|im| ((im.scene_id, im.im_id), im))
            .collect(),
        targets,
        warnings: Vec::new(),
    }
}

fn image(im_id: u32, gts: &[(u32, ModelToCamera)]) -> ImageGt {
    ImageGt {
        scene_id: 1,
        im_id,
        k: camera().k(),
        depth_scale: 1.0,
        depth_path: PathBuf::new(),
        gts: gts
            .iter()
            .map(|&(obj_id, pose)| ImageGtInstance {
                obj_id,
                pose,
                visib_fract: 1.0,
            })
            .collect(),
    }
}

fn estimate(im_id: u32, obj_id: u32, pose: &ModelToCamera) -> BopEstimate {
    BopEstimate {
        scene_id: 1,
        im_id,
        obj_id,
        score: 1.0,
        pose: *pose,
        time: 0.5,
    }
}

fn taus() -> Vec<f64> {
    Params::default().vsd_taus
}

#[test]
fn gt_poses_give_zero_error_and_recall_one() {
    let r = bipose_geom::rotation::axis_angle(&Vector3::new(1.0, 0.5, 0.0), 0.4);
    let tilted = ModelToCamera::new(r, Vector3::new(-0.06, 0.02, 0.9));
    let images = vec![
        image(
            0,
            &[
                (1, facing(0.0, 0.0, 1000.0)),
                (2, facing(40.0, 10.0, 800.0)),
            ],
        ),
        image(1, &[(1, tilted), (2, facing(-30.0, 0.0, 1100.0))]),
    ];
    let p = plates();
    let mut depths = HashMap::new();
    for im in &images {
        let items: Vec<(u32, ModelToCamera)> = im.gts.iter().map(|g| (g.obj_id, g.pose)).collect();
        depths.insert((1, im.im_id), p.scene(&items, 1500.0));
    }
    // Pure function: each GT against itself.
    for im in &images {
        for g in &im.gts {
            let d = full(p.scene(&[(g.obj_id, g.pose)], 0.0));
            let e = vsd_errors(
                &full(depths[&(1, im.im_id)].clone()),
                &camera(),
                &d,
                &d,
                15.0,
                &taus(),
                Some(100.0),
            )
            .expect("ok");
            assert!(e.iter().all(|&x| x == 0.0), "{e:?}");
        }
    }
    let data = dataset(images.clone());
    let ests: Vec<BopEstimate> = images
        .iter()
        .flat_map(|im| {
            im.gts
                .iter()
                .map(move |g| estimate(im.im_id, g.obj_id, &g.pose))
        })
        .collect();
    let depth = Depths(depths);
    let inputs = VsdInputs {
        renderer: &p,
        depth: &depth,
    };
    let out = evaluate(&data, &ests, &Params::default(), Some(inputs)).expect("ok");
    let vsd = out.vsd.as_ref().expect("VSD computed");
    assert_eq!(vsd.recalls.len(), 100);
    assert!((vsd.ar - 1.0).abs() < 1e-12 && (out.mssd.ar - 1.0).abs() < 1e-12);
    assert!((out.mspd.ar - 1.0).abs() < 1e-12);
    assert!((out.ar.expect("AR") - 1.0).abs() < 1e-12);
    assert!(out.vsd_skipped.is_none());
    assert_eq!(out.counts.valid_gt_instances, 4);
    assert!((out.average_time_per_image_s - 0.5).abs() < 1e-12);
}

#[test]
fn shift_along_the_optical_axis_gives_the_predicted_error() {
    let p = plates();
    let gt = facing(0.0, 0.0, 1000.0);
    let test = full(p.scene(&[(1, gt)], 0.0));
    let d_gt = full(p.scene(&[(1, gt)], 0.0));
    let diameter = 100.0 * 2f64.sqrt();
    // 10 mm behind: same 50 × 50 pixels, |ΔD| = 10·r ≈ 0.0707·diameter (r ≤ 1.0025): only
    // τ = 0.05 counts the pixels.
    let d_est = full(p.scene(&[(1, facing(0.0, 0.0, 1010.0))], 0.0));
    let e = vsd_errors(
        &test,
        &camera(),
        &d_est,
        &d_gt,
        15.0,
        &taus(),
        Some(diameter),
    )
    .expect("ok");
    let mut want = vec![0.0; 10];
    want[0] = 1.0;
    assert_eq!(e, want);
    // 50 mm behind: 48 × 48 pixels (|x − 320.3| ≤ 23.81), 50 mm > δ so they are visible
    // only through the GT's mask; |ΔD| ≈ 0.3536·diameter: τ ≤ 0.35 count all 2304, and
    // the 2500 − 2304 = 196 GT-only pixels always count: 1.0, then 196 / 2500.
    let est50 = facing(0.0, 0.0, 1050.0);
    let d_est = full(p.scene(&[(1, est50)], 0.0));
    let e = vsd_errors(
        &test,
        &camera(),
        &d_est,
        &d_gt,
        15.0,
        &taus(),
        Some(diameter),
    )
    .expect("ok");
    let want: Vec<f64> = (0..10)
        .map(|i| if i < 7 { 1.0 } else { 196.0 / 2500.0 })
        .collect();
    assert_eq!(e, want);

    // Through evaluate: AR_VSD = 3 τ × 9 θ (0.0784 < θ for θ ≥ 0.10) / 100 = 0.27;
    // MSSD = 50 mm = 0.354·d: correct for θ ≥ 0.40 (3 of 10); MSPD ≤ 1.7 px: 10 of 10.
    let data = dataset(vec![image(0, &[(1, gt)])]);
    let depth = Depths(HashMap::from([((1, 0), p.scene(&[(1, gt)], 0.0))]));
    let inputs = VsdInputs {
        renderer: &p,
        depth: &depth,
    };
    let ests = [estimate(0, 1, &est50)];
    let out = evaluate(&data, &ests, &Params::default(), Some(inputs)).expect("ok");
    let vsd = out.vsd.as_ref().expect("VSD");
    assert!((vsd.ar - 0.27).abs() < 1e-12, "{}", vsd.ar);
    assert!((out.mssd.ar - 0.3).abs() < 1e-12 && (out.mspd.ar - 1.0).abs() < 1e-12);
    assert!((out.ar.expect("AR") - (0.27 + 0.3 + 1.0) / 3.0).abs() < 1e-12);
    // Rendering whole images instead of the projected regions changes nothing.
    let params = Params {
        vsd_region_margin_px: None,
        ..Params::default()
    };
    let again = evaluate(&data, &ests, &params, Some(inputs)).expect("ok");
    assert_eq!(again.vsd, out.vsd);
}

#[test]
fn an_occluded_object_is_judged_on_its_visible_part() {
    let p = plates();
    let gt = facing(0.0, 0.0, 1000.0);
    // The estimate is 10 mm to the left: 5 px, columns 291..=340 instead of 296..=345.
    let est = facing(-10.0, 0.0, 1000.0);
    let d_gt = full(p.scene(&[(1, gt)], 0.0));
    let d_est = full(p.scene(&[(1, est)], 0.0));
    let diameter = 100.0 * 2f64.sqrt();
    // Unoccluded (no depth around the plate): union = columns 291..=345 (55), intersection
    // 296..=340 (45), equal depths: VSD = 10/55 for every τ.
    let e = vsd_errors(
        &d_gt,
        &camera(),
        &d_est,
        &d_gt,
        15.0,
        &taus(),
        Some(diameter),
    )
    .expect("ok");
    assert!(e.iter().all(|&x| (x - 10.0 / 55.0).abs() < 1e-15), "{e:?}");
    // An occluder at 800 mm over every column x < 320: the GT is visible on 320..=345
    // (26 columns), the estimate on 320..=340 (21); its hidden part does not count:
    // VSD = 5/26.
    let mut occluded = p.scene(&[(1, gt)], 0.0);
    for y in 0..H {
        for x in 0..320 {
            occluded[(y * W + x) as usize] = 800.0;
        }
    }
    let occluded = full(occluded);
    let e = vsd_errors(
        &occluded,
        &camera(),
        &d_est,
        &d_gt,
        15.0,
        &taus(),
        Some(diameter),
    )
    .expect("ok");
    assert!(e.iter().all(|&x| (x - 5.0 / 26.0).abs() < 1e-15), "{e:?}");
    // And the exact pose under the occluder: error 0.
    let e = vsd_errors(
        &occluded,
        &camera(),
        &d_gt,
        &d_gt,
        15.0,
        &taus(),
        Some(diameter),
    )
    .expect("ok");
    assert!(e.iter().all(|&x| x == 0.0));
}

#[test]
fn renderer_failures_and_far_estimates() {
    struct Broken;
    impl DepthRenderer for Broken {
        fn render_depth(
            &self,
            _: u32,
            _: &ModelToCamera,
            _: &CameraIntrinsics,
            _: PixelRegion,
        ) -> Result<DepthMap, RenderError> {
            Err("GPU on fire".into())
        }
    }
    let p = plates();
    let gt = facing(0.0, 0.0, 1000.0);
    let data = dataset(vec![image(0, &[(1, gt)])]);
    let depth = Depths(HashMap::from([((1, 0), p.scene(&[(1, gt)], 0.0))]));
    let ests = [estimate(0, 1, &gt)];
    let e = evaluate(
        &data,
        &ests,
        &Params::default(),
        Some(VsdInputs {
            renderer: &Broken,
            depth: &depth,
        }),
    )
    .expect_err("renderer error")
    .to_string();
    assert!(
        e.contains("GPU on fire") && e.contains("scene 1 image 0"),
        "{e}"
    );
    // An estimate whose bounding sphere projects far from the GT's: VSD = 1 without
    // rendering (bop_toolkit's shortcut), so the broken renderer is never called.
    let far = [estimate(0, 1, &facing(900.0, 0.0, 1000.0))];
    let out = evaluate(
        &data,
        &far,
        &Params::default(),
        Some(VsdInputs {
            renderer: &Broken,
            depth: &depth,
        }),
    )
    .expect("no rendering needed");
    assert_eq!(out.vsd.expect("VSD").ar, 0.0);
}
