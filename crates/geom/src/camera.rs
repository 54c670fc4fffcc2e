//! Pinhole camera intrinsics (OpenCV convention, z forward).
//!
//! Projection: `u = fx·x/z + cx`, `v = fy·y/z + cy`; back-projection of pixel
//! (u, v) with depth z: `x = (u − cx)·z/fx`, `y = (v − cy)·z/fy`.
//! Pixel centres are at integer coordinates, as in BOP and DenseFusion.

use nalgebra::{Matrix3, Vector2, Vector3};
use serde::{Deserialize, Serialize};

/// Pinhole intrinsics and image size.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct CameraIntrinsics {
    /// Focal length in x, pixels.
    pub fx: f64,
    /// Focal length in y, pixels.
    pub fy: f64,
    /// Principal point x, pixels.
    pub cx: f64,
    /// Principal point y, pixels.
    pub cy: f64,
    /// Image width, pixels.
    pub width: u32,
    /// Image height, pixels.
    pub height: u32,
}

impl CameraIntrinsics {
    /// The LineMOD / LM-O camera (BOP `lm`, `lmo`), 640×480.
    pub fn linemod() -> Self {
        Self {
            fx: 572.4114,
            fy: 573.57043,
            cx: 325.2611,
            cy: 242.04899,
            width: 640,
            height: 480,
        }
    }

    /// The YCB-Video camera of videos < 60 and data_syn (BOP `ycbv` "uw"), 640×480.
    pub fn ycbv_uw() -> Self {
        Self {
            fx: 1066.778,
            fy: 1067.487,
            cx: 312.9869,
            cy: 241.3109,
            width: 640,
            height: 480,
        }
    }

    /// The YCB-Video camera of videos ≥ 60, 640×480.
    pub fn ycbv_cmu() -> Self {
        Self {
            fx: 1077.836,
            fy: 1078.189,
            cx: 323.7872,
            cy: 279.6921,
            width: 640,
            height: 480,
        }
    }

    /// From a row-major 3×3 K (BOP `cam_K`) and an image size.
    pub fn from_k_row_major(k: &[f64; 9], width: u32, height: u32) -> Self {
        Self {
            fx: k[0],
            fy: k[4],
            cx: k[2],
            cy: k[5],
            width,
            height,
        }
    }

    /// The 3×3 matrix K.
    pub fn k(&self) -> Matrix3<f64> {
        Matrix3::new(self.fx, 0.0, self.cx, 0.0, self.fy, self.cy, 0.0, 0.0, 1.0)
    }

    /// Projects a camera-frame point to pixel coordinates; `None` when z ≤ 0.
    pub fn project(&self, x_cam: &Vector3<f64>) -> Option<Vector2<f64>> {
        if x_cam.z <= 0.0 {
            return None;
        }
        Some(Vector2::new(
            self.fx * x_cam.x / x_cam.z + self.cx,
            self.fy * x_cam.y / x_cam.z + self.cy,
        ))
    }

    /// Back-projects pixel (u, v) at depth `z` (same unit as the result).
    pub fn back_project(&self, u: f64, v: f64, z: f64) -> Vector3<f64> {
        Vector3::new((u - self.cx) * z / self.fx, (v - self.cy) * z / self.fy, z)
    }

    /// True when pixel coordinates fall inside the image.
    pub fn contains(&self, uv: &Vector2<f64>) -> bool {
        uv.x >= 0.0 && uv.y >= 0.0 && uv.x < self.width as f64 && uv.y < self.height as f64
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn project_back_project_round_trip() {
        let k = CameraIntrinsics::linemod();
        let x = Vector3::new(0.05, -0.03, 0.8);
        let uv = k.project(&x).expect("in front of the camera");
        let back = k.back_project(uv.x, uv.y, x.z);
        assert!((back - x).norm() < 1e-12);
        assert!(k.project(&Vector3::new(0.0, 0.0, -1.0)).is_none());
    }
}
