//! Step learning-rate schedule: `lr(e) = base_lr · f_k` where `(e_k, f_k)` is the last milestone
//! with `e_k ≤ e` (factor 1 before the first milestone).
//!
//! ```
//! use bipose_tensor::StepSchedule;
//! let s = StepSchedule::paper(); // 1e-4 × {1, 0.3, 0.1, 0.03, 0.01} at epochs {0, 10, 20, 30, 40}
//! assert!((s.lr_at(15) - 3e-5).abs() < 1e-10);
//! ```

/// Piecewise-constant learning rate over epochs.
#[derive(Clone, Debug, PartialEq)]
pub struct StepSchedule {
    /// Learning rate before scaling.
    pub base_lr: f32,
    /// `(first epoch, factor)` pairs; need not be sorted.
    pub milestones: Vec<(usize, f32)>,
}

impl StepSchedule {
    /// The learning rate at `epoch` (0-based).
    pub fn lr_at(&self, epoch: usize) -> f32 {
        let f = self
            .milestones
            .iter()
            .filter(|(e, _)| *e <= epoch)
            .max_by_key(|(e, _)| *e)
            .map_or(1.0, |(_, f)| *f);
        self.base_lr * f
    }

    /// The paper's schedule: 1e-4 × {1, 0.3, 0.1, 0.03, 0.01} from epochs {0, 10, 20, 30, 40}.
    pub fn paper() -> Self {
        Self {
            base_lr: 1e-4,
            milestones: vec![(0, 1.0), (10, 0.3), (20, 0.1), (30, 0.03), (40, 0.01)],
        }
    }
}
