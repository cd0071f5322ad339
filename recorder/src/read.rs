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
    pub master_stats: Vec<MasterStats>,
    pub slave_stats: Vec<SlaveStats>,
    pub bridge_stats: Vec<BridgeStats>,
    pub events: Vec<Log>,
    /// Every message in file order, for schema and time checks: only
    /// [`Recording::load_with_raw`] keeps them (they are most of a
    /// recording's memory: about 1 KB per tick).
    pub raw: Vec<RawMessage>,
    /// Messages read.
    pub messages: usize,
    pub metadata: BTreeMap<String, BTreeMap<String, String>>,
    /// Attachments by name (`config.toml`, `gains.toml`).
    pub attachments: BTreeMap<String, Vec<u8>>,
    /// Publish time (Unix ns) of the last message read.
    pub last_publish_ns: u64,
    /// Why reading stopped early, if it did (a file cut short).
    pub damage: Option<String>,
}

/// One message as stored: its topic, JSON and the two MCAP times.
#[derive(Debug, Clone)]
pub struct RawMessage {
    pub topic: String,
    pub data: Vec<u8>,
    pub log_time: u64,
    pub publish_time: u64,
}

impl Recording {
    pub fn load(path: &Path) -> Result<Self, ReadError> {
        Self::load_keeping(path, false)
    }

    /// As [`Recording::load`], with every message's JSON in `raw`.
    pub fn load_with_raw(path: &Path) -> Result<Self, ReadError> {
        Self::load_keeping(path, true)
    }

    fn load_keeping(path: &Path, keep_raw: bool) -> Result<Self, ReadError> {
        let bytes = tandem::input::read_regular(path, None).map_err(|source| ReadError::Io {
            path: path.to_path_buf(),
            source,
        })?;
        Self::parse_keeping(&bytes, path, keep_raw)
    }

    pub fn parse(bytes: &[u8], path: &Path) -> Result<Self, ReadError> {
        Self::parse_keeping(bytes, path, false)
    }

    fn parse_keeping(bytes: &[u8], path: &Path, keep_raw: bool) -> Result<Self, ReadError> {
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
        // The mcap crate trusts record lengths inside chunks, so a damaged chunk
        // could ask for any allocation: only the prefix of verified chunks is parsed.
        let (intact, damage) = verified_prefix(bytes);
        run.damage = damage;
        let bytes = &bytes[..intact];
        let not_mcap = |e: mcap::McapError| ReadError::NotMcap {
            path: path.to_path_buf(),
            reason: e.to_string(),
        };
        // Chunk CRCs are checked before a chunk is parsed: a damaged chunk is
        // reported, never decoded (a corrupt length could ask for any allocation).
        let options = Options::IgnoreEndMagic | Options::ValidateChunkCrcs;
        for record in
            mcap::read::LinearReader::new_with_options(bytes, options).map_err(not_mcap)?
        {
            match record {
                Ok(mcap::records::Record::Metadata(m)) => {
                    run.metadata.insert(m.name, m.metadata);
                }
                Ok(mcap::records::Record::Attachment { header, data, .. }) => {
                    run.attachments.insert(header.name, data.into_owned());
                }
                Ok(_) => {}
                Err(e) => {
                    run.damage.get_or_insert_with(|| e.to_string());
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
            run.take(&message, keep_raw)?;
        }
        Ok(run)
    }

    /// One message into its topic's list, and into `raw`.
    fn take(&mut self, message: &mcap::Message, keep_raw: bool) -> Result<(), ReadError> {
        let topic = &message.channel.topic;
        let index = self.messages;
        self.messages += 1;
        let bad = |e: serde_json::Error| ReadError::BadMessage {
            path: self.path.clone(),
            index,
            topic: topic.clone(),
            reason: e.to_string(),
        };
        let data = &message.data;
        match topic.as_str() {
            MASTER_STATE => self.master.push(serde_json::from_slice(data).map_err(bad)?),
            SLAVE_STATE => self.slave.push(serde_json::from_slice(data).map_err(bad)?),
            SYNC_ERROR => self.error.push(serde_json::from_slice(data).map_err(bad)?),
            SLAVE_CONTROL => self
                .control
                .push(serde_json::from_slice(data).map_err(bad)?),
            LOOP_TIMING => self.timing.push(serde_json::from_slice(data).map_err(bad)?),
            MASTER_STATS => self
                .master_stats
                .push(serde_json::from_slice(data).map_err(bad)?),
            SLAVE_STATS => self
                .slave_stats
                .push(serde_json::from_slice(data).map_err(bad)?),
            BRIDGE_STATS => self
                .bridge_stats
                .push(serde_json::from_slice(data).map_err(bad)?),
            EVENTS => self.events.push(serde_json::from_slice(data).map_err(bad)?),
            _ => {}
        }
        self.last_publish_ns = self.last_publish_ns.max(message.publish_time);
        if keep_raw {
            self.raw.push(RawMessage {
                topic: topic.clone(),
                data: data.to_vec(),
                log_time: message.log_time,
                publish_time: message.publish_time,
            });
        }
        Ok(())
    }

    /// Whether the file ended with its summary (a clean finish).
    pub fn complete(&self) -> bool {
        self.damage.is_none() && self.metadata.contains_key(crate::metadata::RECORDER)
    }
}

/// Chunks larger than this (uncompressed) are taken as damage: the recorder
/// writes 64 KiB chunks, other writers rarely exceed a few MiB.
const MAX_CHUNK_BYTES: u64 = 256 * 1024 * 1024;
const OP_FOOTER: u8 = 0x02;
const OP_CHUNK: u8 = 0x06;

/// Walks the top-level record framing (opcode, u64 length, body) and checks
/// every chunk: a sane size, a decompression of exactly that size, and its
/// CRC. Returns how many bytes are intact and, if not all, why.
fn verified_prefix(bytes: &[u8]) -> (usize, Option<String>) {
    let mut pos = 8;
    loop {
        if pos == bytes.len() {
            return (pos, Some("the file ends without a footer".into()));
        }
        let Some(header) = bytes.get(pos..pos + 9) else {
            return (
                pos,
                Some(format!("the file ends inside a record at byte {pos}")),
            );
        };
        let op = header[0];
        let len = u64::from_le_bytes(header[1..9].try_into().expect("8 bytes"));
        let body_start = pos + 9;
        let Some(body) = usize::try_from(len)
            .ok()
            .and_then(|len| bytes.get(body_start..body_start.checked_add(len)?))
        else {
            return (
                pos,
                Some(format!("the file ends inside a record at byte {pos}")),
            );
        };
        if op == OP_CHUNK
            && let Err(reason) = check_chunk(body)
        {
            return (pos, Some(format!("damaged chunk at byte {pos}: {reason}")));
        }
        if op == OP_FOOTER {
            let end = body_start + body.len();
            return if &bytes[end..] == mcap::MAGIC {
                (bytes.len(), None)
            } else {
                // The summary is whole, but the file is not what was written.
                (
                    end,
                    Some(format!(
                        "the file ends {} bytes after its footer, not with the 8-byte end magic",
                        bytes.len() - end
                    )),
                )
            };
        }
        pos = body_start + body.len();
    }
}

fn check_chunk(body: &[u8]) -> Result<(), String> {
    let u64_at = |at: usize| -> Result<u64, String> {
        body.get(at..at + 8)
            .map(|b| u64::from_le_bytes(b.try_into().expect("8 bytes")))
            .ok_or_else(|| "short chunk header".to_string())
    };
    let uncompressed_size = u64_at(16)?;
    let crc = body
        .get(24..28)
        .map(|b| u32::from_le_bytes(b.try_into().expect("4 bytes")))
        .ok_or("short chunk header")?;
    let name_len = body
        .get(28..32)
        .map(|b| u32::from_le_bytes(b.try_into().expect("4 bytes")) as usize)
        .ok_or("short chunk header")?;
    let compression = body.get(32..32 + name_len).ok_or("short chunk header")?;
    let records_len = u64_at(32 + name_len)? as usize;
    let records = body
        .get(40 + name_len..)
        .filter(|r| r.len() == records_len)
        .ok_or("chunk records do not fill the chunk")?;
    if uncompressed_size > MAX_CHUNK_BYTES {
        return Err(format!("claims {uncompressed_size} uncompressed bytes"));
    }
    let data = match compression {
        b"" => std::borrow::Cow::Borrowed(records),
        b"zstd" => std::borrow::Cow::Owned(
            zstd::bulk::decompress(records, uncompressed_size as usize)
                .map_err(|e| e.to_string())?,
        ),
        other => {
            return Err(format!(
                "unsupported compression {:?}",
                String::from_utf8_lossy(other)
            ));
        }
    };
    if data.len() as u64 != uncompressed_size {
        return Err(format!(
            "decompresses to {} bytes, not {uncompressed_size}",
            data.len()
        ));
    }
    if crc != 0 && crc32fast::hash(&data) != crc {
        return Err("CRC mismatch".into());
    }
    Ok(())
}
