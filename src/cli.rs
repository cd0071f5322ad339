//! Command-line pieces every loop process shares, so the flags mean the same
//! everywhere.

use crate::config::Config;
use crate::exit::Failure;
use crate::wire::RunId;
use std::path::{Path, PathBuf};

/// Flags common to the loop processes.
#[derive(Debug, Clone, clap::Args)]
pub struct RunArgs {
    /// Scenario TOML (default: the paper's §4.2).
    #[arg(long)]
    pub config: Option<PathBuf>,
    /// Namespace of this run: iceoryx2 prefix and service names.
    #[arg(long, default_value = "default")]
    pub run_id: String,
    /// Write the final statistics as JSON to this file.
    #[arg(long)]
    pub stats_json: Option<PathBuf>,
    /// Sleep until this long before each expected event, then spin (µs):
    /// this VM's timer wake-ups land up to ~100 µs late at p99.
    #[arg(long, default_value_t = 300)]
    pub spin_us: u64,
    #[command(flatten)]
    pub realtime: crate::realtime::RealtimeArgs,
}

impl RunArgs {
    pub fn run_id(&self) -> Result<RunId, Failure> {
        RunId::new(&self.run_id).map_err(|e| Failure::usage(format!("--run-id: {e}")))
    }

    /// The config file with `rate`/`duration` overrides, validated again.
    pub fn config(&self, rate: Option<f64>, duration: Option<f64>) -> Result<Config, Failure> {
        let mut config = Config::load_or_paper(self.config.as_deref())?;
        if let Some(rate) = rate {
            config.timing.rate_hz = rate;
        }
        if let Some(duration) = duration {
            config.timing.duration_s = duration;
        }
        config
            .validate()
            .map_err(|e| Failure::usage(format!("{e} (after --rate/--duration)")))?;
        Ok(config)
    }
}

/// Writes a JSON value to a file, naming the file on failure.
pub fn write_json(path: &Path, value: &serde_json::Value) -> Result<(), Failure> {
    let text = serde_json::to_string_pretty(value).expect("JSON values serialize");
    std::fs::write(path, text + "\n")
        .map_err(|e| Failure::runtime(format!("cannot write {}: {e}", path.display())))
}

/// Where a process takes its gain from: a gains file or a preset, checked
/// against the plant in use.
#[derive(Debug, Clone, Default, clap::Args)]
pub struct GainArgs {
    /// A gains file (from tandem-synth).
    #[arg(long, group = "gain_source")]
    pub gains: Option<PathBuf>,
    /// A published gain: paper or comparison.
    #[arg(long, group = "gain_source")]
    pub preset: Option<String>,
    /// Accept gains made for other plant parameters.
    #[arg(long)]
    pub allow_plant_mismatch: bool,
}

impl GainArgs {
    /// The gains named by the flags, if any, for `plant`.
    pub fn resolve(&self, plant: &crate::PlantParams) -> Result<Option<crate::Gains>, Failure> {
        let check = if self.allow_plant_mismatch {
            crate::FingerprintCheck::Override
        } else {
            crate::FingerprintCheck::Enforce
        };
        let spec = match (&self.gains, &self.preset) {
            (Some(path), _) => path.display().to_string(),
            (None, Some(name)) if crate::gains::PRESET_NAMES.contains(&name.as_str()) => {
                name.clone()
            }
            (None, Some(name)) => {
                return Err(Failure::usage(format!(
                    "--preset must be one of {:?}, got {name:?}",
                    crate::gains::PRESET_NAMES
                )));
            }
            (None, None) => return Ok(None),
        };
        Ok(Some(crate::gains::resolve(&spec, plant, check)?))
    }

    /// Like [`GainArgs::resolve`], for a process that cannot run without a gain.
    pub fn require(&self, plant: &crate::PlantParams) -> Result<crate::Gains, Failure> {
        self.resolve(plant)?
            .ok_or_else(|| Failure::usage("give one of --gains FILE or --preset NAME"))
    }
}
