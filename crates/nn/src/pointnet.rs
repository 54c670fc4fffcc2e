//! The PointNet encoder with dense colour fusion (DenseFusion / BiCo-Net `PoseNetFeat`).
//!
//! With `X` the geometry `[xyz, normal]` (`[N, 6]`) and `E` the colour (`[N, c]`: the CNN embedding
//! for the scene, the vertex RGB for the model):
//!
//! - `g₁ = relu(geo1(X))`, `e₁ = relu(col1(E))`, `p₁ = [g₁, e₁]`;
//! - `g₂ = relu(geo2(g₁))`, `e₂ = relu(col2(e₁))`, `p₂ = [g₂, e₂]`;
//! - `h = relu(glob2(relu(glob1(p₂))))`, `pool = mean over the N points of h`;
//! - `F = relu(fuse([p₁, p₂, pool]))`, the pooled vector broadcast to every point.
//!
//! Paper sizes: geometry 6→64→128, colour 32→64→128 (model: 3→64→128), 256→512→1024,
//! 1408→512. The pooled vector enters `fuse` as a per-sample bias ([`crate::split_linear`]).

use crate::error::{NnError, Result};
use crate::fwd::Fwd;
use crate::linear::{Linear, LinearConfig};
use crate::split_linear::Input;
use bipose_tensor::{concat, Var, VarBuilder};
use serde::{Deserialize, Serialize};

/// Sizes of the fused encoder.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PointNetFusionConfig {
    /// Geometry input channels (6: xyz and normal).
    pub geo_in: usize,
    /// Colour input channels (32 for the scene embedding, 3 for model RGB).
    pub col_in: usize,
    /// Width of the first level (64).
    pub w1: usize,
    /// Width of the second level (128).
    pub w2: usize,
    /// Width of the first global layer (512).
    pub w3: usize,
    /// Width of the second global layer, i.e. of the pooled vector (1024).
    pub w4: usize,
    /// Output channels per point (512).
    pub out: usize,
}

impl PointNetFusionConfig {
    /// The paper's sizes with `col_in` colour channels.
    pub fn paper(col_in: usize) -> Self {
        Self {
            geo_in: 6,
            col_in,
            w1: 64,
            w2: 128,
            w3: 512,
            w4: 1024,
            out: 512,
        }
    }

    /// Channels of `[p₁, p₂, pool]`, the input of `fuse` (1408 for the paper's sizes).
    pub fn fuse_in(&self) -> usize {
        2 * self.w1 + 2 * self.w2 + self.w4
    }

    /// Number of scalars the encoder registers.
    pub fn num_params(&self) -> usize {
        [
            (self.geo_in, self.w1),
            (self.col_in, self.w1),
            (self.w1, self.w2),
            (self.w1, self.w2),
            (2 * self.w2, self.w3),
            (self.w3, self.w4),
            (self.fuse_in(), self.out),
        ]
        .iter()
        .map(|&(i, o)| LinearConfig::new(i, o).num_params())
        .sum()
    }

    /// Multiply-adds per point of one forward pass (the pooled vector counted once per sample,
    /// see [`PointNetFusionConfig::macs_per_sample`]).
    pub fn macs_per_point(&self) -> usize {
        self.geo_in * self.w1
            + self.col_in * self.w1
            + 2 * self.w1 * self.w2
            + 2 * self.w2 * self.w3
            + self.w3 * self.w4
            + (2 * self.w1 + 2 * self.w2) * self.out
    }

    /// Multiply-adds of one forward pass over `n` points with the bias trick.
    pub fn macs_per_sample(&self, n: usize) -> usize {
        n * self.macs_per_point() + self.w4 * self.out
    }

    /// Registers `geo1, geo2, col1, col2, glob1, glob2, fuse` under the builder's prefix.
    pub fn init(&self, mut vb: VarBuilder<'_>) -> Result<PointNetFusion> {
        for (key, v) in [
            ("geo_in", self.geo_in),
            ("col_in", self.col_in),
            ("w1", self.w1),
            ("w2", self.w2),
            ("w3", self.w3),
            ("w4", self.w4),
            ("out", self.out),
        ] {
            if v == 0 {
                return Err(NnError::Config {
                    key: format!("{}.{key}", vb.prefix()),
                    detail: "must be positive".into(),
                });
            }
        }
        Ok(PointNetFusion {
            geo1: LinearConfig::new(self.geo_in, self.w1).init(vb.pp("geo1"))?,
            geo2: LinearConfig::new(self.w1, self.w2).init(vb.pp("geo2"))?,
            col1: LinearConfig::new(self.col_in, self.w1).init(vb.pp("col1"))?,
            col2: LinearConfig::new(self.w1, self.w2).init(vb.pp("col2"))?,
            glob1: LinearConfig::new(2 * self.w2, self.w3).init(vb.pp("glob1"))?,
            glob2: LinearConfig::new(self.w3, self.w4).init(vb.pp("glob2"))?,
            fuse: LinearConfig::new(self.fuse_in(), self.out).init(vb.pp("fuse"))?,
            cfg: *self,
        })
    }
}

/// The fused PointNet encoder.
#[derive(Debug, Clone)]
pub struct PointNetFusion {
    /// Geometry level 1.
    pub geo1: Linear,
    /// Geometry level 2.
    pub geo2: Linear,
    /// Colour level 1.
    pub col1: Linear,
    /// Colour level 2.
    pub col2: Linear,
    /// First global layer (on `p₂`).
    pub glob1: Linear,
    /// Second global layer (pooled).
    pub glob2: Linear,
    /// Output layer on `[p₁, p₂, pool]`.
    pub fuse: Linear,
    /// The sizes.
    pub cfg: PointNetFusionConfig,
}

impl PointNetFusion {
    fn levels<'g>(
        &self,
        f: &Fwd<'g>,
        geo: Var<'g>,
        col: Var<'g>,
    ) -> Result<(Var<'g>, Var<'g>, Var<'g>)> {
        let (gs, cs) = (geo.shape(), col.shape());
        if gs.len() != 2
            || cs.len() != 2
            || gs[0] != cs[0]
            || gs[1] != self.cfg.geo_in
            || cs[1] != self.cfg.col_in
        {
            return Err(NnError::Shape {
                layer: "pointnet".into(),
                expected: format!(
                    "geometry [N, {}] and colour [N, {}]",
                    self.cfg.geo_in, self.cfg.col_in
                ),
                got: gs.into_iter().chain(cs).collect(),
            });
        }
        let g1 = self.geo1.forward_relu(f, geo)?; // [N, w1]
        let e1 = self.col1.forward_relu(f, col)?; // [N, w1]
        let g2 = self.geo2.forward_relu(f, g1)?; // [N, w2]
        let e2 = self.col2.forward_relu(f, e1)?; // [N, w2]
        let p1 = concat(&[g1, e1], 1)?; // [N, 2·w1]
        let p2 = concat(&[g2, e2], 1)?; // [N, 2·w2]
        let h = self
            .glob2
            .forward_relu(f, self.glob1.forward_relu(f, p2)?)?; // [N, w4]
        let pool = h.mean_axes(&[0], true)?; // [1, w4]
        Ok((p1, p2, pool))
    }

    /// Encodes a point set (fast path: the pooled vector as a per-sample bias).
    ///
    /// # Shapes
    /// - `geo`: `[N, geo_in]`, `col`: `[N, col_in]` → `[N, out]`
    pub fn forward<'g>(&self, f: &Fwd<'g>, geo: Var<'g>, col: Var<'g>) -> Result<Var<'g>> {
        let (p1, p2, pool) = self.levels(f, geo, col)?;
        let y = self.fuse.forward_parts(
            f,
            &[Input::Points(p1), Input::Points(p2), Input::Broadcast(pool)],
        )?;
        Ok(y.relu()) // [N, out]
    }

    /// The paper-literal path (pooled vector repeated N times and concatenated); same result.
    ///
    /// # Shapes
    /// - `geo`: `[N, geo_in]`, `col`: `[N, col_in]` → `[N, out]`
    pub fn forward_literal<'g>(&self, f: &Fwd<'g>, geo: Var<'g>, col: Var<'g>) -> Result<Var<'g>> {
        let n = geo.shape()[0];
        let (p1, p2, pool) = self.levels(f, geo, col)?;
        let y = self.fuse.forward_concat(
            f,
            n,
            &[Input::Points(p1), Input::Points(p2), Input::Broadcast(pool)],
        )?;
        Ok(y.relu()) // [N, out]
    }
}
