//! Finite-difference and analytic gradient checks of the core ops (binary, unary, reductions,
//! shape ops, matmul, linear).

#![allow(clippy::unwrap_used, clippy::cloned_ref_to_slice_refs)]

mod common;
use bipose_tensor::{concat, Array, Graph, TensorError};
use common::*;

fn arr(shape: &[usize], v: &[f32]) -> Array {
    Array::from_shape_vec(shape.to_vec(), v.to_vec()).unwrap()
}

#[test]
fn binary_ops_broadcast_gradcheck() {
    let cases: &[(&[usize], &[usize])] = &[
        (&[3, 4], &[3, 4]),
        (&[3, 4], &[4]),
        (&[2, 1, 4], &[3, 1]),
        (&[1], &[2, 3]),
        (&[2, 3, 1], &[2, 1, 5]),
    ];
    for (k, (sa, sb)) in cases.iter().enumerate() {
        let a = rand_array(sa, 10 + k as u64, -2.0, 2.0);
        let b = rand_array(sb, 20 + k as u64, -2.0, 2.0);
        let bpos = rand_array(sb, 30 + k as u64, 0.5, 2.0);
        gradcheck("add", &[a.clone(), b.clone()], |_, v| v[0].add(v[1]));
        gradcheck("sub", &[a.clone(), b.clone()], |_, v| v[0].sub(v[1]));
        gradcheck("mul", &[a.clone(), b.clone()], |_, v| v[0].mul(v[1]));
        gradcheck("div", &[a.clone(), bpos], |_, v| v[0].div(v[1]));
        gradcheck("mul_self", &[a.clone()], |_, v| v[0].mul(v[0]));
    }
}

#[test]
fn binary_analytic() {
    // z = Σ a·b / (a + b) at a = 1, b = 3 (b broadcast): ∂z/∂a = b²/(a+b)² = 9/16,
    // ∂z/∂b = a²/(a+b)² = 1/16 per use; b is used twice, so its gradient is 2/16.
    let g = Graph::new();
    let a = g.variable(arr(&[2], &[1.0, 1.0]));
    let b = g.variable(arr(&[1], &[3.0]));
    let z = a.mul(b).unwrap().div(a.add(b).unwrap()).unwrap().sum_all();
    let gr = g.backward(z).unwrap();
    assert!((gr.get(a).unwrap()[0] - 9.0 / 16.0).abs() < 1e-6);
    assert!((gr.get(b).unwrap()[0] - 2.0 / 16.0).abs() < 1e-6);
    // sub: z = Σ (a − b) → ∂z/∂b = −2
    let g = Graph::new();
    let a = g.variable(arr(&[2], &[1.0, 1.0]));
    let b = g.variable(arr(&[1], &[3.0]));
    let gr = g.backward(a.sub(b).unwrap().sum_all()).unwrap();
    assert!((gr.get(b).unwrap()[0] + 2.0).abs() < 1e-6);
}

#[test]
fn broadcast_mismatch_is_err_naming_op_and_shapes() {
    let g = Graph::new();
    let a = g.constant(Array::zeros(vec![2, 3]));
    let b = g.constant(Array::zeros(vec![4]));
    match a.add(b) {
        Err(TensorError::Shape { op, lhs, rhs, .. }) => {
            assert_eq!(op, "add");
            assert_eq!(lhs, vec![2, 3]);
            assert_eq!(rhs, vec![4]);
        }
        other => panic!("expected a shape error, got {other:?}"),
    }
    let e = a.matmul(g.constant(Array::zeros(vec![2, 3]))).unwrap_err();
    let msg = e.to_string();
    assert!(msg.contains("matmul") && msg.contains("[2, 3]"), "{msg}");
    assert!(matches!(
        a.reshape(&[5]),
        Err(TensorError::Shape { op: "reshape", .. })
    ));
    assert!(a.slice(1, 2, 4).is_err());
    assert!(a.squeeze(0).is_err() && a.unsqueeze(3).is_err());
    assert_eq!(a.unsqueeze(2).unwrap().shape(), vec![2, 3, 1]);
    assert!(a.sum_axes(&[2], false).is_err());
    assert!(a.index_select(0, &[2]).is_err());
    assert!(concat(&[a, b], 0).is_err());
}

#[test]
fn unary_ops_gradcheck() {
    let x = rand_array(&[3, 5], 1, -2.0, 2.0);
    let pos = rand_array(&[3, 5], 2, 0.3, 3.0);
    let unit = rand_array(&[3, 5], 3, -0.9, 0.9);
    let kinked = rand_away(&[3, 5], 4, -2.0, 2.0, &[0.0, -1.0, 1.0], 0.05);
    gradcheck("neg", &[x.clone()], |_, v| Ok(v[0].neg()));
    gradcheck("exp", &[x.clone()], |_, v| Ok(v[0].exp()));
    gradcheck("log", &[pos.clone()], |_, v| Ok(v[0].log()));
    gradcheck("sqrt", &[pos.clone()], |_, v| Ok(v[0].sqrt()));
    gradcheck("powf", &[pos.clone()], |_, v| Ok(v[0].powf(1.7)));
    gradcheck("powf_int", &[x.clone()], |_, v| Ok(v[0].powf(3.0)));
    gradcheck("abs", &[kinked.clone()], |_, v| Ok(v[0].abs()));
    gradcheck("clamp", &[kinked.clone()], |_, v| Ok(v[0].clamp(-1.0, 1.0)));
    gradcheck_eps("acos", &[unit], 1e-3, TOL, |_, v| Ok(v[0].acos()));
    gradcheck("relu", &[kinked.clone()], |_, v| Ok(v[0].relu()));
    gradcheck("gelu", &[x.clone()], |_, v| Ok(v[0].gelu()));
    gradcheck("sigmoid", &[x.clone()], |_, v| Ok(v[0].sigmoid()));
    gradcheck("tanh", &[x.clone()], |_, v| Ok(v[0].tanh()));
    gradcheck("add_scalar", &[x.clone()], |_, v| Ok(v[0].add_scalar(2.5)));
    gradcheck("mul_scalar", &[x.clone()], |_, v| Ok(v[0].mul_scalar(-1.5)));
    let slope = arr(&[1], &[0.25]);
    gradcheck("prelu", &[kinked, slope], |_, v| v[0].prelu(v[1]));
}

#[test]
fn unary_analytic() {
    let g = Graph::new();
    let x = g.variable(arr(&[1], &[0.5]));
    let check = |y: bipose_tensor::Var, want: f32, what: &str| {
        let gr = g.backward(y.sum_all()).unwrap();
        let got = gr.get(x).unwrap()[0];
        assert!((got - want).abs() < 1e-5, "{what}: {got} vs {want}");
    };
    check(x.exp(), 0.5f32.exp(), "d/dx eˣ = eˣ");
    check(x.log(), 2.0, "d/dx ln x = 1/x");
    check(x.sqrt(), 0.5 / 0.5f32.sqrt(), "d/dx √x = 1/(2√x)");
    check(x.powf(3.0), 3.0 * 0.25, "d/dx x³ = 3x²");
    check(x.neg(), -1.0, "d/dx −x = −1");
    check(x.abs(), 1.0, "d/dx |x| = sign x");
    check(x.clamp(0.0, 0.4), 0.0, "clamped from above: 0");
    check(
        x.acos(),
        -1.0 / (0.75f32).sqrt(),
        "d/dx acos x = −1/√(1−x²)",
    );
    check(x.relu(), 1.0, "relu' = 1 for x > 0");
    let s = 1.0 / (1.0 + (-0.5f32).exp());
    check(x.sigmoid(), s * (1.0 - s), "σ' = σ(1−σ)");
    check(x.tanh(), 1.0 - 0.5f32.tanh().powi(2), "tanh' = 1 − tanh²");
    // gelu'(x) = Φ(x) + x φ(x); Φ(0.5) = 0.691462461, φ(0.5) = 0.352065327
    check(x.gelu(), 0.691_462_5 + 0.5 * 0.352_065_33, "gelu' = Φ + xφ");
    // gelu(0.5) = 0.5 Φ(0.5) = 0.345731
    assert!((x.gelu().item().unwrap() - 0.345_731_2).abs() < 1e-6);
    let a = g.variable(arr(&[1], &[0.2]));
    let xn = g.variable(arr(&[2], &[-2.0, 3.0]));
    // prelu: y = [−0.4, 3]; ∂Σy/∂a = Σ_{x≤0} x = −2; ∂Σy/∂x = [a, 1]
    let gr = g.backward(xn.prelu(a).unwrap().sum_all()).unwrap();
    assert!((gr.get(a).unwrap()[0] + 2.0).abs() < 1e-6);
    assert!((gr.get(xn).unwrap()[0] - 0.2).abs() < 1e-6);
    assert!(xn.prelu(g.constant(Array::zeros(vec![2]))).is_err());
}

#[test]
fn reductions_gradcheck() {
    let x = rand_array(&[2, 3, 4], 5, -2.0, 2.0);
    for keep in [false, true] {
        gradcheck("sum_axes", &[x.clone()], |_, v| {
            v[0].sum_axes(&[0, 2], keep)
        });
        gradcheck("mean_axes", &[x.clone()], |_, v| v[0].mean_axes(&[1], keep));
        gradcheck("max_axis", &[x.clone()], |_, v| v[0].max_axis(2, keep));
    }
    gradcheck("sum_all", &[x.clone()], |_, v| Ok(v[0].sum_all()));
    gradcheck("mean_all", &[x], |_, v| Ok(v[0].mean_all()));
}

#[test]
fn reductions_analytic() {
    // mean over axis 1 of a [2, 4]: ∂/∂x = 1/4 everywhere; max over [1, 5, 2]: one-hot at 5.
    let g = Graph::new();
    let x = g.variable(Array::ones(vec![2, 4]));
    let gr = g
        .backward(x.mean_axes(&[1], false).unwrap().sum_all())
        .unwrap();
    assert!(gr.get(x).unwrap().iter().all(|&v| (v - 0.25).abs() < 1e-7));
    let m = g.variable(arr(&[1, 3], &[1.0, 5.0, 2.0]));
    let y = m.max_axis(1, false).unwrap();
    assert!((y.item().unwrap() - 5.0).abs() < 1e-7);
    let gr = g.backward(y.sum_all()).unwrap();
    assert_eq!(gr.get(m).unwrap().as_slice().unwrap(), &[0.0, 1.0, 0.0]);
}

#[test]
fn shape_ops_gradcheck() {
    let x = rand_array(&[2, 3, 4], 6, -2.0, 2.0);
    let y = rand_array(&[2, 2, 4], 7, -2.0, 2.0);
    gradcheck("reshape", &[x.clone()], |_, v| v[0].reshape(&[6, 4]));
    gradcheck("unsqueeze_squeeze", &[x.clone()], |_, v| {
        v[0].unsqueeze(1)?.mul_scalar(2.0).squeeze(1)
    });
    gradcheck("permute", &[x.clone()], |_, v| v[0].permute(&[2, 0, 1]));
    gradcheck("transpose", &[x.clone()], |_, v| v[0].transpose(0, 2));
    gradcheck("slice", &[x.clone()], |_, v| v[0].slice(1, 1, 3));
    gradcheck("concat", &[x.clone(), y], |_, v| {
        concat(&[v[0], v[1], v[0]], 1)
    });
    gradcheck(
        "broadcast_to",
        &[rand_array(&[3, 1], 8, -1.0, 1.0)],
        |_, v| v[0].broadcast_to(&[2, 3, 4]),
    );
    gradcheck("index_select", &[x], |_, v| {
        v[0].index_select(2, &[3, 0, 3, 1])
    });
}

#[test]
fn shape_ops_analytic() {
    // gather with a repeated index: ∂Σy/∂x counts how often each entry was selected.
    let g = Graph::new();
    let x = g.variable(arr(&[3], &[1.0, 2.0, 3.0]));
    let y = x.index_select(0, &[2, 2, 0]).unwrap();
    assert_eq!(y.value().as_slice().unwrap(), &[3.0, 3.0, 1.0]);
    let gr = g.backward(y.sum_all()).unwrap();
    assert_eq!(gr.get(x).unwrap().as_slice().unwrap(), &[1.0, 0.0, 2.0]);
    // transpose then slice: values follow, gradient is a one-hot window.
    let m = g.variable(arr(&[2, 2], &[1.0, 2.0, 3.0, 4.0]));
    let t = m.transpose(0, 1).unwrap();
    assert_eq!(t.value().as_slice().unwrap(), &[1.0, 3.0, 2.0, 4.0]);
    let gr = g.backward(t.slice(0, 1, 2).unwrap().sum_all()).unwrap();
    assert_eq!(
        gr.get(m).unwrap().as_slice().unwrap(),
        &[0.0, 1.0, 0.0, 1.0]
    );
}

#[test]
fn matmul_linear_gradcheck() {
    let a = rand_array(&[3, 4], 11, -1.0, 1.0);
    let b = rand_array(&[4, 5], 12, -1.0, 1.0);
    gradcheck("matmul", &[a.clone(), b.clone()], |_, v| v[0].matmul(v[1]));
    let a3 = rand_array(&[2, 3, 4], 13, -1.0, 1.0);
    let b3 = rand_array(&[2, 4, 2], 14, -1.0, 1.0);
    gradcheck("bmm", &[a3.clone(), b3], |_, v| v[0].matmul(v[1]));
    gradcheck("bmm_shared", &[a3.clone(), b.clone()], |_, v| {
        v[0].matmul(v[1])
    });
    let w = rand_array(&[5, 4], 15, -1.0, 1.0);
    let bias = rand_array(&[5], 16, -1.0, 1.0);
    gradcheck("linear", &[a.clone(), w.clone(), bias], |_, v| {
        v[0].linear(v[1], Some(v[2]))
    });
    gradcheck("linear_nobias_3d", &[a3, w], |_, v| v[0].linear(v[1], None));
    // a product used twice accumulates into the same buffers (β = 1 path)
    gradcheck("matmul_twice", &[a, b], |_, v| {
        let p = v[0].matmul(v[1])?;
        p.add(v[0].matmul(v[1])?.mul_scalar(2.0))
    });
}

#[test]
fn linear_relu_matches_linear_then_relu() {
    let w = rand_array(&[5, 4], 17, -1.0, 1.0);
    let bias = rand_array(&[5], 18, -1.0, 1.0);
    let a = rand_array(&[3, 4], 19, -1.0, 1.0);
    gradcheck("linear_relu", &[a, w.clone(), bias.clone()], |_, v| {
        v[0].linear_relu(v[1], Some(v[2]))
    });
    // Values and gradients equal the unfused pair, at a size that takes the parallel paths.
    let x = rand_array(&[9000, 4], 20, -1.0, 1.0);
    let run = |fused: bool| {
        let g = Graph::new();
        let (xv, wv, bv) = (
            g.variable(x.clone()),
            g.variable(w.clone()),
            g.variable(bias.clone()),
        );
        let y = if fused {
            xv.linear_relu(wv, Some(bv)).unwrap()
        } else {
            xv.linear(wv, Some(bv)).unwrap().relu()
        };
        let loss = y.mul(y).unwrap().sum_all();
        let gr = g.backward(loss).unwrap();
        let out: Vec<Array> = [xv, wv, bv]
            .iter()
            .map(|v| gr.get(*v).unwrap().clone())
            .collect();
        (y.value().as_ref().clone(), out)
    };
    let (y1, g1) = run(true);
    let (y0, g0) = run(false);
    assert!(y1.iter().any(|&v| v == 0.0) && y1.iter().any(|&v| v > 0.0));
    assert!(y1.iter().zip(y0.iter()).all(|(a, b)| (a - b).abs() <= 1e-6));
    for (a, b) in g1.iter().zip(g0.iter()) {
        assert_eq!(a.shape(), b.shape());
        let scale = b.iter().fold(1.0f32, |m, v| m.max(v.abs()));
        assert!(a
            .iter()
            .zip(b.iter())
            .all(|(p, q)| (p - q).abs() <= 1e-5 * scale));
    }
    // no_grad: same value, no tape closure needed.
    let g = Graph::no_grad();
    let y = g
        .constant(x.clone())
        .linear_relu(g.constant(w), Some(g.constant(bias)))
        .unwrap();
    assert!(y
        .value()
        .iter()
        .zip(y0.iter())
        .all(|(a, b)| (a - b).abs() <= 1e-6));
}

#[test]
fn matmul_analytic() {
    // C = A·B with A = [[1, 2]], B = [[3], [4]]: ∂ΣC/∂A = Bᵀ = [3, 4], ∂ΣC/∂B = Aᵀ = [1, 2].
    let g = Graph::new();
    let a = g.variable(arr(&[1, 2], &[1.0, 2.0]));
    let b = g.variable(arr(&[2, 1], &[3.0, 4.0]));
    let c = a.matmul(b).unwrap();
    assert!((c.item().unwrap() - 11.0).abs() < 1e-6);
    let gr = g.backward(c).unwrap();
    assert_eq!(gr.get(a).unwrap().as_slice().unwrap(), &[3.0, 4.0]);
    assert_eq!(gr.get(b).unwrap().as_slice().unwrap(), &[1.0, 2.0]);
    // linear: y = x·wᵀ + b, x = [1, 2], w = [[1, 1], [0, 2]], b = [0.5, 0]: y = [3.5, 4];
    // ∂Σy/∂w = 1 ⊗ x = [[1, 2], [1, 2]], ∂Σy/∂b = [1, 1], ∂Σy/∂x = Σ_rows w = [1, 3].
    let x = g.variable(arr(&[1, 2], &[1.0, 2.0]));
    let w = g.variable(arr(&[2, 2], &[1.0, 1.0, 0.0, 2.0]));
    let bb = g.variable(arr(&[2], &[0.5, 0.0]));
    let y = x.linear(w, Some(bb)).unwrap();
    assert_eq!(y.value().as_slice().unwrap(), &[3.5, 4.0]);
    let gr = g.backward(y.sum_all()).unwrap();
    assert_eq!(
        gr.get(w).unwrap().as_slice().unwrap(),
        &[1.0, 2.0, 1.0, 2.0]
    );
    assert_eq!(gr.get(bb).unwrap().as_slice().unwrap(), &[1.0, 1.0]);
    assert_eq!(gr.get(x).unwrap().as_slice().unwrap(), &[1.0, 3.0]);
}

#[test]
fn tape_semantics() {
    // detach stops gradients; constants get none; no_grad refuses backward; non-scalar loss errs.
    let g = Graph::new();
    let x = g.variable(arr(&[2], &[1.0, 2.0]));
    let c = g.constant(arr(&[2], &[3.0, 4.0]));
    let y = x.mul(x.detach()).unwrap().add(c).unwrap();
    assert!(matches!(g.backward(y), Err(TensorError::NotScalar { .. })));
    let gr = g.backward(y.sum_all()).unwrap();
    // ∂/∂x (x · stop(x)) = stop(x)
    assert_eq!(gr.get(x).unwrap().as_slice().unwrap(), &[1.0, 2.0]);
    assert!(gr.get(c).is_none());
    let ng = Graph::no_grad();
    let v = ng.variable(arr(&[1], &[1.0]));
    let l = v.exp().sum_all();
    assert!(!l.requires_grad());
    assert!(matches!(ng.backward(l), Err(TensorError::NoGrad)));
    // foreign vars
    let other = Graph::new();
    let z = other.constant(arr(&[2], &[0.0, 0.0]));
    assert!(matches!(x.add(z), Err(TensorError::ForeignVar { .. })));
}

#[test]
fn params_accumulate_over_uses() {
    use bipose_tensor::{Init, ParamStore};
    let mut store = ParamStore::new();
    let w = store
        .add("w", Init::Const(2.0).sample(&[3], &mut rng(0)).unwrap())
        .unwrap();
    let g = Graph::new();
    let p1 = g.param(&store, w);
    let p2 = g.param(&store, w);
    // L = Σ p1² + Σ 3·p2 → ∂L/∂w = 2w + 3 = 7
    let l = p1
        .mul(p1)
        .unwrap()
        .sum_all()
        .add(p2.mul_scalar(3.0).sum_all())
        .unwrap();
    let grads = g.backward(l).unwrap();
    assert!(grads
        .params()
        .get(w)
        .unwrap()
        .iter()
        .all(|&v| (v - 7.0).abs() < 1e-6));
    assert!(grads
        .get(p1)
        .unwrap()
        .iter()
        .all(|&v| (v - 7.0).abs() < 1e-6));
}

#[test]
fn more_analytic_cases() {
    let g = Graph::new();
    // concat([a, b]) then weight by [1, 2, 3]: ∂/∂a = [1], ∂/∂b = [2, 3].
    let a = g.variable(arr(&[1], &[5.0]));
    let b = g.variable(arr(&[2], &[6.0, 7.0]));
    let c = concat(&[a, b], 0).unwrap();
    let w = g.constant(arr(&[3], &[1.0, 2.0, 3.0]));
    let gr = g.backward(c.mul(w).unwrap().sum_all()).unwrap();
    assert_eq!(gr.get(a).unwrap().as_slice().unwrap(), &[1.0]);
    assert_eq!(gr.get(b).unwrap().as_slice().unwrap(), &[2.0, 3.0]);
    // reshape [2,2] → [4] weighted by [1,2,3,4]: ∂/∂x = [[1,2],[3,4]] (row-major order).
    let x = g.variable(Array::zeros(vec![2, 2]));
    let w4 = g.constant(arr(&[4], &[1.0, 2.0, 3.0, 4.0]));
    let gr = g
        .backward(x.reshape(&[4]).unwrap().mul(w4).unwrap().sum_all())
        .unwrap();
    assert_eq!(
        gr.get(x).unwrap().as_slice().unwrap(),
        &[1.0, 2.0, 3.0, 4.0]
    );
    // permute [2,2] by (1,0) weighted by [[1,2],[3,4]]: ∂/∂x = transpose = [[1,3],[2,4]].
    let w22 = g.constant(arr(&[2, 2], &[1.0, 2.0, 3.0, 4.0]));
    let gr = g
        .backward(x.permute(&[1, 0]).unwrap().mul(w22).unwrap().sum_all())
        .unwrap();
    assert_eq!(
        gr.get(x).unwrap().as_slice().unwrap(),
        &[1.0, 3.0, 2.0, 4.0]
    );
    // broadcast_to [3] → [2, 3] then sum: each entry used twice, ∂/∂v = 2.
    let v = g.variable(arr(&[3], &[1.0, 2.0, 3.0]));
    let gr = g
        .backward(v.broadcast_to(&[2, 3]).unwrap().sum_all())
        .unwrap();
    assert_eq!(gr.get(v).unwrap().as_slice().unwrap(), &[2.0, 2.0, 2.0]);
    // sum_axes over axis 0 of [2, 3] weighted by [1, 2, 3]: ∂/∂x[i, j] = w[j].
    let m = g.variable(Array::ones(vec![2, 3]));
    let w3 = g.constant(arr(&[3], &[1.0, 2.0, 3.0]));
    let gr = g
        .backward(m.sum_axes(&[0], false).unwrap().mul(w3).unwrap().sum_all())
        .unwrap();
    assert_eq!(
        gr.get(m).unwrap().as_slice().unwrap(),
        &[1.0, 2.0, 3.0, 1.0, 2.0, 3.0]
    );
    // mean_all of 4 elements: ∂/∂x = 1/4; sum_all: 1; (3x + 1) → 3.
    let gr = g.backward(x.mean_all()).unwrap();
    assert!(gr.get(x).unwrap().iter().all(|&d| (d - 0.25).abs() < 1e-7));
    let gr = g
        .backward(x.mul_scalar(3.0).add_scalar(1.0).sum_all())
        .unwrap();
    assert!(gr.get(x).unwrap().iter().all(|&d| (d - 3.0).abs() < 1e-7));
    // batched matmul, batch 2 of [1,1]·[1,1]: c_b = a_b·b_b, ∂Σc/∂a_b = b_b, ∂Σc/∂b_b = a_b.
    let ab = g.variable(arr(&[2, 1, 1], &[2.0, 3.0]));
    let bb = g.variable(arr(&[2, 1, 1], &[5.0, 7.0]));
    let c = ab.matmul(bb).unwrap();
    assert_eq!(c.value().as_slice().unwrap(), &[10.0, 21.0]);
    let gr = g.backward(c.sum_all()).unwrap();
    assert_eq!(gr.get(ab).unwrap().as_slice().unwrap(), &[5.0, 7.0]);
    assert_eq!(gr.get(bb).unwrap().as_slice().unwrap(), &[2.0, 3.0]);
}
