//! Surface normals by principal component analysis (PCA).
//!
//! For a point `p` with neighbours `q_1 … q_m` (the point itself included),
//! the covariance `C = (1/m) Σ (q_k − q̄)(q_k − q̄)ᵀ` is formed and the normal is
//! the unit eigenvector of its **smallest** eigenvalue (the direction of least
//! spread). The sign of a PCA eigenvector is arbitrary, so it is fixed toward a
//! viewpoint `v`: the normal is flipped when `n·(v − p) < 0`. Neighbourhoods
//! with fewer than 3 points fall back to the unit direction `(v − p)/‖v − p‖`
//! (or `+z` when `p = v`).
//!
//! Two neighbourhood rules are offered:
//! - [`estimate_normals`]: an unorganised cloud, the hybrid rule of Open3D's
//!   `KDTreeSearchParamHybrid` (BiCo-Net): at most `max_nn` nearest neighbours
//!   within `radius` (default 2 cm, 30).
//! - [`normals_from_depth`]: an organised depth map; the neighbours of a pixel
//!   are the valid pixels of its `(2r+1)²` window, back-projected with K,
//!   excluding depth jumps larger than [`MAX_DEPTH_JUMP_FRACTION`]·z.
//!   The viewpoint is the camera centre (origin).
//!
//! ```
//! use bipose_ppf::normals::{estimate_normals, NormalParams};
//! use nalgebra::Vector3;
//! // A 10×10 grid on the plane z = 1 (1 cm spacing), seen from the origin.
//! let pts: Vec<_> = (0..100).map(|i| Vector3::new((i % 10) as f64 * 0.01, (i / 10) as f64 * 0.01, 1.0)).collect();
//! let n = estimate_normals(&pts, &NormalParams::default(), &Vector3::zeros());
//! assert!((n[55] - Vector3::new(0.0, 0.0, -1.0)).norm() < 1e-9);
//! ```

use bipose_geom::CameraIntrinsics;
use nalgebra::{Matrix3, SymmetricEigen, Vector3};
use rayon::prelude::*;

use crate::grid::RadiusGrid;

/// Neighbourhood parameters of [`estimate_normals`] (Open3D hybrid search).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct NormalParams {
    /// Search radius, metres (BiCo-Net / Open3D: 0.02).
    pub radius: f64,
    /// At most this many nearest neighbours inside the radius (BiCo-Net: 30).
    pub max_nn: usize,
}

impl Default for NormalParams {
    fn default() -> Self {
        Self {
            radius: 0.02,
            max_nn: 30,
        }
    }
}

/// In [`normals_from_depth`], a window pixel whose depth differs from the
/// centre pixel's depth `z` by more than this fraction of `z` is not a
/// neighbour (it is across an occlusion edge).
pub const MAX_DEPTH_JUMP_FRACTION: f64 = 0.05;

/// Accumulates first and second moments of offsets `d = q − p` from a centre
/// point (offsets keep the sums small, avoiding cancellation).
#[derive(Default, Clone, Copy)]
struct Moments {
    n: usize,
    s: Vector3<f64>,
    ss: Matrix3<f64>,
}

impl Moments {
    fn add(&mut self, d: &Vector3<f64>) {
        self.n += 1;
        self.s += d;
        self.ss += d * d.transpose();
    }

    /// Covariance `(1/m) Σ d dᵀ − d̄ d̄ᵀ`.
    fn covariance(&self) -> Matrix3<f64> {
        let m = self.n as f64;
        let mean = self.s / m;
        self.ss / m - mean * mean.transpose()
    }
}

/// Unit direction from `p` toward `viewpoint`, `+z` when they coincide.
fn toward(p: &Vector3<f64>, viewpoint: &Vector3<f64>) -> Vector3<f64> {
    let d = viewpoint - p;
    let len = d.norm();
    if len > 0.0 && len.is_finite() {
        d / len
    } else {
        Vector3::z()
    }
}

/// Smallest-eigenvalue unit eigenvector of `cov`, oriented so `n·to_view ≥ 0`;
/// the fallback `to_view` when fewer than 3 points or a non-finite result.
fn pca_normal(mom: &Moments, to_view: &Vector3<f64>) -> Vector3<f64> {
    if mom.n < 3 {
        return *to_view;
    }
    let cov = mom.covariance();
    if !cov.iter().all(|v| v.is_finite()) {
        return *to_view;
    }
    let eig = SymmetricEigen::new(cov);
    let mut k = 0;
    for j in 1..3 {
        if eig.eigenvalues[j] < eig.eigenvalues[k] {
            k = j;
        }
    }
    let v: Vector3<f64> = eig.eigenvectors.column(k).into_owned();
    let len = v.norm();
    if len <= 0.0 || !len.is_finite() {
        return *to_view;
    }
    let n = v / len;
    if n.dot(to_view) < 0.0 {
        -n
    } else {
        n
    }
}

/// PCA normals of an unorganised cloud over the neighbours within `radius`
/// (at most `max_nn` nearest, the point itself included), smallest-eigenvalue
/// eigenvector, unit, oriented toward `viewpoint` (`n·(viewpoint − p) ≥ 0`);
/// degenerate neighbourhoods (< 3 points) fall back to the direction to the
/// viewpoint. Non-finite points get the fallback `+z` and are nobody's
/// neighbour. `max_nn = 0` means no cap. Parallel over points (rayon).
///
/// # Shapes
/// `points`: n; result: n unit normals, same order.
pub fn estimate_normals(
    points: &[Vector3<f64>],
    params: &NormalParams,
    viewpoint: &Vector3<f64>,
) -> Vec<Vector3<f64>> {
    let grid = RadiusGrid::new(points, params.radius);
    let max_nn = if params.max_nn == 0 {
        usize::MAX
    } else {
        params.max_nn
    };
    points
        .par_iter()
        .map_init(Vec::new, |hits, p| {
            if !p.iter().all(|v| v.is_finite()) {
                return Vector3::z();
            }
            let to_view = toward(p, viewpoint);
            grid.within_into(p, params.radius, hits);
            if hits.len() > max_nn {
                hits.select_nth_unstable_by(max_nn - 1, |a, b| a.1.total_cmp(&b.1));
                hits.truncate(max_nn);
            }
            let mut mom = Moments::default();
            for &(j, _) in hits.iter() {
                mom.add(&(points[j] - p));
            }
            pca_normal(&mom, &to_view)
        })
        .collect()
}

/// Read-only view of an organised depth map with its intrinsics.
struct DepthView<'a> {
    depth: &'a [f32],
    width: usize,
    height: usize,
    k: &'a CameraIntrinsics,
}

impl DepthView<'_> {
    /// Valid depth at column u, row v.
    fn at(&self, u: isize, v: isize) -> Option<f64> {
        if u < 0 || v < 0 || u as usize >= self.width || v as usize >= self.height {
            return None;
        }
        let z = *self.depth.get(v as usize * self.width + u as usize)? as f64;
        (z > 0.0 && z.is_finite()).then_some(z)
    }

    /// PCA normal at pixel (u, v) over its (2r+1)² window; `None` when invalid.
    fn normal(&self, u: isize, v: isize, r: isize) -> Option<Vector3<f64>> {
        let zc = self.at(u, v)?;
        let p = self.k.back_project(u as f64, v as f64, zc);
        let mut mom = Moments::default();
        let jump = MAX_DEPTH_JUMP_FRACTION * zc;
        for dv in -r..=r {
            for du in -r..=r {
                if let Some(z) = self.at(u + du, v + dv) {
                    if (z - zc).abs() <= jump {
                        let q = self.k.back_project((u + du) as f64, (v + dv) as f64, z);
                        mom.add(&(q - p));
                    }
                }
            }
        }
        Some(pca_normal(&mom, &toward(&p, &Vector3::zeros())))
    }
}

/// Normals of an organised depth map (metres, 0 or non-finite = invalid) by
/// PCA over the valid back-projected pixels of the `(2r+1)²` window around each
/// pixel (`r = window_radius`, at least 1 is used), skipping depth jumps larger
/// than [`MAX_DEPTH_JUMP_FRACTION`]·z, oriented toward the camera (origin).
/// Pixel (u, v) is column u, row v, back-projected by
/// [`CameraIntrinsics::back_project`]. A `depth_m` shorter than
/// `width·height` reads as invalid beyond its end. Parallel over rows.
///
/// Cost grows with (2r+1)²; when only a few pixels are needed (the sampled
/// scene points) use [`normals_at_pixels`]. On real YCB-Video depth, r ≈ 6
/// (≈ 1.3 cm at 1 m) was needed to get below 5° of noise (see `tests/real_depth.rs`).
///
/// # Shapes
/// `depth_m`: height·width row-major; result: height·width row-major,
/// `None` at invalid pixels, `Some(unit normal)` (camera frame) elsewhere.
pub fn normals_from_depth(
    depth_m: &[f32],
    width: usize,
    height: usize,
    k: &CameraIntrinsics,
    window_radius: usize,
) -> Vec<Option<Vector3<f64>>> {
    let r = window_radius.max(1) as isize;
    let view = DepthView {
        depth: depth_m,
        width,
        height,
        k,
    };
    let mut out = vec![None; width * height];
    if width == 0 {
        return out;
    }
    out.par_chunks_mut(width).enumerate().for_each(|(v, row)| {
        for (u, slot) in row.iter_mut().enumerate() {
            *slot = view.normal(u as isize, v as isize, r);
        }
    });
    out
}

/// [`normals_from_depth`] at the listed pixels only (flat row-major indices
/// `v·width + u`), e.g. the pixels of the sampled scene points. Indices
/// outside the image give `None`. Parallel over pixels.
///
/// # Shapes
/// `depth_m`: height·width; `pixels`: P indices; result: P entries, same order.
pub fn normals_at_pixels(
    depth_m: &[f32],
    width: usize,
    height: usize,
    k: &CameraIntrinsics,
    window_radius: usize,
    pixels: &[usize],
) -> Vec<Option<Vector3<f64>>> {
    let r = window_radius.max(1) as isize;
    let view = DepthView {
        depth: depth_m,
        width,
        height,
        k,
    };
    pixels
        .par_iter()
        .map(|&i| {
            if width == 0 || i >= width * height {
                return None;
            }
            view.normal((i % width) as isize, (i / width) as isize, r)
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    use bipose_testkit::Rng;

    #[test]
    fn plane_normals_face_viewpoint() {
        let mut rng = bipose_testkit::rng(7);
        // Random points on the tilted plane n·x = 0.5 with n = (1,1,1)/√3.
        let n = Vector3::new(1.0, 1.0, 1.0).normalize();
        let (a, b) = (
            Vector3::new(1.0, -1.0, 0.0).normalize(),
            Vector3::new(1.0, 1.0, -2.0).normalize(),
        );
        let pts: Vec<_> = (0..800)
            .map(|_| n * 0.5 + a * (rng.random::<f64>() * 0.2) + b * (rng.random::<f64>() * 0.2))
            .collect();
        for (view, want) in [(Vector3::zeros(), -n), (n * 2.0, n)] {
            let nr = estimate_normals(&pts, &NormalParams::default(), &view);
            for (p, m) in pts.iter().zip(&nr) {
                assert!((m - want).norm() < 1e-6, "normal {m:?} at {p:?}");
                assert!(m.dot(&(view - p)) >= 0.0);
            }
        }
    }

    #[test]
    fn sphere_normals_radial_and_oriented() {
        let rad = 0.1;
        let (pts, _) = bipose_testkit::sphere_surface(&mut bipose_testkit::rng(11), 3000, rad);
        // Viewpoint at the centre: normals point inward.
        let nr = estimate_normals(&pts, &NormalParams::default(), &Vector3::zeros());
        let mut worst: f64 = 1.0;
        let mut mean = 0.0;
        for (p, m) in pts.iter().zip(&nr) {
            assert!((m.norm() - 1.0).abs() < 1e-9);
            let c = m.dot(&(-p / rad));
            worst = worst.min(c);
            mean += c / pts.len() as f64;
        }
        // PCA over ~30 random points of a 2 cm cap on a 10 cm sphere: a few degrees
        // of tilt at worst (one-sided neighbourhoods), well under 1° on average.
        assert!(worst > 0.99, "worst cosine {worst}");
        assert!(mean > 0.9998, "mean cosine {mean}");
    }

    #[test]
    fn degenerate_neighbourhoods_fall_back() {
        let pts = vec![
            Vector3::new(0.0, 0.0, 1.0),
            Vector3::new(0.005, 0.0, 1.0),
            Vector3::new(1.0, 0.0, 1.0),
        ];
        let view = Vector3::new(0.0, 0.0, 0.0);
        let nr = estimate_normals(&pts, &NormalParams::default(), &view);
        for (p, m) in pts.iter().zip(&nr) {
            assert!((m - (view - p).normalize()).norm() < 1e-12);
        }
    }

    #[test]
    fn max_nn_caps_neighbourhood() {
        // A dense plane patch plus one far off-plane point inside the radius:
        // with max_nn small the outlier is not among the nearest, so it cannot tilt the normal.
        let mut pts: Vec<_> = (0..25)
            .map(|i| Vector3::new((i % 5) as f64 * 0.001, (i / 5) as f64 * 0.001, 0.5))
            .collect();
        pts.push(Vector3::new(0.002, 0.002, 0.515));
        let capped = estimate_normals(
            &pts,
            &NormalParams {
                radius: 0.02,
                max_nn: 10,
            },
            &Vector3::zeros(),
        );
        assert!((capped[12] - Vector3::new(0.0, 0.0, -1.0)).norm() < 1e-9);
        let uncapped = estimate_normals(
            &pts,
            &NormalParams {
                radius: 0.02,
                max_nn: 0,
            },
            &Vector3::zeros(),
        );
        assert!((uncapped[12] - Vector3::new(0.0, 0.0, -1.0)).norm() > 1e-3);
    }

    #[test]
    fn depth_plane_normals() {
        // Plane through (0,0,0.8) with unit normal m; depth along each pixel ray.
        let k = CameraIntrinsics {
            fx: 500.0,
            fy: 500.0,
            cx: 31.5,
            cy: 23.5,
            width: 64,
            height: 48,
        };
        let m = Vector3::new(0.2, -0.1, -1.0).normalize();
        let p0 = Vector3::new(0.0, 0.0, 0.8);
        let (w, h) = (64usize, 48usize);
        let mut depth = vec![0f32; w * h];
        for v in 0..h {
            for u in 0..w {
                let ray = k.back_project(u as f64, v as f64, 1.0);
                depth[v * w + u] = (m.dot(&p0) / m.dot(&ray)) as f32;
            }
        }
        depth[5 * w + 5] = 0.0;
        let nr = normals_from_depth(&depth, w, h, &k, 2);
        assert!(nr[5 * w + 5].is_none());
        let mut count = 0;
        for (i, n) in nr.iter().enumerate() {
            if let Some(n) = n {
                // f32 depth quantisation limits the accuracy to ~1e-4.
                assert!((n - m).norm() < 2e-3, "pixel {i}: {n:?}");
                count += 1;
            }
        }
        assert_eq!(count, w * h - 1);
    }

    #[test]
    fn depth_edges_and_short_input() {
        let k = CameraIntrinsics {
            fx: 500.0,
            fy: 500.0,
            cx: 4.5,
            cy: 4.5,
            width: 10,
            height: 10,
        };
        // Left half at 0.5 m, right half at 1.0 m: a step. Normals on both sides face the camera.
        let mut depth = vec![0f32; 100];
        for v in 0..10 {
            for u in 0..10 {
                depth[v * 10 + u] = if u < 5 { 0.5 } else { 1.0 };
            }
        }
        let nr = normals_from_depth(&depth, 10, 10, &k, 1);
        for v in 1..9 {
            for u in 1..9 {
                let p = k.back_project(u as f64, v as f64, depth[v * 10 + u] as f64);
                let n = nr[v * 10 + u].unwrap();
                assert!(n.dot(&-p) > 0.0);
                // Edge pixels only see their own side: still (0,0,-1).
                assert!(
                    (n - Vector3::new(0.0, 0.0, -1.0)).norm() < 1e-6,
                    "({u},{v}) {n:?}"
                );
            }
        }
        let short = normals_from_depth(&depth[..50], 10, 10, &k, 1);
        assert_eq!(short.len(), 100);
        assert!(short[60].is_none() && short[40].is_some());
        // The per-pixel form agrees with the full map and rejects out-of-range indices.
        let at = normals_at_pixels(&depth, 10, 10, &k, 1, &[44, 0, 99, 100, 5000]);
        assert_eq!(at[0], nr[44]);
        assert_eq!(at[1], nr[0]);
        assert_eq!(at[2], nr[99]);
        assert!(at[3].is_none() && at[4].is_none());
    }
}
