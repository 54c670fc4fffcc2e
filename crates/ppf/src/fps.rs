//! Farthest point sampling (FPS).
//!
//! Greedy 2-approximation of the k-centre problem: start from `first`, then
//! repeatedly add the point whose distance to the already chosen set,
//! `d(x) = min_{s ∈ S} ‖x − s‖`, is largest. The running minimum `d` is kept in
//! one array, so the cost is O(k·n). Ties go to the lowest index, which makes
//! the result deterministic given `first`. Positions only (no normals), as in
//! BiCo-Net's `lib/ops.py: fps`.
//!
//! ```
//! use bipose_ppf::fps::farthest_point_sampling;
//! use nalgebra::Vector3;
//! let pts = vec![Vector3::new(0.0, 0.0, 0.0), Vector3::new(0.1, 0.0, 0.0), Vector3::new(1.0, 0.0, 0.0)];
//! let idx = farthest_point_sampling(&pts, 2, 0).unwrap();
//! assert_eq!(idx, vec![0, 2]);
//! ```

use nalgebra::Vector3;

use crate::error::PpfError;

/// Farthest point sampling on positions, deterministic given `first`.
///
/// Returns `k` distinct indices, the first being `first`. Duplicate points are
/// allowed: once every distinct position has been chosen the remaining
/// (zero-distance) points are taken in index order.
///
/// # Shapes
/// `points`: n positions; result: k indices, `k ≤ n`.
///
/// # Errors
/// [`PpfError::TooManySamples`] when `k > n`; [`PpfError::IndexOutOfRange`]
/// when `k > 0` and `first ≥ n`; [`PpfError::NonFinite`] for a NaN/∞ coordinate.
pub fn farthest_point_sampling(
    points: &[Vector3<f64>],
    k: usize,
    first: usize,
) -> Result<Vec<usize>, PpfError> {
    let n = points.len();
    if k > n {
        return Err(PpfError::TooManySamples {
            requested: k,
            available: n,
        });
    }
    if k == 0 {
        return Ok(Vec::new());
    }
    if first >= n {
        return Err(PpfError::IndexOutOfRange {
            what: "fps first index",
            index: first,
            len: n,
        });
    }
    if let Some(bad) = points.iter().position(|p| !p.iter().all(|v| v.is_finite())) {
        return Err(PpfError::NonFinite {
            what: "fps point",
            index: bad,
        });
    }
    // Structure of arrays so the distance update autovectorises.
    let xs: Vec<f64> = points.iter().map(|p| p.x).collect();
    let ys: Vec<f64> = points.iter().map(|p| p.y).collect();
    let zs: Vec<f64> = points.iter().map(|p| p.z).collect();
    // Squared distance to the chosen set; chosen points get −1 so they are never re-picked.
    let mut dist = vec![f64::INFINITY; n];
    let mut out = Vec::with_capacity(k);
    let mut cur = first;
    for _ in 0..k {
        out.push(cur);
        dist[cur] = -1.0;
        let (cx, cy, cz) = (xs[cur], ys[cur], zs[cur]);
        let mut best = 0usize;
        let mut best_d = f64::NEG_INFINITY;
        for i in 0..n {
            let dx = xs[i] - cx;
            let dy = ys[i] - cy;
            let dz = zs[i] - cz;
            let d = dx * dx + dy * dy + dz * dz;
            let m = if d < dist[i] { d } else { dist[i] };
            dist[i] = m;
            if m > best_d {
                best_d = m;
                best = i;
            }
        }
        cur = best;
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    use bipose_testkit::Rng;

    /// `n` points uniform in the unit cube `[0, 1)³`.
    fn random_points(n: usize, seed: u64) -> Vec<Vector3<f64>> {
        let mut rng = bipose_testkit::rng(seed);
        (0..n)
            .map(|_| Vector3::new(rng.random(), rng.random(), rng.random()))
            .collect()
    }

    #[test]
    fn indices_distinct_start_at_first_and_deterministic() {
        let pts = random_points(500, 3);
        let a = farthest_point_sampling(&pts, 100, 17).unwrap();
        let b = farthest_point_sampling(&pts, 100, 17).unwrap();
        assert_eq!(a, b);
        assert_eq!(a[0], 17);
        let mut s = a.clone();
        s.sort_unstable();
        s.dedup();
        assert_eq!(s.len(), 100);
    }

    #[test]
    fn second_point_is_farthest_from_first_and_min_gap_shrinks() {
        let pts = random_points(300, 9);
        let idx = farthest_point_sampling(&pts, 30, 5).unwrap();
        let far = (0..pts.len())
            .max_by(|&i, &j| {
                (pts[i] - pts[5])
                    .norm()
                    .partial_cmp(&(pts[j] - pts[5]).norm())
                    .unwrap()
            })
            .unwrap();
        assert_eq!(idx[1], far);
        // The distance of each new pick to the previously chosen set never increases.
        let mut prev = f64::INFINITY;
        for m in 1..idx.len() {
            let d = idx[..m]
                .iter()
                .map(|&s| (pts[idx[m]] - pts[s]).norm())
                .fold(f64::INFINITY, f64::min);
            assert!(d <= prev + 1e-12, "gap grew at step {m}: {d} > {prev}");
            prev = d;
        }
        // Covering radius: every point lies within the last gap of the chosen set.
        for p in &pts {
            let d = idx
                .iter()
                .map(|&s| (p - pts[s]).norm())
                .fold(f64::INFINITY, f64::min);
            assert!(d <= prev + 1e-12);
        }
    }

    #[test]
    fn duplicates_and_full_sample() {
        let p = Vector3::new(1.0, 2.0, 3.0);
        let pts = vec![p, p, p, Vector3::zeros()];
        let idx = farthest_point_sampling(&pts, 4, 1).unwrap();
        assert_eq!(idx[..2], [1, 3]);
        let mut s = idx.clone();
        s.sort_unstable();
        assert_eq!(s, vec![0, 1, 2, 3]);
    }

    #[test]
    fn errors() {
        let pts = random_points(5, 1);
        assert_eq!(
            farthest_point_sampling(&pts, 6, 0),
            Err(PpfError::TooManySamples {
                requested: 6,
                available: 5
            })
        );
        assert!(matches!(
            farthest_point_sampling(&pts, 2, 5),
            Err(PpfError::IndexOutOfRange {
                index: 5,
                len: 5,
                ..
            })
        ));
        assert_eq!(farthest_point_sampling(&pts, 0, 99), Ok(vec![]));
        let mut bad = pts.clone();
        bad[2].y = f64::NAN;
        assert!(matches!(
            farthest_point_sampling(&bad, 2, 0),
            Err(PpfError::NonFinite { index: 2, .. })
        ));
    }
}
