//! Every figure `tandem-synth` gives for the paper's example, held: the
//! Theorem 4.1 gain, the certified continuous, sampled and held rates of
//! both published gains, a box, a map, the robust and incremental
//! syntheses. `paper_figures.json` holds each command's `--json` output as
//! it was when this test was written; a change to the model or the
//! synthesis (issue 34: any piecewise-affine pair) must leave them all
//! as they are, to the printed precision.
//!
//! To write the file again after a deliberate change of a figure:
//! `TANDEM_BLESS=1 cargo test --release --workspace --test paper_figures`
//! and say in the commit which figure moved and why.

use serde_json::Value;
use std::path::PathBuf;
use std::process::Command;

/// The commands, each with its flags as a user types them.
const COMMANDS: [&str; 10] = [
    "solve --method theorem --json",
    "solve --method incremental --maximize-decay --max-gain 2000 --json",
    "solve --method robust --uncertain k=5:10 --json",
    "certify --preset paper --sampled --held 1,5,20 --max-held-for-rate 0.5 --json",
    "certify --preset comparison --sampled --held 1,5 --json",
    "certify --preset paper --uncertain k=5:10,c=1:4 --json",
    "certify --gain 20,5,-10,2 --json",
    "tradeoff --max-gain 100,400,2000 --json",
    "map --over k=5:20 --points 4 --preset paper --preset comparison --json",
    "robustness --held 1,3,10 --json",
];

/// Wall-clock figures and solver iteration counts are not the example's:
/// they vary with the machine and with how the problem is assembled.
const NOT_FIGURES: [&str; 4] = [
    "solve_time_s",
    "bisection_time_s",
    "box_time_s",
    "iterations",
];

/// Relative agreement asked of every figure: the solver's own tolerance is
/// about 1e-8, and the figures are printed to 6 significant digits.
const RELATIVE: f64 = 1e-6;
/// Below this a number is zero (a multiplier at the solver's floor).
const ABSOLUTE: f64 = 1e-9;

fn golden_path() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("tests/paper_figures.json")
}

/// OpenBLAS picks its kernels by CPU, and the SDPs' answers move with
/// them (from the Haswell to the SkylakeX kernels of OpenBLAS 0.3.21:
/// Theorem 4.1's K by 6e-6, a bisected held rate by 5.5e-4; docs/synthesis.md):
/// the figures are held on one kernel, so that what moves them is the code.
/// Every x86-64 CPU with AVX2 runs it.
const REFERENCE_KERNEL: &str = "Haswell";

fn run(command: &str) -> Value {
    let mut synth = Command::new(env!("CARGO_BIN_EXE_tandem-synth"));
    if cpu_has("avx2") {
        synth.env("OPENBLAS_CORETYPE", REFERENCE_KERNEL);
    }
    let out = synth
        .args(command.split_whitespace())
        .output()
        .expect("tandem-synth runs");
    assert!(
        out.status.success(),
        "tandem-synth {command}: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    serde_json::from_slice(&out.stdout).unwrap_or_else(|e| panic!("{command}: {e}"))
}

/// Whether /proc/cpuinfo lists the CPU flag `flag`.
fn cpu_has(flag: &str) -> bool {
    std::fs::read_to_string("/proc/cpuinfo")
        .is_ok_and(|info| info.split_whitespace().any(|word| word == flag))
}

/// Where `now` differs from `then`, one line each, by JSON path.
fn differences(path: &str, then: &Value, now: &Value, out: &mut Vec<String>) {
    match (then, now) {
        (Value::Object(a), Value::Object(b)) => {
            let keys: std::collections::BTreeSet<&String> = a.keys().chain(b.keys()).collect();
            for key in keys {
                if NOT_FIGURES.contains(&key.as_str()) {
                    continue;
                }
                let here = format!("{path}.{key}");
                match (a.get(key), b.get(key)) {
                    (Some(x), Some(y)) => differences(&here, x, y, out),
                    (x, y) => out.push(format!("{here}: {x:?} then, {y:?} now")),
                }
            }
        }
        (Value::Array(a), Value::Array(b)) if a.len() == b.len() => {
            for (i, (x, y)) in a.iter().zip(b).enumerate() {
                differences(&format!("{path}[{i}]"), x, y, out);
            }
        }
        (Value::Number(a), Value::Number(b)) => {
            let (x, y) = (a.as_f64().unwrap(), b.as_f64().unwrap());
            if (x - y).abs() > ABSOLUTE.max(RELATIVE * x.abs().max(y.abs())) {
                out.push(format!("{path}: {x:e} then, {y:e} now"));
            }
        }
        _ if then == now => {}
        _ => out.push(format!("{path}: {then} then, {now} now")),
    }
}

#[test]
fn the_paper_example_gives_the_same_figures() {
    let now: Value = COMMANDS
        .iter()
        .map(|command| (command.to_string(), run(command)))
        .collect::<serde_json::Map<_, _>>()
        .into();
    if std::env::var_os("TANDEM_BLESS").is_some() {
        let text = serde_json::to_string_pretty(&now).unwrap() + "\n";
        std::fs::write(golden_path(), text).unwrap();
        return;
    }
    let then: Value = serde_json::from_str(&std::fs::read_to_string(golden_path()).unwrap())
        .expect("paper_figures.json is JSON");
    let mut found = Vec::new();
    differences("", &then, &now, &mut found);
    assert!(
        found.is_empty(),
        "{} figures moved (OpenBLAS kernel {}):\n{}",
        found.len(),
        if cpu_has("avx2") {
            REFERENCE_KERNEL
        } else {
            "the CPU's own, no AVX2"
        },
        found.join("\n")
    );
}

#[test]
fn the_comparison_sees_a_moved_figure() {
    let then = serde_json::json!({"K": [1.0, 2.0], "rate": 0.5, "solve_time_s": 1.0});
    let same = serde_json::json!({"K": [1.0, 2.0 + 1e-9], "rate": 0.5, "solve_time_s": 9.0});
    let moved = serde_json::json!({"K": [1.0, 2.01], "rate": null, "solve_time_s": 1.0});
    let mut found = Vec::new();
    differences("", &then, &same, &mut found);
    assert!(found.is_empty(), "{found:?}");
    differences("", &then, &moved, &mut found);
    assert_eq!(found.len(), 2, "{found:?}");
}
