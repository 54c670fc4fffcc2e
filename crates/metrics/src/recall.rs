//! Recall (accuracy) at a threshold: the share of errors strictly below it.
//!
//! `recall(d, τ) = |{i : dᵢ < τ}| / n` (DenseFusion `eval_linemod.py` and the YCB-Video
//! "< 2 cm" use a strict `<`; bop_toolkit too). ∞ and NaN errors never count. With a
//! per-instance threshold (ADD(-S) < k·diameter) use [`recall_with_thresholds`].
//!
//! ```
//! use bipose_metrics::recall;
//! // Two of the four errors are below 2 cm (0.02 itself is not).
//! assert!((recall(&[0.01, 0.02, 0.015, f64::INFINITY], 0.02) - 0.5).abs() < 1e-12);
//! ```

/// The fraction (0..1) of `distances` strictly below `threshold`; 0 for an empty list.
///
/// # Shapes
/// - `distances`: `[n]` errors (any unit, the same as `threshold`).
pub fn recall(distances: &[f64], threshold: f64) -> f64 {
    if distances.is_empty() {
        return 0.0;
    }
    distances.iter().filter(|d| **d < threshold).count() as f64 / distances.len() as f64
}

/// The fraction (0..1) of `i` with `distances[i] < thresholds[i]`, over the shorter
/// of the two lists (they should have the same length `n`); 0 when empty.
///
/// # Shapes
/// - `distances`, `thresholds`: `[n]`, the same unit.
pub fn recall_with_thresholds(distances: &[f64], thresholds: &[f64]) -> f64 {
    let n = distances.len().min(thresholds.len());
    if n == 0 {
        return 0.0;
    }
    distances
        .iter()
        .zip(thresholds)
        .filter(|(d, t)| d < t)
        .count() as f64
        / n as f64
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn hand_cases() {
        assert_eq!(recall(&[], 1.0), 0.0);
        assert!((recall(&[0.0, 0.0, 0.0], 0.01) - 1.0).abs() < 1e-12);
        assert!((recall(&[f64::NAN, 0.5, 2.0], 1.0) - 1.0 / 3.0).abs() < 1e-12);
        // Per-instance thresholds: 0.01 < 0.02 yes, 0.05 < 0.03 no, 0.02 < 0.02 no.
        let r = recall_with_thresholds(&[0.01, 0.05, 0.02], &[0.02, 0.03, 0.02]);
        assert!((r - 1.0 / 3.0).abs() < 1e-12);
    }
}
