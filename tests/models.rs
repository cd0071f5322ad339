//! Any model in the loop: the real master and slave processes on a model
//! file (Chua's circuit; the four-mass chain, the largest model the
//! samples carry) in real time at 1 kHz, against the in-process reference
//! loop, and two processes on different models refusing each other.

mod common;

use common::exit::assert_exit;
use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::Duration;
use tandem::loop_sim::{Dimensions, LoopSimulation};
use tandem::run_config::RunConfig;
use tandem_cli::Exit;
use tandem_testkit::{
    Launch, Master, MasterReport, Recorder, Scratch, Slave, SlaveReport, edited, read_report,
};

const LIMIT: Duration = Duration::from_secs(120);

fn config(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../config")
        .join(name)
}

/// Theorem 4.1's gain for the config's model, as a user makes it.
fn theorem_gain(scratch: &Scratch, config: &Path) -> PathBuf {
    let gains = scratch.path("gains.toml");
    let synth = tandem_testkit::binaries::path("tandem-synth");
    let output = Command::new(synth)
        .args(["solve", "--method", "theorem", "--config"])
        .arg(config)
        .arg("--output")
        .arg(&gains)
        .output()
        .unwrap();
    assert!(output.status.success(), "{output:?}");
    gains
}

/// A real-time run of `seconds` on the config's model: the slave's report,
/// the master's, and the trace checked against the reference row by row.
fn real_time_run(test: &str, name: &str, seconds: f64) -> (SlaveReport, MasterReport) {
    let scratch = Scratch::new(test);
    let path = config(name);
    let gains = theorem_gain(&scratch, &path);
    let (trace, slave_json, master_json) = (
        scratch.path("trace.csv"),
        scratch.path("slave.json"),
        scratch.path("master.json"),
    );
    let _machine = tandem_testkit::exclusive();
    let mut slave = edited(Slave::new(&scratch.id), |s| {
        s.run.config = Some(path.clone());
        s.gains = Some(gains.clone());
        s.duration = Some(seconds);
        s.trace = Some(trace.clone());
        // This VM stalls a process past 3 periods now and then, and the
        // slave's default watchdog then ticks safe mode on its own, which
        // the reference does not: this test is about the arithmetic (as
        // the paper's real-time test is); the chaos test checks safe mode.
        s.watchdog_periods = Some(1000);
    })
    .writing_stats(&slave_json)
    .spawn();
    let mut master = edited(Master::new(&scratch.id), |m| {
        m.run.config = Some(path.clone());
        m.duration = Some(seconds);
    })
    .writing_stats(&master_json)
    .spawn();
    assert!(master.wait(LIMIT).success(), "master failed");
    assert!(slave.wait(LIMIT).success(), "slave failed");
    let mut run = RunConfig::load_or_paper(Some(&path)).unwrap();
    run.timing_mut().duration_s = seconds;
    let model = run.model();
    let k = tandem::pwa_gains::ModelGains::load(&gains, &model)
        .unwrap()
        .k;
    let dims = Dimensions::of(&run);
    let want: Vec<String> = std::iter::once(dims.csv_header())
        .chain(LoopSimulation::new(&run, &k).map(|t| dims.csv_row(&t)))
        .collect();
    let text = std::fs::read_to_string(&trace).unwrap();
    let got: Vec<&str> = text.lines().collect();
    assert_eq!(got.len(), want.len(), "rows of {}", trace.display());
    for (i, (g, w)) in got.iter().zip(&want).enumerate() {
        assert_eq!(g, w, "row {i} differs from the reference");
    }
    (read_report(&slave_json), read_report(&master_json))
}

fn assert_clean(slave: &SlaveReport, master: &MasterReport, ticks: u64) {
    assert_eq!(slave.counters.cycles, ticks, "{slave:?}");
    assert_eq!(slave.counters.lost_samples, 0, "{slave:?}");
    assert_eq!(slave.counters.safe_ticks, 0, "{slave:?}");
    assert_eq!(master.counters.cycles, ticks);
    assert_eq!(
        slave.usage.loop_allocations, 0,
        "the slave's loop allocates"
    );
    assert_eq!(
        master.usage.loop_allocations, 0,
        "the master's loop allocates"
    );
    assert!(slave.object_certified, "{}", slave.certificate);
    assert!(slave.counters.crossings > 0 && master.counters.crossings > 0);
}

#[test]
fn chua_s_circuit_runs_in_real_time_as_the_reference_does_bit_for_bit() {
    let (slave, master) = real_time_run("model-chua", "chua.toml", 5.0);
    assert_clean(&slave, &master, 5_001);
    // |e(0)| = 0.83; the gain's certified rate 0.70/s takes e^-3.5 = 1/33
    // of it off in 5 s (1.4e-2 seen): the slave synchronizes.
    let error = slave.final_error_norm.unwrap();
    assert!(error < 0.83 / 10.0, "|e(5 s)| = {error:e}");
}

#[test]
fn the_largest_model_runs_at_1_khz_with_nothing_lost_bit_for_bit() {
    let (slave, master) = real_time_run("model-chain", "chain.toml", 5.0);
    assert_clean(&slave, &master, 5_001);
    assert_eq!(slave.rate_hz, 1000.0);
}

/// The process stopped with exit 2 naming the samples' model and its own.
fn assert_refused_naming_both(process: &mut tandem_testkit::Proc, theirs: &str, ours: &str) {
    let status = process.wait(LIMIT);
    let stderr = process.stderr_text();
    assert_eq!(status.code(), Some(2), "{stderr}");
    assert!(
        stderr.contains(&format!("another model ({theirs}"))
            && stderr.contains(&format!("ours: {ours}")),
        "{stderr}"
    );
}

#[test]
fn master_and_slave_on_different_models_refuse_each_other_naming_both() {
    let scratch = Scratch::new("model-foreign");
    let chua = config("chua.toml");
    let gains = theorem_gain(&scratch, &chua);
    let mut slave = edited(Slave::new(&scratch.id), |s| {
        s.run.config = Some(chua.clone());
        s.gains = Some(gains.clone());
    })
    .spawn_piped();
    let mut master = edited(Master::new(&scratch.id), |m| m.duration = Some(2.0)).spawn();
    assert_refused_naming_both(&mut slave, "4 states, 1 input", "3 states, 1 input");
    assert!(
        master.wait(LIMIT).success(),
        "the master never depends on the slave"
    );
}

#[test]
fn a_model_s_slave_refuses_a_preset_and_a_gain_of_another_model() {
    let scratch = Scratch::new("model-gains");
    let chua = config("chua.toml");
    let chain_gains = theorem_gain(&scratch, &config("chain.toml"));
    let preset = edited(Slave::paper(&scratch.id), |s| {
        s.run.config = Some(chua.clone())
    });
    tandem_testkit::assert_refused(&preset, "takes a gains file");
    let none = edited(Slave::new(&scratch.id), |s| {
        s.run.config = Some(chua.clone())
    });
    tandem_testkit::assert_refused(&none, "needs --gains FILE");
    let foreign = edited(Slave::new(&scratch.id), |s| {
        s.run.config = Some(chua.clone());
        s.gains = Some(chain_gains.clone());
    });
    tandem_testkit::assert_refused(&foreign, "chain");
}

#[test]
fn a_recorder_of_the_paper_s_family_refuses_a_model_s_samples_naming_both() {
    let scratch = Scratch::new("model-recorder");
    let chua = config("chua.toml");
    let gains = theorem_gain(&scratch, &chua);
    let file = scratch.path("run.mcap");
    let _machine = tandem_testkit::exclusive();
    let mut recorder = Recorder::new(&scratch.id, file.clone()).spawn_piped();
    let mut slave = edited(Slave::new(&scratch.id), |s| {
        s.run.config = Some(chua.clone());
        s.gains = Some(gains.clone());
        s.duration = Some(2.0);
    })
    .spawn();
    let mut master = edited(Master::new(&scratch.id), |m| {
        m.run.config = Some(chua.clone());
        m.duration = Some(2.0);
    })
    .spawn();
    assert_refused_naming_both(&mut recorder, "3 states, 1 input", "4 states, 1 input");
    assert!(
        master.wait(LIMIT).success(),
        "the loop does not depend on it"
    );
    assert!(slave.wait(LIMIT).success());
    let bytes = std::fs::read(&file).unwrap();
    let summary = mcap::Summary::read(&bytes)
        .unwrap()
        .expect("a finished file");
    let stats = summary.stats.as_ref().expect("statistics");
    let on_sample_channels = |(id, n): (&u16, &u64)| {
        let topic = summary.channels[id].topic.as_str();
        let of_a_sample = !topic.ends_with("/stats") && topic != "/events";
        of_a_sample.then_some(*n)
    };
    let samples: u64 = (stats.channel_message_counts.iter())
        .filter_map(on_sample_channels)
        .sum();
    let topics: Vec<&str> = (summary.channels.values())
        .map(|c| c.topic.as_str())
        .collect();
    assert_eq!(
        samples, 0,
        "no sample of another model recorded: {topics:?}"
    );
}

/// Records `seconds` of a real-time run of the config's model.
fn record_model_run(scratch: &Scratch, name: &str, seconds: f64) -> PathBuf {
    let path = config(name);
    let gains = theorem_gain(scratch, &path);
    let file = scratch.path("run.mcap");
    let _machine = tandem_testkit::exclusive();
    let mut recorder = edited(Recorder::new(&scratch.id, file.clone()), |r| {
        r.config = Some(path.clone());
        r.gains = Some(gains.clone());
    })
    .spawn();
    let mut slave = edited(Slave::new(&scratch.id), |s| {
        s.run.config = Some(path.clone());
        s.gains = Some(gains.clone());
        s.duration = Some(seconds);
    })
    .spawn();
    let mut master = edited(Master::new(&scratch.id), |m| {
        m.run.config = Some(path.clone());
        m.duration = Some(seconds);
        m.wait_subscribers = Some(2);
    })
    .spawn();
    assert!(master.wait(LIMIT).success());
    assert!(slave.wait(LIMIT).success());
    assert!(recorder.wait(LIMIT).success(), "the recorder failed");
    file
}

#[test]
fn a_model_s_recording_names_its_states_and_every_message_fits_its_schema() {
    let scratch = Scratch::new("model-recording");
    let file = record_model_run(&scratch, "chua.toml", 2.0);
    let bytes = std::fs::read(&file).unwrap();
    let mut validators = std::collections::BTreeMap::new();
    let mut per_topic = std::collections::BTreeMap::<String, u64>::new();
    for message in mcap::MessageStream::new(&bytes).unwrap() {
        let message = message.unwrap();
        let channel = &message.channel;
        let validator = validators.entry(channel.topic.clone()).or_insert_with(|| {
            let schema = channel.schema.as_ref().expect("a schema per channel");
            let schema: serde_json::Value = serde_json::from_slice(&schema.data).unwrap();
            jsonschema::validator_for(&schema).unwrap()
        });
        let value: serde_json::Value = serde_json::from_slice(&message.data).unwrap();
        if let Err(error) = validator.validate(&value) {
            panic!("{}: {value} fails its schema: {error}", channel.topic);
        }
        if channel.topic == "/master/state" && !per_topic.contains_key("/master/state") {
            let fields: Vec<&str> = value
                .as_object()
                .unwrap()
                .keys()
                .map(String::as_str)
                .collect();
            assert_eq!(fields, ["t", "seq", "x1", "x2", "x3", "v", "mode", "flags"]);
        }
        *per_topic.entry(channel.topic.clone()).or_default() += 1;
    }
    for topic in [
        "/master/state",
        "/slave/state",
        "/sync/error",
        "/slave/control",
        "/loop/timing",
    ] {
        assert_eq!(per_topic.get(topic), Some(&2001), "{topic}: {per_topic:?}");
    }
    let info = tandem_format::read::header(&file).unwrap();
    let run = &info.metadata[tandem_format::metadata::RUN];
    assert_eq!(run[tandem_format::metadata::RUN_MODEL], "chua");
    let model_file =
        std::fs::read(Path::new(env!("CARGO_MANIFEST_DIR")).join("../models/chua.toml")).unwrap();
    assert_eq!(
        info.attachments["model.toml"], model_file,
        "the model file is attached"
    );
    assert!(info.attachments.contains_key("gains.toml"));
    // report and verify say what they cannot do yet, naming the model.
    let recorder = tandem_testkit::binaries::path("tandem-recorder");
    let report = Command::new(&recorder)
        .arg("report")
        .arg(&file)
        .output()
        .unwrap();
    assert_eq!(report.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&report.stderr).contains("a recording of model chua"));
    let verify = Command::new(&recorder)
        .arg("verify")
        .arg(&file)
        .output()
        .unwrap();
    assert!(!verify.status.success());
    assert!(
        String::from_utf8_lossy(&verify.stdout).contains("a recording of model chua"),
        "{verify:?}"
    );
}

#[test]
fn a_model_s_layout_plots_its_fields_and_its_recording_passes_foxglove_s_checks() {
    let scratch = Scratch::new("model-foxglove");
    let file = record_model_run(&scratch, "chain.toml", 2.0);
    let layout = scratch.path("layout.json");
    let recorder = tandem_testkit::binaries::path("tandem-recorder");
    let write_layout = |file: &Path, to: &Path| {
        (Command::new(&recorder)
            .arg("layout")
            .arg(file)
            .arg("-o")
            .arg(to))
        .output()
        .unwrap()
    };
    assert_exit(
        "tandem-recorder layout",
        Exit::Ok,
        &write_layout(&file, &layout),
    );
    let full = write_layout(&file, Path::new("/dev/full"));
    assert_exit("tandem-recorder layout", Exit::Runtime, &full);
    let not_mcap = scratch.file("not.mcap", "not a recording\n");
    let refused = write_layout(&not_mcap, &scratch.path("no.json"));
    assert_exit("tandem-recorder layout", Exit::Usage, &refused);
    assert!(String::from_utf8_lossy(&refused.stderr).contains("not.mcap"));
    let written: serde_json::Value =
        serde_json::from_slice(&std::fs::read(&layout).unwrap()).unwrap();
    let paths = written["configById"]["Plot!error_components"]["paths"]
        .as_array()
        .unwrap();
    assert_eq!(paths.len(), 8, "one line per state of the chain");
    assert_eq!(paths[7]["value"], "/sync/error.e8");
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("..");
    let check = tandem_testkit::node::script("check_recording.mjs")
        .arg(&file)
        .arg(&layout)
        .arg(root.join("format/src/foxglove_log.schema.json"))
        .output()
        .expect("node runs");
    assert!(
        check.status.success(),
        "{}{}",
        String::from_utf8_lossy(&check.stdout),
        String::from_utf8_lossy(&check.stderr)
    );
}
