//! The recorder end to end: real master, slave and recorder processes.

mod common;

use std::path::{Path, PathBuf};
use std::time::Duration;
use tandem_format::metadata;
use tandem_format::read::Recording;
use tandem_format::schema;
use tandem_format::tick_proto;
use tandem_runtime::transport::{self, Transport};
use tandem_runtime::wire::RunId;
use tandem_testkit::{
    Launch, Master, MasterReport, Recorder, Report, Scratch, Slave, SlaveReport, exclusive,
    read_report,
};

const LIMIT: Duration = Duration::from_secs(120);

/// Recorder, slave, master (waiting for both subscribers) on `duration`
/// seconds of the scenario; returns the scratch (it holds the file) and the file.
fn record_run(test: &str, gains: &str, lockstep: bool, duration: f64) -> (Scratch, PathBuf) {
    let _machine = exclusive();
    let scratch = Scratch::new(test);
    let file = scratch.path(&format!("{gains}.mcap"));
    let mut recorder = Recorder {
        preset: Some(gains.into()),
        ..Recorder::new(&scratch.id, file.clone())
    }
    .spawn();
    let mut slave = Slave {
        duration: Some(duration),
        ..Slave::preset(&scratch.id, gains)
    }
    .spawn();
    let mut master = Master {
        duration: Some(duration),
        wait_subscribers: Some(2),
        lockstep,
        ..Master::new(&scratch.id)
    }
    .spawn();
    assert!(master.wait(LIMIT).success());
    assert!(slave.wait(LIMIT).success());
    assert!(recorder.wait(LIMIT).success(), "recorder ends with the run");
    (scratch, file)
}

/// The real-time defaults, recorded, the master waiting for both subscribers.
fn recorded_defaults(scratch: &Scratch, file: &Path, duration: f64) -> [tandem_testkit::Proc; 3] {
    let recorder = Recorder::new(&scratch.id, file.to_path_buf()).spawn();
    let slave = Slave::paper(&scratch.id).spawn();
    let master = Master {
        duration: Some(duration),
        wait_subscribers: Some(2),
        ..Master::new(&scratch.id)
    }
    .spawn();
    [recorder, slave, master]
}

#[test]
fn a_recorded_lockstep_run_equals_the_reference() {
    let (_scratch, file) = record_run("rec-lockstep", "paper", true, 5.0);
    let recording = Recording::load(&file).unwrap();
    common::recorded::assert_equals_reference(&recording, "paper", 5.0);
    let gains_meta = &recording.metadata["tandem.gains"];
    assert_eq!(gains_meta["method"], "preset:paper");
    assert!(recording.metadata[metadata::RUN].contains_key(metadata::RUN_CONFIG));
    assert_eq!(
        recording.metadata["tandem.recorder"]["recorder_lost_master"],
        "0"
    );
    assert!(
        recording
            .events
            .iter()
            .any(|e| e.message.contains("run complete"))
    );
    assert!(
        recording.master_stats.iter().any(|s| s.last),
        "master's final stats"
    );
    assert!(
        recording.slave_stats.iter().any(|s| s.last),
        "slave's final stats"
    );
}

/// Waits until the recorder of `run` reports `ticks` master samples
/// written: by then it has received on all its ports, so every peer is
/// connected (a recorder stopped before that may never be, see
/// `a_stopped_recorder_...`).
fn await_recorder_progress(run: &str, ticks: u64) {
    let observer = Transport::open(&RunId::new(run).unwrap(), "test-observer").unwrap();
    let progress = transport::subscriber(&observer.recorder_progress().unwrap(), 16).unwrap();
    let started = std::time::Instant::now();
    loop {
        while let Some(p) = transport::take(&progress).unwrap() {
            if p.master_ticks >= ticks {
                return;
            }
        }
        assert!(
            started.elapsed() < LIMIT,
            "the recorder never wrote {ticks} ticks"
        );
        std::thread::sleep(Duration::from_millis(1));
    }
}

/// A recorder stopped from outside for longer than the slave's patience:
/// the lockstep master stops waiting for it while the slave still waits
/// for the master, and the master's loop neither allocates nor faults
/// (it connected to the recorder's progress reports before the loop), and
/// the samples the recorder could not keep are counted as lost.
#[test]
fn a_stopped_recorder_costs_a_lockstep_run_neither_its_slave_nor_an_allocation() {
    let _machine = exclusive();
    let scratch = Scratch::new("rec-stopped");
    let (master_json, slave_json) = (scratch.path("master.json"), scratch.path("slave.json"));
    let file = scratch.path("stopped.mcap");
    let mut recorder = Recorder::new(&scratch.id, file.clone()).spawn();
    let run = scratch.id.clone();
    let mut slave = Slave {
        duration: Some(30.0),
        ..Slave::paper(&scratch.id)
    }
    .writing_stats(&slave_json)
    .spawn();
    let mut master = Master {
        duration: Some(30.0),
        wait_subscribers: Some(2),
        lockstep: true,
        ..Master::new(&scratch.id)
    }
    .writing_stats(&master_json)
    .spawn();
    // Stopped early: a lockstep run is faster than real time, and the
    // master waits for a recorder 2048 ticks behind.
    await_recorder_progress(&run, 100);
    recorder.signal(libc::SIGSTOP);
    // Well over the default peer timeout (2 s) of master and slave, so the
    // master's wait for the recorder runs out whenever it began.
    std::thread::sleep(Duration::from_millis(5000));
    recorder.signal(libc::SIGCONT);
    assert!(master.wait(LIMIT).success(), "the master finishes the run");
    assert!(slave.wait(LIMIT).success(), "the slave was not lost");
    let _ = recorder.wait(LIMIT);
    let master: MasterReport = read_report(&master_json);
    let slave: SlaveReport = read_report(&slave_json);
    assert_eq!(master.counters.cycles, 30_001);
    assert!(master.recorder_dropped, "the stopped recorder was let go");
    assert_eq!(slave.counters.safe_ticks, 0);
    // Connecting to the recorder inside the loop faulted 1287 pages; a
    // couple may remain, from chunks first touched while the stopped
    // recorder holds its whole buffer (2 seen in 1 of 5 runs).
    assert_eq!(master.usage.loop_allocations, 0);
    assert!(
        master.usage.loop_page_faults < 100,
        "master loop page faults {}",
        master.usage.loop_page_faults
    );
    // What the stopped recorder could not keep is counted, not hidden.
    assert_every_tick_recorded_or_lost(&file, 30_001);
}

/// On both streams, every one of `ticks` is in the file or counted lost.
/// Returns the samples recorded per stream.
fn assert_every_tick_recorded_or_lost(file: &Path, ticks: u64) -> [u64; 2] {
    let recording = Recording::load(file).unwrap();
    let summary = &recording.metadata["tandem.recorder"];
    let recorded = [recording.master.len() as u64, recording.slave.len() as u64];
    for (stream, recorded) in ["master", "slave"].into_iter().zip(recorded) {
        let lost: u64 = summary[&format!("recorder_lost_{stream}")].parse().unwrap();
        let events: Vec<&str> = recording
            .events
            .iter()
            .map(|e| e.message.as_str())
            .collect();
        assert_eq!(
            recorded + lost,
            ticks,
            "{stream}: recorded + lost; events {events:#?}"
        );
    }
    recorded
}

#[test]
fn a_recorder_stopped_as_it_starts_still_gets_both_streams_of_a_short_lockstep_run() {
    let _machine = exclusive();
    let scratch = Scratch::new("rec-stopped-at-start");
    let file = scratch.path("stopped-at-start.mcap");
    let mut recorder = Recorder::new(&scratch.id, file.clone()).spawn();
    // Its master subscriber is the last port it opens: once it is there,
    // the recorder is stopped before it ever receives.
    let observer = Transport::open(&RunId::new(&scratch.id).unwrap(), "test-observer").unwrap();
    let master_service = observer.master_service().unwrap();
    let started = std::time::Instant::now();
    while transport::subscriber_count(&master_service) < 1 {
        assert!(started.elapsed() < LIMIT, "the recorder never subscribed");
        std::thread::sleep(Duration::from_micros(200));
    }
    recorder.signal(libc::SIGSTOP);
    let mut slave = Slave {
        duration: Some(2.0),
        ..Slave::paper(&scratch.id)
    }
    .spawn();
    let mut master = Master {
        duration: Some(2.0),
        wait_subscribers: Some(2),
        lockstep: true,
        ..Master::new(&scratch.id)
    }
    .spawn();
    // Longer than the whole lockstep run takes when nothing holds it back
    // (well under a second here), shorter than the master's --wait-timeout.
    std::thread::sleep(Duration::from_millis(3000));
    recorder.signal(libc::SIGCONT);
    assert!(master.wait(LIMIT).success());
    assert!(slave.wait(LIMIT).success());
    assert!(recorder.wait(LIMIT).success());
    // Before the master waited for the recorder, its publishers and the
    // slave's came and went while it was stopped: 0 slave samples, 0 lost.
    let recorded = assert_every_tick_recorded_or_lost(&file, 2001);
    assert_eq!(recorded, [2001, 2001], "nothing lost: the master waited");
}

/// Each message against its channel's schema as the file holds it, the way
/// Foxglove takes it: JSON by its JSON Schema, protobuf by the message
/// type's descriptor (every field of the type on the wire, with its wire
/// type, nothing else).
#[test]
fn every_message_validates_against_its_channel_schema() {
    let (_scratch, file) = record_run("rec-schema", "comparison", true, 2.0);
    let bytes = std::fs::read(&file).unwrap();
    let mut seen = std::collections::BTreeSet::new();
    let mut checks = std::collections::BTreeMap::new();
    for message in mcap::MessageStream::new(&bytes).unwrap() {
        let message = message.unwrap();
        let channel = &message.channel;
        let schema = channel.schema.as_ref().expect("every channel has a schema");
        let check = checks.entry(channel.topic.clone()).or_insert_with(|| {
            common::schema_check::SchemaCheck::of(&schema.encoding, &schema.name, &schema.data)
        });
        if let Err(error) = check.validate(&message.data) {
            panic!("{}: a message fails its schema: {error}", channel.topic);
        }
        seen.insert(channel.topic.clone());
    }
    let per_tick = [tick_proto::MASTER_TICK, tick_proto::SLAVE_TICK];
    let stats = [schema::MASTER_STATS, schema::SLAVE_STATS, schema::EVENTS];
    for topic in per_tick.into_iter().chain(stats) {
        assert!(seen.contains(topic), "no message on {topic}");
    }
}

#[test]
fn sigkill_loses_at_most_250_ms_and_the_rest_stays_readable() {
    let _machine = exclusive();
    let scratch = Scratch::new("rec-kill");
    let file = scratch.path("killed.mcap");
    let [mut recorder, mut slave, mut master] = recorded_defaults(&scratch, &file, 4.0);
    std::thread::sleep(Duration::from_millis(2500));
    let killed_at = tandem_recorder::sink::unix_ns();
    recorder.signal(libc::SIGKILL);
    let _ = recorder.wait(LIMIT);
    assert!(master.wait(LIMIT).success(), "the loop does not care");
    assert!(slave.wait(LIMIT).success());

    let recording = Recording::load(&file).unwrap();
    assert!(!recording.complete());
    assert!(
        recording.master.len() > 500,
        "{} master samples",
        recording.master.len()
    );
    let missing_ms = (killed_at as f64 - recording.last_publish_ns as f64) / 1e6;
    assert!(missing_ms <= 250.0, "{missing_ms} ms lost");
    // Everything that was read is contiguous from the start.
    for (k, m) in recording.master.iter().enumerate() {
        assert_eq!(m.seq, k as u64);
    }
    let out = Report {
        files: vec![file.clone()],
        out: Some(scratch.path("report")),
        json: false,
    }
    .output();
    common::exit::assert_exit("tandem-recorder report", tandem_cli::Exit::Incomplete, &out);
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(stdout.contains("cut short after tick"), "{stdout}");
    assert!(stdout.contains("report.md"), "the intact part is reported");
}

#[test]
fn report_writes_the_table_and_the_papers_figures() {
    let (scratch, paper) = record_run("rec-report-a", "paper", true, 20.0);
    let (_other, comparison) = record_run("rec-report-b", "comparison", true, 20.0);
    let out_dir = scratch.path("report");
    let out = Report {
        files: vec![paper, comparison],
        out: Some(out_dir.clone()),
        json: true,
    }
    .output();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let report: tandem_analysis::figures::ReportOutput =
        serde_json::from_slice(&out.stdout).expect("report --json is a ReportOutput");
    assert_eq!(report.runs.len(), 2);
    let (p, c) = (&report.runs[0], &report.runs[1]);
    assert!(p.final_error < 1e-10);
    assert!(c.final_error > 0.1);
    assert!(p.settling_time_s.unwrap() < 5.0);
    assert!(
        c.settling_time_s.is_none(),
        "the comparison gain never settles within 20 s"
    );
    assert!(p.ise < c.ise);
    assert_eq!(p.lost_samples, 0);
    assert!(p.peak_abs_v > c.peak_abs_v);
    assert_eq!(report.table, out_dir.join("report.md"));
    assert_eq!(report.plots.len(), 10, "{:?}", report.plots);
    for name in [
        "paper-fig4",
        "paper-fig5",
        "comparison-fig4",
        "comparison-fig5",
        "fig6",
    ] {
        let path = out_dir.join(format!("{name}.png"));
        let bytes = std::fs::read(&path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
        assert_eq!(&bytes[1..4], b"PNG", "{name}");
        assert!(bytes.len() > 10_000, "{name} looks empty");
        let texts = common::svg::texts(&out_dir.join(format!("{name}.svg")));
        assert!(texts.iter().any(|t| t == "t (s)"), "{name}: {texts:?}");
    }
    let fig4 = common::svg::texts(&out_dir.join("paper-fig4.svg"));
    for label in [
        "position (m)",
        "velocity (m/s)",
        "p1 master (m)",
        "v2 slave (m/s)",
    ] {
        assert!(
            fig4.iter().any(|t| t == label),
            "fig4 lacks {label:?}: {fig4:?}"
        );
    }
    let fig5 = common::svg::texts(&out_dir.join("paper-fig5.svg"));
    for label in [
        "force (N)",
        "u, the master's drive (N)",
        "v, the slave's control law (N)",
    ] {
        assert!(
            fig5.iter().any(|t| t == label),
            "fig5 lacks {label:?}: {fig5:?}"
        );
    }
    let fig6 = common::svg::texts(&out_dir.join("fig6.svg"));
    assert!(
        fig6.iter()
            .any(|t| *t == tandem_analysis::signals::Signals::family().error_axis),
        "{fig6:?}"
    );
    for run in &report.runs {
        assert!(
            fig6.contains(&run.legend()),
            "fig6 lacks {:?}: {fig6:?}",
            run.legend()
        );
        let bound = run.error_bound.expect("both gains are certified at 1 kHz");
        assert!(
            fig6.iter().any(|t| t.contains(&bound.describe())),
            "{fig6:?}"
        );
        assert_bound_holds(&run.path, bound);
    }
    let decades: Vec<&String> = fig6.iter().filter(|t| t.starts_with("1e")).collect();
    assert!(decades.len() >= 10, "every decade labelled: {decades:?}");
    let table = std::fs::read_to_string(out_dir.join("report.md")).unwrap();
    assert!(table.contains("| figure | paper | comparison |"));
}

/// The certified bound lies above |e| at every point Fig. 6 draws of the
/// recording, and above every recorded |e|.
fn assert_bound_holds(path: &str, bound: tandem_analysis::error_bound::ErrorBound) {
    let recording = Recording::load(Path::new(path)).unwrap();
    let curves = tandem_analysis::plots::Curves::of(&recording);
    let plotted = curves.error_points();
    assert!(plotted.len() > 1000, "{path}: {} points", plotted.len());
    let worst = plotted
        .iter()
        .map(|&(t, e)| e / bound.at(t))
        .fold(0.0, f64::max);
    assert!(worst <= 1.0, "{path}: |e| / bound reaches {worst}");
    let recorded = recording.error.iter().map(|e| e.norm / bound.at(e.t));
    assert!(recorded.fold(0.0, f64::max) <= 1.0, "{path}");
}

#[test]
fn report_rejects_bad_files_with_exit_2() {
    let scratch = Scratch::new("rec-bad");
    let not_mcap = scratch.file("not.mcap", "hello, this is not an mcap file");
    let empty = scratch.file("empty.mcap", "");
    for (path, needle) in [
        (not_mcap.as_path(), "not an MCAP file"),
        (empty.as_path(), "not an MCAP file"),
        (Path::new("no/such/run.mcap"), "no/such/run.mcap"),
    ] {
        let out = Report {
            files: vec![path.to_path_buf()],
            out: Some(scratch.dir.clone()),
            json: false,
        }
        .output();
        assert_eq!(out.status.code(), Some(2));
        assert!(String::from_utf8_lossy(&out.stderr).contains(needle));
    }
    let out = Recorder::new(&scratch.id, "/no/such/dir/x.mcap".into()).output();
    assert_ne!(out.status.code(), Some(0));
    assert!(String::from_utf8_lossy(&out.stderr).contains("/no/such/dir/x.mcap"));
}

#[test]
fn a_file_missing_its_last_byte_is_reported_cut_short() {
    let (_scratch, file) = record_run("rec-last-byte", "paper", true, 1.0);
    let mut bytes = std::fs::read(&file).unwrap();
    assert!(Recording::parse(&bytes, &file).unwrap().complete());
    bytes.pop();
    let cut = Recording::parse(&bytes, &file).unwrap();
    assert!(!cut.complete(), "one byte short is not complete");
    assert!(cut.damage.unwrap().why.contains("end magic"));
    assert_eq!(cut.master.len(), 1001, "the intact part is still read");
}

/// Foxglove plots by log time: each sample needs its own, ordered on its
/// channel, and never before its publish time (a real-time run with the
/// defaults, where the recorder drains only every 10 ms).
#[test]
fn every_sample_has_its_own_ordered_log_time() {
    let _machine = exclusive();
    let scratch = Scratch::new("rec-times");
    let file = scratch.path("times.mcap");
    for mut process in recorded_defaults(&scratch, &file, 3.0) {
        assert!(process.wait(LIMIT).success());
    }
    let recording = Recording::load_with_raw(&file).unwrap();
    let mut by_topic: std::collections::BTreeMap<&str, Vec<u64>> = Default::default();
    for message in &recording.raw {
        assert!(
            message.publish_time <= message.log_time,
            "{}: published at {} after its log time {}",
            message.topic,
            message.publish_time,
            message.log_time
        );
        by_topic
            .entry(message.topic.as_str())
            .or_default()
            .push(message.log_time);
    }
    for topic in [tick_proto::MASTER_TICK, tick_proto::SLAVE_TICK] {
        let times = &by_topic[topic];
        assert!(times.len() >= 3000, "{topic}: {} messages", times.len());
        let mut distinct = times.clone();
        distinct.dedup();
        assert_eq!(distinct.len(), times.len(), "{topic}: shared log times");
    }
    for (topic, times) in &by_topic {
        assert!(
            times.windows(2).all(|w| w[0] <= w[1]),
            "{topic}: log times go backwards"
        );
    }
}

/// `./run.sh` is never a silent terminal: the recorder's status line, plain
/// in a log (stderr is a pipe here), ends with the run's last sim time.
#[test]
fn progress_lines_say_sim_time_of_total_error_and_misses() {
    let _machine = exclusive();
    let scratch = Scratch::new("rec-progress");
    let recorder = Recorder {
        progress: true,
        duration: Some(2.0),
        ..Recorder::new(&scratch.id, scratch.path("progress.mcap"))
    }
    .command()
    .stdout(std::process::Stdio::null())
    .stderr(std::process::Stdio::piped())
    .spawn()
    .unwrap();
    let mut slave = Slave::paper(&scratch.id).spawn();
    let mut master = Master {
        duration: Some(2.0),
        wait_subscribers: Some(2),
        ..Master::new(&scratch.id)
    }
    .spawn();
    assert!(master.wait(LIMIT).success());
    assert!(slave.wait(LIMIT).success());
    let out = recorder.wait_with_output().unwrap();
    assert!(out.status.success());
    let stderr = String::from_utf8_lossy(&out.stderr);
    let lines: Vec<&str> = stderr
        .lines()
        .filter(|l| l.starts_with("progress: "))
        .collect();
    assert!(lines.len() >= 2, "a first and a last line: {stderr}");
    let last = lines.last().unwrap();
    assert!(
        last.starts_with("progress: t = 2.0 of 2 s, |e| = "),
        "{last}"
    );
    assert!(last.contains("deadline misses ") && last.contains("recorder lost 0"));
    assert!(
        !stderr.contains('\r'),
        "no in-place redraw outside a terminal"
    );
}
