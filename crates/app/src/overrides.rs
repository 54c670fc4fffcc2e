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

/// Applies the `--set` assignments `sets` to the config value `v` and parses the result with
/// `parse`. When that fails but `v` alone parses, the error blames the first assignment after
/// which parsing fails: [`AppError::Set`] names the assignment and says what is wrong with it
/// (an unknown key, with the keys accepted there, or the parser's message, which lists the
/// accepted values of an enum), instead of reporting an error in the config file. Range errors
/// that already name their key ([`AppError::Config`]) come back unchanged.
pub fn parse_with_sets<T>(
    v: Value,
    sets: &[String],
    parse: impl Fn(Value) -> AppResult<T>,
) -> AppResult<T> {
    let mut all = v.clone();
    for s in sets {
        apply_set(&mut all, s)?;
    }
    let err = match parse(all) {
        Ok(t) => return Ok(t),
        Err(e) => e,
    };
    if sets.is_empty() || parse(v.clone()).is_err() {
        return Err(err);
    }
    let mut cur = v;
    for s in sets {
        apply_set(&mut cur, s)?;
        if let Err(e) = parse(cur.clone()) {
            return Err(blame_set(s, e));
        }
    }
    Err(err)
}

/// The error of a config that fails to parse once `assignment` is applied, as an error of that
/// `--set`.
pub fn blame_set(assignment: &str, e: AppError) -> AppError {
    let key = assignment.split('=').next().unwrap_or_default().trim();
    let detail = match e {
        AppError::Json { detail, .. } => detail,
        AppError::Config { key: k, detail } if k == "model.overrides" => detail
            .trim_start_matches("config model.overrides: ")
            .to_string(),
        AppError::Config { key: k, detail }
            if detail == "unknown key" && key.starts_with(k.as_str()) =>
        {
            format!("unknown key `{k}`")
        }
        other => return other,
    };
    AppError::Set {
        assignment: assignment.trim().to_string(),
        detail: set_detail(key, &detail),
    }
}

/// A parser's message about `--set key=…`, without the position in the internal JSON and with
/// serde's "unknown field `f`" said as the unknown key of the command line.
fn set_detail(key: &str, detail: &str) -> String {
    let mut d = detail.trim().to_string();
    if let Some(i) = d.rfind(" at line ") {
        let tail = &d[i + " at line ".len()..];
        if tail
            .split(" column ")
            .all(|n| !n.is_empty() && n.chars().all(|c| c.is_ascii_digit()))
        {
            d.truncate(i);
        }
    }
    if let Some(rest) = d.strip_prefix("unknown field `") {
        if let Some((field, rest)) = rest.split_once('`') {
            let segs: Vec<&str> = key.split('.').collect();
            let upto = segs
                .iter()
                .position(|s| *s == field)
                .map_or(key.to_string(), |i| segs[..=i].join("."));
            return format!("unknown key `{upto}`{rest}");
        }
    }
    d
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

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;

    #[derive(Debug, serde::Deserialize)]
    #[serde(deny_unknown_fields)]
    #[allow(dead_code)]
    struct Inner {
        mode: Mode,
        n: usize,
    }

    #[derive(Debug, serde::Deserialize)]
    #[serde(rename_all = "snake_case")]
    enum Mode {
        Centroid,
        Seeded,
    }

    #[derive(Debug, serde::Deserialize)]
    #[serde(deny_unknown_fields)]
    #[allow(dead_code)]
    struct Outer {
        inner: Inner,
    }

    fn parse(v: Value) -> AppResult<Outer> {
        serde_json::from_value(v).map_err(|e| AppError::Json {
            path: "cfg.json".into(),
            detail: e.to_string(),
        })
    }

    fn err(sets: &[&str]) -> String {
        let v = serde_json::json!({"inner": {"mode": "seeded", "n": 3}});
        let sets: Vec<String> = sets.iter().map(|s| s.to_string()).collect();
        parse_with_sets(v, &sets, parse).unwrap_err().to_string()
    }

    #[test]
    fn a_bad_set_is_blamed_with_its_key_and_the_accepted_values() {
        assert_eq!(
            err(&["inner.n=4", "inner.mode=centriod"]),
            "--set inner.mode=centriod: unknown variant `centriod`, expected `centroid` or `seeded`"
        );
        assert_eq!(
            err(&["inner.nn=4"]),
            "--set inner.nn=4: unknown key `inner.nn`, expected `mode` or `n`"
        );
        assert_eq!(
            err(&["inner.n=abc"]),
            "--set inner.n=abc: invalid type: string \"abc\", expected usize"
        );
        // An error of the file itself stays the file's.
        let bad = serde_json::json!({"inner": {"mode": "seeded", "n": 3, "x": 1}});
        let e = parse_with_sets(bad, &["inner.n=4".to_string()], parse).unwrap_err();
        assert!(
            e.to_string().starts_with("cfg.json: unknown field `x`"),
            "{e}"
        );
        let ok = serde_json::json!({"inner": {"mode": "seeded", "n": 3}});
        let o = parse_with_sets(ok, &["inner.mode=centroid".to_string()], parse).unwrap();
        assert!(matches!(o.inner.mode, Mode::Centroid));
    }

    #[test]
    fn set_detail_drops_the_position_in_the_internal_json() {
        assert_eq!(
            set_detail(
                "model.foo",
                "unknown field `foo`, expected `a` at line 1 column 455"
            ),
            "unknown key `model.foo`, expected `a`"
        );
        assert_eq!(
            set_detail("a.b.c", "unknown field `b`, expected `x`"),
            "unknown key `a.b`, expected `x`"
        );
        assert_eq!(set_detail("k", "at line 3 is fine"), "at line 3 is fine");
    }
}
