//! Reads a recorded run back. A file cut short by SIGKILL has no summary and
//! may end inside a chunk: everything before the damage is still read, and
//! the damage is reported, never hidden.

use crate::schema::*;
use mcap::read::Options;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

#[derive(Debug, thiserror::Error)]
pub enum ReadError {
    #[error("cannot read {path}: {source}")]
    Io {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    #[error("{path} is not an MCAP file: {reason}")]
    NotMcap { path: PathBuf, reason: String },
    #[error("{path}: message {index} on {topic} does not decode: {reason}")]
    BadMessage {
        path: PathBuf,
        index: usize,
        topic: String,
        reason: String,
    },
}

/// One recorded run.
#[derive(Debug, Default, Clone)]
pub struct Recording {
    pub path: PathBuf,
    pub label: String,
    pub master: Vec<MasterState>,
    pub slave: Vec<SlaveState>,
    pub error: Vec<SyncError>,
    pub control: Vec<SlaveControl>,
    pub timing: Vec<LoopTiming>,
    pub stats: Vec<LoopStatsMessage>,
    pub events: Vec<Log>,
    /// (topic, raw JSON) of every message in file order, for schema checks.
    pub raw: Vec<(String, Vec<u8>)>,
    pub metadata: BTreeMap<String, BTreeMap<String, String>>,
    /// Publish time (Unix ns) of the last message read.
    pub last_publish_ns: u64,
    /// Why reading stopped early, if it did (a file cut short).
    pub damage: Option<String>,
}

impl Recording {
    pub fn load(path: &Path) -> Result<Self, ReadError> {
        let bytes = std::fs::read(path).map_err(|source| ReadError::Io {
            path: path.to_path_buf(),
            source,
        })?;
        Self::parse(&bytes, path)
    }

    pub fn parse(bytes: &[u8], path: &Path) -> Result<Self, ReadError> {
        if bytes.len() < 8 || &bytes[..8] != mcap::MAGIC {
            return Err(ReadError::NotMcap {
                path: path.to_path_buf(),
                reason: "missing the MCAP magic bytes".into(),
            });
        }
        let mut run = Recording {
            path: path.to_path_buf(),
            label: path
                .file_stem()
                .map(|s| s.to_string_lossy().into_owned())
                .unwrap_or_else(|| "run".into()),
            ..Default::default()
        };
        let not_mcap = |e: mcap::McapError| ReadError::NotMcap {
            path: path.to_path_buf(),
            reason: e.to_string(),
        };
        let options = Options::IgnoreEndMagic.into();
        for record in
            mcap::read::LinearReader::new_with_options(bytes, options).map_err(not_mcap)?
        {
            match record {
                Ok(mcap::records::Record::Metadata(m)) => {
                    run.metadata.insert(m.name, m.metadata);
                }
                Ok(_) => {}
                Err(e) => {
                    run.damage = Some(e.to_string());
                    break;
                }
            }
        }
        let stream = mcap::MessageStream::new_with_options(bytes, options).map_err(not_mcap)?;
        for message in stream {
            let message = match message {
                Ok(m) => m,
                Err(e) => {
                    run.damage.get_or_insert_with(|| e.to_string());
                    break;
                }
            };
            let topic = message.channel.topic.clone();
            let index = run.raw.len();
            let bad = |e: serde_json::Error| ReadError::BadMessage {
                path: path.to_path_buf(),
                index,
                topic: topic.clone(),
                reason: e.to_string(),
            };
            let data = &message.data;
            match topic.as_str() {
                MASTER_STATE => run.master.push(serde_json::from_slice(data).map_err(bad)?),
                SLAVE_STATE => run.slave.push(serde_json::from_slice(data).map_err(bad)?),
                SYNC_ERROR => run.error.push(serde_json::from_slice(data).map_err(bad)?),
                SLAVE_CONTROL => run.control.push(serde_json::from_slice(data).map_err(bad)?),
                LOOP_TIMING => run.timing.push(serde_json::from_slice(data).map_err(bad)?),
                LOOP_STATS => run.stats.push(serde_json::from_slice(data).map_err(bad)?),
                EVENTS => run.events.push(serde_json::from_slice(data).map_err(bad)?),
                _ => {}
            }
            run.last_publish_ns = run.last_publish_ns.max(message.publish_time);
            run.raw.push((topic, data.to_vec()));
        }
        Ok(run)
    }

    /// Whether the file ended with its summary (a clean finish).
    pub fn complete(&self) -> bool {
        self.damage.is_none() && self.metadata.contains_key("tandem.recorder")
    }
}
