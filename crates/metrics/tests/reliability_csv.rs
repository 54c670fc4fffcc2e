//! Reliability of the metrics crate (RELIABILITY.md §1 and §3).
//!
//! - Results CSV reader under corrupted input: seeded mutations of valid
//!   files (the real BOP19 results from `../shared/data/bop-results` when
//!   present, plus a fixture) must give `Ok` or `Err`, never a panic; every
//!   set of rows the reader accepts must be accepted by the writer, and the
//!   writer's output must parse back to the same rows.
//! - The writer never writes NaN or ∞: rows with extreme finite values are
//!   either rejected or written as text that parses back.
//! - ADD / ADD-S / tables on degenerate inputs (identical points, one point,
//!   collinear points, NaN / ∞ errors, zero diameters, no records) never give
//!   NaN in an output, and the table JSON round-trips.
//!
//! A test pinning a bug found here names the input, the cause and the fix in its
//! doc comment; such tests were `#[ignore]`d until the owning crate fixed the bug
//! (all have been fixed; RELIABILITY.md lists them).

use std::panic::{catch_unwind, AssertUnwindSafe};
use std::path::Path;

use bipose_geom::rotation::{axis_angle, random_rotation};
use bipose_geom::{KdTree3, ModelToCamera};
use bipose_metrics::csv::{format_bop_csv, parse_bop_csv, BopEstimate, HEADER};
use bipose_metrics::table::{build_table, ObjectRecord, Table};
use bipose_metrics::{ad, add, adi, adi_with_tree, re, te, ycb_auc};
use nalgebra::{Matrix3, Vector3};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

const EXTREME_TOKENS: [&str; 14] = [
    "0",
    "-1",
    "1e309",
    "-1e309",
    "nan",
    "inf",
    "4294967296",
    "18446744073709551616",
    "1e308",
    "-0",
    "2147483648",
    "1e-320",
    "+5",
    "0x10",
];

/// One seeded mutation of CSV text (1–4 stacked edits, byte- and token-level).
fn mutate(input: &[u8], rng: &mut ChaCha8Rng) -> Vec<u8> {
    let mut v = input.to_vec();
    for _ in 0..rng.random_range(1..=4) {
        let len = v.len();
        match rng.random_range(0..7) {
            0 if len > 0 => {
                let i = rng.random_range(0..len);
                v[i] ^= 1 << rng.random_range(0..7);
            }
            1 if len > 0 => {
                let i = rng.random_range(0..len);
                v[i] = [b',', b' ', b'\n', b'\r', b'-', b'.', b'e', b'9', b'\t', 0]
                    [rng.random_range(0..10)];
            }
            2 if len > 0 => {
                let i = rng.random_range(0..len);
                let n = rng.random_range(1..=(len - i).min(80));
                v.drain(i..i + n);
            }
            3 if len > 0 => {
                let i = rng.random_range(0..len);
                let n = rng.random_range(1..=(len - i).min(200));
                let chunk = v[i..i + n].to_vec();
                let j = rng.random_range(0..=len);
                v.splice(j..j, chunk);
            }
            4 if len > 0 => v.truncate(rng.random_range(0..len)),
            5 => {
                let i = rng.random_range(0..=len);
                let s = [
                    "scene_id,im_id,obj_id,score,R,t,time\n",
                    ",",
                    "\n",
                    " 1",
                    "\u{feff}",
                ][rng.random_range(0..5)];
                v.splice(i..i, s.bytes());
            }
            _ => {
                let is_num =
                    |b: u8| b.is_ascii_digit() || b == b'.' || b == b'-' || b == b'e' || b == b'+';
                let starts: Vec<usize> = (0..v.len())
                    .filter(|&i| v[i].is_ascii_digit() && (i == 0 || !is_num(v[i - 1])))
                    .collect();
                if let Some(&s) = starts.get(rng.random_range(0..starts.len().max(1))) {
                    let mut e = s;
                    while e < v.len() && is_num(v[e]) {
                        e += 1;
                    }
                    v.splice(
                        s..e,
                        EXTREME_TOKENS[rng.random_range(0..EXTREME_TOKENS.len())].bytes(),
                    );
                }
            }
        }
    }
    v
}

/// The reader/writer contract on one input; panics on a violation.
fn check_csv(bytes: &[u8]) {
    let Ok(text) = std::str::from_utf8(bytes) else {
        return;
    };
    let Ok(rows) = parse_bop_csv(text, Path::new("mutant.csv")) else {
        return;
    };
    for r in &rows {
        assert!(
            r.score.is_finite() && r.time.is_finite() && r.pose.is_finite(),
            "non-finite row accepted: {r:?}"
        );
    }
    let out = format_bop_csv(&rows)
        .unwrap_or_else(|e| panic!("writer rejected rows the reader accepted: {e}"));
    assert!(
        !out.contains("NaN") && !out.contains("inf"),
        "writer wrote a non-finite value:\n{out}"
    );
    let back = parse_bop_csv(&out, Path::new("<rewritten>"))
        .unwrap_or_else(|e| panic!("rewritten CSV does not parse: {e}"));
    assert_eq!(back.len(), rows.len());
    for (a, b) in rows.iter().zip(&back) {
        assert_eq!(
            (a.scene_id, a.im_id, a.obj_id),
            (b.scene_id, b.im_id, b.obj_id)
        );
        assert!((a.score - b.score).abs() <= 1e-12 * a.score.abs().max(1.0));
    }
}

fn fuzz_bounded(name: &str, seed_input: &[u8], seed: u64, cases: usize) {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let hook = std::panic::take_hook();
    std::panic::set_hook(Box::new(|_| {}));
    let mut failures = Vec::new();
    for case in 0..cases {
        let m = mutate(seed_input, &mut rng);
        if let Err(p) = catch_unwind(AssertUnwindSafe(|| check_csv(&m))) {
            let msg = p.downcast_ref::<String>().cloned().unwrap_or_default();
            failures.push((case, m, msg));
        }
    }
    std::panic::set_hook(hook);
    if let Some((case, m, msg)) = failures.first() {
        panic!(
            "{name}: {} of {cases} mutants violated the contract (seed {seed}); first: case {case}: {msg}\ninput: {:?}",
            failures.len(),
            String::from_utf8_lossy(m)
        );
    }
}

fn fixture() -> String {
    let mut s = format!("{HEADER}\n");
    s.push_str("2,3,1,0.9,1 0 0 0 1 0 0 0 1,100 0 1000,0.5\n");
    s.push_str("2,3,5,1e-3,0 -1 0 1 0 0 0 0 1,-1e2 2.5 7e2,0.5\n");
    s.push_str("2,4,1,1,0.36 0.48 -0.8 -0.8 0.6 0 0.48 0.64 0.6,0 0 0,-1\n");
    s
}

#[test]
fn csv_fixture_mutants_keep_the_reader_writer_contract() {
    check_csv(fixture().as_bytes());
    fuzz_bounded("fixture", fixture().as_bytes(), 901, 6000);
}

#[test]
fn real_results_mutants_keep_the_reader_writer_contract() {
    let Some(dir) = bipose_testkit::shared_data("bop-results") else {
        return;
    };
    let entries = std::fs::read_dir(&dir).expect("read bop-results");
    let mut files: Vec<_> = entries
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.extension().is_some_and(|x| x == "csv"))
        .collect();
    files.sort();
    assert!(!files.is_empty());
    for (k, f) in files.iter().enumerate() {
        let text = std::fs::read_to_string(f).expect("read results");
        // The first 40 lines: real formatting (float32 digits, time per image), small enough to mutate fast.
        let head: String = text.split_inclusive('\n').take(40).collect();
        check_csv(head.as_bytes());
        fuzz_bounded(
            &f.display().to_string(),
            head.as_bytes(),
            910 + k as u64,
            1500,
        );
    }
}

fn row(t: Vector3<f64>, r: Matrix3<f64>, score: f64) -> BopEstimate {
    BopEstimate {
        scene_id: 1,
        im_id: 2,
        obj_id: 3,
        score,
        pose: ModelToCamera::new(r, t),
        time: 0.25,
    }
}

#[test]
fn writer_rejects_non_finite_rows() {
    for bad in [
        row(Vector3::new(f64::NAN, 0.0, 1.0), Matrix3::identity(), 1.0),
        row(
            Vector3::new(0.0, 0.0, 1.0),
            Matrix3::from_element(f64::INFINITY),
            1.0,
        ),
        row(Vector3::new(0.0, 0.0, 1.0), Matrix3::identity(), f64::NAN),
        BopEstimate {
            time: f64::NEG_INFINITY,
            ..row(Vector3::zeros(), Matrix3::identity(), 1.0)
        },
    ] {
        assert!(format_bop_csv(&[bad]).is_err(), "accepted {bad:?}");
    }
    // Extreme but representable values round-trip.
    let extreme = [row(
        Vector3::new(1e300, -1e-300, 5e-324),
        Matrix3::from_element(-1e308),
        1e308,
    )];
    let out = format_bop_csv(&extreme).expect("finite row");
    let back = parse_bop_csv(&out, Path::new("<mem>")).expect("parses back");
    assert!((back[0].pose.cam_t_model.x - 1e300).abs() < 1e288);
}

/// Found by reading `crates/metrics/src/csv.rs::format_bop_csv`: the finiteness
/// checks run on `t` in **metres**, but the file gets `t · 1000` (mm) from
/// `ModelToCamera::to_bop_mm`. A finite translation above f64::MAX / 1000
/// (≈ 1.8e305 m) is written as `inf`, which the reader then rejects: the writer
/// produced a file that cannot be read. (Such a pose is only reachable from
/// corrupt input, e.g. a diverged network output, but the writer must not write ∞.)
/// Suggested fix: check `to_bop_mm()`'s values for finiteness instead.
#[test]
fn writer_never_writes_infinity() {
    let r = [row(Vector3::new(1e306, 0.0, 1.0), Matrix3::identity(), 0.5)];
    match format_bop_csv(&r) {
        Err(_) => {}
        Ok(text) => {
            assert!(!text.contains("inf"), "wrote ∞:\n{text}");
            assert!(parse_bop_csv(&text, Path::new("<mem>")).is_ok());
        }
    }
}

// ------------------------------------------------- degenerate metric inputs

fn no_nan(v: f64) -> bool {
    !v.is_nan()
}

#[test]
fn add_adi_on_degenerate_point_sets_are_never_nan() {
    let mut rng = ChaCha8Rng::seed_from_u64(920);
    let p = Vector3::new(0.01, 0.02, -0.03);
    let sets: Vec<(&str, Vec<Vector3<f64>>)> = vec![
        ("empty", vec![]),
        ("one point", vec![p]),
        ("identical", vec![p; 100]),
        ("origin only", vec![Vector3::zeros(); 10]),
        (
            "collinear",
            (0..100).map(|k| Vector3::x() * (k as f64 * 1e-3)).collect(),
        ),
        (
            "coplanar grid",
            (0..100)
                .map(|k| Vector3::new((k % 10) as f64, (k / 10) as f64, 0.0) * 0.01)
                .collect(),
        ),
    ];
    for (name, pts) in &sets {
        for _ in 0..10 {
            let gt = ModelToCamera::new(random_rotation(&mut rng), Vector3::new(0.0, 0.0, 1.0));
            let est = ModelToCamera::new(
                random_rotation(&mut rng),
                Vector3::new(rng.random(), 0.0, 1.0),
            );
            for (a, b) in [(&est, &gt), (&gt, &gt)] {
                let vals = [
                    add(a, b, pts),
                    adi(a, b, pts),
                    ad(a, b, pts, true),
                    ad(a, b, pts, false),
                ];
                assert!(
                    vals.iter().all(|v| no_nan(*v) && *v >= 0.0),
                    "{name}: {vals:?}"
                );
                if pts.is_empty() {
                    assert!(
                        vals.iter().all(|v| v.is_infinite()),
                        "{name}: empty set must score ∞"
                    );
                } else if std::ptr::eq(a, b) {
                    assert!(
                        vals.iter().all(|v| *v < 1e-12),
                        "{name}: same pose must score 0: {vals:?}"
                    );
                }
                if let Ok(tree) = KdTree3::new(pts) {
                    let t = adi_with_tree(a, b, pts, &tree);
                    assert!(
                        (t - vals[1]).abs() < 1e-9,
                        "{name}: tree {t} vs {}",
                        vals[1]
                    );
                }
            }
        }
    }
    // Non-finite or non-rotation poses: ∞ or a number, never NaN.
    let pts = &sets[4].1;
    let nan_pose = ModelToCamera::new(Matrix3::from_element(f64::NAN), Vector3::zeros());
    let zero_r = ModelToCamera::new(Matrix3::zeros(), Vector3::new(0.0, 0.0, 1.0));
    let gt = ModelToCamera::identity();
    for est in [nan_pose, zero_r] {
        for v in [
            add(&est, &gt, pts),
            adi(&est, &gt, pts),
            re(&est, &gt),
            te(&est, &gt),
        ] {
            assert!(!v.is_nan() || !est.is_finite(), "{est:?}: {v}");
        }
        assert!(no_nan(add(&est, &gt, pts)) && no_nan(adi(&est, &gt, pts)));
    }
    // A half-turn about a symmetry axis: ADD-S of a line along that axis is 0.
    let turned = ModelToCamera::new(
        axis_angle(&Vector3::x(), std::f64::consts::PI),
        Vector3::zeros(),
    );
    assert!(adi(&turned, &gt, pts) < 1e-12);
}

#[test]
fn tables_of_degenerate_records_have_no_nan_and_round_trip() {
    let rec = |obj_id, add_m: f64, adi_m: f64, diameter_m: f64| ObjectRecord {
        obj_id,
        add_m,
        adi_m,
        symmetric: obj_id % 2 == 0,
        diameter_m,
    };
    let cases: Vec<(&str, Vec<ObjectRecord>)> = vec![
        ("no records", vec![]),
        (
            "all missing",
            vec![rec(1, f64::INFINITY, f64::INFINITY, 0.1); 4],
        ),
        (
            "NaN errors",
            vec![
                rec(1, f64::NAN, f64::NAN, 0.1),
                rec(2, 0.001, f64::NAN, 0.1),
            ],
        ),
        (
            "zero and NaN diameters",
            vec![
                rec(1, 0.0, 0.0, 0.0),
                rec(2, 0.001, 0.001, f64::NAN),
                rec(3, 0.0, 0.0, -1.0),
            ],
        ),
        ("negative errors", vec![rec(4, -1.0, -0.5, 0.1)]),
        ("perfect", vec![rec(5, 0.0, 0.0, 0.1); 3]),
    ];
    for (name, recs) in &cases {
        for k in [0.1, 0.0, 2.0] {
            let t = build_table(recs, k);
            for r in t.rows.iter().chain([&t.mean, &t.all]) {
                for v in [
                    r.ad_recall_pct,
                    r.adi_auc_pct,
                    r.add_auc_pct,
                    r.adi_below_2cm_pct,
                ] {
                    assert!(
                        v.is_finite() && (0.0..=100.0 + 1e-9).contains(&v),
                        "{name} (k {k}), row {}: {v}",
                        r.label
                    );
                }
                for m in [r.add_mean_m, r.adi_mean_m].into_iter().flatten() {
                    assert!(m.is_finite(), "{name}: mean {m}");
                }
            }
            let md = t.to_markdown();
            assert!(
                !md.contains("NaN") && !md.contains("inf"),
                "{name}: markdown\n{md}"
            );
            if k.is_finite() {
                let json = t.to_json().expect("table JSON");
                // serde_json writes NaN as `null`, which `from_json` rejects for an f64 field,
                // so the round trip below is the NaN check.
                let back = Table::from_json(&json).unwrap_or_else(|e| panic!("{name}: {e}"));
                assert_eq!(back.rows.len(), t.rows.len());
            }
        }
    }
    // The AUC of degenerate error lists.
    for d in [
        vec![],
        vec![f64::NAN; 3],
        vec![0.0; 5],
        vec![-0.5],
        vec![f64::INFINITY],
    ] {
        let a = ycb_auc(&d, 0.1);
        assert!(
            a.is_finite() && (0.0..=100.0 + 1e-9).contains(&a),
            "{d:?}: {a}"
        );
    }
}

/// Found by this file: `crates/metrics/src/auc.rs::ycb_auc` keeps negative
/// distances (they pass `d <= max`) and they enter the recall curve as
/// negative-width intervals, so `ycb_auc(&[-1.0, 0.05], 0.1)` is 600 %. No
/// metric in the crate produces a negative distance, but `ObjectRecord` and
/// `ycb_auc` are public, and a percentage above 100 in a table is a silent
/// corruption. Suggested fix: treat a negative (or NaN) distance as invalid
/// (count it as a failure like ∞), or clamp it to 0.
#[test]
fn auc_of_negative_distances_stays_within_0_and_100() {
    let a = ycb_auc(&[-1.0, 0.05], 0.1);
    assert!((0.0..=100.0 + 1e-9).contains(&a), "AUC {a}");
}
