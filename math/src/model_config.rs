//! A config that names a model file instead of describing the paper's
//! family: `model = "PATH"` (relative to the config's directory) and an
//! optional `[loop]`. The model file holds the dynamics, the drive and the
//! initial states; the config only says which model and how fast.

pub use crate::config::names_a_model;
use crate::config::{ConfigError, Timing};
use crate::pwa::PwaModel;
use serde::Deserialize;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct ModelConfigFile {
    model: PathBuf,
    /// Values for some of the model's named parameters (the softer object
    /// is the paper's model with k = 2.5).
    #[serde(default)]
    parameters: BTreeMap<String, f64>,
    #[serde(rename = "loop", default)]
    timing: Timing,
}

#[derive(serde::Serialize)]
struct ModelConfigFileOut<'a> {
    model: &'a Path,
    #[serde(skip_serializing_if = "BTreeMap::is_empty")]
    parameters: BTreeMap<String, f64>,
    #[serde(rename = "loop")]
    timing: Timing,
}

/// A checked model with the loop timing it runs at.
#[derive(Debug, Clone, PartialEq)]
pub struct ModelConfig {
    /// The model file, as resolved.
    pub model_path: PathBuf,
    /// The model at the config's parameter values.
    pub model: PwaModel,
    /// The parameter values the config sets (the model file's elsewhere).
    pub parameters: BTreeMap<String, f64>,
    pub timing: Timing,
}

/// `models/paper.toml`, built into every binary: the paper's object when
/// no model file is named.
pub const PAPER_MODEL: &str = include_str!("../../models/paper.toml");
/// Where [`PAPER_MODEL`] lives in the repository, for messages.
pub const PAPER_MODEL_PATH: &str = "models/paper.toml";

fn model_error(path: &Path, message: String) -> ConfigError {
    ConfigError::Parse {
        path: path.to_path_buf(),
        message,
    }
}

impl ModelConfig {
    /// A model file on its own, at the default timing (1 kHz, 20 s).
    pub fn of_model_file(path: &Path) -> Result<Self, ConfigError> {
        Self::with_timing(path, BTreeMap::new(), Timing::default())
    }

    fn with_timing(
        model_path: &Path,
        parameters: BTreeMap<String, f64>,
        timing: Timing,
    ) -> Result<Self, ConfigError> {
        let text = crate::input::read_text(model_path).map_err(|source| ConfigError::Io {
            path: model_path.to_path_buf(),
            source,
        })?;
        Self::of_model_text(&text, model_path, parameters, timing)
    }

    fn of_model_text(
        text: &str,
        model_path: &Path,
        parameters: BTreeMap<String, f64>,
        timing: Timing,
    ) -> Result<Self, ConfigError> {
        timing.validate()?;
        let model = PwaModel::parse(text).map_err(|e| model_error(model_path, e.to_string()))?;
        let model = match parameters.is_empty() {
            true => model,
            false => {
                let values: Vec<(String, f64)> = parameters.clone().into_iter().collect();
                model.at(&values).map_err(|e| ConfigError::Invalid {
                    field: "parameters".into(),
                    reason: format!("{}: {e}", model_path.display()),
                })?
            }
        };
        Ok(Self {
            model_path: model_path.to_path_buf(),
            model,
            parameters,
            timing,
        })
    }

    /// A config and its model as texts (a recording's attachments): the
    /// config's `model` path is not followed, `model_text` is that model.
    pub fn parse_with_model(
        text: &str,
        origin: &Path,
        model_text: &str,
        model_origin: &Path,
    ) -> Result<Self, ConfigError> {
        let file: ModelConfigFile =
            toml::from_str(text).map_err(|e| model_error(origin, e.to_string()))?;
        Self::of_model_text(model_text, model_origin, file.parameters, file.timing)
    }

    /// The config as a file naming its model at `model_path`.
    pub fn to_toml(&self, model_path: &Path) -> String {
        let file = ModelConfigFileOut {
            model: model_path,
            parameters: self.parameters.clone(),
            timing: self.timing,
        };
        toml::to_string(&file).expect("a path and two numbers serialize")
    }

    /// A config naming a model, and the model it names.
    pub fn load(path: &Path) -> Result<Self, ConfigError> {
        let text = crate::input::read_text(path).map_err(|source| ConfigError::Io {
            path: path.to_path_buf(),
            source,
        })?;
        Self::parse(&text, path)
    }

    /// Identity of what both loop processes must agree on: the model's
    /// fingerprint, the master's drive, both initial states and the rate
    /// (the run's length aside, as for the family's [`Config::scenario_id`]).
    ///
    /// [`Config::scenario_id`]: crate::config::Config::scenario_id
    pub fn scenario_id(&self) -> u64 {
        use sha2::{Digest, Sha256};
        let mut hasher = Sha256::new();
        hasher.update(b"tandem.model-scenario.v1");
        hasher.update(self.model.fingerprint().as_bytes());
        let scenario = &self.model.scenario;
        let mut put = |v: f64| hasher.update(v.to_bits().to_le_bytes());
        for drive in &scenario.drive {
            put(drive.numbers().len() as f64);
            drive.numbers().iter().for_each(|&(_, v)| put(v));
        }
        scenario.master_initial.iter().for_each(|&v| put(v));
        scenario.slave_initial.iter().for_each(|&v| put(v));
        put(self.timing.rate_hz);
        let digest = hasher.finalize();
        u64::from_le_bytes(digest[..8].try_into().expect("8 bytes"))
    }

    /// The paper's model (`models/paper.toml`, built in) at a `[plant]`
    /// config's plant, drive, initial states and timing: the object and run
    /// such a config describes. Only the values that differ from the file's are set, so the file's
    /// published gains stay its own where the config changes nothing.
    pub fn paper(config: &crate::config::Config) -> Result<Self, ConfigError> {
        let built_in = PwaModel::parse(PAPER_MODEL)
            .map_err(|e| model_error(Path::new(PAPER_MODEL_PATH), e.to_string()))?;
        let p = &config.plant;
        let parameters = [
            ("m1", p.m1),
            ("m2", p.m2),
            ("c", p.c),
            ("c1", p.c1),
            ("k", p.k),
            ("k2", p.k2),
            ("d2", p.d2),
        ]
        .into_iter()
        .filter(|(name, value)| {
            crate::model_parameters::value_of(&built_in.parameters, name)
                .is_none_or(|file| file.to_bits() != value.to_bits())
        })
        .map(|(name, value)| (name.to_string(), value))
        .collect();
        let mut paper = Self::of_model_text(
            PAPER_MODEL,
            Path::new(PAPER_MODEL_PATH),
            parameters,
            config.timing,
        )?;
        paper.model.scenario = crate::pwa_scenario::Scenario::of_config(config);
        Ok(paper)
    }

    /// Parses a config naming a model; `origin` locates the model's path.
    pub fn parse(text: &str, origin: &Path) -> Result<Self, ConfigError> {
        let file: ModelConfigFile =
            toml::from_str(text).map_err(|e| model_error(origin, e.to_string()))?;
        let base = origin.parent().unwrap_or(Path::new("."));
        Self::with_timing(&base.join(&file.model), file.parameters, file.timing)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_family_s_config_is_the_paper_model_at_its_values() {
        let paper = ModelConfig::paper(&crate::config::Config::default()).unwrap();
        assert!(paper.parameters.is_empty(), "{:?}", paper.parameters);
        let plant = crate::Plant::new(crate::config::Config::default().plant);
        assert_eq!(
            paper.model.fingerprint(),
            PwaModel::of_plant(&plant).fingerprint()
        );
        let mut soft = crate::config::Config::default();
        soft.plant.k = 2.5;
        let soft = ModelConfig::paper(&soft).unwrap();
        assert_eq!(soft.parameters, BTreeMap::from([("k".to_string(), 2.5)]));
        let soft_plant = crate::Plant::new(crate::PlantParams {
            k: 2.5,
            ..crate::config::Config::default().plant
        });
        assert_eq!(
            soft.model.fingerprint(),
            PwaModel::of_plant(&soft_plant).fingerprint()
        );
    }

    fn config_path() -> PathBuf {
        Path::new(env!("CARGO_MANIFEST_DIR")).join("../config/any.toml")
    }

    #[test]
    fn a_config_names_its_model_relative_to_itself() {
        let text = "model = \"../models/chua.toml\"\n[loop]\nrate_hz = 2000.0\nduration_s = 5.0\n";
        assert!(names_a_model(text));
        let got = ModelConfig::parse(text, &config_path()).unwrap();
        assert_eq!(got.model.name, "chua");
        assert_eq!(got.timing.rate_hz, 2000.0);
        let family = crate::config::Config::parse(text, Path::new("c.toml")).unwrap_err();
        assert!(
            family.to_string().contains("names a model file"),
            "{family}"
        );
        assert!(!names_a_model(crate::config::PAPER_TOML));
    }

    #[test]
    fn a_config_and_its_model_as_texts_give_the_config_loaded_from_files() {
        let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("../config/chua.toml");
        let loaded = ModelConfig::load(&path).unwrap();
        let model_text = std::fs::read_to_string(&loaded.model_path).unwrap();
        let written = loaded.to_toml(Path::new("model.toml"));
        let again = ModelConfig::parse_with_model(
            &written,
            Path::new("config.toml"),
            &model_text,
            Path::new("model.toml"),
        )
        .unwrap();
        assert_eq!((&again.model, again.timing), (&loaded.model, loaded.timing));
        assert_eq!(again.scenario_id(), loaded.scenario_id());
        let bad = ModelConfig::parse_with_model(
            &written,
            Path::new("config.toml"),
            "name = 3",
            Path::new("model.toml"),
        )
        .unwrap_err();
        assert!(bad.to_string().contains("model.toml"), "{bad}");
    }

    #[test]
    fn a_config_sets_the_model_s_parameters_and_keeps_them_when_written() {
        let text = "model = \"../models/paper.toml\"\n[parameters]\nk = 2.5\n";
        let soft = ModelConfig::parse(text, &config_path()).unwrap();
        let family = crate::config::Config::load(
            &Path::new(env!("CARGO_MANIFEST_DIR")).join("../config/soft-object.toml"),
        )
        .unwrap();
        let compiled = PwaModel::of_plant(&crate::paper_plant::Plant::new(family.plant));
        assert_eq!(soft.model.fingerprint(), compiled.fingerprint());
        let model_text = std::fs::read_to_string(&soft.model_path).unwrap();
        let written = soft.to_toml(Path::new("model.toml"));
        assert!(written.contains("[parameters]\nk = 2.5"), "{written}");
        let again = ModelConfig::parse_with_model(
            &written,
            Path::new("c.toml"),
            &model_text,
            Path::new("model.toml"),
        )
        .unwrap();
        assert_eq!(again.model.fingerprint(), soft.model.fingerprint());
        let unknown = "model = \"../models/paper.toml\"\n[parameters]\nq = 2.5\n";
        let got = ModelConfig::parse(unknown, &config_path()).unwrap_err();
        assert_eq!(got.field(), Some("parameters"), "{got}");
        assert!(got.to_string().contains("parameter q"), "{got}");
        let massless = "model = \"../models/paper.toml\"\n[parameters]\nm1 = 0\n";
        let got = ModelConfig::parse(massless, &config_path()).unwrap_err();
        assert!(got.to_string().contains("must be > 0"), "{got}");
    }

    #[test]
    fn a_missing_model_or_a_bad_loop_is_named() {
        let missing = ModelConfig::parse("model = \"nowhere.toml\"\n", &config_path()).unwrap_err();
        assert!(missing.to_string().contains("nowhere.toml"), "{missing}");
        let slow = "model = \"../models/chua.toml\"\n[loop]\nrate_hz = 0.1\nduration_s = 5.0\n";
        let got = ModelConfig::parse(slow, &config_path()).unwrap_err();
        assert_eq!(got.field(), Some("loop.rate_hz"), "{got}");
        let typo = ModelConfig::parse("model = \"x\"\nplant = 1\n", &config_path()).unwrap_err();
        assert!(typo.to_string().contains("plant"), "{typo}");
    }
}
