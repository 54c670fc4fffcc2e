//! The depth renders of the BOP19 VSD error: [`MeshDepthRenderer`], this crate's CPU z-buffer
//! ([`rasterize_depth_region`]) behind `bipose-metrics`' [`DepthRenderer`] trait, the one entry
//! point through which [`bipose_metrics::bop19::evaluate()`] renders.
//!
//! It renders the evaluation meshes of a [`Bop19Data`] (the `models_eval/` PLYs, bop_toolkit's
//! `model_type = "eval"`; `models/` for a dataset without `models_eval/`, see
//! [`bipose_metrics::bop19::dataset::eval_models_dir`]) in millimetres, and only the requested
//! pixel region (the projected bounding box + margin), so a VSD render costs the object's
//! pixels, not the image's. Pixel `(x, y)` is sampled at `(x + ½, y + ½)`
//! ([`PixelCentre::HalfInteger`]), OpenGL's convention, which bop_toolkit's renderer uses:
//! with it AR_VSD equals the toolkit's.
//!
//! ```
//! use bipose_geom::{CameraIntrinsics, ModelToCamera};
//! use bipose_metrics::bop19::{DepthRenderer, PixelRegion};
//! use bipose_synth::vsd::MeshDepthRenderer;
//! use bipose_data::Mesh;
//! use nalgebra::{Matrix3, Vector3};
//! // A 100 mm square facing the camera, half a metre away.
//! let square = Mesh {
//!     positions: vec![Vector3::new(-50.0, -50.0, 0.0), Vector3::new(50.0, -50.0, 0.0),
//!                     Vector3::new(50.0, 50.0, 0.0), Vector3::new(-50.0, 50.0, 0.0)],
//!     faces: vec![[0, 1, 2], [0, 2, 3]],
//!     ..Default::default()
//! };
//! let r = MeshDepthRenderer::from_meshes([(1, square)].into());
//! let cam = CameraIntrinsics { fx: 500.0, fy: 500.0, cx: 80.3, cy: 60.3, width: 160, height: 120 };
//! let pose = ModelToCamera::new(Matrix3::identity(), Vector3::new(0.0, 0.0, 0.5));
//! let d = r.render_depth(1, &pose, &cam, PixelRegion::full(160, 120)).unwrap();
//! assert!((d.at(80, 60) - 500.0).abs() < 1e-3);
//! ```

use bipose_data::Mesh;
use bipose_geom::{CameraIntrinsics, ModelToCamera};
use bipose_metrics::bop19::{Bop19Data, DepthMap, DepthRenderer, PixelRegion, RenderError};
use std::collections::BTreeMap;

use crate::raster::{rasterize_depth_region, PixelCentre};

/// Near plane of the VSD renders, mm: triangles with a vertex closer are culled (BOP test
/// poses are hundreds of mm away).
pub const NEAR_MM: f64 = 1.0;

/// Renders the depth (mm) of one evaluation mesh alone (see the module doc).
#[derive(Debug, Clone, Default)]
pub struct MeshDepthRenderer {
    /// The meshes by object id, positions in mm.
    meshes: BTreeMap<u32, Mesh>,
}

impl MeshDepthRenderer {
    /// The evaluation meshes of `data` ([`bipose_metrics::bop19::EvalObject::points_mm`] and
    /// `faces`, as `bipose-data` read them).
    pub fn new(data: &Bop19Data) -> Self {
        Self::from_meshes(
            data.objects
                .iter()
                .map(|(&id, o)| {
                    let mesh = Mesh {
                        positions: o.points_mm.clone(),
                        faces: o.faces.clone(),
                        ..Mesh::default()
                    };
                    (id, mesh)
                })
                .collect(),
        )
    }

    /// A renderer over `meshes` (positions in mm) by object id.
    pub fn from_meshes(meshes: BTreeMap<u32, Mesh>) -> Self {
        Self { meshes }
    }
}

impl DepthRenderer for MeshDepthRenderer {
    fn render_depth(
        &self,
        obj_id: u32,
        pose: &ModelToCamera,
        camera: &CameraIntrinsics,
        region: PixelRegion,
    ) -> Result<DepthMap, RenderError> {
        let mesh = self
            .meshes
            .get(&obj_id)
            .ok_or_else(|| format!("object {obj_id}: no evaluation mesh was loaded"))?;
        if !region.fits(camera.width, camera.height) {
            return Err(format!(
                "region {region:?} is not inside the {}×{} image",
                camera.width, camera.height
            )
            .into());
        }
        // The rasteriser works in the unit of the mesh and the pose translation: the mesh is
        // in mm, so the translation (m) goes to mm as well.
        let pose_mm = ModelToCamera::new(pose.cam_r_model, pose.cam_t_model * 1000.0);
        let depth = rasterize_depth_region(
            camera,
            mesh,
            &pose_mm,
            (
                region.x0 as usize,
                region.y0 as usize,
                region.width as usize,
                region.height as usize,
            ),
            NEAR_MM,
            PixelCentre::HalfInteger,
        );
        Ok(DepthMap::new(region, depth)?)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::{Matrix3, Vector3};

    /// A 40 mm cube (12 triangles) centred at the origin.
    fn cube() -> Mesh {
        let mut b = crate::primitives::MeshBuilder::new();
        b.add_box(
            &nalgebra::Matrix3::identity(),
            &Vector3::zeros(),
            &Vector3::repeat(20.0),
            &[Vector3::repeat(0.5); 6],
            1,
        );
        b.finish()
    }

    fn camera() -> CameraIntrinsics {
        CameraIntrinsics {
            fx: 500.0,
            fy: 500.0,
            cx: 80.3,
            cy: 60.3,
            width: 160,
            height: 120,
        }
    }

    /// Pins bop_toolkit's half-integer pixel centres: the cube's front face covers exactly
    /// the pixels whose centre `i + ½` falls inside its projection.
    #[test]
    fn renders_the_front_face_in_mm_inside_the_region_at_half_pixel_centres() {
        let r = MeshDepthRenderer::from_meshes(BTreeMap::from([(1, cube())]));
        let pose = ModelToCamera::new(Matrix3::identity(), Vector3::new(0.0, 0.0, 0.5));
        let region = PixelRegion {
            x0: 50,
            y0: 30,
            width: 60,
            height: 60,
        };
        let d = r
            .render_depth(1, &pose, &camera(), region)
            .expect("renders");
        assert_eq!(d.region, region);
        // The front face z = 500 − 20 mm covers |x − 80.3| ≤ 500·20/480 ≈ 20.8 px. Pixel i is
        // sampled at its centre i + ½ (bop_toolkit's OpenGL convention): columns 59..=100
        // (i + ½ ∈ [59.47, 101.13]), rows likewise; integer centres would give 60..=101. The
        // side faces are seen from inside their planes (hidden).
        assert!((d.at(80, 60) - 480.0).abs() < 1e-3, "{}", d.at(80, 60));
        assert_eq!(d.at(58, 60), 0.0);
        assert!(d.at(59, 60) > 0.0);
        assert!(d.at(100, 60) > 0.0);
        assert_eq!(d.at(101, 60), 0.0);
        assert_eq!(d.at(10, 10), 0.0, "outside the region");
        let covered = d.depth_mm.iter().filter(|&&z| z > 0.0).count();
        assert_eq!(covered, 42 * 42);
        assert!(r.render_depth(2, &pose, &camera(), region).is_err());
        let outside = PixelRegion {
            x0: 150,
            y0: 0,
            width: 20,
            height: 1,
        };
        assert!(r.render_depth(1, &pose, &camera(), outside).is_err());
    }
}
