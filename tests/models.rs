//! Any model in the loop: the real master and slave processes on a model
//! file (Chua's circuit; the four-mass chain, the largest model the
//! samples carry) in real time at 1 kHz, against the in-process reference
//! loop, and two processes on different models refusing each other.

mod common;

use common::exit::assert_exit;
use std::collections::BTreeMap;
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
    tandem_testkit::binaries::solve_theorem(config, &gains).unwrap();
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
    let k = tandem::pwa_gains::ModelGains::load(&gains, run.model())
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

/// Records `seconds` of a real-time run of the config's model; with
/// `held_stops`, the slave holds late answers (`--late-input hold`) and is
/// stopped from outside that many times for 10 ms, 300 ms apart, from 1 s.
fn record_model_run(scratch: &Scratch, name: &str, seconds: f64, held_stops: usize) -> PathBuf {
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
        // As in `real_time_run`: a stall of this VM past 3 periods would
        // tick safe mode, whose ticks the on-time envelope does not cover,
        // and the report would rightly draw none (the chaos test checks
        // safe mode, on a model too).
        s.watchdog_periods = Some(1000);
        if held_stops > 0 {
            s.late_input = Some(tandem_runtime::late_input::LateInput::Hold);
        }
    })
    .spawn();
    let mut master = edited(Master::new(&scratch.id), |m| {
        m.run.config = Some(path.clone());
        m.duration = Some(seconds);
        m.wait_subscribers = Some(2);
    })
    .spawn();
    if held_stops > 0 {
        std::thread::sleep(Duration::from_secs(1));
    }
    for _ in 0..held_stops {
        let pid = slave.id() as i32;
        // SAFETY: kill(2) with a pid we spawned.
        unsafe { libc::kill(pid, libc::SIGSTOP) };
        std::thread::sleep(Duration::from_millis(10));
        unsafe { libc::kill(pid, libc::SIGCONT) };
        std::thread::sleep(Duration::from_millis(300));
    }
    assert!(master.wait(LIMIT).success());
    assert!(slave.wait(LIMIT).success());
    assert!(recorder.wait(LIMIT).success(), "the recorder failed");
    file
}

/// Every message of `file` validates against its channel's schema; the
/// messages per topic, and the field paths of `/master/tick`'s type.
fn assert_every_message_fits_its_schema(file: &Path) -> (BTreeMap<String, u64>, Vec<String>) {
    use common::schema_check::SchemaCheck;
    use tandem_format::tick_proto::{MASTER_TICK, SLAVE_TICK};
    let bytes = std::fs::read(file).unwrap();
    let mut checks = BTreeMap::new();
    let mut per_topic = BTreeMap::<String, u64>::new();
    for message in mcap::MessageStream::new(&bytes).unwrap() {
        let message = message.unwrap();
        let channel = &message.channel;
        let check = checks.entry(channel.topic.clone()).or_insert_with(|| {
            let schema = channel.schema.as_ref().expect("a schema per channel");
            SchemaCheck::of(&schema.encoding, &schema.name, &schema.data)
        });
        if let Err(error) = check.validate(&message.data) {
            panic!("{}: a message fails its schema: {error}", channel.topic);
        }
        *per_topic.entry(channel.topic.clone()).or_default() += 1;
    }
    for topic in [MASTER_TICK, SLAVE_TICK] {
        assert_eq!(per_topic.get(topic), Some(&2001), "{topic}: {per_topic:?}");
    }
    (per_topic, checks[MASTER_TICK].field_paths())
}

/// `tandem-recorder layout` for `file`, then Foxglove's own reader, ajv
/// against every schema and the layout's panels
/// (`foxglove/check/check_recording.mjs`); the layout written.
fn assert_foxglove_opens_it_with_its_layout(scratch: &Scratch, file: &Path) -> serde_json::Value {
    let layout = scratch.path("layout.json");
    let written = Command::new(tandem_testkit::binaries::path("tandem-recorder"))
        .arg("layout")
        .arg(file)
        .arg("-o")
        .arg(&layout)
        .output()
        .unwrap();
    assert_exit("tandem-recorder layout", Exit::Ok, &written);
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("..");
    let check = tandem_testkit::node::script("check_recording.mjs")
        .arg(file)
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
    serde_json::from_slice(&std::fs::read(&layout).unwrap()).unwrap()
}

#[test]
fn a_model_s_recording_names_its_states_and_every_message_fits_its_schema() {
    let scratch = Scratch::new("model-recording");
    let file = record_model_run(&scratch, "chua.toml", 2.0, 0);
    let (_, master_fields) = assert_every_message_fits_its_schema(&file);
    assert_eq!(
        master_fields,
        [
            "t", "seq", "mode", "flags", "state.x1", "state.x2", "state.x3", "drive.v"
        ]
    );
    let layout = assert_foxglove_opens_it_with_its_layout(&scratch, &file);
    let paths = layout["configById"]["Plot!error_components"]["paths"]
        .as_array()
        .unwrap();
    assert_eq!(paths.len(), 3, "one line per state of Chua's circuit");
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
    assert_verifies_bit_for_bit(&file, 2001);
    assert_reported_with_its_names_inside_its_envelope(&scratch, &file);
    assert_a_changed_value_is_named(&scratch, &file);
}

/// `verify` replays a model's recording from the file alone: ok, every
/// tick identical but those the slave ticked in safe mode (this VM stalls
/// a process past the watchdog's 3 periods now and then), which are named.
fn assert_verifies_bit_for_bit(file: &Path, ticks: u64) {
    let (out, json) = common::recorded::verify(file);
    assert_exit("tandem-recorder verify", Exit::Ok, &out);
    let verdict: tandem_analysis::verify::Verdict =
        serde_json::from_value(json["verdicts"][0].clone()).unwrap();
    let replay = &verdict.replay;
    assert!(replay.identical_where_replayable(), "{json}");
    let skipped: u64 = (replay.not_replayable.iter())
        .inspect(|gap| assert_eq!(gap.reason, "slave in safe mode", "{json}"))
        .map(|gap| gap.to - gap.from + 1)
        .sum();
    assert_eq!(replay.compared + skipped, ticks, "{json}");
    assert!(verdict.timing.object_certified, "{json}");
}

/// `report` draws the model's own states, drive and control with their
/// units, and the error stays under its certified envelope at every point.
fn assert_reported_with_its_names_inside_its_envelope(scratch: &Scratch, file: &Path) {
    let out_dir = scratch.path("report");
    let recorder = tandem_testkit::binaries::path("tandem-recorder");
    let out = Command::new(&recorder)
        .args(["report", "--json", "--out"])
        .arg(&out_dir)
        .arg(file)
        .output()
        .unwrap();
    assert_exit("tandem-recorder report", Exit::Ok, &out);
    let report: tandem_analysis::figures::ReportOutput =
        serde_json::from_slice(&out.stdout).expect("report --json is a ReportOutput");
    let run = &report.runs[0];
    assert!(run.final_error < run.initial_error / 3.0, "{run:?}");
    let Some(bound) = run.error_bound else {
        panic!("no envelope: {:?}", run.error_bound_missing);
    };
    let recording = tandem_format::read::Recording::load(file).unwrap();
    let curves = tandem_analysis::plots::Curves::of(&recording);
    let worst = (curves.error_points().iter())
        .map(|&(t, e)| e / bound.at(t))
        .fold(0.0, f64::max);
    assert!(worst <= 1.0, "|e| / envelope reaches {worst}");
    let texts = |name: &str| common::svg::texts(&out_dir.join(name));
    let fig4 = texts("run-fig4.svg");
    for label in ["x1, x2, x3 (1)", "x1 master (1)", "x3 slave (1)"] {
        assert!(
            fig4.iter().any(|t| t == label),
            "fig4 lacks {label:?}: {fig4:?}"
        );
    }
    let fig5 = texts("run-fig5.svg");
    for label in [
        "v, the master's drive (1)",
        "v, the slave's control of v (1)",
    ] {
        assert!(
            fig5.iter().any(|t| t == label),
            "fig5 lacks {label:?}: {fig5:?}"
        );
    }
    let fig6 = texts("fig6.svg");
    let axis = "‖e‖₂ = ‖y − x‖₂ (x1, x2, x3 in 1)";
    assert!(fig6.iter().any(|t| t == axis), "{fig6:?}");
}

/// One control value changed by a unit in the last place: `verify` says
/// diverged, naming the tick and the model's field.
fn assert_a_changed_value_is_named(scratch: &Scratch, file: &Path) {
    let changed = scratch.path("changed.mcap");
    let nudge = common::recorded::nudge_control_at(1000);
    common::recorded::rewrite(file, &changed, nudge, |_| true);
    let (out, json) = common::recorded::verify(&changed);
    assert_exit("tandem-recorder verify", Exit::Diverged, &out);
    let divergence = &json["verdicts"][0]["replay"]["first_divergence"];
    assert_eq!(divergence["field"], "control.v", "{json}");
    assert_eq!(divergence["topic"], "/slave/tick", "{json}");
}

#[test]
fn a_model_s_layout_plots_its_fields_and_its_recording_passes_foxglove_s_checks() {
    let scratch = Scratch::new("model-foxglove");
    let file = record_model_run(&scratch, "chain.toml", 2.0, 0);
    assert_every_message_fits_its_schema(&file);
    let written = assert_foxglove_opens_it_with_its_layout(&scratch, &file);
    let paths = written["configById"]["Plot!error_components"]["paths"]
        .as_array()
        .unwrap();
    assert_eq!(paths.len(), 8, "one line per state of the chain");
    assert_eq!(paths[7]["value"], "/slave/tick.error.e8");
    assert_verifies_bit_for_bit(&file, 2001);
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
    let full = write_layout(&file, Path::new("/dev/full"));
    assert_exit("tandem-recorder layout", Exit::Runtime, &full);
    let not_mcap = scratch.file("not.mcap", "not a recording\n");
    let refused = write_layout(&not_mcap, &scratch.path("no.json"));
    assert_exit("tandem-recorder layout", Exit::Usage, &refused);
    assert!(String::from_utf8_lossy(&refused.stderr).contains("not.mcap"));
}

/// A user's own model whose slave answered late: the report draws the
/// held-input certificate's bound for the run's longest held run, and the
/// error lies under it at every tick (`verify` judges the run by the same
/// certificate).
#[test]
fn a_model_s_run_with_held_answers_lies_under_its_held_input_bound() {
    let scratch = Scratch::new("models-held");
    let file = record_model_run(&scratch, "chain.toml", 4.0, 6);
    assert_verifies_bit_for_bit(&file, 4001);
    let (out, json) = common::recorded::verify(&file);
    assert_exit("tandem-recorder verify", Exit::Ok, &out);
    let longest = json["verdicts"][0]["timing"]["longest_held_run"]
        .as_u64()
        .unwrap();
    assert!(longest > 0, "the stops held answers: {json}");
    let out_dir = scratch.path("report");
    let out = Command::new(tandem_testkit::binaries::path("tandem-recorder"))
        .args(["report", "--json", "--out"])
        .arg(&out_dir)
        .arg(&file)
        .output()
        .unwrap();
    assert_exit("tandem-recorder report", Exit::Ok, &out);
    let report: tandem_analysis::figures::ReportOutput =
        serde_json::from_slice(&out.stdout).unwrap();
    let run = &report.runs[0];
    let bound = (run.held_error_bound.as_ref())
        .unwrap_or_else(|| panic!("no held bound: {:?}", run.error_bound_missing));
    assert_eq!(bound.max_held, longest);
    assert!(bound.inside && bound.above_from_s.is_none(), "{bound:?}");
    assert!(bound.final_bound >= run.final_error, "{bound:?} {run:?}");
    let legends = common::svg::texts(&out_dir.join("fig6.svg"));
    let drawn = format!("up to {longest} held in a row");
    assert!(legends.iter().any(|t| t.contains(&drawn)), "{legends:?}");
}
