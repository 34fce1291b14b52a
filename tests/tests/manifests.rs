//! The workspace's manifests against its sources: no crate lists a dependency its code
//! never names, and no workspace dependency is declared that no crate uses. (A listed but
//! unused dependency costs every fresh clone its build time and can change the feature
//! set of the ones that are used.)

use std::path::{Path, PathBuf};

use lashless_tests::root;

/// Every `.rs` file below `dir`.
fn sources(dir: &Path, out: &mut Vec<PathBuf>) {
    let Ok(entries) = std::fs::read_dir(dir) else { return };
    for entry in entries.flatten() {
        let path = entry.path();
        if path.is_dir() {
            sources(&path, out);
        } else if path.extension().is_some_and(|e| e == "rs") {
            out.push(path);
        }
    }
}

/// Whether `code` names the crate `name` (as a path, an import or a macro).
fn names(code: &str, name: &str) -> bool {
    let ident = name.replace('-', "_");
    [
        format!("{ident}::"),
        format!("use {ident}"),
        format!("{ident}!"),
        format!("extern crate {ident}"),
    ]
    .iter()
    .any(|p| {
        code.match_indices(p.as_str()).any(|(i, _)| {
            // Not the tail of a longer identifier (`my_serde::`).
            !code[..i].chars().next_back().is_some_and(|c| c.is_alphanumeric() || c == '_')
        })
    })
}

fn table(doc: &toml::Table, key: &str) -> Vec<String> {
    doc.get(key).and_then(|v| v.as_table()).map(|t| t.keys().cloned().collect()).unwrap_or_default()
}

#[test]
fn every_dependency_a_manifest_lists_is_named_by_its_code() {
    let root = root();
    let workspace: toml::Table =
        std::fs::read_to_string(root.join("Cargo.toml")).unwrap().parse().unwrap();
    let members: Vec<String> = workspace["workspace"]["members"]
        .as_array()
        .unwrap()
        .iter()
        .map(|m| m.as_str().unwrap().to_string())
        .collect();
    let mut unused = Vec::new();
    let mut used_anywhere = std::collections::BTreeSet::new();
    for member in &members {
        let dir = root.join(member);
        let manifest: toml::Table =
            std::fs::read_to_string(dir.join("Cargo.toml")).unwrap().parse().unwrap();
        let mut files = Vec::new();
        for sub in ["src", "tests", "benches", "examples"] {
            sources(&dir.join(sub), &mut files);
        }
        let code: String = files
            .iter()
            .map(|f| std::fs::read_to_string(f).unwrap())
            .collect::<Vec<_>>()
            .join("\n");
        for key in ["dependencies", "dev-dependencies"] {
            for dep in table(&manifest, key) {
                used_anywhere.insert(dep.clone());
                if !names(&code, &dep) {
                    unused.push(format!("{member}: [{key}] {dep}"));
                }
            }
        }
    }
    for dep in table(workspace["workspace"].as_table().unwrap(), "dependencies") {
        if !used_anywhere.contains(&dep) {
            unused.push(format!("Cargo.toml: [workspace.dependencies] {dep} (no member uses it)"));
        }
    }
    assert!(unused.is_empty(), "dependencies no code names:\n{}", unused.join("\n"));
}

#[test]
fn the_check_sees_a_crate_named_only_as_a_path_or_a_macro() {
    assert!(names("let v = serde_json::json!({});", "serde_json"));
    assert!(names("x = vec![];\n    tracing::info!(\"a\")", "tracing"));
    assert!(names("use clap::Parser;", "clap"));
    assert!(names("#[derive(thiserror::Error)]", "thiserror"));
    assert!(!names("let v = my_serde::x();", "serde"));
    assert!(!names("// nothing here", "anyhow"));
}
