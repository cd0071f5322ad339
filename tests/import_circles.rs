//! No two files of one crate import each other, directly or round a
//! longer circle (outside their tests): a leaf module holds what two files
//! both need. A scan of each crate's `src/`: a file's module path from its
//! name, its references from `crate::a::b`, `crate::{a::X, b::Y}` and
//! `super::x` in its code, the circles as strongly connected components
//! (petgraph's Tarjan).

use petgraph::algo::tarjan_scc;
use petgraph::graph::DiGraph;
use regex::Regex;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

/// A module path within its crate (`["format", "read"]`), and its file.
type Modules = BTreeMap<Vec<String>, Source>;

struct Source {
    path: String,
    text: String,
}

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("..")
}

/// Each crate's modules: every `.rs` under its `src/` but `src/bin/`.
fn crates() -> BTreeMap<String, Modules> {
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
    let mut crates = BTreeMap::new();
    for entry in std::fs::read_dir(root()).unwrap().flatten() {
        let src = entry.path().join("src");
        if !entry.path().join("Cargo.toml").exists() || !src.is_dir() {
            continue;
        }
        let mut files = Vec::new();
        walk(&src, &mut files);
        let modules: Modules = (files.iter())
            .filter_map(|file| {
                let module = module_path(file.strip_prefix(&src).unwrap())?;
                let path = file.strip_prefix(root()).unwrap().display().to_string();
                let text = std::fs::read_to_string(file).unwrap();
                Some((module, Source { path, text }))
            })
            .collect();
        crates.insert(entry.file_name().to_string_lossy().into_owned(), modules);
    }
    crates
}

/// `format/read.rs` -> `["format", "read"]`; `lib.rs`, `main.rs` and
/// `mod.rs` name their directory's module; `bin/` holds other crates' roots.
fn module_path(relative: &Path) -> Option<Vec<String>> {
    let mut parts: Vec<String> = (relative.with_extension("").iter())
        .map(|p| p.to_string_lossy().into_owned())
        .collect();
    if parts.first().is_some_and(|p| p == "bin") {
        return None;
    }
    if parts
        .last()
        .is_some_and(|p| ["lib", "main", "mod"].contains(&p.as_str()))
    {
        parts.pop();
    }
    Some(parts)
}

/// The code of a file without comments and without its `#[cfg(test)]` items.
fn code(text: &str) -> String {
    let mut out = String::new();
    let (mut skipping, mut opened, mut depth) = (false, false, 0i64);
    for line in text.lines() {
        let line = line.split("//").next().unwrap_or("");
        if line.trim().starts_with("#[cfg(test)]") {
            (skipping, opened, depth) = (true, false, 0);
            continue;
        }
        if skipping {
            depth += line.matches('{').count() as i64 - line.matches('}').count() as i64;
            opened |= line.contains('{');
            skipping = !(opened && depth <= 0);
            continue;
        }
        out.push_str(line);
        out.push('\n');
    }
    out
}

/// The module paths a file's code names, as written (not yet resolved).
fn references(module: &[String], code: &str) -> Vec<Vec<String>> {
    let path = r"((?:::[A-Za-z_][A-Za-z0-9_]*)+)";
    let split = |s: &str| -> Vec<String> {
        s.split("::")
            .filter(|p| !p.is_empty())
            .map(String::from)
            .collect()
    };
    let mut found: Vec<Vec<String>> = Vec::new();
    for c in Regex::new(&format!(r"\bcrate{path}"))
        .unwrap()
        .captures_iter(code)
    {
        found.push(split(&c[1]));
    }
    let parent = &module[..module.len().saturating_sub(1)];
    for c in Regex::new(&format!(r"\bsuper{path}"))
        .unwrap()
        .captures_iter(code)
    {
        found.push(parent.iter().cloned().chain(split(&c[1])).collect());
    }
    let group = Regex::new(r"\bcrate::\{([^}]*)\}").unwrap();
    let word = Regex::new(r"^[A-Za-z_]\w*$").unwrap();
    for c in group.captures_iter(code) {
        for item in c[1].split(',') {
            let parts: Vec<String> = (item.trim().split("::"))
                .filter(|p| word.is_match(p))
                .map(String::from)
                .collect();
            found.push(parts);
        }
    }
    found
}

/// The longest prefix of `reference` that is a module of the crate.
fn resolve<'a>(modules: &'a Modules, reference: &[String]) -> Option<&'a Vec<String>> {
    (1..=reference.len())
        .rev()
        .find_map(|k| modules.get_key_value(&reference[..k]).map(|(m, _)| m))
}

/// Each circle of files that import one another, its files sorted.
fn circles(modules: &Modules) -> Vec<Vec<String>> {
    let mut graph = DiGraph::<&Vec<String>, ()>::new();
    let nodes: BTreeMap<&Vec<String>, _> =
        (modules.keys()).map(|m| (m, graph.add_node(m))).collect();
    for (module, source) in modules {
        for reference in references(module, &code(&source.text)) {
            match resolve(modules, &reference) {
                Some(target) if target != module && !target.is_empty() => {
                    graph.update_edge(nodes[module], nodes[target], ());
                }
                _ => {}
            }
        }
    }
    let mut found: Vec<Vec<String>> = (tarjan_scc(&graph).into_iter())
        .filter(|component| component.len() > 1)
        .map(|component| {
            let mut files: Vec<String> = (component.iter())
                .map(|&n| modules[graph[n]].path.clone())
                .collect();
            files.sort();
            files
        })
        .collect();
    found.sort();
    found
}

#[test]
fn no_files_of_a_crate_import_each_other_in_a_circle() {
    let found: Vec<String> = (crates().values())
        .flat_map(circles)
        .map(|circle| circle.join(" <-> "))
        .collect();
    assert!(
        found.is_empty(),
        "{} import circles (a leaf module for what both need, or the type in the module that owns its data):\n{}",
        found.len(),
        found.join("\n")
    );
}

#[test]
fn the_scan_finds_a_circle_through_crate_super_and_a_group_but_not_through_tests() {
    let module = |path: &str, text: &str| {
        let name = module_path(Path::new(path)).unwrap();
        let source = Source {
            path: path.into(),
            text: text.into(),
        };
        (name, source)
    };
    let circle: Modules = [
        module("lib.rs", "pub mod a;\npub mod b;\npub mod c;\npub mod d;"),
        module("a.rs", "use crate::{b::Left, d};"),
        module("b.rs", "use super::c::Right;"),
        module("c.rs", "pub fn f() -> crate::a::Thing { todo!() }"),
        module(
            "d.rs",
            "// crate::a::Thing in a comment\n#[cfg(test)]\nmod tests {\n    use crate::a::X;\n}",
        ),
    ]
    .into_iter()
    .collect();
    assert_eq!(circles(&circle), vec![vec!["a.rs", "b.rs", "c.rs"]]);
    let mut broken = circle;
    broken.insert(vec!["c".into()], module("c.rs", "pub fn f() {}").1);
    assert!(circles(&broken).is_empty());
}
