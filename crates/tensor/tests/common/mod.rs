//! Shared helpers of the integration tests: seeded random arrays and a finite-difference
//! gradient check.
//!
//! The check builds `L = Σ_i r_i · f(x)_i` with fixed random weights `r`, takes the analytic
//! gradient from `backward`, and compares it with central differences
//! `(L(x + ε e_j) − L(x − ε e_j)) / 2ε`, where `L` is summed in f64 from the f32 outputs (so the
//! rounding error of the sum does not swamp the difference). With ε = 1e-2 the truncation error is
//! O(ε²·f''') ≈ 1e-4 and the f32 rounding error ≈ 1e-7·|f|/ε ≈ 1e-5, so a tolerance of
//! `2e-2 · max(1, |analytic|)` leaves a wide margin while catching wrong rules (errors O(1)).
#![allow(dead_code, missing_docs, clippy::unwrap_used)]

use bipose_tensor::{Array, Graph, Result, Var};
use rand::Rng;

pub fn rng(seed: u64) -> rand_chacha::ChaCha8Rng {
    bipose_tensor::seeded_rng(seed)
}

pub fn rand_array(shape: &[usize], seed: u64, lo: f32, hi: f32) -> Array {
    let mut r = rng(seed);
    let n: usize = shape.iter().product();
    Array::from_shape_vec(
        shape.to_vec(),
        (0..n).map(|_| r.random_range(lo..hi)).collect(),
    )
    .unwrap()
}

/// Uniform in `[lo, hi]` but at least `gap` away from every point of `kinks`.
pub fn rand_away(shape: &[usize], seed: u64, lo: f32, hi: f32, kinks: &[f32], gap: f32) -> Array {
    let mut r = rng(seed);
    let n: usize = shape.iter().product();
    let mut v = Vec::with_capacity(n);
    while v.len() < n {
        let x: f32 = r.random_range(lo..hi);
        if kinks.iter().all(|k| (x - k).abs() >= gap) {
            v.push(x);
        }
    }
    Array::from_shape_vec(shape.to_vec(), v).unwrap()
}

pub const EPS: f32 = 1e-2;
pub const TOL: f32 = 2e-2;

fn weighted_sum(out: &Array, r: &Array) -> f64 {
    out.iter()
        .zip(r.iter())
        .map(|(&a, &b)| a as f64 * b as f64)
        .sum()
}

/// Finite-difference check of every input of `f`.
pub fn gradcheck<F>(name: &str, inputs: &[Array], f: F)
where
    F: for<'g> Fn(&'g Graph, &[Var<'g>]) -> Result<Var<'g>>,
{
    gradcheck_eps(name, inputs, EPS, TOL, f)
}

pub fn gradcheck_eps<F>(name: &str, inputs: &[Array], eps: f32, tol: f32, f: F)
where
    F: for<'g> Fn(&'g Graph, &[Var<'g>]) -> Result<Var<'g>>,
{
    let g = Graph::new();
    let vars: Vec<Var> = inputs.iter().map(|a| g.variable(a.clone())).collect();
    let out = f(&g, &vars).unwrap_or_else(|e| panic!("{name}: forward failed: {e}"));
    let r = rand_array(&out.shape(), 999, -1.0, 1.0);
    let loss = out.mul(g.constant(r.clone())).unwrap().sum_all();
    let grads = g.backward(loss).unwrap();
    for (i, inp) in inputs.iter().enumerate() {
        let an = grads
            .get(vars[i])
            .cloned()
            .unwrap_or_else(|| Array::zeros(inp.raw_dim()));
        assert_eq!(an.shape(), inp.shape(), "{name}: grad shape of input {i}");
        for j in 0..inp.len() {
            let eval = |delta: f32| {
                let gg = Graph::no_grad();
                let vs: Vec<Var> = inputs
                    .iter()
                    .enumerate()
                    .map(|(k, a)| {
                        let mut a = a.clone();
                        if k == i {
                            a.as_slice_mut().unwrap()[j] += delta;
                        }
                        gg.constant(a)
                    })
                    .collect();
                weighted_sum(&f(&gg, &vs).unwrap().value(), &r)
            };
            let fd = ((eval(eps) - eval(-eps)) / (2.0 * eps as f64)) as f32;
            let a = an.as_slice().unwrap()[j];
            assert!(
                (fd - a).abs() <= tol * 1f32.max(a.abs()).max(fd.abs()),
                "{name}: input {i} element {j}: analytic {a} vs finite difference {fd}"
            );
        }
    }
}
