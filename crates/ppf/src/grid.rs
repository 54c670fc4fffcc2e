//! Uniform voxel grid for fixed-radius neighbour search.
//!
//! Space is cut into cubes of side `cell = radius`; a point `p` lives in cell
//! `⌊p / cell⌋`. Every neighbour within `radius` of a query lies in the 3×3×3
//! block of cells around the query's cell, so a radius query scans 27 cells.
//! Cells are stored sorted by key (no hashing): a query binary-searches each
//! of its 27 keys. Non-finite points are never inserted.
//!
//! ```
//! use bipose_ppf::grid::RadiusGrid;
//! use nalgebra::Vector3;
//! let pts = vec![Vector3::new(0.0, 0.0, 0.0), Vector3::new(0.01, 0.0, 0.0), Vector3::new(1.0, 0.0, 0.0)];
//! let g = RadiusGrid::new(&pts, 0.02);
//! let mut hits = g.within(&Vector3::zeros(), 0.02);
//! hits.sort_by_key(|h| h.0);
//! assert_eq!(hits.iter().map(|h| h.0).collect::<Vec<_>>(), vec![0, 1]);
//! ```

use nalgebra::Vector3;

/// Cell key: integer cell coordinates.
type Key = [i64; 3];

/// A uniform grid over a point set for radius queries.
#[derive(Debug, Clone)]
pub struct RadiusGrid {
    cell: f64,
    /// (key, point index), sorted by key.
    entries: Vec<(Key, u32)>,
    points: Vec<Vector3<f64>>,
}

/// Largest cell coordinate magnitude used (keeps the key arithmetic overflow-free).
const KEY_LIMIT: f64 = 1.0e15;

fn key_of(p: &Vector3<f64>, cell: f64) -> Key {
    let k = |v: f64| (v / cell).floor().clamp(-KEY_LIMIT, KEY_LIMIT) as i64;
    [k(p.x), k(p.y), k(p.z)]
}

impl RadiusGrid {
    /// Builds the grid with cells of side `cell` (metres). A non-positive or
    /// non-finite `cell` is replaced by 1.0 (queries stay correct, only slower).
    pub fn new(points: &[Vector3<f64>], cell: f64) -> Self {
        let cell = if cell.is_finite() && cell > 0.0 {
            cell
        } else {
            1.0
        };
        let mut entries: Vec<(Key, u32)> = points
            .iter()
            .enumerate()
            .filter(|(_, p)| p.iter().all(|v| v.is_finite()))
            .map(|(i, p)| (key_of(p, cell), i as u32))
            .collect();
        entries.sort_unstable();
        Self {
            cell,
            entries,
            points: points.to_vec(),
        }
    }

    /// The cell side length.
    pub fn cell(&self) -> f64 {
        self.cell
    }

    /// All points within `radius` of `q` (inclusive), as `(index, distance)`,
    /// in no particular order. `radius` larger than the cell side is clamped to
    /// the cell side (the 27-cell block only covers one cell of reach).
    pub fn within(&self, q: &Vector3<f64>, radius: f64) -> Vec<(usize, f64)> {
        let mut out = Vec::new();
        self.within_into(q, radius, &mut out);
        out
    }

    /// Like [`RadiusGrid::within`], appending into `out` (cleared first).
    pub fn within_into(&self, q: &Vector3<f64>, radius: f64, out: &mut Vec<(usize, f64)>) {
        out.clear();
        if !q.iter().all(|v| v.is_finite()) || radius.is_nan() || radius < 0.0 {
            return;
        }
        let r = radius.min(self.cell);
        let r2 = r * r;
        let c = key_of(q, self.cell);
        for dx in -1..=1i64 {
            for dy in -1..=1i64 {
                for dz in -1..=1i64 {
                    let key = [c[0] + dx, c[1] + dy, c[2] + dz];
                    let start = self.entries.partition_point(|e| e.0 < key);
                    for e in self.entries[start..].iter().take_while(|e| e.0 == key) {
                        let i = e.1 as usize;
                        let d2 = (self.points[i] - q).norm_squared();
                        if d2 <= r2 {
                            out.push((i, d2.sqrt()));
                        }
                    }
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn matches_brute_force() {
        let mut rng = bipose_testkit::rng(12345);
        let pts: Vec<Vector3<f64>> = (0..400)
            .map(|_| bipose_testkit::random_centered(&mut rng) * 0.2)
            .collect();
        let g = RadiusGrid::new(&pts, 0.03);
        for q in pts.iter().take(50) {
            let mut got: Vec<usize> = g.within(q, 0.03).into_iter().map(|h| h.0).collect();
            got.sort_unstable();
            let want: Vec<usize> = (0..pts.len())
                .filter(|&i| (pts[i] - q).norm() <= 0.03)
                .collect();
            assert_eq!(got, want);
        }
    }

    #[test]
    fn skips_non_finite() {
        let pts = vec![Vector3::new(f64::NAN, 0.0, 0.0), Vector3::zeros()];
        let g = RadiusGrid::new(&pts, 0.1);
        let hits = g.within(&Vector3::zeros(), 0.1);
        assert_eq!(hits.len(), 1);
        assert_eq!(hits[0].0, 1);
        assert!(g.within(&Vector3::new(f64::NAN, 0.0, 0.0), 0.1).is_empty());
    }
}
