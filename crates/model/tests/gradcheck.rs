//! Finite-difference check of the gradient through the whole tiny network: for parameters of
//! every layer type (convolutions, depthwise convolution, LayerNorm, layer scale, pointwise layers
//! of the encoders, PSN, learnable temperature, globals, heads and the object-specific last layer)
//! the analytic directional derivative `∇L·v` of the total loss along a random direction `v`
//! (signs of the gradient, magnitudes in [0.5, 1]) must match the central difference
//! `(L(θ + h·v) − L(θ − h·v)) / 2h`.
//!
//! f32 tolerance: h is chosen so the loss moves by about 10⁻⁴; the f32 rounding noise of the loss
//! (≈ 10⁻⁸) then gives ≈ 10⁻⁴ relative error, curvature (sharp softmax, ReLU kinks) a few percent.
//! A tensor passes when `|fd − analytic| ≤ 0.05·max(|fd|, |analytic|) + 2·10⁻⁵`, and at least 80 %
//! of the checked derivatives must exceed 10⁻⁴ (so the check cannot pass on zeros).
#![allow(clippy::unwrap_used)]

mod common;

use bipose_model::{sample_loss, ModelConfig, Network, TrainItem};
use bipose_nn::Fwd;
use bipose_tensor::{seeded_rng, Graph, ParamStore};

#[test]
fn whole_network_gradient_matches_finite_differences() {
    let mut cfg = ModelConfig::tiny();
    cfg.attention.map.temperature = bipose_attention::Temperature::Learnable { init: 0.05 };
    cfg.loss.phi = [1.0, 1.0, 1.0, 1.0]; // weight the attention term up so its path is visible
    cfg.cnn.layer_scale_init = 1.0; // so the ConvNeXt branch's derivatives rise above f32 noise
    let mut store = ParamStore::new();
    let mut rng = seeded_rng(11);
    let net = Network::new(&cfg, &mut store, &mut rng).unwrap();
    let obj = common::object(cfg.object_ids[0], cfg.n_points, 1);
    let s = common::sample(
        &cfg,
        &obj,
        &common::pose([0.2, 0.4, -0.1], [0.0, 0.01, 0.5]),
        2,
    );
    let item = TrainItem {
        sample: &s,
        model: &obj,
        symmetries: &[],
    };

    let g = Graph::new();
    let f = Fwd::new(&g, &store);
    let (loss, _, _) = sample_loss(&net, &f, &item, 0).unwrap();
    let grads = g.backward(loss).unwrap().into_params();
    drop(g);

    let eval = |store: &ParamStore| -> f64 {
        let g = Graph::no_grad();
        let f = Fwd::new(&g, store);
        sample_loss(&net, &f, &item, 0).unwrap().1.total as f64
    };
    let names = [
        "cnn.stem.weight",
        "cnn.stage1.0.dw.weight",
        "cnn.stage1.0.norm.weight",
        "cnn.stage2.0.gamma",
        "cnn.stage2.0.pw1.weight",
        "cnn.dec2.weight",
        "scene_encoder.col1.weight",
        "scene_encoder.fuse.weight",
        "model_encoder.geo1.weight",
        "psn.scene.l1.weight",
        "psn.model.out.weight",
        "attention.log_tau",
        "glob_s.0.weight",
        "glob_m.1.bias",
        "head_s2m.l1.weight",
        "head_reg.l2.weight",
        "head_m2s.l3.bias",
        "head_reg.l4.weight",
    ];
    let mut checked = 0;
    let mut nonzero = 0;
    let mut failures = Vec::new();
    let mut report = Vec::new();
    let mut pick = seeded_rng(5);
    for name in names {
        let id = store
            .id(name)
            .unwrap_or_else(|| panic!("no parameter {name}"));
        let len = store.value(id).len();
        let gv = grads
            .get(id)
            .unwrap_or_else(|| panic!("no gradient for {name}"))
            .as_slice()
            .unwrap()
            .to_vec();
        // Object 0's rows of the last layer are the first k·in entries; other objects get none.
        let limit = if name.ends_with("l4.weight") {
            7 * cfg.heads.hidden[2]
        } else {
            len
        };
        // Directional derivative along a random direction v over the whole tensor:
        // analytic ∇L·v against (L(θ + h·v) − L(θ − h·v)) / 2h.
        let v: Vec<f32> = (0..len)
            .map(|j| {
                if j < limit {
                    gv[j].signum() * rand::Rng::random_range(&mut pick, 0.5f32..1.0)
                } else {
                    0.0
                }
            })
            .collect();
        let an: f64 = gv
            .iter()
            .zip(&v)
            .map(|(a, b)| (*a as f64) * (*b as f64))
            .sum();
        let orig = store.value(id).clone();
        // Step sized so the loss moves by about 10⁻⁴ (above f32 noise, small against curvature).
        let h = (1e-4 / an.abs().max(1e-12)).clamp(1e-5, 2e-3) as f32;
        let shifted = |sign: f32| {
            let mut x = orig.clone();
            for (xi, vi) in x.as_slice_mut().unwrap().iter_mut().zip(&v) {
                *xi += sign * h * vi;
            }
            x
        };
        *store.value_mut(id) = shifted(1.0);
        let lp = eval(&store);
        *store.value_mut(id) = shifted(-1.0);
        let lm = eval(&store);
        *store.value_mut(id) = orig;
        let fd = (lp - lm) / (2.0 * h as f64);
        checked += 1;
        if fd.abs().max(an.abs()) > 1e-4 {
            nonzero += 1;
        }
        report.push(format!("{name}: fd {fd:.6} vs analytic {an:.6}"));
        if (fd - an).abs() > 0.05 * fd.abs().max(an.abs()) + 2e-5 {
            failures.push(format!("{name}: fd {fd:.6} vs analytic {an:.6}"));
        }
        if name.ends_with("l4.weight") {
            // The other object's rows get exactly zero gradient.
            assert!(
                gv[limit..].iter().all(|v| *v == 0.0),
                "{name}: other objects' rows have gradient"
            );
        }
    }
    eprintln!("{}", report.join("\n"));
    assert!(
        failures.is_empty(),
        "{} of {checked} mismatches:\n{}",
        failures.len(),
        failures.join("\n")
    );
    assert!(
        nonzero * 10 >= checked * 8,
        "only {nonzero} of {checked} derivatives are non-negligible"
    );
}
