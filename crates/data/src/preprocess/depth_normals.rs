//! Depth-map normals at selected pixels only.
//!
//! The same estimator as `bipose_ppf::normals::normals_from_depth` (PCA of
//! the back-projected valid pixels of the `(2r+1)²` window, excluding depth
//! jumps larger than `MAX_DEPTH_JUMP_FRACTION·z`, smallest-eigenvalue
//! eigenvector, oriented toward the camera, fallback: the unit direction to
//! the camera when fewer than 3 neighbours), evaluated only at the N chosen
//! pixels instead of every pixel of the crop: a 200×200 crop would cost
//! 40 000 eigen-decompositions where 1000 suffice. A test checks that both
//! agree.

use bipose_geom::CameraIntrinsics;
use bipose_ppf::normals::MAX_DEPTH_JUMP_FRACTION;
use nalgebra::{Matrix3, SymmetricEigen, Vector3};

/// Normals at `pixels` (flat indices `v·width + u`) of a depth map in metres
/// (0 = invalid), window radius `r` (at least 1).
///
/// # Shapes
/// `depth_m`: `height·width`; result: one unit normal per entry of `pixels`.
pub fn normals_at_pixels(
    depth_m: &[f32],
    width: usize,
    height: usize,
    k: &CameraIntrinsics,
    r: usize,
    pixels: &[u32],
) -> Vec<Vector3<f64>> {
    let r = r.max(1) as i64;
    let depth_at = |u: i64, v: i64| -> Option<f64> {
        if u < 0 || v < 0 || u as usize >= width || v as usize >= height {
            return None;
        }
        let z = *depth_m.get(v as usize * width + u as usize)? as f64;
        (z > 0.0 && z.is_finite()).then_some(z)
    };
    pixels
        .iter()
        .map(|&i| {
            let (u, v) = (
                (i as usize % width.max(1)) as i64,
                (i as usize / width.max(1)) as i64,
            );
            let Some(zc) = depth_at(u, v) else {
                return Vector3::z();
            };
            let p = k.back_project(u as f64, v as f64, zc);
            let to_cam = (-p).try_normalize(0.0).unwrap_or_else(Vector3::z);
            let jump = MAX_DEPTH_JUMP_FRACTION * zc;
            let (mut n, mut s, mut ss) = (0usize, Vector3::zeros(), Matrix3::zeros());
            for dv in -r..=r {
                for du in -r..=r {
                    if let Some(z) = depth_at(u + du, v + dv) {
                        if (z - zc).abs() <= jump {
                            let d = k.back_project((u + du) as f64, (v + dv) as f64, z) - p;
                            n += 1;
                            s += d;
                            ss += d * d.transpose();
                        }
                    }
                }
            }
            if n < 3 {
                return to_cam;
            }
            let m = n as f64;
            let mean = s / m;
            let cov = ss / m - mean * mean.transpose();
            let eig = SymmetricEigen::new(cov);
            let mut j = 0;
            for c in 1..3 {
                if eig.eigenvalues[c] < eig.eigenvalues[j] {
                    j = c;
                }
            }
            let e: Vector3<f64> = eig.eigenvectors.column(j).into_owned();
            match e.try_normalize(0.0) {
                Some(e) if e.iter().all(|x| x.is_finite()) => {
                    if e.dot(&to_cam) < 0.0 {
                        -e
                    } else {
                        e
                    }
                }
                _ => to_cam,
            }
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn agrees_with_the_full_map_estimator() {
        // A bumpy surface z = 0.8 + 0.01·sin(u/7)·cos(v/5) with a hole and an occlusion edge.
        let k = CameraIntrinsics::linemod();
        let (w, h) = (64usize, 48usize);
        let mut d = vec![0.0f32; w * h];
        for v in 0..h {
            for u in 0..w {
                let mut z = 0.8 + 0.01 * ((u as f64) / 7.0).sin() * ((v as f64) / 5.0).cos();
                if u > 40 {
                    z += 0.2;
                }
                if (10..13).contains(&u) && (20..22).contains(&v) {
                    z = 0.0;
                }
                d[v * w + u] = z as f32;
            }
        }
        let full = bipose_ppf::normals::normals_from_depth(&d, w, h, &k, 2);
        let pix: Vec<u32> = (0..(w * h) as u32).step_by(7).collect();
        let ours = normals_at_pixels(&d, w, h, &k, 2, &pix);
        let mut compared = 0;
        for (&i, n) in pix.iter().zip(&ours) {
            if let Some(f) = full[i as usize] {
                assert!((f - n).norm() < 1e-6, "pixel {i}: {n:?} vs {f:?}");
                compared += 1;
            }
        }
        assert!(compared > 300);
    }
}
