//! Faults of the loop on the flags a user gets by default: a master that
//! dies or stalls, a second master on the same run id, signals in safe mode.

use std::path::Path;
use std::time::Duration;
use tandem_testkit::{
    Launch, Master, Recorder, Scratch, Slave, SlaveReport, assert_refused, edited, read_report,
    shared_memory_of,
};

/// Long enough for any run here to end by itself; a process still running
/// then is a hang, and the test fails on it.
const LIMIT: Duration = Duration::from_secs(60);

/// The slave a user gets, writing its statistics.
fn default_slave(scratch: &Scratch, stats: &Path) -> Slave {
    Slave::paper(&scratch.id).writing_stats(stats)
}

fn master(scratch: &Scratch, duration: f64) -> Master {
    Master {
        duration: Some(duration),
        ..Master::new(&scratch.id)
    }
}

#[test]
fn a_killed_master_means_safe_ticks_once_a_period_then_exit_5() {
    let scratch = Scratch::new("fault-dead-master");
    let stats_path = scratch.path("slave.json");
    let mut slave = default_slave(&scratch, &stats_path).spawn();
    let mut master = master(&scratch, 20.0).spawn();
    std::thread::sleep(Duration::from_millis(1500));
    master.signal(libc::SIGKILL);
    let _ = master.wait(LIMIT);
    let status = slave.wait(LIMIT);
    assert_eq!(status.code(), Some(5), "the slave reports its lost master");
    let stats: SlaveReport = read_report(&stats_path);
    assert!(stats.peer_lost);
    // The default --peer-timeout-ms 2000 at 1 kHz: 2000 safe ticks on the
    // slave's own clock (it catches up after a late wake-up), one more for
    // the tick that finds the timeout passed. A VM stall before the kill
    // may have tripped the watchdog earlier too: that adds its own ticks.
    let (safe_ticks, trips) = (stats.counters.safe_ticks, stats.counters.watchdog_trips);
    assert!(trips >= 1);
    assert!(
        (2000..=2001 + 100 * (trips - 1)).contains(&safe_ticks),
        "safe ticks {safe_ticks} over a 2 s peer timeout at 1 kHz ({trips} trips)"
    );
}

#[test]
fn sigterm_in_safe_mode_stops_the_slave_with_its_figures() {
    let scratch = Scratch::new("fault-safe-sigterm");
    let stats_path = scratch.path("slave.json");
    let mut slave = default_slave(&scratch, &stats_path).spawn();
    let mut master = master(&scratch, 20.0).spawn();
    std::thread::sleep(Duration::from_millis(1000));
    master.signal(libc::SIGKILL);
    let _ = master.wait(LIMIT);
    std::thread::sleep(Duration::from_millis(500));
    slave.signal(libc::SIGTERM);
    assert!(
        slave.wait(LIMIT).success(),
        "SIGTERM in safe mode is a clean stop"
    );
    let stats: SlaveReport = read_report(&stats_path);
    assert!(stats.stopped_by_signal);
    assert!(!stats.peer_lost, "stopped before the peer timeout");
    assert!(stats.counters.safe_ticks >= 400);
}

#[test]
fn a_stalled_master_is_ridden_out_in_safe_mode() {
    let scratch = Scratch::new("fault-stall");
    let stats_path = scratch.path("slave.json");
    let mut slave = default_slave(&scratch, &stats_path).spawn();
    let mut master = master(&scratch, 6.0).spawn();
    std::thread::sleep(Duration::from_millis(1500));
    master.signal(libc::SIGSTOP);
    std::thread::sleep(Duration::from_millis(200));
    master.signal(libc::SIGCONT);
    assert!(master.wait(LIMIT).success());
    assert!(slave.wait(LIMIT).success(), "the slave follows on");
    let stats: SlaveReport = read_report(&stats_path);
    assert!(stats.counters.watchdog_trips >= 1);
    // The stall's ticks were covered by safe ticks; the master's late
    // samples for them are recognised, not applied twice: every tick is
    // answered exactly once, by an answer or a safe tick.
    let safe_ticks = stats.counters.safe_ticks;
    assert!(safe_ticks >= 150, "safe ticks {safe_ticks}");
    assert!(stats.counters.stale_samples >= 1);
    assert_eq!(stats.counters.cycles + safe_ticks, 6001);
    assert_eq!(stats.counters.lost_samples, 0);
    assert_eq!(stats.final_t, Some(6.0), "it answered the final tick");
}

#[test]
fn a_second_master_on_the_same_run_id_is_refused_naming_the_first() {
    let scratch = Scratch::new("fault-two-masters");
    let stats_path = scratch.path("slave.json");
    let mut slave = default_slave(&scratch, &stats_path).spawn();
    let mut first = master(&scratch, 4.0).spawn();
    std::thread::sleep(Duration::from_millis(800));
    let second = master(&scratch, 4.0).output();
    let stderr = String::from_utf8_lossy(&second.stderr);
    assert_eq!(second.status.code(), Some(2), "{stderr}");
    assert!(
        stderr.contains(&format!("pid {}", first.id())),
        "names the running master: {stderr}"
    );
    assert!(first.wait(LIMIT).success());
    assert!(slave.wait(LIMIT).success());
    let stats: SlaveReport = read_report(&stats_path);
    assert_eq!(stats.counters.resyncs, 0, "one stream only");
    assert_eq!(stats.final_t, Some(4.0), "it followed the first to its end");
}

#[test]
fn absurd_flags_exit_2_naming_the_flag_before_anything_is_created() {
    let scratch = Scratch::new("absurd-flags");
    let missing = scratch.path("no-such-dir").join("out");
    let trace = scratch.path("t.csv");
    let mcap = scratch.path("x.mcap");
    let huge = scratch.file(
        "huge.toml",
        &tandem::config::PAPER_TOML.replace("k = 10.0 ", "k = 1e300 "),
    );
    let tiny = scratch.file(
        "tiny.toml",
        &tandem::config::PAPER_TOML.replace("m2 = 1.0", "m2 = 1e-320"),
    );
    let master = |edit: &dyn Fn(&mut Master)| edited(Master::new(&scratch.id), edit);
    let slave = |edit: &dyn Fn(&mut Slave)| edited(Slave::paper(&scratch.id), edit);
    for timeout in [f64::INFINITY, 1e30, -1.0, f64::NAN] {
        assert_refused(
            &master(&|m| m.wait_timeout = Some(timeout)),
            "--wait-timeout",
        );
    }
    assert_refused(
        &master(&|m| m.run.stats_json = Some(missing.clone())),
        "--stats-json",
    );
    for quantile in [0.2, 1.0, f64::NAN] {
        assert_refused(
            &slave(&|s| s.run.wait_quantile = Some(quantile)),
            "--wait-quantile",
        );
    }
    assert_refused(
        &master(&|m| {
            m.run.spin_us = Some(100);
            m.run.wait_quantile = Some(0.9);
        }),
        "--wait-quantile",
    );
    assert_refused(&master(&|m| m.run.config = Some(huge.clone())), "plant");
    assert_refused(
        &slave(&|s| s.start_timeout = Some(f64::INFINITY)),
        "--start-timeout",
    );
    assert_refused(
        &slave(&|s| s.watchdog_periods = Some(0)),
        "--watchdog-periods",
    );
    // Text no typed field can hold: the binary's parser must name the flag.
    assert_refused(
        &slave(&|s| s.run.raw = vec!["--deadline-us=1e30".into()]),
        "--deadline-us",
    );
    assert_refused(
        &slave(&|s| s.run.raw = vec!["--peer-timeout-ms=-1".into()]),
        "--peer-timeout-ms",
    );
    assert_refused(
        &slave(&|s| {
            s.duration = Some(1e7);
            s.trace = Some(trace.clone());
        }),
        "--trace",
    );
    assert_refused(&slave(&|s| s.trace = Some(missing.clone())), "--trace");
    assert_refused(&slave(&|s| s.run.config = Some(tiny.clone())), "plant");
    assert_refused(
        &Recorder {
            idle_timeout: Some(1e20),
            ..Recorder::new(&scratch.id, mcap.clone())
        },
        "--idle-timeout",
    );
    assert!(!trace.exists());
    assert!(!mcap.exists(), "refused before creating the file");
    assert_eq!(
        shared_memory_of(&scratch.id),
        Vec::<String>::new(),
        "no shared memory left"
    );
}
#[test]
fn gains_is_always_a_file_and_preset_always_a_name() {
    let scratch = Scratch::new("gains-rule");
    // A file named like a preset, holding no gains: --gains must read it
    // (and refuse it), never take the preset of that name.
    scratch.file("comparison", "not a gains file\n");
    let by_file = Slave {
        gains: Some("comparison".into()),
        ..Slave::new(&scratch.id)
    };
    let out = by_file
        .command()
        .current_dir(&scratch.dir)
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{stderr}");
    assert!(stderr.contains("gains file comparison"), "{stderr}");
    assert_refused(
        &Slave::preset(&scratch.id, "./comparison"),
        "--preset must be one of",
    );
}

#[test]
fn a_recording_over_an_open_file_is_narrowed_to_0640() {
    use std::os::unix::fs::PermissionsExt;
    let scratch = Scratch::new("rec-perm");
    let file = scratch.file("run.mcap", "old");
    std::fs::set_permissions(&file, std::fs::Permissions::from_mode(0o666)).unwrap();
    let mut recorder = Recorder::new(&scratch.id, file.clone()).spawn();
    let mut master = master(&scratch, 1.0).spawn();
    assert!(master.wait(LIMIT).success());
    assert!(recorder.wait(LIMIT).success());
    let mode = std::fs::metadata(&file).unwrap().permissions().mode() & 0o777;
    assert_eq!(mode, 0o640, "{mode:o}");
}

#[test]
fn a_clean_run_leaves_nothing_in_shared_memory() {
    let scratch = Scratch::new("clean-shm");
    let mut slave = default_slave(&scratch, &scratch.path("slave.json")).spawn();
    let mut master = master(&scratch, 1.0).spawn();
    assert!(master.wait(LIMIT).success());
    assert!(slave.wait(LIMIT).success());
    assert_eq!(shared_memory_of(&scratch.id), Vec::<String>::new());
}

#[test]
fn a_diverging_gain_stops_the_slave_before_nan_is_sent() {
    let scratch = Scratch::new("diverge");
    // A finite, destabilizing gain: |v| overflows within seconds.
    let fingerprint = tandem::PlantParams::PAPER.fingerprint();
    let gains = scratch.file(
        "unstable.toml",
        &format!("method = \"theorem\"\nK = [1e6, 1e6, 1e6, 1e6]\nplant_fingerprint = \"{fingerprint}\"\n"),
    );
    let mut master = Master {
        lockstep: true,
        ..master(&scratch, 20.0)
    }
    .spawn();
    let out = Slave {
        gains: Some(gains),
        ..Slave::new(&scratch.id)
    }
    .output();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(
        out.status.code(),
        Some(1),
        "a diverged loop is a runtime failure: {stderr}"
    );
    assert!(stderr.contains("diverged at tick"), "{stderr}");
    let _ = master.wait(LIMIT);
}

#[test]
fn another_users_run_id_is_refused_naming_the_owner() {
    // Needs a second user: root runs the test and starts the master as
    // `nobody` with runuser (both on this VM and in CI).
    assert!(
        tandem_testkit::users::is_root(),
        "this test runs as root (it switches user)"
    );
    let scratch = Scratch::new("other-user");
    let mut slave = default_slave(&scratch, &scratch.path("slave.json")).spawn();
    std::thread::sleep(Duration::from_millis(500));
    let out = tandem_testkit::users::command_as("nobody", &scratch.id, &master(&scratch, 1.0))
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{stderr}");
    assert!(
        stderr.contains("belongs to another user (uid 0)"),
        "{stderr}"
    );
    slave.signal(libc::SIGTERM);
    assert!(slave.wait(LIMIT).success());
}

#[test]
fn a_lockstep_master_short_of_subscribers_says_how_many_it_has() {
    // The slave subscribes; the recorder it also waits for never comes.
    let scratch = Scratch::new("lockstep-short");
    let mut slave = default_slave(&scratch, &scratch.path("slave.json")).spawn();
    let run = tandem_runtime::wire::RunId::new(&scratch.id).unwrap();
    let observer = tandem_runtime::transport::Transport::open(&run, "test-observer").unwrap();
    let service = observer.master_service().unwrap();
    let started = std::time::Instant::now();
    while tandem_runtime::transport::subscriber_count(&service) < 1 {
        assert!(started.elapsed() < LIMIT, "the slave never subscribed");
        std::thread::sleep(Duration::from_millis(5));
    }
    let out = Master {
        lockstep: true,
        wait_subscribers: Some(2),
        wait_timeout: Some(1.0),
        ..master(&scratch, 1.0)
    }
    .output();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(5), "{stderr}");
    assert!(stderr.contains("1 of 2 subscribers within 1 s"), "{stderr}");
    slave.signal(libc::SIGTERM);
    assert!(slave.wait(LIMIT).success());
}
