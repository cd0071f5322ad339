//! `tandem-recorder verify` end to end: a recorded run rebuilt from the
//! file alone and replayed bit for bit; a file rewritten with one value one
//! unit in the last place off (every CRC valid, written with the MCAP
//! library) fails at that tick; a file without what a replay needs is
//! unreadable; a file cut short is incomplete, for verify and report.

mod common;

use common::exit::assert_exit;
use common::recorded::{nudge_control_at, parts_of, recorded_as, recorded_with, rewrite, verify};
use std::path::PathBuf;
use std::process::Command;
use tandem_cli::Exit;
use tandem_testkit::{Launch, Scratch};

/// A lockstep run of `seconds` with the paper's K, recorded.
fn recorded(scratch: &Scratch, seconds: f64) -> PathBuf {
    recorded_with(scratch, seconds, None)
}

#[test]
fn a_recording_verifies_and_one_ulp_changed_is_found_at_its_tick() {
    let scratch = Scratch::new("verify-ulp");
    let file = recorded(&scratch, 5.0);
    let (out, json) = verify(&file);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let verdict = &json["verdicts"][0];
    assert_eq!(verdict["replay"]["compared"], 5001);
    assert_eq!(verdict["replay"]["identical"], 5001);
    assert_eq!(verdict["timing"]["inside"], true);
    assert_eq!(verdict["timing"]["max_held"], 195);

    let nudged = scratch.path("nudged.mcap");
    let at = 1234;
    rewrite(&file, &nudged, nudge_control_at(at), |_| true);
    let untouched = scratch.path("untouched.mcap");
    rewrite(&file, &untouched, |_, _, _| {}, |_| true);
    assert!(
        verify(&untouched).0.status.success(),
        "a plain rewrite verifies"
    );
    let (out, json) = verify(&nudged);
    assert_exit("tandem-recorder verify", Exit::Diverged, &out);
    assert_eq!(json["verdicts"][0]["verdict"], "diverged");
    let divergence = &json["verdicts"][0]["replay"]["first_divergence"];
    assert_eq!(divergence["tick"], at as u64);
    assert_eq!(divergence["topic"], "/slave/tick");
    assert_eq!(divergence["field"], "control.v");
    assert_eq!(json["verdicts"][0]["replay"]["identical"], 5000);
    let text = Command::new(tandem_testkit::binaries::path("tandem-recorder"))
        .arg("verify")
        .arg(&nudged)
        .output()
        .unwrap();
    let stdout = String::from_utf8_lossy(&text.stdout);
    assert!(
        stdout.contains("first divergence: tick 1234, /slave/tick control.v")
            && stdout.contains("verdict: diverged"),
        "{stdout}"
    );
}

#[test]
fn a_recording_without_what_a_replay_needs_is_refused_naming_it() {
    let scratch = Scratch::new("verify-needs");
    let file = recorded(&scratch, 1.0);
    for (missing, needle) in [
        ("config.toml", "has no config.toml attachment"),
        ("gains.toml", "has no gains.toml attachment"),
    ] {
        let cut = scratch.path(&format!("no-{missing}.mcap"));
        rewrite(&file, &cut, |_, _, _| {}, |name| name != missing);
        let (out, json) = verify(&cut);
        assert_exit("tandem-recorder verify", Exit::Usage, &out);
        let said = json["verdicts"][0]["why"].as_str().unwrap();
        assert_eq!(json["verdicts"][0]["verdict"], "unreadable");
        assert!(
            said.contains(needle) && said.contains(&*cut.to_string_lossy()),
            "{said}"
        );
    }
    let not_mcap = scratch.path("text.mcap");
    std::fs::write(&not_mcap, "hello").unwrap();
    assert_eq!(verify(&not_mcap).0.status.code(), Some(2));
}

/// The records of an MCAP file after its magic: (opcode, start, end).
fn records(bytes: &[u8]) -> Vec<(u8, usize, usize)> {
    let mut out = Vec::new();
    let mut at = 8;
    while at + 9 <= bytes.len() {
        let opcode = bytes[at];
        let len = u64::from_le_bytes(bytes[at + 1..at + 9].try_into().unwrap()) as usize;
        out.push((opcode, at, at + 9 + len));
        at += 9 + len;
        if opcode == mcap::records::op::FOOTER {
            break;
        }
    }
    out
}

/// Where a recording is cut: inside its middle chunk, at the boundary after
/// that chunk's message indexes, and just after its data end (only the
/// summary and footer missing).
fn cut_points(bytes: &[u8]) -> [(&'static str, usize); 3] {
    use mcap::records::op;
    let all = records(bytes);
    let chunks: Vec<_> = all.iter().filter(|r| r.0 == op::CHUNK).collect();
    assert!(chunks.len() >= 3, "{} chunks", chunks.len());
    let middle = chunks[chunks.len() / 2];
    let boundary = all
        .iter()
        .find(|r| r.1 > middle.1 && r.0 != op::MESSAGE_INDEX)
        .unwrap()
        .1;
    let data_end = all.iter().find(|r| r.0 == op::DATA_END).unwrap().2;
    [
        ("inside a chunk", (middle.1 + middle.2) / 2),
        ("at a chunk boundary", boundary),
        ("only the summary and footer missing", data_end),
    ]
}

#[test]
fn a_recording_cut_short_is_judged_incomplete_by_verify_and_report_naming_its_last_tick() {
    let scratch = Scratch::new("verify-cut");
    // Long enough for chunks of ticks on both sides of the middle one.
    let file = recorded(&scratch, 10.0);
    let bytes = std::fs::read(&file).unwrap();
    for (place, at) in cut_points(&bytes) {
        let cut = scratch.path(&format!("cut-{at}.mcap"));
        std::fs::write(&cut, &bytes[..at]).unwrap();
        let last = tandem_format::read::Recording::load(&cut)
            .unwrap()
            .master
            .last()
            .map(|m| m.seq)
            .unwrap();
        let (out, json) = verify(&cut);
        assert_exit("tandem-recorder verify", Exit::Incomplete, &out);
        let verdict = &json["verdicts"][0];
        assert_eq!(verdict["verdict"], "incomplete", "{place}: {verdict}");
        assert_eq!(json["verdict"], "incomplete");
        assert_eq!(verdict["completeness"]["complete"], false);
        assert_eq!(verdict["completeness"]["last_tick"], last, "{place}");
        assert_eq!(
            verdict["replay_identical"], true,
            "{place}: what is there replays"
        );
        if place.starts_with("only") {
            assert_eq!(last, 10000, "every tick is there");
        } else {
            assert!(last < 10000, "{place}: {last}");
        }
        let report = tandem_testkit::Report {
            files: vec![cut.clone()],
            out: Some(scratch.path(&format!("report-{at}"))),
            json: true,
        }
        .output();
        assert_exit("tandem-recorder report", Exit::Incomplete, &report);
        let stderr = String::from_utf8_lossy(&report.stderr);
        assert!(
            stderr.contains(&format!("last tick present {last} ")),
            "{place}: {stderr}"
        );
        let json: serde_json::Value = serde_json::from_slice(&report.stdout).unwrap();
        assert_eq!(json["runs"][0]["completeness"]["last_tick"], last);
        assert!(scratch.path(&format!("report-{at}/fig6.png")).exists());
    }
}

#[test]
fn an_unreadable_file_among_good_ones_leaves_them_judged_and_gives_its_exit() {
    let scratch = Scratch::new("verify-mixed");
    let file = recorded(&scratch, 1.0);
    let not_mcap = scratch.path("text.mcap");
    std::fs::write(&not_mcap, "hello").unwrap();
    let out = Command::new(tandem_testkit::binaries::path("tandem-recorder"))
        .args(["verify", "--json"])
        .args([&file, &not_mcap, &file])
        .output()
        .unwrap();
    assert_exit("tandem-recorder verify", Exit::Usage, &out);
    let json: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    let words: Vec<&str> = json["verdicts"]
        .as_array()
        .unwrap()
        .iter()
        .map(|v| v["verdict"].as_str().unwrap())
        .collect();
    assert_eq!(words, ["ok", "unreadable", "ok"]);
    assert_eq!(json["verdict"], "unreadable");
    assert!(
        json["verdicts"][1]["why"]
            .as_str()
            .unwrap()
            .contains("not an MCAP file"),
        "{json}"
    );
}

/// Foxglove's own reader reads `part` alone, every message fitting its
/// schema (`foxglove/check/check_recording.mjs`).
fn assert_foxglove_reads(part: &std::path::Path) {
    let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("..");
    let out = tandem_testkit::node::script("check_recording.mjs")
        .arg(part)
        .arg(root.join("foxglove/tandem-layout.json"))
        .arg(root.join("format/src/foxglove_log.schema.json"))
        .output()
        .expect("node runs");
    assert!(
        out.status.success(),
        "{}: {}{}",
        part.display(),
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
}

#[test]
fn a_recording_split_into_parts_verifies_as_one_run_and_a_missing_part_makes_it_incomplete() {
    use tandem_format::metadata;
    let scratch = Scratch::new("verify-parts");
    let file = recorded_with(&scratch, 20.0, Some(0.05));
    let parts = parts_of(&file);
    assert!(parts.len() >= 2, "parts: {parts:?}");
    for (index, part) in parts.iter().enumerate() {
        // This part's own records, not those of the parts it goes on in.
        let bytes = std::fs::read(part).unwrap();
        let info = tandem_format::read::header_bytes(&bytes, part).unwrap();
        let last = index + 1 == parts.len();
        assert!(
            info.attachments.contains_key("config.toml")
                && info.metadata.contains_key(metadata::RUN),
            "{}: each part opens on its own",
            part.display()
        );
        if index > 0 {
            let record = &info.metadata[metadata::PART];
            assert_eq!(record[metadata::PART_INDEX], (index + 1).to_string());
            assert_eq!(record[metadata::PART_FIRST], "run.mcap");
        }
        assert_eq!(info.metadata.contains_key(metadata::RECORDER), last);
        assert_eq!(info.metadata.contains_key(metadata::NEXT_PART), !last);
    }
    // Parts with ticks in them (the first may hold only the start's event).
    let with_ticks: Vec<&PathBuf> = parts
        .iter()
        .filter(|part| {
            let bytes = std::fs::read(part).unwrap();
            let alone = tandem_format::read::Recording::parse(&bytes, part).unwrap();
            !alone.master.is_empty()
        })
        .collect();
    assert!(!with_ticks.is_empty());
    for part in with_ticks.iter().take(3) {
        assert_foxglove_reads(part);
    }
    let whole = tandem_format::read::Recording::load(&file).unwrap();
    assert!(whole.complete(), "{:?}", whole.damage);
    assert_eq!(whole.master.len(), 20001);
    let seqs: Vec<u64> = whole.master.iter().map(|m| m.seq).collect();
    assert_eq!(
        seqs,
        (0..=20000).collect::<Vec<u64>>(),
        "each tick once, in order"
    );

    let (out, json) = verify(&file);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert_eq!(json["verdicts"][0]["replay"]["compared"], 20001);
    assert_eq!(json["verdicts"][0]["replay"]["identical"], 20001);

    let missing = parts.last().unwrap();
    std::fs::remove_file(missing).unwrap();
    let (out, json) = verify(&file);
    assert_exit("tandem-recorder verify", Exit::Incomplete, &out);
    let verdict = &json["verdicts"][0];
    assert_eq!(verdict["replay_identical"], true, "what is there replays");
    let said = verdict["completeness"].to_string();
    assert!(
        said.contains("not there")
            && said.contains(&*missing.file_name().unwrap().to_string_lossy()),
        "{said}"
    );
}

/// Recordings the release before the model stepper's version was recorded
/// made (tests/fixtures/recordings-v1, README there): the paper's family,
/// stepped then by the family's integrator, and Chua's circuit, stepped
/// then with every model padded to 8 states and crossings bracketed on a
/// grid, replay on today's model stepper within 1e-12 of every value
/// (1555 and 2985 ticks of 3001 bit for bit), with the verdict they had, `ok`.
#[test]
fn recordings_made_by_the_release_before_verify_and_report_with_their_verdicts() {
    let fixtures = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("fixtures/recordings-v1");
    let scratch = Scratch::new("verify-release-before");
    for name in ["paper", "chua-incremental"] {
        let file = fixtures.join(format!("{name}.mcap"));
        let (out, json) = verify(&file);
        assert!(out.status.success(), "{name}: {json}");
        let verdict = &json["verdicts"][0];
        assert_eq!(verdict["verdict"], "ok", "{name}: {verdict}");
        let replay = &verdict["replay"];
        let (compared, identical, close) = (
            replay["compared"].as_u64().unwrap(),
            replay["identical"].as_u64().unwrap(),
            replay["close"].as_u64().unwrap(),
        );
        assert_eq!(identical + close, compared, "{name}: {replay}");
        assert!(close > 0, "{name}: another stepper made it: {replay}");
        reports(&file, &scratch.path(name));
    }
}

/// Recordings of format v2 as it was first written (its latencies µs
/// doubles; tests/fixtures/recordings-v2-latency-us, README there) verify
/// bit for bit and report, as today's recordings do.
#[test]
fn first_v2_recordings_with_latencies_in_us_verify_bit_for_bit_and_report() {
    let fixtures =
        PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("fixtures/recordings-v2-latency-us");
    let scratch = Scratch::new("verify-v2-latency-us");
    for name in ["paper", "chua-incremental"] {
        let file = fixtures.join(format!("{name}.mcap"));
        let (out, json) = verify(&file);
        assert!(out.status.success(), "{name}: {json}");
        let verdict = &json["verdicts"][0];
        assert_eq!(verdict["verdict"], "ok", "{name}: {verdict}");
        let replay = &verdict["replay"];
        assert_eq!(replay["compared"], 3001, "{name}: {replay}");
        assert_eq!(replay["identical"], 3001, "{name}: {replay}");
        let report = reports(&file, &scratch.path(name));
        assert!(report.contains("latency p50 (µs)"), "{name}: {report}");
    }
}

/// `report FILE --out DIR` succeeds; its standard output.
fn reports(file: &std::path::Path, out: &std::path::Path) -> String {
    let report = Command::new(tandem_testkit::binaries::path("tandem-recorder"))
        .arg("report")
        .arg(file)
        .arg("--out")
        .arg(out)
        .output()
        .unwrap();
    assert!(
        report.status.success(),
        "{}: {}",
        file.display(),
        String::from_utf8_lossy(&report.stderr)
    );
    String::from_utf8_lossy(&report.stdout).into_owned()
}

#[test]
fn a_v2_recording_holds_two_messages_a_tick_verifies_bit_for_bit_and_reads_as_its_v1_twin() {
    let scratch = Scratch::new("verify-v2");
    let v1 = recorded_as(&scratch, "v1.mcap", 3.0, None, Some("json"));
    let v2 = recorded_as(&scratch, "v2.mcap", 3.0, None, Some("protobuf"));
    let (out, json) = verify(&v2);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let verdict = &json["verdicts"][0];
    assert_eq!(verdict["replay"]["compared"], 3001);
    assert_eq!(verdict["replay"]["identical"], 3001);

    let load = |file: &PathBuf| tandem_format::read::Recording::load_with_raw(file).unwrap();
    let (old, new) = (load(&v1), load(&v2));
    let ticks = |r: &tandem_format::read::Recording, topic: &str| {
        r.raw.iter().filter(|m| m.topic == topic).count()
    };
    assert_eq!(ticks(&new, "/master/tick"), 3001);
    assert_eq!(ticks(&new, "/slave/tick"), 3001);
    assert_eq!(ticks(&new, "/master/state") + ticks(&new, "/sync/error"), 0);
    assert_eq!(ticks(&old, "/master/state"), 3001);
    // A lockstep run is the same run twice: every value the reader gives
    // is the same bit for bit, whichever format held it.
    let bits = |v: &[f64]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
    assert_eq!(old.master.len(), new.master.len());
    for (a, b) in old.master.iter().zip(&new.master) {
        assert_eq!((a.seq, a.mode, a.flags), (b.seq, b.mode, b.flags));
        assert_eq!(bits(a.x.as_slice()), bits(b.x.as_slice()), "x at {}", a.seq);
        assert_eq!(bits(a.u.as_slice()), bits(b.u.as_slice()), "u at {}", a.seq);
    }
    assert_eq!(old.error.len(), new.error.len());
    for (a, b) in old.error.iter().zip(&new.error) {
        assert_eq!(bits(a.e.as_slice()), bits(b.e.as_slice()), "e at {}", a.seq);
        assert_eq!(a.norm.to_bits(), b.norm.to_bits(), "|e| at {}", a.seq);
    }
    for (a, b) in old.control.iter().zip(&new.control) {
        assert_eq!(bits(a.v.as_slice()), bits(b.v.as_slice()), "v at {}", a.seq);
    }
    assert_eq!(old.timing.len(), new.timing.len());
    assert_eq!(old.slave.len(), new.slave.len());

    // One ulp off on one tick's control of the v1 twin: named as v1 holds it.
    let nudged = scratch.path("v1-nudged.mcap");
    let at = 1234;
    rewrite(&v1, &nudged, nudge_control_at(at), |_| true);
    let (out, json) = verify(&nudged);
    assert_exit("tandem-recorder verify", Exit::Diverged, &out);
    let divergence = &json["verdicts"][0]["replay"]["first_divergence"];
    assert_eq!(divergence["tick"], at as u64);
    assert_eq!(divergence["topic"], "/slave/control");
    assert_eq!(divergence["field"], "v");
}
