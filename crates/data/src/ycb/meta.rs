//! YCB-Video `-meta.mat` (MATLAB v5) through `matfile`.
//!
//! Fields used (top-level numeric arrays, column-major as MATLAB stores them):
//! `poses` 3×4×K float64 (`[R | t]`, model→camera, t in metres; element
//! (r, c, k) is at `r + 3c + 12k`; a single instance may be stored 3×4),
//! `cls_indexes` K×1 (1-based lines of `classes.txt`), `factor_depth`
//! (`depth_m = png / factor_depth`, 10000), `intrinsic_matrix` 3×3 and
//! `center` K×2 (optional). Struct/cell variables are invisible to `matfile`
//! and not needed.

use std::path::Path;

use bipose_geom::ModelToCamera;
use matfile::{MatFile, NumericData};
use nalgebra::{Matrix3, Vector3};

use crate::error::{read_bytes, DataError};

/// The parts of one `-meta.mat` bipose uses.
#[derive(Debug, Clone, PartialEq)]
pub struct YcbMeta {
    /// One pose per instance (metres).
    pub poses: Vec<ModelToCamera>,
    /// 1-based class index per instance (line of `classes.txt`).
    pub cls_indexes: Vec<u32>,
    /// `depth_m = png_value / factor_depth`.
    pub factor_depth: f64,
    /// Row-major 3×3 K, when stored.
    pub intrinsic_matrix: Option<[f64; 9]>,
    /// Projected object centres (u, v) per instance, when stored.
    pub center: Option<Vec<[f64; 2]>>,
}

fn as_f64(d: &NumericData) -> Vec<f64> {
    match d {
        NumericData::Int8 { real, .. } => real.iter().map(|&v| v as f64).collect(),
        NumericData::UInt8 { real, .. } => real.iter().map(|&v| v as f64).collect(),
        NumericData::Int16 { real, .. } => real.iter().map(|&v| v as f64).collect(),
        NumericData::UInt16 { real, .. } => real.iter().map(|&v| v as f64).collect(),
        NumericData::Int32 { real, .. } => real.iter().map(|&v| v as f64).collect(),
        NumericData::UInt32 { real, .. } => real.iter().map(|&v| v as f64).collect(),
        NumericData::Int64 { real, .. } => real.iter().map(|&v| v as f64).collect(),
        NumericData::UInt64 { real, .. } => real.iter().map(|&v| v as f64).collect(),
        NumericData::Single { real, .. } => real.iter().map(|&v| v as f64).collect(),
        NumericData::Double { real, .. } => real.clone(),
    }
}

fn field_err(
    path: &Path,
    field: &str,
    expected: impl Into<String>,
    got: impl Into<String>,
) -> DataError {
    DataError::Field {
        path: path.to_path_buf(),
        field: field.into(),
        expected: expected.into(),
        got: got.into(),
    }
}

/// MAT v5 data type `miINT32`.
const MI_INT32: u32 = 5;
/// MAT v5 data type `miMATRIX`.
const MI_MATRIX: u32 = 14;
/// MAT v5 data type `miCOMPRESSED` (a zlib stream, not padded to 8 bytes).
const MI_COMPRESSED: u32 = 15;

/// Reads the `u32` at `at` in the file's byte order (`None` past the end).
fn u32_at(b: &[u8], at: usize, le: bool) -> Option<u32> {
    let w: [u8; 4] = b.get(at..at.checked_add(4)?)?.try_into().ok()?;
    Some(if le {
        u32::from_le_bytes(w)
    } else {
        u32::from_be_bytes(w)
    })
}

/// Callback of [`walk_tags`]: `(index, type, data, byte offset of the tag)`.
type TagVisitor<'a> = dyn FnMut(usize, u32, &[u8], usize) -> Result<(), String> + 'a;

/// Walks the tags `(type, byte count)` of the elements in `b`, calling
/// `visit(index, type, data)` for each; a byte count larger than what is left
/// is an error. Small-element tags (upper 16 bits of the first word set) hold
/// their ≤ 4 data bytes in the tag itself. Elements are padded to 8 bytes,
/// except `miCOMPRESSED` ones.
fn walk_tags(b: &[u8], le: bool, base: usize, visit: &mut TagVisitor<'_>) -> Result<(), String> {
    let mut pos = 0usize;
    let mut index = 0usize;
    while b.len() - pos >= 8 {
        let (Some(w0), Some(w1)) = (u32_at(b, pos, le), u32_at(b, pos + 4, le)) else {
            break;
        };
        if w0 >> 16 != 0 {
            let n = (w0 >> 16) as usize;
            if n > 4 {
                return Err(format!(
                    "small element at byte {} claims {n} bytes (at most 4)",
                    base + pos
                ));
            }
            visit(index, w0 & 0xffff, &b[pos + 4..pos + 4 + n], base + pos)?;
            pos += 8;
        } else {
            let left = b.len() - pos - 8;
            let n = w1 as usize;
            if n > left {
                return Err(format!(
                    "element at byte {} claims {n} bytes, {left} left",
                    base + pos
                ));
            }
            visit(index, w0, &b[pos + 8..pos + 8 + n], base + pos)?;
            // n ≤ left < usize::MAX − 7, so the rounding cannot overflow.
            // An `miCOMPRESSED` element is not padded (MATLAB writes the next
            // tag right after the zlib stream).
            let padded = if w0 == MI_COMPRESSED {
                n
            } else {
                n.div_ceil(8) * 8
            };
            pos = (pos + 8 + padded).min(b.len());
        }
        index += 1;
    }
    Ok(())
}

/// Validates what matfile 0.5 trusts without checks, before it sees the bytes:
/// every tag's byte count (top level and inside `miMATRIX`) must fit in the
/// file, and each array's dimensions must be non-negative with a product that
/// fits in `i32` (matfile multiplies them in `i32`). Files whose header does
/// not carry a recognised endian mark are left for matfile to reject.
fn check_tags(bytes: &[u8]) -> Result<(), String> {
    if bytes.len() < 128 {
        return Ok(());
    }
    let le = match &bytes[126..128] {
        b"IM" => true,
        b"MI" => false,
        _ => return Ok(()),
    };
    walk_tags(&bytes[128..], le, 128, &mut |_, ty, data, at| {
        if ty != MI_MATRIX {
            return Ok(());
        }
        walk_tags(data, le, at + 8, &mut |i, ty, dims, at| {
            if i != 1 || ty != MI_INT32 {
                return Ok(());
            }
            let mut product: i64 = 1;
            for c in dims.chunks_exact(4) {
                let w = [c[0], c[1], c[2], c[3]];
                let d = if le {
                    i32::from_le_bytes(w)
                } else {
                    i32::from_be_bytes(w)
                };
                product = product.saturating_mul(d as i64);
                if d < 0 || product > i32::MAX as i64 {
                    return Err(format!(
                        "array at byte {at}: dimension {d} (element count {product}) is negative or exceeds {}",
                        i32::MAX
                    ));
                }
            }
            Ok(())
        })
    })
}

/// Reads a `-meta.mat`.
///
/// # Errors
/// `Mat` when the file does not parse; `Field` when `poses`, `cls_indexes`
/// or `factor_depth` is missing or has the wrong shape, or the counts disagree.
pub fn read_meta(path: &Path) -> Result<YcbMeta, DataError> {
    let bytes = read_bytes(path, "meta.mat")?;
    check_tags(&bytes).map_err(|detail| DataError::Mat {
        path: path.to_path_buf(),
        detail,
    })?;
    // Last resort: matfile 0.5 is "alpha quality" and does unchecked integer
    // arithmetic on header values (a panic with overflow checks on). The
    // pre-scan above rejects the known cases in uncompressed elements; a
    // panic from anything it cannot see (e.g. inside an `miCOMPRESSED`
    // element) is caught here and becomes a typed error. The default panic
    // hook still prints the message to stderr.
    let parsed = std::panic::catch_unwind(|| MatFile::parse(&bytes[..]));
    let mat = match parsed {
        Ok(r) => r.map_err(|e| DataError::Mat {
            path: path.to_path_buf(),
            detail: format!("not a MATLAB v5 file ({e})"),
        })?,
        Err(_) => {
            return Err(DataError::Mat {
                path: path.to_path_buf(),
                detail: "corrupt MATLAB v5 file (the matfile parser panicked)".into(),
            })
        }
    };
    let get = |name: &str| -> Result<(Vec<usize>, Vec<f64>), DataError> {
        let a = mat
            .find_by_name(name)
            .ok_or_else(|| field_err(path, name, "a numeric array", "missing"))?;
        Ok((a.size().clone(), as_f64(a.data())))
    };
    let (psize, pdata) = get("poses")?;
    let k = match psize.as_slice() {
        [3, 4] => 1,
        [3, 4, k] => *k,
        other => return Err(field_err(path, "poses", "3×4×K", format!("{other:?}"))),
    };
    if pdata.len() != 12 * k || pdata.iter().any(|v| !v.is_finite()) {
        return Err(field_err(
            path,
            "poses",
            format!("{} finite values", 12 * k),
            format!("{} values", pdata.len()),
        ));
    }
    let poses = (0..k)
        .map(|i| {
            let at = |r: usize, c: usize| pdata[r + 3 * c + 12 * i];
            let r = Matrix3::from_fn(at);
            ModelToCamera::new(r, Vector3::new(at(0, 3), at(1, 3), at(2, 3)))
        })
        .collect();
    let (csize, cdata) = get("cls_indexes")?;
    if cdata.len() != k {
        return Err(field_err(
            path,
            "cls_indexes",
            format!("{k} entries (one per pose)"),
            format!("{csize:?}"),
        ));
    }
    let cls_indexes = cdata
        .iter()
        .map(|&v| {
            if v >= 1.0 && v.fract() == 0.0 && v < 1e6 {
                Ok(v as u32)
            } else {
                Err(field_err(
                    path,
                    "cls_indexes",
                    "positive integers",
                    v.to_string(),
                ))
            }
        })
        .collect::<Result<Vec<_>, _>>()?;
    let (_, fd) = get("factor_depth")?;
    let factor_depth = match fd.as_slice() {
        [v] if *v > 0.0 && v.is_finite() => *v,
        other => {
            return Err(field_err(
                path,
                "factor_depth",
                "one positive number",
                format!("{other:?}"),
            ))
        }
    };
    let intrinsic_matrix = match mat.find_by_name("intrinsic_matrix") {
        Some(a) if a.size().as_slice() == [3, 3] => {
            let d = as_f64(a.data());
            // column-major → row-major
            Some(std::array::from_fn(|i| d[(i / 3) + 3 * (i % 3)]))
        }
        Some(a) => {
            return Err(field_err(
                path,
                "intrinsic_matrix",
                "3×3",
                format!("{:?}", a.size()),
            ))
        }
        None => None,
    };
    let center = mat.find_by_name("center").and_then(|a| {
        let d = as_f64(a.data());
        (a.size().as_slice() == [k, 2]).then(|| (0..k).map(|i| [d[i], d[i + k]]).collect())
    });
    Ok(YcbMeta {
        poses,
        cls_indexes,
        factor_depth,
        intrinsic_matrix,
        center,
    })
}
