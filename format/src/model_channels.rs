//! The channels of a model's recording: the four that carry its vectors
//! (`/master/state`, `/slave/state`, `/sync/error`, `/slave/control`) with
//! a field per state and input, named and with units as the model file
//! gives them; every other channel is the family's. The paper's object as
//! a model gives the family's messages byte for byte.

use crate::schema::{self, MASTER_STATE, SLAVE_CONTROL, SLAVE_STATE, SYNC_ERROR};
use serde::ser::{Serialize, SerializeMap, Serializer};
use serde::{Deserialize, Serialize as DeriveSerialize};
use serde_json::{Map, Value};
use tandem::pwa::PwaModel;
use tandem_runtime::wire::{MasterSample, SlaveSample};

/// Fields every vector channel has besides the model's: a state or input
/// named so would be two fields of one name.
const RESERVED: [&str; 5] = ["t", "seq", "master_seq", "mode", "flags"];

/// A field of a model's channel: its name and unit, and what it is.
#[derive(Debug, Clone, PartialEq)]
pub struct Field {
    pub name: String,
    pub unit: String,
    description: String,
}

/// The field names and descriptions of one model's vector channels.
#[derive(Debug, Clone, PartialEq)]
pub struct ModelChannels {
    states: Vec<Field>,
    inputs: Vec<Field>,
    controls: Vec<Field>,
    errors: Vec<Field>,
    modes: String,
}

impl ModelChannels {
    /// The channels of `model`, or which of its names clashes with a
    /// channel's own field.
    pub fn of(model: &PwaModel) -> Result<Self, String> {
        let field = |name: &str, unit: &str, description: String| Field {
            name: name.into(),
            unit: unit.into(),
            description,
        };
        for signal in model.states.iter().chain(&model.inputs) {
            if RESERVED.contains(&signal.name.as_str()) {
                return Err(format!(
                    "model {}: a state or input named `{}` clashes with the recording's own \
                     field of that name ({}); rename it",
                    model.name,
                    signal.name,
                    RESERVED.join(", ")
                ));
            }
        }
        let states = (model.states.iter())
            .map(|s| field(&s.name, &s.unit, format!("{} ({})", s.name, s.unit)))
            .collect();
        let inputs: Vec<Field> = (model.inputs.iter())
            .map(|u| {
                field(
                    &u.name,
                    &u.unit,
                    format!("drive {} ({}), held over the tick", u.name, u.unit),
                )
            })
            .collect();
        let controls = match model.inputs.as_slice() {
            [only] => vec![field(
                "v",
                &only.unit,
                format!("control v_k = u_k + K e_k of {} ({})", only.name, only.unit),
            )],
            all => (all.iter())
                .map(|u| {
                    field(
                        &u.name,
                        &u.unit,
                        format!("control of {}: v = u + K e ({})", u.name, u.unit),
                    )
                })
                .collect(),
        };
        let errors = (model.states.iter().enumerate())
            .map(|(i, s)| {
                field(
                    &format!("e{}", i + 1),
                    &s.unit,
                    format!("{} error y - x ({})", s.name, s.unit),
                )
            })
            .collect();
        let names: Vec<String> = (model.modes.iter().enumerate())
            .map(|(q, m)| format!("{} {}", q + 1, m.name))
            .collect();
        Ok(Self {
            states,
            inputs,
            controls,
            errors,
            modes: format!("PWA mode: {}", names.join(", ")),
        })
    }

    /// (topic, schema name, JSON Schema) of every channel: the family's,
    /// with the model's fields in place of the family's vectors.
    pub fn channels(&self) -> Vec<(&'static str, &'static str, Value)> {
        let vector_fields: [(&str, &[&str], Vec<&Field>); 4] = [
            (
                MASTER_STATE,
                &["p1", "v1", "p2", "v2", "u"],
                self.states.iter().chain(&self.inputs).collect(),
            ),
            (
                SLAVE_STATE,
                &["p1", "v1", "p2", "v2"],
                self.states.iter().collect(),
            ),
            (
                SYNC_ERROR,
                &["e1", "e2", "e3", "e4"],
                self.errors.iter().collect(),
            ),
            (SLAVE_CONTROL, &["v"], self.controls.iter().collect()),
        ];
        schema::channels()
            .into_iter()
            .map(|(topic, name, family)| {
                let schema = match vector_fields.iter().find(|(t, ..)| *t == topic) {
                    Some((_, replaced, fields)) => self.replaced(family, replaced, fields),
                    None => family,
                };
                (topic, name, schema)
            })
            .collect()
    }

    /// The family's schema with `replaced` properties swapped for `fields`
    /// where the first of them stood, and the mode's description the model's.
    fn replaced(&self, family: Value, replaced: &[&str], fields: &[&Field]) -> Value {
        let mut schema: ObjectSchema =
            serde_json::from_value(family).expect("the family's schemas are object schemas");
        let mut out = Map::new();
        for (name, property) in std::mem::take(&mut schema.properties) {
            if name == replaced[0] {
                for field in fields {
                    let number = Property {
                        kind: "number".into(),
                        description: field.description.clone(),
                        rest: Map::new(),
                    };
                    out.insert(field.name.clone(), to_value(number));
                }
            }
            if replaced.contains(&name.as_str()) {
                continue;
            }
            if name == "mode" {
                let mut mode: Property =
                    serde_json::from_value(property).expect("mode is a described property");
                mode.description = self.modes.clone();
                out.insert(name, to_value(mode));
            } else {
                out.insert(name, property);
            }
        }
        schema.required = out.keys().cloned().collect();
        schema.properties = out;
        to_value(schema)
    }

    /// The family's channels: the paper's object as a model (any of the
    /// family's parameters give the same names and units).
    pub fn family() -> Self {
        let paper = PwaModel::of_config(&tandem::Config::default());
        Self::of(&paper).expect("the paper's names are not reserved")
    }

    pub fn states(&self) -> &[Field] {
        &self.states
    }

    pub fn inputs(&self) -> &[Field] {
        &self.inputs
    }

    pub fn controls(&self) -> &[Field] {
        &self.controls
    }

    pub fn errors(&self) -> &[Field] {
        &self.errors
    }

    pub fn state_names(&self) -> Vec<&str> {
        self.states.iter().map(|f| f.name.as_str()).collect()
    }

    pub fn input_names(&self) -> Vec<&str> {
        self.inputs.iter().map(|f| f.name.as_str()).collect()
    }

    pub fn control_names(&self) -> Vec<&str> {
        self.controls.iter().map(|f| f.name.as_str()).collect()
    }

    pub fn error_names(&self) -> Vec<&str> {
        self.errors.iter().map(|f| f.name.as_str()).collect()
    }

    pub fn master<'a>(&'a self, s: &'a MasterSample) -> MasterRow<'a> {
        MasterRow { names: self, s }
    }

    pub fn slave<'a>(&'a self, s: &'a SlaveSample) -> SlaveRows<'a> {
        SlaveRows { names: self, s }
    }
}

/// An object's JSON Schema as the family's are derived: the parts a
/// model's channel changes, the rest kept as it is.
#[derive(Debug, DeriveSerialize, Deserialize)]
struct ObjectSchema {
    /// In message order (serde_json keeps it).
    properties: Map<String, Value>,
    required: Vec<String>,
    #[serde(flatten)]
    rest: Map<String, Value>,
}

/// One property of such a schema.
#[derive(Debug, DeriveSerialize, Deserialize)]
struct Property {
    #[serde(rename = "type")]
    kind: Value,
    description: String,
    #[serde(flatten)]
    rest: Map<String, Value>,
}

fn to_value(value: impl Serialize) -> Value {
    serde_json::to_value(value).expect("a schema serializes")
}

/// `/master/state` of a model's sample, serialized in the schema's order
/// with no allocation of its own.
pub struct MasterRow<'a> {
    names: &'a ModelChannels,
    s: &'a MasterSample,
}

impl Serialize for MasterRow<'_> {
    fn serialize<S: Serializer>(&self, serializer: S) -> Result<S::Ok, S::Error> {
        let (s, names) = (self.s, self.names);
        let mut map = serializer.serialize_map(None)?;
        map.serialize_entry("t", &s.t)?;
        map.serialize_entry("seq", &s.seq)?;
        entries(&mut map, &names.states, s.x())?;
        entries(&mut map, &names.inputs, s.u())?;
        map.serialize_entry("mode", &s.mode)?;
        map.serialize_entry("flags", &s.flags.bits())?;
        map.end()
    }
}

fn entries<M: SerializeMap>(map: &mut M, fields: &[Field], values: &[f64]) -> Result<(), M::Error> {
    for (field, value) in fields.iter().zip(values) {
        map.serialize_entry(&field.name, value)?;
    }
    Ok(())
}

/// The three vector messages of a model's slave sample (`/loop/timing` is
/// the family's, [`schema::SlaveMessages`]).
pub struct SlaveRows<'a> {
    names: &'a ModelChannels,
    s: &'a SlaveSample,
}

impl<'a> SlaveRows<'a> {
    fn row(&self, channel: SlaveChannel) -> SlaveRow<'a> {
        SlaveRow {
            names: self.names,
            s: self.s,
            channel,
        }
    }

    /// `/slave/state`.
    pub fn state(&self) -> SlaveRow<'a> {
        self.row(SlaveChannel::State)
    }

    /// `/sync/error`.
    pub fn error(&self) -> SlaveRow<'a> {
        self.row(SlaveChannel::Error)
    }

    /// `/slave/control`.
    pub fn control(&self) -> SlaveRow<'a> {
        self.row(SlaveChannel::Control)
    }
}

#[derive(Debug, Clone, Copy)]
enum SlaveChannel {
    State,
    Error,
    Control,
}

/// One vector message of a model's slave sample, in its schema's order.
pub struct SlaveRow<'a> {
    names: &'a ModelChannels,
    s: &'a SlaveSample,
    channel: SlaveChannel,
}

impl Serialize for SlaveRow<'_> {
    fn serialize<S: Serializer>(&self, serializer: S) -> Result<S::Ok, S::Error> {
        let (s, names) = (self.s, self.names);
        let mut map = serializer.serialize_map(None)?;
        map.serialize_entry("t", &s.t)?;
        match self.channel {
            SlaveChannel::State => {
                map.serialize_entry("seq", &s.seq)?;
                map.serialize_entry("master_seq", &s.master_seq)?;
                entries(&mut map, &names.states, s.y())?;
                map.serialize_entry("mode", &s.mode)?;
                map.serialize_entry("flags", &s.flags.bits())?;
            }
            SlaveChannel::Error => {
                map.serialize_entry("seq", &s.master_seq)?;
                entries(&mut map, &names.errors, s.e())?;
                let norm = s.e().iter().map(|v| v * v).sum::<f64>().sqrt();
                map.serialize_entry("norm", &norm)?;
            }
            SlaveChannel::Control => {
                map.serialize_entry("seq", &s.master_seq)?;
                entries(&mut map, &names.controls, s.v())?;
            }
        }
        map.end()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::schema::{MasterState, SlaveMessages};
    use tandem_runtime::wire::{Flags, ModelTag, padded};

    fn model(name: &str) -> PwaModel {
        let path = format!("{}/../models/{name}", env!("CARGO_MANIFEST_DIR"));
        PwaModel::parse(&std::fs::read_to_string(path).unwrap()).unwrap()
    }

    fn samples(model: &PwaModel) -> (MasterSample, SlaveSample) {
        let (n, m) = (model.n_states(), model.n_inputs());
        let x: Vec<f64> = (0..n).map(|i| 0.1 * i as f64 + 0.01).collect();
        let y: Vec<f64> = (0..n).map(|i| -0.3 * i as f64 + 0.7).collect();
        let e: Vec<f64> = y.iter().zip(&x).map(|(y, x)| y - x).collect();
        let u: Vec<f64> = (0..m).map(|i| 1.5 + i as f64).collect();
        let master = MasterSample {
            seq: 42,
            t: 0.042,
            model: ModelTag::of(model),
            state: padded(&x),
            input: padded(&u),
            mode: 2,
            flags: Flags::CROSSED,
            ..MasterSample::default()
        };
        let slave = SlaveSample {
            seq: 40,
            master_seq: 42,
            t: 0.042,
            model: ModelTag::of(model),
            state: padded(&y),
            input: padded(&u.iter().map(|u| u * 2.0).collect::<Vec<_>>()),
            error: padded(&e),
            mode: 1,
            flags: Flags::GAP,
            ..SlaveSample::default()
        };
        (master, slave)
    }

    #[test]
    fn the_paper_s_object_as_a_model_records_the_family_s_messages_byte_for_byte() {
        let paper = model("paper.toml");
        let channels = ModelChannels::of(&paper).unwrap();
        let (master, slave) = samples(&paper);
        let json = |v: &dyn erased::Json| v.json();
        assert_eq!(
            json(&channels.master(&master)),
            serde_json::to_string(&MasterState::of(&master)).unwrap()
        );
        let family = SlaveMessages::of(&slave);
        let rows = channels.slave(&slave);
        assert_eq!(
            json(&rows.state()),
            serde_json::to_string(&family.state).unwrap()
        );
        assert_eq!(
            json(&rows.error()),
            serde_json::to_string(&family.error).unwrap()
        );
        assert_eq!(
            json(&rows.control()),
            serde_json::to_string(&family.control).unwrap()
        );
        for ((topic, name, ours), (_, _, theirs)) in
            channels.channels().into_iter().zip(schema::channels())
        {
            let fields = |s: &Value| {
                s["properties"]
                    .as_object()
                    .unwrap()
                    .keys()
                    .cloned()
                    .collect::<Vec<_>>()
            };
            if topic != crate::schema::EVENTS {
                assert_eq!(fields(&ours), fields(&theirs), "{topic} ({name})");
                assert_eq!(ours["required"], theirs["required"], "{topic}");
            }
        }
    }

    #[test]
    fn a_model_s_channels_name_its_states_inputs_and_units() {
        let chain = model("chain.toml");
        let channels = ModelChannels::of(&chain).unwrap();
        let (master, slave) = samples(&chain);
        let schemas = channels.channels();
        let schema = |topic: &str| {
            schemas
                .iter()
                .find(|(t, ..)| *t == topic)
                .unwrap()
                .2
                .clone()
        };
        let master_json: Value = serde_json::to_value(channels.master(&master)).unwrap();
        let keys: Vec<&str> = master_json
            .as_object()
            .unwrap()
            .keys()
            .map(String::as_str)
            .collect();
        assert_eq!(
            keys,
            [
                "t", "seq", "p1", "v1", "p2", "v2", "p3", "v3", "p4", "v4", "f1", "f2", "f3", "f4",
                "mode", "flags"
            ]
        );
        let properties = schema(MASTER_STATE)["properties"].clone();
        let described: Vec<&str> = properties
            .as_object()
            .unwrap()
            .keys()
            .map(String::as_str)
            .collect();
        assert_eq!(
            described, keys,
            "the schema lists the message's fields in order"
        );
        assert_eq!(properties["v3"]["description"], "v3 (m/s)");
        assert_eq!(
            properties["f2"]["description"],
            "drive f2 (N), held over the tick"
        );
        assert_eq!(
            properties["mode"]["description"],
            "PWA mode: 1 free, 2 engaged"
        );
        let control: Value = serde_json::to_value(channels.slave(&slave).control()).unwrap();
        assert_eq!(
            control["f4"], 9.0,
            "a control per input, named by it: 2 (1.5 + 3)"
        );
        let error: Value = serde_json::to_value(channels.slave(&slave).error()).unwrap();
        assert_eq!(error["e8"], slave.e()[7]);
        assert_eq!(
            schema(SYNC_ERROR)["properties"]["e8"]["description"],
            "v4 error y - x (m/s)"
        );
        let chua = ModelChannels::of(&model("chua.toml")).unwrap();
        let (master, _) = samples(&model("chua.toml"));
        let json: Value = serde_json::to_value(chua.master(&master)).unwrap();
        assert_eq!(json["x3"], master.x()[2]);
        assert!(json.get("p1").is_none());
    }

    #[test]
    fn a_state_named_like_a_channel_field_is_refused_naming_it() {
        let text = std::fs::read_to_string(format!(
            "{}/../models/chua.toml",
            env!("CARGO_MANIFEST_DIR")
        ))
        .unwrap()
        .replacen("name = \"x2\"", "name = \"seq\"", 1);
        let clash = ModelChannels::of(&PwaModel::parse(&text).unwrap()).unwrap_err();
        assert!(clash.contains("`seq`") && clash.contains("chua"), "{clash}");
    }

    /// Serializes any row to a JSON string, for comparing bytes.
    mod erased {
        pub trait Json {
            fn json(&self) -> String;
        }
        impl<T: serde::Serialize> Json for T {
            fn json(&self) -> String {
                serde_json::to_string(self).unwrap()
            }
        }
    }
}
