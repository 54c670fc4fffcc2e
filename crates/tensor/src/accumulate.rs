//! Gradient accumulation: sums the gradients of `every` consecutive pushes (e.g. 8 samples of an
//! effective batch) and hands the sum out, `G = Σ_{i<every} g_i`. Scale by `1/every` yourself for a
//! mean.

use crate::ParamGrads;

/// Sums gradients and releases them every `every` pushes.
#[derive(Clone, Debug)]
pub struct GradAccumulator {
    every: usize,
    pending: usize,
    sum: Option<ParamGrads>,
}

impl GradAccumulator {
    /// Releases every `every` pushes (`0` is treated as 1).
    pub fn new(every: usize) -> Self {
        Self {
            every: every.max(1),
            pending: 0,
            sum: None,
        }
    }

    /// Adds `g`; returns the sum when `every` gradients have been pushed since the last release.
    pub fn push(&mut self, g: ParamGrads) -> Option<ParamGrads> {
        match &mut self.sum {
            Some(s) => s.add_assign(&g),
            None => self.sum = Some(g),
        }
        self.pending += 1;
        if self.pending >= self.every {
            self.pending = 0;
            self.sum.take()
        } else {
            None
        }
    }

    /// Gradients pushed since the last release.
    pub fn pending(&self) -> usize {
        self.pending
    }

    /// Releases whatever is pending (e.g. at the end of an epoch) with its count.
    pub fn flush(&mut self) -> Option<(ParamGrads, usize)> {
        let n = std::mem::take(&mut self.pending);
        self.sum.take().map(|s| (s, n))
    }
}
