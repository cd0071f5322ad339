//! Recording format v2's per-tick messages: one protobuf message a tick
//! from each side (`/master/tick`, `/slave/tick`) in place of v1's five
//! JSON ones. Protobuf because Foxglove decodes it natively from the
//! channel's descriptor set, as the `foxglove` SDK's own schemas are; the
//! descriptor is built from the model, so a state's field is named as the
//! model names it (`/slave/tick.error.norm`, `/master/tick.state.p1`).
//! Every field is written, zeros included, so that every f64 (a `-0.0`
//! too) reads back bit for bit. The latencies are the integer nanoseconds
//! they are measured in, as doubles (Foxglove plots a double, and zstd
//! shrinks an integer's zero low bits): the µs v1 records are derived from
//! them bit for bit, and as µs they cost 5 bytes a tick more
//! (docs/performance.md).

use crate::model_channels::{Field, ModelChannels};
use crate::schema::LoopTiming;
use crate::tick_values::{ControlTick, ErrorTick, MasterTick, SlaveTick};
use prost::Message as _;
use prost::bytes::Buf;
use prost::encoding::{self, WireType};
use prost_types::field_descriptor_proto::{Label, Type};
use prost_types::{DescriptorProto, FieldDescriptorProto, FileDescriptorProto, FileDescriptorSet};
use tandem::pwa::{MAX_INPUTS, MAX_STATES};
use tandem_runtime::wire::{Flags, MasterSample, SlaveSample};

pub const MASTER_TICK: &str = "/master/tick";
pub const SLAVE_TICK: &str = "/slave/tick";
pub const MASTER_TICK_TYPE: &str = "tandem.MasterTick";
pub const SLAVE_TICK_TYPE: &str = "tandem.SlaveTick";

/// `tandem.MasterTick`'s field numbers.
mod master {
    pub const T: u32 = 1;
    pub const SEQ: u32 = 2;
    pub const MODE: u32 = 3;
    pub const FLAGS: u32 = 4;
    pub const STATE: u32 = 5;
    pub const DRIVE: u32 = 6;
}

/// `tandem.SlaveTick`'s field numbers.
mod slave {
    pub const T: u32 = 1;
    pub const SEQ: u32 = 2;
    pub const MASTER_SEQ: u32 = 3;
    pub const MODE: u32 = 4;
    pub const FLAGS: u32 = 5;
    pub const STATE: u32 = 6;
    pub const CONTROL: u32 = 7;
    pub const ERROR: u32 = 8;
    /// The first v2 recordings' doubles (tests/fixtures/recordings-v2-latency-us):
    /// read, no longer written.
    pub const LATENCY_US: u32 = 9;
    pub const RECEIVE_LATENCY_US: u32 = 10;
    pub const DEADLINE_MISS: u32 = 11;
    pub const GAP: u32 = 12;
    pub const SAFE_MODE: u32 = 13;
    pub const HELD: u32 = 14;
    pub const LATENCY_NS: u32 = 15;
    pub const RECEIVE_LATENCY_NS: u32 = 16;
}

/// One `/slave/tick` message, decoded into what v1's four slave channels
/// carried.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SlaveTickMessage {
    pub state: SlaveTick,
    pub error: ErrorTick,
    pub control: ControlTick,
    pub timing: LoopTiming,
}

impl SlaveTickMessage {
    fn zero() -> Self {
        Self {
            state: SlaveTick {
                t: 0.0,
                seq: 0,
                master_seq: 0,
                y: Default::default(),
                mode: 0,
                flags: 0,
            },
            error: ErrorTick {
                t: 0.0,
                seq: 0,
                e: Default::default(),
                norm: 0.0,
            },
            control: ControlTick {
                t: 0.0,
                seq: 0,
                v: Default::default(),
            },
            timing: LoopTiming {
                t: 0.0,
                seq: 0,
                latency_us: 0.0,
                receive_latency_us: 0.0,
                deadline_miss: false,
                gap: false,
                safe_mode: false,
                held: false,
            },
        }
    }
}

/// A model's v2 messages: their descriptor set and their coder.
#[derive(Debug, Clone, PartialEq)]
pub struct TickProto {
    states: usize,
    inputs: usize,
    controls: usize,
    descriptor: Vec<u8>,
}

impl TickProto {
    pub fn of(channels: &ModelChannels) -> Self {
        Self {
            states: channels.states().len(),
            inputs: channels.inputs().len(),
            controls: channels.controls().len(),
            descriptor: descriptor_set(channels).encode_to_vec(),
        }
    }

    /// The `FileDescriptorSet` both channels' schemas carry (Foxglove's
    /// `protobuf` schema encoding).
    pub fn descriptor_set(&self) -> &[u8] {
        &self.descriptor
    }

    /// `s` as a `tandem.MasterTick`, into `out` (cleared first).
    pub fn encode_master(&self, s: &MasterSample, out: &mut Vec<u8>) {
        out.clear();
        encoding::double::encode(master::T, &s.t, out);
        encoding::uint64::encode(master::SEQ, &s.seq, out);
        encoding::uint32::encode(master::MODE, &s.mode, out);
        encoding::uint32::encode(master::FLAGS, &s.flags.bits(), out);
        nested_doubles(master::STATE, &s.state[..self.states], None, out);
        nested_doubles(master::DRIVE, &s.input[..self.inputs], None, out);
    }

    /// `s` as a `tandem.SlaveTick`, into `out` (cleared first).
    pub fn encode_slave(&self, s: &SlaveSample, out: &mut Vec<u8>) {
        out.clear();
        let since_master = |ns: u64| ns.saturating_sub(s.master_publish_ns) as f64;
        let norm = s.error.iter().map(|v| v * v).sum::<f64>().sqrt();
        encoding::double::encode(slave::T, &s.t, out);
        encoding::uint64::encode(slave::SEQ, &s.seq, out);
        encoding::uint64::encode(slave::MASTER_SEQ, &s.master_seq, out);
        encoding::uint32::encode(slave::MODE, &s.mode, out);
        encoding::uint32::encode(slave::FLAGS, &s.flags.bits(), out);
        nested_doubles(slave::STATE, &s.state[..self.states], None, out);
        nested_doubles(slave::CONTROL, &s.input[..self.controls], None, out);
        nested_doubles(slave::ERROR, &s.error[..self.states], Some(norm), out);
        encoding::double::encode(slave::LATENCY_NS, &since_master(s.publish_ns), out);
        encoding::double::encode(slave::RECEIVE_LATENCY_NS, &since_master(s.receive_ns), out);
        for (tag, flag) in [
            (slave::DEADLINE_MISS, Flags::DEADLINE_MISS),
            (slave::GAP, Flags::GAP),
            (slave::SAFE_MODE, Flags::SAFE_MODE),
            (slave::HELD, Flags::HELD),
        ] {
            encoding::bool::encode(tag, &s.flags.contains(flag), out);
        }
    }

    pub fn decode_master(&self, data: &[u8]) -> Result<MasterTick, String> {
        let mut tick = MasterTick {
            t: 0.0,
            seq: 0,
            x: Default::default(),
            u: Default::default(),
            mode: 0,
            flags: 0,
        };
        let mut seen = Seen::default();
        let mut buf = data;
        while buf.has_remaining() {
            let (tag, wire) = encoding::decode_key(&mut buf).map_err(|e| e.to_string())?;
            seen.mark(tag);
            match tag {
                master::T => tick.t = double(wire, &mut buf, "t")?,
                master::SEQ => tick.seq = varint(wire, &mut buf, "seq")?,
                master::MODE => tick.mode = varint32(wire, &mut buf, "mode")?,
                master::FLAGS => tick.flags = varint32(wire, &mut buf, "flags")?,
                master::STATE => {
                    nested(wire, &mut buf, "state", tick.x.as_mut_slice(), self.states)?
                }
                master::DRIVE => {
                    nested(wire, &mut buf, "drive", tick.u.as_mut_slice(), self.inputs)?
                }
                other => skip(wire, other, &mut buf)?,
            }
        }
        seen.require(&[
            (master::T, "t"),
            (master::SEQ, "seq"),
            (master::MODE, "mode"),
            (master::FLAGS, "flags"),
            (master::STATE, "state"),
            (master::DRIVE, "drive"),
        ])?;
        Ok(tick)
    }

    pub fn decode_slave(&self, data: &[u8]) -> Result<SlaveTickMessage, String> {
        let mut m = SlaveTickMessage::zero();
        let mut seen = Seen::default();
        let mut error = [0.0; MAX_STATES + 1];
        let mut buf = data;
        while buf.has_remaining() {
            let (tag, wire) = encoding::decode_key(&mut buf).map_err(|e| e.to_string())?;
            seen.mark(tag);
            let s = &mut m.state;
            match tag {
                slave::T => s.t = double(wire, &mut buf, "t")?,
                slave::SEQ => s.seq = varint(wire, &mut buf, "seq")?,
                slave::MASTER_SEQ => s.master_seq = varint(wire, &mut buf, "master_seq")?,
                slave::MODE => s.mode = varint32(wire, &mut buf, "mode")?,
                slave::FLAGS => s.flags = varint32(wire, &mut buf, "flags")?,
                slave::STATE => nested(wire, &mut buf, "state", s.y.as_mut_slice(), self.states)?,
                slave::CONTROL => {
                    let v = m.control.v.as_mut_slice();
                    nested(wire, &mut buf, "control", v, self.controls)?
                }
                slave::ERROR => nested(wire, &mut buf, "error", &mut error, self.states + 1)?,
                slave::LATENCY_US => {
                    m.timing.latency_us = double(wire, &mut buf, "latency_us")?;
                }
                slave::RECEIVE_LATENCY_US => {
                    m.timing.receive_latency_us = double(wire, &mut buf, "receive_latency_us")?;
                }
                slave::LATENCY_NS => {
                    let ns = double(wire, &mut buf, "latency_ns")?;
                    m.timing.latency_us = LoopTiming::microseconds(ns);
                }
                slave::RECEIVE_LATENCY_NS => {
                    let ns = double(wire, &mut buf, "receive_latency_ns")?;
                    m.timing.receive_latency_us = LoopTiming::microseconds(ns);
                }
                slave::DEADLINE_MISS => {
                    m.timing.deadline_miss = flag(wire, &mut buf, "deadline_miss")?
                }
                slave::GAP => m.timing.gap = flag(wire, &mut buf, "gap")?,
                slave::SAFE_MODE => m.timing.safe_mode = flag(wire, &mut buf, "safe_mode")?,
                slave::HELD => m.timing.held = flag(wire, &mut buf, "held")?,
                other => skip(wire, other, &mut buf)?,
            }
        }
        seen.require(&SLAVE_FIELDS)?;
        seen.require_either(slave::LATENCY_NS, slave::LATENCY_US, "latency_ns")?;
        seen.require_either(
            slave::RECEIVE_LATENCY_NS,
            slave::RECEIVE_LATENCY_US,
            "receive_latency_ns",
        )?;
        let s = m.state;
        (m.timing.t, m.timing.seq) = (s.t, s.master_seq);
        m.error.e.as_mut_slice()[..self.states].copy_from_slice(&error[..self.states]);
        m.error.norm = error[self.states];
        (m.error.t, m.error.seq) = (s.t, s.master_seq);
        (m.control.t, m.control.seq) = (s.t, s.master_seq);
        Ok(m)
    }
}

pub fn is_tick_type(name: &str) -> bool {
    name == MASTER_TICK_TYPE || name == SLAVE_TICK_TYPE
}

/// Whether `/slave/tick`'s schema `descriptor` is the first v2's, its
/// latencies µs doubles (`latency_us`) rather than integer ns.
pub fn latencies_in_us(descriptor: &[u8]) -> bool {
    let Ok(set) = FileDescriptorSet::decode(descriptor) else {
        return false;
    };
    let mut messages = set.file.iter().flat_map(|f| &f.message_type);
    messages.any(|m| m.name() == "SlaveTick" && m.field.iter().any(|f| f.name() == "latency_us"))
}

/// A v1 message path (`/sync/error.norm`) as the same value's path in v2
/// (`/slave/tick.error.norm`); `states` names the model's states.
pub fn v2_path(v1: &str, states: &[&str]) -> String {
    let Some((topic, rest)) = v1.split_once('.') else {
        return v1.to_string();
    };
    let field = rest.split(['.', '[']).next().unwrap_or(rest);
    let (tick, member) = match topic {
        "/master/state" if states.contains(&field) => (MASTER_TICK, "state."),
        "/master/state" if !matches!(field, "t" | "seq" | "mode" | "flags") => {
            (MASTER_TICK, "drive.")
        }
        "/master/state" => (MASTER_TICK, ""),
        "/slave/state" if states.contains(&field) => (SLAVE_TICK, "state."),
        "/loop/timing" if field.ends_with("_us") && field.contains("latency") => {
            let ns = format!("{}_ns", field.trim_end_matches("_us"));
            return format!("{SLAVE_TICK}.{ns}{}", &rest[field.len()..]);
        }
        "/slave/state" | "/loop/timing" => (SLAVE_TICK, ""),
        "/slave/control" if field != "t" && field != "seq" => (SLAVE_TICK, "control."),
        "/sync/error" if field != "t" && field != "seq" => (SLAVE_TICK, "error."),
        _ => return v1.to_string(),
    };
    format!("{tick}.{member}{rest}")
}

/// Every field a `tandem.SlaveTick` has but its latencies (written in ns,
/// read in ns or µs).
const SLAVE_FIELDS: [(u32, &str); 12] = [
    (slave::T, "t"),
    (slave::SEQ, "seq"),
    (slave::MASTER_SEQ, "master_seq"),
    (slave::MODE, "mode"),
    (slave::FLAGS, "flags"),
    (slave::STATE, "state"),
    (slave::CONTROL, "control"),
    (slave::ERROR, "error"),
    (slave::DEADLINE_MISS, "deadline_miss"),
    (slave::GAP, "gap"),
    (slave::SAFE_MODE, "safe_mode"),
    (slave::HELD, "held"),
];

/// Which top-level fields a message had.
#[derive(Default)]
struct Seen(u64);

impl Seen {
    fn mark(&mut self, tag: u32) {
        if tag < 64 {
            self.0 |= 1 << tag;
        }
    }

    fn require(&self, fields: &[(u32, &str)]) -> Result<(), String> {
        match fields.iter().find(|(tag, _)| self.0 & (1 << tag) == 0) {
            Some((_, name)) => Err(format!("no field `{name}`")),
            None => Ok(()),
        }
    }

    fn require_either(&self, tag: u32, earlier: u32, name: &str) -> Result<(), String> {
        self.require(&[(tag, name)])
            .or_else(|_| self.require(&[(earlier, name)]))
    }
}

/// A nested message of doubles numbered from 1, `last` after them.
fn nested_doubles(tag: u32, values: &[f64], last: Option<f64>, out: &mut Vec<u8>) {
    let count = values.len() + usize::from(last.is_some());
    let len: usize = (1..=count as u32)
        .map(|field| encoding::key_len(field) + 8)
        .sum();
    encoding::encode_key(tag, WireType::LengthDelimited, out);
    encoding::encode_varint(len as u64, out);
    for (field, value) in (1u32..).zip(values.iter().chain(last.as_ref())) {
        encoding::double::encode(field, value, out);
    }
}

fn expect_wire(wire: WireType, want: WireType, field: &str) -> Result<(), String> {
    if wire == want {
        Ok(())
    } else {
        Err(format!(
            "field `{field}` has wire type {wire:?}, not {want:?}"
        ))
    }
}

fn double(wire: WireType, buf: &mut &[u8], field: &str) -> Result<f64, String> {
    expect_wire(wire, WireType::SixtyFourBit, field)?;
    if buf.remaining() < 8 {
        return Err(format!("field `{field}` is cut short"));
    }
    Ok(buf.get_f64_le())
}

fn varint(wire: WireType, buf: &mut &[u8], field: &str) -> Result<u64, String> {
    expect_wire(wire, WireType::Varint, field)?;
    encoding::decode_varint(buf).map_err(|e| format!("field `{field}`: {e}"))
}

fn flag(wire: WireType, buf: &mut &[u8], field: &str) -> Result<bool, String> {
    match varint(wire, buf, field)? {
        0 => Ok(false),
        1 => Ok(true),
        other => Err(format!("field `{field}` = {other} is not a bool")),
    }
}

fn varint32(wire: WireType, buf: &mut &[u8], field: &str) -> Result<u32, String> {
    let value = varint(wire, buf, field)?;
    u32::try_from(value).map_err(|_| format!("field `{field}` = {value} is past 32 bits"))
}

/// A nested message of `count` doubles numbered from 1 into `into`; a
/// field past them (a model of another size) is named.
fn nested(
    wire: WireType,
    buf: &mut &[u8],
    field: &str,
    into: &mut [f64],
    count: usize,
) -> Result<(), String> {
    expect_wire(wire, WireType::LengthDelimited, field)?;
    let len = encoding::decode_varint(buf).map_err(|e| format!("field `{field}`: {e}"))?;
    let len = usize::try_from(len).unwrap_or(usize::MAX);
    if len > buf.remaining() {
        return Err(format!("field `{field}` is cut short"));
    }
    let (mut inner, rest) = buf.split_at(len);
    *buf = rest;
    let mut seen = 0usize;
    while inner.has_remaining() {
        let (tag, wire) = encoding::decode_key(&mut inner).map_err(|e| e.to_string())?;
        let index = tag as usize - 1;
        if index >= count || index >= into.len() {
            return Err(format!(
                "`{field}` has field {tag}; the recording's model gives it {count}"
            ));
        }
        into[index] = double(wire, &mut inner, field)?;
        seen |= 1 << index;
    }
    if seen != (1 << count) - 1 {
        let missing = (0..count).find(|i| seen & (1 << i) == 0).unwrap_or(0);
        return Err(format!("`{field}` has no field {}", missing + 1));
    }
    Ok(())
}

fn skip(wire: WireType, tag: u32, buf: &mut &[u8]) -> Result<(), String> {
    encoding::skip_field(wire, tag, buf, encoding::DecodeContext::default())
        .map_err(|e| format!("field {tag}: {e}"))
}

fn double_field(name: &str, number: u32) -> FieldDescriptorProto {
    scalar(name, number, Type::Double)
}

fn scalar(name: &str, number: u32, kind: Type) -> FieldDescriptorProto {
    FieldDescriptorProto {
        name: Some(name.into()),
        number: Some(number as i32),
        label: Some(Label::Optional as i32),
        r#type: Some(kind as i32),
        json_name: Some(name.into()),
        ..Default::default()
    }
}

fn message_field(name: &str, number: u32, type_name: &str) -> FieldDescriptorProto {
    FieldDescriptorProto {
        type_name: Some(format!(".tandem.{type_name}")),
        ..scalar(name, number, Type::Message)
    }
}

fn message(name: &str, field: Vec<FieldDescriptorProto>) -> DescriptorProto {
    DescriptorProto {
        name: Some(name.into()),
        field,
        ..Default::default()
    }
}

fn doubles(name: &str, fields: &[Field], last: Option<&str>) -> DescriptorProto {
    let names = fields.iter().map(|f| f.name.as_str()).chain(last);
    message(
        name,
        (1u32..)
            .zip(names)
            .map(|(n, f)| double_field(f, n))
            .collect(),
    )
}

fn descriptor_set(channels: &ModelChannels) -> FileDescriptorSet {
    let master = message(
        "MasterTick",
        vec![
            double_field("t", master::T),
            scalar("seq", master::SEQ, Type::Uint64),
            scalar("mode", master::MODE, Type::Uint32),
            scalar("flags", master::FLAGS, Type::Uint32),
            message_field("state", master::STATE, "State"),
            message_field("drive", master::DRIVE, "Drive"),
        ],
    );
    let slave = message(
        "SlaveTick",
        vec![
            double_field("t", slave::T),
            scalar("seq", slave::SEQ, Type::Uint64),
            scalar("master_seq", slave::MASTER_SEQ, Type::Uint64),
            scalar("mode", slave::MODE, Type::Uint32),
            scalar("flags", slave::FLAGS, Type::Uint32),
            message_field("state", slave::STATE, "State"),
            message_field("control", slave::CONTROL, "Control"),
            message_field("error", slave::ERROR, "Error"),
            scalar("deadline_miss", slave::DEADLINE_MISS, Type::Bool),
            scalar("gap", slave::GAP, Type::Bool),
            scalar("safe_mode", slave::SAFE_MODE, Type::Bool),
            scalar("held", slave::HELD, Type::Bool),
            double_field("latency_ns", slave::LATENCY_NS),
            double_field("receive_latency_ns", slave::RECEIVE_LATENCY_NS),
        ],
    );
    FileDescriptorSet {
        file: vec![FileDescriptorProto {
            name: Some("tandem/tick.proto".into()),
            package: Some("tandem".into()),
            syntax: Some("proto3".into()),
            message_type: vec![
                doubles("State", channels.states(), None),
                doubles("Drive", channels.inputs(), None),
                doubles("Control", channels.controls(), None),
                doubles("Error", channels.errors(), Some("norm")),
                master,
                slave,
            ],
            ..Default::default()
        }],
    }
}

/// The capacity every model fits in, so a nested message's bitmask holds.
const _: () = assert!(MAX_STATES < 63 && MAX_INPUTS < 63);

#[cfg(test)]
mod tests {
    use super::*;
    use tandem::pwa::PwaModel;
    use tandem_runtime::wire::ModelTag;

    fn model(name: &str) -> PwaModel {
        let path = format!("{}/../models/{name}", env!("CARGO_MANIFEST_DIR"));
        PwaModel::parse(&std::fs::read_to_string(path).unwrap()).unwrap()
    }

    fn proto(model: &PwaModel) -> TickProto {
        TickProto::of(&ModelChannels::of(model).unwrap())
    }

    /// Values whose bits a text format or a default-skipping encoder would
    /// not keep: -0.0, a subnormal, a NaN with a payload, one ulp off.
    fn awkward(i: usize) -> f64 {
        [
            -0.0,
            f64::from_bits(1),
            f64::from_bits(0x7ff8_0000_dead_beef),
            0.1f64.next_up(),
            -1e300,
            f64::INFINITY,
            1.0 / 3.0,
            0.0,
        ][i % 8]
    }

    fn samples(model: &PwaModel) -> (MasterSample, SlaveSample) {
        let mut master = MasterSample {
            seq: 1 << 40,
            t: awkward(3),
            model: ModelTag::of(model),
            mode: 2,
            flags: Flags::CROSSED | Flags::FINAL,
            ..MasterSample::default()
        };
        let mut slave = SlaveSample {
            seq: 7,
            master_seq: u64::MAX,
            t: -0.0,
            model: ModelTag::of(model),
            mode: 1,
            flags: Flags::GAP | Flags::HELD,
            master_publish_ns: 1_000,
            receive_ns: 3_500,
            publish_ns: 12_250,
            ..SlaveSample::default()
        };
        for i in 0..model.n_states() {
            master.state[i] = awkward(i);
            slave.state[i] = awkward(i + 1);
            slave.error[i] = awkward(i + 2);
        }
        for j in 0..model.n_inputs() {
            master.input[j] = awkward(j + 5);
            slave.input[j] = awkward(j + 6);
        }
        (master, slave)
    }

    fn bits(values: &[f64]) -> Vec<u64> {
        values.iter().map(|v| v.to_bits()).collect()
    }

    #[test]
    fn every_f64_of_every_model_reads_back_bit_for_bit() {
        for name in ["paper.toml", "chua.toml", "chain.toml"] {
            let model = model(name);
            let proto = proto(&model);
            let (master, slave) = samples(&model);
            let mut buffer = Vec::new();
            proto.encode_master(&master, &mut buffer);
            let m = proto.decode_master(&buffer).unwrap();
            assert_eq!(m.t.to_bits(), master.t.to_bits(), "{name}");
            assert_eq!((m.seq, m.mode), (master.seq, master.mode));
            assert_eq!(m.flags, master.flags.bits());
            assert_eq!(bits(m.x.as_slice()), bits(&master.state), "{name}");
            assert_eq!(bits(m.u.as_slice()), bits(&master.input), "{name}");

            proto.encode_slave(&slave, &mut buffer);
            let s = proto.decode_slave(&buffer).unwrap();
            assert_eq!(s.state.t.to_bits(), (-0.0f64).to_bits());
            assert_eq!((s.state.seq, s.state.master_seq), (7, u64::MAX));
            assert_eq!(bits(s.state.y.as_slice()), bits(&slave.state), "{name}");
            assert_eq!(bits(s.error.e.as_slice()), bits(&slave.error), "{name}");
            let norm = slave.error.iter().map(|v| v * v).sum::<f64>().sqrt();
            assert_eq!(s.error.norm.to_bits(), norm.to_bits());
            let controls = ModelChannels::of(&model).unwrap().controls().len();
            assert_eq!(
                bits(&s.control.v.as_slice()[..controls]),
                bits(&slave.input[..controls])
            );
            assert_eq!(s.timing.latency_us, 11.25);
            assert_eq!(s.timing.receive_latency_us, 2.5);
            assert!(s.timing.gap && s.timing.held && !s.timing.deadline_miss);
            assert_eq!((s.error.seq, s.control.seq), (u64::MAX, u64::MAX));
        }
    }

    #[test]
    fn the_descriptor_names_the_model_s_states_and_inputs_in_order() {
        let set = FileDescriptorSet::decode(proto(&model("chain.toml")).descriptor_set()).unwrap();
        let file = &set.file[0];
        let fields = |message: &str| -> Vec<(String, i32)> {
            let m = (file.message_type.iter())
                .find(|m| m.name() == message)
                .unwrap_or_else(|| panic!("no message {message}"));
            m.field
                .iter()
                .map(|f| (f.name().to_string(), f.number()))
                .collect()
        };
        let chain = model("chain.toml");
        let states: Vec<_> = chain.states.iter().map(|s| s.name.clone()).collect();
        assert_eq!(
            fields("State").into_iter().map(|f| f.0).collect::<Vec<_>>(),
            states
        );
        assert_eq!(fields("Error").last().unwrap().0, "norm");
        assert_eq!(fields("Error").len(), states.len() + 1);
        let slave = fields("SlaveTick");
        for name in [
            "t",
            "seq",
            "master_seq",
            "state",
            "control",
            "error",
            "latency_ns",
            "receive_latency_ns",
            "held",
        ] {
            assert!(slave.iter().any(|f| f.0 == name), "SlaveTick.{name}");
        }
        assert!(file.message_type.iter().any(|m| m.name() == "MasterTick"));
    }

    /// `message` with its top-level fields `drop` left out.
    fn without_fields(message: &[u8], drop: &[u32]) -> Vec<u8> {
        let (mut buf, mut out) = (message, Vec::new());
        while buf.has_remaining() {
            let start = buf;
            let (tag, wire) = encoding::decode_key(&mut buf).unwrap();
            skip(wire, tag, &mut buf).unwrap();
            if !drop.contains(&tag) {
                out.extend_from_slice(&start[..start.len() - buf.len()]);
            }
        }
        out
    }

    #[test]
    fn a_first_v2_message_with_its_latencies_as_us_doubles_reads_the_same() {
        let paper = model("paper.toml");
        let proto = proto(&paper);
        let (_, slave) = samples(&paper);
        let mut message = Vec::new();
        proto.encode_slave(&slave, &mut message);
        let ns = [slave::LATENCY_NS, slave::RECEIVE_LATENCY_NS];
        let mut first = without_fields(&message, &ns);
        encoding::double::encode(slave::LATENCY_US, &11.25, &mut first);
        encoding::double::encode(slave::RECEIVE_LATENCY_US, &2.5, &mut first);
        let (first, now) = (proto.decode_slave(&first), proto.decode_slave(&message));
        assert_eq!(first.unwrap().timing, now.as_ref().unwrap().timing);
        assert_eq!(now.unwrap().timing.latency_us, 11.25);
        let no_latency = without_fields(&message, &ns[..1]);
        let error = proto.decode_slave(&no_latency).unwrap_err();
        assert_eq!(error, "no field `latency_ns`");
    }

    #[test]
    fn a_cut_or_foreign_message_is_an_error_naming_what_is_wrong() {
        let paper = model("paper.toml");
        let proto = proto(&paper);
        let (master, slave) = samples(&paper);
        let mut buffer = Vec::new();
        proto.encode_master(&master, &mut buffer);
        let cut = proto
            .decode_master(&buffer[..buffer.len() - 3])
            .unwrap_err();
        assert!(cut.contains("drive") || cut.contains("cut"), "{cut}");
        let chain = model("chain.toml");
        let (big, _) = samples(&chain);
        self::proto(&chain).encode_master(&big, &mut buffer);
        let foreign = proto.decode_master(&buffer).unwrap_err();
        assert!(foreign.contains("`state` has field 5"), "{foreign}");
        proto.encode_slave(&slave, &mut buffer);
        let no_error = proto.decode_master(&buffer[..11]).unwrap_err();
        assert!(no_error.contains("no field"), "{no_error}");
    }

    #[test]
    fn a_tick_costs_no_allocation_once_the_buffer_has_grown() {
        let paper = model("paper.toml");
        let proto = proto(&paper);
        let (master, slave) = samples(&paper);
        let mut buffer = Vec::with_capacity(512);
        proto.encode_slave(&slave, &mut buffer);
        let capacity = buffer.capacity();
        let pointer = buffer.as_ptr();
        for _ in 0..100 {
            proto.encode_master(&master, &mut buffer);
            proto.encode_slave(&slave, &mut buffer);
        }
        assert_eq!((buffer.capacity(), buffer.as_ptr()), (capacity, pointer));
        assert!(buffer.len() < 200, "{} bytes", buffer.len());
    }
}
