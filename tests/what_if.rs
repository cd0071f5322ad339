//! `tandem-recorder replay` end to end: a recorded run replayed under
//! another gain equals, in every recorded value but the measured
//! latencies, a recorded run with that gain against the same master; held
//! ticks stay held; a model's recording replays under its gains files; a
//! gains file of another model is refused naming it.

mod common;

use common::exit::assert_exit;
use std::path::{Path, PathBuf};
use std::process::{Command, Output};
use std::time::Duration;
use tandem::loop_sim::LoopSimulation;
use tandem_analysis::figures::ReportOutput;
use tandem_cli::Exit;
use tandem_format::read::Recording;
use tandem_runtime::wire::Flags;
use tandem_testkit::{Launch, Master, Recorder, Scratch, Slave, binaries, exclusive};

const LIMIT: Duration = Duration::from_secs(120);

/// A lockstep run of `seconds` with `slave`'s gain (a preset of the
/// paper's), recorded into `name`.
fn recorded(scratch: &Scratch, name: &str, seconds: f64, slave: Slave) -> PathBuf {
    let _machine = exclusive();
    let file = scratch.path(name);
    let mut recorder = Recorder {
        preset: slave.preset.clone(),
        ..Recorder::new(&scratch.id, file.clone())
    }
    .spawn();
    let mut slave = Slave {
        duration: Some(seconds),
        ..slave
    }
    .spawn();
    let mut master = Master {
        duration: Some(seconds),
        wait_subscribers: Some(2),
        lockstep: true,
        ..Master::new(&scratch.id)
    }
    .spawn();
    assert!(master.wait(LIMIT).success());
    assert!(slave.wait(LIMIT).success());
    assert!(recorder.wait(LIMIT).success());
    file
}

fn replay(source: &Path, gains: &[(&str, &Path)], report: &Path) -> Output {
    let mut command = Command::new(binaries::path("tandem-recorder"));
    command.arg("replay").arg(source).arg("--out").arg(report);
    for (gain, output) in gains {
        command.args(["--gains", gain]).arg("-o").arg(output);
    }
    command.output().unwrap()
}

fn succeeded(out: &Output) -> String {
    let text = String::from_utf8_lossy(&out.stdout).into_owned();
    assert!(
        out.status.success(),
        "{text}{}",
        String::from_utf8_lossy(&out.stderr)
    );
    text
}

/// Every recorded value of the two files' ticks, bit for bit, but what
/// only a live run measures: latencies and deadline misses.
fn assert_same_ticks(replayed: &Recording, recorded: &Recording) {
    assert_eq!(replayed.master, recorded.master);
    assert_eq!(replayed.slave.len(), recorded.slave.len());
    let timing_free = |flags: u32| (Flags::from_bits_truncate(flags) - Flags::DEADLINE_MISS).bits();
    for (k, (a, b)) in replayed.slave.iter().zip(&recorded.slave).enumerate() {
        assert_eq!(
            (a.t, a.seq, a.master_seq),
            (b.t, b.seq, b.master_seq),
            "tick {k}"
        );
        assert_eq!((a.y, a.mode), (b.y, b.mode), "slave state at tick {k}");
        assert_eq!(timing_free(a.flags), timing_free(b.flags), "flags at {k}");
    }
    assert_eq!(replayed.error, recorded.error);
    assert_eq!(replayed.control, recorded.control);
    for (a, b) in replayed.timing.iter().zip(&recorded.timing) {
        assert_eq!(
            (a.t, a.seq, a.held, a.gap, a.safe_mode),
            (b.t, b.seq, b.held, b.gap, b.safe_mode)
        );
    }
}

fn verify_ok(file: &Path) -> serde_json::Value {
    let (out, json) = common::recorded::verify(file);
    let verdict = json["verdicts"][0].clone();
    assert!(out.status.success(), "{verdict}");
    assert_eq!(verdict["replay_identical"], true, "{verdict}");
    verdict
}

#[test]
fn the_paper_run_replayed_under_the_comparison_gain_is_the_recorded_comparison_run() {
    let scratch = Scratch::new("what-if-exact");
    let paper = recorded(&scratch, "paper.mcap", 5.0, Slave::paper(&scratch.id));
    let comparison = recorded(
        &scratch,
        "comparison.mcap",
        5.0,
        Slave::preset(&scratch.id, "comparison"),
    );
    let under_comparison = scratch.path("paper-under-comparison.mcap");
    let under_paper = scratch.path("paper-under-paper.mcap");
    let out = replay(
        &paper,
        &[
            ("preset:comparison", &under_comparison),
            ("preset:paper", &under_paper),
        ],
        &scratch.path("report"),
    );
    assert_exit("tandem-recorder replay", Exit::Ok, &out);
    let text = succeeded(&out);
    assert!(text.contains("5001 ticks answered"), "{text}");
    let replayed = Recording::load(&under_comparison).unwrap();
    assert!(replayed.complete(), "{:?}", replayed.damage);
    assert_same_ticks(&replayed, &Recording::load(&comparison).unwrap());
    // Under its own gain the run is itself, latencies included.
    let itself = Recording::load(&under_paper).unwrap();
    let source = Recording::load(&paper).unwrap();
    assert_same_ticks(&itself, &source);
    assert_eq!(itself.timing, source.timing);
    assert_ne!(replayed.control, source.control);
    // A recording like any other: verify rebuilds it under the new gain.
    let verdict = verify_ok(&under_comparison);
    assert_eq!(verdict["timing"]["max_held"], 166);
    // Fig. 6 draws both replays beside the run, naming gain and source.
    let legends = common::svg::texts(&scratch.path("report").join("fig6.svg"));
    let named = "paper-under-comparison: preset:comparison, replaying paper.mcap, certified 0.0728";
    assert!(legends.iter().any(|t| t.contains(named)), "{legends:?}");
    // And the report has the replay's figures beside the recorded run's.
    assert!(
        text.contains("| figure | paper | paper-under-comparison | paper-under-paper |"),
        "{text}"
    );
}

#[test]
fn a_run_with_held_ticks_replays_them_held_under_the_new_gain() {
    let _machine = exclusive();
    let scratch = Scratch::new("what-if-held");
    let file = scratch.path("held.mcap");
    let seconds = 6.0;
    let mut recorder = Recorder {
        preset: Some("paper".into()),
        ..Recorder::new(&scratch.id, file.clone())
    }
    .spawn();
    let mut slave = Slave {
        late_input: Some(tandem_runtime::late_input::LateInput::Hold),
        duration: Some(seconds),
        watchdog_periods: Some(1000),
        ..Slave::paper(&scratch.id)
    }
    .spawn();
    let mut master = Master {
        duration: Some(seconds),
        wait_subscribers: Some(2),
        ..Master::new(&scratch.id)
    }
    .spawn();
    let slave_pid = slave.id() as i32;
    std::thread::sleep(Duration::from_millis(1000));
    for _ in 0..10 {
        // SAFETY: kill(2) with a pid we spawned.
        unsafe { libc::kill(slave_pid, libc::SIGSTOP) };
        std::thread::sleep(Duration::from_millis(5));
        unsafe { libc::kill(slave_pid, libc::SIGCONT) };
        std::thread::sleep(Duration::from_millis(300));
    }
    assert!(master.wait(LIMIT).success());
    assert!(slave.wait(LIMIT).success());
    assert!(recorder.wait(LIMIT).success());

    let output = scratch.path("held-under-comparison.mcap");
    let text = succeeded(&replay(
        &file,
        &[("preset:comparison", &output)],
        &scratch.path("report"),
    ));
    let source = Recording::load(&file).unwrap();
    let held: Vec<u64> = (source.timing.iter())
        .filter(|t| t.held)
        .map(|t| t.seq)
        .collect();
    assert!(held.len() >= 10, "{} held ticks", held.len());
    assert!(
        text.contains(&format!("({} held, longest run", held.len())),
        "{text}"
    );
    // --json says the same, typed, beside the report's figures.
    let again = scratch.path("again.mcap");
    let json = Command::new(binaries::path("tandem-recorder"))
        .arg("replay")
        .arg(&file)
        .args(["--gains", "preset:comparison", "-o"])
        .arg(&again)
        .arg("--out")
        .arg(scratch.path("report-json"))
        .arg("--json")
        .output()
        .unwrap();
    let said: ReportOutput = serde_json::from_slice(&json.stdout).unwrap();
    assert_eq!(said.runs.len(), 2);
    let counts = &said.replays[0].counts;
    assert_eq!((counts.held, counts.answered), (held.len() as u64, 6001));
    assert_eq!(said.replays[0].gain, "preset:comparison");
    // Both runs held answers: each gets the held-input certificate's bound
    // for its longest held run, tick by tick, and lies under it.
    for run in &said.runs {
        let bound = (run.held_error_bound.as_ref())
            .unwrap_or_else(|| panic!("{}: {:?}", run.label, run.error_bound_missing));
        assert!(bound.inside, "{}: {bound:?}", run.label);
        assert_eq!(bound.max_held, counts.longest_held_run, "{}", run.label);
        assert_eq!(bound.ticks, 6001 - (bound.t0 * 1000.0).round() as u64);
    }
    let legends = common::svg::texts(&scratch.path("report-json").join("fig6.svg"));
    let drawn = format!(
        "certified bound, held-input certificate, up to {} held in a row",
        counts.longest_held_run
    );
    let drawn: Vec<_> = legends.iter().filter(|t| t.contains(&drawn)).collect();
    assert_eq!(drawn.len(), 2, "{legends:?}");
    let replayed = Recording::load(&output).unwrap();
    assert_eq!(
        replayed.timing, source.timing,
        "the recorded timing, as it was"
    );
    let (run, k) = common::recorded::paper_scenario("comparison", seconds);
    common::recorded::assert_equals_simulation(
        &replayed,
        LoopSimulation::replaying_held(&run, &k, held.iter().copied()),
    );
    let verdict = verify_ok(&output);
    assert_eq!(verdict["replay"]["held_ticks"], held.len());
}

fn chua_gains(scratch: &Scratch, method: &str) -> PathBuf {
    let path = scratch.path(&format!("chua-{method}.toml"));
    let config = concat!(env!("CARGO_MANIFEST_DIR"), "/../config/chua.toml");
    let out = Command::new(binaries::path("tandem-synth"))
        .args(["solve", "--config", config, "--method", method])
        .args(if method == "incremental" {
            &["--max-gain", "50"][..]
        } else {
            &[]
        })
        .arg("-o")
        .arg(&path)
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    path
}

#[test]
fn chua_s_recording_replays_under_theorem_4_1_s_gain_and_its_own() {
    let scratch = Scratch::new("what-if-chua");
    let fixture = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/fixtures/recordings-v1/chua-incremental.mcap"
    );
    let source = Recording::load(fixture.as_ref()).unwrap();
    let theorem = chua_gains(&scratch, "theorem");
    // The gain the fixture ran with, as attached to it.
    let incremental = scratch.path("chua-incremental.toml");
    std::fs::write(&incremental, &source.attachments["gains.toml"]).unwrap();
    let under_theorem = scratch.path("chua-under-theorem.mcap");
    let under_incremental = scratch.path("chua-under-incremental.mcap");
    let text = succeeded(&replay(
        fixture.as_ref(),
        &[
            (theorem.to_str().unwrap(), &under_theorem),
            (incremental.to_str().unwrap(), &under_incremental),
        ],
        &scratch.path("report"),
    ));
    assert!(text.contains("3001 ticks answered"), "{text}");
    let own = Recording::load(&under_incremental).unwrap();
    let theorem_run = Recording::load(&under_theorem).unwrap();
    assert_eq!(own.master, source.master);
    // The fixture's stepper was an earlier one: its own gain reproduces
    // it within verify's tolerance for earlier steppers.
    for (a, b) in own.slave.iter().zip(&source.slave) {
        for (x, y) in a.y.iter().zip(&b.y) {
            let tolerance = tandem_analysis::replay::EARLIER_STEPPER_TOLERANCE;
            assert!(
                (x - y).abs() <= tolerance * y.abs().max(1.0),
                "{x} against {y}"
            );
        }
    }
    assert_ne!(theorem_run.control, own.control);
    verify_ok(&under_theorem);
    verify_ok(&under_incremental);
}

#[test]
fn a_gains_file_of_another_model_is_refused_naming_the_model() {
    let scratch = Scratch::new("what-if-mismatch");
    let fixture = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/fixtures/recordings-v1/paper.mcap"
    );
    let chua = scratch.path("gains.toml");
    std::fs::copy(chua_gains(&scratch, "incremental"), &chua).unwrap();
    let output = scratch.path("out.mcap");
    let out = replay(
        fixture.as_ref(),
        &[(chua.to_str().unwrap(), &output)],
        &scratch.path("report"),
    );
    assert_exit("tandem-recorder replay", Exit::Usage, &out);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(stderr.contains("model chua's gains file"), "{stderr}");
    assert!(!output.exists(), "nothing written for a refused gain");
    // Unequal --gains and --output counts, and an unreadable source, too.
    let out = Command::new(binaries::path("tandem-recorder"))
        .args(["replay", fixture, "--gains", "preset:comparison"])
        .args(["--gains", "preset:paper", "-o"])
        .arg(&output)
        .output()
        .unwrap();
    assert_exit("tandem-recorder replay", Exit::Usage, &out);
    // The source as an output, or one output twice: refused before anything is written.
    let copy = scratch.path("copy.mcap");
    std::fs::copy(fixture, &copy).unwrap();
    let before = std::fs::read(&copy).unwrap();
    let out = replay(&copy, &[("preset:comparison", &copy)], &scratch.path("r"));
    assert_exit("tandem-recorder replay", Exit::Usage, &out);
    assert!(String::from_utf8_lossy(&out.stderr).contains("is the recording being replayed"));
    assert_eq!(
        std::fs::read(&copy).unwrap(),
        before,
        "the source untouched"
    );
    let twice = [("preset:comparison", &*output), ("preset:paper", &*output)];
    let out = replay(&copy, &twice, &scratch.path("r"));
    assert_exit("tandem-recorder replay", Exit::Usage, &out);
    assert!(String::from_utf8_lossy(&out.stderr).contains("is given twice"));
    let not_mcap = scratch.path("not.mcap");
    std::fs::write(&not_mcap, "hello").unwrap();
    let out = replay(
        &not_mcap,
        &[("preset:comparison", &output)],
        &scratch.path("r"),
    );
    assert_exit("tandem-recorder replay", Exit::Usage, &out);
    assert!(String::from_utf8_lossy(&out.stderr).contains("not.mcap"));
}

#[test]
fn a_source_cut_short_replays_cut_short_and_an_unwritable_output_is_a_runtime_error() {
    let scratch = Scratch::new("what-if-cut");
    let fixture = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/fixtures/recordings-v1/paper.mcap"
    );
    let bytes = std::fs::read(fixture).unwrap();
    let cut = scratch.path("cut.mcap");
    std::fs::write(&cut, &bytes[..bytes.len() * 6 / 10]).unwrap();
    let output = scratch.path("cut-under-comparison.mcap");
    let out = replay(
        &cut,
        &[("preset:comparison", &output)],
        &scratch.path("report"),
    );
    assert_exit("tandem-recorder replay", Exit::Incomplete, &out);
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(
        text.contains("the source is cut short, and so is the replay"),
        "{text}"
    );
    let (verified, json) = common::recorded::verify(&output);
    assert_exit("tandem-recorder verify", Exit::Incomplete, &verified);
    assert_eq!(json["verdicts"][0]["replay_identical"], true);

    let full = Path::new("/dev/full");
    let out = replay(
        fixture.as_ref(),
        &[("preset:comparison", full)],
        &scratch.path("r"),
    );
    assert_exit("tandem-recorder replay", Exit::Runtime, &out);
}

#[test]
fn a_split_recording_replays_whole_and_none_of_its_parts_may_be_written() {
    let scratch = Scratch::new("what-if-parts");
    // As tests/file_sets.rs: parts by the recorder's clock, 20 s in lockstep
    // make several on any host.
    let first = common::recorded::recorded_with(&scratch, 20.0, Some(0.05));
    let parts = common::recorded::parts_of(&first);
    assert!(parts.len() >= 2, "{parts:?}");
    let out = replay(
        &first,
        &[("preset:comparison", &parts[1])],
        &scratch.path("r"),
    );
    assert_exit("tandem-recorder replay", Exit::Usage, &out);
    let output = scratch.path("whole-under-comparison.mcap");
    let text = succeeded(&replay(
        &first,
        &[("preset:comparison", &output)],
        &scratch.path("report"),
    ));
    assert!(text.contains("20001 ticks answered"), "{text}");
    let verdict = verify_ok(&output);
    assert_eq!(verdict["replay"]["compared"], 20001);
}

/// Every slave value of two recordings, bit for bit (safe ticks included).
fn assert_same_answers(replayed: &Recording, recorded: &Recording) {
    assert_eq!(replayed.slave.len(), recorded.slave.len());
    for (k, (a, b)) in replayed.slave.iter().zip(&recorded.slave).enumerate() {
        assert_eq!((a.t, a.y, a.mode), (b.t, b.y, b.mode), "slave sample {k}");
    }
    assert_eq!(replayed.error, recorded.error);
    assert_eq!(replayed.control, recorded.control);
    assert_eq!(replayed.timing, recorded.timing);
}

#[test]
fn a_stall_s_safe_ticks_replay_as_the_slave_ran_them() {
    let _machine = exclusive();
    let scratch = Scratch::new("what-if-safe");
    let file = scratch.path("stall.mcap");
    let mut recorder = Recorder {
        preset: Some("paper".into()),
        ..Recorder::new(&scratch.id, file.clone())
    }
    .spawn();
    let mut slave = Slave {
        duration: Some(4.0),
        ..Slave::paper(&scratch.id)
    }
    .spawn();
    let mut master = Master {
        duration: Some(4.0),
        wait_subscribers: Some(2),
        ..Master::new(&scratch.id)
    }
    .spawn();
    std::thread::sleep(Duration::from_millis(1500));
    master.signal(libc::SIGSTOP);
    std::thread::sleep(Duration::from_millis(60));
    master.signal(libc::SIGCONT);
    assert!(master.wait(LIMIT).success());
    assert!(slave.wait(LIMIT).success());
    assert!(recorder.wait(LIMIT).success());
    let source = Recording::load(&file).unwrap();
    let safe = source.timing.iter().filter(|t| t.safe_mode).count();
    assert!(safe >= 20, "{safe} safe ticks");

    // Under its own gain the stall is the run itself, safe ticks and all.
    let own = scratch.path("stall-under-paper.mcap");
    let comparison = scratch.path("stall-under-comparison.mcap");
    let text = succeeded(&replay(
        &file,
        &[("preset:paper", &own), ("preset:comparison", &comparison)],
        &scratch.path("report"),
    ));
    assert!(text.contains(&format!("{safe} in safe mode")), "{text}");
    assert_same_answers(&Recording::load(&own).unwrap(), &source);
    let other = Recording::load(&comparison).unwrap();
    assert_eq!(other.timing, source.timing);
    assert_ne!(other.slave, source.slave);
    let verdict = verify_ok(&comparison);
    assert_eq!(
        verdict["timing"]["longest_safe_run"],
        verify_ok(&file)["timing"]["longest_safe_run"]
    );
}
