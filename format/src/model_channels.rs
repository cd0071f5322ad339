//! The channels of a model's recording in format v1: the four that carry
//! its vectors (`/master/state`, `/slave/state`, `/sync/error`,
//! `/slave/control`) with a field per state and input, named and with
//! units as the model file gives them, around each channel's own fields
//! (`tandem_format::schema`'s bases); every other channel is shared. The
//! paper's object gives the messages of every v1 recording made before,
//! byte for byte.

use crate::schema::{self, InsertBefore, MASTER_STATE, SLAVE_STATE, SYNC_ERROR};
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

    /// (topic, schema name, JSON Schema) of every channel of format v1:
    /// the four vector channels with the model's fields, `/loop/timing`,
    /// the statistics and the events.
    pub fn channels(&self) -> Vec<(&'static str, &'static str, Value)> {
        let vectors = schema::vector_bases().map(|(topic, name, base, before)| {
            let fields: Vec<&Field> = match topic {
                MASTER_STATE => self.states.iter().chain(&self.inputs).collect(),
                SLAVE_STATE => self.states.iter().collect(),
                SYNC_ERROR => self.errors.iter().collect(),
                _ => self.controls.iter().collect(),
            };
            (topic, name, self.with_fields(base, before, &fields))
        });
        (vectors.into_iter())
            .chain([schema::loop_timing_channel()])
            .chain(schema::shared_channels())
            .collect()
    }

    /// A base schema with `fields` before `before` (after the last field if
    /// None), and the mode described by the model's modes.
    fn with_fields(&self, base: Value, before: InsertBefore, fields: &[&Field]) -> Value {
        let mut schema: ObjectSchema =
            serde_json::from_value(base).expect("the base schemas are object schemas");
        let number = |field: &Field| {
            to_value(Property {
                kind: "number".into(),
                description: field.description.clone(),
                rest: Map::new(),
            })
        };
        let mut out = Map::new();
        for (name, property) in std::mem::take(&mut schema.properties) {
            if Some(name.as_str()) == before {
                out.extend(fields.iter().map(|f| (f.name.clone(), number(f))));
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
        if before.is_none() {
            out.extend(fields.iter().map(|f| (f.name.clone(), number(f))));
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

/// An object's JSON Schema as the bases are derived: the parts a model's
/// channel changes, the rest kept as it is.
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
/// every run's, [`schema::LoopTiming`]).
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
    use tandem_runtime::wire::{Flags, ModelTag, padded};

    fn model(name: &str) -> PwaModel {
        let path = format!("{}/../models/{name}", env!("CARGO_MANIFEST_DIR"));
        PwaModel::parse(&std::fs::read_to_string(path).unwrap()).unwrap()
    }

    fn samples(model: &PwaModel) -> (MasterSample, SlaveSample) {
        let (n, m) = (model.n_states(), model.n_inputs());
        let x: Vec<f64> = (0..n).map(|i| 0.1 * i as f64 + 0.01).collect();
        let y: Vec<f64> = (0..n).map(|i| -0.3 * i as f64 + 0.7).collect();
        let u: Vec<f64> = (0..m).map(|i| 1.5 + i as f64).collect();
        let v: Vec<f64> = u.iter().map(|u| u * 2.0).collect();
        sampled(model, [&x, &y, &u, &v], Flags::GAP)
    }

    /// A master and a slave sample of `model` at tick 42 with `[x, y, u,
    /// v]`, e = y - x, and the slave's `flags`.
    fn sampled(
        model: &PwaModel,
        [x, y, u, v]: [&[f64]; 4],
        flags: Flags,
    ) -> (MasterSample, SlaveSample) {
        let e: Vec<f64> = y.iter().zip(x).map(|(y, x)| y - x).collect();
        let master = MasterSample {
            seq: 42,
            t: 0.042,
            model: ModelTag::of(model),
            state: padded(x),
            input: padded(u),
            mode: 2,
            flags: Flags::CROSSED,
            ..MasterSample::default()
        };
        let slave = SlaveSample {
            seq: 40,
            master_seq: 42,
            t: 0.042,
            model: ModelTag::of(model),
            master_publish_ns: 1000,
            receive_ns: 4321,
            publish_ns: 9876,
            state: padded(y),
            input: padded(v),
            error: padded(&e),
            mode: 1,
            flags,
        };
        (master, slave)
    }

    /// The messages of every v1 recording of the paper's object made
    /// before (written then by the family's typed messages), held as text.
    #[test]
    fn the_paper_s_object_records_the_v1_messages_of_earlier_releases_byte_for_byte() {
        let paper = model("paper.toml");
        let channels = ModelChannels::of(&paper).unwrap();
        let vectors: [&[f64]; 4] = [
            &[0.01, -0.0, 1.0 / 3.0, 2e-300],
            &[0.7, 0.4, 0.1, -0.2],
            &[1.5],
            &[3.0],
        ];
        let (master, slave) = sampled(&paper, vectors, Flags::GAP | Flags::HELD);
        let json = |v: &dyn erased::Json| v.json();
        let rows = channels.slave(&slave);
        let written = [
            json(&channels.master(&master)),
            json(&rows.state()),
            json(&rows.error()),
            json(&rows.control()),
            serde_json::to_string(&schema::LoopTiming::of(&slave)).unwrap(),
        ];
        assert_eq!(
            written,
            [
                r#"{"t":0.042,"seq":42,"p1":0.01,"v1":-0.0,"p2":0.3333333333333333,"v2":2e-300,"u":1.5,"mode":2,"flags":2}"#,
                r#"{"t":0.042,"seq":40,"master_seq":42,"p1":0.7,"v1":0.4,"p2":0.1,"v2":-0.2,"mode":1,"flags":80}"#,
                r#"{"t":0.042,"seq":42,"e1":0.69,"e2":0.4,"e3":-0.2333333333333333,"e4":-0.2,"norm":0.8547189271593583}"#,
                r#"{"t":0.042,"seq":42,"v":3.0}"#,
                r#"{"t":0.042,"seq":42,"latency_us":8.876,"receive_latency_us":3.321,"deadline_miss":false,"gap":true,"safe_mode":false,"held":true}"#,
            ]
        );
        let fields = |topic: &str| -> (Vec<String>, Value, Value) {
            let (_, _, schema) = (channels.channels().into_iter())
                .find(|(t, ..)| *t == topic)
                .unwrap();
            let names = schema["properties"].as_object().unwrap().keys().cloned();
            (
                names.collect(),
                schema["required"].clone(),
                schema["title"].clone(),
            )
        };
        let listed = |names: &[&str]| names.iter().map(|n| n.to_string()).collect::<Vec<_>>();
        let earlier = [
            (
                MASTER_STATE,
                "tandem.MasterState",
                listed(&["t", "seq", "p1", "v1", "p2", "v2", "u", "mode", "flags"]),
            ),
            (
                SLAVE_STATE,
                "tandem.SlaveState",
                listed(&[
                    "t",
                    "seq",
                    "master_seq",
                    "p1",
                    "v1",
                    "p2",
                    "v2",
                    "mode",
                    "flags",
                ]),
            ),
            (
                SYNC_ERROR,
                "tandem.SyncError",
                listed(&["t", "seq", "e1", "e2", "e3", "e4", "norm"]),
            ),
            (
                schema::SLAVE_CONTROL,
                "tandem.SlaveControl",
                listed(&["t", "seq", "v"]),
            ),
        ];
        for (topic, title, names) in earlier {
            let (ours, required, ours_title) = fields(topic);
            assert_eq!(ours, names, "{topic}");
            assert_eq!(required, serde_json::json!(names), "{topic}");
            assert_eq!(ours_title, title, "{topic}");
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
