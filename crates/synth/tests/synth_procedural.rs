//! Procedural objects: sizes, model frame, exact diameters, and that the
//! declared symmetries (and only those) map each shape onto itself.

use bipose_data::Mesh;
use bipose_synth::config::SynthConfig;
use bipose_synth::model_info::{exact_diameter, Symmetry};
use bipose_synth::procedural::procedural_objects;
use nalgebra::{Matrix3, Rotation3, Vector3};

/// Mean over vertices of the distance to the nearest vertex of the same
/// colour after applying `r` (0 when `r` maps the coloured vertex set onto itself).
fn coloured_self_distance(mesh: &Mesh, r: &Matrix3<f64>) -> f64 {
    let mut sum = 0.0;
    let step = (mesh.positions.len() / 300).max(1);
    let mut n = 0;
    for i in (0..mesh.positions.len()).step_by(step) {
        let q = r * mesh.positions[i];
        let c = mesh.colors[i];
        let d = mesh
            .positions
            .iter()
            .zip(&mesh.colors)
            .filter(|(_, cc)| (*cc - c).norm() < 1e-9)
            .map(|(p, _)| (p - q).norm())
            .fold(f64::INFINITY, f64::min);
        sum += d;
        n += 1;
    }
    sum / n as f64
}

fn rz(angle: f64) -> Matrix3<f64> {
    *Rotation3::from_axis_angle(&Vector3::z_axis(), angle).matrix()
}

#[test]
fn objects_are_linemod_sized_and_bbox_centred() {
    let objs = procedural_objects(1);
    assert_eq!(objs.len(), 8);
    let ids: Vec<u32> = objs.iter().map(|o| o.obj_id).collect();
    assert_eq!(ids, (1..=8).collect::<Vec<_>>());
    for o in &objs {
        let m = &o.mesh;
        assert_eq!(m.normals.len(), m.positions.len());
        assert_eq!(m.colors.len(), m.positions.len());
        assert!(m
            .faces
            .iter()
            .flatten()
            .all(|&i| (i as usize) < m.positions.len()));
        let (lo, hi) = m.bounds().expect("non-empty");
        assert!(
            (lo + hi).norm() < 1e-12,
            "{}: bbox centre {:?}",
            o.name,
            (lo + hi) / 2.0
        );
        let size = hi - lo;
        let longest = size.max();
        assert!(
            (0.05..=0.2).contains(&longest),
            "{}: longest side {longest} m",
            o.name
        );
        let d = exact_diameter(&m.positions);
        assert!(
            d >= longest && d <= size.norm() + 1e-12,
            "{}: diameter {d}",
            o.name
        );
        assert!((d - m.diameter()).abs() < 1e-12);
        assert!(
            m.faces.len() >= 48 && m.faces.len() < 5000,
            "{}: {} faces",
            o.name,
            m.faces.len()
        );
    }
    // Colours: every object has at least two distinct colours.
    for o in &objs {
        let first = o.mesh.colors[0];
        assert!(
            o.mesh.colors.iter().any(|c| (c - first).norm() > 0.05),
            "{} is one colour",
            o.name
        );
    }
}

#[test]
fn declared_symmetries_hold_and_others_do_not() {
    let objs = procedural_objects(1);
    for o in &objs {
        match &o.symmetry {
            Symmetry::None => {
                for angle in [std::f64::consts::PI, std::f64::consts::FRAC_PI_2] {
                    let d = coloured_self_distance(&o.mesh, &rz(angle));
                    assert!(
                        d > 2e-3,
                        "{}: R_z({angle}) maps it onto itself ({d} m)",
                        o.name
                    );
                }
                let flip =
                    *Rotation3::from_axis_angle(&Vector3::x_axis(), std::f64::consts::PI).matrix();
                assert!(
                    coloured_self_distance(&o.mesh, &flip) > 2e-3,
                    "{}: R_x(π) symmetry",
                    o.name
                );
            }
            Symmetry::Continuous { axis, offset } => {
                assert!((axis - Vector3::z()).norm() < 1e-12 && offset.norm() < 1e-12);
                // The tessellation has 48 segments: every multiple of 2π/48 is exact.
                let d = coloured_self_distance(&o.mesh, &rz(std::f64::consts::TAU * 5.0 / 48.0));
                assert!(d < 1e-9, "{}: {d}", o.name);
                let flip =
                    *Rotation3::from_axis_angle(&Vector3::x_axis(), std::f64::consts::PI).matrix();
                assert!(
                    coloured_self_distance(&o.mesh, &flip) > 2e-3,
                    "{}: flip symmetry",
                    o.name
                );
            }
            Symmetry::Discrete(list) => {
                assert_eq!(list.len(), 1);
                let r: Matrix3<f64> = list[0].fixed_view::<3, 3>(0, 0).into_owned();
                assert!(coloured_self_distance(&o.mesh, &r) < 1e-9, "{}", o.name);
                assert!(coloured_self_distance(&o.mesh, &rz(std::f64::consts::FRAC_PI_2)) > 2e-3);
                let flip =
                    *Rotation3::from_axis_angle(&Vector3::x_axis(), std::f64::consts::PI).matrix();
                assert!(
                    coloured_self_distance(&o.mesh, &flip) > 2e-3,
                    "{}: flip symmetry",
                    o.name
                );
            }
        }
    }
    assert_eq!(
        objs.iter()
            .filter(|o| matches!(o.symmetry, Symmetry::Continuous { .. }))
            .count(),
        1
    );
    assert_eq!(
        objs.iter()
            .filter(|o| matches!(o.symmetry, Symmetry::Discrete(_)))
            .count(),
        1
    );
}

#[test]
fn models_info_is_in_bop_form() {
    let models = bipose_synth::models::procedural_models(1).expect("models");
    for m in &models {
        let i = &m.info;
        assert!((i.min_x + i.size_x / 2.0).abs() < 1e-9 && (i.min_z + i.size_z / 2.0).abs() < 1e-9);
        assert!(
            i.diameter > 50.0 && i.diameter < 260.0,
            "diameter {} mm",
            i.diameter
        );
    }
    let can = &models[6].info;
    let cont = can
        .symmetries_continuous
        .as_ref()
        .expect("can is continuous");
    assert_eq!(cont[0].axis, [0.0, 0.0, 1.0]);
    assert!(can.symmetries_discrete.is_none());
    let bx = &models[7].info;
    let disc = bx.symmetries_discrete.as_ref().expect("box is discrete");
    let m = disc[0];
    assert!(
        (m[0] + 1.0).abs() < 1e-12 && (m[5] + 1.0).abs() < 1e-12 && (m[10] - 1.0).abs() < 1e-12
    );
    assert_eq!(&m[12..], &[0.0, 0.0, 0.0, 1.0]);
    assert!(models.iter().filter(|m| m.is_symmetric()).count() == 2);
}

#[test]
fn detail_scales_the_tessellation() {
    let coarse: usize = procedural_objects(1)
        .iter()
        .map(|o| o.mesh.faces.len())
        .sum();
    let fine: usize = procedural_objects(3)
        .iter()
        .map(|o| o.mesh.faces.len())
        .sum();
    assert!(fine > 7 * coarse, "{coarse} → {fine}");
}

#[test]
fn config_round_trips_and_rejects_bad_ranges() {
    let cfg = SynthConfig {
        visib_range: Some((0.3, 0.9)),
        seed: 5,
        ..SynthConfig::default()
    };
    let text = serde_json::to_string(&cfg).expect("serialises");
    let back: SynthConfig = serde_json::from_str(&text).expect("parses");
    assert_eq!(back, cfg);
    assert!(cfg.validate().is_ok());
    for bad in [
        SynthConfig {
            visib_range: Some((0.9, 0.3)),
            ..SynthConfig::default()
        },
        SynthConfig {
            visib_range: Some((0.3, 1.5)),
            ..SynthConfig::default()
        },
        SynthConfig {
            distance_range: (0.0, 1.0),
            ..SynthConfig::default()
        },
        SynthConfig {
            max_view_attempts: 0,
            ..SynthConfig::default()
        },
    ] {
        assert!(bad.validate().is_err(), "{bad:?}");
    }
}
