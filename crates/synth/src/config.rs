//! The generator's configuration: [`SynthConfig`] and its parts, all with
//! `Default` and serde (every field optional in a config file).
//!
//! Units: metres for distances, degrees for angles, millimetres for depth
//! noise, 0..1 for colours.
//!
//! ```
//! use bipose_synth::config::SynthConfig;
//! let cfg: SynthConfig = serde_json::from_str(r#"{"test_per_object": 5, "visib_range": [0.3, 0.9]}"#).unwrap();
//! assert_eq!(cfg.test_per_object, 5);
//! assert_eq!(cfg.visib_range, Some((0.3, 0.9)));
//! assert!(cfg.validate().is_ok());
//! ```

use std::path::PathBuf;

use bipose_data::source::YcbSymmetric;
use bipose_geom::CameraIntrinsics;
use serde::{Deserialize, Serialize};

use crate::error::SynthError;

/// Where the object meshes come from.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum ModelSource {
    /// The eight built-in objects of [`crate::procedural`].
    #[default]
    Procedural,
    /// A BOP `models/` folder: `obj_NNNNNN.ply` in mm, optional `models_info.json`
    /// (its symmetries are kept; diameters and boxes are recomputed).
    Dir(PathBuf),
}

/// Depth noise: `z' = z + σ(z)·ε` with `σ = sigma_base_mm + sigma_quad_mm·z²` (z in m) and
/// `ε` a unit normal that may be spatially smooth, missing pixels (anywhere, at grazing angles,
/// near depth edges), edge bleed and flying pixels, outliers behind the surface and disparity
/// quantisation ([`crate::noise`]).
///
/// In a config file: a generator config without `depth_noise` gets [`DepthNoise::default`], the
/// model fitted to real depth. A `depth_noise` object that names only the fields of the model
/// before the fit (as every config and run folder written before it does) reads the parts it
/// does not name as off ([`DepthNoise::legacy`]'s values), so such files render the same bytes
/// as before.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct DepthNoise {
    /// Off: the depth is the rounded rendered depth.
    pub enabled: bool,
    /// Constant term of σ, mm.
    pub sigma_base_mm: f64,
    /// Quadratic term of σ, mm per m².
    pub sigma_quad_mm: f64,
    /// Surfaces seen at more than this angle from their normal may lose depth, degrees.
    pub grazing_angle_deg: f64,
    /// Probability that a grazing pixel is dropped.
    pub grazing_dropout: f64,
    /// A pixel whose 4-neighbour differs by more than this is a depth edge, mm.
    pub edge_threshold_mm: f64,
    /// Probability that a depth-edge pixel is dropped.
    pub edge_dropout: f64,
    /// Depths beyond this read as missing, metres.
    pub max_range_m: f64,
    /// Spatially smooth noise: radius of the double box blur of white noise that makes the
    /// correlated part of `ε`, pixels (0: white noise, the model before the real-depth fit).
    #[serde(default = "legacy::correlated_radius_px")]
    pub correlated_radius_px: usize,
    /// Share of the noise variance in the correlated part (the rest is white).
    #[serde(default = "legacy::correlated_share")]
    pub correlated_share: f64,
    /// Disparity quantisation: depth levels `q·z²` mm apart (z in m; uniform in `1/z`), mm per
    /// m²; 0: none (the depth is always stored in whole mm).
    #[serde(default = "legacy::disparity_step_mm")]
    pub disparity_step_mm: f64,
    /// The dropout and outlier decisions read a smooth uniform field of this blur radius, so
    /// that holes come in blobs, pixels (0: independent per pixel).
    #[serde(default = "legacy::dropout_radius_px")]
    pub dropout_radius_px: usize,
    /// Probability that any pixel is missing.
    #[serde(default = "legacy::base_dropout")]
    pub base_dropout: f64,
    /// Grazing dropout rises linearly from 0 at `grazing_angle_deg` to `grazing_dropout` at
    /// 90° (false: `grazing_dropout` for every angle beyond `grazing_angle_deg`).
    #[serde(default = "legacy::grazing_ramp")]
    pub grazing_ramp: bool,
    /// Depth-edge dropout within this many pixels of a depth edge, with probability
    /// `edge_dropout·exp(−(d − 1)/edge_decay_px)` at distance d (0: only the pixels beside
    /// the edge, with probability `edge_dropout`).
    #[serde(default = "legacy::edge_band_px")]
    pub edge_band_px: usize,
    /// Decay length of the edge dropout, pixels.
    #[serde(default = "legacy::edge_decay_px")]
    pub edge_decay_px: f64,
    /// Edge bleed: a pixel on the near side of a depth edge (a pixel farther by more than
    /// `edge_threshold_mm` within `bleed_band_px`) shows the farthest depth there with
    /// probability `bleed_prob·exp(−(d − 1)/bleed_decay_px)` at distance d from the edge.
    #[serde(default = "legacy::bleed_prob")]
    pub bleed_prob: f64,
    /// Largest bleed distance, pixels (0: no bleed).
    #[serde(default = "legacy::bleed_band_px")]
    pub bleed_band_px: usize,
    /// Decay length of the bleed, pixels.
    #[serde(default = "legacy::bleed_decay_px")]
    pub bleed_decay_px: f64,
    /// Share of the bled pixels that take a depth uniformly between theirs and the far one
    /// (flying pixels) instead of the far one.
    #[serde(default = "legacy::flying_share")]
    pub flying_share: f64,
    /// Probability that a pixel lies behind its surface by `outlier_median_mm·exp(s·n)`,
    /// `n ~ N(0, 1)`, `s = outlier_log_sigma` (a log-normal depth).
    #[serde(default = "legacy::outlier_prob")]
    pub outlier_prob: f64,
    /// Median depth of the outliers behind the surface, mm.
    #[serde(default = "legacy::outlier_median_mm")]
    pub outlier_median_mm: f64,
    /// Log-normal spread of the outlier depth.
    #[serde(default = "legacy::outlier_log_sigma")]
    pub outlier_log_sigma: f64,
    /// Sensor smoothing of the surface itself: the clean depth is filtered with a Gaussian of
    /// this σ, pixels, along rows and then along columns, each pass averaging only the
    /// neighbours within `edge_threshold_mm` of the pixel (so object and background do not
    /// mix; that is the bleed's part). Structured-light sensors match image windows, which
    /// rounds creases and corners of the surface; 0: off.
    #[serde(default = "legacy::smooth_sigma_px")]
    pub smooth_sigma_px: f64,
}

/// The values of the parts added by the real-depth fit in [`DepthNoise::legacy`] (off): what a
/// `depth_noise` object that does not name them reads.
mod legacy {
    pub fn correlated_radius_px() -> usize {
        0
    }
    pub fn correlated_share() -> f64 {
        0.0
    }
    pub fn disparity_step_mm() -> f64 {
        0.0
    }
    pub fn dropout_radius_px() -> usize {
        0
    }
    pub fn base_dropout() -> f64 {
        0.0
    }
    pub fn grazing_ramp() -> bool {
        false
    }
    pub fn edge_band_px() -> usize {
        0
    }
    pub fn edge_decay_px() -> f64 {
        1.0
    }
    pub fn bleed_prob() -> f64 {
        0.0
    }
    pub fn bleed_band_px() -> usize {
        0
    }
    pub fn bleed_decay_px() -> f64 {
        1.0
    }
    pub fn flying_share() -> f64 {
        0.0
    }
    pub fn outlier_prob() -> f64 {
        0.0
    }
    pub fn outlier_median_mm() -> f64 {
        100.0
    }
    pub fn outlier_log_sigma() -> f64 {
        0.5
    }
    pub fn smooth_sigma_px() -> f64 {
        0.0
    }
}

impl Default for DepthNoise {
    /// Fitted to the real depth of the YCB-Video training videos 0000–0002 (`bipose
    /// sensor-fit`, `benchmarks/sensor-fit.md`); [`DepthNoise::legacy`] is the model before.
    fn default() -> Self {
        Self {
            enabled: true,
            sigma_base_mm: FIT_SIGMA_BASE_MM,
            sigma_quad_mm: FIT_SIGMA_QUAD_MM,
            grazing_angle_deg: FIT_GRAZING_ANGLE_DEG,
            grazing_dropout: FIT_GRAZING_DROPOUT,
            edge_threshold_mm: 20.0,
            edge_dropout: FIT_EDGE_DROPOUT,
            max_range_m: 4.0,
            correlated_radius_px: FIT_CORRELATED_RADIUS_PX,
            correlated_share: FIT_CORRELATED_SHARE,
            disparity_step_mm: 0.0,
            dropout_radius_px: FIT_CORRELATED_RADIUS_PX,
            base_dropout: FIT_BASE_DROPOUT,
            grazing_ramp: true,
            edge_band_px: 10,
            edge_decay_px: FIT_EDGE_DECAY_PX,
            bleed_prob: FIT_BLEED_PROB,
            bleed_band_px: 6,
            bleed_decay_px: FIT_BLEED_DECAY_PX,
            flying_share: FIT_FLYING_SHARE,
            outlier_prob: FIT_OUTLIER_PROB,
            outlier_median_mm: FIT_OUTLIER_MEDIAN_MM,
            outlier_log_sigma: FIT_OUTLIER_LOG_SIGMA,
            smooth_sigma_px: 0.0,
        }
    }
}

// The fitted defaults (see `DepthNoise::default`): `bipose sensor-fit --dataset ycbv --root
// ../shared/data/ycbv` on the 60 training frames (videos 0000–0002), the measured fit
// calibrated by simulation (3 rounds), rounded; `crates/synth/tests/sensor_fit.rs` refits
// them on six training frames and checks them.
/// σ0 of the fit, mm.
pub const FIT_SIGMA_BASE_MM: f64 = 0.53;
/// σ2 of the fit, mm per m².
pub const FIT_SIGMA_QUAD_MM: f64 = 2.09;
/// Start of the grazing ramp, degrees.
pub const FIT_GRAZING_ANGLE_DEG: f64 = 61.4;
/// Grazing dropout at 90°.
pub const FIT_GRAZING_DROPOUT: f64 = 0.40;
/// Edge dropout beside the edge.
pub const FIT_EDGE_DROPOUT: f64 = 0.27;
/// Edge dropout decay, pixels.
pub const FIT_EDGE_DECAY_PX: f64 = 4.4;
/// Correlated-noise blur radius, pixels.
pub const FIT_CORRELATED_RADIUS_PX: usize = 4;
/// Correlated share of the noise variance.
pub const FIT_CORRELATED_SHARE: f64 = 1.0;
/// Dropout anywhere.
pub const FIT_BASE_DROPOUT: f64 = 0.0175;
/// Bleed probability beside the edge.
pub const FIT_BLEED_PROB: f64 = 0.68;
/// Bleed decay, pixels.
pub const FIT_BLEED_DECAY_PX: f64 = 2.14;
/// Flying share of the bled pixels.
pub const FIT_FLYING_SHARE: f64 = 0.042;
/// In-mask outliers behind the surface.
pub const FIT_OUTLIER_PROB: f64 = 0.0014;
/// Their median depth behind the surface, mm.
pub const FIT_OUTLIER_MEDIAN_MM: f64 = 110.0;
/// Their log-normal spread.
pub const FIT_OUTLIER_LOG_SIGMA: f64 = 0.54;

impl DepthNoise {
    /// No noise at all.
    pub fn none() -> Self {
        Self {
            enabled: false,
            ..Self::default()
        }
    }

    /// The model before the real-depth fit: white noise `σ = 1 + 1.5·z²` mm, dropout beyond
    /// 78° (0.7) and beside depth edges (0.5), nothing else (the same bytes as that model).
    pub fn legacy() -> Self {
        Self {
            enabled: true,
            sigma_base_mm: 1.0,
            sigma_quad_mm: 1.5,
            grazing_angle_deg: 78.0,
            grazing_dropout: 0.7,
            edge_threshold_mm: 20.0,
            edge_dropout: 0.5,
            max_range_m: 4.0,
            correlated_radius_px: legacy::correlated_radius_px(),
            correlated_share: legacy::correlated_share(),
            disparity_step_mm: legacy::disparity_step_mm(),
            dropout_radius_px: legacy::dropout_radius_px(),
            base_dropout: legacy::base_dropout(),
            grazing_ramp: legacy::grazing_ramp(),
            edge_band_px: legacy::edge_band_px(),
            edge_decay_px: legacy::edge_decay_px(),
            bleed_prob: legacy::bleed_prob(),
            bleed_band_px: legacy::bleed_band_px(),
            bleed_decay_px: legacy::bleed_decay_px(),
            flying_share: legacy::flying_share(),
            outlier_prob: legacy::outlier_prob(),
            outlier_median_mm: legacy::outlier_median_mm(),
            outlier_log_sigma: legacy::outlier_log_sigma(),
            smooth_sigma_px: legacy::smooth_sigma_px(),
        }
    }

    /// Whether any part beyond the legacy model is on.
    pub fn has_real_sensor_parts(&self) -> bool {
        (self.correlated_radius_px > 0 && self.correlated_share > 0.0)
            || self.smooth_sigma_px > 0.0
            || self.disparity_step_mm > 0.0
            || self.dropout_radius_px > 0
            || self.base_dropout > 0.0
            || self.grazing_ramp
            || self.edge_band_px > 0
            || (self.bleed_prob > 0.0 && self.bleed_band_px > 0)
            || self.outlier_prob > 0.0
    }
}

/// Colour noise: per-image gain and bias, per-pixel Gaussian noise (0..1 scale).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct ColorNoise {
    /// Off: the shaded colour is quantised as is.
    pub enabled: bool,
    /// Per-pixel, per-channel standard deviation.
    pub sigma: f64,
    /// Per-image, per-channel gain range.
    pub gain_range: (f64, f64),
    /// Per-image bias range.
    pub bias_range: (f64, f64),
}

impl Default for ColorNoise {
    fn default() -> Self {
        Self {
            enabled: true,
            sigma: 0.015,
            gain_range: (0.85, 1.15),
            bias_range: (-0.04, 0.04),
        }
    }
}

impl ColorNoise {
    /// No noise at all.
    pub fn none() -> Self {
        Self {
            enabled: false,
            ..Self::default()
        }
    }
}

/// Viewpoints as in LineMOD: an object upright on a table seen from the upper
/// hemisphere, with an in-plane rotation and the object anywhere near the centre.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct ViewConfig {
    /// Elevation above the table plane, degrees (0 = horizontal, < 90).
    pub elevation_range_deg: (f64, f64),
    /// Rotation about the optical axis, degrees.
    pub inplane_range_deg: (f64, f64),
    /// The object centre projects within this fraction of the half image size of the centre.
    pub centre_jitter: f64,
    /// Minimum number of object pixels (rendered alone) for a usable frame.
    pub min_pixels: usize,
    /// Probability that the object stands as its model frame has it (model z up, as BOP's
    /// LineMOD meshes); otherwise it rests on one of its five other axis-aligned faces
    /// (model −z, ±x or ±y up, equally likely), as objects lie in YCB-Video. 1 (the default)
    /// draws no rest face, so older configurations render the same frames.
    pub upright_prob: f64,
}

impl Default for ViewConfig {
    fn default() -> Self {
        Self {
            elevation_range_deg: (10.0, 80.0),
            inplane_range_deg: (-45.0, 45.0),
            centre_jitter: 0.5,
            min_pixels: 200,
            upright_prob: 1.0,
        }
    }
}

/// Ambient + Lambert lighting with a random light direction.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct LightConfig {
    /// Ambient intensity range.
    pub ambient_range: (f64, f64),
    /// Diffuse intensity range.
    pub diffuse_range: (f64, f64),
    /// Maximum angle of the light from the optical axis (toward the camera), degrees.
    pub max_angle_deg: f64,
}

impl Default for LightConfig {
    fn default() -> Self {
        Self {
            ambient_range: (0.25, 0.5),
            diffuse_range: (0.5, 0.9),
            max_angle_deg: 60.0,
        }
    }
}

/// Backgrounds: a textured table plane under the object and a textured wall
/// behind it; pixels that hit neither show image-space noise and have no depth.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct BackgroundConfig {
    /// Probability of the table plane.
    pub table_prob: f64,
    /// Probability of the back wall.
    pub wall_prob: f64,
    /// Distance of the wall behind the object, metres.
    pub wall_distance_range: (f64, f64),
    /// Texture feature size range, metres (plane textures).
    pub texture_scale_range: (f64, f64),
}

impl Default for BackgroundConfig {
    fn default() -> Self {
        Self {
            table_prob: 0.9,
            wall_prob: 0.7,
            wall_distance_range: (0.3, 1.2),
            texture_scale_range: (0.01, 0.15),
        }
    }
}

/// Occluders between the camera and the target (used when `visib_range` is set).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct OccluderConfig {
    /// Number of occluders per frame (inclusive range).
    pub count_range: (usize, usize),
    /// Probability that an occluder is one of the other models rather than a primitive.
    pub model_prob: f64,
    /// Occluder centre depth as a fraction of the target's depth.
    pub depth_fraction_range: (f64, f64),
    /// Occluder size as a fraction of the target diameter (primitives).
    pub size_range: (f64, f64),
    /// Placements tried per viewpoint.
    pub tries_per_view: usize,
}

impl Default for OccluderConfig {
    fn default() -> Self {
        Self {
            count_range: (1, 2),
            model_prob: 0.5,
            depth_fraction_range: (0.6, 0.88),
            size_range: (0.35, 0.9),
            tries_per_view: 25,
        }
    }
}

/// Everything `generate_dataset` needs.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct SynthConfig {
    /// Object meshes.
    pub models: ModelSource,
    /// Output dataset root.
    pub out: PathBuf,
    /// Frames per object written to `train/`.
    pub train_per_object: usize,
    /// Frames per object written to `test/`.
    pub test_per_object: usize,
    /// Visible-fraction range of the target; `None` = no occluders.
    pub visib_range: Option<(f64, f64)>,
    /// Dataset seed.
    pub seed: u64,
    /// Camera (default: LineMOD, 640×480).
    pub camera: CameraIntrinsics,
    /// Camera-to-object-centre distance range, metres (default 0.6–1.1, as LineMOD).
    pub distance_range: (f64, f64),
    /// Viewpoint sampling.
    pub view: ViewConfig,
    /// Depth noise.
    pub depth_noise: DepthNoise,
    /// Colour noise.
    pub color_noise: ColorNoise,
    /// Lighting.
    pub light: LightConfig,
    /// Background.
    pub background: BackgroundConfig,
    /// Occluders.
    pub occluders: OccluderConfig,
    /// Viewpoints tried per frame before giving up.
    pub max_view_attempts: usize,
    /// Tessellation of the procedural objects.
    pub procedural_detail: usize,
    /// Restrict to these object ids (empty = all).
    pub obj_ids: Vec<u32>,
    /// Also write `mask/` (the object rendered alone).
    pub write_full_masks: bool,
    /// Near plane, metres.
    pub near: f64,
    /// For a YCB-Video `models/` folder: which classes are symmetric (their symmetry is
    /// fitted to the mesh, [`crate::symmetry_fit`]); `posecnn` (default) or `bop`.
    pub ycb_symmetric: YcbSymmetric,
}

impl Default for SynthConfig {
    fn default() -> Self {
        Self {
            models: ModelSource::Procedural,
            out: PathBuf::from("synth_out"),
            train_per_object: 0,
            test_per_object: 10,
            visib_range: None,
            seed: 0,
            camera: CameraIntrinsics::linemod(),
            distance_range: (0.6, 1.1),
            view: ViewConfig::default(),
            depth_noise: DepthNoise::default(),
            color_noise: ColorNoise::default(),
            light: LightConfig::default(),
            background: BackgroundConfig::default(),
            occluders: OccluderConfig::default(),
            max_view_attempts: 40,
            procedural_detail: 1,
            obj_ids: Vec::new(),
            write_full_masks: true,
            near: 0.05,
            ycb_symmetric: YcbSymmetric::default(),
        }
    }
}

fn check_range(field: &'static str, r: (f64, f64), lo: f64, hi: f64) -> Result<(), SynthError> {
    if r.0.is_finite() && r.1.is_finite() && lo <= r.0 && r.0 <= r.1 && r.1 <= hi {
        Ok(())
    } else {
        Err(SynthError::config(
            field,
            format!("{lo} ≤ a ≤ b ≤ {hi}"),
            format!("({}, {})", r.0, r.1),
        ))
    }
}

fn check_prob(field: &'static str, p: f64) -> Result<(), SynthError> {
    check_range(field, (p, p), 0.0, 1.0)
}

impl SynthConfig {
    /// Checks every range and count; the first bad field is the error.
    pub fn validate(&self) -> Result<(), SynthError> {
        let c = &self.camera;
        if !(c.width > 0
            && c.height > 0
            && c.fx > 0.0
            && c.fy > 0.0
            && c.cx.is_finite()
            && c.cy.is_finite())
        {
            return Err(SynthError::config(
                "camera",
                "positive size and focal lengths",
                format!("{c:?}"),
            ));
        }
        if !(self.near > 0.0 && self.near.is_finite()) {
            return Err(SynthError::config("near", "> 0", self.near.to_string()));
        }
        check_range("distance_range", self.distance_range, self.near * 2.0, 60.0)?;
        check_range(
            "view.elevation_range_deg",
            self.view.elevation_range_deg,
            -89.0,
            89.0,
        )?;
        check_range(
            "view.inplane_range_deg",
            self.view.inplane_range_deg,
            -360.0,
            360.0,
        )?;
        check_prob("view.upright_prob", self.view.upright_prob)?;
        check_range(
            "view.centre_jitter",
            (self.view.centre_jitter, self.view.centre_jitter),
            0.0,
            1.0,
        )?;
        if let Some(r) = self.visib_range {
            check_range("visib_range", r, 0.0, 1.0)?;
        }
        let n = &self.depth_noise;
        if !(n.sigma_base_mm >= 0.0
            && n.sigma_quad_mm >= 0.0
            && n.edge_threshold_mm > 0.0
            && n.max_range_m > 0.0)
        {
            return Err(SynthError::config(
                "depth_noise",
                "non-negative σ terms, positive thresholds",
                format!("{n:?}"),
            ));
        }
        check_prob("depth_noise.grazing_dropout", n.grazing_dropout)?;
        check_prob("depth_noise.edge_dropout", n.edge_dropout)?;
        check_prob("depth_noise.correlated_share", n.correlated_share)?;
        check_prob("depth_noise.base_dropout", n.base_dropout)?;
        check_prob("depth_noise.bleed_prob", n.bleed_prob)?;
        check_prob("depth_noise.flying_share", n.flying_share)?;
        check_prob("depth_noise.outlier_prob", n.outlier_prob)?;
        if !(n.correlated_radius_px <= 64
            && n.dropout_radius_px <= 64
            && n.edge_band_px <= 64
            && n.bleed_band_px <= 64
            && n.edge_decay_px > 0.0
            && n.bleed_decay_px > 0.0
            && n.disparity_step_mm >= 0.0
            && n.disparity_step_mm.is_finite()
            && n.outlier_median_mm >= 0.0
            && n.outlier_log_sigma >= 0.0
            && (0.0..=20.0).contains(&n.smooth_sigma_px))
        {
            return Err(SynthError::config(
                "depth_noise",
                "radii and bands ≤ 64 px, positive decays, non-negative steps and outlier depths, \
                 smooth_sigma_px in 0..=20",
                format!("{n:?}"),
            ));
        }
        check_range(
            "depth_noise.grazing_angle_deg",
            (n.grazing_angle_deg, n.grazing_angle_deg),
            0.0,
            90.0,
        )?;
        let cn = &self.color_noise;
        if cn.sigma.is_nan() || cn.sigma < 0.0 {
            return Err(SynthError::config(
                "color_noise.sigma",
                ">= 0",
                cn.sigma.to_string(),
            ));
        }
        check_range("color_noise.gain_range", cn.gain_range, 0.0, 10.0)?;
        check_range("color_noise.bias_range", cn.bias_range, -1.0, 1.0)?;
        check_range("light.ambient_range", self.light.ambient_range, 0.0, 2.0)?;
        check_range("light.diffuse_range", self.light.diffuse_range, 0.0, 2.0)?;
        check_range(
            "light.max_angle_deg",
            (self.light.max_angle_deg, self.light.max_angle_deg),
            0.0,
            89.0,
        )?;
        let b = &self.background;
        check_prob("background.table_prob", b.table_prob)?;
        check_prob("background.wall_prob", b.wall_prob)?;
        check_range(
            "background.wall_distance_range",
            b.wall_distance_range,
            0.0,
            50.0,
        )?;
        check_range(
            "background.texture_scale_range",
            b.texture_scale_range,
            1e-4,
            10.0,
        )?;
        let o = &self.occluders;
        if !(o.count_range.0 >= 1 && o.count_range.0 <= o.count_range.1 && o.count_range.1 <= 16) {
            return Err(SynthError::config(
                "occluders.count_range",
                "1 ≤ a ≤ b ≤ 16",
                format!("{:?}", o.count_range),
            ));
        }
        check_prob("occluders.model_prob", o.model_prob)?;
        check_range(
            "occluders.depth_fraction_range",
            o.depth_fraction_range,
            0.05,
            0.99,
        )?;
        check_range("occluders.size_range", o.size_range, 0.01, 10.0)?;
        if o.tries_per_view == 0 || self.max_view_attempts == 0 {
            return Err(SynthError::config(
                "max_view_attempts / occluders.tries_per_view",
                ">= 1",
                "0",
            ));
        }
        if self.procedural_detail == 0 || self.procedural_detail > 16 {
            return Err(SynthError::config(
                "procedural_detail",
                "1..=16",
                self.procedural_detail.to_string(),
            ));
        }
        Ok(())
    }
}
