//! Every field of every launcher is a flag its binary knows: a flag renamed
//! in a binary fails here, not as a confusing exit 2 in some other test.

use std::ffi::OsString;
use std::path::PathBuf;
use tandem_launch::launch::{Launch, LoopFlags, Master, Probe, Recorder, Report, Slave, WaitKind};

fn flag_names(argv: &[OsString]) -> Vec<String> {
    argv.iter()
        .filter_map(|word| word.to_str())
        .filter(|word| word.starts_with("--"))
        .map(|word| word.split('=').next().unwrap().to_string())
        .collect()
}

fn help(binary: &str, subcommand: Option<&str>) -> String {
    let mut command = std::process::Command::new(tandem_launch::binaries::path(binary));
    command.args(subcommand).arg("--help");
    let out = command.output().unwrap();
    assert!(out.status.success(), "{binary} --help");
    String::from_utf8(out.stdout).unwrap()
}

fn assert_known(binary: &str, subcommand: Option<&str>, argv: Vec<OsString>) {
    let help = help(binary, subcommand);
    let names = flag_names(&argv);
    assert!(!names.is_empty());
    for name in names {
        assert!(
            help.contains(&format!("{name} "))
                || help.contains(&format!("{name}\n"))
                || help.contains(&format!("{name} <")),
            "{binary} has no flag {name}:\n{help}"
        );
    }
}

fn every_loop_flag() -> LoopFlags {
    LoopFlags {
        run_id: Some("x".into()),
        config: Some(PathBuf::from("c.toml")),
        stats_json: Some(PathBuf::from("s.json")),
        wait: Some(WaitKind::Fixed),
        spin_us: Some(1),
        wait_quantile: Some(0.9),
        rt_priority: Some(1),
        cpu: Some(0),
        no_mlockall: true,
        hold_cpu_dma_latency: true,
        raw: Vec::new(),
    }
}

#[test]
fn every_master_and_slave_field_is_a_flag_of_the_binary() {
    let master = Master {
        run: every_loop_flag(),
        rate: Some(1.0),
        duration: Some(1.0),
        lockstep: true,
        wait_subscribers: Some(1),
        wait_timeout: Some(1.0),
        peer_timeout_ms: Some(1),
    };
    assert_known("tandem-master", None, master.argv());
    let slave = Slave {
        run: every_loop_flag(),
        gains: Some(PathBuf::from("g.toml")),
        preset: Some("paper".into()),
        allow_plant_mismatch: true,
        rate: Some(1.0),
        duration: Some(1.0),
        deadline_us: Some(1),
        trace: Some(PathBuf::from("t.csv")),
        start_timeout: Some(1.0),
        watchdog_periods: Some(1),
        safe_input: Some("zero".into()),
        late_input: Some(tandem_runtime::late_input::LateInput::Hold),
        peer_timeout_ms: Some(1),
    };
    assert_known("tandem-slave", None, slave.argv());
}

#[test]
fn every_recorder_and_probe_field_is_a_flag_of_the_binary() {
    let recorder = Recorder {
        output: PathBuf::from("o.mcap"),
        run_id: Some("x".into()),
        config: Some(PathBuf::from("c.toml")),
        rate: Some(1.0),
        gains: Some(PathBuf::from("g.toml")),
        preset: Some("paper".into()),
        allow_plant_mismatch: true,
        idle_timeout: Some(1.0),
        start_timeout: Some(1.0),
        live: Some("127.0.0.1:8765".into()),
        progress: true,
        duration: Some(2.0),
        split_seconds: Some(60.0),
        format: Some("protobuf".into()),
    };
    assert_known("tandem-recorder", Some("record"), recorder.argv());
    let report = Report {
        files: vec![PathBuf::from("a.mcap")],
        out: Some(PathBuf::from("r")),
        json: true,
    };
    assert_known("tandem-recorder", Some("report"), report.argv());
    let probe = Probe {
        rate: Some(1.0),
        seconds: Some(1.0),
        wait: Some(WaitKind::Fixed),
        spin_us: Some(1),
        wait_quantile: Some(0.9),
        phase: Some(0.5),
        every: Some(2),
        stall_us: Some(1),
        cpus: vec![0, 1],
        no_mlockall: true,
        quiet: true,
        rt_priority: Some(1),
        hold_cpu_dma_latency: true,
        json: Some(PathBuf::from("p.json")),
    };
    assert_known("tandem-probe", None, probe.argv());
}

#[test]
fn values_go_out_joined_so_negative_numbers_reach_the_binary() {
    let master = Master {
        wait_timeout: Some(-1.0),
        rate: Some(f64::NAN),
        ..Master::default()
    };
    let argv = master.argv();
    assert!(
        argv.contains(&OsString::from("--wait-timeout=-1")),
        "{argv:?}"
    );
    assert!(argv.contains(&OsString::from("--rate=NaN")), "{argv:?}");
}
