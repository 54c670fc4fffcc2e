//! The network configuration: every size of architecture.md §3 and every **\[choice\]** as a field,
//! with the named presets `paper`, `cpu` and `tiny`.
//!
//! Configs are plain serde structs (`deny_unknown_fields`), so a misspelt key in a JSON file is an
//! error naming the key; [`ModelConfig::validate`] checks the values and names the offending key.

use crate::error::{ModelError, Result};
use bipose_attention::{AttentionLoss, AttentionMapConfig, PsnConfig, PsnInput, Temperature};
use bipose_nn::{ColourCnnConfig, PointNetFusionConfig};
use bipose_pose::Fusion;
use serde::{Deserialize, Serialize};
use std::path::Path;

/// Where the attention map comes from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum AttentionSource {
    /// The pseudo-siamese network on `[xyz, normal]` (the paper).
    Psn,
    /// The encoders' own features, L2-normalised (GCCN-style, paper Table VI).
    Gccn,
    /// No attention at all (BiCo-Net): no `L_att`, no attention features.
    None,
}

/// How the N×N map enters the heads (architecture §3.8).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum AttentionMode {
    /// Paper-literal: `a_s = M[i, :]`, `a_m = M[:, j]` (N extra channels).
    Rows,
    /// **\[choice\]** `a_s = M·[X_m, N_m, F_m]`, `a_m = M̃ᵀ·[X_s, N_s, F_s]` with `M̃` column-normalised.
    Weighted,
}

/// The attention switches.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct AttentionConfig {
    /// PSN, GCCN-style or none.
    pub source: AttentionSource,
    /// PSN sizes (used when `source = psn`).
    pub psn: PsnConfig,
    /// The softmax temperature.
    pub map: AttentionMapConfig,
    /// Rows or weighted attention features.
    pub mode: AttentionMode,
    /// Attention features fed to the two matching heads (paper Table IV).
    pub for_matching: bool,
    /// Attention features fed to the regression head (paper Table IV).
    pub for_regression: bool,
    /// The attention loss: `mse` (paper-literal `mean (M − W)²`, default) or `kl` (rows of `W`
    /// normalised to distributions, `mean_i KL(W_i ‖ M_i)`; weight `loss.phi[3]`, which for `kl`
    /// should be O(0.1–1), not the paper's 0.01). See `bipose_attention::loss`.
    #[serde(default)]
    pub loss: AttentionLoss,
    /// Exponent `p` of the KL target `W^p / Σ W^p` (1 = plain row normalisation; larger = peakier
    /// target). Only used by `loss = kl`.
    #[serde(default = "default_one")]
    pub kl_target_power: f32,
    /// What the PSN branches see per point: `geometry` (`[xyz, normal]`, the paper's, default)
    /// or `invariant` (rotation-invariant descriptors, ours; needs `psn.in_dim = 14`). See
    /// `bipose_attention::invariant`.
    #[serde(default)]
    pub psn_input: PsnInput,
}

fn default_one() -> f32 {
    1.0
}

/// The rotation output of the regression head (`heads.rotation`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
pub enum RotationRepr {
    /// A unit quaternion per point (4 outputs, paper-literal, default).
    #[default]
    #[serde(rename = "quat")]
    Quat,
    /// The continuous 6D representation (Zhou et al. 2019): two 3-vectors `a`, `b` →
    /// `b₁ = a/‖a‖`, `b₂ = normalize(b − (b₁·b)b₁)`, `b₃ = b₁ × b₂`, `R = [b₁ b₂ b₃]` (columns).
    #[serde(rename = "6d")]
    SixD,
}

impl RotationRepr {
    /// Outputs per point of the rotation part.
    pub fn width(self) -> usize {
        match self {
            RotationRepr::Quat => 4,
            RotationRepr::SixD => 6,
        }
    }
}

/// Widths of the three pooled global features (architecture §3.7).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct GlobalConfig {
    /// `g1 = pool(F_s → h → out)`: `[h, out]` = `[512, 1024]`.
    pub g1: [usize; 2],
    /// `gp = pool(F_s → h → out)`: `[512, 1024]`.
    pub gp: [usize; 2],
    /// `g2 = pool(F_m → h → out)`: `[512, 512]`.
    pub g2: [usize; 2],
}

/// Hidden widths of the heads (`in → 1024 → 512 → 128 → num_obj·k`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct HeadsConfig {
    /// The three hidden widths.
    pub hidden: [usize; 3],
    /// The regression head's rotation output (`quat`, default, or `6d`).
    #[serde(default)]
    pub rotation: RotationRepr,
}

/// The PPF target `W = 1 / (1 + γ₁·d + γ₂·θ_d + γ₃·θ)` (architecture §5).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PpfConfig {
    /// `(γ₁, γ₂, γ₃)` = (100, 50, 50); d in metres, angles in radians.
    pub gamma: [f32; 3],
    /// Use the distance term.
    pub use_d: bool,
    /// Use the normal-to-direction angle term.
    pub use_theta_d: bool,
    /// Use the normal-to-normal angle term.
    pub use_theta: bool,
    /// Treat normals as unoriented (angles folded into `[0, π/2]`).
    pub unoriented_normals: bool,
}

/// How symmetric objects get their correspondence targets after the first epochs.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum SymmetricTargets {
    /// BiCo-Net: the network's own detached regression pose (mean of the per-point poses).
    SelfPose,
    /// **\[choice\]** the symmetry-equivalent GT pose nearest to the network's regression pose.
    NearestSymmetry,
}

/// The loss weights and switches (architecture §4).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LossConfig {
    /// `(φ₁, φ₂, φ₃, φ₄)` for `(L_d, L_s, L_m, L_att)` = (1, 1, 1, 0.01).
    pub phi: [f32; 4],
    /// Weight ε of the normal term inside `L_s` and `L_m` (0.05).
    pub normal_weight: f32,
    /// Model points used by `L_d` (≤ 500); the first ones of the fixed FPS order.
    pub loss_points: usize,
    /// Target rule for symmetric objects.
    pub symmetric_targets: SymmetricTargets,
    /// First epoch (0-based) at which symmetric objects use ADD-S and the symmetric targets (1).
    pub symmetric_from_epoch: usize,
    /// **\[choice\]** Weight of a direct rotation term `L_r = mean_k ‖R_k − R_gt‖_F²` over the
    /// per-point rotations of the regression head, added to `L` (0 = off, the paper). Only for
    /// asymmetric objects (and symmetric ones under `symmetric_targets = nearest_symmetry`, against
    /// the nearest equivalent GT rotation). Unlike `L_d` its gradient does not scale with the
    /// object's size.
    #[serde(default)]
    pub rotation_weight: f32,
}

/// The pose step (architecture §6). In JSON the fusion rule is a name, its parameters separate
/// keys (see `fusion`).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(from = "PoseConfigFile", into = "PoseConfigFile")]
pub struct PoseConfig {
    /// Points of each of the two farthest-point samples per matching branch (100).
    pub num_fps: usize,
    /// Share of the pair candidates kept after scoring (0.1).
    pub keep_fraction: f32,
    /// How the candidates are fused, with the rule's parameters. In JSON `fusion` names the rule
    /// (`mean`: element-wise mean, BiCo-Net, paper-literal; **\[choice\]** `mean_so3`: the mean
    /// projected onto SO(3); `markley`: Markley's quaternion average; `cluster`: the densest
    /// rotation cluster, then its SO(3)-projected mean; **\[choice\]** `best_residual`: every
    /// candidate of every branch scored by one common residual, `bipose_pose::FitSet`, the best
    /// `fusion_top_k` kept, those within `cluster_angle_deg` of the best one averaged), and
    /// `cluster_angle_deg` (degrees, of `cluster` and `best_residual`) and `fusion_top_k` (≥ 1, of
    /// `best_residual`, default 10) are its parameters; rules without them write the defaults.
    pub fusion: Fusion,
    /// Use the regression branch's N per-point candidates.
    pub use_regression: bool,
    /// Use the scene→model matching branch's candidates.
    pub use_s2m: bool,
    /// Use the model→scene matching branch's candidates.
    pub use_m2s: bool,
    /// Seed of the farthest-point samples' first indices (and of the RANSAC triplets).
    pub seed: u64,
    /// **\[choice\]** Add per matching branch the Kabsch/Umeyama pose over all N predicted
    /// correspondences (no normals needed) to the Drost pair candidates (off = paper).
    pub kabsch_all: bool,
    /// **\[choice\]** Per matching branch, this many seeded random triplets of correspondences, each
    /// a Kabsch pose scored by the branch's correspondence residual; the best `keep_fraction` are
    /// candidates, plus a Kabsch refit on the inliers of the best one (residual <
    /// `ransac_inlier_frac`·diameter). 0 = off (paper).
    pub ransac_triplets: usize,
    /// Inlier threshold of the RANSAC refit, as a fraction of the object diameter.
    pub ransac_inlier_frac: f32,
    /// Refine the fused pose with point-to-plane ICP on the scene points (not part of the paper's
    /// method; off in the presets, on in the shipped run configs, see benchmarks/accuracy.md).
    pub icp: bool,
    /// ICP starts (≥ 1): the fused pose, then the fused pose turned by `icp_starts − 1` fixed
    /// rotations spread over SO(3); the refined pose with the best truncated point-to-plane fit
    /// wins (`bipose_pose::refine::refine_multi_start`). 1 = the fused pose only.
    pub icp_starts: usize,
    /// Where ICP starts: the network's pose, or (a baseline without the network's pose) the
    /// identity rotation at the scene points' centroid.
    pub icp_init: IcpInit,
    /// Weight of the colour term in the score that picks the best ICP start (0 = geometry only):
    /// the mean truncated chromaticity difference between each scene point's pixel and its nearest
    /// model point's vertex colour (`bipose_pose::refine::refine_multi_start`). Chromaticity is
    /// `rgb / (r + g + b)`, so shading by a white light does not change it; it tells apart the
    /// near-symmetric poses that geometry alone cannot.
    pub icp_colour_weight: f64,
    /// Scene and model points of the final ICP stage (0 = only the network's N points). With
    /// more, the multi-start search still runs on the network's N points, then its
    /// `bipose_pose::refine::FINE_CANDIDATES` best poses are refined and scored again on
    /// `icp_points` scene points (sampled from the same mask) against `icp_points` model points
    /// (from the mesh): finer registration than N points allow. Needs the object's mesh (the
    /// dataset's `models/`, or `infer --model`).
    pub icp_points: usize,
    /// ICP poses whose score is within this much of the best count as a tie, which goes to the
    /// pose nearest the network's rotation (scores are in units of the truncation distance).
    pub icp_tie: f64,
    /// `icp_init = seeded`: the best seeded fit is accepted when its score is at most this;
    /// above it the wide search runs as a fallback (same score units as `icp_tie`).
    pub icp_accept: f64,
    /// `icp_init = seeded` with `icp_points > 0`: how many of the best coarse seeds are refined
    /// again on the fine point sets (≥ 1).
    pub icp_fine_seeds: usize,
    /// ICP iteration cap per pass of the two-pass refinement (≥ 1).
    pub icp_iterations: usize,
}

/// The name of a fusion rule in a config file (`pose.fusion`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
enum FusionName {
    Mean,
    MeanSo3,
    Markley,
    Cluster,
    BestResidual,
}

/// The JSON form of [`PoseConfig`]: the same keys, with `fusion` a name and the rule's parameters
/// beside it (`cluster_angle_deg`, `fusion_top_k`).
#[derive(Debug, Clone, Copy, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct PoseConfigFile {
    num_fps: usize,
    keep_fraction: f32,
    fusion: FusionName,
    cluster_angle_deg: f32,
    use_regression: bool,
    use_s2m: bool,
    use_m2s: bool,
    seed: u64,
    #[serde(default = "default_top_k")]
    fusion_top_k: usize,
    #[serde(default)]
    kabsch_all: bool,
    #[serde(default)]
    ransac_triplets: usize,
    #[serde(default = "default_inlier_frac")]
    ransac_inlier_frac: f32,
    #[serde(default)]
    icp: bool,
    #[serde(default = "default_icp_starts")]
    icp_starts: usize,
    #[serde(default)]
    icp_init: IcpInit,
    #[serde(default)]
    icp_colour_weight: f64,
    #[serde(default)]
    icp_points: usize,
    #[serde(default = "default_icp_tie")]
    icp_tie: f64,
    #[serde(default = "default_icp_accept")]
    icp_accept: f64,
    #[serde(default = "default_icp_fine_seeds")]
    icp_fine_seeds: usize,
    #[serde(default = "default_icp_iterations")]
    icp_iterations: usize,
}

/// Written for rules without an angle.
const DEFAULT_FUSION_ANGLE_DEG: f32 = 10.0;

impl From<PoseConfigFile> for PoseConfig {
    fn from(f: PoseConfigFile) -> Self {
        let angle_deg = f64::from(f.cluster_angle_deg);
        Self {
            num_fps: f.num_fps,
            keep_fraction: f.keep_fraction,
            fusion: match f.fusion {
                FusionName::Mean => Fusion::Mean,
                FusionName::MeanSo3 => Fusion::MeanSo3,
                FusionName::Markley => Fusion::QuaternionMarkley,
                FusionName::Cluster => Fusion::Cluster { angle_deg },
                FusionName::BestResidual => Fusion::BestResidual {
                    top_k: f.fusion_top_k,
                    angle_deg,
                },
            },
            use_regression: f.use_regression,
            use_s2m: f.use_s2m,
            use_m2s: f.use_m2s,
            seed: f.seed,
            kabsch_all: f.kabsch_all,
            ransac_triplets: f.ransac_triplets,
            ransac_inlier_frac: f.ransac_inlier_frac,
            icp: f.icp,
            icp_starts: f.icp_starts,
            icp_init: f.icp_init,
            icp_colour_weight: f.icp_colour_weight,
            icp_points: f.icp_points,
            icp_tie: f.icp_tie,
            icp_accept: f.icp_accept,
            icp_fine_seeds: f.icp_fine_seeds,
            icp_iterations: f.icp_iterations,
        }
    }
}

impl From<PoseConfig> for PoseConfigFile {
    fn from(p: PoseConfig) -> Self {
        let (fusion, angle, top_k) = match p.fusion {
            Fusion::Mean => (FusionName::Mean, None, None),
            Fusion::MeanSo3 => (FusionName::MeanSo3, None, None),
            Fusion::QuaternionMarkley => (FusionName::Markley, None, None),
            Fusion::Cluster { angle_deg } => (FusionName::Cluster, Some(angle_deg), None),
            Fusion::BestResidual { top_k, angle_deg } => {
                (FusionName::BestResidual, Some(angle_deg), Some(top_k))
            }
        };
        Self {
            num_fps: p.num_fps,
            keep_fraction: p.keep_fraction,
            fusion,
            cluster_angle_deg: angle.map_or(DEFAULT_FUSION_ANGLE_DEG, |a| a as f32),
            use_regression: p.use_regression,
            use_s2m: p.use_s2m,
            use_m2s: p.use_m2s,
            seed: p.seed,
            fusion_top_k: top_k.unwrap_or_else(default_top_k),
            kabsch_all: p.kabsch_all,
            ransac_triplets: p.ransac_triplets,
            ransac_inlier_frac: p.ransac_inlier_frac,
            icp: p.icp,
            icp_starts: p.icp_starts,
            icp_init: p.icp_init,
            icp_colour_weight: p.icp_colour_weight,
            icp_points: p.icp_points,
            icp_tie: p.icp_tie,
            icp_accept: p.icp_accept,
            icp_fine_seeds: p.icp_fine_seeds,
            icp_iterations: p.icp_iterations,
        }
    }
}

fn default_icp_fine_seeds() -> usize {
    bipose_pose::seeded::FINE_SEEDS
}

fn default_icp_iterations() -> usize {
    bipose_pose::refine::ICP_ITERATIONS
}

fn default_top_k() -> usize {
    10
}

fn default_inlier_frac() -> f32 {
    0.1
}

fn default_icp_tie() -> f64 {
    bipose_pose::refine::FIT_TIE
}

fn depth_filter_off(f: &bipose_data::preprocess::depth_filter::DepthFilter) -> bool {
    *f == bipose_data::preprocess::depth_filter::DepthFilter::default()
}

/// Default of `pose.icp_accept`: chosen on synth-lmo-val with weights/synth-lmo, the lowest
/// fallback rate at the wide search's accuracy (benchmarks/registration.md).
pub const DEFAULT_ICP_ACCEPT: f64 = 0.45;

fn default_icp_accept() -> f64 {
    DEFAULT_ICP_ACCEPT
}

fn default_icp_starts() -> usize {
    1
}

/// The initial pose of ICP (`pose.icp_init`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum IcpInit {
    /// The network's fused pose.
    #[default]
    Network,
    /// Identity rotation at the centroid of the scene points (no network pose).
    Centroid,
    /// The network's fused pose and its own alternatives (branch poses, distinct candidates,
    /// 180° flips), each refined; the wide `icp_starts` search from the network's pose runs only
    /// when the best seeded fit scores above `icp_accept`
    /// ([`bipose_pose::seeded::refine_seeded`]).
    Seeded,
}

/// The whole network configuration.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ModelConfig {
    /// Name of the preset this config started from (informational).
    pub name: String,
    /// Scene points N, also the number of model points.
    pub n_points: usize,
    /// Side of the square colour crop (multiple of 8).
    pub crop_size: usize,
    /// Dataset object ids; the class index of an object is its position here.
    pub object_ids: Vec<u32>,
    /// The colour CNN.
    pub cnn: ColourCnnConfig,
    /// The scene encoder (`col_in` = `cnn.emb`).
    pub scene_encoder: PointNetFusionConfig,
    /// The model encoder (`col_in` = 3).
    pub model_encoder: PointNetFusionConfig,
    /// The attention.
    pub attention: AttentionConfig,
    /// The pooled global features.
    pub global: GlobalConfig,
    /// The heads.
    pub heads: HeadsConfig,
    /// The PPF target.
    pub ppf: PpfConfig,
    /// The losses.
    pub loss: LossConfig,
    /// The pose step.
    pub pose: PoseConfig,
    /// **\[choice\]** compute broadcast vectors before a linear layer as a per-sample bias (fast,
    /// same parameters and result); `false` is the paper-literal concatenation.
    pub broadcast_as_bias: bool,
    /// Samples per optimiser step (gradient accumulation; 8).
    pub accumulate: usize,
    /// **\[choice\]** The in-mask depth outlier filter of preprocessing
    /// ([`bipose_data::preprocess::depth_filter`]), in training and at inference; off (and not
    /// written) by default.
    #[serde(default, skip_serializing_if = "depth_filter_off")]
    pub depth_filter: bipose_data::preprocess::depth_filter::DepthFilter,
}

fn scale(v: usize, d: usize) -> usize {
    (v / d).max(1)
}

impl ModelConfig {
    /// The paper's sizes: N = 1000, crop 128, LineMOD's 13 objects, widths of architecture.md.
    pub fn paper() -> Self {
        Self {
            name: "paper".into(),
            n_points: 1000,
            crop_size: 128,
            object_ids: vec![1, 2, 4, 5, 6, 8, 9, 10, 11, 12, 13, 14, 15],
            cnn: ColourCnnConfig::paper(),
            scene_encoder: PointNetFusionConfig::paper(32),
            model_encoder: PointNetFusionConfig::paper(3),
            attention: AttentionConfig {
                source: AttentionSource::Psn,
                psn: PsnConfig::paper(),
                map: AttentionMapConfig {
                    temperature: Temperature::Fixed { tau: 1.0 },
                },
                mode: AttentionMode::Rows,
                for_matching: true,
                for_regression: true,
                loss: AttentionLoss::Mse,
                kl_target_power: 1.0,
                psn_input: PsnInput::Geometry,
            },
            global: GlobalConfig {
                g1: [512, 1024],
                gp: [512, 1024],
                g2: [512, 512],
            },
            heads: HeadsConfig {
                hidden: [1024, 512, 128],
                rotation: RotationRepr::Quat,
            },
            ppf: PpfConfig {
                gamma: [100.0, 50.0, 50.0],
                use_d: true,
                use_theta_d: true,
                use_theta: true,
                unoriented_normals: true,
            },
            loss: LossConfig {
                phi: [1.0, 1.0, 1.0, 0.01],
                normal_weight: 0.05,
                loss_points: 500,
                symmetric_targets: SymmetricTargets::SelfPose,
                symmetric_from_epoch: 1,
                rotation_weight: 0.0,
            },
            pose: PoseConfig {
                num_fps: 100,
                keep_fraction: 0.1,
                fusion: Fusion::MeanSo3,
                use_regression: true,
                use_s2m: true,
                use_m2s: true,
                seed: 0,
                kabsch_all: false,
                ransac_triplets: 0,
                ransac_inlier_frac: 0.1,
                icp: false,
                icp_starts: 1,
                icp_init: IcpInit::Network,
                icp_colour_weight: 0.0,
                icp_points: 0,
                icp_tie: bipose_pose::refine::FIT_TIE,
                icp_accept: DEFAULT_ICP_ACCEPT,
                icp_fine_seeds: bipose_pose::seeded::FINE_SEEDS,
                icp_iterations: bipose_pose::refine::ICP_ITERATIONS,
            },
            broadcast_as_bias: true,
            accumulate: 8,
            depth_filter: Default::default(),
        }
    }

    /// The paper network with every width divided by `d` (N, crop and point counts unchanged).
    fn widths_divided(d: usize) -> Self {
        let p = Self::paper();
        let s = |v| scale(v, d);
        let enc = |e: PointNetFusionConfig, col_in| PointNetFusionConfig {
            geo_in: 6,
            col_in,
            w1: s(e.w1),
            w2: s(e.w2),
            w3: s(e.w3),
            w4: s(e.w4),
            out: s(e.out),
        };
        let emb = s(p.cnn.emb);
        let q = p.attention.psn;
        Self {
            cnn: ColourCnnConfig {
                c1: s(p.cnn.c1),
                c2: s(p.cnn.c2),
                emb,
                ..p.cnn
            },
            scene_encoder: enc(p.scene_encoder, emb),
            model_encoder: enc(p.model_encoder, 3),
            attention: AttentionConfig {
                psn: PsnConfig {
                    in_dim: 6,
                    l1: s(q.l1),
                    l2: s(q.l2),
                    l3: s(q.l3),
                    l4: s(q.l4),
                    l5: s(q.l5),
                    out: s(q.out),
                },
                ..p.attention
            },
            global: GlobalConfig {
                g1: p.global.g1.map(s),
                gp: p.global.gp.map(s),
                g2: p.global.g2.map(s),
            },
            heads: HeadsConfig {
                hidden: p.heads.hidden.map(s),
                ..p.heads
            },
            ..p
        }
    }

    /// CPU preset: N = 500, every width halved, crop 96.
    pub fn cpu() -> Self {
        Self {
            name: "cpu".into(),
            n_points: 500,
            crop_size: 96,
            ..Self::widths_divided(2)
        }
    }

    /// Small preset for the CPU accuracy benchmark (benchmarks/accuracy.md): N = 256, widths / 4,
    /// crop 64, one ConvNeXt block per stage, 256 loss points, 50 FPS points per branch.
    pub fn small() -> Self {
        let mut c = Self::widths_divided(4);
        c.name = "small".into();
        c.n_points = 256;
        c.crop_size = 64;
        c.cnn.blocks = 1;
        c.cnn.layer_scale_init = 0.1;
        c.loss.loss_points = 256;
        c.pose.num_fps = 50;
        c.pose.keep_fraction = 0.1;
        c
    }

    /// Tiny preset for tests and the demo: N = 128, widths / 8, crop 32, one ConvNeXt block per
    /// stage, two objects, 128 loss points, learnable τ.
    pub fn tiny() -> Self {
        let mut c = Self::widths_divided(8);
        c.name = "tiny".into();
        c.n_points = 128;
        c.crop_size = 32;
        c.object_ids = vec![1, 2];
        c.cnn.blocks = 1;
        c.cnn.layer_scale_init = 0.1;
        c.loss.loss_points = 128;
        c.pose.num_fps = 24;
        c.pose.keep_fraction = 0.2;
        c.accumulate = 4;
        c
    }

    /// A preset by name (`paper`, `cpu`, `tiny`).
    pub fn preset(name: &str) -> Result<Self> {
        match name {
            "paper" => Ok(Self::paper()),
            "cpu" => Ok(Self::cpu()),
            "small" => Ok(Self::small()),
            "tiny" => Ok(Self::tiny()),
            other => Err(ModelError::Config {
                key: "preset".into(),
                detail: format!("unknown preset `{other}` (paper, cpu, small, tiny)"),
            }),
        }
    }

    /// Number of object classes.
    pub fn num_obj(&self) -> usize {
        self.object_ids.len()
    }

    /// The class index of a dataset object id.
    pub fn class_of(&self, obj_id: u32) -> Result<usize> {
        self.object_ids
            .iter()
            .position(|&o| o == obj_id)
            .ok_or_else(|| ModelError::Input {
                field: "obj_id",
                expected: format!("one of {:?}", self.object_ids),
                got: obj_id.to_string(),
            })
    }

    /// Whether the network has an attention map.
    pub fn has_attention(&self) -> bool {
        self.attention.source != AttentionSource::None
    }

    /// Width of the attention feature `a_s` (0 when unused by every head).
    pub fn attention_width_scene(&self) -> usize {
        match self.attention.mode {
            AttentionMode::Rows => self.n_points,
            AttentionMode::Weighted => 6 + self.model_encoder.out,
        }
    }

    /// Width of the attention feature `a_m`.
    pub fn attention_width_model(&self) -> usize {
        match self.attention.mode {
            AttentionMode::Rows => self.n_points,
            AttentionMode::Weighted => 6 + self.scene_encoder.out,
        }
    }

    /// Input widths of the heads `(s2m, reg, m2s)`.
    pub fn head_inputs(&self) -> (usize, usize, usize) {
        let att = self.has_attention();
        let a_s_m = if att && self.attention.for_matching {
            self.attention_width_scene()
        } else {
            0
        };
        let a_s_r = if att && self.attention.for_regression {
            self.attention_width_scene()
        } else {
            0
        };
        let a_m = if att && self.attention.for_matching {
            self.attention_width_model()
        } else {
            0
        };
        let (fs, fm) = (self.scene_encoder.out, self.model_encoder.out);
        (
            fs + self.global.g1[1] + a_s_m,
            fs + self.global.g2[1] + self.global.gp[1] + a_s_r,
            fm + self.global.gp[1] + a_m,
        )
    }

    /// Checks the values; the error names the offending key.
    pub fn validate(&self) -> Result<()> {
        let bad = |key: &str, detail: String| {
            Err(ModelError::Config {
                key: key.into(),
                detail,
            })
        };
        if self.n_points < 8 {
            return bad("n_points", format!("must be ≥ 8, got {}", self.n_points));
        }
        if self.crop_size == 0 || !self.crop_size.is_multiple_of(8) {
            return bad(
                "crop_size",
                format!("must be a positive multiple of 8, got {}", self.crop_size),
            );
        }
        if self.object_ids.is_empty() {
            return bad("object_ids", "must list at least one object".into());
        }
        let pc = &self.pose;
        if pc.icp_fine_seeds == 0 {
            return bad("pose.icp_fine_seeds", "must be ≥ 1, got 0".into());
        }
        if pc.icp_iterations == 0 {
            return bad("pose.icp_iterations", "must be ≥ 1, got 0".into());
        }
        if !(pc.icp_accept.is_finite() && pc.icp_accept >= 0.0) {
            return bad(
                "pose.icp_accept",
                format!("must be a finite score ≥ 0, got {}", pc.icp_accept),
            );
        }
        let mut ids = self.object_ids.clone();
        ids.sort_unstable();
        ids.dedup();
        if ids.len() != self.object_ids.len() {
            return bad(
                "object_ids",
                format!("duplicate ids in {:?}", self.object_ids),
            );
        }
        if self.scene_encoder.col_in != self.cnn.emb {
            return bad(
                "scene_encoder.col_in",
                format!(
                    "must equal cnn.emb = {}, got {}",
                    self.cnn.emb, self.scene_encoder.col_in
                ),
            );
        }
        if self.model_encoder.col_in != 3 {
            return bad(
                "model_encoder.col_in",
                format!("must be 3 (vertex RGB), got {}", self.model_encoder.col_in),
            );
        }
        if self.scene_encoder.geo_in != 6 || self.model_encoder.geo_in != 6 {
            return bad(
                "scene_encoder.geo_in",
                "geometry inputs are [xyz, normal] = 6 channels".into(),
            );
        }
        let psn_in = self.attention.psn_input.dim();
        if self.attention.psn.in_dim != psn_in {
            return bad(
                "attention.psn.in_dim",
                format!(
                    "attention.psn_input = {:?} gives {psn_in} channels, got in_dim = {}",
                    self.attention.psn_input, self.attention.psn.in_dim
                ),
            );
        }
        if self.attention.source == AttentionSource::Gccn
            && self.scene_encoder.out != self.model_encoder.out
        {
            return bad(
                "attention.source",
                "gccn needs scene_encoder.out == model_encoder.out".into(),
            );
        }
        match self.attention.map.temperature {
            Temperature::Fixed { tau } if !(tau > 0.0 && tau.is_finite()) => {
                return bad(
                    "attention.map.temperature.tau",
                    format!("must be positive, got {tau}"),
                )
            }
            Temperature::Learnable { init } if !(init > 0.0 && init.is_finite()) => {
                return bad(
                    "attention.map.temperature.init",
                    format!("must be positive, got {init}"),
                )
            }
            _ => {}
        }
        for (k, v) in [
            ("global.g1", self.global.g1),
            ("global.gp", self.global.gp),
            ("global.g2", self.global.g2),
        ] {
            if v.contains(&0) {
                return bad(k, format!("widths must be positive, got {v:?}"));
            }
        }
        if self.heads.hidden.contains(&0) {
            return bad(
                "heads.hidden",
                format!("widths must be positive, got {:?}", self.heads.hidden),
            );
        }
        if self.ppf.gamma.iter().any(|g| !(g.is_finite() && *g >= 0.0)) {
            return bad(
                "ppf.gamma",
                format!("must be finite and ≥ 0, got {:?}", self.ppf.gamma),
            );
        }
        if self.loss.phi.iter().any(|g| !(g.is_finite() && *g >= 0.0)) {
            return bad(
                "loss.phi",
                format!("must be finite and ≥ 0, got {:?}", self.loss.phi),
            );
        }
        if !(self.loss.normal_weight.is_finite() && self.loss.normal_weight >= 0.0) {
            return bad(
                "loss.normal_weight",
                format!("must be ≥ 0, got {}", self.loss.normal_weight),
            );
        }
        if self.loss.loss_points == 0 || self.loss.loss_points > self.n_points {
            return bad(
                "loss.loss_points",
                format!(
                    "must be in 1..={}, got {}",
                    self.n_points, self.loss.loss_points
                ),
            );
        }
        if self.pose.num_fps < 2 || self.pose.num_fps > self.n_points {
            return bad(
                "pose.num_fps",
                format!(
                    "must be in 2..={}, got {}",
                    self.n_points, self.pose.num_fps
                ),
            );
        }
        if !(self.pose.keep_fraction > 0.0 && self.pose.keep_fraction <= 1.0) {
            return bad(
                "pose.keep_fraction",
                format!("must be in (0, 1], got {}", self.pose.keep_fraction),
            );
        }
        if !(1..=4096).contains(&self.pose.icp_starts) {
            return bad(
                "pose.icp_starts",
                format!("must be in 1..=4096, got {}", self.pose.icp_starts),
            );
        }
        if self.pose.icp_points != 0 && !(16..=65536).contains(&self.pose.icp_points) {
            return bad(
                "pose.icp_points",
                format!(
                    "must be 0 (off) or in 16..=65536, got {}",
                    self.pose.icp_points
                ),
            );
        }
        if !(self.pose.icp_tie >= 0.0 && self.pose.icp_tie.is_finite()) {
            return bad(
                "pose.icp_tie",
                format!("must be finite and ≥ 0, got {}", self.pose.icp_tie),
            );
        }
        if !(self.pose.icp_colour_weight >= 0.0 && self.pose.icp_colour_weight.is_finite()) {
            return bad(
                "pose.icp_colour_weight",
                format!(
                    "must be finite and ≥ 0, got {}",
                    self.pose.icp_colour_weight
                ),
            );
        }
        if let Fusion::Cluster { angle_deg } | Fusion::BestResidual { angle_deg, .. } =
            self.pose.fusion
        {
            if !(angle_deg > 0.0 && angle_deg.is_finite()) {
                return bad(
                    "pose.cluster_angle_deg",
                    format!("must be positive, got {angle_deg}"),
                );
            }
        }
        if !(self.pose.use_regression || self.pose.use_s2m || self.pose.use_m2s) {
            return bad(
                "pose.use_regression",
                "at least one branch must give candidates".into(),
            );
        }
        if !(self.attention.kl_target_power > 0.0 && self.attention.kl_target_power.is_finite()) {
            return bad(
                "attention.kl_target_power",
                format!("must be positive, got {}", self.attention.kl_target_power),
            );
        }
        if !(self.loss.rotation_weight >= 0.0 && self.loss.rotation_weight.is_finite()) {
            return bad(
                "loss.rotation_weight",
                format!("must be ≥ 0, got {}", self.loss.rotation_weight),
            );
        }
        if let Fusion::BestResidual { top_k: 0, .. } = self.pose.fusion {
            return bad("pose.fusion_top_k", "must be ≥ 1".into());
        }
        if self.pose.ransac_triplets > 100_000 {
            return bad(
                "pose.ransac_triplets",
                format!("must be ≤ 100000, got {}", self.pose.ransac_triplets),
            );
        }
        if !(self.pose.ransac_inlier_frac > 0.0 && self.pose.ransac_inlier_frac.is_finite()) {
            return bad(
                "pose.ransac_inlier_frac",
                format!("must be positive, got {}", self.pose.ransac_inlier_frac),
            );
        }
        if self.accumulate == 0 {
            return bad("accumulate", "must be ≥ 1".into());
        }
        Ok(())
    }

    /// Parses and validates a JSON config (unknown keys are errors).
    pub fn from_json(text: &str, path: &Path) -> Result<Self> {
        let cfg: Self = serde_json::from_str(text).map_err(|e| ModelError::ConfigFile {
            path: path.to_path_buf(),
            detail: e.to_string(),
        })?;
        cfg.validate()?;
        Ok(cfg)
    }

    /// Reads and validates a JSON config file.
    pub fn load(path: &Path) -> Result<Self> {
        let text = std::fs::read_to_string(path).map_err(|source| ModelError::Io {
            path: path.to_path_buf(),
            source,
        })?;
        Self::from_json(&text, path)
    }

    /// Pretty JSON.
    pub fn to_json(&self) -> String {
        // Serialising plain structs of numbers, strings and enums cannot fail.
        serde_json::to_string_pretty(self).unwrap_or_default()
    }

    /// Writes the config as JSON, atomically (temp file + rename).
    pub fn save(&self, path: &Path) -> Result<()> {
        bipose_geom::io::write_atomic(path, self.to_json().as_bytes()).map_err(|source| {
            ModelError::Io {
                path: path.to_path_buf(),
                source,
            }
        })
    }
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;

    #[test]
    fn presets_validate_and_round_trip() {
        for name in ["paper", "cpu", "small", "tiny"] {
            let c = ModelConfig::preset(name).unwrap();
            c.validate().unwrap();
            let back = ModelConfig::from_json(&c.to_json(), Path::new("mem")).unwrap();
            assert_eq!(back, c);
        }
    }

    #[test]
    fn unknown_key_is_named() {
        let mut v: serde_json::Value =
            serde_json::from_str(&ModelConfig::tiny().to_json()).unwrap();
        v["loss"]["phii"] = serde_json::json!(1.0);
        let err = ModelConfig::from_json(&v.to_string(), Path::new("x.json"))
            .unwrap_err()
            .to_string();
        assert!(err.contains("phii"), "{err}");
    }

    #[test]
    fn bad_value_is_named() {
        let mut c = ModelConfig::tiny();
        c.crop_size = 30;
        let err = c.validate().unwrap_err().to_string();
        assert!(err.contains("crop_size"), "{err}");
        let mut c = ModelConfig::tiny();
        c.scene_encoder.col_in = 5;
        assert!(c
            .validate()
            .unwrap_err()
            .to_string()
            .contains("scene_encoder.col_in"));
    }

    #[test]
    fn new_keys_default_to_the_paper_and_parse() {
        // A config written before these keys existed still loads, with the paper's behaviour.
        let mut v: serde_json::Value =
            serde_json::from_str(&ModelConfig::tiny().to_json()).unwrap();
        for (sec, key) in [
            ("attention", "loss"),
            ("attention", "kl_target_power"),
            ("heads", "rotation"),
            ("loss", "rotation_weight"),
            ("pose", "fusion_top_k"),
            ("pose", "kabsch_all"),
            ("pose", "ransac_triplets"),
            ("pose", "ransac_inlier_frac"),
        ] {
            v[sec].as_object_mut().unwrap().remove(key);
        }
        let c = ModelConfig::from_json(&v.to_string(), Path::new("old")).unwrap();
        assert_eq!(c, ModelConfig::tiny());
        assert_eq!(c.attention.loss, AttentionLoss::Mse);
        assert_eq!(c.heads.rotation, RotationRepr::Quat);
        v["attention"]["loss"] = serde_json::json!("kl");
        v["heads"]["rotation"] = serde_json::json!("6d");
        v["pose"]["fusion"] = serde_json::json!("best_residual");
        let c = ModelConfig::from_json(&v.to_string(), Path::new("new")).unwrap();
        assert_eq!(c.attention.loss, AttentionLoss::Kl);
        assert_eq!(c.heads.rotation, RotationRepr::SixD);
        assert_eq!(
            c.pose.fusion,
            Fusion::BestResidual {
                top_k: 10,
                angle_deg: 10.0
            }
        );
        v["heads"]["rotation"] = serde_json::json!("euler");
        assert!(ModelConfig::from_json(&v.to_string(), Path::new("bad")).is_err());
    }

    #[test]
    fn cpu_halves_paper_widths() {
        let (p, c) = (ModelConfig::paper(), ModelConfig::cpu());
        assert_eq!(c.scene_encoder.w4 * 2, p.scene_encoder.w4);
        assert_eq!(c.attention.psn.l5 * 2, p.attention.psn.l5);
        assert_eq!(c.heads.hidden[0] * 2, p.heads.hidden[0]);
        assert_eq!(c.cnn.emb * 2, p.cnn.emb);
        assert_eq!(c.n_points, 500);
        assert_eq!(c.crop_size, 96);
    }

    #[test]
    fn paper_head_inputs_match_architecture() {
        // rows mode: 512 + 1024 + 1000; 512 + 512 + 1024 + 1000; 512 + 1024 + 1000.
        assert_eq!(ModelConfig::paper().head_inputs(), (2536, 3048, 2536));
        let mut c = ModelConfig::paper();
        c.attention.source = AttentionSource::None;
        // BiCo-Net's 1536 / 2048 / 1536 per-point head inputs.
        assert_eq!(c.head_inputs(), (1536, 2048, 1536));
    }
}
