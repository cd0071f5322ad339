//! What the end-to-end tests of `tandem-synth` share: running it, a
//! scratch folder per test and process, and its stderr as text.

use std::path::PathBuf;
use std::process::{Command, Output};

pub fn synth(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_tandem-synth"))
        .args(args)
        .output()
        .expect("tandem-synth runs")
}

/// A folder of its own for the test `name` of the test binary `binary`.
pub fn scratch(binary: &str, name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!(
        "tandem-synth-{binary}-{}-{name}",
        std::process::id()
    ));
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

pub fn stderr(out: &Output) -> String {
    String::from_utf8_lossy(&out.stderr).into_owned()
}
