//! How close the renderer's colours and depth are to a real camera: each real frame's objects
//! rendered together at their GT poses with the real intrinsics, compared inside the GT label
//! mask where the render shows the same object.
//!
//! # Measures, per object (summed over frames)
//! - **Colour**: the texture (or vertex) colour at each pixel, unshaded (`a`, 0..1), against the
//!   real colour `r` (0..1): the mean absolute difference per channel `mean |r − a|`; the
//!   per-channel affine map `r ≈ g·a + o` that best (least squares) maps albedo to the camera
//!   (the light, white balance, exposure and contrast of the scene), and the mean absolute
//!   difference after it, `mean |r − clamp(g·a + o, 0, 1)|`, which is what lighting cannot
//!   explain (shading, texture misalignment, blur, reflections, the camera's clipping).
//! - **Depth**: the median of `|z_real − z_render|` over pixels with a real depth, and the share
//!   of pixels without one.
//!
//! ```
//! use bipose_synth::colour_check::ColourAcc;
//! let mut acc = ColourAcc::default();
//! acc.add([0.5, 0.4, 0.2], [0.25, 0.2, 0.1], Some(1.0));
//! acc.add([0.6, 0.2, 0.4], [0.3, 0.1, 0.2], Some(3.0));
//! let s = acc.summary(7);
//! // The real colour is twice the albedo: gain 2, offset 0, no residual after it.
//! assert!((s.gain[0] - 2.0).abs() < 1e-9 && s.offset[0].abs() < 1e-9);
//! assert!(s.mad_after_gain[0] < 1e-9);
//! assert!((s.depth_median_mm - 1.0).abs() < 1e-9 || (s.depth_median_mm - 3.0).abs() < 1e-9);
//! ```

use bipose_data::mesh::Mesh;
use bipose_geom::{CameraIntrinsics, ModelToCamera};
use serde::Serialize;

use crate::raster::{rasterize_mesh, FrameBuffer, NO_INSTANCE};

/// Near plane of the GT renders, metres.
const NEAR_M: f64 = 0.05;

/// One object of a real frame.
#[derive(Debug, Clone)]
pub struct CheckObject<'a> {
    /// Object id.
    pub obj_id: u32,
    /// GT label mask, row-major `[H·W]`.
    pub mask: Vec<bool>,
    /// GT pose.
    pub pose: ModelToCamera,
    /// Its mesh (textured or vertex-coloured), metres.
    pub mesh: &'a Mesh,
}

/// Sums of one object's comparison.
#[derive(Debug, Clone, Default)]
pub struct ColourAcc {
    n: u64,
    abs: [f64; 3],
    r: [f64; 3],
    a: [f64; 3],
    ra: [f64; 3],
    aa: [f64; 3],
    pairs: Vec<([f64; 3], [f64; 3])>,
    depth_abs_mm: Vec<f32>,
    missing: u64,
}

/// What [`ColourAcc::summary`] reports for one object.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ColourSummary {
    /// Object id.
    pub obj_id: u32,
    /// Pixels compared.
    pub pixels: u64,
    /// Mean |real − albedo| per channel (R, G, B), 0..1.
    pub mad: [f64; 3],
    /// The per-channel gain of the affine map from albedo to the camera.
    pub gain: [f64; 3],
    /// Its per-channel offset, 0..1.
    pub offset: [f64; 3],
    /// Mean |real − clamp(gain·albedo + offset)| per channel, 0..1.
    pub mad_after_gain: [f64; 3],
    /// Median |real − rendered| depth over pixels with a real depth, mm.
    pub depth_median_mm: f64,
    /// Share of the pixels without a real depth.
    pub depth_missing: f64,
}

impl ColourAcc {
    /// Adds one pixel: real colour, rendered albedo (0..1), and the absolute depth difference
    /// in mm (`None`: no real depth).
    pub fn add(&mut self, real: [f64; 3], albedo: [f64; 3], depth_abs_mm: Option<f64>) {
        self.n += 1;
        for c in 0..3 {
            self.abs[c] += (real[c] - albedo[c]).abs();
            self.r[c] += real[c];
            self.a[c] += albedo[c];
            self.ra[c] += real[c] * albedo[c];
            self.aa[c] += albedo[c] * albedo[c];
        }
        self.pairs.push((real, albedo));
        match depth_abs_mm {
            Some(d) => self.depth_abs_mm.push(d as f32),
            None => self.missing += 1,
        }
    }

    /// Adds the pixels of `other`.
    pub fn merge(&mut self, other: ColourAcc) {
        self.n += other.n;
        for c in 0..3 {
            self.abs[c] += other.abs[c];
            self.r[c] += other.r[c];
            self.a[c] += other.a[c];
            self.ra[c] += other.ra[c];
            self.aa[c] += other.aa[c];
        }
        self.pairs.extend(other.pairs);
        self.depth_abs_mm.extend(other.depth_abs_mm);
        self.missing += other.missing;
    }

    /// The summary of the pixels added so far.
    pub fn summary(&self, obj_id: u32) -> ColourSummary {
        let n = self.n.max(1) as f64;
        let (mut gain, mut offset) = ([1.0; 3], [0.0; 3]);
        for c in 0..3 {
            let (mr, ma) = (self.r[c] / n, self.a[c] / n);
            let var = self.aa[c] / n - ma * ma;
            if var > 1e-12 {
                gain[c] = (self.ra[c] / n - mr * ma) / var;
                offset[c] = mr - gain[c] * ma;
            } else {
                offset[c] = mr - ma;
            }
        }
        let mut after = [0.0; 3];
        for (r, a) in &self.pairs {
            for c in 0..3 {
                after[c] += (r[c] - (gain[c] * a[c] + offset[c]).clamp(0.0, 1.0)).abs();
            }
        }
        let mut d = self.depth_abs_mm.clone();
        let median = if d.is_empty() {
            f64::NAN
        } else {
            let k = d.len() / 2;
            let (_, m, _) = d.select_nth_unstable_by(k, f32::total_cmp);
            f64::from(*m)
        };
        ColourSummary {
            obj_id,
            pixels: self.n,
            mad: self.abs.map(|v| v / n),
            gain,
            offset,
            mad_after_gain: after.map(|v| v / n),
            depth_median_mm: median,
            depth_missing: self.missing as f64 / n,
        }
    }
}

/// Renders `objects` together at their poses and adds, for each object, the pixels of its label
/// mask where the render shows it, to `accs[k]` (one accumulator per object, in order).
/// `rgb` is the real image (`[H·W·3]` bytes), `depth_mm` the real depth (0 = missing).
pub fn check_frame(
    camera: &CameraIntrinsics,
    rgb: &[u8],
    depth_mm: &[f32],
    objects: &[CheckObject<'_>],
    accs: &mut [ColourAcc],
) {
    let mut fb = FrameBuffer::for_camera(camera);
    for (k, o) in objects.iter().enumerate() {
        rasterize_mesh(&mut fb, camera, o.mesh, &o.pose, k as u16 + 1, NEAR_M);
    }
    let n = fb.depth.len();
    if rgb.len() != 3 * n || depth_mm.len() != n {
        return;
    }
    for idx in 0..n {
        let inst = fb.instance[idx];
        if inst == NO_INSTANCE {
            continue;
        }
        let k = inst as usize - 1;
        let (Some(o), Some(acc)) = (objects.get(k), accs.get_mut(k)) else {
            continue;
        };
        if !o.mask.get(idx).copied().unwrap_or(false) {
            continue;
        }
        let [b1, b2] = fb.bary[idx];
        let w = [1.0 - b1 as f64 - b2 as f64, b1 as f64, b2 as f64];
        let Some(albedo) = o.mesh.albedo_at(fb.triangle[idx] as usize, w) else {
            continue;
        };
        let real = [0, 1, 2].map(|c| f64::from(rgb[3 * idx + c]) / 255.0);
        let z = depth_mm[idx];
        let d = (z > 0.0).then(|| (f64::from(z) - 1000.0 * f64::from(fb.depth[idx])).abs());
        acc.add(real, [albedo.x, albedo.y, albedo.z], d);
    }
}
