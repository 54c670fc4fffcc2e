//! Finite-difference gradient checks over randomly drawn shapes and broadcast patterns
//! (fixed seeds, so failures reproduce).

#![allow(clippy::unwrap_used, clippy::cloned_ref_to_slice_refs)]

mod common;
use common::*;
use rand::Rng;

/// A random shape of rank 1–3 with dims 1–4, and a shape that broadcasts against it (some dims
/// set to 1, possibly fewer leading axes).
fn shapes(seed: u64) -> (Vec<usize>, Vec<usize>) {
    let mut r = rng(seed);
    let nd = r.random_range(1..=3);
    let a: Vec<usize> = (0..nd).map(|_| r.random_range(1..=4)).collect();
    let drop = r.random_range(0..nd);
    let b: Vec<usize> = a[drop..]
        .iter()
        .map(|&d| if r.random_bool(0.4) { 1 } else { d })
        .collect();
    if r.random_bool(0.5) {
        (a, b)
    } else {
        (b, a)
    }
}

#[test]
fn random_broadcast_binary_ops() {
    for seed in 0..12 {
        let (sa, sb) = shapes(seed);
        let a = rand_array(&sa, 1000 + seed, -2.0, 2.0);
        let b = rand_array(&sb, 2000 + seed, -2.0, 2.0);
        let bp = rand_array(&sb, 3000 + seed, 0.5, 2.0);
        let name = format!("seed {seed}: {sa:?} ∘ {sb:?}");
        gradcheck(&format!("add {name}"), &[a.clone(), b.clone()], |_, v| {
            v[0].add(v[1])
        });
        gradcheck(&format!("sub {name}"), &[a.clone(), b.clone()], |_, v| {
            v[0].sub(v[1])
        });
        gradcheck(&format!("mul {name}"), &[a.clone(), b.clone()], |_, v| {
            v[0].mul(v[1])
        });
        gradcheck(&format!("div {name}"), &[a, bp], |_, v| v[0].div(v[1]));
    }
}

#[test]
fn random_axis_ops() {
    for seed in 0..10 {
        let (sa, _) = shapes(100 + seed);
        let mut r = rng(seed);
        let ax = r.random_range(0..sa.len());
        let keep = r.random_bool(0.5);
        let x = rand_array(&sa, 4000 + seed, -2.0, 2.0);
        let name = format!("seed {seed} shape {sa:?} axis {ax}");
        gradcheck(&format!("sum {name}"), &[x.clone()], |_, v| {
            v[0].sum_axes(&[ax], keep)
        });
        gradcheck(&format!("mean {name}"), &[x.clone()], |_, v| {
            v[0].mean_axes(&[ax], keep)
        });
        gradcheck(&format!("max {name}"), &[x.clone()], |_, v| {
            v[0].max_axis(ax, keep)
        });
        gradcheck(&format!("softmax {name}"), &[x.clone()], |_, v| {
            v[0].softmax(ax)
        });
        gradcheck(&format!("log_softmax {name}"), &[x.clone()], |_, v| {
            v[0].log_softmax(ax)
        });
        gradcheck(&format!("l2 {name}"), &[x.clone()], |_, v| {
            v[0].l2_normalize(ax, 1e-12)
        });
        if sa[ax] > 1 {
            gradcheck(&format!("layer_norm {name}"), &[x.clone()], |_, v| {
                v[0].layer_norm(ax, None, None, 1e-5)
            });
        }
        let end = r.random_range(1..=sa[ax]);
        let start = r.random_range(0..end);
        gradcheck(&format!("slice {name}"), &[x.clone()], |_, v| {
            v[0].slice(ax, start, end)
        });
        let idx: Vec<usize> = (0..3).map(|_| r.random_range(0..sa[ax])).collect();
        gradcheck(&format!("index_select {name}"), &[x], |_, v| {
            v[0].index_select(ax, &idx)
        });
    }
}

#[test]
fn random_matmul_shapes() {
    for seed in 0..8 {
        let mut r = rng(50 + seed);
        let (b, m, k, n) = (
            r.random_range(1..=3),
            r.random_range(1..=5),
            r.random_range(1..=5),
            r.random_range(1..=5),
        );
        let a = rand_array(&[b, m, k], 5000 + seed, -1.0, 1.0);
        let bb = rand_array(&[b, k, n], 6000 + seed, -1.0, 1.0);
        let w = rand_array(&[n, k], 7000 + seed, -1.0, 1.0);
        let bias = rand_array(&[n], 8000 + seed, -1.0, 1.0);
        let name = format!("seed {seed} b{b} m{m} k{k} n{n}");
        gradcheck(&format!("bmm {name}"), &[a.clone(), bb], |_, v| {
            v[0].matmul(v[1])
        });
        gradcheck(&format!("linear {name}"), &[a, w, bias], |_, v| {
            v[0].linear(v[1], Some(v[2]))
        });
    }
}
