//! What a recording's file says of its run besides the samples: its
//! metadata, attachments, parts and damage.

use crate::damage::Damage;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

/// What a file says of its run besides the samples.
#[derive(Debug, Default, Clone)]
pub struct FileInfo {
    pub path: PathBuf,
    pub label: String,
    /// Messages read.
    pub messages: usize,
    pub metadata: BTreeMap<String, BTreeMap<String, String>>,
    /// Attachments by name (`config.toml`, `gains.toml`).
    pub attachments: BTreeMap<String, Vec<u8>>,
    /// The v2 tick messages' schemas (descriptor sets) by message type:
    /// which fields a recording's messages have.
    pub tick_schemas: BTreeMap<String, Vec<u8>>,
    /// Publish time (Unix ns) of the last message read.
    pub last_publish_ns: u64,
    /// Why reading stopped early, if it did (a file cut short, or a part
    /// that does not belong to the recording).
    pub damage: Option<Damage>,
    /// The files read, in order: the first, then any further parts of a
    /// split recording.
    pub parts: Vec<PathBuf>,
}

impl FileInfo {
    pub(crate) fn new(path: &Path) -> Self {
        Self {
            path: path.to_path_buf(),
            label: path
                .file_stem()
                .map(|s| s.to_string_lossy().into_owned())
                .unwrap_or_else(|| "run".into()),
            parts: vec![path.to_path_buf()],
            ..Default::default()
        }
    }

    /// Whether the file ended with its summary (a clean finish).
    pub fn complete(&self) -> bool {
        self.damage.is_none() && self.metadata.contains_key(crate::metadata::RECORDER)
    }
}
