//! Procedural objects built in code (no files): six asymmetric shapes and two
//! symmetric ones, sized like the LineMOD objects (5–20 cm), with coloured
//! parts, so that demos and tests need nothing from outside the repository.
//!
//! Each object is a union of [`primitives`](crate::primitives) parts and is
//! re-centred on its bounding-box centre (the BOP model frame: origin at the
//! box centre, z up). The symmetric objects are
//! - `can` (id 7): a cylinder about z whose colour bands differ from bottom to
//!   top, so its only symmetry is the continuous rotation about z;
//! - `box` (id 8): a box with sides `2a ≠ 2b ≠ 2c`, opposite side faces
//!   coloured alike and top and bottom coloured differently, so its only
//!   non-trivial symmetry is `R_z(π)`.
//!
//! `detail` scales the tessellation (1 gives about 1–3 k triangles per
//! object; the triangle count grows roughly with `detail²`).
//!
//! ```
//! use bipose_synth::procedural::procedural_objects;
//! use bipose_synth::model_info::Symmetry;
//! let objs = procedural_objects(1);
//! assert_eq!(objs.len(), 8);
//! assert_eq!(objs.iter().filter(|o| o.symmetry != Symmetry::None).count(), 2);
//! ```

use std::f64::consts::{FRAC_PI_2, FRAC_PI_4, PI};

use nalgebra::{Matrix3, Matrix4, Rotation3, Vector3};

use crate::model_info::{centre_on_bbox, Symmetry};
use crate::primitives::MeshBuilder;
use bipose_data::mesh::Mesh;

/// One procedural object.
#[derive(Debug, Clone)]
pub struct ProceduralObject {
    /// BOP object id (1-based).
    pub obj_id: u32,
    /// A short name.
    pub name: &'static str,
    /// The mesh, metres, model frame centred on its bounding box.
    pub mesh: Mesh,
    /// Its symmetries.
    pub symmetry: Symmetry,
}

fn rgb(r: f64, g: f64, b: f64) -> Vector3<f64> {
    Vector3::new(r, g, b)
}

fn rot(axis: Vector3<f64>, angle: f64) -> Matrix3<f64> {
    *Rotation3::from_axis_angle(&nalgebra::Unit::new_normalize(axis), angle).matrix()
}

fn v(x: f64, y: f64, z: f64) -> Vector3<f64> {
    Vector3::new(x, y, z)
}

/// All eight procedural objects (ids 1–8) at tessellation `detail` (≥ 1).
pub fn procedural_objects(detail: usize) -> Vec<ProceduralObject> {
    let d = detail.max(1);
    let seg_c = 24 * d; // cylinder segments
    let seg_e = 32 * d; // ellipsoid longitudes
    let sub = 2 * d; // box face grid
    let id = Matrix3::identity();
    let x_axis = rot(Vector3::y(), FRAC_PI_2); // local z → +x
    let y_axis = rot(Vector3::x(), FRAC_PI_2); // local z → −y
    let mut out = Vec::new();
    let mut push = |obj_id: u32, name: &'static str, b: MeshBuilder, symmetry: Symmetry| {
        let mut mesh = b.finish();
        centre_on_bbox(&mut mesh);
        out.push(ProceduralObject {
            obj_id,
            name,
            mesh,
            symmetry,
        });
    };

    // 1. duck: body, head, beak, tail.
    let mut b = MeshBuilder::new();
    let yellow = rgb(0.95, 0.8, 0.1);
    b.add_ellipsoid(
        &id,
        &v(0.0, 0.0, 0.028),
        &v(0.045, 0.03, 0.028),
        seg_e,
        yellow,
        rgb(0.85, 0.65, 0.1),
    );
    b.add_ellipsoid(
        &id,
        &v(0.03, 0.0, 0.066),
        &v(0.02, 0.019, 0.021),
        seg_e,
        rgb(0.95, 0.9, 0.6),
        yellow,
    );
    b.add_cylinder(
        &x_axis,
        &v(0.056, 0.0, 0.064),
        0.006,
        0.012,
        seg_c,
        &[rgb(1.0, 0.45, 0.05)],
        rgb(0.9, 0.4, 0.0),
        rgb(0.2, 0.1, 0.0),
    );
    b.add_ellipsoid(
        &rot(Vector3::y(), -0.6),
        &v(-0.045, 0.0, 0.042),
        &v(0.016, 0.012, 0.008),
        seg_e,
        yellow,
        yellow,
    );
    push(1, "duck", b, Symmetry::None);

    // 2. drill: body, tilted handle, chuck, battery.
    let mut b = MeshBuilder::new();
    let grey = rgb(0.3, 0.3, 0.32);
    let green = rgb(0.1, 0.6, 0.25);
    b.add_box(
        &id,
        &v(0.0, 0.0, 0.1),
        &v(0.07, 0.025, 0.03),
        &[green, grey, green, green, green, grey],
        sub,
    );
    b.add_box(
        &rot(Vector3::y(), -0.25),
        &v(-0.03, 0.0, 0.045),
        &v(0.02, 0.022, 0.045),
        &[grey; 6],
        sub,
    );
    b.add_cylinder(
        &x_axis,
        &v(0.09, 0.0, 0.1),
        0.012,
        0.02,
        seg_c,
        &[rgb(0.1, 0.1, 0.1), rgb(0.6, 0.6, 0.6)],
        grey,
        grey,
    );
    b.add_box(
        &id,
        &v(-0.04, 0.0, 0.006),
        &v(0.035, 0.03, 0.012),
        &[rgb(0.05, 0.05, 0.05); 6],
        sub,
    );
    push(2, "drill", b, Symmetry::None);

    // 3. watering can: body, tilted spout, handle.
    let mut b = MeshBuilder::new();
    let can_green = rgb(0.2, 0.55, 0.3);
    b.add_cylinder(
        &id,
        &v(0.0, 0.0, 0.05),
        0.045,
        0.05,
        seg_c,
        &[can_green, rgb(0.9, 0.9, 0.85), can_green],
        can_green,
        rgb(0.15, 0.4, 0.2),
    );
    b.add_cylinder(
        &rot(Vector3::y(), FRAC_PI_4),
        &v(0.07, 0.0, 0.07),
        0.007,
        0.045,
        seg_c,
        &[rgb(0.6, 0.6, 0.6)],
        grey,
        grey,
    );
    b.add_box(
        &id,
        &v(-0.055, 0.0, 0.06),
        &v(0.008, 0.01, 0.035),
        &[rgb(0.8, 0.2, 0.1); 6],
        sub,
    );
    b.add_box(
        &id,
        &v(-0.03, 0.0, 0.1),
        &v(0.03, 0.01, 0.006),
        &[rgb(0.8, 0.2, 0.1); 6],
        sub,
    );
    push(3, "watering_can", b, Symmetry::None);

    // 4. camera: body, lens, flash, button.
    let mut b = MeshBuilder::new();
    let dark = rgb(0.15, 0.15, 0.18);
    b.add_box(
        &id,
        &v(0.0, 0.0, 0.0),
        &v(0.06, 0.035, 0.04),
        &[dark, dark, rgb(0.5, 0.5, 0.55), dark, dark, dark],
        sub,
    );
    b.add_cylinder(
        &y_axis,
        &v(0.015, -0.05, 0.0),
        0.025,
        0.018,
        seg_c,
        &[rgb(0.05, 0.05, 0.05), rgb(0.7, 0.7, 0.7)],
        rgb(0.1, 0.2, 0.5),
        dark,
    );
    b.add_box(
        &id,
        &v(-0.035, 0.0, 0.05),
        &v(0.015, 0.012, 0.01),
        &[rgb(0.95, 0.95, 0.95); 6],
        sub,
    );
    b.add_cylinder(
        &id,
        &v(0.035, 0.0, 0.045),
        0.007,
        0.005,
        seg_c,
        &[rgb(0.8, 0.1, 0.1)],
        rgb(0.8, 0.1, 0.1),
        rgb(0.9, 0.2, 0.2),
    );
    push(4, "camera", b, Symmetry::None);

    // 5. lamp: base, off-centre post, tilted shade.
    let mut b = MeshBuilder::new();
    b.add_ellipsoid(
        &id,
        &v(0.0, 0.0, 0.012),
        &v(0.05, 0.04, 0.012),
        seg_e,
        rgb(0.4, 0.25, 0.1),
        rgb(0.3, 0.2, 0.1),
    );
    b.add_cylinder(
        &id,
        &v(-0.02, 0.0, 0.07),
        0.008,
        0.06,
        seg_c,
        &[rgb(0.7, 0.7, 0.7)],
        grey,
        grey,
    );
    b.add_ellipsoid(
        &rot(Vector3::y(), 0.5),
        &v(0.005, 0.01, 0.135),
        &v(0.04, 0.03, 0.025),
        seg_e,
        rgb(0.95, 0.85, 0.6),
        rgb(1.0, 1.0, 0.9),
    );
    push(5, "lamp", b, Symmetry::None);

    // 6. bracket: an L of two plates and a knob.
    let mut b = MeshBuilder::new();
    let red = rgb(0.8, 0.15, 0.1);
    let blue = rgb(0.1, 0.25, 0.8);
    b.add_box(
        &id,
        &v(0.0, 0.0, 0.008),
        &v(0.06, 0.02, 0.008),
        &[red, red, red, red, rgb(0.9, 0.4, 0.3), red],
        sub,
    );
    b.add_box(
        &id,
        &v(-0.052, 0.0, 0.05),
        &v(0.008, 0.02, 0.05),
        &[blue; 6],
        sub,
    );
    b.add_ellipsoid(
        &id,
        &v(0.03, 0.005, 0.025),
        &v(0.015, 0.015, 0.012),
        seg_e,
        rgb(0.9, 0.9, 0.2),
        rgb(0.9, 0.9, 0.2),
    );
    push(6, "bracket", b, Symmetry::None);

    // 7. can: continuous symmetry about z.
    let mut b = MeshBuilder::new();
    let bands = [
        rgb(0.8, 0.1, 0.1),
        rgb(0.95, 0.95, 0.95),
        rgb(0.95, 0.95, 0.95),
        rgb(0.15, 0.2, 0.7),
    ];
    b.add_cylinder(
        &id,
        &v(0.0, 0.0, 0.0),
        0.033,
        0.06,
        seg_c * 2,
        &bands,
        rgb(0.6, 0.6, 0.6),
        rgb(0.85, 0.75, 0.3),
    );
    push(
        7,
        "can",
        b,
        Symmetry::Continuous {
            axis: Vector3::z(),
            offset: Vector3::zeros(),
        },
    );

    // 8. box: 180° symmetry about z.
    let mut b = MeshBuilder::new();
    let (sx, sy) = (rgb(0.2, 0.4, 0.9), rgb(0.95, 0.8, 0.2));
    b.add_box(
        &id,
        &v(0.0, 0.0, 0.0),
        &v(0.07, 0.04, 0.025),
        &[sx, sx, sy, sy, rgb(0.8, 0.2, 0.2), rgb(0.4, 0.4, 0.4)],
        sub,
    );
    let rz: Matrix4<f64> = rot(Vector3::z(), PI).to_homogeneous();
    push(8, "box", b, Symmetry::Discrete(vec![rz]));

    out
}
