//! File output of the generator: PNG encoding (8-bit RGB, 16-bit depth,
//! 8-bit masks), 16-bit depth decoding, and JSON maps keyed by numeric ids in
//! numeric order. Every file is written atomically (temporary file in the
//! same folder, then a rename).
//!
//! ```
//! use bipose_synth::io::{read_depth_png, write_depth_png};
//! let dir = std::env::temp_dir().join(format!("bipose-synth-io-doc-{}", std::process::id()));
//! std::fs::create_dir_all(&dir).unwrap();
//! let path = dir.join("d.png");
//! write_depth_png(&path, 3, 2, &[0, 1, 800, 1100, 65535, 7]).unwrap();
//! let (w, h, d) = read_depth_png(&path).unwrap();
//! assert_eq!((w, h, d), (3, 2, vec![0, 1, 800, 1100, 65535, 7]));
//! std::fs::remove_dir_all(&dir).ok();
//! ```

use std::io::Cursor;
use std::path::Path;

use image::{ImageBuffer, ImageFormat, Luma, Rgb};
use serde::Serialize;

use bipose_data::error::{write_atomic, DataError};

use crate::error::SynthError;

fn encode<P, C>(img: &ImageBuffer<P, C>, path: &Path) -> Result<Vec<u8>, SynthError>
where
    P: image::Pixel + image::PixelWithColorType,
    [P::Subpixel]: image::EncodableLayout,
    C: std::ops::Deref<Target = [P::Subpixel]>,
{
    let mut bytes = Cursor::new(Vec::new());
    img.write_to(&mut bytes, ImageFormat::Png)
        .map_err(|e| SynthError::Image {
            path: path.to_path_buf(),
            detail: e.to_string(),
        })?;
    Ok(bytes.into_inner())
}

fn size_err(path: &Path, w: u32, h: u32, len: usize, per_px: usize) -> SynthError {
    SynthError::ImageFormat {
        path: path.to_path_buf(),
        expected: format!("{} samples for {w}×{h}", w as usize * h as usize * per_px),
        got: format!("{len} samples"),
    }
}

/// Writes an 8-bit RGB PNG from interleaved `[H·W·3]` samples.
pub fn write_rgb_png(path: &Path, width: u32, height: u32, rgb: &[u8]) -> Result<(), SynthError> {
    let img: ImageBuffer<Rgb<u8>, &[u8]> = ImageBuffer::from_raw(width, height, rgb)
        .ok_or_else(|| size_err(path, width, height, rgb.len(), 3))?;
    write_atomic(path, &encode(&img, path)?)?;
    Ok(())
}

/// Writes a 16-bit grey PNG (depth in mm) from `[H·W]` samples.
pub fn write_depth_png(
    path: &Path,
    width: u32,
    height: u32,
    depth: &[u16],
) -> Result<(), SynthError> {
    let img: ImageBuffer<Luma<u16>, &[u16]> = ImageBuffer::from_raw(width, height, depth)
        .ok_or_else(|| size_err(path, width, height, depth.len(), 1))?;
    write_atomic(path, &encode(&img, path)?)?;
    Ok(())
}

/// Writes an 8-bit mask PNG (255 inside, 0 outside) from `[H·W]` flags.
pub fn write_mask_png(
    path: &Path,
    width: u32,
    height: u32,
    mask: &[bool],
) -> Result<(), SynthError> {
    let bytes: Vec<u8> = mask.iter().map(|&m| if m { 255 } else { 0 }).collect();
    let img: ImageBuffer<Luma<u8>, Vec<u8>> = ImageBuffer::from_raw(width, height, bytes)
        .ok_or_else(|| size_err(path, width, height, mask.len(), 1))?;
    write_atomic(path, &encode(&img, path)?)?;
    Ok(())
}

/// Reads a 16-bit grey PNG; returns `(width, height, samples)`.
pub fn read_depth_png(path: &Path) -> Result<(u32, u32, Vec<u16>), SynthError> {
    let img = image::open(path).map_err(|e| match e {
        image::ImageError::IoError(source) => SynthError::io(path, "read", source),
        other => SynthError::Image {
            path: path.to_path_buf(),
            detail: other.to_string(),
        },
    })?;
    match img {
        image::DynamicImage::ImageLuma16(buf) => {
            let (w, h) = buf.dimensions();
            Ok((w, h, buf.into_raw()))
        }
        other => Err(SynthError::ImageFormat {
            path: path.to_path_buf(),
            expected: "16-bit grey depth PNG".into(),
            got: format!("{:?}", other.color()),
        }),
    }
}

/// Writes `{ "<id>": value, ... }` with one entry per line, ids in numeric order.
pub fn write_id_map<T: Serialize>(path: &Path, entries: &[(u32, T)]) -> Result<(), SynthError> {
    let mut sorted: Vec<&(u32, T)> = entries.iter().collect();
    sorted.sort_by_key(|(id, _)| *id);
    let mut text = String::from("{\n");
    for (k, (id, value)) in sorted.iter().enumerate() {
        let v = serde_json::to_string(value).map_err(|source| DataError::Json {
            path: path.to_path_buf(),
            source,
        })?;
        text.push_str(&format!("  \"{id}\": {v}"));
        text.push_str(if k + 1 < sorted.len() { ",\n" } else { "\n" });
    }
    text.push_str("}\n");
    write_atomic(path, text.as_bytes())?;
    Ok(())
}

/// Writes any serialisable value as pretty JSON.
pub fn write_json<T: Serialize>(path: &Path, value: &T) -> Result<(), SynthError> {
    let mut text = serde_json::to_string_pretty(value).map_err(|source| DataError::Json {
        path: path.to_path_buf(),
        source,
    })?;
    text.push('\n');
    write_atomic(path, text.as_bytes())?;
    Ok(())
}

/// Creates a folder and its parents.
pub fn create_dir(path: &Path) -> Result<(), SynthError> {
    std::fs::create_dir_all(path).map_err(|e| SynthError::io(path, "create folder", e))
}
