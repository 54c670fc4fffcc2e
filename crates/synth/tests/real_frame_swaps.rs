//! Inputs for the swap test of `scripts/real-frame-swaps.sh` (ignored: it writes files, it
//! checks nothing): for one object of every frame of a real YCB-Video video, the real colour
//! image, the same image with the object's pixels (inside its GT label) replaced by the mesh's
//! texture rendered at the GT pose (`albedo.png`), the real depth with the object's pixels
//! replaced by the depth rendered at the GT pose (`depth_render.png`, the YCB-V 0.1 mm units),
//! the same rendered depth after the sensor's surface smoothing
//! (`bipose_synth::noise::smooth_surface`, σ = `SWAP_SMOOTH` px, default 5; `depth_smooth.png`),
//! the label mask and the GT rotation. Feeding the network each combination shows whether the
//! real colour or the real depth moves its pose away from what it does on renders.
//!
//! `SWAP_OUT=DIR SWAP_OBJ=6 SWAP_VIDEO=0049 cargo test --release -p bipose-synth --test
//! real_frame_swaps -- --ignored write_swap_inputs`
//!
//! `smoothing_residual` (also ignored; it prints) fits that σ: on every object of the training
//! videos 0000–0002, the spread of `real − smoothed render` inside the label (the median absolute
//! deviation from the median, over pixels with both depths and within 2 cm) for σ = 0…8 px.

use bipose_data::ycb::YcbVideo;
use bipose_synth::noise::smooth_surface;
use bipose_synth::raster::{rasterize_mesh, FrameBuffer, NO_INSTANCE};
use bipose_synth::sensor_fit::ycb_entry;

#[test]
#[ignore = "writes the swap test's inputs (scripts/real-frame-swaps.sh)"]
fn write_swap_inputs() {
    let Some(root) = bipose_testkit::shared_data("ycbv") else {
        return;
    };
    let out = std::path::PathBuf::from(std::env::var("SWAP_OUT").expect("SWAP_OUT"));
    let obj: u32 = std::env::var("SWAP_OBJ").map_or(6, |s| s.parse().expect("SWAP_OBJ"));
    let video = std::env::var("SWAP_VIDEO").unwrap_or_else(|_| "0049".into());
    let sigma: f64 = std::env::var("SWAP_SMOOTH").map_or(5.0, |s| s.parse().expect("SWAP_SMOOTH"));
    let ds = YcbVideo::open(&root).expect("ycbv");
    let mesh = ds.model_mesh(obj).expect("mesh");
    let list = std::fs::read_to_string(root.join("image_sets/val.txt")).expect("val.txt")
        + &std::fs::read_to_string(root.join("image_sets/train.txt")).expect("train.txt");
    for line in list.lines().filter(|l| l.starts_with(&format!("{video}/"))) {
        let f = ds.load_frame(&ycb_entry(line)).expect("frame");
        let Some(k) = f.meta.cls_indexes.iter().position(|&c| c == obj) else {
            continue;
        };
        let gt = f.meta.poses[k];
        let mask = f.class_mask(obj).pixels;
        let cam = &f.frame.camera;
        let (w, h) = (f.frame.rgb.width() as usize, f.frame.rgb.height() as usize);
        let mut fb = FrameBuffer::for_camera(cam);
        rasterize_mesh(&mut fb, cam, &mesh, &gt, 1, 0.05);
        let mut albedo = f.frame.rgb.clone();
        let mut label = image::GrayImage::new(w as u32, h as u32);
        let mut depth = image::ImageBuffer::<image::Luma<u16>, Vec<u16>>::new(w as u32, h as u32);
        for i in 0..w * h {
            let (x, y) = ((i % w) as u32, (i / w) as u32);
            let on = mask[i] && fb.instance[i] != NO_INSTANCE;
            if mask[i] {
                label.put_pixel(x, y, image::Luma([255]));
            }
            let z_mm = if on {
                1000.0 * f64::from(fb.depth[i])
            } else {
                f64::from(f.frame.depth_mm[i])
            };
            depth.put_pixel(
                x,
                y,
                image::Luma([(10.0 * z_mm).round().min(65535.0) as u16]),
            );
            if !on {
                continue;
            }
            if let Some(c) = albedo_rgb8(&mesh, &fb, i) {
                albedo.put_pixel(x, y, image::Rgb(c));
            }
        }
        // The rendered depth of the object's pixels, smoothed as the sensor model does (the
        // object alone: every other pixel is empty, so nothing else is averaged in).
        let alone = object_depth(&fb, &mask);
        let smooth = smooth_surface(&alone, w, h, sigma, 0.02);
        let mut depth_smooth = depth.clone();
        for (i, z) in smooth.iter().enumerate() {
            if z.is_finite() {
                let v = (10_000.0 * f64::from(*z)).round().min(65535.0) as u16;
                depth_smooth.put_pixel((i % w) as u32, (i / w) as u32, image::Luma([v]));
            }
        }
        let dir = out.join(line.replace('/', "-"));
        std::fs::create_dir_all(&dir).expect("out dir");
        f.frame.rgb.save(dir.join("real.png")).expect("write");
        albedo.save(dir.join("albedo.png")).expect("write");
        depth.save(dir.join("depth_render.png")).expect("write");
        depth_smooth
            .save(dir.join("depth_smooth.png"))
            .expect("write");
        label.save(dir.join("mask.png")).expect("write");
        let r = gt.cam_r_model;
        let rows: Vec<String> = (0..9).map(|e| format!("{}", r[(e / 3, e % 3)])).collect();
        std::fs::write(dir.join("gt_rotation.txt"), rows.join(" ") + "\n").expect("write");
        std::fs::write(dir.join("entry.txt"), format!("{line}\n")).expect("write");
    }
}

#[test]
#[ignore = "prints the fit of the surface smoothing's sigma (benchmarks/sensor-fit.md)"]
fn smoothing_residual() {
    let Some(root) = bipose_testkit::shared_data("ycbv") else {
        return;
    };
    let ds = YcbVideo::open(&root).expect("ycbv");
    let list = std::fs::read_to_string(root.join("image_sets/train.txt")).expect("train.txt");
    let sigmas = [0.0, 1.0, 2.0, 3.0, 4.0, 5.0, 6.0, 8.0];
    let mut spread = vec![Vec::new(); sigmas.len()];
    let mut meshes = std::collections::BTreeMap::new();
    for line in list.lines().filter(|l| !l.trim().is_empty()) {
        let f = ds.load_frame(&ycb_entry(line)).expect("frame");
        let cam = &f.frame.camera;
        let (w, h) = (f.frame.rgb.width() as usize, f.frame.rgb.height() as usize);
        for (&c, pose) in f.meta.cls_indexes.iter().zip(&f.meta.poses) {
            let mesh = meshes
                .entry(c)
                .or_insert_with(|| ds.model_mesh(c).expect("mesh"));
            let mask = f.class_mask(c).pixels;
            let mut fb = FrameBuffer::for_camera(cam);
            rasterize_mesh(&mut fb, cam, mesh, pose, 1, 0.05);
            let alone = object_depth(&fb, &mask);
            for (k, &s) in sigmas.iter().enumerate() {
                let z = if s > 0.0 {
                    smooth_surface(&alone, w, h, s, 0.02)
                } else {
                    alone.clone()
                };
                let mut dz: Vec<f64> = (0..w * h)
                    .filter(|&i| z[i].is_finite() && f.frame.depth_mm[i] > 0.0)
                    .map(|i| f64::from(f.frame.depth_mm[i]) - 1000.0 * f64::from(z[i]))
                    .filter(|d| d.abs() < 20.0)
                    .collect();
                if dz.len() < 50 {
                    continue;
                }
                let med = median(&mut dz);
                let mut dev: Vec<f64> = dz.iter().map(|d| (d - med).abs()).collect();
                spread[k].push(median(&mut dev));
            }
        }
    }
    for (s, v) in sigmas.iter().zip(&spread) {
        println!(
            "sigma {s} px: mean over {} objects of the median |real - smoothed render - median| = {:.3} mm",
            v.len(),
            v.iter().sum::<f64>() / v.len().max(1) as f64
        );
    }
}

/// The barycentric weights of pixel `i` of `fb` on its triangle (all three).
fn bary_at(fb: &FrameBuffer, i: usize) -> [f64; 3] {
    let [b1, b2] = fb.bary[i];
    [
        1.0 - f64::from(b1) - f64::from(b2),
        f64::from(b1),
        f64::from(b2),
    ]
}

/// The mesh's texture colour (8-bit) at pixel `i` of `fb`, where `mesh` is drawn there.
fn albedo_rgb8(mesh: &bipose_data::Mesh, fb: &FrameBuffer, i: usize) -> Option<[u8; 3]> {
    let a = mesh.albedo_at(fb.triangle[i] as usize, bary_at(fb, i))?;
    let c = |v: f64| (v.clamp(0.0, 1.0) * 255.0).round() as u8;
    Some([c(a.x), c(a.y), c(a.z)])
}

/// The rendered depth (metres) of the pixels inside the label where the render shows the
/// object; every other pixel empty (∞).
fn object_depth(fb: &FrameBuffer, mask: &[bool]) -> Vec<f32> {
    fb.depth
        .iter()
        .zip(&fb.instance)
        .zip(mask)
        .map(|((&z, &inst), &m)| {
            if m && inst != NO_INSTANCE {
                z
            } else {
                f32::INFINITY
            }
        })
        .collect()
}

fn median(v: &mut [f64]) -> f64 {
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

/// Colour evidence for a pose against the GT: on every frame of a real video, the textured mesh
/// rendered at the GT pose and at the pose of a results CSV (`COLOUR_CSV`, BOP format, mm) for
/// object `COLOUR_OBJ`, compared with the real image inside the GT label where the render shows
/// the object: the correlation of grey values (real against texture) and the mean truncated
/// chromaticity difference (`min(L1, 0.2) / 0.2`, as the registration score takes it, 1 where
/// either colour is too dark), over all those pixels and over the pixels whose model point lies
/// within `COLOUR_BAND_MM` of the model's mid-height along z (a can's label without its lids).
///
/// `COLOUR_CSV=… COLOUR_OBJ=6 cargo test --release -p bipose-synth --test real_frame_swaps --
/// --ignored colour_at_gt_and_estimate --nocapture`
#[test]
#[ignore = "prints colour agreement at the GT and at an estimate (benchmarks/ycbv.md)"]
fn colour_at_gt_and_estimate() {
    use bipose_geom::ModelToCamera;
    use nalgebra::{Matrix3, Vector3};
    let Some(root) = bipose_testkit::shared_data("ycbv") else {
        return;
    };
    let csv = std::fs::read_to_string(std::env::var("COLOUR_CSV").expect("COLOUR_CSV"))
        .expect("results CSV");
    let obj: u32 = std::env::var("COLOUR_OBJ").map_or(6, |s| s.parse().expect("COLOUR_OBJ"));
    let video = std::env::var("COLOUR_VIDEO").unwrap_or_else(|_| "0049".into());
    let band_m = std::env::var("COLOUR_BAND_MM").map_or(12.0, |s| s.parse().expect("mm")) / 1000.0;
    let ds = YcbVideo::open(&root).expect("ycbv");
    let mesh = ds.model_mesh(obj).expect("mesh");
    let (z_lo, z_hi) = mesh
        .positions
        .iter()
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), p| {
            (a.min(p.z), b.max(p.z))
        });
    let z_mid = 0.5 * (z_lo + z_hi);
    let scene: u32 = video.parse().expect("video number");
    let mut wins = [0usize; 4];
    let mut frames = 0;
    for line in csv.lines().skip(1) {
        let c: Vec<&str> = line.split(',').collect();
        if c.len() < 6 || c[0].parse::<u32>() != Ok(scene) || c[2].parse::<u32>() != Ok(obj) {
            continue;
        }
        let im: u32 = c[1].parse().expect("im_id");
        let num =
            |s: &str| -> Vec<f64> { s.split(' ').map(|v| v.parse().expect("number")).collect() };
        let (r, t) = (num(c[4]), num(c[5]));
        let est = ModelToCamera::new(
            Matrix3::from_row_slice(&r),
            Vector3::new(t[0], t[1], t[2]) / 1000.0,
        );
        let f = ds
            .load_frame(&ycb_entry(&format!("{video}/{im:06}")))
            .expect("frame");
        let Some(k) = f.meta.cls_indexes.iter().position(|&x| x == obj) else {
            continue;
        };
        let mask = f.class_mask(obj).pixels;
        let at = |pose: &ModelToCamera| {
            let cam = &f.frame.camera;
            let w = f.frame.rgb.width() as usize;
            let mut fb = FrameBuffer::for_camera(cam);
            rasterize_mesh(&mut fb, cam, &mesh, pose, 1, 0.05);
            let mut all = ColourAgreement::default();
            let mut band = ColourAgreement::default();
            for i in 0..mask.len() {
                if !mask[i] || fb.instance[i] == NO_INSTANCE {
                    continue;
                }
                let t = fb.triangle[i] as usize;
                let bary = bary_at(&fb, i);
                let Some(a) = mesh.albedo_at(t, bary) else {
                    continue;
                };
                let p = f.frame.rgb.get_pixel((i % w) as u32, (i / w) as u32);
                let real = [0, 1, 2].map(|c| f64::from(p[c]) / 255.0);
                let tex = [a.x, a.y, a.z];
                all.push(real, tex);
                let fc = mesh.faces[t];
                let z: f64 = (0..3)
                    .map(|q| bary[q] * mesh.positions[fc[q] as usize].z)
                    .sum();
                if (z - z_mid).abs() <= band_m {
                    band.push(real, tex);
                }
            }
            (all.finish(), band.finish())
        };
        let (g, e) = (at(&f.meta.poses[k]), at(&est));
        println!(
            "{video}/{im}: all pixels  GT corr {:+.3} chroma {:.3} | estimate corr {:+.3} chroma {:.3};  band  GT corr {:+.3} chroma {:.3} | estimate corr {:+.3} chroma {:.3}",
            g.0[0], g.0[1], e.0[0], e.0[1], g.1[0], g.1[1], e.1[0], e.1[1]
        );
        frames += 1;
        wins[0] += usize::from(g.0[0] > e.0[0]);
        wins[1] += usize::from(g.0[1] < e.0[1]);
        wins[2] += usize::from(g.1[0] > e.1[0]);
        wins[3] += usize::from(g.1[1] < e.1[1]);
    }
    println!(
        "GT agrees better in: all pixels {}/{frames} (corr), {}/{frames} (chroma); band {}/{frames} (corr), {}/{frames} (chroma)",
        wins[0], wins[1], wins[2], wins[3]
    );
}

/// Running sums of [`colour_at_gt_and_estimate`]'s two measures.
#[derive(Default)]
struct ColourAgreement {
    grey: Vec<(f64, f64)>,
    chroma: f64,
}

impl ColourAgreement {
    fn push(&mut self, real: [f64; 3], tex: [f64; 3]) {
        let grey = |c: [f64; 3]| (c[0] + c[1] + c[2]) / 3.0;
        self.grey.push((grey(real), grey(tex)));
        let chroma = |c: [f64; 3]| {
            let s = c[0] + c[1] + c[2];
            (s >= 0.15).then(|| c.map(|x| x / s))
        };
        self.chroma += match (chroma(real), chroma(tex)) {
            (Some(a), Some(b)) => {
                ((a[0] - b[0]).abs() + (a[1] - b[1]).abs() + (a[2] - b[2]).abs()).min(0.2) / 0.2
            }
            _ => 1.0,
        };
    }

    /// `[grey correlation, mean truncated chromaticity difference]`.
    fn finish(&self) -> [f64; 2] {
        let n = self.grey.len().max(1) as f64;
        let (ma, mb) = self
            .grey
            .iter()
            .fold((0.0, 0.0), |(a, b), &(x, y)| (a + x / n, b + y / n));
        let (mut sab, mut saa, mut sbb) = (0.0, 0.0, 0.0);
        for &(x, y) in &self.grey {
            sab += (x - ma) * (y - mb);
            saa += (x - ma) * (x - ma);
            sbb += (y - mb) * (y - mb);
        }
        [sab / (saa * sbb).sqrt().max(1e-12), self.chroma / n]
    }
}

/// A rendered twin of a real YCB-Video video: the same frames, GT poses, label masks and meta
/// files, with every GT object's pixels replaced by the generator's own rendering at its GT pose
/// (all objects z-buffered together): colour = the mesh's texture (`TWIN_COLOUR=albedo`, the
/// default) or the real colour (`real`); depth = the rendered depth with the generator's depth
/// model `TWIN_NOISE` (`clean`: none; `fitted`: the fitted sensor model, `DepthNoise::default()`;
/// `smooth`: the fitted model with the surface smoothing of σ = 5 px, the training recipe of the
/// shipped YCB-V weights) or the real depth (`real`). Label pixels the render does not cover get
/// no depth (so no real depth of an object leaks in); pixels outside every label keep the real
/// image. Scoring a checkpoint on the twin and on the real video (same instances, same poses,
/// same occlusion) measures the sim-to-real gap per object.
///
/// `TWIN_OUT=DIR TWIN_NOISE=smooth cargo test --release -p bipose-synth --test real_frame_swaps
/// -- --ignored write_rendered_twin`, then `bipose eval --dataset ycbv --root DIR …`.
#[test]
#[ignore = "writes a rendered twin of a real video (benchmarks/ycbv.md)"]
fn write_rendered_twin() {
    use bipose_synth::config::DepthNoise;
    use bipose_synth::noise::depth_to_mm;
    use bipose_synth::seed::frame_rng;
    use bipose_synth::sensor_fit::{render_gt, ycb_fit_frame, YcbMeshes};
    let Some(root) = bipose_testkit::shared_data("ycbv") else {
        return;
    };
    let out = std::path::PathBuf::from(std::env::var("TWIN_OUT").expect("TWIN_OUT"));
    let video = std::env::var("TWIN_VIDEO").unwrap_or_else(|_| "0049".into());
    let colour = std::env::var("TWIN_COLOUR").unwrap_or_else(|_| "albedo".into());
    let noise_kind = std::env::var("TWIN_NOISE").unwrap_or_else(|_| "smooth".into());
    let noise = match noise_kind.as_str() {
        "clean" | "real" => DepthNoise {
            enabled: false,
            ..DepthNoise::default()
        },
        "fitted" => DepthNoise::default(),
        "smooth" => DepthNoise {
            smooth_sigma_px: 5.0,
            ..DepthNoise::default()
        },
        other => panic!("TWIN_NOISE: clean, fitted, smooth or real, not {other}"),
    };
    assert!(
        colour == "albedo" || colour == "real",
        "TWIN_COLOUR: albedo or real"
    );
    let ds = YcbVideo::open(&root).expect("ycbv");
    std::fs::create_dir_all(out.join("image_sets")).expect("out dir");
    std::fs::create_dir_all(out.join("data").join(&video)).expect("out dir");
    std::fs::copy(root.join("classes.txt"), out.join("classes.txt")).expect("classes");
    let models = out.join("models");
    if !models.exists() {
        std::os::unix::fs::symlink(root.join("models").canonicalize().expect("models"), &models)
            .expect("models link");
    }
    let mut lines = Vec::new();
    for set in ["val", "train", "keyframe"] {
        let list =
            std::fs::read_to_string(root.join(format!("image_sets/{set}.txt"))).unwrap_or_default();
        let mine: Vec<&str> = list
            .lines()
            .filter(|l| l.starts_with(&format!("{video}/")))
            .collect();
        let text: String = mine.iter().map(|l| format!("{l}\n")).collect();
        std::fs::write(out.join(format!("image_sets/{set}.txt")), text).expect("list");
        lines.extend(mine.iter().map(|l| l.to_string()));
    }
    lines.sort();
    lines.dedup();
    let mut meshes = YcbMeshes::default();
    for (n, line) in lines.iter().enumerate() {
        let entry = ycb_entry(line);
        let f = ds.load_frame(&entry).expect("frame");
        meshes.load(&ds, &f.meta.cls_indexes).expect("meshes");
        let fit = ycb_fit_frame(&ds, &entry, &meshes).expect("frame");
        let cam = &fit.camera;
        let (w, h) = (cam.width as usize, cam.height as usize);
        let gt = render_gt(&fit);
        let labelled: Vec<bool> = (0..w * h)
            .map(|i| fit.objects.iter().any(|o| o.mask[i]))
            .collect();
        let depth = if noise_kind == "real" {
            fit.depth_mm
                .iter()
                .map(|&z| z.round() as u16)
                .collect::<Vec<u16>>()
        } else {
            let clean: Vec<f32> = (0..w * h)
                .map(|i| {
                    if gt.instance[i] != NO_INSTANCE {
                        gt.depth_m[i]
                    } else if labelled[i] || fit.depth_mm[i] <= 0.0 {
                        f32::INFINITY
                    } else {
                        fit.depth_mm[i] / 1000.0
                    }
                })
                .collect();
            let mut rng = frame_rng(0x7_1A5 + n as u64);
            depth_to_mm(&clean, &gt.normal, cam, &noise, &mut rng)
        };
        // The colour: the texture where an object is drawn (the same z-buffer as `render_gt`).
        let mut rgb = f.frame.rgb.clone();
        if colour == "albedo" {
            let mut fb = FrameBuffer::for_camera(cam);
            for (k, o) in fit.objects.iter().enumerate() {
                rasterize_mesh(&mut fb, cam, o.mesh, &o.pose, k as u16 + 1, 0.05);
            }
            for i in 0..w * h {
                let inst = fb.instance[i];
                if inst == NO_INSTANCE {
                    continue;
                }
                let mesh = fit.objects[inst as usize - 1].mesh;
                if let Some(c) = albedo_rgb8(mesh, &fb, i) {
                    rgb.put_pixel((i % w) as u32, (i / w) as u32, image::Rgb(c));
                }
            }
        }
        let mut png = image::ImageBuffer::<image::Luma<u16>, Vec<u16>>::new(w as u32, h as u32);
        for (i, &z) in depth.iter().enumerate() {
            // The YCB-V depth unit: 0.1 mm (`factor_depth` 10 000 per metre).
            let v = (10 * u32::from(z)).min(65535) as u16;
            png.put_pixel((i % w) as u32, (i / w) as u32, image::Luma([v]));
        }
        let src = root.join(&entry);
        let dst = out.join(&entry);
        for suffix in ["-meta.mat", "-label.png", "-box.txt"] {
            let name = |p: &std::path::Path| format!("{}{suffix}", p.display());
            std::fs::copy(name(&src), name(&dst)).expect("copy");
        }
        rgb.save(format!("{}-color.png", dst.display()))
            .expect("write");
        png.save(format!("{}-depth.png", dst.display()))
            .expect("write");
    }
    println!(
        "{} frames of video {video} written to {}",
        lines.len(),
        out.display()
    );
}
