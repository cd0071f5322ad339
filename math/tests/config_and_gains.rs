//! Config and gains files: the paper defaults, and every rejection names its field.

use std::path::Path;
use tandem::config::{ConfigError, PAPER_TOML};
use tandem::gains::{GainsError, K_COMPARISON, K_PAPER, resolve};
use tandem::{Config, FingerprintCheck, Gain, Gains, PlantParams};

fn parse(text: &str) -> Result<Config, ConfigError> {
    Config::parse(text, Path::new("test.toml"))
}

fn invalid_field(text: &str) -> String {
    match parse(text) {
        Err(e) => {
            let field = e
                .field()
                .unwrap_or_else(|| panic!("no field in {e}"))
                .to_string();
            assert!(e.to_string().contains(&field), "message {e} lacks {field}");
            field
        }
        Ok(_) => panic!("accepted: {text}"),
    }
}

#[test]
fn shipped_paper_config_is_the_default() {
    assert_eq!(parse(PAPER_TOML).unwrap(), Config::default());
    let on_disk =
        Config::load(&Path::new(env!("CARGO_MANIFEST_DIR")).join("../config/paper.toml")).unwrap();
    assert_eq!(on_disk, Config::default());
    assert_eq!(Config::default().plant, PlantParams::PAPER);
    assert_eq!(Config::default().timing.last_tick(), 20_000);
    assert_eq!(parse("").unwrap(), Config::default());
    let round = parse(&Config::default().to_toml()).unwrap();
    assert_eq!(round, Config::default());
}

#[test]
fn partial_config_overrides_the_paper() {
    let c = parse("[loop]\nrate_hz = 10000.0\nduration_s = 2.0\n").unwrap();
    assert_eq!(c.timing.rate_hz, 10_000.0);
    assert_eq!(c.plant, PlantParams::PAPER);
}

#[test]
fn every_validation_names_its_field() {
    let cases = [
        (
            "[plant]\nm1 = 0.0\nm2 = 1.0\nc = 2.0\nc1 = 2.0\nk = 10.0\nk2 = 10.0\nd2 = 0.01",
            "plant.m1",
        ),
        (
            "[plant]\nm1 = 100.0\nm2 = -1.0\nc = 2.0\nc1 = 2.0\nk = 10.0\nk2 = 10.0\nd2 = 0.01",
            "plant.m2",
        ),
        (
            "[plant]\nm1 = 100.0\nm2 = 1.0\nc = -2.0\nc1 = 2.0\nk = 10.0\nk2 = 10.0\nd2 = 0.01",
            "plant.c",
        ),
        (
            "[plant]\nm1 = 100.0\nm2 = 1.0\nc = 2.0\nc1 = -0.1\nk = 10.0\nk2 = 10.0\nd2 = 0.01",
            "plant.c1",
        ),
        (
            "[plant]\nm1 = 100.0\nm2 = 1.0\nc = 2.0\nc1 = 2.0\nk = -10.0\nk2 = 10.0\nd2 = 0.01",
            "plant.k",
        ),
        (
            "[plant]\nm1 = 100.0\nm2 = 1.0\nc = 2.0\nc1 = 2.0\nk = 10.0\nk2 = -1.0\nd2 = 0.01",
            "plant.k2",
        ),
        (
            "[plant]\nm1 = 100.0\nm2 = 1.0\nc = 2.0\nc1 = 2.0\nk = 10.0\nk2 = 10.0\nd2 = nan",
            "plant.d2",
        ),
        (
            "[plant]\nm1 = inf\nm2 = 1.0\nc = 2.0\nc1 = 2.0\nk = 10.0\nk2 = 10.0\nd2 = 0.01",
            "plant.m1",
        ),
        ("[drive]\namplitude = nan\nomega = 1.5", "drive.amplitude"),
        ("[drive]\namplitude = 1.5\nomega = -inf", "drive.omega"),
        ("[drive]\namplitude = 1.5\nomega = 1e12", "drive.omega"),
        // Exactly pi * 1000 rad/s, the Nyquist frequency of the 1 kHz loop.
        (
            "[drive]\namplitude = 1.5\nomega = -3141.592653589793",
            "drive.omega",
        ),
        (
            "[drive]\namplitude = 1.5\nomega = 300.0\n[loop]\nrate_hz = 95.0\nduration_s = 1.0",
            "drive.omega",
        ),
        (
            "[initial]\nmaster = [1.0, nan, 0.0, 0.0]\nslave = [0.0, 0.0, 0.0, 0.0]",
            "initial.master[1]",
        ),
        (
            "[initial]\nmaster = [1.0, 0.0, 0.0, 0.0]\nslave = [0.0, 0.0, 0.0, inf]",
            "initial.slave[3]",
        ),
        ("[loop]\nrate_hz = 0.5\nduration_s = 1.0", "loop.rate_hz"),
        (
            "[loop]\nrate_hz = 200000.0\nduration_s = 1.0",
            "loop.rate_hz",
        ),
        ("[loop]\nrate_hz = nan\nduration_s = 1.0", "loop.rate_hz"),
        (
            "[loop]\nrate_hz = 1000.0\nduration_s = 0.0",
            "loop.duration_s",
        ),
        (
            "[loop]\nrate_hz = 1000.0\nduration_s = -3.0",
            "loop.duration_s",
        ),
        (
            "[loop]\nrate_hz = 1000.0\nduration_s = inf",
            "loop.duration_s",
        ),
    ];
    for (text, field) in cases {
        assert_eq!(invalid_field(text), field, "for {text}");
    }
}

#[test]
fn unknown_fields_and_bad_syntax_are_parse_errors_naming_the_file() {
    for text in [
        "[plant]\nm3 = 1.0",
        "[loops]\nrate_hz = 1.0",
        "[loop]\nrate_hz = \"fast\"\nduration_s = 1.0",
        "[loop\n",
        "[initial]\nmaster = [1.0, 2.0]\nslave = [0.0, 0.0, 0.0, 0.0]",
    ] {
        match parse(text) {
            Err(e @ ConfigError::Parse { .. }) => assert!(e.to_string().contains("test.toml")),
            other => panic!("{text}: {other:?}"),
        }
    }
    let below_nyquist = parse("[drive]\namplitude = 1.5\nomega = 3141.59\n").unwrap();
    assert_eq!(below_nyquist.drive.omega, 3141.59);
    let missing = Config::load(Path::new("no/such/config.toml")).unwrap_err();
    assert!(matches!(missing, ConfigError::Io { .. }));
    assert!(missing.to_string().contains("no/such/config.toml"));
}

fn parse_gains(text: &str, check: FingerprintCheck) -> Result<Gains, GainsError> {
    Gains::parse(text, Path::new("g.toml"), &PlantParams::PAPER, check)
}

fn gains_text(k: &str, fingerprint: &str) -> String {
    format!("method = \"given\"\nK = {k}\nplant_fingerprint = \"{fingerprint}\"\n")
}

#[test]
fn presets_carry_the_published_gains() {
    let paper = Gains::preset("paper").unwrap();
    assert_eq!(paper.k, Gain::from(K_PAPER));
    assert_eq!(paper.k[0], 1e3 * -1.7003);
    assert_eq!(
        Gains::preset("comparison").unwrap().k,
        Gain::from(K_COMPARISON)
    );
    assert!(Gains::preset("other").is_none());
    let params = PlantParams::PAPER;
    assert_eq!(
        resolve(
            &tandem::gains::GainSource::Preset("paper".into()),
            &params,
            FingerprintCheck::Enforce
        )
        .unwrap(),
        paper
    );
}

#[test]
fn gains_round_trip_through_toml() {
    let mut gains = Gains::preset("comparison").unwrap();
    gains.certified_decay_rate = Some(0.0123);
    gains.solver = Some(tandem::gains::SolverFigures {
        solver: "clarabel".into(),
        status: "Solved".into(),
        iterations: 17,
        solve_time_s: 0.001,
        alpha: Some(1e-4),
        max_gain: None,
    });
    let back = parse_gains(&gains.to_toml(), FingerprintCheck::Enforce).unwrap();
    assert_eq!(back.k, gains.k);
    assert_eq!(back.certified_decay_rate, gains.certified_decay_rate);
    assert_eq!(back.solver, gains.solver);
    let dir = std::env::temp_dir().join(format!("tandem-gains-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("g.toml");
    gains.save(&path).unwrap();
    let loaded = Gains::load(&path, &PlantParams::PAPER, FingerprintCheck::Enforce).unwrap();
    assert_eq!(loaded.k, gains.k);
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn bad_gains_files_are_rejected_with_the_field() {
    let fp = PlantParams::PAPER.fingerprint();
    let short = parse_gains(
        &gains_text("[1.0, 2.0, 3.0]", &fp),
        FingerprintCheck::Enforce,
    );
    assert!(
        matches!(&short, Err(GainsError::Invalid { field: "K", .. })),
        "{short:?}"
    );
    assert!(short.unwrap_err().to_string().contains("4 entries"));
    let nan = parse_gains(
        &gains_text("[1.0, nan, 3.0, 4.0]", &fp),
        FingerprintCheck::Enforce,
    );
    assert!(matches!(nan, Err(GainsError::Invalid { field: "K", .. })));
    let inf = parse_gains(
        &gains_text("[1.0, 2.0, -inf, 4.0]", &fp),
        FingerprintCheck::Enforce,
    );
    assert!(matches!(inf, Err(GainsError::Invalid { field: "K", .. })));
    let unknown = parse_gains(
        &format!("{}extra = 1\n", gains_text("[1.0, 2.0, 3.0, 4.0]", &fp)),
        FingerprintCheck::Enforce,
    );
    assert!(matches!(unknown, Err(GainsError::Parse { .. })));
    let missing = parse_gains(
        "method = \"given\"\nK = [1.0, 2.0, 3.0, 4.0]\n",
        FingerprintCheck::Enforce,
    );
    assert!(
        missing
            .unwrap_err()
            .to_string()
            .contains("plant_fingerprint")
    );
    let misspelt = parse_gains(
        &gains_text("[1.0, 2.0, 3.0, 4.0]", &fp).replace("given", "theorm"),
        FingerprintCheck::Enforce,
    )
    .unwrap_err()
    .to_string();
    assert!(
        misspelt.contains("g.toml") && misspelt.contains("method `theorm`"),
        "{misspelt}"
    );
    let io = Gains::load(
        Path::new("no/gains.toml"),
        &PlantParams::PAPER,
        FingerprintCheck::Enforce,
    );
    assert!(io.unwrap_err().to_string().contains("no/gains.toml"));
}

#[test]
fn gains_for_another_plant_are_refused_unless_overridden() {
    let mut other = PlantParams::PAPER;
    other.m2 = 2.0;
    let text = gains_text("[1.0, 2.0, 3.0, 4.0]", &other.fingerprint());
    let err = parse_gains(&text, FingerprintCheck::Enforce).unwrap_err();
    assert!(matches!(err, GainsError::FingerprintMismatch { .. }));
    assert!(err.to_string().contains(&other.fingerprint()));
    assert!(err.to_string().contains(&PlantParams::PAPER.fingerprint()));
    assert!(parse_gains(&text, FingerprintCheck::Override).is_ok());
    let preset = resolve(
        &tandem::gains::GainSource::Preset("paper".into()),
        &other,
        FingerprintCheck::Enforce,
    );
    assert!(matches!(
        preset,
        Err(GainsError::FingerprintMismatch { .. })
    ));
}

/// A gains file certified on k in 5..10 around the paper's object.
fn boxed_gains_text(entries: &str) -> String {
    format!(
        "{}\n[certified_box]\n{entries}\n",
        gains_text("[1.0, 2.0, 3.0, 4.0]", &PlantParams::PAPER.fingerprint())
    )
}

const PAPER_BOX_K_5_10: &str = "m1 = [100.0, 100.0]\nm2 = [1.0, 1.0]\nc = [2.0, 2.0]\nc1 = [2.0, 2.0]\nk = [5.0, 10.0]\nk2 = [10.0, 10.0]";

#[test]
fn a_gain_certified_on_a_box_serves_every_object_in_it_and_refuses_the_others() {
    use tandem::Coverage;
    let text = boxed_gains_text(PAPER_BOX_K_5_10);
    let mut soft = PlantParams::PAPER;
    soft.k = 6.0;
    let gains = Gains::parse(&text, Path::new("g.toml"), &soft, FingerprintCheck::Enforce).unwrap();
    assert_eq!(gains.coverage(&PlantParams::PAPER), Coverage::Nominal);
    assert_eq!(gains.coverage(&soft), Coverage::InBox);
    let round_trip = Gains::parse(
        &gains.to_toml(),
        Path::new("again.toml"),
        &soft,
        FingerprintCheck::Enforce,
    )
    .unwrap();
    assert_eq!(round_trip.certified_box, gains.certified_box);
    let mut stiff = PlantParams::PAPER;
    stiff.k = 25.0;
    let err = Gains::parse(
        &text,
        Path::new("g.toml"),
        &stiff,
        FingerprintCheck::Enforce,
    )
    .unwrap_err();
    assert!(matches!(err, GainsError::OutsideBox { .. }), "{err}");
    assert!(err.to_string().contains("k = 25 is outside 5..10"), "{err}");
    let kept = Gains::parse(
        &text,
        Path::new("g.toml"),
        &stiff,
        FingerprintCheck::Override,
    )
    .unwrap();
    assert_eq!(
        kept.coverage(&stiff),
        Coverage::Outside("k = 25 is outside 5..10".into())
    );
    let paper = Gains::preset("paper").unwrap();
    assert!(matches!(paper.coverage(&soft), Coverage::Outside(_)));
}

#[test]
fn a_bad_certified_box_is_refused_naming_the_field() {
    for (entries, needle) in [
        (
            "k = [5.0, 10.0]",
            "must give every one of m1, m2, c, c1, k, k2",
        ),
        (
            &PAPER_BOX_K_5_10.replace("k = [5.0, 10.0]", "k = [10.0, 5.0]"),
            "`k`: LO 10 is above HI 5",
        ),
        (
            &PAPER_BOX_K_5_10.replace("m2 = [1.0, 1.0]", "m2 = [0.0, 1.0]"),
            "`m2`: a mass must be > 0",
        ),
        (
            &format!("{PAPER_BOX_K_5_10}\nq = [1.0, 2.0]"),
            "has no parameter \"q\"",
        ),
    ] {
        let err = parse_gains(&boxed_gains_text(entries), FingerprintCheck::Enforce).unwrap_err();
        let message = err.to_string();
        assert!(
            message.contains("field `certified_box`") && message.contains(needle),
            "{entries}: {message}"
        );
    }
}
