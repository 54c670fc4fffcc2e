//! Procedural samples for tests, benchmarks and the demo: points on an ellipsoid with analytic normals, random
//! vertex colours, a known pose, a random colour crop with each point's colour painted at its
//! pixel. No files.

use crate::config::ModelConfig;
use bipose_data::{ObjectModel, Sample, SampleOrigin};
use bipose_geom::ModelToCamera;
use nalgebra::{Rotation3, Vector3};
use ndarray::{Array2, Array3};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// Semi-axes of the synthetic ellipsoid, metres.
pub const AXES: [f64; 3] = [0.05, 0.035, 0.025];

fn surface_point(rng: &mut ChaCha8Rng) -> (Vector3<f64>, Vector3<f64>) {
    let u: f64 = rng.random_range(-1.0..1.0);
    let phi: f64 = rng.random_range(0.0..std::f64::consts::TAU);
    let s = (1.0 - u * u).sqrt();
    let d = Vector3::new(s * phi.cos(), s * phi.sin(), u);
    let p = Vector3::new(AXES[0] * d.x, AXES[1] * d.y, AXES[2] * d.z);
    let n = Vector3::new(
        p.x / (AXES[0] * AXES[0]),
        p.y / (AXES[1] * AXES[1]),
        p.z / (AXES[2] * AXES[2]),
    )
    .normalize();
    (p, n)
}

/// An ellipsoid object with `n` model points (random surface points, analytic normals, random
/// colours), model frame, metres.
pub fn object(obj_id: u32, n: usize, seed: u64) -> ObjectModel {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut points = Array2::<f32>::zeros((n, 3));
    let mut normals = Array2::<f32>::zeros((n, 3));
    let mut colors = Array2::<f32>::zeros((n, 3));
    let mut eval = Vec::with_capacity(n);
    for i in 0..n {
        let (p, nn) = surface_point(&mut rng);
        for c in 0..3 {
            points[[i, c]] = p[c] as f32;
            normals[[i, c]] = nn[c] as f32;
            colors[[i, c]] = rng.random_range(0.0..1.0);
        }
        eval.push(p);
    }
    ObjectModel {
        obj_id,
        points,
        normals,
        colors,
        eval_points: eval,
        diameter: 2.0 * AXES[0],
        symmetric: false,
    }
}

/// A pose from Euler angles (radians) and a translation (metres).
pub fn pose(a: [f64; 3], t: [f64; 3]) -> ModelToCamera {
    ModelToCamera::new(
        *Rotation3::from_euler_angles(a[0], a[1], a[2]).matrix(),
        Vector3::new(t[0], t[1], t[2]),
    )
}

/// A sample of `obj` seen with `gt` (camera frame), shaped for `cfg`: `n_points` points of the
/// camera-facing surface, centred; normals toward the camera; a random crop with each point's
/// colour painted at its (random) pixel.
pub fn sample(cfg: &ModelConfig, obj: &ObjectModel, gt: &ModelToCamera, seed: u64) -> Sample {
    let n = cfg.n_points;
    let s = cfg.crop_size;
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut cam = Vec::with_capacity(n);
    let mut nrm = Vec::with_capacity(n);
    let mut cols = Vec::with_capacity(n);
    let mut tries = 0;
    while cam.len() < n {
        let (p, nn) = surface_point(&mut rng);
        let x = gt.apply(&p);
        let nc = gt.rotate(&nn);
        tries += 1;
        // Keep the surface facing the camera (outward normal toward it), as a depth map sees it;
        // give up on visibility after many tries so a degenerate pose cannot loop forever.
        if nc.dot(&x) > 0.0 && tries < 100 * n {
            continue;
        }
        cam.push(x);
        nrm.push(nc);
        cols.push([
            rng.random_range(0.0f32..1.0),
            rng.random_range(0.0f32..1.0),
            rng.random_range(0.0f32..1.0),
        ]);
    }
    let centroid = cam.iter().fold(Vector3::zeros(), |a, b| a + b) / n as f64;
    let mut scene_points = Array2::<f32>::zeros((n, 3));
    let mut scene_normals = Array2::<f32>::zeros((n, 3));
    for i in 0..n {
        for c in 0..3 {
            scene_points[[i, c]] = (cam[i][c] - centroid[c]) as f32;
            scene_normals[[i, c]] = nrm[i][c] as f32;
        }
    }
    let mut rgb = Array3::<f32>::zeros((3, s, s));
    for v in rgb.iter_mut() {
        *v = rng.random_range(-1.0..1.0);
    }
    let choose: Vec<usize> = (0..n).map(|_| rng.random_range(0..s * s)).collect();
    for (i, &px) in choose.iter().enumerate() {
        for c in 0..3 {
            rgb[[c, px / s, px % s]] = cols[i][c];
        }
    }
    Sample {
        obj_id: obj.obj_id,
        rgb_crop: rgb,
        scene_points,
        scene_normals,
        choose,
        centroid,
        gt: Some(*gt),
        diameter: obj.diameter,
        symmetric: obj.symmetric,
        origin: SampleOrigin {
            scene_id: 0,
            im_id: seed as u32,
            gt_idx: 0,
        },
    }
}
