//! A linear layer over a channel concatenation of per-point and broadcast inputs, computed
//! without materialising the concatenation.
//!
//! For `X = [P₁, …, G₁, …]` where each `Pₖ` is `[N, cₖ]` and each `Gₗ` is a single row `[1, cₗ]`
//! repeated N times, slicing the weight by input columns, `W = [W_P₁ … W_G₁ …]`, gives
//!
//! `X·Wᵀ + b = Σₖ Pₖ·W_Pₖᵀ + 1·(Σₗ Gₗ·W_Gₗᵀ + b)`,
//!
//! i.e. the broadcast inputs become a per-sample bias row: `N·cₗ·out` multiply-adds become `cₗ·out`.
//! The parameters are those of the single linear layer, so the paper-literal path
//! ([`Linear::forward_concat`]) and the fast path ([`Linear::forward_parts`]) share checkpoints.

use crate::error::{NnError, Result};
use crate::fwd::Fwd;
use crate::linear::Linear;
use bipose_tensor::{concat, Var};

/// One input block of a split linear layer.
#[derive(Clone, Copy)]
pub enum Input<'g> {
    /// A per-point block `[N, c]`.
    Points(Var<'g>),
    /// A vector `[1, c]` broadcast to every point.
    Broadcast(Var<'g>),
}

impl<'g> Input<'g> {
    fn var(&self) -> Var<'g> {
        match self {
            Input::Points(v) | Input::Broadcast(v) => *v,
        }
    }

    /// Channels of the block.
    pub fn width(&self) -> usize {
        let s = self.var().shape();
        s.get(1).copied().unwrap_or(0)
    }
}

impl Linear {
    /// The layer applied to the concatenation of `parts`, computed as per-point products plus one
    /// per-sample bias row. The widths of `parts` must add up to `in_dim`.
    ///
    /// # Shapes
    /// - `parts`: `Points [N, cₖ]` and `Broadcast [1, cₗ]`, `Σ c = in` → `[N, out]`
    ///   (`[1, out]` when every part is a broadcast).
    pub fn forward_parts<'g>(&self, f: &Fwd<'g>, parts: &[Input<'g>]) -> Result<Var<'g>> {
        self.check_parts(parts)?;
        self.forward_columns(f, 0, parts, true)
    }

    /// The parts must cover exactly the layer's input channels.
    fn check_parts(&self, parts: &[Input<'_>]) -> Result<()> {
        let total: usize = parts.iter().map(Input::width).sum();
        if total != self.in_dim {
            return Err(NnError::Shape {
                layer: "linear (split)".into(),
                expected: format!("parts adding up to {} channels", self.in_dim),
                got: parts.iter().map(Input::width).collect(),
            });
        }
        Ok(())
    }

    /// The contribution of input columns `[col_start, col_start + Σ cₖ)` to the output, optionally
    /// with the bias. Summing the results over a partition of the columns gives
    /// [`Linear::forward_parts`]; this lets scene-independent parts be computed once and cached.
    ///
    /// # Shapes
    /// - `parts`: as in [`Linear::forward_parts`] → `[N, out]`, or `[1, out]` when all are broadcasts
    pub fn forward_columns<'g>(
        &self,
        f: &Fwd<'g>,
        col_start: usize,
        parts: &[Input<'g>],
        with_bias: bool,
    ) -> Result<Var<'g>> {
        self.forward_columns_onto(f, col_start, parts, with_bias, None, false)
    }

    /// `relu(`[`Linear::forward_parts`]`)`, with the ReLU fused into the per-point node.
    ///
    /// # Shapes
    /// as [`Linear::forward_parts`]
    pub fn forward_parts_relu<'g>(&self, f: &Fwd<'g>, parts: &[Input<'g>]) -> Result<Var<'g>> {
        self.check_parts(parts)?;
        self.forward_columns_onto(f, 0, parts, true, None, true)
    }

    /// [`Linear::forward_columns`] added onto `init` (e.g. a cached contribution of the other
    /// columns), then the ReLU if `relu`: `act(init + Σ parts)`. The per-point parts are one node
    /// ([`bipose_tensor::linear_cols_multi`]) with the ReLU fused: one output buffer that every
    /// product accumulates into, each column block of the weight a strided view, never a copy.
    ///
    /// # Shapes
    /// - `parts`: as in [`Linear::forward_parts`]; `init`: `[N, out]` → `[N, out]` (`[1, out]` when
    ///   all parts are broadcasts and `init` is `None`)
    pub fn forward_columns_onto<'g>(
        &self,
        f: &Fwd<'g>,
        col_start: usize,
        parts: &[Input<'g>],
        with_bias: bool,
        init: Option<Var<'g>>,
        relu: bool,
    ) -> Result<Var<'g>> {
        let total: usize = parts.iter().map(Input::width).sum();
        if parts.is_empty() || col_start + total > self.in_dim {
            return Err(NnError::Shape {
                layer: "linear (columns)".into(),
                expected: format!(
                    "1 or more parts within {} input channels from column {}",
                    self.in_dim, col_start
                ),
                got: parts.iter().map(Input::width).collect(),
            });
        }
        let w = f.param(self.weight);
        // Column offset of every part, then the per-sample row (broadcast parts and bias) first,
        // so that it enters the first per-point product as its bias (no separate add node).
        let mut offs = Vec::with_capacity(parts.len());
        let mut off = col_start;
        for part in parts {
            offs.push(off);
            off += part.width();
        }
        let mut row: Option<Var<'g>> = None;
        for (part, &off) in parts.iter().zip(&offs) {
            if let Input::Broadcast(g) = part {
                let c = part.width();
                let s = g.shape();
                if s.len() != 2 || s[0] != 1 {
                    return Err(NnError::Shape {
                        layer: "linear (broadcast part)".into(),
                        expected: format!("[1, {c}]"),
                        got: s,
                    });
                }
                // [1, out], accumulated onto the row so far.
                row = Some(g.linear_cols(w, off, None, row)?);
            }
        }
        if with_bias {
            if let Some(b) = self.bias {
                let b = f.param(b).reshape(&[1, self.out_dim])?; // [1, out]
                row = Some(match row {
                    Some(acc) => acc.add(b)?,
                    None => b,
                });
            }
        }
        let point_parts: Vec<(Var<'g>, usize)> = parts
            .iter()
            .zip(&offs)
            .filter_map(|(part, &off)| match part {
                Input::Points(x) => Some((*x, off)),
                Input::Broadcast(_) => None,
            })
            .collect();
        if point_parts.is_empty() {
            let r = match (init, row) {
                (Some(i), Some(r)) => i.add(r)?,
                (Some(i), None) => i,
                (None, Some(r)) => r,
                (None, None) => {
                    return Err(NnError::Shape {
                        layer: "linear (columns)".into(),
                        expected: "a non-empty part list".into(),
                        got: vec![],
                    })
                }
            };
            return Ok(if relu { r.relu() } else { r });
        }
        let bias = match row {
            Some(r) => Some(r.reshape(&[self.out_dim])?),
            None => None,
        };
        Ok(bipose_tensor::linear_cols_multi(
            &point_parts,
            w,
            bias,
            init,
            relu,
        )?)
    }

    /// The paper-literal path: broadcasts every `Broadcast` part to `n` rows, concatenates all parts
    /// along the channels and applies the layer. Equal to [`Linear::forward_parts`] up to rounding.
    ///
    /// # Shapes
    /// - `parts`: as in [`Linear::forward_parts`], `n` = N → `[N, out]`
    pub fn forward_concat<'g>(
        &self,
        f: &Fwd<'g>,
        n: usize,
        parts: &[Input<'g>],
    ) -> Result<Var<'g>> {
        let mut cols = Vec::with_capacity(parts.len());
        for part in parts {
            match part {
                Input::Points(x) => cols.push(*x),
                Input::Broadcast(g) => cols.push(g.broadcast_to(&[n, part.width()])?),
            }
        }
        let x = concat(&cols, 1)?; // [N, in]
        self.forward(f, x)
    }
}
