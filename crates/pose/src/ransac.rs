//! Normal-free candidates of one matching branch from point correspondences `src` (model frame)
//! ↔ `dst` (camera frame): the Kabsch pose over all correspondences, and Kabsch poses of seeded
//! random triplets ranked by the mean correspondence residual ([`ScoringSet`]), plus a Kabsch
//! refit on the inliers of the best triplet pose.
//!
//! Beside the Drost pair candidates ([`crate::candidates`]), which depend on predicted normals,
//! these need only the points.

use bipose_geom::ModelToCamera;
use nalgebra::Vector3;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rayon::prelude::*;

use crate::error::PoseError;
use crate::kabsch::kabsch;
use crate::scoring::{ranking, ScoringSet};

/// Parameters of [`kabsch_candidates`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TripletParams {
    /// Add the Kabsch pose over all correspondences.
    pub kabsch_all: bool,
    /// Random triplets T (0 = none).
    pub triplets: usize,
    /// Share of the triplet poses kept, best first (at least one is kept).
    pub keep_fraction: f64,
    /// Inlier distance of the refit (metres): `‖Rᵀ(dst_k − t) − src_k‖ < inlier`.
    pub inlier: f64,
    /// Seed of the triplets.
    pub seed: u64,
}

/// The candidates: the all-points Kabsch pose (`kabsch_all`), then (with `triplets = T > 0`) the
/// best `max(1, ⌊keep_fraction·T⌋)` of T seeded random-triplet Kabsch poses by the mean residual
/// `(1/N) Σ ‖Rᵀ(dst_k − t) − src_k‖` (ties by triplet order), and the Kabsch refit on the inliers
/// of the best triplet pose (at least 3). Degenerate triplets are skipped; fewer than 3
/// correspondences, or `src` and `dst` of different lengths, give no candidates.
///
/// # Shapes
/// `src`, `dst`: N points each.
///
/// # Errors
/// [`PoseError::NonFinite`] for a non-finite correspondence (from the scoring set).
pub fn kabsch_candidates(
    src: &[Vector3<f64>],
    dst: &[Vector3<f64>],
    p: &TripletParams,
) -> Result<Vec<ModelToCamera>, PoseError> {
    let n = src.len();
    let mut out = Vec::new();
    if n < 3 || dst.len() != n {
        return Ok(out);
    }
    if p.kabsch_all {
        if let Ok(k) = kabsch(src, dst, None) {
            out.push(k);
        }
    }
    let t = p.triplets;
    if t == 0 {
        return Ok(out);
    }
    let mut rng = ChaCha8Rng::seed_from_u64(p.seed);
    let triplets: Vec<[usize; 3]> = (0..t)
        .map(|_| {
            let a = rng.random_range(0..n);
            let b = (a + rng.random_range(1..n)) % n;
            let mut c = rng.random_range(0..n);
            while c == a || c == b {
                c = (c + 1) % n;
            }
            [a, b, c]
        })
        .collect();
    let poses: Vec<ModelToCamera> = triplets
        .par_iter()
        .filter_map(|tr| {
            let s: Vec<_> = tr.iter().map(|&i| src[i]).collect();
            let d: Vec<_> = tr.iter().map(|&i| dst[i]).collect();
            kabsch(&s, &d, None).ok().filter(|p| p.is_finite())
        })
        .collect();
    if poses.is_empty() {
        return Ok(out);
    }
    let set = ScoringSet::new(dst, src)?;
    let order = ranking(&set.residuals(&poses));
    let keep = ((p.keep_fraction * poses.len() as f64).floor() as usize).max(1);
    out.extend(order.iter().take(keep).map(|&k| poses[k]));
    let best = poses[order[0]];
    let rt = best.cam_r_model.transpose();
    let idx: Vec<usize> = (0..n)
        .filter(|&k| (rt * (dst[k] - best.cam_t_model) - src[k]).norm() < p.inlier)
        .collect();
    if idx.len() >= 3 {
        let s: Vec<_> = idx.iter().map(|&i| src[i]).collect();
        let d: Vec<_> = idx.iter().map(|&i| dst[i]).collect();
        if let Ok(k) = kabsch(&s, &d, None) {
            out.push(k);
        }
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;
    use bipose_geom::rotation::rotation_error_deg;
    use nalgebra::Rotation3;

    fn cloud(n: usize) -> Vec<Vector3<f64>> {
        (0..n)
            .map(|k| {
                let a = k as f64 * 0.37;
                Vector3::new(
                    0.05 * a.cos(),
                    0.03 * (1.3 * a).sin(),
                    0.02 * (0.7 * a).cos() + 0.001 * k as f64,
                )
            })
            .collect()
    }

    #[test]
    fn kabsch_candidates_recover_the_pose_despite_outliers() {
        let src = cloud(60);
        let p = ModelToCamera::new(
            *Rotation3::from_euler_angles(0.3, -0.8, 1.9).matrix(),
            Vector3::new(0.01, -0.02, 0.03),
        );
        let mut dst: Vec<_> = src
            .iter()
            .map(|s| p.cam_r_model * s + p.cam_t_model)
            .collect();
        for k in (0..60).step_by(4) {
            dst[k] += Vector3::new(0.08, -0.05, 0.1); // a quarter are wrong
        }
        let mut tp = TripletParams {
            kabsch_all: true,
            triplets: 200,
            keep_fraction: 0.2,
            inlier: 0.005,
            seed: 7,
        };
        let c = kabsch_candidates(&src, &dst, &tp).unwrap();
        // all-points (biased by outliers), ⌊0.2·200⌋ triplets, the refit.
        assert_eq!(c.len(), 1 + 40 + 1);
        let refit = c.last().unwrap();
        assert!(rotation_error_deg(&refit.cam_r_model, &p.cam_r_model) < 1e-6);
        assert!((refit.cam_t_model - p.cam_t_model).norm() < 1e-9);
        // Deterministic in the seed.
        assert_eq!(c, kabsch_candidates(&src, &dst, &tp).unwrap());
        tp.kabsch_all = false;
        tp.triplets = 0;
        assert!(kabsch_candidates(&src, &dst, &tp).unwrap().is_empty());
        // Too few or mismatched correspondences: no candidates, no error.
        tp.triplets = 10;
        assert!(kabsch_candidates(&src[..2], &dst[..2], &tp)
            .unwrap()
            .is_empty());
        assert!(kabsch_candidates(&src, &dst[..59], &tp).unwrap().is_empty());
    }
}
