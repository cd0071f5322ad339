//! The real master and slave processes over iceoryx2, against the in-process
//! reference simulation: equal sample for sample.

use std::path::{Path, PathBuf};
use std::time::Duration;
use tandem::loop_sim::{Dimensions, LoopSimulation};
use tandem::run_config::RunConfig;
use tandem::{Config, FingerprintCheck};
use tandem_testkit::{
    Launch, Master, MasterReport, Scratch, Slave, SlaveReport, assert_refused, edited, read_report,
};

const LIMIT: Duration = Duration::from_secs(120);

fn reference_csv(config: &Config, gains: &str) -> Vec<String> {
    let gains = tandem::gains::resolve(
        &tandem::gains::GainSource::Preset(gains.into()),
        &config.plant,
        FingerprintCheck::Enforce,
    )
    .unwrap();
    let run = RunConfig::of_plant_file(*config).unwrap();
    let dims = Dimensions::of(&run);
    let k = nalgebra::DMatrix::from_row_slice(1, 4, gains.k.as_slice());
    std::iter::once(dims.csv_header())
        .chain(LoopSimulation::new(&run, &k).map(|t| dims.csv_row(&t)))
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

/// Runs a slave and a master (the given master flags on the scratch's run
/// id); returns the slave's report and its trace.
fn run_pair(
    scratch: &Scratch,
    gains: &str,
    master: Master,
    duration: f64,
) -> (SlaveReport, PathBuf) {
    let trace = scratch.path("trace.csv");
    let slave_json = scratch.path("slave.json");
    let master_json = scratch.path("master.json");
    let mut slave = Slave {
        duration: Some(duration),
        watchdog_periods: Some(1000),
        trace: Some(trace.clone()),
        ..Slave::preset(&scratch.id, gains).writing_stats(&slave_json)
    }
    .spawn();
    let mut master = Master {
        duration: Some(duration),
        ..master.writing_stats(&master_json)
    }
    .spawn();
    assert!(master.wait(LIMIT).success(), "master failed");
    assert!(slave.wait(LIMIT).success(), "slave failed");
    let master_report: MasterReport = read_report(&master_json);
    assert!(!master_report.peer_lost);
    (read_report(&slave_json), trace)
}

fn lockstep(scratch: &Scratch) -> Master {
    Master {
        lockstep: true,
        ..Master::new(&scratch.id)
    }
}

#[test]
fn lockstep_run_equals_the_reference_sample_for_sample() {
    let scratch = Scratch::new("lockstep");
    let (stats, trace) = run_pair(&scratch, "paper", lockstep(&scratch), 20.0);
    assert_eq!(stats.counters.cycles, 20_001);
    assert_eq!(stats.counters.lost_samples, 0);
    assert_trace_equals_reference(&trace, &Config::default(), "paper");
}

#[test]
fn real_time_run_loses_nothing_and_equals_the_reference() {
    let scratch = Scratch::new("realtime");
    let (stats, trace) = run_pair(&scratch, "comparison", Master::new(&scratch.id), 2.0);
    assert_eq!(stats.counters.cycles, 2_001);
    assert_eq!(stats.counters.lost_samples, 0, "{stats:?}");
    let mut config = Config::default();
    config.timing.duration_s = 2.0;
    assert_trace_equals_reference(&trace, &config, "comparison");
    assert_eq!(stats.latency_us.count, 2_001);
    assert!(stats.latency_us.p50_us > 0.0);
    assert!(stats.cpu_percent > 0.0);
}

#[test]
fn concurrent_runs_with_different_ids_do_not_collide() {
    let pair = |name: &'static str, gains: &'static str| {
        std::thread::spawn(move || {
            let scratch = Scratch::new(name);
            let (stats, trace) = run_pair(&scratch, gains, lockstep(&scratch), 5.0);
            (scratch, stats, trace)
        })
    };
    let (a, b) = (
        pair("concurrent-a", "paper"),
        pair("concurrent-b", "comparison"),
    );
    let (_scratch_a, stats_a, trace_a) = a.join().unwrap();
    let (_scratch_b, stats_b, trace_b) = b.join().unwrap();
    let mut config = Config::default();
    config.timing.duration_s = 5.0;
    assert_eq!(stats_a.counters.cycles, 5_001);
    assert_eq!(stats_b.counters.cycles, 5_001);
    assert_trace_equals_reference(&trace_a, &config, "paper");
    assert_trace_equals_reference(&trace_b, &config, "comparison");
}

#[test]
fn sigterm_finishes_the_cycle_and_exits_zero() {
    let scratch = Scratch::new("sigterm");
    let slave_json = scratch.path("slave.json");
    let master_json = scratch.path("master.json");
    let mut slave = Slave {
        // Every tick answered needs no spurious safe mode on a VM stall.
        watchdog_periods: Some(1000),
        ..Slave::paper(&scratch.id).writing_stats(&slave_json)
    }
    .spawn();
    let mut master = Master::new(&scratch.id).writing_stats(&master_json).spawn();
    std::thread::sleep(Duration::from_millis(1500));
    master.signal(libc::SIGTERM);
    assert!(master.wait(LIMIT).success());
    assert!(
        slave.wait(LIMIT).success(),
        "slave ends on the master's final sample"
    );
    let master_report: MasterReport = read_report(&master_json);
    assert!(master_report.stopped_by_signal);
    let cycles = master_report.counters.cycles;
    assert!(cycles > 100 && cycles < 20_001, "{cycles}");
    let slave_report: SlaveReport = read_report(&slave_json);
    assert_eq!(
        slave_report.counters.cycles, cycles,
        "the slave answered every tick"
    );

    // SIGINT to a waiting slave: statistics, exit 0.
    let lone_run = Scratch::new("sigint-slave");
    let mut lone = Slave::paper(&lone_run.id).spawn();
    std::thread::sleep(Duration::from_millis(500));
    lone.signal(libc::SIGINT);
    assert!(lone.wait(LIMIT).success());
}

#[test]
fn a_missing_master_is_peer_lost() {
    let scratch = Scratch::new("no-master");
    let out = Slave {
        start_timeout: Some(0.3),
        ..Slave::paper(&scratch.id)
    }
    .output();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(5), "{stderr}");
    assert!(stderr.contains("no master sample"));
    let out = Master {
        lockstep: true,
        wait_timeout: Some(0.3),
        ..Master::new(&scratch.id)
    }
    .output();
    assert_eq!(
        out.status.code(),
        Some(5),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
}

#[test]
fn bad_input_exits_2_with_the_reason() {
    let scratch = Scratch::new("bad-input");
    let other_plant = scratch.file(
        "other.toml",
        "[plant]\nm1 = 50.0\nm2 = 1.0\nc = 2.0\nc1 = 2.0\nk = 10.0\nk2 = 10.0\nd2 = 0.01\n",
    );
    let malformed = scratch.file("malformed.toml", "[loop\nrate_hz = 1000.0\n");
    let unknown = scratch.file(
        "unknown.toml",
        "[loop]\nrate_hz = 1000.0\nduration_s = 1.0\nturbo = true\n",
    );
    let slave = |edit: &dyn Fn(&mut Slave)| edited(Slave::paper(&scratch.id), edit);
    let master = |edit: &dyn Fn(&mut Master)| edited(Master::new(&scratch.id), edit);
    assert_refused(&slave(&|s| s.preset = Some("fast".into())), "--preset");
    assert_refused(&slave(&|s| s.preset = None), "--gains");
    assert_refused(
        &slave(&|s| {
            s.preset = None;
            s.gains = Some("no/such.toml".into());
        }),
        "no/such.toml",
    );
    assert_refused(
        &slave(&|s| s.run.config = Some(other_plant.clone())),
        "made for plant",
    );
    assert_refused(&slave(&|s| s.run.run_id = Some("a/b".into())), "--run-id");
    assert_refused(&master(&|m| m.rate = Some(0.0)), "loop.rate_hz");
    assert_refused(&master(&|m| m.duration = Some(-1.0)), "loop.duration_s");
    assert_refused(
        &master(&|m| m.run.config = Some("no/such/config.toml".into())),
        "no/such/config.toml",
    );
    assert_refused(
        &master(&|m| m.run.config = Some(malformed.clone())),
        "malformed.toml",
    );
    assert_refused(&slave(&|s| s.run.config = Some(unknown.clone())), "turbo");
}

#[test]
fn a_slave_with_another_scenario_refuses_the_master() {
    let scratch = Scratch::new("scenario");
    let faster = scratch.file("fast.toml", "[loop]\nrate_hz = 2000.0\nduration_s = 1.0\n");
    let mut slave = edited(Slave::paper(&scratch.id), |s| s.run.config = Some(faster)).spawn();
    let mut master = Master {
        duration: Some(1.0),
        ..Master::new(&scratch.id)
    }
    .spawn();
    assert_eq!(slave.wait(LIMIT).code(), Some(2));
    assert!(
        master.wait(LIMIT).success(),
        "the master never depends on the slave"
    );
}
