//! Registration seeded by the network: refine the network's pose and its own alternatives, and
//! fall back to the wide multi-start search only when the seeded fit is bad.
//!
//! [`crate::refine::refine_multi_start`] from turned copies of a base pose searches SO(3) widely;
//! with 64 starts it finds the same pose whatever the base was, so the network no longer decides
//! anything. [`refine_seeded`] makes the network's hypotheses the search:
//!
//! 1. **Seeds** ([`Seed`]): the network's fused pose first, then what else the network proposes
//!    (each branch's fused pose, distinct candidates of the pose step) and the fused pose turned by
//!    180° about each model axis through the model points' centroid (the flips that boxes, cans and
//!    other near-symmetric objects are confused by).
//! 2. Each seed is refined with the two-pass ICP ([`crate::refine::refine_two_pass`]) and scored
//!    with [`crate::refine::fit_score`]; with a fine point set, the `fine_seeds` best are
//!    refined and scored again on it, less those that converged to the same fit as a better
//!    seed (the network's fused pose and its branch poses often do). The best wins; scores
//!    within `tie` of the best go to the earliest seed (the network's fused pose before its
//!    alternatives).
//! 3. **Fallback**: when the best seeded score is above `accept` (the fit is bad by the same
//!    residual score), the wide search runs from the fallback base, and whichever of the two scores
//!    better wins. [`SeededOutcome::winner`] says which seed won, or that the fallback did.
//!
//! Scores are `(1/N) Σ [min(e, τ)/τ + w·c]` (0 for a perfect fit; see
//! [`crate::refine::fit_score`]), so `accept` is in the same units as `tie`.
//!
//! ```
//! use bipose_geom::ModelToCamera;
//! use bipose_pose::refine::{RefineParams, RegistrationSet};
//! use bipose_pose::seeded::{refine_seeded, Seed, SeededParams, Winner};
//! use nalgebra::{Matrix3, Vector3};
//! // Three faces of a box corner; the scene is the model moved by 4 mm.
//! let (mut mp, mut mn) = (Vec::new(), Vec::new());
//! for a in 0..12 { for b in 0..12 {
//!     let (u, v) = (a as f64 * 0.005, b as f64 * 0.005);
//!     mp.push(Vector3::new(u, v, 0.0)); mn.push(Vector3::z());
//!     mp.push(Vector3::new(u, 0.0, v)); mn.push(Vector3::y());
//!     mp.push(Vector3::new(0.0, u, v)); mn.push(Vector3::x());
//! } }
//! let gt = ModelToCamera::new(Matrix3::identity(), Vector3::new(0.004, 0.0, 0.5));
//! let scene: Vec<_> = mp.iter().map(|p| gt.apply(p)).collect();
//! let set = RegistrationSet::geometric(&mp, &mn, &scene, 0.08);
//! let net = ModelToCamera::new(Matrix3::identity(), Vector3::new(0.0, 0.0, 0.5));
//! let p = SeededParams { refine: RefineParams { starts: 16, ..RefineParams::default() }, accept: 0.2, fine_seeds: 3 };
//! let out = refine_seeded(&[Seed::network(net)], &net, &set, None, &p).unwrap();
//! assert!((out.pose.cam_t_model - gt.cam_t_model).norm() < 1e-6);
//! assert_eq!(out.winner, Winner::Seed(0));
//! ```

use bipose_geom::rotation::rotation_error_deg;
use bipose_geom::ModelToCamera;
use nalgebra::{Matrix3, Rotation3, Vector3};

use crate::error::PoseError;
use crate::refine::{
    distinct_best, refine_multi_start, refine_scored, RefineParams, RegistrationSet,
};

/// Where a seed comes from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum SeedKind {
    /// The network's fused pose.
    Network,
    /// One branch's fused pose (0 regression, 1 scene→model, 2 model→scene).
    Branch(usize),
    /// A candidate of the pose step.
    Candidate,
    /// The fused pose turned by 180° about a model axis (0 x, 1 y, 2 z).
    Flip(usize),
}

/// One registration start proposed by the network.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Seed {
    /// What it is.
    pub kind: SeedKind,
    /// The pose, camera frame.
    pub pose: ModelToCamera,
}

impl Seed {
    /// The network's fused pose.
    pub fn network(pose: ModelToCamera) -> Self {
        Self {
            kind: SeedKind::Network,
            pose,
        }
    }
}

/// Which start won.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Winner {
    /// The seed of this index (0: the network's fused pose).
    Seed(usize),
    /// The wide search, after the seeded fit scored above `accept`.
    Fallback,
}

/// Parameters of [`refine_seeded`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SeededParams {
    /// The ICP, score and fine-stage settings; `starts` is the fallback search's.
    pub refine: RefineParams,
    /// The seeded fit is accepted when its score is at most this.
    pub accept: f64,
    /// Seeds refined again on the fine set (the best by their coarse score; the fallback
    /// search uses `refine.fine_candidates`).
    pub fine_seeds: usize,
}

/// Default of [`SeededParams::fine_seeds`].
pub const FINE_SEEDS: usize = 3;

/// What [`refine_seeded`] found.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SeededOutcome {
    /// The refined pose.
    pub pose: ModelToCamera,
    /// Its score (on the fine set when one was given).
    pub score: f64,
    /// The winning start.
    pub winner: Winner,
    /// Kind of the winning seed (`None` when the fallback won).
    pub winner_kind: Option<SeedKind>,
    /// The best seeded score (what was compared with `accept`).
    pub seeded_score: f64,
    /// Whether the fallback search ran.
    pub fell_back: bool,
    /// ICP iterations of the winner.
    pub iterations: usize,
}

/// Seeds from the network's outputs: the fused pose, the branch poses, up to `max_candidates`
/// candidates each at least `min_angle_deg` from every seed taken before, and the three 180°
/// flips of the fused pose about the model axes through `model_centroid` (model frame). Poses
/// that are not finite are left out.
pub fn network_seeds(
    fused: &ModelToCamera,
    branches: &[Option<ModelToCamera>],
    candidates: &[ModelToCamera],
    model_centroid: &Vector3<f64>,
    max_candidates: usize,
    min_angle_deg: f64,
) -> Vec<Seed> {
    let mut out = vec![Seed::network(*fused)];
    let far = |out: &[Seed], p: &ModelToCamera| {
        out.iter()
            .all(|s| rotation_error_deg(&s.pose.cam_r_model, &p.cam_r_model) >= min_angle_deg)
    };
    for (k, b) in branches.iter().enumerate() {
        if let Some(b) = b.filter(|b| b.is_finite()) {
            if far(&out, &b) {
                out.push(Seed {
                    kind: SeedKind::Branch(k),
                    pose: b,
                });
            }
        }
    }
    let mut taken = 0;
    for c in candidates.iter().filter(|c| c.is_finite()) {
        if taken >= max_candidates {
            break;
        }
        if far(&out, c) {
            out.push(Seed {
                kind: SeedKind::Candidate,
                pose: *c,
            });
            taken += 1;
        }
    }
    for (k, axis) in [Vector3::x_axis(), Vector3::y_axis(), Vector3::z_axis()]
        .into_iter()
        .enumerate()
    {
        let f: Matrix3<f64> = *Rotation3::from_axis_angle(&axis, std::f64::consts::PI).matrix();
        // x ↦ R(F(x − c) + c) + t keeps the model centroid where it was.
        let r = fused.cam_r_model * f;
        let t = fused.cam_t_model + fused.cam_r_model * model_centroid - r * model_centroid;
        out.push(Seed {
            kind: SeedKind::Flip(k),
            pose: ModelToCamera::new(r, t),
        });
    }
    out
}

/// Seeded registration (see the module doc). `seeds[0]` should be the network's fused pose;
/// `fallback_base` is the wide search's base pose.
///
/// # Errors
/// `InvalidParam` for no seed, `accept` or the refine parameters not finite / negative, or
/// `starts = 0`; `NonFinite` for a fallback base that is not finite; the point sets' length and
/// diameter errors.
pub fn refine_seeded(
    seeds: &[Seed],
    fallback_base: &ModelToCamera,
    coarse: &RegistrationSet<'_>,
    fine: Option<&RegistrationSet<'_>>,
    p: &SeededParams,
) -> Result<SeededOutcome, PoseError> {
    if seeds.is_empty() {
        return Err(PoseError::InvalidParam {
            what: "seeded refine: seeds",
            value: 0.0,
        });
    }
    if !p.accept.is_finite() || p.accept < 0.0 {
        return Err(PoseError::InvalidParam {
            what: "seeded refine accept",
            value: p.accept,
        });
    }
    coarse.check()?;
    if let Some(f) = fine {
        f.check()?;
    }
    let r = &p.refine;
    let finite: Vec<(usize, ModelToCamera, usize)> = seeds
        .iter()
        .enumerate()
        .filter(|(_, s)| s.pose.is_finite())
        .map(|(i, s)| (i, s.pose, 0))
        .collect();
    if finite.is_empty() {
        return Err(PoseError::NonFinite {
            what: "seeded refine seeds",
            index: 0,
        });
    }
    let mut found = refine_scored(coarse, finite.into_iter(), r)?;
    if let Some(f) = fine {
        found.sort_by(|a, b| a.score.total_cmp(&b.score).then(a.start.cmp(&b.start)));
        let best = distinct_best(&found, p.fine_seeds, coarse.d());
        found = refine_scored(f, best.into_iter(), r)?;
    }
    let best_score = found.iter().map(|s| s.score).fold(f64::INFINITY, f64::min);
    // Ties go to the earliest seed (the network's fused pose first).
    let Some(best) = found
        .iter()
        .filter(|s| s.score <= best_score + r.tie)
        .min_by_key(|s| s.start)
        .copied()
    else {
        return Err(PoseError::NonFinite {
            what: "seeded refine scores",
            index: 0,
        });
    };
    let seeded = SeededOutcome {
        pose: best.pose,
        score: best.score,
        winner: Winner::Seed(best.start),
        winner_kind: Some(seeds[best.start].kind),
        seeded_score: best.score,
        fell_back: false,
        iterations: best.iterations,
    };
    if best.score <= p.accept {
        return Ok(seeded);
    }
    let wide = refine_multi_start(fallback_base, coarse, fine, r)?;
    if wide.score.is_finite() && wide.score + r.tie < best.score {
        Ok(SeededOutcome {
            pose: wide.pose,
            score: wide.score,
            winner: Winner::Fallback,
            winner_kind: None,
            seeded_score: best.score,
            fell_back: true,
            iterations: wide.iterations,
        })
    } else {
        Ok(SeededOutcome {
            fell_back: true,
            ..seeded
        })
    }
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;

    /// An L-shaped, asymmetric point set with normals (three unequal box faces).
    fn corner() -> (Vec<Vector3<f64>>, Vec<Vector3<f64>>) {
        let (mut mp, mut mn) = (Vec::new(), Vec::new());
        for a in 0..14 {
            for b in 0..10 {
                let (u, v) = (a as f64 * 0.005, b as f64 * 0.004);
                mp.push(Vector3::new(u, v, 0.0));
                mn.push(Vector3::z());
                mp.push(Vector3::new(u, 0.0, v * 0.5));
                mn.push(Vector3::y());
                mp.push(Vector3::new(0.0, v, u * 0.3));
                mn.push(Vector3::x());
            }
        }
        (mp, mn)
    }

    #[test]
    fn a_good_network_seed_is_accepted_without_the_fallback() {
        let (mp, mn) = corner();
        let gt = ModelToCamera::new(Matrix3::identity(), Vector3::new(0.003, -0.002, 0.6));
        let scene: Vec<_> = mp.iter().map(|p| gt.apply(p)).collect();
        let set = RegistrationSet::geometric(&mp, &mn, &scene, 0.08);
        let net = ModelToCamera::new(Matrix3::identity(), Vector3::new(0.0, 0.0, 0.6));
        let seeds = network_seeds(&net, &[None, None, None], &[], &Vector3::zeros(), 4, 30.0);
        assert_eq!(seeds.len(), 4, "the fused pose and three flips");
        let p = SeededParams {
            refine: RefineParams {
                starts: 8,
                ..RefineParams::default()
            },
            accept: 0.1,
            fine_seeds: FINE_SEEDS,
        };
        let out = refine_seeded(&seeds, &net, &set, None, &p).unwrap();
        assert_eq!(out.winner, Winner::Seed(0));
        assert_eq!(out.winner_kind, Some(SeedKind::Network));
        assert!(!out.fell_back);
        assert!((out.pose.cam_t_model - gt.cam_t_model).norm() < 1e-6);
    }

    #[test]
    fn a_bad_seed_falls_back_to_the_wide_search_and_a_flip_seed_can_win() {
        let (mp, mn) = corner();
        let gt = ModelToCamera::new(Matrix3::identity(), Vector3::new(0.0, 0.0, 0.6));
        let scene: Vec<_> = mp.iter().map(|p| gt.apply(p)).collect();
        let set = RegistrationSet::geometric(&mp, &mn, &scene, 0.08);
        // The network's pose turned 180° about model z: its own flip seed is the answer.
        let rz = *Rotation3::from_axis_angle(&Vector3::z_axis(), std::f64::consts::PI).matrix();
        let net = ModelToCamera::new(rz, Vector3::new(0.0, 0.0, 0.6));
        let seeds = network_seeds(&net, &[], &[], &Vector3::zeros(), 0, 30.0);
        let p = SeededParams {
            refine: RefineParams {
                starts: 8,
                ..RefineParams::default()
            },
            accept: 0.05,
            fine_seeds: FINE_SEEDS,
        };
        let out = refine_seeded(&seeds, &net, &set, None, &p).unwrap();
        assert_eq!(out.winner_kind, Some(SeedKind::Flip(2)), "{out:?}");
        assert!(rotation_error_deg(&out.pose.cam_r_model, &gt.cam_r_model) < 1.0);
        // A seed far off (90° about x, 5 cm away) with accept = 0: the fallback runs.
        let rx = *Rotation3::from_axis_angle(&Vector3::x_axis(), 1.4).matrix();
        let bad = ModelToCamera::new(rx, Vector3::new(0.05, 0.0, 0.62));
        let strict = SeededParams { accept: 0.0, ..p };
        let out = refine_seeded(&[Seed::network(bad)], &gt, &set, None, &strict).unwrap();
        assert!(out.fell_back);
        assert!(out.score <= out.seeded_score);
        assert!(refine_seeded(&[], &gt, &set, None, &p).is_err());
        let nan = SeededParams {
            accept: f64::NAN,
            ..p
        };
        assert!(refine_seeded(&seeds, &gt, &set, None, &nan).is_err());
    }
}
