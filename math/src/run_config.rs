//! What a loop process runs: a model at its timing ([`ModelConfig`]). A
//! config file names a model (`model = "PATH"`) or, in the paper's own
//! format, gives the paper's object by its physical parameters (`[plant]`,
//! `config/paper.toml`): that is `models/paper.toml` at those values, and
//! the file is kept beside it so its gains files and recordings keep the
//! format their readers know. Both sides of a loop load the same file and
//! agree on its scenario id.

use crate::config::{Config, ConfigError, Timing};
use crate::model_config::{ModelConfig, names_a_model};
use crate::pwa::PwaModel;
use std::path::Path;

#[derive(Debug, Clone, PartialEq)]
pub struct RunConfig {
    model: ModelConfig,
    /// The `[plant]` file the model was read from, if it was one; its
    /// timing is `model`'s (see [`RunConfig::plant_file`]).
    plant_file: Option<Config>,
}

impl RunConfig {
    /// A config naming a model, as it was read.
    pub fn of_model(model: ModelConfig) -> Self {
        Self {
            model,
            plant_file: None,
        }
    }

    /// The paper's object as a `[plant]` file describes it.
    pub fn of_plant_file(config: Config) -> Result<Self, ConfigError> {
        Ok(Self {
            model: ModelConfig::paper(&config)?,
            plant_file: Some(config),
        })
    }

    /// The paper's scenario (`config/paper.toml`), what runs without a config.
    pub fn paper() -> Self {
        Self::of_plant_file(Config::default()).expect("the built-in paper scenario is valid")
    }

    /// The config at `path` of either kind, or the paper's scenario.
    pub fn load_or_paper(path: Option<&Path>) -> Result<Self, ConfigError> {
        let Some(path) = path else {
            return Ok(Self::paper());
        };
        let text = crate::input::read_text(path).map_err(|source| ConfigError::Io {
            path: path.to_path_buf(),
            source,
        })?;
        if names_a_model(&text) {
            Ok(Self::of_model(ModelConfig::parse(&text, path)?))
        } else {
            Self::of_plant_file(Config::parse(&text, path)?)
        }
    }

    pub fn timing(&self) -> &Timing {
        &self.model.timing
    }

    pub fn timing_mut(&mut self) -> &mut Timing {
        &mut self.model.timing
    }

    /// Checks every field again (after a flag changed the timing).
    pub fn validate(&self) -> Result<(), ConfigError> {
        match self.plant_file() {
            Some(config) => config.validate(),
            None => self.model.timing.validate(),
        }
    }

    /// What both sides must agree on, the run's length aside: a `[plant]`
    /// file's own id, so that its recordings keep theirs.
    pub fn scenario_id(&self) -> u64 {
        match self.plant_file() {
            Some(config) => config.scenario_id(),
            None => self.model.scenario_id(),
        }
    }

    /// The model with its parameters and timing.
    pub fn model_config(&self) -> &ModelConfig {
        &self.model
    }

    /// The dynamics, drive and initial states the loop steps.
    pub fn model(&self) -> &PwaModel {
        &self.model.model
    }

    /// The `[plant]` file this run was read from, at the run's timing: what
    /// the paper's gains files and recordings are written against.
    pub fn plant_file(&self) -> Option<Config> {
        self.plant_file.map(|config| Config {
            timing: self.model.timing,
            ..config
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_plant_file_runs_the_paper_model_at_its_scenario() {
        let mut soft = Config::default();
        soft.plant.k = 2.5;
        soft.drive.amplitude = 0.5;
        soft.initial.slave[0] = 0.2;
        let run = RunConfig::of_plant_file(soft).unwrap();
        let family = PwaModel::of_config(&soft);
        assert_eq!(run.model().fingerprint(), family.fingerprint());
        assert_eq!(run.model().scenario, family.scenario);
        assert_eq!(run.scenario_id(), soft.scenario_id());
        assert_eq!(run.plant_file(), Some(soft));
    }

    #[test]
    fn the_plant_file_follows_the_run_s_timing() {
        let mut run = RunConfig::paper();
        run.timing_mut().rate_hz = 2000.0;
        let file = run.plant_file().unwrap();
        assert_eq!(file.timing.rate_hz, 2000.0);
        assert_ne!(run.scenario_id(), Config::default().scenario_id());
        run.timing_mut().rate_hz = 0.0;
        let error = run.validate().unwrap_err();
        assert_eq!(error.field(), Some("loop.rate_hz"));
    }
}
