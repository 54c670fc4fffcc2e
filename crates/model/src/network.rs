//! The full network (architecture.md §3): colour CNN → scene encoder `F_s`; model encoder `F_m`;
//! PSN (or GCCN-style) attention `M`; pooled globals `g1`, `gp`, `g2`; attention features `a_s`,
//! `a_m`; and the three heads
//!
//! - scene→model `[F_s, g1, a_s]` → per scene point its model-frame coordinate and unit normal,
//! - regression `[F_s, g2, gp, a_s]` → per scene point a rotation (a unit quaternion (w, x, y, z),
//!   or with `heads.rotation = 6d` the continuous 6D representation) and a translation offset
//!   (`t = point + offset`),
//! - model→scene `[F_m, gp, a_m]` → per model point its centred camera-frame coordinate and normal.
//!
//! Everything that depends only on the object (model encoder, `g2`, the model-side PSN layers
//! before the exterior concatenation, and the `F_m` columns of the model→scene head's first layer)
//! is computed by [`Network::encode_model`] and can be cached per object ([`ModelCache`]).

use crate::config::{AttentionMode, AttentionSource, ModelConfig, RotationRepr};
use crate::error::{ModelError, Result};
use crate::heads::{Head, HeadConfig};
use bipose_attention::{
    cloud_diameter, gccn_features, invariant_features, AttentionMap, Psn, PsnInput, PsnLocal,
};
use bipose_nn::{ColourCnn, Fwd, Input, Mlp, MlpConfig, PointNetFusion};
use bipose_tensor::{concat, Array, ParamStore, Var, VarBuilder};
use ndarray::{Array2, Array4, Axis};
use rand_chacha::ChaCha8Rng;

/// Unit-vector normalisation epsilon of the predicted normals and quaternions.
pub const OUT_EPS: f32 = 1e-8;

/// The scene part of one input, as arrays.
///
/// # Shapes
/// `rgb [1, 3, S, S]`, `geo [N, 6]` (`[xyz, normal]`, metres, centred), `choose`: N pixel indices.
#[derive(Debug, Clone)]
pub struct SceneInput {
    /// Colour crop.
    pub rgb: Array,
    /// Points and normals.
    pub geo: Array,
    /// Flat crop pixel of every point.
    pub choose: Vec<usize>,
}

/// The model part of one input, as arrays.
///
/// # Shapes
/// `geo [N, 6]` (`[xyz, normal]`, metres, model frame), `col [N, 3]` (RGB 0..1).
#[derive(Debug, Clone)]
pub struct ModelInput {
    /// Points and normals.
    pub geo: Array,
    /// Vertex colours.
    pub col: Array,
}

impl SceneInput {
    /// From a preprocessed sample (checks the sizes against the config).
    pub fn from_sample(cfg: &ModelConfig, s: &bipose_data::Sample) -> Result<Self> {
        let n = cfg.n_points;
        let sz = cfg.crop_size;
        if s.scene_points.dim() != (n, 3) || s.scene_normals.dim() != (n, 3) || s.choose.len() != n
        {
            return Err(ModelError::Input {
                field: "scene_points",
                expected: format!("[{n}, 3] points, normals and {n} pixel indices"),
                got: format!(
                    "{:?}, {:?}, {}",
                    s.scene_points.dim(),
                    s.scene_normals.dim(),
                    s.choose.len()
                ),
            });
        }
        if s.rgb_crop.dim() != (3, sz, sz) {
            return Err(ModelError::Input {
                field: "rgb_crop",
                expected: format!("[3, {sz}, {sz}]"),
                got: format!("{:?}", s.rgb_crop.dim()),
            });
        }
        let geo = ndarray::concatenate(Axis(1), &[s.scene_points.view(), s.scene_normals.view()])
            .map_err(|e| ModelError::Input {
            field: "scene_points",
            expected: "concatenable".into(),
            got: e.to_string(),
        })?;
        let rgb: Array4<f32> = s.rgb_crop.clone().insert_axis(Axis(0));
        Ok(Self {
            rgb: rgb.into_dyn(),
            geo: geo.into_dyn(),
            choose: s.choose.clone(),
        })
    }
}

impl ModelInput {
    /// From an object model (checks the sizes against the config).
    pub fn from_object(cfg: &ModelConfig, m: &bipose_data::ObjectModel) -> Result<Self> {
        let n = cfg.n_points;
        if m.points.dim() != (n, 3) || m.normals.dim() != (n, 3) || m.colors.dim() != (n, 3) {
            return Err(ModelError::Input {
                field: "model points",
                expected: format!("[{n}, 3] points, normals and colours"),
                got: format!(
                    "{:?}, {:?}, {:?}",
                    m.points.dim(),
                    m.normals.dim(),
                    m.colors.dim()
                ),
            });
        }
        let geo: Array2<f32> = ndarray::concatenate(Axis(1), &[m.points.view(), m.normals.view()])
            .map_err(|e| ModelError::Input {
                field: "model points",
                expected: "concatenable".into(),
                got: e.to_string(),
            })?;
        Ok(Self {
            geo: geo.into_dyn(),
            col: m.colors.clone().into_dyn(),
        })
    }
}

/// The object-dependent (scene-independent) part of the forward pass.
#[derive(Clone, Copy)]
pub struct ModelSide<'g> {
    /// `[X_m, N_m]`: `[N, 6]`.
    pub geo: Var<'g>,
    /// `F_m`: `[N, D]`.
    pub f_m: Var<'g>,
    /// `g2`: `[1, G2]`.
    pub g2: Var<'g>,
    /// The model PSN branch before the exterior term (PSN attention only).
    pub psn: Option<PsnLocal<'g>>,
    /// What the model PSN branch sees: `geo`, or its invariant descriptors `[N, 14]`
    /// (`attention.psn_input`).
    pub psn_in: Var<'g>,
    /// The length scale of the invariant descriptors, the model cloud's diameter (metres; the
    /// scene's descriptors use the same one).
    pub psn_scale: f32,
    /// The `F_m` columns of the model→scene head's first layer plus its bias: `[N, h₁]`
    /// (fast path only).
    pub m2s_pre: Option<Var<'g>>,
}

/// A [`ModelSide`] evaluated once per object, to be reused by every inference on it.
#[derive(Debug, Clone)]
pub struct ModelCache {
    /// Object id.
    pub obj_id: u32,
    geo: Array,
    f_m: Array,
    g2: Array,
    psn: Option<(Array, Array)>,
    psn_in: Array,
    psn_scale: f32,
    m2s_pre: Option<Array>,
}

impl ModelCache {
    /// Evaluates the model side without recording a tape.
    pub fn build(
        net: &Network,
        store: &ParamStore,
        obj_id: u32,
        model: &ModelInput,
    ) -> Result<Self> {
        let g = bipose_tensor::Graph::no_grad();
        let f = Fwd::new(&g, store);
        let side = net.encode_model(&f, model)?;
        let own = |v: Var<'_>| (*v.value()).clone();
        Ok(Self {
            obj_id,
            geo: own(side.geo),
            f_m: own(side.f_m),
            g2: own(side.g2),
            psn: side.psn.map(|p| (own(p.pre), own(p.global))),
            psn_in: own(side.psn_in),
            psn_scale: side.psn_scale,
            m2s_pre: side.m2s_pre.map(own),
        })
    }

    /// The cached values as constants of a graph.
    pub fn side<'g>(&self, f: &Fwd<'g>) -> ModelSide<'g> {
        ModelSide {
            geo: f.constant(self.geo.clone()),
            f_m: f.constant(self.f_m.clone()),
            g2: f.constant(self.g2.clone()),
            psn: self.psn.as_ref().map(|(p, g)| PsnLocal {
                pre: f.constant(p.clone()),
                global: f.constant(g.clone()),
            }),
            psn_in: f.constant(self.psn_in.clone()),
            psn_scale: self.psn_scale,
            m2s_pre: self.m2s_pre.as_ref().map(|p| f.constant(p.clone())),
        }
    }
}

/// What the network predicts for one sample.
#[derive(Clone, Copy)]
pub struct Outputs<'g> {
    /// Scene points in the model frame: `[N, 3]`.
    pub s2m_xyz: Var<'g>,
    /// Scene normals in the model frame, unit: `[N, 3]`.
    pub s2m_nrm: Var<'g>,
    /// Per-point rotation, unit quaternion (w, x, y, z): `[N, 4]`. With `heads.rotation = 6d`
    /// a constant (no gradient) computed from [`Outputs::rot`].
    pub quat: Var<'g>,
    /// Per-point rotation matrices, stacked (row `3k + r` is row r of `R_k`): `[3N, 3]`; the pose
    /// loss goes through these.
    pub rot: Var<'g>,
    /// Per-point translation `point + offset` (centred camera frame): `[N, 3]`.
    pub trans: Var<'g>,
    /// Model points in the centred camera frame: `[N, 3]`.
    pub m2s_xyz: Var<'g>,
    /// Model normals in the camera frame, unit: `[N, 3]`.
    pub m2s_nrm: Var<'g>,
    /// The attention map `[N, N]` (rows: scene points), when the network has one.
    pub attention: Option<Var<'g>>,
    /// The logits of the attention map before the row softmax `[N, N]`.
    pub attention_logits: Option<Var<'g>>,
}

/// The network: layer handles into a [`ParamStore`] plus the config.
#[derive(Debug, Clone)]
pub struct Network {
    /// The config the network was built from.
    pub cfg: ModelConfig,
    /// Colour CNN (`cnn.*`).
    pub cnn: ColourCnn,
    /// Scene encoder (`scene_encoder.*`).
    pub scene_encoder: PointNetFusion,
    /// Model encoder (`model_encoder.*`).
    pub model_encoder: PointNetFusion,
    /// PSN (`psn.*`), when the attention source is the PSN.
    pub psn: Option<Psn>,
    /// Attention map (`attention.log_tau` when τ is learnable), when the network has attention.
    pub attention: Option<AttentionMap>,
    /// `F_s → g1` (`glob_s.0`, `glob_s.1`).
    pub glob_s: Mlp,
    /// `F_s → gp` (`glob_p.*`).
    pub glob_p: Mlp,
    /// `F_m → g2` (`glob_m.*`).
    pub glob_m: Mlp,
    /// Scene→model head (`head_s2m.*`).
    pub head_s2m: Head,
    /// Regression head (`head_reg.*`).
    pub head_reg: Head,
    /// Model→scene head (`head_m2s.*`).
    pub head_m2s: Head,
}

fn unit_rows<'g>(x: Var<'g>) -> Result<Var<'g>> {
    Ok(x.l2_normalize(1, OUT_EPS)?)
}

impl Network {
    /// Validates `cfg` and registers every parameter in `store`, drawing the initial values from `rng`.
    pub fn new(cfg: &ModelConfig, store: &mut ParamStore, rng: &mut ChaCha8Rng) -> Result<Self> {
        cfg.validate()?;
        let mut vb = VarBuilder::new(store, rng);
        let cnn = cfg.cnn.init(vb.pp("cnn"))?;
        let scene_encoder = cfg.scene_encoder.init(vb.pp("scene_encoder"))?;
        let model_encoder = cfg.model_encoder.init(vb.pp("model_encoder"))?;
        let psn = if cfg.attention.source == AttentionSource::Psn {
            Some(cfg.attention.psn.init(vb.pp("psn"))?)
        } else {
            None
        };
        let attention = if cfg.has_attention() {
            Some(cfg.attention.map.init(vb.pp("attention"))?)
        } else {
            None
        };
        let g = &cfg.global;
        let glob_s = MlpConfig::new(&[cfg.scene_encoder.out, g.g1[0], g.g1[1]])
            .with_relu_last(true)
            .init(vb.pp("glob_s"))?;
        let glob_p = MlpConfig::new(&[cfg.scene_encoder.out, g.gp[0], g.gp[1]])
            .with_relu_last(true)
            .init(vb.pp("glob_p"))?;
        let glob_m = MlpConfig::new(&[cfg.model_encoder.out, g.g2[0], g.g2[1]])
            .with_relu_last(true)
            .init(vb.pp("glob_m"))?;
        let (i_s, i_r, i_m) = cfg.head_inputs();
        let hc = |in_dim, k| HeadConfig {
            in_dim,
            hidden: cfg.heads.hidden,
            k,
            num_obj: cfg.num_obj(),
        };
        let head_s2m = hc(i_s, 6).init(vb.pp("head_s2m"))?;
        let head_reg = hc(i_r, cfg.heads.rotation.width() + 3).init(vb.pp("head_reg"))?;
        let head_m2s = hc(i_m, 6).init(vb.pp("head_m2s"))?;
        Ok(Self {
            cfg: cfg.clone(),
            cnn,
            scene_encoder,
            model_encoder,
            psn,
            attention,
            glob_s,
            glob_p,
            glob_m,
            head_s2m,
            head_reg,
            head_m2s,
        })
    }

    fn pool<'g>(mlp: &Mlp, f: &Fwd<'g>, x: Var<'g>) -> Result<Var<'g>> {
        Ok(mlp.forward(f, x)?.mean_axes(&[0], true)?) // [1, G]
    }

    /// The object-dependent part of the forward pass.
    ///
    /// # Shapes
    /// - `model.geo`: `[N, 6]`, `model.col`: `[N, 3]` → [`ModelSide`]
    pub fn encode_model<'g>(&self, f: &Fwd<'g>, model: &ModelInput) -> Result<ModelSide<'g>> {
        let fast = self.cfg.broadcast_as_bias;
        let geo = f.constant(model.geo.clone()); // [N, 6]
        let col = f.constant(model.col.clone()); // [N, 3]
        let f_m = if fast {
            self.model_encoder.forward(f, geo, col)?
        } else {
            self.model_encoder.forward_literal(f, geo, col)?
        }; // [N, D]
        let g2 = Self::pool(&self.glob_m, f, f_m)?; // [1, G2]
        let (psn_in, psn_scale) = match self.cfg.attention.psn_input {
            PsnInput::Geometry => (geo, 0.0),
            PsnInput::Invariant => {
                let s = cloud_diameter(&model.geo)?;
                (f.constant(invariant_features(&model.geo, s)?), s) // [N, 14]
            }
        };
        let psn = match &self.psn {
            Some(p) => Some(p.model.local(f, psn_in)?),
            None => None,
        };
        let m2s_pre = if fast {
            Some(
                self.head_m2s
                    .l1
                    .forward_columns(f, 0, &[Input::Points(f_m)], true)?,
            )
        } else {
            None
        }; // [N, h1]
        Ok(ModelSide {
            geo,
            f_m,
            g2,
            psn,
            psn_in,
            psn_scale,
            m2s_pre,
        })
    }

    /// The forward pass of one sample for object class `cls` given the model side.
    ///
    /// # Shapes
    /// - `scene.rgb`: `[1, 3, S, S]`, `scene.geo`: `[N, 6]`, `scene.choose`: N → [`Outputs`]
    pub fn forward<'g>(
        &self,
        f: &Fwd<'g>,
        scene: &SceneInput,
        ms: &ModelSide<'g>,
        cls: usize,
    ) -> Result<Outputs<'g>> {
        let cfg = &self.cfg;
        let fast = cfg.broadcast_as_bias;
        let n = cfg.n_points;
        if scene.geo.shape() != [n, 6] || scene.choose.len() != n {
            return Err(ModelError::Input {
                field: "scene.geo",
                expected: format!("[{n}, 6] and {n} indices"),
                got: format!("{:?}, {}", scene.geo.shape(), scene.choose.len()),
            });
        }
        let rgb = f.constant(scene.rgb.clone()); // [1, 3, S, S]
        let xs = f.constant(scene.geo.clone()); // [N, 6]
        let emb = self.cnn.forward_at(f, rgb, &scene.choose)?; // [N, E]
        let f_s = if fast {
            self.scene_encoder.forward(f, xs, emb)?
        } else {
            self.scene_encoder.forward_literal(f, xs, emb)?
        }; // [N, D]

        // Attention map.
        let attention = match (&self.attention, cfg.attention.source) {
            (Some(map), AttentionSource::Psn) => {
                let psn = self.psn.as_ref().ok_or_else(|| ModelError::Config {
                    key: "attention.source".into(),
                    detail: "psn layers missing".into(),
                })?;
                let m_loc = ms.psn.ok_or_else(|| ModelError::Config {
                    key: "attention.source".into(),
                    detail: "model side lacks the PSN branch".into(),
                })?;
                let xs_psn = match cfg.attention.psn_input {
                    PsnInput::Geometry => xs,
                    PsnInput::Invariant => {
                        f.constant(invariant_features(&scene.geo, ms.psn_scale)?)
                        // [N, 14]
                    }
                };
                let s_loc = psn.scene.local(f, xs_psn)?;
                let (f_sa, f_ma) = if fast {
                    (
                        psn.scene.finish(f, s_loc.pre, m_loc.global)?,
                        psn.model.finish(f, m_loc.pre, s_loc.global)?,
                    )
                } else {
                    (
                        psn.scene.forward_literal(f, xs_psn, m_loc.global)?,
                        psn.model.forward_literal(f, ms.psn_in, s_loc.global)?,
                    )
                }; // [N, P], [N, P]
                Some(map.logits(f, f_sa, f_ma)?) // [N, N]
            }
            (Some(map), AttentionSource::Gccn) => {
                let (a, b) = gccn_features(f_s, ms.f_m)?;
                Some(map.logits(f, a, b)?) // [N, N]
            }
            _ => None,
        };
        let attention_logits = attention;
        let attention = match attention_logits {
            Some(l) => Some(l.softmax(1)?),
            None => None,
        };
        let (a_s, a_m) = match attention {
            Some(m) => match cfg.attention.mode {
                AttentionMode::Rows => (Some(m), Some(m.transpose(0, 1)?)), // [N, N] each
                AttentionMode::Weighted => {
                    let src_m = concat(&[ms.geo, ms.f_m], 1)?; // [N, 6 + D]
                    let src_s = concat(&[xs, f_s], 1)?; // [N, 6 + D]
                    let mt = m.transpose(0, 1)?; // [N_m, N_s]
                    let mt = mt.div(mt.sum_axes(&[1], true)?.add_scalar(1e-12))?; // column-normalised M, transposed
                    (Some(m.matmul(src_m)?), Some(mt.matmul(src_s)?))
                }
            },
            None => (None, None),
        };

        let g1 = Self::pool(&self.glob_s, f, f_s)?; // [1, G1]
        let gp = Self::pool(&self.glob_p, f, f_s)?; // [1, Gp]

        // Scene→model head.
        let mut parts = vec![Input::Points(f_s), Input::Broadcast(g1)];
        if cfg.attention.for_matching {
            if let Some(a) = a_s {
                parts.push(Input::Points(a));
            }
        }
        let s2m = self
            .head_s2m
            .finish(f, self.head_s2m.first(f, n, &parts, fast)?, cls)?; // [N, 6]

        // Regression head.
        let mut parts = vec![
            Input::Points(f_s),
            Input::Broadcast(ms.g2),
            Input::Broadcast(gp),
        ];
        if cfg.attention.for_regression {
            if let Some(a) = a_s {
                parts.push(Input::Points(a));
            }
        }
        let reg = self
            .head_reg
            .finish(f, self.head_reg.first(f, n, &parts, fast)?, cls)?; // [N, 4 + 3] or [N, 6 + 3]
        let rw = cfg.heads.rotation.width();
        let (quat, rot) = match cfg.heads.rotation {
            RotationRepr::Quat => {
                let q = unit_rows(reg.slice(1, 0, 4)?)?; // [N, 4]
                (q, crate::quat::quat_to_stacked_matrices(q)?)
            }
            RotationRepr::SixD => {
                let r = crate::quat::sixd_to_stacked_matrices(reg.slice(1, 0, 6)?)?; // [3N, 3]
                let q = crate::quat::quats_of_stacked(&r.value());
                (f.constant(q.into_dyn()), r)
            }
        };

        // Model→scene head.
        let a_m = if cfg.attention.for_matching {
            a_m
        } else {
            None
        };
        let m2s_h1 = match (fast, ms.m2s_pre) {
            (true, Some(pre)) => {
                let d = cfg.model_encoder.out;
                let mut rest = vec![Input::Broadcast(gp)];
                if let Some(a) = a_m {
                    rest.push(Input::Points(a));
                }
                self.head_m2s
                    .l1
                    .forward_columns_onto(f, d, &rest, false, Some(pre), true)?
            }
            _ => {
                let mut parts = vec![Input::Points(ms.f_m), Input::Broadcast(gp)];
                if let Some(a) = a_m {
                    parts.push(Input::Points(a));
                }
                self.head_m2s.first(f, n, &parts, fast)?
            }
        }; // [N, h1], after the ReLU
        let m2s = self.head_m2s.finish(f, m2s_h1, cls)?; // [N, 6]

        let points = xs.slice(1, 0, 3)?; // [N, 3]
        Ok(Outputs {
            s2m_xyz: s2m.slice(1, 0, 3)?,
            s2m_nrm: unit_rows(s2m.slice(1, 3, 6)?)?,
            quat,
            rot,
            trans: points.add(reg.slice(1, rw, rw + 3)?)?,
            m2s_xyz: m2s.slice(1, 0, 3)?,
            m2s_nrm: unit_rows(m2s.slice(1, 3, 6)?)?,
            attention,
            attention_logits,
        })
    }

    /// Forward pass computing the model side too (training).
    ///
    /// # Shapes
    /// as [`Network::forward`] and [`Network::encode_model`]
    pub fn forward_full<'g>(
        &self,
        f: &Fwd<'g>,
        scene: &SceneInput,
        model: &ModelInput,
        cls: usize,
    ) -> Result<Outputs<'g>> {
        let ms = self.encode_model(f, model)?;
        self.forward(f, scene, &ms, cls)
    }
}
