//! Inference on one sample: the network under `Graph::no_grad` with the per-object
//! [`ModelCache`], then the pose step ([`crate::pose_step()`]); the output pose is in the camera frame
//! (centroid added back to the translation).

use crate::error::{ModelError, Result};
use crate::network::{ModelCache, Network, Outputs, SceneInput};
use crate::pose_step::{pose_step, PoseStepOutcome};
use bipose_data::{ObjectModel, Sample};
use bipose_geom::ModelToCamera;
use bipose_nn::Fwd;
use bipose_tensor::{Graph, ParamStore};
use ndarray::{Array2, Ix2};
use std::time::Instant;

/// The network's per-point predictions as plain arrays.
///
/// # Shapes
/// all `[N, 3]` except `quat [N, 4]` and `attention [N, N]`.
#[derive(Debug, Clone)]
pub struct Predictions {
    /// Scene points in the model frame.
    pub s2m_xyz: Array2<f32>,
    /// Scene normals in the model frame.
    pub s2m_nrm: Array2<f32>,
    /// Per-point unit quaternions (w, x, y, z).
    pub quat: Array2<f32>,
    /// Per-point translations (centred camera frame).
    pub trans: Array2<f32>,
    /// Model points in the centred camera frame.
    pub m2s_xyz: Array2<f32>,
    /// Model normals in the camera frame.
    pub m2s_nrm: Array2<f32>,
    /// The attention map (rows: scene points, columns: model points), when the network has one.
    pub attention: Option<Array2<f32>>,
}

impl Predictions {
    /// Copies the values out of a graph's outputs.
    pub fn from_outputs(out: &Outputs<'_>) -> Result<Self> {
        let two = |v: bipose_tensor::Var<'_>| -> Result<Array2<f32>> {
            (*v.value())
                .clone()
                .into_dimensionality::<Ix2>()
                .map_err(|e| ModelError::Numeric {
                    what: "network output",
                    detail: e.to_string(),
                })
        };
        Ok(Self {
            s2m_xyz: two(out.s2m_xyz)?,
            s2m_nrm: two(out.s2m_nrm)?,
            quat: two(out.quat)?,
            trans: two(out.trans)?,
            m2s_xyz: two(out.m2s_xyz)?,
            m2s_nrm: two(out.m2s_nrm)?,
            attention: match out.attention {
                Some(a) => Some(two(a)?),
                None => None,
            },
        })
    }
}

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
