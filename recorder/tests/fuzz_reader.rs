//! Property test: the MCAP reader of `report` never panics on a damaged
//! file; it reads what is intact or says why it cannot.

use proptest::prelude::*;
use std::collections::BTreeMap;
use std::path::Path;
use std::sync::OnceLock;
use tandem_format::metadata;
use tandem_format::read::Recording;
use tandem_format::tick_channels::TickChannels;
use tandem_format::tick_format::{self, TickFormat};
use tandem_recorder::sink::{Compression, McapSink};
use tandem_runtime::wire::{MasterSample, ModelTag, SlaveSample, padded};

/// Both formats a recording can be in.
const FORMATS: [TickFormat; 2] = [TickFormat::V1Json, TickFormat::V2Protobuf];

/// A small but complete recording in `format`, made once.
fn valid_file(format: TickFormat) -> &'static [u8] {
    static BYTES: [OnceLock<Vec<u8>>; 2] = [OnceLock::new(), OnceLock::new()];
    BYTES[format as usize].get_or_init(|| {
        let name = format!("tandem-fuzz-{}-{}.mcap", std::process::id(), format.entry());
        let path = std::env::temp_dir().join(name);
        let paper = tandem::pwa::PwaModel::of_config(&tandem::Config::default());
        let ticks = TickChannels::of(format, &paper).unwrap();
        let mut sink = McapSink::create_of(&path, Compression::RECORDER, ticks).unwrap();
        let entry = (tick_format::ENTRY.to_string(), format.entry().to_string());
        sink.metadata(metadata::RUN, BTreeMap::from([entry]))
            .unwrap();
        for k in 0..300u64 {
            let t = k as f64 * 1e-3;
            let model = ModelTag::of_config(&tandem::Config::default());
            let master = MasterSample {
                model,
                seq: k,
                t,
                state: padded(&[t, 0.1, 0.2, 0.3]),
                input: padded(&[t.sin()]),
                mode: 1,
                ..Default::default()
            };
            let slave = SlaveSample {
                seq: k,
                master_seq: k,
                t,
                model,
                error: padded(&[1e-3, 0.0, 0.0, 0.0]),
                ..Default::default()
            };
            sink.master(&master).unwrap();
            sink.slave(&slave).unwrap();
            if k % 50 == 0 {
                sink.flush().unwrap();
            }
        }
        sink.event(2, "done".into(), 1).unwrap();
        sink.finish().unwrap();
        let bytes = std::fs::read(&path).unwrap();
        std::fs::remove_file(&path).unwrap();
        bytes
    })
}

#[test]
fn the_valid_file_reads_whole() {
    for format in FORMATS {
        let run = Recording::parse(valid_file(format), Path::new("valid.mcap")).unwrap();
        assert_eq!(run.master.len(), 300, "{format}");
        assert_eq!(run.error.len(), 300, "{format}");
        assert!(run.damage.is_none());
        let header =
            tandem_format::read::header_bytes(valid_file(format), Path::new("valid.mcap")).unwrap();
        assert!(header.damage.is_none(), "{:?}", header.damage);
    }
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 400, ..ProptestConfig::default() })]

    #[test]
    fn a_truncated_file_reads_its_intact_part(cut in 0usize..60_000, v2 in any::<bool>()) {
        let bytes = valid_file(FORMATS[v2 as usize]);
        let cut = cut.min(bytes.len());
        match Recording::parse(&bytes[..cut], Path::new("cut.mcap")) {
            Ok(run) => {
                for (k, m) in run.master.iter().enumerate() {
                    prop_assert_eq!(m.seq, k as u64);
                }
                if cut < bytes.len() {
                    prop_assert!(!run.complete());
                }
            }
            Err(e) => prop_assert!(e.to_string().contains("cut.mcap")),
        }
        let header = tandem_format::read::header_bytes(&bytes[..cut], Path::new("cut.mcap"));
        if let Ok(header) = header {
            prop_assert_eq!(header.damage.is_none(), cut == bytes.len());
        }
    }

    #[test]
    fn a_corrupted_file_never_panics(
        edits in proptest::collection::vec((0usize..60_000, any::<u8>()), 1..8),
        v2 in any::<bool>(),
    ) {
        let mut bytes = valid_file(FORMATS[v2 as usize]).to_vec();
        for (at, byte) in edits {
            let len = bytes.len();
            bytes[at % len] = byte;
        }
        if let Err(e) = Recording::parse(&bytes, Path::new("bad.mcap")) {
            prop_assert!(e.to_string().contains("bad.mcap"));
        }
        if let Err(e) = tandem_format::read::header_bytes(&bytes, Path::new("bad.mcap")) {
            prop_assert!(e.to_string().contains("bad.mcap"));
        }
    }
}
