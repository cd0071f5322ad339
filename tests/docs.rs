//! The docs stay true: every command line in README.md, DEVELOPERS.md and
//! docs/ that starts a Tandem binary or script uses only flags it accepts
//! (its own `--help`, of the subcommand named), every `cargo test`, `cargo
//! bench` and `cargo run` names a package and target that exist, every
//! relative link (and its #anchor) resolves, and `docs/cli.md` is what the
//! binaries print. `scripts/cli-reference.sh` rewrites `docs/cli.md`.

use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};
use std::process::Command;
use tandem_testkit::binaries;

const BINARIES: [&str; 9] = [
    "tandem-master",
    "tandem-slave",
    "tandem-recorder",
    "tandem-synth",
    "tandem-probe",
    "tandem-soak",
    "tandem-bridge",
    "tandem-zenoh-floor",
    "tandem-chaos",
];

/// Scripts a user runs, and whether they take flags (then `--help` lists them).
const SCRIPTS: [(&str, bool); 9] = [
    ("run.sh", true),
    ("test.sh", false),
    ("scripts/two-hosts.sh", true),
    ("scripts/setup.sh", false),
    ("scripts/disk.sh", false),
    ("scripts/hostile-cases.sh", false),
    ("scripts/cli-reference.sh", false),
    ("scripts/long-recording.sh", false),
    ("scripts/foxglove-read.sh", false),
];

/// Flags of programs that are not Tandem's but appear bare in the docs.
const OTHER_TOOLS_FLAGS: [&str; 12] = [
    "--workspace",
    "--all-targets",
    "--release",
    "--bins",
    "--example",
    "--bench",
    "--test",
    "--package",
    "--check",
    "--all",
    "--shm-size",
    "--no-fail-fast",
];

fn root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("..")
        .canonicalize()
        .unwrap()
}

/// The pages a user reads, relative to the root.
fn pages() -> Vec<PathBuf> {
    let mut pages = vec![PathBuf::from("README.md"), PathBuf::from("DEVELOPERS.md")];
    let mut docs: Vec<PathBuf> = std::fs::read_dir(root().join("docs"))
        .unwrap()
        .flatten()
        .map(|e| e.path())
        .filter(|p| p.extension().is_some_and(|x| x == "md"))
        .map(|p| p.strip_prefix(root()).unwrap().to_path_buf())
        .collect();
    docs.sort();
    pages.extend(docs);
    pages
}

fn read(page: &Path) -> String {
    std::fs::read_to_string(root().join(page)).unwrap_or_else(|e| panic!("{}: {e}", page.display()))
}

/// `--name` words in a text (help output or a command token).
fn long_flags(text: &str) -> Vec<String> {
    let bytes = text.as_bytes();
    let mut flags = Vec::new();
    let mut i = 0;
    while i + 2 < bytes.len() + 1 {
        let starts = bytes[i..].starts_with(b"--") && (i == 0 || !is_flag_char(bytes[i - 1]));
        if starts && i + 2 < bytes.len() && bytes[i + 2].is_ascii_alphanumeric() {
            let end = (i + 2..bytes.len())
                .find(|&j| !is_flag_char(bytes[j]))
                .unwrap_or(bytes.len());
            flags.push(text[i..end].trim_end_matches('-').to_string());
            i = end;
        } else {
            i += 1;
        }
    }
    flags
}

fn is_flag_char(b: u8) -> bool {
    b.is_ascii_alphanumeric() || b == b'-' || b == b'_'
}

/// What `program [sub] --help` prints, without the environment's say in
/// it (clap shows a set `SOAK_*` variable's value).
fn help(program: &Path, sub: Option<&str>) -> String {
    let mut command = Command::new(program);
    command.current_dir(root());
    command.args(sub).arg("--help");
    for (key, _) in std::env::vars() {
        if key.starts_with("SOAK_") {
            command.env_remove(key);
        }
    }
    let output = command
        .output()
        .unwrap_or_else(|e| panic!("{}: {e}", program.display()));
    assert!(
        output.status.success(),
        "{} {sub:?} --help failed",
        program.display()
    );
    String::from_utf8(output.stdout).unwrap()
}

/// The subcommands a clap help lists under "Commands:" (without `help`).
fn subcommands(help: &str) -> Vec<String> {
    help.lines()
        .skip_while(|line| line.trim() != "Commands:")
        .skip(1)
        .take_while(|line| !line.trim().is_empty())
        .filter_map(|line| line.split_whitespace().next())
        .filter(|name| *name != "help")
        .map(str::to_string)
        .collect()
}

/// Each program's help texts and accepted flags, per subcommand ("" is
/// the program itself).
struct Programs {
    helps: BTreeMap<String, Vec<(String, String)>>,
    flags: BTreeMap<(String, String), BTreeSet<String>>,
}

impl Programs {
    fn collect() -> Self {
        let mut helps = BTreeMap::new();
        for binary in BINARIES {
            let path = binaries::path(binary);
            let top = help(&path, None);
            let mut texts = vec![(String::new(), top.clone())];
            for sub in subcommands(&top) {
                texts.push((sub.clone(), help(&path, Some(&sub))));
            }
            helps.insert(binary.to_string(), texts);
        }
        for (script, takes_flags) in SCRIPTS {
            let texts = if takes_flags {
                vec![(String::new(), help(&root().join(script), None))]
            } else {
                vec![(String::new(), String::new())]
            };
            helps.insert(script.to_string(), texts);
        }
        let mut flags = BTreeMap::new();
        for (program, texts) in &helps {
            for (sub, text) in texts {
                let mut set: BTreeSet<String> = long_flags(text).into_iter().collect();
                set.insert("--help".into());
                flags.insert((program.clone(), sub.clone()), set);
            }
        }
        Self { helps, flags }
    }

    fn subcommands_of(&self, program: &str) -> Vec<&str> {
        self.helps[program]
            .iter()
            .filter(|(sub, _)| !sub.is_empty())
            .map(|(sub, _)| sub.as_str())
            .collect()
    }

    /// Every flag of a program: any subcommand's, or its own.
    fn any_flag_of(&self, program: &str, flag: &str) -> bool {
        self.flags
            .iter()
            .any(|((p, _), set)| p == program && set.contains(flag))
    }

    fn any_flag(&self, flag: &str) -> bool {
        self.flags.values().any(|set| set.contains(flag))
    }
}

/// A command or code text found in a page, with its line.
struct Snippet {
    page: PathBuf,
    line: usize,
    text: String,
}

/// Code in a page: inline code spans, and lines of code blocks (fenced or
/// indented four spaces or more), a synopsis's continuation lines joined
/// to the line they continue.
fn snippets(page: &Path) -> Vec<Snippet> {
    let text = read(page);
    let mut out: Vec<Snippet> = Vec::new();
    let mut fenced = false;
    let mut block_open = false;
    for (n, line) in text.lines().enumerate() {
        let trimmed = line.trim_start();
        if trimmed.starts_with("```") {
            fenced = !fenced;
            block_open = false;
            continue;
        }
        let in_block = fenced || (line.starts_with("    ") && !trimmed.starts_with("- "));
        if in_block && !trimmed.is_empty() {
            let continues =
                trimmed.starts_with('[') || trimmed.starts_with('(') || trimmed.starts_with("--");
            match out.last_mut() {
                Some(last) if block_open && continues => {
                    last.text.push(' ');
                    last.text.push_str(trimmed);
                }
                _ => out.push(Snippet {
                    page: page.into(),
                    line: n + 1,
                    text: trimmed.into(),
                }),
            }
            block_open = true;
            continue;
        }
        block_open = false;
        for span in line.split('`').skip(1).step_by(2) {
            out.push(Snippet {
                page: page.into(),
                line: n + 1,
                text: span.into(),
            });
        }
    }
    out
}

/// The words of one command: up to `&&`, `;`, `&`, a pipe into another
/// program, a redirection or a comment.
fn command_words(text: &str) -> Vec<&str> {
    let words: Vec<&str> = text.split_whitespace().collect();
    let mut out = Vec::new();
    for (i, word) in words.iter().enumerate() {
        let pipe_to_program = *word == "|"
            && words
                .get(i + 1)
                .is_some_and(|w| w.chars().next().is_some_and(char::is_alphabetic));
        if matches!(*word, "&&" | ";" | "&" | "#" | ">" | "2>") || pipe_to_program {
            break;
        }
        out.push(*word);
    }
    out
}

/// The program a command runs (after `sudo`, `time` and `VAR=value`) and
/// its arguments.
fn program_and_args<'a>(words: &[&'a str]) -> Option<(String, Vec<&'a str>)> {
    let start = words.iter().position(|w| {
        !(*w == "sudo" || *w == "time" || (w.contains('=') && !w.starts_with('-')))
    })?;
    let first = words[start];
    let name = first
        .trim_start_matches("./")
        .trim_start_matches("target/release/")
        .to_string();
    Some((name, words[start + 1..].to_vec()))
}

fn check_tandem_command(programs: &Programs, name: &str, args: &[&str], at: &str) -> Vec<String> {
    let subs = programs.subcommands_of(name);
    let sub = args
        .iter()
        .find(|w| !w.starts_with(['-', '[', '(']))
        .filter(|w| subs.contains(w))
        .copied();
    let mut errors = Vec::new();
    for word in args {
        if *word == "--" {
            break;
        }
        for flag in long_flags(word) {
            let known = match sub {
                Some(sub) => programs.flags[&(name.to_string(), sub.to_string())].contains(&flag),
                None => programs.any_flag_of(name, &flag),
            };
            if !known {
                let of = sub
                    .map(|s| format!("{name} {s}"))
                    .unwrap_or(name.to_string());
                errors.push(format!("{at}: `{of}` takes no flag {flag}"));
            }
        }
    }
    errors
}

/// The workspace's packages and their targets by kind, from `cargo metadata`.
fn targets() -> BTreeMap<String, Vec<(String, String)>> {
    let cargo = std::env::var("CARGO").unwrap_or_else(|_| "cargo".into());
    let output = Command::new(cargo)
        .current_dir(root())
        .args(["metadata", "--no-deps", "--format-version", "1"])
        .output()
        .unwrap();
    let meta: serde_json::Value = serde_json::from_slice(&output.stdout).unwrap();
    let mut out = BTreeMap::new();
    for package in meta["packages"].as_array().unwrap() {
        let targets = package["targets"]
            .as_array()
            .unwrap()
            .iter()
            .flat_map(|t| {
                let name = t["name"].as_str().unwrap().to_string();
                t["kind"]
                    .as_array()
                    .unwrap()
                    .iter()
                    .map(move |k| (k.as_str().unwrap().to_string(), name.clone()))
            })
            .collect();
        out.insert(package["name"].as_str().unwrap().to_string(), targets);
    }
    out
}

fn check_cargo_command(
    targets: &BTreeMap<String, Vec<(String, String)>>,
    args: &[&str],
    at: &str,
) -> Vec<String> {
    let mut errors = Vec::new();
    let mut package = None;
    let mut wanted = Vec::new();
    let mut words = args.iter().take_while(|w| **w != "--");
    while let Some(word) = words.next() {
        let kind = match *word {
            "-p" | "--package" => {
                package = words.next().copied();
                continue;
            }
            "--test" => "test",
            "--bench" => "bench",
            "--example" => "example",
            _ => continue,
        };
        if let Some(name) = words.next() {
            wanted.push((kind, *name));
        }
    }
    if let Some(p) = package
        && !targets.contains_key(p)
    {
        errors.push(format!("{at}: no package {p}"));
    }
    for (kind, name) in wanted {
        let found = targets.iter().any(|(p, ts)| {
            package.is_none_or(|want| want == p) && ts.iter().any(|(k, n)| k == kind && n == name)
        });
        if !found {
            errors.push(format!(
                "{at}: no {kind} target {name} (package {package:?})"
            ));
        }
    }
    errors
}

/// Every problem with the commands of the pages.
fn command_errors(programs: &Programs) -> Vec<String> {
    let targets = targets();
    let mut errors = Vec::new();
    for page in pages() {
        for snippet in snippets(&page) {
            let at = format!("{}:{}", snippet.page.display(), snippet.line);
            let words = command_words(&snippet.text);
            let Some((name, args)) = program_and_args(&words) else {
                continue;
            };
            if programs.helps.contains_key(&name) {
                errors.extend(check_tandem_command(programs, &name, &args, &at));
            } else if name == "cargo" {
                errors.extend(check_cargo_command(&targets, &args, &at));
            } else if name.starts_with("--") {
                for flag in long_flags(&snippet.text) {
                    if !programs.any_flag(&flag) && !OTHER_TOOLS_FLAGS.contains(&flag.as_str()) {
                        errors.push(format!("{at}: no Tandem binary or script takes {flag}"));
                    }
                }
            }
        }
    }
    errors
}

#[test]
fn every_command_in_the_docs_uses_flags_its_program_takes_and_targets_that_exist() {
    let errors = command_errors(&Programs::collect());
    assert!(
        errors.is_empty(),
        "{} stale commands:\n{}",
        errors.len(),
        errors.join("\n")
    );
}

/// GitHub's anchor of a heading.
fn anchor(heading: &str) -> String {
    heading
        .trim()
        .to_lowercase()
        .chars()
        .filter_map(|c| match c {
            ' ' => Some('-'),
            c if c.is_alphanumeric() || c == '-' || c == '_' => Some(c),
            _ => None,
        })
        .collect()
}

fn anchors(text: &str) -> BTreeSet<String> {
    text.lines()
        .filter(|line| line.starts_with('#'))
        .map(|line| anchor(line.trim_start_matches('#')))
        .collect()
}

/// `(target)` of every `[text](target)` in a text.
fn link_targets(text: &str) -> Vec<&str> {
    text.split("](")
        .skip(1)
        .filter_map(|rest| rest.split(')').next())
        .collect()
}

#[test]
fn every_relative_link_and_anchor_in_the_docs_resolves() {
    let mut errors = Vec::new();
    for page in pages() {
        let text = read(&page);
        let dir = page.parent().unwrap_or(Path::new(""));
        for target in link_targets(&text) {
            if target.starts_with("http://") || target.starts_with("https://") {
                continue;
            }
            let (path, fragment) = target.split_once('#').unwrap_or((target, ""));
            let file = if path.is_empty() {
                page.clone()
            } else {
                dir.join(path)
            };
            if !root().join(&file).exists() {
                errors.push(format!(
                    "{}: link to {target}: no {}",
                    page.display(),
                    file.display()
                ));
                continue;
            }
            let is_markdown = file.extension().is_some_and(|x| x == "md");
            if !fragment.is_empty() && is_markdown && !anchors(&read(&file)).contains(fragment) {
                errors.push(format!(
                    "{}: link to {target}: no heading #{fragment}",
                    page.display()
                ));
            }
        }
    }
    assert!(errors.is_empty(), "{}", errors.join("\n"));
}

/// docs/cli.md as the binaries and scripts print their help today.
fn cli_reference(programs: &Programs) -> String {
    let mut page = String::from(
        "# Command-line reference\n\n\
         What every Tandem binary and script prints for `--help`, generated\n\
         from them: do not edit (`scripts/cli-reference.sh` rewrites it, and\n\
         `tests/docs.rs` fails when it differs from the binaries).\n",
    );
    let order = BINARIES
        .iter()
        .copied()
        .chain(SCRIPTS.iter().filter(|(_, flags)| *flags).map(|(s, _)| *s));
    for program in order {
        for (sub, text) in &programs.helps[program] {
            let title = if sub.is_empty() {
                program.to_string()
            } else {
                format!("{program} {sub}")
            };
            let level = if sub.is_empty() { "##" } else { "###" };
            page.push_str(&format!(
                "\n{level} {title}\n\n```text\n{}\n```\n",
                text.trim_end()
            ));
        }
    }
    page
}

#[test]
fn the_command_line_reference_is_what_the_binaries_print() {
    let expected = cli_reference(&Programs::collect());
    let path = root().join("docs/cli.md");
    if std::env::var_os("TANDEM_WRITE_CLI_REFERENCE").is_some() {
        std::fs::write(&path, &expected).unwrap();
    }
    let actual = std::fs::read_to_string(&path).unwrap_or_default();
    assert!(
        actual == expected,
        "docs/cli.md differs from the binaries' --help: run scripts/cli-reference.sh"
    );
}

#[test]
fn the_checks_see_what_they_check() {
    assert_eq!(
        long_flags("[--alpha A | --max-gain=G] (--gains"),
        ["--alpha", "--max-gain", "--gains"]
    );
    assert_eq!(long_flags("a-- b --- c"), Vec::<String>::new());
    assert_eq!(
        anchor("Late answers: `--late-input hold`"),
        "late-answers---late-input-hold"
    );
    let words = command_words("sudo FOO=1 target/release/tandem-soak --seconds 5 && echo --x");
    let (name, args) = program_and_args(&words).unwrap();
    assert_eq!(
        (name.as_str(), args),
        ("tandem-soak", vec!["--seconds", "5"])
    );
    assert_eq!(
        link_targets("see [a](b.md#c) and [d](https://e)"),
        ["b.md#c", "https://e"]
    );
    let every_page: usize = pages().iter().map(|p| snippets(p).len()).sum();
    assert!(
        every_page > 200,
        "the pages have code: {every_page} snippets"
    );
}
