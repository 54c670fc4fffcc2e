//! The pseudo-siamese network (PSN): two branches of the same layout with separate weights, one on
//! the scene points and one on the model points.
//!
//! Each branch maps its own `[xyz, normal]` (`[N, 6]`) through
//! `l₁ = relu(X·W₁ᵀ + b₁)` (6→64), `l₂` (64→128), `l₃ = relu([l₁, l₂]·W₃ᵀ + b₃)` (192→256),
//! `l₄` (256→512), `l₅` (512→1024) and pools `g = mean over points of l₅`. The output per point is
//!
//! `F = normalize([l₁, l₂, l₃, g_own, g_other]·W_oᵀ + b_o)` (2496 → 512, no ReLU),
//!
//! with `g_other` the other branch's pooled vector (the "exterior" feature) and `normalize` the L2
//! normalisation of each row. The two pooled vectors enter as per-sample biases
//! ([`bipose_nn::split_linear`]); everything but the `g_other` term is independent of the other
//! point set, so the model side can be cached per object ([`PsnBranch::local`] then
//! [`PsnBranch::finish`]).

use crate::error::{AttentionError, Result};
use bipose_nn::{Fwd, Input, Linear, LinearConfig};
use bipose_tensor::{concat, Var, VarBuilder};
use serde::{Deserialize, Serialize};

/// L2-normalisation epsilon of the PSN output.
pub const NORM_EPS: f32 = 1e-8;

/// Sizes of one PSN branch (both branches share them).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PsnConfig {
    /// Input channels (6).
    pub in_dim: usize,
    /// l₁ width (64).
    pub l1: usize,
    /// l₂ width (128).
    pub l2: usize,
    /// l₃ width (256).
    pub l3: usize,
    /// l₄ width (512).
    pub l4: usize,
    /// l₅ width, i.e. of the pooled vector (1024).
    pub l5: usize,
    /// Output channels per point (512).
    pub out: usize,
}

impl PsnConfig {
    /// The paper's sizes.
    pub fn paper() -> Self {
        Self {
            in_dim: 6,
            l1: 64,
            l2: 128,
            l3: 256,
            l4: 512,
            l5: 1024,
            out: 512,
        }
    }

    /// Channels of `[l₁, l₂, l₃, g_own, g_other]` (2496 for the paper's sizes).
    pub fn fuse_in(&self) -> usize {
        self.l1 + self.l2 + self.l3 + 2 * self.l5
    }

    fn layer_dims(&self) -> [(usize, usize); 6] {
        [
            (self.in_dim, self.l1),
            (self.l1, self.l2),
            (self.l1 + self.l2, self.l3),
            (self.l3, self.l4),
            (self.l4, self.l5),
            (self.fuse_in(), self.out),
        ]
    }

    /// Number of scalars one branch registers.
    pub fn num_params_branch(&self) -> usize {
        self.layer_dims()
            .iter()
            .map(|&(i, o)| LinearConfig::new(i, o).num_params())
            .sum()
    }

    /// Multiply-adds of one branch over `n` points (pooled vectors as biases).
    pub fn macs_branch(&self, n: usize) -> usize {
        let d = self.layer_dims();
        n * (d[..5].iter().map(|&(i, o)| i * o).sum::<usize>()
            + (self.l1 + self.l2 + self.l3) * self.out)
            + 2 * self.l5 * self.out
    }

    /// Registers `scene.{l1..l5,out}` and `model.{l1..l5,out}` under the builder's prefix.
    pub fn init(&self, mut vb: VarBuilder<'_>) -> Result<Psn> {
        Ok(Psn {
            scene: self.init_branch(vb.pp("scene"))?,
            model: self.init_branch(vb.pp("model"))?,
        })
    }

    fn init_branch(&self, mut vb: VarBuilder<'_>) -> Result<PsnBranch> {
        let d = self.layer_dims();
        if d.iter().any(|&(i, o)| i == 0 || o == 0) {
            return Err(AttentionError::Config {
                key: format!("{}.sizes", vb.prefix()),
                detail: format!("all widths must be positive, got {self:?}"),
            });
        }
        Ok(PsnBranch {
            l1: LinearConfig::new(d[0].0, d[0].1).init(vb.pp("l1"))?,
            l2: LinearConfig::new(d[1].0, d[1].1).init(vb.pp("l2"))?,
            l3: LinearConfig::new(d[2].0, d[2].1).init(vb.pp("l3"))?,
            l4: LinearConfig::new(d[3].0, d[3].1).init(vb.pp("l4"))?,
            l5: LinearConfig::new(d[4].0, d[4].1).init(vb.pp("l5"))?,
            out: LinearConfig::new(d[5].0, d[5].1).init(vb.pp("out"))?,
            cfg: *self,
        })
    }
}

/// One PSN branch.
#[derive(Debug, Clone)]
pub struct PsnBranch {
    /// 6 → 64.
    pub l1: Linear,
    /// 64 → 128.
    pub l2: Linear,
    /// `[l₁, l₂]` 192 → 256.
    pub l3: Linear,
    /// 256 → 512.
    pub l4: Linear,
    /// 512 → 1024 (pooled).
    pub l5: Linear,
    /// Output layer on `[l₁, l₂, l₃, g_own, g_other]`.
    pub out: Linear,
    /// The sizes.
    pub cfg: PsnConfig,
}

/// The part of a branch's output that does not depend on the other point set.
#[derive(Clone, Copy)]
pub struct PsnLocal<'g> {
    /// `[l₁, l₂, l₃, g_own]·W_{o,·}ᵀ + b_o`, before the exterior term: `[N, out]`.
    pub pre: Var<'g>,
    /// The pooled vector `g` this branch hands to the other one: `[1, l5]`.
    pub global: Var<'g>,
}

impl PsnBranch {
    fn layers<'g>(&self, f: &Fwd<'g>, x: Var<'g>) -> Result<[Var<'g>; 4]> {
        let s = x.shape();
        if s.len() != 2 || s[1] != self.cfg.in_dim {
            return Err(AttentionError::Shape {
                what: "psn input",
                expected: vec![0, self.cfg.in_dim],
                got: s,
            });
        }
        let l1 = self.l1.forward_relu(f, x)?; // [N, 64]
        let l2 = self.l2.forward_relu(f, l1)?; // [N, 128]
        let l3 = self.l3.forward_relu(f, concat(&[l1, l2], 1)?)?; // [N, 256]
        let l5 = self.l5.forward_relu(f, self.l4.forward_relu(f, l3)?)?; // [N, 1024]
        let g = l5.mean_axes(&[0], true)?; // [1, 1024]
        Ok([l1, l2, l3, g])
    }

    /// Everything but the exterior term.
    ///
    /// # Shapes
    /// - `x`: `[N, 6]` → `pre [N, out]`, `global [1, l5]`
    pub fn local<'g>(&self, f: &Fwd<'g>, x: Var<'g>) -> Result<PsnLocal<'g>> {
        let [l1, l2, l3, g] = self.layers(f, x)?;
        let pre = self.out.forward_columns(
            f,
            0,
            &[
                Input::Points(l1),
                Input::Points(l2),
                Input::Points(l3),
                Input::Broadcast(g),
            ],
            true,
        )?; // [N, out]
        Ok(PsnLocal { pre, global: g })
    }

    /// Adds the exterior term and normalises each row.
    ///
    /// # Shapes
    /// - `pre`: `[N, out]`, `g_other`: `[1, l5]` → `[N, out]`, unit rows
    pub fn finish<'g>(&self, f: &Fwd<'g>, pre: Var<'g>, g_other: Var<'g>) -> Result<Var<'g>> {
        let c = &self.cfg;
        let ext = self.out.forward_columns(
            f,
            c.l1 + c.l2 + c.l3 + c.l5,
            &[Input::Broadcast(g_other)],
            false,
        )?; // [1, out]
        Ok(pre.add(ext)?.l2_normalize(1, NORM_EPS)?) // [N, out]
    }

    /// The paper-literal path: the pooled vectors repeated N times and concatenated.
    ///
    /// # Shapes
    /// - `x`: `[N, 6]`, `g_other`: `[1, l5]` → `[N, out]`
    pub fn forward_literal<'g>(
        &self,
        f: &Fwd<'g>,
        x: Var<'g>,
        g_other: Var<'g>,
    ) -> Result<Var<'g>> {
        let n = x.shape()[0];
        let [l1, l2, l3, g] = self.layers(f, x)?;
        let parts = [
            Input::Points(l1),
            Input::Points(l2),
            Input::Points(l3),
            Input::Broadcast(g),
            Input::Broadcast(g_other),
        ];
        Ok(self
            .out
            .forward_concat(f, n, &parts)?
            .l2_normalize(1, NORM_EPS)?)
    }
}

/// The two PSN branches.
#[derive(Debug, Clone)]
pub struct Psn {
    /// Branch on the scene points.
    pub scene: PsnBranch,
    /// Branch on the model points.
    pub model: PsnBranch,
}

impl Psn {
    /// `(F_sa, F_ma)`.
    ///
    /// # Shapes
    /// - `x_scene`: `[N, 6]`, `x_model`: `[M, 6]` → `([N, out], [M, out])`, unit rows
    pub fn forward<'g>(
        &self,
        f: &Fwd<'g>,
        x_scene: Var<'g>,
        x_model: Var<'g>,
    ) -> Result<(Var<'g>, Var<'g>)> {
        let s = self.scene.local(f, x_scene)?;
        let m = self.model.local(f, x_model)?;
        Ok((
            self.scene.finish(f, s.pre, m.global)?,
            self.model.finish(f, m.pre, s.global)?,
        ))
    }
}
