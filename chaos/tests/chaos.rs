//! The chaos test on its defaults (30 runs of 5 s, a seed from the clock,
//! printed): seeded faults on master, slave and recorder, and every run's
//! invariants. A failing seed replays with `tandem-chaos --seed S --only N`.

use std::ffi::OsStr;
use std::path::Path;
use std::process::Command;

/// `tandem-chaos` with `args` and its files in `out`; its summary, once
/// it has passed.
fn chaos(out: &Path, args: &[&OsStr]) -> tandem_chaos::summary::Summary {
    let json = out.join("summary.json");
    let status = Command::new(env!("CARGO_BIN_EXE_tandem-chaos"))
        .args(args)
        .arg("--bin-dir")
        .arg(tandem_launch::binaries::release_dir())
        .arg("--out")
        .arg(out)
        .arg("--json")
        .arg(&json)
        .status()
        .expect("tandem-chaos runs");
    let text = std::fs::read_to_string(&json).expect("the summary");
    let summary: tandem_chaos::summary::Summary =
        serde_json::from_str(&text).expect("the summary is a Summary");
    assert!(
        status.success(),
        "seed {}: runs {:?} failed (their files are in {})",
        summary.seed,
        summary.failed_runs,
        out.display()
    );
    summary
}

#[test]
fn thirty_runs_of_seeded_faults_keep_every_invariant() {
    let out = std::env::temp_dir().join(format!("tandem-chaos-test-{}", std::process::id()));
    std::fs::create_dir_all(&out).unwrap();
    let summary = chaos(&out, &[]);
    assert_eq!(summary.runs, 30);
    assert_eq!(summary.results.len(), 30);
    for kind in ["kill", "stop", "restart"] {
        assert!(
            summary.faults_by_kind.keys().any(|k| k.ends_with(kind)),
            "30 runs make every kind of fault: {:?}",
            summary.faults_by_kind
        );
    }
    let _ = std::fs::remove_dir_all(&out);
}

#[test]
fn a_bad_binary_directory_is_exit_2_naming_it() {
    let out = Command::new(env!("CARGO_BIN_EXE_tandem-chaos"))
        .args(["--bin-dir", "/nonexistent/bin", "--runs", "1"])
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{stderr}");
    assert!(stderr.contains("--bin-dir /nonexistent/bin"), "{stderr}");
}

#[test]
fn seeded_faults_on_a_model_s_run_keep_every_invariant() {
    let out = std::env::temp_dir().join(format!("tandem-chaos-model-{}", std::process::id()));
    std::fs::create_dir_all(&out).unwrap();
    let config = concat!(env!("CARGO_MANIFEST_DIR"), "/../config/chua.toml");
    let gains = out.join("chua-gains.toml");
    tandem_launch::binaries::solve_theorem(config.as_ref(), &gains).unwrap();
    let summary = chaos(
        &out,
        &[
            "--runs".as_ref(),
            "4".as_ref(),
            "--config".as_ref(),
            config.as_ref(),
            "--gains".as_ref(),
            gains.as_os_str(),
        ],
    );
    assert_eq!(summary.results.len(), 4);
    // Without its gains file a model's chaos does not start.
    let refused = Command::new(env!("CARGO_BIN_EXE_tandem-chaos"))
        .args(["--runs", "1", "--config", config])
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&refused.stderr);
    assert_eq!(refused.status.code(), Some(2), "{stderr}");
    assert!(stderr.contains("model chua needs --gains FILE"), "{stderr}");
    let _ = std::fs::remove_dir_all(&out);
}
