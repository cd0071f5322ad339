//! Recorder ingest: master + slave samples into MCAP with zstd chunks, the
//! recorder's whole per-sample work but the shared-memory receive.
//! Target: ≥ 200k samples/s.

use criterion::{Criterion, Throughput, criterion_group, criterion_main};
use tandem_recorder::sink::McapSink;
use tandem_runtime::wire::{MasterSample, SlaveSample};

const SAMPLES: u64 = 20_000;

fn samples(k: u64) -> (MasterSample, SlaveSample) {
    let t = k as f64 * 1e-3;
    let master = MasterSample {
        seq: k,
        t,
        publish_ns: 1_000_000 * k,
        scenario: 7,
        stream: 1,
        state: [1.0 + t, (t * 3.0).sin(), 0.01 + t * 0.5, (t * 2.0).cos()],
        input: 1.5 * (1.5 * t).sin(),
        mode: 1 + (k % 2) as u32,
        flags: 0,
    };
    let slave = SlaveSample {
        seq: k,
        master_seq: k,
        t,
        master_publish_ns: 1_000_000 * k,
        receive_ns: 1_000_000 * k + 5_000,
        publish_ns: 1_000_000 * k + 9_000,
        state: [0.5 * t, t.sin(), t.cos(), 0.3],
        input: 12.0 * t.sin(),
        error: [1e-3 * t, 2e-3, -3e-3 * t, 4e-4],
        mode: 1,
        flags: 0,
    };
    (master, slave)
}

fn ingest(c: &mut Criterion) {
    let dir = std::env::temp_dir().join(format!("tandem-bench-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("ingest.mcap");
    let data: Vec<_> = (0..SAMPLES).map(samples).collect();
    let mut group = c.benchmark_group("recorder");
    group.sample_size(10);
    // Each tick is two samples (master and slave).
    group.throughput(Throughput::Elements(2 * SAMPLES));
    group.bench_function("ingest_20k_ticks_zstd", |b| {
        b.iter(|| {
            let mut sink = McapSink::create(&path).unwrap();
            for (k, (m, s)) in data.iter().enumerate() {
                sink.master(m).unwrap();
                sink.slave(s).unwrap();
                if k % 100 == 99 {
                    sink.flush().unwrap();
                }
            }
            sink.finish().unwrap();
        })
    });
    group.finish();
    let size = std::fs::metadata(&path).map(|m| m.len()).unwrap_or(0);
    println!("file for {SAMPLES} ticks: {size} bytes");
    std::fs::remove_dir_all(&dir).unwrap();
}

criterion_group!(benches, ingest);
criterion_main!(benches);
