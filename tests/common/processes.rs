#![allow(dead_code)]
//! Spawning the real Tandem binaries from integration tests.

use std::path::PathBuf;
use std::process::{Child, Command, ExitStatus, Stdio};
use std::sync::OnceLock;
use std::time::{Duration, Instant};

/// The release binaries, the ones users run: timing faults (a wait that
/// hangs on a sub-microsecond timeout) showed only there. Built once per
/// test binary, so a test never runs a stale binary.
pub fn binary(name: &str) -> PathBuf {
    static BUILT: OnceLock<PathBuf> = OnceLock::new();
    let dir = BUILT.get_or_init(|| {
        let exe = std::env::current_exe().expect("test executable path");
        let target_dir = exe
            .parent()
            .and_then(|deps| deps.parent())
            .and_then(|profile| profile.parent())
            .expect("target/<profile>/deps");
        let cargo = std::env::var("CARGO").unwrap_or_else(|_| "cargo".into());
        let mut build = Command::new(cargo);
        build.args([
            "build",
            "--bins",
            "-p",
            "tandem-master",
            "-p",
            "tandem-slave",
            "-p",
            "tandem-recorder",
            "--release",
        ]);
        let status = build.status().expect("cargo runs");
        assert!(status.success(), "building the binaries failed");
        target_dir.join("release")
    });
    dir.join(name)
}

/// A unique run id per test and process, so parallel tests never collide.
pub fn run_id(test: &str) -> String {
    format!("{test}-{}", std::process::id())
}

pub fn scratch(test: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("tandem-it-{}", run_id(test)));
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

pub fn spawn(name: &str, args: &[&str]) -> Child {
    Command::new(binary(name))
        .args(args)
        .stdout(Stdio::null())
        .stderr(Stdio::inherit())
        .spawn()
        .unwrap_or_else(|e| panic!("spawning {name}: {e}"))
}

pub fn run(name: &str, args: &[&str]) -> std::process::Output {
    Command::new(binary(name))
        .args(args)
        .output()
        .unwrap_or_else(|e| panic!("running {name}: {e}"))
}

/// Waits for a child, killing it after `limit`.
pub fn wait_for(child: &mut Child, limit: Duration) -> ExitStatus {
    let start = Instant::now();
    loop {
        if let Some(status) = child.try_wait().unwrap() {
            return status;
        }
        if start.elapsed() > limit {
            let _ = child.kill();
            panic!("process {} did not finish within {limit:?}", child.id());
        }
        std::thread::sleep(Duration::from_millis(20));
    }
}

pub fn read_json(path: &std::path::Path) -> serde_json::Value {
    let text = std::fs::read_to_string(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    serde_json::from_str(&text).unwrap()
}

/// Serializes the tests of one test binary that need the machine to
/// themselves (a lockstep run goes as fast as the cores allow, and a
/// recorder starved of CPU would count losses instead of recording).
pub fn exclusive() -> std::sync::MutexGuard<'static, ()> {
    static LOCK: std::sync::Mutex<()> = std::sync::Mutex::new(());
    LOCK.lock().unwrap_or_else(|poisoned| poisoned.into_inner())
}
