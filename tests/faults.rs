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
    assert!(wait_for(&mut slave, LIMIT).success(), "the slave follows on");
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
