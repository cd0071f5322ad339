//! Property tests: the config and gains parsers never panic, whatever the
//! bytes; they answer with a value or an error naming the file.

use proptest::prelude::*;
use std::path::Path;
use tandem::config::PAPER_TOML;
use tandem::{Config, FingerprintCheck, Gains, PlantParams};

fn gains_toml() -> String {
    Gains::preset("paper").unwrap().to_toml()
}

/// A valid file with a few bytes replaced, inserted or cut.
fn mutated(base: String) -> impl Strategy<Value = String> {
    let len = base.len();
    (
        proptest::collection::vec((0..len, any::<u8>()), 0..6),
        0..=len,
        any::<bool>(),
    )
        .prop_map(move |(edits, cut, truncate)| {
            let mut bytes = base.clone().into_bytes();
            for (at, byte) in edits {
                if at < bytes.len() {
                    bytes[at] = byte;
                }
            }
            if truncate {
                bytes.truncate(cut);
            }
            String::from_utf8_lossy(&bytes).into_owned()
        })
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 512, ..ProptestConfig::default() })]

    #[test]
    fn config_parser_never_panics_on_any_text(text in "\\PC{0,300}") {
        if let Err(e) = Config::parse(&text, Path::new("fuzz.toml")) {
            prop_assert!(!e.to_string().is_empty());
        }
    }

    #[test]
    fn config_parser_never_panics_on_a_damaged_paper_toml(text in mutated(PAPER_TOML.to_string())) {
        match Config::parse(&text, Path::new("fuzz.toml")) {
            Ok(config) => prop_assert!(config.validate().is_ok()),
            Err(e) => prop_assert!(e.to_string().contains("fuzz.toml") || e.field().is_some()),
        }
    }

    #[test]
    fn gains_parser_never_panics_on_any_text(text in "\\PC{0,300}") {
        let result = Gains::parse(&text, Path::new("g.toml"), &PlantParams::PAPER, FingerprintCheck::Enforce);
        if let Err(e) = result {
            prop_assert!(e.to_string().contains("g.toml"));
        }
    }

    #[test]
    fn gains_parser_never_panics_on_a_damaged_file(text in mutated(gains_toml())) {
        match Gains::parse(&text, Path::new("g.toml"), &PlantParams::PAPER, FingerprintCheck::Enforce) {
            Ok(gains) => prop_assert!(gains.k.iter().all(|v| v.is_finite())),
            Err(e) => prop_assert!(e.to_string().contains("g.toml")),
        }
    }
}
