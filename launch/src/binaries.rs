//! The release binaries, the ones users run: timing faults (a wait that
//! hangs on a sub-microsecond timeout) showed only there.

use std::path::{Path, PathBuf};
use std::process::Command;
use std::sync::OnceLock;

/// `target/release`, after building the binaries once per test process (a
/// no-op when they are fresh), so a test never runs a stale binary. The
/// whole workspace with its tests, as `./test.sh` builds it (`cargo test
/// --release`): another target set unifies features differently (the
/// tests' dev-dependencies) and would rebuild 170 shared dependencies.
pub fn release_dir() -> &'static Path {
    static BUILT: OnceLock<PathBuf> = OnceLock::new();
    BUILT.get_or_init(|| {
        let cargo = std::env::var("CARGO").unwrap_or_else(|_| "cargo".into());
        let mut build = Command::new(cargo);
        build.args(["build", "--release", "--workspace", "--bins", "--tests"]);
        let status = build.status().expect("cargo runs");
        assert!(status.success(), "building the binaries failed");
        target_dir().join("release")
    })
}

/// The target directory of the running test or bench executable
/// (`target/<profile>/deps/<exe>`).
fn target_dir() -> PathBuf {
    let exe = std::env::current_exe().expect("test executable path");
    exe.ancestors()
        .nth(3)
        .expect("target/<profile>/deps/<exe>")
        .to_path_buf()
}

/// A release binary by name.
pub fn path(name: &str) -> PathBuf {
    release_dir().join(name)
}

pub use tandem_cli::beside_current_exe;

/// Theorem 4.1's gain for the object `config` names, written to `output`
/// as a user makes it (`tandem-synth solve --method theorem`, beside the
/// other binaries); Err with what it said when it fails.
pub fn solve_theorem(config: &Path, output: &Path) -> Result<(), String> {
    let made = std::process::Command::new(path("tandem-synth"))
        .args(["solve", "--method", "theorem", "--config"])
        .arg(config)
        .arg("--output")
        .arg(output)
        .output()
        .map_err(|e| format!("cannot run tandem-synth: {e}"))?;
    if made.status.success() {
        Ok(())
    } else {
        Err(format!(
            "tandem-synth solve on {} failed: {}",
            config.display(),
            String::from_utf8_lossy(&made.stderr)
        ))
    }
}
