//! What a recording of a model's run says before any sample: the run's
//! entries with the model's name and fingerprint, the config, the model
//! file and the gains file attached, and the gain's entries.

use std::collections::BTreeMap;
use std::path::Path;
use tandem::model_config::ModelConfig;
use tandem::pwa_gains::ModelGains;
use tandem_cli::Failure;
use tandem_format::metadata;

/// Metadata records (name -> entries) and attachments (name, media type, bytes).
pub type Records = (
    Vec<(String, BTreeMap<String, String>)>,
    Vec<(String, String, Vec<u8>)>,
);

fn read_file(path: &Path) -> Result<Vec<u8>, Failure> {
    tandem::input::read_regular(path, Some(tandem::input::MAX_TEXT_BYTES))
        .map_err(|e| Failure::usage(format!("cannot read {}: {e}", path.display())))
}

fn owned<const N: usize>(entries: [(&str, String); N]) -> BTreeMap<String, String> {
    (entries.into_iter())
        .map(|(k, v)| (k.to_string(), v))
        .collect()
}

/// The records of run `run_id` of `config` (its file's text
/// `config_text`), with its gains file if one is given.
pub fn model_records(
    config_text: Vec<u8>,
    config: &ModelConfig,
    run_id: &str,
    gains: Option<&Path>,
) -> Result<Records, Failure> {
    let scenario = format!("{:016x}", config.scenario_id());
    let entries = owned([
        (metadata::RUN_VERSION, env!("CARGO_PKG_VERSION").to_string()),
        (metadata::RUN_ID, run_id.to_string()),
        (metadata::RUN_SCENARIO_ID, scenario),
        (metadata::RUN_RATE_HZ, config.timing.rate_hz.to_string()),
        (metadata::RUN_MODEL, config.model.name.clone()),
        (metadata::RUN_MODEL_FINGERPRINT, config.model.fingerprint()),
        (
            metadata::RUN_STEPPER_VERSION,
            tandem::pwa_stepper::STEPPER_VERSION.to_string(),
        ),
        (
            metadata::RUN_MASTER_SAMPLE_TYPE,
            tandem_runtime::wire::MASTER_SAMPLE_TYPE.to_string(),
        ),
        (
            metadata::RUN_SLAVE_SAMPLE_TYPE,
            tandem_runtime::wire::SLAVE_SAMPLE_TYPE.to_string(),
        ),
    ]);
    let toml = "application/toml".to_string();
    let mut metadata = vec![(metadata::RUN.to_string(), entries)];
    let mut attachments = vec![
        ("config.toml".into(), toml.clone(), config_text),
        (
            "model.toml".into(),
            toml.clone(),
            read_file(&config.model_path)?,
        ),
    ];
    if let Some(path) = gains {
        let gains = ModelGains::load(path, &config.model)?;
        metadata.push((metadata::GAINS.to_string(), gain_entries(&gains, path)));
        attachments.push(("gains.toml".into(), toml, read_file(path)?));
    }
    Ok((metadata, attachments))
}

fn gain_entries(gains: &ModelGains, path: &Path) -> BTreeMap<String, String> {
    let file = &gains.file;
    let mut entries = owned([
        (metadata::GAIN_K, format!("{:?}", file.k)),
        (metadata::GAIN_METHOD, file.method.to_string()),
        (
            metadata::GAIN_MODEL_FINGERPRINT,
            file.model_fingerprint.clone(),
        ),
        (metadata::GAIN_ORIGIN, path.display().to_string()),
        (
            metadata::GAIN_OBJECT_CERTIFIED,
            file.certified_decay_rate.is_some().to_string(),
        ),
        (
            metadata::GAIN_CERTIFICATE,
            match file.certified_decay_rate {
                Some(rate) => format!(
                    "certified: model {} ({}), decay rate {rate:.4} 1/s",
                    file.model, file.method
                ),
                None => format!("model {} ({}), no certified rate", file.model, file.method),
            },
        ),
    ]);
    if let Some(rate) = file.certified_decay_rate {
        entries.insert(metadata::GAIN_CERTIFIED_DECAY_RATE.into(), rate.to_string());
    }
    entries
}
