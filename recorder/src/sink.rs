//! Writes the loop's samples into MCAP on the channels of its format
//! (`tandem_format::tick_channels`), zstd chunks small enough that a flush
//! every 100 ms bounds what a SIGKILL can lose.

use crate::live::Live;
use mcap::records::MessageHeader;
use mcap::{Attachment, WriteOptions, Writer};
use serde::Serialize;
use std::collections::BTreeMap;
use std::fs::File;
use std::io::BufWriter;
use std::path::{Path, PathBuf};
use std::rc::Rc;
use tandem_format::metadata;
use tandem_format::model_channels::ModelChannels;
use tandem_format::schema::*;
use tandem_format::tick_channels::TickChannels;
use tandem_format::tick_proto::{MASTER_TICK, SLAVE_TICK, TickProto};
use tandem_runtime::wire::{MasterSample, Role, SlaveSample, StatsSample};

/// Chunks close at this size or at the periodic flush, whichever is first.
/// Above what 100 ms bring at 10 kHz (about 800 KB of messages), so
/// that the flush closes them at any rate the recorder keeps up with: ten
/// chunks a second, and ten index entries, which is what a part's writer
/// keeps in memory until its summary.
pub const CHUNK_BYTES: u64 = 1024 * 1024;

#[derive(Debug, thiserror::Error)]
pub enum SinkError {
    #[error("cannot create {path}: {source}")]
    Create {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    #[error("writing {path}: {source}{}", disk_full_hint(source))]
    Write {
        path: PathBuf,
        #[source]
        source: mcap::McapError,
    },
}

/// Says "disk full" in words: the bare I/O error is easy to misread.
fn disk_full_hint(error: &mcap::McapError) -> &'static str {
    match error {
        mcap::McapError::Io(io) if io.raw_os_error() == Some(libc::ENOSPC) => {
            " (ENOSPC: the disk is full; the file holds what was written before)"
        }
        _ => "",
    }
}

struct Channel {
    id: u16,
    sequence: u32,
}

/// What writing to a part that could not be opened says.
fn not_open(path: &Path) -> SinkError {
    SinkError::Create {
        path: path.to_path_buf(),
        source: std::io::Error::other("this part could not be opened"),
    }
}

/// An open MCAP file with every channel registered.
pub struct McapSink {
    /// `None` only between one part's end and the next part's start: the
    /// finished writer's buffers and zstd context are freed before the next
    /// writer allocates its own, so the two never coexist on the heap.
    writer: Option<Writer<BufWriter<File>>>,
    /// The part being written, and the first, which names the run.
    path: PathBuf,
    first_path: PathBuf,
    part: u32,
    /// This recording's id ([`metadata::PART_RECORDING`]): its parts say
    /// it, so a part of another recording is told apart from the next one.
    recording: String,
    compression: Compression,
    channels: BTreeMap<&'static str, Channel>,
    buffer: Vec<u8>,
    /// Unix-epoch ns minus CLOCK_MONOTONIC ns, for publish times.
    epoch_offset_ns: i128,
    /// Serves every message to Foxglove clients as it is written.
    live: Option<Live>,
    pub messages: u64,
    /// How the per-tick messages are written.
    ticks: Rc<TickChannels>,
}

/// What every part of a split recording carries: metadata records (name
/// -> entries) and attachments (name, media type, bytes).
pub struct PartRecords<'a> {
    pub metadata: &'a [(String, BTreeMap<String, String>)],
    pub attachments: &'a [(String, String, Vec<u8>)],
}

/// Part `index` (from 1) of the recording `first`: `run.mcap`,
/// `run.002.mcap`, `run.003.mcap`, ...
pub fn part_path(first: &Path, index: u32) -> PathBuf {
    if index <= 1 {
        return first.to_path_buf();
    }
    let stem = first.file_stem().unwrap_or_default().to_string_lossy();
    let extension = first
        .extension()
        .map_or_else(String::new, |e| format!(".{}", e.to_string_lossy()));
    first.with_file_name(format!("{stem}.{index:03}{extension}"))
}

fn file_name(path: &Path) -> String {
    path.file_name()
        .unwrap_or_default()
        .to_string_lossy()
        .into_owned()
}

/// A new file, owner read-write and group read, nothing for others.
fn create_file(path: &Path) -> Result<File, SinkError> {
    use std::os::unix::fs::{OpenOptionsExt, PermissionsExt};
    let create_error = |source| SinkError::Create {
        path: path.to_path_buf(),
        source,
    };
    let file = std::fs::OpenOptions::new()
        .write(true)
        .create(true)
        .truncate(true)
        .mode(0o640)
        .open(path)
        .map_err(create_error)?;
    // `mode` applies only to a new file: an existing one keeps its own
    // (0666, say) unless narrowed here.
    // A device (/dev/full, say) keeps its own.
    if file.metadata().is_ok_and(|m| m.is_file()) {
        file.set_permissions(std::fs::Permissions::from_mode(0o640))
            .map_err(create_error)?;
    }
    Ok(file)
}

/// A writer on a new file at `path` with every channel registered; the
/// channels' sequences in `channels` are kept, their ids set.
fn open_writer(
    path: &Path,
    compression: Compression,
    ticks: &TickChannels,
    channels: &mut BTreeMap<&'static str, Channel>,
) -> Result<Writer<BufWriter<File>>, SinkError> {
    // Written under a hidden name until it is an MCAP, then renamed: a
    // recorder killed at any moment leaves no file or one cut short, which
    // every reader takes as such, never an empty one.
    // A device or pipe a user names (/dev/full, say) is written in place.
    let regular = std::fs::metadata(path).map_or(true, |m| m.is_file());
    let unfinished = match regular {
        true => path.with_file_name(format!(".{}.new", file_name(path))),
        false => path.to_path_buf(),
    };
    let file = create_file(&unfinished).map_err(|e| match e {
        SinkError::Create { source, .. } => SinkError::Create {
            path: path.to_path_buf(),
            source,
        },
        other => other,
    })?;
    let write_error = |source| SinkError::Write {
        path: path.to_path_buf(),
        source,
    };
    let mut writer = compression
        .options(WriteOptions::new())
        .chunk_size(Some(CHUNK_BYTES))
        // No compression threads: two cores serve the loop and the recorder.
        .compression_threads(0)
        .profile("")
        .library(format!("tandem-recorder {}", env!("CARGO_PKG_VERSION")))
        .create(BufWriter::new(file))
        .map_err(write_error)?;
    for spec in ticks.specs() {
        let schema_id = writer
            .add_schema(spec.schema_name, spec.schema_encoding, &spec.schema)
            .map_err(write_error)?;
        let id = writer
            .add_channel(
                schema_id,
                spec.topic,
                spec.message_encoding,
                &BTreeMap::new(),
            )
            .map_err(write_error)?;
        channels
            .entry(spec.topic)
            .or_insert(Channel { id, sequence: 0 })
            .id = id;
    }
    writer.flush().map_err(write_error)?;
    if !regular {
        return Ok(writer);
    }
    std::fs::rename(&unfinished, path).map_err(|source| {
        let _ = std::fs::remove_file(&unfinished);
        SinkError::Create {
            path: path.to_path_buf(),
            source,
        }
    })?;
    Ok(writer)
}

/// Nanoseconds since the Unix epoch.
pub fn unix_ns() -> u64 {
    std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map(|d| d.as_nanos() as u64)
        .unwrap_or(0)
}

/// How chunks are compressed. The recorder writes zstd level 1; the bench
/// weighs the others (`cargo bench --bench recorder`), and Tandem's readers
/// (the mcap crate's) read all three.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Compression {
    Zstd { level: u32 },
    Lz4,
    None,
}

impl Compression {
    pub const RECORDER: Self = Self::Zstd { level: 1 };

    fn options(self, options: WriteOptions) -> WriteOptions {
        match self {
            Self::Zstd { level } => options
                .compression(Some(mcap::Compression::Zstd))
                .compression_level(level),
            Self::Lz4 => options.compression(Some(mcap::Compression::Lz4)),
            Self::None => options.compression(None),
        }
    }
}

impl McapSink {
    /// A recording of the paper's object as the recorder writes it by
    /// default (format v2, [`Compression::RECORDER`]).
    pub fn create(path: &Path) -> Result<Self, SinkError> {
        let proto = TickProto::of(&ModelChannels::family());
        Self::create_of(path, Compression::RECORDER, TickChannels::Protobuf(proto))
    }

    /// A recording whose per-tick messages `ticks` writes.
    pub fn create_of(
        path: &Path,
        compression: Compression,
        ticks: TickChannels,
    ) -> Result<Self, SinkError> {
        let ticks = Rc::new(ticks);
        let mut channels = BTreeMap::new();
        let writer = open_writer(path, compression, &ticks, &mut channels)?;
        let epoch_offset_ns = unix_ns() as i128 - tandem_runtime::clock::monotonic_ns() as i128;
        Ok(Self {
            writer: Some(writer),
            path: path.to_path_buf(),
            first_path: path.to_path_buf(),
            part: 1,
            recording: format!("{:x}-{:x}", unix_ns(), std::process::id()),
            compression,
            channels,
            buffer: Vec::with_capacity(512),
            epoch_offset_ns,
            live: None,
            messages: 0,
            ticks,
        })
    }

    /// The file being written now: the first part, or a later one.
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// How many files the recording is in so far.
    pub fn parts(&self) -> u32 {
        self.part
    }

    /// Finishes this part, naming the next in it, and goes on in the next
    /// (`run.mcap`, `run.002.mcap`, ...): a complete MCAP with the same
    /// channels, whose sequences go on, and with `records` again, so that
    /// each part opens on its own. The finished part's index is freed.
    pub fn next_part(&mut self, records: &PartRecords<'_>) -> Result<(), SinkError> {
        let next = part_path(&self.first_path, self.part + 1);
        let next_name = file_name(&next);
        let next_record = BTreeMap::from([
            (metadata::NEXT_PART_FILE.to_string(), next_name),
            (
                metadata::NEXT_PART_RECORDING.to_string(),
                self.recording.clone(),
            ),
        ]);
        self.metadata(metadata::NEXT_PART, next_record)?;
        let result = self.writer()?.finish();
        result.map_err(|e| self.error(e))?;
        self.writer = None;
        self.path = next;
        let mut channels = std::mem::take(&mut self.channels);
        let writer = open_writer(&self.path, self.compression, &self.ticks, &mut channels)?;
        self.writer = Some(writer);
        self.channels = channels;
        self.part += 1;
        let part = BTreeMap::from([
            (metadata::PART_INDEX.to_string(), self.part.to_string()),
            (
                metadata::PART_FIRST.to_string(),
                file_name(&self.first_path),
            ),
            (metadata::PART_RECORDING.to_string(), self.recording.clone()),
        ]);
        self.metadata(metadata::PART, part)?;
        for (name, entries) in records.metadata {
            self.metadata(name, entries.clone())?;
        }
        for (name, media, data) in records.attachments {
            self.attach(name, media, data)?;
        }
        Ok(())
    }

    /// From now on every message also goes to `live`'s clients.
    pub fn serve_live(&mut self, live: Live) {
        self.live = Some(live);
    }

    /// The open part's writer; an error naming the part that could not be
    /// opened, if a split failed there.
    fn writer(&mut self) -> Result<&mut Writer<BufWriter<File>>, SinkError> {
        match self.writer.as_mut() {
            Some(writer) => Ok(writer),
            None => Err(not_open(&self.path)),
        }
    }

    fn error(&self, source: mcap::McapError) -> SinkError {
        SinkError::Write {
            path: self.path.clone(),
            source,
        }
    }

    /// A sender's CLOCK_MONOTONIC time as Unix-epoch ns.
    pub fn epoch_of(&self, monotonic_ns: u64) -> u64 {
        (monotonic_ns as i128 + self.epoch_offset_ns).max(0) as u64
    }

    /// A sample is logged at its sender's publish time: iceoryx2 puts it in
    /// the recorder's queue at that instant (zero copy), while the recorder
    /// takes it out only at its next drain. So log and publish time are
    /// per sample, ordered on each channel, never log before publish.
    fn put_sample<T: Serialize>(
        &mut self,
        topic: &'static str,
        message: &T,
        sender_publish_ns: u64,
    ) -> Result<(), SinkError> {
        let time = self.epoch_of(sender_publish_ns);
        self.put(topic, message, time, time)
    }

    fn put<T: Serialize>(
        &mut self,
        topic: &'static str,
        message: &T,
        log_time: u64,
        publish_time: u64,
    ) -> Result<(), SinkError> {
        self.buffer.clear();
        serde_json::to_writer(&mut self.buffer, message).expect("messages serialize");
        self.put_buffer(topic, log_time, publish_time)
    }

    /// The message already encoded in `self.buffer`.
    fn put_buffer(
        &mut self,
        topic: &'static str,
        log_time: u64,
        publish_time: u64,
    ) -> Result<(), SinkError> {
        let channel = self.channels.get_mut(topic).expect("registered channel");
        channel.sequence = channel.sequence.wrapping_add(1);
        let header = MessageHeader {
            channel_id: channel.id,
            sequence: channel.sequence,
            log_time,
            publish_time,
        };
        let Some(writer) = self.writer.as_mut() else {
            return Err(not_open(&self.path));
        };
        let result = writer.write_to_known_channel(&header, &self.buffer);
        result.map_err(|e| self.error(e))?;
        self.messages += 1;
        if let Some(live) = &self.live {
            live.log(topic, &self.buffer, log_time);
        }
        Ok(())
    }

    pub fn master(&mut self, s: &MasterSample) -> Result<(), SinkError> {
        match &*self.ticks.clone() {
            TickChannels::ModelJson(model) => {
                self.put_sample(MASTER_STATE, &model.master(s), s.publish_ns)
            }
            TickChannels::Protobuf(proto) => {
                proto.encode_master(s, &mut self.buffer);
                let time = self.epoch_of(s.publish_ns);
                self.put_buffer(MASTER_TICK, time, time)
            }
        }
    }

    /// One slave sample: v2's one message, or v1's four (state, error,
    /// control, timing).
    pub fn slave(&mut self, s: &SlaveSample) -> Result<(), SinkError> {
        let time = self.epoch_of(s.publish_ns);
        self.slave_logged_at(s, time)
    }

    /// [`McapSink::slave`] logged at `time` (Unix ns) rather than at its
    /// publish time: a rewritten recording keeps its source's times.
    pub fn slave_logged_at(&mut self, s: &SlaveSample, time: u64) -> Result<(), SinkError> {
        match &*self.ticks.clone() {
            TickChannels::Protobuf(proto) => {
                proto.encode_slave(s, &mut self.buffer);
                self.put_buffer(SLAVE_TICK, time, time)
            }
            TickChannels::ModelJson(model) => {
                let rows = model.slave(s);
                self.put(SLAVE_STATE, &rows.state(), time, time)?;
                self.put(SYNC_ERROR, &rows.error(), time, time)?;
                self.put(SLAVE_CONTROL, &rows.control(), time, time)?;
                self.put(LOOP_TIMING, &LoopTiming::of(s), time, time)
            }
        }
    }

    /// A message of another recording, written as it was on its topic;
    /// false when this recording has no such topic.
    pub fn copy(
        &mut self,
        topic: &str,
        data: &[u8],
        log_time: u64,
        publish_time: u64,
    ) -> Result<bool, SinkError> {
        let Some((&topic, _)) = self.channels.get_key_value(topic) else {
            return Ok(false);
        };
        self.buffer.clear();
        self.buffer.extend_from_slice(data);
        self.put_buffer(topic, log_time, publish_time)?;
        Ok(true)
    }

    /// Running statistics, on the topic of the process that sent them.
    pub fn stats(&mut self, s: &StatsSample) -> Result<(), SinkError> {
        match Role::of(s.role) {
            Some(Role::Master) => self.put_sample(MASTER_STATS, &MasterStats::of(s), s.publish_ns),
            Some(Role::Bridge) => self.put_sample(BRIDGE_STATS, &BridgeStats::of(s), s.publish_ns),
            Some(Role::Slave) => self.put_sample(SLAVE_STATS, &SlaveStats::of(s), s.publish_ns),
            // Statistics of a role this build does not know: not a slave's.
            None => Ok(()),
        }
    }

    /// A `foxglove.Log` event on `/events`, naming the line that raised it.
    #[track_caller]
    pub fn event(&mut self, level: u8, message: String, log_time: u64) -> Result<(), SinkError> {
        let caller = std::panic::Location::caller();
        let log = Log {
            timestamp: Time::from_ns(log_time),
            level,
            message,
            name: "tandem-recorder".into(),
            file: caller.file().to_string(),
            line: caller.line(),
        };
        self.put(EVENTS, &log, log_time, log_time)
    }

    pub fn metadata(
        &mut self,
        name: &str,
        entries: BTreeMap<String, String>,
    ) -> Result<(), SinkError> {
        let record = mcap::records::Metadata {
            name: name.to_string(),
            metadata: entries,
        };
        let result = self.writer()?.write_metadata(&record);
        result.map_err(|e| self.error(e))
    }

    pub fn attach(&mut self, name: &str, media_type: &str, data: &[u8]) -> Result<(), SinkError> {
        let now = unix_ns();
        let attachment = Attachment {
            log_time: now,
            create_time: now,
            name: name.to_string(),
            media_type: media_type.to_string(),
            data: std::borrow::Cow::Borrowed(data),
        };
        let result = self.writer()?.attach(&attachment);
        result.map_err(|e| self.error(e))
    }

    /// Closes the current chunk and hands it to the OS: what a SIGKILL can
    /// lose is what came after the last flush.
    pub fn flush(&mut self) -> Result<(), SinkError> {
        let result = self.writer()?.flush();
        result.map_err(|e| self.error(e))
    }

    /// Writes the summary and index; the file is then complete.
    pub fn finish(mut self) -> Result<(), SinkError> {
        let result = self.writer()?.finish();
        result.map_err(|e| self.error(e))?;
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn parts_after_the_first_are_numbered_before_the_extension() {
        let first = Path::new("/data/soak.mcap");
        assert_eq!(part_path(first, 1), first);
        assert_eq!(part_path(first, 2), Path::new("/data/soak.002.mcap"));
        assert_eq!(part_path(first, 1000), Path::new("/data/soak.1000.mcap"));
        assert_eq!(part_path(Path::new("run"), 3), Path::new("run.003"));
    }
}
