//! Preprocessing of one instance into a network [`Sample`]
//! (docs/architecture.md §2, after BiCo-Net's input preprocessing).
//!
//! 1. **Crop**: the box (the dataset's `[x, y, w, h]` when given, else the
//!    mask's tight box) goes through the 40-multiple rule of [`crop`], and the
//!    window is resized bilinearly to `crop_size`² and normalised.
//! 2. **Scene points**: the mask pixels with valid depth inside the window.
//!    More than N: N drawn without replacement (kept in ascending pixel order,
//!    like `np.random.choice` + `sort` in DenseFusion); fewer: the list is
//!    repeated cyclically (`np.pad(..., 'wrap')`). Each pixel (u, v) with depth z
//!    (metres) is back-projected `x = (u − cx)z/fx, y = (v − cy)z/fy`; the mean
//!    `c` of the N points (duplicates included) is subtracted.
//! 3. **Normals**, oriented toward the camera (`n·(0 − x) ≥ 0`), from
//!    [`NormalSource`]: by default **PCA over the depth map's pixel window**
//!    ([`depth_normals`], the estimator of `bipose_ppf::normals::normals_from_depth`
//!    evaluated at the N chosen pixels only, with the depth outside the mask
//!    zeroed so background surfaces never enter a neighbourhood). The depth map gives every point its full, dense
//!    neighbourhood, whereas the N sampled points (BiCo-Net's choice, kept as
//!    [`NormalSource::SampledPoints`]) are sparse: ~1000 points over the
//!    object leave ≈ 30 neighbours within 2 cm only for mid-sized objects.
//! 4. Each point's `choose` index is its pixel's index in the resized crop.

pub mod crop;
pub mod depth_filter;
pub mod depth_normals;

use bipose_geom::ModelToCamera;
use bipose_ppf::normals::{estimate_normals, NormalParams};
use nalgebra::Vector3;
use ndarray::Array2;
use rand::Rng;

use crate::error::DataError;
use crate::frame::{Frame, Mask};
use crate::sample::{Sample, SampleOrigin};
use crop::{crop_resize_normalise, CropBox};

/// How scene normals are computed.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum NormalSource {
    /// PCA over the valid masked depth pixels of the `(2r+1)²` window.
    DepthMap {
        /// Window radius r, pixels.
        window_radius: usize,
    },
    /// PCA over the N sampled points (BiCo-Net / Open3D hybrid search with
    /// [`PreprocessConfig::normal_params`]).
    SampledPoints,
}

/// Preprocessing parameters.
#[derive(Debug, Clone, PartialEq)]
pub struct PreprocessConfig {
    /// Scene points per sample, N (paper 1000).
    pub n_points: usize,
    /// Side of the resized crop, pixels (default 128).
    pub crop_size: usize,
    /// Neighbourhood of [`NormalSource::SampledPoints`] (default 2 cm, 30).
    pub normal_params: NormalParams,
    /// Where normals come from (default: the depth map, window radius 2).
    pub normal_source: NormalSource,
    /// Minimum number of distinct valid pixels below which the instance is
    /// rejected with [`DataError::EmptyMask`] (default 1).
    pub min_pixels: usize,
    /// The in-mask depth outlier filter applied to the valid pixels before the points are
    /// drawn (default off: [`depth_filter`]).
    pub depth_filter: depth_filter::DepthFilter,
}

impl Default for PreprocessConfig {
    fn default() -> Self {
        Self {
            n_points: 1000,
            crop_size: 128,
            normal_params: NormalParams::default(),
            normal_source: NormalSource::DepthMap { window_radius: 2 },
            min_pixels: 1,
            depth_filter: depth_filter::DepthFilter::default(),
        }
    }
}

/// What is known about the instance besides the images.
#[derive(Debug, Clone, PartialEq)]
pub struct ObjectInfo {
    /// Object id.
    pub obj_id: u32,
    /// Diameter, metres.
    pub diameter: f64,
    /// Symmetric (ADD-S) object.
    pub symmetric: bool,
    /// The dataset's box `[x, y, w, h]` (BOP `bbox_obj`/`bbox_visib`, LineMOD
    /// `obj_bb`); `None` to use the mask's tight box.
    pub bbox: Option<[i64; 4]>,
    /// Where the instance comes from.
    pub origin: SampleOrigin,
}

/// Preprocesses one instance (see the module doc).
///
/// # Shapes
/// `rgb_crop [3, S, S]`, `scene_points [N, 3]`, `scene_normals [N, 3]`,
/// `choose [N]` with S = `cfg.crop_size`, N = `cfg.n_points`.
///
/// # Errors
/// `Invalid` for a mask of another size than the frame, a zero N / S, a 0-pixel
/// frame, or intrinsics without finite `fx, fy > 0` and finite `cx, cy`;
/// `EmptyMask` when fewer than `cfg.min_pixels` mask pixels have valid depth.
pub fn make_sample(
    frame: &Frame,
    mask: &Mask,
    gt: Option<ModelToCamera>,
    obj: &ObjectInfo,
    cfg: &PreprocessConfig,
    rng: &mut impl Rng,
) -> Result<Sample, DataError> {
    let (w, h) = (frame.width, frame.height);
    let what = || {
        format!(
            "obj {} scene {} image {} gt {}",
            obj.obj_id, obj.origin.scene_id, obj.origin.im_id, obj.origin.gt_idx
        )
    };
    if (mask.width, mask.height) != (w, h) {
        return Err(DataError::invalid(
            "mask",
            format!(
                "{}: mask is {}×{}, frame is {w}×{h}",
                what(),
                mask.width,
                mask.height
            ),
        ));
    }
    if cfg.n_points == 0 || cfg.crop_size == 0 {
        return Err(DataError::invalid(
            "preprocess config",
            "n_points and crop_size must be positive",
        ));
    }
    if w == 0 || h == 0 {
        return Err(DataError::invalid(
            "frame",
            format!("{}: frame is {w}×{h}, no pixel to sample", what()),
        ));
    }
    let k = &frame.camera;
    let focal_ok = k.fx.is_finite() && k.fx > 0.0 && k.fy.is_finite() && k.fy > 0.0;
    if !focal_ok || !k.cx.is_finite() || !k.cy.is_finite() {
        return Err(DataError::invalid(
            "camera intrinsics",
            format!(
                "{}: need finite fx, fy > 0 and finite cx, cy, got fx {} fy {} cx {} cy {}",
                what(),
                k.fx,
                k.fy,
                k.cx,
                k.cy
            ),
        ));
    }
    let mask_count = mask.count();
    let bbox = match obj.bbox {
        Some(b) if b[2] > 0 && b[3] > 0 => b,
        _ => mask.bbox().ok_or_else(|| DataError::EmptyMask {
            what: what(),
            detail: "no mask pixel set".into(),
        })?,
    };
    let cb = CropBox::from_bbox(bbox, w, h);
    // Valid pixels: mask ∧ depth > 0 ∧ inside the window, in row-major order.
    let mut valid: Vec<u32> = Vec::new();
    for v in cb.rmin..cb.rmax {
        let row = v as usize * w as usize;
        for u in cb.cmin..cb.cmax {
            let i = row + u as usize;
            if mask.pixels[i] && frame.depth_mm[i] > 0.0 && frame.depth_mm[i].is_finite() {
                valid.push(i as u32);
            }
        }
    }
    if valid.is_empty() || valid.len() < cfg.min_pixels {
        return Err(DataError::EmptyMask {
            what: what(),
            detail: format!(
                "{} mask pixels, {} with valid depth inside the crop (need {})",
                mask_count,
                valid.len(),
                cfg.min_pixels.max(1)
            ),
        });
    }
    let valid = depth_filter::filter_pixels(
        &frame.depth_mm,
        w as usize,
        &valid,
        obj.diameter,
        &cfg.depth_filter,
    );
    let n = cfg.n_points;
    let chosen: Vec<u32> = if valid.len() > n {
        let mut idx = rand::seq::index::sample(rng, valid.len(), n).into_vec();
        idx.sort_unstable();
        idx.into_iter().map(|k| valid[k]).collect()
    } else {
        (0..n).map(|k| valid[k % valid.len()]).collect()
    };
    let k = &frame.camera;
    let cam_pts: Vec<Vector3<f64>> = chosen
        .iter()
        .map(|&i| {
            let (u, v) = (i % w, i / w);
            k.back_project(
                u as f64,
                v as f64,
                frame.depth_mm[i as usize] as f64 / 1000.0,
            )
        })
        .collect();
    let centroid = cam_pts.iter().sum::<Vector3<f64>>() / n as f64;
    let normals: Vec<Vector3<f64>> = match cfg.normal_source {
        NormalSource::SampledPoints => {
            estimate_normals(&cam_pts, &cfg.normal_params, &Vector3::zeros())
        }
        NormalSource::DepthMap { window_radius } => {
            depth_normals(frame, mask, &cb, window_radius, &chosen)
        }
    };
    let s = cfg.crop_size;
    let rgb_crop = crop_resize_normalise(&frame.rgb, &cb, s);
    let mut scene_points = Array2::<f32>::zeros((n, 3));
    let mut scene_normals = Array2::<f32>::zeros((n, 3));
    let mut choose = Vec::with_capacity(n);
    for (j, (&i, (p, nr))) in chosen.iter().zip(cam_pts.iter().zip(&normals)).enumerate() {
        let d = p - centroid;
        for c in 0..3 {
            scene_points[[j, c]] = d[c] as f32;
            scene_normals[[j, c]] = nr[c] as f32;
        }
        choose.push(cb.resized_index((i % w) as i64, (i / w) as i64, s));
    }
    Ok(Sample {
        obj_id: obj.obj_id,
        rgb_crop,
        scene_points,
        scene_normals,
        choose,
        centroid,
        gt,
        diameter: obj.diameter,
        symmetric: obj.symmetric,
        origin: obj.origin.clone(),
    })
}

/// Depth-map normals at the chosen pixels: PCA over the masked depth (metres)
/// of the crop window plus an `r`-pixel margin, intrinsics shifted to the window.
fn depth_normals(
    frame: &Frame,
    mask: &Mask,
    cb: &CropBox,
    r: usize,
    chosen: &[u32],
) -> Vec<Vector3<f64>> {
    let (w, h) = (frame.width as i64, frame.height as i64);
    let m = r.max(1) as i64;
    let (c0, c1) = ((cb.cmin - m).max(0), (cb.cmax + m).min(w));
    let (r0, r1) = ((cb.rmin - m).max(0), (cb.rmax + m).min(h));
    let (ww, hh) = ((c1 - c0) as usize, (r1 - r0) as usize);
    let mut sub = vec![0.0f32; ww * hh];
    for v in r0..r1 {
        let row = (v * w) as usize;
        let out = (v - r0) as usize * ww;
        for u in c0..c1 {
            let i = row + u as usize;
            if mask.pixels[i] {
                sub[out + (u - c0) as usize] = frame.depth_mm[i] / 1000.0;
            }
        }
    }
    let mut k = frame.camera;
    k.cx -= c0 as f64;
    k.cy -= r0 as f64;
    k.width = ww as u32;
    k.height = hh as u32;
    let local: Vec<u32> = chosen
        .iter()
        .map(|&i| (((i as i64 / w) - r0) as usize * ww + ((i as i64 % w) - c0) as usize) as u32)
        .collect();
    depth_normals::normals_at_pixels(&sub, ww, hh, &k, r, &local)
}
