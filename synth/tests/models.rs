//! `tandem-synth` on model files end to end (docs/model.md, "Any PWA
//! pair"): the paper's object written as matrices gives the family's
//! figures, Chua's circuit gets its certificates, gains files are bound to
//! their model, and every mistake is a usage error naming its file or entry.

use std::path::{Path, PathBuf};
use std::process::Output;
use tandem::gain_method::GainMethod;
use tandem_synth::outcome::ModelCertified;

mod common;

use common::{stderr, synth};

fn scratch(name: &str) -> PathBuf {
    common::scratch("models", name)
}

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("..")
}

fn model(name: &str) -> String {
    root().join("models").join(name).display().to_string()
}

fn parsed<T: serde::de::DeserializeOwned>(out: &Output) -> T {
    assert!(out.status.success(), "{}", stderr(out));
    serde_json::from_slice(&out.stdout).expect("the documented JSON")
}

fn certify_chua(gain: &str) -> ModelCertified {
    parsed(&synth(&[
        "certify",
        "--model",
        &model("chua.toml"),
        &format!("--gain={gain}"),
        "--json",
    ]))
}

/// The acceptance of issue 34 on the paper's example: its object written
/// as matrices gives the family's Theorem 4.1 K to the last bit, and the
/// same certified, sampled and held rates for it.
#[test]
fn the_paper_s_object_as_a_model_file_gives_the_family_s_figures() {
    let family: ModelCertified = parsed(&synth(&["solve", "--method", "theorem", "--json"]));
    let paper = model("paper.toml");
    let general: ModelCertified = parsed(&synth(&[
        "solve", "--model", &paper, "--method", "theorem", "--json",
    ]));
    assert_eq!(general.k, family.k);
    assert_eq!(general.certified_decay_rate, family.certified_decay_rate);
    assert_eq!(
        general.sampled_spectral_radius,
        family.sampled_spectral_radius
    );

    let gain = "--gain=-1700.3,-400.2,783.0,-238.9";
    let loops = ["--sampled", "--held", "0,10"];
    let mut args = vec!["certify", gain, "--json"];
    args.extend(loops);
    let family: ModelCertified = parsed(&synth(&args));
    args.extend(["--model", &paper]);
    let general: ModelCertified = parsed(&synth(&args));
    assert_eq!(general.certified_decay_rate, family.certified_decay_rate);
    assert_eq!(general.theorem_feasible, family.theorem_feasible);
    let (f, g) = (family.running.unwrap(), general.running.unwrap());
    let close =
        |a: Option<f64>, b: Option<f64>| (a.unwrap() - b.unwrap()).abs() <= 1e-9 * a.unwrap();
    assert!(close(
        f.sampled_decay_rate.unwrap(),
        g.sampled_decay_rate.unwrap()
    ));
    for (a, b) in f.held.iter().zip(&g.held) {
        assert!(close(a.certified_rate, b.certified_rate), "{a:?} vs {b:?}");
    }
}

/// Chua's circuit: no certificate without a gain (the master is chaotic),
/// none for K = -5 e1 (its inner cell's closed loop is unstable), a rate
/// growing with k from k = 10; Theorem 4.1 gives a gain, checked.
#[test]
fn chua_s_certificates_grow_with_the_gain_and_theorem_4_1_gives_one() {
    let none = certify_chua("0,0,0");
    assert_eq!(none.certified_decay_rate, None);
    assert!(!none.theorem_feasible);
    let five = certify_chua("-5,0,0");
    assert_eq!(five.certified_decay_rate, None);
    assert!(five.spectral_abscissa[1] > 0.1, "{five:?}");
    let rates: Vec<f64> = ["-10,0,0", "-20,0,0", "-40,0,0"]
        .iter()
        .map(|k| certify_chua(k).certified_decay_rate.expect("certified"))
        .collect();
    assert!(
        rates[0] > 0.0 && rates[0] < rates[1] && rates[1] < rates[2],
        "{rates:?}"
    );

    let theorem: ModelCertified = parsed(&synth(&[
        "solve",
        "--config",
        &root().join("config/chua.toml").display().to_string(),
        "--method",
        "theorem",
        "--json",
    ]));
    assert!(theorem.theorem_feasible);
    assert_eq!(theorem.solver.as_ref().unwrap().status, "Solved");
    assert!(theorem.certified_decay_rate.unwrap() > 0.1, "{theorem:?}");
    assert!(theorem.sampled_spectral_radius.iter().all(|r| *r < 1.0));
}

/// A gains file names its model: it loads on it, and on no other.
#[test]
fn a_model_s_gains_file_loads_on_its_model_only() {
    let dir = scratch("gains");
    let path = dir.join("chua.toml");
    let out = synth(&[
        "solve",
        "--model",
        &model("chua.toml"),
        "--method",
        "incremental",
        "--max-gain",
        "50",
        "-o",
        path.to_str().unwrap(),
        "--json",
    ]);
    let solved: ModelCertified = parsed(&out);
    assert!(solved.gain_norm <= 50.0 * (1.0 + 1e-6), "{solved:?}");
    let reloaded: ModelCertified = parsed(&synth(&[
        "certify",
        "--model",
        &model("chua.toml"),
        "--gains",
        path.to_str().unwrap(),
        "--json",
    ]));
    assert_eq!(reloaded.k, solved.k);
    assert_eq!(reloaded.method, GainMethod::Incremental);
    let out = synth(&[
        "certify",
        "--model",
        &model("paper.toml"),
        "--gains",
        path.to_str().unwrap(),
    ]);
    assert_eq!(out.status.code(), Some(2), "{}", stderr(&out));
    assert!(
        stderr(&out).contains("made for model chua"),
        "{}",
        stderr(&out)
    );
}

fn edited(dir: &Path, name: &str, from: &str, to: &str) -> String {
    let text = std::fs::read_to_string(model("chua.toml")).unwrap();
    assert!(text.contains(from), "{from}");
    let path = dir.join(name);
    std::fs::write(&path, text.replacen(from, to, 1)).unwrap();
    path.display().to_string()
}

/// A malformed model is exit 2 naming file and entry; a field that jumps
/// gets no incremental certificate (exit 3 for its synthesis, said in
/// certify's output) while Theorem 4.1, which allows jumps, still runs.
#[test]
fn malformed_and_discontinuous_models_are_refused_saying_why() {
    let dir = scratch("bad");
    let bad = edited(&dir, "bad.toml", "A = [[", "A = [[1, ");
    let out = synth(&["certify", "--model", &bad, "--gain=-10,0,0"]);
    assert_eq!(out.status.code(), Some(2), "{}", stderr(&out));
    assert!(
        stderr(&out).contains("bad.toml: mode[0].A[0]"),
        "{}",
        stderr(&out)
    );

    let jumps = edited(
        &dir,
        "jumps.toml",
        "b = [\"alpha*(m0 - m1)\", 0, 0]",
        "b = [-1, 0, 0]",
    );
    let solve = [
        "solve",
        "--model",
        &jumps,
        "--method",
        "incremental",
        "--max-gain",
        "50",
    ];
    let out = synth(&solve);
    assert_eq!(out.status.code(), Some(3), "{}", stderr(&out));
    assert!(stderr(&out).contains("jumps across"), "{}", stderr(&out));
    let certified: ModelCertified = parsed(&synth(&[
        "certify",
        "--model",
        &jumps,
        "--gain=-20,0,0",
        "--json",
    ]));
    assert_eq!(certified.certified_decay_rate, None);
    assert!(
        certified
            .incremental_refused
            .unwrap()
            .contains("jumps across")
    );

    let short = synth(&["certify", "--model", &model("chua.toml"), "--gain=-10,0"]);
    assert_eq!(short.status.code(), Some(2));
    assert!(
        stderr(&short).contains("3 finite numbers"),
        "{}",
        stderr(&short)
    );
}

/// A box over a model's named parameters: Chua's incremental gain under
/// |K| <= 50 keeps a certificate over alpha = 8..10 and over alpha and
/// beta, slower as the box grows; the robust synthesis over alpha = 8..10
/// gives a gain whose box certificate is at least as fast, and its gains
/// file records the box.
#[test]
fn chua_s_gains_are_certified_over_boxes_of_its_parameters() {
    let dir = scratch("chua-boxes");
    let chua = model("chua.toml");
    let gains = |name: &str| dir.join(name).display().to_string();
    let nominal = gains("incremental.toml");
    let solve = [
        "solve",
        "--model",
        &chua,
        "--method",
        "incremental",
        "--max-gain",
        "50",
        "-o",
        &nominal,
        "--json",
    ];
    let made: ModelCertified = parsed(&synth(&solve));
    let rate = made.certified_decay_rate.unwrap();
    let boxed = |gains: &str, region: &str| -> f64 {
        let args = [
            "certify",
            "--model",
            &chua,
            "--gains",
            gains,
            "--uncertain",
            region,
            "--json",
        ];
        let found: ModelCertified = parsed(&synth(&args));
        let robust = found.robust.expect("the box certificate");
        robust.robust_decay_rate.expect("certified over the box")
    };
    let alpha = boxed(&nominal, "alpha=8:10");
    let both = boxed(&nominal, "alpha=8:10,beta=12:16");
    assert!(
        rate > alpha && alpha > both && both > 0.0,
        "{rate} {alpha} {both}"
    );

    let robust = gains("robust.toml");
    let solve = [
        "solve",
        "--model",
        &chua,
        "--method",
        "robust",
        "--uncertain",
        "alpha=8:10",
        "--max-gain",
        "50",
        "-o",
        &robust,
        "--json",
    ];
    let made: ModelCertified = parsed(&synth(&solve));
    assert_eq!(made.method, GainMethod::Robust);
    assert!(made.gain_norm <= 50.0 * (1.0 + 1e-6), "{}", made.gain_norm);
    let robust_rate = boxed(&robust, "alpha=8:10");
    assert!(
        robust_rate >= alpha,
        "robust {robust_rate} vs nominal's {alpha}"
    );
    let written = std::fs::read_to_string(&robust).unwrap();
    assert!(
        written.contains("[certified_box]\nalpha = [8.0, 10.0]"),
        "{written}"
    );
}

/// On the paper's model the robust synthesis is the family's, to the bit.
#[test]
fn the_paper_s_robust_synthesis_on_its_model_is_the_family_s() {
    let paper = model("paper.toml");
    let args = [
        "solve",
        "--model",
        &paper,
        "--method",
        "robust",
        "--uncertain",
        "k=2.5:10",
        "--max-gain",
        "1929",
        "--json",
    ];
    let general: ModelCertified = parsed(&synth(&args));
    let family: serde_json::Value = serde_json::from_slice(
        &synth(&[
            "solve",
            "--method",
            "robust",
            "--uncertain",
            "k=2.5:10",
            "--json",
        ])
        .stdout,
    )
    .unwrap();
    let k: Vec<Vec<f64>> = serde_json::from_value(family["K"].clone()).unwrap();
    assert_eq!(general.k, k);
    let boxed = general.robust.unwrap().robust_decay_rate.unwrap();
    assert_eq!(boxed, 0.362, "the family's box certificate of this K");
}

/// A box its corners would not bound, a malformed expression and a box on
/// a parameter the model lacks are exit 2 naming the entry.
#[test]
fn boxes_the_corners_cannot_bound_and_bad_expressions_are_refused_naming_the_entry() {
    let dir = scratch("bad-boxes");
    let text = std::fs::read_to_string(model("chua.toml")).unwrap();
    let squared = dir.join("squared.toml");
    std::fs::write(&squared, text.replace("\"-beta\"", "\"-beta*beta/14\"")).unwrap();
    let squared = squared.display().to_string();
    let certify = |file: &str, region: &str| {
        synth(&[
            "certify",
            "--model",
            file,
            "--gain=-10,0,0",
            "--uncertain",
            region,
        ])
    };
    let out = certify(&squared, "beta=12:16");
    assert_eq!(out.status.code(), Some(2), "{}", stderr(&out));
    let said = stderr(&out);
    assert!(
        said.contains("squared.toml: mode[0].A[2][1]") && said.contains("beta appears squared"),
        "{said}"
    );
    let out = certify(&squared, "alpha=8:10");
    assert!(
        out.status.success(),
        "alpha enters affinely: {}",
        stderr(&out)
    );

    let malformed = edited(&dir, "malformed.toml", "\"-beta\"", "\"-beta +\"");
    let out = certify(&malformed, "alpha=8:10");
    assert_eq!(out.status.code(), Some(2), "{}", stderr(&out));
    assert!(
        stderr(&out).contains("malformed.toml: mode[0].A[2][1]: \"-beta +\""),
        "{}",
        stderr(&out)
    );
    let out = certify(&model("chua.toml"), "k=1:2");
    assert_eq!(out.status.code(), Some(2), "{}", stderr(&out));
    assert!(
        stderr(&out).contains("chua has no parameter \"k\" (it declares alpha, beta, m0, m1)"),
        "{}",
        stderr(&out)
    );
    let out = synth(&[
        "solve",
        "--model",
        &model("chua.toml"),
        "--method",
        "robust",
    ]);
    assert_eq!(out.status.code(), Some(2), "{}", stderr(&out));
    assert!(
        stderr(&out).contains("needs --uncertain"),
        "{}",
        stderr(&out)
    );
}

/// `robustness` on a model compares its Theorem 4.1 and incremental gains
/// under late answers; the bound of the latter must be given.
#[test]
fn robustness_on_a_model_compares_its_two_gains() {
    let chua = model("chua.toml");
    let out = synth(&["robustness", "--model", &chua, "--held", "0,10"]);
    assert_eq!(out.status.code(), Some(2), "{}", stderr(&out));
    assert!(stderr(&out).contains("--max-gain"), "{}", stderr(&out));
    let found: tandem_synth::outcome::Robustness = parsed(&synth(&[
        "robustness",
        "--model",
        &chua,
        "--max-gain",
        "50",
        "--held",
        "0,10",
        "--json",
    ]));
    let names: Vec<&str> = found.gains.iter().map(|g| g.name.as_str()).collect();
    assert_eq!(names, ["theorem", "incremental"]);
    for curve in &found.gains {
        assert_eq!(curve.k.len(), 3);
        let rates: Vec<f64> = curve
            .rates
            .iter()
            .map(|p| p.certified_rate.unwrap())
            .collect();
        assert!(
            rates[0] >= rates[1] && rates[1] > 0.0,
            "{}: {rates:?}",
            curve.name
        );
    }
}

/// A model of more modes than Theorem 4.1 can take in reasonable time is
/// exit 2 at once naming the limit; at the limit, a solve says first how
/// large it is.
#[test]
fn a_model_past_the_mode_limit_is_refused_at_once_and_a_large_one_says_its_size_first() {
    let dir = scratch("mode-limit");
    let text = std::fs::read_to_string(model("thin-cells.toml")).unwrap();
    let start = text.find("[[mode]]").unwrap();
    let end = text.find("[initial]").unwrap();
    let many = format!(
        "{}{}{}",
        &text[..start],
        text[start..end].repeat(17),
        &text[end..]
    );
    let path = dir.join("many.toml");
    std::fs::write(&path, many).unwrap();
    let path = path.display().to_string();
    for args in [
        &["solve", "--model", &path, "--method", "theorem"][..],
        &["certify", "--model", &path, "--gain=-100,-15"],
    ] {
        let began = std::time::Instant::now();
        let out = synth(args);
        assert_eq!(out.status.code(), Some(2), "{args:?}: {}", stderr(&out));
        assert!(began.elapsed() < std::time::Duration::from_secs(5));
        let said = stderr(&out);
        assert!(
            said.contains("many.toml") && said.contains("408 modes; a model has at most 24"),
            "{said}"
        );
    }
    let out = synth(&["certify", "--model", &model("chua.toml"), "--gain=-20,0,0"]);
    let said = stderr(&out);
    assert!(
        said.contains(
            "Theorem 4.1 on 3 modes: LMIs (11) and (12) for each of 9 mode pairs, 55 \
             inequalities in"
        ),
        "{said}"
    );
}

/// The chain of four masses under |K| <= 100 gets a certified gain (the
/// general synthesis once called it infeasible: P = S^{-1} of the chain's
/// ill-conditioned S met the P-form LMIs only to round-off, and the gain's
/// Frobenius norm was held to the bound on its spectral norm). The rate is
/// the one `scripts/check_chain_cvxpy.py` certifies for this gain on its
/// own model code (docs/model.md, "Any PWA pair").
#[test]
fn the_chain_gets_a_certified_incremental_gain_within_its_bound() {
    let dir = scratch("chain");
    let gains = dir.join("chain-gains.toml").display().to_string();
    let chain = model("chain.toml");
    let found: ModelCertified = parsed(&synth(&[
        "solve",
        "--model",
        &chain,
        "--method",
        "incremental",
        "--maximize-decay",
        "--max-gain",
        "100",
        "--json",
        "-o",
        &gains,
    ]));
    assert!(
        found.gain_norm <= 100.0 * (1.0 + 1e-6),
        "{}",
        found.gain_norm
    );
    let rate = found.certified_decay_rate.expect("a certified rate");
    assert!((rate - 4.5833).abs() <= 0.01 * 4.5833, "{rate}");
    let again: ModelCertified = parsed(&synth(&[
        "certify", "--model", &chain, "--gains", &gains, "--json",
    ]));
    assert_eq!(again.k, found.k);
    let recertified = again
        .certified_decay_rate
        .expect("the gains file certifies");
    assert!(
        (recertified - rate).abs() <= 1e-3 * rate,
        "{recertified} vs {rate}"
    );
}

/// The published gains are the paper's model file's presets, and its map
/// is the family's, point for point.
#[test]
fn the_paper_s_presets_and_map_come_from_its_model_file() {
    let paper = model("paper.toml");
    for preset in ["paper", "comparison"] {
        let family: ModelCertified = parsed(&synth(&["certify", "--preset", preset, "--json"]));
        let general: ModelCertified = parsed(&synth(&[
            "certify", "--model", &paper, "--preset", preset, "--json",
        ]));
        assert_eq!(general.k, family.k, "{preset}");
        assert_eq!(general.certified_decay_rate, family.certified_decay_rate);
    }
    let map = [
        "map",
        "--preset",
        "paper",
        "--preset",
        "comparison",
        "--over",
        "k2=1:100",
    ];
    let map = [&map[..], &["--points", "4", "--json"]].concat();
    let family: serde_json::Value = parsed(&synth(&map));
    let general: serde_json::Value = parsed(&synth(&[&map[..], &["--model", &paper]].concat()));
    assert_eq!(general, family);
    let out = synth(&[
        "certify",
        "--model",
        &model("chua.toml"),
        "--preset",
        "paper",
    ]);
    assert_eq!(out.status.code(), Some(2), "{}", stderr(&out));
    assert!(
        stderr(&out).contains("publishes no gain of that name"),
        "{}",
        stderr(&out)
    );
}

/// A config that names a model sets its parameters: the softer object is
/// the paper's model with k = 2.5, the family's soft object to the bit, and
/// the paper's published K is taken there only when asked.
#[test]
fn a_config_sets_the_model_s_parameters() {
    let dir = scratch("soft");
    let config = dir.join("soft.toml");
    let text = format!("model = {:?}\n[parameters]\nk = 2.5\n", model("paper.toml"));
    std::fs::write(&config, text).unwrap();
    let config = config.display().to_string();
    let soft = root().join("config/soft-object.toml").display().to_string();
    let args = [
        "certify",
        "--preset",
        "paper",
        "--allow-plant-mismatch",
        "--json",
    ];
    let family: ModelCertified = parsed(&synth(&[&args[..], &["--config", &soft]].concat()));
    let general: ModelCertified = parsed(&synth(&[&args[..], &["--config", &config]].concat()));
    assert_eq!(general.certified_decay_rate, None);
    assert_eq!(general.certified_decay_rate, family.certified_decay_rate);
    assert_eq!(general.spectral_abscissa, family.spectral_abscissa);
    let out = synth(&["certify", "--preset", "paper", "--config", &config]);
    assert_eq!(out.status.code(), Some(2), "{}", stderr(&out));
    assert!(
        stderr(&out).contains("the config sets k = 2.5"),
        "{}",
        stderr(&out)
    );
}

/// One synthesis: the incremental gains of the paper's model file equal the
/// family's to the bit, in the tradeoff and in the four-gain robustness
/// comparison (its presets, Theorem 4.1's and the incremental gain).
#[test]
fn the_paper_s_model_gives_the_family_s_tradeoff_and_robustness() {
    let paper = model("paper.toml");
    for command in [
        &["tradeoff", "--max-gain", "100,400,2000", "--json"][..],
        &["robustness", "--held", "1,3,10", "--json"][..],
    ] {
        let mut family: serde_json::Value = parsed(&synth(command));
        let general: serde_json::Value = parsed(&synth(&[command, &["--model", &paper]].concat()));
        // |K| is the largest singular value on a model and the Euclidean
        // norm of the family's row: the same number to round-off.
        if let Some(rows) = family.get_mut("rows").and_then(|r| r.as_array_mut()) {
            for (row, other) in rows.iter_mut().zip(general["rows"].as_array().unwrap()) {
                let (a, b) = (
                    row["gain_norm"].as_f64().unwrap(),
                    other["gain_norm"].as_f64().unwrap(),
                );
                assert!((a - b).abs() <= 1e-12 * a, "{a} {b}");
                row["gain_norm"] = other["gain_norm"].clone();
            }
        }
        assert_eq!(general, family, "{command:?}");
    }
}
