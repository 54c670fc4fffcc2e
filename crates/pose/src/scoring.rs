//! Scoring pose candidates: the residuals that rank them, lower is better ([`Scorer`]).
//!
//! - [`ScoringSet`]: the mean correspondence residual of the candidate and filter steps;
//! - [`FitSet`]: the mean truncated distance of the scene points to the nearest model point, which
//!   depends on no prediction, so candidates of every branch are comparable (the fusion
//!   `Fusion::BestResidual` and nothing else uses it).
//!
//! [`ranking`] orders candidates by a residual (ties by index), as both fusion and the triplet
//! RANSAC do.
//!
//! # Correspondence residual
//!
//! For a candidate `(R, t)` (model → scene) and parallel arrays of "scene"
//! points `x_k` and "canonical" (model-frame) points `c_k`, k = 1…N:
//!
//! `residual(R, t) = (1/N) Σ_k ‖Rᵀ(x_k − t) − c_k‖`
//!
//! (BiCo-Net `ppf_filtering`: every scene point is mapped into the model
//! frame and compared with its predicted/known model coordinate). With
//! `u = Rᵀt` the inner term is `Rᵀx_k − u − c_k`: nine multiply-adds, a
//! square root. The correspondences are stored as structure-of-arrays f32,
//! zero-padded; each chunk of 64 terms goes to a stack buffer (a loop without
//! a reduction, which vectorises) and is summed with eight lane accumulators.
//! Parallel over candidates.
//!
//! ```
//! use bipose_geom::ModelToCamera;
//! use bipose_pose::scoring::ScoringSet;
//! use nalgebra::{Matrix3, Vector3};
//! let c = vec![Vector3::new(0.0, 0.0, 0.0), Vector3::new(0.1, 0.0, 0.0)];
//! let t = Vector3::new(0.0, 0.0, 1.0);
//! let x: Vec<_> = c.iter().map(|p| p + t).collect();
//! let set = ScoringSet::new(&x, &c).unwrap();
//! let r = set.residuals(&[ModelToCamera::new(Matrix3::identity(), t), ModelToCamera::identity()]);
//! assert!(r[0] < 1e-6 && (r[1] - 1.0).abs() < 1e-5);
//! ```

use bipose_geom::kdtree::KdTree3;
use bipose_geom::ModelToCamera;
use nalgebra::Vector3;
use rayon::prelude::*;

use crate::error::PoseError;

/// Lanes of the manual reduction (a multiple of every SIMD width in use).
const LANES: usize = 8;

/// Points per inner chunk: terms are written to a stack buffer of this size
/// (a reduction-free loop the loop vectoriser handles), then summed in lanes.
const CHUNK: usize = 64;

/// Correspondences in structure-of-arrays f32 form, zero-padded to a multiple
/// of 64 (padding terms are zeroed before summing), ready for scoring.
#[derive(Debug, Clone)]
pub struct ScoringSet {
    /// x, y, z of the scene points, then x, y, z of the canonical points.
    cols: [Vec<f32>; 6],
    len: usize,
}

impl ScoringSet {
    /// Packs parallel arrays of scene points and canonical points.
    ///
    /// # Errors
    /// [`PoseError::LengthMismatch`], [`PoseError::TooFew`] (empty) and
    /// [`PoseError::NonFinite`].
    pub fn new(scene: &[Vector3<f64>], canonical: &[Vector3<f64>]) -> Result<Self, PoseError> {
        if scene.len() != canonical.len() {
            return Err(PoseError::LengthMismatch {
                what: "scoring: canonical vs scene points",
                expected: scene.len(),
                got: canonical.len(),
            });
        }
        if scene.is_empty() {
            return Err(PoseError::TooFew {
                what: "scoring correspondences",
                needed: 1,
                got: 0,
            });
        }
        for (what, arr) in [
            ("scoring scene point", scene),
            ("scoring canonical point", canonical),
        ] {
            if let Some(index) = arr.iter().position(|p| !p.iter().all(|v| v.is_finite())) {
                return Err(PoseError::NonFinite { what, index });
            }
        }
        let padded = scene.len().div_ceil(CHUNK) * CHUNK;
        let col = |a: &[Vector3<f64>], k: usize| -> Vec<f32> {
            let mut v: Vec<f32> = a.iter().map(|p| p[k] as f32).collect();
            v.resize(padded, 0.0);
            v
        };
        Ok(Self {
            cols: [
                col(scene, 0),
                col(scene, 1),
                col(scene, 2),
                col(canonical, 0),
                col(canonical, 1),
                col(canonical, 2),
            ],
            len: scene.len(),
        })
    }

    /// Number of correspondences N.
    pub fn len(&self) -> usize {
        self.len
    }

    /// Always false (construction rejects empty sets).
    pub fn is_empty(&self) -> bool {
        self.len == 0
    }

    /// Mean residual of one candidate (f64 result of an f32 computation).
    ///
    /// # Shapes
    /// One pose in, one scalar out (metres).
    pub fn residual(&self, pose: &ModelToCamera) -> f64 {
        let r = &pose.cam_r_model;
        let u = r.transpose() * pose.cam_t_model;
        // Rows of Rᵀ are the columns of R.
        let m = [
            r[(0, 0)] as f32,
            r[(1, 0)] as f32,
            r[(2, 0)] as f32,
            r[(0, 1)] as f32,
            r[(1, 1)] as f32,
            r[(2, 1)] as f32,
            r[(0, 2)] as f32,
            r[(1, 2)] as f32,
            r[(2, 2)] as f32,
            u.x as f32,
            u.y as f32,
            u.z as f32,
        ];
        residual_sum(&self.cols, self.len, &m) / self.len as f64
    }

    /// Mean residuals of many candidates, parallel over candidates. A
    /// candidate with a non-finite entry scores `+∞`.
    ///
    /// # Shapes
    /// `poses`: M; result: M residuals (metres), same order.
    pub fn residuals(&self, poses: &[ModelToCamera]) -> Vec<f64> {
        poses
            .par_iter()
            .with_min_len(16)
            .map(|p| {
                if p.is_finite() {
                    self.residual(p)
                } else {
                    f64::INFINITY
                }
            })
            .collect()
    }
}

/// A residual of pose candidates (lower is better), shared by the candidate filter, the triplet
/// RANSAC and the best-residual fusion.
pub trait Scorer: Sync {
    /// The residual of one candidate.
    fn residual(&self, pose: &ModelToCamera) -> f64;

    /// The residuals of many candidates, in parallel, same order.
    fn residuals(&self, poses: &[ModelToCamera]) -> Vec<f64>;
}

impl Scorer for ScoringSet {
    fn residual(&self, pose: &ModelToCamera) -> f64 {
        ScoringSet::residual(self, pose)
    }

    fn residuals(&self, poses: &[ModelToCamera]) -> Vec<f64> {
        ScoringSet::residuals(self, poses)
    }
}

/// Candidate indices in ascending order of `residuals` (total order, so NaN sorts last), ties by
/// index.
pub fn ranking(residuals: &[f64]) -> Vec<usize> {
    let mut order: Vec<usize> = (0..residuals.len()).collect();
    order.sort_by(|&a, &b| residuals[a].total_cmp(&residuals[b]).then(a.cmp(&b)));
    order
}

/// The common residual of the best-residual fusion: the scene points mapped into the model frame
/// by a candidate, `Rᵀ(x − t)`, and their mean distance to the nearest model point, each distance
/// truncated at `trunc` (so occluders and outliers count at most `trunc`). It depends on no
/// prediction, so candidates of every branch are comparable.
#[derive(Debug)]
pub struct FitSet {
    scene: Vec<Vector3<f64>>,
    tree: KdTree3,
    trunc: f64,
}

impl FitSet {
    /// Scene points (camera frame), model points (model frame), truncation (metres).
    ///
    /// # Errors
    /// The KD-tree's ([`PoseError::Geom`]: no or non-finite model points).
    pub fn new(
        scene: &[Vector3<f64>],
        model: &[Vector3<f64>],
        trunc: f64,
    ) -> Result<Self, PoseError> {
        let tree = KdTree3::new(model)?;
        Ok(Self {
            scene: scene.to_vec(),
            tree,
            trunc,
        })
    }

    /// The truncation distance (metres).
    pub fn trunc(&self) -> f64 {
        self.trunc
    }

    /// The mean truncated distance for one candidate (`trunc` for a non-finite pose or no scene
    /// points).
    pub fn residual(&self, pose: &ModelToCamera) -> f64 {
        if !pose.is_finite() || self.scene.is_empty() {
            return self.trunc;
        }
        let rt = pose.cam_r_model.transpose();
        let t = pose.cam_t_model;
        let sum: f64 = self
            .scene
            .iter()
            .map(|x| self.tree.nearest_distance(&(rt * (x - t))).min(self.trunc))
            .sum();
        sum / self.scene.len() as f64
    }

    /// [`FitSet::residual`] of many candidates, in parallel.
    pub fn residuals(&self, poses: &[ModelToCamera]) -> Vec<f64> {
        poses.par_iter().map(|p| self.residual(p)).collect()
    }
}

impl Scorer for FitSet {
    fn residual(&self, pose: &ModelToCamera) -> f64 {
        FitSet::residual(self, pose)
    }

    fn residuals(&self, poses: &[ModelToCamera]) -> Vec<f64> {
        FitSet::residuals(self, poses)
    }
}

/// `Σ_k ‖Rᵀ·x_k − Rᵀt − c_k‖` over the first `len` entries of the padded columns
/// `[x, y, z, cx, cy, cz]`, with `m` = the rows of `Rᵀ` followed by `Rᵀt`. Compiled for AVX-512 and
/// AVX2+FMA besides the baseline and picked at run time (multiversion): the loop over a chunk is
/// written so that it vectorises to the full register width.
#[multiversion::multiversion(targets("x86_64+avx512f+avx512vl+fma", "x86_64+avx2+fma"))]
fn residual_sum(cols: &[Vec<f32>; 6], len: usize, m: &[f32; 12]) -> f64 {
    let [m00, m01, m02, m10, m11, m12, m20, m21, m22, u0, u1, u2] = *m;
    let [xs, ys, zs, cxs, cys, czs] = cols;
    let mut acc = [0f32; LANES];
    let mut tmp = [0f32; CHUNK];
    for base in (0..xs.len()).step_by(CHUNK) {
        let x = &xs[base..base + CHUNK];
        let y = &ys[base..base + CHUNK];
        let z = &zs[base..base + CHUNK];
        let cx = &cxs[base..base + CHUNK];
        let cy = &cys[base..base + CHUNK];
        let cz = &czs[base..base + CHUNK];
        for k in 0..CHUNK {
            let ex = m00 * x[k] + m01 * y[k] + m02 * z[k] - u0 - cx[k];
            let ey = m10 * x[k] + m11 * y[k] + m12 * z[k] - u1 - cy[k];
            let ez = m20 * x[k] + m21 * y[k] + m22 * z[k] - u2 - cz[k];
            tmp[k] = (ex * ex + ey * ey + ez * ez).sqrt();
        }
        if base + CHUNK > len {
            // The padding entries of the last chunk are not correspondences.
            tmp[len - base..].fill(0.0);
        }
        for c in tmp.chunks_exact(LANES) {
            for (a, v) in acc.iter_mut().zip(c) {
                *a += v;
            }
        }
    }
    acc.iter().map(|&a| a as f64).sum::<f64>()
}

#[cfg(test)]
mod tests {
    use super::*;
    use bipose_geom::rotation::random_rotation;
    use rand::{Rng, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    #[test]
    fn matches_direct_formula() {
        let mut rng = ChaCha8Rng::seed_from_u64(3);
        for n in [1usize, 7, 8, 9, 100, 1003] {
            let x: Vec<_> = (0..n)
                .map(|_| Vector3::new(rng.random(), rng.random(), rng.random()))
                .collect();
            let c: Vec<_> = (0..n)
                .map(|_| Vector3::new(rng.random(), rng.random(), rng.random()) * 0.1)
                .collect();
            let set = ScoringSet::new(&x, &c).unwrap();
            let poses: Vec<_> = (0..5)
                .map(|_| {
                    ModelToCamera::new(
                        random_rotation(&mut rng),
                        Vector3::new(rng.random(), 0.3, 1.0),
                    )
                })
                .collect();
            let got = set.residuals(&poses);
            for (p, g) in poses.iter().zip(&got) {
                let want: f64 = x
                    .iter()
                    .zip(&c)
                    .map(|(xk, ck)| (p.camera_to_model(xk) - ck).norm())
                    .sum::<f64>()
                    / n as f64;
                assert!(
                    (g - want).abs() < 1e-5 * want.max(1e-3),
                    "n={n}: {g} vs {want}"
                );
            }
        }
    }

    #[test]
    fn fit_set_is_zero_at_the_true_pose_and_truncated_elsewhere() {
        let model: Vec<_> = (0..50)
            .map(|k| {
                let a = k as f64 * 0.37;
                Vector3::new(0.05 * a.cos(), 0.03 * (1.3 * a).sin(), 0.001 * k as f64)
            })
            .collect();
        let p = ModelToCamera::new(
            *nalgebra::Rotation3::from_euler_angles(0.3, -0.8, 1.9).matrix(),
            Vector3::new(0.01, -0.02, 0.5),
        );
        let scene: Vec<_> = model.iter().map(|m| p.apply(m)).collect();
        let fit = FitSet::new(&scene, &model, 0.01).unwrap();
        assert!(fit.residual(&p) < 1e-9);
        assert!((fit.residual(&ModelToCamera::identity()) - 0.01).abs() < 1e-12);
        let mut bad = p;
        bad.cam_t_model.x = f64::NAN;
        assert_eq!(fit.residuals(&[bad]), vec![0.01]);
        assert!(matches!(
            FitSet::new(&scene, &[], 0.01),
            Err(PoseError::Geom(_))
        ));
    }

    #[test]
    fn ranking_is_ascending_with_ties_by_index() {
        assert_eq!(
            ranking(&[0.3, 0.1, 0.3, f64::NAN, 0.0]),
            vec![4, 1, 0, 2, 3]
        );
        assert!(ranking(&[]).is_empty());
    }

    #[test]
    fn rejects_bad_input_and_non_finite_pose() {
        let x = vec![Vector3::zeros(); 3];
        assert!(matches!(
            ScoringSet::new(&x, &x[..2]),
            Err(PoseError::LengthMismatch { .. })
        ));
        assert!(matches!(
            ScoringSet::new(&x[..0], &x[..0]),
            Err(PoseError::TooFew { .. })
        ));
        let mut bad = x.clone();
        bad[1].x = f64::INFINITY;
        assert!(matches!(
            ScoringSet::new(&bad, &x),
            Err(PoseError::NonFinite { index: 1, .. })
        ));
        let set = ScoringSet::new(&x, &x).unwrap();
        let mut p = ModelToCamera::identity();
        p.cam_t_model.y = f64::NAN;
        assert_eq!(set.residuals(&[p])[0], f64::INFINITY);
    }
}
