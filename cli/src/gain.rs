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

/// The gain a slave runs, for either kind of object, with what its
/// certificate covers.
#[derive(Debug, Clone, PartialEq)]
pub struct LoopGain {
    /// K, m x n of the run's model.
    pub k: nalgebra::DMatrix<f64>,
    /// Where it came from: a file's path or `preset:NAME`.
    pub origin: String,
    /// What its certificate covers, for people.
    pub certificate: String,
    pub certified: bool,
}

impl GainArgs {
    /// The gain for `run`: for a `[plant]` file, the paper's gains file or
    /// preset, checked against its plant; otherwise a model's gains file, checked against its
    /// fingerprint and shape.
    pub fn require_for(&self, run: &tandem::run_config::RunConfig) -> Result<LoopGain, Failure> {
        let Some(config) = run.plant_file() else {
            return self.model_gain(run.model_config());
        };
        let gains = self.require(&config.plant)?;
        let coverage = gains.coverage(&config.plant);
        Ok(LoopGain {
            k: nalgebra::DMatrix::from_row_slice(1, 4, gains.k.as_slice()),
            certificate: coverage.describe(&gains),
            certified: coverage.is_certified(),
            origin: gains.origin,
        })
    }

    fn model_gain(&self, config: &tandem::model_config::ModelConfig) -> Result<LoopGain, Failure> {
        let name = &config.model.name;
        if self.preset.is_some() {
            return Err(Failure::usage(format!(
                "--preset names the paper's published gains; model {name} takes a gains file \
                 (tandem-synth solve --config ... --output FILE, then --gains FILE)"
            )));
        }
        let Some(path) = &self.gains else {
            return Err(Failure::usage(format!(
                "model {name} needs --gains FILE (from tandem-synth solve --config ... --output FILE)"
            )));
        };
        let gains = tandem::pwa_gains::ModelGains::load(path, &config.model)?;
        Ok(LoopGain {
            certified: gains.file.certified_decay_rate.is_some(),
            certificate: gains.file.certificate(),
            k: gains.k,
            origin: path.display().to_string(),
        })
    }
}

/// The gain a tool that starts the loop's processes passes them: its
/// `--gains` file, or the paper's preset without one; checked against the
/// run `config` names before anything starts (exit 2 naming the file).
pub fn check_run_files(
    config: Option<&std::path::Path>,
    gains: Option<&std::path::Path>,
) -> Result<LoopGain, Failure> {
    let run = tandem::run_config::RunConfig::load_or_paper(config)
        .map_err(|e| Failure::usage(format!("--config: {e}")))?;
    let gain = GainArgs {
        gains: gains.map(std::path::Path::to_path_buf),
        preset: (gains.is_none() && run.plant_file().is_some()).then(|| "paper".into()),
        allow_plant_mismatch: false,
    };
    gain.require_for(&run)
}
