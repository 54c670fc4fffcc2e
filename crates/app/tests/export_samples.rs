#![allow(clippy::unwrap_used)]
//! `bipose export-samples` ([`bipose_app::export_samples`]) on a small procedural config: two
//! shards; a second run keeps them byte for byte; a deleted shard is rewritten identically;
//! two `--shard-range` parts (one on a single thread) equal one run; a shard of another export
//! is refused, naming the file.

use bipose_app::export_samples::{run, shard_name, ExportOptions, INDEX_FILE, OBJECTS_FILE};
use bipose_app::RunConfig;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

fn tmp() -> PathBuf {
    let d = std::env::temp_dir().join(format!("bipose-export-samples-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

fn config(data: &Path) -> RunConfig {
    let v = serde_json::json!({
        "name": "export-test",
        "model": {"preset": "tiny"},
        "dataset": {
            "name": "export-test-data", "kind": "synth", "root": data, "objects": [1, 2],
            "frame_reuse": 2,
            "synth": {
                "test_per_object": 1, "seed": 5, "obj_ids": [1, 2], "write_full_masks": false,
                "camera": {"fx": 286.0, "fy": 287.0, "cx": 160.0, "cy": 120.0, "width": 320, "height": 240},
                "distance_range": [0.45, 0.75], "view": {"min_pixels": 150}
            }
        },
        // 5 samples per epoch: the 12 samples cross two epoch boundaries.
        "train": {"epochs": 3, "samples_per_epoch": 5, "val_samples": 0, "lr": 1e-3,
                  "lr_milestones": [[0, 1.0]], "seed": 3}
    });
    RunConfig::from_json(&v.to_string(), Path::new("export-test.json"), &[]).unwrap()
}

fn opts(cfg: &RunConfig, out: &Path, range: Option<std::ops::Range<usize>>) -> ExportOptions {
    ExportOptions {
        config: cfg.clone(),
        root: None,
        out: out.to_path_buf(),
        samples: 12,
        shard_size: 6,
        shard_range: range,
        seed: Some(11),
    }
}

/// Every file of a folder by name.
fn files(d: &Path) -> BTreeMap<String, Vec<u8>> {
    std::fs::read_dir(d)
        .unwrap()
        .map(|e| {
            let e = e.unwrap();
            (
                e.file_name().to_string_lossy().into_owned(),
                std::fs::read(e.path()).unwrap(),
            )
        })
        .collect()
}

#[test]
fn export_is_resumable_and_parts_equal_one_run() {
    let base = tmp();
    let cfg = config(&base.join("data"));
    let a = base.join("a");
    let r = run(&opts(&cfg, &a, None), &mut |_| {}).unwrap();
    assert_eq!(
        (r.shards_total, r.shards_written, r.samples_written),
        (2, 2, 12)
    );
    let first = files(&a);
    let names: Vec<&str> = first.keys().map(String::as_str).collect();
    assert_eq!(
        names,
        [
            INDEX_FILE,
            "model_config.json",
            OBJECTS_FILE,
            "shard-000000.safetensors",
            "shard-000001.safetensors"
        ]
    );
    let index: serde_json::Value = serde_json::from_slice(&first[INDEX_FILE]).unwrap();
    assert_eq!(index["samples"], 12);
    assert_eq!(index["seed"], 11);
    assert_eq!(index["shards"][1]["first"], 6);
    assert_eq!(
        index["fields"]["rgb"]["shape"],
        serde_json::json!([6, 3, 32, 32])
    );
    let objects: serde_json::Value = serde_json::from_slice(&first[OBJECTS_FILE]).unwrap();
    assert!(objects[0]["symmetries"].is_array() && objects[0]["points"].is_array());

    // Again: both shards are complete and kept, nothing changes.
    let r = run(&opts(&cfg, &a, None), &mut |_| {}).unwrap();
    assert_eq!((r.shards_written, r.shards_kept), (0, 2));
    assert_eq!(files(&a), first);

    // A lost shard is drawn again, byte for byte.
    std::fs::remove_file(a.join(shard_name(1))).unwrap();
    let r = run(&opts(&cfg, &a, None), &mut |_| {}).unwrap();
    assert_eq!((r.shards_written, r.shards_kept), (1, 1));
    assert_eq!(files(&a), first);

    // Two parts into one folder, the second on a single thread: the same bytes.
    let b = base.join("b");
    run(&opts(&cfg, &b, Some(1..2)), &mut |_| {}).unwrap();
    rayon::ThreadPoolBuilder::new()
        .num_threads(1)
        .build()
        .unwrap()
        .install(|| run(&opts(&cfg, &b, Some(0..1)), &mut |_| {}))
        .unwrap();
    assert_eq!(files(&b), first);

    // A range beyond the plan, and a folder of another export (another seed), are refused.
    let err = run(&opts(&cfg, &b, Some(1..3)), &mut |_| {})
        .unwrap_err()
        .to_string();
    assert!(
        err.contains("--shard-range") && err.contains("2 shards"),
        "{err}"
    );
    let mut other = opts(&cfg, &b, None);
    other.seed = Some(12);
    let err = run(&other, &mut |_| {}).unwrap_err().to_string();
    assert!(err.contains(INDEX_FILE) && err.contains("seed"), "{err}");
    std::fs::remove_file(b.join(INDEX_FILE)).unwrap();
    let err = run(&other, &mut |_| {}).unwrap_err().to_string();
    assert!(
        err.contains("shard-000000.safetensors") && err.contains("fingerprint"),
        "{err}"
    );
    let _ = std::fs::remove_dir_all(&base);
}
