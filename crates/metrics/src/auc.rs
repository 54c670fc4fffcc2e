//! The YCB-Video AUC of a distance list (YCB_Video_toolbox `VOCap`, 0.1 m maximum).
//!
//! Following `plot_accuracy_keyframe.m` / `VOCap` exactly, for `n` distances and the
//! maximum `m` (0.1 m):
//!
//! 1. distances `> m` (and NaN) become ∞; sort ascending; `precᵢ = i/n`, `i = 1..n`;
//! 2. drop the ∞ entries (they still count in `n`), keeping `k` finite `d₁ ≤ … ≤ d_k`;
//! 3. `mrec = [0, d₁ … d_k, m]`, `mpre = [0, prec₁ … prec_k, prec_k]`;
//! 4. `mpre[i] = max(mpre[i], mpre[i−1])` for `i = 1..` (MATLAB's loop from index 2 over
//!    the whole vector, a forward running maximum; a no-op here since `prec` rises);
//! 5. `AP = Σ_{i: mrec[i] ≠ mrec[i−1]} (mrec[i] − mrec[i−1])·mpre[i]`, then `·(1/m)`
//!    (the toolbox's `·10`) and `·100` for a percentage.
//!
//! Each interval takes the precision at its *right* end, so a single error `d < m`
//! already scores 100. With no finite entry the toolbox's `prec(end)` fails; the
//! guarded variant of the script returns 0, and so does [`ycb_auc`].
//!
//! ```
//! use bipose_metrics::ycb_auc;
//! // d = [0.02, 0.06], n = 2: mrec = [0, .02, .06, .1], mpre = [0, .5, 1, 1];
//! // AP = .02·.5 + .04·1 + .04·1 = 0.09 → ·10·100 = 90.
//! assert!((ycb_auc(&[0.06, 0.02], 0.1) - 90.0).abs() < 1e-9);
//! ```

/// The toolbox's maximum distance, metres.
pub const YCB_AUC_MAX_M: f64 = 0.1;

/// YCB-Video AUC (0..100) of `distances_m` with maximum `max` (use [`YCB_AUC_MAX_M`]).
/// An empty list, or a `max` that is not positive and finite, gives 0. A
/// distance outside `[0, max]` (negative, NaN, ∞ or above `max`) counts as a
/// failure, so the result stays within 0..=100.
///
/// # Shapes
/// - `distances_m`: `[n]` per-instance errors (ADD or ADD-S), metres, ∞ for failures.
pub fn ycb_auc(distances_m: &[f64], max: f64) -> f64 {
    let n = distances_m.len();
    if n == 0 || !(max.is_finite() && max > 0.0) {
        return 0.0;
    }
    let mut finite: Vec<f64> = distances_m
        .iter()
        .copied()
        .filter(|d| (0.0..=max).contains(d))
        .collect();
    if finite.is_empty() {
        return 0.0;
    }
    finite.sort_by(f64::total_cmp);
    let k = finite.len();
    let mut mrec = Vec::with_capacity(k + 2);
    let mut mpre = Vec::with_capacity(k + 2);
    mrec.push(0.0);
    mpre.push(0.0);
    for (i, d) in finite.iter().enumerate() {
        mrec.push(*d);
        mpre.push((i + 1) as f64 / n as f64);
    }
    mrec.push(max);
    mpre.push(k as f64 / n as f64);
    for i in 1..mpre.len() {
        mpre[i] = mpre[i].max(mpre[i - 1]);
    }
    let ap: f64 = (1..mrec.len())
        .filter(|&i| mrec[i] != mrec[i - 1])
        .map(|i| (mrec[i] - mrec[i - 1]) * mpre[i])
        .sum();
    ap / max * 100.0
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{Rng, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    #[test]
    fn all_zero_errors_give_100_and_all_large_errors_give_0() {
        // Zeros: mrec = [0, 0, …, 0, 0.1]; only the last interval counts: 0.1·1·10·100.
        assert!((ycb_auc(&[0.0; 17], 0.1) - 100.0).abs() < 1e-9);
        assert_eq!(ycb_auc(&[0.11, 0.5, f64::INFINITY, f64::NAN], 0.1), 0.0);
        assert_eq!(ycb_auc(&[], 0.1), 0.0);
        assert_eq!(ycb_auc(&[0.01], 0.0), 0.0);
    }

    #[test]
    fn hand_cases() {
        // One error: mrec = [0, .05, .1], mpre = [0, 1, 1] → (.05 + .05)·10·100 = 100.
        assert!((ycb_auc(&[0.05], 0.1) - 100.0).abs() < 1e-9);
        // [.02, ∞]: n = 2, finite [.02] with prec .5; mrec = [0, .02, .1],
        // mpre = [0, .5, .5] → (.02·.5 + .08·.5)·1000 = 50.
        assert!((ycb_auc(&[f64::INFINITY, 0.02], 0.1) - 50.0).abs() < 1e-9);
        // [.01, .03, .03, .2]: n = 4, finite [.01, .03, .03], prec [.25, .5, .75];
        // mrec = [0, .01, .03, .03, .1], mpre = [0, .25, .5, .75, .75]; the repeated
        // .03 is skipped: .01·.25 + .02·.5 + .07·.75 = .0025 + .01 + .0525 = .065 → 65.
        assert!((ycb_auc(&[0.03, 0.2, 0.01, 0.03], 0.1) - 65.0).abs() < 1e-9);
        // Exactly the maximum stays finite (the toolbox tests D > max): [.1] → mrec
        // [0, .1, .1], mpre [0, 1, 1] → .1·1 → 100.
        assert!((ycb_auc(&[0.1], 0.1) - 100.0).abs() < 1e-9);
        // Another maximum scales the curve: [.01, .03] with m = .05 →
        // .01·.5 + .02·1 + .02·1 = .045 → /.05 → 90.
        assert!((ycb_auc(&[0.01, 0.03], 0.05) - 90.0).abs() < 1e-9);
    }

    #[test]
    fn auc_is_bounded_monotone_and_order_free() {
        let mut rng = ChaCha8Rng::seed_from_u64(61);
        for _ in 0..300 {
            let n = rng.random_range(1..60);
            let d: Vec<f64> = (0..n).map(|_| rng.random_range(0.0..0.15)).collect();
            let a = ycb_auc(&d, 0.1);
            assert!((0.0..=100.0 + 1e-9).contains(&a));
            let mut rev = d.clone();
            rev.reverse();
            assert!((ycb_auc(&rev, 0.1) - a).abs() < 1e-9);
            // Halving every error can only raise the AUC.
            let half: Vec<f64> = d.iter().map(|x| x / 2.0).collect();
            assert!(ycb_auc(&half, 0.1) >= a - 1e-9);
            // Bounds from step 5: the last interval alone gives (k/n)·(m − d_max)/m, and
            // no precision exceeds k/n (k = errors ≤ m, d_max the largest of them).
            let below: Vec<f64> = d.iter().copied().filter(|x| *x <= 0.1).collect();
            let share = below.len() as f64 / n as f64;
            let d_max = below.iter().copied().fold(0.0, f64::max);
            assert!(a <= 100.0 * share + 1e-9);
            assert!(a >= 100.0 * share * (0.1 - d_max) / 0.1 - 1e-9);
        }
    }
}
