//! A static 3-D KD-tree for exact nearest-neighbour queries (ADD-S, correspondences).
//!
//! Maths: for a query `q` and the stored points `pᵢ`, [`KdTree3::nearest`] returns
//! `argminᵢ ‖q − pᵢ‖` and that distance; [`KdTree3::k_nearest`] the `k` smallest
//! distances in ascending order; [`KdTree3::within`] up to `max` points with
//! `‖q − pᵢ‖ ≤ radius`, nearest first. Distances returned are Euclidean (not squared).
//!
//! **Why kiddo's `ImmutableKdTree`** (kiddo 6.3): the model point
//! sets are fixed once loaded, and the immutable tree is the fastest to query. More
//! importantly, kiddo's *mutable* tree has panicked when more than a bucket's worth
//! (32) of points share a coordinate on the split axis (issues sdd-org/kiddo#78, #475;
//! still so for identical points), which real meshes (duplicated vertices, planar
//! faces) trigger; the immutable tree built with `new_from_slice` has no such limit.
//! kiddo v6 queries go through the builder `tree.query(&q).nearest_one::<M>().execute()`
//! with the `SquaredEuclidean` metric, so radii are squared on the way in and distances
//! rooted on the way out. kiddo documents that coordinates equal to `f64::MAX` are
//! reserved, so [`KdTree3::new`] rejects them together with non-finite ones.
//!
//! **Small sets are scanned**: up to [`SCAN_MAX`] points, [`KdTree3::nearest`] compares the
//! query with every point (eight at a time, vectorised) instead of walking the tree. The
//! distance is the tree's bit for bit (the same squared differences summed in the same order,
//! the least rooted), and for the network's 128 points the scan is several times faster than a
//! tree query; this is the inner loop of the pose step's residual, which scores every pose
//! candidate against them.
//!
//! ```
//! use bipose_geom::kdtree::KdTree3;
//! use nalgebra::Vector3;
//! let pts = [Vector3::new(0.0, 0.0, 0.0), Vector3::new(1.0, 0.0, 0.0), Vector3::new(0.0, 2.0, 0.0)];
//! let tree = KdTree3::new(&pts).unwrap();
//! // (0.9, 0.1, 0) is nearest to point 1, at √(0.01 + 0.01) ≈ 0.1414.
//! let (i, d) = tree.nearest(&Vector3::new(0.9, 0.1, 0.0));
//! assert_eq!(i, 1);
//! assert!((d - 0.02f64.sqrt()).abs() < 1e-12);
//! ```

use crate::GeomError;
use kiddo::{ImmutableKdTree, SquaredEuclidean};
use nalgebra::Vector3;
use std::num::NonZeroUsize;

/// An immutable KD-tree over 3-D points; items are the indices into the input slice.
pub struct KdTree3 {
    tree: ImmutableKdTree<f64, 3>,
    len: usize,
    /// Up to [`SCAN_MAX`] points: their coordinates as columns `[x, y, z]`, padded to a
    /// multiple of [`SCAN_LANES`] with points at infinity (never nearest); else empty.
    scan: [Vec<f64>; 3],
}

/// Point sets up to this size answer [`KdTree3::nearest`] by a scan (module doc).
pub const SCAN_MAX: usize = 512;

/// f64 lanes per step of the scan (one AVX-512 register, two AVX2 ones).
const SCAN_LANES: usize = 8;

/// Per lane `l`, the least squared distance from `q` to the points `8c + l` of the padded
/// columns `[x, y, z]`: `(qx − x)² + (qy − y)² + (qz − z)²`, summed left to right as kiddo's
/// squared Euclidean metric sums it ([`squared_distance`]).
#[multiversion::multiversion(targets("x86_64+avx512f+avx512vl+fma", "x86_64+avx2+fma"))]
fn scan_lanes(cols: &[Vec<f64>; 3], q: &Vector3<f64>) -> [f64; SCAN_LANES] {
    let [xs, ys, zs] = cols;
    let mut best = [f64::INFINITY; SCAN_LANES];
    for ((x, y), z) in xs
        .chunks_exact(SCAN_LANES)
        .zip(ys.chunks_exact(SCAN_LANES))
        .zip(zs.chunks_exact(SCAN_LANES))
    {
        for l in 0..SCAN_LANES {
            let d2 = squared_distance(q, x[l], y[l], z[l]);
            best[l] = if d2 < best[l] { d2 } else { best[l] };
        }
    }
    best
}

/// The squared distance of the scan, one formula for every path.
#[inline(always)]
fn squared_distance(q: &Vector3<f64>, x: f64, y: f64, z: f64) -> f64 {
    let (dx, dy, dz) = (q.x - x, q.y - y, q.z - z);
    dx * dx + dy * dy + dz * dz
}

/// The least of the lanes' minima.
fn least(lanes: &[f64; SCAN_LANES]) -> f64 {
    lanes
        .iter()
        .fold(f64::INFINITY, |a, &b| if b < a { b } else { a })
}

/// The nearest point of the padded columns to `q`: the first index at the least squared
/// distance, and that distance. The lanes' minima come from the vectorised [`scan_lanes`]; the
/// index from a second look at the lanes holding the least one only (a point in eight).
fn scan_nearest(cols: &[Vec<f64>; 3], q: &Vector3<f64>) -> (usize, f64) {
    let lanes = scan_lanes(cols, q);
    let d2 = least(&lanes);
    let [xs, ys, zs] = cols;
    let mut at = usize::MAX;
    for (l, _) in lanes.iter().enumerate().filter(|(_, &v)| v == d2) {
        if let Some(i) = (l..xs.len())
            .step_by(SCAN_LANES)
            .find(|&i| squared_distance(q, xs[i], ys[i], zs[i]) == d2)
        {
            at = at.min(i);
        }
    }
    // A NaN query matches no lane; the tree's answer is then as arbitrary as the first point.
    (if at == usize::MAX { 0 } else { at }, d2)
}

impl std::fmt::Debug for KdTree3 {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("KdTree3")
            .field("len", &self.len)
            .finish_non_exhaustive()
    }
}

impl KdTree3 {
    /// Builds the tree over `points` (at least one; at most `u32::MAX`). Errors on an
    /// empty slice and on a non-finite or `±f64::MAX` coordinate (with its index).
    pub fn new(points: &[Vector3<f64>]) -> Result<Self, GeomError> {
        if points.is_empty() {
            return Err(GeomError::EmptyPointSet {
                what: "KdTree3::new",
            });
        }
        let mut coords = Vec::with_capacity(points.len());
        for (index, p) in points.iter().enumerate() {
            let c = [p.x, p.y, p.z];
            if c.iter().any(|v| !v.is_finite() || v.abs() == f64::MAX) {
                return Err(GeomError::BadPoint {
                    what: "KdTree3::new",
                    index,
                    point: c,
                });
            }
            coords.push(c);
        }
        let tree =
            ImmutableKdTree::<f64, 3>::new_from_slice(&coords).map_err(|e| GeomError::KdTree {
                n_points: points.len(),
                detail: e.to_string(),
            })?;
        let mut scan: [Vec<f64>; 3] = Default::default();
        if points.len() <= SCAN_MAX {
            let padded = points.len().next_multiple_of(SCAN_LANES);
            for (c, col) in scan.iter_mut().enumerate() {
                col.extend(points.iter().map(|p| p[c]));
                col.resize(padded, f64::INFINITY);
            }
        }
        Ok(Self {
            tree,
            len: points.len(),
            scan,
        })
    }

    /// Number of stored points (≥ 1).
    pub fn len(&self) -> usize {
        self.len
    }

    /// Always false: construction rejects empty point sets.
    pub fn is_empty(&self) -> bool {
        self.len == 0
    }

    /// Index of the stored point nearest to `q` and its Euclidean distance. Among
    /// equidistant points (duplicates) any one may be returned.
    pub fn nearest(&self, q: &Vector3<f64>) -> (usize, f64) {
        if self.scanned() {
            let (i, d2) = scan_nearest(&self.scan, q);
            (i, d2.sqrt())
        } else {
            self.tree_nearest(q)
        }
    }

    /// The distance from `q` to the nearest stored point: [`KdTree3::nearest`]'s distance,
    /// bit for bit, faster on scanned sets.
    pub fn nearest_distance(&self, q: &Vector3<f64>) -> f64 {
        if self.scanned() {
            least(&scan_lanes(&self.scan, q)).sqrt()
        } else {
            self.tree_nearest(q).1
        }
    }

    /// Whether [`KdTree3::nearest`] scans (at most [`SCAN_MAX`] points).
    fn scanned(&self) -> bool {
        !self.scan[0].is_empty()
    }

    /// [`KdTree3::nearest`] by the tree walk, whatever the size.
    fn tree_nearest(&self, q: &Vector3<f64>) -> (usize, f64) {
        let r = self
            .tree
            .query(&[q.x, q.y, q.z])
            .nearest_one::<SquaredEuclidean<f64>>()
            .execute();
        (r.item as usize, r.distance.sqrt())
    }

    /// The `min(k, len)` nearest stored points, ascending by distance; empty when `k = 0`.
    pub fn k_nearest(&self, q: &Vector3<f64>, k: usize) -> Vec<(usize, f64)> {
        let Some(k) = NonZeroUsize::new(k.min(self.len)) else {
            return Vec::new();
        };
        self.tree
            .query(&[q.x, q.y, q.z])
            .nearest_n::<SquaredEuclidean<f64>>(k)
            .execute()
            .into_iter()
            .map(|r| (r.item as usize, r.distance.sqrt()))
            .collect()
    }

    /// Up to `max` stored points with distance ≤ `radius`, nearest first. Empty when
    /// `max = 0` or `radius` is negative or NaN.
    pub fn within(&self, q: &Vector3<f64>, radius: f64, max: usize) -> Vec<(usize, f64)> {
        let Some(max) = NonZeroUsize::new(max.min(self.len)) else {
            return Vec::new();
        };
        if radius.is_nan() || radius < 0.0 {
            return Vec::new();
        }
        // Widen the squared radius by a few ulps so that a point at exactly `radius`
        // is not lost to rounding in `radius²`; the rooted distances are filtered below.
        let r2 = if radius.is_finite() {
            radius * radius * (1.0 + 8.0 * f64::EPSILON)
        } else {
            f64::INFINITY
        };
        self.tree
            .query(&[q.x, q.y, q.z])
            .nearest_n::<SquaredEuclidean<f64>>(max)
            .within(r2)
            .execute()
            .into_iter()
            .map(|r| (r.item as usize, r.distance.sqrt()))
            .filter(|&(_, d)| d <= radius)
            .collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{Rng, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    fn brute_sorted(points: &[Vector3<f64>], q: &Vector3<f64>) -> Vec<(usize, f64)> {
        let mut all: Vec<(usize, f64)> = points
            .iter()
            .enumerate()
            .map(|(i, p)| (i, (p - q).norm()))
            .collect();
        all.sort_by(|a, b| a.1.total_cmp(&b.1));
        all
    }

    /// Checks nearest / k_nearest / within against brute force for random queries.
    fn check_against_brute_force(points: &[Vector3<f64>], rng: &mut ChaCha8Rng, n_queries: usize) {
        let tree = KdTree3::new(points).expect("valid points");
        assert_eq!(tree.len(), points.len());
        for _ in 0..n_queries {
            let q = Vector3::new(
                rng.random_range(-1.2..1.2),
                rng.random_range(-1.2..1.2),
                rng.random_range(-1.2..1.2),
            );
            let brute = brute_sorted(points, &q);
            let (i, d) = tree.nearest(&q);
            assert!(
                (d - brute[0].1).abs() < 1e-12,
                "nearest {d} vs {}",
                brute[0].1
            );
            assert!(
                ((points[i] - q).norm() - d).abs() < 1e-12,
                "index must match distance"
            );
            let k = 7;
            let knn = tree.k_nearest(&q, k);
            assert_eq!(knn.len(), k.min(points.len()));
            for (got, want) in knn.iter().zip(&brute) {
                assert!((got.1 - want.1).abs() < 1e-12);
                assert!(((points[got.0] - q).norm() - got.1).abs() < 1e-12);
            }
            // A margin keeps the radius away from ties between the two distance formulas.
            let radius = brute[brute.len().min(20) - 1].1 + 1e-9;
            for max in [1000, 5] {
                let inside = tree.within(&q, radius, max);
                let want = brute.iter().filter(|(_, d)| *d <= radius).count().min(max);
                assert_eq!(inside.len(), want, "within, max {max}");
                assert!(inside.windows(2).all(|w| w[0].1 <= w[1].1));
                assert!(inside.iter().all(|&(_, d)| d <= radius));
            }
        }
    }

    #[test]
    fn matches_brute_force_on_random_points() {
        let mut rng = ChaCha8Rng::seed_from_u64(21);
        for n in [1usize, 2, 33, 500, 3000] {
            let pts: Vec<_> = (0..n)
                .map(|_| {
                    Vector3::new(
                        rng.random_range(-1.0..1.0),
                        rng.random_range(-1.0..1.0),
                        rng.random_range(-1.0..1.0),
                    )
                })
                .collect();
            check_against_brute_force(&pts, &mut rng, 100);
        }
    }

    #[test]
    fn matches_brute_force_on_coplanar_and_collinear_points() {
        let mut rng = ChaCha8Rng::seed_from_u64(22);
        let plane: Vec<_> = (0..2000)
            .map(|_| {
                Vector3::new(
                    rng.random_range(-1.0..1.0),
                    rng.random_range(-1.0..1.0),
                    0.0,
                )
            })
            .collect();
        check_against_brute_force(&plane, &mut rng, 100);
        let line: Vec<_> = (0..500)
            .map(|i| Vector3::new(i as f64 / 500.0, 0.25, -0.5))
            .collect();
        check_against_brute_force(&line, &mut rng, 100);
    }

    #[test]
    fn handles_many_duplicate_points() {
        // 200 identical points (more than kiddo's bucket size 32) plus a few others.
        let mut rng = ChaCha8Rng::seed_from_u64(23);
        let mut pts = vec![Vector3::new(0.1, 0.2, 0.3); 200];
        pts.extend((0..50).map(|_| {
            Vector3::new(
                rng.random_range(-1.0..1.0),
                rng.random_range(-1.0..1.0),
                0.5,
            )
        }));
        check_against_brute_force(&pts, &mut rng, 100);
        let tree = KdTree3::new(&pts).expect("valid");
        let (i, d) = tree.nearest(&Vector3::new(0.1, 0.2, 0.3));
        assert!(d < 1e-15 && i < 200);
        assert_eq!(
            tree.within(&Vector3::new(0.1, 0.2, 0.3), 1e-9, 1000).len(),
            200
        );
        assert_eq!(
            tree.within(&Vector3::new(0.1, 0.2, 0.3), 1e-9, 10).len(),
            10
        );
    }

    /// The scan of small sets gives the tree's distance bit for bit and, without ties, its
    /// point; with duplicates the first of them. Sizes around the lane width and the limit.
    #[test]
    fn the_scan_of_small_sets_gives_the_trees_answers() {
        let mut rng = ChaCha8Rng::seed_from_u64(17);
        for n in [1usize, 5, 8, 9, 128, 333, SCAN_MAX] {
            let pts: Vec<_> = (0..n)
                .map(|_| Vector3::new(rng.random(), rng.random(), rng.random::<f64>()) * 0.2)
                .collect();
            let tree = KdTree3::new(&pts).expect("valid");
            assert!(tree.scanned(), "n = {n} is scanned");
            for _ in 0..300 {
                let q = Vector3::new(rng.random(), rng.random(), rng.random::<f64>()) * 0.4
                    - Vector3::repeat(0.1);
                let (i, d) = tree.nearest(&q);
                let (ti, td) = tree.tree_nearest(&q);
                assert_eq!(d.to_bits(), td.to_bits(), "n = {n}");
                assert_eq!(tree.nearest_distance(&q).to_bits(), td.to_bits(), "n = {n}");
                assert_eq!(i, ti, "n = {n}");
            }
        }
        let dup = [Vector3::new(1.0, 0.0, 0.0), Vector3::x(), Vector3::zeros()];
        let tree = KdTree3::new(&dup).expect("valid");
        assert_eq!(tree.nearest(&Vector3::new(0.9, 0.0, 0.0)).0, 0);
        // Above the limit the tree answers.
        let big: Vec<_> = (0..=SCAN_MAX)
            .map(|k| Vector3::new(k as f64, 0.0, 0.0))
            .collect();
        let tree = KdTree3::new(&big).expect("valid");
        assert!(!tree.scanned());
        assert_eq!(tree.nearest(&Vector3::new(7.2, 0.0, 0.0)).0, 7);
    }

    #[test]
    fn rejects_bad_input_and_handles_edge_queries() {
        assert!(matches!(
            KdTree3::new(&[]),
            Err(GeomError::EmptyPointSet { .. })
        ));
        let bad = [
            Vector3::new(0.0, 0.0, 0.0),
            Vector3::new(f64::NAN, 0.0, 0.0),
        ];
        assert!(matches!(
            KdTree3::new(&bad),
            Err(GeomError::BadPoint { index: 1, .. })
        ));
        let huge = [Vector3::new(f64::MAX, 0.0, 0.0)];
        assert!(matches!(
            KdTree3::new(&huge),
            Err(GeomError::BadPoint { index: 0, .. })
        ));
        let tree = KdTree3::new(&[Vector3::new(1.0, 0.0, 0.0), Vector3::new(3.0, 0.0, 0.0)])
            .expect("valid");
        assert!(tree.k_nearest(&Vector3::zeros(), 0).is_empty());
        assert_eq!(tree.k_nearest(&Vector3::zeros(), 10).len(), 2);
        assert!(tree.within(&Vector3::zeros(), -1.0, 5).is_empty());
        assert!(tree.within(&Vector3::zeros(), f64::NAN, 5).is_empty());
        assert_eq!(tree.within(&Vector3::zeros(), f64::INFINITY, 5).len(), 2);
        assert_eq!(tree.within(&Vector3::zeros(), 1.5, 5).len(), 1);
    }
}
