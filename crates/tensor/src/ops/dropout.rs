//! Dropout (inverted): in training mode each element is kept with probability `1 − p` and scaled
//! by `1/(1 − p)`, else zeroed: `y = m ⊙ x / (1 − p)`, `∂L/∂x = m ⊙ g / (1 − p)`. Outside training
//! mode (the default) it is the identity. The mask comes from the graph's seeded RNG
//! ([`crate::Graph::set_seed`]).

use rand::Rng;

use crate::{Array, Var};

impl<'g> Var<'g> {
    /// Dropout with drop probability `p` (clamped to `[0, 1]`; `p = 1` zeroes everything).
    ///
    /// # Shapes
    /// Any; same shape out.
    pub fn dropout(&self, p: f32) -> Var<'g> {
        let p = if p.is_nan() { 0.0 } else { p.clamp(0.0, 1.0) };
        if !self.g.is_training() || p == 0.0 {
            return *self;
        }
        let x = self.value();
        let scale = if p < 1.0 { 1.0 / (1.0 - p) } else { 0.0 };
        let mask: Array = self.g.with_rng(|r| {
            Array::from_shape_fn(x.raw_dim(), |_| {
                if r.random::<f32>() >= p {
                    scale
                } else {
                    0.0
                }
            })
        });
        let y = &*x * &mask;
        let id = self.id;
        self.g.push_op(y, &[id], move |g, s| {
            s.acc_map2(id, g, &mask, |g, m| g * m);
        })
    }
}
