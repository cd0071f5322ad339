//! Any model in the loop: the real master and slave processes on a model
//! file (Chua's circuit; the four-mass chain, the largest model the
//! samples carry) in real time at 1 kHz, against the in-process reference
//! loop, and two processes on different models refusing each other.

use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::Duration;
use tandem::loop_sim::{Dimensions, LoopSimulation};
use tandem::run_config::RunConfig;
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
    let status = slave.wait(LIMIT);
    let stderr = slave.stderr_text();
    assert_eq!(status.code(), Some(2), "{stderr}");
    assert!(
        stderr.contains("another model (4 states, 1 input")
            && stderr.contains("ours: 3 states, 1 input"),
        "{stderr}"
    );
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
    let status = recorder.wait(LIMIT);
    let stderr = recorder.stderr_text();
    assert_eq!(status.code(), Some(2), "{stderr}");
    assert!(
        stderr.contains("another model (3 states, 1 input")
            && stderr.contains("ours: 4 states, 1 input"),
        "{stderr}"
    );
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
