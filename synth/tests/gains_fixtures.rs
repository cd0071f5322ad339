//! Gains files written by the release before models had named parameters
//! (fixtures/gains-v1, made by `./run.sh`'s commands at eafd27d) load and
//! certify as they did: the same certified rates, the same box rate.

use serde_json::Value;
use std::path::PathBuf;

mod common;

use common::{scratch, stderr, synth};

fn fixture(name: &str) -> String {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("tests/fixtures/gains-v1")
        .join(name)
        .display()
        .to_string()
}

fn model(name: &str) -> String {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("../models")
        .join(name)
        .display()
        .to_string()
}

fn certified(args: &[&str]) -> Value {
    let out = synth(args);
    assert!(out.status.success(), "{args:?}: {}", stderr(&out));
    serde_json::from_slice(&out.stdout).unwrap()
}

fn close(found: &Value, key: &str, expected: f64) {
    let value = found[key]
        .as_f64()
        .unwrap_or_else(|| panic!("{key} in {found}"));
    assert!(
        (value - expected).abs() <= 1e-6 * expected,
        "{key}: {value}, before {expected}"
    );
}

/// The certified rates the release that wrote them gave (`certify --gains
/// F --json`, 2026-12-22).
#[test]
fn the_paper_s_gains_files_certify_as_before() {
    for (name, rate) in [
        ("theorem.toml", 0.45724999999999993),
        ("paper.toml", 0.7860625),
        ("comparison.toml", 0.07287604177327059),
        ("robust.toml", 0.7935678342147037),
    ] {
        let found = certified(&["certify", "--gains", &fixture(name), "--json"]);
        close(&found, "certified_decay_rate", rate);
    }
    let boxed = certified(&[
        "certify",
        "--gains",
        &fixture("robust.toml"),
        "--uncertain",
        "k=2.5:10",
        "--json",
    ]);
    close(&boxed, "robust_decay_rate", 0.362);
}

/// The same files on the paper's model file: the same rates, and the
/// robust gain over its box.
#[test]
fn the_paper_s_gains_files_certify_as_before_on_its_model_file() {
    let paper = model("paper.toml");
    for (name, rate) in [
        ("theorem.toml", 0.45724999999999993),
        ("paper.toml", 0.7860625),
        ("comparison.toml", 0.07287604177327059),
        ("robust.toml", 0.7935678342147037),
    ] {
        let args = [
            "certify",
            "--model",
            &paper,
            "--gains",
            &fixture(name),
            "--json",
        ];
        close(&certified(&args), "certified_decay_rate", rate);
    }
    let boxed = certified(&[
        "certify",
        "--model",
        &paper,
        "--gains",
        &fixture("robust.toml"),
        "--uncertain",
        "k=2.5:10",
        "--json",
    ]);
    close(&boxed, "robust_decay_rate", 0.362);
    let chua = synth(&[
        "certify",
        "--model",
        &model("chua.toml"),
        "--gains",
        &fixture("paper.toml"),
    ]);
    assert_eq!(chua.status.code(), Some(2), "{}", stderr(&chua));
    assert!(
        stderr(&chua).contains("does not declare m1, m2"),
        "{}",
        stderr(&chua)
    );
}

#[test]
fn chua_s_gains_files_certify_as_before() {
    for (name, rate) in [
        ("chua-theorem.toml", 0.6977420355368134),
        ("chua-incremental.toml", 2.229044529217634),
    ] {
        let found = certified(&[
            "certify",
            "--model",
            &model("chua.toml"),
            "--gains",
            &fixture(name),
            "--json",
        ]);
        close(&found, "certified_decay_rate", rate);
        assert_eq!(found["theorem_feasible"], Value::Bool(true), "{name}");
    }
}

/// An earlier gain certified again and written out is bound to the model
/// as it is now: the new file loads without the earlier fingerprint.
#[test]
fn an_earlier_gain_written_again_carries_today_s_fingerprint() {
    let out = scratch("gains_fixtures", "rewritten").join("chua.toml");
    let out = out.display().to_string();
    let chua = model("chua.toml");
    let old = fixture("chua-incremental.toml");
    certified(&[
        "certify", "--model", &chua, "--gains", &old, "-o", &out, "--json",
    ]);
    let written = std::fs::read_to_string(&out).unwrap();
    assert!(
        !written.contains("3c898c54b4e732e217624c7db1fbf95f"),
        "{written}"
    );
    let again = certified(&["certify", "--model", &chua, "--gains", &out, "--json"]);
    close(&again, "certified_decay_rate", 2.229044529217634);
}
