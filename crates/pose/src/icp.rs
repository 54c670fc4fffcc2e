//! Point-to-plane ICP refining a model → camera pose against scene points.
//!
//! The model (points `m_j` with normals `n_j`, model frame) is fixed; the
//! scene points `x_k` are moved into the model frame by the current estimate
//! `S = T⁻¹` (camera → model), `y_k = S·x_k`. Each iteration:
//!
//! 1. nearest model point `j(k)` of every `y_k` (KD-tree over the model,
//!    built once, [`IcpModel`]; after the first iteration most lookups are certified
//!    exactly from the point's previous nearest model point and its model neighbours,
//!    without a tree query, see `NearestCache`); pairs farther than
//!    `max_correspondence_dist` are dropped;
//! 2. linearise a small motion `ΔS ≈ (I + [ω]ₓ, δ)` of the scene points and
//!    minimise `Σ_k (n_jᵀ(y_k + ω × y_k + δ − m_j))²`, i.e. the 6×6 normal
//!    equations of the rows `a_k = [y_k × n_j, n_j]`, `b_k = −n_jᵀ(y_k − m_j)`
//!    (a tiny Levenberg damping keeps planar scenes solvable);
//! 3. `S ← Rot(ω)·S + δ` with the exact rotation `Rot(ω)` (Rodrigues);
//! 4. stop when `‖ω‖ < convergence` (radians) and `‖δ‖ < convergence` (metres).
//!
//! Near convergence the nearest-point pairs often flip between two to eight sets, and the
//! iterations then cycle through the same poses (steps of a few hundredths of a degree and
//! millimetre, far above `convergence`) until the cap: on synth-lmo-val about half of all runs
//! end so. Each iteration is a function of the pose alone, so once the pose is within
//! `convergence` (every rotation entry; every translation coordinate, metres) of one of the last
//! [`CYCLE_MAX`] poses, the later poses repeat the cycle: the run stops there and returns the
//! pose (and its statistics) of the cycle the capped run would have ended on; `iterations` counts
//! the updates applied until then. The result is the capped run's to within the cycle's
//! convergence (the rounding of composing the updates keeps a cycle from repeating bit for bit).
//!
//! The returned pose is `T = S⁻¹`; `rmse` is the point-to-plane RMS over the
//! inliers at that pose.
//!
//! ```
//! use bipose_geom::ModelToCamera;
//! use bipose_pose::icp::{icp_point_to_plane, IcpParams};
//! use nalgebra::Vector3;
//! // Three faces of a cube corner; the scene is the model shifted by 3 mm.
//! let mut pts = Vec::new();
//! let mut nrm = Vec::new();
//! for a in 0..10 { for b in 0..10 {
//!     let (u, v) = (a as f64 * 0.01, b as f64 * 0.01);
//!     pts.push(Vector3::new(u, v, 0.0)); nrm.push(Vector3::z());
//!     pts.push(Vector3::new(u, 0.0, v)); nrm.push(Vector3::y());
//!     pts.push(Vector3::new(0.0, u, v)); nrm.push(Vector3::x());
//! } }
//! let gt = Vector3::new(0.003, -0.002, 0.001);
//! let scene: Vec<_> = pts.iter().map(|p| p + gt).collect();
//! let out = icp_point_to_plane(&pts, &nrm, &scene, &ModelToCamera::identity(), &IcpParams::default()).unwrap();
//! assert!((out.pose.cam_t_model - gt).norm() < 1e-6);
//! ```

use bipose_geom::rotation::axis_angle;
use bipose_geom::{CameraToModel, KdTree3, ModelToCamera};
use nalgebra::{Matrix6, Vector3, Vector6};

use crate::error::PoseError;

/// Parameters of [`icp_point_to_plane`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct IcpParams {
    /// Upper bound on iterations (default 30).
    pub max_iterations: usize,
    /// Correspondences farther apart than this (metres) are ignored (default 0.02).
    pub max_correspondence_dist: f64,
    /// Stop when the update is below this, radians and metres (default 1e-7).
    pub convergence: f64,
}

impl Default for IcpParams {
    fn default() -> Self {
        Self {
            max_iterations: 30,
            max_correspondence_dist: 0.02,
            convergence: 1e-7,
        }
    }
}

/// Result of [`icp_point_to_plane`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct IcpOutcome {
    /// The refined model → camera pose.
    pub pose: ModelToCamera,
    /// Iterations run (updates applied).
    pub iterations: usize,
    /// Point-to-plane RMS residual over the inliers at `pose`, metres.
    pub rmse: f64,
    /// Fraction of scene points with a model point within `max_correspondence_dist`.
    pub inlier_fraction: f64,
}

/// Longest cycle of poses that [`iterate`] recognises (module doc).
pub const CYCLE_MAX: usize = 8;

/// Whether two scene-to-model maps differ by less than `tol` in every rotation entry and
/// every translation coordinate (metres): the same pose to within ICP's convergence test.
fn repeats(a: &CameraToModel, b: &CameraToModel, tol: f64) -> bool {
    a.model_r_cam
        .iter()
        .chain(a.model_t_cam.iter())
        .zip(b.model_r_cam.iter().chain(b.model_t_cam.iter()))
        .all(|(x, y)| (x - y).abs() < tol)
}

/// Inlier statistics and the normal equations at the scene-to-model map `s`.
struct Linearisation {
    ata: Matrix6<f64>,
    atb: Vector6<f64>,
    sum_sq: f64,
    inliers: usize,
}

/// The model side of ICP, prepared once and reused by every ICP run against it: the points
/// with a usable normal (unit normals) and the KD-tree over them. Building the tree is the
/// part of an ICP call that does not depend on the scene or the start, so a multi-start search
/// builds it once per point set instead of once per start and pass.
#[derive(Debug)]
pub struct IcpModel {
    pts: Vec<Vector3<f64>>,
    nrm: Vec<Vector3<f64>>,
    tree: KdTree3,
    /// Per kept point, its [`NEIGHBOURS`] nearest other kept points (empty when there are
    /// too few points for a full list).
    neighbours: Vec<u32>,
    /// Per kept point, the distance to the farthest of its listed neighbours.
    span: Vec<f64>,
    all_kept: bool,
}

impl IcpModel {
    /// Keeps the model points whose normal is non-zero (with the normal made unit) and builds
    /// the KD-tree over them.
    ///
    /// # Errors
    /// [`PoseError::LengthMismatch`] (normals vs points), [`PoseError::NonFinite`] (a normal),
    /// [`PoseError::TooFew`] (no point with a non-zero normal) and KD-tree errors (a point
    /// that is not finite).
    pub fn new(model_pts: &[Vector3<f64>], model_nrm: &[Vector3<f64>]) -> Result<Self, PoseError> {
        if model_nrm.len() != model_pts.len() {
            return Err(PoseError::LengthMismatch {
                what: "icp: model normals vs points",
                expected: model_pts.len(),
                got: model_nrm.len(),
            });
        }
        if let Some(index) = model_nrm
            .iter()
            .position(|v| !v.iter().all(|c| c.is_finite()))
        {
            return Err(PoseError::NonFinite {
                what: "icp model normal",
                index,
            });
        }
        // Model points without a usable normal cannot measure a point-to-plane
        // residual (it would be 0, a fake perfect fit): they are left out.
        let (pts, nrm): (Vec<Vector3<f64>>, Vec<Vector3<f64>>) = model_pts
            .iter()
            .zip(model_nrm)
            .filter_map(|(p, n)| n.try_normalize(f64::MIN_POSITIVE).map(|u| (*p, u)))
            .unzip();
        if pts.is_empty() {
            return Err(PoseError::TooFew {
                what: "icp model points with a non-zero normal",
                needed: 1,
                got: 0,
            });
        }
        let tree = KdTree3::new(&pts)?;
        let (mut neighbours, mut span) = (Vec::new(), Vec::new());
        if pts.len() > NEIGHBOURS {
            neighbours.reserve(pts.len() * NEIGHBOURS);
            span.reserve(pts.len());
            for (c, p) in pts.iter().enumerate() {
                let mut far = 0.0f64;
                let mut taken = 0;
                for (i, _) in tree.k_nearest(p, NEIGHBOURS + 1) {
                    if i != c && taken < NEIGHBOURS {
                        neighbours.push(i as u32);
                        far = far.max((p - pts[i]).norm());
                        taken += 1;
                    }
                }
                // A duplicate of `c` may have taken its own place in the list: pad with `c`
                // (never nearer than itself) so every list has NEIGHBOURS entries.
                neighbours.extend(std::iter::repeat_n(c as u32, NEIGHBOURS - taken));
                span.push(far);
            }
        }
        let all_kept = pts.len() == model_pts.len();
        Ok(Self {
            pts,
            nrm,
            tree,
            neighbours,
            span,
            all_kept,
        })
    }

    /// The KD-tree over the model points, when every point was kept (so its indices are the
    /// input's); `None` when some had a zero normal.
    pub fn tree_of_all_points(&self) -> Option<&KdTree3> {
        self.all_kept.then_some(&self.tree)
    }
}

/// Model neighbours kept per point by [`IcpModel`] for the certified lookups of
/// [`NearestCache`].
const NEIGHBOURS: usize = 8;
/// Steps of the walk over the neighbour lists before a lookup falls back to a KD-tree query.
const WALK_STEPS: usize = 4;

/// Per scene point, the last exact nearest model point `j` found, at position `y` and distance
/// `r1`; lookups after the first try two exact shortcuts before a KD-tree query:
///
/// - **a certified walk**: from `j`, move to the nearest of the current point's
///   [`NEIGHBOURS`] model neighbours while one is nearer to `y'`. At a point `c` (distance `r`)
///   nearer than all of its neighbours, every model point outside the list is at least
///   `ρ_c − r` from `y'` (`ρ_c`: the distance from `m_c` to its farthest listed neighbour), so
///   `2·r < ρ_c` proves `c` the nearest model point. A point on the surface is nearer to its
///   sample than half the span of the sample's neighbours, so this holds for most points; ICP
///   moves them little between iterations, so the walk is short;
/// - **outliers stay outliers**: a point that has moved by `δ = ‖y' − y‖` since is at least
///   `r1 − δ` from every model point, so `r1 − δ > max_d` leaves it out.
///
/// Both give what a query would (the distances are computed the same way on every path), so an
/// ICP run gives the same result with or without the cache, bit for bit (short of exact ties
/// between two model points, where either may be returned).
pub(crate) struct NearestCache {
    y: Vec<Vector3<f64>>,
    j: Vec<u32>,
    r1: Vec<f64>,
    /// Whether point `k` has been looked up (its `y`, `j`, `r1` hold).
    filled: Vec<bool>,
    /// Whether stored answers may be reused (off: every lookup is a KD-tree query).
    reuse: bool,
    /// KD-tree queries made.
    queries: usize,
}

impl NearestCache {
    /// An empty cache for `n` scene points; `reuse = false` makes every lookup a query.
    pub(crate) fn new(n: usize, reuse: bool) -> Self {
        Self {
            y: vec![Vector3::zeros(); n],
            j: vec![0; n],
            r1: vec![0.0; n],
            filled: vec![false; n],
            reuse,
            queries: 0,
        }
    }

    /// The certified walk from the stored nearest point of scene point `k`; `None` when it
    /// cannot certify within [`WALK_STEPS`] steps.
    fn walk(&self, model: &IcpModel, k: usize, y: &Vector3<f64>) -> Option<(usize, f64)> {
        let mut c = self.j[k] as usize;
        let mut r = (y - model.pts[c]).norm();
        for _ in 0..WALK_STEPS {
            let list = model.neighbours.get(c * NEIGHBOURS..(c + 1) * NEIGHBOURS)?;
            let mut best = (c, r);
            for &i in list {
                let d = (y - model.pts[i as usize]).norm();
                if d < best.1 {
                    best = (i as usize, d);
                }
            }
            if best.0 == c {
                return (2.0 * r < model.span[c]).then_some((c, r));
            }
            (c, r) = best;
        }
        None
    }

    /// The nearest model point of scene point `k` now at `y` and its distance, or `None` when
    /// it is provably farther than `max_d`.
    pub(crate) fn nearest(
        &mut self,
        model: &IcpModel,
        k: usize,
        y: &Vector3<f64>,
        max_d: f64,
    ) -> Option<(usize, f64)> {
        let found = if self.reuse && self.filled.get(k).copied().unwrap_or(false) {
            if self.r1[k] - (y - self.y[k]).norm() > max_d {
                return None;
            }
            self.walk(model, k, y)
        } else {
            None
        };
        let (j, d) = found.unwrap_or_else(|| {
            self.queries += 1;
            let (j, _) = model.tree.nearest(y);
            (j, (y - model.pts[j]).norm())
        });
        if let Some(f) = self.filled.get_mut(k) {
            *f = true;
            self.y[k] = *y;
            self.j[k] = j as u32;
            self.r1[k] = d;
        }
        Some((j, d))
    }
}

fn linearise(
    model: &IcpModel,
    scene: &[Vector3<f64>],
    s: &CameraToModel,
    max_d: f64,
    cache: &mut NearestCache,
) -> Linearisation {
    let mut lin = Linearisation {
        ata: Matrix6::zeros(),
        atb: Vector6::zeros(),
        sum_sq: 0.0,
        inliers: 0,
    };
    for (k, x) in scene.iter().enumerate() {
        let y = s.apply(x);
        let Some((j, d)) = cache.nearest(model, k, &y, max_d) else {
            continue;
        };
        if d > max_d {
            continue;
        }
        let n = model.nrm[j];
        let c = y.cross(&n);
        let a = Vector6::new(c.x, c.y, c.z, n.x, n.y, n.z);
        let r = n.dot(&(y - model.pts[j]));
        lin.ata += a * a.transpose();
        lin.atb -= a * r;
        lin.sum_sq += r * r;
        lin.inliers += 1;
    }
    lin
}

/// Point-to-plane ICP of `scene_pts` (camera frame) against the model
/// (`model_pts`, unit `model_nrm`, model frame), starting from `init`.
/// Model points whose normal is zero are ignored. Several runs against the same model should
/// prepare it once with [`IcpModel::new`] and call [`icp_with_model`].
///
/// # Shapes
/// `model_pts`, `model_nrm`: M each; `scene_pts`: N; one pose in, one out.
///
/// # Errors
/// [`PoseError::LengthMismatch`], [`PoseError::TooFew`] (no model point with
/// a non-zero normal, fewer than 6 scene points, fewer than 6 inliers at an
/// iteration, or none at the final pose),
/// [`PoseError::NonFinite`], [`PoseError::InvalidParam`]
/// (`max_correspondence_dist` not > 0) and KD-tree errors.
pub fn icp_point_to_plane(
    model_pts: &[Vector3<f64>],
    model_nrm: &[Vector3<f64>],
    scene_pts: &[Vector3<f64>],
    init: &ModelToCamera,
    p: &IcpParams,
) -> Result<IcpOutcome, PoseError> {
    if model_nrm.len() != model_pts.len() {
        return Err(PoseError::LengthMismatch {
            what: "icp: model normals vs points",
            expected: model_pts.len(),
            got: model_nrm.len(),
        });
    }
    check_run(scene_pts, init, p)?;
    let model = IcpModel::new(model_pts, model_nrm)?;
    let mut cache = NearestCache::new(scene_pts.len(), true);
    iterate(&model, scene_pts, init, p, &mut cache, CYCLE_MAX).map(|(out, _)| out)
}

/// The checks of one ICP run that do not depend on the model.
fn check_run(
    scene_pts: &[Vector3<f64>],
    init: &ModelToCamera,
    p: &IcpParams,
) -> Result<(), PoseError> {
    if scene_pts.len() < 6 {
        return Err(PoseError::TooFew {
            what: "icp scene points",
            needed: 6,
            got: scene_pts.len(),
        });
    }
    if p.max_correspondence_dist.is_nan() || p.max_correspondence_dist <= 0.0 {
        return Err(PoseError::InvalidParam {
            what: "icp max_correspondence_dist",
            value: p.max_correspondence_dist,
        });
    }
    if !init.is_finite() {
        return Err(PoseError::NonFinite {
            what: "icp initial pose",
            index: 0,
        });
    }
    if let Some(index) = scene_pts
        .iter()
        .position(|v| !v.iter().all(|c| c.is_finite()))
    {
        return Err(PoseError::NonFinite {
            what: "icp scene point",
            index,
        });
    }
    Ok(())
}

/// [`icp_point_to_plane`] against a prepared model: the same iterations and the same result.
///
/// # Errors
/// As [`icp_point_to_plane`], less the model's own (checked by [`IcpModel::new`]).
pub fn icp_with_model(
    model: &IcpModel,
    scene_pts: &[Vector3<f64>],
    init: &ModelToCamera,
    p: &IcpParams,
) -> Result<IcpOutcome, PoseError> {
    let mut cache = NearestCache::new(scene_pts.len(), true);
    icp_run(model, scene_pts, init, p, &mut cache)
}

/// The body of [`icp_with_model`], with the nearest-neighbour cache of `scene_pts`
/// ([`NearestCache`], for `scene_pts.len()` points) supplied: runs against the same scene
/// (the passes of one start, its score) share what it holds.
pub(crate) fn icp_run(
    model: &IcpModel,
    scene_pts: &[Vector3<f64>],
    init: &ModelToCamera,
    p: &IcpParams,
    cache: &mut NearestCache,
) -> Result<IcpOutcome, PoseError> {
    check_run(scene_pts, init, p)?;
    iterate(model, scene_pts, init, p, cache, CYCLE_MAX).map(|(out, _)| out)
}

/// The iterations of [`icp_run`], on inputs [`check_run`] has accepted, recognising cycles of
/// up to `cycle_max` (≤ [`CYCLE_MAX`]; 0: iterate to the cap); also says whether the run ended
/// on a cycle.
fn iterate(
    model: &IcpModel,
    scene_pts: &[Vector3<f64>],
    init: &ModelToCamera,
    p: &IcpParams,
    cache: &mut NearestCache,
    cycle_max: usize,
) -> Result<(IcpOutcome, bool), PoseError> {
    let cycle_max = cycle_max.min(CYCLE_MAX);
    let mut cycled = false;
    let max_d = p.max_correspondence_dist;
    let mut s = init.inverse();
    let mut iterations = 0;
    let mut lin = linearise(model, scene_pts, &s, max_d, cache);
    // The pose after update `i` (0: the start) in `recent[i % CYCLE_MAX]`, with its inlier
    // statistics, for the last CYCLE_MAX updates: a repeat means a cycle (module doc).
    let mut recent = [(s, lin.sum_sq, lin.inliers); CYCLE_MAX];
    while iterations < p.max_iterations {
        if lin.inliers < 6 {
            return Err(PoseError::TooFew {
                what: "icp inlier correspondences",
                needed: 6,
                got: lin.inliers,
            });
        }
        let damping = 1e-12 * lin.ata.trace().max(f64::MIN_POSITIVE);
        let Some(chol) = (lin.ata + Matrix6::identity() * damping).cholesky() else {
            return Err(PoseError::Degenerate {
                what: "icp",
                detail: "normal equations not positive definite".into(),
            });
        };
        let x = chol.solve(&lin.atb);
        let omega = Vector3::new(x[0], x[1], x[2]);
        let delta = Vector3::new(x[3], x[4], x[5]);
        if !x.iter().all(|v| v.is_finite()) {
            return Err(PoseError::Degenerate {
                what: "icp",
                detail: "non-finite update".into(),
            });
        }
        let dr = axis_angle(&omega, omega.norm());
        s = s.then_in_model(&dr, &delta);
        iterations += 1;
        lin = linearise(model, scene_pts, &s, max_d, cache);
        if omega.norm() < p.convergence && delta.norm() < p.convergence {
            break;
        }
        // The pose after update `i = iterations` equal to the one after update `i − q` (q ≥ 2;
        // q = 1 is the convergence test above): from here on the poses repeat with period `q`,
        // and the cap's pose is the one after update `i − q + (max_iterations − i) mod q`,
        // still held in `recent`.
        let i = iterations;
        if let Some(q) = (2..=i.min(cycle_max))
            .find(|&q| repeats(&recent[(i - q) % CYCLE_MAX].0, &s, p.convergence))
        {
            let (pose, sum_sq, inliers) = recent[(i - q + (p.max_iterations - i) % q) % CYCLE_MAX];
            s = pose;
            lin.sum_sq = sum_sq;
            lin.inliers = inliers;
            cycled = true;
            break;
        }
        recent[i % CYCLE_MAX] = (s, lin.sum_sq, lin.inliers);
    }
    if lin.inliers == 0 {
        return Err(PoseError::TooFew {
            what: "icp inliers at the final pose",
            needed: 1,
            got: 0,
        });
    }
    let rmse = (lin.sum_sq / lin.inliers as f64).sqrt();
    Ok((
        IcpOutcome {
            pose: s.inverse(),
            iterations,
            rmse,
            inlier_fraction: lin.inliers as f64 / scene_pts.len() as f64,
        },
        cycled,
    ))
}

#[cfg(test)]
mod tests {
    use super::*;
    use bipose_geom::rotation::{random_rotation, rotation_error_deg};
    use rand::{Rng, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    /// Points on the surface of a 8×6×4 cm box with outward normals.
    fn box_surface(rng: &mut ChaCha8Rng, n: usize) -> (Vec<Vector3<f64>>, Vec<Vector3<f64>>) {
        let h = Vector3::new(0.04, 0.03, 0.02);
        let mut pts = Vec::new();
        let mut nrm = Vec::new();
        for k in 0..n {
            let axis = k % 3;
            let sign = if (k / 3) % 2 == 0 { 1.0 } else { -1.0 };
            let mut p = Vector3::new(
                (rng.random::<f64>() * 2.0 - 1.0) * h.x,
                (rng.random::<f64>() * 2.0 - 1.0) * h.y,
                (rng.random::<f64>() * 2.0 - 1.0) * h.z,
            );
            p[axis] = sign * h[axis];
            let mut n = Vector3::zeros();
            n[axis] = sign;
            pts.push(p);
            nrm.push(n);
        }
        (pts, nrm)
    }

    /// `gt` turned by `angle` (radians) about a random axis and moved by `shift`: an ICP start.
    fn turned(
        rng: &mut ChaCha8Rng,
        gt: &ModelToCamera,
        angle: f64,
        shift: Vector3<f64>,
    ) -> ModelToCamera {
        let axis = Vector3::new(rng.random(), rng.random(), rng.random::<f64>() + 0.1);
        ModelToCamera::new(
            axis_angle(&axis.normalize(), angle) * gt.cam_r_model,
            gt.cam_t_model + shift,
        )
    }

    /// The nearest-neighbour cache changes nothing but the number of KD-tree queries: from
    /// random starts (near and far, with outliers beyond the cutoff), ICP with and without it
    /// returns the same pose, iterations and residual bit for bit, and the cache skips most
    /// queries.
    #[test]
    fn nearest_cache_gives_the_same_icp_bit_for_bit_with_fewer_queries() {
        let mut rng = ChaCha8Rng::seed_from_u64(21);
        let (mp, mn) = box_surface(&mut rng, 1500);
        let model = IcpModel::new(&mp, &mn).unwrap();
        let (mut with, mut without) = (0usize, 0usize);
        for case in 0..24 {
            let gt = ModelToCamera::new(random_rotation(&mut rng), Vector3::new(0.02, 0.01, 0.6));
            let (sp, _) = box_surface(&mut rng, 400);
            let mut scene: Vec<_> = sp.iter().map(|p| gt.apply(p)).collect();
            for _ in 0..20 {
                // Points of the background, far from the model.
                scene.push(gt.apply(&Vector3::new(0.3, rng.random::<f64>() * 0.1, 0.2)));
            }
            let angle = if case % 2 == 0 { 0.05 } else { 0.3 };
            let init = turned(&mut rng, &gt, angle, Vector3::new(0.004, -0.003, 0.002));
            let p = IcpParams {
                max_correspondence_dist: 0.015,
                ..IcpParams::default()
            };
            let mut ca = NearestCache::new(scene.len(), true);
            let mut cb = NearestCache::new(scene.len(), false);
            let a = icp_run(&model, &scene, &init, &p, &mut ca);
            let b = icp_run(&model, &scene, &init, &p, &mut cb);
            with += ca.queries;
            without += cb.queries;
            match (a, b) {
                (Ok(a), Ok(b)) => assert_eq!(a, b, "case {case}"),
                (Err(a), Err(b)) => assert_eq!(a.to_string(), b.to_string()),
                (a, b) => panic!("case {case}: {a:?} vs {b:?}"),
            }
        }
        eprintln!("queries with the cache {with}, without {without}");
        assert!(without > 0);
        assert!(
            (with as f64) < 0.6 * without as f64,
            "queries with the cache {with}, without {without}"
        );
        // The wrapper that prepares the model runs the same ICP.
        let gt = ModelToCamera::new(random_rotation(&mut rng), Vector3::new(0.0, 0.0, 0.5));
        let scene: Vec<_> = mp.iter().step_by(3).map(|p| gt.apply(p)).collect();
        let init = ModelToCamera::new(
            gt.cam_r_model,
            gt.cam_t_model + Vector3::new(0.003, 0.0, 0.0),
        );
        let p = IcpParams::default();
        assert_eq!(
            icp_point_to_plane(&mp, &mn, &scene, &init, &p).unwrap(),
            icp_with_model(&model, &scene, &init, &p).unwrap()
        );
    }

    /// Runs that end on a cycle return the capped run's pose: noisy scenes of a curved surface
    /// against a sparse model, some points near the cutoff (so the nearest-point pairs and the
    /// inliers flip between sets), from near and far starts, with and without the cycle exit.
    /// Runs that cycle agree with the capped run to within the cycle's convergence, the others
    /// bit for bit.
    #[test]
    fn a_cycle_exit_returns_the_capped_runs_pose() {
        // Points and outward normals of an ellipsoid with semi-axes 5, 3.5 and 2 cm: curved,
        // so the tangent plane changes with the nearest model point.
        let ellipsoid = |rng: &mut ChaCha8Rng, n: usize| {
            let h = Vector3::new(0.05, 0.035, 0.02);
            (0..n)
                .map(|_| {
                    let u = Vector3::new(rng.random::<f64>(), rng.random(), rng.random()) * 2.0
                        - Vector3::repeat(1.0);
                    let u = if u.norm() > 1e-6 {
                        u.normalize()
                    } else {
                        Vector3::z()
                    };
                    let p = u.component_mul(&h);
                    let n = u.component_div(&h).normalize();
                    (p, n)
                })
                .unzip::<_, _, Vec<_>, Vec<_>>()
        };
        let mut rng = ChaCha8Rng::seed_from_u64(5);
        let (mp, mn) = ellipsoid(&mut rng, 150);
        let model = IcpModel::new(&mp, &mn).unwrap();
        let mut cycled = 0;
        let cases = 40;
        for case in 0..cases {
            let gt = ModelToCamera::new(random_rotation(&mut rng), Vector3::new(0.01, 0.0, 0.6));
            // Every fifth point lifted off the surface to about the correspondence cutoff, so
            // that points enter and leave the inliers as the pose moves.
            let (sp, sn) = ellipsoid(&mut rng, 600);
            let scene: Vec<_> = sp
                .iter()
                .zip(&sn)
                .enumerate()
                .map(|(k, (p, n))| {
                    let noise = Vector3::new(rng.random(), rng.random(), rng.random::<f64>());
                    let lift = if k % 5 == 0 {
                        0.019 + 0.002 * rng.random::<f64>()
                    } else {
                        0.0
                    };
                    gt.apply(&(p + n * lift)) + (noise - Vector3::repeat(0.5)) * 2e-3
                })
                .collect();
            let angle = if case % 2 == 0 { 0.03 } else { 0.3 };
            let init = turned(&mut rng, &gt, angle, Vector3::new(0.003, -0.002, 0.002));
            let p = IcpParams {
                max_correspondence_dist: 0.02,
                max_iterations: 30 + case % 3,
                ..IcpParams::default()
            };
            let run = |cycle_max| {
                let mut cache = NearestCache::new(scene.len(), true);
                iterate(&model, &scene, &init, &p, &mut cache, cycle_max).unwrap()
            };
            let (fast, ended_on_cycle) = run(CYCLE_MAX);
            let (capped, never) = run(0);
            assert!(!never);
            cycled += usize::from(ended_on_cycle);
            let re = rotation_error_deg(&fast.pose.cam_r_model, &capped.pose.cam_r_model);
            let te = (fast.pose.cam_t_model - capped.pose.cam_t_model).norm();
            assert!(re < 1e-4 && te < 1e-7, "case {case}: {re}° {te} m");
            assert!((fast.rmse - capped.rmse).abs() < 1e-9, "case {case}");
            assert!(fast.iterations <= capped.iterations, "case {case}");
            if ended_on_cycle {
                assert_eq!(
                    capped.iterations, p.max_iterations,
                    "case {case}: a cycle to the cap"
                );
            } else {
                assert_eq!(fast, capped, "case {case}");
            }
            assert!((fast.inlier_fraction - capped.inlier_fraction).abs() < 0.01);
        }
        assert!(cycled >= 5, "{cycled} of {cases} runs ended on a cycle");
    }

    #[test]
    fn refines_perturbed_poses() {
        let mut rng = ChaCha8Rng::seed_from_u64(10);
        let (mp, mn) = box_surface(&mut rng, 3000);
        let mut ok = 0;
        let cases = 40;
        for _ in 0..cases {
            let gt = ModelToCamera::new(random_rotation(&mut rng), Vector3::new(0.05, -0.02, 0.7));
            // Scene: a subset of fresh surface samples (not the model points), with 0.5 mm noise.
            let (sp, _) = box_surface(&mut rng, 500);
            let scene: Vec<_> = sp
                .iter()
                .map(|p| {
                    gt.apply(p)
                        + Vector3::new(
                            rng.random::<f64>() - 0.5,
                            rng.random::<f64>() - 0.5,
                            rng.random::<f64>() - 0.5,
                        ) * 1e-3
                })
                .collect();
            let axis = Vector3::new(
                rng.random::<f64>() - 0.5,
                rng.random::<f64>() - 0.5,
                rng.random::<f64>() - 0.5,
            );
            let init = ModelToCamera::new(
                axis_angle(&axis, 3f64.to_radians()) * gt.cam_r_model,
                gt.cam_t_model + Vector3::new(0.004, -0.003, 0.002),
            );
            let out = icp_point_to_plane(&mp, &mn, &scene, &init, &IcpParams::default()).unwrap();
            let re = rotation_error_deg(&out.pose.cam_r_model, &gt.cam_r_model);
            let te = (out.pose.cam_t_model - gt.cam_t_model).norm();
            if re < 0.3 && te < 1e-3 {
                ok += 1;
            }
            assert!(out.inlier_fraction > 0.9 && out.rmse < 1e-3 && out.iterations >= 1);
        }
        assert!(ok >= cases * 95 / 100, "{ok}/{cases} converged");
    }

    #[test]
    fn errors() {
        let p = vec![Vector3::new(0.0, 0.0, 0.0); 10];
        let id = ModelToCamera::identity();
        let d = IcpParams::default();
        assert!(matches!(
            icp_point_to_plane(&p, &p[..3], &p, &id, &d),
            Err(PoseError::LengthMismatch { .. })
        ));
        assert!(matches!(
            icp_point_to_plane(&p, &p, &p[..5], &id, &d),
            Err(PoseError::TooFew { .. })
        ));
        assert!(matches!(
            icp_point_to_plane(&p[..0], &p[..0], &p, &id, &d),
            Err(PoseError::TooFew { .. })
        ));
        let bad = IcpParams {
            max_correspondence_dist: 0.0,
            ..d
        };
        assert!(matches!(
            icp_point_to_plane(&p, &p, &p, &id, &bad),
            Err(PoseError::InvalidParam { .. })
        ));
        // Scene far away from the model: no inliers, also with zero iterations.
        let z = vec![Vector3::z(); 10];
        let far: Vec<_> = p.iter().map(|x| x + Vector3::new(5.0, 0.0, 0.0)).collect();
        for max_iterations in [0, 30] {
            let q = IcpParams {
                max_iterations,
                ..d
            };
            assert!(matches!(
                icp_point_to_plane(&p, &z, &far, &id, &q),
                Err(PoseError::TooFew { got: 0, .. })
            ));
        }
        // Only zero normals: nothing can be measured.
        assert!(matches!(
            icp_point_to_plane(&p, &p, &p, &id, &d),
            Err(PoseError::TooFew { got: 0, .. })
        ));
    }

    #[test]
    fn zero_normal_points_are_ignored() {
        // A plane z = 0 sampled twice: once with +z normals, once with zero normals.
        // The scene is 5 mm above it; zero-normal points must not hide the offset.
        let mut mp = Vec::new();
        let mut mn = Vec::new();
        for k in 0..400 {
            let p = Vector3::new((k % 20) as f64 * 0.005, (k / 20) as f64 * 0.005, 0.0);
            mp.push(p);
            mn.push(if k % 2 == 0 {
                Vector3::z()
            } else {
                Vector3::zeros()
            });
        }
        let scene: Vec<_> = mp
            .iter()
            .map(|p| p + Vector3::new(0.0, 0.0, 0.005))
            .collect();
        let p = IcpParams {
            max_iterations: 0,
            ..Default::default()
        };
        let out = icp_point_to_plane(&mp, &mn, &scene, &ModelToCamera::identity(), &p).unwrap();
        assert!((out.rmse - 0.005).abs() < 1e-9, "rmse {}", out.rmse);
        let fit = icp_point_to_plane(
            &mp,
            &mn,
            &scene,
            &ModelToCamera::identity(),
            &IcpParams::default(),
        )
        .unwrap();
        assert!((fit.pose.cam_t_model.z - 0.005).abs() < 1e-6 && fit.rmse < 1e-6);
    }
}
