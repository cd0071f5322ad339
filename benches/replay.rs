//! `tandem-recorder replay`: a recorded run replayed under another gain and
//! written. Targets: a 20 s recording at 1 kHz replayed and written in
//! under 1 s on these two cores; memory bounded for any length (a 1 h
//! recording in the same peak memory as a 20 s one). Beside it, `report`
//! on a run whose answers were held (runs of 20 every 250 ticks), which
//! draws the held-input certificate's bound from a second pass over the
//! file: its time and memory beside the same report of the run on time.
//!
//! The recordings are written as the recorder writes the paper's run
//! (format v2, its records and attachments, the reference loop's
//! trajectory, latencies drawn 5-45 µs), so the replay meets what it
//! meets in a user's file. Time is the median of five passes in this
//! process, beside the spread of those passes (this VM's noise); memory is
//! the peak RSS of the `tandem-recorder replay` process (`wait4`).

#[path = "paper_run.rs"]
mod paper_run;

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::time::Instant;
use tandem::run_config::RunConfig;
use tandem_analysis::what_if::SafeInput;
use tandem_cli::GainArgs;
use tandem_format::tick_channels::TickChannels;
use tandem_format::tick_format::TickFormat;
use tandem_recorder::run_records::run_records;
use tandem_recorder::sink::{Compression, McapSink};

fn preset(name: &str) -> GainArgs {
    GainArgs {
        preset: Some(name.into()),
        ..GainArgs::default()
    }
}

/// The paper's run of `seconds` at 1 kHz under its own K, recorded at
/// `path`, the answers of the ticks `held` held.
fn record(path: &Path, seconds: f64, held: Vec<u64>) {
    let mut config = tandem::Config::default();
    config.timing.duration_s = seconds;
    let run = RunConfig::of_plant_file(config).unwrap();
    let format = TickFormat::V2Protobuf;
    let text = config.to_toml().into_bytes();
    let (metadata, attachments) =
        run_records(&run, "bench", text, &preset("paper"), format).unwrap();
    let ticks = TickChannels::of(format, run.model()).unwrap();
    let mut sink = McapSink::create_of(path, Compression::RECORDER, ticks).unwrap();
    for (name, entries) in metadata {
        sink.metadata(&name, entries).unwrap();
    }
    for (name, media, data) in &attachments {
        sink.attach(name, media, data).unwrap();
    }
    for (master, slave) in paper_run::samples_held(&run, held) {
        sink.master(&master).unwrap();
        sink.slave(&slave).unwrap();
    }
    let end = BTreeMap::from([("written_by".to_string(), "bench".to_string())]);
    sink.metadata(tandem_format::metadata::RECORDER, end)
        .unwrap();
    sink.finish().unwrap();
}

/// Seconds for one replay of `source` under the comparison gain.
fn replay_once(source: &Path, output: &Path) -> f64 {
    let start = Instant::now();
    let written = tandem_recorder::what_if::replay_under(
        source,
        &preset("comparison"),
        output,
        SafeInput::Zero,
    )
    .unwrap();
    let seconds = start.elapsed().as_secs_f64();
    assert!(written.source_complete && written.counts.assumed() == 0);
    seconds
}

/// Peak RSS (KB) of `tandem-recorder replay source` as a process of its own.
fn peak_rss_kb(source: &Path, output: &Path, report: &Path) -> (i64, f64) {
    let args = [
        "replay".as_ref(),
        source.as_os_str(),
        "--gains".as_ref(),
        "preset:comparison".as_ref(),
        "-o".as_ref(),
        output.as_os_str(),
        "--out".as_ref(),
        report.as_os_str(),
    ];
    recorder_peak_rss_kb(&args)
}

/// Peak RSS (KB) and seconds of `tandem-recorder ARGS` as a process of its own.
#[expect(
    clippy::zombie_processes,
    reason = "reaped by wait4, which gives its rusage"
)]
fn recorder_peak_rss_kb(args: &[&std::ffi::OsStr]) -> (i64, f64) {
    let start = Instant::now();
    let child = std::process::Command::new(tandem_testkit::binaries::path("tandem-recorder"))
        .args(args)
        .stdout(std::process::Stdio::null())
        .spawn()
        .unwrap();
    let mut status = 0;
    // SAFETY: an all-zero rusage is valid; wait4 fills it for our child.
    let mut usage: libc::rusage = unsafe { std::mem::zeroed() };
    // SAFETY: wait4 on the pid we spawned, with pointers to our locals.
    let pid = unsafe { libc::wait4(child.id() as i32, &mut status, 0, &mut usage) };
    assert!(pid > 0 && libc::WIFEXITED(status) && libc::WEXITSTATUS(status) == 0);
    (usage.ru_maxrss, start.elapsed().as_secs_f64())
}

fn main() {
    let dir = std::env::temp_dir().join(format!("tandem-bench-replay-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let file = |name: &str| -> PathBuf { dir.join(name) };
    record(&file("20s.mcap"), 20.0, Vec::new());
    let mut passes: Vec<f64> = (0..5)
        .map(|_| replay_once(&file("20s.mcap"), &file("20s-out.mcap")))
        .collect();
    passes.sort_by(f64::total_cmp);
    println!(
        "replay: a 20 s recording at 1 kHz (20 001 ticks, {} bytes) replayed under the \
         comparison gain and written: median {:.0} ms of 5 passes (spread {:.0}-{:.0} ms; target < 1000 ms)",
        std::fs::metadata(file("20s.mcap")).unwrap().len(),
        passes[2] * 1e3,
        passes[0] * 1e3,
        passes[4] * 1e3
    );
    let hours = std::env::var("TANDEM_BENCH_REPLAY_SECONDS")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(3600.0);
    record(&file("long.mcap"), hours, Vec::new());
    let (short_kb, short_s) = peak_rss_kb(&file("20s.mcap"), &file("a.mcap"), &file("ra"));
    let (long_kb, long_s) = peak_rss_kb(&file("long.mcap"), &file("b.mcap"), &file("rb"));
    println!(
        "replay: peak RSS of `tandem-recorder replay` (replay, report and verify of both files): \
         20 s recording {short_kb} KB in {short_s:.1} s, {hours} s recording ({} bytes) {long_kb} KB \
         in {long_s:.1} s: {:.2}x",
        std::fs::metadata(file("long.mcap")).unwrap().len(),
        long_kb as f64 / short_kb as f64
    );
    held_report(&file, hours);
    let _ = std::fs::remove_dir_all(&dir);
}

/// Whether `report` draws the held-input bound for `source`, and the
/// recorded error lies under it.
fn held_bound_inside(source: &Path) -> bool {
    let out = std::process::Command::new(tandem_testkit::binaries::path("tandem-recorder"))
        .arg("report")
        .arg(source)
        .arg("--json")
        .arg("--out")
        .arg(source.with_extension("check"))
        .output()
        .unwrap();
    let said: tandem_analysis::figures::ReportOutput = serde_json::from_slice(&out.stdout).unwrap();
    (said.runs[0].held_error_bound.as_ref()).is_some_and(|bound| bound.inside)
}

/// Held runs of 20 every 250 ticks from tick 100, over `seconds`.
fn held_ticks(seconds: f64) -> Vec<u64> {
    let ticks = (seconds * 1000.0) as u64;
    (100..ticks)
        .step_by(250)
        .flat_map(|start| start..start + 20)
        .collect()
}

/// `report` of a run with held answers (the held bound's second pass and
/// its certificate) beside `report` of the same run on time, 20 s and long.
fn held_report(file: &dyn Fn(&str) -> PathBuf, seconds: f64) {
    record(&file("20s-held.mcap"), 20.0, held_ticks(20.0));
    record(&file("long-held.mcap"), seconds, held_ticks(seconds));
    let report = |name: &str| {
        let (source, out) = (file(name), file(&format!("report-{name}")));
        recorder_peak_rss_kb(&[
            "report".as_ref(),
            source.as_os_str(),
            "--out".as_ref(),
            out.as_os_str(),
        ])
    };
    for name in ["20s.mcap", "20s-held.mcap", "long.mcap", "long-held.mcap"] {
        assert_eq!(
            held_bound_inside(&file(name)),
            name.contains("held"),
            "{name}"
        );
        let passes: Vec<(i64, f64)> = (0..3).map(|_| report(name)).collect();
        let mut times: Vec<f64> = passes.iter().map(|p| p.1).collect();
        times.sort_by(f64::total_cmp);
        let kb = passes.iter().map(|p| p.0).max().unwrap();
        println!(
            "report {name}: median {:.2} s of 3 (spread {:.2}-{:.2} s), peak RSS {kb} KB",
            times[1], times[0], times[2]
        );
    }
}
