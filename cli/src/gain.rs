//! The flags that choose a gain, the same in every binary that takes one.

use crate::exit::Failure;
use std::path::PathBuf;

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
    pub fn resolve(&self, plant: &tandem::PlantParams) -> Result<Option<tandem::Gains>, Failure> {
        let check = if self.allow_plant_mismatch {
            tandem::FingerprintCheck::Override
        } else {
            tandem::FingerprintCheck::Enforce
        };
        let source = match (&self.gains, &self.preset) {
            (Some(path), _) => tandem::gains::GainSource::File(path.clone()),
            (None, Some(name)) => tandem::gains::GainSource::Preset(name.clone()),
            (None, None) => return Ok(None),
        };
        Ok(Some(tandem::gains::resolve(&source, plant, check)?))
    }

    /// Like [`GainArgs::resolve`], for a process that cannot run without a gain.
    pub fn require(&self, plant: &tandem::PlantParams) -> Result<tandem::Gains, Failure> {
        self.resolve(plant)?
            .ok_or_else(|| Failure::usage("give one of --gains FILE or --preset NAME"))
    }
}
