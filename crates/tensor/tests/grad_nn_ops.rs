//! Gradient checks and reference comparisons of softmax, layer norm, L2 normalisation, conv2d,
//! bilinear upsampling, average pooling and dropout.

#![allow(clippy::unwrap_used, clippy::cloned_ref_to_slice_refs)]

mod common;
use bipose_tensor::{Array, Conv2dParams, Graph};
use common::*;

fn arr(shape: &[usize], v: &[f32]) -> Array {
    Array::from_shape_vec(shape.to_vec(), v.to_vec()).unwrap()
}

fn close(a: &Array, b: &[f32], tol: f32) {
    assert_eq!(a.len(), b.len());
    for (i, (x, y)) in a.iter().zip(b).enumerate() {
        assert!((x - y).abs() <= tol, "element {i}: {x} vs {y}");
    }
}

#[test]
fn softmax_gradcheck_and_stability() {
    let x = rand_array(&[3, 4], 1, -3.0, 3.0);
    for ax in 0..2 {
        gradcheck("softmax", &[x.clone()], |_, v| v[0].softmax(ax));
        gradcheck("log_softmax", &[x.clone()], |_, v| v[0].log_softmax(ax));
    }
    // logits of ±1e4: finite, sums to one, log-softmax exact.
    let g = Graph::new();
    let big = g.variable(arr(&[1, 3], &[1e4, -1e4, 1e4 - 1.0]));
    let sm = big.softmax(1).unwrap();
    let e = (-1.0f32).exp();
    close(&sm.value(), &[1.0 / (1.0 + e), 0.0, e / (1.0 + e)], 1e-6);
    let ls = big.log_softmax(1).unwrap();
    let l0 = -(1.0 + e).ln();
    close(&ls.value(), &[l0, -2e4 + l0, -1.0 + l0], 1e-2);
    let grads = g.backward(ls.slice(1, 0, 1).unwrap().sum_all()).unwrap();
    // ∂ log_softmax_0 / ∂x = e_0 − softmax
    close(
        grads.get(big).unwrap(),
        &[1.0 - 1.0 / (1.0 + e), 0.0, -e / (1.0 + e)],
        1e-6,
    );
    assert!(grads.get(big).unwrap().iter().all(|v| v.is_finite()));
}

#[test]
fn softmax_analytic() {
    // y = softmax([0, ln 3]) = [1/4, 3/4]; ∂y_1/∂x = y_1 (e_1 − y) = [−3/16, 3/16]
    let g = Graph::new();
    let x = g.variable(arr(&[2], &[0.0, 3f32.ln()]));
    let y = x.softmax(0).unwrap();
    close(&y.value(), &[0.25, 0.75], 1e-6);
    let gr = g.backward(y.slice(0, 1, 2).unwrap().sum_all()).unwrap();
    close(gr.get(x).unwrap(), &[-3.0 / 16.0, 3.0 / 16.0], 1e-6);
}

#[test]
fn layer_norm_hand_and_gradcheck() {
    // lane [1, 2, 3, 6]: μ = 3, σ² = (4+1+0+9)/4 = 3.5; x̂ = (x−3)/√(3.5+ε)
    let g = Graph::new();
    let x = g.variable(arr(&[1, 4], &[1.0, 2.0, 3.0, 6.0]));
    let w = g.variable(arr(&[4], &[1.0, 2.0, 0.5, -1.0]));
    let b = g.variable(arr(&[4], &[0.0, 0.1, 0.2, 0.3]));
    let y = x.layer_norm(1, Some(w), Some(b), 1e-5).unwrap();
    let r = 1.0 / (3.5f32 + 1e-5).sqrt();
    let want: Vec<f32> = [-2.0f32, -1.0, 0.0, 3.0]
        .iter()
        .zip([1.0f32, 2.0, 0.5, -1.0])
        .zip([0.0f32, 0.1, 0.2, 0.3])
        .map(|((d, w), b)| d * r * w + b)
        .collect();
    close(&y.value(), &want, 1e-5);
    // Σ y w.r.t. bias = 1 each; w.r.t. weight = x̂
    let gr = g.backward(y.sum_all()).unwrap();
    close(gr.get(b).unwrap(), &[1.0; 4], 1e-6);
    close(gr.get(w).unwrap(), &[-2.0 * r, -r, 0.0, 3.0 * r], 1e-5);
    // channel axis of [B, C, H, W], with and without affine
    let x4 = rand_array(&[2, 3, 2, 2], 2, -2.0, 2.0);
    let w3 = rand_array(&[3], 3, 0.5, 1.5);
    let b3 = rand_array(&[3], 4, -0.5, 0.5);
    gradcheck("layer_norm_affine", &[x4.clone(), w3, b3], |_, v| {
        v[0].layer_norm(1, Some(v[1]), Some(v[2]), 1e-5)
    });
    gradcheck(
        "layer_norm_last",
        &[rand_array(&[3, 5], 5, -2.0, 2.0)],
        |_, v| v[0].layer_norm(1, None, None, 1e-5),
    );
    let bad = g.constant(Array::zeros(vec![2]));
    assert!(x.layer_norm(1, Some(bad), None, 1e-5).is_err());
}

#[test]
fn l2_normalize_analytic_and_gradcheck() {
    // x = [3, 4]: y = [0.6, 0.8]; ∂y_0/∂x = (e_0 − y_0 y)/‖x‖ = [(1−0.36)/5, −0.48/5]
    let g = Graph::new();
    let x = g.variable(arr(&[1, 2], &[3.0, 4.0]));
    let y = x.l2_normalize(1, 1e-12).unwrap();
    close(&y.value(), &[0.6, 0.8], 1e-6);
    let gr = g.backward(y.slice(1, 0, 1).unwrap().sum_all()).unwrap();
    close(gr.get(x).unwrap(), &[0.64 / 5.0, -0.48 / 5.0], 1e-6);
    gradcheck(
        "l2_normalize",
        &[rand_array(&[4, 3], 6, -2.0, 2.0)],
        |_, v| v[0].l2_normalize(1, 1e-12),
    );
    gradcheck(
        "l2_normalize_ax0",
        &[rand_array(&[4, 3], 7, -2.0, 2.0)],
        |_, v| v[0].l2_normalize(0, 1e-12),
    );
}

/// Direct 7-loop convolution (PyTorch semantics), the reference for `conv2d`.
fn naive_conv(x: &Array, w: &Array, b: Option<&Array>, p: Conv2dParams) -> Array {
    let (bs, c, h, wd) = (x.shape()[0], x.shape()[1], x.shape()[2], x.shape()[3]);
    let (o, cg, kh, kw) = (w.shape()[0], w.shape()[1], w.shape()[2], w.shape()[3]);
    let og = o / p.groups;
    let ho = (h + 2 * p.padding - p.dilation * (kh - 1) - 1) / p.stride + 1;
    let wo = (wd + 2 * p.padding - p.dilation * (kw - 1) - 1) / p.stride + 1;
    let _ = c;
    let mut y = Array::zeros(vec![bs, o, ho, wo]);
    for bi in 0..bs {
        for oc in 0..o {
            let grp = oc / og;
            for i in 0..ho {
                for j in 0..wo {
                    let mut acc = b.map_or(0.0, |b| b[[oc]]);
                    for cc in 0..cg {
                        let ic = grp * cg + cc;
                        for u in 0..kh {
                            for v in 0..kw {
                                let yi =
                                    (i * p.stride + u * p.dilation) as isize - p.padding as isize;
                                let xj =
                                    (j * p.stride + v * p.dilation) as isize - p.padding as isize;
                                if yi >= 0 && xj >= 0 && (yi as usize) < h && (xj as usize) < wd {
                                    acc +=
                                        w[[oc, cc, u, v]] * x[[bi, ic, yi as usize, xj as usize]];
                                }
                            }
                        }
                    }
                    y[[bi, oc, i, j]] = acc;
                }
            }
        }
    }
    y
}

fn conv_cases() -> Vec<(usize, usize, usize, usize, usize, Conv2dParams)> {
    // (C, O, k, H, W, params)
    let p = |stride, padding, dilation, groups| Conv2dParams {
        stride,
        padding,
        dilation,
        groups,
    };
    vec![
        (3, 4, 3, 5, 6, p(1, 0, 1, 1)),
        (3, 4, 3, 6, 5, p(2, 1, 1, 1)),
        (2, 3, 3, 7, 7, p(1, 2, 2, 1)),
        (4, 6, 2, 5, 5, p(1, 1, 1, 2)),
        (4, 4, 3, 6, 6, p(1, 1, 1, 4)), // depthwise
        (3, 3, 7, 8, 8, p(1, 3, 1, 3)), // depthwise 7×7, padding 3 (ConvNeXt)
        (2, 2, 7, 2, 2, p(1, 3, 1, 2)), // depthwise 7×7 on a plane narrower than the kernel reach
        (3, 3, 3, 7, 6, p(1, 2, 2, 3)), // depthwise, dilation 2, non-square plane
        (2, 2, 3, 9, 9, p(1, 0, 1, 2)), // depthwise, no padding
        (4, 8, 3, 5, 5, p(2, 1, 1, 4)), // groups = C, channel multiplier 2 (general path)
        (3, 2, 4, 8, 8, p(4, 0, 1, 1)), // patchify stem
        (2, 2, 3, 6, 6, p(2, 2, 2, 2)), // everything at once
    ]
}

#[test]
fn conv2d_matches_naive_loops() {
    for (k, &(c, o, ks, h, w, p)) in conv_cases().iter().enumerate() {
        let x = rand_array(&[2, c, h, w], 100 + k as u64, -1.0, 1.0);
        let wt = rand_array(&[o, c / p.groups, ks, ks], 200 + k as u64, -1.0, 1.0);
        let b = rand_array(&[o], 300 + k as u64, -1.0, 1.0);
        let g = Graph::no_grad();
        let y = g
            .constant(x.clone())
            .conv2d(g.constant(wt.clone()), Some(g.constant(b.clone())), p)
            .unwrap();
        let r = naive_conv(&x, &wt, Some(&b), p);
        assert_eq!(y.shape(), r.shape(), "case {k}");
        close(&y.value(), r.as_slice().unwrap(), 1e-4);
    }
}

#[test]
fn conv2d_large_enough_for_the_parallel_paths_matches_naive_loops() {
    // im2col of 8·3·3 rows × 24·24 columns and a 24×24 depthwise plane per channel: above the
    // parallel threshold, so the multi-threaded paths run (on a pool of more than one thread).
    let p = |groups| Conv2dParams {
        stride: 1,
        padding: 1,
        dilation: 1,
        groups,
    };
    for (k, (o, groups)) in [(4usize, 1usize), (8, 8)].into_iter().enumerate() {
        let (c, h, w) = (8usize, 24usize, 24usize);
        let x = rand_array(&[1, c, h, w], 700 + k as u64, -1.0, 1.0);
        let wt = rand_array(&[o, c / groups, 3, 3], 800 + k as u64, -1.0, 1.0);
        let g = Graph::no_grad();
        let y = g
            .constant(x.clone())
            .conv2d(g.constant(wt.clone()), None, p(groups))
            .unwrap();
        let r = naive_conv(&x, &wt, None, p(groups));
        close(&y.value(), r.as_slice().unwrap(), 1e-4);
    }
}

#[test]
fn conv2d_gradcheck() {
    for (k, &(c, o, ks, h, w, p)) in conv_cases().iter().enumerate() {
        let x = rand_array(&[2, c, h, w], 400 + k as u64, -1.0, 1.0);
        let wt = rand_array(&[o, c / p.groups, ks, ks], 500 + k as u64, -1.0, 1.0);
        let b = rand_array(&[o], 600 + k as u64, -1.0, 1.0);
        gradcheck(&format!("conv2d case {k}"), &[x, wt, b], |_, v| {
            v[0].conv2d(v[1], Some(v[2]), p)
        });
    }
}

#[test]
fn conv2d_analytic_and_errors() {
    // 1×1 input channel, 2×2 image, 2×2 kernel, no padding: y = Σ w ⊙ x; ∂y/∂w = x, ∂y/∂x = w.
    let g = Graph::new();
    let x = g.variable(arr(&[1, 1, 2, 2], &[1.0, 2.0, 3.0, 4.0]));
    let w = g.variable(arr(&[1, 1, 2, 2], &[0.5, -1.0, 2.0, 0.0]));
    let y = x.conv2d(w, None, Conv2dParams::default()).unwrap();
    assert!((y.item().unwrap() - (0.5 - 2.0 + 6.0)).abs() < 1e-6);
    let gr = g.backward(y.sum_all()).unwrap();
    close(gr.get(w).unwrap(), &[1.0, 2.0, 3.0, 4.0], 1e-6);
    close(gr.get(x).unwrap(), &[0.5, -1.0, 2.0, 0.0], 1e-6);
    let w3 = g.constant(Array::zeros(vec![2, 3, 1, 1]));
    assert!(x.conv2d(w3, None, Conv2dParams::default()).is_err());
    let big = g.constant(Array::zeros(vec![1, 1, 3, 3]));
    assert!(x.conv2d(big, None, Conv2dParams::default()).is_err());
}

#[test]
fn upsample_bilinear_hand_values() {
    // input [[0, 1], [2, 3]] → 4×4.
    let g = Graph::new();
    let x = g.variable(arr(&[1, 1, 2, 2], &[0.0, 1.0, 2.0, 3.0]));
    // align_corners = true: src = o·(2−1)/(4−1) = o/3 → row weights 0, 1/3, 2/3, 1; value = 2r + c.
    let y = x.upsample_bilinear(4, 4, true).unwrap();
    let t = [0.0f32, 1.0 / 3.0, 2.0 / 3.0, 1.0];
    let want: Vec<f32> = t
        .iter()
        .flat_map(|r| t.iter().map(move |c| 2.0 * r + c))
        .collect();
    close(&y.value(), &want, 1e-6);
    // align_corners = false: src = max(0, (o+0.5)/2 − 0.5) = 0, 0.25, 0.75, 1.25 → clamped taps
    // give weights 0, 0.25, 0.75, 1 (index 1 is the last row, so 1.25 blends row 1 with itself).
    let y = x.upsample_bilinear(4, 4, false).unwrap();
    let t = [0.0f32, 0.25, 0.75, 1.0];
    let want: Vec<f32> = t
        .iter()
        .flat_map(|r| t.iter().map(move |c| 2.0 * r + c))
        .collect();
    close(&y.value(), &want, 1e-6);
    // gradient of the sum: each input receives the total weight it contributes = 16/4 = 4
    let gr = g.backward(y.sum_all()).unwrap();
    close(gr.get(x).unwrap(), &[4.0; 4], 1e-5);
    // downsampling 3 → 2 without corners: src = (o+0.5)·1.5 − 0.5 = 0.25, 1.75
    let z = g
        .constant(arr(&[1, 1, 1, 3], &[0.0, 10.0, 20.0]))
        .upsample_bilinear(1, 2, false)
        .unwrap();
    close(&z.value(), &[2.5, 17.5], 1e-5);
}

#[test]
fn upsample_and_pool_gradcheck() {
    let x = rand_array(&[1, 2, 3, 4], 8, -1.0, 1.0);
    for ac in [true, false] {
        gradcheck("upsample", &[x.clone()], |_, v| {
            v[0].upsample_bilinear(6, 5, ac)
        });
        gradcheck("downsample", &[x.clone()], |_, v| {
            v[0].upsample_bilinear(2, 3, ac)
        });
    }
    gradcheck(
        "avg_pool2d",
        &[rand_array(&[2, 2, 5, 5], 9, -1.0, 1.0)],
        |_, v| v[0].avg_pool2d(2, 2),
    );
    gradcheck(
        "avg_pool2d_overlap",
        &[rand_array(&[1, 2, 5, 4], 10, -1.0, 1.0)],
        |_, v| v[0].avg_pool2d(3, 1),
    );
    gradcheck("global_avg_pool2d", &[x], |_, v| v[0].global_avg_pool2d());
}

#[test]
fn avg_pool_analytic() {
    // 2×2 windows, stride 2 over 4×4 = 0..16: means 2.5, 4.5, 10.5, 12.5; ∂Σy/∂x = 1/4 everywhere.
    let g = Graph::new();
    let x = g.variable(
        Array::from_shape_vec(vec![1, 1, 4, 4], (0..16).map(|v| v as f32).collect()).unwrap(),
    );
    let y = x.avg_pool2d(2, 2).unwrap();
    close(&y.value(), &[2.5, 4.5, 10.5, 12.5], 1e-6);
    let gr = g.backward(y.sum_all()).unwrap();
    close(gr.get(x).unwrap(), &[0.25; 16], 1e-7);
    assert!(x.avg_pool2d(5, 1).is_err());
    let gp = x.global_avg_pool2d().unwrap();
    assert!((gp.item().unwrap() - 7.5).abs() < 1e-6);
}

#[test]
fn dropout_train_and_eval() {
    let g = Graph::new();
    let x = g.variable(Array::ones(vec![4000]));
    // eval: identity
    let y = x.dropout(0.25);
    close(&y.value(), &vec![1.0; 4000], 0.0);
    g.set_training(true);
    g.set_seed(5);
    let y = x.dropout(0.25);
    let v = y.value();
    let kept = v.iter().filter(|&&a| a > 0.0).count() as f32 / 4000.0;
    assert!((kept - 0.75).abs() < 0.03, "kept {kept}");
    assert!(v.iter().all(|&a| a == 0.0 || (a - 1.0 / 0.75).abs() < 1e-6));
    // ∂y/∂x = mask / (1 − p), i.e. equal to y for x = 1
    let gr = g.backward(y.sum_all()).unwrap();
    close(gr.get(x).unwrap(), v.as_slice().unwrap(), 1e-6);
    // finite differences through a fixed mask (every evaluation re-seeds identically)
    gradcheck("dropout", &[rand_array(&[4, 5], 12, -1.0, 1.0)], |g, v| {
        g.set_training(true);
        g.set_seed(9);
        Ok(v[0].dropout(0.4))
    });
    // same seed, same mask
    g.set_seed(5);
    assert_eq!(*x.dropout(0.25).value(), *v);
}
