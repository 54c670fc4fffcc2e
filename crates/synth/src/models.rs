//! The object set of a synthetic dataset: procedural objects or a BOP
//! `models/` folder, each with its `models_info.json` entry.
//!
//! A YCB-Video `models/` folder (`<class>/textured.obj` + `texture_map.png`, metres, ids from
//! `classes.txt` beside it) loads with its textures ([`load_ycb_models_dir`]).
//!
//! For a BOP folder, meshes are read in millimetres and converted to metres; the
//! symmetries of an existing `models_info.json` are kept, while the diameter
//! and the bounding box are recomputed from the vertices (BOP definitions, see
//! [`crate::model_info`]). Meshes are used as they are (BOP models are already
//! centred on their bounding box, z up).
//!
//! ```
//! use bipose_synth::models::procedural_models;
//! let models = procedural_models(1).unwrap();
//! assert_eq!(models.len(), 8);
//! assert_eq!(models.iter().filter(|m| m.is_symmetric()).count(), 2);
//! assert!(models.iter().all(|m| m.info.diameter > 50.0 && m.info.diameter < 260.0));
//! ```

use std::collections::BTreeMap;
use std::path::Path;

use bipose_data::bop::json::ModelInfoJson;
use bipose_data::error::{read_text, DataError};
use bipose_data::mesh::obj::{read_obj_report, Untextured};
use bipose_data::mesh::{load_mesh, Mesh};
use rayon::prelude::*;

use crate::config::{ModelSource, SynthConfig};
use crate::error::SynthError;
use crate::model_info::{model_info_mm, Symmetry};
use crate::procedural::procedural_objects;

/// One object of the set.
#[derive(Debug, Clone)]
pub struct SynthModel {
    /// BOP object id.
    pub obj_id: u32,
    /// A name (procedural name or file stem).
    pub name: String,
    /// The mesh, metres, model frame.
    pub mesh: Mesh,
    /// Its `models_info.json` entry (mm).
    pub info: ModelInfoJson,
    /// Why a mesh that could carry a texture renders without one (`None`: textured, or a
    /// format without textures).
    pub untextured: Option<String>,
}

impl SynthModel {
    /// Diameter in metres.
    pub fn diameter_m(&self) -> f64 {
        self.info.diameter / 1000.0
    }

    /// Lowest model-frame z of the bounding box, metres.
    pub fn min_z_m(&self) -> f64 {
        self.info.min_z / 1000.0
    }

    /// Whether `models_info` lists a symmetry.
    pub fn is_symmetric(&self) -> bool {
        self.info
            .symmetries_discrete
            .as_ref()
            .is_some_and(|s| !s.is_empty())
            || self
                .info
                .symmetries_continuous
                .as_ref()
                .is_some_and(|s| !s.is_empty())
    }
}

fn build(
    obj_id: u32,
    name: String,
    mesh: Mesh,
    symmetry: &Symmetry,
) -> Result<SynthModel, SynthError> {
    if mesh.faces.is_empty() {
        return Err(SynthError::Model {
            what: format!("{obj_id} ({name})"),
            detail: "mesh has no faces".into(),
        });
    }
    let info = model_info_mm(&mesh, symmetry).ok_or_else(|| SynthError::Model {
        what: format!("{obj_id} ({name})"),
        detail: "mesh has no vertices".into(),
    })?;
    Ok(SynthModel {
        obj_id,
        name,
        mesh,
        info,
        untextured: None,
    })
}

/// The eight procedural objects at tessellation `detail`.
pub fn procedural_models(detail: usize) -> Result<Vec<SynthModel>, SynthError> {
    procedural_objects(detail)
        .into_iter()
        .map(|o| build(o.obj_id, o.name.to_string(), o.mesh, &o.symmetry))
        .collect()
}

/// Parses `obj_000012.ply` into 12.
fn obj_id_of(name: &str) -> Option<u32> {
    let stem = name.strip_prefix("obj_")?.strip_suffix(".ply")?;
    if stem.is_empty() || !stem.bytes().all(|b| b.is_ascii_digit()) {
        return None;
    }
    stem.parse().ok()
}

/// The classes of a YCB-Video `models/` folder: `(1-based id, class name, textured.obj)`.
///
/// The ids follow `classes.txt` beside the folder (`<root>/classes.txt`, line k = class k),
/// or the sorted class folder names when there is none. A class listed in `classes.txt`
/// without its folder or its `textured.obj` is an error naming the class.
pub fn ycb_classes(dir: &Path) -> Result<Vec<(u32, String, std::path::PathBuf)>, SynthError> {
    let classes_txt = dir.parent().map(|p| p.join("classes.txt"));
    let names: Vec<String> = match classes_txt.filter(|p| p.is_file()) {
        Some(p) => read_text(&p, "classes.txt")?
            .lines()
            .map(|l| l.trim().to_string())
            .filter(|l| !l.is_empty())
            .collect(),
        None => {
            let mut v = Vec::new();
            for e in std::fs::read_dir(dir).map_err(|e| SynthError::io(dir, "list", e))? {
                let e = e.map_err(|err| SynthError::io(dir, "list", err))?;
                if e.path().join("textured.obj").is_file() {
                    v.push(e.file_name().to_string_lossy().into_owned());
                }
            }
            v.sort();
            v
        }
    };
    let mut out = Vec::with_capacity(names.len());
    for (k, name) in names.into_iter().enumerate() {
        let obj = dir.join(&name).join("textured.obj");
        if !obj.is_file() {
            return Err(SynthError::Model {
                what: format!("{} ({name})", k + 1),
                detail: format!(
                    "class `{name}` is listed in classes.txt but {} does not exist",
                    obj.display()
                ),
            });
        }
        out.push((k as u32 + 1, name, obj));
    }
    Ok(out)
}

/// Whether `dir` is a YCB-Video `models/` folder (class folders with `textured.obj`, no BOP
/// `obj_NNNNNN.ply`).
pub fn is_ycb_models_dir(dir: &Path) -> bool {
    let Ok(entries) = std::fs::read_dir(dir) else {
        return false;
    };
    let mut ycb = false;
    for e in entries.flatten() {
        let name = e.file_name().to_string_lossy().into_owned();
        if obj_id_of(&name).is_some() {
            return false;
        }
        ycb |= e.path().join("textured.obj").is_file();
    }
    ycb
}

/// Loads the YCB-Video textured meshes of `dir` (metres, the YCB-V model frame), sorted by
/// class id: all when `only` is empty, else the listed ids. The symmetric classes
/// (`symmetric`, e.g. PoseCNN's five) get the symmetry fitted to their mesh
/// ([`crate::symmetry_fit::fit_symmetry`]). A mesh without texture renders with its vertex
/// colours or a flat grey: [`SynthModel::untextured`] says why.
pub fn load_ycb_models_dir(
    dir: &Path,
    only: &[u32],
    symmetric: &[u32],
) -> Result<Vec<SynthModel>, SynthError> {
    let classes = ycb_classes(dir)?;
    if classes.is_empty() {
        return Err(SynthError::Model {
            what: dir.display().to_string(),
            detail: "no class folder with a textured.obj".into(),
        });
    }
    let picked: Vec<_> = classes
        .into_iter()
        .filter(|(id, _, _)| only.is_empty() || only.contains(id))
        .collect();
    picked
        .into_par_iter()
        .map(|(id, name, path)| {
            let (mesh, why) = read_obj_report(&path)?;
            let mut mesh = mesh;
            bipose_data::mesh::normalise_normals(&mut mesh);
            let d = mesh.diameter();
            if !(d > 0.005 && d < 3.0) {
                return Err(SynthError::Model {
                    what: format!("{id} ({name})"),
                    detail: format!(
                        "{}: diameter {d:.4} (file units); YCB-Video meshes are in metres",
                        path.display()
                    ),
                });
            }
            let sym = if symmetric.contains(&id) {
                crate::symmetry_fit::fit_symmetry(&mesh).symmetry
            } else {
                Symmetry::None
            };
            let mut model = build(id, name, mesh, &sym)?;
            model.untextured = why.map(|w| match w {
                Untextured::NoTexture => "no diffuse texture (map_Kd) in its material".to_string(),
                Untextured::NoTexcoords => {
                    "no texture coordinate (vt) on some vertices".to_string()
                }
            });
            Ok(model)
        })
        .collect()
}

/// Loads the `obj_NNNNNN.ply` files of a BOP `models/` folder (mm), sorted by
/// id: all of them when `only` is empty, else those whose id is listed.
pub fn load_models_dir(dir: &Path, only: &[u32]) -> Result<Vec<SynthModel>, SynthError> {
    let entries = std::fs::read_dir(dir).map_err(|e| SynthError::io(dir, "list", e))?;
    let mut files = Vec::new();
    for e in entries {
        let e = e.map_err(|err| SynthError::io(dir, "list", err))?;
        let name = e.file_name().to_string_lossy().into_owned();
        if let Some(id) = obj_id_of(&name).filter(|id| only.is_empty() || only.contains(id)) {
            files.push((id, e.path()));
        }
    }
    files.sort();
    if files.is_empty() {
        return Err(SynthError::Model {
            what: dir.display().to_string(),
            detail: format!("no obj_NNNNNN.ply file (id filter {only:?})"),
        });
    }
    let info_path = dir.join("models_info.json");
    let existing: BTreeMap<String, ModelInfoJson> = if info_path.exists() {
        let text = read_text(&info_path, "models_info.json")?;
        serde_json::from_str(&text).map_err(|source| DataError::Json {
            path: info_path.clone(),
            source,
        })?
    } else {
        BTreeMap::new()
    };
    let mut out = Vec::with_capacity(files.len());
    for (id, path) in files {
        let mesh = load_mesh(&path, 0.001)?;
        let name = path
            .file_stem()
            .map(|s| s.to_string_lossy().into_owned())
            .unwrap_or_default();
        let mut model = build(id, name, mesh, &Symmetry::None)?;
        if let Some(src) = existing.get(&id.to_string()) {
            model.info.symmetries_discrete = src.symmetries_discrete.clone();
            model.info.symmetries_continuous = src.symmetries_continuous.clone();
        }
        out.push(model);
    }
    Ok(out)
}

/// The object set of `cfg` (restricted to `cfg.obj_ids` when non-empty).
pub fn load_models(cfg: &SynthConfig) -> Result<Vec<SynthModel>, SynthError> {
    let all = match &cfg.models {
        ModelSource::Procedural => procedural_models(cfg.procedural_detail)?,
        ModelSource::Dir(dir) if is_ycb_models_dir(dir) => {
            load_ycb_models_dir(dir, &cfg.obj_ids, &cfg.ycb_symmetric.ids())?
        }
        ModelSource::Dir(dir) => load_models_dir(dir, &cfg.obj_ids)?,
    };
    if cfg.obj_ids.is_empty() {
        return Ok(all);
    }
    for id in &cfg.obj_ids {
        if !all.iter().any(|m| m.obj_id == *id) {
            let have: Vec<u32> = all.iter().map(|m| m.obj_id).collect();
            return Err(SynthError::config(
                "obj_ids",
                format!("ids among {have:?}"),
                id.to_string(),
            ));
        }
    }
    Ok(all
        .into_iter()
        .filter(|m| cfg.obj_ids.contains(&m.obj_id))
        .collect())
}
