//! Gains files (TOML): the gain K, how it was made, and for which plant.
//!
//! A gain only means something for the plant it was made for, so every file
//! carries the fingerprint of the plant parameters; loading it against a
//! config with other parameters is an error unless explicitly overridden.

use crate::gain_method::GainMethod;
use crate::paper_plant::{Gain, PlantParams};
use crate::param_box::{Param, ParamBox, Range};
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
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
    #[error(
        "gains file {path} was made for model {made_for}, not for the model in use, {in_use}; \
         synthesize a gain for this model"
    )]
    ModelMismatch {
        path: PathBuf,
        made_for: String,
        in_use: String,
    },
    #[error(
        "gains file {path} was certified on the box {region}, and the config's object is not in \
         it ({why}); certify a box that holds it, or override the check explicitly"
    )]
    OutsideBox {
        path: PathBuf,
        region: String,
        why: String,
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
    pub method: GainMethod,
    #[serde(rename = "K")]
    pub k: Vec<f64>,
    /// Certified exponential decay rate of the error (1/s), where known.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub certified_decay_rate: Option<f64>,
    /// [`PlantParams::fingerprint`] of the plant K was made for.
    pub plant_fingerprint: String,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub solver: Option<SolverFigures>,
    /// The box of object parameters the gain was certified on, every one
    /// of m1, m2, c, c1, k, k2 as [LO, HI]; `certified_decay_rate` holds
    /// for every object in it.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub certified_box: Option<BTreeMap<String, [f64; 2]>>,
}

/// Whether a gain's certificate covers the object a run is configured with.
#[derive(Debug, Clone, PartialEq)]
pub enum Coverage {
    /// The plant the gain was made for.
    Nominal,
    /// A plant in the box the gain was certified on.
    InBox,
    /// Neither: the run has no certificate (said for people).
    Outside(String),
}

impl Coverage {
    pub fn is_certified(&self) -> bool {
        !matches!(self, Coverage::Outside(_))
    }

    /// One line for people and recordings: `the plant it was made for`,
    /// `in its certified box k=5:10`, `outside its certificate: k = 25 ...`.
    pub fn describe(&self, gains: &Gains) -> String {
        match self {
            Coverage::Nominal => "certified: the plant it was made for".into(),
            Coverage::InBox => format!(
                "certified: in the box {}",
                gains
                    .certified_box
                    .as_ref()
                    .map(ParamBox::describe)
                    .unwrap_or_default()
            ),
            Coverage::Outside(why) => format!("outside its certificate: {why}"),
        }
    }
}

/// A validated gain with its provenance.
#[derive(Debug, Clone, PartialEq)]
pub struct Gains {
    pub k: Gain,
    pub method: GainMethod,
    pub certified_decay_rate: Option<f64>,
    pub plant_fingerprint: String,
    pub solver: Option<SolverFigures>,
    /// The complete box it was certified on, if any.
    pub certified_box: Option<ParamBox>,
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
    pub fn new(k: Gain, method: GainMethod, plant: &PlantParams) -> Self {
        Self {
            k,
            method,
            certified_decay_rate: None,
            plant_fingerprint: plant.fingerprint(),
            solver: None,
            certified_box: None,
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
            GainMethod::Preset(name.into()),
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
        if let Some(model) = model_of_gains_file(text) {
            return Err(GainsError::Parse {
                path: origin.to_path_buf(),
                message: format!(
                    "it is model {model}'s gains file; this run is the paper's object with a \
                     [plant] config, which takes the paper's gains file or a preset"
                ),
            });
        }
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
        let certified_box = file
            .certified_box
            .as_ref()
            .map(read_box)
            .transpose()
            .map_err(|reason| invalid("certified_box", reason))?;
        let gains = Self {
            k: Gain::from_iterator(file.k.iter().copied()),
            method: file.method,
            certified_decay_rate: file.certified_decay_rate,
            plant_fingerprint: file.plant_fingerprint,
            solver: file.solver,
            certified_box,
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
        if check == FingerprintCheck::Override {
            return Ok(());
        }
        match (self.coverage(plant), &self.certified_box) {
            (Coverage::Nominal | Coverage::InBox, _) => Ok(()),
            (Coverage::Outside(why), Some(region)) => Err(GainsError::OutsideBox {
                path: PathBuf::from(&self.origin),
                region: region.describe(),
                why,
            }),
            (Coverage::Outside(_), None) => Err(GainsError::FingerprintMismatch {
                path: PathBuf::from(&self.origin),
                expected: plant.fingerprint(),
                found: self.plant_fingerprint.clone(),
            }),
        }
    }

    /// Whether this gain's certificate covers `plant`: the plant it was made
    /// for, or one in the box it was certified on. The incremental
    /// certificate does not depend on d2 (it moves where the contact
    /// engages, not A_q or B), so a box ignores it.
    pub fn coverage(&self, plant: &PlantParams) -> Coverage {
        if self.plant_fingerprint == plant.fingerprint() {
            return Coverage::Nominal;
        }
        match &self.certified_box {
            Some(region) => match region.outside(plant) {
                None => Coverage::InBox,
                Some(why) => Coverage::Outside(why),
            },
            None => Coverage::Outside(format!(
                "made for plant {}, the config's is {}",
                self.plant_fingerprint,
                plant.fingerprint()
            )),
        }
    }

    pub fn to_file(&self) -> GainsFile {
        GainsFile {
            method: self.method.clone(),
            k: self.k.iter().copied().collect(),
            certified_decay_rate: self.certified_decay_rate,
            plant_fingerprint: self.plant_fingerprint.clone(),
            solver: self.solver.clone(),
            certified_box: self.certified_box.as_ref().map(|region| {
                region
                    .ranges
                    .iter()
                    .map(|r| (r.param.name().to_string(), [r.lo, r.hi]))
                    .collect()
            }),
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

/// A stored box: every parameter, each range valid.
fn read_box(stored: &BTreeMap<String, [f64; 2]>) -> Result<ParamBox, String> {
    let mut ranges = Vec::new();
    for (name, [lo, hi]) in stored {
        let param = Param::of(name).ok_or_else(|| format!("has no parameter {name:?}"))?;
        ranges.push(Range::new(param, *lo, *hi).map_err(|why| format!("`{name}`: {why}"))?);
    }
    ranges.sort_by_key(|r| r.param);
    let region = ParamBox { ranges };
    if !region.is_complete() {
        return Err("must give every one of m1, m2, c, c1, k, k2".into());
    }
    Ok(region)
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

/// The model a model's gains file names (its `model` key), if `text` is one.
fn model_of_gains_file(text: &str) -> Option<String> {
    let table = text.parse::<toml::Table>().ok()?;
    if table.contains_key("plant_fingerprint") {
        return None;
    }
    table.get("model")?.as_str().map(String::from)
}
