//! The recorded channels: one message type each, serialized as JSON, with a
//! JSON Schema so Foxglove's plot panel can offer every field.

use serde::{Deserialize, Serialize};
use serde_json::{Value, json};
use tandem_runtime::wire::{
    FLAG_DEADLINE_MISS, FLAG_GAP, FLAG_HELD, FLAG_SAFE_MODE, MasterSample, SlaveSample,
};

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

#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct MasterState {
    pub t: f64,
    pub seq: u64,
    pub p1: f64,
    pub v1: f64,
    pub p2: f64,
    pub v2: f64,
    /// The drive u_k held over the tick.
    pub u: f64,
    pub mode: u32,
    pub flags: u32,
}

impl MasterState {
    pub fn of(s: &MasterSample) -> Self {
        Self {
            t: s.t,
            seq: s.seq,
            p1: s.state[0],
            v1: s.state[1],
            p2: s.state[2],
            v2: s.state[3],
            u: s.input,
            mode: s.mode,
            flags: s.flags,
        }
    }
}

#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct SlaveState {
    pub t: f64,
    pub seq: u64,
    pub master_seq: u64,
    pub p1: f64,
    pub v1: f64,
    pub p2: f64,
    pub v2: f64,
    pub mode: u32,
    pub flags: u32,
}

#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct SyncError {
    pub t: f64,
    pub seq: u64,
    pub e1: f64,
    pub e2: f64,
    pub e3: f64,
    pub e4: f64,
    pub norm: f64,
}

#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct SlaveControl {
    pub t: f64,
    pub seq: u64,
    /// v_k = u_k + K (y_k - x_k).
    pub v: f64,
}

#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct LoopTiming {
    pub t: f64,
    pub seq: u64,
    /// Master publish -> slave publish.
    pub latency_us: f64,
    /// Master publish -> slave receive.
    pub receive_latency_us: f64,
    pub deadline_miss: bool,
    /// The slave saw lost master samples just before this one.
    pub gap: bool,
    pub safe_mode: bool,
    /// `--late-input hold`: the plant kept the previous v over this tick.
    pub held: bool,
}

/// The four messages of one slave sample.
pub struct SlaveMessages {
    pub state: SlaveState,
    pub error: SyncError,
    pub control: SlaveControl,
    pub timing: LoopTiming,
}

impl SlaveMessages {
    pub fn of(s: &SlaveSample) -> Self {
        let e = s.error;
        let since_master = |ns: u64| ns.saturating_sub(s.master_publish_ns) as f64 / 1e3;
        Self {
            state: SlaveState {
                t: s.t,
                seq: s.seq,
                master_seq: s.master_seq,
                p1: s.state[0],
                v1: s.state[1],
                p2: s.state[2],
                v2: s.state[3],
                mode: s.mode,
                flags: s.flags,
            },
            error: SyncError {
                t: s.t,
                seq: s.master_seq,
                e1: e[0],
                e2: e[1],
                e3: e[2],
                e4: e[3],
                norm: e.iter().map(|v| v * v).sum::<f64>().sqrt(),
            },
            control: SlaveControl {
                t: s.t,
                seq: s.master_seq,
                v: s.input,
            },
            timing: LoopTiming {
                t: s.t,
                seq: s.master_seq,
                latency_us: since_master(s.publish_ns),
                receive_latency_us: since_master(s.receive_ns),
                deadline_miss: s.flags & FLAG_DEADLINE_MISS != 0,
                gap: s.flags & FLAG_GAP != 0,
                safe_mode: s.flags & FLAG_SAFE_MODE != 0,
                held: s.flags & FLAG_HELD != 0,
            },
        }
    }
}

/// The master's running statistics: its figure is tick jitter (how late a
/// tick started), so it has a topic of its own and never zigzags with the
/// slave's latency on one plot.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct MasterStats {
    pub t: f64,
    pub seq: u64,
    pub cycles: u64,
    pub overruns: u64,
    pub cpu_percent: f64,
    pub jitter_p50_us: f64,
    pub jitter_p99_us: f64,
    pub jitter_p999_us: f64,
    pub jitter_max_us: f64,
    pub last: bool,
}

/// The slave's running statistics: latency is master publish -> slave publish.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct SlaveStats {
    pub t: f64,
    pub seq: u64,
    pub cycles: u64,
    pub lost_samples: u64,
    pub deadline_misses: u64,
    pub cpu_percent: f64,
    pub latency_p50_us: f64,
    pub latency_p99_us: f64,
    pub latency_p999_us: f64,
    pub latency_max_us: f64,
    pub stale_samples: u64,
    pub safe_ticks: u64,
    pub watchdog_trips: u64,
    pub resyncs: u64,
    pub last: bool,
}

/// The master host's bridge, once a second: the loop across the network as
/// the master's host sees it (the hosts' clocks need not agree).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct BridgeStats {
    pub t: f64,
    pub seq: u64,
    pub answers: u64,
    pub round_trip_p50_us: f64,
    pub round_trip_p99_us: f64,
    pub round_trip_p999_us: f64,
    pub round_trip_max_us: f64,
    pub round_trips_over_period: u64,
    pub cpu_percent: f64,
    pub last: bool,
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

fn object(title: &str, fields: &[(&str, &str, &str)]) -> Value {
    let properties: serde_json::Map<String, Value> = fields
        .iter()
        .map(|(name, kind, doc)| (name.to_string(), json!({"type": kind, "description": doc})))
        .collect();
    let required: Vec<&str> = fields.iter().map(|(name, _, _)| *name).collect();
    // No "$schema": Foxglove's own schemas carry none, and draft-07 tools
    // (ajv's default) reject a 2020-12 declaration.
    json!({
        "title": title, "type": "object", "properties": properties,
        "required": required, "additionalProperties": false,
    })
}

const T: (&str, &str, &str) = ("t", "number", "sim time t_k (s)");
const SEQ: (&str, &str, &str) = ("seq", "integer", "sequence number");

/// (topic, schema name, JSON Schema) of every channel.
pub fn channels() -> Vec<(&'static str, &'static str, Value)> {
    vec![
        (
            MASTER_STATE,
            "tandem.MasterState",
            object(
                "tandem.MasterState",
                &[
                    T,
                    SEQ,
                    ("p1", "number", "position of m1 (m)"),
                    ("v1", "number", "velocity of m1 (m/s)"),
                    ("p2", "number", "position of m2 (m)"),
                    ("v2", "number", "velocity of m2 (m/s)"),
                    ("u", "number", "drive u_k (N)"),
                    ("mode", "integer", "PWA mode, 1 or 2"),
                    ("flags", "integer", "tandem_runtime::wire FLAG_* bits"),
                ],
            ),
        ),
        (
            SLAVE_STATE,
            "tandem.SlaveState",
            object(
                "tandem.SlaveState",
                &[
                    T,
                    SEQ,
                    ("master_seq", "integer", "master tick answered"),
                    ("p1", "number", "position of m1 (m)"),
                    ("v1", "number", "velocity of m1 (m/s)"),
                    ("p2", "number", "position of m2 (m)"),
                    ("v2", "number", "velocity of m2 (m/s)"),
                    ("mode", "integer", "PWA mode, 1 or 2"),
                    ("flags", "integer", "tandem_runtime::wire FLAG_* bits"),
                ],
            ),
        ),
        (
            SYNC_ERROR,
            "tandem.SyncError",
            object(
                "tandem.SyncError",
                &[
                    T,
                    SEQ,
                    ("e1", "number", "p1 error y - x (m)"),
                    ("e2", "number", "v1 error (m/s)"),
                    ("e3", "number", "p2 error (m)"),
                    ("e4", "number", "v2 error (m/s)"),
                    ("norm", "number", "|e|"),
                ],
            ),
        ),
        (
            SLAVE_CONTROL,
            "tandem.SlaveControl",
            object(
                "tandem.SlaveControl",
                &[T, SEQ, ("v", "number", "control v_k = u_k + K e_k (N)")],
            ),
        ),
        (
            LOOP_TIMING,
            "tandem.LoopTiming",
            object(
                "tandem.LoopTiming",
                &[
                    T,
                    SEQ,
                    (
                        "latency_us",
                        "number",
                        "master publish -> slave publish (µs)",
                    ),
                    (
                        "receive_latency_us",
                        "number",
                        "master publish -> slave receive (µs)",
                    ),
                    (
                        "deadline_miss",
                        "boolean",
                        "slave answer later than its deadline",
                    ),
                    ("gap", "boolean", "master samples were lost before this one"),
                    ("safe_mode", "boolean", "the slave is in safe mode"),
                    (
                        "held",
                        "boolean",
                        "late answer: the plant kept the previous v over this tick",
                    ),
                ],
            ),
        ),
        (
            MASTER_STATS,
            "tandem.MasterStats",
            object(
                "tandem.MasterStats",
                &[
                    T,
                    SEQ,
                    ("cycles", "integer", "ticks so far"),
                    ("overruns", "integer", "ticks started over one period late"),
                    ("cpu_percent", "number", "CPU share of one core"),
                    ("jitter_p50_us", "number", "tick start lateness, p50 (µs)"),
                    ("jitter_p99_us", "number", "tick start lateness, p99 (µs)"),
                    (
                        "jitter_p999_us",
                        "number",
                        "tick start lateness, p99.9 (µs)",
                    ),
                    ("jitter_max_us", "number", "tick start lateness, max (µs)"),
                    ("last", "boolean", "final statistics of the process"),
                ],
            ),
        ),
        (
            SLAVE_STATS,
            "tandem.SlaveStats",
            object(
                "tandem.SlaveStats",
                &[
                    T,
                    SEQ,
                    ("cycles", "integer", "answers so far"),
                    ("lost_samples", "integer", "master samples never seen"),
                    (
                        "deadline_misses",
                        "integer",
                        "answers later than the deadline",
                    ),
                    ("cpu_percent", "number", "CPU share of one core"),
                    (
                        "latency_p50_us",
                        "number",
                        "master publish -> slave publish, p50 (µs)",
                    ),
                    ("latency_p99_us", "number", "p99 (µs)"),
                    ("latency_p999_us", "number", "p99.9 (µs)"),
                    ("latency_max_us", "number", "max (µs)"),
                    (
                        "stale_samples",
                        "integer",
                        "late samples of ticks safe mode covered",
                    ),
                    ("safe_ticks", "integer", "ticks sent in safe mode"),
                    ("watchdog_trips", "integer", "entries into safe mode"),
                    ("resyncs", "integer", "new master streams followed"),
                    ("last", "boolean", "final statistics of the process"),
                ],
            ),
        ),
        (
            BRIDGE_STATS,
            "tandem.BridgeStats",
            object(
                "tandem.BridgeStats",
                &[
                    T,
                    SEQ,
                    ("answers", "integer", "answers back on the master's host"),
                    (
                        "round_trip_p50_us",
                        "number",
                        "master publish -> answer back on the master's host, p50 (µs)",
                    ),
                    ("round_trip_p99_us", "number", "p99 (µs)"),
                    ("round_trip_p999_us", "number", "p99.9 (µs)"),
                    ("round_trip_max_us", "number", "max (µs)"),
                    (
                        "round_trips_over_period",
                        "integer",
                        "round trips longer than one period",
                    ),
                    (
                        "cpu_percent",
                        "number",
                        "the bridge's CPU share of one core",
                    ),
                    ("last", "boolean", "final statistics of the bridge"),
                ],
            ),
        ),
        (EVENTS, "foxglove.Log", log_schema()),
    ]
}

/// `foxglove.Log` exactly as Foxglove publishes it (@foxglove/schemas 2.1.0,
/// MIT), so the Log panel shows level names; a check under foxglove/check
/// compares it with the package.
pub const FOXGLOVE_LOG_SCHEMA: &str = include_str!("foxglove_log.schema.json");

fn log_schema() -> Value {
    serde_json::from_str(FOXGLOVE_LOG_SCHEMA).expect("the vendored foxglove.Log schema is JSON")
}
