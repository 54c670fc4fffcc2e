//! `--set key.path=value` overrides of JSON configs: deep merge and key-path assignment.

use crate::error::{AppError, AppResult};
use serde_json::Value;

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
