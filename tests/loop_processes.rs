//! The real master and slave processes over iceoryx2, against the in-process
//! reference simulation: equal sample for sample.

mod common;

use common::processes::{read_json, run, run_id, scratch, spawn, wait_for};
use std::path::Path;
use std::time::Duration;
use tandem::sim::{Simulation, Tick};
use tandem::{Config, FingerprintCheck};

const LIMIT: Duration = Duration::from_secs(120);

fn reference_csv(config: &Config, gains: &str) -> Vec<String> {
    let gains = tandem::gains::resolve(
        &tandem::gains::GainSource::Preset(gains.into()),
        &config.plant,
        FingerprintCheck::Enforce,
    )
    .unwrap();
    std::iter::once(Tick::CSV_HEADER.to_string())
        .chain(Simulation::new(config, gains.k).map(|t| t.csv_row()))
        .collect()
}

fn assert_trace_equals_reference(trace: &Path, config: &Config, gains: &str) {
    let text = std::fs::read_to_string(trace).unwrap();
    let got: Vec<&str> = text.lines().collect();
    let want = reference_csv(config, gains);
    assert_eq!(got.len(), want.len(), "row count of {}", trace.display());
    for (i, (g, w)) in got.iter().zip(&want).enumerate() {
        assert_eq!(g, w, "row {i} differs");
    }
}

/// Runs a slave and a master with the given extra master flags; returns the
/// slave's stats JSON.
fn run_pair(
    test: &str,
    gains: &str,
    master_flags: &[&str],
    duration: &str,
) -> (serde_json::Value, std::path::PathBuf) {
    let dir = scratch(test);
    let id = run_id(test);
    let trace = dir.join("trace.csv");
    let slave_stats = dir.join("slave.json");
    let master_stats = dir.join("master.json");
    let mut slave = spawn(
        "tandem-slave",
        &[
            "--preset",
            gains,
            "--run-id",
            &id,
            "--duration",
            duration,
            "--watchdog-periods",
            "1000",
            "--trace",
            trace.to_str().unwrap(),
            "--stats-json",
            slave_stats.to_str().unwrap(),
        ],
    );
    let mut args = vec![
        "--run-id",
        &id,
        "--duration",
        duration,
        "--stats-json",
        master_stats.to_str().unwrap(),
    ];
    args.extend_from_slice(master_flags);
    let mut master = spawn("tandem-master", &args);
    assert!(wait_for(&mut master, LIMIT).success(), "master failed");
    assert!(wait_for(&mut slave, LIMIT).success(), "slave failed");
    let master_json = read_json(&master_stats);
    assert_eq!(master_json["peer_lost"], false);
    (read_json(&slave_stats), trace)
}

#[test]
fn lockstep_run_equals_the_reference_sample_for_sample() {
    let (stats, trace) = run_pair("lockstep", "paper", &["--lockstep"], "20");
    assert_eq!(stats["cycles"], 20_001);
    assert_eq!(stats["lost_samples"], 0);
    assert_trace_equals_reference(&trace, &Config::default(), "paper");
}

#[test]
fn real_time_run_loses_nothing_and_equals_the_reference() {
    let (stats, trace) = run_pair("realtime", "comparison", &[], "2");
    assert_eq!(stats["cycles"], 2_001);
    assert_eq!(stats["lost_samples"], 0, "{stats}");
    let mut config = Config::default();
    config.timing.duration_s = 2.0;
    assert_trace_equals_reference(&trace, &config, "comparison");
    let latency = &stats["latency_us"];
    assert_eq!(latency["count"], 2_001);
    assert!(latency["p50_us"].as_f64().unwrap() > 0.0);
    assert!(stats["cpu_percent"].as_f64().unwrap() > 0.0);
}

#[test]
fn concurrent_runs_with_different_ids_do_not_collide() {
    let a = std::thread::spawn(|| run_pair("concurrent-a", "paper", &["--lockstep"], "5"));
    let b = std::thread::spawn(|| run_pair("concurrent-b", "comparison", &["--lockstep"], "5"));
    let (stats_a, trace_a) = a.join().unwrap();
    let (stats_b, trace_b) = b.join().unwrap();
    let mut config = Config::default();
    config.timing.duration_s = 5.0;
    assert_eq!(stats_a["cycles"], 5_001);
    assert_eq!(stats_b["cycles"], 5_001);
    assert_trace_equals_reference(&trace_a, &config, "paper");
    assert_trace_equals_reference(&trace_b, &config, "comparison");
}

#[test]
fn sigterm_finishes_the_cycle_and_exits_zero() {
    let dir = scratch("sigterm");
    let id = run_id("sigterm");
    let slave_stats = dir.join("slave.json");
    let master_stats = dir.join("master.json");
    let mut slave = spawn(
        "tandem-slave",
        &[
            "--preset",
            "paper",
            "--run-id",
            &id,
            "--stats-json",
            slave_stats.to_str().unwrap(),
            // Every tick answered needs no spurious safe mode on a VM stall.
            "--watchdog-periods",
            "1000",
        ],
    );
    let mut master = spawn(
        "tandem-master",
        &[
            "--run-id",
            &id,
            "--stats-json",
            master_stats.to_str().unwrap(),
        ],
    );
    std::thread::sleep(Duration::from_millis(1500));
    // SAFETY: plain kill(2) on our own child.
    unsafe { libc::kill(master.id() as i32, libc::SIGTERM) };
    assert!(wait_for(&mut master, LIMIT).success());
    assert!(
        wait_for(&mut slave, LIMIT).success(),
        "slave ends on the master's final sample"
    );
    let master_json = read_json(&master_stats);
    assert_eq!(master_json["stopped_by_signal"], true);
    let cycles = master_json["cycles"].as_u64().unwrap();
    assert!(cycles > 100 && cycles < 20_001, "{cycles}");
    let slave_json = read_json(&slave_stats);
    assert_eq!(
        slave_json["cycles"].as_u64().unwrap(),
        cycles,
        "the slave answered every tick"
    );

    // SIGINT to a waiting slave: statistics, exit 0.
    let id2 = run_id("sigint-slave");
    let mut lone = spawn("tandem-slave", &["--preset", "paper", "--run-id", &id2]);
    std::thread::sleep(Duration::from_millis(500));
    unsafe { libc::kill(lone.id() as i32, libc::SIGINT) };
    assert!(wait_for(&mut lone, LIMIT).success());
}

#[test]
fn a_missing_master_is_peer_lost() {
    let id = run_id("no-master");
    let out = run(
        "tandem-slave",
        &[
            "--preset",
            "paper",
            "--run-id",
            &id,
            "--start-timeout",
            "0.3",
        ],
    );
    assert_eq!(
        out.status.code(),
        Some(5),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(String::from_utf8_lossy(&out.stderr).contains("no master sample"));
    let out = run(
        "tandem-master",
        &["--run-id", &id, "--lockstep", "--wait-timeout", "0.3"],
    );
    assert_eq!(
        out.status.code(),
        Some(5),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
}

#[test]
fn bad_input_exits_2_with_the_reason() {
    let dir = scratch("bad-input");
    let other_plant = dir.join("other.toml");
    std::fs::write(
        &other_plant,
        "[plant]\nm1 = 50.0\nm2 = 1.0\nc = 2.0\nc1 = 2.0\nk = 10.0\nk2 = 10.0\nd2 = 0.01\n",
    )
    .unwrap();
    let malformed = dir.join("malformed.toml");
    std::fs::write(&malformed, "[loop\nrate_hz = 1000.0\n").unwrap();
    let unknown = dir.join("unknown.toml");
    std::fs::write(
        &unknown,
        "[loop]\nrate_hz = 1000.0\nduration_s = 1.0\nturbo = true\n",
    )
    .unwrap();
    let id = run_id("bad-input");
    let cases: Vec<(&str, Vec<&str>, &str)> = vec![
        (
            "tandem-slave",
            vec!["--preset", "fast", "--run-id", &id],
            "--preset",
        ),
        ("tandem-slave", vec!["--run-id", &id], "--gains"),
        (
            "tandem-slave",
            vec!["--gains", "no/such.toml", "--run-id", &id],
            "no/such.toml",
        ),
        (
            "tandem-slave",
            vec![
                "--preset",
                "paper",
                "--config",
                other_plant.to_str().unwrap(),
                "--run-id",
                &id,
            ],
            "made for plant",
        ),
        (
            "tandem-slave",
            vec!["--preset", "paper", "--run-id", "a/b"],
            "--run-id",
        ),
        (
            "tandem-master",
            vec!["--rate", "0", "--run-id", &id],
            "loop.rate_hz",
        ),
        (
            "tandem-master",
            vec!["--duration=-1", "--run-id", &id],
            "loop.duration_s",
        ),
        (
            "tandem-master",
            vec!["--config", "no/such/config.toml"],
            "no/such/config.toml",
        ),
        (
            "tandem-master",
            vec!["--config", malformed.to_str().unwrap()],
            "malformed.toml",
        ),
        (
            "tandem-slave",
            vec!["--preset", "paper", "--config", unknown.to_str().unwrap()],
            "turbo",
        ),
    ];
    for (binary, args, needle) in cases {
        let out = run(binary, &args);
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(2), "{binary} {args:?}: {stderr}");
        assert!(stderr.contains(needle), "{binary} {args:?}: {stderr}");
    }
}

#[test]
fn a_slave_with_another_scenario_refuses_the_master() {
    let dir = scratch("scenario");
    let id = run_id("scenario");
    let faster = dir.join("fast.toml");
    std::fs::write(&faster, "[loop]\nrate_hz = 2000.0\nduration_s = 1.0\n").unwrap();
    let mut slave = spawn(
        "tandem-slave",
        &[
            "--preset",
            "paper",
            "--run-id",
            &id,
            "--config",
            faster.to_str().unwrap(),
        ],
    );
    let mut master = spawn("tandem-master", &["--run-id", &id, "--duration", "1"]);
    let status = wait_for(&mut slave, LIMIT);
    assert_eq!(status.code(), Some(2));
    assert!(
        wait_for(&mut master, LIMIT).success(),
        "the master never depends on the slave"
    );
}
