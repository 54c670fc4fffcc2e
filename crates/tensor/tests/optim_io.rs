//! Optimisers, schedule, accumulation, clipping and safetensors round trips.

#![allow(clippy::unwrap_used, clippy::cloned_ref_to_slice_refs)]

mod common;
use std::collections::BTreeMap;

/// Writes a test file (the crate itself writes no files; the checkpoint writes atomically).
fn write_file(path: &std::path::Path, bytes: Vec<u8>) {
    std::fs::write(path, bytes).unwrap();
}

use bipose_tensor::{
    seeded_rng, Adam, AdamConfig, Array, GradAccumulator, Graph, Init, ParamGrads, ParamId,
    ParamStore, StepSchedule, TensorError, VarBuilder,
};
use common::*;

fn tmpdir(tag: &str) -> std::path::PathBuf {
    let d = std::env::temp_dir().join(format!("bipose-tensor-test-{tag}-{}", std::process::id()));
    std::fs::create_dir_all(&d).unwrap();
    d
}

#[test]
fn adam_first_step_by_hand() {
    // Step 1: m = (1−β₁)g, v = (1−β₂)g², m̂ = g, v̂ = g² → θ₁ = θ₀ − lr·g/(|g| + ε).
    let mut store = ParamStore::new();
    let id = store
        .add(
            "w",
            Array::from_shape_vec(vec![2], vec![1.0, -1.0]).unwrap(),
        )
        .unwrap();
    let mut grads = ParamGrads::new();
    grads.accumulate(id, Array::from_shape_vec(vec![2], vec![0.5, -2.0]).unwrap());
    let mut adam = Adam::new(AdamConfig::default());
    adam.step(&mut store, &grads, 0.1).unwrap();
    let w = store.value(id);
    assert!(
        (w[0] - (1.0 - 0.1)).abs() < 1e-6 && (w[1] - (-1.0 + 0.1)).abs() < 1e-6,
        "{w}"
    );
    assert_eq!(adam.step_count(), 1);
}

#[test]
fn weight_decay_forms() {
    // Zero gradient: AdamW shrinks θ by (1 − lr·λ); Adam-L2 sees g = λθ → moves by lr·sign(θ).
    let mk = || {
        let mut s = ParamStore::new();
        let id = s.add("w", Array::from_elem(vec![1], 2.0)).unwrap();
        let mut g = ParamGrads::new();
        g.accumulate(id, Array::zeros(vec![1]));
        (s, id, g)
    };
    let (mut s, id, g) = mk();
    Adam::new(AdamConfig::adamw(0.1, 0.5))
        .step(&mut s, &g, 0.1)
        .unwrap();
    assert!((s.value(id)[0] - 2.0 * (1.0 - 0.05)).abs() < 1e-6);
    let (mut s, id, g) = mk();
    let cfg = AdamConfig {
        weight_decay: 0.5,
        ..AdamConfig::default()
    };
    Adam::new(cfg).step(&mut s, &g, 0.1).unwrap();
    assert!((s.value(id)[0] - 1.9).abs() < 1e-5);
}

#[test]
fn adam_minimises_quadratic() {
    // f(θ) = Σ (θ − c)²
    let c = rand_array(&[5], 1, -3.0, 3.0);
    let mut store = ParamStore::new();
    let id = store.add("theta", Array::zeros(vec![5])).unwrap();
    let mut adam = Adam::new(AdamConfig::default());
    for _ in 0..600 {
        let g = Graph::new();
        let t = g.param(&store, id);
        let d = t.sub(g.constant(c.clone())).unwrap();
        let loss = d.mul(d).unwrap().sum_all();
        let grads = g.backward(loss).unwrap().into_params();
        drop(g);
        adam.step(&mut store, &grads, 0.05).unwrap();
    }
    for (a, b) in store.value(id).iter().zip(c.iter()) {
        assert!((a - b).abs() < 1e-2, "{a} vs {b}");
    }
}

fn xor_mlp(store: &mut ParamStore, seed: u64) -> [ParamId; 4] {
    let mut rng = seeded_rng(seed);
    let mut vb = VarBuilder::new(store, &mut rng);
    let mut l1 = vb.pp("l1");
    let w1 = l1
        .get("weight", &[8, 2], Init::KaimingUniform { fan_in: 2 })
        .unwrap();
    let b1 = l1
        .get("bias", &[8], Init::KaimingUniform { fan_in: 2 })
        .unwrap();
    let mut l2 = vb.pp("l2");
    let w2 = l2
        .get("weight", &[1, 8], Init::KaimingUniform { fan_in: 8 })
        .unwrap();
    let b2 = l2
        .get("bias", &[1], Init::KaimingUniform { fan_in: 8 })
        .unwrap();
    [w1, b1, w2, b2]
}

#[test]
fn two_layer_mlp_learns_xor() {
    let x = Array::from_shape_vec(vec![4, 2], vec![0., 0., 0., 1., 1., 0., 1., 1.]).unwrap();
    let y = Array::from_shape_vec(vec![4, 1], vec![0., 1., 1., 0.]).unwrap();
    let mut store = ParamStore::new();
    let [w1, b1, w2, b2] = xor_mlp(&mut store, 3);
    let mut adam = Adam::new(AdamConfig::default());
    let mut last = f32::INFINITY;
    for _ in 0..800 {
        let g = Graph::new();
        let h = g
            .constant(x.clone())
            .linear(g.param(&store, w1), Some(g.param(&store, b1)))
            .unwrap()
            .tanh();
        let p = h
            .linear(g.param(&store, w2), Some(g.param(&store, b2)))
            .unwrap()
            .sigmoid();
        let d = p.sub(g.constant(y.clone())).unwrap();
        let loss = d.mul(d).unwrap().mean_all();
        last = loss.item().unwrap();
        let grads = g.backward(loss).unwrap().into_params();
        drop(g);
        adam.step(&mut store, &grads, 0.05).unwrap();
    }
    let g = Graph::no_grad();
    let h = g
        .constant(x)
        .linear(g.param(&store, w1), Some(g.param(&store, b1)))
        .unwrap()
        .tanh();
    let p = h
        .linear(g.param(&store, w2), Some(g.param(&store, b2)))
        .unwrap()
        .sigmoid();
    let pv = p.value();
    for (pi, yi) in pv.iter().zip(y.iter()) {
        assert!(
            (pi - yi).abs() < 0.2,
            "prediction {pi} for target {yi} (loss {last})"
        );
    }
}

#[test]
fn save_load_params_and_adam_resume_exactly() {
    let dir = tmpdir("resume");
    let mut store = ParamStore::new();
    let ids = xor_mlp(&mut store, 11);
    let mut adam = Adam::new(AdamConfig::adamw(1e-2, 0.01));
    let grads_for = |store: &ParamStore| {
        let g = Graph::new();
        let x = g.constant(rand_array(&[3, 2], 5, -1.0, 1.0));
        let h = x
            .linear(g.param(store, ids[0]), Some(g.param(store, ids[1])))
            .unwrap()
            .relu();
        let p = h
            .linear(g.param(store, ids[2]), Some(g.param(store, ids[3])))
            .unwrap();
        let l = p.mul(p).unwrap().sum_all();
        g.backward(l).unwrap().into_params()
    };
    for _ in 0..3 {
        let gr = grads_for(&store);
        adam.step(&mut store, &gr, 1e-2).unwrap();
    }
    let mut meta = BTreeMap::new();
    meta.insert("epoch".to_string(), "3".to_string());
    write_file(
        &dir.join("model.safetensors"),
        store
            .to_safetensors(&dir.join("model.safetensors"), &meta)
            .unwrap(),
    );
    let adam_path = dir.join("adam.safetensors");
    write_file(&adam_path, adam.to_safetensors(&store, &adam_path).unwrap());

    let mut store2 = ParamStore::new();
    xor_mlp(&mut store2, 999); // same names, different values
    let got = store2
        .load_safetensors(&dir.join("model.safetensors"))
        .unwrap();
    assert_eq!(got.get("epoch").map(String::as_str), Some("3"));
    for ((_, n1, a), (_, n2, b)) in store.iter().zip(store2.iter()) {
        assert_eq!(n1, n2);
        assert_eq!(a, b, "{n1} differs after load");
    }
    let mut adam2 = Adam::new(AdamConfig::adamw(1e-2, 0.01));
    adam2.load(&store2, &dir.join("adam.safetensors")).unwrap();
    assert_eq!(adam2.step_count(), 3);
    let g1 = grads_for(&store);
    adam.step(&mut store, &g1, 1e-2).unwrap();
    let g2 = grads_for(&store2);
    adam2.step(&mut store2, &g2, 1e-2).unwrap();
    for ((_, n, a), (_, _, b)) in store.iter().zip(store2.iter()) {
        assert_eq!(a, b, "{n}: next step differs after resume");
    }
    // no temp files left behind
    let names: Vec<_> = std::fs::read_dir(&dir)
        .unwrap()
        .map(|e| e.unwrap().file_name())
        .collect();
    assert_eq!(names.len(), 2, "{names:?}");
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn load_errors_name_the_tensor() {
    let dir = tmpdir("errors");
    let path = dir.join("a.safetensors");
    let mut s = ParamStore::new();
    s.add("enc.w", Array::zeros(vec![2, 3])).unwrap();
    write_file(&path, s.to_safetensors(&path, &BTreeMap::new()).unwrap());
    let mut other = ParamStore::new();
    other.add("enc.w", Array::zeros(vec![3, 2])).unwrap();
    let e = other.load_safetensors(&path).unwrap_err();
    assert!(
        matches!(e, TensorError::Format { .. }) && e.to_string().contains("enc.w"),
        "{e}"
    );
    let mut missing = ParamStore::new();
    missing.add("enc.w", Array::zeros(vec![2, 3])).unwrap();
    missing.add("enc.b", Array::zeros(vec![2])).unwrap();
    let e = missing.load_safetensors(&path).unwrap_err();
    assert!(e.to_string().contains("enc.b"), "{e}");
    assert!(matches!(
        missing.load_safetensors(&dir.join("nope")),
        Err(TensorError::Io { .. })
    ));
    std::fs::write(dir.join("junk"), b"not a safetensors file").unwrap();
    assert!(matches!(
        missing.load_safetensors(&dir.join("junk")),
        Err(TensorError::Format { .. })
    ));
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn schedule_accumulator_and_clipping() {
    let s = StepSchedule::paper();
    let want = [
        (0, 1e-4),
        (9, 1e-4),
        (10, 3e-5),
        (25, 1e-5),
        (30, 3e-6),
        (49, 1e-6),
    ];
    for (e, lr) in want {
        assert!(
            (s.lr_at(e) - lr).abs() < 1e-6 * lr,
            "epoch {e}: {}",
            s.lr_at(e)
        );
    }
    let mut acc = GradAccumulator::new(3);
    let one = |v: f32| {
        let mut g = ParamGrads::new();
        g.accumulate(ParamId(0), Array::from_elem(vec![2], v));
        g
    };
    assert!(acc.push(one(1.0)).is_none());
    assert!(acc.push(one(2.0)).is_none());
    assert_eq!(acc.pending(), 2);
    let mut sum = acc.push(one(3.0)).unwrap();
    assert_eq!(acc.pending(), 0);
    assert!((sum.get(ParamId(0)).unwrap()[1] - 6.0).abs() < 1e-6);
    // ‖(6, 6)‖ = 6√2 → clipped to 1
    let before = sum.clip_global_norm(1.0);
    assert!((before - 6.0 * 2f32.sqrt()).abs() < 1e-4);
    assert!((sum.global_norm() - 1.0).abs() < 1e-4);
}

#[test]
fn data_parallel_graphs_share_one_store() {
    use rayon::prelude::*;
    let mut store = ParamStore::new();
    let ids = xor_mlp(&mut store, 2);
    let samples: Vec<Array> = (0..8)
        .map(|i| rand_array(&[4, 2], 50 + i, -1.0, 1.0))
        .collect();
    let grad_of = |x: &Array| {
        let g = Graph::new();
        let h = g
            .constant(x.clone())
            .linear(g.param(&store, ids[0]), Some(g.param(&store, ids[1])))
            .unwrap()
            .relu();
        let p = h
            .linear(g.param(&store, ids[2]), Some(g.param(&store, ids[3])))
            .unwrap();
        g.backward(p.sum_all()).unwrap().into_params()
    };
    let par: Vec<ParamGrads> = samples.par_iter().map(grad_of).collect();
    let mut total = ParamGrads::new();
    for g in &par {
        total.add_assign(g);
    }
    let mut serial = ParamGrads::new();
    for x in &samples {
        serial.add_assign(&grad_of(x));
    }
    for (id, g) in serial.iter() {
        let p = total.get(id).unwrap();
        assert!(g.iter().zip(p.iter()).all(|(a, b)| (a - b).abs() < 1e-5));
    }
}

#[test]
fn safetensors_layout_follows_the_spec() {
    // The format as Python's `safetensors` reads it: u64 LE header size, JSON header with
    // dtype/shape/data_offsets per tensor and `__metadata__`, then raw little-endian data.
    let dir = tmpdir("layout");
    let path = dir.join("p.safetensors");
    let mut s = ParamStore::new();
    s.add(
        "a.w",
        Array::from_shape_vec(vec![2, 2], vec![1.0, -2.0, 3.5, 4.0]).unwrap(),
    )
    .unwrap();
    s.add("b", Array::from_shape_vec(vec![1], vec![0.25]).unwrap())
        .unwrap();
    let mut meta = BTreeMap::new();
    meta.insert("k".to_string(), "v".to_string());
    write_file(&path, s.to_safetensors(&path, &meta).unwrap());
    let bytes = std::fs::read(&path).unwrap();
    let n = u64::from_le_bytes(bytes[..8].try_into().unwrap()) as usize;
    let header: serde_json::Value = serde_json::from_slice(&bytes[8..8 + n]).unwrap();
    assert_eq!(header["__metadata__"]["k"], "v");
    let t = &header["a.w"];
    assert_eq!(t["dtype"], "F32");
    assert_eq!(t["shape"], serde_json::json!([2, 2]));
    let off: Vec<usize> = t["data_offsets"]
        .as_array()
        .unwrap()
        .iter()
        .map(|v| v.as_u64().unwrap() as usize)
        .collect();
    let data = &bytes[8 + n + off[0]..8 + n + off[1]];
    let vals: Vec<f32> = data
        .chunks_exact(4)
        .map(|c| f32::from_le_bytes([c[0], c[1], c[2], c[3]]))
        .collect();
    assert_eq!(vals, vec![1.0, -2.0, 3.5, 4.0]);
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn equal_stores_give_byte_identical_files() {
    // `safetensors` takes the metadata as a HashMap; the header is written with sorted keys, so
    // two saves of the same store and metadata are the same bytes, and they read back.
    let dir = tmpdir("canonical");
    let mut s = ParamStore::new();
    for (i, name) in ["z.w", "a.b", "m"].iter().enumerate() {
        s.add(
            name,
            Array::from_shape_vec(vec![3], vec![i as f32, 1.5, -2.0]).unwrap(),
        )
        .unwrap();
    }
    let meta: BTreeMap<String, String> = (0..12)
        .map(|i| (format!("key{i}"), format!("value {i}")))
        .collect();
    let (p1, p2) = (dir.join("1.safetensors"), dir.join("2.safetensors"));
    write_file(&p1, s.to_safetensors(&p1, &meta).unwrap());
    write_file(&p2, s.to_safetensors(&p2, &meta).unwrap());
    let (b1, b2) = (std::fs::read(&p1).unwrap(), std::fs::read(&p2).unwrap());
    assert_eq!(b1, b2);
    let n = u64::from_le_bytes(b1[..8].try_into().unwrap()) as usize;
    assert_eq!(n % 8, 0, "header padded to 8 bytes");
    let (arrays, back) = bipose_tensor::safetensors_io::read_named(&p1).unwrap();
    assert_eq!(back, meta);
    assert_eq!(arrays["z.w"].as_slice().unwrap(), &[0.0, 1.5, -2.0]);
    std::fs::remove_dir_all(&dir).ok();
}
