//! Recorder ingest: master + slave samples into MCAP with zstd chunks, the
//! recorder's whole per-sample work but the shared-memory receive.
//! Target: ≥ 200k samples/s.
//!
//! Side by side, the same messages through the `foxglove` crate's own MCAP
//! writer (a sink on a context, as its live server is) with the same write
//! options: the figures behind keeping our writer or moving to the SDK's.
//!
//! Then the compression choices a user would weigh (zstd levels, lz4,
//! none), each writing the same 20 000 ticks flushed every 100 ms of a 1 kHz
//! and of a 10 kHz run (every 100 and every 1000 ticks): process CPU per
//! tick (the median of 5 passes) and bytes per tick, printed as a table;
//! beside them zstd's own one-shot cost for the same chunks, the floor
//! under the writer's compression fed field by field.

#[path = "paper_run.rs"]
mod paper_run;

use criterion::{Criterion, Throughput, criterion_group, criterion_main};
use foxglove::{ChannelBuilder, Context, McapWriter, PartialMetadata, RawChannel, Schema};
use serde::Serialize;
use std::collections::BTreeMap;
use std::sync::Arc;
use tandem::run_config::RunConfig;
use tandem_format::model_channels::ModelChannels;
use tandem_format::schema::{self, LoopTiming};
use tandem_format::tick_channels::TickChannels;
use tandem_format::tick_format::TickFormat;
use tandem_recorder::sink::{CHUNK_BYTES, Compression, McapSink};
use tandem_runtime::wire::{MasterSample, SlaveSample};

const SAMPLES: u64 = 20_000;
/// [`Compression::RECORDER`]'s level.
const RECORDER_ZSTD_LEVEL: i32 = 1;

/// The paper's run as a recording meets it (`paper_run.rs`).
fn samples(ticks: u64) -> Vec<(MasterSample, SlaveSample)> {
    paper_run::samples(&RunConfig::paper())
        .take(ticks as usize)
        .collect()
}

/// A recording's per-tick channels in `format`, the paper's run's.
fn tick_channels(format: TickFormat) -> TickChannels {
    TickChannels::of(format, RunConfig::paper().model()).unwrap()
}

fn ingest(c: &mut Criterion) {
    let dir = std::env::temp_dir().join(format!("tandem-bench-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("ingest.mcap");
    let data = samples(SAMPLES);
    let mut group = c.benchmark_group("recorder");
    group.sample_size(10);
    // Each tick is two samples (master and slave).
    group.throughput(Throughput::Elements(2 * SAMPLES));
    group.bench_function("ingest_20k_ticks_zstd", |b| {
        b.iter(|| {
            let v1 = tick_channels(TickFormat::V1Json);
            write_pass(&path, &data, Compression::RECORDER, v1, 100)
        })
    });
    let size = std::fs::metadata(&path).map(|m| m.len()).unwrap_or(0);
    let v2_path = dir.join("ingest-v2.mcap");
    group.bench_function("ingest_20k_ticks_zstd_v2", |b| {
        b.iter(|| {
            let v2 = tick_channels(TickFormat::V2Protobuf);
            write_pass(&v2_path, &data, Compression::RECORDER, v2, 100)
        })
    });
    let v2_size = std::fs::metadata(&v2_path).map(|m| m.len()).unwrap_or(0);
    let sdk_path = dir.join("ingest-sdk.mcap");
    group.bench_function("ingest_20k_ticks_zstd_foxglove_sdk", |b| {
        b.iter(|| sdk_write(&sdk_path, &data, 100))
    });
    group.finish();
    let sdk_size = std::fs::metadata(&sdk_path).map(|m| m.len()).unwrap_or(0);
    println!(
        "file for {SAMPLES} ticks: ours {size} bytes (v1), {v2_size} bytes (v2), \
         foxglove SDK {sdk_size} bytes (v1)"
    );
    std::fs::remove_dir_all(&dir).unwrap();
}

/// The recorder's write options (zstd level 1, its chunk size, no threads).
fn write_options() -> mcap::WriteOptions {
    mcap::WriteOptions::new()
        .compression(Some(mcap::Compression::Zstd))
        .chunk_size(Some(CHUNK_BYTES))
        .compression_level(1)
        .compression_threads(0)
}

/// `data` through the `foxglove` SDK's MCAP writer with our write options,
/// the same five messages a tick, flushed every `flush_every` ticks.
fn sdk_write(path: &std::path::Path, data: &[(MasterSample, SlaveSample)], flush_every: u64) {
    let _ = std::fs::remove_file(path);
    let context = Context::new();
    let channels = sdk_channels(&context);
    let paper = ModelChannels::family();
    let writer = McapWriter::with_options(write_options())
        .context(&context)
        .create_new_buffered_file(path)
        .unwrap();
    let mut buffer = Vec::with_capacity(512);
    for (k, (m, s)) in data.iter().enumerate() {
        let slave = paper.slave(s);
        let log = |topic: &str, message: &dyn erased::Json, buffer: &mut Vec<u8>| {
            buffer.clear();
            message.write(buffer);
            channels[topic].log_with_meta(buffer, PartialMetadata::with_log_time(m.publish_ns));
        };
        log(schema::MASTER_STATE, &paper.master(m), &mut buffer);
        log(schema::SLAVE_STATE, &slave.state(), &mut buffer);
        log(schema::SYNC_ERROR, &slave.error(), &mut buffer);
        log(schema::SLAVE_CONTROL, &slave.control(), &mut buffer);
        log(schema::LOOP_TIMING, &LoopTiming::of(s), &mut buffer);
        if k as u64 % flush_every == flush_every - 1 {
            writer.flush().unwrap();
        }
    }
    writer.close().unwrap();
}

/// As [`write_pass`], through the SDK's writer: its process CPU (ns) and
/// the file's bytes.
fn sdk_pass(
    path: &std::path::Path,
    data: &[(MasterSample, SlaveSample)],
    flush_every: u64,
) -> (u64, u64) {
    let cpu = tandem_runtime::clock::process_cpu_ns();
    sdk_write(path, data, flush_every);
    let spent = tandem_runtime::clock::process_cpu_ns() - cpu;
    (spent, std::fs::metadata(path).unwrap().len())
}

fn sdk_channels(context: &Arc<Context>) -> BTreeMap<&'static str, Arc<RawChannel>> {
    (ModelChannels::family().channels().into_iter())
        .map(|(topic, name, json)| {
            let channel = ChannelBuilder::new(topic)
                .schema(Schema::new(
                    name,
                    "jsonschema",
                    serde_json::to_vec(&json).unwrap(),
                ))
                .message_encoding("json")
                .context(context)
                .build_raw()
                .unwrap();
            (topic, channel)
        })
        .collect()
}

/// JSON of any message into a buffer, through one function pointer type.
mod erased {
    pub trait Json {
        fn write(&self, buffer: &mut Vec<u8>);
    }
    impl<T: super::Serialize> Json for T {
        fn write(&self, buffer: &mut Vec<u8>) {
            serde_json::to_writer(buffer, self).unwrap();
        }
    }
}

/// Ticks between flushes: 100 ms at 1 and at 10 kHz.
const FLUSH_EVERY: [(u64, &str); 2] = [(100, "1 kHz"), (1000, "10 kHz")];

/// One pass of `data` through a sink of `compression`, flushed every
/// `flush_every` ticks: its process CPU (ns) and the file's bytes.
fn write_pass(
    path: &std::path::Path,
    data: &[(MasterSample, SlaveSample)],
    compression: Compression,
    ticks: TickChannels,
    flush_every: u64,
) -> (u64, u64) {
    let cpu = tandem_runtime::clock::process_cpu_ns();
    let mut sink = McapSink::create_of(path, compression, ticks).unwrap();
    for (k, (m, s)) in data.iter().enumerate() {
        sink.master(m).unwrap();
        sink.slave(s).unwrap();
        if k as u64 % flush_every == flush_every - 1 {
            sink.flush().unwrap();
        }
    }
    sink.finish().unwrap();
    let spent = tandem_runtime::clock::process_cpu_ns() - cpu;
    (spent, std::fs::metadata(path).unwrap().len())
}

/// The five messages of each tick of `data` encoded as the sink encodes
/// them, into one buffer and no further: the encoding's process CPU (ns).
fn encode_pass(data: &[(MasterSample, SlaveSample)]) -> u64 {
    let cpu = tandem_runtime::clock::process_cpu_ns();
    let mut buffer = Vec::with_capacity(512);
    let mut bytes = 0;
    let paper = ModelChannels::family();
    for (m, s) in data {
        let slave = paper.slave(s);
        let messages: [&dyn erased::Json; 5] = [
            &paper.master(m),
            &slave.state(),
            &slave.error(),
            &slave.control(),
            &LoopTiming::of(s),
        ];
        for message in messages {
            buffer.clear();
            message.write(&mut buffer);
            bytes += buffer.len();
        }
    }
    std::hint::black_box(bytes);
    tandem_runtime::clock::process_cpu_ns() - cpu
}

/// The chunks of an uncompressed recording, each compressed by zstd level 1
/// in one call (a reused context): zstd's own cost for these bytes, against
/// the writer's stream fed field by field. Its process CPU (ns) and bytes.
fn one_shot_zstd_pass(uncompressed: &std::path::Path) -> (u64, u64) {
    let file = std::fs::read(uncompressed).unwrap();
    let chunks: Vec<Vec<u8>> = mcap::read::LinearReader::new(&file)
        .unwrap()
        .filter_map(|record| match record.unwrap() {
            mcap::records::Record::Chunk { data, .. } => Some(data.into_owned()),
            _ => None,
        })
        .collect();
    let cpu = tandem_runtime::clock::process_cpu_ns();
    let mut compressor = zstd::bulk::Compressor::new(RECORDER_ZSTD_LEVEL).unwrap();
    let mut out = Vec::with_capacity(2 << 20);
    let mut bytes = 0;
    for chunk in &chunks {
        out.clear();
        compressor
            .compress_to_buffer(chunk.as_slice(), &mut out)
            .unwrap();
        bytes += out.len() as u64;
    }
    (tandem_runtime::clock::process_cpu_ns() - cpu, bytes)
}

/// The median of `passes` runs of `pass`.
fn median<T: Ord + Copy>(passes: usize, mut pass: impl FnMut() -> T) -> T {
    let mut runs: Vec<T> = (0..passes).map(|_| pass()).collect();
    runs.sort();
    runs[passes / 2]
}

/// Where a 10 kHz tick's writing time goes, from the rows of the table:
/// encoding, the MCAP writer without compression, and zstd level 1 on top,
/// of which zstd itself (one call a chunk) and the rest the writer's
/// stream of small writes (seven a message) costs.
fn print_where_the_time_goes(encode_us: f64, none_us: f64, zstd_us: f64, one_shot_us: f64) {
    let streamed = zstd_us - none_us;
    println!(
        "where a tick's time goes at 10 kHz (zstd 1): JSON encoding {encode_us:.2} µs, \
         the MCAP writer without compression {:.2} µs, zstd {streamed:.2} µs \
         (zstd's own work {one_shot_us:.2} µs, feeding it field by field {:.2} µs): \
         {zstd_us:.2} µs in all, against the 5 µs a tick that 5 % of a CPU at 10 kHz allows \
         (before the receive and the drain loop)",
        none_us - encode_us,
        streamed - one_shot_us,
    );
}

/// The formats and compression choices side by side: CPU and bytes per
/// tick. Under `cargo test` (no `--bench`) one short pass of each, so the
/// path cannot rot unseen; its figures then mean nothing.
fn compression_choices(_: &mut Criterion) {
    let benched = std::env::args().any(|a| a == "--bench");
    let (ticks, passes) = if benched { (SAMPLES, 5) } else { (1_000, 1) };
    let dir = std::env::temp_dir().join(format!("tandem-bench-z-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("choice.mcap");
    let data = samples(ticks);
    let choices = [
        ("zstd 1 (the recorder's)", Compression::RECORDER),
        ("zstd 3", Compression::Zstd { level: 3 }),
        ("zstd 9", Compression::Zstd { level: 9 }),
        ("lz4", Compression::Lz4),
        ("none", Compression::None),
    ];
    println!(
        "\nformats and compression, the paper's run, {ticks} ticks, median of {passes} passes:"
    );
    println!(
        "{:<4} {:<26} {:>7} {:>16} {:>15} {:>12}",
        "fmt", "chunks", "rate", "CPU µs per tick", "bytes per tick", "GB per hour"
    );
    let per_tick_us = |ns: u64| ns as f64 / ticks as f64 / 1e3;
    let mut figures = BTreeMap::new();
    for format in [TickFormat::V1Json, TickFormat::V2Protobuf] {
        for (name, compression) in choices {
            for (flush_every, rate) in FLUSH_EVERY {
                let (cpu, bytes) = median(passes, || {
                    write_pass(
                        &path,
                        &data,
                        compression,
                        tick_channels(format),
                        flush_every,
                    )
                });
                let per_tick = bytes as f64 / ticks as f64;
                let ticks_per_hour = 3600.0 * if flush_every == 100 { 1e3 } else { 1e4 };
                println!(
                    "{:<4} {name:<26} {rate:>7} {:>16.2} {per_tick:>15.1} {:>12.2}",
                    format_name(format),
                    per_tick_us(cpu),
                    per_tick * ticks_per_hour / 1e9
                );
                figures.insert(
                    (format_name(format), name, rate),
                    (per_tick_us(cpu), per_tick),
                );
            }
        }
    }
    print_v2_against_v1(&figures);
    let mut sdk_at_10_khz = 0.0;
    for (flush_every, rate) in FLUSH_EVERY {
        let (cpu, bytes) = median(passes, || sdk_pass(&path, &data, flush_every));
        println!(
            "{:<4} {:<26} {rate:>7} {:>16.2} {:>15.1} {:>12}",
            "v1",
            "foxglove SDK, zstd 1",
            per_tick_us(cpu),
            bytes as f64 / ticks as f64,
            "-"
        );
        sdk_at_10_khz = per_tick_us(cpu);
    }
    let v1 = tick_channels(TickFormat::V1Json);
    write_pass(&path, &data, Compression::None, v1, 1000);
    let (one_shot_ns, one_shot_bytes) = median(passes, || one_shot_zstd_pass(&path));
    let one_shot = per_tick_us(one_shot_ns);
    println!(
        "{:<4} {:<26} {:>7} {one_shot:>16.2} {:>15.1} {:>12}",
        "v1",
        "zstd 1 alone, a call a chunk",
        "10 kHz",
        one_shot_bytes as f64 / ticks as f64,
        "-"
    );
    let encode = per_tick_us(median(passes, || encode_pass(&data)));
    println!(
        "{:<4} {:<26} {:>7} {encode:>16.2} {:>15} {:>12}",
        "v1", "JSON encoding alone", "-", "-", "-"
    );
    let ours = figures[&("v1", "zstd 1 (the recorder's)", "10 kHz")].0;
    println!(
        "ours / the foxglove SDK's writer (its floor), v1's CPU per tick at 10 kHz: {:.2}x",
        ours / sdk_at_10_khz
    );
    let none = figures[&("v1", "none", "10 kHz")].0;
    print_where_the_time_goes(encode, none, ours, one_shot);
    std::fs::remove_dir_all(&dir).unwrap();
}

fn format_name(format: TickFormat) -> &'static str {
    match format {
        TickFormat::V1Json => "v1",
        TickFormat::V2Protobuf => "v2",
    }
}

/// Figures by (format, compression, rate): CPU µs and bytes a tick.
type Figures = BTreeMap<(&'static str, &'static str, &'static str), (f64, f64)>;

/// v2 over v1 with the recorder's compression at each rate: the issue's
/// bytes target is 60 %.
fn print_v2_against_v1(figures: &Figures) {
    for (_, rate) in FLUSH_EVERY {
        let of = |format| figures[&(format, "zstd 1 (the recorder's)", rate)];
        let ((v1_cpu, v1_bytes), (v2_cpu, v2_bytes)) = (of("v1"), of("v2"));
        println!(
            "v2 / v1 at {rate} (zstd 1): bytes {:.1} % ({v2_bytes:.1} / {v1_bytes:.1}), \
             CPU {:.1} % ({v2_cpu:.2} / {v1_cpu:.2} µs a tick)",
            100.0 * v2_bytes / v1_bytes,
            100.0 * v2_cpu / v1_cpu
        );
    }
}

criterion_group!(benches, ingest, compression_choices);
criterion_main!(benches);
