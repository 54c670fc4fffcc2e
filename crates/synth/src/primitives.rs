//! Coloured triangle-mesh primitives: boxes, capped cylinders and ellipsoids,
//! each placed by a rigid transform and appended to one mesh (a union of
//! parts; overlapping interiors are harmless for a z-buffer).
//!
//! # Maths
//! - Box with half extents `h`: six faces, each an `n × n` grid of quads with
//!   the face normal (flat shading).
//! - Cylinder of radius `r`, half height `h` about the local z axis: `s`
//!   segments, side normals `(cos φ, sin φ, 0)`, caps with normals `±z`.
//! - Ellipsoid with radii `(a, b, c)`: `x = (a sin θ cos φ, b sin θ sin φ, c cos θ)`,
//!   normal `∝ (x/a², y/b², z/c²)` (the gradient of the implicit form).
//!
//! A part is mapped by `x' = R·x + t`, `n' = R·n`.
//!
//! ```
//! use bipose_synth::primitives::MeshBuilder;
//! use nalgebra::{Matrix3, Vector3};
//! let mut b = MeshBuilder::new();
//! b.add_box(&Matrix3::identity(), &Vector3::zeros(), &Vector3::new(0.1, 0.2, 0.3), &[Vector3::new(1.0, 0.0, 0.0); 6], 1);
//! let mesh = b.finish();
//! assert_eq!(mesh.faces.len(), 12);
//! ```

use std::f64::consts::{PI, TAU};

use nalgebra::{Matrix3, Vector3};

use bipose_data::mesh::Mesh;

/// Accumulates parts into one mesh with positions, normals and colours.
#[derive(Debug, Clone, Default)]
pub struct MeshBuilder {
    mesh: Mesh,
}

impl MeshBuilder {
    /// An empty builder.
    pub fn new() -> Self {
        Self::default()
    }

    /// The mesh built so far.
    pub fn finish(self) -> Mesh {
        self.mesh
    }

    fn push_vertex(
        &mut self,
        r: &Matrix3<f64>,
        t: &Vector3<f64>,
        p: Vector3<f64>,
        n: Vector3<f64>,
        c: Vector3<f64>,
    ) -> u32 {
        let id = self.mesh.positions.len() as u32;
        self.mesh.positions.push(r * p + t);
        let rn = r * n;
        let len = rn.norm();
        self.mesh
            .normals
            .push(if len > 1e-15 { rn / len } else { rn });
        self.mesh.colors.push(c);
        id
    }

    /// Appends a box of half extents `half` (local frame centred at the
    /// origin), placed by `(r, t)`. `colors` are the faces `+x, −x, +y, −y, +z, −z`;
    /// each face is a `subdiv × subdiv` grid (at least 1).
    pub fn add_box(
        &mut self,
        r: &Matrix3<f64>,
        t: &Vector3<f64>,
        half: &Vector3<f64>,
        colors: &[Vector3<f64>; 6],
        subdiv: usize,
    ) {
        let n = subdiv.max(1);
        // (normal axis, sign, tangent axes) with tangent_a × tangent_b = normal.
        let faces: [(usize, f64, usize, usize); 6] = [
            (0, 1.0, 1, 2),
            (0, -1.0, 2, 1),
            (1, 1.0, 2, 0),
            (1, -1.0, 0, 2),
            (2, 1.0, 0, 1),
            (2, -1.0, 1, 0),
        ];
        for (f, &(ax, sign, ta, tb)) in faces.iter().enumerate() {
            let mut normal = Vector3::zeros();
            normal[ax] = sign;
            let base = self.mesh.positions.len() as u32;
            for i in 0..=n {
                for j in 0..=n {
                    let mut p = Vector3::zeros();
                    p[ax] = sign * half[ax];
                    p[ta] = half[ta] * (2.0 * i as f64 / n as f64 - 1.0);
                    p[tb] = half[tb] * (2.0 * j as f64 / n as f64 - 1.0);
                    self.push_vertex(r, t, p, normal, colors[f]);
                }
            }
            let stride = (n + 1) as u32;
            for i in 0..n as u32 {
                for j in 0..n as u32 {
                    let a = base + i * stride + j;
                    let b = a + stride;
                    self.mesh.faces.push([a, b, b + 1]);
                    self.mesh.faces.push([a, b + 1, a + 1]);
                }
            }
        }
    }

    /// Appends a capped cylinder about the local z axis (radius `radius`,
    /// half height `half_height`), placed by `(r, t)`. The side is split into
    /// `bands.len()` horizontal bands (bottom to top) with the given colours;
    /// the caps take `cap_bottom` and `cap_top`.
    #[allow(clippy::too_many_arguments)]
    pub fn add_cylinder(
        &mut self,
        r: &Matrix3<f64>,
        t: &Vector3<f64>,
        radius: f64,
        half_height: f64,
        segments: usize,
        bands: &[Vector3<f64>],
        cap_bottom: Vector3<f64>,
        cap_top: Vector3<f64>,
    ) {
        let s = segments.max(3);
        let nb = bands.len().max(1);
        for b in 0..nb {
            let color = bands.get(b).copied().unwrap_or(cap_top);
            let z0 = -half_height + 2.0 * half_height * b as f64 / nb as f64;
            let z1 = -half_height + 2.0 * half_height * (b + 1) as f64 / nb as f64;
            let base = self.mesh.positions.len() as u32;
            for k in 0..=s {
                let phi = TAU * k as f64 / s as f64;
                let (sn, cs) = phi.sin_cos();
                let n = Vector3::new(cs, sn, 0.0);
                self.push_vertex(r, t, Vector3::new(radius * cs, radius * sn, z0), n, color);
                self.push_vertex(r, t, Vector3::new(radius * cs, radius * sn, z1), n, color);
            }
            for k in 0..s as u32 {
                let a = base + 2 * k;
                self.mesh.faces.push([a, a + 2, a + 3]);
                self.mesh.faces.push([a, a + 3, a + 1]);
            }
        }
        for (z, sign, color) in [
            (half_height, 1.0, cap_top),
            (-half_height, -1.0, cap_bottom),
        ] {
            let n = Vector3::new(0.0, 0.0, sign);
            let centre = self.push_vertex(r, t, Vector3::new(0.0, 0.0, z), n, color);
            let ring = self.mesh.positions.len() as u32;
            for k in 0..s {
                let phi = TAU * k as f64 / s as f64;
                self.push_vertex(
                    r,
                    t,
                    Vector3::new(radius * phi.cos(), radius * phi.sin(), z),
                    n,
                    color,
                );
            }
            for k in 0..s as u32 {
                let a = ring + k;
                let b = ring + (k + 1) % s as u32;
                if sign > 0.0 {
                    self.mesh.faces.push([centre, a, b]);
                } else {
                    self.mesh.faces.push([centre, b, a]);
                }
            }
        }
    }

    /// Appends an ellipsoid with radii `radii` (local frame), placed by
    /// `(r, t)`, with `segments` longitudes and `segments / 2` latitudes.
    /// The upper half (`z > 0` locally) takes `top`, the lower `bottom`.
    pub fn add_ellipsoid(
        &mut self,
        r: &Matrix3<f64>,
        t: &Vector3<f64>,
        radii: &Vector3<f64>,
        segments: usize,
        top: Vector3<f64>,
        bottom: Vector3<f64>,
    ) {
        let s = segments.max(4);
        let rings = (s / 2).max(2);
        let base = self.mesh.positions.len() as u32;
        for i in 0..=rings {
            let theta = PI * i as f64 / rings as f64;
            let (st, ct) = theta.sin_cos();
            let color = if ct >= 0.0 { top } else { bottom };
            for k in 0..=s {
                let phi = TAU * k as f64 / s as f64;
                let (sp, cp) = phi.sin_cos();
                let p = Vector3::new(radii.x * st * cp, radii.y * st * sp, radii.z * ct);
                let n = Vector3::new(
                    p.x / (radii.x * radii.x),
                    p.y / (radii.y * radii.y),
                    p.z / (radii.z * radii.z),
                );
                self.push_vertex(r, t, p, n, color);
            }
        }
        let stride = (s + 1) as u32;
        for i in 0..rings as u32 {
            for k in 0..s as u32 {
                let a = base + i * stride + k;
                let b = a + stride;
                if i > 0 {
                    self.mesh.faces.push([a, b, a + 1]);
                }
                if i + 1 < rings as u32 {
                    self.mesh.faces.push([a + 1, b, b + 1]);
                }
            }
        }
    }
}
