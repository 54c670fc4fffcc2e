//! PSN, attention map and attention loss tests.
#![allow(clippy::unwrap_used)]

use bipose_attention::{attention_loss, gccn_features, AttentionMapConfig, PsnConfig, Temperature};
use bipose_nn::Fwd;
use bipose_tensor::{seeded_rng, Array, Graph, ParamStore, VarBuilder};
use rand::Rng;

fn random(shape: &[usize], seed: u64) -> Array {
    let mut rng = seeded_rng(seed);
    let n: usize = shape.iter().product();
    Array::from_shape_vec(
        shape.to_vec(),
        (0..n).map(|_| rng.random_range(-1.0f32..1.0)).collect(),
    )
    .unwrap()
}

fn max_abs_diff(a: &Array, b: &Array) -> f32 {
    assert_eq!(a.shape(), b.shape());
    a.iter()
        .zip(b.iter())
        .map(|(x, y)| (x - y).abs())
        .fold(0.0, f32::max)
}

fn small() -> PsnConfig {
    PsnConfig {
        in_dim: 6,
        l1: 4,
        l2: 8,
        l3: 16,
        l4: 16,
        l5: 32,
        out: 12,
    }
}

#[test]
fn psn_names_counts_and_unit_rows() {
    let cfg = small();
    let mut store = ParamStore::new();
    let mut rng = seeded_rng(0);
    let mut vb = VarBuilder::new(&mut store, &mut rng);
    let psn = cfg.init(vb.pp("psn")).unwrap();
    assert_eq!(store.num_scalars(), 2 * cfg.num_params_branch());
    for b in ["scene", "model"] {
        for l in ["l1", "l2", "l3", "l4", "l5", "out"] {
            assert!(
                store.id(&format!("psn.{b}.{l}.weight")).is_some(),
                "{b}.{l}"
            );
        }
    }
    // Pseudo-siamese: the two branches have separate weights.
    assert_ne!(
        store.value(psn.scene.l1.weight),
        store.value(psn.model.l1.weight)
    );
    assert_eq!(
        store.value(psn.scene.out.weight).shape(),
        &[12, 4 + 8 + 16 + 2 * 32]
    );
    let g = Graph::no_grad();
    let f = Fwd::new(&g, &store);
    let (a, b) = psn
        .forward(
            &f,
            g.constant(random(&[10, 6], 1)),
            g.constant(random(&[7, 6], 2)),
        )
        .unwrap();
    let (a, b) = (a.value(), b.value());
    assert_eq!(a.shape(), &[10, 12]);
    assert_eq!(b.shape(), &[7, 12]);
    for row in a.outer_iter().chain(b.outer_iter()) {
        let n: f32 = row.iter().map(|v| v * v).sum::<f32>().sqrt();
        assert!((n - 1.0).abs() < 1e-4, "row norm {n}");
    }
}

#[test]
fn psn_split_equals_literal_and_exterior_matters() {
    let cfg = small();
    let mut store = ParamStore::new();
    let mut rng = seeded_rng(3);
    let mut vb = VarBuilder::new(&mut store, &mut rng);
    let psn = cfg.init(vb.pp("psn")).unwrap();
    let g = Graph::no_grad();
    let f = Fwd::new(&g, &store);
    let xs = g.constant(random(&[10, 6], 4));
    let xm = g.constant(random(&[10, 6], 5));
    let s = psn.scene.local(&f, xs).unwrap();
    let m = psn.model.local(&f, xm).unwrap();
    let fast = psn.scene.finish(&f, s.pre, m.global).unwrap().value();
    let lit = psn.scene.forward_literal(&f, xs, m.global).unwrap().value();
    assert!(max_abs_diff(&fast, &lit) < 1e-5);
    // A different model point set changes the scene features only through g_other.
    let m2 = psn
        .model
        .local(&f, g.constant(random(&[10, 6], 6)))
        .unwrap();
    let other = psn.scene.finish(&f, s.pre, m2.global).unwrap().value();
    assert!(max_abs_diff(&fast, &other) > 1e-4);
}

#[test]
fn attention_rows_sum_to_one_and_temperature_sharpens() {
    let store = ParamStore::new();
    let g = Graph::no_grad();
    let f = Fwd::new(&g, &store);
    let (a, b) = gccn_features(
        g.constant(random(&[6, 5], 7)),
        g.constant(random(&[9, 5], 8)),
    )
    .unwrap();
    let mut empty = ParamStore::new();
    let mut rng = seeded_rng(0);
    let map1 = AttentionMapConfig {
        temperature: Temperature::Fixed { tau: 1.0 },
    }
    .init(VarBuilder::new(&mut empty, &mut rng))
    .unwrap();
    let map01 = AttentionMapConfig {
        temperature: Temperature::Fixed { tau: 0.1 },
    }
    .init(VarBuilder::new(&mut empty, &mut rng))
    .unwrap();
    assert_eq!(empty.num_scalars(), 0);
    let m1 = map1.forward(&f, a, b).unwrap().value();
    let m01 = map01.forward(&f, a, b).unwrap().value();
    assert_eq!(m1.shape(), &[6, 9]);
    for row in m1.outer_iter() {
        assert!((row.sum() - 1.0).abs() < 1e-5);
    }
    let max1 = m1.iter().cloned().fold(0.0, f32::max);
    let max01 = m01.iter().cloned().fold(0.0, f32::max);
    // Cosine logits in [−1, 1]: τ = 1 keeps the map nearly flat (max ≤ e²/(e² + 8e⁻²) < 1), τ = 0.1 sharpens it.
    assert!(max01 > max1, "{max01} vs {max1}");
    assert!(AttentionMapConfig {
        temperature: Temperature::Fixed { tau: 0.0 }
    }
    .init(VarBuilder::new(&mut empty, &mut rng))
    .is_err());
}

#[test]
fn learnable_temperature_is_log_tau_and_gets_gradient() {
    let mut store = ParamStore::new();
    let mut rng = seeded_rng(0);
    let mut vb = VarBuilder::new(&mut store, &mut rng);
    let map = AttentionMapConfig {
        temperature: Temperature::Learnable { init: 0.1 },
    }
    .init(vb.pp("attention"))
    .unwrap();
    let id = store.id("attention.log_tau").unwrap();
    assert!((store.value(id)[[0]] - 0.1f32.ln()).abs() < 1e-6);
    let g = Graph::new();
    let f = Fwd::new(&g, &store);
    let (a, b) = gccn_features(
        g.constant(random(&[5, 4], 1)),
        g.constant(random(&[5, 4], 2)),
    )
    .unwrap();
    let m = map.forward(&f, a, b).unwrap();
    let w = g.constant(Array::from_elem(vec![5, 5], 0.2));
    let loss = attention_loss(m, w).unwrap();
    let grads = g.backward(loss).unwrap();
    let gt = grads.params().get(id).unwrap()[[0]];
    assert!(gt.is_finite() && gt.abs() > 0.0);
    // Finite difference on log τ (f32, step 1e-2, relative tolerance 5 %).
    let eval = |lt: f32| {
        let mut s2 = ParamStore::new();
        let mut r2 = seeded_rng(0);
        let mut vb2 = VarBuilder::new(&mut s2, &mut r2);
        let map2 = AttentionMapConfig {
            temperature: Temperature::Learnable { init: lt.exp() },
        }
        .init(vb2.pp("attention"))
        .unwrap();
        let g2 = Graph::no_grad();
        let f2 = Fwd::new(&g2, &s2);
        let (a, b) = gccn_features(
            g2.constant(random(&[5, 4], 1)),
            g2.constant(random(&[5, 4], 2)),
        )
        .unwrap();
        let m = map2.forward(&f2, a, b).unwrap();
        attention_loss(m, g2.constant(Array::from_elem(vec![5, 5], 0.2)))
            .unwrap()
            .item()
            .unwrap() as f64
    };
    let lt = 0.1f32.ln();
    let h = 1e-2f32;
    let fd = (eval(lt + h) - eval(lt - h)) / (2.0 * h as f64);
    assert!(
        ((fd - gt as f64) / fd).abs() < 0.05,
        "fd {fd} vs analytic {gt}"
    );
}

#[test]
fn attention_loss_is_mean_square() {
    let g = Graph::no_grad();
    let m = g.constant(Array::from_shape_vec(vec![2, 2], vec![0.5, 0.5, 1.0, 0.0]).unwrap());
    let w = g.constant(Array::from_shape_vec(vec![2, 2], vec![1.0, 0.0, 1.0, 0.0]).unwrap());
    // ((0.5)² + (0.5)² + 0 + 0) / 4 = 0.125
    assert!((attention_loss(m, w).unwrap().item().unwrap() - 0.125).abs() < 1e-7);
    let bad = g.constant(Array::zeros(vec![2, 3]));
    assert!(attention_loss(m, bad).is_err());
}
