//! The project's documents match the code: the README's crate table lists every crate with
//! exactly the `bipose-*` dependencies of its `Cargo.toml`, and every relative link in the
//! Markdown files of the repository points at a file or folder that exists.

use std::collections::BTreeSet;
use std::path::{Path, PathBuf};

fn repo() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("..")
}

/// The `bipose-*` crates a manifest's `[dependencies]` names (not dev-dependencies).
fn manifest_deps(manifest: &Path) -> BTreeSet<String> {
    let text = std::fs::read_to_string(manifest).expect("manifest");
    let mut out = BTreeSet::new();
    let mut in_deps = false;
    for line in text.lines() {
        let l = line.trim();
        if l.starts_with('[') {
            in_deps = l == "[dependencies]";
            continue;
        }
        if in_deps {
            if let Some(rest) = l.strip_prefix("bipose-") {
                let name: String = rest
                    .chars()
                    .take_while(|c| c.is_ascii_alphanumeric())
                    .collect();
                out.insert(name);
            }
        }
    }
    out
}

#[test]
fn the_readme_crate_table_matches_the_manifests() {
    let readme = std::fs::read_to_string(repo().join("README.md")).expect("README");
    let mut rows = 0;
    for line in readme.lines() {
        let Some(rest) = line.strip_prefix("| `") else {
            continue;
        };
        let Some((path, _)) = rest.split_once('`') else {
            continue;
        };
        let manifest = repo().join(path.trim_end_matches('/')).join("Cargo.toml");
        if !manifest.is_file() {
            continue;
        }
        let cells: Vec<&str> = line.split('|').map(str::trim).collect();
        let listed: BTreeSet<String> = cells[cells.len() - 2]
            .split(',')
            .map(|s| s.trim().to_string())
            .filter(|s| !s.is_empty() && s != "–")
            .collect();
        assert_eq!(listed, manifest_deps(&manifest), "README row for {path}");
        rows += 1;
    }
    // Every workspace member has a row.
    let ws = std::fs::read_to_string(repo().join("Cargo.toml")).expect("workspace");
    let members: Vec<&str> = ws
        .lines()
        .map(str::trim)
        .filter(|l| l.starts_with('"') && l.ends_with("\","))
        .map(|l| l.trim_matches(|c| c == '"' || c == ','))
        .collect();
    for m in &members {
        assert!(
            readme.contains(&format!("| `{m}")),
            "README lacks a row for {m}"
        );
    }
    assert!(rows > members.len(), "{rows} rows checked");
}

fn markdown_files(dir: &Path, out: &mut Vec<PathBuf>) {
    let Ok(entries) = std::fs::read_dir(dir) else {
        return;
    };
    for e in entries.flatten() {
        let p = e.path();
        let name = e.file_name().to_string_lossy().into_owned();
        if name.starts_with('.')
            || ["target", "runs", "out", "corpus", "artifacts"].contains(&name.as_str())
        {
            continue;
        }
        if p.is_dir() {
            markdown_files(&p, out);
        } else if name.ends_with(".md") {
            out.push(p);
        }
    }
}

#[test]
fn every_relative_link_in_the_docs_resolves() {
    let mut files = Vec::new();
    markdown_files(&repo(), &mut files);
    assert!(files.len() >= 5, "{} markdown files", files.len());
    let mut bad = Vec::new();
    for f in &files {
        let text = std::fs::read_to_string(f).expect("markdown");
        for (i, _) in text.match_indices("](") {
            let rest = &text[i + 2..];
            let Some(end) = rest.find(')') else { continue };
            let target = rest[..end].split('#').next().unwrap_or_default().trim();
            if target.is_empty()
                || target.contains("://")
                || target.starts_with("mailto:")
                || target.contains(' ')
            {
                continue;
            }
            let p = f.parent().expect("parent").join(target);
            if !p.exists() {
                bad.push(format!(
                    "{}: {target}",
                    f.strip_prefix(repo()).unwrap_or(f).display()
                ));
            }
        }
    }
    assert!(
        bad.is_empty(),
        "links that do not resolve:\n{}",
        bad.join("\n")
    );
}
