//! Degenerate geometry in the point-pair-feature crate (RELIABILITY.md §3).
//!
//! Property: identical points, collinear points, zero normals, a handful of
//! depth pixels (an object seen edge-on) and empty inputs give an `Err` or
//! finite outputs — unit normals, finite rotations with det = +1, PPF weights
//! in (0, 1] — never NaN. Checked on `estimate_normals`, `normals_from_depth`,
//! `farthest_point_sampling`, `pair_pose` and `ppf_target`.
//!
//! The seeded cases use the shared test RNG (`bipose_testkit::rng`, ChaCha8).

use bipose_geom::CameraIntrinsics;
use bipose_ppf::{
    estimate_normals, farthest_point_sampling, normals_from_depth, pair_pose, ppf_target,
    NormalParams, OrientedPoint, PpfTargetParams,
};
use bipose_testkit::{ChaCha8Rng, Rng};
use nalgebra::{Matrix3, Vector3};

fn unit_or_fallback_ok(n: &Vector3<f64>) -> bool {
    n.iter().all(|v| v.is_finite()) && (n.norm() - 1.0).abs() < 1e-9
}

fn degenerate_clouds() -> Vec<(&'static str, Vec<Vector3<f64>>)> {
    let p = Vector3::new(0.02, -0.01, 0.6);
    let d = Vector3::new(0.3, -0.2, 0.9).normalize();
    vec![
        ("empty", vec![]),
        ("one point", vec![p]),
        ("identical", vec![p; 40]),
        (
            "two clusters of duplicates",
            (0..40)
                .map(|k| if k % 2 == 0 { p } else { p + d * 0.005 })
                .collect(),
        ),
        (
            "collinear",
            (0..40).map(|k| p + d * (k as f64 * 5e-4)).collect(),
        ),
        ("point at the viewpoint", vec![Vector3::zeros(); 10]),
        (
            "micro-noise around one point",
            (0..40)
                .map(|k| p + Vector3::new(k as f64, 0.0, (k % 3) as f64) * 1e-15)
                .collect(),
        ),
    ]
}

#[test]
fn estimate_normals_on_degenerate_clouds_are_unit_vectors() {
    for (name, pts) in degenerate_clouds() {
        for max_nn in [0, 3, 30] {
            let params = NormalParams {
                radius: 0.02,
                max_nn,
            };
            let n = estimate_normals(&pts, &params, &Vector3::zeros());
            assert_eq!(n.len(), pts.len(), "{name}");
            for (i, v) in n.iter().enumerate() {
                assert!(
                    unit_or_fallback_ok(v),
                    "{name} (max_nn {max_nn}): normal {i} = {v:?}"
                );
                // Oriented toward the viewpoint (origin) unless the point is the viewpoint.
                if pts[i].norm() > 0.0 {
                    assert!(v.dot(&-pts[i]) >= -1e-12, "{name}: normal {i} faces away");
                }
            }
        }
    }
    // Degenerate radius parameters.
    let pts = vec![Vector3::new(0.0, 0.0, 1.0); 5];
    for radius in [0.0, -1.0, f64::NAN, f64::INFINITY] {
        let n = estimate_normals(
            &pts,
            &NormalParams { radius, max_nn: 30 },
            &Vector3::zeros(),
        );
        assert!(n.iter().all(unit_or_fallback_ok), "radius {radius}: {n:?}");
    }
}

fn camera(w: u32, h: u32) -> CameraIntrinsics {
    CameraIntrinsics {
        fx: 500.0,
        fy: 500.0,
        cx: w as f64 / 2.0,
        cy: h as f64 / 2.0,
        width: w,
        height: h,
    }
}

#[test]
fn depth_normals_with_few_valid_pixels_are_unit_or_none() {
    let (w, h) = (32usize, 24usize);
    let k = camera(w as u32, h as u32);
    // An object seen edge-on: 1, 3, 5 and 9 valid pixels on one row, one column, one diagonal.
    for count in [1usize, 3, 5, 9] {
        for layout in 0..3 {
            let mut depth = vec![0f32; w * h];
            for j in 0..count {
                let (u, v) = match layout {
                    0 => (10 + j, 12),
                    1 => (16, 5 + j),
                    _ => (5 + j, 5 + j),
                };
                depth[v * w + u] = 0.8 + j as f32 * 1e-3;
            }
            for r in [0, 1, 2, 5] {
                let n = normals_from_depth(&depth, w, h, &k, r);
                let valid = n.iter().filter(|x| x.is_some()).count();
                assert_eq!(valid, count, "{count} pixels, layout {layout}");
                for (i, v) in n.iter().enumerate() {
                    let Some(v) = v else { continue };
                    assert!(
                        unit_or_fallback_ok(v),
                        "{count} px, layout {layout}, r {r}: {v:?}"
                    );
                    let p = k.back_project((i % w) as f64, (i / w) as f64, depth[i] as f64);
                    assert!(
                        v.dot(&-p) >= -1e-12,
                        "normal {v:?} at {p:?} faces away from the camera"
                    );
                }
            }
        }
    }
    // All-invalid depth (zeros, NaN, ∞, negative) gives no normal at all.
    let bad: Vec<f32> = (0..w * h)
        .map(|i| [0.0, f32::NAN, f32::INFINITY, -1.0][i % 4])
        .collect();
    assert!(normals_from_depth(&bad, w, h, &k, 2)
        .iter()
        .all(Option::is_none));
    // Zero-sized images.
    assert!(normals_from_depth(&[], 0, 0, &k, 2).is_empty());
    assert_eq!(normals_from_depth(&[], 0, 5, &k, 2).len(), 0);
    // A constant depth (fronto-parallel plane) gives exactly (0, 0, −1).
    let flat = vec![1.0f32; w * h];
    for v in normals_from_depth(&flat, w, h, &k, 1).iter().flatten() {
        assert!((v - Vector3::new(0.0, 0.0, -1.0)).norm() < 1e-9, "{v:?}");
    }
}

#[test]
fn fps_on_degenerate_clouds_returns_distinct_indices() {
    for (name, pts) in degenerate_clouds() {
        let n = pts.len();
        for k in [0, 1, n / 2, n] {
            if k > 0 && n == 0 {
                continue;
            }
            let idx = farthest_point_sampling(&pts, k, 0)
                .unwrap_or_else(|e| panic!("{name}, k {k}: {e}"));
            assert_eq!(idx.len(), k, "{name}");
            let mut s = idx.clone();
            s.sort_unstable();
            s.dedup();
            assert_eq!(s.len(), k, "{name}, k {k}: repeated indices {idx:?}");
            assert!(idx.iter().all(|&i| i < n));
        }
        assert!(
            farthest_point_sampling(&pts, n + 1, 0).is_err(),
            "{name}: k > n accepted"
        );
    }
}

fn is_rotation(r: &Matrix3<f64>) -> bool {
    r.iter().all(|v| v.is_finite())
        && (r.transpose() * r - Matrix3::identity()).abs().max() < 1e-9
        && (r.determinant() - 1.0).abs() < 1e-9
}

#[test]
fn pair_pose_on_degenerate_pairs_is_a_finite_rigid_motion() {
    let p = Vector3::new(0.01, 0.02, 0.5);
    let q = Vector3::new(0.04, 0.02, 0.5);
    let normals = [
        Vector3::zeros(),
        Vector3::x(),
        -Vector3::x(),
        Vector3::new(1.0, 1e-17, 0.0),
        Vector3::new(-1.0, 1e-150, 0.0),
        Vector3::new(1e-300, 0.0, 0.0),
        Vector3::new(0.0, 3.0, -4.0),
    ];
    let positions = [p, q, p + (q - p) * 1e-12];
    let mut tested = 0;
    for &a in &positions {
        for &b in &positions {
            for &na in &normals {
                for &nb in &normals {
                    let s_r = OrientedPoint::new(a, na);
                    let s_i = OrientedPoint::new(b, nb);
                    let m_r = OrientedPoint::new(a * 0.5, nb);
                    let m_i = OrientedPoint::new(b * 0.5, na);
                    let t = pair_pose(&s_r, &s_i, &m_r, &m_i);
                    assert!(
                        is_rotation(&t.cam_r_model),
                        "a {a:?} b {b:?} na {na:?} nb {nb:?}: {t:?}"
                    );
                    assert!(t.cam_t_model.iter().all(|v| v.is_finite()));
                    tested += 1;
                }
            }
        }
    }
    assert_eq!(tested, 9 * 49);
    // Seeded random pairs drawn from the same degenerate pools.
    let mut rng = bipose_testkit::rng(804);
    for _ in 0..2000 {
        let pick = |rng: &mut ChaCha8Rng| {
            OrientedPoint::new(
                positions[rng.random_range(0..3)],
                normals[rng.random_range(0..normals.len())],
            )
        };
        let (a, b, c, d) = (
            pick(&mut rng),
            pick(&mut rng),
            pick(&mut rng),
            pick(&mut rng),
        );
        let t = pair_pose(&a, &b, &c, &d);
        assert!(is_rotation(&t.cam_r_model) && t.cam_t_model.iter().all(|v| v.is_finite()));
    }
}

#[test]
fn ppf_target_on_degenerate_inputs_stays_in_unit_interval() {
    let p = Vector3::new(0.0, 0.01, 0.02);
    let cases: Vec<(&str, Vec<Vector3<f64>>, Vec<Vector3<f64>>)> = vec![
        (
            "identical, zero normals",
            vec![p; 20],
            vec![Vector3::zeros(); 20],
        ),
        (
            "identical, unit normals",
            vec![p; 20],
            vec![Vector3::z(); 20],
        ),
        (
            "collinear, normals along the line",
            (0..20)
                .map(|k| p + Vector3::x() * (k as f64 * 1e-3))
                .collect(),
            vec![Vector3::x(); 20],
        ),
        (
            "sub-epsilon offsets",
            (0..20)
                .map(|k| p + Vector3::x() * (k as f64 * 1e-12))
                .collect(),
            vec![Vector3::y(); 20],
        ),
        (
            "non-unit normals",
            vec![p; 5],
            vec![
                Vector3::new(0.0, 0.0, 1e-30),
                Vector3::new(1e30, 0.0, 0.0),
                Vector3::zeros(),
                Vector3::x(),
                -Vector3::x(),
            ],
        ),
    ];
    for (name, pts, nrm) in &cases {
        for unoriented in [false, true] {
            let params = PpfTargetParams {
                unoriented_normals: unoriented,
                ..Default::default()
            };
            let w = ppf_target(pts, nrm, pts, nrm, &params);
            assert_eq!(w.len(), pts.len() * pts.len());
            for (k, v) in w.iter().enumerate() {
                assert!(
                    v.is_finite() && *v > 0.0 && *v <= 1.0 + 1e-6,
                    "{name} (unoriented {unoriented}): W[{k}] = {v}"
                );
            }
        }
    }
    // Empty sides and missing normals.
    assert!(ppf_target(&[], &[], &[p], &[Vector3::z()], &PpfTargetParams::default()).is_empty());
    assert!(ppf_target(&[p], &[Vector3::z()], &[], &[], &PpfTargetParams::default()).is_empty());
    let w = ppf_target(&[p, p], &[], &[p], &[], &PpfTargetParams::default());
    assert!(
        w.iter()
            .all(|v| v.is_finite() && *v > 0.0 && *v <= 1.0 + 1e-6),
        "{w:?}"
    );
    // All terms switched off: W = 1 everywhere.
    let off = PpfTargetParams {
        use_d: false,
        use_theta_d: false,
        use_theta: false,
        ..Default::default()
    };
    let w = ppf_target(&cases[0].1, &cases[0].2, &cases[2].1, &cases[2].2, &off);
    assert!(w.iter().all(|v| (*v - 1.0).abs() < 1e-6));
}

/// Found by this file: `crates/ppf/src/pair_pose.rs::to_origin` tests the
/// rotation axis `(0, n_z, −n_y)` for being *exactly* zero. For a normal that is
/// −x up to a component below ~1e-154 (e.g. `(−1, 0, 1e-300)`), the axis is
/// non-zero but its squared norm underflows to 0, so `Unit::new_normalize`
/// divides by 0 and the whole pose is NaN. Only f64 inputs can carry such
/// components (f32 normals cannot), so the risk is low, but the output is NaN.
/// Suggested fix: use the fallback axis `+y` when `axis.norm() < 1e-12` (the
/// angle `acos(n_x)` is then 0 or π, both exact about any axis ⊥ x).
#[test]
fn pair_pose_with_a_normal_next_to_minus_x_is_finite() {
    let a = OrientedPoint::new(
        Vector3::new(0.01, 0.02, 0.5),
        Vector3::new(-1.0, 0.0, 1e-300),
    );
    let b = OrientedPoint::new(Vector3::new(0.04, 0.02, 0.5), Vector3::z());
    let t = pair_pose(&a, &b, &a, &b);
    assert!(
        is_rotation(&t.cam_r_model) && t.cam_t_model.iter().all(|v| v.is_finite()),
        "{t:?}"
    );
}
