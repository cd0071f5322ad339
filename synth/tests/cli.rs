//! The `tandem-synth` binary end to end: outputs, files and exit codes.

use std::path::PathBuf;
use std::process::Command;
use tandem::gain_method::GainMethod;

mod common;

use common::{stderr, synth};

fn scratch(name: &str) -> PathBuf {
    common::scratch("cli", name)
}

#[test]
fn theorem_solve_writes_a_loadable_gains_file_and_full_json() {
    let dir = scratch("theorem");
    let path = dir.join("gains.toml");
    let out = synth(&[
        "solve",
        "--method",
        "theorem",
        "--json",
        "-o",
        path.to_str().unwrap(),
    ]);
    assert!(out.status.success(), "{}", stderr(&out));
    let json: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(json["method"], "theorem");
    assert_eq!(json["model"], "paper", "the built-in models/paper.toml");
    assert_eq!(json["K"][0].as_array().unwrap().len(), 4, "K is 1x4");
    assert_eq!(json["solver"]["status"], "Solved");
    assert!(json["solver"]["iterations"].as_u64().unwrap() > 0);
    let cert = &json["certificate"];
    assert_eq!(cert["S"].as_array().unwrap().len(), 4);
    assert_eq!(cert["R"][0].as_array().unwrap().len(), 4);
    let pairs = cert["pairs"].as_array().unwrap();
    assert_eq!(pairs.len(), 4);
    for pair in pairs {
        assert!(pair["margin_11"].as_f64().unwrap() < 0.0);
        assert!(pair["margin_12"].as_f64().unwrap() < 0.0);
        assert!(pair["xi"].as_f64().unwrap() < 0.0);
        assert!(pair["E"][0][0].as_f64().unwrap() < 0.0);
    }
    let params = tandem::PlantParams::PAPER;
    let gains = tandem::Gains::load(&path, &params, tandem::FingerprintCheck::Enforce).unwrap();
    assert_eq!(gains.method, GainMethod::Theorem);
    assert!(gains.certified_decay_rate.unwrap() > 0.0);
    let solver = gains.solver.unwrap();
    assert_eq!(solver.solver, "clarabel");
    assert_eq!(solver.alpha, Some(1e-4));
    let k: Vec<f64> = json["K"][0]
        .as_array()
        .unwrap()
        .iter()
        .map(|v| v.as_f64().unwrap())
        .collect();
    assert_eq!(gains.k.iter().copied().collect::<Vec<_>>(), k);
    std::fs::remove_dir_all(dir).unwrap();
}

#[test]
fn certify_json_for_presets_and_explicit_gains() {
    let paper = synth(&["certify", "--preset", "paper", "--json"]);
    assert!(paper.status.success(), "{}", stderr(&paper));
    let paper: serde_json::Value = serde_json::from_slice(&paper.stdout).unwrap();
    let explicit = synth(&[
        "certify",
        "--gain",
        "-35.2260,-6.5654,-12.1954,-9.8635",
        "--json",
    ]);
    assert!(explicit.status.success(), "{}", stderr(&explicit));
    let comparison: serde_json::Value = serde_json::from_slice(&explicit.stdout).unwrap();
    let rate = |v: &serde_json::Value| v["certified_decay_rate"].as_f64().unwrap();
    assert!(rate(&paper) > rate(&comparison) && rate(&comparison) > 0.0);
    for v in [&paper, &comparison] {
        assert_eq!(v["theorem_feasible"], true);
        let abscissa = v["spectral_abscissa"].as_array().unwrap();
        assert_eq!(abscissa.len(), 2);
        assert!(abscissa.iter().all(|a| a.as_f64().unwrap() < 0.0));
    }
}

#[test]
fn incremental_and_tradeoff_report_their_figures() {
    let dir = scratch("tradeoff");
    let csv = dir.join("t.csv");
    let out = synth(&[
        "tradeoff",
        "--max-gain",
        "50,2000",
        "--csv",
        csv.to_str().unwrap(),
    ]);
    assert!(out.status.success(), "{}", stderr(&out));
    let table = std::fs::read_to_string(&csv).unwrap();
    let rows: Vec<&str> = table.lines().collect();
    assert_eq!(rows.len(), 3);
    let rate = |row: &str| row.split(',').nth(1).unwrap().parse::<f64>().unwrap();
    assert!(rate(rows[2]) > rate(rows[1]) && rate(rows[1]) > 0.0);
    let out = synth(&[
        "solve",
        "--method",
        "incremental",
        "--alpha",
        "0.5",
        "--json",
    ]);
    assert!(out.status.success(), "{}", stderr(&out));
    let json: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(json["alpha"], 0.5, "solved at --alpha");
    assert!(json["certified_decay_rate"].as_f64().unwrap() >= 0.5);
    assert_eq!(json["certificate"]["margins"].as_array().unwrap().len(), 3);
    std::fs::remove_dir_all(dir).unwrap();
}

#[test]
fn infeasible_problems_exit_3_and_write_nothing() {
    let dir = scratch("infeasible");
    let uncontrollable = dir.join("uncontrollable.toml");
    // No coupling between the masses: m2 cannot be reached by the input.
    std::fs::write(
        &uncontrollable,
        "[plant]\nm1 = 100.0\nm2 = 1.0\nc = 0.0\nc1 = 2.0\nk = 0.0\nk2 = 10.0\nd2 = 0.01\n",
    )
    .unwrap();
    let path = dir.join("never.toml");
    let out_path = path.to_str().unwrap();
    let cases: Vec<Vec<&str>> = vec![
        vec![
            "solve", "--method", "theorem", "--alpha", "1000", "-o", out_path,
        ],
        vec![
            "solve",
            "--method",
            "theorem",
            "--config",
            uncontrollable.to_str().unwrap(),
            "-o",
            out_path,
        ],
        vec![
            "solve",
            "--method",
            "incremental",
            "--alpha",
            "5",
            "--max-gain",
            "10",
            "-o",
            out_path,
        ],
        vec![
            "solve",
            "--method",
            "incremental",
            "--maximize-decay",
            "--max-gain",
            "0.001",
            "-o",
            out_path,
        ],
    ];
    for args in cases {
        let out = synth(&args);
        assert_eq!(out.status.code(), Some(3), "{args:?}: {}", stderr(&out));
        assert!(stderr(&out).contains("infeasible"), "{}", stderr(&out));
        assert!(!path.exists(), "{args:?} wrote a file");
    }
    std::fs::remove_dir_all(dir).unwrap();
}

#[test]
fn bad_flags_and_files_exit_2() {
    let dir = scratch("bad");
    let nan = dir.join("nan.toml");
    std::fs::write(
        &nan,
        format!(
            "method = \"given\"\nK = [1.0, nan, 0.0, 0.0]\nplant_fingerprint = \"{}\"\n",
            tandem::PlantParams::PAPER.fingerprint()
        ),
    )
    .unwrap();
    let bad_config = dir.join("bad.toml");
    std::fs::write(&bad_config, "[loop]\nrate_hz = 0.0\nduration_s = 1.0\n").unwrap();
    // Far above the 1 kHz loop's Nyquist frequency (pi * 1000 rad/s).
    let aliased = dir.join("aliased.toml");
    std::fs::write(
        &aliased,
        tandem::config::PAPER_TOML.replace("omega = 1.5", "omega = 1e12"),
    )
    .unwrap();
    // A named pipe no one writes to: opening it to read would wait forever.
    let pipe = dir.join("pipe.toml");
    let c_pipe = std::ffi::CString::new(pipe.to_str().unwrap()).unwrap();
    // SAFETY: a valid NUL-terminated path.
    assert_eq!(unsafe { libc::mkfifo(c_pipe.as_ptr(), 0o600) }, 0);
    let cases: Vec<(Vec<&str>, &str)> = vec![
        (vec!["solve", "--method", "nope"], "nope"),
        (
            vec!["solve", "--method", "theorem", "--alpha=-1"],
            "--alpha",
        ),
        (
            vec!["solve", "--method", "incremental", "--maximize-decay"],
            "--max-gain",
        ),
        (vec!["certify", "--gain", "1,2,3"], "4 finite numbers"),
        (vec!["certify", "--preset", "fast"], "--preset"),
        (vec!["certify"], "exactly one"),
        (vec!["certify", "--gains", nan.to_str().unwrap()], "K"),
        (
            vec!["certify", "--gains", "no/such/file.toml"],
            "no/such/file.toml",
        ),
        (
            vec![
                "solve",
                "--method",
                "theorem",
                "--config",
                bad_config.to_str().unwrap(),
            ],
            "loop.rate_hz",
        ),
        (vec!["tradeoff", "--max-gain", "0"], "--max-gain"),
        (
            vec![
                "certify",
                "--preset",
                "paper",
                "--config",
                aliased.to_str().unwrap(),
            ],
            "drive.omega",
        ),
        (
            vec!["certify", "--gains", pipe.to_str().unwrap()],
            "named pipe (FIFO)",
        ),
        (
            vec!["certify", "--preset", "paper", "--config", "/dev/zero"],
            "character device",
        ),
    ];
    for (args, needle) in cases {
        let out = synth(&args);
        assert_eq!(out.status.code(), Some(2), "{args:?}: {}", stderr(&out));
        assert!(stderr(&out).contains(needle), "{args:?}: {}", stderr(&out));
    }
    std::fs::remove_dir_all(dir).unwrap();
}

#[test]
fn configs_whose_model_is_not_representable_are_refused_not_solved() {
    // Each value passes on its own; the model they imply (k/m2, 1/m2)
    // overflowed to NaN, and certify then looped forever in a Schur
    // decomposition. The limit is a timeout here only to fail, not hang.
    let dir = scratch("absurd-model");
    for (name, plant) in [
        ("k300", "k = 1e300"),
        ("k100", "k = 1e100"),
        ("m2", "m2 = 1e-320"),
    ] {
        let path = dir.join(format!("{name}.toml"));
        let (field, value) = plant.split_once(" = ").unwrap();
        let paper = if field == "k" { "k = 10.0" } else { "m2 = 1.0" };
        let text = tandem::config::PAPER_TOML.replace(paper, &format!("{field} = {value}"));
        std::fs::write(&path, text).unwrap();
        let mut child = Command::new(env!("CARGO_BIN_EXE_tandem-synth"))
            .args(["certify", "--preset", "paper", "--allow-plant-mismatch"])
            .args(["--config", path.to_str().unwrap()])
            .stderr(std::process::Stdio::piped())
            .spawn()
            .unwrap();
        let started = std::time::Instant::now();
        let status = loop {
            if let Some(status) = child.try_wait().unwrap() {
                break status;
            }
            if started.elapsed() > std::time::Duration::from_secs(60) {
                let _ = child.kill();
                panic!("certify hangs on {plant}");
            }
            std::thread::sleep(std::time::Duration::from_millis(20));
        };
        let out = child.wait_with_output().unwrap();
        assert_eq!(status.code(), Some(2), "{plant}: {}", stderr(&out));
        assert!(
            stderr(&out).contains("`plant`"),
            "{plant}: {}",
            stderr(&out)
        );
    }
}

#[test]
fn decay_rates_and_gain_bounds_past_the_solvers_range_are_usage_errors() {
    for args in [
        vec!["solve", "--method", "theorem", "--alpha", "1e9"],
        vec!["solve", "--method", "incremental", "--alpha", "1e9"],
        vec![
            "solve",
            "--method",
            "incremental",
            "--maximize-decay",
            "--max-gain",
            "1e300",
        ],
        vec!["tradeoff", "--max-gain", "50,1e300"],
        vec!["certify", "--preset", "paper", "--alpha", "1e9"],
    ] {
        let out = synth(&args);
        assert_eq!(out.status.code(), Some(2), "{args:?}: {}", stderr(&out));
        let flag = if args.contains(&"--alpha") {
            "--alpha"
        } else {
            "--max-gain"
        };
        assert!(stderr(&out).contains(flag), "{args:?}: {}", stderr(&out));
    }
}

#[test]
fn the_synthesis_builds_on_the_math_alone() {
    // DEVELOPERS.md's rule: `cargo tree -p tandem-synth` shows no runtime.
    let cargo = std::env::var("CARGO").unwrap_or_else(|_| "cargo".into());
    let out = Command::new(cargo)
        .args([
            "tree",
            "-p",
            "tandem-synth",
            "-e",
            "normal",
            "--prefix",
            "none",
        ])
        .output()
        .unwrap();
    assert!(out.status.success(), "{}", stderr(&out));
    let tree = String::from_utf8_lossy(&out.stdout);
    for runtime in [
        "iceoryx2 ",
        "tandem-runtime ",
        "hdrhistogram ",
        "signal-hook ",
    ] {
        assert!(
            !tree.lines().any(|l| l.starts_with(runtime)),
            "{runtime}in:\n{tree}"
        );
    }
    assert!(tree.lines().any(|l| l.starts_with("tandem ")), "{tree}");
}

/// A published gain, certified into a gains file: a run of it records the
/// certificate as a run of a synthesized gain does.
#[test]
fn certify_writes_the_gain_with_its_certified_rate() {
    let dir = scratch("certify-o");
    let path = dir.join("paper.toml");
    let out = synth(&[
        "certify",
        "--preset",
        "paper",
        "--json",
        "-o",
        path.to_str().unwrap(),
    ]);
    assert!(out.status.success(), "{}", stderr(&out));
    let json: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    let written: toml::Value = toml::from_str(&std::fs::read_to_string(&path).unwrap()).unwrap();
    assert_eq!(written["method"].as_str(), Some("preset:paper"));
    assert_eq!(
        written["certified_decay_rate"].as_float(),
        json["certified_decay_rate"].as_f64()
    );
    let reloaded = synth(&["certify", "--gains", path.to_str().unwrap(), "--json"]);
    assert!(reloaded.status.success(), "{}", stderr(&reloaded));
}

#[test]
fn certify_reports_the_loop_as_it_runs_sampled_held_and_max_held() {
    let out = synth(&[
        "certify",
        "--preset",
        "paper",
        "--sampled",
        "--held",
        "10,0",
        "--max-held-for-rate",
        "0.5",
        "--json",
    ]);
    assert!(out.status.success(), "{}", stderr(&out));
    let json: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(json["loop_rate_hz"], 1000.0);
    let continuous = json["certified_decay_rate"].as_f64().unwrap();
    let sampled = json["sampled_decay_rate"].as_f64().unwrap();
    assert!((sampled - continuous).abs() < 0.01 * continuous, "{json}");
    assert_eq!(json["sampled_certificate_P"].as_array().unwrap().len(), 4);
    let held = json["held"].as_array().unwrap();
    assert_eq!(held[0]["max_held"], 10, "in the order asked");
    let rate = |i: usize| held[i]["certified_rate"].as_f64().unwrap();
    assert!(rate(0) <= rate(1), "{json}");
    let max_held = json["max_held_for_rate"]["max_held"].as_u64().unwrap();
    assert!((10..2000).contains(&max_held), "{json}");
}

#[test]
fn loop_certificate_flags_refuse_bad_values_by_name() {
    for (args, needle) in [
        (vec!["--held", "5000"], "--held"),
        (vec!["--sampled", "--rate", "0"], "--rate"),
        (vec!["--max-held-for-rate", "-1"], "--max-held-for-rate"),
    ] {
        let mut all = vec!["certify", "--preset", "paper"];
        all.extend(args);
        let out = synth(&all);
        assert_eq!(out.status.code(), Some(2), "{all:?}: {}", stderr(&out));
        assert!(stderr(&out).contains(needle), "{all:?}: {}", stderr(&out));
    }
}

#[test]
fn robustness_compares_the_four_gains_in_a_table_a_csv_and_a_png() {
    let dir = scratch("robustness");
    let (png, csv) = (dir.join("curve.png"), dir.join("curve.csv"));
    let out = synth(&[
        "robustness",
        "--held",
        "0,5",
        "--png",
        png.to_str().unwrap(),
        "--csv",
        csv.to_str().unwrap(),
        "--json",
    ]);
    assert!(out.status.success(), "{}", stderr(&out));
    let json: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    let names: Vec<&str> = json["gains"]
        .as_array()
        .unwrap()
        .iter()
        .map(|g| g["name"].as_str().unwrap())
        .collect();
    assert_eq!(names, ["paper", "comparison", "theorem", "incremental"]);
    for gain in json["gains"].as_array().unwrap() {
        let rates = gain["rates"].as_array().unwrap();
        assert!(rates[0]["certified_rate"].as_f64().unwrap() > 0.0, "{gain}");
    }
    let table = std::fs::read_to_string(&csv).unwrap();
    assert!(table.starts_with("max_held,paper,comparison,theorem,incremental\n0,"));
    assert_eq!(table.lines().count(), 3);
    let bytes = std::fs::read(&png).unwrap();
    assert_eq!(&bytes[..8], b"\x89PNG\r\n\x1a\n");
    let svg = std::fs::read_to_string(png.with_extension("svg")).expect("an SVG beside the PNG");
    for text in ["certified rate (1/s)", "paper", "incremental"] {
        assert!(svg.contains(text), "the SVG lacks {text:?}");
    }
    let bad = synth(&["robustness", "--png", "/nonexistent-dir/curve.png"]);
    assert_eq!(bad.status.code(), Some(2));
    assert!(stderr(&bad).contains("--png"), "{}", stderr(&bad));
}

#[test]
fn certify_over_a_box_of_objects_reports_the_robust_rate_or_why_not() {
    let json = |args: &[&str]| -> serde_json::Value {
        let out = synth(args);
        assert!(out.status.success(), "{args:?}: {}", stderr(&out));
        serde_json::from_slice(&out.stdout).unwrap()
    };
    let paper = json(&[
        "certify",
        "--preset",
        "paper",
        "--uncertain",
        "k=5:20",
        "--json",
    ]);
    let robust = paper["robust_decay_rate"].as_f64().unwrap();
    let nominal = paper["certified_decay_rate"].as_f64().unwrap();
    assert!(
        robust > 0.0 && robust < 0.2 * nominal,
        "{robust} of {nominal}"
    );
    assert_eq!(paper["vertices"], 2);
    assert_eq!(paper["box"]["k"], serde_json::json!([5.0, 20.0]));
    let comparison = json(&[
        "certify",
        "--preset",
        "comparison",
        "--uncertain",
        "k=5:20",
        "--json",
    ]);
    assert!(comparison["robust_decay_rate"].is_null());
    assert_eq!(comparison["every_vertex_hurwitz"], true);
    assert!(
        comparison["not_certified_because"]
            .as_str()
            .unwrap()
            .contains("no common P")
    );
    for (region, needle) in [
        ("k=20:5", "--uncertain `k=20:5`: LO 20 is above HI 5"),
        ("m2=0:1", "--uncertain `m2=0:1`: m2 must be > 0"),
        (
            "mass=0:1",
            "--uncertain `mass=0:1`: paper has no parameter \"mass\"",
        ),
        ("k=1:2,k=2:3", "--uncertain `k=2:3`: k is given twice"),
    ] {
        let out = synth(&["certify", "--preset", "paper", "--uncertain", region]);
        assert_eq!(out.status.code(), Some(2), "{region}: {}", stderr(&out));
        assert!(stderr(&out).contains(needle), "{region}: {}", stderr(&out));
    }
}

#[test]
fn map_gives_each_gains_rate_point_by_point_in_a_table_a_csv_and_a_png() {
    let dir = scratch("map");
    let (csv, png) = (dir.join("map.csv"), dir.join("map.png"));
    let out = synth(&[
        "map",
        "--preset",
        "paper",
        "--preset",
        "comparison",
        "--over",
        "k=5:20",
        "--points",
        "4",
        "--json",
        "--csv",
        csv.to_str().unwrap(),
        "--png",
        png.to_str().unwrap(),
    ]);
    assert!(out.status.success(), "{}", stderr(&out));
    let json: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(json["over"], "k");
    let paper = &json["gains"][0];
    assert_eq!(paper["name"], "paper");
    let points = paper["points"].as_array().unwrap();
    let ks: Vec<f64> = points.iter().map(|p| p["k"].as_f64().unwrap()).collect();
    assert_eq!(ks, [5.0, 10.0, 15.0, 20.0]);
    let at_nominal = points[1]["rate"].as_f64().unwrap();
    assert!((at_nominal - 0.786).abs() < 1e-3, "{at_nominal}");
    let table = std::fs::read_to_string(&csv).unwrap();
    assert!(table.starts_with("k,paper,comparison\n5,"), "{table}");
    assert_eq!(&std::fs::read(&png).unwrap()[..4], b"\x89PNG");
    let svg = std::fs::read_to_string(png.with_extension("svg")).expect("an SVG beside the PNG");
    assert!(svg.contains("certified rate (1/s)"), "{svg}");
    for (args, needle) in [
        (
            vec!["map", "--preset", "paper", "--over", "k=5:20,c=1:2"],
            "one parameter",
        ),
        (
            vec!["map", "--over", "k=5:20"],
            "give at least one --preset",
        ),
        (
            vec![
                "map", "--preset", "paper", "--over", "k=5:20", "--points", "1",
            ],
            "--points",
        ),
        (
            vec!["map", "--gain", "1,2,3", "--over", "k=5:20"],
            "--gain needs 4 finite numbers",
        ),
    ] {
        let out = synth(&args);
        assert_eq!(out.status.code(), Some(2), "{args:?}: {}", stderr(&out));
        assert!(stderr(&out).contains(needle), "{args:?}: {}", stderr(&out));
    }
    std::fs::remove_dir_all(dir).unwrap();
}

#[test]
fn robust_solve_writes_a_gain_that_carries_its_box_and_refuses_bad_requests() {
    let dir = scratch("robust");
    let path = dir.join("robust.toml");
    let out = synth(&[
        "solve",
        "--method",
        "robust",
        "--uncertain",
        "k=5:10",
        "--json",
        "-o",
        path.to_str().unwrap(),
    ]);
    assert!(out.status.success(), "{}", stderr(&out));
    let json: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(json["method"], "robust");
    assert_eq!(json["vertices"], 2);
    assert_eq!(json["box"]["k"], serde_json::json!([5.0, 10.0]));
    assert_eq!(json["max_gain"], 1929.0, "the paper gain's norm by default");
    let rate = json["robust_decay_rate"].as_f64().unwrap();
    assert!(rate >= json["alpha"].as_f64().unwrap(), "{rate}");
    assert!(rate > 0.5, "{rate}");
    assert!(json["certified_decay_rate"].as_f64().unwrap() >= rate);
    let mut soft = tandem::PlantParams::PAPER;
    soft.k = 5.0;
    let gains = tandem::Gains::load(&path, &soft, tandem::FingerprintCheck::Enforce).unwrap();
    assert_eq!(gains.method, GainMethod::Robust);
    assert_eq!(gains.certified_decay_rate, Some(rate));
    assert_eq!(
        gains.certified_box.unwrap().describe(),
        "m1=100:100,m2=1:1,c=2:2,c1=2:2,k=5:10,k2=10:10"
    );
    for (args, needle) in [
        (
            vec!["solve", "--method", "robust"],
            "--method robust needs --uncertain",
        ),
        (
            vec![
                "solve",
                "--method",
                "incremental",
                "--uncertain",
                "k=5:10",
                "--alpha",
                "1",
            ],
            "--uncertain belongs to --method robust",
        ),
        (
            vec!["solve", "--method", "robust", "--uncertain", "k=10:5"],
            "--uncertain `k=10:5`: LO 10 is above HI 5",
        ),
        (
            vec!["solve", "--method", "robust", "--uncertain", "m2=0:1"],
            "--uncertain `m2=0:1`: m2 must be > 0",
        ),
    ] {
        let out = synth(&args);
        assert_eq!(out.status.code(), Some(2), "{args:?}");
        assert!(stderr(&out).contains(needle), "{args:?}: {}", stderr(&out));
    }
    let out = synth(&[
        "solve",
        "--method",
        "robust",
        "--uncertain",
        "k=5:20",
        "--max-gain",
        "500",
    ]);
    assert_eq!(out.status.code(), Some(3), "{}", stderr(&out));
    assert!(
        stderr(&out).contains("no gain with |K| <= 500 is certified on the 2 vertices of k=5:20"),
        "{}",
        stderr(&out)
    );
}
