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

/// Reads a `-meta.mat`.
///
/// # Errors
/// `Mat` when the file does not parse; `Field` when `poses`, `cls_indexes`
/// or `factor_depth` is missing or has the wrong shape, or the counts disagree.
pub fn read_meta(path: &Path) -> Result<YcbMeta, DataError> {
    let bytes = read_bytes(path, "meta.mat")?;
    let mat = MatFile::parse(&bytes[..]).map_err(|e| DataError::Mat {
        path: path.to_path_buf(),
        detail: format!("not a MATLAB v5 file ({e})"),
    })?;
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
