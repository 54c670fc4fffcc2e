//! Degenerate geometry in the pose back end (RELIABILITY.md §3).
//!
//! Property: for identical points, collinear points, zero normals, a handful
//! of points (an object seen edge-on) and far-away scene points, every solver
//! returns either an `Err` or an outcome whose numbers are free of NaN (a bad
//! fit must show as a large residual / low inlier fraction, never as NaN).
//! Checked on `correspondence_candidates`, `candidates_from_indices`,
//! `kabsch`, `fuse` (all four fusions) and `icp_point_to_plane`.
//!
//! A test pinning a bug found here names the input, the cause and the fix in its
//! doc comment; such tests were `#[ignore]`d until the owning crate fixed the bug
//! (all have been fixed; RELIABILITY.md lists them).

use bipose_geom::rotation::{axis_angle, random_rotation};
use bipose_geom::ModelToCamera;
use bipose_pose::{
    candidates_from_indices, correspondence_candidates, fuse, icp_point_to_plane, kabsch,
    CandidateParams, FpsSource, Fusion, IcpParams, PoseError,
};
use bipose_ppf::OrientedPoint;
use nalgebra::{Matrix3, Vector3};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

fn pose_ok(p: &ModelToCamera) -> bool {
    p.is_finite()
}

fn is_rotation(r: &Matrix3<f64>) -> bool {
    (r.transpose() * r - Matrix3::identity()).abs().max() < 1e-6
        && (r.determinant() - 1.0).abs() < 1e-6
}

/// The degenerate point layouts of this file: (name, positions, normals).
fn layouts(rng: &mut ChaCha8Rng) -> Vec<(&'static str, Vec<Vector3<f64>>, Vec<Vector3<f64>>)> {
    let p = Vector3::new(0.01, -0.02, 0.7);
    let dir = Vector3::new(1.0, 2.0, -0.5).normalize();
    let mut out = vec![
        ("identical points", vec![p; 50], vec![Vector3::z(); 50]),
        (
            "identical points, zero normals",
            vec![p; 50],
            vec![Vector3::zeros(); 50],
        ),
        (
            "collinear points",
            (0..50).map(|k| p + dir * (k as f64 * 0.002)).collect(),
            vec![Vector3::z(); 50],
        ),
        (
            "collinear, normals along the line",
            (0..50).map(|k| p + dir * (k as f64 * 0.002)).collect(),
            vec![dir; 50],
        ),
        (
            "two distinct points",
            (0..50)
                .map(|k| if k % 2 == 0 { p } else { p + dir * 0.05 })
                .collect(),
            vec![-Vector3::z(); 50],
        ),
        (
            "normals ±x",
            (0..50)
                .map(|k| p + Vector3::new(0.0, k as f64 * 1e-3, (k % 7) as f64 * 1e-3))
                .collect(),
            (0..50)
                .map(|k| {
                    if k % 2 == 0 {
                        Vector3::x()
                    } else {
                        -Vector3::x()
                    }
                })
                .collect(),
        ),
    ];
    // A few points of an object seen edge-on: 6 nearly collinear pixels with noise.
    let edge: Vec<Vector3<f64>> = (0..6)
        .map(|k| p + dir * (k as f64 * 0.003) + Vector3::new(0.0, 0.0, rng.random::<f64>() * 1e-5))
        .collect();
    out.push((
        "edge-on, 6 points",
        edge,
        vec![Vector3::new(0.0, 0.0, -1.0); 6],
    ));
    out
}

fn oriented(p: &[Vector3<f64>], n: &[Vector3<f64>]) -> Vec<OrientedPoint> {
    p.iter()
        .zip(n)
        .map(|(p, n)| OrientedPoint::new(*p, *n))
        .collect()
}

#[test]
fn candidates_on_degenerate_correspondences_are_finite_or_errors() {
    let mut rng = ChaCha8Rng::seed_from_u64(801);
    let gt = ModelToCamera::new(random_rotation(&mut rng), Vector3::new(0.05, 0.0, 0.8));
    for (name, pts, nrm) in layouts(&mut rng) {
        let canon = oriented(&pts, &nrm);
        let scene: Vec<OrientedPoint> = canon
            .iter()
            .map(|c| OrientedPoint::new(gt.apply(&c.p), gt.rotate(&c.n)))
            .collect();
        for source in [FpsSource::Scene, FpsSource::Canonical] {
            let p = CandidateParams {
                num_fps: 20,
                fps_source: source,
                seed: 3,
                ..Default::default()
            };
            match correspondence_candidates(&scene, &canon, &p) {
                Err(_) => {}
                Ok(out) => {
                    assert!(!out.candidates.is_empty(), "{name}: Ok without candidates");
                    for c in &out.candidates {
                        assert!(pose_ok(&c.pose), "{name}: non-finite pose {:?}", c.pose);
                        assert!(!c.residual.is_nan(), "{name}: NaN residual");
                        assert!(
                            c.residual >= 0.0,
                            "{name}: negative residual {}",
                            c.residual
                        );
                        assert!(is_rotation(&c.pose.cam_r_model), "{name}: not a rotation");
                    }
                }
            }
        }
    }
}

#[test]
fn candidates_with_two_correspondences_and_equal_indices() {
    let a = OrientedPoint::new(Vector3::new(0.0, 0.0, 0.5), Vector3::zeros());
    let b = OrientedPoint::new(Vector3::new(0.0, 0.0, 0.5), Vector3::zeros());
    // N = 2 identical points, zero normals: one pair each way.
    let out = correspondence_candidates(&[a, b], &[a, b], &CandidateParams::default())
        .expect("two correspondences suffice");
    assert!(out
        .candidates
        .iter()
        .all(|c| pose_ok(&c.pose) && !c.residual.is_nan()));
    // Only r == i pairs: an error, not an empty Ok.
    assert!(matches!(
        candidates_from_indices(&[a, b], &[a, b], &[1], &[1], 0.1),
        Err(PoseError::TooFew { .. })
    ));
    // One correspondence: an error.
    assert!(correspondence_candidates(&[a], &[a], &CandidateParams::default()).is_err());
}

#[test]
fn kabsch_rejects_degenerate_sets_and_solves_planar_ones() {
    let p = Vector3::new(0.1, 0.2, 0.3);
    let d = Vector3::new(0.3, -0.1, 0.2);
    let same = vec![p; 10];
    let line: Vec<_> = (0..10).map(|k| p + d * k as f64).collect();
    let two: Vec<_> = (0..10).map(|k| if k < 5 { p } else { p + d }).collect();
    for (name, src) in [
        ("identical", &same),
        ("collinear", &line),
        ("two distinct", &two),
    ] {
        match kabsch(src, src, None) {
            Err(PoseError::Degenerate { .. }) => {}
            other => panic!("{name}: expected Degenerate, got {other:?}"),
        }
    }
    // Weights that leave only two points: degenerate as well.
    let mut rng = ChaCha8Rng::seed_from_u64(802);
    let cloud: Vec<Vector3<f64>> = (0..10)
        .map(|_| Vector3::new(rng.random(), rng.random(), rng.random()))
        .collect();
    let mut w = vec![0.0; 10];
    w[2] = 1.0;
    w[7] = 3.0;
    assert!(matches!(
        kabsch(&cloud, &cloud, Some(&w)),
        Err(PoseError::Degenerate { .. })
    ));
    // Tiny but non-zero weights (f32-sized, 1e-30) are not degenerate (relative rank
    // test). Measured here: 1e-150 still works, 1e-200 gives Degenerate (the SVD sees
    // singular values of ~1e-202 as 0), far below any f32 attention weight.
    let tiny = vec![1e-30; 10];
    let r = kabsch(&cloud, &cloud, Some(&tiny)).expect("scaled weights");
    assert!(is_rotation(&r.cam_r_model) && r.cam_t_model.norm() < 1e-9);
    // Planar (rank 2) sets are solvable and give a proper rotation.
    let gt = ModelToCamera::new(random_rotation(&mut rng), Vector3::new(0.0, 0.1, 0.9));
    let plane: Vec<_> = (0..12)
        .map(|k| Vector3::new((k % 4) as f64 * 0.01, (k / 4) as f64 * 0.01, 0.0))
        .collect();
    let moved: Vec<_> = plane.iter().map(|x| gt.apply(x)).collect();
    let est = kabsch(&plane, &moved, None).expect("planar");
    assert!((est.cam_r_model - gt.cam_r_model).abs().max() < 1e-9);
    // Three points, two of them identical: collinear.
    let tri = vec![p, p, p + d];
    assert!(matches!(
        kabsch(&tri, &tri, None),
        Err(PoseError::Degenerate { .. })
    ));
}

#[test]
fn fusion_of_cancelling_or_identical_candidates_has_no_nan() {
    let t = Vector3::new(0.0, 0.0, 1.0);
    let half_turns = [Vector3::x(), Vector3::y(), Vector3::z()]
        .iter()
        .map(|a| ModelToCamera::new(axis_angle(a, std::f64::consts::PI), t))
        .collect::<Vec<_>>();
    // identity + three half turns: the matrices sum to zero.
    let mut cancel = vec![ModelToCamera::new(Matrix3::identity(), t)];
    cancel.extend(half_turns.iter().copied());
    let opposite = vec![
        ModelToCamera::new(Matrix3::identity(), t),
        ModelToCamera::new(axis_angle(&Vector3::z(), std::f64::consts::PI), t),
    ];
    let one = vec![ModelToCamera::new(Matrix3::identity(), t)];
    for (name, set) in [
        ("cancelling", &cancel),
        ("opposite", &opposite),
        ("single", &one),
    ] {
        for f in [
            Fusion::Mean,
            Fusion::MeanSo3,
            Fusion::QuaternionMarkley,
            Fusion::Cluster { angle_deg: 5.0 },
        ] {
            match fuse(set, &f) {
                Err(_) => {}
                Ok(o) => {
                    assert!(pose_ok(&o.pose), "{name} {f:?}: non-finite pose");
                    assert!(!o.spread_deg.is_nan(), "{name} {f:?}: NaN spread");
                    assert!(o.num_used >= 1 && o.num_used <= set.len());
                    if !matches!(f, Fusion::Mean) {
                        assert!(
                            is_rotation(&o.pose.cam_r_model),
                            "{name} {f:?}: not a rotation"
                        );
                    }
                }
            }
        }
    }
}

/// A 6×6 cm square patch (z = 0) with normals +z, 1 cm spacing: planar model.
fn plane_model() -> (Vec<Vector3<f64>>, Vec<Vector3<f64>>) {
    let pts: Vec<_> = (0..49)
        .map(|k| Vector3::new((k % 7) as f64 * 0.01, (k / 7) as f64 * 0.01, 0.0))
        .collect();
    (pts, vec![Vector3::z(); 49])
}

#[test]
fn icp_on_degenerate_scenes_is_finite_or_an_error() {
    let (mp, mn) = plane_model();
    let init = ModelToCamera::new(Matrix3::identity(), Vector3::zeros());
    let p0 = Vector3::new(0.03, 0.03, 0.001);
    let scenes: Vec<(&str, Vec<Vector3<f64>>)> = vec![
        ("identical scene points", vec![p0; 20]),
        (
            "collinear scene points",
            (0..20)
                .map(|k| Vector3::new(k as f64 * 0.003, 0.02, 0.001))
                .collect(),
        ),
        (
            "six points",
            (0..6)
                .map(|k| Vector3::new(k as f64 * 0.01, 0.0, 0.0005))
                .collect(),
        ),
        ("far away", vec![Vector3::new(5.0, 5.0, 5.0); 20]),
    ];
    for (name, scene) in &scenes {
        match icp_point_to_plane(&mp, &mn, scene, &init, &IcpParams::default()) {
            Err(_) => {}
            Ok(o) => {
                assert!(pose_ok(&o.pose), "{name}: non-finite pose");
                assert!(is_rotation(&o.pose.cam_r_model), "{name}: not a rotation");
                assert!(o.rmse.is_finite(), "{name}: rmse {}", o.rmse);
                assert!(
                    (0.0..=1.0).contains(&o.inlier_fraction),
                    "{name}: inlier fraction {}",
                    o.inlier_fraction
                );
            }
        }
    }
    // A model whose points are all identical, or all collinear.
    let same = vec![Vector3::new(0.0, 0.0, 0.0); 30];
    let line: Vec<_> = (0..30)
        .map(|k| Vector3::new(k as f64 * 0.002, 0.0, 0.0))
        .collect();
    let scene: Vec<_> = (0..30)
        .map(|k| Vector3::new(k as f64 * 0.002, 0.0005, 0.0))
        .collect();
    for (name, m) in [("identical model", &same), ("collinear model", &line)] {
        match icp_point_to_plane(
            m,
            &vec![Vector3::z(); 30],
            &scene,
            &init,
            &IcpParams::default(),
        ) {
            Err(_) => {}
            Ok(o) => assert!(pose_ok(&o.pose) && o.rmse.is_finite(), "{name}: {o:?}"),
        }
    }
}

/// Found by reading `crates/pose/src/icp.rs` (end of `icp_point_to_plane`):
/// `rmse` is set to `f64::NAN` when the final linearisation has no inlier.
/// With `max_iterations = 0` the loop (which errors on < 6 inliers) never runs,
/// so a scene far from the model returns `Ok` with `rmse = NaN` and
/// `inlier_fraction = 0`. The same NaN is reachable with iterations > 0 when
/// the last update moves every scene point out of `max_correspondence_dist`.
#[test]
fn icp_without_inliers_never_reports_nan_rmse() {
    let (mp, mn) = plane_model();
    let far = vec![Vector3::new(5.0, 5.0, 5.0); 20];
    let p = IcpParams {
        max_iterations: 0,
        ..Default::default()
    };
    match icp_point_to_plane(&mp, &mn, &far, &ModelToCamera::identity(), &p) {
        Err(_) => {}
        Ok(o) => assert!(
            !o.rmse.is_nan(),
            "Ok with rmse = NaN, inlier_fraction {}",
            o.inlier_fraction
        ),
    }
}

/// Found by reading `crates/pose/src/icp.rs`: zero model normals make every row
/// `a_k` and residual zero, the damped normal equations give a zero update and
/// ICP "converges" at once with `rmse = 0` and `inlier_fraction = 1`, i.e. a
/// perfect score for a fit that measured nothing. Documented here as a
/// degenerate-input finding: a low score (or an error) is expected.
#[test]
fn icp_with_zero_model_normals_is_not_a_perfect_fit() {
    let (mp, _) = plane_model();
    let zero = vec![Vector3::zeros(); mp.len()];
    // The scene is 5 mm off the plane: a real fit would see that residual.
    let scene: Vec<_> = mp
        .iter()
        .map(|p| p + Vector3::new(0.0, 0.0, 0.005))
        .collect();
    match icp_point_to_plane(
        &mp,
        &zero,
        &scene,
        &ModelToCamera::identity(),
        &IcpParams::default(),
    ) {
        Err(_) => {}
        Ok(o) => assert!(
            o.rmse > 1e-3,
            "zero normals reported rmse {} (inliers {})",
            o.rmse,
            o.inlier_fraction
        ),
    }
}

#[test]
fn random_degenerate_mixtures_never_give_nan() {
    // Seeded property test: clouds mixing duplicates, a line and zero normals.
    let mut rng = ChaCha8Rng::seed_from_u64(803);
    let mut oks = 0;
    for case in 0..60 {
        let n = rng.random_range(2..40);
        let base = Vector3::new(
            rng.random::<f64>() - 0.5,
            rng.random::<f64>() - 0.5,
            0.5 + rng.random::<f64>(),
        );
        let dir = bipose_testkit::random_centered(&mut rng);
        let pts: Vec<Vector3<f64>> = (0..n)
            .map(|_| match rng.random_range(0..3) {
                0 => base,
                1 => base + dir * rng.random::<f64>() * 0.1,
                _ => base + Vector3::new(rng.random(), rng.random(), rng.random()) * 1e-9,
            })
            .collect();
        let nrm: Vec<Vector3<f64>> = (0..n)
            .map(|_| match rng.random_range(0..4) {
                0 => Vector3::zeros(),
                1 => Vector3::x(),
                2 => -Vector3::x(),
                _ => dir,
            })
            .collect();
        let canon = oriented(&pts, &nrm);
        let p = CandidateParams {
            num_fps: 12,
            seed: case,
            ..Default::default()
        };
        if let Ok(out) = correspondence_candidates(&canon, &canon, &p) {
            oks += 1;
            for c in &out.candidates {
                assert!(
                    pose_ok(&c.pose) && !c.residual.is_nan(),
                    "case {case}: {c:?}"
                );
            }
            let poses: Vec<ModelToCamera> = out.candidates.iter().map(|c| c.pose).collect();
            for f in [
                Fusion::MeanSo3,
                Fusion::QuaternionMarkley,
                Fusion::Cluster { angle_deg: 10.0 },
            ] {
                if let Ok(o) = fuse(&poses, &f) {
                    assert!(
                        pose_ok(&o.pose) && !o.spread_deg.is_nan(),
                        "case {case} {f:?}: {o:?}"
                    );
                }
            }
        }
    }
    // The property must have been exercised, not skipped by errors.
    assert!(oks > 30, "only {oks} of 60 cases produced candidates");
}
