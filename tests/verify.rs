//! `tandem-recorder verify` end to end: a recorded run rebuilt from the
//! file alone and replayed bit for bit; a file rewritten with one value one
//! unit in the last place off (every CRC valid, written with the MCAP
//! library) fails at that tick; a file without what a replay needs is exit 2.

mod common;

use common::recorded::verify;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::Duration;
use tandem_testkit::{Launch, Master, Recorder, Scratch, Slave, exclusive};

const LIMIT: Duration = Duration::from_secs(120);

/// A lockstep run of `seconds` with the paper's K, recorded.
fn recorded(scratch: &Scratch, seconds: f64) -> PathBuf {
    let _machine = exclusive();
    let file = scratch.path("run.mcap");
    let mut recorder = Recorder {
        preset: Some("paper".into()),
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
    assert!(master.wait(LIMIT).success());
    assert!(slave.wait(LIMIT).success());
    assert!(recorder.wait(LIMIT).success());
    file
}

/// `source` copied to `target` through the MCAP library: each message's
/// data through `edit` (topic, its index on the topic), the attachments
/// `keep` lets through, every metadata record.
fn rewrite(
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
fn nudge_v(data: &mut Vec<u8>) {
    let mut value: serde_json::Value = serde_json::from_slice(data).unwrap();
    let v = value["v"].as_f64().unwrap();
    value["v"] = serde_json::json!(f64::from_bits(v.to_bits() + 1));
    *data = serde_json::to_vec(&value).unwrap();
}

#[test]
fn a_recording_verifies_and_one_ulp_changed_is_found_at_its_tick() {
    let scratch = Scratch::new("verify-ulp");
    let file = recorded(&scratch, 5.0);
    let (out, json) = verify(&file);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let verdict = &json["verdicts"][0];
    assert_eq!(verdict["replay"]["compared"], 5001);
    assert_eq!(verdict["replay"]["identical"], 5001);
    assert_eq!(verdict["timing"]["inside"], true);
    assert_eq!(verdict["timing"]["max_held"], 195);

    let nudged = scratch.path("nudged.mcap");
    let at = 1234;
    rewrite(
        &file,
        &nudged,
        |topic, index, data| {
            if topic == "/slave/control" && index == at {
                nudge_v(data);
            }
        },
        |_| true,
    );
    let untouched = scratch.path("untouched.mcap");
    rewrite(&file, &untouched, |_, _, _| {}, |_| true);
    assert!(
        verify(&untouched).0.status.success(),
        "a plain rewrite verifies"
    );
    let (out, json) = verify(&nudged);
    assert_eq!(
        out.status.code(),
        Some(1),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let divergence = &json["verdicts"][0]["replay"]["first_divergence"];
    assert_eq!(divergence["tick"], at as u64);
    assert_eq!(divergence["topic"], "/slave/control");
    assert_eq!(divergence["field"], "v");
    assert_eq!(json["verdicts"][0]["replay"]["identical"], 5000);
    let text = Command::new(tandem_testkit::binaries::path("tandem-recorder"))
        .arg("verify")
        .arg(&nudged)
        .output()
        .unwrap();
    let stdout = String::from_utf8_lossy(&text.stdout);
    assert!(
        stdout.contains("first divergence: tick 1234, /slave/control v"),
        "{stdout}"
    );
}

#[test]
fn a_recording_without_what_a_replay_needs_is_refused_naming_it() {
    let scratch = Scratch::new("verify-needs");
    let file = recorded(&scratch, 1.0);
    for (missing, needle) in [
        ("config.toml", "has no config.toml attachment"),
        ("gains.toml", "has no gains.toml attachment"),
    ] {
        let cut = scratch.path(&format!("no-{missing}.mcap"));
        rewrite(&file, &cut, |_, _, _| {}, |name| name != missing);
        let (out, _) = verify(&cut);
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(2), "{stderr}");
        assert!(
            stderr.contains(needle) && stderr.contains(&*cut.to_string_lossy()),
            "{stderr}"
        );
    }
    let not_mcap = scratch.path("text.mcap");
    std::fs::write(&not_mcap, "hello").unwrap();
    assert_eq!(verify(&not_mcap).0.status.code(), Some(2));
}
