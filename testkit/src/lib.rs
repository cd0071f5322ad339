//! What Tandem's end-to-end tests and benches share beyond the launchers
//! of `tandem-launch` (re-exported here): a scratch directory and run id
//! per test ([`scratch`]), other users ([`users`]), the Foxglove checks
//! ([`node`]) and assertions on refused launches. The statistics files are
//! read back as `tandem_runtime::stats_json` types.

pub mod node;
pub mod scratch;
pub mod users;

pub use scratch::Scratch;
pub use tandem_launch::{
    Launch, LoopFlags, Master, Probe, Proc, Recorder, Report, Slave, binaries, exclusive, launch,
    process,
};
pub use tandem_runtime::stats_json::{MasterReport, SlaveReport};

/// Reads a `--stats-json` file, panicking with the file and field: for tests.
pub fn read_report<T: serde::de::DeserializeOwned>(path: &std::path::Path) -> T {
    tandem_runtime::stats_json::read(path).unwrap_or_else(|e| panic!("{}", e.message))
}

/// A launch that must be refused with exit 2 and `needle` in its message.
/// Shared-memory files of a run id, to show what a run left there.
pub fn shared_memory_of(id: &str) -> Vec<String> {
    let prefix = tandem_runtime::wire::RunId::new(id).unwrap().prefix();
    std::fs::read_dir(tandem_runtime::transport::SHM_DIR)
        .unwrap()
        .flatten()
        .map(|e| e.file_name().to_string_lossy().into_owned())
        .filter(|name| name.starts_with(&prefix))
        .collect()
}

/// A refusal comes at once: one that takes longer than [`REFUSAL_LIMIT`]
/// is a hang (a FIFO opened for reading waits for a writer forever).
pub fn assert_refused(launch: &impl Launch, needle: &str) {
    let argv = launch.argv();
    let mut proc = launch.spawn_piped();
    let status = proc
        .wait_within(REFUSAL_LIMIT)
        .unwrap_or_else(|e| panic!("{argv:?}: {e}"));
    let stderr = proc.stderr_text();
    assert_eq!(status.code(), Some(2), "{argv:?}: {stderr}");
    assert!(stderr.contains(needle), "{argv:?}: {stderr}");
}

/// How long a refused launch may take: it creates nothing and reads only
/// its flags and small files.
pub const REFUSAL_LIMIT: std::time::Duration = std::time::Duration::from_secs(20);

/// `value` after `edit`: one changed field of a launcher, in an expression.
pub fn edited<T>(mut value: T, edit: impl FnOnce(&mut T)) -> T {
    edit(&mut value);
    value
}
