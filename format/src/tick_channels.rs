//! Every channel a recording registers, in the format it is written in:
//! one list for the file and the live view, so that Foxglove meets the
//! same channels either way.

use crate::model_channels::ModelChannels;
use crate::schema;
use crate::tick_format::TickFormat;
use crate::tick_proto::{MASTER_TICK, MASTER_TICK_TYPE, SLAVE_TICK, SLAVE_TICK_TYPE, TickProto};
use tandem::pwa::PwaModel;

/// One channel as MCAP and the Foxglove WebSocket protocol register it.
#[derive(Debug, Clone, PartialEq)]
pub struct ChannelSpec {
    pub topic: &'static str,
    pub schema_name: &'static str,
    /// `jsonschema` or `protobuf`.
    pub schema_encoding: &'static str,
    pub schema: Vec<u8>,
    /// `json` or `protobuf`.
    pub message_encoding: &'static str,
}

/// How a run's per-tick messages are written.
#[derive(Debug, Clone, PartialEq)]
pub enum TickChannels {
    /// v1: five JSON messages a tick, the model's fields by name.
    ModelJson(ModelChannels),
    /// v2: one protobuf message a tick a side, for every run.
    Protobuf(TickProto),
}

impl TickChannels {
    /// The channels of a run of `model` in `format`.
    pub fn of(format: TickFormat, model: &PwaModel) -> Result<Self, String> {
        let channels = ModelChannels::of(model)?;
        Ok(match format {
            TickFormat::V1Json => Self::ModelJson(channels),
            TickFormat::V2Protobuf => Self::Protobuf(TickProto::of(&channels)),
        })
    }

    pub fn format(&self) -> TickFormat {
        match self {
            Self::ModelJson(_) => TickFormat::V1Json,
            Self::Protobuf(_) => TickFormat::V2Protobuf,
        }
    }

    /// Every channel, the per-tick ones first.
    pub fn specs(&self) -> Vec<ChannelSpec> {
        let json =
            |(topic, name, schema): (&'static str, &'static str, serde_json::Value)| ChannelSpec {
                topic,
                schema_name: name,
                schema_encoding: "jsonschema",
                schema: serde_json::to_vec(&schema).expect("schemas serialize"),
                message_encoding: "json",
            };
        match self {
            Self::ModelJson(channels) => channels.channels().into_iter().map(json).collect(),
            Self::Protobuf(proto) => {
                let tick = |topic, schema_name| ChannelSpec {
                    topic,
                    schema_name,
                    schema_encoding: "protobuf",
                    schema: proto.descriptor_set().to_vec(),
                    message_encoding: "protobuf",
                };
                [
                    tick(MASTER_TICK, MASTER_TICK_TYPE),
                    tick(SLAVE_TICK, SLAVE_TICK_TYPE),
                ]
                .into_iter()
                .chain(schema::shared_channels().into_iter().map(json))
                .collect()
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::schema::{LOOP_TIMING, MASTER_STATE, SLAVE_CONTROL, SLAVE_STATE, SYNC_ERROR};

    fn paper() -> PwaModel {
        let path = concat!(env!("CARGO_MANIFEST_DIR"), "/../models/paper.toml");
        PwaModel::load(path.as_ref()).unwrap()
    }

    #[test]
    fn v2_has_two_tick_channels_and_v1_s_others() {
        let v2 = TickChannels::of(TickFormat::V2Protobuf, &paper()).unwrap();
        let topics: Vec<_> = v2.specs().iter().map(|c| c.topic).collect();
        assert_eq!(&topics[..2], [MASTER_TICK, SLAVE_TICK]);
        for gone in [
            MASTER_STATE,
            SLAVE_STATE,
            SYNC_ERROR,
            SLAVE_CONTROL,
            LOOP_TIMING,
        ] {
            assert!(!topics.contains(&gone), "{gone}");
        }
        for kept in [schema::MASTER_STATS, schema::SLAVE_STATS, schema::EVENTS] {
            assert!(topics.contains(&kept), "{kept}");
        }
        let v1 = TickChannels::of(TickFormat::V1Json, &paper()).unwrap();
        let v1_topics: Vec<_> = v1.specs().iter().map(|c| c.topic).collect();
        assert_eq!(
            &v1_topics[..5],
            [
                MASTER_STATE,
                SLAVE_STATE,
                SYNC_ERROR,
                SLAVE_CONTROL,
                LOOP_TIMING
            ]
        );
        assert_eq!(v1_topics[5..], topics[2..], "the rest shared");
    }
}
