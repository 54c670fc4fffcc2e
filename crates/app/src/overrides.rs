//! `--set key.path=value` overrides of JSON configs: deep merge, key-path assignment, and a
//! config file's `"extends": "base.json"` (the base's values with the file's own merged over them).

use crate::error::{AppError, AppResult};
use serde_json::Value;
use std::path::{Path, PathBuf};

/// The longest chain of `extends` a config file may have.
pub const MAX_EXTENDS: usize = 8;

/// Deep-merges `patch` into `base` (objects merged key by key, everything else replaced). An
/// object whose `kind` tag differs from the base's (a tagged enum such as the temperature
/// `{"kind": "learnable", "init": 1.0}`) replaces the base object whole.
pub fn merge_json(base: &mut Value, patch: &Value) {
    match (base, patch) {
        (Value::Object(b), Value::Object(p))
            if p.get("kind").is_some_and(|k| b.get("kind") != Some(k)) =>
        {
            *b = p.clone();
        }
        (Value::Object(b), Value::Object(p)) => {
            for (k, v) in p {
                match b.get_mut(k) {
                    Some(slot) => merge_json(slot, v),
                    None => {
                        b.insert(k.clone(), v.clone());
                    }
                }
            }
        }
        (b, p) => *b = p.clone(),
    }
}

/// Applies one `key.path=value` assignment (the value parsed as JSON, else taken as a string).
pub fn apply_set(root: &mut Value, assignment: &str) -> AppResult<()> {
    let (key, raw) = assignment.split_once('=').ok_or_else(|| AppError::Config {
        key: assignment.into(),
        detail: "--set expects key=value".into(),
    })?;
    let mut path: Vec<&str> = key.trim().split('.').filter(|s| !s.is_empty()).collect();
    if path.is_empty() {
        return Err(AppError::Config {
            key: assignment.into(),
            detail: "empty key".into(),
        });
    }
    if path[0] == "model" && path.len() > 1 && path[1] != "preset" && path[1] != "overrides" {
        path.insert(1, "overrides");
    }
    let value: Value =
        serde_json::from_str(raw.trim()).unwrap_or_else(|_| Value::String(raw.trim().to_string()));
    let mut cur = root;
    for (i, seg) in path.iter().enumerate() {
        let obj = match cur {
            Value::Object(o) => o,
            other => {
                return Err(AppError::Config {
                    key: key.into(),
                    detail: format!("`{}` is not an object ({other})", path[..i].join(".")),
                });
            }
        };
        if i + 1 == path.len() {
            obj.insert(seg.to_string(), value);
            return Ok(());
        }
        cur = obj
            .entry(seg.to_string())
            .or_insert_with(|| Value::Object(Default::default()));
    }
    Ok(())
}

/// Resolves the `extends` key of a config read from `path`: the named file (relative to
/// `path`'s folder, itself resolved the same way) is the base, and `v`, without the key, is
/// deep-merged over it ([`merge_json`]: objects key by key, arrays and other values replaced).
/// A value without `extends` comes back unchanged. Errors name the file: a base that cannot be
/// read or parsed, an `extends` that is not a string, a cycle, a chain longer than
/// [`MAX_EXTENDS`].
pub fn resolve_extends(v: Value, path: &Path) -> AppResult<Value> {
    resolve_chain(v, path, &mut Vec::new())
}

/// Parses config `text` read from `path` and resolves its `extends` ([`resolve_extends`]); a
/// parse error names `path`.
pub fn parse_config(text: &str, path: &Path) -> AppResult<Value> {
    let v: Value = serde_json::from_str(text).map_err(|e| AppError::Json {
        path: path.to_path_buf(),
        detail: e.to_string(),
    })?;
    resolve_extends(v, path)
}

fn resolve_chain(mut v: Value, path: &Path, chain: &mut Vec<PathBuf>) -> AppResult<Value> {
    let bad = |detail: String| AppError::Json {
        path: path.to_path_buf(),
        detail,
    };
    let Some(ext) = v.as_object_mut().and_then(|o| o.remove("extends")) else {
        return Ok(v);
    };
    let rel = ext.as_str().ok_or_else(|| {
        bad(format!(
            "`extends` must be a file name (a string), got {ext}"
        ))
    })?;
    let base_path = path.parent().unwrap_or(Path::new("")).join(rel);
    if chain.is_empty() {
        chain.push(path.canonicalize().unwrap_or_else(|_| path.to_path_buf()));
    }
    let key = base_path
        .canonicalize()
        .map_err(crate::run_dir::io_err(&base_path))?;
    if chain.contains(&key) {
        let names: Vec<String> = chain
            .iter()
            .chain([&key])
            .map(|p| p.display().to_string())
            .collect();
        return Err(bad(format!(
            "`extends` forms a cycle: {}",
            names.join(" → ")
        )));
    }
    if chain.len() > MAX_EXTENDS {
        return Err(bad(format!("more than {MAX_EXTENDS} `extends` in a row")));
    }
    chain.push(key);
    let base: Value = crate::run_dir::read_json(&base_path)?;
    let mut base = resolve_chain(base, &base_path, chain)?;
    merge_json(&mut base, &v);
    Ok(base)
}
