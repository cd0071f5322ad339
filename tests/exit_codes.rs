//! One exit-code scheme for every binary and script (docs/loop.md, "Exit
//! codes"): the table of meanings is `tandem_cli::Exit`, each program's
//! row equals the codes its `--help` or usage lists, and every documented
//! code of every program is returned in a test (here, or where a test
//! needs a whole run for it: `assert_exit` calls in the other test files).

mod common;

use common::exit::assert_exit;
use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};
use std::process::{Command, Output};
use std::time::Duration;
use tandem_cli::Exit;
use tandem_testkit::{Launch, Master, Recorder, Scratch, Slave, binaries, exclusive};

const LIMIT: Duration = Duration::from_secs(120);

fn repo() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("..")
}

fn loop_md() -> String {
    std::fs::read_to_string(repo().join("docs/loop.md")).unwrap()
}

/// The rows of the Markdown table under `## Exit codes` whose header is `header`.
fn table(header: &str) -> Vec<(String, String)> {
    let text = loop_md();
    let section = &text[text.find("## Exit codes").expect("an Exit codes section")..];
    let section = &section[..section[3..].find("\n## ").map_or(section.len(), |i| i + 3)];
    let mut lines = section.lines().skip_while(|l| l.trim() != header).skip(2);
    let mut rows = Vec::new();
    for line in lines.by_ref().take_while(|l| l.starts_with('|')) {
        let cells: Vec<&str> = line.trim_matches('|').split('|').map(str::trim).collect();
        rows.push((cells[0].to_string(), cells[1].to_string()));
    }
    assert!(!rows.is_empty(), "no table `{header}` in docs/loop.md");
    rows
}

/// docs/loop.md: each program's codes.
fn documented() -> BTreeMap<String, BTreeSet<u8>> {
    table("| program | codes |")
        .into_iter()
        .map(|(program, codes)| {
            let codes = codes
                .split(',')
                .map(|c| c.trim().parse().unwrap())
                .collect();
            (program.trim_matches('`').to_string(), codes)
        })
        .collect()
}

fn exit_named(name: &str) -> Exit {
    *Exit::ALL
        .iter()
        .find(|e| format!("{e:?}") == name)
        .unwrap_or_else(|| panic!("no Exit::{name}"))
}

/// The codes an "Exit codes" section of `--help` or a usage lists.
fn listed_codes(help: &str) -> BTreeSet<u8> {
    let section = &help[help.find("Exit codes").expect("an Exit codes section")..];
    section
        .lines()
        .skip(1)
        .map_while(|line| {
            let rest = line.strip_prefix("  ")?;
            rest.split("  ").next()?.parse().ok()
        })
        .collect()
}

/// How a program's `--help` is had: a binary (and subcommand) or a script.
fn help_of(program: &str) -> String {
    let mut words = program.split(' ');
    let first = words.next().unwrap();
    let mut command = if first.ends_with(".sh") {
        let mut c = Command::new("bash");
        c.arg(repo().join(first));
        c
    } else {
        Command::new(binaries::path(first))
    };
    let out = command.args(words).arg("--help").output().unwrap();
    assert!(out.status.success(), "{program} --help");
    String::from_utf8(out.stdout).unwrap()
}

#[test]
fn the_table_of_meanings_is_the_scheme_every_binary_uses() {
    let rows = table("| code | meaning |");
    let scheme: Vec<(String, String)> = Exit::ALL
        .iter()
        .map(|e| (e.code().to_string(), e.meaning().to_string()))
        .collect();
    assert_eq!(rows, scheme);
}

#[test]
fn each_program_lists_the_codes_the_docs_give_it() {
    let documented = documented();
    let programs: BTreeSet<&str> = documented.keys().map(String::as_str).collect();
    let expected: BTreeSet<&str> = [
        "tandem-master",
        "tandem-slave",
        "tandem-recorder record",
        "tandem-recorder report",
        "tandem-recorder verify",
        "tandem-recorder layout",
        "tandem-recorder replay",
        "tandem-synth",
        "tandem-probe",
        "tandem-soak",
        "tandem-bridge",
        "tandem-chaos",
        "run.sh",
        "scripts/two-hosts.sh",
    ]
    .into();
    assert_eq!(programs, expected, "every binary and script has its row");
    for (program, codes) in &documented {
        let help = help_of(program);
        assert_eq!(&listed_codes(&help), codes, "{program}: --help\n{help}");
        for code in codes {
            let meaning = Exit::ALL[usize::from(*code)].meaning();
            assert!(help.contains(meaning), "{program} says {code} is {meaning}");
        }
    }
}

/// Every `assert_exit("PROGRAM", Exit::NAME` in the test sources.
fn asserted_in_tests() -> BTreeSet<(String, u8)> {
    let mut found = BTreeSet::new();
    for entry in std::fs::read_dir(repo().join("tests")).unwrap() {
        let path = entry.unwrap().path();
        if path.extension().is_none_or(|e| e != "rs") {
            continue;
        }
        let text = std::fs::read_to_string(&path).unwrap();
        for call in text.split("assert_exit(").skip(1) {
            let call = call.trim_start();
            let Some(rest) = call.strip_prefix('"') else {
                continue;
            };
            let program = &rest[..rest.find('"').unwrap()];
            if program == "PROGRAM" {
                continue;
            }
            let rest = rest[program.len() + 1..].trim_start_matches([',', ' ', '\n']);
            let rest = rest.strip_prefix("tandem_cli::").unwrap_or(rest);
            let Some(rest) = rest.strip_prefix("Exit::") else {
                continue;
            };
            let name: String = rest
                .chars()
                .take_while(char::is_ascii_alphanumeric)
                .collect();
            found.insert((program.to_string(), exit_named(&name).code()));
        }
    }
    found
}

#[test]
fn every_documented_code_of_every_program_is_returned_in_a_test() {
    let mut returned = asserted_in_tests();
    // test.sh runs the 120 s soak under `set -e`: it passes only on exit 0.
    let test_sh = std::fs::read_to_string(repo().join("test.sh")).unwrap();
    assert!(
        test_sh.contains("set -euo pipefail") && test_sh.contains("\ntarget/release/tandem-soak\n")
    );
    returned.insert(("tandem-soak".into(), 0));
    let mut missing = Vec::new();
    for (program, codes) in documented() {
        for code in codes {
            if !returned.contains(&(program.clone(), code)) {
                missing.push(format!("{program} {code}"));
            }
        }
    }
    assert!(missing.is_empty(), "no test returns: {missing:?}");
    for (program, code) in &returned {
        assert!(
            documented()
                .get(program)
                .is_some_and(|codes| codes.contains(code)),
            "a test returns {program} {code}, which docs/loop.md does not list"
        );
    }
}

fn run(program: &str, args: &[&str]) -> Output {
    Command::new(binaries::path(program))
        .args(args)
        .output()
        .unwrap()
}

/// Started with its output captured, to collect with `wait_with_output`.
fn started(mut command: Command) -> std::process::Child {
    command
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap()
}

fn text(path: &Path) -> &str {
    path.to_str().unwrap()
}

#[test]
fn the_loop_processes_return_their_codes() {
    let _machine = exclusive();
    let scratch = Scratch::new("exit-loop");
    let short = |id: &str| Master {
        duration: Some(0.3),
        wait_subscribers: Some(1),
        ..Master::new(id)
    };
    let id = format!("{}-ok", scratch.id);
    let slave = started(
        Slave {
            duration: Some(0.3),
            ..Slave::paper(&id)
        }
        .command(),
    );
    let master = short(&id).output();
    assert_exit("tandem-master", Exit::Ok, &master);
    assert_exit("tandem-slave", Exit::Ok, &slave.wait_with_output().unwrap());

    let full = Path::new("/dev/full");
    let id = format!("{}-full", scratch.id);
    let slave = started(
        Slave {
            duration: Some(0.3),
            ..Slave::paper(&id)
        }
        .writing_stats(full)
        .command(),
    );
    let master = short(&id).writing_stats(full).output();
    assert_exit("tandem-master", Exit::Runtime, &master);
    assert_exit(
        "tandem-slave",
        Exit::Runtime,
        &slave.wait_with_output().unwrap(),
    );

    assert_exit(
        "tandem-master",
        Exit::Usage,
        &run("tandem-master", &["--rate=abc"]),
    );
    assert_exit(
        "tandem-slave",
        Exit::Usage,
        &run("tandem-slave", &["--preset=nope"]),
    );
    let lonely = Master {
        lockstep: true,
        wait_timeout: Some(0.2),
        ..Master::new(&format!("{}-alone", scratch.id))
    }
    .output();
    assert_exit("tandem-master", Exit::PeerLost, &lonely);
    let waiting = Slave {
        start_timeout: Some(0.3),
        ..Slave::paper(&format!("{}-alone", scratch.id))
    }
    .output();
    assert_exit("tandem-slave", Exit::PeerLost, &waiting);
}

/// A 1 s lockstep run recorded with `config` and the paper's K.
fn recorded(scratch: &Scratch, name: &str, config: Option<&str>) -> (PathBuf, Output) {
    let id = format!("{}-{name}", scratch.id);
    let file = scratch.path(&format!("{name}.mcap"));
    let config = config.map(|c| repo().join(c));
    let mismatch = config.is_some();
    let recorder = started(
        Recorder {
            preset: Some("paper".into()),
            config: config.clone(),
            allow_plant_mismatch: mismatch,
            ..Recorder::new(&id, file.clone())
        }
        .command(),
    );
    let mut slave = Slave {
        duration: Some(1.0),
        allow_plant_mismatch: mismatch,
        run: tandem_testkit::LoopFlags {
            config: config.clone(),
            ..tandem_testkit::LoopFlags::run(&id)
        },
        ..Slave::paper(&id)
    }
    .spawn();
    let mut master = Master {
        duration: Some(1.0),
        wait_subscribers: Some(2),
        lockstep: true,
        run: tandem_testkit::LoopFlags {
            config,
            ..tandem_testkit::LoopFlags::run(&id)
        },
        ..Master::new(&id)
    }
    .spawn();
    assert!(master.wait(LIMIT).success());
    assert!(slave.wait(LIMIT).success());
    (file, recorder.wait_with_output().unwrap())
}

#[test]
fn the_recorder_returns_its_codes_for_each_subcommand() {
    let _machine = exclusive();
    let scratch = Scratch::new("exit-recorder");
    let (file, recorded_ok) = recorded(&scratch, "paper", None);
    assert_exit("tandem-recorder record", Exit::Ok, &recorded_ok);
    let (soft, _) = recorded(&scratch, "soft", Some("config/soft-object.toml"));
    let alone = |args: &[&str]| {
        run(
            "tandem-recorder",
            &[args, &["--start-timeout", "0.3", "--run-id", &scratch.id]].concat(),
        )
    };
    let none = scratch.path("none.mcap");
    assert_exit(
        "tandem-recorder record",
        Exit::PeerLost,
        &alone(&["record", "-o", text(&none)]),
    );
    assert_exit(
        "tandem-recorder record",
        Exit::Runtime,
        &alone(&["record", "-o", "/dev/full"]),
    );
    let bad_id = run(
        "tandem-recorder",
        &["record", "-o", text(&none), "--run-id", "a b"],
    );
    assert_exit("tandem-recorder record", Exit::Usage, &bad_id);

    let out = scratch.path("report");
    let report = |args: &[&str]| run("tandem-recorder", &[&["report"], args].concat());
    assert_exit(
        "tandem-recorder report",
        Exit::Ok,
        &report(&["--out", text(&out), text(&file)]),
    );
    let cannot = report(&["--out", "/dev/full/report", text(&file)]);
    assert_exit("tandem-recorder report", Exit::Runtime, &cannot);
    let not_mcap = scratch.file("text.mcap", "hello");
    assert_exit(
        "tandem-recorder report",
        Exit::Usage,
        &report(&["--out", text(&out), text(&not_mcap)]),
    );

    let verify = |file: &Path| run("tandem-recorder", &["verify", text(file)]);
    assert_exit("tandem-recorder verify", Exit::Ok, &verify(&file));
    assert_exit("tandem-recorder verify", Exit::Usage, &verify(&not_mcap));
    let uncertified = verify(&soft);
    assert_exit("tandem-recorder verify", Exit::NoCertificate, &uncertified);
    assert!(String::from_utf8_lossy(&uncertified.stdout).contains("verdict: uncertified"));
    // Without tandem-synth beside it, verify cannot have N_max: the tool
    // fails, not the file.
    let lonely = scratch.path("bin/tandem-recorder");
    std::fs::create_dir_all(lonely.parent().unwrap()).unwrap();
    std::fs::copy(binaries::path("tandem-recorder"), &lonely).unwrap();
    let out = Command::new(&lonely)
        .arg("verify")
        .arg(&file)
        .output()
        .unwrap();
    assert_exit("tandem-recorder verify", Exit::Runtime, &out);
}

#[test]
fn the_synthesizer_and_the_probe_return_their_codes() {
    let certify = |args: &[&str]| {
        run(
            "tandem-synth",
            &[&["certify", "--preset", "paper"], args].concat(),
        )
    };
    assert_exit("tandem-synth", Exit::Ok, &certify(&[]));
    assert_exit(
        "tandem-synth",
        Exit::Runtime,
        &certify(&["-o", "/dev/full"]),
    );
    assert_exit("tandem-synth", Exit::Usage, &certify(&["--rate=-1"]));
    let bounded = run(
        "tandem-synth",
        &[
            "solve",
            "--method",
            "incremental",
            "--max-gain",
            "1",
            "-o",
            "/dev/null",
        ],
    );
    assert_exit("tandem-synth", Exit::NoCertificate, &bounded);

    let _machine = exclusive();
    let probe = |args: &[&str]| {
        run(
            "tandem-probe",
            &[&["--seconds", "0.3", "--quiet"], args].concat(),
        )
    };
    assert_exit("tandem-probe", Exit::Ok, &probe(&[]));
    assert_exit(
        "tandem-probe",
        Exit::Runtime,
        &probe(&["--json", "/dev/full"]),
    );
    assert_exit("tandem-probe", Exit::Usage, &probe(&["--rate=-5"]));
}

#[test]
fn the_soak_returns_its_codes() {
    let scratch = Scratch::new("exit-soak");
    let out = scratch.path("soak");
    let soak = |args: &[&str]| {
        run(
            "tandem-soak",
            &[&["--out", text(&out), "--run-id", &scratch.id], args].concat(),
        )
    };
    assert_exit("tandem-soak", Exit::Usage, &soak(&["--seconds=-1"]));
    // Without tandem-synth beside it, a hold run has no budget to hold to.
    let lonely = scratch.path("bin/tandem-soak");
    std::fs::create_dir_all(lonely.parent().unwrap()).unwrap();
    std::fs::copy(binaries::path("tandem-soak"), &lonely).unwrap();
    let out_dir = text(&out).to_string();
    let cannot = Command::new(&lonely)
        .args(["--out", &out_dir, "--late-input", "hold"])
        .output()
        .unwrap();
    assert_exit("tandem-soak", Exit::Runtime, &cannot);
    // A held-tick budget no run can meet: N_max at 5 1/s does not exist
    // (the paper's K decays at 0.79 1/s with every answer on time).
    let _machine = exclusive();
    let over = soak(&["--seconds", "2", "--late-input", "hold", "--hold-rate", "5"]);
    assert_exit("tandem-soak", Exit::Budget, &over);
    assert!(String::from_utf8_lossy(&over.stdout).contains("FAIL         G4"));
}

#[test]
fn the_bridge_returns_its_codes() {
    let scratch = Scratch::new("exit-bridge");
    let bridge = |args: &[&str]| {
        Command::new(binaries::path("tandem-bridge"))
            .args(["--side", "master", "--run-id", &scratch.id])
            .args(args)
            .stdout(std::process::Stdio::piped())
            .stderr(std::process::Stdio::piped())
            .spawn()
            .unwrap()
    };
    let not_here = bridge(&["--listen", "tcp/203.0.113.7:7447"])
        .wait_with_output()
        .unwrap();
    assert_exit("tandem-bridge", Exit::Runtime, &not_here);
    let bad = bridge(&["--listen", "udp/127.0.0.1:1"])
        .wait_with_output()
        .unwrap();
    assert_exit("tandem-bridge", Exit::Usage, &bad);
    let port = 20000 + std::process::id() % 20000;
    let child = bridge(&["--listen", &format!("tcp/127.0.0.1:{port}")]);
    std::thread::sleep(Duration::from_millis(1500));
    // SAFETY: signalling our own child.
    unsafe { libc::kill(child.id() as i32, libc::SIGTERM) };
    assert_exit(
        "tandem-bridge",
        Exit::Ok,
        &child.wait_with_output().unwrap(),
    );
}

#[test]
fn the_chaos_run_returns_its_codes() {
    let scratch = Scratch::new("exit-chaos");
    let chaos = |args: &[&str]| run("tandem-chaos", args);
    assert_exit("tandem-chaos", Exit::Usage, &chaos(&["--runs", "0"]));
    assert_exit(
        "tandem-chaos",
        Exit::Runtime,
        &chaos(&["--runs", "1", "--seconds", "1", "--out", "/dev/full"]),
    );
    // One run of a seed whose plan has no fault: about a second.
    let quiet = [
        "--seed",
        "1797497546260689545",
        "--only",
        "14",
        "--seconds",
        "1",
    ];
    let _machine = exclusive();
    let out = scratch.path("chaos");
    let clean = chaos(&[&quiet[..], &["--out", text(&out)]].concat());
    assert_exit("tandem-chaos", Exit::Ok, &clean);
    assert!(String::from_utf8_lossy(&clean.stderr).contains("1 runs, 0 faults"));
    // A recorder whose report fails breaks "every recording reads": a
    // check failed.
    let bin = scratch.path("bin");
    std::fs::create_dir_all(&bin).unwrap();
    for name in ["tandem-master", "tandem-slave"] {
        std::os::unix::fs::symlink(binaries::path(name), bin.join(name)).unwrap();
    }
    let recorder = bin.join("tandem-recorder");
    let script = format!(
        "#!/bin/sh\nif [ \"$1\" = report ]; then echo cannot report >&2; exit 1; fi\nexec {} \"$@\"\n",
        binaries::path("tandem-recorder").display()
    );
    std::fs::write(&recorder, script).unwrap();
    std::fs::set_permissions(
        &recorder,
        std::os::unix::fs::PermissionsExt::from_mode(0o755),
    )
    .unwrap();
    let broken = chaos(&[&quiet[..], &["--out", text(&out), "--bin-dir", text(&bin)]].concat());
    assert_exit("tandem-chaos", Exit::CheckFailed, &broken);
    assert!(String::from_utf8_lossy(&broken.stderr).contains("cannot report"));
}

#[test]
fn the_two_hosts_script_refuses_bad_usage_and_says_when_it_cannot_run_here() {
    let script = repo().join("scripts/two-hosts.sh");
    let bad = Command::new("bash")
        .arg(&script)
        .arg("--bogus")
        .output()
        .unwrap();
    assert_exit("scripts/two-hosts.sh", Exit::Usage, &bad);
    // Without root, network namespaces cannot be made: as this user, or as
    // a user without root when this one is root. The script and binaries it
    // checks for are copied where that user can read them; it stops before
    // running any.
    let dir = std::env::temp_dir().join(format!("tandem-exit-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let copy = dir.join("two-hosts.sh");
    std::fs::copy(&script, &copy).unwrap();
    for name in [
        "tandem-bridge",
        "tandem-master",
        "tandem-slave",
        "tandem-recorder",
        "two-hosts.sh",
    ] {
        let path = dir.join(name);
        if !path.exists() {
            std::fs::write(&path, "#!/bin/sh\nexit 1\n").unwrap();
        }
        std::fs::set_permissions(&path, std::os::unix::fs::PermissionsExt::from_mode(0o755))
            .unwrap();
    }
    std::fs::set_permissions(&dir, std::os::unix::fs::PermissionsExt::from_mode(0o777)).unwrap();
    let mut command = if tandem_testkit::users::is_root() {
        tandem_testkit::users::ensure_user("tandem-exit");
        let mut c = Command::new("runuser");
        c.args(["-u", "tandem-exit", "--", "bash"]);
        c
    } else {
        Command::new("bash")
    };
    let out = command
        .arg(&copy)
        .args(["--bin", text(&dir), "--out", text(&dir.join("out"))])
        .current_dir("/")
        .output()
        .unwrap();
    let _ = std::fs::remove_dir_all(&dir);
    assert_exit("scripts/two-hosts.sh", Exit::Unavailable, &out);
}
