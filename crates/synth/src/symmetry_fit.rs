//! The symmetry of a mesh known to be symmetric, fitted to its geometry.
//!
//! YCB-Video's textured meshes come without a `models_info.json`; a dataset's list says
//! which classes are symmetric (PoseCNN's five, BOP's eight), not about which axis. This
//! module finds the axis: the candidates are the three principal axes of the surface and
//! the three model axes, all through its area-weighted centroid; each is scored by how far
//! the surface moves under a rotation about it, and the best-scoring passing one is taken.
//!
//! # Maths
//! With `P` = `n` points sampled on the surface (area-weighted) and `Q` = the vertices
//! plus `4n` more surface samples, the residual of a rigid map `T` is
//! `r(T) = mean_{p ∈ P} min_{q ∈ Q} ‖T(p) − q‖`, and `r(I)` is the sampling floor. For a
//! principal axis `a` through the centroid `c`, `T_θ(p) = R_a(θ)(p − c) + c`; the axis is
//! a **continuous** symmetry when `max(r(T_{π/4}), r(T_{π/3}), r(T_{π/2})) ≤ κ·r(I) + ε·d`,
//! and a **discrete** 180° symmetry when `r(T_π) ≤ κ·r(I) + ε·d` (`d` the diameter,
//! `κ = 2`, `ε = 0.005`). When no axis passes, the best 180° axis is taken (the dataset
//! said the object is symmetric; clamps are only nearly so), and
//! [`SymmetryFit::within_tolerance`] is false.
//!
//! ```
//! use bipose_synth::primitives::MeshBuilder;
//! use bipose_synth::symmetry_fit::fit_symmetry;
//! use bipose_synth::model_info::Symmetry;
//! use nalgebra::{Matrix3, Vector3};
//! let mut b = MeshBuilder::new();
//! let c = Vector3::repeat(0.5);
//! b.add_cylinder(&Matrix3::identity(), &Vector3::zeros(), 0.03, 0.1, 48, &[c, c], c, c);
//! let fit = fit_symmetry(&b.finish());
//! assert!(matches!(fit.symmetry, Symmetry::Continuous { axis, .. } if axis.z.abs() > 0.99));
//! ```

use nalgebra::{Matrix3, Matrix4, Rotation3, SymmetricEigen, Unit, Vector3};
use rayon::prelude::*;

use bipose_data::mesh::{sample_surface, Mesh};
use bipose_geom::KdTree3;

use crate::model_info::Symmetry;

/// Surface points scored per candidate.
const N_QUERY: usize = 600;
/// Relative slack over the sampling floor.
const KAPPA: f64 = 2.0;
/// Absolute slack, as a fraction of the diameter.
const EPS: f64 = 0.005;

/// The fitted symmetry and the residuals behind it (metres).
#[derive(Debug, Clone, PartialEq)]
pub struct SymmetryFit {
    /// The symmetry (translations in metres).
    pub symmetry: Symmetry,
    /// The sampling floor `r(I)`.
    pub floor: f64,
    /// Per candidate axis (principal, then model x, y, z): `(axis, continuous residual,
    /// 180° residual)`.
    pub axes: Vec<(Vector3<f64>, f64, f64)>,
    /// Whether the chosen symmetry passed the threshold (false: the best 180° axis was taken).
    pub within_tolerance: bool,
}

/// `r(T)` of the module doc: the mean distance from `T(p)` to its nearest reference point,
/// the nearest found by `tree` (built over `reference`) and its distance recomputed from the
/// two points, as a scan over `reference` computes it ([`nearest_distances`]). The distances are
/// summed in query order, so the mean does not depend on the thread count.
fn residual(
    query: &[Vector3<f64>],
    reference: &[Vector3<f64>],
    tree: &KdTree3,
    t: &(dyn Fn(&Vector3<f64>) -> Vector3<f64> + Sync),
) -> f64 {
    let d = nearest_distances(query, reference, tree, t);
    d.iter().sum::<f64>() / query.len().max(1) as f64
}

/// `min_{q ∈ reference} ‖T(p) − q‖` for every `p` of `query`, in query order.
fn nearest_distances(
    query: &[Vector3<f64>],
    reference: &[Vector3<f64>],
    tree: &KdTree3,
    t: &(dyn Fn(&Vector3<f64>) -> Vector3<f64> + Sync),
) -> Vec<f64> {
    query
        .par_iter()
        .map(|p| {
            let x = t(p);
            let (j, _) = tree.nearest(&x);
            (x - reference[j]).norm_squared().sqrt()
        })
        .collect()
}

/// Fits the symmetry of `mesh` (see the module doc). A mesh that cannot be sampled (no
/// faces, zero area) gets `Symmetry::None`.
pub fn fit_symmetry(mesh: &Mesh) -> SymmetryFit {
    let none = SymmetryFit {
        symmetry: Symmetry::None,
        floor: 0.0,
        axes: Vec::new(),
        within_tolerance: false,
    };
    let (Ok(q), Ok(r)) = (
        sample_surface(mesh, N_QUERY, 17),
        sample_surface(mesh, 4 * N_QUERY, 29),
    ) else {
        return none;
    };
    let query = q.points;
    let mut reference = r.points;
    reference.extend_from_slice(&mesh.positions);
    let Ok(tree) = KdTree3::new(&reference) else {
        return none;
    };
    let n = query.len() as f64;
    let c = query.iter().sum::<Vector3<f64>>() / n;
    let mut cov = Matrix3::zeros();
    for p in &query {
        let d = p - c;
        cov += d * d.transpose();
    }
    let eig = SymmetricEigen::new(cov / n);
    let diameter = mesh.diameter();
    let floor = residual(&query, &reference, &tree, &|p| *p);
    let tol = KAPPA * floor + EPS * diameter;
    let rotate = |axis: &Vector3<f64>, angle: f64| {
        let r = *Rotation3::from_axis_angle(&Unit::new_normalize(*axis), angle).matrix();
        move |p: &Vector3<f64>| r * (p - c) + c
    };
    // The principal axes, and the model axes (scanned meshes are usually aligned with
    // them, and a principal axis of a near-degenerate spectrum is not).
    let mut candidates: Vec<Vector3<f64>> = (0..3)
        .map(|k| eig.eigenvectors.column(k).into_owned())
        .collect();
    candidates.extend([Vector3::x(), Vector3::y(), Vector3::z()]);
    let mut axes = Vec::with_capacity(candidates.len());
    for a in candidates {
        let cont = [
            std::f64::consts::FRAC_PI_4,
            std::f64::consts::FRAC_PI_3,
            std::f64::consts::FRAC_PI_2,
        ]
        .iter()
        .map(|&t| residual(&query, &reference, &tree, &rotate(&a, t)))
        .fold(0.0f64, f64::max);
        let half = residual(&query, &reference, &tree, &rotate(&a, std::f64::consts::PI));
        axes.push((a, cont, half));
    }
    let flip = |a: &Vector3<f64>| {
        let r =
            *Rotation3::from_axis_angle(&Unit::new_normalize(*a), std::f64::consts::PI).matrix();
        let t = c - r * c;
        let mut m = Matrix4::identity();
        m.fixed_view_mut::<3, 3>(0, 0).copy_from(&r);
        m.fixed_view_mut::<3, 1>(0, 3).copy_from(&t);
        m
    };
    let best_cont = axes.iter().min_by(|x, y| x.1.total_cmp(&y.1)).copied();
    if let Some((a, cont, _)) = best_cont.filter(|b| b.1 <= tol) {
        let _ = cont;
        return SymmetryFit {
            symmetry: Symmetry::Continuous {
                axis: a.normalize(),
                offset: c,
            },
            floor,
            axes,
            within_tolerance: true,
        };
    }
    // Passing 180° axes, best first, without near-duplicates (a principal axis and the model
    // axis it nearly equals).
    let mut order: Vec<&(Vector3<f64>, f64, f64)> = axes.iter().filter(|x| x.2 <= tol).collect();
    order.sort_by(|x, y| x.2.total_cmp(&y.2));
    let mut kept: Vec<Vector3<f64>> = Vec::new();
    for (a, _, _) in order {
        if kept.iter().all(|k| k.dot(a).abs() < 0.95) && kept.len() < 2 {
            kept.push(*a);
        }
    }
    let passing: Vec<Matrix4<f64>> = kept.iter().map(flip).collect();
    if !passing.is_empty() {
        // Two perpendicular 180° axes imply the third; the group is {I, F1, F2, F3}.
        let list = if passing.len() == 2 {
            let third = passing[0] * passing[1];
            vec![passing[0], passing[1], third]
        } else {
            passing
        };
        return SymmetryFit {
            symmetry: Symmetry::Discrete(list),
            floor,
            axes,
            within_tolerance: true,
        };
    }
    let best = axes
        .iter()
        .min_by(|x, y| x.2.total_cmp(&y.2))
        .map(|x| flip(&x.0));
    SymmetryFit {
        symmetry: best.map_or(Symmetry::None, |m| Symmetry::Discrete(vec![m])),
        floor,
        axes,
        within_tolerance: false,
    }
}

#[cfg(test)]
mod tests {
    use super::nearest_distances;
    use bipose_data::mesh::{sample_surface, Mesh};
    use bipose_geom::KdTree3;
    use nalgebra::{Rotation3, Unit, Vector3};

    /// The distances by the tree equal a scan's, bit for bit, at the identity and under the
    /// rotations the fit tries.
    fn tree_equals_scan(mesh: &Mesh) {
        let query = sample_surface(mesh, 600, 17).expect("sample").points;
        let mut reference = sample_surface(mesh, 2400, 29).expect("sample").points;
        reference.extend_from_slice(&mesh.positions);
        let tree = KdTree3::new(&reference).expect("tree");
        let c = query.iter().sum::<Vector3<f64>>() / query.len() as f64;
        for (axis, angle) in [
            (Vector3::z(), 0.0),
            (Vector3::z(), std::f64::consts::FRAC_PI_3),
            (Vector3::new(1.0, 2.0, 0.5), std::f64::consts::PI),
            (Vector3::x(), std::f64::consts::FRAC_PI_2),
        ] {
            let r = *Rotation3::from_axis_angle(&Unit::new_normalize(axis), angle).matrix();
            let t = move |p: &Vector3<f64>| r * (p - c) + c;
            let by_tree = nearest_distances(&query, &reference, &tree, &t);
            for (p, d) in query.iter().zip(&by_tree) {
                let x = t(p);
                let scan = reference
                    .iter()
                    .map(|q| (x - q).norm_squared())
                    .fold(f64::INFINITY, f64::min)
                    .sqrt();
                assert_eq!(d.to_bits(), scan.to_bits(), "{d} vs {scan}");
            }
        }
    }

    #[test]
    fn nearest_distances_by_tree_equal_the_scan() {
        let mut b = crate::primitives::MeshBuilder::new();
        let c = Vector3::repeat(0.5);
        b.add_cylinder(
            &nalgebra::Matrix3::identity(),
            &Vector3::zeros(),
            0.03,
            0.1,
            48,
            &[c, c],
            c,
            c,
        );
        tree_equals_scan(&b.finish());
        if let Some(root) = bipose_testkit::shared_data("ycbv") {
            let ds = bipose_data::ycb::YcbVideo::open(&root).expect("ycbv");
            tree_equals_scan(&ds.model_mesh(13).expect("bowl"));
        }
    }
}
