//! Predicted-mask sources (`bipose_data::predicted`): COCO RLE, BOP detections JSON, mask-PNG
//! folders, YCB-Video label images; and the YCB keyframe list.

#![allow(clippy::unwrap_used)]

mod common;

use std::path::{Path, PathBuf};

use bipose_data::predicted::{
    folder_mask_path, Detections, MaskSourceSpec, PredictedMasks, Rle, RleError,
};
use bipose_data::ycb::{parse_keyframes, read_keyframes, read_list};
use bipose_data::{DataError, Mask};
use bipose_testkit::{require_paths, rng, shared_data_root, Rng};

fn random_mask(r: &mut impl Rng, width: u32, height: u32) -> Mask {
    let mut m = Mask::empty(width, height);
    match r.random_range(0..3) {
        // independent pixels of a random density (many short runs)
        0 => {
            let p: f64 = r.random();
            m.pixels.iter_mut().for_each(|b| *b = r.random::<f64>() < p);
        }
        // a few rectangles (long runs, counts above 31: multi-character numbers, negative deltas)
        _ => {
            for _ in 0..r.random_range(0..4) {
                let (u0, v0) = (r.random_range(0..width), r.random_range(0..height));
                let (u1, v1) = (r.random_range(u0..=width), r.random_range(v0..=height));
                for v in v0..v1 {
                    for u in u0..u1 {
                        m.pixels[(v * width + u) as usize] = true;
                    }
                }
            }
        }
    }
    m
}

#[test]
fn rle_round_trips_random_masks() {
    let mut r = rng(11);
    for k in 0..400 {
        let (w, h) = if k % 20 == 0 {
            (640, 480)
        } else {
            (r.random_range(1..48), r.random_range(1..48))
        };
        let m = random_mask(&mut r, w, h);
        let rle = Rle::from_mask(&m);
        assert_eq!(rle.area(), m.count() as u64);
        let s = rle.to_compressed();
        let back = Rle::from_compressed(h, w, &s).unwrap();
        assert_eq!(back, rle, "mask {k} ({w}×{h}): `{s}`");
        assert_eq!(back.to_mask(), m, "mask {k}");
        // the uncompressed list form too
        assert_eq!(
            Rle::from_counts(h, w, rle.counts.clone())
                .unwrap()
                .to_mask(),
            m
        );
    }
    // a full mask starts with an empty background run
    let full = Mask {
        width: 3,
        height: 2,
        pixels: vec![true; 6],
    };
    assert_eq!(Rle::from_mask(&full).counts, vec![0, 6]);
}

#[test]
fn compressed_string_decoded_by_hand() {
    // pycocotools 2.0.11: a = zeros((100, 100)); a[:, 0:40] = 1; a[10:12, 60] = 1;
    // mask.encode(np.asfortranarray(a))['counts'] == b'0Pm3jn1RSLjm1'. By hand (char − 48,
    // 0x20 = more groups follow, 5 bits per group, least significant first, 0x10 of the
    // last group = sign):
    //   '0'         = 0                                  → c0 = 0
    //   'P' 'm' '3' = 32 | 61 | 3 → 0 + 29·2⁵ + 3·2¹⁰  = 4000 → c1 = 4000
    //   'j' 'n' '1' = 58 | 62 | 1 → 26 + 30·2⁵ + 1·2¹⁰ = 2010 → c2 = 2010 (no delta before i = 3)
    //   'R' 'S' 'L' = 34 | 35 | 28 → 2 + 3·2⁵ + 28·2¹⁰ = 28770, sign bit of 28 set:
    //                 28770 − 2¹⁵ = −3998; + c1        → c3 = 2
    //   'j' 'm' '1' = 26 + 29·2⁵ + 1·2¹⁰ = 1978; + c2   → c4 = 3988
    let rle = Rle::from_compressed(100, 100, "0Pm3jn1RSLjm1").unwrap();
    assert_eq!(rle.counts, vec![0, 4000, 2010, 2, 3988]);
    let m = rle.to_mask();
    assert_eq!(m.count(), 4002);
    assert!(m.get(0, 0) && m.get(39, 99) && !m.get(40, 0));
    assert!(m.get(60, 10) && m.get(60, 11) && !m.get(60, 9) && !m.get(60, 12));
}

#[test]
fn bad_rle_strings_are_typed_errors() {
    type Check = fn(&RleError) -> bool;
    let cases: [(&str, Check); 7] = [
        ("12~", |e: &RleError| {
            matches!(e, RleError::BadChar { pos: 2, byte: b'~' })
        }),
        ("12 ", |e: &RleError| {
            matches!(e, RleError::BadChar { pos: 2, .. })
        }),
        // 'P' = 0x20: the string ends inside a number
        ("1P", |e: &RleError| {
            matches!(e, RleError::BadNumber { index: 1, .. })
        }),
        // 14 continuation characters: more than 64 bits
        ("PPPPPPPPPPPPPP0", |e: &RleError| {
            matches!(e, RleError::BadNumber { index: 0, .. })
        }),
        // 'O' = −1 as the first count
        ("O", |e: &RleError| {
            matches!(
                e,
                RleError::CountOutOfRange {
                    index: 0,
                    value: -1
                }
            )
        }),
        // runs 1 + 2 ≠ 4·3
        ("12", |e: &RleError| {
            matches!(
                e,
                RleError::RunSum {
                    expected: 12,
                    got: 3,
                    ..
                }
            )
        }),
        // 14 runs of a 2×2 mask
        ("00000000000000", |e: &RleError| {
            matches!(e, RleError::TooManyRuns { .. })
        }),
    ];
    for (s, ok) in cases {
        let (h, w) = if s.starts_with("0000") {
            (2, 2)
        } else {
            (4, 3)
        };
        let e = Rle::from_compressed(h, w, s).expect_err(s);
        assert!(ok(&e), "`{s}`: {e:?}");
    }
    assert!(matches!(
        Rle::from_counts(4, 3, vec![1, 2]),
        Err(RleError::RunSum { got: 3, .. })
    ));
}

/// A file in its own scratch folder (both removed when dropped).
struct TempFile {
    path: PathBuf,
    _dir: bipose_testkit::ScratchDir,
}

impl std::ops::Deref for TempFile {
    type Target = Path;
    fn deref(&self) -> &Path {
        &self.path
    }
}

fn temp_file(tag: &str, name: &str, text: &str) -> TempFile {
    let dir = common::temp_dir(tag);
    let path = dir.join(name);
    std::fs::write(&path, text).unwrap();
    TempFile { path, _dir: dir }
}

fn entry(scene: u32, im: u32, obj: u32, score: f64, seg: &str) -> String {
    format!(
        r#"{{"scene_id": {scene}, "image_id": {im}, "category_id": {obj}, "score": {score},
            "bbox": [0.0, 0.0, 1.0, 1.0], "segmentation": {seg}, "time": 0.5}}"#
    )
}

fn open_detections(tag: &str, entries: &[String]) -> (TempFile, PredictedMasks) {
    let p = temp_file(tag, "det.json", &format!("[{}]", entries.join(",\n")));
    let pm = PredictedMasks::open(&MaskSourceSpec::Detections(p.to_path_buf())).unwrap();
    (p, pm)
}

#[test]
fn detections_keep_the_best_score_per_object() {
    // Three detections of object 5 in (48, 1): scores 0.3, 0.9, 0.5, each a different 4×3
    // mask; object 6 twice with equal scores (the first is kept); one bbox-only detection.
    let seg = |counts: &str| format!(r#"{{"size": [4, 3], "counts": "{counts}"}}"#);
    let masks = ["1240O", "124OM2", "0<"]; // 4, 6 and 12 pixels
    let (_, pm) = open_detections(
        "best",
        &[
            entry(48, 1, 5, 0.3, &seg(masks[0])),
            entry(48, 1, 5, 0.9, &seg(masks[1])),
            entry(48, 1, 5, 0.5, &seg(masks[2])),
            entry(48, 1, 6, 0.7, &seg(masks[0])),
            entry(48, 1, 6, 0.7, &seg(masks[2])),
            entry(48, 2, 5, 0.1, r#"{"size": [4, 3], "counts": [1, 2, 4, 1, 1, 3]}"#),
            r#"{"scene_id": 49, "im_id": 7, "category_id": 5, "score": 0.2, "bbox": [1.0, 1.0, 1.5, 2.0]}"#
                .to_string(),
        ],
    );
    let m = pm.mask(48, 1, 5, 3, 4).unwrap().unwrap();
    assert_eq!(m, Rle::from_compressed(4, 3, masks[1]).unwrap().to_mask());
    assert_eq!(m.count(), 6);
    assert_eq!(pm.mask(48, 1, 6, 3, 4).unwrap().unwrap().count(), 4);
    assert_eq!(pm.mask(48, 2, 5, 3, 4).unwrap().unwrap().count(), 6);
    assert!(pm.mask(48, 1, 7, 3, 4).unwrap().is_none());
    assert!(pm.mask(47, 1, 5, 3, 4).unwrap().is_none());
    // bbox-only: u in 1..3, v in 1..3 (no size to check, any frame)
    let b = pm.mask(49, 7, 5, 10, 10).unwrap().unwrap();
    assert_eq!(b.count(), 4);
    assert!(b.get(1, 1) && b.get(2, 2) && !b.get(3, 1));
    let d = pm.detections().unwrap();
    assert_eq!((d.entries(), d.kept(), d.bbox_only()), (7, 4, 1));
    assert_eq!(d.get(48, 1, 5).unwrap().entry, 1);
    let text = pm.describe();
    assert!(
        text.starts_with("detections: ")
            && text.contains("det.json (7 detections, 4 kept: best score")
            && text.contains("1 without segmentation: their masks are the bbox rectangles"),
        "{text}"
    );
}

#[test]
fn bad_detection_files_are_typed_errors_naming_file_and_entry() {
    let seg = r#"{"size": [4, 3], "counts": "1240O"}"#;
    let good = entry(1, 1, 1, 0.5, seg);
    // size mismatch: found when the mask is asked for
    let (p, pm) = open_detections("size", &[good.clone(), entry(1, 2, 1, 0.5, seg)]);
    let e = pm.mask(1, 2, 1, 640, 480).unwrap_err();
    match &e {
        DataError::Field {
            path,
            field,
            expected,
            got,
        } => {
            assert_eq!(path, &p.path);
            assert_eq!(field, "[1].segmentation.size");
            assert!(expected.contains("[480, 640]") && got == "[4, 3]", "{e}");
        }
        other => panic!("{other:?}"),
    }
    assert!(e.to_string().contains("det.json"), "{e}");

    type Case = (&'static str, String, fn(&DataError) -> bool);
    let cases: Vec<Case> = vec![
        (
            "run sum",
            entry(1, 1, 1, 0.5, r#"{"size": [4, 3], "counts": [1, 2]}"#),
            |e| {
                matches!(
                    e,
                    DataError::Rle {
                        entry: 1,
                        field: "segmentation.counts",
                        source: RleError::RunSum { .. },
                        ..
                    }
                )
            },
        ),
        (
            "bad char",
            entry(1, 1, 1, 0.5, r#"{"size": [4, 3], "counts": "12~"}"#),
            |e| {
                matches!(
                    e,
                    DataError::Rle {
                        entry: 1,
                        source: RleError::BadChar { .. },
                        ..
                    }
                )
            },
        ),
        (
            "zero size",
            entry(1, 1, 1, 0.5, r#"{"size": [0, 3], "counts": ""}"#),
            |e| {
                matches!(
                    e,
                    DataError::Rle {
                        entry: 1,
                        field: "segmentation.size",
                        source: RleError::BadSize { .. },
                        ..
                    }
                )
            },
        ),
        (
            "missing score",
            r#"{"scene_id": 1, "image_id": 1, "category_id": 1, "bbox": [0, 0, 1, 1]}"#.into(),
            |e| matches!(e, DataError::Field { field, got, .. } if field == "[1]" && got.contains("score")),
        ),
        (
            "negative id",
            entry(1, 1, 1, 0.5, "null").replace("\"scene_id\": 1", "\"scene_id\": -1"),
            |e| matches!(e, DataError::Field { field, .. } if field == "[1]"),
        ),
        (
            "negative bbox",
            entry(1, 1, 1, 0.5, "null").replace("[0.0, 0.0, 1.0, 1.0]", "[0.0, 0.0, -1.0, 1.0]"),
            |e| matches!(e, DataError::Field { field, .. } if field == "[1].bbox"),
        ),
        (
            "counts neither string nor list",
            entry(1, 1, 1, 0.5, r#"{"size": [4, 3], "counts": 12}"#),
            |e| matches!(e, DataError::Field { field, .. } if field == "[1]"),
        ),
    ];
    for (what, bad, ok) in cases {
        let p = temp_file("bad", "det.json", &format!("[{good}, {bad}]"));
        let e = Detections::read(&p).expect_err(what);
        assert!(ok(&e), "{what}: {e:?}");
        let msg = e.to_string();
        assert!(msg.contains(&p.display().to_string()), "{what}: {msg}");
    }
    // truncated JSON, a top-level object instead of a list, trailing garbage
    let full = format!("[{good}, {good}]");
    for text in [&full[..full.len() / 2], "{\"a\": 1}", &format!("{full} x")] {
        let p = temp_file("trunc", "det.json", text);
        let e = Detections::read(&p).unwrap_err();
        assert!(matches!(e, DataError::Json { .. }), "{text}: {e:?}");
        assert!(e.to_string().contains("det.json"), "{e}");
    }
    let e = Detections::read(Path::new("/nonexistent/det.json")).unwrap_err();
    assert!(matches!(e, DataError::Missing { .. }), "{e:?}");
    // an empty list is a source without detections
    let p = temp_file("empty", "det.json", "[]");
    let pm = PredictedMasks::open(&MaskSourceSpec::Detections(p.to_path_buf())).unwrap();
    assert!(pm.mask(1, 1, 1, 3, 4).unwrap().is_none());
}

fn write_gray(path: &Path, img: &image::GrayImage) {
    std::fs::create_dir_all(path.parent().unwrap()).unwrap();
    img.save(path).unwrap();
}

#[test]
fn folder_of_mask_pngs() {
    let dir = common::temp_dir("folder");
    let mut img = image::GrayImage::new(8, 6);
    img.put_pixel(2, 3, image::Luma([1]));
    img.put_pixel(7, 5, image::Luma([255]));
    let p = folder_mask_path(&dir, 2, 3, 5);
    assert!(p.ends_with("000002/000003_000005.png"), "{}", p.display());
    write_gray(&p, &img);
    write_gray(
        &folder_mask_path(&dir, 2, 3, 6),
        &image::GrayImage::new(8, 6),
    );
    write_gray(
        &folder_mask_path(&dir, 2, 4, 5),
        &image::GrayImage::new(4, 6),
    );
    let pm = PredictedMasks::open(&MaskSourceSpec::Folder(dir.to_path_buf())).unwrap();
    let m = pm.mask(2, 3, 5, 8, 6).unwrap().unwrap();
    assert_eq!(m.count(), 2);
    assert!(m.get(2, 3) && m.get(7, 5));
    assert!(pm.mask(2, 3, 6, 8, 6).unwrap().is_none(), "all-zero PNG");
    assert!(pm.mask(2, 3, 7, 8, 6).unwrap().is_none(), "no file");
    let e = pm.mask(2, 4, 5, 8, 6).unwrap_err();
    assert!(
        matches!(&e, DataError::ImageFormat { path, got, .. } if path.ends_with("000002/000004_000005.png") && got == "4×6"),
        "{e:?}"
    );
    assert!(pm.describe().starts_with("folder: "));
    let e = PredictedMasks::open(&MaskSourceSpec::Folder(dir.join("nope"))).unwrap_err();
    assert!(matches!(e, DataError::Missing { .. }), "{e:?}");
}

#[test]
fn ycb_label_images_nested_layout() {
    let dir = common::temp_dir("labels");
    let mut img = image::GrayImage::new(5, 4);
    img.put_pixel(1, 1, image::Luma([3]));
    img.put_pixel(2, 1, image::Luma([3]));
    img.put_pixel(4, 3, image::Luma([21]));
    write_gray(&dir.join("0048/000001-label.png"), &img);
    let pm = PredictedMasks::open(&MaskSourceSpec::YcbLabels(dir.to_path_buf())).unwrap();
    assert_eq!(pm.mask(48, 1, 3, 5, 4).unwrap().unwrap().count(), 2);
    assert_eq!(pm.mask(48, 1, 21, 5, 4).unwrap().unwrap().count(), 1);
    assert!(pm.mask(48, 1, 4, 5, 4).unwrap().is_none());
    assert!(
        pm.mask(48, 1, 0, 5, 4).unwrap().is_none(),
        "0 is background"
    );
    assert!(pm.mask(48, 1, 300, 5, 4).unwrap().is_none());
    // the cached image is still checked against the size asked for
    assert!(matches!(
        pm.mask(48, 1, 3, 640, 480).unwrap_err(),
        DataError::ImageFormat { .. }
    ));
    let e = pm.mask(48, 2, 3, 5, 4).unwrap_err();
    assert!(
        matches!(&e, DataError::Missing { path, .. } if path.ends_with("0048/000002-label.png")),
        "{e:?}"
    );
    assert!(pm.describe().starts_with("ycb-labels: "));
}

#[test]
fn ycb_label_image_real_flat_sample() {
    // PoseCNN-format label image of the real frame data/000001 (SOURCE.md: classes 8, 14, 21).
    let dir = shared_data_root().join("ycbv-original/data");
    if require_paths(&[dir.join("000001-label.png")]).is_none() {
        return;
    }
    let pm = PredictedMasks::open(&MaskSourceSpec::YcbLabels(dir)).unwrap();
    let mut total = 0;
    for cls in 1..=21 {
        let m = pm.mask(0, 1, cls, 640, 480).unwrap();
        if [8, 14, 21].contains(&cls) {
            let m = m.unwrap_or_else(|| panic!("class {cls} is in the label image"));
            assert!(m.count() > 100, "class {cls}: {} pixels", m.count());
            total += m.count();
        } else {
            assert!(m.is_none(), "class {cls} is not in the label image");
        }
    }
    assert!(total < 640 * 480);
}

#[test]
fn mask_source_specs_parse_and_print() {
    for (s, want) in [
        ("gt", MaskSourceSpec::Gt),
        ("folder:/a/b", MaskSourceSpec::Folder("/a/b".into())),
        (
            "detections:x/y.json",
            MaskSourceSpec::Detections("x/y.json".into()),
        ),
        ("ycb-labels:/d", MaskSourceSpec::YcbLabels("/d".into())),
        // only the first colon separates
        ("folder:C:/m", MaskSourceSpec::Folder("C:/m".into())),
    ] {
        let got = MaskSourceSpec::parse(s).unwrap();
        assert_eq!(got, want, "{s}");
        assert_eq!(got.to_string(), s);
        assert_eq!(s.parse::<MaskSourceSpec>().unwrap(), want);
    }
    for bad in ["", "GT", "folder:", "labels:/d", "/just/a/path"] {
        let e = MaskSourceSpec::parse(bad).unwrap_err();
        assert!(matches!(e, DataError::Invalid { .. }), "{bad}: {e:?}");
    }
    let e = PredictedMasks::open(&MaskSourceSpec::Gt).unwrap_err();
    assert!(matches!(e, DataError::Invalid { .. }), "{e:?}");
}

#[test]
fn keyframe_lists() {
    let p = temp_file(
        "keyframes",
        "keyframe.txt",
        "0048/000001\n  0048/000017  \n\ndata/0059/001925\n",
    );
    assert_eq!(
        read_keyframes(&p).unwrap(),
        vec![(48, 1), (48, 17), (59, 1925)]
    );
    assert_eq!(read_list(&p).unwrap().len(), 3);
    for (text, line) in [
        ("0048/000001\n0048-000002\n", 2),
        ("0048/000001\n\n\n0048/00000x\n", 4),
        ("0048/\n", 1),
        ("0048/000001/7\n", 1),
        ("99999999999/1\n", 1),
        ("+48/1\n", 1),
    ] {
        let e = parse_keyframes(text, Path::new("keyframe.txt")).unwrap_err();
        assert!(
            matches!(&e, DataError::Text { line: l, .. } if *l == line),
            "{text:?}: {e:?}"
        );
        assert!(e.to_string().starts_with("keyframe.txt: line "), "{e}");
    }
    assert!(matches!(
        read_keyframes(Path::new("/nonexistent/keyframe.txt")).unwrap_err(),
        DataError::Missing { .. }
    ));
}
