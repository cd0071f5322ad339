//! The `tandem` and `tandem.gains` metadata records as types: one writer
//! for every run, the paper's and a model's, and one reader that names the
//! entry it misses. MCAP metadata is a map of strings; the entries' texts
//! are those recordings have always had, so earlier readers read them.

use crate::metadata as names;
use crate::tick_format::TickFormat;
use std::collections::BTreeMap;
use tandem::gain_method::GainMethod;

/// A record's entries, as MCAP stores them.
pub type Entries = BTreeMap<String, String>;

/// What the `tandem` record says the loop ran.
#[derive(Debug, Clone, PartialEq)]
pub enum RunObject {
    /// A `[plant]` config: its plant's fingerprint and the config as TOML.
    PlantFile {
        plant_fingerprint: String,
        config_toml: String,
    },
    /// A model: its name and fingerprint.
    Model { name: String, fingerprint: String },
}

/// The `tandem` record: versions, run id, scenario, rate, object, samples.
#[derive(Debug, Clone, PartialEq)]
pub struct RunRecord {
    pub version: String,
    pub run_id: String,
    /// The config's scenario id at the recorded rate.
    pub scenario_id: u64,
    pub rate_hz: f64,
    pub object: RunObject,
    /// The stepper that made the run; recordings before 2026-12 have none.
    pub stepper_version: Option<String>,
    pub master_sample_type: String,
    pub slave_sample_type: String,
    /// The per-tick messages' format; recordings before v2 name none.
    pub tick_format: TickFormat,
}

/// What a gain was made for: a plant's fingerprint or a model's.
#[derive(Debug, Clone, PartialEq)]
pub enum GainTarget {
    Plant(String),
    Model(String),
}

/// The `tandem.gains` record: K by rows and what certifies it.
#[derive(Debug, Clone, PartialEq)]
pub struct GainRecord {
    /// One row per input, one column per state.
    pub k: Vec<Vec<f64>>,
    pub method: GainMethod,
    pub made_for: GainTarget,
    /// Where the gain came from (a preset, a file).
    pub origin: String,
    pub certified_decay_rate: Option<f64>,
    /// The box it was certified on (`m1=100:100,...`), if any.
    pub certified_box: Option<String>,
    /// Whether the run's object is the gain's, or inside its box.
    pub object_certified: bool,
    /// That, said for people.
    pub certificate: String,
}

fn put(entries: &mut Entries, name: &str, value: impl ToString) {
    entries.insert(name.to_string(), value.to_string());
}

/// Reads one entry of `record`, naming it and the record where it is
/// missing or does not parse.
fn entry<T: std::str::FromStr>(entries: &Entries, record: &str, name: &str) -> Result<T, String> {
    let text = entries
        .get(name)
        .ok_or_else(|| format!("has no `{name}` in its `{record}` metadata"))?;
    text.parse()
        .map_err(|_| format!("its `{record}` metadata `{name}` is not valid: {text:?}"))
}

fn optional<T: std::str::FromStr>(
    entries: &Entries,
    record: &str,
    name: &str,
) -> Result<Option<T>, String> {
    match entries.contains_key(name) {
        true => entry(entries, record, name).map(Some),
        false => Ok(None),
    }
}

impl RunRecord {
    pub fn entries(&self) -> Entries {
        let mut out = Entries::new();
        put(&mut out, names::RUN_VERSION, &self.version);
        put(&mut out, names::RUN_ID, &self.run_id);
        let scenario = format!("{:016x}", self.scenario_id);
        put(&mut out, names::RUN_SCENARIO_ID, scenario);
        put(&mut out, names::RUN_RATE_HZ, self.rate_hz);
        match &self.object {
            RunObject::PlantFile {
                plant_fingerprint,
                config_toml,
            } => {
                put(&mut out, names::RUN_PLANT_FINGERPRINT, plant_fingerprint);
                put(&mut out, names::RUN_CONFIG, config_toml);
            }
            RunObject::Model { name, fingerprint } => {
                put(&mut out, names::RUN_MODEL, name);
                put(&mut out, names::RUN_MODEL_FINGERPRINT, fingerprint);
            }
        }
        if let Some(stepper) = &self.stepper_version {
            put(&mut out, names::RUN_STEPPER_VERSION, stepper);
        }
        put(
            &mut out,
            names::RUN_MASTER_SAMPLE_TYPE,
            &self.master_sample_type,
        );
        put(
            &mut out,
            names::RUN_SLAVE_SAMPLE_TYPE,
            &self.slave_sample_type,
        );
        put(
            &mut out,
            crate::tick_format::ENTRY,
            self.tick_format.entry(),
        );
        out
    }

    /// The record of a recording's metadata, or what is missing or wrong.
    pub fn read(metadata: &BTreeMap<String, Entries>) -> Result<Self, String> {
        let record = names::RUN;
        let entries = metadata
            .get(record)
            .ok_or_else(|| format!("has no `{record}` metadata record"))?;
        let get = |name| entry::<String>(entries, record, name);
        let scenario: String = get(names::RUN_SCENARIO_ID)?;
        let object = match entries.get(names::RUN_MODEL) {
            Some(name) => RunObject::Model {
                name: name.clone(),
                fingerprint: get(names::RUN_MODEL_FINGERPRINT)?,
            },
            None => RunObject::PlantFile {
                plant_fingerprint: get(names::RUN_PLANT_FINGERPRINT)?,
                config_toml: get(names::RUN_CONFIG)?,
            },
        };
        Ok(Self {
            version: get(names::RUN_VERSION)?,
            run_id: get(names::RUN_ID)?,
            scenario_id: u64::from_str_radix(&scenario, 16).map_err(|_| {
                format!("its `{record}` metadata `scenario_id` is not 16 hex digits: {scenario:?}")
            })?,
            rate_hz: entry(entries, record, names::RUN_RATE_HZ)?,
            object,
            stepper_version: optional(entries, record, names::RUN_STEPPER_VERSION)?,
            master_sample_type: get(names::RUN_MASTER_SAMPLE_TYPE)?,
            slave_sample_type: get(names::RUN_SLAVE_SAMPLE_TYPE)?,
            tick_format: TickFormat::of_entry(
                entries.get(crate::tick_format::ENTRY).map(String::as_str),
            )?,
        })
    }
}

impl GainRecord {
    pub fn entries(&self) -> Entries {
        let mut out = Entries::new();
        put(&mut out, names::GAIN_K, format!("{:?}", self.k));
        put(&mut out, names::GAIN_METHOD, &self.method);
        match &self.made_for {
            GainTarget::Plant(fingerprint) => {
                put(&mut out, names::GAIN_PLANT_FINGERPRINT, fingerprint)
            }
            GainTarget::Model(fingerprint) => {
                put(&mut out, names::GAIN_MODEL_FINGERPRINT, fingerprint)
            }
        }
        put(&mut out, names::GAIN_ORIGIN, &self.origin);
        if let Some(rate) = self.certified_decay_rate {
            put(&mut out, names::GAIN_CERTIFIED_DECAY_RATE, rate);
        }
        if let Some(region) = &self.certified_box {
            put(&mut out, names::GAIN_CERTIFIED_BOX, region);
        }
        put(
            &mut out,
            names::GAIN_OBJECT_CERTIFIED,
            self.object_certified,
        );
        put(&mut out, names::GAIN_CERTIFICATE, &self.certificate);
        out
    }

    /// The gains record of a recording's metadata, None where it has none.
    pub fn read(metadata: &BTreeMap<String, Entries>) -> Result<Option<Self>, String> {
        let record = names::GAINS;
        let Some(entries) = metadata.get(record) else {
            return Ok(None);
        };
        let get = |name| entry::<String>(entries, record, name);
        let made_for = match entries.get(names::GAIN_MODEL_FINGERPRINT) {
            Some(fingerprint) => GainTarget::Model(fingerprint.clone()),
            None => GainTarget::Plant(get(names::GAIN_PLANT_FINGERPRINT)?),
        };
        let k_text: String = get(names::GAIN_K)?;
        Ok(Some(Self {
            k: k_rows(&k_text)
                .ok_or_else(|| format!("its `{record}` metadata `K` is not rows: {k_text:?}"))?,
            method: entry(entries, record, names::GAIN_METHOD)?,
            made_for,
            origin: get(names::GAIN_ORIGIN)?,
            certified_decay_rate: optional(entries, record, names::GAIN_CERTIFIED_DECAY_RATE)?,
            certified_box: optional(entries, record, names::GAIN_CERTIFIED_BOX)?,
            object_certified: entry(entries, record, names::GAIN_OBJECT_CERTIFIED)?,
            certificate: get(names::GAIN_CERTIFICATE)?,
        }))
    }
}

/// K as written: rows `[[k11, ...], ...]`, or, in recordings before
/// 2026-12-22, the paper's one row alone `[k1, k2, k3, k4]`.
fn k_rows(text: &str) -> Option<Vec<Vec<f64>>> {
    let value: serde_json::Value = serde_json::from_str(text).ok()?;
    let numbers = |row: &serde_json::Value| -> Option<Vec<f64>> {
        row.as_array()?
            .iter()
            .map(serde_json::Value::as_f64)
            .collect()
    };
    let rows = value.as_array()?;
    match rows.first() {
        Some(serde_json::Value::Array(_)) => rows.iter().map(numbers).collect(),
        _ => numbers(&value).map(|row| vec![row]),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn run(object: RunObject, stepper: Option<&str>) -> RunRecord {
        RunRecord {
            version: "0.1.0".into(),
            run_id: "a".into(),
            scenario_id: 0x00ab_cdef_0123_4567,
            rate_hz: 1000.0,
            object,
            stepper_version: stepper.map(String::from),
            master_sample_type: "m".into(),
            slave_sample_type: "s".into(),
            tick_format: TickFormat::V2Protobuf,
        }
    }

    fn gain(made_for: GainTarget) -> GainRecord {
        GainRecord {
            k: vec![vec![-1.5, 2.0, 0.1, -3e-5]],
            method: "preset:paper".parse().unwrap(),
            made_for,
            origin: "preset:paper".into(),
            certified_decay_rate: Some(0.25),
            certified_box: None,
            object_certified: true,
            certificate: "certified".into(),
        }
    }

    fn in_file(record: &str, entries: Entries) -> BTreeMap<String, Entries> {
        BTreeMap::from([(record.to_string(), entries)])
    }

    #[test]
    fn records_read_back_as_written_for_either_object() {
        let plant = RunObject::PlantFile {
            plant_fingerprint: "sha256:1".into(),
            config_toml: "[loop]\n".into(),
        };
        let model = RunObject::Model {
            name: "chua".into(),
            fingerprint: "sha256:2".into(),
        };
        for written in [run(plant, None), run(model, Some("pwa-2"))] {
            let read = RunRecord::read(&in_file(names::RUN, written.entries()));
            assert_eq!(read.unwrap(), written);
        }
        for target in [GainTarget::Plant("p".into()), GainTarget::Model("m".into())] {
            let written = gain(target);
            let read = GainRecord::read(&in_file(names::GAINS, written.entries()));
            assert_eq!(read.unwrap(), Some(written));
        }
    }

    #[test]
    fn the_entries_have_the_texts_recordings_always_had() {
        let entries = run(
            RunObject::Model {
                name: "chua".into(),
                fingerprint: "f".into(),
            },
            None,
        )
        .entries();
        assert_eq!(entries[names::RUN_SCENARIO_ID], "00abcdef01234567");
        assert_eq!(entries[names::RUN_RATE_HZ], "1000");
        let gain = gain(GainTarget::Plant("p".into())).entries();
        assert_eq!(gain[names::GAIN_K], "[[-1.5, 2.0, 0.1, -3e-5]]");
        assert_eq!(gain[names::GAIN_OBJECT_CERTIFIED], "true");
    }

    #[test]
    fn a_missing_or_bad_entry_is_named() {
        let mut entries = run(
            RunObject::Model {
                name: "chua".into(),
                fingerprint: "f".into(),
            },
            None,
        )
        .entries();
        entries.insert(names::RUN_RATE_HZ.into(), "fast".into());
        let error = RunRecord::read(&in_file(names::RUN, entries.clone())).unwrap_err();
        assert!(error.contains("`rate_hz` is not valid"), "{error}");
        entries.remove(names::RUN_MODEL_FINGERPRINT);
        let error = RunRecord::read(&in_file(names::RUN, entries)).unwrap_err();
        assert!(error.contains("no `model_fingerprint`"), "{error}");
        let mut gain = gain(GainTarget::Model("m".into())).entries();
        gain.insert(names::GAIN_METHOD.into(), "theorm".into());
        let error = GainRecord::read(&in_file(names::GAINS, gain)).unwrap_err();
        assert!(error.contains("`method` is not valid"), "{error}");
    }

    #[test]
    fn k_reads_as_rows_and_the_paper_s_old_single_row() {
        assert_eq!(
            k_rows("[[1.0, 2.0], [3.0, 4.0]]"),
            Some(vec![vec![1.0, 2.0], vec![3.0, 4.0]])
        );
        assert_eq!(k_rows("[1.0, -2.5]"), Some(vec![vec![1.0, -2.5]]));
        assert_eq!(k_rows("[[1.0, x]]"), None);
        assert_eq!(k_rows("3"), None);
    }
}
