//! The recorded channels: one message type each, serialized as JSON, with a
//! JSON Schema so Foxglove's plot panel can offer every field.

use schemars::JsonSchema;
use serde::{Deserialize, Serialize};
use serde_json::Value;
use tandem_runtime::stats::{Counters, Percentiles};
use tandem_runtime::wire::{Flags, SlaveSample, StatsSample};

pub const MASTER_STATE: &str = "/master/state";
pub const SLAVE_STATE: &str = "/slave/state";
pub const SYNC_ERROR: &str = "/sync/error";
pub const SLAVE_CONTROL: &str = "/slave/control";
pub const LOOP_TIMING: &str = "/loop/timing";
pub const MASTER_STATS: &str = "/master/stats";
pub const SLAVE_STATS: &str = "/slave/stats";
/// The round trip across two hosts, from the master host's bridge: only a
/// bridged run has messages here.
pub const BRIDGE_STATS: &str = "/bridge/stats";
/// Topics that only some runs fill.
pub const OPTIONAL_TOPICS: [&str; 1] = [BRIDGE_STATS];
pub const EVENTS: &str = "/events";

/// `/master/state`'s own fields: a model's channel has its states and
/// inputs before `mode` (`tandem_format::model_channels`).
#[derive(JsonSchema)]
#[schemars(title = "tandem.MasterState", deny_unknown_fields)]
pub struct MasterStateBase {
    /// sim time t_k (s)
    pub t: f64,
    /// sequence number
    pub seq: u64,
    /// PWA mode
    pub mode: u32,
    /// `tandem_runtime::wire::Flags` bits
    pub flags: u32,
}

/// `/slave/state`'s own fields: the model's states go before `mode`.
#[derive(JsonSchema)]
#[schemars(title = "tandem.SlaveState", deny_unknown_fields)]
pub struct SlaveStateBase {
    /// sim time t_k (s)
    pub t: f64,
    /// sequence number
    pub seq: u64,
    /// master tick answered
    pub master_seq: u64,
    /// PWA mode
    pub mode: u32,
    /// `tandem_runtime::wire::Flags` bits
    pub flags: u32,
}

/// `/sync/error`'s own fields: the model's error components go before
/// `norm`.
#[derive(JsonSchema)]
#[schemars(title = "tandem.SyncError", deny_unknown_fields)]
pub struct SyncErrorBase {
    /// sim time t_k (s)
    pub t: f64,
    /// sequence number
    pub seq: u64,
    /// |e|
    pub norm: f64,
}

/// `/slave/control`'s own fields: the model's controls follow them.
#[derive(JsonSchema)]
#[schemars(title = "tandem.SlaveControl", deny_unknown_fields)]
pub struct SlaveControlBase {
    /// sim time t_k (s)
    pub t: f64,
    /// sequence number
    pub seq: u64,
}

#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, JsonSchema)]
#[schemars(title = "tandem.LoopTiming", deny_unknown_fields)]
pub struct LoopTiming {
    /// sim time t_k (s)
    pub t: f64,
    /// sequence number
    pub seq: u64,
    /// master publish -> slave publish (µs)
    pub latency_us: f64,
    /// master publish -> slave receive (µs)
    pub receive_latency_us: f64,
    /// slave answer later than its deadline
    pub deadline_miss: bool,
    /// master samples were lost before this one
    pub gap: bool,
    /// the slave is in safe mode
    pub safe_mode: bool,
    /// late answer: the plant kept the previous v over this tick
    pub held: bool,
}

impl LoopTiming {
    /// The timing of slave sample `s`.
    pub fn of(s: &SlaveSample) -> Self {
        let since_master =
            |ns: u64| Self::microseconds(ns.saturating_sub(s.master_publish_ns) as f64);
        Self {
            t: s.t,
            seq: s.master_seq,
            latency_us: since_master(s.publish_ns),
            receive_latency_us: since_master(s.receive_ns),
            deadline_miss: s.flags.contains(Flags::DEADLINE_MISS),
            gap: s.flags.contains(Flags::GAP),
            safe_mode: s.flags.contains(Flags::SAFE_MODE),
            held: s.flags.contains(Flags::HELD),
        }
    }

    /// A latency of `ns` (an integer, as measured) in the µs v1 records and
    /// v2's nanoseconds read back as, bit for bit.
    pub fn microseconds(ns: f64) -> f64 {
        ns / 1e3
    }
}

/// The master's running statistics: its figure is tick jitter (how late a
/// tick started), so it has a topic of its own and never zigzags with the
/// slave's latency on one plot.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, JsonSchema)]
#[schemars(title = "tandem.MasterStats", deny_unknown_fields)]
pub struct MasterStats {
    /// sim time t_k (s)
    pub t: f64,
    /// sequence number
    pub seq: u64,
    #[serde(flatten)]
    pub counters: Counters,
    /// CPU share of one core
    pub cpu_percent: f64,
    /// tick start lateness, p50 (µs)
    pub jitter_p50_us: f64,
    /// tick start lateness, p99 (µs)
    pub jitter_p99_us: f64,
    /// tick start lateness, p99.9 (µs)
    pub jitter_p999_us: f64,
    /// tick start lateness, max (µs)
    pub jitter_max_us: f64,
    /// final statistics of the process
    pub last: bool,
}

/// The slave's running statistics: latency is master publish -> slave publish.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, JsonSchema)]
#[schemars(title = "tandem.SlaveStats", deny_unknown_fields)]
pub struct SlaveStats {
    /// sim time t_k (s)
    pub t: f64,
    /// sequence number
    pub seq: u64,
    #[serde(flatten)]
    pub counters: Counters,
    /// CPU share of one core
    pub cpu_percent: f64,
    /// master publish -> slave publish, p50 (µs)
    pub latency_p50_us: f64,
    /// p99 (µs)
    pub latency_p99_us: f64,
    /// p99.9 (µs)
    pub latency_p999_us: f64,
    /// max (µs)
    pub latency_max_us: f64,
    /// final statistics of the process
    pub last: bool,
}

/// The master host's bridge, once a second: the loop across the network as
/// the master's host sees it (the hosts' clocks need not agree).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, JsonSchema)]
#[schemars(title = "tandem.BridgeStats", deny_unknown_fields)]
pub struct BridgeStats {
    /// sim time t_k (s)
    pub t: f64,
    /// sequence number
    pub seq: u64,
    /// answers back on the master's host
    pub answers: u64,
    /// master publish -> answer back on the master's host, p50 (µs)
    pub round_trip_p50_us: f64,
    /// p99 (µs)
    pub round_trip_p99_us: f64,
    /// p99.9 (µs)
    pub round_trip_p999_us: f64,
    /// max (µs)
    pub round_trip_max_us: f64,
    /// round trips longer than one period
    pub round_trips_over_period: u64,
    /// the bridge's CPU share of one core
    pub cpu_percent: f64,
    /// final statistics of the bridge
    pub last: bool,
}

/// The CPU share a statistics sample says, and whether it is the last.
fn cpu_and_last(s: &StatsSample) -> (f64, bool) {
    (
        tandem_runtime::clock::cpu_percent(s.cpu_ns, s.wall_ns),
        s.flags.contains(Flags::FINAL),
    )
}

impl MasterStats {
    pub fn of(s: &StatsSample) -> Self {
        let (cpu_percent, last) = cpu_and_last(s);
        let Percentiles {
            p50_us,
            p99_us,
            p999_us,
            max_us,
            ..
        } = s.latency;
        Self {
            t: s.t,
            seq: s.counters.cycles,
            counters: s.counters,
            cpu_percent,
            jitter_p50_us: p50_us,
            jitter_p99_us: p99_us,
            jitter_p999_us: p999_us,
            jitter_max_us: max_us,
            last,
        }
    }
}

impl SlaveStats {
    pub fn of(s: &StatsSample) -> Self {
        let (cpu_percent, last) = cpu_and_last(s);
        let Percentiles {
            p50_us,
            p99_us,
            p999_us,
            max_us,
            ..
        } = s.latency;
        Self {
            t: s.t,
            seq: s.counters.cycles,
            counters: s.counters,
            cpu_percent,
            latency_p50_us: p50_us,
            latency_p99_us: p99_us,
            latency_p999_us: p999_us,
            latency_max_us: max_us,
            last,
        }
    }
}

impl BridgeStats {
    /// The bridge counts answers back as cycles and round trips over one
    /// period as deadline misses.
    pub fn of(s: &StatsSample) -> Self {
        let (cpu_percent, last) = cpu_and_last(s);
        let Percentiles {
            p50_us,
            p99_us,
            p999_us,
            max_us,
            ..
        } = s.latency;
        Self {
            t: s.t,
            seq: s.counters.cycles,
            answers: s.counters.cycles,
            round_trip_p50_us: p50_us,
            round_trip_p99_us: p99_us,
            round_trip_p999_us: p999_us,
            round_trip_max_us: max_us,
            round_trips_over_period: s.counters.deadline_misses,
            cpu_percent,
            last,
        }
    }
}

#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Time {
    pub sec: u32,
    pub nsec: u32,
}

impl Time {
    pub fn from_ns(ns: u64) -> Self {
        Self {
            sec: (ns / 1_000_000_000) as u32,
            nsec: (ns % 1_000_000_000) as u32,
        }
    }
}

/// Foxglove's `foxglove.Log` (levels 1 debug, 2 info, 3 warning, 4 error, 5
/// fatal); `file` and `line` are where in Tandem's source the event was raised.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Log {
    pub timestamp: Time,
    pub level: u8,
    pub message: String,
    pub name: String,
    pub file: String,
    pub line: u32,
}

pub const LOG_INFO: u8 = 2;
pub const LOG_WARNING: u8 = 3;
pub const LOG_ERROR: u8 = 4;

/// The JSON Schema of a message type, derived from the type and its field
/// docs: draft-07 as Foxglove's tools read it, with no "$schema" (they carry
/// none, and a declaration of another draft is rejected) and no "format"
/// (ajv knows no `uint64`).
pub fn schema_of<T: JsonSchema>() -> Value {
    let mut settings = schemars::generate::SchemaSettings::draft07();
    settings.meta_schema = None;
    let mut schema = settings
        .into_generator()
        .into_root_schema_for::<T>()
        .to_value();
    if let Some(properties) = schema.get_mut("properties").and_then(Value::as_object_mut) {
        for property in properties.values_mut().filter_map(Value::as_object_mut) {
            property.remove("format");
        }
    }
    schema
}

/// Where a model's fields go in a vector channel's base schema: before
/// this field, or after the last.
pub type InsertBefore = Option<&'static str>;

/// (topic, schema name, base schema, where the model's fields go) of the
/// four vector channels of format v1.
pub fn vector_bases() -> [(&'static str, &'static str, Value, InsertBefore); 4] {
    [
        (
            MASTER_STATE,
            "tandem.MasterState",
            schema_of::<MasterStateBase>(),
            Some("mode"),
        ),
        (
            SLAVE_STATE,
            "tandem.SlaveState",
            schema_of::<SlaveStateBase>(),
            Some("mode"),
        ),
        (
            SYNC_ERROR,
            "tandem.SyncError",
            schema_of::<SyncErrorBase>(),
            Some("norm"),
        ),
        (
            SLAVE_CONTROL,
            "tandem.SlaveControl",
            schema_of::<SlaveControlBase>(),
            None,
        ),
    ]
}

/// (topic, schema name, JSON Schema) of every channel both formats write:
/// the statistics and events.
pub fn shared_channels() -> Vec<(&'static str, &'static str, Value)> {
    vec![
        (
            MASTER_STATS,
            "tandem.MasterStats",
            schema_of::<MasterStats>(),
        ),
        (SLAVE_STATS, "tandem.SlaveStats", schema_of::<SlaveStats>()),
        (
            BRIDGE_STATS,
            "tandem.BridgeStats",
            schema_of::<BridgeStats>(),
        ),
        (EVENTS, "foxglove.Log", log_schema()),
    ]
}

/// `/loop/timing`, v1's fifth per-tick channel.
pub fn loop_timing_channel() -> (&'static str, &'static str, Value) {
    (LOOP_TIMING, "tandem.LoopTiming", schema_of::<LoopTiming>())
}

/// `foxglove.Log` exactly as Foxglove publishes it (@foxglove/schemas 2.1.0,
/// MIT), so the Log panel shows level names; a check under foxglove/check
/// compares it with the package.
pub const FOXGLOVE_LOG_SCHEMA: &str = include_str!("foxglove_log.schema.json");

fn log_schema() -> Value {
    serde_json::from_str(FOXGLOVE_LOG_SCHEMA).expect("the vendored foxglove.Log schema is JSON")
}

#[cfg(test)]
mod tests {
    use super::*;

    fn every_schema() -> Vec<(&'static str, &'static str, Value)> {
        let bases = vector_bases().map(|(topic, name, schema, _)| (topic, name, schema));
        (bases.into_iter())
            .chain([loop_timing_channel()])
            .chain(shared_channels())
            .collect()
    }

    #[test]
    fn each_derived_schema_lists_every_field_in_message_order_with_its_description() {
        for (topic, name, schema) in every_schema() {
            if topic == EVENTS {
                continue;
            }
            assert_eq!(schema["title"], name, "{topic}");
            assert_eq!(schema["type"], "object");
            assert_eq!(schema["additionalProperties"], false, "{topic}");
            assert!(schema.get("$schema").is_none(), "{topic}: no $schema");
            let properties = schema["properties"].as_object().unwrap();
            let names: Vec<&str> = properties.keys().map(String::as_str).collect();
            assert_eq!(names[..2], ["t", "seq"], "{topic}: t and seq first");
            let required: Vec<&str> = schema["required"]
                .as_array()
                .unwrap()
                .iter()
                .map(|v| v.as_str().unwrap())
                .collect();
            assert_eq!(required, names, "{topic}: every field required");
            for (field, property) in properties {
                assert!(property.get("format").is_none(), "{topic}.{field}");
                let description = property["description"].as_str().unwrap_or("");
                assert!(
                    !description.is_empty(),
                    "{topic}.{field} has no description"
                );
            }
        }
    }

    #[test]
    fn a_recorded_message_has_exactly_its_schemas_fields() {
        let timing = LoopTiming::of(&SlaveSample::default());
        let value = serde_json::to_value(timing).unwrap();
        let schema = schema_of::<LoopTiming>();
        let fields: Vec<&String> = value.as_object().unwrap().keys().collect();
        let properties: Vec<&String> = schema["properties"].as_object().unwrap().keys().collect();
        assert_eq!(fields, properties);
        assert_eq!(schema["properties"]["seq"]["type"], "integer");
        assert_eq!(schema["properties"]["seq"]["minimum"], 0);
        assert_eq!(schema["properties"]["t"]["type"], "number");
    }
}
