//! Foxglove as its users meet it, checked with the libraries the app itself
//! uses (node scripts under foxglove/check): a recorded file, and the live
//! view with real protocol clients, one of them stalled and one killed.

use std::io::{BufRead, BufReader};
use std::process::{Command, Stdio};
use std::sync::mpsc::{Receiver, channel};
use std::time::Duration;
use tandem_format::read::Recording;
use tandem_format::tick_channels::TickChannels;
use tandem_testkit::{Launch, Master, Proc, Recorder, Scratch, Slave, exclusive, node};

const LIMIT: Duration = Duration::from_secs(120);
/// The run of the live test: 5 s at the default 1 kHz.
const SECONDS: f64 = 5.0;
const TICKS: u64 = 5001;

fn workspace_file(relative: &str) -> std::path::PathBuf {
    std::path::PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("..")
        .join(relative)
}

/// Slave and master on the defaults for `SECONDS`, the master waiting for
/// the slave and the recorder.
fn run_loop(scratch: &Scratch) {
    let mut slave = Slave::paper(&scratch.id).spawn();
    let mut master = Master {
        duration: Some(SECONDS),
        wait_subscribers: Some(2),
        ..Master::new(&scratch.id)
    }
    .spawn();
    assert!(master.wait(LIMIT).success());
    assert!(slave.wait(LIMIT).success());
}

/// A recording as a user makes it (format v2): every `/master/tick` and
/// `/slave/tick` message decoded from its channel's descriptor set the way
/// Foxglove's viewers decode it, every field of its type on the wire; the
/// shipped layout is what `tandem-recorder layout` writes for it, and every
/// path of it is a field there.
#[test]
fn a_real_time_recording_passes_foxglove_s_own_reader_and_schemas() {
    let _machine = exclusive();
    let scratch = Scratch::new("fox-file");
    let file = scratch.path("run.mcap");
    let mut recorder = Recorder::new(&scratch.id, file.clone()).spawn();
    run_loop(&scratch);
    assert!(recorder.wait(LIMIT).success());
    let shipped = workspace_file("foxglove/tandem-layout.json");
    let out = check_recording(&file, &shipped);
    assert_succeeded(&out);
    let summary: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(summary["protobufMessages"], 2 * TICKS, "{summary}");
    let written = write_layout(&file, &scratch.path("layout.json"));
    let shipped = std::fs::read_to_string(shipped).unwrap();
    assert_eq!(
        written, shipped,
        "the shipped layout is the one for this run"
    );
    // A Plot path Foxglove's syntax cannot address, or one naming no field
    // of the recording's type, fails the check naming it.
    for (bad, why) in [
        ("/master/tick.state.x.1 [m]", "not a message path"),
        ("/slave/tick.error.nrm", "error.nrm"),
    ] {
        let layout = scratch.path("bad-layout.json");
        std::fs::write(&layout, shipped.replacen("/master/tick.state.p1", bad, 1)).unwrap();
        let out = check_recording(&file, &layout);
        let said = String::from_utf8_lossy(&out.stdout);
        assert!(!out.status.success(), "{bad} passed: {said}");
        assert!(said.contains(bad) && said.contains(why), "{said}");
    }
}

/// `tandem-recorder layout FILE -o TO`: the layout it wrote.
fn write_layout(file: &std::path::Path, to: &std::path::Path) -> String {
    let written = Command::new(tandem_testkit::binaries::path("tandem-recorder"))
        .args([
            "layout".as_ref(),
            file.as_os_str(),
            "-o".as_ref(),
            to.as_os_str(),
        ])
        .output()
        .unwrap();
    assert_succeeded(&written);
    std::fs::read_to_string(to).unwrap()
}

/// Format v1 for a user who asks for JSON (`--format json`): Foxglove's
/// reader and its JSON Schemas, with v1's layout, which is also what
/// `tandem-recorder layout` writes for it.
#[test]
fn a_v1_recording_passes_foxglove_s_reader_with_v1_s_layout() {
    let _machine = exclusive();
    let scratch = Scratch::new("fox-v1");
    let file = scratch.path("run.mcap");
    let mut recorder = Recorder {
        format: Some("json".into()),
        ..Recorder::new(&scratch.id, file.clone())
    }
    .spawn();
    run_loop(&scratch);
    assert!(recorder.wait(LIMIT).success());
    let v1_layout = workspace_file("foxglove/tandem-layout-v1.json");
    assert_succeeded(&check_recording(&file, &v1_layout));
    let written = write_layout(&file, &scratch.path("layout.json"));
    assert_eq!(written, std::fs::read_to_string(v1_layout).unwrap());
    let bad = scratch.path("bad-layout.json");
    std::fs::write(
        &bad,
        written.replacen("/master/state.p1", "/master/state.x1", 1),
    )
    .unwrap();
    let out = check_recording(&file, &bad);
    let said = String::from_utf8_lossy(&out.stdout);
    assert!(!out.status.success(), "a misspelt path passed: {said}");
    assert!(said.contains("/master/state has no field"), "{said}");
}

/// A recording of the first v2 (tests/fixtures/recordings-v2-latency-us,
/// its latencies µs doubles): `tandem-recorder layout` plots the latencies
/// it has, and Foxglove's reader finds every field that layout plots, where
/// today's layout (ns) would find none of them.
#[test]
fn the_layout_of_a_first_v2_recording_plots_its_latencies_in_us() {
    let scratch = Scratch::new("fox-v2-us");
    let file = workspace_file("tests/fixtures/recordings-v2-latency-us/paper.mcap");
    let written = write_layout(&file, &scratch.path("layout.json"));
    let shipped = std::fs::read_to_string(workspace_file("foxglove/tandem-layout.json")).unwrap();
    let in_us = (shipped.replace("latency_ns\"", "latency_us\""))
        .replace("Loop timing per tick (ns)", "Loop timing per tick (µs)");
    assert_eq!(written, in_us);
    assert_succeeded(&check_recording(&file, &scratch.path("layout.json")));
    let out = check_recording(&file, &workspace_file("foxglove/tandem-layout.json"));
    let said = String::from_utf8_lossy(&out.stdout);
    assert!(!out.status.success(), "ns paths on a µs recording: {said}");
    assert!(said.contains("latency_ns"), "{said}");
}

/// The message path parser of the checks against Foxglove's documented
/// forms (`foxglove/check/message_path.test.mjs`, node's own test runner).
#[test]
fn the_layout_check_parses_foxglove_s_documented_message_paths() {
    let out = node::script("--test")
        .arg("message_path.test.mjs")
        .output()
        .expect("node runs");
    assert_succeeded(&out);
}

/// `check_recording.mjs FILE LAYOUT`: Foxglove's reader, the schemas and
/// the layout's panels and paths.
fn check_recording(file: &std::path::Path, layout: &std::path::Path) -> std::process::Output {
    node::script("check_recording.mjs")
        .arg(file)
        .arg(layout)
        .arg(workspace_file("format/src/foxglove_log.schema.json"))
        .output()
        .expect("node runs")
}

fn assert_succeeded(out: &std::process::Output) {
    assert!(
        out.status.success(),
        "{}{}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
}

/// A live client: its stdout lines arrive on the receiver.
struct Client {
    process: Proc,
    lines: Receiver<String>,
}

/// A live client of the recorder on `port` that subscribes once `channels`
/// channels are advertised.
fn client(port: u16, channels: usize) -> Client {
    let mut child = node::script("live_client.mjs")
        .arg(format!("ws://127.0.0.1:{port}"))
        .arg("20")
        .arg(channels.to_string())
        .stdout(Stdio::piped())
        .spawn()
        .expect("node runs");
    let stdout = child.stdout.take().unwrap();
    let (send, lines) = channel();
    std::thread::spawn(move || {
        for line in BufReader::new(stdout).lines().map_while(Result::ok) {
            let _ = send.send(line);
        }
    });
    Client {
        process: Proc::new("live_client.mjs", child),
        lines,
    }
}

impl Client {
    fn next_line(&self) -> String {
        self.lines
            .recv_timeout(Duration::from_secs(30))
            .expect("a line from the live client")
    }
}

fn free_port() -> u16 {
    let listener = std::net::TcpListener::bind("127.0.0.1:0").unwrap();
    listener.local_addr().unwrap().port()
}

/// The scheduling policy of every thread of `pid` (field 41 of its stat).
fn thread_policies(pid: u32) -> Vec<u32> {
    let mut policies = Vec::new();
    for task in std::fs::read_dir(format!("/proc/{pid}/task")).unwrap() {
        let stat = std::fs::read_to_string(task.unwrap().path().join("stat")).unwrap();
        let after_name = &stat[stat.rfind(')').unwrap() + 2..];
        let policy = after_name.split(' ').nth(41 - 3).unwrap().parse().unwrap();
        policies.push(policy);
    }
    policies
}

#[test]
fn a_live_client_sees_every_channel_while_a_stalled_and_a_dead_one_cost_nothing() {
    let _machine = exclusive();
    let scratch = Scratch::new("fox-live");
    let file = scratch.path("live.mcap");
    let port = free_port();
    let mut recorder = Recorder {
        live: Some(format!("127.0.0.1:{port}")),
        ..Recorder::new(&scratch.id, file.clone())
    }
    .spawn();
    // What the recorder serves by default: v2's channels for the paper.
    let model = tandem::run_config::RunConfig::paper();
    let v2 = tandem_format::tick_format::TickFormat::V2Protobuf;
    let specs = TickChannels::of(v2, model.model()).unwrap().specs();
    let watcher = client(port, specs.len());
    let stalled = client(port, specs.len());
    let mut vanished = client(port, specs.len());
    let subscribed = format!("subscribed {}", specs.len());
    for c in [&watcher, &stalled, &vanished] {
        let line = c.next_line();
        assert!(line.starts_with(&subscribed), "{line}");
    }
    stalled.process.signal(libc::SIGSTOP);
    vanished.process.signal(libc::SIGKILL);
    let _ = vanished.process.wait(LIMIT);
    let policies = thread_policies(recorder.id());
    assert!(
        policies.iter().all(|&p| p == libc::SCHED_IDLE as u32),
        "recorder thread policies {policies:?}, all should be SCHED_IDLE"
    );

    run_loop(&scratch);
    assert!(
        recorder.wait(LIMIT).success(),
        "the recorder ends with the run"
    );
    stalled.process.signal(libc::SIGCONT);
    let summary: serde_json::Value = serde_json::from_str(&watcher.next_line()).unwrap();

    let advertised: Vec<(String, String, String)> = summary["advertised"]
        .as_array()
        .unwrap()
        .iter()
        .map(|c| {
            let field = |k: &str| c[k].as_str().unwrap().to_string();
            (field("topic"), field("schemaName"), field("schemaEncoding"))
        })
        .collect();
    for spec in &specs {
        let (topic, name, encoding) = (spec.topic, spec.schema_name, spec.schema_encoding);
        assert!(
            advertised.contains(&(topic.into(), name.into(), encoding.into())),
            "{topic} not advertised as {name} ({encoding}): {advertised:?}"
        );
    }
    let ticks = summary["received"]["/slave/tick"].as_u64().unwrap_or(0);
    assert!(
        ticks * 100 >= TICKS * 95,
        "{ticks} of {TICKS} /slave/tick messages live: {summary}"
    );
    assert_eq!(summary["invalid"], serde_json::json!({}), "{summary}");
    assert_eq!(summary["backwards"], serde_json::json!({}), "{summary}");

    let recording = Recording::load(&file).unwrap();
    assert!(recording.complete());
    let counts = &recording.metadata["tandem.recorder"];
    assert_eq!(counts["recorder_lost_master"], "0");
    assert_eq!(counts["recorder_lost_slave"], "0");
    assert_eq!(recording.error.len() as u64, TICKS);
}

#[test]
fn a_live_address_that_is_taken_is_refused_naming_the_flag() {
    let scratch = Scratch::new("fox-taken");
    let listener = std::net::TcpListener::bind("127.0.0.1:0").unwrap();
    let port = listener.local_addr().unwrap().port();
    let out = Recorder {
        live: Some(format!("127.0.0.1:{port}")),
        idle_timeout: Some(1.0),
        ..Recorder::new(&scratch.id, scratch.path("taken.mcap"))
    }
    .output();
    assert_eq!(out.status.code(), Some(2), "{out:?}");
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(stderr.contains("--live"), "{stderr}");
}

#[test]
fn a_live_address_that_does_not_parse_is_refused() {
    let scratch = Scratch::new("fox-bad");
    let out = Command::new(tandem_testkit::binaries::path("tandem-recorder"))
        .args(["record", "-o"])
        .arg(scratch.path("x.mcap"))
        .args(["--live", "localhost:port"])
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("--live"));
}
