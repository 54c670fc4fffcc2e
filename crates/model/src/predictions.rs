//! The network's per-point outputs as plain arrays ([`Predictions`]), copied out of a graph's
//! [`Outputs`] for the pose step.

use crate::error::{ModelError, Result};
use crate::network::Outputs;
use ndarray::{Array2, Ix2};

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
    ///
    /// # Errors
    /// [`ModelError::Numeric`] for an output that is not two-dimensional.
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
