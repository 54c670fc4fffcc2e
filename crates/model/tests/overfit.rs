//! Overfit: the tiny network memorises 4 procedural samples (ellipsoids with random colours at
//! known poses): the summed loss falls at least 20× and the fused pose of every sample is within
//! 5 mm and 2° of its ground truth. Measured 35–43 s with `--release` on the 2-core dev VM under
//! load (about 2.5 min in the opt-level-1 test profile).
#![allow(clippy::unwrap_used)]

mod common;

use bipose_model::{infer, train_step, ModelCache, ModelConfig, ModelInput, Network, TrainItem};
use bipose_tensor::{seeded_rng, Adam, AdamConfig, ParamStore};
use std::time::Instant;

fn rotation_error_deg(a: &nalgebra::Matrix3<f64>, b: &nalgebra::Matrix3<f64>) -> f64 {
    let c = ((a.transpose() * b).trace() - 1.0) / 2.0;
    c.clamp(-1.0, 1.0).acos().to_degrees()
}

#[test]
fn tiny_memorises_four_samples() {
    let cfg = ModelConfig::tiny();
    let mut store = ParamStore::new();
    let mut rng = seeded_rng(3);
    let net = Network::new(&cfg, &mut store, &mut rng).unwrap();
    let objs = [
        common::object(cfg.object_ids[0], cfg.n_points, 10),
        common::object(cfg.object_ids[1], cfg.n_points, 11),
    ];
    let poses = [
        common::pose([0.3, -0.4, 0.2], [0.02, -0.01, 0.55]),
        common::pose([-1.0, 0.5, 2.0], [-0.03, 0.02, 0.7]),
        common::pose([2.2, 0.1, -0.7], [0.0, 0.03, 0.6]),
        common::pose([0.9, -1.3, 0.4], [0.01, 0.0, 0.8]),
    ];
    let samples: Vec<_> = poses
        .iter()
        .enumerate()
        .map(|(k, p)| common::sample(&cfg, &objs[k % 2], p, 100 + k as u64))
        .collect();
    let items: Vec<TrainItem<'_>> = samples
        .iter()
        .enumerate()
        .map(|(k, s)| TrainItem {
            sample: s,
            model: &objs[k % 2],
            symmetries: &[],
        })
        .collect();

    let mut adam = Adam::new(AdamConfig {
        lr: 2e-3,
        ..AdamConfig::default()
    });
    let start = Instant::now();
    let first = train_step(&net, &store, &items, 0).unwrap().total().total;
    let mut last = first;
    let steps = 900;
    for step in 0..steps {
        let lr = if step < 600 {
            2e-3
        } else if step < 800 {
            6e-4
        } else {
            2e-4
        };
        let out = train_step(&net, &store, &items, 0).unwrap();
        last = out.total().total;
        adam.step(&mut store, &out.grads, lr).unwrap();
        if step % 100 == 0 {
            eprintln!(
                "step {step}: loss {last:.5} {:?} ({:.1} s)",
                out.total(),
                start.elapsed().as_secs_f64()
            );
        }
    }
    let ratio = first / last;
    eprintln!(
        "loss {first:.4} → {last:.5} (×{ratio:.1}) in {:.1} s",
        start.elapsed().as_secs_f64()
    );
    assert!(ratio >= 20.0, "loss fell only {ratio:.1}×");

    for (k, s) in samples.iter().enumerate() {
        let obj = &objs[k % 2];
        let cache = ModelCache::build(
            &net,
            &store,
            obj.obj_id,
            &ModelInput::from_object(&cfg, obj).unwrap(),
        )
        .unwrap();
        let inf = infer(&net, &store, s, obj, &cache).unwrap();
        let gt = s.gt.unwrap();
        let te_mm = (inf.pose.cam_t_model - gt.cam_t_model).norm() * 1e3;
        let re = rotation_error_deg(&inf.pose.cam_r_model, &gt.cam_r_model);
        eprintln!(
            "sample {k}: {te_mm:.2} mm, {re:.2}°, candidates {:?}",
            inf.pose_step.num_candidates
        );
        assert!(
            te_mm < 5.0 && re < 2.0,
            "sample {k}: {te_mm:.2} mm, {re:.2}°"
        );
    }
}
