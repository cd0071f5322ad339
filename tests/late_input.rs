//! `tandem-slave --late-input hold` end to end: a slave stopped from
//! outside answers late, its plant holds the previous v on those ticks, the
//! recording flags them, and the in-process simulation replaying exactly
//! those ticks equals the run bit for bit, while the error still converges.

mod common;

use std::time::Duration;
use tandem::loop_sim::LoopSimulation;
use tandem_format::read::Recording;
use tandem_runtime::wire::Flags;
use tandem_testkit::{
    Launch, Master, Recorder, Scratch, Slave, SlaveReport, exclusive, read_report,
};

const LIMIT: Duration = Duration::from_secs(120);

#[test]
fn a_stalled_hold_run_equals_the_simulation_replaying_its_held_ticks() {
    let _machine = exclusive();
    let scratch = Scratch::new("late-hold");
    let file = scratch.path("run.mcap");
    let slave_json = scratch.path("slave.json");
    let seconds = 20.0;
    // With the gain, so that `verify` can rebuild the run from the file.
    let mut recorder = Recorder {
        preset: Some("paper".into()),
        ..Recorder::new(&scratch.id, file.clone())
    }
    .spawn();
    let mut slave = Slave {
        late_input: Some(tandem_runtime::late_input::LateInput::Hold),
        duration: Some(seconds),
        // A second of silence before safe mode, as in the soak: the host's
        // own stalls of the master (tens of ms here) are not this test's
        // subject, and safe ticks are another path (tests/faults.rs).
        watchdog_periods: Some(1000),
        ..Slave::paper(&scratch.id).writing_stats(&slave_json)
    }
    .spawn();
    let mut master = Master {
        duration: Some(seconds),
        wait_subscribers: Some(2),
        ..Master::new(&scratch.id)
    }
    .spawn();
    // 5 ms stops every 400 ms: each leaves a backlog answered late.
    let slave_pid = slave.id() as i32;
    std::thread::sleep(Duration::from_millis(1000));
    for _ in 0..40 {
        // SAFETY: kill(2) with a pid we spawned.
        unsafe { libc::kill(slave_pid, libc::SIGSTOP) };
        std::thread::sleep(Duration::from_millis(5));
        unsafe { libc::kill(slave_pid, libc::SIGCONT) };
        std::thread::sleep(Duration::from_millis(400));
    }
    assert!(master.wait(LIMIT).success());
    assert!(slave.wait(LIMIT).success());
    assert!(recorder.wait(LIMIT).success());

    let recording = Recording::load(&file).unwrap();
    let report: SlaveReport = read_report(&slave_json);
    assert_eq!(
        report.late_input,
        tandem_runtime::late_input::LateInput::Hold
    );
    assert_eq!(report.counters.safe_ticks, 0, "no safe mode to replay");
    let held: Vec<u64> = recording
        .slave
        .iter()
        .filter(|s| s.flags().contains(Flags::HELD))
        .map(|s| s.master_seq)
        .collect();
    assert_eq!(held.len() as u64, report.held_ticks);
    assert!(report.held_ticks >= 40, "{} held ticks", report.held_ticks);
    assert!(report.longest_held_run >= 2, "{report:?}");
    let timing_held = recording.timing.iter().filter(|t| t.held).count();
    assert_eq!(timing_held, held.len(), "the timing flags say so too");

    let (run, k) = common::recorded::paper_scenario("paper", seconds);
    common::recorded::assert_equals_simulation(
        &recording,
        LoopSimulation::replaying_held(&run, &k, held.iter().copied()),
    );
    // `verify` finds the same from the file alone, held ticks replayed.
    let (out, json) = common::recorded::verify(&file);
    let verdict = &json["verdicts"][0];
    assert!(
        out.status.success(),
        "{verdict} {}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert_eq!(verdict["replay"]["held_ticks"], report.held_ticks);
    assert_eq!(
        verdict["replay"]["longest_held_run"],
        report.longest_held_run
    );
    assert_eq!(
        verdict["replay"]["compared"],
        verdict["replay"]["identical"]
    );
    let final_error = recording.error.last().unwrap().norm;
    eprintln!(
        "hold run: {} held ticks, longest run {}, final |e| {final_error:.2e}",
        report.held_ticks, report.longest_held_run
    );
    assert!(final_error < 1e-3, "the error converges: {final_error}");
}
