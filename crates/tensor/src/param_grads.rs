//! Gradients per parameter, with accumulation and global-norm clipping.
//!
//! Global norm: `‖g‖ = sqrt(Σ_p Σ_i g_{p,i}²)` (accumulated in f64). Clipping to `max_norm`
//! multiplies every gradient by `min(1, max_norm / (‖g‖ + 1e-6))` (PyTorch `clip_grad_norm_`).

use crate::{Array, ParamId};

/// Gradients per [`ParamId`] (dense, indexed by id; `None` = no gradient reached the parameter).
#[derive(Clone, Default, Debug)]
pub struct ParamGrads {
    grads: Vec<Option<Array>>,
}

impl ParamGrads {
    /// An empty set.
    pub fn new() -> Self {
        Self::default()
    }

    /// The gradient of `id`, if any.
    pub fn get(&self, id: ParamId) -> Option<&Array> {
        self.grads.get(id.0).and_then(|g| g.as_ref())
    }

    /// Mutable gradient of `id`, if any.
    pub fn get_mut(&mut self, id: ParamId) -> Option<&mut Array> {
        self.grads.get_mut(id.0).and_then(|g| g.as_mut())
    }

    /// `self[id] += g` (moves `g` in when empty).
    pub fn accumulate(&mut self, id: ParamId, g: Array) {
        if self.grads.len() <= id.0 {
            self.grads.resize_with(id.0 + 1, || None);
        }
        match &mut self.grads[id.0] {
            Some(s) => *s += &g,
            slot @ None => *slot = Some(g),
        }
    }

    /// Iterates the parameters that have a gradient.
    pub fn iter(&self) -> impl Iterator<Item = (ParamId, &Array)> {
        self.grads
            .iter()
            .enumerate()
            .filter_map(|(i, g)| g.as_ref().map(|g| (ParamId(i), g)))
    }

    /// Number of parameters with a gradient.
    pub fn len(&self) -> usize {
        self.grads.iter().filter(|g| g.is_some()).count()
    }

    /// True when no parameter has a gradient.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// `self += other`, in place (parameters missing on one side are taken from the other).
    pub fn add_assign(&mut self, other: &ParamGrads) {
        for (id, g) in other.iter() {
            if self.grads.len() <= id.0 {
                self.grads.resize_with(id.0 + 1, || None);
            }
            match &mut self.grads[id.0] {
                Some(s) => *s += g,
                slot @ None => *slot = Some(g.clone()),
            }
        }
    }

    /// Multiplies every gradient by `s`.
    pub fn scale(&mut self, s: f32) {
        for g in self.grads.iter_mut().flatten() {
            g.mapv_inplace(|x| x * s);
        }
    }

    /// `sqrt(Σ g²)` over all gradients.
    pub fn global_norm(&self) -> f32 {
        let ss: f64 = self
            .grads
            .iter()
            .flatten()
            .map(|g| g.iter().map(|&x| (x as f64) * (x as f64)).sum::<f64>())
            .sum();
        ss.sqrt() as f32
    }

    /// Scales all gradients so that their global norm is at most `max_norm`; returns the norm
    /// before clipping.
    pub fn clip_global_norm(&mut self, max_norm: f32) -> f32 {
        let norm = self.global_norm();
        let coef = max_norm / (norm + 1e-6);
        if coef < 1.0 {
            self.scale(coef);
        }
        norm
    }

    /// True when every gradient element is finite.
    pub fn is_finite(&self) -> bool {
        self.grads
            .iter()
            .flatten()
            .all(|g| g.iter().all(|x| x.is_finite()))
    }
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;

    #[test]
    fn norm_clip_and_add() {
        let mut a = ParamGrads::new();
        a.accumulate(ParamId(0), Array::from_elem(vec![2], 3.0));
        a.accumulate(ParamId(2), Array::from_elem(vec![1], 4.0));
        // ‖(3, 3, 4)‖ = sqrt(34)
        assert!((a.global_norm() - 34f32.sqrt()).abs() < 1e-5);
        let mut b = a.clone();
        b.add_assign(&a);
        assert!((b.get(ParamId(2)).unwrap()[0] - 8.0).abs() < 1e-6);
        assert!(b.get(ParamId(1)).is_none());
        let before = b.clip_global_norm(1.0);
        assert!((before - 2.0 * 34f32.sqrt()).abs() < 1e-4);
        assert!((b.global_norm() - 1.0).abs() < 1e-4);
        assert!(b.is_finite());
        b.accumulate(ParamId(1), Array::from_elem(vec![1], f32::NAN));
        assert!(!b.is_finite());
    }
}
