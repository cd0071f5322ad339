//! The soak's gates proved both ways: a slave stalled from outside (no
//! hook in the product) fails the soak with unexplained misses; bad flags
//! are exit 2, and --help is help, not a soak.

use std::process::{Command, Stdio};
use std::time::{Duration, Instant};
use tandem_launch::binaries;

/// The pid of the process whose command line holds `program` and `run_id`.
fn find_process(program: &str, run_id: &str) -> Option<i32> {
    for entry in std::fs::read_dir("/proc").ok()?.flatten() {
        let Ok(pid) = entry.file_name().to_string_lossy().parse::<i32>() else {
            continue;
        };
        let Ok(cmdline) = std::fs::read(entry.path().join("cmdline")) else {
            continue;
        };
        let args: Vec<String> = cmdline
            .split(|b| *b == 0)
            .map(|a| String::from_utf8_lossy(a).into_owned())
            .collect();
        if args.first().is_some_and(|a| a.ends_with(program))
            && args.iter().any(|a| a.contains(run_id))
        {
            return Some(pid);
        }
    }
    None
}

#[test]
fn a_slave_stalled_from_outside_fails_the_soak_with_unexplained_misses() {
    let run_id = format!("soak-stalled-{}", std::process::id());
    let out = std::env::temp_dir().join(&run_id);
    let soak = Command::new(binaries::path("tandem-soak"))
        .args(["--seconds", "30", "--run-id", &run_id])
        .arg("--out")
        .arg(&out)
        .stdout(Stdio::piped())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    let started = Instant::now();
    let slave = loop {
        if let Some(pid) = find_process("tandem-slave", &run_id) {
            break pid;
        }
        assert!(
            started.elapsed() < Duration::from_secs(20),
            "no slave started"
        );
        std::thread::sleep(Duration::from_millis(20));
    };
    // 3 ms stopped every 200 ms: each stop makes late answers the probe
    // cannot explain, for it was never stopped.
    let stalling = std::thread::spawn(move || {
        while std::fs::metadata(format!("/proc/{slave}")).is_ok() {
            // SAFETY: kill(2) on a process this test's soak started.
            unsafe { libc::kill(slave, libc::SIGSTOP) };
            std::thread::sleep(Duration::from_millis(3));
            // SAFETY: as above.
            unsafe { libc::kill(slave, libc::SIGCONT) };
            std::thread::sleep(Duration::from_millis(200));
        }
    });
    let output = soak.wait_with_output().unwrap();
    stalling.join().unwrap();
    let stdout = String::from_utf8_lossy(&output.stdout);
    // About 150 stops in 30 s, each a late episode the probe did not share.
    let unexplained: u64 = stdout
        .lines()
        .find(|l| l.contains("explained by the probe"))
        .and_then(|l| l.split(", ").last())
        .and_then(|tail| tail.split_whitespace().next())
        .and_then(|n| n.parse().ok())
        .unwrap_or_else(|| panic!("no attribution line: {stdout}"));
    assert!(
        unexplained >= 50,
        "{unexplained} unexplained episodes: {stdout}"
    );
    let verdict_of = |gate: &str| {
        stdout
            .lines()
            .find(|l| l.contains(gate))
            .map(|l| l.split_whitespace().next().unwrap_or("").to_string())
            .unwrap_or_else(|| panic!("no {gate} line: {stdout}"))
    };
    // G1 fails. Only a host out of its envelope (G3) that also kept the
    // unstalled master late, unseen by the probe, about as often may make
    // it inconclusive; the gate then says so, with the master's count.
    match verdict_of("G1 unexplained").as_str() {
        "FAIL" => assert_eq!(output.status.code(), Some(4), "{stdout}"),
        "INCONCLUSIVE" => {
            assert_eq!(verdict_of("G3 platform"), "INCONCLUSIVE", "{stdout}");
            let g1 = stdout
                .lines()
                .find(|l| l.contains("G1 unexplained"))
                .unwrap();
            assert!(g1.contains("unexplained overrun episodes"), "{stdout}");
        }
        other => panic!("G1 {other}: {stdout}"),
    }
}

#[test]
fn help_is_help_and_bad_values_are_exit_2() {
    let started = Instant::now();
    let help = Command::new(binaries::path("tandem-soak"))
        .arg("--help")
        .output()
        .unwrap();
    assert!(help.status.success());
    assert!(String::from_utf8_lossy(&help.stdout).contains("--seconds"));
    assert!(
        started.elapsed() < Duration::from_secs(60),
        "--help ran a soak"
    );
    for (env, value) in [
        ("SOAK_SECONDS", "-1"),
        ("SOAK_RATE", "0"),
        ("SOAK_MISS_BUDGET", "2"),
    ] {
        let out = Command::new(binaries::path("tandem-soak"))
            .env(env, value)
            .output()
            .unwrap();
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(2), "{env}={value}: {stderr}");
    }
}

/// A model's soak: every G0 gate, the counts that must hold on any host,
/// passes; the convergence gate holds Chua's error, under its incremental
/// gain, to its certified envelope or round-off. The host's gates (G1-G3)
/// are not this test's to judge.
#[test]
fn a_model_s_soak_records_and_verifies_every_tick_and_converges_in_its_envelope() {
    let run_id = format!("soak-model-{}", std::process::id());
    let out = std::env::temp_dir().join(&run_id);
    std::fs::create_dir_all(&out).unwrap();
    let config = concat!(env!("CARGO_MANIFEST_DIR"), "/../config/chua.toml");
    let gains = out.join("gains.toml");
    let solved = Command::new(binaries::path("tandem-synth"))
        .args(["solve", "--method", "incremental", "--max-gain", "50"])
        .args(["--config", config, "--output"])
        .arg(&gains)
        .output()
        .unwrap();
    assert!(solved.status.success(), "{solved:?}");
    let json = out.join("soak.json");
    // Past about 15 s this gain's envelope is below double precision's
    // round-off of the error: the gate must judge it as the report does.
    let soak = Command::new(binaries::path("tandem-soak"))
        .args([
            "--seconds",
            "20",
            "--run-id",
            &run_id,
            "--config",
            config,
            "--gains",
        ])
        .arg(&gains)
        .arg("--out")
        .arg(&out)
        .arg("--json")
        .arg(&json)
        .stdout(Stdio::null())
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&soak.stderr);
    assert!(matches!(soak.status.code(), Some(0 | 4)), "{stderr}");
    let report: serde_json::Value = serde_json::from_slice(&std::fs::read(&json).unwrap()).unwrap();
    let gates = report["gates"].as_array().unwrap();
    let g0: Vec<&serde_json::Value> = gates.iter().filter(|g| g["id"] == "G0").collect();
    assert!(g0.len() >= 8, "{report}");
    for gate in &g0 {
        assert_eq!(gate["verdict"], "pass", "{gate}");
    }
    let converged = g0
        .iter()
        .find(|g| g["name"] == "synchronization converged")
        .unwrap();
    let threshold = converged["threshold"].as_str().unwrap();
    assert!(threshold.contains("certified envelope"), "{converged}");
    let refused = Command::new(binaries::path("tandem-soak"))
        .args(["--seconds", "5", "--config", config])
        .arg("--out")
        .arg(&out)
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&refused.stderr);
    assert_eq!(refused.status.code(), Some(2), "{stderr}");
    assert!(stderr.contains("model chua needs --gains FILE"), "{stderr}");
    let _ = std::fs::remove_dir_all(&out);
}
