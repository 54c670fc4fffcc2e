//! Inputs for the swap test of `scripts/real-frame-swaps.sh` (ignored: it writes files, it
//! checks nothing): for one object of every frame of a real YCB-Video video, the real colour
//! image, the same image with the object's pixels (inside its GT label) replaced by the mesh's
//! texture rendered at the GT pose (`albedo.png`), the real depth with the object's pixels
//! replaced by the depth rendered at the GT pose (`depth_render.png`, the YCB-V 0.1 mm units),
//! the label mask and the GT rotation. Feeding the network each combination shows whether the
//! real colour or the real depth moves its pose away from what it does on renders.
//!
//! `SWAP_OUT=DIR SWAP_OBJ=6 SWAP_VIDEO=0049 cargo test --release -p bipose-synth --test
//! real_frame_swaps -- --ignored`

use bipose_data::ycb::YcbVideo;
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
    let ds = YcbVideo::open(&root).expect("ycbv");
    let mesh = ds.model_mesh(obj).expect("mesh");
    let list = std::fs::read_to_string(root.join("image_sets/val.txt"))
        .expect("val.txt")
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
            depth.put_pixel(x, y, image::Luma([(10.0 * z_mm).round().min(65535.0) as u16]));
            if !on {
                continue;
            }
            let [b1, b2] = fb.bary[i];
            let bary = [1.0 - f64::from(b1) - f64::from(b2), f64::from(b1), f64::from(b2)];
            if let Some(a) = mesh.albedo_at(fb.triangle[i] as usize, bary) {
                let c = |v: f64| (v.clamp(0.0, 1.0) * 255.0).round() as u8;
                albedo.put_pixel(x, y, image::Rgb([c(a.x), c(a.y), c(a.z)]));
            }
        }
        let dir = out.join(line.replace('/', "-"));
        std::fs::create_dir_all(&dir).expect("out dir");
        f.frame.rgb.save(dir.join("real.png")).expect("write");
        albedo.save(dir.join("albedo.png")).expect("write");
        depth.save(dir.join("depth_render.png")).expect("write");
        label.save(dir.join("mask.png")).expect("write");
        let r = gt.cam_r_model;
        let rows: Vec<String> = (0..9).map(|e| format!("{}", r[(e / 3, e % 3)])).collect();
        std::fs::write(dir.join("gt_rotation.txt"), rows.join(" ") + "\n").expect("write");
        std::fs::write(dir.join("entry.txt"), format!("{line}\n")).expect("write");
    }
}
