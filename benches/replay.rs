//! `tandem-recorder replay`: a recorded run replayed under another gain and
//! written. Targets: a 20 s recording at 1 kHz replayed and written in
//! under 1 s on these two cores; memory bounded for any length (a 1 h
//! recording in the same peak memory as a 20 s one).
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

/// The paper's run of `seconds` at 1 kHz under its own K, recorded at `path`.
fn record(path: &Path, seconds: f64) {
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
    for (master, slave) in paper_run::samples(&run) {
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
#[expect(
    clippy::zombie_processes,
    reason = "reaped by wait4, which gives its rusage"
)]
fn peak_rss_kb(source: &Path, output: &Path, report: &Path) -> (i64, f64) {
    let start = Instant::now();
    let child = std::process::Command::new(tandem_testkit::binaries::path("tandem-recorder"))
        .arg("replay")
        .arg(source)
        .args(["--gains", "preset:comparison", "-o"])
        .arg(output)
        .arg("--out")
        .arg(report)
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
    record(&file("20s.mcap"), 20.0);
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
    record(&file("long.mcap"), hours);
    let (short_kb, short_s) = peak_rss_kb(&file("20s.mcap"), &file("a.mcap"), &file("ra"));
    let (long_kb, long_s) = peak_rss_kb(&file("long.mcap"), &file("b.mcap"), &file("rb"));
    println!(
        "replay: peak RSS of `tandem-recorder replay` (replay, report and verify of both files): \
         20 s recording {short_kb} KB in {short_s:.1} s, {hours} s recording ({} bytes) {long_kb} KB \
         in {long_s:.1} s: {:.2}x",
        std::fs::metadata(file("long.mcap")).unwrap().len(),
        long_kb as f64 / short_kb as f64
    );
    let _ = std::fs::remove_dir_all(&dir);
}
