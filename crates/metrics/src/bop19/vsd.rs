//! VSD, the visible surface discrepancy (bop_toolkit `pose_error.vsd`, `cost_type =
//! "step"`), as a pure function over depth maps.
//!
//! # Maths
//! Inputs: the test depth image `z_t` (mm, 0 = no measurement), the depth of the model
//! rendered alone at the estimate, `z_e`, and at the GT, `z_g` (mm, 0 = no surface), all
//! at the test image's resolution and intrinsics. Each becomes a distance image `D`
//! ([`super::visibility::depth_to_distance`]); the masks are
//! `V_g = vis(D_t, D_g)` and `V_e = vis(D_t, D_e) ∨ (V_g ∧ D_e > 0)`
//! ([`super::visibility`], tolerance δ). With `∩ = V_g ∧ V_e`, `∪ = V_g ∨ V_e` and, on
//! `∩`, the pixel-wise discrepancy `dₚ = |D_g − D_e| / diameter` (BOP19:
//! `vsd_normalized_by_diameter = True`; without it `dₚ = |D_g − D_e|` in mm):
//!
//! `VSD_τ = (|{p ∈ ∩ : dₚ ≥ τ}| + |∪| − |∩|) / |∪|`, and `VSD_τ = 1` when `∪ = ∅`.
//!
//! BOP19: δ = 15 mm (5 mm for ITODD), `τ ∈ {0.05, …, 0.50}` (× diameter), correct when
//! `VSD_τ < θ` for `θ ∈ {0.05, …, 0.50}`: AR_VSD is the mean recall over the 10 × 10
//! `(τ, θ)` pairs. Before rendering, bop_toolkit `eval_calc_errors.py` sets `VSD = 1` for
//! every τ when the projections of the bounding spheres (radius = diameter / 2) do not
//! overlap ([`sphere_projections_overlap`]).
//!
//! # Regions
//! Depth maps cover a [`PixelRegion`] of the image; outside it the depth is 0. Pixels
//! where both renders are 0 belong to neither mask, so only the union of the two
//! render regions is visited, and a renderer may render just the bounding box of the
//! projected model ([`projected_region`]) instead of the full image.
//!
//! ```
//! use bipose_geom::CameraIntrinsics;
//! use bipose_metrics::bop19::vsd::vsd_errors;
//! use bipose_metrics::bop19::{DepthMap, PixelRegion};
//! let cam = CameraIntrinsics { fx: 500.0, fy: 500.0, cx: 1.5, cy: 1.5, width: 4, height: 4 };
//! let plate = |z: f32| DepthMap::full(4, 4, vec![z; 16]).unwrap();
//! // The GT, measured exactly: error 0 for every τ.
//! let e = vsd_errors(&plate(800.0), &cam, &plate(800.0), &plate(800.0), 15.0, &[0.05, 0.1], Some(100.0)).unwrap();
//! assert_eq!(e, vec![0.0, 0.0]);
//! // An estimate 8 mm behind it: every pixel differs by ≈ 0.08·diameter.
//! let e = vsd_errors(&plate(800.0), &cam, &plate(808.0), &plate(800.0), 15.0, &[0.05, 0.1], Some(100.0)).unwrap();
//! assert_eq!(e, vec![1.0, 0.0]);
//! # let _ = PixelRegion::full(4, 4);
//! ```

use super::rt_mm;
use super::visibility::{depth_to_distance, visib_est, visib_gt};
use crate::error::{MetricsError, Result};
use bipose_geom::{CameraIntrinsics, ModelToCamera};
use nalgebra::{Matrix3, Vector3};
use serde::{Deserialize, Serialize};

/// The error a [`DepthRenderer`] or [`TestDepth`] returns.
pub type RenderError = Box<dyn std::error::Error + Send + Sync>;

/// The pixels `[x0, x0 + width) × [y0, y0 + height)` of an image.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default, Serialize, Deserialize)]
pub struct PixelRegion {
    /// First column.
    pub x0: u32,
    /// First row.
    pub y0: u32,
    /// Number of columns.
    pub width: u32,
    /// Number of rows.
    pub height: u32,
}

impl PixelRegion {
    /// The whole `width × height` image.
    pub fn full(width: u32, height: u32) -> Self {
        Self {
            x0: 0,
            y0: 0,
            width,
            height,
        }
    }

    /// True when it holds no pixel.
    pub fn is_empty(&self) -> bool {
        self.width == 0 || self.height == 0
    }

    /// Number of pixels.
    pub fn len(&self) -> usize {
        self.width as usize * self.height as usize
    }

    /// True when `(x, y)` is inside.
    pub fn contains(&self, x: u32, y: u32) -> bool {
        x >= self.x0 && y >= self.y0 && (x - self.x0) < self.width && (y - self.y0) < self.height
    }

    /// True when the region lies inside a `width × height` image.
    pub fn fits(&self, width: u32, height: u32) -> bool {
        self.is_empty()
            || (self.x0 as u64 + self.width as u64 <= width as u64
                && self.y0 as u64 + self.height as u64 <= height as u64)
    }

    /// The bounding rectangle of both (an empty region adds nothing).
    pub fn union(&self, other: &PixelRegion) -> PixelRegion {
        if self.is_empty() {
            return *other;
        }
        if other.is_empty() {
            return *self;
        }
        let x0 = self.x0.min(other.x0);
        let y0 = self.y0.min(other.y0);
        let x1 = (self.x0 + self.width).max(other.x0 + other.width);
        let y1 = (self.y0 + self.height).max(other.y0 + other.height);
        PixelRegion {
            x0,
            y0,
            width: x1 - x0,
            height: y1 - y0,
        }
    }
}

/// A depth map (mm, `f32` as BOP renderers give, 0 = no surface / no measurement) over a
/// region of an image; depth is 0 outside the region.
///
/// # Shapes
/// `depth_mm`: `[region.height · region.width]`, row-major over the region.
#[derive(Debug, Clone, PartialEq)]
pub struct DepthMap {
    /// The pixels covered.
    pub region: PixelRegion,
    /// Depths, mm, row-major over `region`.
    pub depth_mm: Vec<f32>,
}

impl DepthMap {
    /// Checks the length and that every depth is finite and ≥ 0.
    pub fn new(region: PixelRegion, depth_mm: Vec<f32>) -> Result<Self> {
        if depth_mm.len() != region.len() {
            return Err(MetricsError::Input {
                what: "depth map".into(),
                detail: format!(
                    "region {}×{} at ({}, {}) needs {} depths, got {}",
                    region.width,
                    region.height,
                    region.x0,
                    region.y0,
                    region.len(),
                    depth_mm.len()
                ),
            });
        }
        if let Some((i, z)) = depth_mm
            .iter()
            .enumerate()
            .find(|(_, z)| !(z.is_finite() && **z >= 0.0))
        {
            return Err(MetricsError::Input {
                what: "depth map".into(),
                detail: format!("depth {z} at index {i}; expected finite and ≥ 0 mm"),
            });
        }
        Ok(Self { region, depth_mm })
    }

    /// A whole `width × height` image (see [`DepthMap::new`]).
    pub fn full(width: u32, height: u32, depth_mm: Vec<f32>) -> Result<Self> {
        Self::new(PixelRegion::full(width, height), depth_mm)
    }

    /// No pixel at all (an object that projects outside the image).
    pub fn empty() -> Self {
        Self {
            region: PixelRegion::default(),
            depth_mm: Vec::new(),
        }
    }

    /// The depth at image pixel `(x, y)`; 0 outside the region.
    pub fn at(&self, x: u32, y: u32) -> f32 {
        if !self.region.contains(x, y) {
            return 0.0;
        }
        let i = (y - self.region.y0) as usize * self.region.width as usize
            + (x - self.region.x0) as usize;
        self.depth_mm.get(i).copied().unwrap_or(0.0)
    }
}

/// What the application implements so that VSD can be computed: depth renders of one
/// object alone.
///
/// bop_toolkit renders the `models_eval` meshes (`eval_calc_errors.py` adds
/// `dp_model["model_tpath"]` with `model_type = "eval"`): render the mesh whose vertices
/// are the object's [`super::EvalObject::points_mm`] (and triangles
/// [`super::EvalObject::faces`]), so that [`projected_region`] bounds its silhouette. Pixel
/// `(x, y)` is sampled at `(x + ½, y + ½)`, OpenGL's pixel centre, as bop_toolkit's renderer
/// does. This is the one entry point VSD renders through; [`super::evaluate()`] is its only
/// caller. bipose's implementation is `bipose_synth::vsd::MeshDepthRenderer`.
pub trait DepthRenderer: Sync {
    /// The depth (mm, 0 where the object is absent) of object `obj_id` alone at `pose`
    /// (bipose pose, t in **metres**), seen by `camera` (its K, width and height: the
    /// test image's), for the pixels of `region` (inside the image). The result's
    /// `region` must be `region`; pixels outside it need not be rendered.
    fn render_depth(
        &self,
        obj_id: u32,
        pose: &ModelToCamera,
        camera: &CameraIntrinsics,
        region: PixelRegion,
    ) -> std::result::Result<DepthMap, RenderError>;
}

/// What the application implements to give VSD the test depth images.
pub trait TestDepth: Sync {
    /// The measured depth of image `(scene_id, im_id)` in mm (already × `depth_scale`),
    /// covering the whole image, or `Ok(None)` when the dataset has no depth for it
    /// (VSD is then skipped and the outcome says why).
    fn test_depth(
        &self,
        scene_id: u32,
        im_id: u32,
    ) -> std::result::Result<Option<DepthMap>, RenderError>;
}

/// bop_toolkit `misc.overlapping_sphere_projections`: do the image projections of two
/// spheres of `radius_mm` centred at `t1`, `t2` (camera frame, mm) overlap
/// (approximately)? `false` when a centre has `z = 0`; else
/// `‖(x₁/z₁, y₁/z₁) − (x₂/z₂, y₂/z₂)‖ < r (1/z₁ + 1/z₂)`.
pub fn sphere_projections_overlap(radius_mm: f64, t1: &Vector3<f64>, t2: &Vector3<f64>) -> bool {
    if t1.z == 0.0 || t2.z == 0.0 {
        return false;
    }
    let dx = t1.x / t1.z - t2.x / t2.z;
    let dy = t1.y / t1.z - t2.y / t2.z;
    (dx * dx + dy * dy).sqrt() < radius_mm * (1.0 / t1.z + 1.0 / t2.z)
}

/// The pixels that can hold the projection of the mesh with vertices `points_mm` at
/// `pose` (its translation taken in mm, [`rt_mm`]): the bounding box of the projected vertices grown by `margin_px` and clipped to
/// the image (empty when it falls outside). When a vertex is not in front of the camera
/// (`z ≤ 0`) the whole image is returned.
pub fn projected_region(
    points_mm: &[Vector3<f64>],
    pose: &ModelToCamera,
    k: &Matrix3<f64>,
    width: u32,
    height: u32,
    margin_px: u32,
) -> PixelRegion {
    let full = PixelRegion::full(width, height);
    if points_mm.is_empty() || width == 0 || height == 0 {
        return PixelRegion::default();
    }
    let (mut u0, mut u1, mut v0, mut v1) = (
        f64::INFINITY,
        f64::NEG_INFINITY,
        f64::INFINITY,
        f64::NEG_INFINITY,
    );
    let (r, t) = rt_mm(pose);
    let m = k * r;
    let c = k * t;
    for x in points_mm {
        let z_cam = (r * x + t).z;
        if z_cam.is_nan() || z_cam <= 0.0 {
            return full;
        }
        let p = m * x + c;
        let (u, v) = (p.x / p.z, p.y / p.z);
        if !(u.is_finite() && v.is_finite()) {
            return full;
        }
        u0 = u0.min(u);
        u1 = u1.max(u);
        v0 = v0.min(v);
        v1 = v1.max(v);
    }
    let margin = margin_px as f64;
    let (w, h) = (width as f64, height as f64);
    let (x0, x1) = (
        (u0.floor() - margin).max(0.0),
        (u1.ceil() + margin).min(w - 1.0),
    );
    let (y0, y1) = (
        (v0.floor() - margin).max(0.0),
        (v1.ceil() + margin).min(h - 1.0),
    );
    if x1 < x0 || y1 < y0 {
        return PixelRegion::default();
    }
    PixelRegion {
        x0: x0 as u32,
        y0: y0 as u32,
        width: (x1 - x0) as u32 + 1,
        height: (y1 - y0) as u32 + 1,
    }
}

/// The visibility counts and normalised discrepancies of one estimate / GT pair.
#[derive(Debug, Clone, PartialEq)]
pub struct VsdMasks {
    /// `|V_g ∨ V_e|`.
    pub union: usize,
    /// `|V_g ∧ V_e|`.
    pub inter: usize,
    /// `dₚ` on the intersection (divided by the diameter when one is given).
    pub dists: Vec<f64>,
}

impl VsdMasks {
    /// `VSD_τ` for each τ (1 for every τ when the union is empty).
    pub fn errors(&self, taus: &[f64]) -> Vec<f64> {
        if self.union == 0 {
            return vec![1.0; taus.len()];
        }
        let comp = self.union - self.inter;
        taus.iter()
            .map(|&tau| {
                let costs = self.dists.iter().filter(|&&d| d >= tau).count();
                (costs + comp) as f64 / self.union as f64
            })
            .collect()
    }
}

/// The masks and discrepancies of VSD (see the module docs).
///
/// # Shapes
/// - `depth_test`: the whole `camera.width × camera.height` image;
/// - `depth_est`, `depth_gt`: any regions inside the image.
///
/// Errors when the test depth does not cover exactly the image, or a render's region
/// lies outside it, or its length does not match its region.
pub fn vsd_masks(
    depth_test: &DepthMap,
    camera: &CameraIntrinsics,
    depth_est: &DepthMap,
    depth_gt: &DepthMap,
    delta_mm: f64,
    diameter_mm: Option<f64>,
) -> Result<VsdMasks> {
    let (w, h) = (camera.width, camera.height);
    if depth_test.region != PixelRegion::full(w, h)
        || depth_test.depth_mm.len() != (w as usize * h as usize)
    {
        return Err(MetricsError::Input {
            what: "VSD test depth".into(),
            detail: format!(
                "expected the whole {w}×{h} image, got region {:?} with {} depths",
                depth_test.region,
                depth_test.depth_mm.len()
            ),
        });
    }
    for (name, d) in [("estimate", depth_est), ("GT", depth_gt)] {
        if !d.region.fits(w, h) || d.depth_mm.len() != d.region.len() {
            return Err(MetricsError::Input {
                what: format!("VSD {name} render"),
                detail: format!(
                    "region {:?} with {} depths; expected a region inside the {w}×{h} image \
                     and one depth per pixel",
                    d.region,
                    d.depth_mm.len()
                ),
            });
        }
    }
    let (fx, fy, cx, cy) = (camera.fx, camera.fy, camera.cx, camera.cy);
    let region = depth_est.region.union(&depth_gt.region);
    let mut out = VsdMasks {
        union: 0,
        inter: 0,
        dists: Vec::new(),
    };
    for y in region.y0..region.y0 + region.height {
        for x in region.x0..region.x0 + region.width {
            let (z_e, z_g) = (depth_est.at(x, y), depth_gt.at(x, y));
            if z_e == 0.0 && z_g == 0.0 {
                continue;
            }
            let (xf, yf) = (x as f64, y as f64);
            let d_t = depth_to_distance(depth_test.at(x, y), xf, yf, fx, fy, cx, cy);
            let d_g = depth_to_distance(z_g, xf, yf, fx, fy, cx, cy);
            let d_e = depth_to_distance(z_e, xf, yf, fx, fy, cx, cy);
            let vg = visib_gt(d_t, d_g, delta_mm);
            let ve = visib_est(d_t, d_e, vg, delta_mm);
            if vg || ve {
                out.union += 1;
            }
            if vg && ve {
                out.inter += 1;
                let d = (d_g - d_e).abs();
                out.dists.push(match diameter_mm {
                    Some(diam) => d / diam,
                    None => d,
                });
            }
        }
    }
    Ok(out)
}

/// `VSD_τ` for each of `taus` (see the module docs); `diameter_mm = Some(d)` normalises
/// the discrepancies by `d` (BOP19), `None` keeps them in mm.
///
/// # Shapes
/// As [`vsd_masks`]; returns `[taus.len()]`.
pub fn vsd_errors(
    depth_test: &DepthMap,
    camera: &CameraIntrinsics,
    depth_est: &DepthMap,
    depth_gt: &DepthMap,
    delta_mm: f64,
    taus: &[f64],
    diameter_mm: Option<f64>,
) -> Result<Vec<f64>> {
    Ok(vsd_masks(
        depth_test,
        camera,
        depth_est,
        depth_gt,
        delta_mm,
        diameter_mm,
    )?
    .errors(taus))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn regions() {
        let a = PixelRegion {
            x0: 2,
            y0: 3,
            width: 4,
            height: 5,
        };
        let b = PixelRegion {
            x0: 10,
            y0: 1,
            width: 1,
            height: 1,
        };
        assert_eq!(
            a.union(&b),
            PixelRegion {
                x0: 2,
                y0: 1,
                width: 9,
                height: 7
            }
        );
        assert_eq!(a.union(&PixelRegion::default()), a);
        assert!(a.contains(5, 7) && !a.contains(6, 7) && !a.contains(1, 3));
        assert!(a.fits(6, 8) && !a.fits(5, 8));
        let m = DepthMap::new(a, (0..20).map(|i| i as f32).collect()).expect("20 depths");
        assert_eq!(m.at(3, 4), 5.0);
        assert_eq!(m.at(0, 0), 0.0);
        assert!(DepthMap::new(a, vec![1.0; 19]).is_err());
        assert!(DepthMap::new(a, vec![f32::NAN; 20]).is_err());
        assert!(DepthMap::new(a, vec![-1.0; 20]).is_err());
    }

    #[test]
    fn projected_region_bounds_the_vertices() {
        let k = Matrix3::new(500.0, 0.0, 320.0, 0.0, 500.0, 240.0, 0.0, 0.0, 1.0);
        let pts = [
            Vector3::new(-10.0, -10.0, 0.0),
            Vector3::new(10.0, 20.0, 0.0),
        ];
        let pose = ModelToCamera::new(Matrix3::identity(), Vector3::new(0.0, 0.0, 1.0));
        // u ∈ [315, 325], v ∈ [235, 250]; margin 1: columns 314..=326, rows 234..=251.
        let r = projected_region(&pts, &pose, &k, 640, 480, 1);
        assert_eq!(
            r,
            PixelRegion {
                x0: 314,
                y0: 234,
                width: 13,
                height: 18
            }
        );
        let behind = ModelToCamera::new(Matrix3::identity(), Vector3::new(0.0, 0.0, -1.0));
        assert_eq!(
            projected_region(&pts, &behind, &k, 640, 480, 1),
            PixelRegion::full(640, 480)
        );
        let aside = ModelToCamera::new(Matrix3::identity(), Vector3::new(5.0, 0.0, 1.0));
        assert!(projected_region(&pts, &aside, &k, 640, 480, 1).is_empty());
    }

    #[test]
    fn sphere_overlap_hand_cases() {
        let a = Vector3::new(0.0, 0.0, 1000.0);
        // Centres 100 mm apart at 1 m, radius 50: 0.1 < 0.05·2 is false (touching).
        assert!(!sphere_projections_overlap(
            50.0,
            &a,
            &Vector3::new(100.0, 0.0, 1000.0)
        ));
        assert!(sphere_projections_overlap(
            50.1,
            &a,
            &Vector3::new(100.0, 0.0, 1000.0)
        ));
        assert!(!sphere_projections_overlap(
            50.0,
            &a,
            &Vector3::new(0.0, 0.0, 0.0)
        ));
    }

    #[test]
    fn bad_inputs_are_errors() {
        let cam = CameraIntrinsics {
            fx: 500.0,
            fy: 500.0,
            cx: 1.5,
            cy: 1.5,
            width: 4,
            height: 4,
        };
        let full = DepthMap::full(4, 4, vec![800.0; 16]).expect("ok");
        let small = DepthMap::full(3, 4, vec![800.0; 12]).expect("ok");
        assert!(vsd_errors(&small, &cam, &full, &full, 15.0, &[0.1], None).is_err());
        let outside = DepthMap::new(
            PixelRegion {
                x0: 3,
                y0: 0,
                width: 2,
                height: 1,
            },
            vec![1.0; 2],
        )
        .expect("ok");
        assert!(vsd_errors(&full, &cam, &outside, &full, 15.0, &[0.1], None).is_err());
        // Nothing rendered at all: union empty → 1.
        let e = vsd_errors(
            &full,
            &cam,
            &DepthMap::empty(),
            &DepthMap::empty(),
            15.0,
            &[0.1, 0.2],
            None,
        );
        assert_eq!(e.expect("ok"), vec![1.0, 1.0]);
    }
}
