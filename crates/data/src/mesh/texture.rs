//! Image textures of textured meshes (OBJ `map_Kd`), sampled bilinearly.
//!
//! # Conventions
//! Texture coordinates follow OBJ: `(u, v) ∈ [0, 1]²` with `v = 0` at the **bottom** row of
//! the image. Texel `(i, j)` (column, row from the top) has its centre at
//! `u = (i + ½)/W`, `v = 1 − (j + ½)/H`; coordinates outside `[0, 1]` wrap (repeat), as
//! OpenGL's default `GL_REPEAT`. Colours are the stored 8-bit values scaled to 0..1, used as
//! albedo without a colour-space conversion (the renderer's shading is in the same space).
//!
//! ```
//! use bipose_data::mesh::texture::Texture;
//! // 2×1 texture: red on the left, blue on the right.
//! let t = Texture::from_rgb8(2, 1, &[255, 0, 0, 0, 0, 255]).unwrap();
//! assert_eq!(t.sample(0.25, 0.5), nalgebra::Vector3::new(1.0, 0.0, 0.0));
//! assert_eq!(t.sample(0.75, 0.5), nalgebra::Vector3::new(0.0, 0.0, 1.0));
//! let mid = t.sample(0.5, 0.5);
//! assert!((mid.x - 0.5).abs() < 1e-6 && (mid.z - 0.5).abs() < 1e-6);
//! ```

use std::path::Path;

use nalgebra::Vector3;

use crate::error::DataError;

/// Largest texture side accepted, pixels (a 16k² RGB texture is already 3 GiB as f32).
pub const MAX_TEXTURE_SIDE: u32 = 8192;

/// An RGB texture, row-major from the top row, channels 0..1.
#[derive(Debug, Clone, PartialEq)]
pub struct Texture {
    width: usize,
    height: usize,
    texels: Vec<[f32; 3]>,
}

impl Texture {
    /// A texture from 8-bit RGB bytes (`3·width·height` of them, row-major from the top).
    pub fn from_rgb8(width: u32, height: u32, rgb: &[u8]) -> Result<Self, DataError> {
        let (w, h) = (width as usize, height as usize);
        if w == 0 || h == 0 || width > MAX_TEXTURE_SIDE || height > MAX_TEXTURE_SIDE {
            return Err(DataError::invalid(
                "texture size",
                format!("{width}×{height} (expected 1..={MAX_TEXTURE_SIDE} per side)"),
            ));
        }
        if rgb.len() != 3 * w * h {
            return Err(DataError::invalid(
                "texture bytes",
                format!(
                    "{} for {width}×{height} RGB (expected {})",
                    rgb.len(),
                    3 * w * h
                ),
            ));
        }
        let texels = rgb
            .chunks_exact(3)
            .map(|c| {
                [
                    c[0] as f32 / 255.0,
                    c[1] as f32 / 255.0,
                    c[2] as f32 / 255.0,
                ]
            })
            .collect();
        Ok(Self {
            width: w,
            height: h,
            texels,
        })
    }

    /// Loads a PNG or JPEG texture (any colour type; converted to RGB).
    pub fn load(path: &Path) -> Result<Self, DataError> {
        if !path.exists() {
            return Err(DataError::Missing {
                path: path.to_path_buf(),
                what: "texture image".into(),
            });
        }
        let bad = |detail: String| DataError::Text {
            path: path.to_path_buf(),
            line: 0,
            detail: format!("texture: {detail}"),
        };
        let open = || {
            image::ImageReader::open(path)
                .and_then(|r| r.with_guessed_format())
                .map_err(|e| bad(e.to_string()))
        };
        // The size from the header first, so a huge declared image is refused before decoding.
        let (w, h) = open()?.into_dimensions().map_err(|e| bad(e.to_string()))?;
        if w == 0 || h == 0 || w > MAX_TEXTURE_SIDE || h > MAX_TEXTURE_SIDE {
            return Err(bad(format!(
                "{w}×{h}; expected 1..={MAX_TEXTURE_SIDE} per side"
            )));
        }
        let decoded = open()?.decode().map_err(|e| bad(e.to_string()))?.to_rgb8();
        Self::from_rgb8(decoded.width(), decoded.height(), decoded.as_raw())
            .map_err(|e| bad(e.to_string()))
    }

    /// Width, texels.
    pub fn width(&self) -> usize {
        self.width
    }

    /// Height, texels.
    pub fn height(&self) -> usize {
        self.height
    }

    /// Texel `(i, j)` (column, row from the top); indices wrap.
    pub fn texel(&self, i: i64, j: i64) -> [f32; 3] {
        let i = i.rem_euclid(self.width as i64) as usize;
        let j = j.rem_euclid(self.height as i64) as usize;
        self.texels[j * self.width + i]
    }

    /// Bilinear sample at OBJ coordinates `(u, v)` (see the module doc); non-finite
    /// coordinates read texel (0, 0).
    pub fn sample(&self, u: f64, v: f64) -> Vector3<f64> {
        let (u, v) = if u.is_finite() && v.is_finite() {
            (u, v)
        } else {
            (0.0, 1.0)
        };
        let x = u * self.width as f64 - 0.5;
        let y = (1.0 - v) * self.height as f64 - 0.5;
        let (x0, y0) = (x.floor(), y.floor());
        let (fx, fy) = (x - x0, y - y0);
        let (i, j) = (x0 as i64, y0 as i64);
        let to64 = |c: [f32; 3]| Vector3::new(c[0] as f64, c[1] as f64, c[2] as f64);
        let [c00, c10, c01, c11] =
            if i >= 0 && j >= 0 && i + 1 < self.width as i64 && j + 1 < self.height as i64 {
                // All four texels inside (no wrap): read them by index.
                let k = j as usize * self.width + i as usize;
                [k, k + 1, k + self.width, k + self.width + 1].map(|k| to64(self.texels[k]))
            } else {
                [(i, j), (i + 1, j), (i, j + 1), (i + 1, j + 1)]
                    .map(|(a, b)| to64(self.texel(a, b)))
            };
        let top = c00 * (1.0 - fx) + c10 * fx;
        let bottom = c01 * (1.0 - fx) + c11 * fx;
        top * (1.0 - fy) + bottom * fy
    }

    /// Mean colour over all texels.
    pub fn mean(&self) -> Vector3<f64> {
        let mut s = Vector3::zeros();
        for c in &self.texels {
            s += Vector3::new(c[0] as f64, c[1] as f64, c[2] as f64);
        }
        s / self.texels.len() as f64
    }
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;

    #[test]
    fn texel_centres_read_exactly_and_v_points_up() {
        // 2×2: top row red, green; bottom row blue, white.
        let t =
            Texture::from_rgb8(2, 2, &[255, 0, 0, 0, 255, 0, 0, 0, 255, 255, 255, 255]).unwrap();
        assert_eq!(t.sample(0.25, 0.75), Vector3::new(1.0, 0.0, 0.0));
        assert_eq!(t.sample(0.75, 0.75), Vector3::new(0.0, 1.0, 0.0));
        assert_eq!(t.sample(0.25, 0.25), Vector3::new(0.0, 0.0, 1.0));
        assert_eq!(t.sample(0.75, 0.25), Vector3::new(1.0, 1.0, 1.0));
        // Wrapping: u + 1 reads the same.
        assert_eq!(t.sample(1.25, 0.75), t.sample(0.25, 0.75));
    }

    #[test]
    fn inner_samples_equal_the_wrapping_rule_bit_for_bit() {
        let px: Vec<u8> = (0..5 * 4 * 3).map(|k| (k * 37 % 251) as u8).collect();
        let t = Texture::from_rgb8(5, 4, &px).unwrap();
        for a in 0..40 {
            for b in 0..40 {
                let (u, v) = (a as f64 / 37.0 - 0.05, b as f64 / 39.0 - 0.02);
                let x = u * 5.0 - 0.5;
                let y = (1.0 - v) * 4.0 - 0.5;
                let (i, j) = (x.floor() as i64, y.floor() as i64);
                let (fx, fy) = (x - x.floor(), y - y.floor());
                let c = |a: i64, b: i64| {
                    let c = t.texel(a, b);
                    Vector3::new(c[0] as f64, c[1] as f64, c[2] as f64)
                };
                let top = c(i, j) * (1.0 - fx) + c(i + 1, j) * fx;
                let bottom = c(i, j + 1) * (1.0 - fx) + c(i + 1, j + 1) * fx;
                let want = top * (1.0 - fy) + bottom * fy;
                let got = t.sample(u, v);
                for k in 0..3 {
                    assert_eq!(got[k].to_bits(), want[k].to_bits(), "({u}, {v})");
                }
            }
        }
    }

    #[test]
    fn bad_sizes_are_errors() {
        assert!(Texture::from_rgb8(0, 1, &[]).is_err());
        assert!(Texture::from_rgb8(1, 1, &[1, 2]).is_err());
    }
}
