//! The one estimation path of `eval`, `infer`, the demo and validation during training:
//! network ([`infer()`]: forward pass under `Graph::no_grad` with the per-object [`ModelCache`],
//! then the pose step [`crate::pose_step()`], the paper's method) → optional registration
//! ([`bipose_pose::refine::refine_multi_start`], bipose's addition, configured by `pose.icp*`):
//! [`Estimator::estimate`].
//!
//! The network's pose is in the camera frame (centroid added back to the translation). An
//! estimate that fails is a [`ModelError`] with the reason; callers count and log it, they never
//! turn it into a silent miss.

use crate::config::{IcpInit, PoseConfig};
use crate::error::{ModelError, Result};
use crate::network::{ModelCache, Network, SceneInput};
use crate::pose_step::{pose_step, vecs, PoseStepOutcome};
use crate::predictions::Predictions;
use bipose_data::preprocess::crop::{IMAGENET_MEAN, IMAGENET_STD};
use bipose_data::{ObjectModel, Sample};
use bipose_geom::ModelToCamera;
use bipose_nn::Fwd;
use bipose_pose::refine::{
    chromaticity, refine_multi_start, RefineOutcome, RefineParams, RegistrationSet,
};
use bipose_pose::seeded::{network_seeds, refine_seeded, Seed, SeededOutcome, SeededParams};
use bipose_tensor::{Graph, ParamStore};
use nalgebra::{Matrix3, Vector3};
use std::time::Instant;

/// Timings of one inference, milliseconds.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct InferTimings {
    /// The network forward pass (cached model side).
    pub network_ms: f64,
    /// Candidates and fusion.
    pub pose_ms: f64,
    /// Both.
    pub total_ms: f64,
}

/// The result of [`infer`].
#[derive(Debug, Clone)]
pub struct Inference {
    /// The estimated pose, camera frame (centroid added back).
    pub pose: ModelToCamera,
    /// The same pose in the centred frame the network works in.
    pub pose_centred: ModelToCamera,
    /// Diagnostics of the pose step (its poses in the centred frame).
    pub pose_step: PoseStepOutcome,
    /// Each branch's candidates fused alone (regression, scene→model, model→scene), camera frame
    /// (centroid added back); `None` where the branch is off or its fusion failed.
    pub branch_poses: [Option<ModelToCamera>; 3],
    /// The per-point predictions.
    pub predictions: Predictions,
    /// Timings.
    pub timings: InferTimings,
}

/// Runs the network and the pose step on one sample.
///
/// # Errors
/// [`ModelError::Input`] when the cache or the model is of another object than the sample, the
/// network's errors, and the pose step's ([`ModelError::Pose`]).
pub fn infer(
    net: &Network,
    store: &ParamStore,
    sample: &Sample,
    model: &ObjectModel,
    cache: &ModelCache,
) -> Result<Inference> {
    if cache.obj_id != sample.obj_id || model.obj_id != sample.obj_id {
        return Err(ModelError::Input {
            field: "obj_id",
            expected: format!("cache and model of object {}", sample.obj_id),
            got: format!("cache {}, model {}", cache.obj_id, model.obj_id),
        });
    }
    let t0 = Instant::now();
    let cls = net.cfg.class_of(sample.obj_id)?;
    let scene = SceneInput::from_sample(&net.cfg, sample)?;
    let predictions = {
        let g = Graph::no_grad();
        let f = Fwd::new(&g, store);
        let side = cache.side(&f);
        let out = net.forward(&f, &scene, &side, cls)?;
        Predictions::from_outputs(&out)?
    };
    let t1 = Instant::now();
    let outcome = pose_step(&net.cfg, &predictions, sample, model)?;
    let t2 = Instant::now();
    let pose_centred = outcome.pose;
    let uncentre =
        |p: &ModelToCamera| ModelToCamera::new(p.cam_r_model, p.cam_t_model + sample.centroid);
    let pose = uncentre(&pose_centred);
    let branch_poses = outcome.branch_poses.map(|b| b.as_ref().map(uncentre));
    let ms = |a: Instant, b: Instant| (b - a).as_secs_f64() * 1e3;
    Ok(Inference {
        pose,
        pose_centred,
        branch_poses,
        pose_step: outcome,
        predictions,
        timings: InferTimings {
            network_ms: ms(t0, t1),
            pose_ms: ms(t1, t2),
            total_ms: ms(t0, t2),
        },
    })
}

/// The point sets of one registration problem, converted once per sample (owned; borrow them
/// with [`RegistrationData::set`]).
#[derive(Debug, Clone)]
pub struct RegistrationData {
    model_points: Vec<Vector3<f64>>,
    model_normals: Vec<Vector3<f64>>,
    model_chroma: Vec<Option<[f64; 3]>>,
    scene_points: Vec<Vector3<f64>>,
    scene_chroma: Vec<Option<[f64; 3]>>,
    diameter: f64,
}

/// The 0..1 colour of every scene point, read from the normalised crop at its pixel, as a
/// chromaticity.
fn scene_chromaticities(sample: &Sample) -> Vec<Option<[f64; 3]>> {
    let crop = &sample.rgb_crop;
    let (h, w) = (crop.shape()[1], crop.shape()[2]);
    sample
        .choose
        .iter()
        .map(|&i| {
            if i >= h * w {
                return None;
            }
            let (r, c) = (i / w, i % w);
            let ch = |k: usize| f64::from(crop[[k, r, c]] * IMAGENET_STD[k] + IMAGENET_MEAN[k]);
            chromaticity([ch(0), ch(1), ch(2)])
        })
        .collect()
}

impl RegistrationData {
    /// The sample's scene points (camera frame: centroid added back) and pixel colours, and the
    /// object's points, normals and vertex colours.
    pub fn new(sample: &Sample, model: &ObjectModel) -> Self {
        Self {
            model_points: vecs(&model.points),
            model_normals: vecs(&model.normals),
            model_chroma: model
                .colors
                .rows()
                .into_iter()
                .map(|c| chromaticity([f64::from(c[0]), f64::from(c[1]), f64::from(c[2])]))
                .collect(),
            scene_points: vecs(&sample.scene_points)
                .into_iter()
                .map(|p| p + sample.centroid)
                .collect(),
            scene_chroma: scene_chromaticities(sample),
            diameter: model.diameter,
        }
    }

    /// The borrowed view the solver takes.
    pub fn set(&self) -> RegistrationSet<'_> {
        RegistrationSet {
            model_points: &self.model_points,
            model_normals: &self.model_normals,
            model_chroma: &self.model_chroma,
            scene_points: &self.scene_points,
            scene_chroma: &self.scene_chroma,
            diameter: self.diameter,
        }
    }

    /// Scene points of this set.
    pub fn scene_len(&self) -> usize {
        self.scene_points.len()
    }
}

/// The solver's parameters from the checkpoint's pose config.
pub fn refine_params(cfg: &PoseConfig) -> RefineParams {
    RefineParams {
        starts: cfg.icp_starts.max(1),
        colour_weight: cfg.icp_colour_weight,
        tie: cfg.icp_tie,
        max_iterations: cfg.icp_iterations,
        ..RefineParams::default()
    }
}

/// The registration start: the network's pose, or (`icp_init = centroid`, registration without
/// the network) the identity rotation at the scene points' centroid.
pub fn registration_base(
    cfg: &PoseConfig,
    network_pose: &ModelToCamera,
    sample: &Sample,
) -> ModelToCamera {
    match cfg.icp_init {
        IcpInit::Network => *network_pose,
        IcpInit::Centroid => ModelToCamera::new(Matrix3::identity(), sample.centroid),
        IcpInit::Seeded => *network_pose,
    }
}

/// Registration of a network estimate on the sample (and on the fine point sets when given).
///
/// # Errors
/// The solver's errors ([`bipose_pose::PoseError`]) as [`ModelError::Registration`].
pub fn register(
    cfg: &PoseConfig,
    network_pose: &ModelToCamera,
    sample: &Sample,
    model: &ObjectModel,
    fine: Option<(&Sample, &ObjectModel)>,
) -> Result<RefineOutcome> {
    let base = registration_base(cfg, network_pose, sample);
    let coarse = RegistrationData::new(sample, model);
    let fine = fine.map(|(s, m)| RegistrationData::new(s, m));
    let fine_set = fine.as_ref().map(RegistrationData::set);
    refine_multi_start(&base, &coarse.set(), fine_set.as_ref(), &refine_params(cfg))
        .map_err(ModelError::Registration)
}

/// Candidates of the pose step offered as seeds (besides the fused and branch poses and the flips).
pub const SEED_CANDIDATES: usize = 6;
/// A candidate seed is taken only this far (degrees) from every seed before it.
pub const SEED_MIN_ANGLE_DEG: f64 = 30.0;

/// The seeds of a network inference (camera frame): see [`bipose_pose::seeded::network_seeds`].
pub fn seeds_of(inf: &Inference, sample: &Sample, model: &ObjectModel) -> Vec<Seed> {
    let uncentre =
        |p: &ModelToCamera| ModelToCamera::new(p.cam_r_model, p.cam_t_model + sample.centroid);
    let cands: Vec<ModelToCamera> = inf
        .pose_step
        .candidates
        .iter()
        .flatten()
        .map(uncentre)
        .collect();
    let pts = vecs(&model.points);
    let centroid = if pts.is_empty() {
        Vector3::zeros()
    } else {
        pts.iter().sum::<Vector3<f64>>() / pts.len() as f64
    };
    network_seeds(
        &inf.pose,
        &inf.branch_poses,
        &cands,
        &centroid,
        SEED_CANDIDATES,
        SEED_MIN_ANGLE_DEG,
    )
}

/// Seeded registration of a network inference (`pose.icp_init = seeded`): its seeds refined,
/// the wide search from the network's pose as the fallback.
///
/// # Errors
/// The solver's errors as [`ModelError::Registration`].
pub fn register_seeded(
    cfg: &PoseConfig,
    inf: &Inference,
    sample: &Sample,
    model: &ObjectModel,
    fine: Option<(&Sample, &ObjectModel)>,
) -> Result<SeededOutcome> {
    let coarse = RegistrationData::new(sample, model);
    let fine = fine.map(|(s, m)| RegistrationData::new(s, m));
    let fine_set = fine.as_ref().map(RegistrationData::set);
    let params = SeededParams {
        refine: refine_params(cfg),
        accept: cfg.icp_accept,
        fine_seeds: cfg.icp_fine_seeds,
    };
    refine_seeded(
        &seeds_of(inf, sample, model),
        &inf.pose,
        &coarse.set(),
        fine_set.as_ref(),
        &params,
    )
    .map_err(ModelError::Registration)
}

/// The confidence score from the fused candidates' spread (degrees): `1 / (1 + spread/10)`, 1 when
/// every candidate agrees, ½ at 10° of spread, 0 when undefined.
pub fn confidence(spread_deg: f64) -> f64 {
    if spread_deg.is_finite() {
        1.0 / (1.0 + spread_deg.max(0.0) / 10.0)
    } else {
        0.0
    }
}

/// One estimate: the network's (the paper's method) and, when registration ran, the refined one.
#[derive(Debug, Clone)]
pub struct Estimate {
    /// The network's inference (its pose, the pose step's diagnostics, timings).
    pub network: Inference,
    /// The registration outcome, when it ran.
    pub refined: Option<RefineOutcome>,
    /// With `pose.icp_init = seeded`: which seed won, or whether the fallback did.
    pub seeded: Option<SeededOutcome>,
    /// The confidence ([`confidence`] of the network's candidate spread).
    pub score: f64,
    /// Milliseconds of the registration (0 when it did not run).
    pub refine_ms: f64,
}

impl Estimate {
    /// The final pose: the registered one when registration ran, else the network's.
    pub fn pose(&self) -> ModelToCamera {
        self.refined.map_or(self.network.pose, |r| r.pose)
    }
}

/// The inputs of one estimate that stay the same across samples.
pub struct Estimator<'a> {
    /// The network.
    pub net: &'a Network,
    /// Its weights.
    pub store: &'a ParamStore,
    /// Run registration after the network.
    pub register: bool,
}

impl Estimator<'_> {
    /// Network → pose step → optional registration for one sample.
    ///
    /// # Errors
    /// The network's or the pose step's error ([`infer`]) or the registration's
    /// ([`ModelError::Registration`]).
    pub fn estimate(
        &self,
        sample: &Sample,
        model: &ObjectModel,
        cache: &ModelCache,
        fine: Option<(&Sample, &ObjectModel)>,
    ) -> Result<Estimate> {
        let network = infer(self.net, self.store, sample, model, cache)?;
        let t = std::time::Instant::now();
        let pc = &self.net.cfg.pose;
        let (refined, seeded) = match (self.register, pc.icp_init) {
            (false, _) => (None, None),
            (true, IcpInit::Seeded) => {
                let s = register_seeded(pc, &network, sample, model, fine)?;
                let r = RefineOutcome {
                    pose: s.pose,
                    start: match s.winner {
                        bipose_pose::Winner::Seed(i) => i,
                        bipose_pose::Winner::Fallback => usize::MAX,
                    },
                    score: s.score,
                    iterations: s.iterations,
                    fine: fine.is_some(),
                };
                (Some(r), Some(s))
            }
            (true, _) => (
                Some(register(pc, &network.pose, sample, model, fine)?),
                None,
            ),
        };
        let refine_ms = if self.register {
            t.elapsed().as_secs_f64() * 1e3
        } else {
            0.0
        };
        Ok(Estimate {
            score: confidence(network.pose_step.spread_deg),
            network,
            refined,
            seeded,
            refine_ms,
        })
    }
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;
    use crate::network::ModelInput;
    use crate::synthetic::{object, pose, sample};
    use crate::ModelConfig;
    use bipose_tensor::seeded_rng;

    #[test]
    fn the_estimator_is_the_network_pose_then_the_registration() {
        let cfg = ModelConfig::tiny();
        let mut store = ParamStore::new();
        let net = Network::new(&cfg, &mut store, &mut seeded_rng(3)).unwrap();
        let obj = object(cfg.object_ids[0], cfg.n_points, 10);
        let s = sample(
            &cfg,
            &obj,
            &pose([0.3, -0.4, 0.2], [0.02, -0.01, 0.55]),
            100,
        );
        let input = ModelInput::from_object(&cfg, &obj).unwrap();
        let cache = ModelCache::build(&net, &store, obj.obj_id, &input).unwrap();
        let inf = infer(&net, &store, &s, &obj, &cache).unwrap();
        let plain = Estimator {
            net: &net,
            store: &store,
            register: false,
        };
        let e = plain.estimate(&s, &obj, &cache, None).unwrap();
        assert!(e.refined.is_none() && e.refine_ms == 0.0);
        assert_eq!(e.pose(), inf.pose);
        assert_eq!(e.score, confidence(inf.pose_step.spread_deg));
        let refined = Estimator {
            register: true,
            ..plain
        }
        .estimate(&s, &obj, &cache, None)
        .unwrap();
        assert_eq!(refined.network.pose, inf.pose);
        let r = register(&cfg.pose, &inf.pose, &s, &obj, None).unwrap();
        assert_eq!(refined.pose(), r.pose);
        // A model of another object than the sample is an input error, not a pose.
        let other = object(cfg.object_ids[1], cfg.n_points, 11);
        assert!(matches!(
            plain.estimate(&s, &other, &cache, None),
            Err(ModelError::Input { .. })
        ));
    }

    #[test]
    fn confidence_falls_with_the_spread() {
        assert!((confidence(0.0) - 1.0).abs() < 1e-12);
        assert!((confidence(10.0) - 0.5).abs() < 1e-12);
        assert_eq!(confidence(f64::NAN), 0.0);
    }
}
