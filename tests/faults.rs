//! Faults of the loop on the flags a user gets by default: a master that
//! dies or stalls, a second master on the same run id, signals in safe mode.

mod common;

use common::processes::{read_json, run_id, scratch, spawn, wait_for};
use std::process::{Child, Command, Stdio};
use std::time::Duration;

/// Long enough for any run here to end by itself; a process still running
/// then is a hang, and the test fails on it.
const LIMIT: Duration = Duration::from_secs(60);

fn signal(child: &Child, signal: i32) {
    // SAFETY: kill(2) on our own child.
    unsafe { libc::kill(child.id() as i32, signal) };
}

fn default_slave(id: &str, stats: &std::path::Path) -> Child {
    spawn(
        "tandem-slave",
        &[
            "--preset",
            "paper",
            "--run-id",
            id,
            "--stats-json",
            stats.to_str().unwrap(),
        ],
    )
}

fn master(id: &str, duration: &str) -> Child {
    spawn("tandem-master", &["--run-id", id, "--duration", duration])
}

#[test]
fn a_killed_master_means_safe_ticks_once_a_period_then_exit_5() {
    let dir = scratch("fault-dead-master");
    let id = run_id("fault-dead-master");
    let stats_path = dir.join("slave.json");
    let mut slave = default_slave(&id, &stats_path);
    let mut master = master(&id, "20");
    std::thread::sleep(Duration::from_millis(1500));
    signal(&master, libc::SIGKILL);
    let _ = wait_for(&mut master, LIMIT);
    let status = wait_for(&mut slave, LIMIT);
    assert_eq!(status.code(), Some(5), "the slave reports its lost master");
    let stats = read_json(&stats_path);
    assert_eq!(stats["peer_lost"], true);
    // The default --peer-timeout-ms 2000 at 1 kHz: 2000 safe ticks on the
    // slave's own clock (it catches up after a late wake-up), one more for
    // the tick that finds the timeout passed. A VM stall before the kill
    // may have tripped the watchdog earlier too: that adds its own ticks.
    let safe_ticks = stats["safe_ticks"].as_u64().unwrap();
    let trips = stats["watchdog_trips"].as_u64().unwrap();
    assert!(trips >= 1);
    assert!(
        (2000..=2001 + 100 * (trips - 1)).contains(&safe_ticks),
        "safe ticks {safe_ticks} over a 2 s peer timeout at 1 kHz ({trips} trips)"
    );
}

#[test]
fn sigterm_in_safe_mode_stops_the_slave_with_its_figures() {
    let dir = scratch("fault-safe-sigterm");
    let id = run_id("fault-safe-sigterm");
    let stats_path = dir.join("slave.json");
    let mut slave = default_slave(&id, &stats_path);
    let mut master = master(&id, "20");
    std::thread::sleep(Duration::from_millis(1000));
    signal(&master, libc::SIGKILL);
    let _ = wait_for(&mut master, LIMIT);
    std::thread::sleep(Duration::from_millis(500));
    signal(&slave, libc::SIGTERM);
    let status = wait_for(&mut slave, LIMIT);
    assert!(status.success(), "SIGTERM in safe mode is a clean stop");
    let stats = read_json(&stats_path);
    assert_eq!(stats["stopped_by_signal"], true);
    assert_eq!(stats["peer_lost"], false, "stopped before the peer timeout");
    assert!(stats["safe_ticks"].as_u64().unwrap() >= 400);
}

#[test]
fn a_stalled_master_is_ridden_out_in_safe_mode() {
    let dir = scratch("fault-stall");
    let id = run_id("fault-stall");
    let stats_path = dir.join("slave.json");
    let mut slave = default_slave(&id, &stats_path);
    let mut master = master(&id, "6");
    std::thread::sleep(Duration::from_millis(1500));
    signal(&master, libc::SIGSTOP);
    std::thread::sleep(Duration::from_millis(200));
    signal(&master, libc::SIGCONT);
    assert!(wait_for(&mut master, LIMIT).success());
    assert!(
        wait_for(&mut slave, LIMIT).success(),
        "the slave follows on"
    );
    let stats = read_json(&stats_path);
    assert!(stats["watchdog_trips"].as_u64().unwrap() >= 1);
    // The stall's ticks were covered by safe ticks; the master's late
    // samples for them are recognised, not applied twice: every tick is
    // answered exactly once, by an answer or a safe tick.
    let safe_ticks = stats["safe_ticks"].as_u64().unwrap();
    assert!(safe_ticks >= 150, "safe ticks {safe_ticks}");
    assert!(stats["stale_samples"].as_u64().unwrap() >= 1);
    assert_eq!(stats["cycles"].as_u64().unwrap() + safe_ticks, 6001);
    assert_eq!(stats["lost_samples"], 0);
    assert_eq!(stats["final_t"], 6.0, "it answered the final tick");
}

#[test]
fn a_second_master_on_the_same_run_id_is_refused_naming_the_first() {
    let id = run_id("fault-two-masters");
    let dir = scratch("fault-two-masters");
    let stats_path = dir.join("slave.json");
    let mut slave = default_slave(&id, &stats_path);
    let mut first = master(&id, "4");
    std::thread::sleep(Duration::from_millis(800));
    let second = Command::new(common::processes::binary("tandem-master"))
        .args(["--run-id", &id, "--duration", "4"])
        .stdout(Stdio::null())
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&second.stderr);
    assert_eq!(second.status.code(), Some(2), "{stderr}");
    assert!(
        stderr.contains(&format!("pid {}", first.id())),
        "names the running master: {stderr}"
    );
    assert!(wait_for(&mut first, LIMIT).success());
    assert!(wait_for(&mut slave, LIMIT).success());
    let stats = read_json(&stats_path);
    assert_eq!(stats["resyncs"], 0, "one stream only");
    assert_eq!(stats["final_t"], 4.0, "it followed the first to its end");
}

/// Shared-memory files of a run id, to show a refused start left none.
fn shared_memory_of(id: &str) -> Vec<String> {
    let prefix = tandem_runtime::wire::RunId::new(id).unwrap().prefix();
    std::fs::read_dir(tandem_runtime::transport::SHM_DIR)
        .unwrap()
        .flatten()
        .map(|e| e.file_name().to_string_lossy().into_owned())
        .filter(|name| name.starts_with(&prefix))
        .collect()
}

#[test]
fn absurd_flags_exit_2_naming_the_flag_before_anything_is_created() {
    let dir = scratch("absurd-flags");
    let id = run_id("absurd-flags");
    let missing = dir.join("no-such-dir").join("out");
    let missing = missing.to_str().unwrap();
    let trace = dir.join("t.csv");
    let trace = trace.to_str().unwrap();
    let mcap = dir.join("x.mcap");
    let mcap = mcap.to_str().unwrap();
    let huge = dir.join("huge.toml");
    std::fs::write(
        &huge,
        tandem::config::PAPER_TOML.replace("k = 10.0 ", "k = 1e300 "),
    )
    .unwrap();
    let tiny = dir.join("tiny.toml");
    std::fs::write(
        &tiny,
        tandem::config::PAPER_TOML.replace("m2 = 1.0", "m2 = 1e-320"),
    )
    .unwrap();
    let slave = |extra: &[&'static str]| -> Vec<String> {
        ["--preset", "paper", "--run-id", &id]
            .iter()
            .chain(extra)
            .map(|s| s.to_string())
            .collect()
    };
    let master = |extra: &[&str]| -> Vec<String> {
        ["--run-id", &id]
            .iter()
            .chain(extra)
            .map(|s| s.to_string())
            .collect()
    };
    let cases: Vec<(&str, Vec<String>, &str)> = vec![
        (
            "tandem-master",
            master(&["--wait-timeout", "inf"]),
            "--wait-timeout",
        ),
        (
            "tandem-master",
            master(&["--wait-timeout", "1e30"]),
            "--wait-timeout",
        ),
        (
            "tandem-master",
            master(&["--wait-timeout=-1"]),
            "--wait-timeout",
        ),
        (
            "tandem-master",
            master(&["--wait-timeout", "NaN"]),
            "--wait-timeout",
        ),
        (
            "tandem-master",
            master(&["--stats-json", missing]),
            "--stats-json",
        ),
        (
            "tandem-master",
            master(&["--config", huge.to_str().unwrap()]),
            "plant",
        ),
        (
            "tandem-slave",
            slave(&["--start-timeout", "inf"]),
            "--start-timeout",
        ),
        (
            "tandem-slave",
            slave(&["--watchdog-periods", "0"]),
            "--watchdog-periods",
        ),
        (
            "tandem-slave",
            slave(&["--deadline-us", "1e30"]),
            "--deadline-us",
        ),
        (
            "tandem-slave",
            slave(&["--peer-timeout-ms=-1"]),
            "--peer-timeout-ms",
        ),
        (
            "tandem-slave",
            slave(&["--duration", "1e7"])
                .into_iter()
                .chain(["--trace".to_string(), trace.to_string()])
                .collect(),
            "--trace",
        ),
        (
            "tandem-slave",
            slave(&[])
                .into_iter()
                .chain(["--trace".into(), missing.into()])
                .collect(),
            "--trace",
        ),
        (
            "tandem-slave",
            slave(&[])
                .into_iter()
                .chain(["--config".into(), tiny.to_str().unwrap().into()])
                .collect(),
            "plant",
        ),
        (
            "tandem-recorder",
            [
                "record",
                "-o",
                mcap,
                "--run-id",
                &id,
                "--idle-timeout",
                "1e20",
            ]
            .map(String::from)
            .to_vec(),
            "--idle-timeout",
        ),
    ];
    for (binary, args, needle) in cases {
        let out = Command::new(common::processes::binary(binary))
            .args(&args)
            .output()
            .unwrap();
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(2), "{binary} {args:?}: {stderr}");
        assert!(stderr.contains(needle), "{binary} {args:?}: {stderr}");
    }
    assert!(!std::path::Path::new(trace).exists());
    assert!(
        !std::path::Path::new(mcap).exists(),
        "refused before creating the file"
    );
    assert_eq!(
        shared_memory_of(&id),
        Vec::<String>::new(),
        "no shared memory left"
    );
}

#[test]
fn gains_is_always_a_file_and_preset_always_a_name() {
    let dir = scratch("gains-rule");
    // A file named like a preset, holding no gains: --gains must read it
    // (and refuse it), never take the preset of that name.
    std::fs::write(dir.join("comparison"), "not a gains file\n").unwrap();
    let out = Command::new(common::processes::binary("tandem-slave"))
        .current_dir(&dir)
        .args(["--gains", "comparison", "--run-id", &run_id("gains-rule")])
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{stderr}");
    assert!(stderr.contains("gains file comparison"), "{stderr}");
    let out = Command::new(common::processes::binary("tandem-slave"))
        .args([
            "--preset",
            "./comparison",
            "--run-id",
            &run_id("gains-rule"),
        ])
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{stderr}");
    assert!(stderr.contains("--preset must be one of"), "{stderr}");
}

#[test]
fn a_recording_over_an_open_file_is_narrowed_to_0640() {
    use std::os::unix::fs::PermissionsExt;
    let dir = scratch("rec-perm");
    let id = run_id("rec-perm");
    let file = dir.join("run.mcap");
    std::fs::write(&file, b"old").unwrap();
    std::fs::set_permissions(&file, std::fs::Permissions::from_mode(0o666)).unwrap();
    let mut recorder = spawn(
        "tandem-recorder",
        &["record", "-o", file.to_str().unwrap(), "--run-id", &id],
    );
    let mut master = master(&id, "1");
    assert!(wait_for(&mut master, LIMIT).success());
    assert!(wait_for(&mut recorder, LIMIT).success());
    let mode = std::fs::metadata(&file).unwrap().permissions().mode() & 0o777;
    assert_eq!(mode, 0o640, "{mode:o}");
}

#[test]
fn a_clean_run_leaves_nothing_in_shared_memory() {
    let id = run_id("clean-shm");
    let dir = scratch("clean-shm");
    let mut slave = default_slave(&id, &dir.join("slave.json"));
    let mut master = master(&id, "1");
    assert!(wait_for(&mut master, LIMIT).success());
    assert!(wait_for(&mut slave, LIMIT).success());
    assert_eq!(shared_memory_of(&id), Vec::<String>::new());
}

#[test]
fn a_diverging_gain_stops_the_slave_before_nan_is_sent() {
    let dir = scratch("diverge");
    let id = run_id("diverge");
    // A finite, destabilizing gain: |v| overflows within seconds.
    let gains = dir.join("unstable.toml");
    let fingerprint = tandem::PlantParams::PAPER.fingerprint();
    std::fs::write(
        &gains,
        format!("method = \"theorem\"\nK = [1e6, 1e6, 1e6, 1e6]\nplant_fingerprint = \"{fingerprint}\"\n"),
    )
    .unwrap();
    let mut master = spawn(
        "tandem-master",
        &["--run-id", &id, "--duration", "20", "--lockstep"],
    );
    let out = Command::new(common::processes::binary("tandem-slave"))
        .args(["--gains", gains.to_str().unwrap(), "--run-id", &id])
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(
        out.status.code(),
        Some(1),
        "a diverged loop is a runtime failure: {stderr}"
    );
    assert!(stderr.contains("diverged at tick"), "{stderr}");
    let _ = wait_for(&mut master, LIMIT);
}

#[test]
fn another_users_run_id_is_refused_naming_the_owner() {
    // Needs a second user: root runs the test and starts the master as
    // `nobody` with runuser (both on this VM and in CI).
    // SAFETY: geteuid has no preconditions.
    assert_eq!(
        unsafe { libc::geteuid() },
        0,
        "this test runs as root (it switches user)"
    );
    let id = run_id("other-user");
    let dir = scratch("other-user");
    let mut slave = default_slave(&id, &dir.join("slave.json"));
    std::thread::sleep(Duration::from_millis(500));
    // A copy `nobody` can reach, wherever the checkout lives.
    let shared = std::env::temp_dir().join(format!("tandem-master-{id}"));
    std::fs::copy(common::processes::binary("tandem-master"), &shared).unwrap();
    use std::os::unix::fs::PermissionsExt;
    std::fs::set_permissions(&shared, std::fs::Permissions::from_mode(0o755)).unwrap();
    let out = Command::new("runuser")
        .args(["-u", "nobody", "--"])
        .arg(&shared)
        .args(["--run-id", &id, "--duration", "1"])
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{stderr}");
    assert!(
        stderr.contains("belongs to another user (uid 0)"),
        "{stderr}"
    );
    let _ = std::fs::remove_file(&shared);
    signal(&slave, libc::SIGTERM);
    assert!(wait_for(&mut slave, LIMIT).success());
}
