//! One network input: one object instance in one RGB-D frame, preprocessed as
//! architecture.md §2 describes, and the per-object model points.

use bipose_geom::ModelToCamera;
use nalgebra::Vector3;
use ndarray::{Array2, Array3};

/// Where a sample came from.
#[derive(Debug, Clone, PartialEq, Eq, Hash)]
pub struct SampleOrigin {
    /// BOP scene id (or LineMOD folder number).
    pub scene_id: u32,
    /// Image id within the scene.
    pub im_id: u32,
    /// Index of the instance in the image's GT list.
    pub gt_idx: u32,
}

/// A preprocessed sample.
///
/// # Shapes
/// `rgb_crop [3, S, S]`, `scene_points [N, 3]`, `scene_normals [N, 3]`, `choose [N]`.
#[derive(Debug, Clone)]
pub struct Sample {
    /// Object id (dataset numbering, e.g. BOP obj_id).
    pub obj_id: u32,
    /// Colour crop resized to `crop_size`², channels first, normalised per
    /// channel with the ImageNet mean/std on the 0..1 scale.
    pub rgb_crop: Array3<f32>,
    /// Scene points in metres, camera frame minus `centroid`.
    pub scene_points: Array2<f32>,
    /// Unit scene normals, oriented toward the camera.
    pub scene_normals: Array2<f32>,
    /// Flat pixel index (row-major, `v·S + u`) of each scene point in the resized crop.
    pub choose: Vec<usize>,
    /// Mean of the sampled scene points, camera frame, metres.
    pub centroid: Vector3<f64>,
    /// Ground-truth pose in the **camera** frame (not centred), when known.
    pub gt: Option<ModelToCamera>,
    /// Object diameter, metres.
    pub diameter: f64,
    /// Whether the object is symmetric (ADD-S instead of ADD).
    pub symmetric: bool,
    /// Where the sample came from.
    pub origin: SampleOrigin,
}

/// The per-object model points the network sees, cached per object.
///
/// # Shapes
/// `points [N, 3]`, `normals [N, 3]`, `colors [N, 3]`.
#[derive(Debug, Clone)]
pub struct ObjectModel {
    /// Object id.
    pub obj_id: u32,
    /// A fixed farthest-point sample of the model surface, metres, model frame, fixed order.
    pub points: Array2<f32>,
    /// Unit normals at `points`.
    pub normals: Array2<f32>,
    /// Vertex colours at `points`, 0..1.
    pub colors: Array2<f32>,
    /// Points for the ADD / ADD-S metrics (all mesh vertices), metres.
    pub eval_points: Vec<Vector3<f64>>,
    /// Object diameter, metres.
    pub diameter: f64,
    /// Whether the object is symmetric.
    pub symmetric: bool,
}
