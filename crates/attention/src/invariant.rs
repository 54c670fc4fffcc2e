//! Rotation-invariant point descriptors: an alternative PSN input (`attention.psn_input =
//! invariant`, ours, not the paper's).
//!
//! Why: the PSN's attention row of a scene point should peak at its corresponding model point.
//! With `[xyz, normal]` inputs the scene branch sees the camera frame and the model branch the
//! model frame, so matching the two clouds needs the pose the network is trying to find. The
//! 2026-12-18 ablations measured that such a map fits even a target that points at
//! correspondences only at a ~10 % argmax hit rate. These descriptors are unchanged by any
//! rotation and translation of the cloud, so two points on the same part of the object get
//! similar inputs in both clouds.
//!
//! For a point `p` with unit normal `n`, the cloud's centroid `c`, a length scale `s` (the object's
//! diameter, estimated from the model cloud by [`cloud_diameter`]) and the neighbours `q` (normal
//! `m`) of `p` within `r = `[`RADIUS_FRACTION`]` · s`, with `d = q − p` and `d̂ = d/‖d‖`:
//!
//! | channels | value |
//! |---|---|
//! | 0 | `‖p − c‖ / s` |
//! | 1 | `n · (p − c)/‖p − c‖` (0 at the centroid) |
//! | 2–5 | the mean over neighbours of `[‖d‖/r, n·d̂, m·d̂, n·m]` |
//! | 6–9 | their maximum |
//! | 10–13 | their minimum |
//!
//! A point without neighbours gets zeros in channels 2–13. Scene and model clouds have different
//! point densities (the scene covers only the visible part), so the neighbourhood is a radius,
//! not a count, and no channel counts neighbours. Cost: `O(N²)` per cloud (N = 1000: 10⁶ pairs).

use crate::error::{AttentionError, Result};
use bipose_tensor::Array;

/// Channels of [`invariant_features`].
pub const INVARIANT_DIM: usize = 14;

/// Neighbourhood radius as a fraction of the length scale.
pub const RADIUS_FRACTION: f32 = 0.3;

/// What the PSN branches see per point.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Serialize, serde::Deserialize)]
pub enum PsnInput {
    /// `[xyz, normal]` (6 channels), the paper's.
    #[default]
    #[serde(rename = "geometry")]
    Geometry,
    /// The rotation-invariant descriptors of this module ([`INVARIANT_DIM`] channels).
    #[serde(rename = "invariant")]
    Invariant,
}

impl PsnInput {
    /// Input channels of the PSN's first layer.
    pub fn dim(self) -> usize {
        match self {
            PsnInput::Geometry => 6,
            PsnInput::Invariant => INVARIANT_DIM,
        }
    }
}

fn rows(geo: &Array) -> Result<Vec<([f32; 3], [f32; 3])>> {
    let bad = || AttentionError::Shape {
        what: "invariant descriptor input ([xyz, normal])",
        expected: vec![0, 6],
        got: geo.shape().to_vec(),
    };
    let g = geo
        .view()
        .into_dimensionality::<ndarray::Ix2>()
        .map_err(|_| bad())?;
    if g.ncols() != 6 || g.nrows() == 0 {
        return Err(bad());
    }
    Ok(g.rows()
        .into_iter()
        .map(|r| ([r[0], r[1], r[2]], [r[3], r[4], r[5]]))
        .collect())
}

fn sub(a: [f32; 3], b: [f32; 3]) -> [f32; 3] {
    [a[0] - b[0], a[1] - b[1], a[2] - b[2]]
}

fn dot(a: [f32; 3], b: [f32; 3]) -> f32 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}

/// The largest distance between two points of `geo` (`[N, 6]`, `[xyz, normal]`).
pub fn cloud_diameter(geo: &Array) -> Result<f32> {
    let p = rows(geo)?;
    let mut best = 0.0f32;
    for (i, a) in p.iter().enumerate() {
        for b in &p[i + 1..] {
            let d = sub(a.0, b.0);
            best = best.max(dot(d, d));
        }
    }
    Ok(best.sqrt())
}

/// The descriptors of every point of `geo` (`[N, 6]` → `[N, INVARIANT_DIM]`) at length scale
/// `scale` (metres; the object's diameter).
pub fn invariant_features(geo: &Array, scale: f32) -> Result<Array> {
    if !(scale.is_finite() && scale > 0.0) {
        return Err(AttentionError::Config {
            key: "attention.psn_input".into(),
            detail: format!("the invariant descriptors need a positive length scale, got {scale}"),
        });
    }
    let p = rows(geo)?;
    let n = p.len();
    let mut c = [0.0f64; 3];
    for (x, _) in &p {
        for k in 0..3 {
            c[k] += f64::from(x[k]);
        }
    }
    let c = c.map(|v| (v / n as f64) as f32);
    let r = RADIUS_FRACTION * scale;
    let r2 = r * r;
    let mut out = vec![0.0f32; n * INVARIANT_DIM];
    for (i, &(x, nx)) in p.iter().enumerate() {
        let o = &mut out[i * INVARIANT_DIM..(i + 1) * INVARIANT_DIM];
        let to_c = sub(x, c);
        let dc = dot(to_c, to_c).sqrt();
        o[0] = dc / scale;
        o[1] = if dc > 0.0 { dot(nx, to_c) / dc } else { 0.0 };
        let mut sum = [0.0f32; 4];
        let mut max = [f32::NEG_INFINITY; 4];
        let mut min = [f32::INFINITY; 4];
        let mut count = 0usize;
        for (j, &(y, ny)) in p.iter().enumerate() {
            let d = sub(y, x);
            let dd = dot(d, d);
            if j == i || dd >= r2 || dd == 0.0 {
                continue;
            }
            let len = dd.sqrt();
            let u = [d[0] / len, d[1] / len, d[2] / len];
            let f = [len / r, dot(nx, u), dot(ny, u), dot(nx, ny)];
            for k in 0..4 {
                sum[k] += f[k];
                max[k] = max[k].max(f[k]);
                min[k] = min[k].min(f[k]);
            }
            count += 1;
        }
        if count > 0 {
            for k in 0..4 {
                o[2 + k] = sum[k] / count as f32;
                o[6 + k] = max[k];
                o[10 + k] = min[k];
            }
        }
    }
    let len = out.len();
    Array::from_shape_vec(vec![n, INVARIANT_DIM], out).map_err(|_| AttentionError::Shape {
        what: "invariant descriptors",
        expected: vec![n * INVARIANT_DIM],
        got: vec![len],
    })
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;
    use rand::{Rng, SeedableRng};

    /// A random rotation from a random unit quaternion.
    fn rotation(rng: &mut impl Rng) -> [[f32; 3]; 3] {
        let q: [f32; 4] = std::array::from_fn(|_| rng.random_range(-1.0..1.0));
        let l = q.iter().map(|v| v * v).sum::<f32>().sqrt();
        let [w, x, y, z] = q.map(|v| v / l);
        [
            [
                1.0 - 2.0 * (y * y + z * z),
                2.0 * (x * y - w * z),
                2.0 * (x * z + w * y),
            ],
            [
                2.0 * (x * y + w * z),
                1.0 - 2.0 * (x * x + z * z),
                2.0 * (y * z - w * x),
            ],
            [
                2.0 * (x * z - w * y),
                2.0 * (y * z + w * x),
                1.0 - 2.0 * (x * x + y * y),
            ],
        ]
    }

    fn apply(r: &[[f32; 3]; 3], v: [f32; 3]) -> [f32; 3] {
        std::array::from_fn(|i| dot(r[i], v))
    }

    /// Points on a bumpy ellipsoid with their (unnormalised-then-normalised) radial normals.
    fn cloud(n: usize, rng: &mut impl Rng) -> Array {
        let mut v = Vec::with_capacity(n * 6);
        for _ in 0..n {
            let d: [f32; 3] = std::array::from_fn(|_| rng.random_range(-1.0..1.0));
            let l = dot(d, d).sqrt().max(1e-3);
            let p = [0.08 * d[0] / l, 0.05 * d[1] / l, 0.03 * d[2] / l];
            let nn = [p[0] / 0.0064, p[1] / 0.0025, p[2] / 0.0009];
            let nl = dot(nn, nn).sqrt();
            v.extend_from_slice(&p);
            v.extend_from_slice(&nn.map(|x| x / nl));
        }
        Array::from_shape_vec(vec![n, 6], v).unwrap()
    }

    #[test]
    fn unchanged_by_rotation_and_translation() {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(7);
        let geo = cloud(200, &mut rng);
        let s = cloud_diameter(&geo).unwrap();
        let a = invariant_features(&geo, s).unwrap();
        for _ in 0..3 {
            let r = rotation(&mut rng);
            let t: [f32; 3] = std::array::from_fn(|_| rng.random_range(-0.5..0.5));
            let mut moved = geo.clone();
            for mut row in moved.rows_mut() {
                let p = apply(&r, [row[0], row[1], row[2]]);
                let n = apply(&r, [row[3], row[4], row[5]]);
                for k in 0..3 {
                    row[k] = p[k] + t[k];
                    row[3 + k] = n[k];
                }
            }
            let s2 = cloud_diameter(&moved).unwrap();
            assert!((s - s2).abs() < 1e-5, "diameter {s} vs {s2}");
            let b = invariant_features(&moved, s).unwrap();
            let worst = a
                .iter()
                .zip(b.iter())
                .map(|(x, y)| (x - y).abs())
                .fold(0.0f32, f32::max);
            // Points exactly at the radius may flip in or out under rounding; none is here.
            assert!(worst < 2e-4, "descriptors moved by {worst}");
        }
        // The descriptor is not constant: it does carry where on the object a point is.
        let spread = a
            .index_axis(ndarray::Axis(1), 0)
            .iter()
            .fold((f32::INFINITY, f32::NEG_INFINITY), |(lo, hi), &v| {
                (lo.min(v), hi.max(v))
            });
        assert!(spread.1 - spread.0 > 0.1, "{spread:?}");
    }

    #[test]
    fn hand_computed_pair() {
        // Two points 0.1 apart on the x axis, both normals +z, scale 1 → r = 0.3.
        let geo = Array::from_shape_vec(
            vec![2, 6],
            vec![0.0, 0.0, 0.0, 0.0, 0.0, 1.0, 0.1, 0.0, 0.0, 0.0, 0.0, 1.0],
        )
        .unwrap();
        assert!((cloud_diameter(&geo).unwrap() - 0.1).abs() < 1e-7);
        let f = invariant_features(&geo, 1.0).unwrap();
        let row0: Vec<f32> = f.index_axis(ndarray::Axis(0), 0).iter().copied().collect();
        let expect = [
            0.05,
            0.0, // centroid at x = 0.05; the normal is orthogonal to the direction
            0.1 / 0.3,
            0.0,
            0.0,
            1.0, // mean
            0.1 / 0.3,
            0.0,
            0.0,
            1.0, // max
            0.1 / 0.3,
            0.0,
            0.0,
            1.0, // min
        ];
        for (k, (a, b)) in row0.iter().zip(expect).enumerate() {
            assert!((a - b).abs() < 1e-6, "channel {k}: {a} vs {b}");
        }
        // Scale 0.2 → r = 0.06 < 0.1: no neighbours, zeros after the two centroid channels.
        let f = invariant_features(&geo, 0.2).unwrap();
        assert!((f[[0, 0]] - 0.25).abs() < 1e-6);
        assert!(f.iter().skip(2).take(12).all(|&v| v == 0.0));
    }

    #[test]
    fn bad_input_is_an_error() {
        let geo = Array::zeros(vec![4, 5]);
        assert!(matches!(
            invariant_features(&geo, 1.0),
            Err(AttentionError::Shape { .. })
        ));
        assert!(cloud_diameter(&Array::zeros(vec![0, 6])).is_err());
        let ok = Array::zeros(vec![3, 6]);
        for s in [0.0, -1.0, f32::NAN] {
            assert!(matches!(
                invariant_features(&ok, s),
                Err(AttentionError::Config { .. })
            ));
        }
        assert_eq!(PsnInput::Geometry.dim(), 6);
        assert_eq!(PsnInput::Invariant.dim(), INVARIANT_DIM);
    }
}
