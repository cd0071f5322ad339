//! JSON between binaries goes through derived types (DEVELOPERS.md): no
//! value built with `json!` crosses a process boundary, and no code outside
//! tests digs into a `serde_json::Value` by string key. A source scan of
//! every crate's `src/` up to its `#[cfg(test)]` module, with the sites
//! still to be typed listed here: the list may only shrink.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

/// `json!` sites still to be typed (issue 33: synth's outputs), per file.
const JSON_MACRO_LEFT: [(&str, usize); 7] = [
    ("synth/src/curves.rs", 2),
    ("synth/src/loop_cli.rs", 1),
    ("synth/src/main.rs", 6),
    ("synth/src/map.rs", 2),
    ("synth/src/robust_cli.rs", 1),
    ("synth/src/robustness.rs", 2),
    ("synth/src/uncertain_cli.rs", 2),
];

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
fn no_json_macro_value_crosses_a_process_boundary_but_the_listed_ones() {
    let mut found = BTreeMap::new();
    for name in sources() {
        let count = code(&name).matches("json!").count();
        if count > 0 {
            found.insert(name, count);
        }
    }
    let left: BTreeMap<String, usize> = JSON_MACRO_LEFT
        .iter()
        .map(|(name, n)| (name.to_string(), *n))
        .collect();
    assert_eq!(
        found, left,
        "json! outside tests: type the new ones (a derived struct), and shrink \
         JSON_MACRO_LEFT when one goes"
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
    assert!(sources().contains(&"recorder/src/verify.rs".to_string()));
    assert!(code("recorder/src/verify.rs").contains("pub struct VerifyOutput"));
}
