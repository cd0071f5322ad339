//! A recorded run against the in-process simulation, bit for bit.

use nalgebra::DMatrix;
use std::collections::BTreeMap;
use std::path::Path;
use tandem::loop_sim::LoopSimulation;
use tandem::run_config::RunConfig;
use tandem::{Config, FingerprintCheck};
use tandem_format::read::Recording;

/// Every master, slave, error and control sample of a complete recording
/// of the paper's scenario over `duration_s` with gain `preset` equals the
/// reference simulation's.
pub fn assert_equals_reference(recording: &Recording, preset: &str, duration_s: f64) {
    let (run, k) = paper_scenario(preset, duration_s);
    assert_equals_simulation(recording, LoopSimulation::new(&run, &k));
}

/// The paper's scenario over `duration_s`, and the gain of `preset`.
pub fn paper_scenario(preset: &str, duration_s: f64) -> (RunConfig, DMatrix<f64>) {
    let mut config = Config::default();
    config.timing.duration_s = duration_s;
    let gains = tandem::gains::resolve(
        &tandem::gains::GainSource::Preset(preset.into()),
        &config.plant,
        FingerprintCheck::Enforce,
    )
    .unwrap();
    let k = DMatrix::from_row_slice(1, 4, gains.k.as_slice());
    (RunConfig::of_plant_file(config).unwrap(), k)
}

/// Every sample of a complete recording equals `simulation`'s, bit for bit.
pub fn assert_equals_simulation(recording: &Recording, simulation: LoopSimulation) {
    assert!(recording.complete(), "{:?}", recording.damage);
    let reference: Vec<_> = simulation.collect();
    assert_eq!(recording.master.len(), reference.len());
    assert_eq!(recording.slave.len(), reference.len());
    assert_eq!(recording.error.len(), reference.len());
    assert_eq!(recording.control.len(), reference.len());
    assert_eq!(recording.timing.len(), reference.len());
    for (k, tick) in reference.iter().enumerate() {
        let m = &recording.master[k];
        assert_eq!((m.seq, m.t), (tick.k, tick.t));
        assert_eq!(m.x, tick.x, "master at {k}");
        assert_eq!(m.u, tick.u);
        assert_eq!(m.mode, tick.mode_x);
        let s = &recording.slave[k];
        assert_eq!(s.master_seq, tick.k);
        assert_eq!(s.y, tick.y, "slave at {k}");
        assert_eq!(recording.control[k].v, tick.v);
        assert_eq!(recording.error[k].e, tick.error());
    }
}

/// `tandem-recorder verify --json FILE`: its output and its JSON (null if
/// none). JSON it prints must read as the type verify writes it from.
pub fn verify(file: &std::path::Path) -> (std::process::Output, serde_json::Value) {
    let out = std::process::Command::new(tandem_testkit::binaries::path("tandem-recorder"))
        .args(["verify", "--json"])
        .arg(file)
        .output()
        .expect("tandem-recorder runs");
    let json = serde_json::from_slice(&out.stdout).unwrap_or(serde_json::Value::Null);
    if !json.is_null() {
        let typed: tandem_analysis::verify::VerifyOutput = serde_json::from_value(json.clone())
            .unwrap_or_else(|e| panic!("verify --json is not a VerifyOutput: {e}: {json}"));
        assert_eq!(i32::from(typed.exit), out.status.code().unwrap_or(-1));
    }
    (out, json)
}

/// `source` copied to `target` through the MCAP library: each message's
/// data through `edit` (topic, its index on the topic), the attachments
/// `keep` lets through, every metadata record.
pub fn rewrite(
    source: &Path,
    target: &Path,
    mut edit: impl FnMut(&str, usize, &mut Vec<u8>),
    keep: impl Fn(&str) -> bool,
) {
    let bytes = std::fs::read(source).unwrap();
    let file = std::io::BufWriter::new(std::fs::File::create(target).unwrap());
    let mut writer = mcap::Writer::new(file).unwrap();
    let mut channels: BTreeMap<String, u16> = BTreeMap::new();
    let mut counts: BTreeMap<String, usize> = BTreeMap::new();
    for message in mcap::MessageStream::new(&bytes).unwrap() {
        let message = message.unwrap();
        let topic = message.channel.topic.clone();
        let id = *channels.entry(topic.clone()).or_insert_with(|| {
            let schema = message.channel.schema.as_ref().unwrap();
            let schema_id = writer
                .add_schema(&schema.name, &schema.encoding, &schema.data)
                .unwrap();
            writer
                .add_channel(
                    schema_id,
                    &topic,
                    &message.channel.message_encoding,
                    &BTreeMap::new(),
                )
                .unwrap()
        });
        let index = counts.entry(topic.clone()).or_default();
        let mut data = message.data.into_owned();
        edit(&topic, *index, &mut data);
        *index += 1;
        let header = mcap::records::MessageHeader {
            channel_id: id,
            sequence: message.sequence,
            log_time: message.log_time,
            publish_time: message.publish_time,
        };
        writer.write_to_known_channel(&header, &data).unwrap();
    }
    for record in mcap::read::LinearReader::new(&bytes).unwrap() {
        match record.unwrap() {
            mcap::records::Record::Metadata(m) => writer.write_metadata(&m).unwrap(),
            mcap::records::Record::Attachment { header, data, .. } if keep(&header.name) => {
                writer
                    .attach(&mcap::Attachment {
                        log_time: header.log_time,
                        create_time: header.create_time,
                        name: header.name.clone(),
                        media_type: header.media_type.clone(),
                        data: data.clone(),
                    })
                    .unwrap();
            }
            _ => {}
        }
    }
    writer.finish().unwrap();
}

/// `v` of a `/slave/control` message one unit in the last place up.
pub fn nudge_v(data: &mut Vec<u8>) {
    let mut value: serde_json::Value = serde_json::from_slice(data).unwrap();
    let v = value["v"].as_f64().unwrap();
    value["v"] = serde_json::json!(f64::from_bits(v.to_bits() + 1));
    *data = serde_json::to_vec(&value).unwrap();
}

/// An edit for [`rewrite`]: the slave's control of tick `at` one unit in
/// the last place off, in either format (v1's `/slave/control`, v2's
/// `/slave/tick`).
pub fn nudge_control_at(at: usize) -> impl FnMut(&str, usize, &mut Vec<u8>) {
    move |topic, index, data| match topic {
        "/slave/control" if index == at => nudge_v(data),
        "/slave/tick" if index == at => nudge_v2_control(data),
        _ => {}
    }
}

/// A `tandem.SlaveTick`'s first control value one ulp up: its `control`
/// is field 7, a nested message whose first value is field 1, a double.
pub fn nudge_v2_control(data: &mut [u8]) {
    use prost::encoding::{self, DecodeContext, WireType};
    let at = |rest: &[u8]| data.len() - rest.len();
    let mut buf: &[u8] = data;
    let start = loop {
        let (tag, wire) = encoding::decode_key(&mut buf).expect("a protobuf message");
        if tag == 7 && wire == WireType::LengthDelimited {
            encoding::decode_varint(&mut buf).unwrap();
            let (first, wire) = encoding::decode_key(&mut buf).unwrap();
            assert_eq!(
                (first, wire),
                (1, WireType::SixtyFourBit),
                "control's first value"
            );
            break at(buf);
        }
        encoding::skip_field(wire, tag, &mut buf, DecodeContext::default()).unwrap();
    };
    let v = f64::from_le_bytes(data[start..start + 8].try_into().unwrap());
    data[start..start + 8].copy_from_slice(&f64::from_bits(v.to_bits() ^ 1).to_le_bytes());
}

/// A lockstep run of `seconds` with the paper's K, recorded in a new part
/// every `split_seconds` (the recorder's default when None).
pub fn recorded_with(
    scratch: &tandem_testkit::Scratch,
    seconds: f64,
    split_seconds: Option<f64>,
) -> std::path::PathBuf {
    recorded_as(scratch, "run.mcap", seconds, split_seconds, None)
}

/// [`recorded_with`] into `name`, in the recorder's `--format` if given.
pub fn recorded_as(
    scratch: &tandem_testkit::Scratch,
    name: &str,
    seconds: f64,
    split_seconds: Option<f64>,
    format: Option<&str>,
) -> std::path::PathBuf {
    use tandem_testkit::{Launch, Master, Recorder, Slave, exclusive};
    let limit = std::time::Duration::from_secs(120);
    let _machine = exclusive();
    let file = scratch.path(name);
    let mut recorder = Recorder {
        preset: Some("paper".into()),
        split_seconds,
        format: format.map(String::from),
        ..Recorder::new(&scratch.id, file.clone())
    }
    .spawn();
    let mut slave = Slave {
        duration: Some(seconds),
        ..Slave::paper(&scratch.id)
    }
    .spawn();
    let mut master = Master {
        duration: Some(seconds),
        wait_subscribers: Some(2),
        lockstep: true,
        ..Master::new(&scratch.id)
    }
    .spawn();
    assert!(master.wait(limit).success());
    assert!(slave.wait(limit).success());
    assert!(recorder.wait(limit).success());
    file
}

/// The parts of `first` that exist, in order.
pub fn parts_of(first: &Path) -> Vec<std::path::PathBuf> {
    (1..)
        .map(|index| tandem_recorder::sink::part_path(first, index))
        .take_while(|part| part.exists())
        .collect()
}
