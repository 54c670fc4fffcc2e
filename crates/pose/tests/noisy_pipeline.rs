//! End-to-end: noisy oriented correspondences → candidates → filter → fusion.
//!
//! 500 random cases (fixed seed) on an asymmetric ellipsoid: 2 mm Gaussian
//! noise (per axis) on the observed and predicted points, σ = 0.03 per normal
//! component (≈ 2.4° mean tilt),
//! 20 % of the correspondences replaced by random outliers. The fused pose
//! must land within 1 cm and 2° on ≥ 95 % of the cases. To stay fast in CI
//! the test uses N = 300 correspondences and 30 FPS points per run
//! (870 pairs) instead of BiCo-Net's 1000 and 100; the full-size variant is
//! `#[ignore]`d (see `noisy_correspondences_full_size`).

#![allow(clippy::unwrap_used)]

use bipose_geom::rotation::{random_rotation, rotation_error_deg};
use bipose_geom::ModelToCamera;
use bipose_pose::{correspondence_candidates, fuse, CandidateParams, Fusion};
use bipose_ppf::OrientedPoint;
use nalgebra::Vector3;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal};

fn gauss3(rng: &mut ChaCha8Rng, d: &Normal<f64>) -> Vector3<f64> {
    Vector3::new(d.sample(rng), d.sample(rng), d.sample(rng))
}

/// Points on an ellipsoid with semi-axes (8, 5, 3) cm and their true unit normals.
fn ellipsoid(rng: &mut ChaCha8Rng, n: usize) -> Vec<OrientedPoint> {
    let a = Vector3::new(0.08, 0.05, 0.03);
    let unit = Normal::new(0.0, 1.0).unwrap();
    (0..n)
        .map(|_| {
            let d = gauss3(rng, &unit).normalize();
            let p = d.component_mul(&a);
            let nrm =
                Vector3::new(p.x / (a.x * a.x), p.y / (a.y * a.y), p.z / (a.z * a.z)).normalize();
            OrientedPoint::new(p, nrm)
        })
        .collect()
}

/// Runs `cases` random cases with `n` correspondences and `num_fps` FPS points
/// per run; returns how many fused poses land within 1 cm and 2°.
fn run_cases(cases: usize, n: usize, num_fps: usize) -> usize {
    let mut rng = ChaCha8Rng::seed_from_u64(2024);
    let pos_noise = Normal::new(0.0, 0.002).unwrap();
    let nrm_noise = Normal::new(0.0, 0.03).unwrap();
    let mut ok = 0;
    let mut worst_ok_deg: f64 = 0.0;
    for case in 0..cases {
        let model = ellipsoid(&mut rng, n);
        let gt = ModelToCamera::new(
            random_rotation(&mut rng),
            bipose_testkit::random_centered(&mut rng) * 0.1,
        );
        let mut scene = Vec::with_capacity(n);
        let mut canon = Vec::with_capacity(n);
        for m in &model {
            let sp = gt.apply(&m.p) + gauss3(&mut rng, &pos_noise);
            let sn = gt.rotate(&(m.n + gauss3(&mut rng, &nrm_noise)).normalize());
            scene.push(OrientedPoint::new(sp, sn));
            if rng.random::<f64>() < 0.2 {
                // Outlier: a random point in the bounding box, random normal.
                let p = bipose_testkit::random_centered(&mut rng)
                    .component_mul(&Vector3::new(0.16, 0.10, 0.06));
                let nn = gauss3(&mut rng, &Normal::new(0.0, 1.0).unwrap()).normalize();
                canon.push(OrientedPoint::new(p, nn));
            } else {
                let cp = m.p + gauss3(&mut rng, &pos_noise);
                let cn = (m.n + gauss3(&mut rng, &nrm_noise)).normalize();
                canon.push(OrientedPoint::new(cp, cn));
            }
        }
        let p = CandidateParams {
            num_fps,
            seed: case as u64,
            ..Default::default()
        };
        let out = correspondence_candidates(&scene, &canon, &p).expect("candidates");
        let poses: Vec<ModelToCamera> = out.candidates.iter().map(|c| c.pose).collect();
        let fused = fuse(&poses, &Fusion::MeanSo3).expect("fusion");
        let re = rotation_error_deg(&fused.pose.cam_r_model, &gt.cam_r_model);
        let te = (fused.pose.cam_t_model - gt.cam_t_model).norm();
        if re < 2.0 && te < 0.01 {
            ok += 1;
            worst_ok_deg = worst_ok_deg.max(re);
        }
    }
    eprintln!(
        "noisy pipeline (N = {n}, FPS {num_fps}): {ok}/{cases} within 1 cm and 2° (worst passing rotation error {worst_ok_deg:.2}°)"
    );
    ok
}

#[test]
fn noisy_correspondences_fuse_within_1cm_2deg() {
    let cases = 500;
    let ok = run_cases(cases, 300, 30);
    assert!(
        ok * 100 >= cases * 95,
        "only {ok}/{cases} cases within 1 cm and 2°"
    );
}

/// The same at BiCo-Net's sizes (N = 1000, FPS 100, 9900 pairs), 100 cases.
/// Slow at opt-level 1; run with
/// `cargo test --release -p bipose-pose --test noisy_pipeline -- --ignored --nocapture`.
#[test]
#[ignore = "full BiCo-Net sizes, ~3 s in release; run with --ignored"]
fn noisy_correspondences_full_size() {
    let cases = 100;
    let ok = run_cases(cases, 1000, 100);
    assert!(
        ok * 100 >= cases * 95,
        "only {ok}/{cases} cases within 1 cm and 2°"
    );
}
