//! The four vector channels (`/master/state`, `/slave/state`,
//! `/sync/error`, `/slave/control`) as a reader gets them, for any model:
//! each message's fields are found by the names the recording's model
//! gives them and put at their index in vectors of the samples' capacity,
//! so that `report`, `verify` and the replay read the paper's recordings
//! and a model's through one path. A missing, doubled or unknown field is
//! named.

use crate::file_info::FileInfo;
use crate::model_channels::{Field, ModelChannels};
use crate::schema::{MASTER_STATE, SLAVE_CONTROL, SLAVE_STATE, SYNC_ERROR};
use crate::tick_format::TickFormat;
use crate::tick_proto::{MASTER_TICK, SLAVE_TICK, SlaveTickMessage, TickProto};
pub use crate::tick_values::{ControlTick, ErrorTick, MasterTick, SlaveTick};
use serde::de::{self, DeserializeSeed, MapAccess, Visitor};
use tandem::pwa::{MAX_INPUTS, MAX_STATES, PwaModel};
use tandem::pwa_integrate::{InputVector, StateVector};

/// A message of one of the vector channels, decoded.
#[derive(Debug, Clone)]
pub enum VectorTick {
    Master(MasterTick),
    Slave(SlaveTick),
    Error(ErrorTick),
    Control(ControlTick),
    /// A v2 `/slave/tick`: what v1's four slave channels carried.
    SlaveTick(SlaveTickMessage),
}

/// The fields of a recording's vector channels: the family's, or its
/// model's (named in its metadata, the model file attached).
#[derive(Debug, Clone, PartialEq)]
pub struct ChannelFields {
    channels: ModelChannels,
    format: TickFormat,
    /// v2's coder of this model's messages.
    proto: TickProto,
    /// None: the paper's family.
    model: Option<String>,
    /// The master's values: its states, then its inputs.
    master: Vec<String>,
    slave: Vec<String>,
    error: Vec<String>,
    control: Vec<String>,
}

fn names(fields: &[Field]) -> impl Iterator<Item = String> + '_ {
    fields.iter().map(|f| f.name.clone())
}

impl ChannelFields {
    pub fn family() -> Self {
        Self::of_channels(ModelChannels::family(), None)
    }

    pub fn of_model(model: &PwaModel) -> Result<Self, String> {
        Ok(Self::of_channels(
            ModelChannels::of(model)?,
            Some(model.name.clone()),
        ))
    }

    fn of_channels(channels: ModelChannels, model: Option<String>) -> Self {
        let master = names(channels.states())
            .chain(names(channels.inputs()))
            .collect();
        Self {
            format: TickFormat::V1Json,
            proto: TickProto::of(&channels),
            slave: names(channels.states()).collect(),
            error: names(channels.errors()).collect(),
            control: names(channels.controls()).collect(),
            master,
            model,
            channels,
        }
    }

    /// The fields of the recording `info` describes (a header): its model's
    /// when its metadata names one, the family's otherwise, in the format
    /// its metadata names.
    pub fn of_file(info: &FileInfo) -> Result<Self, String> {
        let fields = match Self::recorded_model(info)? {
            Some(model) => Self::of_model(&model)?,
            None => Self::family(),
        };
        Ok(fields.in_format(Self::recorded_format(info)?))
    }

    /// These fields as `format` writes them.
    pub fn in_format(self, format: TickFormat) -> Self {
        Self { format, ..self }
    }

    pub fn format(&self) -> TickFormat {
        self.format
    }

    /// The per-tick format a recording's `tandem` record names.
    pub fn recorded_format(info: &FileInfo) -> Result<TickFormat, String> {
        let run = info.metadata.get(crate::metadata::RUN);
        let entry = run.and_then(|run| run.get(crate::tick_format::ENTRY));
        TickFormat::of_entry(entry.map(String::as_str))
            .map_err(|e| format!("{}: {e}", info.path.display()))
    }

    /// The model a recording names and attaches; None for the family's.
    pub fn recorded_model(info: &FileInfo) -> Result<Option<PwaModel>, String> {
        let file = info.path.display();
        let run = info.metadata.get(crate::metadata::RUN);
        let Some(name) = run.and_then(|run| run.get(crate::metadata::RUN_MODEL)) else {
            return Ok(None);
        };
        let attached = info
            .attachments
            .get("model.toml")
            .ok_or_else(|| format!("{file}: a run of model {name} with no model.toml attached"))?;
        let text = std::str::from_utf8(attached)
            .map_err(|_| format!("{file}: its model.toml attachment is not UTF-8"))?;
        PwaModel::parse(text)
            .map(Some)
            .map_err(|e| format!("{file}: its model.toml attachment: {e}"))
    }

    pub fn channels(&self) -> &ModelChannels {
        &self.channels
    }

    /// The model's name; None for the paper's family.
    pub fn model(&self) -> Option<&str> {
        self.model.as_deref()
    }

    pub fn states(&self) -> usize {
        self.slave.len()
    }

    pub fn inputs(&self) -> usize {
        self.control.len()
    }

    /// A message of one of the vector channels; None for any other topic.
    pub(crate) fn decode(&self, topic: &str, data: &[u8]) -> Option<Result<VectorTick, String>> {
        match self.format {
            TickFormat::V1Json => self.decode_json(topic, data),
            TickFormat::V2Protobuf => match topic {
                MASTER_TICK => Some(self.proto.decode_master(data).map(VectorTick::Master)),
                SLAVE_TICK => Some(self.proto.decode_slave(data).map(VectorTick::SlaveTick)),
                _ => None,
            },
        }
    }

    fn decode_json(&self, topic: &str, data: &[u8]) -> Option<Result<VectorTick, String>> {
        let (names, scalars): (&[String], &[Key]) = match topic {
            MASTER_STATE => (&self.master, &[Key::T, Key::Seq, Key::Mode, Key::Flags]),
            SLAVE_STATE => (
                &self.slave,
                &[Key::T, Key::Seq, Key::MasterSeq, Key::Mode, Key::Flags],
            ),
            SYNC_ERROR => (&self.error, &[Key::T, Key::Seq, Key::Norm]),
            SLAVE_CONTROL => (&self.control, &[Key::T, Key::Seq]),
            _ => return None,
        };
        let message = Message { names, scalars };
        let mut json = serde_json::Deserializer::from_slice(data);
        let fields = message
            .deserialize(&mut json)
            .and_then(|fields| json.end().map(|()| fields))
            .map_err(|e| e.to_string());
        Some(fields.map(|f| self.sample(topic, &f)))
    }

    fn sample(&self, topic: &str, f: &Fields) -> VectorTick {
        let n = self.states();
        let state = |from: usize| StateVector::from_fn(|i, _| f.value(from, i, n));
        let input = |from: usize, m: usize| InputVector::from_fn(|i, _| f.value(from, i, m));
        match topic {
            MASTER_STATE => VectorTick::Master(MasterTick {
                t: f.t,
                seq: f.seq,
                x: state(0),
                u: input(n, self.inputs()),
                mode: f.mode,
                flags: f.flags,
            }),
            SLAVE_STATE => VectorTick::Slave(SlaveTick {
                t: f.t,
                seq: f.seq,
                master_seq: f.master_seq,
                y: state(0),
                mode: f.mode,
                flags: f.flags,
            }),
            SYNC_ERROR => VectorTick::Error(ErrorTick {
                t: f.t,
                seq: f.seq,
                e: state(0),
                norm: f.norm,
            }),
            _ => VectorTick::Control(ControlTick {
                t: f.t,
                seq: f.seq,
                v: input(0, self.inputs()),
            }),
        }
    }
}

/// A field of a vector message: one of the channel's own, or the model's
/// value at an index.
#[derive(Debug, Clone, Copy, PartialEq)]
enum Key {
    T,
    Seq,
    MasterSeq,
    Mode,
    Flags,
    Norm,
    Value(usize),
}

impl Key {
    fn name(self) -> &'static str {
        match self {
            Self::T => "t",
            Self::Seq => "seq",
            Self::MasterSeq => "master_seq",
            Self::Mode => "mode",
            Self::Flags => "flags",
            Self::Norm => "norm",
            Self::Value(_) => "value",
        }
    }

    /// The key's bit in a message's set of fields seen.
    fn bit(self) -> u32 {
        1 << match self {
            Self::T => 0,
            Self::Seq => 1,
            Self::MasterSeq => 2,
            Self::Mode => 3,
            Self::Flags => 4,
            Self::Norm => 5,
            Self::Value(i) => 6 + i,
        }
    }
}

const CAPACITY: usize = MAX_STATES + MAX_INPUTS;

/// One message's fields as read, before the checks.
#[derive(Default)]
struct Fields {
    t: f64,
    seq: u64,
    master_seq: u64,
    mode: u32,
    flags: u32,
    norm: f64,
    /// The keys read, as [`Key::bit`]s.
    seen: u32,
    values: [f64; CAPACITY],
}

impl Fields {
    /// Entry `i` of the vector starting at value `from`, `len` long.
    fn value(&self, from: usize, i: usize, len: usize) -> f64 {
        if i < len { self.values[from + i] } else { 0.0 }
    }
}

/// What one topic's messages hold: the model's values and the scalars.
struct Message<'a> {
    names: &'a [String],
    scalars: &'a [Key],
}

impl<'de> DeserializeSeed<'de> for Message<'_> {
    type Value = Fields;

    fn deserialize<D: de::Deserializer<'de>>(self, d: D) -> Result<Fields, D::Error> {
        d.deserialize_map(self)
    }
}

impl<'de> Visitor<'de> for Message<'_> {
    type Value = Fields;

    fn expecting(&self, f: &mut std::fmt::Formatter) -> std::fmt::Result {
        f.write_str("an object of the channel's fields")
    }

    fn visit_map<A: MapAccess<'de>>(self, mut map: A) -> Result<Fields, A::Error> {
        let mut fields = Fields::default();
        while let Some(key) = map.next_key_seed(KeyOf(&self))? {
            if fields.seen & key.bit() != 0 {
                return Err(de::Error::custom(format!(
                    "duplicate field `{}`",
                    self.name_of(key)
                )));
            }
            fields.seen |= key.bit();
            match key {
                Key::T => fields.t = map.next_value()?,
                Key::Seq => fields.seq = map.next_value()?,
                Key::MasterSeq => fields.master_seq = map.next_value()?,
                Key::Mode => fields.mode = map.next_value()?,
                Key::Flags => fields.flags = map.next_value()?,
                Key::Norm => fields.norm = map.next_value()?,
                Key::Value(i) => fields.values[i] = map.next_value()?,
            }
        }
        let values = (0..self.names.len()).map(Key::Value);
        match (self.scalars.iter().copied().chain(values)).find(|k| fields.seen & k.bit() == 0) {
            Some(missing) => Err(de::Error::custom(format!(
                "missing field `{}`",
                self.name_of(missing)
            ))),
            None => Ok(fields),
        }
    }
}

impl Message<'_> {
    fn name_of(&self, key: Key) -> &str {
        match key {
            Key::Value(i) => &self.names[i],
            other => other.name(),
        }
    }

    fn key(&self, name: &str) -> Option<Key> {
        let scalar = self.scalars.iter().copied().find(|k| k.name() == name);
        scalar.or_else(|| self.names.iter().position(|n| n == name).map(Key::Value))
    }
}

/// A key of a message, looked up without allocating.
struct KeyOf<'a, 'b>(&'a Message<'b>);

impl<'de> DeserializeSeed<'de> for KeyOf<'_, '_> {
    type Value = Key;

    fn deserialize<D: de::Deserializer<'de>>(self, d: D) -> Result<Key, D::Error> {
        d.deserialize_str(self)
    }
}

impl<'de> Visitor<'de> for KeyOf<'_, '_> {
    type Value = Key;

    fn expecting(&self, f: &mut std::fmt::Formatter) -> std::fmt::Result {
        f.write_str("a field name")
    }

    fn visit_str<E: de::Error>(self, name: &str) -> Result<Key, E> {
        self.0.key(name).ok_or_else(|| {
            let known: Vec<&str> = (self.0.scalars.iter().map(|k| k.name()))
                .chain(self.0.names.iter().map(String::as_str))
                .collect();
            E::custom(format!(
                "unknown field `{name}`, expected one of {}",
                known.join(", ")
            ))
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn decode(fields: &ChannelFields, topic: &str, json: &str) -> Result<VectorTick, String> {
        fields
            .decode(topic, json.as_bytes())
            .expect("a vector topic")
    }

    fn chua() -> ChannelFields {
        let path = concat!(env!("CARGO_MANIFEST_DIR"), "/../models/chua.toml");
        ChannelFields::of_model(&PwaModel::load(path.as_ref()).unwrap()).unwrap()
    }

    #[test]
    fn the_family_s_messages_read_by_name_in_any_order() {
        let family = ChannelFields::family();
        let json =
            r#"{"u":5.0,"t":0.5,"seq":500,"p1":1.0,"v1":2.0,"p2":3.0,"v2":4.0,"mode":2,"flags":1}"#;
        let Ok(VectorTick::Master(m)) = decode(&family, MASTER_STATE, json) else {
            panic!("a master tick");
        };
        assert_eq!((m.t, m.seq, m.mode, m.flags), (0.5, 500, 2, 1));
        assert_eq!(m.x.as_slice(), [1.0, 2.0, 3.0, 4.0, 0.0, 0.0, 0.0, 0.0]);
        assert_eq!(m.u.as_slice(), [5.0, 0.0, 0.0, 0.0]);
        let control = decode(&family, SLAVE_CONTROL, r#"{"t":0.0,"seq":0,"v":-3.5}"#);
        assert!(matches!(control, Ok(VectorTick::Control(c)) if c.v[0] == -3.5));
        assert!(family.decode("/events", b"{}").is_none());
    }

    #[test]
    fn a_model_s_messages_read_by_its_own_names() {
        let chua = chua();
        assert_eq!(
            (chua.states(), chua.inputs(), chua.model()),
            (3, 1, Some("chua"))
        );
        let json = r#"{"t":0.1,"seq":100,"x1":0.1,"x2":0.2,"x3":0.3,"v":0.25,"mode":3,"flags":0}"#;
        let Ok(VectorTick::Master(m)) = decode(&chua, MASTER_STATE, json) else {
            panic!("a master tick")
        };
        assert_eq!((m.x[0], m.x[2], m.x[3], m.u[0]), (0.1, 0.3, 0.0, 0.25));
        let error = r#"{"t":0.1,"seq":100,"e1":1.0,"e2":2.0,"e3":3.0,"norm":9.0}"#;
        assert!(
            matches!(decode(&chua, SYNC_ERROR, error), Ok(VectorTick::Error(e)) if e.e[2] == 3.0)
        );
    }

    #[test]
    fn a_missing_doubled_or_unknown_field_is_named() {
        let chua = chua();
        let family = ChannelFields::family();
        let cases = [
            (
                &chua,
                r#"{"t":0.1,"seq":1,"x1":0.1,"x3":0.3,"mode":3,"flags":0}"#,
                "missing field `x2`",
            ),
            (
                &chua,
                r#"{"t":0.1,"seq":1,"x1":0.1,"x2":0.2,"x3":0.3,"flags":0}"#,
                "missing field `mode`",
            ),
            (
                &family,
                r#"{"t":0.1,"seq":1,"x1":0.1,"x2":0.2,"x3":0.3,"mode":1,"flags":0}"#,
                "unknown field `x1`, expected one of t, seq, mode, flags, p1",
            ),
            (&chua, r#"{"t":0.1,"t":0.2,"seq":1}"#, "duplicate field `t`"),
            (&chua, r#"{"t":"soon"}"#, "invalid type"),
            (
                &chua,
                r#"{"t":0.1,"seq":1,"x1":0.1,"x2":0.2,"x3":0.3,"v":0.0,"mode":1,"flags":0} 3"#,
                "trailing characters",
            ),
        ];
        for (fields, json, expected) in cases {
            let got = decode(fields, MASTER_STATE, json).unwrap_err();
            assert!(got.contains(expected), "{json}: {got}");
        }
    }
}
