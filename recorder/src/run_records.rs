//! What a recording says before any sample, for every run: the `tandem`
//! record ([`RunRecord`]: the paper's plant file or the model by name and
//! fingerprint), the config attached (and a model's file), and the gain's
//! record with its gains file.

use std::collections::BTreeMap;
use std::path::Path;
use tandem::model_config::ModelConfig;
use tandem::pwa_gains::ModelGains;
use tandem::run_config::RunConfig;
use tandem_cli::{Failure, GainArgs};
use tandem_format::run_record::{GainRecord, GainTarget, RunObject, RunRecord};
use tandem_format::tick_format::TickFormat;

/// Metadata records (name -> entries) and attachments (name, media type, bytes).
pub type Records = (
    Vec<(String, BTreeMap<String, String>)>,
    Vec<(String, String, Vec<u8>)>,
);

const TOML: &str = "application/toml";

fn read_file(path: &Path) -> Result<Vec<u8>, Failure> {
    tandem::input::read_regular(path, Some(tandem::input::MAX_TEXT_BYTES))
        .map_err(|e| Failure::usage(format!("cannot read {}: {e}", path.display())))
}

/// The records of run `run_id` of `run` (its config file's text
/// `config_text`), with the gain `gain` names, if it names one.
pub fn run_records(
    run: &RunConfig,
    run_id: &str,
    config_text: Vec<u8>,
    gain: &GainArgs,
    tick_format: TickFormat,
) -> Result<Records, Failure> {
    let object = match run.plant_file() {
        Some(plant_file) => RunObject::PlantFile {
            plant_fingerprint: plant_file.plant.fingerprint(),
            config_toml: plant_file.to_toml(),
        },
        None => RunObject::Model {
            name: run.model().name.clone(),
            fingerprint: run.model().fingerprint(),
        },
    };
    let record = RunRecord {
        version: env!("CARGO_PKG_VERSION").to_string(),
        run_id: run_id.to_string(),
        scenario_id: run.scenario_id(),
        rate_hz: run.timing().rate_hz,
        object,
        stepper_version: Some(tandem::pwa_stepper::STEPPER_VERSION.to_string()),
        master_sample_type: tandem_runtime::wire::MASTER_SAMPLE_TYPE.to_string(),
        slave_sample_type: tandem_runtime::wire::SLAVE_SAMPLE_TYPE.to_string(),
        tick_format,
    };
    let mut metadata = vec![(tandem_format::metadata::RUN.to_string(), record.entries())];
    let mut attachments = vec![("config.toml".to_string(), TOML.to_string(), config_text)];
    if run.plant_file().is_none() {
        let model_text = read_file(&run.model_config().model_path)?;
        attachments.push(("model.toml".into(), TOML.into(), model_text));
    }
    if let Some((record, text)) = gain_record(run, gain)? {
        metadata.push((tandem_format::metadata::GAINS.to_string(), record.entries()));
        attachments.push(("gains.toml".into(), TOML.into(), text));
    }
    Ok((metadata, attachments))
}

/// The record of the gain `gain` names for `run`, with the gains file's
/// text, if it names one; refused (exit 2) where it does not fit the run.
pub fn gain_record(
    run: &RunConfig,
    gain: &GainArgs,
) -> Result<Option<(GainRecord, Vec<u8>)>, Failure> {
    match run.plant_file() {
        Some(plant_file) => plant_gain(gain, &plant_file.plant),
        None => model_gain(gain, run.model_config()),
    }
}

/// The paper's gain (a gains file or a preset) on `plant`, with the text
/// attached: the file's, or the preset as a gains file.
fn plant_gain(
    gain: &GainArgs,
    plant: &tandem::PlantParams,
) -> Result<Option<(GainRecord, Vec<u8>)>, Failure> {
    let Some(gains) = gain.resolve(plant)? else {
        return Ok(None);
    };
    let coverage = gains.coverage(plant);
    let record = GainRecord {
        k: vec![gains.k.as_slice().to_vec()],
        method: gains.method.clone(),
        made_for: GainTarget::Plant(gains.plant_fingerprint.clone()),
        origin: gains.origin.clone(),
        certified_decay_rate: gains.certified_decay_rate,
        certified_box: gains.certified_box.as_ref().map(|region| region.describe()),
        object_certified: coverage.is_certified(),
        certificate: coverage.describe(&gains),
    };
    let text = match &gain.gains {
        Some(path) => read_file(path)?,
        None => gains.to_toml().into_bytes(),
    };
    Ok(Some((record, text)))
}

/// A model's gains file, checked against the model; a preset is the
/// paper's and refused (exit 2).
fn model_gain(
    gain: &GainArgs,
    config: &ModelConfig,
) -> Result<Option<(GainRecord, Vec<u8>)>, Failure> {
    if gain.preset.is_some() {
        return Err(Failure::usage(format!(
            "--preset names the paper's published gains; model {} takes --gains FILE",
            config.model.name
        )));
    }
    let Some(path) = &gain.gains else {
        return Ok(None);
    };
    let gains = ModelGains::load(path, &config.model)?;
    let file = &gains.file;
    let record = GainRecord {
        k: file.k.clone(),
        method: file.method.clone(),
        made_for: GainTarget::Model(file.model_fingerprint.clone()),
        origin: path.display().to_string(),
        certified_decay_rate: file.certified_decay_rate,
        certified_box: None,
        object_certified: file.certified_decay_rate.is_some(),
        certificate: file.certificate(),
    };
    Ok(Some((record, read_file(path)?)))
}
