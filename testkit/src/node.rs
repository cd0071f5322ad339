//! The Foxglove checks under `foxglove/check`: node scripts on the
//! libraries the Foxglove app itself uses (@mcap/core, @foxglove/schemas,
//! @foxglove/ws-protocol), installed there by `scripts/setup.sh`.

use std::path::PathBuf;
use std::process::Command;

/// `foxglove/check` of the workspace.
pub fn check_dir() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../foxglove/check")
}

/// `node SCRIPT ARGS` in `foxglove/check`; a missing install fails the test
/// with the command that fixes it (a test that skipped would prove nothing).
pub fn script(name: &str) -> Command {
    let dir = check_dir();
    assert!(
        dir.join("node_modules/@mcap/core").is_dir(),
        "{}/node_modules is missing: run ./scripts/setup.sh (npm ci there)",
        dir.display()
    );
    let mut command = Command::new("node");
    command.current_dir(&dir).arg(name);
    command
}
