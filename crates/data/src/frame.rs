//! One RGB-D frame and instance masks, and the image readers behind them.
//!
//! Depth PNGs are 16-bit grey; `depth_mm = value · depth_scale` (BOP), with
//! 0 meaning "no measurement". The decoder result is matched on
//! `DynamicImage::ImageLuma16` and never converted, because `to_luma8` /
//! `into_luma16` would rescale the values; an 8-bit or colour PNG is an error.
//! Masks are binary: a pixel is set when it satisfies a [`MaskRule`].

use std::path::Path;

use bipose_geom::CameraIntrinsics;
use image::{DynamicImage, RgbImage};

use crate::error::DataError;

/// One RGB-D frame.
///
/// # Shapes
/// `depth_mm`: `height·width`, row-major (`v·width + u`).
#[derive(Debug, Clone)]
pub struct Frame {
    /// Colour image, 8 bits per channel.
    pub rgb: RgbImage,
    /// Depth in millimetres, row-major; 0 = invalid.
    pub depth_mm: Vec<f32>,
    /// Image width, pixels.
    pub width: u32,
    /// Image height, pixels.
    pub height: u32,
    /// Intrinsics of this frame.
    pub camera: CameraIntrinsics,
}

impl Frame {
    /// Builds a frame, checking that the RGB image, the depth map and the
    /// camera agree on the size.
    pub fn new(
        rgb: RgbImage,
        depth_mm: Vec<f32>,
        camera: CameraIntrinsics,
    ) -> Result<Self, DataError> {
        let (w, h) = rgb.dimensions();
        if depth_mm.len() != w as usize * h as usize {
            return Err(DataError::invalid(
                "frame",
                format!("rgb is {w}×{h} but depth has {} values", depth_mm.len()),
            ));
        }
        let mut camera = camera;
        camera.width = w;
        camera.height = h;
        Ok(Self {
            rgb,
            depth_mm,
            width: w,
            height: h,
            camera,
        })
    }

    /// Depth of pixel (u, v) in metres; 0 when invalid or outside.
    pub fn depth_m(&self, u: u32, v: u32) -> f64 {
        if u >= self.width || v >= self.height {
            return 0.0;
        }
        self.depth_mm[(v * self.width + u) as usize] as f64 / 1000.0
    }
}

/// A binary instance mask.
///
/// # Shapes
/// `pixels`: `height·width`, row-major.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Mask {
    /// Width, pixels.
    pub width: u32,
    /// Height, pixels.
    pub height: u32,
    /// `true` on the object.
    pub pixels: Vec<bool>,
}

/// Which pixel values of a mask image count as "on the object".
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum MaskRule {
    /// Any non-zero value (BOP `mask_visib`, DenseFusion masks thresholded).
    NonZero,
    /// Exactly this value in every channel (DenseFusion RGB masks: 255; YCB
    /// labels: the class index; SegNet labels: 255).
    Equals(u8),
}

impl Mask {
    /// An empty (all false) mask.
    pub fn empty(width: u32, height: u32) -> Self {
        Self {
            width,
            height,
            pixels: vec![false; width as usize * height as usize],
        }
    }

    /// Number of set pixels.
    pub fn count(&self) -> usize {
        self.pixels.iter().filter(|&&b| b).count()
    }

    /// Whether pixel (u, v) is set (false outside).
    pub fn get(&self, u: u32, v: u32) -> bool {
        u < self.width && v < self.height && self.pixels[(v * self.width + u) as usize]
    }

    /// Tight bounding box `[x, y, w, h]` of the set pixels (`w = x_max − x + 1`);
    /// `None` when empty.
    pub fn bbox(&self) -> Option<[i64; 4]> {
        let (mut x0, mut y0, mut x1, mut y1) = (i64::MAX, i64::MAX, i64::MIN, i64::MIN);
        for v in 0..self.height as i64 {
            let row = &self.pixels
                [(v as usize * self.width as usize)..((v as usize + 1) * self.width as usize)];
            if let (Some(a), Some(b)) = (row.iter().position(|&p| p), row.iter().rposition(|&p| p))
            {
                x0 = x0.min(a as i64);
                x1 = x1.max(b as i64);
                y0 = y0.min(v);
                y1 = y1.max(v);
            }
        }
        (x0 <= x1).then(|| [x0, y0, x1 - x0 + 1, y1 - y0 + 1])
    }

    /// The pixels set in a grey label image where `label == class`.
    pub fn from_label(label: &image::GrayImage, class: u8) -> Self {
        let (w, h) = label.dimensions();
        Self {
            width: w,
            height: h,
            pixels: label.as_raw().iter().map(|&v| v == class).collect(),
        }
    }
}

fn open_image(path: &Path, what: &str) -> Result<DynamicImage, DataError> {
    if !path.is_file() {
        return Err(DataError::Missing {
            path: path.to_path_buf(),
            what: what.to_string(),
        });
    }
    let err = |e: image::ImageError| DataError::Image {
        path: path.to_path_buf(),
        detail: e.to_string(),
    };
    let reader = image::ImageReader::open(path)
        .map_err(|e| err(e.into()))?
        .with_guessed_format()
        .map_err(|e| err(e.into()))?;
    check_image_size(path, reader.into_dimensions().map_err(err)?)?;
    image::open(path).map_err(err)
}

/// [`crate::limits::MAX_IMAGE_SIDE`] on the `(width, height)` of an image header.
pub fn check_image_size(path: &Path, (w, h): (u32, u32)) -> Result<(), DataError> {
    let max = crate::limits::MAX_IMAGE_SIDE;
    if w > max || h > max {
        return Err(DataError::Field {
            path: path.to_path_buf(),
            field: "image width × height".into(),
            expected: format!("at most {max} pixels a side (bipose_data::limits::MAX_IMAGE_SIDE)"),
            got: format!("{w} × {h}"),
        });
    }
    Ok(())
}

fn color_name(img: &DynamicImage) -> String {
    format!("{:?}", img.color())
}

/// Reads a colour image (PNG or JPEG; grey images are expanded to RGB).
pub fn load_rgb(path: &Path) -> Result<RgbImage, DataError> {
    let img = open_image(path, "colour image")?;
    match img {
        DynamicImage::ImageRgb8(i) => Ok(i),
        DynamicImage::ImageRgba8(_)
        | DynamicImage::ImageLuma8(_)
        | DynamicImage::ImageLumaA8(_) => Ok(img.to_rgb8()),
        other => Err(DataError::ImageFormat {
            path: path.to_path_buf(),
            expected: "8-bit RGB, RGBA or grey colour image".into(),
            got: color_name(&other),
        }),
    }
}

/// Reads a 16-bit grey depth PNG as millimetres (`value · depth_scale`),
/// returning `(depth_mm, width, height)`.
pub fn load_depth_mm(path: &Path, depth_scale: f64) -> Result<(Vec<f32>, u32, u32), DataError> {
    if !(depth_scale.is_finite() && depth_scale > 0.0) {
        return Err(DataError::invalid(
            "depth_scale",
            format!(
                "{depth_scale} for {} (must be positive and finite)",
                path.display()
            ),
        ));
    }
    let img = open_image(path, "depth image")?;
    match img {
        DynamicImage::ImageLuma16(d) => {
            let (w, h) = d.dimensions();
            // In f64, so 0 (invalid) stays exactly 0 whatever the scale.
            Ok((
                d.as_raw()
                    .iter()
                    .map(|&v| {
                        if v == 0 {
                            0.0
                        } else {
                            (v as f64 * depth_scale) as f32
                        }
                    })
                    .collect(),
                w,
                h,
            ))
        }
        other => Err(DataError::ImageFormat {
            path: path.to_path_buf(),
            expected: "16-bit grey depth PNG (L16)".into(),
            got: color_name(&other),
        }),
    }
}

/// Reads an 8-bit grey image (label maps).
pub fn load_gray8(path: &Path) -> Result<image::GrayImage, DataError> {
    match open_image(path, "label image")? {
        DynamicImage::ImageLuma8(i) => Ok(i),
        other => Err(DataError::ImageFormat {
            path: path.to_path_buf(),
            expected: "8-bit grey label PNG (L8)".into(),
            got: color_name(&other),
        }),
    }
}

/// Reads a mask image (8-bit grey or RGB(A)) with `rule`; with
/// [`MaskRule::Equals`] every colour channel must equal the value.
pub fn load_mask(path: &Path, rule: MaskRule) -> Result<Mask, DataError> {
    let img = open_image(path, "mask image")?;
    let test = |v: u8| match rule {
        MaskRule::NonZero => v != 0,
        MaskRule::Equals(x) => v == x,
    };
    let (w, h, pixels) = match &img {
        DynamicImage::ImageLuma8(i) => (
            i.width(),
            i.height(),
            i.as_raw().iter().map(|&v| test(v)).collect(),
        ),
        DynamicImage::ImageRgb8(i) => (
            i.width(),
            i.height(),
            i.as_raw()
                .chunks_exact(3)
                .map(|c| match rule {
                    MaskRule::NonZero => c.iter().any(|&v| v != 0),
                    MaskRule::Equals(_) => c.iter().all(|&v| test(v)),
                })
                .collect(),
        ),
        DynamicImage::ImageRgba8(i) => (
            i.width(),
            i.height(),
            i.as_raw()
                .chunks_exact(4)
                .map(|c| match rule {
                    MaskRule::NonZero => c[..3].iter().any(|&v| v != 0),
                    MaskRule::Equals(_) => c[..3].iter().all(|&v| test(v)),
                })
                .collect(),
        ),
        other => {
            return Err(DataError::ImageFormat {
                path: path.to_path_buf(),
                expected: "8-bit grey or RGB mask PNG".into(),
                got: color_name(other),
            })
        }
    };
    Ok(Mask {
        width: w,
        height: h,
        pixels,
    })
}

/// Writes a 16-bit grey depth PNG from millimetres (`value = round(mm / depth_scale)`,
/// clamped to 0..65535). Atomic. Used by fixtures and the synthetic writer.
pub fn write_depth_png(
    path: &Path,
    depth_mm: &[f32],
    width: u32,
    height: u32,
    depth_scale: f64,
) -> Result<(), DataError> {
    if depth_mm.len() != width as usize * height as usize {
        return Err(DataError::invalid(
            "depth map",
            format!("{} values for {width}×{height}", depth_mm.len()),
        ));
    }
    let raw: Vec<u16> = depth_mm
        .iter()
        .map(|&d| ((d as f64 / depth_scale).round().clamp(0.0, 65535.0)) as u16)
        .collect();
    let img = image::ImageBuffer::<image::Luma<u16>, Vec<u16>>::from_raw(width, height, raw)
        .ok_or_else(|| DataError::invalid("depth map", "buffer size"))?;
    save_png(path, &DynamicImage::ImageLuma16(img))
}

/// Saves an image as PNG atomically (encode in memory, then
/// `crate::error::write_atomic`).
pub fn save_png(path: &Path, img: &DynamicImage) -> Result<(), DataError> {
    let mut bytes = Vec::new();
    img.write_to(
        &mut std::io::Cursor::new(&mut bytes),
        image::ImageFormat::Png,
    )
    .map_err(|e| DataError::Image {
        path: path.to_path_buf(),
        detail: e.to_string(),
    })?;
    crate::error::write_atomic(path, &bytes)
}
