//! Registration after the network: multi-start point-to-plane ICP with a fine stage, a colour
//! score and a tie rule. This is **not** part of the paper's method (which fuses the network's
//! candidates without iterative optimisation); bipose reports it separately in every table.
//!
//! One registration problem is a [`RegistrationSet`]: model points with normals and optional
//! chromaticities (model frame), scene points with optional chromaticities (camera frame), and the
//! object's diameter `d`. [`refine_multi_start`] then does:
//!
//! 1. **Starts.** The base pose `T₀ = (R₀, t₀)` and `starts − 1` turned copies `(R₀·Qᵢ, t₀)`, with
//!    `Qᵢ` a fixed, seeded sample of SO(3) ([`start_rotations`]; `Q₀ = I`).
//! 2. **Two-pass ICP** of each start ([`refine_two_pass`]): point-to-plane ICP
//!    ([`crate::icp_point_to_plane`]) with correspondences up to `0.2·d`, then up to `0.05·d`. A
//!    pass that fails, or that moves the translation by more than `d/2`, is dropped (the previous
//!    pose is kept).
//! 3. **Score** of a refined pose `T` ([`fit_score`]), lower is better, with `τ = 0.05·d`:
//!    `s(T) = (1/N) Σₖ [ min(eₖ, τ)/τ + w·cₖ ]`, where `eₖ` is the point-to-plane distance of
//!    scene point `k` (mapped by `T⁻¹`) to its nearest model point, and `cₖ = min(‖χₖ − χⱼ‖₁, 0.2)/0.2`
//!    the truncated chromaticity difference to that model point (1 when `eₖ ≥ τ` or either
//!    chromaticity is missing). Chromaticity is `rgb / (r + g + b)` ([`chromaticity`]), so white
//!    shading leaves it unchanged; it separates near-symmetric poses geometry cannot.
//! 4. **Fine stage** (optional second set, e.g. 1024 scene and 1024 model points): the
//!    [`RefineParams::fine_candidates`] best poses are refined again on it and rescored there,
//!    less those that are the same fit as a better one (rotation within 1°, translation within
//!    0.005·d): starts that converged together would be refined to the same pose twice.
//! 5. **Tie rule.** Of the poses whose score is within `tie` of the best, the one whose rotation is
//!    nearest to `R₀` wins (the network's rotation has seen the colours; geometry alone cannot tell
//!    near-symmetric poses apart).
//!
//! With one start and no fine stage this is [`refine_two_pass`] of the base pose, unscored.
//!
//! ```
//! use bipose_geom::ModelToCamera;
//! use bipose_pose::refine::{refine_multi_start, RefineParams, RegistrationSet};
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
//! let start = ModelToCamera::new(Matrix3::identity(), Vector3::new(0.0, 0.0, 0.5));
//! let out = refine_multi_start(&start, &set, None, &RefineParams::default()).unwrap();
//! assert!((out.pose.cam_t_model - gt.cam_t_model).norm() < 1e-6);
//! assert_eq!(out.start, 0);
//! ```

use crate::error::PoseError;
use crate::icp::{icp_run, IcpModel, IcpParams, NearestCache};
use bipose_geom::rotation::{random_rotation, rotation_error_deg};
use bipose_geom::{KdTree3, ModelToCamera};
use nalgebra::{Matrix3, Vector3};
use rand::SeedableRng;

/// Colours darker than this (sum of the three channels on the 0..1 scale) have no reliable
/// chromaticity ([`chromaticity`] returns `None`).
pub const MIN_CHROMA_SUM: f64 = 0.15;
/// Chromaticity differences (L1) are truncated at this value in the colour term.
pub const CHROMA_TAU: f64 = 0.2;
/// Default of [`RefineParams::tie`]: scores within this much of the best count as a tie.
pub const FIT_TIE: f64 = 0.01;
/// Default of [`RefineParams::max_iterations`].
pub const ICP_ITERATIONS: usize = 30;
/// Default of [`RefineParams::fine_candidates`].
pub const FINE_CANDIDATES: usize = 8;
/// Seed of the fixed sample of start rotations ([`start_rotations`]).
pub const START_SEED: u64 = 0x1C9_5EED;

/// `rgb / (r + g + b)` of a colour on the 0..1 scale; `None` when it is too dark
/// (sum < [`MIN_CHROMA_SUM`]) or not finite.
pub fn chromaticity(rgb: [f64; 3]) -> Option<[f64; 3]> {
    let sum = rgb[0] + rgb[1] + rgb[2];
    (sum.is_finite() && sum >= MIN_CHROMA_SUM).then(|| [rgb[0] / sum, rgb[1] / sum, rgb[2] / sum])
}

/// The rotations that turn the base pose for the starts: the identity first, then a fixed,
/// seeded sample of SO(3) (the same for every call). `count = 0` gives the identity alone.
pub fn start_rotations(count: usize) -> Vec<Matrix3<f64>> {
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(START_SEED);
    let mut out = Vec::with_capacity(count.max(1));
    out.push(Matrix3::identity());
    while out.len() < count {
        out.push(random_rotation(&mut rng));
    }
    out
}

/// One registration problem: the object (model frame) against the scene (camera frame).
///
/// # Shapes
/// `model_points`, `model_normals`: M each; `model_chroma`: M or empty (no colour);
/// `scene_points`: N; `scene_chroma`: N or empty.
#[derive(Debug, Clone, Copy)]
pub struct RegistrationSet<'a> {
    /// Model points, model frame, metres.
    pub model_points: &'a [Vector3<f64>],
    /// Unit model normals (zero = unknown: such points are left out of ICP).
    pub model_normals: &'a [Vector3<f64>],
    /// Chromaticity of each model point's colour ([`chromaticity`]), or empty.
    pub model_chroma: &'a [Option<[f64; 3]>],
    /// Scene points, camera frame, metres.
    pub scene_points: &'a [Vector3<f64>],
    /// Chromaticity of each scene point's pixel, or empty.
    pub scene_chroma: &'a [Option<[f64; 3]>],
    /// The object's diameter, metres (clamped to at least 1 mm).
    pub diameter: f64,
}

impl<'a> RegistrationSet<'a> {
    /// A set without colours.
    pub fn geometric(
        model_points: &'a [Vector3<f64>],
        model_normals: &'a [Vector3<f64>],
        scene_points: &'a [Vector3<f64>],
        diameter: f64,
    ) -> Self {
        Self {
            model_points,
            model_normals,
            model_chroma: &[],
            scene_points,
            scene_chroma: &[],
            diameter,
        }
    }

    pub(crate) fn d(&self) -> f64 {
        self.diameter.max(1e-3)
    }

    pub(crate) fn check(&self) -> Result<(), PoseError> {
        let pairs = [
            (
                "refine: model normals vs points",
                self.model_points.len(),
                self.model_normals.len(),
            ),
            (
                "refine: model chromaticities vs points",
                self.model_points.len(),
                self.model_chroma.len(),
            ),
            (
                "refine: scene chromaticities vs points",
                self.scene_points.len(),
                self.scene_chroma.len(),
            ),
        ];
        for (i, (what, expected, got)) in pairs.into_iter().enumerate() {
            // The chromaticity slices may be empty (no colour).
            if got != expected && !(i > 0 && got == 0) {
                return Err(PoseError::LengthMismatch {
                    what,
                    expected,
                    got,
                });
            }
        }
        if !self.diameter.is_finite() || self.diameter <= 0.0 {
            return Err(PoseError::InvalidParam {
                what: "refine diameter",
                value: self.diameter,
            });
        }
        Ok(())
    }
}

/// Parameters of [`refine_multi_start`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RefineParams {
    /// Starts (≥ 1): the base pose and `starts − 1` turned copies (default 1).
    pub starts: usize,
    /// Weight `w` of the colour term of the score (default 0: geometry only).
    pub colour_weight: f64,
    /// Scores within this much of the best count as a tie (default [`FIT_TIE`]).
    pub tie: f64,
    /// Best poses of the search refined again on the fine set (default [`FINE_CANDIDATES`]).
    pub fine_candidates: usize,
    /// ICP iteration cap per pass (default [`ICP_ITERATIONS`]).
    pub max_iterations: usize,
    /// ICP convergence, radians and metres (default 1e-7).
    pub convergence: f64,
}

impl Default for RefineParams {
    fn default() -> Self {
        Self {
            starts: 1,
            colour_weight: 0.0,
            tie: FIT_TIE,
            fine_candidates: FINE_CANDIDATES,
            max_iterations: ICP_ITERATIONS,
            convergence: 1e-7,
        }
    }
}

/// Result of [`refine_multi_start`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RefineOutcome {
    /// The refined model → camera pose.
    pub pose: ModelToCamera,
    /// Index of the start it came from (0 = the base pose).
    pub start: usize,
    /// Its score ([`fit_score`], on the fine set when that ran); NaN when unscored (one start,
    /// no fine stage).
    pub score: f64,
    /// ICP iterations that produced it (both passes, and the fine stage's).
    pub iterations: usize,
    /// Whether the fine stage ran.
    pub fine: bool,
}

/// The two-pass refinement of one pose (module doc, step 2); returns the pose and the ICP
/// iterations applied. Never fails: a failed pass keeps the previous pose.
pub fn refine_two_pass(
    set: &RegistrationSet<'_>,
    pose: &ModelToCamera,
    p: &RefineParams,
) -> (ModelToCamera, usize) {
    match IcpModel::new(set.model_points, set.model_normals) {
        Ok(model) => {
            let mut cache = NearestCache::new(set.scene_points.len(), true);
            refine_two_pass_with(&model, &mut cache, set, pose, p)
        }
        Err(_) => (*pose, 0),
    }
}

/// [`refine_two_pass`] against the set's model prepared once ([`IcpModel`]), with the scene's
/// nearest-neighbour cache shared by both passes.
fn refine_two_pass_with(
    model: &IcpModel,
    cache: &mut NearestCache,
    set: &RegistrationSet<'_>,
    pose: &ModelToCamera,
    p: &RefineParams,
) -> (ModelToCamera, usize) {
    let d = set.d();
    let mut cur = *pose;
    let mut iterations = 0;
    for k in [0.2, 0.05] {
        let params = IcpParams {
            max_iterations: p.max_iterations,
            max_correspondence_dist: k * d,
            convergence: p.convergence,
        };
        if let Ok(out) = icp_run(model, set.scene_points, &cur, &params, cache) {
            if out.pose.is_finite() && (out.pose.cam_t_model - cur.cam_t_model).norm() < 0.5 * d {
                cur = out.pose;
                iterations += out.iterations;
            }
        }
    }
    (cur, iterations)
}

/// The score of a pose (module doc, step 3), lower is better; ∞ for a non-finite pose or an
/// empty scene. `tree` indexes `set.model_points`.
pub fn fit_score(
    set: &RegistrationSet<'_>,
    tree: &KdTree3,
    pose: &ModelToCamera,
    colour_weight: f64,
) -> f64 {
    score_with(set, pose, colour_weight, |_, q| tree.nearest(q))
}

/// [`fit_score`] with the nearest model point of scene point `k` at `q` (model frame) from
/// `nearest(k, q)`.
fn score_with(
    set: &RegistrationSet<'_>,
    pose: &ModelToCamera,
    colour_weight: f64,
    mut nearest: impl FnMut(usize, &Vector3<f64>) -> (usize, f64),
) -> f64 {
    if set.scene_points.is_empty() || !pose.is_finite() {
        return f64::INFINITY;
    }
    let tau = 0.05 * set.d();
    let rt = pose.cam_r_model.transpose();
    let chroma = |s: &[Option<[f64; 3]>], i: usize| s.get(i).copied().flatten();
    let (geo, col) = set
        .scene_points
        .iter()
        .enumerate()
        .map(|(k, x)| {
            let q = rt * (x - pose.cam_t_model);
            let (j, dist) = nearest(k, &q);
            let n = set.model_normals[j];
            let e = if n.norm() > 0.5 {
                n.dot(&(q - set.model_points[j])).abs()
            } else {
                dist
            };
            let c = match (chroma(set.scene_chroma, k), chroma(set.model_chroma, j)) {
                (Some(a), Some(b)) if e < tau => {
                    let l1 = (a[0] - b[0]).abs() + (a[1] - b[1]).abs() + (a[2] - b[2]).abs();
                    l1.min(CHROMA_TAU) / CHROMA_TAU
                }
                _ => 1.0,
            };
            (e.min(tau) / tau, c)
        })
        .fold((0.0, 0.0), |a, b| (a.0 + b.0, a.1 + b.1));
    (geo + colour_weight * col) / set.scene_points.len() as f64
}

/// A refined start: score, pose, start index, iterations.
#[derive(Debug, Clone, Copy)]
pub(crate) struct Scored {
    pub(crate) score: f64,
    pub(crate) pose: ModelToCamera,
    pub(crate) start: usize,
    pub(crate) iterations: usize,
}

/// Whether two refined poses are the same fit: rotations within [`SAME_POSE_DEG`] and
/// translations within [`SAME_POSE_DIAMETERS`] diameters `d` (ICP from either converges to the
/// other's pose, so refining both on the fine set is the same work twice).
pub(crate) fn same_fit(a: &ModelToCamera, b: &ModelToCamera, d: f64) -> bool {
    (a.cam_t_model - b.cam_t_model).norm() <= SAME_POSE_DIAMETERS * d
        && rotation_error_deg(&a.cam_r_model, &b.cam_r_model) <= SAME_POSE_DEG
}

/// Rotation tolerance of [`same_fit`], degrees.
pub const SAME_POSE_DEG: f64 = 1.0;
/// Translation tolerance of [`same_fit`], in diameters.
pub const SAME_POSE_DIAMETERS: f64 = 0.005;

/// The first `k` (≥ 1) of `sorted` (best score first) for the fine stage, less those that are
/// the same fit ([`same_fit`]) as a better one before them: duplicates are dropped, not
/// replaced, so the fine stage does at most the work it did before and reaches the same poses.
pub(crate) fn distinct_best(
    sorted: &[Scored],
    k: usize,
    d: f64,
) -> Vec<(usize, ModelToCamera, usize)> {
    let mut out: Vec<(usize, ModelToCamera, usize)> = Vec::with_capacity(k);
    for s in sorted.iter().take(k.max(1)) {
        if out.iter().all(|t| !same_fit(&t.1, &s.pose, d)) {
            out.push((s.start, s.pose, s.iterations));
        }
    }
    out
}

/// Refines each `(start, pose, iterations so far)` on `set` and scores it. The model side of
/// ICP and the scoring tree are built once for all poses.
pub(crate) fn refine_scored(
    set: &RegistrationSet<'_>,
    poses: impl Iterator<Item = (usize, ModelToCamera, usize)>,
    p: &RefineParams,
) -> Result<Vec<Scored>, PoseError> {
    // A model ICP cannot use (no point with a normal) leaves every pose as it is, as a failed
    // ICP pass does; the scoring tree still needs valid points.
    let icp_model = IcpModel::new(set.model_points, set.model_normals).ok();
    let own_tree;
    let tree = match icp_model.as_ref().and_then(IcpModel::tree_of_all_points) {
        Some(t) => t,
        None => {
            own_tree = KdTree3::new(set.model_points)?;
            &own_tree
        }
    };
    // The ICP cache indexes the ICP model's points: the same as the set's when every point
    // was kept, and then it finds the score's nearest points too.
    let scoring_model = icp_model
        .as_ref()
        .filter(|m| m.tree_of_all_points().is_some());
    Ok(poses
        .map(|(start, pose, it0)| {
            let mut cache = NearestCache::new(set.scene_points.len(), true);
            let (pose, it) = match &icp_model {
                Some(m) => refine_two_pass_with(m, &mut cache, set, &pose, p),
                None => (pose, 0),
            };
            let score = match scoring_model {
                Some(m) => score_with(set, &pose, p.colour_weight, |k, q| {
                    cache
                        .nearest(m, k, q, f64::INFINITY)
                        .unwrap_or_else(|| tree.nearest(q))
                }),
                None => fit_score(set, tree, &pose, p.colour_weight),
            };
            Scored {
                score,
                pose,
                start,
                iterations: it0 + it,
            }
        })
        .collect())
}

/// Multi-start registration of `base` (module doc). `fine`, when given, is the same instance
/// with denser point sets.
///
/// # Errors
/// [`PoseError::InvalidParam`] (`starts = 0`, a non-finite `base`, a bad diameter, a negative
/// or non-finite `tie` or colour weight), [`PoseError::LengthMismatch`] between a set's slices,
/// and the KD-tree's errors (no or non-finite model points). A failing ICP pass is not an error
/// (the pose before it is kept).
pub fn refine_multi_start(
    base: &ModelToCamera,
    coarse: &RegistrationSet<'_>,
    fine: Option<&RegistrationSet<'_>>,
    p: &RefineParams,
) -> Result<RefineOutcome, PoseError> {
    if p.starts == 0 {
        return Err(PoseError::InvalidParam {
            what: "refine starts",
            value: 0.0,
        });
    }
    for (what, v) in [
        ("refine tie", p.tie),
        ("refine colour_weight", p.colour_weight),
    ] {
        if !v.is_finite() || v < 0.0 {
            return Err(PoseError::InvalidParam { what, value: v });
        }
    }
    if !base.is_finite() {
        return Err(PoseError::NonFinite {
            what: "refine base pose",
            index: 0,
        });
    }
    coarse.check()?;
    if let Some(f) = fine {
        f.check()?;
    }
    let mut found: Vec<Scored> = if p.starts == 1 {
        let (pose, iterations) = refine_two_pass(coarse, base, p);
        if fine.is_none() {
            return Ok(RefineOutcome {
                pose,
                start: 0,
                score: f64::NAN,
                iterations,
                fine: false,
            });
        }
        vec![Scored {
            score: f64::NAN,
            pose,
            start: 0,
            iterations,
        }]
    } else {
        let starts = start_rotations(p.starts)
            .into_iter()
            .enumerate()
            .map(|(i, r)| {
                (
                    i,
                    ModelToCamera::new(base.cam_r_model * r, base.cam_t_model),
                    0,
                )
            });
        refine_scored(coarse, starts, p)?
    };
    let fine_ran = if let Some(f) = fine {
        found.sort_by(|a, b| a.score.total_cmp(&b.score));
        let best = distinct_best(&found, p.fine_candidates, coarse.d());
        found = refine_scored(f, best.into_iter(), p)?;
        true
    } else {
        false
    };
    let pick = match pick_with_tie(&found, base, p.tie) {
        Some(s) => s,
        None => {
            // No finite score: the base pose, refined.
            let (pose, iterations) = refine_two_pass(coarse, base, p);
            Scored {
                score: f64::INFINITY,
                pose,
                start: 0,
                iterations,
            }
        }
    };
    Ok(RefineOutcome {
        pose: pick.pose,
        start: pick.start,
        score: pick.score,
        iterations: pick.iterations,
        fine: fine_ran,
    })
}

/// Of the scored poses within `tie` of the best score, the one nearest to `base`'s rotation;
/// `None` when no score is finite.
pub(crate) fn pick_with_tie(scored: &[Scored], base: &ModelToCamera, tie: f64) -> Option<Scored> {
    let best = scored.iter().map(|x| x.score).fold(f64::INFINITY, f64::min);
    if !best.is_finite() {
        return None;
    }
    scored
        .iter()
        .filter(|x| x.score <= best + tie)
        .map(|x| {
            (
                rotation_error_deg(&x.pose.cam_r_model, &base.cam_r_model),
                *x,
            )
        })
        .min_by(|a, b| a.0.total_cmp(&b.0))
        .map(|x| x.1)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn start_rotations_are_fixed_and_start_with_the_identity() {
        assert_eq!(start_rotations(5), start_rotations(5));
        assert_eq!(start_rotations(5)[0], Matrix3::identity());
        assert_eq!(start_rotations(0).len(), 1);
        for r in start_rotations(16) {
            assert!((r * r.transpose() - Matrix3::identity()).norm() < 1e-12);
            assert!((r.determinant() - 1.0).abs() < 1e-12);
        }
    }

    #[test]
    fn bad_inputs_are_errors() {
        let p = [Vector3::new(0.0, 0.0, 0.0); 8];
        let n = [Vector3::z(); 8];
        let good = RegistrationSet::geometric(&p, &n, &p, 0.1);
        let base = ModelToCamera::identity();
        let bad_len = RegistrationSet::geometric(&p, &n[..7], &p, 0.1);
        assert!(matches!(
            refine_multi_start(&base, &bad_len, None, &RefineParams::default()),
            Err(PoseError::LengthMismatch { .. })
        ));
        let bad_d = RegistrationSet::geometric(&p, &n, &p, f64::NAN);
        assert!(refine_multi_start(&base, &bad_d, None, &RefineParams::default()).is_err());
        let zero = RefineParams {
            starts: 0,
            ..RefineParams::default()
        };
        assert!(refine_multi_start(&base, &good, None, &zero).is_err());
        let nan_pose = ModelToCamera::new(Matrix3::identity(), Vector3::new(f64::NAN, 0.0, 0.0));
        assert!(refine_multi_start(&nan_pose, &good, None, &RefineParams::default()).is_err());
        let empty = RegistrationSet::geometric(&[], &[], &p, 0.1);
        let many = RefineParams {
            starts: 4,
            ..RefineParams::default()
        };
        assert!(refine_multi_start(&base, &empty, None, &many).is_err());
    }

    #[test]
    fn chromaticity_ignores_brightness_and_dark_pixels() {
        let a = chromaticity([0.6, 0.3, 0.1]).unwrap();
        let b = chromaticity([0.3, 0.15, 0.05]).unwrap();
        assert!(a.iter().zip(&b).all(|(x, y)| (x - y).abs() < 1e-12));
        assert!((a.iter().sum::<f64>() - 1.0).abs() < 1e-12);
        assert!(chromaticity([0.05, 0.05, 0.04]).is_none());
        assert!(chromaticity([f64::NAN, 0.5, 0.5]).is_none());
    }

    #[test]
    fn distinct_best_drops_fits_that_converged_together() {
        let at = |deg: f64, x: f64, score: f64, start: usize| Scored {
            score,
            pose: ModelToCamera::new(
                *nalgebra::Rotation3::from_axis_angle(&Vector3::z_axis(), deg.to_radians())
                    .matrix(),
                Vector3::new(x, 0.0, 0.5),
            ),
            start,
            iterations: start,
        };
        let d = 0.2;
        let sorted = [
            at(0.0, 0.0, 0.1, 4),
            at(0.5, 0.0005, 0.11, 7), // the same fit as start 4
            at(180.0, 0.0, 0.2, 2),   // a flip: another fit
            at(0.0, 0.01, 0.3, 9),    // 1 cm away (the tolerance is 1 mm): another fit
            at(90.0, 0.0, 0.4, 1),    // beyond k
        ];
        let starts: Vec<usize> = distinct_best(&sorted, 4, d).iter().map(|t| t.0).collect();
        assert_eq!(starts, vec![4, 2, 9], "duplicates dropped, not replaced");
        assert_eq!(
            distinct_best(&sorted, 0, d).len(),
            1,
            "k = 0 still takes the best"
        );
        assert!(distinct_best(&[], 3, d).is_empty());
        assert!(same_fit(&sorted[0].pose, &sorted[1].pose, d));
        assert!(!same_fit(&sorted[0].pose, &sorted[2].pose, d));
    }

    /// The scores of a search (ICP's nearest-neighbour cache reused for the score) equal
    /// [`fit_score`] at the same poses, with colours and with a background point far away.
    #[test]
    fn search_scores_equal_fit_score() {
        use rand::Rng;
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(3);
        let (mut mp, mut mn, mut mc) = (Vec::new(), Vec::new(), Vec::new());
        for a in 0..16 {
            for b in 0..12 {
                let (u, v) = (a as f64 * 0.004, b as f64 * 0.003);
                for (p, n) in [
                    (Vector3::new(u, v, 0.0), Vector3::z()),
                    (Vector3::new(u, 0.0, v), Vector3::y()),
                    (Vector3::new(0.0, v, u * 0.5), Vector3::x()),
                ] {
                    mp.push(p);
                    mn.push(n);
                    mc.push(chromaticity([u * 10.0 + 0.2, v * 10.0 + 0.2, 0.3]));
                }
            }
        }
        let gt = ModelToCamera::new(random_rotation(&mut rng), Vector3::new(0.01, -0.02, 0.7));
        let mut scene: Vec<_> = mp
            .iter()
            .step_by(2)
            .map(|p| gt.apply(&(p + Vector3::new(0.0005, 0.0, 0.0))))
            .collect();
        scene.push(gt.apply(&Vector3::new(0.3, 0.3, 0.3)));
        let sc: Vec<_> = (0..scene.len())
            .map(|_| chromaticity([rng.random(), rng.random(), rng.random()]))
            .collect();
        let set = RegistrationSet {
            model_points: &mp,
            model_normals: &mn,
            model_chroma: &mc,
            scene_points: &scene,
            scene_chroma: &sc,
            diameter: 0.1,
        };
        let p = RefineParams {
            colour_weight: 0.5,
            ..RefineParams::default()
        };
        let starts = start_rotations(12)
            .into_iter()
            .enumerate()
            .map(|(i, r)| (i, ModelToCamera::new(gt.cam_r_model * r, gt.cam_t_model), 0));
        let tree = KdTree3::new(&mp).unwrap();
        let found = refine_scored(&set, starts, &p).unwrap();
        assert_eq!(found.len(), 12);
        for f in &found {
            assert_eq!(
                f.score,
                fit_score(&set, &tree, &f.pose, 0.5),
                "start {}",
                f.start
            );
        }
    }
}
