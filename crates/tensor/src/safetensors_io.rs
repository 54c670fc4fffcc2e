//! Parameters as safetensors files (Hugging Face format, readable from Python with
//! `safetensors.numpy.load_file` or `safetensors.torch.load_file`).
//!
//! Every tensor is stored as little-endian `F32` under its parameter name; string metadata goes in
//! the header's `__metadata__`. Tensor data in a file is not guaranteed to be 4-byte aligned, so it
//! is decoded with `f32::from_le_bytes` over 4-byte chunks. Files are written atomically: a
//! temporary file in the same directory is written, synced, then renamed over the target.

use std::collections::{BTreeMap, HashMap};
use std::path::Path;

use safetensors::tensor::{Dtype, SafeTensors, TensorView};

use crate::{Array, ParamStore, Result, TensorError};

/// Little-endian bytes of an array in row-major order.
fn to_bytes(a: &Array) -> Vec<u8> {
    let mut out = Vec::with_capacity(a.len() * 4);
    for v in a.iter() {
        out.extend_from_slice(&v.to_le_bytes());
    }
    out
}

/// Serialises named arrays (in the given order) with metadata to safetensors bytes.
pub fn serialize_named(
    path: &Path,
    tensors: &[(String, &Array)],
    metadata: &BTreeMap<String, String>,
) -> Result<Vec<u8>> {
    let bytes: Vec<Vec<u8>> = tensors.iter().map(|(_, a)| to_bytes(a)).collect();
    let fmt = |e: safetensors::SafeTensorError| TensorError::Format {
        path: path.to_path_buf(),
        detail: e.to_string(),
    };
    let mut views = Vec::with_capacity(tensors.len());
    for ((name, a), b) in tensors.iter().zip(&bytes) {
        views.push((
            name.clone(),
            TensorView::new(Dtype::F32, a.shape().to_vec(), b).map_err(fmt)?,
        ));
    }
    let meta: HashMap<String, String> = metadata
        .iter()
        .map(|(k, v)| (k.clone(), v.clone()))
        .collect();
    let raw =
        safetensors::tensor::serialize(views, if meta.is_empty() { None } else { Some(meta) })
            .map_err(fmt)?;
    canonical_header(&raw).map_err(|detail| TensorError::Format {
        path: path.to_path_buf(),
        detail,
    })
}

/// The same safetensors bytes with the header's keys sorted (tensor names and metadata keys), so
/// that equal inputs give equal files: `safetensors` takes the metadata as a `HashMap`, whose
/// order changes from run to run. The data section is unchanged (its offsets are relative to it);
/// the header is padded with spaces to a multiple of 8 bytes, as `safetensors` writes it.
fn canonical_header(raw: &[u8]) -> std::result::Result<Vec<u8>, String> {
    let len_bytes: [u8; 8] = raw
        .get(..8)
        .and_then(|b| b.try_into().ok())
        .ok_or("serialised safetensors shorter than its header length")?;
    let n = usize::try_from(u64::from_le_bytes(len_bytes)).map_err(|e| e.to_string())?;
    let header = raw
        .get(8..8 + n)
        .ok_or("safetensors header length beyond the buffer")?;
    let top: BTreeMap<String, serde_json::Value> =
        serde_json::from_slice(header).map_err(|e| e.to_string())?;
    let top: BTreeMap<String, serde_json::Value> = top
        .into_iter()
        .map(|(k, v)| {
            let v = match v {
                serde_json::Value::Object(m) => serde_json::to_value(
                    m.into_iter()
                        .collect::<BTreeMap<String, serde_json::Value>>(),
                )
                .map_err(|e| e.to_string())?,
                other => other,
            };
            Ok((k, v))
        })
        .collect::<std::result::Result<_, String>>()?;
    let mut h = serde_json::to_vec(&top).map_err(|e| e.to_string())?;
    while h.len() % 8 != 0 {
        h.push(b' ');
    }
    let mut out = Vec::with_capacity(8 + h.len() + raw.len() - 8 - n);
    out.extend_from_slice(&(h.len() as u64).to_le_bytes());
    out.extend_from_slice(&h);
    out.extend_from_slice(&raw[8 + n..]);
    Ok(out)
}

/// Reads every tensor of a safetensors file as f32 arrays, plus its metadata.
pub fn read_named(path: &Path) -> Result<(BTreeMap<String, Array>, BTreeMap<String, String>)> {
    let bytes = std::fs::read(path).map_err(|source| TensorError::Io {
        path: path.to_path_buf(),
        source,
    })?;
    let fmt = |detail: String| TensorError::Format {
        path: path.to_path_buf(),
        detail,
    };
    let st = SafeTensors::deserialize(&bytes).map_err(|e| fmt(e.to_string()))?;
    let (_, meta) = SafeTensors::read_metadata(&bytes).map_err(|e| fmt(e.to_string()))?;
    let metadata: BTreeMap<String, String> = meta
        .metadata()
        .as_ref()
        .map(|m| m.iter().map(|(k, v)| (k.clone(), v.clone())).collect())
        .unwrap_or_default();
    let mut out = BTreeMap::new();
    for (name, view) in st.iter() {
        if view.dtype() != Dtype::F32 {
            return Err(fmt(format!(
                "tensor {name}: dtype {:?}, expected F32",
                view.dtype()
            )));
        }
        let data: Vec<f32> = view
            .data()
            .chunks_exact(4)
            .map(|c| f32::from_le_bytes([c[0], c[1], c[2], c[3]]))
            .collect();
        let a = Array::from_shape_vec(view.shape().to_vec(), data)
            .map_err(|e| fmt(format!("tensor {name}: {e}")))?;
        out.insert(name.to_string(), a);
    }
    Ok((out, metadata))
}

impl ParamStore {
    /// All parameters (insertion order) and `metadata` as safetensors bytes, for the file
    /// `path` (named in errors). This crate writes no files: the owner of the output (the
    /// checkpoint) writes the bytes atomically.
    pub fn to_safetensors(
        &self,
        path: &Path,
        metadata: &BTreeMap<String, String>,
    ) -> Result<Vec<u8>> {
        let named: Vec<(String, &Array)> =
            self.iter().map(|(_, n, v)| (n.to_string(), v)).collect();
        serialize_named(path, &named, metadata)
    }

    /// Loads every parameter from `path`; the file must hold exactly this store's names with the
    /// same shapes (the error names the offending tensor). Nothing is changed on error. Returns
    /// the file's metadata.
    pub fn load_safetensors(&mut self, path: &Path) -> Result<BTreeMap<String, String>> {
        let (mut tensors, metadata) = read_named(path)?;
        let mut new_values = Vec::with_capacity(self.len());
        for (id, name, cur) in self.iter() {
            let a = tensors.remove(name).ok_or_else(|| TensorError::Format {
                path: path.to_path_buf(),
                detail: format!("missing tensor {name}"),
            })?;
            if a.shape() != cur.shape() {
                return Err(TensorError::Format {
                    path: path.to_path_buf(),
                    detail: format!(
                        "tensor {name}: shape {:?} in file, expected {:?}",
                        a.shape(),
                        cur.shape()
                    ),
                });
            }
            new_values.push((id, a));
        }
        if let Some(extra) = tensors.keys().next() {
            return Err(TensorError::Format {
                path: path.to_path_buf(),
                detail: format!(
                    "unexpected tensor {extra} ({} extra in total)",
                    tensors.len()
                ),
            });
        }
        for (id, a) in new_values {
            self.set(id, a)?;
        }
        Ok(metadata)
    }
}
