//! The one estimation path of `eval`, `infer`, the demo and validation during training:
//! network ([`bipose_model::infer()`]: forward pass + pose step, the paper's method) → optional
//! registration ([`bipose_pose::refine::refine_multi_start`], bipose's addition, configured by
//! `pose.icp*`).
//!
//! An estimate that fails is an [`AppError`] with the reason; callers count and log it, they
//! never turn it into a silent miss.

use crate::error::{AppError, AppResult};
use bipose_data::preprocess::crop::{IMAGENET_MEAN, IMAGENET_STD};
use bipose_data::{ObjectModel, Sample};
use bipose_geom::ModelToCamera;
use bipose_model::config::{IcpInit, PoseConfig};
use bipose_model::{Inference, ModelCache, Network};
use bipose_pose::refine::{
    chromaticity, refine_multi_start, RefineOutcome, RefineParams, RegistrationSet,
};
use bipose_tensor::ParamStore;
use nalgebra::{Matrix3, Vector3};
use ndarray::Array2;

/// The rows of an `[n, 3]` array as f64 vectors.
///
/// # Shapes
/// `a: [n, 3]` → n vectors.
pub fn vecs(a: &Array2<f32>) -> Vec<Vector3<f64>> {
    a.outer_iter()
        .map(|r| Vector3::new(f64::from(r[0]), f64::from(r[1]), f64::from(r[2])))
        .collect()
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
    }
}

/// Registration of a network estimate on the sample (and on the fine point sets when given).
///
/// # Errors
/// The solver's errors ([`bipose_pose::PoseError`]) as [`AppError::Pose`].
pub fn register(
    cfg: &PoseConfig,
    network_pose: &ModelToCamera,
    sample: &Sample,
    model: &ObjectModel,
    fine: Option<(&Sample, &ObjectModel)>,
) -> AppResult<RefineOutcome> {
    let base = registration_base(cfg, network_pose, sample);
    let coarse = RegistrationData::new(sample, model);
    let fine = fine.map(|(s, m)| RegistrationData::new(s, m));
    let fine_set = fine.as_ref().map(RegistrationData::set);
    Ok(refine_multi_start(
        &base,
        &coarse.set(),
        fine_set.as_ref(),
        &refine_params(cfg),
    )?)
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
    /// The network's or the pose step's error ([`AppError::Model`]) or the solver's
    /// ([`AppError::Pose`]).
    pub fn estimate(
        &self,
        sample: &Sample,
        model: &ObjectModel,
        cache: &ModelCache,
        fine: Option<(&Sample, &ObjectModel)>,
    ) -> AppResult<Estimate> {
        let network = bipose_model::infer(self.net, self.store, sample, model, cache)?;
        let t = std::time::Instant::now();
        let refined = if self.register {
            Some(register(
                &self.net.cfg.pose,
                &network.pose,
                sample,
                model,
                fine,
            )?)
        } else {
            None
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
            refine_ms,
        })
    }
}

impl From<bipose_pose::PoseError> for AppError {
    fn from(e: bipose_pose::PoseError) -> Self {
        AppError::Pose(e.to_string())
    }
}
