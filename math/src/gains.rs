//! Gains files (TOML): the gain K, how it was made, and for which plant.
//!
//! A gain only means something for the plant it was made for, so every file
//! carries the fingerprint of the plant parameters; loading it against a
//! config with other parameters is an error unless explicitly overridden.

use crate::model::{Gain, PlantParams};
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};

/// K from Theorem 4.1 with alpha1 = 1e-4, as published.
pub const K_PAPER: [f64; 4] = [-1700.3, -400.2, 783.0, -238.9];
/// K of the paper's comparison approach, as published.
pub const K_COMPARISON: [f64; 4] = [-35.2260, -6.5654, -12.1954, -9.8635];
/// The names [`GainSource::Preset`] accepts.
pub const PRESET_NAMES: [&str; 2] = ["paper", "comparison"];

#[derive(Debug, thiserror::Error)]
pub enum GainsError {
    #[error("cannot read gains file {path}: {source}")]
    Io {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    #[error("cannot write gains file {path}: {source}")]
    Write {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    #[error("gains file {path}: {message}")]
    Parse { path: PathBuf, message: String },
    #[error("gains file {path}: field `{field}` {reason}")]
    Invalid {
        path: PathBuf,
        field: &'static str,
        reason: String,
    },
    #[error("--preset must be one of {PRESET_NAMES:?}, got {name:?}")]
    UnknownPreset { name: String },
    #[error(
        "gains file {path} was made for plant {found}, but the config in use is plant {expected}; \
         synthesize a gain for this plant, or override the check explicitly"
    )]
    FingerprintMismatch {
        path: PathBuf,
        expected: String,
        found: String,
    },
}

/// Solver figures of the synthesis that produced a gain.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SolverFigures {
    pub solver: String,
    pub status: String,
    pub iterations: u32,
    pub solve_time_s: f64,
    /// Decay parameter the LMIs were solved for, where there was one.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub alpha: Option<f64>,
    /// Bound on |K| imposed, where there was one.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub max_gain: Option<f64>,
}

/// A gains file, as stored.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct GainsFile {
    /// How K was made: `theorem`, `incremental`, `preset:paper`, ...
    pub method: String,
    #[serde(rename = "K")]
    pub k: Vec<f64>,
    /// Certified exponential decay rate of the error (1/s), where known.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub certified_decay_rate: Option<f64>,
    /// [`PlantParams::fingerprint`] of the plant K was made for.
    pub plant_fingerprint: String,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub solver: Option<SolverFigures>,
}

/// A validated gain with its provenance.
#[derive(Debug, Clone, PartialEq)]
pub struct Gains {
    pub k: Gain,
    pub method: String,
    pub certified_decay_rate: Option<f64>,
    pub plant_fingerprint: String,
    pub solver: Option<SolverFigures>,
    /// Where it came from: a file path or `preset:NAME`.
    pub origin: String,
}

/// Whether a fingerprint mismatch is an error.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum FingerprintCheck {
    Enforce,
    Override,
}

impl Gains {
    pub fn new(k: Gain, method: &str, plant: &PlantParams) -> Self {
        Self {
            k,
            method: method.to_string(),
            certified_decay_rate: None,
            plant_fingerprint: plant.fingerprint(),
            solver: None,
            origin: "memory".to_string(),
        }
    }

    /// A published gain, made for the paper's plant.
    pub fn preset(name: &str) -> Option<Self> {
        let k = match name {
            "paper" => K_PAPER,
            "comparison" => K_COMPARISON,
            _ => return None,
        };
        let mut gains = Self::new(
            Gain::from(k),
            &format!("preset:{name}"),
            &PlantParams::PAPER,
        );
        gains.origin = format!("preset:{name}");
        Some(gains)
    }

    /// Reads a gains file and checks it against the plant in use.
    pub fn load(
        path: &Path,
        plant: &PlantParams,
        check: FingerprintCheck,
    ) -> Result<Self, GainsError> {
        let text = crate::input::read_text(path).map_err(|source| GainsError::Io {
            path: path.to_path_buf(),
            source,
        })?;
        Self::parse(&text, path, plant, check)
    }

    /// Parses gains TOML; `origin` names it in errors.
    pub fn parse(
        text: &str,
        origin: &Path,
        plant: &PlantParams,
        check: FingerprintCheck,
    ) -> Result<Self, GainsError> {
        let file: GainsFile = toml::from_str(text).map_err(|e| GainsError::Parse {
            path: origin.to_path_buf(),
            message: e.to_string(),
        })?;
        let invalid = |field, reason: String| GainsError::Invalid {
            path: origin.to_path_buf(),
            field,
            reason,
        };
        if file.k.len() != 4 {
            return Err(invalid(
                "K",
                format!("must have 4 entries (one per state), got {}", file.k.len()),
            ));
        }
        if let Some((i, v)) = file.k.iter().enumerate().find(|(_, v)| !v.is_finite()) {
            return Err(invalid("K", format!("entry {i} must be finite, got {v}")));
        }
        if let Some(rate) = file.certified_decay_rate
            && !rate.is_finite()
        {
            return Err(invalid(
                "certified_decay_rate",
                format!("must be finite, got {rate}"),
            ));
        }
        let gains = Self {
            k: Gain::from_iterator(file.k.iter().copied()),
            method: file.method,
            certified_decay_rate: file.certified_decay_rate,
            plant_fingerprint: file.plant_fingerprint,
            solver: file.solver,
            origin: origin.display().to_string(),
        };
        gains.check_plant(plant, check)?;
        Ok(gains)
    }

    /// Errors unless these gains were made for `plant` (or the check is overridden).
    pub fn check_plant(
        &self,
        plant: &PlantParams,
        check: FingerprintCheck,
    ) -> Result<(), GainsError> {
        let expected = plant.fingerprint();
        if check == FingerprintCheck::Enforce && self.plant_fingerprint != expected {
            return Err(GainsError::FingerprintMismatch {
                path: PathBuf::from(&self.origin),
                expected,
                found: self.plant_fingerprint.clone(),
            });
        }
        Ok(())
    }

    pub fn to_file(&self) -> GainsFile {
        GainsFile {
            method: self.method.clone(),
            k: self.k.iter().copied().collect(),
            certified_decay_rate: self.certified_decay_rate,
            plant_fingerprint: self.plant_fingerprint.clone(),
            solver: self.solver.clone(),
        }
    }

    pub fn to_toml(&self) -> String {
        toml::to_string(&self.to_file()).expect("a gains file always serializes")
    }

    pub fn save(&self, path: &Path) -> Result<(), GainsError> {
        std::fs::write(path, self.to_toml()).map_err(|source| GainsError::Write {
            path: path.to_path_buf(),
            source,
        })
    }
}

/// `paper`, `comparison`, or a path to a gains file.
pub fn resolve(
    source: &GainSource,
    plant: &PlantParams,
    check: FingerprintCheck,
) -> Result<Gains, GainsError> {
    match source {
        GainSource::File(path) => Gains::load(path, plant, check),
        GainSource::Preset(name) => {
            let gains = Gains::preset(name)
                .ok_or_else(|| GainsError::UnknownPreset { name: name.clone() })?;
            gains.check_plant(plant, check)?;
            Ok(gains)
        }
    }
}

/// Where a gain comes from. One rule for every binary: `--gains` is always
/// a file and `--preset` always a name, so a file called `paper` is never
/// mistaken for the preset (or the other way round).
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum GainSource {
    Preset(String),
    File(PathBuf),
}
