//! Layer tests: parameter names, the split-bias path against the literal concatenation, shapes,
//! and a finite-difference check of the gather.
#![allow(clippy::unwrap_used)]

use bipose_nn::{gather_rows, Fwd, Input, LinearConfig, MlpConfig, PointNetFusionConfig};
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

#[test]
fn linear_registers_weight_and_bias_with_torch_bound() {
    let mut store = ParamStore::new();
    let mut rng = seeded_rng(1);
    let mut vb = VarBuilder::new(&mut store, &mut rng);
    let l = LinearConfig::new(16, 8)
        .init(vb.pp("enc").pp("geo1"))
        .unwrap();
    assert_eq!(
        store.names(),
        vec!["enc.geo1.weight".to_string(), "enc.geo1.bias".to_string()]
    );
    assert_eq!(store.value(l.weight).shape(), &[8, 16]);
    let bound = 0.25 + 1e-6;
    assert!(store.value(l.weight).iter().all(|v| v.abs() <= bound));
    assert!(store.value(l.weight).iter().any(|v| v.abs() > 0.05));
    assert_eq!(LinearConfig::new(16, 8).num_params(), store.num_scalars());
}

#[test]
fn split_bias_equals_concatenation() {
    let mut store = ParamStore::new();
    let mut rng = seeded_rng(2);
    let mut vb = VarBuilder::new(&mut store, &mut rng);
    let l = LinearConfig::new(5 + 3 + 4, 7).init(vb.pp("l")).unwrap();
    let g = Graph::no_grad();
    let f = Fwd::new(&g, &store);
    let p1 = g.constant(random(&[9, 5], 3));
    let gvec = g.constant(random(&[1, 3], 4));
    let p2 = g.constant(random(&[9, 4], 5));
    let parts = [Input::Points(p1), Input::Broadcast(gvec), Input::Points(p2)];
    let fast = l.forward_parts(&f, &parts).unwrap().value();
    let lit = l.forward_concat(&f, 9, &parts).unwrap().value();
    assert_eq!(fast.shape(), &[9, 7]);
    assert!(max_abs_diff(&fast, &lit) < 1e-5);
    // Column partition: [p1] with bias + [g, p2] without gives the same.
    let a = l.forward_columns(&f, 0, &parts[..1], true).unwrap();
    let b = l.forward_columns(&f, 5, &parts[1..], false).unwrap();
    let sum = a.add(b).unwrap().value();
    assert!(max_abs_diff(&fast, &sum) < 1e-5);
    // Wrong widths are an error, not a panic.
    assert!(l.forward_parts(&f, &parts[..2]).is_err());
}

#[test]
fn split_bias_gradients_equal_concatenation() {
    let mut store = ParamStore::new();
    let mut rng = seeded_rng(6);
    let mut vb = VarBuilder::new(&mut store, &mut rng);
    let l = LinearConfig::new(6, 4).init(vb.pp("l")).unwrap();
    let run = |fast: bool| {
        let g = Graph::new();
        let f = Fwd::new(&g, &store);
        let p = g.constant(random(&[5, 4], 7));
        let v = g.constant(random(&[1, 2], 8));
        let parts = [Input::Points(p), Input::Broadcast(v)];
        let y = if fast {
            l.forward_parts(&f, &parts).unwrap()
        } else {
            l.forward_concat(&f, 5, &parts).unwrap()
        };
        let loss = y.mul(y).unwrap().sum_all();
        let gr = g.backward(loss).unwrap().into_params();
        (
            gr.get(l.weight).unwrap().clone(),
            gr.get(l.bias.unwrap()).unwrap().clone(),
        )
    };
    let (wf, bf) = run(true);
    let (wl, bl) = run(false);
    assert!(max_abs_diff(&wf, &wl) < 1e-4);
    assert!(max_abs_diff(&bf, &bl) < 1e-4);
}

#[test]
fn mlp_names_and_shape() {
    let mut store = ParamStore::new();
    let mut rng = seeded_rng(3);
    let mut vb = VarBuilder::new(&mut store, &mut rng);
    let cfg = MlpConfig::new(&[4, 8, 2]);
    let mlp = cfg.init(vb.pp("m")).unwrap();
    assert_eq!(
        store.names(),
        vec!["m.0.weight", "m.0.bias", "m.1.weight", "m.1.bias"]
    );
    assert_eq!(cfg.num_params(), store.num_scalars());
    let g = Graph::no_grad();
    let f = Fwd::new(&g, &store);
    let y = mlp.forward(&f, g.constant(random(&[3, 4], 1))).unwrap();
    assert_eq!(y.shape(), vec![3, 2]);
    // No ReLU on the last layer: some outputs are negative for random inputs and weights.
    let y = mlp
        .forward(&f, g.constant(random(&[64, 4], 2)))
        .unwrap()
        .value();
    assert!(y.iter().any(|v| *v < 0.0));
    assert!(MlpConfig::new(&[4])
        .init(VarBuilder::new(&mut ParamStore::new(), &mut seeded_rng(0)))
        .is_err());
}

#[test]
fn pointnet_fast_equals_literal_and_counts_params() {
    let cfg = PointNetFusionConfig {
        geo_in: 6,
        col_in: 4,
        w1: 8,
        w2: 16,
        w3: 32,
        w4: 64,
        out: 24,
    };
    let mut store = ParamStore::new();
    let mut rng = seeded_rng(4);
    let mut vb = VarBuilder::new(&mut store, &mut rng);
    let enc = cfg.init(vb.pp("scene_encoder")).unwrap();
    assert_eq!(cfg.num_params(), store.num_scalars());
    let names = store.names();
    for l in ["geo1", "geo2", "col1", "col2", "glob1", "glob2", "fuse"] {
        assert!(names.contains(&format!("scene_encoder.{l}.weight")), "{l}");
    }
    assert_eq!(
        store.value(enc.fuse.weight).shape(),
        &[24, 2 * 8 + 2 * 16 + 64]
    );
    let g = Graph::no_grad();
    let f = Fwd::new(&g, &store);
    let geo = g.constant(random(&[20, 6], 5));
    let col = g.constant(random(&[20, 4], 6));
    let a = enc.forward(&f, geo, col).unwrap().value();
    let b = enc.forward_literal(&f, geo, col).unwrap().value();
    assert_eq!(a.shape(), &[20, 24]);
    assert!(max_abs_diff(&a, &b) < 1e-5);
    assert!(enc.forward(&f, col, geo).is_err());
}

#[test]
fn paper_encoder_sizes_match_architecture() {
    // architecture.md §3.2: [p1, p2, pool] is 1408 channels.
    assert_eq!(PointNetFusionConfig::paper(32).fuse_in(), 1408);
}

#[test]
fn gather_picks_pixels_and_scatters_gradient() {
    // map [1, 2, 2, 3]: channel c, pixel p has value 10c + p.
    let mut v = Vec::new();
    for c in 0..2 {
        for p in 0..6 {
            v.push((10 * c + p) as f32);
        }
    }
    let g = Graph::new();
    let map = g.variable(Array::from_shape_vec(vec![1, 2, 2, 3], v).unwrap());
    let e = gather_rows(map, &[5, 0, 5]).unwrap();
    let ev = e.value();
    assert_eq!(ev.shape(), &[3, 2]);
    assert!(
        (ev[[0, 0]] - 5.0).abs() < 1e-6
            && (ev[[0, 1]] - 15.0).abs() < 1e-6
            && (ev[[1, 1]] - 10.0).abs() < 1e-6
    );
    // d/dmap sum(e) counts how often each pixel was picked: pixel 5 twice, pixel 0 once.
    let gr = g.backward(e.sum_all()).unwrap();
    let gm = gr.get(map).unwrap();
    assert!(
        (gm[[0, 0, 1, 2]] - 2.0).abs() < 1e-6
            && (gm[[0, 1, 0, 0]] - 1.0).abs() < 1e-6
            && gm[[0, 0, 0, 1]].abs() < 1e-6
    );
    assert!(gather_rows(map, &[6]).is_err());
}

#[test]
fn colour_cnn_shapes_names_and_gathered_last_conv() {
    let cfg = bipose_nn::ColourCnnConfig {
        c1: 4,
        c2: 8,
        blocks: 1,
        emb: 3,
        expansion: 2,
        kernel: 7,
        layer_scale_init: 0.5,
        align_corners: false,
    };
    let mut store = ParamStore::new();
    let mut rng = seeded_rng(9);
    let mut vb = VarBuilder::new(&mut store, &mut rng);
    let cnn = cfg.init(vb.pp("cnn")).unwrap();
    assert_eq!(cfg.num_params(), store.num_scalars());
    assert!(
        store.id("cnn.stage1.0.dw.weight").is_some() && store.id("cnn.stage2.0.gamma").is_some()
    );
    let g = Graph::new();
    let f = Fwd::new(&g, &store);
    let rgb = g.constant(random(&[1, 3, 16, 16], 10));
    let full = cnn.forward(&f, rgb).unwrap();
    assert_eq!(full.shape(), vec![1, 3, 16, 16]);
    // Border and interior pixels, one repeated.
    let choose = [0usize, 15, 17, 120, 255, 240, 17];
    let a = gather_rows(full, &choose).unwrap();
    let b = cnn.forward_at(&f, rgb, &choose).unwrap();
    assert!(max_abs_diff(&a.value(), &b.value()) < 1e-5);
    // Same gradient on the last kernel through both paths.
    let ga = g.backward(a.sum_all()).unwrap().into_params();
    let gb = g.backward(b.sum_all()).unwrap().into_params();
    assert!(max_abs_diff(ga.get(cnn.dec2.0).unwrap(), gb.get(cnn.dec2.0).unwrap()) < 1e-4);
    assert!(max_abs_diff(ga.get(cnn.stem.0).unwrap(), gb.get(cnn.stem.0).unwrap()) < 1e-4);
    assert!(cnn
        .forward(&f, g.constant(random(&[1, 3, 12, 12], 1)))
        .is_err());
}
