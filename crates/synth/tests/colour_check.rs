//! The renderer against the real YCB-Video camera: every real frame of shared/data/ycbv (the
//! validation video 49 and the training videos 0000–0002), its objects rendered with their
//! textures at the GT poses, colour and depth compared inside the GT label masks
//! (`bipose_synth::colour_check`). The numbers are pinned, so a renderer or texture change that
//! drifts from the real images fails here; they are printed (`--nocapture`) and kept in
//! benchmarks/ycbv.md.

use std::collections::BTreeMap;

use bipose_data::ycb::YcbVideo;
use bipose_synth::colour_check::{check_frame, CheckObject, ColourAcc, ColourSummary};
use bipose_synth::sensor_fit::ycb_entry;

fn measure(root: &std::path::Path, list: &str) -> Vec<ColourSummary> {
    let ds = YcbVideo::open(root).expect("ycbv");
    let text = std::fs::read_to_string(root.join("image_sets").join(list)).expect("list");
    let mut meshes = BTreeMap::new();
    let mut accs: BTreeMap<u32, ColourAcc> = BTreeMap::new();
    for line in text.lines().filter(|l| !l.trim().is_empty()) {
        let f = ds.load_frame(&ycb_entry(line)).expect("frame");
        for &c in &f.meta.cls_indexes {
            meshes
                .entry(c)
                .or_insert_with(|| ds.model_mesh(c).expect("mesh"));
        }
        let objects: Vec<CheckObject<'_>> = f
            .meta
            .cls_indexes
            .iter()
            .zip(&f.meta.poses)
            .map(|(&c, &pose)| CheckObject {
                obj_id: c,
                mask: f.class_mask(c).pixels,
                pose,
                mesh: &meshes[&c],
            })
            .collect();
        let mut frame_accs = vec![ColourAcc::default(); objects.len()];
        check_frame(
            &f.frame.camera,
            f.frame.rgb.as_raw(),
            &f.frame.depth_mm,
            &objects,
            &mut frame_accs,
        );
        for (o, a) in objects.iter().zip(frame_accs) {
            accs.entry(o.obj_id).or_default().merge(a);
        }
    }
    accs.iter().map(|(&o, a)| a.summary(o)).collect()
}

fn print(split: &str, rows: &[ColourSummary]) {
    println!("{split}: object | pixels | |real − albedo| R G B | gain R G B | offset R G B | after the map R G B | depth median mm | missing");
    for r in rows {
        println!(
            "{split}: {} | {} | {:.3} {:.3} {:.3} | {:.2} {:.2} {:.2} | {:.2} {:.2} {:.2} | {:.3} {:.3} {:.3} | {:.2} | {:.3}",
            r.obj_id, r.pixels, r.mad[0], r.mad[1], r.mad[2], r.gain[0], r.gain[1], r.gain[2],
            r.offset[0], r.offset[1], r.offset[2],
            r.mad_after_gain[0], r.mad_after_gain[1], r.mad_after_gain[2], r.depth_median_mm,
            r.depth_missing
        );
    }
}

/// Mean over R, G, B of `mean |real − albedo|` per object, measured 2026-12-24 (the values this
/// test pins; benchmarks/ycbv.md): (split, object, value).
const PINNED_MAD: &[(&str, u32, f64)] = &[
    ("val", 3, 0.2322),
    ("val", 6, 0.3696),
    ("val", 9, 0.3142),
    ("val", 13, 0.0939),
    ("train", 1, 0.2196),
    ("train", 2, 0.2026),
    ("train", 3, 0.2398),
    ("train", 5, 0.2242),
    ("train", 7, 0.2235),
    ("train", 8, 0.2499),
    ("train", 9, 0.2208),
    ("train", 10, 0.1091),
    ("train", 14, 0.1538),
    ("train", 16, 0.2560),
    ("train", 18, 0.1890),
    ("train", 21, 0.2160),
];

/// How far a measured value may move from its pinned one.
const TOLERANCE: f64 = 0.02;

#[test]
fn rendered_colour_and_depth_match_the_real_frames() {
    let Some(root) = bipose_testkit::shared_data("ycbv") else {
        return;
    };
    let mut seen = 0;
    for (split, list) in [("val", "val.txt"), ("train", "train.txt")] {
        let rows = measure(&root, list);
        print(split, &rows);
        for r in &rows {
            assert!(
                r.pixels > 1000,
                "{split} object {}: {} pixels",
                r.obj_id,
                r.pixels
            );
            // The GT poses put the rendered surface within a few mm of the measured one
            // (the data's own check: medians 0.8–3.7 mm).
            assert!(
                r.depth_median_mm < 5.0,
                "{split} object {}: {r:?}",
                r.obj_id
            );
            // The thin marker (18) loses 38 % of its depth pixels.
            assert!(r.depth_missing < 0.45, "{split} object {}: {r:?}", r.obj_id);
            let mad = r.mad.iter().sum::<f64>() / 3.0;
            let pinned = PINNED_MAD
                .iter()
                .find(|p| p.0 == split && p.1 == r.obj_id)
                .map(|p| p.2);
            match pinned {
                Some(p) => {
                    assert!(
                        (mad - p).abs() <= TOLERANCE,
                        "{split} object {}: |real − albedo| {mad:.4}, pinned {p}",
                        r.obj_id
                    );
                    seen += 1;
                }
                None => panic!(
                    "{split} object {}: no pinned value (measured {mad:.4})",
                    r.obj_id
                ),
            }
        }
    }
    assert_eq!(seen, PINNED_MAD.len());
}
