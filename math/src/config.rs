//! The run configuration (TOML): plant, drive, initial states, loop timing.
//! Every section is optional and defaults to the paper's §4.2 scenario;
//! unknown fields are rejected so that a typo never goes unnoticed.

use crate::paper_plant::{Drive, PlantParams, State};
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};

/// The lowest loop rate accepted.
pub const MIN_RATE_HZ: f64 = 1.0;
/// The highest loop rate accepted.
pub const MAX_RATE_HZ: f64 = 100_000.0;
/// The paper's scenario, as shipped in `config/paper.toml`.
pub const PAPER_TOML: &str = include_str!("../../config/paper.toml");

#[derive(Debug, thiserror::Error)]
pub enum ConfigError {
    #[error("cannot read config file {path}: {source}")]
    Io {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    #[error("config file {path}: {message}")]
    Parse { path: PathBuf, message: String },
    #[error("config field `{field}` {reason}")]
    Invalid { field: String, reason: String },
}

impl ConfigError {
    fn invalid(field: &str, reason: impl Into<String>) -> Self {
        Self::Invalid {
            field: field.to_string(),
            reason: reason.into(),
        }
    }

    /// The offending field, where the error is about one.
    pub fn field(&self) -> Option<&str> {
        match self {
            Self::Invalid { field, .. } => Some(field),
            _ => None,
        }
    }
}

/// Initial states of master (x0) and slave (y0).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Initial {
    pub master: [f64; 4],
    pub slave: [f64; 4],
}

impl Default for Initial {
    fn default() -> Self {
        Self {
            master: [1.0, 0.01, 0.01, 0.01],
            slave: [0.05, 0.0, 0.01, 1.0],
        }
    }
}

/// Loop timing.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Timing {
    pub rate_hz: f64,
    pub duration_s: f64,
}

impl Default for Timing {
    fn default() -> Self {
        Self {
            rate_hz: 1000.0,
            duration_s: 20.0,
        }
    }
}

impl Timing {
    pub fn period(&self) -> f64 {
        1.0 / self.rate_hz
    }

    /// Ticks 0..=last_tick are run; tick k is at k / rate.
    pub fn last_tick(&self) -> u64 {
        (self.duration_s * self.rate_hz).round() as u64
    }

    /// The rate within the accepted range, a positive duration of at most
    /// 1e10 ticks.
    pub fn validate(&self) -> Result<(), ConfigError> {
        let rate = self.rate_hz;
        require_finite("loop.rate_hz", rate)?;
        if !(MIN_RATE_HZ..=MAX_RATE_HZ).contains(&rate) {
            return Err(ConfigError::invalid(
                "loop.rate_hz",
                format!("must be within {MIN_RATE_HZ}..{MAX_RATE_HZ} Hz, got {rate}"),
            ));
        }
        let duration = self.duration_s;
        require_finite("loop.duration_s", duration)?;
        if duration <= 0.0 {
            return Err(ConfigError::invalid(
                "loop.duration_s",
                format!("must be > 0, got {duration}"),
            ));
        }
        if duration * rate > 1e10 {
            return Err(ConfigError::invalid(
                "loop.duration_s",
                format!("{duration} s at {rate} Hz is more than 1e10 ticks"),
            ));
        }
        Ok(())
    }

    /// Time of tick `k`, computed from k (never accumulated) so every
    /// process derives the same bits.
    pub fn tick_time(&self, k: u64) -> f64 {
        k as f64 / self.rate_hz
    }
}

#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, Default)]
#[serde(deny_unknown_fields, default)]
pub struct Config {
    pub plant: PlantParams,
    pub drive: Drive,
    pub initial: Initial,
    #[serde(rename = "loop")]
    pub timing: Timing,
}

/// Whether a config's text names a model file (a top-level `model` key).
pub fn names_a_model(text: &str) -> bool {
    text.parse::<toml::Table>()
        .is_ok_and(|table| table.contains_key("model"))
}

impl Config {
    /// Reads and validates a config file.
    pub fn load(path: &Path) -> Result<Self, ConfigError> {
        let text = crate::input::read_text(path).map_err(|source| ConfigError::Io {
            path: path.to_path_buf(),
            source,
        })?;
        Self::parse(&text, path)
    }

    /// The file at `path`, or the paper's scenario when there is none.
    pub fn load_or_paper(path: Option<&Path>) -> Result<Self, ConfigError> {
        match path {
            Some(path) => Self::load(path),
            None => Ok(Self::default()),
        }
    }

    /// Parses and validates TOML text; `origin` names it in errors.
    pub fn parse(text: &str, origin: &Path) -> Result<Self, ConfigError> {
        if names_a_model(text) {
            return Err(ConfigError::Parse {
                path: origin.to_path_buf(),
                message: "names a model file (`model = ...`): tandem-master, tandem-slave and \
                          tandem-synth take such a config; the recorder and what reads its \
                          recordings take only the paper's family ([plant]) so far"
                    .into(),
            });
        }
        let config: Config = toml::from_str(text).map_err(|e| ConfigError::Parse {
            path: origin.to_path_buf(),
            message: e.to_string(),
        })?;
        config.validate()?;
        Ok(config)
    }

    /// Identity of what both loop processes must agree on (plant, drive,
    /// initial states, rate; not the duration, which the master decides).
    pub fn scenario_id(&self) -> u64 {
        use sha2::{Digest, Sha256};
        let mut same = *self;
        same.timing.duration_s = 1.0;
        let digest = Sha256::digest(same.to_toml().as_bytes());
        u64::from_le_bytes(digest[..8].try_into().expect("8 bytes"))
    }

    pub fn to_toml(&self) -> String {
        toml::to_string(self).expect("a config always serializes")
    }

    pub fn master_initial(&self) -> State {
        State::from(self.initial.master)
    }

    pub fn slave_initial(&self) -> State {
        State::from(self.initial.slave)
    }

    /// Checks the physical and numerical sanity of every field.
    pub fn validate(&self) -> Result<(), ConfigError> {
        for (name, value) in self.plant.named_values() {
            let field = format!("plant.{name}");
            require_finite(&field, value)?;
            let rule = match name {
                "m1" | "m2" => Some((value > 0.0, "must be > 0 (a mass)")),
                "c" | "c1" => Some((value >= 0.0, "must be >= 0 (a damping)")),
                "k" | "k2" => Some((value >= 0.0, "must be >= 0 (a stiffness)")),
                _ => None,
            };
            if let Some((false, reason)) = rule {
                return Err(ConfigError::invalid(
                    &field,
                    format!("{reason}, got {value}"),
                ));
            }
        }
        self.validate_model()?;
        require_finite("drive.amplitude", self.drive.amplitude)?;
        require_finite("drive.omega", self.drive.omega)?;
        for (side, values) in [
            ("initial.master", self.initial.master),
            ("initial.slave", self.initial.slave),
        ] {
            for (i, value) in values.iter().enumerate() {
                require_finite(&format!("{side}[{i}]"), *value)?;
            }
        }
        self.timing.validate()?;
        self.validate_drive_sampling()?;
        Ok(())
    }
}

/// Largest entry of A_q, b_q or B a config may imply (1/s², i.e. natural
/// frequencies up to 1e5 rad/s): beyond it the matrix exponential and the
/// LMIs lose every digit, and at 1e300 they overflow to NaN.
pub const MAX_MODEL_ENTRY: f64 = 1e10;

impl Config {
    /// The model the plant parameters imply must be finite and within
    /// [`MAX_MODEL_ENTRY`]: each parameter may be fine on its own while a
    /// ratio (k / m2 with m2 = 1e-320) is not.
    fn validate_model(&self) -> Result<(), ConfigError> {
        let plant = crate::paper_plant::Plant::new(self.plant);
        let entries = [crate::Mode::Free, crate::Mode::Engaged]
            .into_iter()
            .flat_map(|mode| {
                plant
                    .a(mode)
                    .iter()
                    .chain(plant.affine(mode).iter())
                    .copied()
                    .collect::<Vec<_>>()
            })
            .chain(plant.input_matrix().iter().copied());
        for entry in entries {
            if !(entry.is_finite() && entry.abs() <= MAX_MODEL_ENTRY) {
                return Err(ConfigError::invalid(
                    "plant",
                    format!(
                        "implies a model entry of {entry:e} (a ratio such as k/m2 or 1/m1), \
                         outside ±{MAX_MODEL_ENTRY:e}: masses too small or stiffnesses too large \
                         for a representable model"
                    ),
                ));
            }
        }
        Ok(())
    }
}

impl Config {
    /// The loop samples the drive once a period: at or above the Nyquist
    /// frequency (pi * rate rad/s) the samples alias to another sine, and
    /// the run no longer follows the scenario the config describes.
    fn validate_drive_sampling(&self) -> Result<(), ConfigError> {
        let nyquist = std::f64::consts::PI * self.timing.rate_hz;
        let omega = self.drive.omega;
        if omega.abs() >= nyquist {
            return Err(ConfigError::invalid(
                "drive.omega",
                format!(
                    "must be below the loop's Nyquist frequency pi * loop.rate_hz = \
                     {nyquist:.6} rad/s at {} Hz, got {omega}",
                    self.timing.rate_hz
                ),
            ));
        }
        Ok(())
    }
}

fn require_finite(field: &str, value: f64) -> Result<(), ConfigError> {
    if value.is_finite() {
        Ok(())
    } else {
        Err(ConfigError::invalid(
            field,
            format!("must be finite, got {value}"),
        ))
    }
}
