//! Test helpers shared by the bipose crates (a dev-dependency only, never published).
//!
//! - [`rng`]: the one seeded test RNG (`ChaCha8Rng::seed_from_u64`); draw from it with
//!   [`rand::Rng`], re-exported here.
//! - Random geometry: [`random_unit_vector`], [`random_centered`], [`random_in_box`],
//!   [`random_pose`], [`random_pose_in`] (rotations are
//!   [`bipose_geom::rotation::random_rotation`], re-exported as [`random_rotation`]).
//! - Synthetic clouds with exact outward normals: [`sphere_surface`], [`box_surface`],
//!   [`ellipsoid_surface`].
//! - [`ScratchDir`]: a fresh temporary folder removed with everything in it when dropped
//!   (kept with `BIPOSE_KEEP_SCRATCH=1`, to look at a failing test's files).
//! - [`shared_data`]: the `../shared/data` locator of the data-dependent tests. A missing
//!   folder skips the test (`None`, with `skipping: <path> not found` on stderr), unless
//!   `BIPOSE_REQUIRE_DATA=1` is set, where it panics with the missing path;
//!   [`require_paths`] does the same for a list of paths (all of them must exist).
//!   `.ci/run` sets the variable whenever `../shared/data` exists, so CI cannot pass by
//!   skipping. Files of the repository itself (`configs/`, …) are never skipped on.
//!
//! ```
//! use bipose_testkit::{rng, sphere_surface, Rng};
//! let mut r = rng(7);
//! let (p, n) = sphere_surface(&mut r, 100, 0.1);
//! assert!((p[0].norm() - 0.1).abs() < 1e-12 && (n[0] - p[0] / 0.1).norm() < 1e-12);
//! let _u: f64 = r.random();
//! ```
#![deny(missing_docs)]

use std::f64::consts::TAU;
use std::path::{Path, PathBuf};

use bipose_geom::ModelToCamera;
use nalgebra::Vector3;
use rand::SeedableRng;

pub use bipose_geom::rotation::random_rotation;
pub use rand::Rng;
pub use rand_chacha::ChaCha8Rng;

/// The seeded test RNG: `ChaCha8Rng::seed_from_u64(seed)`.
pub fn rng(seed: u64) -> ChaCha8Rng {
    ChaCha8Rng::seed_from_u64(seed)
}

/// A uniform random unit vector (`z ~ U[−1, 1)`, `φ ~ U[0, 2π)`; two draws).
pub fn random_unit_vector(rng: &mut impl Rng) -> Vector3<f64> {
    let z: f64 = 2.0 * rng.random::<f64>() - 1.0;
    let phi = TAU * rng.random::<f64>();
    let s = (1.0 - z * z).max(0.0).sqrt();
    Vector3::new(s * phi.cos(), s * phi.sin(), z)
}

/// A uniform random vector in the cube `[−0.5, 0.5)³` (three draws, x then y then z).
pub fn random_centered(rng: &mut impl Rng) -> Vector3<f64> {
    Vector3::new(
        rng.random::<f64>() - 0.5,
        rng.random::<f64>() - 0.5,
        rng.random::<f64>() - 0.5,
    )
}

/// A uniform random point in the axis-aligned box `[lo, hi)` (per axis).
pub fn random_in_box(rng: &mut impl Rng, lo: &Vector3<f64>, hi: &Vector3<f64>) -> Vector3<f64> {
    Vector3::new(
        lo.x + (hi.x - lo.x) * rng.random::<f64>(),
        lo.y + (hi.y - lo.y) * rng.random::<f64>(),
        lo.z + (hi.z - lo.z) * rng.random::<f64>(),
    )
}

/// A pose with a Haar-uniform rotation and a translation uniform in `[lo, hi)`.
pub fn random_pose_in(rng: &mut impl Rng, lo: &Vector3<f64>, hi: &Vector3<f64>) -> ModelToCamera {
    let r = random_rotation(rng);
    ModelToCamera::new(r, random_in_box(rng, lo, hi))
}

/// A pose of an object in front of the camera: Haar-uniform rotation, translation
/// uniform in `[−0.2, 0.2) × [−0.2, 0.2) × [0.5, 1.5)` m.
pub fn random_pose(rng: &mut impl Rng) -> ModelToCamera {
    random_pose_in(
        rng,
        &Vector3::new(-0.2, -0.2, 0.5),
        &Vector3::new(0.2, 0.2, 1.5),
    )
}

/// `n` points uniform on a sphere of `radius` about the origin, with outward unit normals.
pub fn sphere_surface(
    rng: &mut impl Rng,
    n: usize,
    radius: f64,
) -> (Vec<Vector3<f64>>, Vec<Vector3<f64>>) {
    let normals: Vec<Vector3<f64>> = (0..n).map(|_| random_unit_vector(rng)).collect();
    (normals.iter().map(|d| d * radius).collect(), normals)
}

/// `n` points on the ellipsoid with semi-axes `a` about the origin (directions uniform on
/// the unit sphere, then scaled: not area-uniform), with outward unit normals
/// `∝ (x/a_x², y/a_y², z/a_z²)`.
pub fn ellipsoid_surface(
    rng: &mut impl Rng,
    n: usize,
    a: &Vector3<f64>,
) -> (Vec<Vector3<f64>>, Vec<Vector3<f64>>) {
    (0..n)
        .map(|_| {
            let p = random_unit_vector(rng).component_mul(a);
            let m = Vector3::new(p.x / (a.x * a.x), p.y / (a.y * a.y), p.z / (a.z * a.z));
            (p, m.normalize())
        })
        .unzip()
}

/// `n` points area-uniform on the surface of the box `[−h, h]` (half extents `h`), with
/// the outward unit normal of each point's face.
pub fn box_surface(
    rng: &mut impl Rng,
    n: usize,
    h: &Vector3<f64>,
) -> (Vec<Vector3<f64>>, Vec<Vector3<f64>>) {
    // Face pairs ±x, ±y, ±z with areas 4·h_y·h_z, 4·h_x·h_z, 4·h_x·h_y.
    let areas = [h.y * h.z, h.x * h.z, h.x * h.y];
    let total: f64 = areas.iter().sum();
    (0..n)
        .map(|_| {
            let pick = rng.random::<f64>() * total;
            let axis = if pick < areas[0] {
                0
            } else if pick < areas[0] + areas[1] {
                1
            } else {
                2
            };
            let sign = if rng.random::<bool>() { 1.0 } else { -1.0 };
            let mut p = Vector3::new(
                (2.0 * rng.random::<f64>() - 1.0) * h.x,
                (2.0 * rng.random::<f64>() - 1.0) * h.y,
                (2.0 * rng.random::<f64>() - 1.0) * h.z,
            );
            p[axis] = sign * h[axis];
            let mut normal = Vector3::zeros();
            normal[axis] = sign;
            (p, normal)
        })
        .unzip()
}

/// The root of the shared real-data folder (`<repo>/../shared/data`), whether or not it
/// exists.
pub fn shared_data_root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../../../shared/data")
}

/// `../shared/data/<sub>` when it exists. When it is missing: `None`, after printing
/// `skipping: <path> not found` to stderr — or, with the environment variable
/// `BIPOSE_REQUIRE_DATA=1`, a panic naming the missing path (so a run that must have the
/// data cannot pass by skipping).
pub fn shared_data(sub: &str) -> Option<PathBuf> {
    let p = if sub.is_empty() {
        shared_data_root()
    } else {
        shared_data_root().join(sub)
    };
    found_or_skip(p, data_required())
}

/// `Some(p)` when `p` exists; otherwise a panic when `required`, else `None` with the
/// skip message.
fn found_or_skip(p: PathBuf, required: bool) -> Option<PathBuf> {
    if p.exists() {
        return Some(p);
    }
    if required {
        panic!(
            "BIPOSE_REQUIRE_DATA=1 but the test data {} is not found",
            p.display()
        );
    }
    eprintln!("skipping: {} not found", p.display());
    None
}

/// `Some(())` when every path in `paths` exists. Otherwise `None` after printing
/// `skipping: not found: [<paths>]` to stderr — or, with `BIPOSE_REQUIRE_DATA=1`, a panic
/// naming every missing path. For tests that need several files of `../shared/data`
/// (build them from [`shared_data_root`]).
pub fn require_paths(paths: &[PathBuf]) -> Option<()> {
    all_found_or_skip(paths, data_required())
}

/// [`require_paths`] with the requirement given.
fn all_found_or_skip(paths: &[PathBuf], required: bool) -> Option<()> {
    let missing: Vec<String> = paths
        .iter()
        .filter(|p| !p.exists())
        .map(|p| p.display().to_string())
        .collect();
    if missing.is_empty() {
        return Some(());
    }
    if required {
        panic!("BIPOSE_REQUIRE_DATA=1 but the test data is not found: {missing:?}");
    }
    eprintln!("skipping: not found: {missing:?}");
    None
}

/// Whether `BIPOSE_REQUIRE_DATA=1` is set.
pub fn data_required() -> bool {
    std::env::var("BIPOSE_REQUIRE_DATA").is_ok_and(|v| v.trim() == "1")
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rng_is_chacha8_seeded() {
        let mut r1 = rng(5);
        let mut r2 = ChaCha8Rng::seed_from_u64(5);
        let x: Vec<u64> = (0..4).map(|_| r1.random()).collect();
        let y: Vec<u64> = (0..4).map(|_| r2.random()).collect();
        assert_eq!(x, y);
    }

    #[test]
    fn unit_vectors_are_unit_and_centred() {
        let mut r = rng(1);
        let mut mean = Vector3::zeros();
        let n = 20_000;
        for _ in 0..n {
            let v = random_unit_vector(&mut r);
            assert!((v.norm() - 1.0).abs() < 1e-12);
            mean += v / n as f64;
        }
        // Each component has variance 1/3: standard error ≈ 0.004.
        assert!(mean.norm() < 0.03, "{mean}");
    }

    #[test]
    fn surfaces_lie_on_their_shapes_with_outward_normals() {
        let mut r = rng(2);
        let h = Vector3::new(0.05, 0.03, 0.02);
        let (p, n) = box_surface(&mut r, 2000, &h);
        let mut faces = [0usize; 3];
        for (p, n) in p.iter().zip(&n) {
            assert!((n.norm() - 1.0).abs() < 1e-15);
            let axis = n.iamax();
            faces[axis] += 1;
            assert!((p[axis] - n[axis] * h[axis]).abs() < 1e-15);
            assert!((0..3).all(|k| p[k].abs() <= h[k] + 1e-15));
        }
        // Area shares 6 : 10 : 15 (of 31) for the x, y, z faces.
        let share = |k: usize| faces[k] as f64 / 2000.0;
        assert!((share(0) - 6.0 / 31.0).abs() < 0.04, "{faces:?}");
        assert!((share(2) - 15.0 / 31.0).abs() < 0.04, "{faces:?}");
        let a = Vector3::new(0.08, 0.05, 0.03);
        let (p, n) = ellipsoid_surface(&mut r, 500, &a);
        for (p, n) in p.iter().zip(&n) {
            let q = p.component_div(&a);
            assert!((q.norm() - 1.0).abs() < 1e-12);
            assert!(n.dot(p) > 0.0 && (n.norm() - 1.0).abs() < 1e-12);
        }
    }

    #[test]
    fn poses_and_boxes_stay_in_range() {
        let mut r = rng(3);
        for _ in 0..1000 {
            let p = random_pose(&mut r);
            let t = p.cam_t_model;
            assert!(t.x.abs() <= 0.2 && t.y.abs() <= 0.2 && (0.5..1.5).contains(&t.z));
            let c = random_centered(&mut r);
            assert!(c.iter().all(|v| (-0.5..0.5).contains(v)));
        }
    }

    #[test]
    fn shared_data_finds_or_skips() {
        // Nothing else in this test binary reads or sets the variable.
        if data_required() {
            return;
        }
        assert!(shared_data("no-such-folder-for-bipose-tests").is_none());
        assert_eq!(
            shared_data_root().file_name().and_then(|s| s.to_str()),
            Some("data")
        );
    }

    #[test]
    fn missing_data_skips_or_panics_when_required() {
        let missing = shared_data_root().join("no-such-folder-for-bipose-tests");
        assert!(found_or_skip(missing.clone(), false).is_none());
        let here = PathBuf::from(env!("CARGO_MANIFEST_DIR"));
        assert_eq!(found_or_skip(here.clone(), true), Some(here));
        let err = std::panic::catch_unwind(|| found_or_skip(missing, true))
            .expect_err("required data must panic");
        let msg = err.downcast_ref::<String>().cloned().unwrap_or_default();
        assert!(msg.contains("no-such-folder-for-bipose-tests"), "{msg}");
    }

    #[test]
    fn a_list_with_one_missing_path_skips_or_panics_naming_it() {
        let here = PathBuf::from(env!("CARGO_MANIFEST_DIR"));
        let missing = shared_data_root().join("no-such-file-for-bipose-tests.json");
        assert_eq!(
            all_found_or_skip(std::slice::from_ref(&here), true),
            Some(())
        );
        assert!(all_found_or_skip(&[here.clone(), missing.clone()], false).is_none());
        let err = std::panic::catch_unwind(|| all_found_or_skip(&[here, missing], true))
            .expect_err("required data must panic");
        let msg = err.downcast_ref::<String>().cloned().unwrap_or_default();
        assert!(msg.contains("no-such-file-for-bipose-tests.json"), "{msg}");
    }
}

/// A fresh, empty folder under the temp dir, `bipose-<tag>-<pid>-<n>-<nanos>`, removed with
/// its contents when dropped (unless `BIPOSE_KEEP_SCRATCH` is set). Derefs to its [`Path`].
#[derive(Debug)]
pub struct ScratchDir {
    path: PathBuf,
}

impl ScratchDir {
    /// Creates the folder.
    ///
    /// # Panics
    /// When the folder cannot be created (a test helper).
    pub fn new(tag: &str) -> Self {
        use std::sync::atomic::{AtomicU64, Ordering};
        static N: AtomicU64 = AtomicU64::new(0);
        let k = N.fetch_add(1, Ordering::Relaxed);
        let nanos = std::time::SystemTime::now()
            .duration_since(std::time::UNIX_EPOCH)
            .map_or(0, |d| d.as_nanos());
        let path =
            std::env::temp_dir().join(format!("bipose-{tag}-{}-{k}-{nanos}", std::process::id()));
        if let Err(e) = std::fs::create_dir_all(&path) {
            panic!("cannot create the scratch folder {}: {e}", path.display());
        }
        Self { path }
    }

    /// The folder.
    pub fn path(&self) -> &Path {
        &self.path
    }
}

impl std::ops::Deref for ScratchDir {
    type Target = Path;
    fn deref(&self) -> &Path {
        &self.path
    }
}

impl AsRef<Path> for ScratchDir {
    fn as_ref(&self) -> &Path {
        &self.path
    }
}

impl Drop for ScratchDir {
    fn drop(&mut self) {
        if std::env::var_os("BIPOSE_KEEP_SCRATCH").is_none() {
            let _ = std::fs::remove_dir_all(&self.path);
        }
    }
}
