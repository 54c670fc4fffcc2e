//! Elementwise unary ops. For `y = f(x)` the backward rule is `∂L/∂x = ∂L/∂y · f'(x)`:
//!
//! | op | f(x) | f'(x) |
//! |---|---|---|
//! | neg | −x | −1 |
//! | exp | eˣ | y |
//! | log | ln x | 1/x |
//! | sqrt | √x | 1/(2y) |
//! | abs | \|x\| | sign x (0 at 0) |
//! | powf(p) | xᵖ | p·xᵖ⁻¹ |
//! | clamp(lo, hi) | min(max(x, lo), hi) | 1 on [lo, hi], else 0 |
//! | acos | acos(clamp(x, −1+1e-6, 1−1e-6)) | −1/√(1−x²) inside the clamp range, else 0 |
//! | relu | max(x, 0) | 1 if x > 0 else 0 |
//! | gelu (exact, erf form: PyTorch's default) | x·Φ(x) = ½x(1+erf(x/√2)) | Φ(x) + x·φ(x) |
//! | sigmoid | 1/(1+e⁻ˣ) | y(1−y) |
//! | tanh | tanh x | 1−y² |
//! | prelu(a) | x if x > 0 else a·x | 1 or a; ∂/∂a = x if x ≤ 0 |
//!
//! `erf` uses Abramowitz & Stegun 7.1.26 in f32 (|error| ≤ 5.4e-7).

use ndarray::Zip;

use crate::{Array, Result, TensorError, Var};

/// Clamp bound used by [`Var::acos`].
pub const ACOS_EPS: f32 = 1e-6;

/// The error function, Abramowitz & Stegun 7.1.26 (max abs error 1.5e-7 in exact arithmetic;
/// evaluated in f32: 5.4e-7 at worst on [-4, 4] against an f64 series, 9 ulp near 1).
pub fn erf(x: f32) -> f32 {
    let a = x.abs();
    let t = 1.0 / (1.0 + 0.327_591_1 * a);
    let poly = t
        * (0.254_829_6
            + t * (-0.284_496_74 + t * (1.421_413_7 + t * (-1.453_152_1 + t * 1.061_405_4))));
    (1.0 - poly * exp_nonpos(-a * a)).copysign(x)
}

/// `eˣ` for `x ≤ 0` without a libm call, so that loops over it vectorise: `x = n·ln 2 + r` with
/// `|r| ≤ ln 2 / 2`, `eʳ` by the degree-7 Taylor-like minimax polynomial of Cephes' `expf`, and
/// `2ⁿ` written into the exponent bits. Relative error ≤ 2e-7 on `[-87, 0]`; below −87 (where
/// `eˣ` is under f32's normal range) it returns `e⁻⁸⁷`, and NaN stays NaN. Positive inputs are
/// clamped to 0 (callers pass `x − max` or `−a²`).
#[inline]
pub fn exp_nonpos(x: f32) -> f32 {
    const LOG2E: f32 = std::f32::consts::LOG2_E;
    const LN2_HI: f32 = 0.693_359_4;
    const LN2_LO: f32 = -2.121_944_4e-4;
    let x = x.clamp(-87.0, 0.0);
    // Round to nearest for x ≤ 0: truncation of (t − 0.5) toward zero.
    let n = (x * LOG2E - 0.5) as i32;
    let nf = n as f32;
    let r = x - nf * LN2_HI - nf * LN2_LO;
    let p = 1.987_569_1e-4_f32;
    let p = p * r + 1.398_199_9e-3;
    let p = p * r + 8.333_452e-3;
    let p = p * r + 4.166_579_6e-2;
    let p = p * r + 0.166_666_65;
    let p = p * r + 0.5;
    let er = p * r * r + r + 1.0;
    er * f32::from_bits(((n + 127) as u32) << 23)
}

fn gelu_f(x: f32) -> f32 {
    0.5 * x * (1.0 + erf(x * std::f32::consts::FRAC_1_SQRT_2))
}

fn gelu_df(x: f32) -> f32 {
    let cdf = 0.5 * (1.0 + erf(x * std::f32::consts::FRAC_1_SQRT_2));
    let pdf = exp_nonpos(-0.5 * x * x) * 0.398_942_3; // 1/sqrt(2π)
    cdf + x * pdf
}

impl<'g> Var<'g> {
    /// Elementwise `y = f(x)` with backward `g · df(x, y)`.
    pub(crate) fn map_unary<D: Fn(f32, f32) -> f32 + Sync + Send + 'static>(
        &self,
        f: impl Fn(f32) -> f32 + Sync + Send,
        df: D,
    ) -> Var<'g> {
        let name = crate::profile::op_name_of::<D>();
        let x = self.value();
        let y = crate::par::map1(&x, f);
        let id = self.id;
        if !self.g.needs_grad(&[id]) {
            return self.g.push_op_boxed(y, false, None, name);
        }
        let out = std::sync::Arc::new(y);
        let yv = std::sync::Arc::clone(&out);
        self.g.push_op_arc_named(
            out,
            &[id],
            move |g, s| {
                s.acc_map3(id, g, &x, &yv, |g, x, y| g * df(x, y));
            },
            name,
        )
    }

    /// `−x`.
    ///
    /// # Shapes
    /// Any; same shape out.
    pub fn neg(&self) -> Var<'g> {
        self.map_unary(|x| -x, |_, _| -1.0)
    }
    /// `eˣ`.
    ///
    /// # Shapes
    /// Any; same shape out.
    pub fn exp(&self) -> Var<'g> {
        self.map_unary(f32::exp, |_, y| y)
    }
    /// `ln x`.
    ///
    /// # Shapes
    /// Any; same shape out.
    pub fn log(&self) -> Var<'g> {
        self.map_unary(f32::ln, |x, _| 1.0 / x)
    }
    /// `√x`.
    ///
    /// # Shapes
    /// Any; same shape out.
    pub fn sqrt(&self) -> Var<'g> {
        self.map_unary(f32::sqrt, |_, y| 0.5 / y)
    }
    /// `|x|`.
    ///
    /// # Shapes
    /// Any; same shape out.
    pub fn abs(&self) -> Var<'g> {
        self.map_unary(f32::abs, |x, _| {
            if x > 0.0 {
                1.0
            } else if x < 0.0 {
                -1.0
            } else {
                0.0
            }
        })
    }
    /// `xᵖ` (NaN for negative x and non-integer p, as `f32::powf`).
    ///
    /// # Shapes
    /// Any; same shape out.
    pub fn powf(&self, p: f32) -> Var<'g> {
        self.map_unary(move |x| x.powf(p), move |x, _| p * x.powf(p - 1.0))
    }
    /// `min(max(x, lo), hi)`; gradient 1 on `[lo, hi]`, 0 outside.
    ///
    /// # Shapes
    /// Any; same shape out.
    pub fn clamp(&self, lo: f32, hi: f32) -> Var<'g> {
        self.map_unary(
            move |x| x.max(lo).min(hi),
            move |x, _| if x >= lo && x <= hi { 1.0 } else { 0.0 },
        )
    }
    /// `acos(clamp(x, −1+1e-6, 1−1e-6))` (finite gradient everywhere).
    ///
    /// # Shapes
    /// Any; same shape out.
    pub fn acos(&self) -> Var<'g> {
        let lo = -1.0 + ACOS_EPS;
        let hi = 1.0 - ACOS_EPS;
        self.map_unary(
            move |x| x.max(lo).min(hi).acos(),
            move |x, _| {
                if x >= lo && x <= hi {
                    -1.0 / (1.0 - x * x).sqrt()
                } else {
                    0.0
                }
            },
        )
    }
    /// `max(x, 0)`.
    ///
    /// # Shapes
    /// Any; same shape out.
    pub fn relu(&self) -> Var<'g> {
        self.map_unary(|x| x.max(0.0), |x, _| if x > 0.0 { 1.0 } else { 0.0 })
    }
    /// GELU, exact erf form `½x(1+erf(x/√2))` (PyTorch `approximate='none'`).
    ///
    /// # Shapes
    /// Any; same shape out.
    pub fn gelu(&self) -> Var<'g> {
        self.map_unary(gelu_f, |x, _| gelu_df(x))
    }
    /// `1/(1+e⁻ˣ)`, evaluated stably for large |x|.
    ///
    /// # Shapes
    /// Any; same shape out.
    pub fn sigmoid(&self) -> Var<'g> {
        self.map_unary(
            |x| {
                if x >= 0.0 {
                    1.0 / (1.0 + (-x).exp())
                } else {
                    let e = x.exp();
                    e / (1.0 + e)
                }
            },
            |_, y| y * (1.0 - y),
        )
    }
    /// `tanh x`.
    ///
    /// # Shapes
    /// Any; same shape out.
    pub fn tanh(&self) -> Var<'g> {
        self.map_unary(f32::tanh, |_, y| 1.0 - y * y)
    }

    /// PReLU with one shared slope (PyTorch `num_parameters=1`): `x if x > 0 else a·x`.
    ///
    /// # Shapes
    /// `self`: any; `slope`: exactly one element; output as `self`.
    pub fn prelu(&self, slope: Var<'g>) -> Result<Var<'g>> {
        self.same_graph("prelu", &slope)?;
        let av = slope.value();
        if av.len() != 1 {
            return Err(crate::error::shape_err(
                "prelu",
                self.value().shape(),
                av.shape(),
                "slope must have exactly one element",
            ));
        }
        let a = av.iter().next().copied().ok_or(TensorError::Invalid {
            op: "prelu",
            detail: "empty slope".into(),
        })?;
        let x = self.value();
        let mut y = Array::zeros(x.raw_dim());
        let n = y.len();
        crate::par::zip2(Zip::from(&mut y).and(&*x), n, |y, &x| {
            *y = if x > 0.0 { x } else { a * x }
        });
        let (ix, ia) = (self.id, slope.id);
        let ashape = av.shape().to_vec();
        Ok(self.g.push_op(y, &[ix, ia], move |g, s| {
            s.acc_map2(ix, g, &x, |g, x| if x > 0.0 { g } else { a * g });
            if s.wants(ia) {
                let d: f32 =
                    Zip::from(g).and(&*x).fold(
                        0.0f32,
                        |acc, &g, &x| if x > 0.0 { acc } else { acc + g * x },
                    );
                s.acc(ia, Array::from_elem(ashape.clone(), d));
            }
        }))
    }
}

#[cfg(test)]
mod erf_tests {
    /// erf by its Maclaurin series in f64 (accurate to ~1e-11 for |x| ≤ 4).
    fn erf_series(x: f64) -> f64 {
        let (mut term, mut sum) = (x, x);
        for n in 1..120 {
            term *= -x * x / n as f64;
            sum += term / (2 * n + 1) as f64;
        }
        sum * 2.0 / std::f64::consts::PI.sqrt()
    }

    #[test]
    fn exp_nonpos_matches_f64_exp() {
        let mut worst = 0.0f64;
        for i in 0..=870_000 {
            let x = -(i as f32) * 1e-4;
            let want = (x as f64).exp();
            let rel = ((super::exp_nonpos(x) as f64 - want) / want).abs();
            worst = worst.max(rel);
        }
        assert!(worst < 2e-7, "max relative error {worst:e}");
        assert_eq!(super::exp_nonpos(0.0), 1.0);
        assert!(super::exp_nonpos(-1000.0) < 1e-37 && super::exp_nonpos(-1000.0) >= 0.0);
        assert!(super::exp_nonpos(f32::NAN).is_nan());
    }

    #[test]
    fn erf_matches_the_series_within_6e_7() {
        let mut worst = 0.0f64;
        for i in -4000..=4000 {
            let x = i as f64 / 1000.0;
            let e = (super::erf(x as f32) as f64 - erf_series(x)).abs();
            worst = worst.max(e);
        }
        assert!(worst < 6e-7, "max |erf − series| = {worst:e}");
        assert!((super::erf(10.0) - 1.0).abs() < 1e-7 && (super::erf(-10.0) + 1.0).abs() < 1e-7);
        assert!(super::erf(0.0).abs() < 6e-7);
    }
}
