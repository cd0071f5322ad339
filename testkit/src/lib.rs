//! What Tandem's end-to-end tests, the soak and the benches share, so no
//! one copies a launch as a list of strings: typed launchers whose flags
//! are struct fields ([`launch`]), the release binaries built once
//! ([`binaries`]), a scratch directory and run id per test ([`scratch`]),
//! and a child that is killed if the test fails first ([`process`]).
//! The statistics files are read back as `tandem_runtime::report` types.

pub mod binaries;
pub mod launch;
pub mod node;
pub mod process;
pub mod scratch;

pub use launch::{Launch, LoopFlags, Master, Probe, Recorder, Report, Slave};
pub use process::{Proc, exclusive};
pub use scratch::Scratch;
pub use tandem_runtime::report::{MasterReport, SlaveReport};

/// Reads a `--stats-json` file, panicking with the file and field: for tests.
pub fn read_report<T: serde::de::DeserializeOwned>(path: &std::path::Path) -> T {
    tandem_runtime::report::read(path).unwrap_or_else(|e| panic!("{}", e.message))
}

/// A launch that must be refused with exit 2 and `needle` in its message.
pub fn assert_refused(launch: &impl Launch, needle: &str) {
    let out = launch.output();
    let stderr = String::from_utf8_lossy(&out.stderr);
    let argv = launch.argv();
    assert_eq!(out.status.code(), Some(2), "{argv:?}: {stderr}");
    assert!(stderr.contains(needle), "{argv:?}: {stderr}");
}

/// `value` after `edit`: one changed field of a launcher, in an expression.
pub fn edited<T>(mut value: T, edit: impl FnOnce(&mut T)) -> T {
    edit(&mut value);
    value
}
