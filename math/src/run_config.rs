//! What a loop process runs: the paper's family (a [`Config`] with
//! `[plant]`) or a model file (a config naming one, [`ModelConfig`]). Both
//! sides of a loop load the same file and agree on its scenario id.

use crate::config::{Config, ConfigError, Timing};
use crate::model_config::{ModelConfig, names_a_model};
use crate::pwa::PwaModel;
use std::path::Path;

#[derive(Debug, Clone, PartialEq)]
#[expect(
    clippy::large_enum_variant,
    reason = "read once per process and never moved in a loop"
)]
pub enum RunConfig {
    Family(Config),
    Model(ModelConfig),
}

impl RunConfig {
    /// The config at `path` of either kind, or the paper's scenario.
    pub fn load_or_paper(path: Option<&Path>) -> Result<Self, ConfigError> {
        let Some(path) = path else {
            return Ok(Self::Family(Config::default()));
        };
        let text = crate::input::read_text(path).map_err(|source| ConfigError::Io {
            path: path.to_path_buf(),
            source,
        })?;
        if names_a_model(&text) {
            Ok(Self::Model(ModelConfig::parse(&text, path)?))
        } else {
            Ok(Self::Family(Config::parse(&text, path)?))
        }
    }

    pub fn timing(&self) -> &Timing {
        match self {
            Self::Family(config) => &config.timing,
            Self::Model(config) => &config.timing,
        }
    }

    pub fn timing_mut(&mut self) -> &mut Timing {
        match self {
            Self::Family(config) => &mut config.timing,
            Self::Model(config) => &mut config.timing,
        }
    }

    /// Checks every field again (after a flag changed the timing).
    pub fn validate(&self) -> Result<(), ConfigError> {
        match self {
            Self::Family(config) => config.validate(),
            Self::Model(config) => config.timing.validate(),
        }
    }

    /// What both sides must agree on, the run's length aside.
    pub fn scenario_id(&self) -> u64 {
        match self {
            Self::Family(config) => config.scenario_id(),
            Self::Model(config) => config.scenario_id(),
        }
    }

    /// The dynamics as a model: a model file's own, or the family's
    /// compiled one (the same fingerprint either way).
    pub fn model(&self) -> PwaModel {
        match self {
            Self::Family(config) => PwaModel::of_config(config),
            Self::Model(config) => config.model.clone(),
        }
    }

    /// The paper's family, for what only runs it so far.
    pub fn family(&self) -> Option<&Config> {
        match self {
            Self::Family(config) => Some(config),
            Self::Model(_) => None,
        }
    }
}
