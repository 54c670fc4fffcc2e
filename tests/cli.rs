#![allow(clippy::unwrap_used)]
//! End-to-end tests of the `bipose` binary: help, synth → train → eval → infer on a small
//! generated dataset, bit-exact resume, `eval --results` on the real LM-O GT results CSV, and one
//! test per documented bad input (one line on stderr, non-zero exit, no panic).
//!
//! The tiny preset trains at tens of samples per second, so each test takes seconds in a release
//! build (`cargo test -p bipose --release`).

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

mod common;
use common::{bin, json, ok, ok_with_stderr, run, s, shared};

fn tmp(name: &str) -> bipose_testkit::ScratchDir {
    common::tmp("cli", name)
}

/// Runs a command that must fail with a one-line error containing `needle`.
fn fails_with(args: &[&str], needle: &str) {
    let o = run(args);
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(!o.status.success(), "bipose {args:?} succeeded");
    assert!(!err.contains("panicked"), "bipose {args:?} panicked: {err}");
    let last = err.lines().last().unwrap_or("");
    assert!(
        last.starts_with("error: ") && last.contains(needle),
        "bipose {args:?}: expected an error line with `{needle}`, got:\n{err}"
    );
    assert_eq!(
        err.lines().filter(|l| l.starts_with("error")).count(),
        1,
        "{err}"
    );
}

fn synth_json() -> serde_json::Value {
    serde_json::json!({
        "test_per_object": 3,
        "seed": 5,
        "obj_ids": [1, 2],
        "write_full_masks": false,
        "camera": {"fx": 286.0, "fy": 287.0, "cx": 160.0, "cy": 120.0, "width": 320, "height": 240},
        "distance_range": [0.45, 0.75], "view": {"min_pixels": 150}
    })
}

fn run_config(dir: &Path, epochs: usize) -> PathBuf {
    let cfg = serde_json::json!({
        "name": "cli-test",
        "model": {"preset": "tiny"},
        "dataset": {"name": "cli-test-data", "kind": "synth", "objects": [1, 2], "synth": synth_json()},
        "train": {"epochs": epochs, "samples_per_epoch": 8, "val_samples": 4, "lr": 1e-3, "lr_milestones": [[0, 1.0], [1, 0.5]], "seed": 3}
    });
    let p = dir.join("run.json");
    std::fs::write(&p, serde_json::to_string_pretty(&cfg).unwrap()).unwrap();
    p
}

/// Trains the one-epoch test config (`run_config(dir, 1)`) on a freshly generated dataset in
/// `dir`, with extra `--set` assignments; returns the dataset root and the run folder.
fn train_small(dir: &Path, sets: &[&str]) -> (PathBuf, PathBuf) {
    let data = dataset(dir);
    let cfg = run_config(dir, 1);
    let run_dir = dir.join("run");
    let mut args = vec![
        "train",
        "--config",
        s(&cfg),
        "--out",
        s(&run_dir),
        "--root",
        s(&data),
    ];
    for set in sets {
        args.extend(["--set", set]);
    }
    ok(&args);
    (data, run_dir)
}

/// The first test frame of the generated dataset: RGB, depth, the first visible mask and the
/// camera file.
fn first_frame(data: &Path) -> (PathBuf, PathBuf, PathBuf, PathBuf) {
    let scene = data.join("test/000001");
    (
        scene.join("rgb/000000.png"),
        scene.join("depth/000000.png"),
        scene.join("mask_visib/000000_000000.png"),
        data.join("camera.json"),
    )
}

/// Generates the small dataset with `bipose synth`.
fn dataset(dir: &Path) -> PathBuf {
    let sc = dir.join("synth.json");
    std::fs::write(&sc, synth_json().to_string()).unwrap();
    let data = dir.join("data");
    ok(&[
        "synth",
        "--config",
        sc.to_str().unwrap(),
        "--out",
        data.to_str().unwrap(),
    ]);
    assert!(data.join("test_targets_bop19.json").is_file());
    data
}

#[test]
fn help_lists_the_subcommands() {
    let out = ok(&["--help"]);
    for c in ["train", "eval", "infer", "synth", "masks", "demo"] {
        assert!(
            out.lines().any(|l| l.trim_start().starts_with(c)),
            "`{c}` missing from --help:\n{out}"
        );
    }
}

#[test]
fn train_eval_infer_end_to_end() {
    let dir = tmp("e2e");
    let (data, run_dir) = train_small(&dir, &[]);
    for f in [
        "run_config.json",
        "metrics.jsonl",
        "last/weights.safetensors",
        "last/optimizer.safetensors",
        "last/config.json",
        "last/state.json",
        "best/weights.safetensors",
    ] {
        assert!(run_dir.join(f).is_file(), "{f} missing");
    }
    let log = std::fs::read_to_string(run_dir.join("metrics.jsonl")).unwrap();
    let line: serde_json::Value = serde_json::from_str(log.lines().next().unwrap()).unwrap();
    assert!(
        line["loss"].as_f64().unwrap() > 0.0 && line["val_ad_pct"].is_number(),
        "{line}"
    );

    let ev = dir.join("eval");
    let out = ok(&[
        "eval",
        "--dataset",
        &format!("bop:{}", s(&data)),
        "--checkpoint",
        s(&run_dir),
        "--out",
        s(&ev),
    ]);
    assert!(out.contains("| ALL |"), "{out}");
    let table = json(&ev.join("table.json"));
    assert_eq!(table["all"]["count"].as_u64(), Some(6));
    let csv = std::fs::read_to_string(ev.join("results.csv")).unwrap();
    assert!(
        csv.starts_with("scene_id,im_id,obj_id,score,R,t,time"),
        "{csv}"
    );
    assert!(csv.lines().count() >= 2);
    let png = image::open(ev.join("curves.png")).unwrap();
    assert_eq!((png.width(), png.height()), (800, 560));
    // The legend of curves.png prints the table's own AUCs, to the printed digit.
    let md = std::fs::read_to_string(ev.join("table.md")).unwrap();
    let all: Vec<&str> = md
        .lines()
        .find(|l| l.starts_with("| ALL |"))
        .unwrap()
        .split('|')
        .map(str::trim)
        .collect();
    let curves = json(&ev.join("curves.json"));
    let legend = |k: usize| curves["curves"][k]["legend"].as_str().unwrap().to_string();
    assert_eq!(legend(0), format!("ALL ADD-S  {}", all[7]), "{md}");
    assert_eq!(legend(1), format!("ALL ADD  {}", all[8]), "{md}");

    // The estimates CSV scores the same through --results.
    let ev2 = dir.join("eval2");
    ok(&[
        "eval",
        "--dataset",
        &format!("bop:{}", s(&data)),
        "--results",
        s(&ev.join("results.csv")),
        "--out",
        s(&ev2),
    ]);
    let t2 = json(&ev2.join("table.json"));
    let (a, b) = (
        table["all"]["add_auc_pct"].as_f64().unwrap(),
        t2["all"]["add_auc_pct"].as_f64().unwrap(),
    );
    assert!((a - b).abs() < 0.5, "checkpoint {a} vs csv {b}");

    // One object, with the pose step changed from the command line (multi-start ICP).
    let ev3 = dir.join("eval-obj2");
    let data_arg = format!("bop:{}", s(&data));
    ok(&[
        "eval",
        "--dataset",
        &data_arg,
        "--checkpoint",
        s(&run_dir),
        "--out",
        s(&ev3),
        "--object",
        "2",
        "--set",
        "pose.icp=true",
        "--set",
        "pose.icp_starts=4",
        "--set",
        "pose.icp_points=256",
        "--set",
        "pose.icp_colour_weight=0.5",
    ]);
    let t3 = json(&ev3.join("table.json"));
    let rows = t3["rows"].as_array().unwrap();
    assert!(
        rows.len() == 1 && rows[0]["obj_id"].as_u64() == Some(2),
        "{t3}"
    );
    let ec = json(&ev3.join("eval_config.json"));
    assert!(
        ec["icp"].as_bool() == Some(true)
            && ec["pose"]["icp_starts"].as_u64() == Some(4)
            && ec["pose"]["icp_points"].as_u64() == Some(256),
        "{ec}"
    );
    let eval_fails = |extra: [&str; 2], needle: &str| {
        let mut args = vec!["eval", "--dataset", &data_arg, "--checkpoint", s(&run_dir)];
        args.extend(extra);
        fails_with(&args, needle);
    };
    eval_fails(["--object", "99"], "--object");
    eval_fails(["--set", "pose.bogus=1"], "pose.bogus");
    eval_fails(["--set", "pose.icp_starts=0"], "icp_starts");
    eval_fails(["--set", "pose.icp_points=3"], "icp_points");
    eval_fails(["--set", "pose.icp_colour_weight=-1"], "icp_colour_weight");
    eval_fails(["--set", "pose.icp_tie=-0.5"], "icp_tie");

    let scene = data.join("test/000002");
    let overlay = dir.join("overlay.png");
    let out = ok(&[
        "infer",
        "--checkpoint",
        s(&run_dir),
        "--rgb",
        s(&scene.join("rgb/000001.png")),
        "--depth",
        s(&scene.join("depth/000001.png")),
        "--mask",
        s(&scene.join("mask_visib/000001_000000.png")),
        "--camera",
        s(&data.join("camera.json")),
        "--object",
        "2",
        "--overlay",
        s(&overlay),
    ]);
    let v: serde_json::Value = serde_json::from_str(&out).unwrap();
    let t = v["t_mm"].as_array().unwrap();
    assert!(
        t[2].as_f64().unwrap() > 200.0 && t[2].as_f64().unwrap() < 1500.0,
        "{v}"
    );
    let q: f64 = v["quaternion_wxyz"]
        .as_array()
        .unwrap()
        .iter()
        .map(|x| x.as_f64().unwrap().powi(2))
        .sum();
    assert!((q - 1.0).abs() < 1e-6);
    assert!(v["ms"]["network"].as_f64().unwrap() > 0.0);
    assert_eq!(v["icp_points"].as_u64(), Some(0), "no ICP asked for: {v}");
    let rgb = image::open(scene.join("rgb/000001.png")).unwrap().to_rgb8();
    let ov = image::open(&overlay).unwrap().to_rgb8();
    // The overlay is the image plus a caption strip below it.
    assert_eq!(rgb.width(), ov.width());
    assert!(ov.height() > rgb.height(), "no caption strip");
    let changed = (0..rgb.height())
        .flat_map(|y| (0..rgb.width()).map(move |x| (x, y)))
        .filter(|&(x, y)| rgb.get_pixel(x, y) != ov.get_pixel(x, y))
        .count();
    assert!(changed > 10, "the overlay drew nothing");
    // --bbox works too.
    let out = ok(&[
        "infer",
        "--checkpoint",
        s(&run_dir),
        "--rgb",
        s(&scene.join("rgb/000001.png")),
        "--depth",
        s(&scene.join("depth/000001.png")),
        "--bbox",
        "100,60,120,120",
        "--camera",
        s(&data.join("camera.json")),
        "--object",
        "2",
    ]);
    assert!(out.contains("quaternion_wxyz"));
    std::fs::remove_dir_all(&dir).unwrap();
}

/// A safetensors file as (header JSON, tensor bytes): the header's key order (a hash map in the
/// writer) may differ between two writes of the same tensors, so the bytes are not compared whole.
fn safetensors(p: &Path) -> (serde_json::Value, Vec<u8>) {
    let b = std::fs::read(p).unwrap();
    let n = u64::from_le_bytes(b[..8].try_into().unwrap()) as usize;
    (
        serde_json::from_slice(&b[8..8 + n]).unwrap(),
        b[8 + n..].to_vec(),
    )
}

#[test]
fn resumed_run_equals_uninterrupted_run() {
    let dir = tmp("resume");
    let data = dataset(&dir);
    let cfg = run_config(&dir, 2);
    let (a, b) = (dir.join("a"), dir.join("b"));
    ok(&[
        "train",
        "--config",
        s(&cfg),
        "--out",
        s(&a),
        "--root",
        s(&data),
    ]);
    ok(&[
        "train",
        "--config",
        s(&cfg),
        "--out",
        s(&b),
        "--root",
        s(&data),
        "--stop-after",
        "1",
    ]);
    let state = json(&b.join("last/state.json"));
    assert_eq!(state["epochs_done"].as_u64(), Some(1));
    ok(&["train", "--resume", s(&b), "--root", s(&data)]);
    let wa = safetensors(&a.join("last/weights.safetensors"));
    let wb = safetensors(&b.join("last/weights.safetensors"));
    assert!(wa.1.len() > 1000);
    assert!(
        wa == wb,
        "resumed weights differ from the uninterrupted run"
    );
    let oa = safetensors(&a.join("last/optimizer.safetensors"));
    let ob = safetensors(&b.join("last/optimizer.safetensors"));
    assert!(oa == ob, "optimiser states differ");
    let la = std::fs::read_to_string(a.join("metrics.jsonl")).unwrap();
    let lb = std::fs::read_to_string(b.join("metrics.jsonl")).unwrap();
    assert_eq!(la.lines().count(), 2);
    assert_eq!(lb.lines().count(), 2);
    // A different seed gives different weights (the comparison above can fail).
    let c = dir.join("c");
    ok(&[
        "train",
        "--config",
        s(&cfg),
        "--out",
        s(&c),
        "--root",
        s(&data),
        "--set",
        "train.seed=4",
        "--stop-after",
        "1",
    ]);
    ok(&["train", "--resume", s(&c), "--root", s(&data)]);
    assert!(safetensors(&c.join("last/weights.safetensors")) != wa);
    std::fs::remove_dir_all(&dir).unwrap();
}

fn ad_pct(table: &Path) -> (f64, u64, u64) {
    let t = json(table);
    (
        t["all"]["ad_recall_pct"].as_f64().unwrap(),
        t["all"]["count"].as_u64().unwrap(),
        t["all"]["n_missing"].as_u64().unwrap(),
    )
}

#[test]
fn gt_results_csv_scores_100_percent_on_lmo_targets() {
    let lmo = shared().join("lmo");
    let csv = shared().join("bop-results/gt-pbrreal-rgb-mmodel_lmo-test_lmo.csv");
    if require_data(&[lmo.clone(), csv.clone()]).is_none() {
        return;
    }
    let dir = tmp("lmo");
    let ds = format!("bop:{}", s(&lmo));
    let out = ok(&[
        "eval",
        "--dataset",
        &ds,
        "--results",
        s(&csv),
        "--out",
        s(&dir.join("t")),
    ]);
    assert!(out.contains("test_targets_bop19.json"), "{out}");
    let (pct, n, missing) = ad_pct(&dir.join("t/table.json"));
    assert_eq!((n, missing), (1445, 0));
    assert!((pct - 100.0).abs() < 1e-9, "{pct}");
    ok(&[
        "eval",
        "--dataset",
        &ds,
        "--results",
        s(&csv),
        "--out",
        s(&dir.join("a")),
        "--all-instances",
    ]);
    let (pct, n, missing) = ad_pct(&dir.join("a/table.json"));
    assert_eq!(n, 1517);
    // 1445 of the 1517 GT instances have an estimate in the GT CSV; the rest count as failures.
    assert_eq!(missing, 1517 - 1445);
    assert!((pct - 95.25).abs() < 0.01, "{pct}");
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn bad_inputs_give_one_line_errors() {
    let dir = tmp("errors");
    // A bad path.
    fails_with(
        &[
            "train",
            "--config",
            "/nonexistent/run.json",
            "--out",
            s(&dir.join("x")),
        ],
        "/nonexistent/run.json",
    );
    fails_with(
        &[
            "eval",
            "--dataset",
            "bop:/nonexistent/ds",
            "--results",
            "r.csv",
        ],
        "/nonexistent/ds",
    );
    fails_with(
        &["eval", "--dataset", "coco", "--results", "r.csv"],
        "--dataset",
    );
    // An unknown and an out-of-range config key.
    let cfg = run_config(&dir, 1);
    fails_with(
        &[
            "train",
            "--config",
            s(&cfg),
            "--out",
            s(&dir.join("x")),
            "--set",
            "train.epochz=3",
        ],
        "epochz",
    );
    fails_with(
        &[
            "train",
            "--config",
            s(&cfg),
            "--out",
            s(&dir.join("x")),
            "--set",
            "model.crop_size=30",
        ],
        "crop_size",
    );
    // No dataset root anywhere: the message names all three places.
    let bop_cfg = dir.join("bop.json");
    let v = serde_json::json!({
        "name": "b", "model": {"preset": "tiny"},
        "dataset": {"name": "bipose-no-such-dataset", "kind": "bop", "train_splits": ["train"], "root": "/nonexistent/root"},
        "train": {"epochs": 1, "samples_per_epoch": 8, "val_samples": 0, "lr": 1e-3, "lr_milestones": [], "seed": 1}
    });
    std::fs::write(&bop_cfg, v.to_string()).unwrap();
    let o = bin()
        .args(["train", "--config", s(&bop_cfg), "--out", s(&dir.join("y"))])
        .env_remove("BIPOSE_DATA")
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        !o.status.success()
            && err.contains("--root")
            && err.contains("BIPOSE_DATA")
            && err.contains("/nonexistent/root"),
        "{err}"
    );

    // A trained checkpoint for the checkpoint errors.
    let (data, run_dir) = train_small(&dir, &["train.val_samples=0"]);
    let (rgb, depth, mask, cam) = first_frame(&data);
    let infer = |ck: &Path, extra: &[&str]| {
        let mut a = vec![
            "infer",
            "--checkpoint",
            s(ck),
            "--rgb",
            s(&rgb),
            "--depth",
            s(&depth),
            "--camera",
            s(&cam),
        ];
        a.extend_from_slice(extra);
        a.into_iter().map(String::from).collect::<Vec<_>>()
    };
    let call = |args: Vec<String>, needle: &str| {
        fails_with(&args.iter().map(String::as_str).collect::<Vec<_>>(), needle)
    };
    // An object id the checkpoint lacks.
    call(
        infer(&run_dir, &["--mask", s(&mask), "--object", "7"]),
        "object 7 is not in the checkpoint",
    );
    // A bad image path.
    call(
        infer(
            &run_dir,
            &["--mask", "/nonexistent/mask.png", "--object", "1"],
        ),
        "/nonexistent/mask.png",
    );
    // A crop with no valid depth: a box over a region with no depth.
    let zero = dir.join("zero-depth.png");
    image::ImageBuffer::<image::Luma<u16>, Vec<u16>>::new(320, 240)
        .save(&zero)
        .unwrap();
    let args: Vec<String> = vec![
        "infer",
        "--checkpoint",
        s(&run_dir),
        "--rgb",
        s(&rgb),
        "--depth",
        s(&zero),
        "--camera",
        s(&cam),
        "--bbox",
        "10,10,40,40",
        "--object",
        "1",
    ]
    .into_iter()
    .map(String::from)
    .collect();
    call(args, "no valid depth");
    // A checkpoint of another preset: resuming with another preset, and a checkpoint whose
    // config names another preset than its weights.
    fails_with(
        &[
            "train",
            "--resume",
            s(&run_dir),
            "--root",
            s(&data),
            "--set",
            "model.preset=cpu",
            "--set",
            "train.epochs=2",
        ],
        "checkpoint",
    );
    let bad = dir.join("bad-ck");
    std::fs::create_dir_all(&bad).unwrap();
    for f in ["weights.safetensors", "objects.json", "state.json"] {
        std::fs::copy(run_dir.join("last").join(f), bad.join(f)).unwrap();
    }
    let mut cpu: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(run_dir.join("last/config.json")).unwrap())
            .unwrap();
    cpu["n_points"] = serde_json::json!(500);
    cpu["name"] = serde_json::json!("cpu");
    std::fs::write(bad.join("config.json"), cpu.to_string()).unwrap();
    call(
        infer(&bad, &["--mask", s(&mask), "--object", "1"]),
        "preset `cpu`",
    );
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn synth_flags_write_the_requested_dataset() {
    let d = tmp("synth-flags");
    let out = d.join("data");
    ok(&[
        "synth",
        "--models",
        "procedural",
        "--train",
        "1",
        "--test",
        "2",
        "--visib",
        "0.3..0.9",
        "--seed",
        "7",
        "--set",
        "obj_ids=[3]",
        "--out",
        s(&out),
    ]);
    let gt: serde_json::Value = serde_json::from_str(
        &std::fs::read_to_string(out.join("test/000003/scene_gt.json")).unwrap(),
    )
    .unwrap();
    assert_eq!(
        gt.as_object().unwrap().len(),
        2,
        "two test frames of object 3"
    );
    let info: serde_json::Value = serde_json::from_str(
        &std::fs::read_to_string(out.join("test/000003/scene_gt_info.json")).unwrap(),
    )
    .unwrap();
    for (_, v) in info.as_object().unwrap() {
        let f = v[0]["visib_fract"].as_f64().unwrap();
        assert!((0.3..=0.9).contains(&f), "visib_fract {f} outside 0.3..0.9");
    }
    assert!(out.join("train/000003/scene_gt.json").exists());
    fails_with(
        &["synth", "--visib", "0.3-0.9", "--out", s(&out)],
        "expected A..B",
    );
}

/// Non-finite steps: a run whose every step is non-finite skips the steps, stops after
/// `train.max_bad_steps` in a row with a clear message, and leaves the last good checkpoint as
/// it was.
#[test]
fn diverging_run_stops_and_keeps_the_last_good_checkpoint() {
    let dir = tmp("diverge");
    let data = dataset(&dir);
    let cfg = run_config(&dir, 2);
    let run = dir.join("run");
    ok(&[
        "train",
        "--config",
        s(&cfg),
        "--out",
        s(&run),
        "--root",
        s(&data),
        "--stop-after",
        "1",
    ]);
    // Poison the first weight tensor of the checkpoint with NaN (safetensors: 8-byte header
    // length, JSON header with data_offsets relative to the data section).
    let wpath = run.join("last/weights.safetensors");
    let mut bytes = std::fs::read(&wpath).unwrap();
    let n = u64::from_le_bytes(bytes[..8].try_into().unwrap()) as usize;
    let header: serde_json::Value = serde_json::from_slice(&bytes[8..8 + n]).unwrap();
    let (_, first) = header
        .as_object()
        .unwrap()
        .iter()
        .find(|(k, _)| k.as_str() != "__metadata__")
        .unwrap();
    let off = first["data_offsets"].as_array().unwrap();
    let (a, b) = (
        off[0].as_u64().unwrap() as usize,
        off[1].as_u64().unwrap() as usize,
    );
    for chunk in bytes[8 + n + a..8 + n + b].chunks_exact_mut(4) {
        chunk.copy_from_slice(&f32::NAN.to_le_bytes());
    }
    std::fs::write(&wpath, &bytes).unwrap();
    let state_before = std::fs::read_to_string(run.join("last/state.json")).unwrap();
    let o = run_with_set(
        &["train", "--resume", s(&run), "--root", s(&data)],
        "train.max_bad_steps=2",
    );
    assert!(!o.status.success(), "a diverging run must fail");
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(err.contains("training diverged"), "stderr: {err}");
    assert!(!err.contains("panicked"), "stderr: {err}");
    let progress = format!("{}{}", String::from_utf8_lossy(&o.stdout), err);
    assert!(
        progress.contains("step skipped"),
        "each bad step is logged: {progress}"
    );
    // The last good checkpoint is untouched: same state, still loadable (the poisoned bytes are
    // the ones we wrote, nothing newer replaced them).
    assert_eq!(
        std::fs::read_to_string(run.join("last/state.json")).unwrap(),
        state_before
    );
    assert_eq!(std::fs::read(&wpath).unwrap(), bytes);
    std::fs::remove_dir_all(&dir).unwrap();
}

/// Runs `args`, then with `--set KEY=VALUE` appended when the subcommand takes it.
fn run_with_set(args: &[&str], set: &str) -> Output {
    let mut v: Vec<&str> = args.to_vec();
    v.extend(["--set", set]);
    run(&v)
}

use bipose_testkit::require_paths as require_data;

/// BOP19 AR: `bipose eval --results` on bop_toolkit's MegaPose LM-O CSV gives bop_toolkit's
/// AR_MSSD and AR_MSPD in `table.json` (`bop19`); LM-O in shared data has no depth images, so
/// VSD is skipped with the reason, and the ADD tables are still there. `--dataset lmo` is not
/// a name `DatasetArg::parse` accepts; `occ-linemod` is LM-O's.
#[test]
fn bop19_ar_of_megapose_on_lmo_matches_bop_toolkit() {
    let lmo = shared().join("lmo");
    let results = shared().join("bop-results");
    let csv = std::fs::read_dir(&results).ok().and_then(|rd| {
        let mut v: Vec<PathBuf> = rd
            .filter_map(|e| e.ok().map(|e| e.path()))
            .filter(|p| {
                p.file_name().is_some_and(|n| {
                    n.to_string_lossy()
                        .starts_with("cnos-fastsammegapose_lmo-test_")
                })
            })
            .collect();
        v.sort();
        v.into_iter().next()
    });
    let csv = csv.unwrap_or_else(|| results.join("cnos-fastsammegapose_lmo-test_<uuid>.csv"));
    if require_data(&[lmo.join("test_targets_bop19.json"), csv.clone()]).is_none() {
        return;
    }
    let dir = tmp("bop19-lmo");
    let t0 = std::time::Instant::now();
    let o = run(&[
        "eval",
        "--dataset",
        "occ-linemod",
        "--root",
        s(&lmo),
        "--results",
        s(&csv),
        "--out",
        s(&dir.join("t")),
    ]);
    let secs = t0.elapsed().as_secs_f64();
    let (out, err) = (
        String::from_utf8_lossy(&o.stdout),
        String::from_utf8_lossy(&o.stderr),
    );
    assert!(o.status.success(), "{out}\n{err}");
    eprintln!("bipose eval (ADD + BOP19 MSSD/MSPD of 1445 LM-O targets): {secs:.1} s\n{err}");
    let t = json(&dir.join("t/table.json"));
    let b = &t["bop19"];
    let ar_mssd = b["mssd"]["ar"].as_f64().unwrap();
    let ar_mspd = b["mspd"]["ar"].as_f64().unwrap();
    assert!((ar_mssd - 0.49411764705882344).abs() < 1e-9, "{ar_mssd}");
    assert!((ar_mspd - 0.6067128027681661).abs() < 1e-9, "{ar_mspd}");
    assert!(b["vsd"].is_null() && b["ar"].is_null(), "{}", b["vsd"]);
    let why = b["vsd_skipped"].as_str().unwrap();
    assert!(why.contains("no test depth"), "{why}");
    assert!(err.contains("VSD skipped"), "{err}");
    // Per object and per threshold.
    assert_eq!(b["mssd"]["per_object"].as_object().unwrap().len(), 8);
    assert_eq!(b["mspd"]["recalls"].as_array().unwrap().len(), 10);
    assert!(t["bop19_skipped"].is_null());
    // Printed beside the ADD table, and the ADD table is unchanged in shape.
    assert!(
        out.contains("AR_MSSD 0.4941") && out.contains("AR_MSPD 0.6067"),
        "{out}"
    );
    assert!(
        out.contains("| ALL | 1445 | - | 0.4941 | 0.6067 | - |"),
        "{out}"
    );
    assert!(out.contains("ADD(-S)<0.1d ALL"), "{out}");
    assert_eq!(t["all"]["count"].as_u64(), Some(1445));
    let png = image::open(dir.join("t/bop_recall.png")).unwrap();
    assert!(png.width() > 600);
    std::fs::remove_dir_all(&dir).unwrap();
}

/// One line of a BOP19 results CSV for a GT entry of `scene_gt.json`, t shifted by `dz` mm.
fn gt_line(scene: u32, im: &str, g: &serde_json::Value, dz: f64) -> String {
    let nums = |v: &serde_json::Value| -> Vec<f64> {
        v.as_array()
            .unwrap()
            .iter()
            .map(|x| x.as_f64().unwrap())
            .collect()
    };
    let r = nums(&g["cam_R_m2c"]);
    let mut t = nums(&g["cam_t_m2c"]);
    t[2] += dz;
    let join = |v: &[f64]| {
        v.iter()
            .map(|x| x.to_string())
            .collect::<Vec<_>>()
            .join(" ")
    };
    format!(
        "{scene},{im},{},1.0,{},{},-1",
        g["obj_id"].as_u64().unwrap(),
        join(&r),
        join(&t)
    )
}

/// Every GT instance of `data/test` as a results CSV, t_z + `dz` mm.
fn gt_csv(data: &Path, path: &Path, dz: f64) {
    let mut lines = vec!["scene_id,im_id,obj_id,score,R,t,time".to_string()];
    let mut scenes: Vec<PathBuf> = std::fs::read_dir(data.join("test"))
        .unwrap()
        .map(|e| e.unwrap().path())
        .collect();
    scenes.sort();
    for sc in scenes {
        let scene: u32 = sc.file_name().unwrap().to_str().unwrap().parse().unwrap();
        let gt = json(&sc.join("scene_gt.json"));
        for (im, list) in gt.as_object().unwrap() {
            for g in list.as_array().unwrap() {
                lines.push(gt_line(scene, im, g, dz));
            }
        }
    }
    std::fs::write(path, lines.join("\n")).unwrap();
}

/// BOP19 AR: VSD end to end on a `bipose synth` dataset with depth: its GT as results scores
/// AR_VSD = AR_MSSD = AR_MSPD = AR = 1; the GT 20 mm further along the optical axis scores
/// AR < 1. Bad inputs: a result for an object the dataset lacks, and `--no-bop-ar`, leave the
/// ADD tables and say why in one line.
#[test]
fn bop19_vsd_on_synthetic_depth_scores_gt_one_and_a_shift_less() {
    let dir = tmp("bop19-vsd");
    let data = dir.join("data");
    ok(&[
        "synth",
        "--models",
        "procedural",
        "--train",
        "0",
        "--test",
        "2",
        "--visib",
        "0.4..0.9",
        "--seed",
        "14",
        "--set",
        "obj_ids=[1,2]",
        "--set",
        r#"camera={"fx": 286.0, "fy": 287.0, "cx": 160.0, "cy": 120.0, "width": 320, "height": 240}"#,
        "--set",
        "distance_range=[0.45,0.75]",
        "--set",
        "view.min_pixels=150",
        "--out",
        s(&data),
    ]);
    assert!(data.join("test/000001/depth/000000.png").is_file());
    let ds = format!("bop:{}", s(&data));
    let eval = |csv: &Path, out: &str, extra: &[&str]| -> (serde_json::Value, String, String) {
        let out_dir = dir.join(out);
        let mut args = vec![
            "eval",
            "--dataset",
            &ds,
            "--results",
            s(csv),
            "--out",
            s(&out_dir),
        ];
        args.extend(extra);
        let o = run(&args);
        let (so, se) = (
            String::from_utf8_lossy(&o.stdout).into_owned(),
            String::from_utf8_lossy(&o.stderr).into_owned(),
        );
        assert!(o.status.success(), "{so}\n{se}");
        assert!(!se.contains("panicked"), "{se}");
        (json(&dir.join(out).join("table.json")), so, se)
    };
    let gt = dir.join("gt.csv");
    gt_csv(&data, &gt, 0.0);
    let (t, out, err) = eval(&gt, "gt", &[]);
    let b = &t["bop19"];
    assert!(b["vsd_skipped"].is_null(), "{}\n{err}", b["vsd_skipped"]);
    for k in ["vsd", "mssd", "mspd"] {
        assert_eq!(b[k]["ar"].as_f64(), Some(1.0), "AR_{k}\n{out}\n{err}");
    }
    assert_eq!(b["ar"].as_f64(), Some(1.0));
    assert_eq!(b["vsd"]["recalls"].as_array().unwrap().len(), 100);
    assert_eq!(b["counts"]["valid_gt_instances"].as_u64(), Some(4));
    assert!(out.contains("BOP19 AR 1.0000"), "{out}");
    assert!(dir.join("gt/bop_recall.png").is_file());

    let shifted = dir.join("shifted.csv");
    gt_csv(&data, &shifted, 20.0);
    let (t, out, _) = eval(&shifted, "shifted", &[]);
    let b = &t["bop19"];
    let (ar, vsd, mssd) = (
        b["ar"].as_f64().unwrap(),
        b["vsd"]["ar"].as_f64().unwrap(),
        b["mssd"]["ar"].as_f64().unwrap(),
    );
    assert!(
        ar < 1.0 && vsd < 1.0 && mssd < 1.0,
        "AR {ar}, VSD {vsd}, MSSD {mssd}\n{out}"
    );
    assert!(vsd > 0.0, "{vsd}");

    // A result for object 99, which the dataset lacks: one line, ADD tables as before.
    let mut text = std::fs::read_to_string(&gt).unwrap();
    text.push_str("\n1,0,99,1.0,1 0 0 0 1 0 0 0 1,0 0 500,-1");
    let bad = dir.join("bad.csv");
    std::fs::write(&bad, text).unwrap();
    let (t, out, err) = eval(&bad, "bad", &[]);
    assert!(t["bop19"].is_null());
    let why = t["bop19_skipped"].as_str().unwrap();
    assert!(why.contains("99"), "{why}");
    assert_eq!(
        err.lines()
            .filter(|l| l.contains("BOP19 AR not computed"))
            .count(),
        1,
        "{err}"
    );
    assert!((t["all"]["ad_recall_pct"].as_f64().unwrap() - 100.0).abs() < 1e-9);
    assert!(out.contains("ADD(-S)<0.1d ALL"), "{out}");
    assert!(!dir.join("bad/bop_recall.png").exists());

    let (t, _, _) = eval(&gt, "off", &["--no-bop-ar"]);
    assert!(t["bop19"].is_null());
    assert!(t["bop19_skipped"].as_str().unwrap().contains("--no-bop-ar"));
    std::fs::remove_dir_all(&dir).unwrap();
}

/// BOP19 AR, bad input: LM-O whose `models_eval/models_info.json` lost the symmetries of objects 10
/// and 11 (a copy with links to the shared files). The BOP19 score is still computed (the GT
/// as results scores 1 either way) and the doubt is named in one line per warning, in stderr
/// and in `table.json` (`bop19.warnings`); the ADD tables come out as before.
#[test]
fn bop19_names_a_models_info_without_symmetries() {
    let lmo = shared().join("lmo");
    let csv = shared().join("bop-results/gt-pbrreal-rgb-mmodel_lmo-test_lmo.csv");
    if require_data(&[lmo.join("models_eval/models_info.json"), csv.clone()]).is_none() {
        return;
    }
    let dir = tmp("bop19-nosym");
    let root = dir.join("lmo");
    std::fs::create_dir_all(root.join("models_eval")).unwrap();
    for f in ["camera.json", "test_targets_bop19.json", "test", "models"] {
        std::os::unix::fs::symlink(lmo.join(f).canonicalize().unwrap(), root.join(f)).unwrap();
    }
    let mut info = json(&lmo.join("models_eval/models_info.json"));
    for (id, m) in info.as_object_mut().unwrap() {
        m.as_object_mut().unwrap().remove("symmetries_discrete");
        let ply = format!("obj_{:06}.ply", id.parse::<u32>().unwrap());
        std::os::unix::fs::symlink(
            lmo.join("models_eval").join(&ply).canonicalize().unwrap(),
            root.join("models_eval").join(&ply),
        )
        .unwrap();
    }
    std::fs::write(
        root.join("models_eval/models_info.json"),
        serde_json::to_string(&info).unwrap(),
    )
    .unwrap();
    let o = run(&[
        "eval",
        "--dataset",
        &format!("bop:{}", s(&root)),
        "--results",
        s(&csv),
        "--out",
        s(&dir.join("t")),
    ]);
    let (out, err) = (
        String::from_utf8_lossy(&o.stdout),
        String::from_utf8_lossy(&o.stderr),
    );
    assert!(o.status.success(), "{out}\n{err}");
    let warn: Vec<&str> = err
        .lines()
        .filter(|l| l.starts_with("BOP19 warning"))
        .collect();
    assert!(
        warn.iter().any(|l| l.contains("[10, 11]")),
        "expected a line naming bop_toolkit's symmetric objects: {err}"
    );
    let t = json(&dir.join("t/table.json"));
    let b = &t["bop19"];
    assert_eq!(b["mssd"]["ar"].as_f64(), Some(1.0));
    assert!(b["symmetric_objects"].as_array().unwrap().is_empty());
    assert_eq!(b["warnings"].as_array().unwrap().len(), warn.len());
    assert_eq!(t["all"]["count"].as_u64(), Some(1445));
    std::fs::remove_dir_all(&dir).unwrap();
}

/// Waits up to 120 s for `p` to exist.
fn wait_for(p: &Path) {
    let t0 = std::time::Instant::now();
    while !p.exists() {
        assert!(
            t0.elapsed().as_secs() < 120,
            "{} did not appear",
            p.display()
        );
        std::thread::sleep(std::time::Duration::from_millis(5));
    }
}

/// Sends SIGINT (what Ctrl-C sends) to a child.
fn sigint(child: &std::process::Child) {
    let st = Command::new("kill")
        .args(["-INT", &child.id().to_string()])
        .status()
        .expect("kill runs");
    assert!(st.success());
}

/// One writer per run folder and Ctrl-C (RELIABILITY.md §6, §7) end to end. A run gets SIGINT
/// right after it started (its lock and `metrics.jsonl` exist), finishes the running optimiser
/// step, writes `last/` mid-epoch, exits with 130 and says how to resume. While it runs, a
/// second `bipose train` on the same folder stops with one line naming the first one's pid. Then
/// a resumed run gets two SIGINTs at once and exits at once; its lock, left behind, is taken over
/// as stale by the next `--resume`, which trains to the end: the weights equal those of an
/// uninterrupted run.
#[test]
fn ctrl_c_saves_last_mid_epoch_and_the_resumed_run_equals_the_uninterrupted_one() {
    let dir = tmp("sigint");
    let data = dataset(&dir);
    let cfg = run_config(&dir, 2);
    // 24 optimiser steps per epoch, so that the stop lands inside the first epoch.
    let sets = [
        "--set",
        "train.samples_per_epoch=48",
        "--set",
        "model.accumulate=2",
    ];
    let (a, b) = (dir.join("a"), dir.join("b"));
    let train = |out: &Path| -> Vec<String> {
        let mut v: Vec<String> = [
            "train",
            "--config",
            s(&cfg),
            "--out",
            s(out),
            "--root",
            s(&data),
        ]
        .iter()
        .map(|x| x.to_string())
        .collect();
        v.extend(sets.iter().map(|x| x.to_string()));
        v
    };
    let resume: Vec<&str> = vec!["train", "--resume", s(&b), "--root", s(&data)];
    let ta = train(&a);
    ok(&ta.iter().map(String::as_str).collect::<Vec<_>>());

    let piped = |args: &[&str]| {
        bin()
            .args(args)
            .stdout(std::process::Stdio::piped())
            .stderr(std::process::Stdio::piped())
            .spawn()
            .expect("the binary starts")
    };
    let tb = train(&b);
    let child = piped(&tb.iter().map(String::as_str).collect::<Vec<_>>());
    wait_for(&b.join("metrics.jsonl"));
    // One writer per run folder: the lock is held until the first run returns.
    fails_with(&resume, &format!("in use by process {}", child.id()));
    sigint(&child);
    let o = child.wait_with_output().unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(130), "{err}");
    let last = err.lines().last().unwrap_or("");
    assert!(
        last.starts_with("interrupted: last/ holds epoch 1 at sample ")
            && last.ends_with(&format!("resume with: bipose train --resume {}", s(&b))),
        "{err}"
    );
    assert!(!b.join(".lock").exists(), "the lock is removed on exit");
    let state = json(&b.join("last/state.json"));
    assert_eq!(state["epochs_done"].as_u64(), Some(0), "{state}");
    let next = state["partial_epoch"]["next_sample"].as_u64().unwrap();
    assert!((2..48).contains(&next), "{state}");
    // The time spent before the interruption is kept, so the resumed epoch reports its whole time.
    let before = state["partial_epoch"]["elapsed_s"].as_f64().unwrap();
    assert!(before > 0.0, "{state}");
    // `last/` loads (`--stop-after 0` reads it and trains nothing).
    let mut check = resume.clone();
    check.extend(["--stop-after", "0"]);
    let (_, err) = ok_with_stderr(&check);
    // The same epoch as the interruption message, counted the same way.
    assert!(
        err.contains(&format!("resuming epoch 1/2 at sample {next} ")),
        "{err}"
    );

    // Two SIGINTs at once: exit at once, nothing corrupted; the lock is left behind.
    let child = piped(&resume);
    wait_for(&b.join(".lock"));
    sigint(&child);
    sigint(&child);
    let o = child.wait_with_output().unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(130), "{err}");
    let stale = b.join(".lock").exists();
    let o = run(&resume);
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(o.status.success(), "{err}");
    if stale {
        assert!(err.contains("took over the stale lock"), "{err}");
    }
    assert!(!b.join(".lock").exists());
    let wa = safetensors(&a.join("last/weights.safetensors"));
    let wb = safetensors(&b.join("last/weights.safetensors"));
    assert!(
        wa == wb,
        "interrupted + resumed weights differ from the uninterrupted run"
    );
    let oa = safetensors(&a.join("last/optimizer.safetensors"));
    let ob = safetensors(&b.join("last/optimizer.safetensors"));
    assert!(oa == ob, "optimiser states differ");
    assert_eq!(
        json(&b.join("last/state.json")),
        json(&a.join("last/state.json"))
    );
    let lb = std::fs::read_to_string(b.join("metrics.jsonl")).unwrap();
    let first: serde_json::Value = serde_json::from_str(lb.lines().next().unwrap()).unwrap();
    assert!(
        first["seconds"].as_f64().unwrap() >= before,
        "the resumed epoch's seconds include the part before the interruption: {first}"
    );
    std::fs::remove_dir_all(&dir).unwrap();
}

/// The shipped weights load in a fresh checkout and estimate poses without training: the
/// network alone (`--set pose.icp=false`, `infer --no-icp`) on 16 renders of the real LM-O meshes.
/// The scene is fixed (seed 31), the network deterministic, so the score is a fixed number
/// (81.25 % when this test was written); the floor catches a checkpoint that loads but is wrong.
#[test]
fn shipped_weights_estimate_lmo_renders_without_training() {
    let Some(models) = bipose_testkit::shared_data("lmo/models") else {
        return;
    };
    let weights = Path::new(env!("CARGO_MANIFEST_DIR")).join("../weights/synth-lm");
    assert!(
        weights.join("best/weights.safetensors").is_file(),
        "{weights:?}"
    );
    let d = tmp("shipped-weights");
    let data = d.join("data");
    // The renders of the depth-noise model the weights were trained with (the model before the
    // real-depth fit; a generator config that names only its fields reads the rest as off).
    let cfg = d.join("legacy-noise.json");
    std::fs::write(
        &cfg,
        r#"{"depth_noise": {"enabled": true, "sigma_base_mm": 1.0, "sigma_quad_mm": 1.5,
            "grazing_angle_deg": 78.0, "grazing_dropout": 0.7, "edge_threshold_mm": 20.0,
            "edge_dropout": 0.5, "max_range_m": 4.0}}"#,
    )
    .unwrap();
    ok(&[
        "synth",
        "--config",
        s(&cfg),
        "--models",
        s(&models),
        "--out",
        s(&data),
        "--train",
        "0",
        "--test",
        "2",
        "--seed",
        "31",
    ]);
    let eval_dir = d.join("eval");
    ok(&[
        "eval",
        "--dataset",
        &format!("bop:{}", s(&data)),
        "--checkpoint",
        s(&weights),
        "--set",
        "pose.icp=false",
        "--no-bop-ar",
        "--out",
        s(&eval_dir),
    ]);
    let (ad, count, missing) = ad_pct(&eval_dir.join("table.json"));
    assert_eq!((count, missing), (16, 0));
    assert!(
        ad >= 50.0,
        "network alone ADD(-S) < 0.1d {ad} % on 16 renders"
    );
    let scene = data.join("test/000005");
    let out = ok(&[
        "infer",
        "--checkpoint",
        s(&weights),
        "--rgb",
        s(&scene.join("rgb/000000.png")),
        "--depth",
        s(&scene.join("depth/000000.png")),
        "--mask",
        s(&scene.join("mask_visib/000000_000000.png")),
        "--camera",
        s(&data.join("camera.json")),
        "--object",
        "5",
        "--no-icp",
    ]);
    let v: serde_json::Value = serde_json::from_str(&out).unwrap();
    assert_eq!(v["icp_points"].as_u64(), Some(0), "--no-icp: {v}");
    let gt = json(&scene.join("scene_gt.json"));
    let t_gt: Vec<f64> = gt["0"][0]["cam_t_m2c"]
        .as_array()
        .unwrap()
        .iter()
        .map(|x| x.as_f64().unwrap())
        .collect();
    let t: Vec<f64> = v["t_mm"]
        .as_array()
        .unwrap()
        .iter()
        .map(|x| x.as_f64().unwrap())
        .collect();
    let err = (0..3).map(|k| (t[k] - t_gt[k]).powi(2)).sum::<f64>().sqrt();
    assert!(err < 20.0, "translation {t:?} vs GT {t_gt:?}: {err} mm");
    let _ = std::fs::remove_dir_all(&d);
}

/// Mask pixel centres: `bipose masks --check-gt-info` on the real LM-O test scene prints one
/// summary line; with bop_toolkit's pixel centres (the default) 1512 of the 1517 `bbox_obj` are
/// equal (see `crates/synth/tests/masks_lmo.rs`), with `--pixel-centre integer` 6.2 %. Nothing is
/// written into the dataset.
#[test]
fn masks_check_gt_info_on_lmo_prints_the_agreement() {
    let lmo = shared().join("lmo");
    let scene = lmo.join("test/000002");
    if require_data(&[
        lmo.join("camera.json"),
        scene.join("scene_gt_info.json"),
        lmo.join("models/obj_000001.ply"),
    ])
    .is_none()
    {
        return;
    }
    let check = [
        "masks",
        "--check-gt-info",
        "--root",
        s(&lmo),
        "--split",
        "test",
    ];
    let out = ok(&check);
    assert_eq!(out.lines().count(), 1, "{out}");
    assert!(
        out.starts_with("1517 GT instances of test (1 scenes, pixel centres HalfInteger): bbox_obj equal 99.7 %, within ±1 px 100.0 %;"),
        "{out}"
    );
    assert!(out.contains("within 1 % 100.0 %"), "{out}");
    let out = ok(&[&check[..], &["--pixel-centre", "integer"]].concat());
    assert!(out.contains("bbox_obj equal 6.2 %"), "{out}");
    assert!(!scene.join("mask").exists() && !scene.join("mask_visib").exists());
    fails_with(
        &["masks", "--check-gt-info", "--root", "/nonexistent/lmo"],
        "/nonexistent/lmo",
    );
}

/// The shipped YCB-V weights on real frames: the network alone (`eval --no-icp`) on the first
/// 20 GT instances of video 49 (frames 1–5, GT label masks). The network is deterministic, so the
/// score is a fixed number (ADD(-S) AUC 78.8 %, ADD-S AUC 94.3 % with the 480 000-sample weights);
/// the floors are above what the weights before them scored (65.6 % / 90.2 %), so a checkpoint
/// that loads but predicts badly fails.
#[test]
fn shipped_ycbv_weights_estimate_real_frames() {
    let Some(root) = bipose_testkit::shared_data("ycbv") else {
        return;
    };
    let weights = Path::new(env!("CARGO_MANIFEST_DIR")).join("../weights/ycbv");
    let d = tmp("shipped-ycbv");
    let eval_dir = d.join("eval");
    let (out, err) = ok_with_stderr(&[
        "eval",
        "--dataset",
        "ycbv",
        "--root",
        s(&root),
        "--checkpoint",
        s(&weights),
        "--no-icp",
        "--limit",
        "20",
        "--out",
        s(&eval_dir),
    ]);
    // The status line says that --limit cut the list.
    assert!(
        format!("{out}{err}").contains("--limit: the first 20 of them"),
        "{out}\n{err}"
    );
    let t = json(&eval_dir.join("table.json"));
    let all = &t["all"];
    assert_eq!(all["count"].as_u64(), Some(20), "{all}");
    let ad_auc = all["ad_auc_pct"].as_f64().unwrap();
    let adi_auc = all["adi_auc_pct"].as_f64().unwrap();
    assert!(
        ad_auc >= 70.0 && adi_auc >= 92.0,
        "ADD(-S) AUC {ad_auc} %, ADD-S AUC {adi_auc} %"
    );
    std::fs::remove_dir_all(&d).unwrap();
}

/// `infer --camera` given the wrong file: a BOP `scene_camera.json` or a YCB-Video `-meta.mat`.
/// The one-line error names the file, the layout expected and what the file is.
#[test]
fn infer_camera_of_the_wrong_kind_says_what_it_is() {
    let weights = Path::new(env!("CARGO_MANIFEST_DIR")).join("../weights/synth-lmo");
    let d = tmp("camera-kind");
    let scene_camera = d.join("scene_camera.json");
    std::fs::write(
        &scene_camera,
        r#"{"3": {"cam_K": [572.4114, 0.0, 325.2611, 0.0, 573.57043, 242.04899, 0.0, 0.0, 1.0], "depth_scale": 1.0}}"#,
    )
    .unwrap();
    let meta = d.join("000001-meta.mat");
    std::fs::write(
        &meta,
        b"MATLAB 5.0 MAT-file, Platform: GLNXA64\xff\x00\x01\x9c",
    )
    .unwrap();
    let infer = |camera: &Path| {
        vec![
            "infer".to_string(),
            "--checkpoint".into(),
            s(&weights).into(),
            "--rgb".into(),
            s(&d.join("rgb.png")).into(),
            "--depth".into(),
            s(&d.join("depth.png")).into(),
            "--bbox".into(),
            "10,10,40,40".into(),
            "--object".into(),
            "1".into(),
            "--camera".into(),
            s(camera).into(),
        ]
    };
    let a = infer(&scene_camera);
    let a: Vec<&str> = a.iter().map(String::as_str).collect();
    fails_with(&a, "scene_camera.json: this is a BOP scene_camera.json");
    fails_with(&a, "\"fx\", \"fy\", \"cx\", \"cy\", \"width\", \"height\"");
    let b = infer(&meta);
    let b: Vec<&str> = b.iter().map(String::as_str).collect();
    fails_with(
        &b,
        "000001-meta.mat: a MATLAB .mat file, not a JSON camera file",
    );
    fails_with(&b, "--dataset ycbv --root DIR --instance VIDEO/FRAME");
    std::fs::remove_dir_all(&d).unwrap();
}

/// A `--set` the config does not accept is an error of that `--set`: the message names the
/// assignment and the accepted keys or values, not the config file.
#[test]
fn set_errors_name_the_assignment_and_the_accepted_values() {
    let cfg = Path::new(env!("CARGO_MANIFEST_DIR")).join("../configs/synth-lmo.json");
    let d = tmp("set-errors");
    let train = |set: &str| {
        vec![
            "train".to_string(),
            "--config".into(),
            s(&cfg).into(),
            "--out".into(),
            s(&d.join("run")).into(),
            "--set".into(),
            set.into(),
        ]
    };
    let check = |args: Vec<String>, needle: &str| {
        let a: Vec<&str> = args.iter().map(String::as_str).collect();
        fails_with(&a, needle);
        let err = String::from_utf8_lossy(&run(&a).stderr).into_owned();
        assert!(
            !err.contains("synth-lmo.json"),
            "blames the config file: {err}"
        );
    };
    check(
        train("train.epochz=3"),
        "--set train.epochz=3: unknown key `train.epochz`, expected one of `epochs`",
    );
    check(
        train("model.pose.icp_init=centriod"),
        "--set model.pose.icp_init=centriod: unknown variant `centriod`, expected one of `network`, `centroid`, `seeded`",
    );
    check(
        train("dataset.kind=sinth"),
        "--set dataset.kind=sinth: unknown variant `sinth`",
    );
    check(
        train("train.epochs=abc"),
        "--set train.epochs=abc: invalid type: string \"abc\", expected usize",
    );
    let synth = |set: &str| {
        ["synth", "--out", s(&d.join("data")), "--set", set]
            .map(String::from)
            .to_vec()
    };
    check(synth("fooo=1"), "--set fooo=1: unknown key `fooo`");
    if let Some(lmo) = bipose_testkit::shared_data("lmo") {
        let weights = Path::new(env!("CARGO_MANIFEST_DIR")).join("../weights/synth-lmo");
        let eval = |set: &str| {
            [
                "eval",
                "--dataset",
                "lmo",
                "--root",
                s(&lmo),
                "--checkpoint",
                s(&weights),
                "--out",
                s(&d.join("eval")),
                "--set",
                set,
            ]
            .map(String::from)
            .to_vec()
        };
        check(
            eval("pose.icp_init=centriod"),
            "--set pose.icp_init=centriod: unknown variant `centriod`, expected one of `network`, `centroid`, `seeded`",
        );
        check(
            eval("pose.icpp=3"),
            "--set pose.icpp=3: unknown key `pose.icpp`",
        );
    }
    let _ = std::fs::remove_dir_all(&d);
}

/// `infer --object` may be left out with a one-object checkpoint (and `--help` says so); with
/// several objects the error asks for it. With `--model` the mesh loading is a reported stage,
/// so the stages add up to about the total.
#[test]
fn infer_object_defaults_to_a_single_object_checkpoint_and_reports_every_stage() {
    let help = ok(&["infer", "--help"]);
    let object_help: String = help
        .split("--object <OBJECT>")
        .nth(1)
        .unwrap()
        .split("--model")
        .next()
        .unwrap()
        .split_whitespace()
        .collect::<Vec<_>>()
        .join(" ");
    assert!(
        object_help.contains("may be left out when the checkpoint has only one object"),
        "{object_help}"
    );
    let dir = tmp("infer-one-object");
    let (data, run_dir) = train_small(&dir, &["dataset.objects=[1]", "train.val_samples=0"]);
    let (rgb, depth, mask, cam) = first_frame(&data);
    let files = [
        "--rgb",
        s(&rgb),
        "--depth",
        s(&depth),
        "--mask",
        s(&mask),
        "--camera",
        s(&cam),
    ];
    let out = ok(&[&["infer", "--checkpoint", s(&run_dir)], &files[..]].concat());
    let v: serde_json::Value = serde_json::from_str(&out).unwrap();
    assert_eq!(v["obj_id"].as_u64(), Some(1), "{v}");
    // With --model: the mesh stage is reported and the stages account for the total.
    let mesh = data.join("models/obj_000001.ply");
    let out = ok(&[
        &["infer", "--checkpoint", s(&run_dir), "--model", s(&mesh)],
        &files[..],
    ]
    .concat());
    let v: serde_json::Value = serde_json::from_str(&out).unwrap();
    let ms = &v["ms"];
    let stages: f64 = [
        "checkpoint",
        "mesh",
        "load",
        "preprocess",
        "model_cache",
        "network",
        "pose",
        "icp",
    ]
    .iter()
    .map(|k| {
        ms[k]
            .as_f64()
            .unwrap_or_else(|| panic!("ms.{k} missing: {ms}"))
    })
    .sum();
    let total = ms["total"].as_f64().unwrap();
    assert!(ms["mesh"].as_f64().unwrap() > 0.0, "{ms}");
    assert!(
        stages <= total + 1e-6 && stages >= 0.9 * total,
        "stages sum to {stages} ms of {total} ms: {ms}"
    );
    // A checkpoint of several objects needs --object.
    let multi = Path::new(env!("CARGO_MANIFEST_DIR")).join("../weights/synth-lmo");
    fails_with(
        &[&["infer", "--checkpoint", s(&multi)], &files[..]].concat(),
        "has several objects [1, 5, 6, 8, 9, 10, 11, 12]: say which one with --object ID",
    );
    std::fs::remove_dir_all(&dir).unwrap();
}

/// `eval --results` with a results file of another dataset: a loud warning with the counts (on
/// stderr, also after the table), the reason the BOP19 score is skipped on the console, no
/// masks line; `--split train` on a YCB-Video root is refused; `--out`'s help says that
/// `--results` writes no results.csv.
#[test]
fn eval_results_of_another_dataset_warn_with_the_match_counts() {
    let help = ok(&["eval", "--help"])
        .split_whitespace()
        .collect::<Vec<_>>()
        .join(" ");
    assert!(help.contains("--results writes no CSV"), "{help}");
    let (Some(lmo), Some(ycbv), Some(csv)) = (
        bipose_testkit::shared_data("lmo"),
        bipose_testkit::shared_data("ycbv"),
        bipose_testkit::shared_data(
            "bop-results/cnos-fastsammegapose_ycbv-test_8fe0af14-16e3-431a-83e7-df00e93828a6.csv",
        ),
    ) else {
        return;
    };
    let d = tmp("results-mismatch");
    let (out, err) = ok_with_stderr(&[
        "eval",
        "--dataset",
        "lmo",
        "--root",
        s(&lmo),
        "--results",
        s(&csv),
        "--out",
        s(&d.join("eval")),
    ]);
    let warning = "WARNING: 0 of the 4914 estimates in";
    assert!(err.contains(warning), "{err}");
    assert!(
        err.contains("0 of the 1445 scored GT instances have an estimate"),
        "{err}"
    );
    assert!(
        err.lines().last().unwrap_or("").starts_with(warning),
        "the warning is repeated after the table: {err}"
    );
    assert!(!err.contains("masks:"), "{err}");
    assert!(
        out.contains("BOP19 score not computed: ") && out.contains("obj_id 18 is not an object"),
        "{out}"
    );
    assert!(!d.join("eval/results.csv").exists());
    fails_with(
        &[
            "eval",
            "--dataset",
            "ycbv",
            "--root",
            s(&ycbv),
            "--split",
            "train",
            "--results",
            s(&csv),
            "--out",
            s(&d.join("eval2")),
        ],
        "--split: `train`",
    );
    std::fs::remove_dir_all(&d).unwrap();
}

/// The `--dataset` name picks the symmetric-object list, so it must fit the folder: YCB-V on the
/// LM-O BOP root, LM-O on a YCB-Video original root and LineMOD on LM-O are refused, naming the
/// layout found; the right names pass.
#[test]
fn dataset_name_that_does_not_fit_the_folder_is_refused() {
    let (Some(lmo), Some(ycbv), Some(csv)) = (
        bipose_testkit::shared_data("lmo"),
        bipose_testkit::shared_data("ycbv"),
        bipose_testkit::shared_data("bop-results/gt-pbrreal-rgb-mmodel_lmo-test_lmo.csv"),
    ) else {
        return;
    };
    let d = tmp("dataset-name-fit");
    let eval = |name: &str, root: &Path| {
        [
            "eval",
            "--dataset",
            name,
            "--root",
            s(root),
            "--results",
            s(&csv),
            "--no-bop-ar",
            "--out",
            s(&d.join("eval")),
        ]
        .map(String::from)
        .to_vec()
    };
    let fails = |args: Vec<String>, needle: &str| {
        fails_with(&args.iter().map(String::as_str).collect::<Vec<_>>(), needle)
    };
    fails(
        eval("ycbv", &lmo),
        "does not hold YCB-Video (ycbv): it is a BOP root whose objects [1, 5, 6, 8, 9, 10, 11, 12] are those of LM-O",
    );
    fails(
        eval("lmo", &ycbv),
        "does not hold LM-O (occ-linemod): it is a YCB-Video original root",
    );
    fails(
        eval("linemod", &lmo),
        "does not hold LineMOD (linemod): it is a BOP root",
    );
    let a = eval("lmo", &lmo);
    ok(&a.iter().map(String::as_str).collect::<Vec<_>>());
    let _ = std::fs::remove_dir_all(&d);
}

/// A checkpoint's objects are matched to a dataset's by number, so a checkpoint of another
/// dataset is refused, naming both objects: by diameter for the shipped checkpoints (they
/// predate stored names, which the error says), by name where both have one. New checkpoints
/// store the names the training data has (procedural objects here).
#[test]
fn checkpoint_of_another_dataset_is_refused_naming_both_objects() {
    let weights = Path::new(env!("CARGO_MANIFEST_DIR")).join("../weights");
    // New checkpoints store names; the shipped ones load without them.
    let dir = tmp("object-identity");
    let (_, run_dir) = train_small(&dir, &["train.val_samples=0"]);
    let objects = json(&run_dir.join("last/objects.json"));
    for o in objects.as_array().unwrap() {
        assert!(
            o["name"].as_str().is_some_and(|n| !n.is_empty()),
            "no name stored: {}",
            o["obj_id"]
        );
    }
    let (Some(ycbv), Some(lmo_models)) = (
        bipose_testkit::shared_data("ycbv"),
        bipose_testkit::shared_data("lmo/models"),
    ) else {
        return;
    };
    let infer_ycbv = |ck: &Path, obj: &str| {
        [
            "infer",
            "--checkpoint",
            s(ck),
            "--dataset",
            "ycbv",
            "--root",
            s(&ycbv),
            "--instance",
            "49/1",
            "--object",
            obj,
            "--no-icp",
        ]
        .map(String::from)
        .to_vec()
    };
    let fails = |args: Vec<String>, needle: &str| {
        fails_with(&args.iter().map(String::as_str).collect::<Vec<_>>(), needle)
    };
    let lmo_ck = weights.join("synth-lmo");
    fails(
        infer_ycbv(&lmo_ck, "6"),
        "its object 6 was trained on another object than object 6 of",
    );
    fails(
        infer_ycbv(&lmo_ck, "6"),
        "trained on (diameter 154.5 mm; the checkpoint stores no object names",
    );
    fails(infer_ycbv(&lmo_ck, "6"), "is (007_tuna_fish_can, diameter");
    // eval refuses it too, before estimating anything.
    let eval_out = dir.join("eval");
    let ev = [
        "eval",
        "--dataset",
        "ycbv",
        "--root",
        s(&ycbv),
        "--checkpoint",
        s(&lmo_ck),
        "--limit",
        "2",
        "--out",
        s(&eval_out),
    ];
    fails_with(&ev, "was trained on another object than object");
    // The right checkpoint runs.
    ok(&infer_ycbv(&weights.join("ycbv"), "6")
        .iter()
        .map(String::as_str)
        .collect::<Vec<_>>());
    // A stored name that differs from the dataset's is refused although the diameter fits.
    let named = dir.join("ycbv-named");
    std::fs::create_dir_all(&named).unwrap();
    for f in ["config.json", "weights.safetensors", "state.json"] {
        std::fs::copy(weights.join("ycbv/best").join(f), named.join(f)).unwrap();
    }
    let mut objs = json(&weights.join("ycbv/best/objects.json"));
    for o in objs.as_array_mut().unwrap() {
        if o["obj_id"] == 6 {
            o["name"] = serde_json::json!("024_bowl");
        }
    }
    std::fs::write(named.join("objects.json"), objs.to_string()).unwrap();
    fails(
        infer_ycbv(&named, "6"),
        "trained on (024_bowl, diameter 89.8 mm), object 6 of",
    );
    // --model: a mesh of another object than the checkpoint's.
    let mesh = lmo_models.join("obj_000005.ply");
    let cam = dir.join("camera.json");
    std::fs::write(
        &cam,
        r#"{"fx": 500, "fy": 500, "cx": 160, "cy": 120, "width": 320, "height": 240, "depth_scale": 1}"#,
    )
    .unwrap();
    fails_with(
        &[
            "infer",
            "--checkpoint",
            s(&lmo_ck),
            "--rgb",
            "rgb.png",
            "--depth",
            "depth.png",
            "--bbox",
            "1,1,10,10",
            "--camera",
            s(&cam),
            "--object",
            "1",
            "--model",
            s(&mesh),
        ],
        "obj_000005.ply is (diameter 201.4 mm)",
    );
    std::fs::remove_dir_all(&dir).unwrap();
}

/// `$BIPOSE_DATA` gives the root of every command's named dataset, under the name or BOP's
/// folder name (`occ-linemod` finds `lmo/`); `infer --dataset` uses it too. An explicit `--root`
/// that does not exist is the error, not the checkpoint run's dataset.root.
#[test]
fn bipose_data_finds_the_root_under_bop_folder_names_for_eval_and_infer() {
    let weights = Path::new(env!("CARGO_MANIFEST_DIR")).join("../weights");
    let o = bin()
        .args([
            "eval",
            "--dataset",
            "linemod",
            "--root",
            "/nonexistent",
            "--checkpoint",
            s(&weights.join("synth-lm")),
        ])
        .env_remove("BIPOSE_DATA")
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        !o.status.success() && err.contains("error: --root: /nonexistent does not exist"),
        "{err}"
    );
    assert!(!err.contains("out/synth-lm"), "{err}");
    let (Some(lmo), Some(ycbv), Some(csv)) = (
        bipose_testkit::shared_data("lmo"),
        bipose_testkit::shared_data("ycbv"),
        bipose_testkit::shared_data("bop-results/gt-pbrreal-rgb-mmodel_lmo-test_lmo.csv"),
    ) else {
        return;
    };
    let d = tmp("bipose-data");
    let data = d.join("data");
    std::fs::create_dir_all(&data).unwrap();
    #[cfg(unix)]
    {
        std::os::unix::fs::symlink(&lmo, data.join("lmo")).unwrap();
        std::os::unix::fs::symlink(&ycbv, data.join("ycbv")).unwrap();
    }
    let run_env = |args: &[&str]| {
        let o = bin().args(args).env("BIPOSE_DATA", &data).output().unwrap();
        let (out, err) = (
            String::from_utf8_lossy(&o.stdout).into_owned(),
            String::from_utf8_lossy(&o.stderr).into_owned(),
        );
        assert!(o.status.success(), "bipose {args:?}:\n{out}\n{err}");
        out + &err
    };
    let out = run_env(&[
        "eval",
        "--dataset",
        "occ-linemod",
        "--results",
        s(&csv),
        "--no-bop-ar",
        "--out",
        s(&d.join("eval")),
    ]);
    assert!(
        out.contains(&format!("{}", data.join("lmo").display())),
        "{out}"
    );
    let out = run_env(&[
        "infer",
        "--checkpoint",
        s(&weights.join("ycbv")),
        "--dataset",
        "ycbv",
        "--instance",
        "49/1",
        "--object",
        "6",
        "--no-icp",
    ]);
    assert!(out.contains("gt_error"), "{out}");
    std::fs::remove_dir_all(&d).unwrap();
}

/// Epochs are counted from 1 on the console (`epoch 1/1`), while `metrics.jsonl` keeps its
/// 0-based `epoch` index.
#[test]
fn train_console_counts_epochs_from_one() {
    let dir = tmp("epoch-count");
    let data = dataset(&dir);
    let cfg = run_config(&dir, 1);
    let run_dir = dir.join("run");
    let (_, err) = ok_with_stderr(&[
        "train",
        "--config",
        s(&cfg),
        "--out",
        s(&run_dir),
        "--root",
        s(&data),
    ]);
    let lines: Vec<&str> = err
        .lines()
        .filter(|l| l.trim_start().starts_with("epoch"))
        .collect();
    assert!(!lines.is_empty(), "{err}");
    for l in &lines {
        assert!(
            l.trim_start().starts_with("epoch   1/1") || l.starts_with("epoch 1/1"),
            "{l}\n{err}"
        );
    }
    let log = std::fs::read_to_string(run_dir.join("metrics.jsonl")).unwrap();
    let first: serde_json::Value = serde_json::from_str(log.lines().next().unwrap()).unwrap();
    assert_eq!(first["epoch"].as_u64(), Some(0), "{first}");
    std::fs::remove_dir_all(&dir).unwrap();
}

/// The first `train` of a synthetic config renders its test set into the config's own root and
/// says so first: what (frames, objects, size), where, and when it is done.
#[test]
fn first_synthetic_train_says_what_test_set_it_renders_and_where() {
    let dir = tmp("render-test-set");
    let root = dir.join("own-root");
    let cfg = serde_json::json!({
        "name": "cli-render",
        "model": {"preset": "tiny"},
        "dataset": {"name": "cli-render-data", "kind": "synth", "objects": [1, 2], "root": root,
                    "synth": synth_json()},
        "train": {"epochs": 1, "samples_per_epoch": 4, "val_samples": 0, "lr": 1e-3,
                  "lr_milestones": [[0, 1.0]], "seed": 3}
    });
    let p = dir.join("run.json");
    std::fs::write(&p, cfg.to_string()).unwrap();
    let o = bin()
        .args(["train", "--config", s(&p), "--out", s(&dir.join("run"))])
        .env_remove("BIPOSE_DATA")
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(o.status.success(), "{err}");
    let line = err
        .lines()
        .find(|l| l.starts_with("rendering the synthetic test set once"))
        .unwrap_or_else(|| panic!("no rendering line:\n{err}"));
    assert!(
        line.contains("6 frames (3 per object)")
            && line.contains("320×240")
            && line.contains(s(&root)),
        "{line}"
    );
    assert!(err.contains("rendered the test set in"), "{err}");
    assert!(root.join("test_targets_bop19.json").is_file());
    std::fs::remove_dir_all(&dir).unwrap();
}

/// Every `--help` line fits 100 columns (clap wraps the doc comments; without a terminal the
/// width is 100), and `masks` takes its folder as `--root` (`--dataset`, a dataset name
/// elsewhere, is a hidden old name).
#[test]
fn help_lines_fit_100_columns_and_masks_takes_root() {
    for c in [
        "",
        "train",
        "eval",
        "infer",
        "synth",
        "masks",
        "demo",
        "sensor-fit",
        "export-samples",
    ] {
        let args: Vec<&str> = [c, "--help"]
            .into_iter()
            .filter(|a| !a.is_empty())
            .collect();
        let o = bin().args(&args).env_remove("COLUMNS").output().unwrap();
        assert!(o.status.success(), "{args:?}");
        let out = String::from_utf8_lossy(&o.stdout);
        for l in out.lines() {
            assert!(
                l.chars().count() <= 100,
                "bipose {args:?}: a {}-character line:\n{l}",
                l.chars().count()
            );
        }
    }
    let help = ok(&["masks", "--help"]);
    assert!(help.contains("--root <DIR>"), "{help}");
    assert!(!help.contains("alias: --dataset"), "{help}");
    fails_with(
        &[
            "masks",
            "--check-gt-info",
            "--dataset",
            "/nonexistent/old-flag",
        ],
        "/nonexistent/old-flag",
    );
}
