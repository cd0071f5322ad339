//! The end of the main job, `./run.sh`: its seven recordings judged against
//! the verdict it expects of each (the softer object with the paper's K
//! uncertified, every other run ok), a summary line a run, and any other
//! verdict a non-zero exit naming the run. `./run.sh --verify-only` runs
//! exactly that end on recordings made here (the whole main job takes
//! minutes; its run step is the launchers' own).

mod common;

use common::exit::assert_exit;
use common::recorded::{nudge_control_at, rewrite};
use std::path::{Path, PathBuf};
use std::process::{Command, Output};
use std::time::Duration;
use tandem_cli::Exit;
use tandem_testkit::{Launch, LoopFlags, Master, Recorder, Scratch, Slave, exclusive};

const LIMIT: Duration = Duration::from_secs(120);
const RUNS: [&str; 9] = [
    "paper",
    "theorem",
    "comparison",
    "soft-paper",
    "soft-robust",
    "chua-theorem",
    "chua-incremental",
    "paper@comparison",
    "paper@robust",
];

fn repo() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("..")
}

/// A 1 s lockstep run of the paper's K on `config`, recorded to `file`.
fn record(scratch: &Scratch, name: &str, config: &str, file: &Path) {
    let id = format!("{}-{name}", scratch.id);
    let config = Some(repo().join(config));
    let mismatch = name.starts_with("soft");
    let run = LoopFlags {
        config: config.clone(),
        ..LoopFlags::run(&id)
    };
    let mut recorder = Recorder {
        preset: Some("paper".into()),
        config,
        allow_plant_mismatch: mismatch,
        ..Recorder::new(&id, file.to_path_buf())
    }
    .spawn();
    let mut slave = Slave {
        run: run.clone(),
        duration: Some(1.0),
        allow_plant_mismatch: mismatch,
        ..Slave::paper(&id)
    }
    .spawn();
    let mut master = Master {
        run,
        duration: Some(1.0),
        wait_subscribers: Some(2),
        lockstep: true,
        ..Master::default()
    }
    .spawn();
    assert!(master.wait(LIMIT).success());
    assert!(slave.wait(LIMIT).success());
    assert!(recorder.wait(LIMIT).success());
}

fn judged(out: &Path) -> Output {
    Command::new("bash")
        .arg(repo().join("run.sh"))
        .args(["--verify-only", "--out"])
        .arg(out)
        .output()
        .unwrap()
}

fn said(out: &Output) -> (String, String) {
    (
        String::from_utf8_lossy(&out.stdout).into_owned(),
        String::from_utf8_lossy(&out.stderr).into_owned(),
    )
}

#[test]
fn the_main_job_passes_with_the_softer_object_uncertified_and_fails_naming_any_other_verdict() {
    let scratch = Scratch::new("main-job");
    let dir = scratch.path("run");
    std::fs::create_dir_all(&dir).unwrap();
    let at = |name: &str| dir.join(format!("{name}.mcap"));
    {
        let _machine = exclusive();
        record(&scratch, "paper", "config/paper.toml", &at("paper"));
        record(
            &scratch,
            "soft-paper",
            "config/soft-object.toml",
            &at("soft-paper"),
        );
    }
    let certified = std::fs::read(at("paper")).unwrap();
    let soft = std::fs::read(at("soft-paper")).unwrap();
    // The judging is what is tested here: a run expected ok gets a certified
    // file (Chua's own runs verify in tests/models.rs).
    for name in [
        "theorem",
        "comparison",
        "soft-robust",
        "chua-theorem",
        "chua-incremental",
        "paper@comparison",
        "paper@robust",
    ] {
        std::fs::write(at(name), &certified).unwrap();
    }

    let out = judged(&dir);
    assert_exit("run.sh", Exit::Ok, &out);
    let (stdout, _) = said(&out);
    let tail: Vec<&str> = stdout.lines().rev().take(RUNS.len() + 1).collect();
    assert!(
        tail[0].starts_with("run.sh: all 9 runs judged as expected"),
        "{stdout}"
    );
    for name in RUNS {
        assert!(
            tail.iter()
                .any(|l| l.trim_start().starts_with(name) && l.contains("as expected")),
            "{name}: {stdout}"
        );
    }
    assert!(stdout.contains(
        "uncertified          as expected: no certificate for this object, as intended: see report-soft"
    ));
    assert!(
        !stdout.contains("error"),
        "nothing reads as broken: {stdout}"
    );

    // One value one unit in the last place off in a file expected ok.
    rewrite(&at("paper"), &at("theorem"), nudge_control_at(321), |_| {
        true
    });
    let out = judged(&dir);
    assert_exit("run.sh", Exit::Diverged, &out);
    let (stdout, stderr) = said(&out);
    assert!(
        stderr.contains("run theorem was judged diverged where ok was expected"),
        "{stderr}"
    );
    assert!(stdout.contains("theorem          diverged             NOT AS EXPECTED (expected ok)"));
    std::fs::write(at("theorem"), &certified).unwrap();

    // A file cut short.
    std::fs::write(at("comparison"), &certified[..certified.len() / 2]).unwrap();
    let out = judged(&dir);
    assert_exit("run.sh", Exit::Incomplete, &out);
    assert!(
        said(&out)
            .1
            .contains("run comparison was judged incomplete")
    );
    std::fs::write(at("comparison"), &certified).unwrap();

    // A run expected ok without a certificate for its object.
    std::fs::write(at("paper"), &soft).unwrap();
    let out = judged(&dir);
    assert_exit("run.sh", Exit::NoCertificate, &out);
    assert!(
        said(&out)
            .1
            .contains("run paper was judged uncertified where ok was expected")
    );
    std::fs::write(at("paper"), &certified).unwrap();

    // The softer-object run judged ok is not what the demonstration shows.
    std::fs::write(at("soft-paper"), &certified).unwrap();
    let out = judged(&dir);
    assert_exit("run.sh", Exit::CheckFailed, &out);
    assert!(
        said(&out)
            .1
            .contains("run soft-paper was judged ok where uncertified was expected")
    );

    let bad = Command::new("bash")
        .arg(repo().join("run.sh"))
        .arg("--bogus")
        .output()
        .unwrap();
    assert_exit("run.sh", Exit::Usage, &bad);
}
