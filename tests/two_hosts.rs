//! Master and slave on two hosts over tandem-bridge (Zenoh): a real
//! two-host setup on one machine, made by scripts/two-hosts.sh (network
//! namespaces joined by a veth pair, a run id per host so nothing is shared
//! through /dev/shm). Needs root; where namespaces cannot be made the tests
//! say so and pass, never silently.

mod common;

use std::path::{Path, PathBuf};
use std::process::Command;
use tandem_format::read::Recording;
use tandem_testkit::{MasterReport, SlaveReport};
use tandem_testkit::{Scratch, binaries, exclusive, read_report};

/// Exit of two-hosts.sh when it cannot make network namespaces.
const NO_NAMESPACES: i32 = tandem_cli::Exit::Unavailable as i32;

fn script() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../scripts/two-hosts.sh")
}

/// Runs the two hosts; None (with the reason printed) without namespaces.
fn two_hosts(scratch: &Scratch, args: &[&str]) -> Option<PathBuf> {
    let bin = binaries::path("tandem-bridge");
    let bin_dir = bin.parent().unwrap();
    let out = Command::new("bash")
        .arg(script())
        .args(["--out", scratch.dir.to_str().unwrap()])
        .args(["--run-id", &scratch.id])
        .args(["--bin", bin_dir.to_str().unwrap()])
        .args(args)
        .output()
        .expect("bash runs");
    let stderr = String::from_utf8_lossy(&out.stderr);
    if out.status.code() == Some(NO_NAMESPACES) {
        eprintln!("SKIPPED: no network namespaces here (needs root): {stderr}");
        return None;
    }
    common::exit::assert_exit("scripts/two-hosts.sh", tandem_cli::Exit::Ok, &out);
    Some(scratch.path("two-hosts.mcap"))
}

fn reports(dir: &Path) -> (MasterReport, SlaveReport) {
    (
        read_report(&dir.join("master.json")),
        read_report(&dir.join("slave.json")),
    )
}

/// After a fault at 4 s of a 10 s run: the recorder logged safe mode and
/// the return, and from 5 s on the slave follows the master again. What is
/// gated is following, not a quiet host: this VM's own stalls put the slave
/// in safe mode too (3 periods without a sample), 126 safe ticks in one CI
/// run's last second, so answers must outnumber safe ticks (a slave stuck
/// in safe mode, or tripping on every other tick, fails) and both counts
/// are printed.
fn following_again_after_a_fault_at_4_s(recording: &Recording) {
    let said = |needle: &str| recording.events.iter().any(|e| e.message.contains(needle));
    assert!(said("slave in safe mode"), "the recorder logs safe mode");
    assert!(said("slave resynchronized"), "and the return");
    let safe = tandem_runtime::wire::Flags::SAFE_MODE;
    let (mut answers, mut safe_ticks) = (0_usize, 0_usize);
    for sample in recording.slave.iter().filter(|s| s.t >= 5.0) {
        if sample.flags().contains(safe) {
            safe_ticks += 1;
        } else {
            answers += 1;
        }
    }
    eprintln!("from 5 s to the end: {answers} answers, {safe_ticks} safe ticks");
    assert!(
        answers > safe_ticks,
        "following again: {answers} answers, {safe_ticks} safe ticks from 5 s on"
    );
    let last_answer = recording
        .slave
        .iter()
        .rev()
        .find(|s| !s.flags().contains(safe));
    assert!(
        last_answer.is_some_and(|s| s.t >= 9.0),
        "answering in the run's last second: {last_answer:?}"
    );
}

#[test]
fn a_lockstep_run_across_two_hosts_equals_the_reference() {
    let _machine = exclusive();
    let scratch = Scratch::new("two-lockstep");
    let Some(file) = two_hosts(&scratch, &["--lockstep", "--duration", "5"]) else {
        return;
    };
    let recording = Recording::load(&file).unwrap();
    common::recorded::assert_equals_reference(&recording, "paper", 5.0);
}

#[test]
fn a_real_time_run_across_two_hosts_loses_nothing() {
    let _machine = exclusive();
    let scratch = Scratch::new("two-realtime");
    let Some(file) = two_hosts(&scratch, &["--duration", "20"]) else {
        return;
    };
    let recording = Recording::load(&file).unwrap();
    assert!(recording.complete(), "{:?}", recording.damage);
    let counts = &recording.metadata["tandem.recorder"];
    assert_eq!(counts["recorder_lost_master"], "0");
    assert_eq!(counts["recorder_lost_slave"], "0");
    assert_eq!(recording.master.len(), 20_001);
    let (master, slave) = reports(&scratch.dir);
    assert_eq!(master.counters.cycles, 20_001);
    assert_eq!(slave.counters.lost_samples, 0);
    // Every master sample reached the slave: answered, or (arriving after
    // safe mode had covered its tick) counted stale.
    assert_eq!(slave.counters.cycles + slave.counters.stale_samples, 20_001);
    // Safe mode is the slave's answer to a gap of 3 periods, and across the
    // bridge this VM has such gaps (docs/performance.md, two hosts): counted, not hidden.
    // The round trip, measured by the master's bridge on the master's clock.
    let bridge: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(scratch.path("bridge-a.json")).unwrap())
            .unwrap();
    let round_trip = &bridge["round_trip_us"];
    assert_eq!(
        round_trip["count"].as_u64(),
        Some(slave.counters.cycles),
        "every answer came back"
    );
    eprintln!(
        "round trip on the master's host: {round_trip}; bridge CPU {}",
        bridge["cpu_percent"]
    );
    // And in the recording, made on the other host: once a second.
    let recorded = &recording.bridge_stats;
    assert!(recorded.len() >= 15, "{} bridge statistics", recorded.len());
    // Counting up to the run's end and never past the slave's answers (not
    // a fixed count: a noisy host makes safe ticks instead of answers,
    // 1485 of them in one CI run, which failed an `answers >= 19000` here).
    assert!(recorded.windows(2).all(|w| w[0].answers <= w[1].answers));
    let last = recorded.last().unwrap();
    assert!(last.t >= 18.0, "{last:?}");
    assert!(
        last.answers > 0 && last.answers <= slave.counters.cycles,
        "{last:?}"
    );
    assert!(last.round_trip_p50_us > 0.0, "{last:?}");
    // Each safe tick (zero force) kicks the error, so how far it has
    // converged by 20 s depends on the last one: printed, not gated.
    eprintln!(
        "two hosts, 20 s at 1 kHz: {} deadline misses, {} watchdog trips, {} safe ticks, \
         final |e| {:.2e}",
        slave.counters.deadline_misses,
        slave.counters.watchdog_trips,
        slave.counters.safe_ticks,
        recording.error.last().unwrap().norm
    );
}

#[test]
fn a_link_down_for_100_ms_means_safe_mode_then_following_again() {
    let _machine = exclusive();
    let scratch = Scratch::new("two-linkdown");
    let args = ["--duration", "10", "--link-fault-at", "4"];
    let Some(file) = two_hosts(&scratch, &args) else {
        return;
    };
    let recording = Recording::load(&file).unwrap();
    assert!(recording.complete(), "{:?}", recording.damage);
    let (_, slave) = reports(&scratch.dir);
    // 100 ms at 1 kHz, less the 3 periods the watchdog waits.
    assert!(
        slave.counters.safe_ticks >= 90,
        "{} safe ticks",
        slave.counters.safe_ticks
    );
    assert_eq!(
        slave.counters.lost_samples, 0,
        "the link came back, nothing lost"
    );
    assert_eq!(slave.counters.cycles + slave.counters.stale_samples, 10_001);
    following_again_after_a_fault_at_4_s(&recording);
    eprintln!(
        "link down 100 ms: {} safe ticks, {} watchdog trips, final |e| {:.2e}",
        slave.counters.safe_ticks,
        slave.counters.watchdog_trips,
        recording.error.last().unwrap().norm
    );
}

/// One host's bridge SIGKILLed at 4 s of a 10 s run and started again
/// 100 ms later: what crossed in between is lost, and counted; the slave
/// covers the gap in safe mode, follows the master again once the new
/// bridge is up, and the recorder logs both.
fn a_bridge_restarted_mid_run(side: &str) {
    let scratch = Scratch::new(&format!("two-restart-{side}"));
    let restart = format!("4:{side}");
    let args = ["--duration", "10", "--restart-bridge-at", &restart];
    let Some(file) = two_hosts(&scratch, &args) else {
        return;
    };
    let recording = Recording::load(&file).unwrap();
    assert!(recording.complete(), "{:?}", recording.damage);
    let (master, slave) = reports(&scratch.dir);
    assert_eq!(master.counters.cycles, 10_001);
    assert!(slave.counters.watchdog_trips >= 1, "safe mode was entered");
    assert!(
        slave.counters.safe_ticks >= 90,
        "{} safe ticks",
        slave.counters.safe_ticks
    );
    // Every tick is accounted for once: answered, covered by a safe tick
    // (its sample came late, stale, or never), or lost while following.
    // A master late with its last samples can put the slave in safe mode
    // at the very end, and safe mode, on the slave's own clock, cannot know
    // the master stops at tick 10000: its ticks past the end count too.
    let past_end = recording
        .slave
        .iter()
        .filter(|s| s.flags().contains(tandem_runtime::wire::Flags::SAFE_MODE) && s.t > 10.0 + 1e-9)
        .count() as u64;
    assert_eq!(
        slave.counters.cycles + slave.counters.safe_ticks + slave.counters.lost_samples,
        10_001 + past_end,
        "{} answers + {} safe ticks ({past_end} past the end) + {} lost",
        slave.counters.cycles,
        slave.counters.safe_ticks,
        slave.counters.lost_samples
    );
    assert!(slave.counters.stale_samples <= slave.counters.safe_ticks);
    following_again_after_a_fault_at_4_s(&recording);
    // The restarted bridge wrote its own figures.
    let figures = format!("bridge-{side}.json");
    let bridge: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(scratch.path(&figures)).unwrap()).unwrap();
    assert!(bridge["frames_out"].as_u64().unwrap() > 1000, "{bridge}");
    eprintln!(
        "bridge {side} restarted: {} safe ticks, {} lost, {} stale, {} watchdog trips, \
         final |e| {:.2e}",
        slave.counters.safe_ticks,
        slave.counters.lost_samples,
        slave.counters.stale_samples,
        slave.counters.watchdog_trips,
        recording.error.last().unwrap().norm
    );
}

#[test]
fn the_master_hosts_bridge_restarted_mid_run_means_safe_mode_then_following_again() {
    let _machine = exclusive();
    a_bridge_restarted_mid_run("a");
}

#[test]
fn the_slave_hosts_bridge_restarted_mid_run_means_safe_mode_then_following_again() {
    let _machine = exclusive();
    a_bridge_restarted_mid_run("b");
}
