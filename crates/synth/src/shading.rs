//! Deferred ambient + Lambert shading of the rasterised pixels.
//!
//! # Maths
//! For a pixel whose front surface is triangle `(i0, i1, i2)` of an instance
//! with pose `(R, t)`, the perspective-correct barycentrics `β` from the
//! rasteriser interpolate the vertex normal and colour,
//! `n = R·Σ βk n_k` (renormalised; the face normal `(x1−x0)×(x2−x0)` when the
//! mesh has no normals) and `c = Σ βk c_k`. The normal is flipped to face the
//! camera (`n·x < 0` for the camera-frame surface point `x`), and the shaded
//! colour is `c · (k_a + k_d · max(0, n·l))` with the unit light direction `l`
//! (camera frame, pointing from the surface toward the light).
//!
//! ```
//! use bipose_synth::shading::Light;
//! use nalgebra::Vector3;
//! let light = Light { direction: Vector3::new(0.0, 0.0, -1.0), ambient: 0.3, diffuse: 0.7 };
//! // A surface facing the camera and the light gets ambient + diffuse.
//! assert!((light.intensity(&Vector3::new(0.0, 0.0, -1.0)) - 1.0).abs() < 1e-12);
//! ```

use bipose_geom::{CameraIntrinsics, ModelToCamera};
use nalgebra::Vector3;

use crate::raster::{FrameBuffer, NO_INSTANCE};
use bipose_data::mesh::Mesh;

/// A directional light with an ambient term.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Light {
    /// Unit direction toward the light, camera frame.
    pub direction: Vector3<f64>,
    /// Ambient intensity `k_a`.
    pub ambient: f64,
    /// Diffuse intensity `k_d`.
    pub diffuse: f64,
}

impl Light {
    /// `k_a + k_d · max(0, n·l)` for a unit normal `n`.
    pub fn intensity(&self, n: &Vector3<f64>) -> f64 {
        self.ambient + self.diffuse * n.dot(&self.direction).max(0.0)
    }
}

/// A mesh placed in the camera frame, as the rasteriser drew it.
#[derive(Debug, Clone, Copy)]
pub struct Placed<'a> {
    /// The mesh (metres).
    pub mesh: &'a Mesh,
    /// Its pose.
    pub pose: ModelToCamera,
    /// Colour used when the mesh has no vertex colours.
    pub fallback_color: Vector3<f64>,
}

/// Per-pixel outputs of shading.
///
/// # Shapes
/// `color [H·W]`, `normal [H·W]` (row-major pixels).
#[derive(Debug, Clone)]
pub struct Shaded {
    /// Linear colour, 0..1 (before noise), per pixel.
    pub color: Vec<[f32; 3]>,
    /// Unit camera-frame normal facing the camera (zero where nothing is drawn).
    pub normal: Vec<[f32; 3]>,
}

/// Shades every pixel of `fb` whose instance id `k ≥ 1` refers to
/// `instances[k − 1]`; other pixels are left black with a zero normal.
///
/// # Shapes
/// `fb` buffers `[H·W]` → `Shaded` buffers `[H·W]`.
pub fn shade(
    fb: &FrameBuffer,
    camera: &CameraIntrinsics,
    instances: &[Placed<'_>],
    light: &Light,
) -> Shaded {
    let n = fb.depth.len();
    let mut out = Shaded {
        color: vec![[0.0; 3]; n],
        normal: vec![[0.0; 3]; n],
    };
    let w = fb.width();
    for idx in 0..n {
        let inst = fb.instance[idx];
        if inst == NO_INSTANCE {
            continue;
        }
        let Some(p) = instances.get(inst as usize - 1) else {
            continue;
        };
        let Some(face) = p.mesh.faces.get(fb.triangle[idx] as usize) else {
            continue;
        };
        let [b1, b2] = fb.bary[idx];
        let (b1, b2) = (b1 as f64, b2 as f64);
        let b0 = 1.0 - b1 - b2;
        let [i0, i1, i2] = [face[0] as usize, face[1] as usize, face[2] as usize];
        let nv = &p.mesh.normals;
        let mut normal_m = if nv.len() == p.mesh.positions.len() {
            nv[i0] * b0 + nv[i1] * b1 + nv[i2] * b2
        } else {
            let x = &p.mesh.positions;
            (x[i1] - x[i0]).cross(&(x[i2] - x[i0]))
        };
        let len = normal_m.norm();
        if len > 1e-15 {
            normal_m /= len;
        }
        let mut normal = p.pose.rotate(&normal_m);
        let (u, v) = ((idx % w) as f64, (idx / w) as f64);
        let x = camera.back_project(u, v, fb.depth[idx] as f64);
        if normal.dot(&x) > 0.0 {
            normal = -normal;
        }
        let albedo = p
            .mesh
            .albedo_at(fb.triangle[idx] as usize, [b0, b1, b2])
            .unwrap_or(p.fallback_color);
        let c = albedo * light.intensity(&normal);
        out.color[idx] = [c.x as f32, c.y as f32, c.z as f32];
        out.normal[idx] = [normal.x as f32, normal.y as f32, normal.z as f32];
    }
    out
}
