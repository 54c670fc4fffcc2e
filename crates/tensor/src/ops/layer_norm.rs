//! Layer normalisation over one axis (the channel axis, e.g. axis 1 of `[B, C, H, W]`, like
//! ConvNeXt's `LayerNorm(data_format="channels_first")`, or the last axis).
//!
//! Per lane along `axis` with `n` entries: `μ = Σx/n`, `σ² = Σ(x−μ)²/n` (biased),
//! `x̂ = (x−μ)/√(σ²+ε)`, `y = x̂ ⊙ w + b`. Backward with `ĝ = g ⊙ w`:
//! `∂L/∂x = (ĝ − mean(ĝ) − x̂ · mean(ĝ ⊙ x̂)) / √(σ²+ε)`, `∂L/∂w = Σ_lanes g ⊙ x̂`,
//! `∂L/∂b = Σ_lanes g`.

use ndarray::{Array1, Axis, Zip};

use crate::error::{check_axis, shape_err};
use crate::{Array, Result, Var};

impl<'g> Var<'g> {
    /// Layer norm over `axis` with optional affine `weight`/`bias` of length `shape[axis]`.
    ///
    /// # Shapes
    /// `self`: any with `axis < ndim`; `weight`, `bias`: `[shape[axis]]`; output as `self`.
    pub fn layer_norm(
        &self,
        axis: usize,
        weight: Option<Var<'g>>,
        bias: Option<Var<'g>>,
        eps: f32,
    ) -> Result<Var<'g>> {
        let x = self.value();
        let shape = x.shape().to_vec();
        check_axis("layer_norm", axis, &shape)?;
        let c = shape[axis];
        let affine = |v: &Option<Var<'g>>| -> Result<Option<(usize, Array1<f32>)>> {
            match v {
                None => Ok(None),
                Some(v) => {
                    self.same_graph("layer_norm", v)?;
                    let a = v.value();
                    if a.shape() != [c] {
                        return Err(shape_err(
                            "layer_norm",
                            &shape,
                            a.shape(),
                            format!("weight/bias must be [{c}] (shape[{axis}])"),
                        ));
                    }
                    Ok(Some((v.id, a.iter().copied().collect())))
                }
            }
        };
        let w = affine(&weight)?;
        let b = affine(&bias)?;
        let mut xhat = Array::zeros(x.raw_dim());
        let mut red = shape.clone();
        red.remove(axis);
        let mut rstd = Array::zeros(red);
        let n = x.len();
        crate::par::zip3(
            Zip::from(x.lanes(Axis(axis)))
                .and(xhat.lanes_mut(Axis(axis)))
                .and(&mut rstd),
            n,
            |xl, mut hl, r| {
                let nf = xl.len() as f32;
                let mu = xl.sum() / nf;
                let var = xl.iter().map(|&v| (v - mu) * (v - mu)).sum::<f32>() / nf;
                let rs = 1.0 / (var + eps).sqrt();
                for (h, &v) in hl.iter_mut().zip(xl.iter()) {
                    *h = (v - mu) * rs;
                }
                *r = rs;
            },
        );
        let mut y = xhat.clone();
        if w.is_some() || b.is_some() {
            let wv = w.as_ref().map(|t| t.1.clone());
            let bv = b.as_ref().map(|t| t.1.clone());
            crate::par::zip2(
                Zip::from(y.lanes_mut(Axis(axis))).and(xhat.lanes(Axis(axis))),
                n,
                |mut yl, hl| {
                    for (k, (y, &h)) in yl.iter_mut().zip(hl.iter()).enumerate() {
                        let wk = wv.as_ref().map_or(1.0, |w| w[k]);
                        let bk = bv.as_ref().map_or(0.0, |b| b[k]);
                        *y = h * wk + bk;
                    }
                },
            );
        }
        let ix = self.id;
        let mut parents = vec![ix];
        parents.extend(w.as_ref().map(|t| t.0));
        parents.extend(b.as_ref().map(|t| t.0));
        Ok(self.g.push_op(y, &parents, move |g, s| {
            let wv = w.as_ref().map(|t| &t.1);
            if s.wants(ix) {
                let (slot, _) = s.slot(ix, &shape);
                crate::par::zip4(
                    Zip::from(slot.lanes_mut(Axis(axis)))
                        .and(g.lanes(Axis(axis)))
                        .and(xhat.lanes(Axis(axis)))
                        .and(&rstd),
                    g.len(),
                    |mut dl, gl, hl, &rs| {
                        let nf = gl.len() as f32;
                        let mut m1 = 0.0f32;
                        let mut m2 = 0.0f32;
                        for (k, (&g, &h)) in gl.iter().zip(hl.iter()).enumerate() {
                            let gh = g * wv.map_or(1.0, |w| w[k]);
                            m1 += gh;
                            m2 += gh * h;
                        }
                        m1 /= nf;
                        m2 /= nf;
                        for (k, ((d, &g), &h)) in
                            dl.iter_mut().zip(gl.iter()).zip(hl.iter()).enumerate()
                        {
                            let gh = g * wv.map_or(1.0, |w| w[k]);
                            *d += rs * (gh - m1 - h * m2);
                        }
                    },
                );
            }
            if let Some((iw, _)) = &w {
                if s.wants(*iw) {
                    let mut dw = Array1::<f32>::zeros(c);
                    Zip::from(g.lanes(Axis(axis)))
                        .and(xhat.lanes(Axis(axis)))
                        .for_each(|gl, hl| {
                            Zip::from(&mut dw)
                                .and(&gl)
                                .and(&hl)
                                .for_each(|d, &g, &h| *d += g * h);
                        });
                    s.acc(*iw, dw.into_dyn());
                }
            }
            if let Some((ib, _)) = &b {
                if s.wants(*ib) {
                    let mut db = Array1::<f32>::zeros(c);
                    for gl in g.lanes(Axis(axis)) {
                        db += &gl;
                    }
                    s.acc(*ib, db.into_dyn());
                }
            }
        }))
    }
}
