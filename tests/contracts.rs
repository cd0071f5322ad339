//! JSON between binaries goes through derived types (DEVELOPERS.md): no
//! value built with `json!` crosses a process boundary, and no code outside
//! tests digs into a `serde_json::Value` by string key. A source scan of
//! every crate's `src/` up to its `#[cfg(test)]` module.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("..")
}

/// Every `.rs` file under each crate's `src/`, relative to the root.
fn sources() -> Vec<String> {
    fn walk(dir: &Path, out: &mut Vec<PathBuf>) {
        for entry in std::fs::read_dir(dir).unwrap().flatten() {
            let path = entry.path();
            if path.is_dir() {
                walk(&path, out);
            } else if path.extension().is_some_and(|e| e == "rs") {
                out.push(path);
            }
        }
    }
    let mut files = Vec::new();
    for entry in std::fs::read_dir(root()).unwrap().flatten() {
        let src = entry.path().join("src");
        if entry.path().join("Cargo.toml").exists() && src.is_dir() {
            walk(&src, &mut files);
        }
    }
    let mut names: Vec<String> = files
        .iter()
        .map(|p| p.strip_prefix(root()).unwrap().display().to_string())
        .collect();
    names.sort();
    names
}

/// The file's code before its test module.
fn code(name: &str) -> String {
    let text = std::fs::read_to_string(root().join(name)).unwrap();
    match text.find("#[cfg(test)]") {
        Some(at) => text[..at].to_string(),
        None => text,
    }
}

/// `x["key"]`: a string key right after an expression (not an array).
fn string_indexing(code: &str) -> Vec<String> {
    let bytes = code.as_bytes();
    let mut found = Vec::new();
    for (at, _) in code.match_indices("[\"") {
        let before = at.checked_sub(1).map(|i| bytes[i]);
        let after_expression =
            before.is_some_and(|b| b.is_ascii_alphanumeric() || b"_)]".contains(&b));
        if after_expression {
            let line = code[..at].lines().count();
            found.push(format!(
                "line {line}: {}",
                code.lines().nth(line - 1).unwrap().trim()
            ));
        }
    }
    found
}

#[test]
fn no_json_macro_value_crosses_a_process_boundary() {
    let found: BTreeMap<String, usize> = sources()
        .into_iter()
        .map(|name| {
            let count = code(&name).matches("json!").count();
            (name, count)
        })
        .filter(|(_, count)| *count > 0)
        .collect();
    assert!(
        found.is_empty(),
        "json! outside tests, per file: {found:?}; print a derived type instead"
    );
}

#[test]
fn no_code_outside_tests_indexes_json_by_string_key() {
    let mut found = Vec::new();
    for name in sources() {
        for site in string_indexing(&code(&name)) {
            found.push(format!("{name} {site}"));
        }
    }
    assert!(found.is_empty(), "string-key indexing: {found:#?}");
}

#[test]
fn the_scan_sees_what_it_looks_for() {
    assert_eq!(string_indexing("let x = json[\"runs\"][0];").len(), 1);
    assert_eq!(string_indexing("f(a)[\"k\"]").len(), 1);
    assert!(string_indexing("for n in [\"a\", \"b\"] {}").is_empty());
    assert!(string_indexing("args([\"x\"])").is_empty());
    assert!(sources().contains(&"analysis/src/verify.rs".to_string()));
    assert!(code("analysis/src/verify.rs").contains("pub struct VerifyOutput"));
    assert!(code("synth/src/outcome.rs").contains("pub struct ModelCertified"));
}

/// The crates and tools that only read recordings link no live view: the
/// WebSocket stack (Foxglove's SDK, tokio) is the recorder process's alone.
#[test]
fn the_readers_of_a_recording_link_no_websocket_stack() {
    let cargo = std::env::var("CARGO").unwrap_or_else(|_| "cargo".into());
    for reader in [
        "tandem-format",
        "tandem-analysis",
        "tandem-soak",
        "tandem-chaos",
    ] {
        let out = std::process::Command::new(&cargo)
            .args(["tree", "-p", reader, "-e", "normal", "--prefix", "none"])
            .output()
            .expect("cargo runs");
        assert!(
            out.status.success(),
            "{}",
            String::from_utf8_lossy(&out.stderr)
        );
        let tree = String::from_utf8_lossy(&out.stdout);
        for live in ["foxglove ", "tokio ", "tandem-recorder "] {
            assert!(
                !tree.lines().any(|l| l.starts_with(live)),
                "{reader} links {live}:\n{tree}"
            );
        }
        assert!(
            reader == "tandem-format" || tree.lines().any(|l| l.starts_with("tandem-format ")),
            "{reader} reads files through tandem-format:\n{tree}"
        );
    }
}
