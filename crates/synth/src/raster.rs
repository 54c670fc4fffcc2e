//! A CPU z-buffer triangle rasteriser with perspective-correct interpolation.
//!
//! Why our own code: the generator must run on CPU-only machines, in tests and
//! inside rayon workers, give bit-identical output for a seed, and expose the
//! z-buffer, the instance id and the triangle/barycentrics of each pixel (for
//! BOP masks and deferred shading). A GPU or an OpenGL context is not available
//! here, and software renderers on crates.io are either whole engines or lack
//! those buffers; the rasteriser itself is about 150 lines.
//!
//! # Maths
//! Vertices are mapped to the camera frame, `x_c = R·x_m + t`, and projected
//! with the pinhole model, `u = fx·x/z + cx`, `v = fy·y/z + cy`. Pixel `(i, j)`
//! samples the image point `(i + c, j + c)`, its centre, with `c` set by
//! [`PixelCentre`]: `c = 0` ([`PixelCentre::Integer`], OpenCV's and bop_toolkit's
//! back-projection `x = (u − cx)·z/fx`; the synthetic generator's) or `c = ½`
//! ([`PixelCentre::HalfInteger`], OpenGL's, which bop_toolkit's renderer uses for
//! `mask/`, `mask_visib/`, `scene_gt_info.json` and VSD; [`crate::masks`]'s). With
//! `c = ½` a square with corners on integer coordinates covers exactly its area
//! in pixels. For a screen triangle `(p0, p1, p2)` the edge
//! function `E(a, b, p) = (b_x − a_x)(p_y − a_y) − (b_y − a_y)(p_x − a_x)` gives the
//! screen-space barycentrics `λ0 = E(p1, p2, p)/A`, `λ1 = E(p2, p0, p)/A`,
//! `λ2 = E(p0, p1, p)/A` with `A = E(p0, p1, p2)`; each `λi` is affine in `(u, v)`,
//! so the per-triangle setup precomputes `λi = a_i·u + b_i·v + c_i` and the inner
//! loop only adds `a_i` per pixel (no integer edge arithmetic). A pixel is
//! covered when all `λi ≥ −ε` at its centre: a centre exactly on an edge is
//! covered (OpenGL's top-left rule would drop it on right and bottom edges;
//! the two differ only there). For a pinhole camera `1/z` is affine in screen
//! space, `1/z = Σ λi/zi`, which gives the exact depth of the planar triangle
//! at the pixel, and the perspective-correct barycentrics `βi = (λi/zi)·z`
//! interpolate any vertex attribute (normals, colours) correctly.
//! The depth test keeps the smallest camera `z`. Triangles with a vertex closer
//! than the near plane are culled (not clipped): the generator keeps all
//! geometry well beyond it.
//!
//! ```
//! use bipose_synth::raster::{rasterize_mesh, FrameBuffer};
//! use bipose_data::Mesh;
//! use bipose_geom::{CameraIntrinsics, ModelToCamera};
//! use nalgebra::Vector3;
//! let cam = CameraIntrinsics::linemod();
//! // A 1 m × 1 m square facing the camera at z = 0.8 m.
//! let mesh = Mesh {
//!     positions: vec![Vector3::new(-0.5, -0.5, 0.0), Vector3::new(0.5, -0.5, 0.0),
//!                     Vector3::new(0.5, 0.5, 0.0), Vector3::new(-0.5, 0.5, 0.0)],
//!     faces: vec![[0, 1, 2], [0, 2, 3]],
//!     ..Default::default()
//! };
//! let pose = ModelToCamera::new(nalgebra::Matrix3::identity(), Vector3::new(0.0, 0.0, 0.8));
//! let mut fb = FrameBuffer::for_camera(&cam);
//! rasterize_mesh(&mut fb, &cam, &mesh, &pose, 1, 0.05);
//! let centre = fb.index(325, 242);
//! assert!((fb.depth[centre] - 0.8).abs() < 1e-6);
//! assert_eq!(fb.instance[centre], 1);
//! ```

use bipose_geom::{CameraIntrinsics, ModelToCamera};

use bipose_data::mesh::Mesh;

/// Instance id of pixels that no mesh covers.
pub const NO_INSTANCE: u16 = 0;

/// Where the centre of pixel `(i, j)` lies in image coordinates (see the module doc).
///
/// ```
/// use bipose_synth::raster::PixelCentre;
/// assert_eq!(PixelCentre::Integer.offset(), 0.0);
/// assert_eq!(PixelCentre::HalfInteger.offset(), 0.5);
/// ```
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub enum PixelCentre {
    /// `(i, j)`: the centre of OpenCV's intrinsics and of back-projection
    /// `x = (u − cx)·z/fx` (bop_toolkit's and this workspace's), so a rendered depth
    /// map back-projects onto the mesh. The synthetic generator renders with it.
    #[default]
    Integer,
    /// `(i + ½, j + ½)`: OpenGL's, used by bop_toolkit's renderer for the BOP
    /// masks, `scene_gt_info.json` (`calc_gt_masks.py`, `calc_gt_info.py`) and VSD.
    HalfInteger,
}

impl PixelCentre {
    /// The offset `c` of the centre of pixel `i` from `i`, pixels.
    pub fn offset(self) -> f64 {
        match self {
            Self::Integer => 0.0,
            Self::HalfInteger => 0.5,
        }
    }
}

/// Tolerance on the barycentric coverage test, so that pixels exactly on a
/// shared edge are never missed by both triangles.
const COVER_EPS: f64 = 1e-9;

/// The per-pixel buffers of one rasterised frame (row-major, `v·width + u`).
///
/// # Shapes
/// Every buffer has `width·height` entries.
#[derive(Debug, Clone)]
pub struct FrameBuffer {
    width: usize,
    height: usize,
    pixel_centre: PixelCentre,
    /// Camera-frame depth `z` in metres of the front surface; `f32::INFINITY` where empty.
    pub depth: Vec<f32>,
    /// Instance id of the front surface (`NO_INSTANCE` where empty).
    pub instance: Vec<u16>,
    /// Triangle index (into the instance's `faces`) of the front surface.
    pub triangle: Vec<u32>,
    /// Perspective-correct barycentrics `(β1, β2)` of vertices 1 and 2 (`β0 = 1 − β1 − β2`).
    pub bary: Vec<[f32; 2]>,
}

impl FrameBuffer {
    /// Empty buffers of `width × height` pixels with centres at integer
    /// coordinates ([`PixelCentre::Integer`]).
    pub fn new(width: usize, height: usize) -> Self {
        let n = width * height;
        Self {
            width,
            height,
            pixel_centre: PixelCentre::Integer,
            depth: vec![f32::INFINITY; n],
            instance: vec![NO_INSTANCE; n],
            triangle: vec![0; n],
            bary: vec![[0.0; 2]; n],
        }
    }

    /// Empty buffers of the camera's image size.
    pub fn for_camera(camera: &CameraIntrinsics) -> Self {
        Self::new(camera.width as usize, camera.height as usize)
    }

    /// The same buffers with pixel centres at `pixel_centre`.
    pub fn with_pixel_centre(mut self, pixel_centre: PixelCentre) -> Self {
        self.pixel_centre = pixel_centre;
        self
    }

    /// Where the pixel centres lie.
    pub fn pixel_centre(&self) -> PixelCentre {
        self.pixel_centre
    }

    /// Image width, pixels.
    pub fn width(&self) -> usize {
        self.width
    }

    /// Image height, pixels.
    pub fn height(&self) -> usize {
        self.height
    }

    /// Flat index of pixel `(u, v)`.
    pub fn index(&self, u: usize, v: usize) -> usize {
        v * self.width + u
    }

    /// Resets every pixel to empty.
    pub fn clear(&mut self) {
        self.depth.fill(f32::INFINITY);
        self.instance.fill(NO_INSTANCE);
        self.triangle.fill(0);
        self.bary.fill([0.0; 2]);
    }

    /// Number of pixels whose front surface is `instance`.
    pub fn count(&self, instance: u16) -> usize {
        self.instance.iter().filter(|&&i| i == instance).count()
    }
}

/// What one call of [`rasterize_mesh`] did.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct RasterStats {
    /// Triangles that reached the pixel loop.
    pub drawn: usize,
    /// Triangles culled because a vertex lies in front of the near plane.
    pub culled_near: usize,
    /// Triangles skipped as degenerate (zero screen area) or off-screen.
    pub skipped: usize,
    /// Pixels that passed the depth test.
    pub pixels_written: usize,
}

/// Per-triangle setup: affine coefficients of `λ0, λ1, λ2` and `1/z` in `(u, v)`.
struct TriangleSetup {
    l: [[f64; 3]; 3],
    inv_z: [f64; 3],
    inv_zi: [f64; 3],
    bbox: (usize, usize, usize, usize),
}

/// Affine coefficients `(a, b, c)` of `E(p_a, p_b, p)/area` in `p = (u, v)`.
fn edge_coeffs(pa: [f64; 2], pb: [f64; 2], inv_area: f64) -> [f64; 3] {
    let dx = pb[0] - pa[0];
    let dy = pb[1] - pa[1];
    [
        -dy * inv_area,
        dx * inv_area,
        (dy * pa[0] - dx * pa[1]) * inv_area,
    ]
}

/// `[V]` projected vertices `(u − shift_u, v − shift_v, z)` of `mesh` at `pose`: with
/// `shift = (x0 + c, y0 + c)` pixel `(i, j)` of a grid whose pixel `(0, 0)` is image pixel
/// `(x0, y0)` samples the point `(i, j)` (its centre `(x0 + i + c, y0 + j + c)`).
fn project_vertices(
    camera: &CameraIntrinsics,
    mesh: &Mesh,
    pose: &ModelToCamera,
    shift: [f64; 2],
) -> Vec<[f64; 3]> {
    mesh.positions
        .iter()
        .map(|x| {
            let c = pose.apply(x);
            [
                camera.fx * c.x / c.z + camera.cx - shift[0],
                camera.fy * c.y / c.z + camera.cy - shift[1],
                c.z,
            ]
        })
        .collect()
}

fn setup_triangle(p: [[f64; 3]; 3], width: usize, height: usize) -> Option<TriangleSetup> {
    let s = [[p[0][0], p[0][1]], [p[1][0], p[1][1]], [p[2][0], p[2][1]]];
    let area =
        (s[1][0] - s[0][0]) * (s[2][1] - s[0][1]) - (s[1][1] - s[0][1]) * (s[2][0] - s[0][0]);
    if area.is_nan() || area.abs() <= 1e-12 {
        return None;
    }
    let min_u = s[0][0].min(s[1][0]).min(s[2][0]).ceil().max(0.0);
    let max_u = s[0][0]
        .max(s[1][0])
        .max(s[2][0])
        .floor()
        .min(width as f64 - 1.0);
    let min_v = s[0][1].min(s[1][1]).min(s[2][1]).ceil().max(0.0);
    let max_v = s[0][1]
        .max(s[1][1])
        .max(s[2][1])
        .floor()
        .min(height as f64 - 1.0);
    if !(min_u <= max_u && min_v <= max_v) {
        return None;
    }
    let inv_area = 1.0 / area;
    let l = [
        edge_coeffs(s[1], s[2], inv_area),
        edge_coeffs(s[2], s[0], inv_area),
        edge_coeffs(s[0], s[1], inv_area),
    ];
    let inv_zi = [1.0 / p[0][2], 1.0 / p[1][2], 1.0 / p[2][2]];
    let mut inv_z = [0.0; 3];
    for (k, iz) in inv_z.iter_mut().enumerate() {
        *iz = l[0][k] * inv_zi[0] + l[1][k] * inv_zi[1] + l[2][k] * inv_zi[2];
    }
    Some(TriangleSetup {
        l,
        inv_z,
        inv_zi,
        bbox: (
            min_u as usize,
            max_u as usize,
            min_v as usize,
            max_v as usize,
        ),
    })
}

/// Why a face is not rasterised before its setup.
enum FaceSkip {
    /// A vertex index outside the projected vertices.
    MissingVertex,
    /// A vertex closer than the near plane (or at a NaN depth).
    NearPlane,
}

/// The projected corners `(u, v, z)` of `face`, or why it is skipped.
fn face_corners(
    projected: &[[f64; 3]],
    face: &[u32; 3],
    near: f64,
) -> Result<[[f64; 3]; 3], FaceSkip> {
    let corner = |k: usize| projected.get(face[k] as usize).copied();
    let (Some(a), Some(b), Some(c)) = (corner(0), corner(1), corner(2)) else {
        return Err(FaceSkip::MissingVertex);
    };
    // `!(z >= near)` also catches NaN depths.
    if !(a[2] >= near && b[2] >= near && c[2] >= near) {
        return Err(FaceSkip::NearPlane);
    }
    Ok([a, b, c])
}

/// Steps the barycentrics `λ0, λ1, λ2` and `1/z` of triangle `s` over the rows `v_lo..=v_hi` and
/// the columns `u0..=u_end` (`u0` the triangle's own first column, so every caller computes the
/// same bits at a pixel whatever it clips) and calls `visit(v, u, λ1, λ2, 1/z)` at each pixel
/// centre the triangle covers. The one scanline loop of the rasterisers in this module.
#[inline(always)]
fn scan_covered(
    s: &TriangleSetup,
    (v_lo, v_hi): (usize, usize),
    u_end: usize,
    mut visit: impl FnMut(usize, usize, f64, f64, f64),
) {
    let u0 = s.bbox.0;
    let uf = u0 as f64;
    for v in v_lo..=v_hi {
        let vf = v as f64;
        let mut l0 = s.l[0][0] * uf + s.l[0][1] * vf + s.l[0][2];
        let mut l1 = s.l[1][0] * uf + s.l[1][1] * vf + s.l[1][2];
        let mut l2 = s.l[2][0] * uf + s.l[2][1] * vf + s.l[2][2];
        let mut iz = s.inv_z[0] * uf + s.inv_z[1] * vf + s.inv_z[2];
        for u in u0..=u_end {
            if l0 >= -COVER_EPS && l1 >= -COVER_EPS && l2 >= -COVER_EPS && iz > 0.0 {
                visit(v, u, l1, l2, iz);
            }
            l0 += s.l[0][0];
            l1 += s.l[1][0];
            l2 += s.l[2][0];
            iz += s.inv_z[0];
        }
    }
}

/// Rasterises `mesh` at `pose` into `fb` with instance id `instance`, keeping
/// the nearest surface per pixel; a pixel is sampled at its centre as
/// [`FrameBuffer::pixel_centre`] says. Vertices closer than `near` metres cull
/// their triangles. `fb` must have the camera's image size (its own size
/// bounds the pixel loop).
///
/// # Shapes
/// `mesh.positions [V]`, `mesh.faces [F]`; `fb` buffers `[height·width]`.
pub fn rasterize_mesh(
    fb: &mut FrameBuffer,
    camera: &CameraIntrinsics,
    mesh: &Mesh,
    pose: &ModelToCamera,
    instance: u16,
    near: f64,
) -> RasterStats {
    let (w, h) = (fb.width, fb.height);
    let c = fb.pixel_centre.offset();
    // [V] projected vertices (u − c, v − c, z).
    let projected = project_vertices(camera, mesh, pose, [c, c]);
    let mut stats = RasterStats::default();
    for (t, face) in mesh.faces.iter().enumerate() {
        let p = match face_corners(&projected, face, near) {
            Ok(p) => p,
            Err(FaceSkip::MissingVertex) => {
                stats.skipped += 1;
                continue;
            }
            Err(FaceSkip::NearPlane) => {
                stats.culled_near += 1;
                continue;
            }
        };
        let Some(s) = setup_triangle(p, w, h) else {
            stats.skipped += 1;
            continue;
        };
        stats.drawn += 1;
        let (_, u1, v0, v1) = s.bbox;
        scan_covered(&s, (v0, v1), u1, |v, u, l1, l2, iz| {
            let idx = v * w + u;
            let z = 1.0 / iz;
            let zf = z as f32;
            if zf < fb.depth[idx] {
                fb.depth[idx] = zf;
                fb.instance[idx] = instance;
                fb.triangle[idx] = t as u32;
                fb.bary[idx] = [(l1 * s.inv_zi[1] * z) as f32, (l2 * s.inv_zi[2] * z) as f32];
                stats.pixels_written += 1;
            }
        });
    }
    stats
}

/// The depth that [`rasterize_mesh`] would leave in `fb.depth`, computed only inside the
/// pixel rectangle `rect = (u_lo, u_hi, v_lo, v_hi)` (inclusive) and written into `depth` (the
/// frame buffer's `width·height` layout; pixels outside the rectangle are not touched).
/// Triangles whose bounding box misses the rectangle are skipped before their setup, rows
/// outside it are skipped, and each row's barycentrics are stepped from the triangle's own first
/// column exactly as [`rasterize_mesh`] steps them, so every pixel inside gets the same bits.
/// For tests that read the depth of a known set of pixels only (e.g. which target pixels the
/// occluders hide).
///
/// # Shapes
/// `depth [height·width]` of `fb`'s size; `rect` inside the image.
#[allow(clippy::too_many_arguments)]
pub fn rasterize_depth_in_rect(
    depth: &mut [f32],
    (w, h): (usize, usize),
    pixel_centre: PixelCentre,
    camera: &CameraIntrinsics,
    mesh: &Mesh,
    pose: &ModelToCamera,
    near: f64,
    (ru0, ru1, rv0, rv1): (usize, usize, usize, usize),
) {
    if depth.len() < w * h || ru0 > ru1 || rv0 > rv1 {
        return;
    }
    let c = pixel_centre.offset();
    let projected = project_vertices(camera, mesh, pose, [c, c]);
    let (fu0, fu1, fv0, fv1) = (ru0 as f64, ru1 as f64, rv0 as f64, rv1 as f64);
    for face in &mesh.faces {
        let Ok(p) = face_corners(&projected, face, near) else {
            continue;
        };
        let [a, b, c] = &p;
        // Outside the rectangle (NaN coordinates fall through to the setup, which rejects them).
        if a[0].max(b[0]).max(c[0]) < fu0
            || a[0].min(b[0]).min(c[0]) > fu1
            || a[1].max(b[1]).max(c[1]) < fv0
            || a[1].min(b[1]).min(c[1]) > fv1
        {
            continue;
        }
        let Some(s) = setup_triangle(p, w, h) else {
            continue;
        };
        let (u0, u1, v0, v1) = s.bbox;
        if u1 < ru0 || u0 > ru1 || v1 < rv0 || v0 > rv1 {
            continue;
        }
        scan_covered(
            &s,
            (v0.max(rv0), v1.min(rv1)),
            u1.min(ru1),
            |v, u, _, _, iz| {
                if u >= ru0 {
                    let zf = (1.0 / iz) as f32;
                    let d = &mut depth[v * w + u];
                    if zf < *d {
                        *d = zf;
                    }
                }
            },
        );
    }
}

/// The camera-frame depth `z` of `mesh` alone at `pose`, for the pixels
/// `[x0, x0 + width) × [y0, y0 + height)` only (row-major over that region,
/// `0.0` where the mesh is absent), z-buffered as [`rasterize_mesh`] does: the
/// same projection, coverage test and near-plane culling, but no other buffer
/// and a pixel loop bounded by the region. Depth is in the unit of the mesh and
/// the pose translation (millimetres for BOP `models_eval` meshes with a pose in mm).
///
/// Pixel `(u, v)` of the region is image pixel `(x0 + u, y0 + v)`, sampled at its
/// centre `(x0 + u + c, y0 + v + c)` with `c = pixel_centre.offset()`: vertices are
/// projected in image coordinates and shifted by `(−x0 − c, −y0 − c)`, so a pixel gets
/// the depth the full-image [`rasterize_mesh`] with the same [`PixelCentre`] gives it
/// up to floating-point rounding (the edge coefficients are computed from shifted
/// coordinates; a pixel centre exactly on a silhouette edge may differ).
///
/// # Shapes
/// `mesh.positions [V]`, `mesh.faces [F]`; returns `[height·width]`.
///
/// ```
/// use bipose_synth::raster::{rasterize_depth_region, rasterize_mesh, FrameBuffer, PixelCentre};
/// use bipose_data::Mesh;
/// use bipose_geom::{CameraIntrinsics, ModelToCamera};
/// use nalgebra::Vector3;
/// let cam = CameraIntrinsics::linemod();
/// let mesh = Mesh {
///     positions: vec![Vector3::new(-0.05, -0.05, 0.0), Vector3::new(0.05, -0.05, 0.0),
///                     Vector3::new(0.05, 0.05, 0.0), Vector3::new(-0.05, 0.05, 0.0)],
///     faces: vec![[0, 1, 2], [0, 2, 3]],
///     ..Default::default()
/// };
/// let pose = ModelToCamera::new(nalgebra::Matrix3::identity(), Vector3::new(0.0, 0.0, 0.8));
/// let mut fb = FrameBuffer::for_camera(&cam);
/// rasterize_mesh(&mut fb, &cam, &mesh, &pose, 1, 0.05);
/// let d = rasterize_depth_region(&cam, &mesh, &pose, (300, 220, 50, 40), 0.05, PixelCentre::Integer);
/// for v in 0..40 {
///     for u in 0..50 {
///         let full = fb.depth[fb.index(300 + u, 220 + v)];
///         let want = if full.is_finite() { full } else { 0.0 };
///         assert!((d[v * 50 + u] - want).abs() < 1e-6);
///     }
/// }
/// ```
pub fn rasterize_depth_region(
    camera: &CameraIntrinsics,
    mesh: &Mesh,
    pose: &ModelToCamera,
    (x0, y0, width, height): (usize, usize, usize, usize),
    near: f64,
    pixel_centre: PixelCentre,
) -> Vec<f32> {
    let mut depth = vec![f32::INFINITY; width * height];
    if width == 0 || height == 0 {
        return Vec::new();
    }
    let c = pixel_centre.offset();
    // [V] projected vertices (u − x0 − c, v − y0 − c, z).
    let projected = project_vertices(camera, mesh, pose, [x0 as f64 + c, y0 as f64 + c]);
    for face in &mesh.faces {
        let Ok(p) = face_corners(&projected, face, near) else {
            continue;
        };
        let Some(s) = setup_triangle(p, width, height) else {
            continue;
        };
        let (_, u1, v0, v1) = s.bbox;
        scan_covered(&s, (v0, v1), u1, |v, u, _, _, iz| {
            let zf = (1.0 / iz) as f32;
            let d = &mut depth[v * width + u];
            if zf < *d {
                *d = zf;
            }
        });
    }
    for d in &mut depth {
        if !d.is_finite() {
            *d = 0.0;
        }
    }
    depth
}
