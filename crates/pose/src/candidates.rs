//! Pose candidates from oriented correspondences (BiCo-Net matching branches).
//!
//! Given parallel arrays of oriented "scene" points `s_k` and their
//! "canonical" (model-frame) correspondences `c_k`:
//!
//! 1. two **independent** farthest-point-sampling runs of `num_fps` indices
//!    each (different first indices), r-set and i-set;
//! 2. every pair `(r, i)` with `r ≠ i` gives the Drost pose
//!    `T = T_{s_r→g}⁻¹ · R_x(α_m − α_s) · T_{c_r→g}` ([`bipose_ppf::pair_pose()`]);
//! 3. each candidate is scored by the mean residual over **all** N
//!    correspondences, `(1/N) Σ ‖Rᵀ(s_k − t) − c_k‖` ([`crate::scoring`]);
//! 4. the best `⌊keep_fraction · num_pairs⌋` (at least one) are kept,
//!    ascending by residual.
//!
//! Scene→model branch: scene = observed points, canonical = predicted model
//! coordinates. Model→scene branch: scene = predicted camera coordinates,
//! canonical = CAD points.
//!
//! ```
//! use bipose_pose::candidates::{correspondence_candidates, CandidateParams};
//! use bipose_ppf::OrientedPoint;
//! use nalgebra::Vector3;
//! // A small cloud on a paraboloid, shifted by t: candidates recover t.
//! let canon: Vec<OrientedPoint> = (0..64)
//!     .map(|k| {
//!         let (u, v) = ((k % 8) as f64 * 0.01, (k / 8) as f64 * 0.01);
//!         OrientedPoint::new(Vector3::new(u, v, 3.0 * (u * u + v * v)), Vector3::new(-6.0 * u, -6.0 * v, 1.0).normalize())
//!     })
//!     .collect();
//! let t = Vector3::new(0.0, 0.1, 0.7);
//! let scene: Vec<OrientedPoint> = canon.iter().map(|c| OrientedPoint::new(c.p + t, c.n)).collect();
//! let p = CandidateParams { num_fps: 10, ..Default::default() };
//! let out = correspondence_candidates(&scene, &canon, &p).unwrap();
//! assert!((out.candidates[0].pose.cam_t_model - t).norm() < 1e-6);
//! ```

use bipose_geom::ModelToCamera;
use bipose_ppf::{farthest_point_sampling, pair_pose, OrientedPoint};
use nalgebra::Vector3;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rayon::prelude::*;

use crate::error::PoseError;
use crate::scoring::ScoringSet;

/// Which side of the correspondences the FPS runs sample.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum FpsSource {
    /// FPS on the "scene" positions (scene→model branch: the observed cloud).
    #[default]
    Scene,
    /// FPS on the "canonical" positions (model→scene branch: the CAD points, as BiCo-Net does).
    Canonical,
}

/// Parameters of [`correspondence_candidates`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CandidateParams {
    /// Points per FPS run (BiCo-Net: 100); clamped to N.
    pub num_fps: usize,
    /// Fraction of the pairs kept after scoring (BiCo-Net: 0.1).
    pub keep_fraction: f64,
    /// Seed of the two random first indices (used when `first_indices` is `None`).
    pub seed: u64,
    /// Explicit first indices of the two FPS runs; `None` draws them from `seed`.
    pub first_indices: Option<[usize; 2]>,
    /// Which positions the FPS runs sample.
    pub fps_source: FpsSource,
}

impl Default for CandidateParams {
    fn default() -> Self {
        Self {
            num_fps: 100,
            keep_fraction: 0.1,
            seed: 0,
            first_indices: None,
            fps_source: FpsSource::Scene,
        }
    }
}

/// A candidate pose with its mean residual (metres).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ScoredPose {
    /// The model → scene pose.
    pub pose: ModelToCamera,
    /// Mean correspondence residual, metres (`+∞` for a non-finite pose).
    pub residual: f64,
}

/// Result of [`correspondence_candidates`].
#[derive(Debug, Clone, PartialEq)]
pub struct CandidateOutcome {
    /// The kept candidates, ascending by residual.
    pub candidates: Vec<ScoredPose>,
    /// Number of pairs (r ≠ i) that were scored.
    pub num_pairs: usize,
    /// The first indices the two FPS runs started from.
    pub first_indices: [usize; 2],
}

fn check_lengths(scene: &[OrientedPoint], canonical: &[OrientedPoint]) -> Result<(), PoseError> {
    if scene.len() != canonical.len() {
        return Err(PoseError::LengthMismatch {
            what: "candidates: canonical vs scene",
            expected: scene.len(),
            got: canonical.len(),
        });
    }
    if scene.len() < 2 {
        return Err(PoseError::TooFew {
            what: "candidates: correspondences",
            needed: 2,
            got: scene.len(),
        });
    }
    Ok(())
}

/// Candidates from two FPS runs over the correspondences, scored and filtered.
///
/// # Shapes
/// `scene`, `canonical`: N oriented points each (parallel arrays); result: the
/// best `max(1, ⌊keep_fraction·num_pairs⌋)` of ≈ `num_fps²` candidates.
///
/// # Errors
/// [`PoseError::LengthMismatch`], [`PoseError::TooFew`] (N < 2),
/// [`PoseError::NonFinite`] and FPS errors.
pub fn correspondence_candidates(
    scene: &[OrientedPoint],
    canonical: &[OrientedPoint],
    p: &CandidateParams,
) -> Result<CandidateOutcome, PoseError> {
    check_lengths(scene, canonical)?;
    let n = scene.len();
    let first = match p.first_indices {
        Some(f) => f,
        None => {
            let mut rng = ChaCha8Rng::seed_from_u64(p.seed);
            let a = rng.random_range(0..n);
            // A different start for the second run: an offset in 1..n.
            let b = (a + rng.random_range(1..n)) % n;
            [a, b]
        }
    };
    let src: Vec<Vector3<f64>> = match p.fps_source {
        FpsSource::Scene => scene.iter().map(|o| o.p).collect(),
        FpsSource::Canonical => canonical.iter().map(|o| o.p).collect(),
    };
    if let Some(index) = src.iter().position(|v| !v.iter().all(|c| c.is_finite())) {
        return Err(PoseError::NonFinite {
            what: "candidates: FPS position",
            index,
        });
    }
    let k = p.num_fps.min(n);
    let r_idx = farthest_point_sampling(&src, k, first[0])?;
    let i_idx = farthest_point_sampling(&src, k, first[1])?;
    let mut out = candidates_from_indices(scene, canonical, &r_idx, &i_idx, p.keep_fraction)?;
    out.first_indices = first;
    Ok(out)
}

/// Candidates from given index sets (all pairs `(r, i)`, `r ∈ r_idx`,
/// `i ∈ i_idx`, `r ≠ i`), scored against all N correspondences and filtered.
///
/// # Shapes
/// `scene`, `canonical`: N; `r_idx`, `i_idx`: indices < N; result as
/// [`correspondence_candidates`] (`first_indices` holds the first entries of
/// the two index sets, 0 when empty).
///
/// # Errors
/// As [`correspondence_candidates`]; [`PoseError::TooFew`] when no pair is
/// left; [`PoseError::LengthMismatch`] for an index ≥ N (reported as the index).
pub fn candidates_from_indices(
    scene: &[OrientedPoint],
    canonical: &[OrientedPoint],
    r_idx: &[usize],
    i_idx: &[usize],
    keep_fraction: f64,
) -> Result<CandidateOutcome, PoseError> {
    check_lengths(scene, canonical)?;
    let n = scene.len();
    if let Some(&bad) = r_idx.iter().chain(i_idx).find(|&&i| i >= n) {
        return Err(PoseError::LengthMismatch {
            what: "candidates: pair index out of range",
            expected: n,
            got: bad,
        });
    }
    let xs: Vec<Vector3<f64>> = scene.iter().map(|o| o.p).collect();
    let cs: Vec<Vector3<f64>> = canonical.iter().map(|o| o.p).collect();
    let set = ScoringSet::new(&xs, &cs)?;
    let pairs: Vec<(usize, usize)> = r_idx
        .iter()
        .flat_map(|&r| i_idx.iter().filter(move |&&i| i != r).map(move |&i| (r, i)))
        .collect();
    if pairs.is_empty() {
        return Err(PoseError::TooFew {
            what: "candidates: pairs with r != i",
            needed: 1,
            got: 0,
        });
    }
    let poses: Vec<ModelToCamera> = pairs
        .par_iter()
        .map(|&(r, i)| pair_pose(&scene[r], &scene[i], &canonical[r], &canonical[i]))
        .collect();
    let residuals = set.residuals(&poses);
    let mut scored: Vec<ScoredPose> = poses
        .into_iter()
        .zip(residuals)
        .map(|(pose, r)| ScoredPose {
            pose,
            residual: if r.is_nan() { f64::INFINITY } else { r },
        })
        .collect();
    let keep = keep_count(scored.len(), keep_fraction);
    if keep < scored.len() {
        scored.select_nth_unstable_by(keep - 1, |a, b| a.residual.total_cmp(&b.residual));
        scored.truncate(keep);
    }
    scored.sort_by(|a, b| a.residual.total_cmp(&b.residual));
    Ok(CandidateOutcome {
        candidates: scored,
        num_pairs: pairs.len(),
        first_indices: [
            r_idx.first().copied().unwrap_or(0),
            i_idx.first().copied().unwrap_or(0),
        ],
    })
}

/// `max(1, ⌊fraction·total⌋)`, capped at `total`; a non-finite or negative
/// fraction keeps one.
fn keep_count(total: usize, fraction: f64) -> usize {
    let f = if fraction.is_finite() {
        fraction.clamp(0.0, 1.0)
    } else {
        0.0
    };
    ((f * total as f64).floor() as usize).clamp(1, total.max(1))
}

#[cfg(test)]
mod tests {
    use super::*;
    use bipose_geom::rotation::{random_rotation, rotation_error_deg};

    fn cloud(rng: &mut ChaCha8Rng, n: usize) -> Vec<OrientedPoint> {
        // Points on an ellipsoid with semi-axes (0.08, 0.05, 0.03) and their true normals.
        let a = Vector3::new(0.08, 0.05, 0.03);
        (0..n)
            .map(|_| {
                let d = loop {
                    let v = bipose_testkit::random_centered(rng);
                    if v.norm() > 0.05 && v.norm() < 0.5 {
                        break v.normalize();
                    }
                };
                let p = d.component_mul(&a);
                let n = Vector3::new(p.x / (a.x * a.x), p.y / (a.y * a.y), p.z / (a.z * a.z))
                    .normalize();
                OrientedPoint::new(p, n)
            })
            .collect()
    }

    #[test]
    fn exact_correspondences_give_exact_best_candidate() {
        let mut rng = ChaCha8Rng::seed_from_u64(8);
        for case in 0..10 {
            let canon = cloud(&mut rng, 200);
            let gt = ModelToCamera::new(random_rotation(&mut rng), Vector3::new(0.1, -0.05, 0.8));
            let scene: Vec<_> = canon
                .iter()
                .map(|c| OrientedPoint::new(gt.apply(&c.p), gt.rotate(&c.n)))
                .collect();
            let p = CandidateParams {
                num_fps: 20,
                seed: case,
                ..Default::default()
            };
            let out = correspondence_candidates(&scene, &canon, &p).unwrap();
            assert!(out.num_pairs >= 20 * 19 && out.num_pairs <= 400);
            assert_eq!(out.candidates.len(), out.num_pairs / 10);
            assert_ne!(out.first_indices[0], out.first_indices[1]);
            for w in out.candidates.windows(2) {
                assert!(w[0].residual <= w[1].residual);
            }
            for c in &out.candidates {
                assert!(c.residual < 1e-5, "case {case}: residual {}", c.residual);
                assert!(rotation_error_deg(&c.pose.cam_r_model, &gt.cam_r_model) < 1e-3);
            }
        }
    }

    #[test]
    fn pairs_skip_equal_indices_and_errors() {
        let mut rng = ChaCha8Rng::seed_from_u64(1);
        let canon = cloud(&mut rng, 30);
        let out = candidates_from_indices(&canon, &canon, &[0, 1, 2], &[2, 3], 1.0).unwrap();
        assert_eq!(out.num_pairs, 5);
        assert_eq!(out.candidates.len(), 5);
        assert!(matches!(
            candidates_from_indices(&canon, &canon, &[4], &[4], 0.1),
            Err(PoseError::TooFew { .. })
        ));
        assert!(matches!(
            candidates_from_indices(&canon, &canon, &[40], &[1], 0.1),
            Err(PoseError::LengthMismatch { got: 40, .. })
        ));
        assert!(matches!(
            correspondence_candidates(&canon, &canon[..3], &CandidateParams::default()),
            Err(PoseError::LengthMismatch { .. })
        ));
        assert_eq!(keep_count(9900, 0.1), 990);
        assert_eq!(keep_count(5, 0.0), 1);
        assert_eq!(keep_count(5, f64::NAN), 1);
        assert_eq!(keep_count(5, 3.0), 5);
    }
}
