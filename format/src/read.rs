//! Reads a recorded run back, in one pass over the file in pieces: what a
//! reader keeps is up to it ([`Visit`]), so `report` and `verify` keep
//! running sums and a bounded window, never the whole recording. A file cut
//! short by SIGKILL has no summary and may end inside a chunk: everything
//! before the damage is still read, and the damage is reported, never hidden.

pub use crate::damage::{Damage, DamageKind};
pub use crate::file_info::FileInfo;
use crate::parts::{FileId, PartChain};
use crate::schema::*;
use crate::tick_proto::SlaveTickMessage;
use crate::ticks::{ChannelFields, ControlTick, ErrorTick, MasterTick, SlaveTick, VectorTick};
use mcap::records::Record;
use mcap::sans_io::{LinearReadEvent, LinearReader, LinearReaderOptions};
use std::collections::{BTreeMap, HashMap};
use std::io::Read;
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
    /// The file names a model it does not carry, or one that does not parse.
    #[error("{reason}")]
    NotTandem { path: PathBuf, reason: String },
    #[error("{path}: message {index} on {topic} does not decode: {reason}")]
    BadMessage {
        path: PathBuf,
        index: usize,
        topic: String,
        reason: String,
    },
}

/// One decoded message of a known topic.
#[derive(Debug, Clone)]
pub enum Sample {
    Master(MasterTick),
    Slave(SlaveTick),
    Error(ErrorTick),
    Control(ControlTick),
    Timing(LoopTiming),
    MasterStats(MasterStats),
    SlaveStats(SlaveStats),
    BridgeStats(BridgeStats),
    Event(Log),
    /// A topic this reader does not know.
    Other,
}

/// The samples of one message: one, or the four a v2 `/slave/tick` holds.
enum Decoded {
    One(Sample),
    SlaveTick(Box<SlaveTickMessage>),
}

impl Decoded {
    fn of(tick: VectorTick) -> Self {
        Self::One(match tick {
            VectorTick::Master(t) => Sample::Master(t),
            VectorTick::Slave(t) => Sample::Slave(t),
            VectorTick::Error(t) => Sample::Error(t),
            VectorTick::Control(t) => Sample::Control(t),
            VectorTick::SlaveTick(m) => return Self::SlaveTick(Box::new(m)),
        })
    }

    /// Each sample in v1's channel order (state, error, control, timing).
    fn visit(self, stored: &Stored<'_>, visit: &mut impl Visit) {
        match self {
            Self::One(sample) => visit.sample(&sample, stored),
            Self::SlaveTick(m) => {
                visit.sample(&Sample::Slave(m.state), stored);
                visit.sample(&Sample::Error(m.error), stored);
                visit.sample(&Sample::Control(m.control), stored);
                visit.sample(&Sample::Timing(m.timing), stored);
            }
        }
        visit.message(stored);
    }
}

/// One message as stored: its topic, JSON and the two MCAP times.
#[derive(Debug, Clone, Copy)]
pub struct Stored<'a> {
    pub topic: &'a str,
    pub data: &'a [u8],
    pub log_time: u64,
    pub publish_time: u64,
}

/// What a reader does with the file's messages, in file order.
pub trait Visit {
    fn sample(&mut self, sample: &Sample, stored: &Stored<'_>);

    /// After a message's samples: the message itself, once.
    fn message(&mut self, _stored: &Stored<'_>) {}
}

/// Reads no message.
struct Skip;

impl Visit for Skip {
    fn sample(&mut self, _: &Sample, _: &Stored<'_>) {}
}

/// Two readers of one pass.
impl<A: Visit, B: Visit> Visit for (A, B) {
    fn sample(&mut self, sample: &Sample, stored: &Stored<'_>) {
        self.0.sample(sample, stored);
        self.1.sample(sample, stored);
    }

    fn message(&mut self, stored: &Stored<'_>) {
        self.0.message(stored);
        self.1.message(stored);
    }
}

/// Reads `path` in pieces into `visit`, its vector channels' messages by
/// `fields` ([`ChannelFields::of_file`] of its [`header`]); the file's own
/// records come back.
pub fn read(
    path: &Path,
    fields: &ChannelFields,
    visit: &mut impl Visit,
) -> Result<FileInfo, ReadError> {
    read_parts(path, Some((fields, visit)))
}

/// The file's metadata and attachments wherever they are (another writer
/// may put them after the messages), its chunks passed over unopened: a
/// quick pass before [`read`] for a reader that needs them first.
pub fn header(path: &Path) -> Result<FileInfo, ReadError> {
    read_parts(path, None::<(&ChannelFields, &mut Skip)>)
}

/// `first` and the parts it goes on in ([`crate::metadata::NEXT_PART`]),
/// read as one recording: a part that is missing or unreadable is damage
/// at the end of the one before it, so the run reads as cut short there; a
/// file read before, or one that is not the next part of this recording
/// ([`PartChain`]), ends it as a wrong file set, its contents unread.
fn read_parts<'v, V: Visit>(
    first: &Path,
    visit: Option<(&'v ChannelFields, &'v mut V)>,
) -> Result<FileInfo, ReadError> {
    let (mut source, id) = open(first)?;
    let mut walk = Walk::new(first, Some(id), visit);
    loop {
        match read_from(source, &walk.part(), &mut walk) {
            // A later part the recorder was killed in as it began it.
            Err(ReadError::NotMcap { path, reason }) if walk.info.parts.len() > 1 => {
                walk.info.damage = Some(Damage::cut_short(format!(
                    "the recording goes on in {}, which holds no MCAP: {reason}",
                    tandem::printable::path(&path)
                )));
                return Ok(walk.info);
            }
            result => result?,
        }
        if walk.info.damage.is_none() {
            walk.info.damage = walk.chain.end_of_part().err();
        }
        let Some(next) = walk.next_part() else {
            return Ok(walk.info);
        };
        match next.and_then(|(path, recording)| walk.open_part(&path, recording)) {
            Ok(file) => source = file,
            Err(damage) => {
                walk.info.damage = Some(damage);
                return Ok(walk.info);
            }
        }
    }
}

/// As [`header`], from bytes in memory.
pub fn header_bytes(bytes: &[u8], path: &Path) -> Result<FileInfo, ReadError> {
    let mut walk = Walk::new(path, None, None::<(&ChannelFields, &mut Skip)>);
    read_from(bytes, path, &mut walk)?;
    Ok(walk.info)
}

type Source = std::io::BufReader<std::fs::File>;

fn open(path: &Path) -> Result<(Source, FileId), ReadError> {
    let (file, meta) = tandem::input::open_regular(path).map_err(|source| ReadError::Io {
        path: path.to_path_buf(),
        source,
    })?;
    let source = std::io::BufReader::with_capacity(READ_BYTES, file);
    Ok((source, FileId::of(&meta)))
}

/// As [`read`], from bytes in memory.
pub fn read_bytes(
    bytes: &[u8],
    path: &Path,
    fields: &ChannelFields,
    visit: &mut impl Visit,
) -> Result<FileInfo, ReadError> {
    let mut walk = Walk::new(path, None, Some((fields, visit)));
    read_from(bytes, path, &mut walk)?;
    Ok(walk.info)
}

/// Records longer than this are taken as damage (a corrupt length could ask
/// for any allocation): the recorder writes 1 MiB chunks, other writers
/// rarely more than a few MiB.
const MAX_RECORD_BYTES: usize = 64 * 1024 * 1024;
/// The most read from the file at once.
const READ_BYTES: usize = 1 << 20;

/// The file's records as they come, with the channels seen so far.
struct Walk<'v, V> {
    info: FileInfo,
    /// None: the messages are passed over.
    visit: Option<(&'v ChannelFields, &'v mut V)>,
    topics: HashMap<u16, String>,
    footer_seen: bool,
    chain: PartChain,
}

impl<'v, V: Visit> Walk<'v, V> {
    fn new(
        first: &Path,
        id: Option<FileId>,
        visit: Option<(&'v ChannelFields, &'v mut V)>,
    ) -> Self {
        Self {
            info: FileInfo::new(first),
            visit,
            topics: HashMap::new(),
            footer_seen: false,
            chain: PartChain::new(first, id),
        }
    }

    /// The file being read: the last of the parts so far.
    fn part(&self) -> PathBuf {
        self.info.parts.last().cloned().unwrap_or_default()
    }

    /// After a part: `None` when the recording ends in it (or was damaged
    /// there), else where it goes on and the recording id its next-part
    /// record gives. Only a plain file name beside it is followed, never a
    /// path elsewhere.
    fn next_part(&mut self) -> Option<Result<(PathBuf, Option<String>), Damage>> {
        let mut record = self.info.metadata.remove(crate::metadata::NEXT_PART)?;
        let name = record
            .remove(crate::metadata::NEXT_PART_FILE)
            .unwrap_or_default();
        if self.info.damage.is_some() {
            return None;
        }
        let part = self.part();
        let plain = !name.is_empty()
            && Path::new(&name).file_name() == Some(std::ffi::OsStr::new(&name))
            && name != "..";
        if !plain {
            return Some(Err(Damage::file_set(format!(
                "{} names its next part {:?}, not a file beside it",
                tandem::printable::path(&part),
                tandem::printable::text(&name)
            ))));
        }
        let next = part.with_file_name(&name);
        self.topics.clear();
        self.footer_seen = false;
        self.info.parts.push(next.clone());
        let recording = record.remove(crate::metadata::NEXT_PART_RECORDING);
        Some(Ok((next, recording)))
    }

    /// Opens the part `path` the one before names, if it is not one read
    /// before; one that is not opened is not among the parts read.
    fn open_part(&mut self, path: &Path, recording: Option<String>) -> Result<Source, Damage> {
        let opened = open(path).map_err(|e| {
            Damage::cut_short(format!(
                "the recording goes on in a part that is not there: {}",
                tandem::printable::text(&e.to_string())
            ))
        });
        let parts = &self.info.parts;
        let previous = parts[parts.len().saturating_sub(2)].clone();
        let joined = opened.and_then(|(source, id)| {
            self.chain.go_on(&previous, path, id, recording)?;
            Ok(source)
        });
        if joined.is_err() {
            self.info.parts.pop();
        }
        joined
    }
}

fn read_from<V: Visit>(
    mut source: impl Read,
    path: &Path,
    walk: &mut Walk<'_, V>,
) -> Result<(), ReadError> {
    let options = LinearReaderOptions::default()
        .with_prevalidate_chunk_crcs(walk.visit.is_some())
        .with_emit_chunks(walk.visit.is_none())
        .with_record_length_limit(MAX_RECORD_BYTES)
        .with_check_finishes_after_end_magic(true);
    let mut reader = LinearReader::new_with_options(options);
    let mut offset = 0u64;
    while let Some(event) = reader.next_event() {
        match event {
            Ok(LinearReadEvent::ReadRequest(need)) => {
                let got = read_some(&mut source, reader.insert(need.min(READ_BYTES))).map_err(
                    |source| ReadError::Io {
                        path: path.to_path_buf(),
                        source,
                    },
                )?;
                reader.notify_read(got);
                offset += got as u64;
            }
            Ok(LinearReadEvent::Record { opcode, data }) => {
                if let Err(damage) = walk.record(opcode, data)? {
                    walk.info.damage = Some(damage);
                    break;
                }
            }
            Err(mcap::McapError::BadMagic) if offset <= 8 => {
                return Err(ReadError::NotMcap {
                    path: path.to_path_buf(),
                    reason: "missing the MCAP magic bytes".into(),
                });
            }
            Err(e) => {
                walk.info.damage = Some(Damage::cut_short(walk.damage(&e, offset)));
                break;
            }
        }
    }
    if offset < 8 && walk.info.damage.is_some() {
        return Err(ReadError::NotMcap {
            path: path.to_path_buf(),
            reason: "missing the MCAP magic bytes".into(),
        });
    }
    Ok(())
}

fn read_some(source: &mut impl Read, buffer: &mut [u8]) -> std::io::Result<usize> {
    loop {
        match source.read(buffer) {
            Err(e) if e.kind() == std::io::ErrorKind::Interrupted => continue,
            other => return other,
        }
    }
}

impl<V: Visit> Walk<'_, V> {
    /// One record: Ok(Err(damage)) ends the reading.
    fn record(&mut self, opcode: u8, data: &[u8]) -> Result<Result<(), Damage>, ReadError> {
        use mcap::records::op;
        if self.visit.is_none() && matches!(opcode, op::CHUNK | op::MESSAGE) {
            return Ok(Ok(()));
        }
        let record = match mcap::parse_record(opcode, data) {
            Ok(record) => record,
            Err(e) => {
                return Ok(Err(Damage::cut_short(format!(
                    "a record does not parse: {e}"
                ))));
            }
        };
        match record {
            Record::Channel(channel) => {
                self.topics.insert(channel.id, channel.topic);
            }
            Record::Schema { header, data } if crate::tick_proto::is_tick_type(&header.name) => {
                self.info
                    .tick_schemas
                    .insert(header.name, data.into_owned());
            }
            Record::Metadata(m) => {
                if let Err(damage) = self.chain.metadata(&m.name, &m.metadata) {
                    return Ok(Err(damage));
                }
                self.info.metadata.insert(m.name, m.metadata);
            }
            Record::Attachment { header, data, .. } => {
                if let Err(damage) = self.chain.content() {
                    return Ok(Err(damage));
                }
                self.info.attachments.insert(header.name, data.into_owned());
            }
            Record::Footer(_) => self.footer_seen = true,
            Record::Message { header, data } => {
                if let Err(damage) = self.chain.content() {
                    return Ok(Err(damage));
                }
                let Some((fields, visit)) = self.visit.as_mut() else {
                    return Ok(Ok(()));
                };
                let Some(topic) = self.topics.get(&header.channel_id) else {
                    return Ok(Err(Damage::cut_short(format!(
                        "a message on channel {} before that channel's record",
                        header.channel_id
                    ))));
                };
                let stored = Stored {
                    topic,
                    data: &data,
                    log_time: header.log_time,
                    publish_time: header.publish_time,
                };
                let sample = decode(fields, &stored).map_err(|reason| ReadError::BadMessage {
                    path: self.info.parts.last().cloned().unwrap_or_default(),
                    index: self.info.messages,
                    topic: topic.clone(),
                    reason,
                })?;
                self.info.messages += 1;
                self.info.last_publish_ns = self.info.last_publish_ns.max(header.publish_time);
                sample.visit(&stored, &mut **visit);
            }
            _ => {}
        }
        Ok(Ok(()))
    }

    fn damage(&self, e: &mcap::McapError, offset: u64) -> String {
        match e {
            mcap::McapError::UnexpectedEof if self.footer_seen => format!(
                "the file ends after its footer at byte {offset}, without the 8-byte end magic"
            ),
            mcap::McapError::UnexpectedEof => {
                format!("the file ends at byte {offset} inside a record or before its footer")
            }
            mcap::McapError::BytesAfterEndMagic => {
                "the file goes on after its end magic: it is not what was written".into()
            }
            other => format!("damaged at or before byte {offset}: {other}"),
        }
    }
}

fn decode(fields: &ChannelFields, stored: &Stored<'_>) -> Result<Decoded, String> {
    fn json<T: serde::de::DeserializeOwned>(data: &[u8]) -> Result<T, String> {
        serde_json::from_slice(data).map_err(|e| e.to_string())
    }
    if let Some(vector) = fields.decode(stored.topic, stored.data) {
        return vector.map(Decoded::of);
    }
    let data = stored.data;
    Ok(Decoded::One(match stored.topic {
        LOOP_TIMING => Sample::Timing(json(data)?),
        MASTER_STATS => Sample::MasterStats(json(data)?),
        SLAVE_STATS => Sample::SlaveStats(json(data)?),
        BRIDGE_STATS => Sample::BridgeStats(json(data)?),
        EVENTS => Sample::Event(json(data)?),
        _ => Sample::Other,
    }))
}

/// One recorded run, whole in memory: for tests and small files (`report`
/// and `verify` read in one pass instead, with bounded memory).
#[derive(Debug, Default, Clone)]
pub struct Recording {
    pub path: PathBuf,
    pub label: String,
    pub master: Vec<MasterTick>,
    pub slave: Vec<SlaveTick>,
    pub error: Vec<ErrorTick>,
    pub control: Vec<ControlTick>,
    pub timing: Vec<LoopTiming>,
    pub master_stats: Vec<MasterStats>,
    pub slave_stats: Vec<SlaveStats>,
    pub bridge_stats: Vec<BridgeStats>,
    pub events: Vec<Log>,
    /// Every message in file order, for schema and time checks: only
    /// [`Recording::load_with_raw`] keeps them (about 1 KB per tick).
    pub raw: Vec<RawMessage>,
    /// Messages read.
    pub messages: usize,
    pub metadata: BTreeMap<String, BTreeMap<String, String>>,
    pub attachments: BTreeMap<String, Vec<u8>>,
    pub last_publish_ns: u64,
    pub damage: Option<Damage>,
}

/// One message as stored, owned.
#[derive(Debug, Clone)]
pub struct RawMessage {
    pub topic: String,
    pub data: Vec<u8>,
    pub log_time: u64,
    pub publish_time: u64,
}

/// Collects every sample, and the raw messages when asked to.
struct Collect {
    run: Recording,
    keep_raw: bool,
}

impl Visit for Collect {
    fn sample(&mut self, sample: &Sample, _: &Stored<'_>) {
        self.run.push(sample.clone());
    }

    fn message(&mut self, stored: &Stored<'_>) {
        if self.keep_raw {
            self.run.raw.push(RawMessage {
                topic: stored.topic.to_string(),
                data: stored.data.to_vec(),
                log_time: stored.log_time,
                publish_time: stored.publish_time,
            });
        }
    }
}

impl Recording {
    pub fn load(path: &Path) -> Result<Self, ReadError> {
        Self::collect(path, None, false)
    }

    /// As [`Recording::load`], with every message's JSON in `raw`.
    pub fn load_with_raw(path: &Path) -> Result<Self, ReadError> {
        Self::collect(path, None, true)
    }

    pub fn parse(bytes: &[u8], path: &Path) -> Result<Self, ReadError> {
        Self::collect(path, Some(bytes), false)
    }

    fn collect(path: &Path, bytes: Option<&[u8]>, keep_raw: bool) -> Result<Self, ReadError> {
        let mut collect = Collect {
            run: Recording::default(),
            keep_raw,
        };
        let header = match bytes {
            Some(bytes) => header_bytes(bytes, path)?,
            None => header(path)?,
        };
        let fields = ChannelFields::of_file(&header).map_err(|reason| ReadError::NotTandem {
            path: path.to_path_buf(),
            reason,
        })?;
        let info = match bytes {
            Some(bytes) => read_bytes(bytes, path, &fields, &mut collect)?,
            None => read(path, &fields, &mut collect)?,
        };
        let mut run = collect.run;
        run.path = info.path;
        run.label = info.label;
        run.messages = info.messages;
        run.metadata = info.metadata;
        run.attachments = info.attachments;
        run.last_publish_ns = info.last_publish_ns;
        run.damage = info.damage;
        Ok(run)
    }

    /// One sample onto its topic's list.
    pub fn push(&mut self, sample: Sample) {
        match sample {
            Sample::Master(s) => self.master.push(s),
            Sample::Slave(s) => self.slave.push(s),
            Sample::Error(s) => self.error.push(s),
            Sample::Control(s) => self.control.push(s),
            Sample::Timing(s) => self.timing.push(s),
            Sample::MasterStats(s) => self.master_stats.push(s),
            Sample::SlaveStats(s) => self.slave_stats.push(s),
            Sample::BridgeStats(s) => self.bridge_stats.push(s),
            Sample::Event(s) => self.events.push(s),
            Sample::Other => {}
        }
    }

    /// What the file says besides the samples.
    pub fn info(&self) -> FileInfo {
        FileInfo {
            path: self.path.clone(),
            label: self.label.clone(),
            messages: self.messages,
            metadata: self.metadata.clone(),
            attachments: self.attachments.clone(),
            last_publish_ns: self.last_publish_ns,
            damage: self.damage.clone(),
            parts: vec![self.path.clone()],
            ..Default::default()
        }
    }

    /// Its samples in the order the recorder writes them: each master tick,
    /// then the slave's four messages of its answer (for feeding a
    /// [`Visit`] from a recording built in memory).
    pub fn samples(&self) -> Vec<Sample> {
        let mut out = Vec::new();
        let n = [
            self.master.len(),
            self.slave.len(),
            self.error.len(),
            self.control.len(),
            self.timing.len(),
        ]
        .into_iter()
        .max()
        .unwrap_or(0);
        for i in 0..n {
            if let Some(m) = self.master.get(i) {
                out.push(Sample::Master(*m));
            }
            if let Some(s) = self.slave.get(i) {
                out.push(Sample::Slave(*s));
            }
            if let Some(e) = self.error.get(i) {
                out.push(Sample::Error(*e));
            }
            if let Some(c) = self.control.get(i) {
                out.push(Sample::Control(*c));
            }
            if let Some(t) = self.timing.get(i) {
                out.push(Sample::Timing(*t));
            }
        }
        out.extend(self.slave_stats.iter().map(|s| Sample::SlaveStats(*s)));
        out.extend(self.master_stats.iter().map(|s| Sample::MasterStats(*s)));
        out.extend(self.bridge_stats.iter().map(|s| Sample::BridgeStats(*s)));
        out.extend(self.events.iter().cloned().map(Sample::Event));
        out
    }

    /// Whether the file ended with its summary (a clean finish).
    pub fn complete(&self) -> bool {
        self.damage.is_none() && self.metadata.contains_key(crate::metadata::RECORDER)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::metadata::{NEXT_PART, NEXT_PART_FILE, PART, PART_INDEX, RECORDER};

    /// A directory of this test's own (tests run in parallel).
    fn scratch(name: &str) -> PathBuf {
        let dir = std::env::temp_dir().join(format!("tandem-read-{name}-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        dir
    }

    /// An MCAP file with no messages and these metadata records.
    fn part(path: &Path, records: &[(&str, &str, &str)]) {
        let file = std::io::BufWriter::new(std::fs::File::create(path).unwrap());
        let mut writer = mcap::Writer::new(file).unwrap();
        for (name, key, value) in records {
            let metadata = mcap::records::Metadata {
                name: name.to_string(),
                metadata: BTreeMap::from([(key.to_string(), value.to_string())]),
            };
            writer.write_metadata(&metadata).unwrap();
        }
        writer.finish().unwrap();
    }

    #[test]
    fn parts_named_in_turn_are_read_as_one_recording_and_the_last_ends_it() {
        let dir = scratch("chain");
        part(
            &dir.join("run.mcap"),
            &[(NEXT_PART, NEXT_PART_FILE, "run.002.mcap")],
        );
        part(
            &dir.join("run.002.mcap"),
            &[
                (PART, PART_INDEX, "2"),
                (NEXT_PART, NEXT_PART_FILE, "run.003.mcap"),
            ],
        );
        part(
            &dir.join("run.003.mcap"),
            &[(PART, PART_INDEX, "3"), (RECORDER, "master_samples", "0")],
        );
        let info = header(&dir.join("run.mcap")).unwrap();
        let names: Vec<_> = info.parts.iter().map(|p| p.file_name().unwrap()).collect();
        assert_eq!(names, ["run.mcap", "run.002.mcap", "run.003.mcap"]);
        assert!(info.complete(), "{:?}", info.damage);
        assert!(!info.metadata.contains_key(NEXT_PART));

        std::fs::remove_file(dir.join("run.002.mcap")).unwrap();
        let info = header(&dir.join("run.mcap")).unwrap();
        let damage = info.damage.unwrap().why;
        assert!(
            damage.contains("not there") && damage.contains("run.002.mcap"),
            "{damage}"
        );

        // Killed as it began the second part: nothing of it was written.
        std::fs::write(dir.join("run.002.mcap"), b"").unwrap();
        let info = header(&dir.join("run.mcap")).unwrap();
        let damage = info.damage.unwrap().why;
        assert!(
            damage.contains("holds no MCAP") && damage.contains("run.002.mcap"),
            "{damage}"
        );
        std::fs::remove_dir_all(dir).unwrap();
    }

    #[test]
    fn a_next_part_outside_the_directory_is_damage_never_followed() {
        let dir = scratch("outside");
        for name in ["../run.002.mcap", "/etc/passwd", "", ".."] {
            part(&dir.join("run.mcap"), &[(NEXT_PART, NEXT_PART_FILE, name)]);
            let info = header(&dir.join("run.mcap")).unwrap();
            let damage = info.damage.map(|d| d.why).unwrap_or_default();
            assert!(
                damage.contains("not a file beside it"),
                "{name:?}: {damage}"
            );
            assert_eq!(info.parts.len(), 1);
        }
        std::fs::remove_dir_all(dir).unwrap();
    }

    #[test]
    fn a_chain_that_loops_back_ends_at_the_part_read_before_naming_both() {
        let dir = scratch("loops");
        // A loop of one: a part that names itself.
        part(
            &dir.join("run.mcap"),
            &[(NEXT_PART, NEXT_PART_FILE, "run.002.mcap")],
        );
        part(
            &dir.join("run.002.mcap"),
            &[
                (PART, PART_INDEX, "2"),
                (NEXT_PART, NEXT_PART_FILE, "run.002.mcap"),
            ],
        );
        let info = header(&dir.join("run.mcap")).unwrap();
        let damage = info.damage.unwrap();
        assert_eq!(damage.kind, DamageKind::FileSet);
        assert!(
            damage.why.contains("run.002.mcap names")
                && damage.why.contains("read before as part 2"),
            "{damage}"
        );
        assert_eq!(info.parts.len(), 2);
        // A loop of two: the second names the first.
        part(
            &dir.join("run.002.mcap"),
            &[
                (PART, PART_INDEX, "2"),
                (NEXT_PART, NEXT_PART_FILE, "run.mcap"),
            ],
        );
        let damage = header(&dir.join("run.mcap")).unwrap().damage.unwrap();
        assert!(damage.why.contains("read before as part 1"), "{damage}");
        // The first part copied over the second: no part record.
        std::fs::copy(dir.join("run.mcap"), dir.join("run.002.mcap")).unwrap();
        let damage = header(&dir.join("run.mcap")).unwrap().damage.unwrap();
        assert_eq!(damage.kind, DamageKind::FileSet);
        assert!(
            damage.why.contains("not a part of that recording"),
            "{damage}"
        );
        std::fs::remove_dir_all(dir).unwrap();
    }
}
