//! File sets a user can make by hand, by accident or on purpose, from a
//! recording in parts (docs/recording.md, "A file set made by hand is named
//! as such"): the first part copied over the second, a chain that comes
//! back to a part read before, a part of another recording swapped in.
//! `verify` and `report` end each within 5 s and in the memory the whole
//! file takes, with exit 7 and words that blame the file set, naming both
//! files, never the loop.

mod common;

use common::exit::assert_exit;
use common::recorded::{parts_of, recorded_with};
use std::path::{Path, PathBuf};
use std::process::{Command, Output};
use std::time::{Duration, Instant};
use tandem_cli::Exit;
use tandem_testkit::Scratch;

/// Each tool's run on a file set must end within this (the loop it guards
/// against never ended).
const QUICK: Duration = Duration::from_secs(5);

/// A recording of at least three parts.
fn split_recording(scratch: &Scratch) -> Vec<PathBuf> {
    let first = recorded_with(scratch, 20.0, Some(0.05));
    let parts = parts_of(&first);
    assert!(parts.len() >= 3, "parts: {parts:?}");
    parts
}

/// The parts copied into a folder of their own, for one case to edit.
fn copy_of(parts: &[PathBuf], scratch: &Scratch, case: &str) -> Vec<PathBuf> {
    let dir = scratch.path(case);
    std::fs::create_dir_all(&dir).unwrap();
    parts
        .iter()
        .map(|part| {
            let to = dir.join(part.file_name().unwrap());
            std::fs::copy(part, &to).unwrap();
            to
        })
        .collect()
}

/// `tandem-recorder ARGS` under /usr/bin/time: its output, how long it
/// took and its peak resident memory (KB).
fn timed(args: &[&std::ffi::OsStr]) -> (Output, Duration, u64) {
    let began = Instant::now();
    let out = Command::new("/usr/bin/time")
        .arg("-f")
        .arg("peak_rss_kb=%M")
        .arg(tandem_testkit::binaries::path("tandem-recorder"))
        .args(args)
        .output()
        .expect("/usr/bin/time runs (scripts/setup.sh installs it)");
    let took = began.elapsed();
    let stderr = String::from_utf8_lossy(&out.stderr);
    let peak = stderr
        .lines()
        .rev()
        .find_map(|line| line.strip_prefix("peak_rss_kb="))
        .and_then(|kb| kb.trim().parse().ok())
        .unwrap_or_else(|| panic!("no peak memory in {stderr}"));
    (out, took, peak)
}

fn verify(first: &Path) -> (Output, Duration, u64) {
    timed(&["verify".as_ref(), "--json".as_ref(), first.as_os_str()])
}

/// verify and report on `first`: exit 7, `incomplete`, the file set blamed
/// in words holding each of `needles`, quick and in bounded memory.
fn assert_wrong_file_set(first: &Path, needles: &[&str], intact_peak_kb: u64) {
    let (out, took, peak) = verify(first);
    assert_exit("tandem-recorder verify", Exit::Incomplete, &out);
    assert!(took < QUICK, "verify took {took:?}");
    assert!(
        peak <= intact_peak_kb + 8 * 1024,
        "verify's peak {peak} KB, the intact file's {intact_peak_kb} KB"
    );
    let json: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    let verdict = &json["verdicts"][0];
    assert_eq!(verdict["verdict"], "incomplete", "{verdict}");
    // What is read replays (a first part of 50 ms may hold no tick at all).
    let replay = &verdict["replay"];
    assert!(replay["first_divergence"].is_null(), "{replay}");
    assert_eq!(replay["identical"], replay["compared"], "{replay}");
    let said = verdict["completeness"]["why"].as_str().unwrap_or_default();
    assert_eq!(verdict["completeness"]["file_set_wrong"], true, "{said}");
    for needle in needles {
        assert!(said.contains(needle), "{needle:?} not in {said}");
    }

    let out_dir = first.with_extension("report");
    let args = [
        "report".as_ref(),
        first.as_os_str(),
        "--out".as_ref(),
        out_dir.as_os_str(),
    ];
    let (out, took, _) = timed(&args);
    assert_exit("tandem-recorder report", Exit::Incomplete, &out);
    assert!(took < QUICK, "report took {took:?}");
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(
        stderr.contains("run.mcap is in parts that are not one recording")
            && !stderr.contains("cut short"),
        "{stderr}"
    );
}

#[test]
fn a_copied_first_part_and_chains_that_loop_back_end_there_naming_both_files() {
    let scratch = Scratch::new("file-sets-loops");
    let parts = split_recording(&scratch);
    let (out, _, intact_peak) = verify(&parts[0]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );

    // `cp run.mcap run.002.mcap`: the copy names itself as its next part.
    let copied = copy_of(&parts, &scratch, "copied");
    std::fs::copy(&copied[0], &copied[1]).unwrap();
    assert_wrong_file_set(
        &copied[0],
        &[
            "run.002.mcap is named as part 2",
            "run.mcap begins",
            "not a part",
        ],
        intact_peak,
    );

    // A loop of one: the third part is the second again (a link to it).
    let one = copy_of(&parts, &scratch, "loop-of-one");
    std::fs::remove_file(&one[2]).unwrap();
    std::os::unix::fs::symlink(&one[1], &one[2]).unwrap();
    assert_wrong_file_set(
        &one[0],
        &[
            "run.002.mcap names",
            "run.003.mcap",
            "read before as part 2",
            "loops back",
        ],
        intact_peak,
    );

    // A loop of two: the third part leads back to the first.
    let two = copy_of(&parts, &scratch, "loop-of-two");
    std::fs::remove_file(&two[2]).unwrap();
    std::fs::hard_link(&two[0], &two[2]).unwrap();
    assert_wrong_file_set(
        &two[0],
        &[
            "run.002.mcap names",
            "run.003.mcap",
            "read before as part 1",
        ],
        intact_peak,
    );
}

#[test]
fn a_part_of_another_recording_swapped_in_is_a_wrong_file_set_never_a_divergence() {
    let ours = Scratch::new("file-sets-ours");
    let theirs = Scratch::new("file-sets-theirs");
    let parts = split_recording(&ours);
    let other = split_recording(&theirs);
    let (out, _, intact_peak) = verify(&parts[0]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let swapped = copy_of(&parts, &ours, "swapped");
    std::fs::copy(&other[1], &swapped[1]).unwrap();
    assert_wrong_file_set(
        &swapped[0],
        &[
            "run.002.mcap is part 2 of another recording",
            "run.mcap",
            "mixes two recordings",
        ],
        intact_peak,
    );
}
